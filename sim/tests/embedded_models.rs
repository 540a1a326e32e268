//! The learned files the build embeds (`config/first-move.json`, `config/pacing.json`,
//! `config/trigger.json`) are what their fit commands write now, run with their defaults
//! and the other embedded files in use: a change to the stack, the simulator or the data
//! that leaves one stale fails here (`config/stats.json` has its own test,
//! `embedded_stats.rs`). The fits form a chain: `fit-pacing` reads no learned file (the
//! progress trigger, the hand-set first move), `fit-trigger` reads the pacing prior only
//! (the hand-set first move), `fit-first-move` reads both. After a change, refit in that
//! order, rebuilding between them (the files are embedded with `include_str!`), and all
//! three pass.
//!
//! Every fit runs thousands of r2r_train episodes through the whole stack, minutes in a
//! debug build, so the tests are ignored by default. Run them in release:
//! `cargo test --release --workspace --test embedded_models -- --ignored`.

use sfco_edge::learned::LearnedFile;
use std::path::PathBuf;
use std::process::Command;

mod common;

/// Runs `sfco-sim CMD --out TMP` with the defaults, from the workspace (so that it reads
/// config/*.toml as `sfco-sim eval` does there), and returns the bytes it wrote.
fn fit(command: &str) -> Vec<u8> {
    let dir = std::env::temp_dir().join(format!("sfco-embedded-{command}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let out = dir.join("out.json");
    let workspace = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..");
    let run = Command::new(common::sim())
        .arg(command)
        .arg("--out")
        .arg(&out)
        .arg("--json")
        .current_dir(&workspace)
        .env("RUST_LOG", "warn")
        .output()
        .unwrap();
    assert!(run.status.success(), "sfco-sim {command}: {run:?}");
    let bytes = std::fs::read(&out).unwrap();
    std::fs::remove_dir_all(&dir).ok();
    bytes
}

/// Fails unless `sfco-sim CMD` writes the embedded file byte for byte.
fn check<T: LearnedFile>(command: &str, file: &str) {
    let written = fit(command);
    let embedded = T::EMBEDDED.as_bytes();
    assert!(
        written == embedded,
        "config/{file} ({} bytes) is not what `sfco-sim {command}` writes now ({} bytes): \
         remake it with `cargo run --release -p sfco-sim -- {command} --out config/{file}`, \
         rebuild, and run the other fits again until none changes",
        embedded.len(),
        written.len()
    );
}

#[test]
#[ignore = "minutes in a debug build: run in release with --ignored"]
fn the_embedded_first_move_model_is_what_fit_first_move_writes() {
    check::<sfco_edge::first_move::FirstMoveModel>("fit-first-move", "first-move.json");
}

#[test]
#[ignore = "minutes in a debug build: run in release with --ignored"]
fn the_embedded_pacing_prior_is_what_fit_pacing_writes() {
    check::<sfco_edge::pacing::PacingPrior>("fit-pacing", "pacing.json");
}

#[test]
#[ignore = "minutes in a debug build: run in release with --ignored"]
fn the_embedded_trigger_model_is_what_fit_trigger_writes() {
    check::<sfco_edge::trigger::TriggerModel>("fit-trigger", "trigger.json");
}
