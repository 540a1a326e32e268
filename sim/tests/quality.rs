//! Navigation quality does not regress: the whole stack (simulated robots, sfco-edge and
//! sfco-cloud over Zenoh, offline planner) on the first 300 episodes of each val-seen
//! split, with the navigator's parts switched off one at a time (`--ablate`).
//!
//! Floors sit a few points under what these episodes measure (R2R SR 34.7: 28.3 without
//! pacing, 30.3 without the first-move clutter, 31.0 without memory; REVERIE SR 28.0
//! with the default config); the runs are deterministic, so a drop below a floor is
//! a change in behaviour, not noise. Full-split figures: README, "Benchmark".

use clap::Parser;
use sfco_sim::cli::{run, Cli};
use std::path::{Path, PathBuf};

fn out_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("sfco-quality-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

fn sr(out: &Path, setting: &str) -> f64 {
    let s: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join(setting).join("summary.json")).unwrap())
            .unwrap();
    assert_eq!(s["episodes"], 300, "{setting}");
    s["SR"].as_f64().unwrap()
}

async fn ablate(split: &str) -> PathBuf {
    let out = out_dir(split);
    let args = [
        "sfco-sim",
        "eval",
        "--split",
        split,
        "--no-progress",
        "--agent",
        "sfco",
        "--limit",
        "300",
        "--ablate",
        "memory,object-goal,pacing,clutter",
        "--out",
        out.to_str().unwrap(),
    ];
    let cli = Cli::try_parse_from(args).expect("the flags parse");
    tokio::time::timeout(std::time::Duration::from_secs(600), run(cli))
        .await
        .expect("the runs finish in time")
        .expect("the runs succeed");
    out
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn r2r_pacing_clutter_and_memory_pay_and_sr_holds() {
    let out = ablate("r2r_val_seen").await;
    let full = sr(&out, "tau-0.85");
    let (no_memory, no_og) = (sr(&out, "no-memory"), sr(&out, "no-object-goal"));
    let (no_pacing, no_clutter) = (sr(&out, "no-pacing"), sr(&out, "no-clutter"));
    assert!(full >= 32.0, "R2R SR {full} fell below 32");
    assert!(full > no_pacing + 3.0, "pacing: {full} vs {no_pacing}");
    assert!(
        full > no_clutter + 2.0,
        "first-move clutter: {full} vs {no_clutter}"
    );
    assert!(full > no_memory + 2.0, "memory: {full} vs {no_memory}");
    // The object-goal preset does not touch route tasks.
    assert_eq!(full, no_og);
    let _ = std::fs::remove_dir_all(&out);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn reverie_object_goal_search_pays_and_sr_holds() {
    let out = ablate("reverie_val_seen").await;
    let (full, no_memory, no_og) = (
        sr(&out, "tau-0.85"),
        sr(&out, "no-memory"),
        sr(&out, "no-object-goal"),
    );
    assert!(full >= 24.0, "REVERIE SR {full} fell below 24");
    assert!(full > no_memory + 6.0, "memory: {full} vs {no_memory}");
    assert!(full > no_og + 10.0, "object-goal preset: {full} vs {no_og}");
    // Pacing and the first-move clutter are off in the object-goal preset.
    assert_eq!(full, sr(&out, "no-pacing"));
    assert_eq!(full, sr(&out, "no-clutter"));
    let _ = std::fs::remove_dir_all(&out);
}
