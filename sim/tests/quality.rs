//! Navigation quality does not regress: the whole stack (simulated robots, sfco-edge and
//! sfco-cloud over Zenoh, offline planner, default config) on held-back episodes.
//!
//! - R2R: episodes 5,000-5,999 of `r2r_train`. That slice is never used for tuning
//!   (tuning uses the first 3,000 train episodes; val-seen is for reporting), so a floor
//!   here holds the navigator to what it does on paths it was not fitted to.
//! - REVERIE: there is no REVERIE training split in the data, so the floor guards the
//!   whole val-seen split, 3 points under what it measures.
//!
//! The runs are deterministic, so a drop below a floor is a change in behaviour, not
//! noise. The floors check the level, not which mechanism reaches it.

use clap::Parser;
use sfco_sim::cli::{run, Cli};
use std::path::{Path, PathBuf};

fn out_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("sfco-quality-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

fn summary(out: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(out.join("summary.json")).unwrap()).unwrap()
}

async fn eval(split: &str, slice: &[&str]) -> serde_json::Value {
    // Each test's own folder: two tests of one split run at once.
    let out = out_dir(&format!("{split}{}", slice.join("-")));
    let mut args = vec![
        "sfco-sim",
        "eval",
        "--split",
        split,
        "--no-progress",
        "--agent",
        "sfco",
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend_from_slice(slice);
    let cli = Cli::try_parse_from(args).expect("the flags parse");
    tokio::time::timeout(std::time::Duration::from_secs(600), run(cli))
        .await
        .expect("the run finishes in time")
        .expect("the run succeeds");
    let s = summary(&out);
    let _ = std::fs::remove_dir_all(&out);
    s
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn r2r_sr_holds_on_a_train_slice_never_tuned_on() {
    let s = eval("r2r_train", &["--skip", "5000", "--limit", "1000"]).await;
    assert_eq!(s["episodes"], 1000);
    let (sr, spl) = (s["SR"].as_f64().unwrap(), s["SPL"].as_f64().unwrap());
    assert!(
        sr >= SR_FLOOR_R2R_TRAIN,
        "R2R train 5000-5999: SR {sr} under {SR_FLOOR_R2R_TRAIN}"
    );
    assert!(
        spl >= SPL_FLOOR_R2R_TRAIN,
        "R2R train 5000-5999: SPL {spl} under {SPL_FLOOR_R2R_TRAIN}"
    );
}

/// The same slice on the realistic robot (`--robot realistic`: Nav2's tolerances, aborted
/// moves, drifting odometry, a perception stream, fresh waypoint ids), through the edge's
/// closed loop: no episode stalls, every abort is handled, and SR holds.
#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn r2r_sr_holds_on_the_realistic_robot() {
    let s = eval(
        "r2r_train",
        &["--skip", "5000", "--limit", "1000", "--robot", "realistic"],
    )
    .await;
    assert_eq!(s["episodes"], 1000);
    assert_eq!(s["timed_out"], 0, "no episode stalls");
    let m = &s["moves"];
    let handled = m["retried"].as_u64().unwrap() + m["rechosen"].as_u64().unwrap();
    let failed = m["aborted"].as_u64().unwrap() + m["timed_out"].as_u64().unwrap();
    assert!(failed > 0, "the realistic robot aborts some moves: {m}");
    assert_eq!(
        handled, failed,
        "every failed move is retried or re-chosen: {m}"
    );
    let sr = s["SR"].as_f64().unwrap();
    assert!(
        sr >= SR_FLOOR_R2R_TRAIN_REALISTIC,
        "R2R train 5000-5999, realistic robot: SR {sr} under {SR_FLOOR_R2R_TRAIN_REALISTIC}"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn reverie_sr_holds_on_val_seen() {
    let s = eval("reverie_val_seen", &[]).await;
    assert_eq!(s["episodes"], 1423);
    let sr = s["SR"].as_f64().unwrap();
    assert!(
        sr >= SR_FLOOR_REVERIE,
        "REVERIE val-seen: SR {sr} under {SR_FLOOR_REVERIE}"
    );
}

/// 3 points under what these episodes measure with the default config (the figures are
/// in the README, "Testing").
const SR_FLOOR_R2R_TRAIN: f64 = 27.5;
const SPL_FLOOR_R2R_TRAIN: f64 = 24.8;
const SR_FLOOR_REVERIE: f64 = 18.7;
const SR_FLOOR_R2R_TRAIN_REALISTIC: f64 = 25.8;
