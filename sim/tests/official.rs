//! Our metrics equal those of the official evaluators (re-implemented faithfully in
//! `scripts/official_eval.py`) on the results of the random agent.
//!
//! Needs `python3` with `networkx` (`pip install networkx`); fails, not skips, without.

use sfco_sim::agents::{run_baseline, AgentKind};
use sfco_sim::config::{DetectorConfig, EvalConfig, WorldConfig};
use sfco_sim::data::resolve_data_dir;
use sfco_sim::episodes::{load_split, SplitSpec};
use sfco_sim::eval::{score, write_outputs};
use sfco_sim::World;
use std::path::Path;
use std::process::Command;

fn require_python() {
    let out = Command::new("python3")
        .args(["-c", "import networkx"])
        .output();
    match out {
        Ok(o) if o.status.success() => {}
        Ok(o) => panic!(
            "python3 cannot import networkx ({}); install it with `pip install networkx`",
            String::from_utf8_lossy(&o.stderr).trim()
        ),
        Err(e) => panic!("python3 is needed to run the official evaluator: {e}"),
    }
}

fn compare(split: &str, file: &str, task: &str, limit: usize, seed: u64) {
    let data = resolve_data_dir(None).expect("data folder");
    let world = World::new(&data, WorldConfig::default());
    let mut episodes = load_split(&data, &SplitSpec::Named(split.into())).unwrap();
    episodes.truncate(limit);
    let cfg = EvalConfig {
        seed,
        ..EvalConfig::default()
    };
    let records = run_baseline(
        &world,
        &episodes,
        AgentKind::Random,
        &DetectorConfig::default(),
        &cfg,
        &|_| {},
    )
    .unwrap();
    let (scores, summary) = score(&world, &episodes, &records).unwrap();
    let out = std::env::temp_dir().join(format!("sfco-official-{split}-{}", std::process::id()));
    write_outputs(&out, &records, &scores, &summary, &Default::default()).unwrap();

    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scripts/official_eval.py");
    let output = Command::new("python3")
        .arg(&script)
        .args(["--task", task, "--results"])
        .arg(out.join("results.json"))
        .arg("--split-file")
        .arg(data.join(file))
        .arg("--data")
        .arg(&data)
        .output()
        .expect("python3 runs");
    assert!(
        output.status.success(),
        "official_eval.py failed: {}",
        String::from_utf8_lossy(&output.stderr)
    );
    let official: serde_json::Value = serde_json::from_slice(&output.stdout).unwrap();
    let ours: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(official["episodes"].as_u64(), Some(limit as u64));
    assert_eq!(ours["episodes"].as_u64(), Some(limit as u64));
    for key in ["TL", "NE", "OSR", "SR", "SPL"] {
        let (a, b) = (ours[key].as_f64().unwrap(), official[key].as_f64().unwrap());
        assert!(
            (a - b).abs() < 1e-6,
            "{split} {key}: ours {a}, official {b}"
        );
    }
    // Random is neither perfect nor null: the comparison is not vacuous.
    let sr = ours["SR"].as_f64().unwrap();
    assert!(sr > 0.0 && sr < 100.0 && ours["TL"].as_f64().unwrap() > 0.0);
    std::fs::remove_dir_all(&out).ok();
}

#[test]
fn r2r_random_agent_matches_the_official_evaluator() {
    require_python();
    compare("r2r_val_seen", "r2r/R2R_val_seen.json", "r2r", 300, 1);
}

#[test]
fn reverie_random_agent_matches_the_official_evaluator() {
    require_python();
    compare(
        "reverie_val_seen",
        "reverie/REVERIE_val_seen.json",
        "reverie",
        300,
        1,
    );
}
