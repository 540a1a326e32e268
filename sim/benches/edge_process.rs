//! The edge step, in-process and across processes, in one run.
//!
//! 1. In-process: `sfco-sim eval --agent sfco --robots 1` over the split (simulator, edge
//!    and cloud in one process, over Zenoh on loopback; one robot, as in 2).
//! 2. Across processes: `sfco-cloud`, `sfco-edge` and `sfco-sim serve` as three
//!    processes, the simulator publishing each step's detections and candidates to the
//!    edge over Zenoh loopback (multicast scouting off), one episode after another.
//!
//! Both runs report the edge step as the edge measured it (the step's last input in ->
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

use anyhow::{anyhow, bail, Context, Result};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

fn sibling(name: &str) -> Result<PathBuf> {
    let path = Path::new(env!("CARGO_BIN_EXE_sfco-sim")).with_file_name(name);
    if !path.exists() {
        bail!(
            "{} is missing: build the binaries first (cargo build --release --workspace --bins)",
            path.display()
        );
    }
    Ok(path)
}

fn free_port() -> Result<u16> {
    Ok(std::net::TcpListener::bind("127.0.0.1:0")?
        .local_addr()?
        .port())
}

/// Kills the process when the bench ends, whatever happens.
struct Guard(Child);

impl Drop for Guard {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn run(cmd: &mut Command, what: &str, timeout: Duration) -> Result<()> {
    let mut child = cmd
        .stdout(Stdio::null())
        .spawn()
        .with_context(|| what.to_owned())?;
    let deadline = Instant::now() + timeout;
    loop {
        if let Some(status) = child.try_wait()? {
            if !status.success() {
                bail!("{what} failed: {status}");
            }
            return Ok(());
        }
        if Instant::now() > deadline {
            let _ = child.kill();
            bail!("{what} did not finish in {timeout:?}");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// SIGTERM, then the JSON line the process prints on a graceful exit.
fn exit_line(child: &mut Child) -> Result<serde_json::Value> {
    let ok = Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()?;
    if !ok.success() {
        bail!("kill -TERM {} failed", child.id());
    }
    let deadline = Instant::now() + Duration::from_secs(20);
    while child.try_wait()?.is_none() {
        if Instant::now() > deadline {
            bail!("the process did not exit after SIGTERM");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let mut out = String::new();
    if let Some(mut stdout) = child.stdout.take() {
        std::io::Read::read_to_string(&mut stdout, &mut out)?;
    }
    let line = out.lines().last().unwrap_or_default();
    serde_json::from_str(line).with_context(|| format!("not a JSON line: {line:?}"))
}

fn summary(dir: &Path) -> Result<serde_json::Value> {
    let path = dir.join("summary.json");
    let text = std::fs::read_to_string(&path).with_context(|| path.display().to_string())?;
    Ok(serde_json::from_str(&text)?)
}

fn figure(s: &serde_json::Value, key: &str) -> Result<f64> {
    s[key]
        .as_f64()
        .ok_or_else(|| anyhow!("summary.json has no {key}: {s}"))
}

fn main() -> Result<()> {
    // `cargo bench` passes `--bench`; there is nothing to filter.
    let split = std::env::var("SFCO_EDGE_BENCH_SPLIT").unwrap_or_else(|_| "r2r_val_seen".into());
    let limit: Option<usize> = std::env::var("SFCO_EDGE_BENCH_LIMIT")
        .ok()
        .and_then(|v| v.parse().ok());
    let sim = PathBuf::from(env!("CARGO_BIN_EXE_sfco-sim"));
    let (edge_bin, cloud_bin) = (sibling("sfco-edge")?, sibling("sfco-cloud")?);
    let dir = std::env::temp_dir().join(format!("sfco-edge-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    let limit_args: Vec<String> = limit
        .map(|n| vec!["--limit".into(), n.to_string()])
        .unwrap_or_default();

    // 1. In-process.
    let inproc = dir.join("in-process");
    eprintln!("in-process: sfco-sim eval --split {split} --agent sfco --robots 1");
    run(
        Command::new(&sim)
            .args([
                "eval", "--split", &split, "--agent", "sfco", "--robots", "1",
            ])
            .arg("--no-progress")
            .args(&limit_args)
            .arg("--out")
            .arg(&inproc)
            .env("RUST_LOG", "warn"),
        "sfco-sim eval",
        Duration::from_secs(1800),
    )?;
    let a = summary(&inproc)?;

    // 2. Three processes.
    let stats = dir.join("planner-stats.json");
    run(
        Command::new(&sim)
            .args(["stats", "--out"])
            .arg(&stats)
            .env("RUST_LOG", "warn"),
        "sfco-sim stats",
        Duration::from_secs(300),
    )?;
    let hub = format!("tcp/127.0.0.1:{}", free_port()?);
    let robot = format!("bench{}", std::process::id());
    let _cloud = Guard(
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
            .context("sfco-cloud")?,
    );
    let mut edge = Guard(
        Command::new(&edge_bin)
            .args(["--robot", &robot, "--no-fallback", "--no-multicast"])
            .args(["--connect", &hub, "--listen", "tcp/127.0.0.1:0"])
            .env("RUST_LOG", "warn")
            .stdout(Stdio::piped())
            .spawn()
            .context("sfco-edge")?,
    );
    let across = dir.join("across-processes");
    eprintln!("across processes: sfco-cloud, sfco-edge, sfco-sim serve --split {split}");
    run(
        Command::new(&sim)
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
    )?;
    let mut b = summary(&across)?;
    // The edge's own exit line: its decision time, which serve cannot see.
    let edge_stats = exit_line(&mut edge.0)?;
    for key in ["decide_us_p50", "decide_us_p99"] {
        b[format!("edge_{key}")] = edge_stats[key].clone();
    }
    if figure(&b, "timed_out")? > 0.0 || figure(&a, "timed_out")? > 0.0 {
        bail!("an edge stopped answering: in-process {a}, across {b}");
    }

    let row = |name: &str, s: &serde_json::Value| -> Result<String> {
        let mut line = format!(
            "| {name} | {} | {:.0} | {:.0} | {:.0} | {:.0} | {:.0} | {:.0} |",
            s["episodes"],
            figure(s, "edge_step_us_p50")?,
            figure(s, "edge_step_us_p99")?,
            figure(s, "edge_decide_us_p50")?,
            figure(s, "edge_decide_us_p99")?,
            figure(s, "edge_input_wait_us_p50")?,
            figure(s, "edge_input_wait_us_p99")?,
        );
        line.push_str(&format!(
            " {:.0} | {:.0} |",
            figure(s, "sim_action_rtt_us_p50")?,
            figure(s, "sim_action_rtt_us_p99")?
        ));
        Ok(line)
    };
    println!(
        "| edge | episodes | step p50 us | step p99 us | decide p50 us | decide p99 us | \
         input wait p50 us | input wait p99 us | sim-seen step p50 us | sim-seen step p99 us |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|");
    println!("{}", row("in-process", &a)?);
    println!("{}", row("own process", &b)?);
    let pick = |s: &serde_json::Value| {
        serde_json::json!({
            "episodes": s["episodes"],
            "edge_step_us_p50": s["edge_step_us_p50"],
            "edge_step_us_p99": s["edge_step_us_p99"],
            "edge_decide_us_p50": s["edge_decide_us_p50"],
            "edge_decide_us_p99": s["edge_decide_us_p99"],
            "edge_input_wait_us_p50": s["edge_input_wait_us_p50"],
            "edge_input_wait_us_p99": s["edge_input_wait_us_p99"],
            "sim_action_rtt_us_p50": s["sim_action_rtt_us_p50"],
            "sim_action_rtt_us_p99": s["sim_action_rtt_us_p99"],
            "SR": s["SR"],
        })
    };
    println!(
        "{}",
        serde_json::json!({"split": split, "in_process": pick(&a), "own_process": pick(&b)})
    );
    std::fs::remove_dir_all(&dir).ok();
    Ok(())
}
