//! Recording off costs nothing: an eval without recording flags makes no recorder (so no
//! sink is opened and nothing is logged), while the same run with `--rrd-dir` makes one
//! and writes the episodes' files. Its own test binary, so no other test's recorder is
//! counted.

use clap::Parser;
use sfco_record::Recorder;
use sfco_sim::cli::{run, Cli};

async fn eval(out: &std::path::Path, extra: &[&str]) {
    let mut args = vec![
        "sfco-sim",
        "eval",
        "--split",
        "r2r_val_seen",
        "--no-progress",
        "--agent",
        "sfco",
        "--limit",
        "2",
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    let cli = Cli::try_parse_from(args).expect("the flags parse");
    tokio::time::timeout(std::time::Duration::from_secs(120), run(cli))
        .await
        .expect("the run finishes in time")
        .expect("the run succeeds");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn an_eval_without_recording_flags_makes_no_recorder() {
    let base = std::env::temp_dir().join(format!("sfco-rec-off-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&base);
    let before = Recorder::made();
    eval(&base.join("off"), &[]).await;
    assert_eq!(
        Recorder::made(),
        before,
        "a run without flags made a recorder"
    );
    let files = |dir: &std::path::Path| {
        std::fs::read_dir(dir)
            .map(|d| {
                d.filter_map(Result::ok)
                    .map(|e| e.path())
                    .collect::<Vec<_>>()
            })
            .unwrap_or_default()
    };
    assert!(files(&base.join("off"))
        .iter()
        .all(|p| p.extension().is_none_or(|e| e != "rrd")));

    // The same run recording: one recorder, one file per episode.
    let rrd = base.join("rrd");
    eval(&base.join("on"), &["--rrd-dir", rrd.to_str().unwrap()]).await;
    assert_eq!(Recorder::made(), before + 1);
    assert_eq!(files(&rrd).len(), 2, "{:?}", files(&rrd));
    let _ = std::fs::remove_dir_all(&base);
}
