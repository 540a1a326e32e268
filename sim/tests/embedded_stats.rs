//! The statistics the build embeds (`config/stats.json`, what `sfco-cloud` and
//! `sfco-edge` plan with unless given `--stats FILE`) are what `sfco-sim stats` writes now:
//! a change to the statistics or to the data that leaves the file stale fails here.
//! Remake it with `cargo run -p sfco-sim -- stats --out config/stats.json`.

mod common;

#[test]
fn the_embedded_statistics_are_what_sfco_sim_stats_writes() {
    let dir = std::env::temp_dir().join(format!("sfco-embedded-stats-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let written = std::fs::read(common::make_stats(&dir)).unwrap();
    let embedded = sfco_planner::stats::EMBEDDED_JSON.as_bytes();
    assert!(
        written == embedded,
        "config/stats.json ({} bytes) is not what `sfco-sim stats` writes now ({} bytes): \
         remake it with `cargo run -p sfco-sim -- stats --out config/stats.json`",
        embedded.len(),
        written.len()
    );
    std::fs::remove_dir_all(&dir).ok();
}
