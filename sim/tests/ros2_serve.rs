//! The same episode through the native keys and through ROS 2 (rmw_zenoh) gets the same
//! trajectory and score: `sfco-cloud`, one `sfco-edge --ros2` and `sfco-sim serve`
//! (once plain, once `--ros2`) as separate processes on loopback, multicast off. With
//! the describer on, the captions reach the edge over `sfco/scene` as they do over the
//! native keys.

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::Duration;

mod common;

use common::{read_json, sibling, wait_with_timeout, Guard};

#[test]
fn an_episode_through_ros2_matches_the_native_keys() {
    let port = sfco_net::free_port().unwrap();
    let hub = format!("tcp/127.0.0.1:{port}");
    let robot = format!("ros{}", std::process::id());
    let base = std::env::temp_dir().join(format!("sfco-ros2-{}", std::process::id()));
    std::fs::create_dir_all(&base).unwrap();
    let stats = common::stats_file();
    let _cloud = Guard::new(
        Command::new(sibling("sfco-cloud"))
            .args([
                "--replica",
                "ros2-cloud",
                "--no-multicast",
                "--listen",
                &hub,
            ])
            .arg("--stats")
            .arg(stats)
            .env("RUST_LOG", "warn")
            .stdout(Stdio::null())
            .spawn()
            .unwrap(),
    );
    // geometry_msgs/PoseArray carries no free space along a waypoint (`free_m`), the
    // native candidates do: the first move would differ, so this edge does not use it.
    let shipped = Path::new(env!("CARGO_MANIFEST_DIR")).join("../config/edge.toml");
    let shipped = std::fs::read_to_string(shipped).unwrap();
    let no_free = shipped.replace("free_weight = 1.0 ", "free_weight = 0.0 ");
    assert_ne!(no_free, shipped, "config/edge.toml sets free_weight = 1.0");
    let edge_config = base.join("edge.toml");
    std::fs::write(&edge_config, no_free).unwrap();
    let _edge = Guard::new(
        Command::new(sibling("sfco-edge"))
            .arg("--config")
            .arg(&edge_config)
            .args([
                "--robot",
                &robot,
                "--no-fallback",
                "--ros2",
                "--connect",
                &hub,
            ])
            .args(["--no-multicast", "--listen", "tcp/127.0.0.1:0"])
            .env("RUST_LOG", "warn")
            .stdout(Stdio::null())
            .spawn()
            .unwrap(),
    );
    let episode = "5593_0";
    // The shipped settings with the describer on.
    let sim_shipped = Path::new(env!("CARGO_MANIFEST_DIR")).join("../config/sim.toml");
    let sim_shipped = std::fs::read_to_string(sim_shipped).unwrap();
    let captioned = sim_shipped.replace("captions = false", "captions = true");
    assert_ne!(
        captioned, sim_shipped,
        "config/sim.toml sets captions = false"
    );
    let sim_config = base.join("sim.toml");
    std::fs::write(&sim_config, captioned).unwrap();
    let play_with = |ros2: bool, captions: bool| {
        let out = base.join(format!(
            "{}{}",
            if ros2 { "ros2" } else { "native" },
            if captions { "-captions" } else { "" }
        ));
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_sfco-sim"));
        if captions {
            cmd.arg("--config").arg(&sim_config);
        }
        cmd.args(["serve", "--robot", &robot, "--split", "r2r_val_seen"])
            .args(["--episode", episode, "--connect", &hub])
            .args(["--no-multicast", "--listen", "tcp/127.0.0.1:0", "--out"])
            .arg(&out)
            .env("RUST_LOG", "warn")
            .stdout(Stdio::null());
        if ros2 {
            cmd.arg("--ros2");
        }
        let mut sim = Guard::new(cmd.spawn().unwrap());
        let status = wait_with_timeout(sim.child(), Duration::from_secs(120));
        assert!(
            status.success(),
            "sfco-sim serve (ros2: {ros2}) failed: {status:?}"
        );
        out
    };
    let play = |ros2: bool| play_with(ros2, false);
    let native = play(false);
    let ros2 = play(true);

    let results = |dir: &Path| read_json(&dir.join("results.json"));
    assert_eq!(
        results(&native),
        results(&ros2),
        "the same official results"
    );
    let (a, b) = (
        read_json(&native.join("summary.json")),
        read_json(&ros2.join("summary.json")),
    );
    for metric in [
        "TL",
        "NE",
        "OSR",
        "SR",
        "SPL",
        "episodes",
        "planner_calls",
        "L_Tok",
    ] {
        assert!(a.get(metric).is_some(), "summary has {metric}: {a}");
        assert_eq!(a[metric], b[metric], "{metric}");
    }
    let record = |dir: &Path| {
        let line = std::fs::read_to_string(dir.join("episodes.jsonl")).unwrap();
        let v: serde_json::Value = serde_json::from_str(line.lines().next().unwrap()).unwrap();
        v["record"].clone()
    };
    let (ra, rb) = (record(&native), record(&ros2));
    assert_eq!(ra["trajectory"], rb["trajectory"]);
    assert!(
        ra["trajectory"].as_array().unwrap().len() >= 2,
        "the robot moved"
    );
    assert_eq!(ra["planner_calls"], rb["planner_calls"]);
    // The per-step trace (for the trigger's AUROC) comes back over ROS 2 as well.
    assert!(
        ra["trace"].as_array().is_some_and(|t| !t.is_empty()),
        "a trace: {ra}"
    );
    assert_eq!(ra["trace"], rb["trace"], "the same per-step trace");
    assert_eq!(
        rb["note"],
        serde_json::Value::Null,
        "the report came back over ROS 2"
    );

    // Captioned: the edge puts the captions on its map, and the plan requests carry
    // them, which the rules planner counts in L-Tok: the same over ROS 2 as natively,
    // and more than without.
    let (native_c, ros2_c) = (play_with(false, true), play_with(true, true));
    let summary = |dir: &Path| read_json(&dir.join("summary.json"));
    let (c, d) = (summary(&native_c), summary(&ros2_c));
    assert_eq!(
        results(&native_c),
        results(&ros2_c),
        "the same official results"
    );
    for metric in ["SR", "planner_calls", "L_Tok"] {
        assert_eq!(c[metric], d[metric], "captioned {metric}");
    }
    let l_tok = |v: &serde_json::Value| v["L_Tok"].as_f64().unwrap();
    assert!(
        l_tok(&d) > l_tok(&b),
        "captions over ROS 2 reach the plan requests: L-Tok {} with, {} without",
        l_tok(&d),
        l_tok(&b)
    );
    std::fs::remove_dir_all(&base).ok();
}
