//! The deployment shape: `sfco-cloud`, `sfco-edge` and `sfco-sim serve` as three separate
//! processes talking over Zenoh on loopback (multicast scouting off).
//!
//! `cargo test --workspace` builds all three binaries before running tests; this test
//! finds `sfco-edge` and `sfco-cloud` next to `sfco-sim`.

use sfco_edge::learned::LearnedFile;
use std::process::{Command, Stdio};
use std::time::Duration;

mod common;

use common::{make_stats, sibling, terminate, wait_with_timeout, Guard};

#[test]
fn cloud_edge_and_simulator_as_three_processes() {
    let port = sfco_net::free_port().unwrap();
    let hub = format!("tcp/127.0.0.1:{port}");
    let common = ["--no-multicast", "--listen"];
    let robot = format!("proc{}", std::process::id());
    let dir = std::env::temp_dir().join(format!("sfco-proc-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let stats = make_stats(&dir);

    let mut cloud = Guard(Some(
        Command::new(sibling("sfco-cloud"))
            .args([
                "--replica",
                "proc-cloud",
                "--no-multicast",
                "--listen",
                &hub,
            ])
            .arg("--stats")
            .arg(&stats)
            .env("RUST_LOG", "warn")
            .stdout(Stdio::piped())
            .spawn()
            .unwrap(),
    ));
    let mut edge = Guard(Some(
        Command::new(sibling("sfco-edge"))
            .args(["--robot", &robot, "--no-fallback", "--connect", &hub])
            .args(common)
            .arg("tcp/127.0.0.1:0")
            .env("RUST_LOG", "warn")
            .stdout(Stdio::piped())
            .spawn()
            .unwrap(),
    ));
    let episode = "5593_0";
    let mut sim = Guard(Some(
        Command::new(env!("CARGO_BIN_EXE_sfco-sim"))
            .args(["serve", "--robot", &robot, "--split", "r2r_val_seen"])
            .args(["--episode", episode, "--connect", &hub])
            .args(common)
            .arg("tcp/127.0.0.1:0")
            .arg("--out")
            .arg(&dir)
            .env("RUST_LOG", "warn")
            .stdout(Stdio::null())
            .spawn()
            .unwrap(),
    ));
    let status = wait_with_timeout(sim.0.as_mut().unwrap(), Duration::from_secs(120));
    sim.0 = None;
    assert!(status.success(), "sfco-sim serve failed: {status:?}");

    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["episodes"], 1);
    let line = std::fs::read_to_string(dir.join("episodes.jsonl")).unwrap();
    let ep: serde_json::Value = serde_json::from_str(line.lines().next().unwrap()).unwrap();
    assert_eq!(ep["instr_id"], episode);
    let record = &ep["record"];
    let calls = record["planner_calls"].as_u64().expect("planner_calls");
    assert!(calls >= 1, "{ep}");
    assert_eq!(record["fallbacks"], 0, "the external cloud answered: {ep}");
    assert!(
        record["trajectory"].as_array().unwrap().len() >= 2,
        "the robot moved"
    );

    let edge_stats = terminate(&mut edge);
    assert_eq!(edge_stats["episodes"], 1, "{edge_stats}");
    assert_eq!(edge_stats["bad_messages"], 0);
    let cloud_stats = terminate(&mut cloud);
    assert_eq!(cloud_stats["served"].as_u64(), Some(calls), "{cloud_stats}");
    assert_eq!(cloud_stats["errors"], 0);
    std::fs::remove_dir_all(&dir).ok();
}

/// A robot with no cloud and no benchmark data: only the statistics file. The edge runs
/// in an empty folder with `SFCO_DATA` pointing nowhere, plans every request with its
/// local fallback, and drives the episode to the end.
#[test]
fn edge_falls_back_with_only_the_statistics_file() {
    let port = sfco_net::free_port().unwrap();
    let hub = format!("tcp/127.0.0.1:{port}");
    let robot = format!("lone{}", std::process::id());
    let dir = std::env::temp_dir().join(format!("sfco-lone-{}", std::process::id()));
    let robot_dir = dir.join("robot");
    std::fs::create_dir_all(&robot_dir).unwrap();
    let stats = robot_dir.join("planner-stats.json");
    std::fs::rename(make_stats(&dir), &stats).unwrap();

    // Without the file the edge refuses to start, naming the command that makes it.
    let missing = Command::new(sibling("sfco-edge"))
        .args(["--robot", &robot, "--no-multicast", "--stats", "nope.json"])
        .current_dir(&robot_dir)
        .env("SFCO_DATA", "/nonexistent")
        .env("RUST_LOG", "warn")
        .output()
        .unwrap();
    assert!(!missing.status.success());
    let err = String::from_utf8_lossy(&missing.stderr);
    assert!(err.contains("sfco-sim stats"), "{err}");

    let mut edge = Guard(Some(
        Command::new(sibling("sfco-edge"))
            .args(["--robot", &robot, "--no-multicast", "--listen", &hub])
            .args(["--plan-timeout-ms", "200", "--stats", "planner-stats.json"])
            .current_dir(&robot_dir)
            .env("SFCO_DATA", "/nonexistent")
            .env("RUST_LOG", "warn")
            .stdout(Stdio::piped())
            .spawn()
            .unwrap(),
    ));
    let episode = "5593_0";
    let out = dir.join("run");
    let mut sim = Guard(Some(
        Command::new(env!("CARGO_BIN_EXE_sfco-sim"))
            .args(["serve", "--robot", &robot, "--split", "r2r_val_seen"])
            .args(["--episode", episode, "--connect", &hub, "--no-multicast"])
            .args(["--listen", "tcp/127.0.0.1:0", "--out"])
            .arg(&out)
            .env("RUST_LOG", "warn")
            .stdout(Stdio::null())
            .spawn()
            .unwrap(),
    ));
    let status = wait_with_timeout(sim.0.as_mut().unwrap(), Duration::from_secs(120));
    sim.0 = None;
    assert!(status.success(), "sfco-sim serve failed: {status:?}");
    let line = std::fs::read_to_string(out.join("episodes.jsonl")).unwrap();
    let ep: serde_json::Value = serde_json::from_str(line.lines().next().unwrap()).unwrap();
    let record = &ep["record"];
    let fallbacks = record["fallbacks"].as_u64().expect("fallbacks");
    assert!(fallbacks >= 1, "every plan came from the fallback: {ep}");
    assert_eq!(record["planner_calls"].as_u64(), Some(fallbacks), "{ep}");
    assert!(
        record["trajectory"].as_array().unwrap().len() >= 2,
        "the robot moved on fallback plans: {ep}"
    );

    // A stretch of the split, one episode after another, to the same edge.
    let stretch = dir.join("stretch");
    let status = Command::new(env!("CARGO_BIN_EXE_sfco-sim"))
        .args(["serve", "--robot", &robot, "--split", "r2r_val_seen"])
        .args(["--skip", "3", "--limit", "3", "--no-progress"])
        .args([
            "--connect",
            &hub,
            "--no-multicast",
            "--listen",
            "tcp/127.0.0.1:0",
        ])
        .arg("--out")
        .arg(&stretch)
        .env("RUST_LOG", "warn")
        .stdout(Stdio::null())
        .status()
        .unwrap();
    assert!(
        status.success(),
        "sfco-sim serve --limit 3 failed: {status:?}"
    );
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(stretch.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["episodes"], 3, "{summary}");
    assert_eq!(summary["timed_out"], 0, "{summary}");
    for key in ["edge_step_us_p99", "sim_action_rtt_us_p99"] {
        assert!(summary[key].as_f64().unwrap() > 0.0, "{key}: {summary}");
    }
    let ids: Vec<String> = std::fs::read_to_string(stretch.join("episodes.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap()["instr_id"].to_string())
        .collect();
    assert_eq!(ids.len(), 3);
    assert!(!ids.iter().any(|id| id.contains(episode)), "{ids:?}");

    // --episode and a stretch are one or the other.
    let both = Command::new(env!("CARGO_BIN_EXE_sfco-sim"))
        .args(["serve", "--robot", &robot, "--split", "r2r_val_seen"])
        .args(["--episode", episode, "--limit", "2", "--out"])
        .arg(&stretch)
        .output()
        .unwrap();
    assert_eq!(both.status.code(), Some(2), "{both:?}");

    let edge_stats = terminate(&mut edge);
    assert_eq!(edge_stats["episodes"], 4, "{edge_stats}");
    assert!(
        edge_stats["fallbacks"].as_u64().unwrap() > fallbacks,
        "{edge_stats}"
    );
    let (step, decide) = (
        edge_stats["step_us_p99"].as_u64().unwrap(),
        edge_stats["decide_us_p99"].as_u64().unwrap(),
    );
    assert!(decide > 0 && step >= decide, "{edge_stats}");
    std::fs::remove_dir_all(&dir).ok();
}

/// A binary carries no path of the machine that built it: without --data, SFCO_DATA or
/// ../shared/data where it runs, it says how to give the data.
#[test]
fn without_data_the_error_says_how_to_give_it() {
    let dir = std::env::temp_dir().join(format!("sfco-nodata-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_sfco-sim"))
        .args(["stats", "--out", "x.json"])
        .current_dir(&dir)
        .env_remove("SFCO_DATA")
        .env("RUST_LOG", "warn")
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("--data") && err.contains("SFCO_DATA"), "{err}");
    assert!(!dir.join("x.json").exists());
    std::fs::remove_dir_all(&dir).ok();
}

/// Runs `sfco-sim COMMAND ARGS --out FILE` (a fit command).
fn fit(command: &str, args: &[&str], out_file: &std::path::Path) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_sfco-sim"))
        .arg(command)
        .args(args)
        .arg("--out")
        .arg(out_file)
        .env("RUST_LOG", "warn")
        .output()
        .unwrap()
}

/// `sfco-sim COMMAND ARGS` fails with `why` in its error and writes nothing.
fn assert_fit_refused(command: &str, dir: &std::path::Path, args: &[&str], why: &str) {
    let out_file = dir.join("refused.json");
    let out = fit(command, args, &out_file);
    assert!(!out.status.success(), "{command} {args:?}");
    assert!(
        String::from_utf8_lossy(&out.stderr).contains(why),
        "{out:?}"
    );
    assert!(!out_file.exists(), "{command} {args:?}");
}

/// Runs `sfco-sim fit-first-move ARGS --json --out FILE` and returns its summary and model.
fn fit_first_move(
    dir: &std::path::Path,
    args: &[&str],
) -> (serde_json::Value, sfco_edge::first_move::FirstMoveModel) {
    let out_file = dir.join("m.json");
    let args: Vec<&str> = args.iter().copied().chain(["--json"]).collect();
    let out = fit("fit-first-move", &args, &out_file);
    assert!(out.status.success(), "{out:?}");
    let summary: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let model = sfco_edge::first_move::FirstMoveModel::load(&out_file).unwrap();
    assert_eq!(
        u64::from(model.samples),
        summary["fit_starts"].as_u64().unwrap(),
        "{summary}"
    );
    for k in [
        "model_hit_fit",
        "model_hit_held_out",
        "hand_set_hit_held_out",
    ] {
        let x = summary[k].as_f64().unwrap();
        assert!((0.2..=1.0).contains(&x), "{k}: {summary}");
    }
    (summary, model)
}

/// `sfco-sim fit-first-move` writes a model the edge can load, fitted on the episodes
/// not held out, by the path or by outcome, and reports both hit rates; a bad range is
/// refused before any work.
#[test]
fn fit_first_move_writes_a_model_the_edge_loads() {
    let dir = std::env::temp_dir().join(format!("sfco-fit-first-move-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    // By the path: of 450 episodes, 150 held out; starts without a choice are left out.
    let (s, m) = fit_first_move(
        &dir,
        &["--by-path", "--limit", "450", "--hold-out", "0..150"],
    );
    let (fit, held) = (
        s["fit_starts"].as_u64().unwrap(),
        s["held_out_starts"].as_u64().unwrap(),
    );
    assert!(fit > 150 && fit <= 300 && held > 50 && held <= 150, "{s}");
    assert_eq!(s["labels"], "path");
    assert!(m.fitted_on.contains("the path"), "{}", m.fitted_on);
    // By outcome: every start with a choice runs once per way on through the whole
    // stack; only starts where some ways succeed and some fail are fitted on.
    let (s, m) = fit_first_move(&dir, &["--limit", "36", "--hold-out", "0..12"]);
    let fit = s["fit_starts"].as_u64().unwrap();
    assert!((1..24).contains(&fit), "{s}");
    assert_eq!(s["labels"], "outcome");
    assert!(m.fitted_on.contains("outcome"), "{}", m.fitted_on);
    // Refused, with this in the error, and nothing written.
    let refused = |args: &[&str], why: &str| assert_fit_refused("fit-first-move", &dir, args, why);
    refused(&["--hold-out", "3000"], "START..END");
    // Everything held out: nothing to fit on.
    refused(
        &["--by-path", "--limit", "20", "--hold-out", "0..20"],
        "no start left to fit on",
    );
    std::fs::remove_dir_all(&dir).ok();
}

/// `sfco-sim fit-trigger` plays the episodes not held out with the describer on and off
/// and writes a model the edge loads, which ranks the held-out steps better than chance;
/// with everything held out it refuses, and nothing is written.
#[test]
fn fit_trigger_writes_a_model_the_edge_loads() {
    let dir = std::env::temp_dir().join(format!("sfco-fit-trigger-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let out_file = dir.join("t.json");
    let args = ["--limit", "240", "--hold-out", "0..80", "--json"];
    let out = fit("fit-trigger", &args, &out_file);
    assert!(out.status.success(), "{out:?}");
    let s: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let model = sfco_edge::trigger::TriggerModel::load(&out_file).unwrap();
    assert_eq!(u64::from(model.samples), s["fit_steps"].as_u64().unwrap());
    assert!(model.samples > 300, "{s}");
    let rows = s["held_out"].as_array().unwrap();
    assert_eq!(rows.len(), 2, "{s}");
    for r in rows {
        assert!(r["steps"].as_u64().unwrap() > 100, "{s}");
        let learned = r["auroc_learned"].as_f64().unwrap();
        let progress = r["auroc_progress"].as_f64().unwrap();
        assert!(learned > 0.6 && learned <= 1.0, "{s}");
        assert!(progress > 0.5 && progress <= 1.0, "{s}");
    }
    // Travelled metres make "off the route" likelier.
    assert!(model.weights[0] > 0.0, "{:?}", model.weights);
    assert_fit_refused(
        "fit-trigger",
        &dir,
        &["--limit", "20", "--hold-out", "0..20"],
        "no episode left to fit on",
    );
    std::fs::remove_dir_all(&dir).ok();
}

/// `sfco-sim fit-pacing` runs the episodes not held out once per budget through the
/// whole stack and writes a prior the edge loads: a budget per group of plans, the
/// pooled one where a group's own does not win clearly; bad arguments are refused
/// before any work, and nothing is written.
#[test]
fn fit_pacing_writes_a_prior_the_edge_loads() {
    let dir = std::env::temp_dir().join(format!("sfco-fit-pacing-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let run = |args: &[&str], out_file: &std::path::Path| fit("fit-pacing", args, out_file);
    let out_file = dir.join("p.json");
    let args = [
        "--limit",
        "60",
        "--hold-out",
        "0..20",
        "--budgets",
        "3,7",
        "--min-group",
        "10",
        "--json",
    ];
    let out = run(&args, &out_file);
    assert!(out.status.success(), "{out:?}");
    let s: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let prior = sfco_edge::pacing::PacingPrior::load(&out_file).unwrap();
    assert_eq!(s["episodes"], 40, "{s}");
    assert!(
        prior.fitted_on.contains("40 r2r_train episodes"),
        "{prior:?}"
    );
    // The pooled budget is the better of the two over all 40 episodes.
    let sr: Vec<f64> = (s["sr_by_budget"].as_array().unwrap().iter())
        .map(|x| x.as_f64().unwrap())
        .collect();
    assert_eq!(sr.len(), 2);
    let pooled = if sr[1] >= sr[0] { 7 } else { 3 };
    assert_eq!(prior.pooled_moves, pooled, "{s}");
    let groups = s["groups"].as_array().unwrap();
    assert_eq!(groups.len(), prior.groups.len());
    let mut episodes = 0;
    for (g, p) in groups.iter().zip(&prior.groups) {
        assert_eq!(g["moves"].as_u64().unwrap(), u64::from(p.moves));
        assert!([3, 7].contains(&p.moves), "{prior:?}");
        // A group's own budget only where it beats the pooled one by 2 standard errors.
        if p.moves != pooled {
            assert!(g["z"].as_f64().unwrap() >= 2.0, "{s}");
        }
        episodes += g["episodes"].as_u64().unwrap();
    }
    assert_eq!(episodes, 40, "{s}");
    // The same fit again gives the same file.
    let again = dir.join("again.json");
    assert!(run(&args, &again).status.success());
    assert_eq!(
        std::fs::read(&out_file).unwrap(),
        std::fs::read(&again).unwrap()
    );
    let refused = |args: &[&str], why: &str| assert_fit_refused("fit-pacing", &dir, args, why);
    refused(&["--budgets", "0,7"], "at least 1 move");
    refused(&["--limit", "20", "--hold-out", "0..20"], "no episode left");
    refused(&["--hold-out", "7"], "START..END");
    std::fs::remove_dir_all(&dir).ok();
}

/// `--pacing FILE` and `--first-move FILE` replace the embedded learned files for a run
/// (here a prior that gives every route one move), and a file that is not one is
/// refused with the command that makes one; `sfco-edge` refuses it the same way.
#[test]
fn a_learned_file_given_at_run_time_replaces_the_embedded_one() {
    let dir = std::env::temp_dir().join(format!("sfco-learned-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let eval = |extra: &[&str], out: &str| {
        Command::new(env!("CARGO_BIN_EXE_sfco-sim"))
            .args([
                "eval",
                "--split",
                "r2r_val_seen",
                "--limit",
                "12",
                "--agent",
                "sfco",
            ])
            .args(extra)
            .arg("--out")
            .arg(dir.join(out))
            .env("RUST_LOG", "warn")
            .output()
            .unwrap()
    };
    let tl = |out: &str| -> f64 {
        let s: serde_json::Value =
            serde_json::from_slice(&std::fs::read(dir.join(out).join("summary.json")).unwrap())
                .unwrap();
        s["TL"].as_f64().unwrap()
    };
    let mut one = sfco_edge::pacing::PacingPrior::embedded();
    one.pooled_moves = 1;
    for g in &mut one.groups {
        g.moves = 1;
    }
    let one_file = dir.join("one.json");
    std::fs::write(&one_file, serde_json::to_vec(&one).unwrap()).unwrap();
    let one_arg = one_file.to_str().unwrap();
    let model_file = dir.join("model.json");
    std::fs::write(
        &model_file,
        serde_json::to_vec(&sfco_edge::first_move::FirstMoveModel::embedded()).unwrap(),
    )
    .unwrap();
    let model_arg = model_file.to_str().unwrap();
    assert!(eval(&[], "base").status.success());
    let out = eval(&["--pacing", one_arg, "--first-move", model_arg], "one");
    assert!(out.status.success(), "{out:?}");
    // One move per route: every subgoal is given up after its first move.
    assert!(
        tl("one") < tl("base"),
        "{} against {}",
        tl("one"),
        tl("base")
    );

    let bad = dir.join("bad.json");
    std::fs::write(&bad, b"{\"format\": \"sfco-pacing-prior\"}").unwrap();
    let bad_arg = bad.to_str().unwrap();
    for (flag, command) in [
        ("--pacing", "fit-pacing"),
        ("--first-move", "fit-first-move"),
    ] {
        let out = eval(&[flag, bad_arg], "bad");
        assert!(!out.status.success(), "{flag}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            err.contains(command) && err.contains("bad.json"),
            "{flag}: {err}"
        );
        let out = Command::new(sibling("sfco-edge"))
            .args([flag, bad_arg, "--no-fallback", "--no-multicast"])
            .env("RUST_LOG", "warn")
            .output()
            .unwrap();
        assert!(!out.status.success(), "sfco-edge {flag}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(command), "sfco-edge {flag}: {err}");
    }
    std::fs::remove_dir_all(&dir).ok();
}
