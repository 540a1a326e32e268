//! The edge step, in-process and across processes, in one run.
//!
//! 1. In-process: `sfco-sim eval --agent sfco --robots 1` over the split (simulator, edge
//!    and cloud in one process, over Zenoh on loopback; one robot, as in 2).
//! 2. Across processes: `sfco-cloud`, `sfco-edge` and `sfco-sim serve` as three
//!    processes, the simulator publishing each step's detections and candidates to the
//!    edge over Zenoh loopback (multicast scouting off), one episode after another.
//!
//! 3. In-process again with the describer on (`--captions true`): every observation
//!    carries the captions of the view ahead and of each candidate's view, which the edge
//!    reads into its perceived graph, its map and its plan requests.
//!
//! The runs report the edge step as the edge measured it (the step's last input in ->
//! the action published), the decision alone within it (bridge, trigger rule,
//! navigator) and the wait for the inputs; both report the simulator's view too (its last
//! input published -> the action received, both Zenoh hops). Prints a table, then one
//! JSON line.
//!
//! ```text
//! cargo build --release --workspace --bins
//! cargo bench --workspace --bench edge_process
//! SFCO_EDGE_BENCH_SPLIT=r2r_val_seen SFCO_EDGE_BENCH_LIMIT=200 cargo bench --workspace --bench edge_process
//! ```
//! The split defaults to all of `r2r_val_seen`. The binaries are the ones next to the
//! bench's own `sfco-sim` (the same profile): build the workspace's binaries first.

#[path = "../tests/common/mod.rs"]
mod common;

use common::{make_stats, read_json, sibling, sim, terminate, wait_with_timeout, Guard};
use std::process::{Command, Stdio};
use std::time::Duration;

/// The figures of a run's `summary.json` that the bench reports, in table order.
const FIGURES: [&str; 8] = [
    "edge_step_us_p50",
    "edge_step_us_p99",
    "edge_decide_us_p50",
    "edge_decide_us_p99",
    "edge_input_wait_us_p50",
    "edge_input_wait_us_p99",
    "sim_action_rtt_us_p50",
    "sim_action_rtt_us_p99",
];

/// Runs a command to its end (its output discarded); panics if it fails or overruns.
fn run(cmd: &mut Command, what: &str, timeout: Duration) {
    let mut child = Guard::new(
        cmd.stdout(Stdio::null())
            .spawn()
            .unwrap_or_else(|e| panic!("{what}: {e}")),
    );
    let status = wait_with_timeout(child.child(), timeout);
    assert!(status.success(), "{what} failed: {status}");
}

fn main() {
    // `cargo bench` passes `--bench`; there is nothing to filter.
    let split = std::env::var("SFCO_EDGE_BENCH_SPLIT").unwrap_or_else(|_| "r2r_val_seen".into());
    let limit: Option<usize> = std::env::var("SFCO_EDGE_BENCH_LIMIT")
        .ok()
        .and_then(|v| v.parse().ok());
    let (edge_bin, cloud_bin) = (sibling("sfco-edge"), sibling("sfco-cloud"));
    let dir = std::env::temp_dir().join(format!("sfco-edge-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let limit_args: Vec<String> = limit
        .map(|n| vec!["--limit".into(), n.to_string()])
        .unwrap_or_default();

    // 1. In-process, and 3. the same captioned.
    let in_process = |captions: bool| {
        let out = dir.join(format!("in-process-captions-{captions}"));
        eprintln!(
            "in-process: sfco-sim eval --split {split} --agent sfco --robots 1 --captions {captions}"
        );
        run(
            Command::new(sim())
                .args([
                    "eval", "--split", &split, "--agent", "sfco", "--robots", "1",
                ])
                .args(["--captions", &captions.to_string(), "--no-progress"])
                .args(&limit_args)
                .arg("--out")
                .arg(&out)
                .env("RUST_LOG", "warn"),
            "sfco-sim eval",
            Duration::from_secs(1800),
        );
        read_json(&out.join("summary.json"))
    };
    let a = in_process(false);
    let c = in_process(true);

    // 2. Three processes.
    let stats = make_stats(&dir);
    let hub = format!("tcp/127.0.0.1:{}", sfco_net::free_port().unwrap());
    let robot = format!("bench{}", std::process::id());
    let _cloud = Guard::new(
        Command::new(&cloud_bin)
            .args([
                "--replica",
                "bench-cloud",
                "--no-multicast",
                "--listen",
                &hub,
            ])
            .arg("--stats")
            .arg(&stats)
            .env("RUST_LOG", "warn")
            .stdout(Stdio::null())
            .spawn()
            .expect("sfco-cloud"),
    );
    let mut edge = Guard::new(
        Command::new(&edge_bin)
            .args(["--robot", &robot, "--no-fallback", "--no-multicast"])
            .args(["--connect", &hub, "--listen", "tcp/127.0.0.1:0"])
            .env("RUST_LOG", "warn")
            .stdout(Stdio::piped())
            .spawn()
            .expect("sfco-edge"),
    );
    let across = dir.join("across-processes");
    eprintln!("across processes: sfco-cloud, sfco-edge, sfco-sim serve --split {split}");
    run(
        Command::new(sim())
            .args([
                "serve",
                "--robot",
                &robot,
                "--split",
                &split,
                "--no-progress",
            ])
            .args(&limit_args)
            .args([
                "--no-multicast",
                "--connect",
                &hub,
                "--listen",
                "tcp/127.0.0.1:0",
            ])
            .arg("--out")
            .arg(&across)
            .env("RUST_LOG", "warn"),
        "sfco-sim serve",
        Duration::from_secs(3600),
    );
    let mut b = read_json(&across.join("summary.json"));
    // The edge's own exit line: its decision time, which serve cannot see.
    let edge_stats = terminate(&mut edge);
    for key in ["decide_us_p50", "decide_us_p99"] {
        b[format!("edge_{key}")] = edge_stats[key].clone();
    }
    for s in [&a, &b, &c] {
        assert_eq!(s["timed_out"], 0, "an edge stopped answering: {s}");
    }

    println!(
        "| edge | episodes | step p50 us | step p99 us | decide p50 us | decide p99 us | \
         input wait p50 us | input wait p99 us | sim-seen step p50 us | sim-seen step p99 us |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|");
    let mut json = serde_json::json!({ "split": split });
    for (name, key, s) in [
        ("in-process", "in_process", &a),
        ("own process", "own_process", &b),
        ("in-process, captions", "in_process_captions", &c),
    ] {
        let mut row = format!("| {name} | {} |", s["episodes"]);
        let mut picked = serde_json::json!({ "episodes": s["episodes"], "SR": s["SR"] });
        for f in FIGURES {
            let v = s[f]
                .as_f64()
                .unwrap_or_else(|| panic!("summary.json has no {f}: {s}"));
            row.push_str(&format!(" {v:.0} |"));
            picked[f] = s[f].clone();
        }
        println!("{row}");
        json[key] = picked;
    }
    // What the captions cost the edge, in this one run.
    let p99 = |s: &serde_json::Value| s["edge_step_us_p99"].as_f64().unwrap_or(f64::NAN);
    let ratio = p99(&c) / p99(&a);
    println!("edge step p99 with captions / without: {ratio:.2}");
    json["captions_step_p99_ratio"] = serde_json::json!(ratio);
    println!("{json}");
    std::fs::remove_dir_all(&dir).ok();
}
