//! Behaviour is pinned: the whole stack (simulated robots, sfco-edge and sfco-cloud over
//! Zenoh, offline planner, default config) on the first 50 episodes of each val-seen
//! split must reproduce `golden/trajectories.txt` line for line, and on the realistic
//! robot (`--robot realistic`: its noise is seeded, and the edge's closed loop decides on
//! stamps, not on arrival times) `golden/realistic.txt`.
//!
//! Each line is one episode: instruction id, moves, planner calls, fallbacks, L-Tok,
//! success, and a digest of the trajectory (viewpoints and headings). A refactor that
//! changes no behaviour leaves the file alone. A change that means to alter behaviour
//! regenerates it, visibly, in its own commit:
//!
//! ```sh
//! SFCO_UPDATE_GOLDEN=1 cargo test -p sfco-sim --test golden
//! ```

use clap::Parser;
use serde_json::Value;
use sfco_sim::cli::{run, Cli};
use sha2::{Digest, Sha256};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

const EPISODES: usize = 50;
const SPLITS: [&str; 2] = ["r2r_val_seen", "reverie_val_seen"];

fn golden_path(file: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/golden")
        .join(file)
}

async fn eval(split: &str, extra: &[&str]) -> PathBuf {
    let tag = extra.join("-");
    let out = std::env::temp_dir().join(format!("sfco-golden-{split}{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let limit = EPISODES.to_string();
    let mut args = vec![
        "sfco-sim",
        "eval",
        "--split",
        split,
        "--no-progress",
        "--agent",
        "sfco",
        "--limit",
        &limit,
        "--out",
        out.to_str().expect("utf-8 temp dir"),
    ];
    args.extend_from_slice(extra);
    let cli = Cli::try_parse_from(args).expect("the flags parse");
    tokio::time::timeout(std::time::Duration::from_secs(300), run(cli))
        .await
        .expect("the run finishes in time")
        .expect("the run succeeds");
    out
}

/// One line per episode of `episodes.jsonl`.
fn digest_lines(split: &str, out: &Path) -> Vec<String> {
    let text = std::fs::read_to_string(out.join("episodes.jsonl")).expect("episodes.jsonl");
    text.lines()
        .map(|line| {
            let v: Value = serde_json::from_str(line).expect("a JSON line");
            let rec = &v["record"];
            let mut traj = String::new();
            for step in rec["trajectory"].as_array().expect("a trajectory") {
                let vp = step[0].as_str().expect("a viewpoint");
                let heading = step[1].as_f64().expect("a heading");
                let _ = write!(traj, "{vp}:{heading:.6};");
            }
            let hash = Sha256::digest(traj.as_bytes());
            let hex: String = hash.iter().take(8).map(|b| format!("{b:02x}")).collect();
            format!(
                "{split} {} steps={} calls={} fallbacks={} l_tok={} success={} traj={hex}",
                rec["instr_id"].as_str().expect("an id"),
                rec["steps"],
                rec["planner_calls"],
                rec["fallbacks"],
                rec["l_tok"],
                v["success"],
            )
        })
        .collect()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn trajectories_match_the_golden_file() {
    check("trajectories.txt", &[]).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn the_realistic_robots_trajectories_match_their_golden_file() {
    check("realistic.txt", &["--robot", "realistic"]).await;
}

/// Runs both splits with `extra` flags and compares with (or, with `SFCO_UPDATE_GOLDEN`,
/// writes) `golden/FILE`.
async fn check(file: &str, extra: &[&str]) {
    let mut lines = Vec::new();
    for split in SPLITS {
        let out = eval(split, extra).await;
        let got = digest_lines(split, &out);
        assert_eq!(got.len(), EPISODES, "{split}: episodes in the run");
        lines.extend(got);
        let _ = std::fs::remove_dir_all(&out);
    }
    let text = lines.join("\n") + "\n";
    let path = golden_path(file);
    if std::env::var_os("SFCO_UPDATE_GOLDEN").is_some() {
        std::fs::create_dir_all(path.parent().expect("a parent")).expect("golden dir");
        std::fs::write(&path, &text).expect("write the golden file");
        return;
    }
    let want = std::fs::read_to_string(&path).unwrap_or_else(|e| {
        panic!(
            "{}: {e}; make it with SFCO_UPDATE_GOLDEN=1 cargo test -p sfco-sim --test golden",
            path.display()
        )
    });
    let diff: Vec<String> = want
        .lines()
        .zip(text.lines())
        .filter(|(w, g)| w != g)
        .take(10)
        .map(|(w, g)| format!("- {w}\n+ {g}"))
        .collect();
    assert!(
        diff.is_empty() && want.lines().count() == text.lines().count(),
        "the trajectories changed ({} lines now, {} in the golden file); first differences:\n{}",
        text.lines().count(),
        want.lines().count(),
        diff.join("\n")
    );
}
