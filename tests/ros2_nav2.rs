//! `sfco-edge --ros2` closing the loop with a Nav2 robot that is not the simulator:
//! `examples/ros2_nav2_robot.py`, written against rmw_zenoh's wire format and the
//! standard messages only (Python `rosbags` and `eclipse-zenoh`), on one scan's graph. It
//! sends odometry, Nav2's goal status and detections, takes goals in the `odom` frame and
//! serves Nav2's cancel service. Each test runs a cloud and an edge in this process
//! (their own Zenoh sessions on loopback) and the robot as a Python process.

#[path = "common/ros2_edge.rs"]
mod ros2_edge;

use sfco_edge::app::EdgeStats;
use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::time::Duration;

/// What the robot printed, and the edge's totals once it stopped.
struct Run {
    robot: serde_json::Value,
    ok: bool,
    stats: EdgeStats,
}

/// Runs the example robot with `args` against a fresh cloud (rules planner) and edge.
async fn run_robot(args: &[&str], timeout_s: u64) -> Run {
    let data = sfco_sim::data::resolve_data_dir(None).expect("benchmark data");
    let rig = ros2_edge::Rig::start("r1", "nav2-test").await;
    let script = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("examples/ros2_nav2_robot.py");
    let endpoint = rig.endpoint();
    let mut cmd = Command::new("python3");
    cmd.arg(script)
        .args(["--connect", &endpoint, "--timeout", &timeout_s.to_string()])
        .args(args)
        .env("SFCO_DATA", &data)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    let robot = tokio::task::spawn_blocking(move || cmd.output().expect("python3 runs"));
    let out = tokio::time::timeout(Duration::from_secs(timeout_s + 30), robot)
        .await
        .expect("the robot finished in time")
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    let robot: serde_json::Value = serde_json::from_str(text.trim()).unwrap_or_else(|e| {
        panic!(
            "robot printed no JSON ({e}): {text}\n{}",
            String::from_utf8_lossy(&out.stderr)
        )
    });
    let stats = rig.stop().await;
    Run {
        robot,
        ok: out.status.success(),
        stats,
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn the_example_nav2_robot_drives_five_episodes_to_their_end() {
    let run = run_robot(&["--episodes", "5"], 120).await;
    let v = &run.robot;
    assert!(run.ok, "{v}");
    let episodes = v["episodes"].as_array().unwrap();
    assert_eq!(episodes.len(), 5, "{v}");
    for e in episodes {
        assert_eq!(e["stopped"], true, "{e}");
        assert_eq!(e["report"]["episode"], e["episode"], "{e}");
        assert!(e["moves"].as_u64().unwrap() >= 1, "{e}");
    }
    let r = run.stats.ros2.expect("ros2 stats");
    // The loop was closed: odometry taken, every goal's end read from Nav2's status.
    assert!(r.odometry > 0 && r.rejected_odometry == 0, "{r:?}");
    let moves: u64 = episodes.iter().map(|e| e["moves"].as_u64().unwrap()).sum();
    assert!(u64::from(r.outcomes) >= moves, "{r:?} for {moves} moves");
    assert_eq!(run.stats.moves.timed_out, 0, "{:?}", run.stats.moves);
    assert_eq!((r.bad_messages, r.wrong_frame, r.stale), (0, 0, 0), "{r:?}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn a_new_task_cancels_the_running_goal() {
    let run = run_robot(&["--episodes", "2", "--hold-first-goal"], 90).await;
    let v = &run.robot;
    assert!(run.ok, "the held goal was not cancelled: {v}");
    let cancels = v["cancels"].as_array().unwrap();
    assert!(
        cancels.iter().any(|c| c["matched"] == true),
        "no cancel named the held goal {}: {v}",
        v["held_goal"]
    );
    let episodes = v["episodes"].as_array().unwrap();
    assert_eq!(episodes[1]["stopped"], true, "the next episode ran: {v}");
    let r = run.stats.ros2.expect("ros2 stats");
    assert!(r.cancels >= 1 && r.failed_cancels == 0, "{r:?}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn diagnostics_are_ok_while_driving_and_error_when_detections_stop_standing() {
    let args = [
        "--episodes",
        "1",
        "--drive-s",
        "10",
        "--quiet-after-first-move",
        "8",
        "--diagnostics",
    ];
    let run = run_robot(&args, 90).await;
    let v = &run.robot;
    assert!(run.ok, "{v}");
    let diags = v["diagnostics"].as_array().unwrap();
    let levels = |phase: &str| -> Vec<u64> {
        (diags.iter())
            .filter(|d| d["phase"] == phase)
            .map(|d| d["level"].as_u64().unwrap())
            .collect()
    };
    let driving = levels("driving");
    assert!(driving.len() >= 8, "a 10 s drive, a status a second: {v}");
    assert!(driving.iter().all(|&l| l < 2), "ERROR while driving: {v}");
    let standing: Vec<&serde_json::Value> =
        diags.iter().filter(|d| d["phase"] == "standing").collect();
    assert!(
        standing
            .iter()
            .any(|d| d["level"] == 2 && d["message"].as_str().unwrap().contains("no detections")),
        "no ERROR after 8 s standing without detections: {v}"
    );
}
