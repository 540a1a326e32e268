//! `sfco-sim eval --sweep/--ablate` end to end on real data: a small run writes every
//! setting's outputs, the report with a row per setting and a non-empty plot.

use clap::Parser;
use sfco_sim::cli::{run, Cli};
use std::path::PathBuf;

/// Every field of a setting's `summary.json` (embedded cloud).
const SUMMARY_KEYS: [&str; 70] = [
    "AUROC_off_route",
    "off_route_steps",
    "trace_steps",
    // eval::Summary
    "episodes",
    "TL",
    "NE",
    "OSR",
    "SR",
    "SPL",
    "planner_calls",
    "fallbacks",
    "L_Tok",
    "V_Tok",
    "U_Tok",
    "L_Time",
    "V_Time",
    "T_Time",
    "steps",
    // the run
    "split",
    "task",
    "agent",
    "seed",
    "instructions",
    // the full stack's figures
    "run_wall_s",
    "episodes_per_s",
    "timed_out",
    "invalid_actions",
    "line_of_sight",
    "provenance",
    "edge_step_us_p50",
    "edge_step_us_p99",
    "edge_step_us_p99_idle",
    "edge_step_us_p99_in_flight",
    "edge_steps_in_flight",
    "edge_decide_us_p50",
    "edge_decide_us_p99",
    "edge_input_wait_us_p50",
    "edge_input_wait_us_p99",
    "trigger_rtt_ms_p50",
    "trigger_rtt_ms_p99",
    "rejected_detections_per_episode",
    "rejected_candidates",
    "stale_replies",
    "moves",
    "cloud",
    "edge_step_samples",
    "trigger_rtt_samples",
    // the setting
    "setting",
    "sim_action_rtt_us_p50",
    "sim_action_rtt_us_p99",
    "tau",
    "bound",
    "no_chain",
    "no_object_skill",
    "memory",
    "object_goal",
    "pacing",
    "pacing_prior",
    "clutter",
    "first_move",
    "free",
    "robots",
    "planner_calls_per_episode",
    "planner",
    "wall_s",
    "build",
    "world",
    "trigger",
    "captions",
    "detector",
];

fn out_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("sfco-sweep-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

fn cli(args: &[&str]) -> Cli {
    let mut all = vec![
        "sfco-sim",
        "eval",
        "--split",
        "r2r_val_seen",
        "--no-progress",
    ];
    all.extend_from_slice(args);
    Cli::try_parse_from(all).expect("the flags parse")
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn a_small_sweep_writes_every_setting_the_report_and_the_plot() {
    let out = out_dir("small");
    let o = out.to_str().unwrap();
    let args = [
        "--limit", "3", "--agent", "sfco", "--robots", "2", "--tau", "0.85", "--sweep", "1.0,0.6",
        "--ablate", "chain", "--out", o,
    ];
    tokio::time::timeout(std::time::Duration::from_secs(120), run(cli(&args)))
        .await
        .expect("the sweep finishes in time")
        .expect("the sweep runs");

    // tau-0.85 is added as the ablation's reference.
    for setting in ["tau-1.0", "tau-0.6", "tau-0.85", "no-chain"] {
        let dir = out.join(setting);
        let summary: serde_json::Value =
            serde_json::from_slice(&std::fs::read(dir.join("summary.json")).unwrap()).unwrap();
        assert_eq!(summary["episodes"], 3, "{setting}");
        assert_eq!(summary["setting"], setting);
        for key in [
            "edge_step_us_p50",
            "edge_step_us_p99",
            "edge_input_wait_us_p50",
            "edge_input_wait_us_p99",
            "trigger_rtt_ms_p50",
            "trigger_rtt_ms_p99",
            "episodes_per_s",
            "planner_calls_per_episode",
            "U_Tok",
            "SR",
        ] {
            assert!(summary[key].is_number(), "{setting}: {key} missing");
        }
        // Exactly the fields summary.json had when sweep handed report a map of string
        // keys: the summary's, then the run's, the setting's and the figures.
        let keys: Vec<&str> = summary
            .as_object()
            .unwrap()
            .keys()
            .map(String::as_str)
            .collect();
        let mut want = SUMMARY_KEYS.to_vec();
        want.sort_unstable();
        let mut got = keys.clone();
        got.sort_unstable();
        assert_eq!(got, want, "{setting}: summary.json fields");
        assert!(dir.join("results.json").exists() && dir.join("episodes.jsonl").exists());
        let lines = std::fs::read_to_string(dir.join("episodes.jsonl")).unwrap();
        assert_eq!(lines.lines().count(), 3);
    }
    let summary = |s: &str| -> serde_json::Value {
        serde_json::from_slice(&std::fs::read(out.join(s).join("summary.json")).unwrap()).unwrap()
    };
    let (full, low, nc) = (summary("tau-1.0"), summary("tau-0.6"), summary("no-chain"));
    assert_eq!(full["tau"], 1.0);
    assert_eq!(low["tau"], 0.6);
    assert_eq!(nc["tau"], 0.85);
    assert_eq!(nc["no_chain"], true);
    assert_eq!(full["no_chain"], false);
    // tau 1.0 calls the planner at least as often as tau 0.6, over the same episodes.
    assert!(
        full["planner_calls"].as_f64().unwrap() >= low["planner_calls"].as_f64().unwrap(),
        "{full} vs {low}"
    );
    assert!(full["planner_calls"].as_f64().unwrap() > 1.0);

    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    for row in [
        "`tau-1.0`",
        "`tau-0.6`",
        "`tau-0.85`",
        "`no-chain`",
        "| SFCo-Nav-0.6 |",
    ] {
        assert!(report.contains(row), "{row} missing from\n{report}");
    }
    assert!(report.contains("Table III") && report.contains("Table IV"));
    let svg = std::fs::read_to_string(out.join("tradeoff.svg")).unwrap();
    assert!(svg.len() > 1000 && svg.contains("</svg>") && svg.contains("tau 0.6"));
    let _ = std::fs::remove_dir_all(&out);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sweep_and_ablate_need_the_sfco_agent_and_valid_lists() {
    let out = out_dir("bad");
    let o = out.to_str().unwrap();
    let err = run(cli(&[
        "--limit", "1", "--agent", "shortest", "--sweep", "1.0", "--out", o,
    ]))
    .await
    .unwrap_err();
    assert!(err.to_string().contains("--agent sfco"), "{err}");
    let err = run(cli(&[
        "--limit", "1", "--agent", "sfco", "--ablate", "chian", "--out", o,
    ]))
    .await
    .unwrap_err();
    assert!(err.to_string().contains("unknown ablation"), "{err}");
    assert!(!out.join("report.md").exists());
}
