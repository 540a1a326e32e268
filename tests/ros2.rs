//! `sfco-edge --ros2` against an independent ROS 2 implementation: Python `rosbags` (CDR
//! and RIHS01 type hashes) and `eclipse-zenoh`, driven by `scripts/ros2_oracle.py`. No
//! ROS is installed; `.ci/run` installs the two Python packages, and these tests fail
//! (they do not skip) when they are missing.

#[path = "common/ros2_edge.rs"]
mod ros2_edge;

use sfco_ros2::convert::Adapter;
use sfco_ros2::msgs::{
    self, Detection3DArray, Header, Pose, PoseArray, PoseStamped, RosMessage, StringMsg, Time,
};
use sfco_ros2::Ros2Config;
use sfco_shared::msg::{Action, ActionKind};
use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::time::Duration;

fn script() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("scripts/ros2_oracle.py")
}

/// Runs the oracle script and parses its JSON output.
fn oracle(args: &[&str]) -> serde_json::Value {
    let check = Command::new("python3")
        .arg(script())
        .arg("check")
        .output()
        .expect("python3 runs");
    assert!(
        check.status.success(),
        "the ROS 2 oracle needs Python packages: {} \
         (pip install rosbags eclipse-zenoh==1.10.2; .ci/run installs them)",
        String::from_utf8_lossy(&check.stderr)
    );
    let out = Command::new("python3")
        .arg(script())
        .args(args)
        .output()
        .expect("python3 runs");
    assert!(
        out.status.success(),
        "ros2_oracle.py {args:?} failed: {}\n{}",
        String::from_utf8_lossy(&out.stderr),
        String::from_utf8_lossy(&out.stdout)
    );
    serde_json::from_slice(&out.stdout).expect("JSON from the oracle")
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

fn unhex(s: &str) -> Vec<u8> {
    (0..s.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(&s[i..i + 2], 16).expect("hex"))
        .collect()
}

fn f(v: &serde_json::Value) -> f64 {
    v.as_f64().expect("a number")
}

#[test]
fn type_hashes_equal_rosbags_hash_rihs01() {
    let hashes = oracle(&["hashes"]);
    let hashes = hashes.as_object().expect("an object");
    assert!(hashes.len() >= 15);
    for (ty, want) in hashes {
        assert_eq!(
            msgs::type_hash(ty).as_deref(),
            want.as_str(),
            "RIHS01 of {ty}"
        );
    }
    // And the keys carry them.
    let key = sfco_ros2::keys::topic(
        0,
        "/sfco/detections",
        "vision_msgs/msg/Detection3DArray",
        sfco_ros2::Distro::Jazzy,
    )
    .unwrap();
    assert_eq!(
        key,
        format!(
            "0/sfco/detections/vision_msgs::msg::dds_::Detection3DArray_/{}",
            hashes["vision_msgs/msg/Detection3DArray"].as_str().unwrap()
        )
    );
}

#[test]
fn bytes_made_by_rosbags_decode_to_the_expected_inputs() {
    let samples = oracle(&["encode"]);
    let mut a = Adapter::new("r1", &Ros2Config::default());
    let mut seen = 0;
    for s in samples.as_array().expect("a list") {
        let bytes = unhex(s["hex"].as_str().unwrap());
        let v = &s["value"];
        match s["type"].as_str().unwrap() {
            "std_msgs/msg/String" => {
                let m = StringMsg::from_cdr(&bytes).unwrap();
                assert_eq!(m.data, v["data"].as_str().unwrap());
                let task = a.task(&m).unwrap();
                assert_eq!(task.instruction, m.data);
            }
            "vision_msgs/msg/Detection3DArray" => {
                let m = Detection3DArray::from_cdr(&bytes).unwrap();
                assert_eq!(m.header.frame_id, "base_link");
                let d = a.detections(&m).unwrap();
                assert_eq!(d.stamp_ns, v["stamp_ns"].as_u64().unwrap());
                let want = v["objects"].as_array().unwrap();
                assert_eq!(d.objects.len(), want.len());
                for (o, w) in d.objects.iter().zip(want) {
                    // [label, score, [x, y, z], track]; the label's hypothesis is best.
                    assert_eq!(o.label, w[0].as_str().unwrap());
                    assert_eq!(o.score, f(&w[1]) as f32);
                    for k in 0..3 {
                        assert_eq!(o.position_m[k], f(&w[2][k]) as f32);
                    }
                    let p = w[2].as_array().unwrap().iter().map(f).collect::<Vec<_>>();
                    assert!((o.bearing_rad as f64 - p[1].atan2(p[0])).abs() < 1e-6);
                    let track = w[3].as_str().unwrap();
                    assert_eq!(o.track_id.as_deref(), (!track.is_empty()).then_some(track));
                }
            }
            "geometry_msgs/msg/PoseArray" => {
                let m = PoseArray::from_cdr(&bytes).unwrap();
                let want = v["poses"].as_array().unwrap();
                assert_eq!(m.poses.len(), want.len());
                for (p, w) in m.poses.iter().zip(want) {
                    for k in 0..3 {
                        assert_eq!(p.position[k], f(&w[k]));
                    }
                    assert!((p.yaw_rad() - f(&w[3])).abs() < 1e-12);
                }
                let c = a.waypoints(&m).unwrap();
                assert_eq!(c.step, 0, "same stamp as the detections: one step");
                assert_eq!(c.candidates.len(), want.len());
            }
            other => panic!("unexpected sample type {other}"),
        }
        seen += 1;
    }
    assert_eq!(seen, 3);
}

#[test]
fn what_the_edge_writes_decodes_in_rosbags() {
    // A goal made the way the edge makes one.
    let mut a = Adapter::new("r1", &Ros2Config::default());
    a.task(&StringMsg {
        data: r#"{"instruction": "go", "episode": "e1"}"#.into(),
    })
    .unwrap();
    let stamp = Time {
        sec: 1_765_650_000,
        nanosec: 42,
    };
    let header = Header {
        stamp,
        frame_id: "base_link".into(),
    };
    let pose = Pose::from_yaw([1.5, -0.25, 0.125], -0.3);
    a.waypoints(&PoseArray {
        header,
        poses: vec![pose],
    })
    .unwrap();
    let goal = a
        .goal(&Action {
            robot: "r1".into(),
            episode: "e1".into(),
            step: 0,
            kind: ActionKind::MoveTo {
                candidate: "wp1".into(),
                position_m: [1.5, -0.25, 0.125],
                bearing_rad: 0.0,
            },
        })
        .expect("a goal");
    let v = oracle(&[
        "decode",
        "geometry_msgs/msg/PoseStamped",
        &hex(&goal.to_cdr()),
    ]);
    assert_eq!(v["header"]["frame_id"], "base_link");
    assert_eq!(v["header"]["stamp"]["sec"], 1_765_650_000);
    assert_eq!(v["header"]["stamp"]["nanosec"], 42);
    let p = &v["pose"]["position"];
    assert_eq!([f(&p["x"]), f(&p["y"]), f(&p["z"])], pose.position);
    let q = &v["pose"]["orientation"];
    assert_eq!(
        [f(&q["x"]), f(&q["y"]), f(&q["z"]), f(&q["w"])],
        pose.orientation
    );

    // The status line, and the simulator's inputs (it speaks them too).
    let status = StringMsg {
        data: "{\"kind\":\"step\",\"é\":1}".into(),
    };
    let v = oracle(&["decode", "std_msgs/msg/String", &hex(&status.to_cdr())]);
    assert_eq!(v["data"], status.data);
    let cands = sfco_shared::msg::Candidates {
        robot: "r".into(),
        step: 0,
        stamp_ns: 0,
        at: "a".into(),
        candidates: vec![sfco_shared::msg::Candidate {
            id: "b".into(),
            position_m: [2.0, 1.0, 0.0],
            dist_m: 2.2,
            bearing_rad: 0.46,
            elevation_rad: 0.0,
            view_labels: vec![],
            free_m: 0.0,
            scene: None,
        }],
    };
    let arr = sfco_sim::serve_ros2::to_pose_array(&cands, "base_link", 7);
    let v = oracle(&["decode", "geometry_msgs/msg/PoseArray", &hex(&arr.to_cdr())]);
    assert_eq!(v["header"]["stamp"]["nanosec"], 7);
    assert_eq!(f(&v["poses"][0]["position"]["x"]), 2.0);
    let det = sfco_shared::msg::Detections {
        robot: "r".into(),
        step: 0,
        stamp_ns: 7,
        objects: vec![sfco_shared::msg::Detection {
            label: "sofa".into(),
            score: 0.75,
            position_m: [1.0, 2.0, 3.0],
            dist_m: 3.7,
            bearing_rad: 1.1,
            elevation_rad: 0.9,
            track_id: Some("obj7".into()),
        }],
        detect_s: 0.0,
        vision_tokens: 0,
        scene: None,
    };
    let arr = sfco_sim::serve_ros2::to_detection_array(&det, "base_link", 7);
    let v = oracle(&[
        "decode",
        "vision_msgs/msg/Detection3DArray",
        &hex(&arr.to_cdr()),
    ]);
    let d = &v["detections"][0];
    assert_eq!(d["id"], "obj7");
    assert_eq!(d["results"][0]["hypothesis"]["class_id"], "sofa");
    assert_eq!(f(&d["results"][0]["hypothesis"]["score"]), 0.75);
    assert_eq!(f(&d["results"][0]["pose"]["pose"]["position"]["z"]), 3.0);
    assert_eq!(
        d["results"][0]["pose"]["covariance"]
            .as_array()
            .unwrap()
            .len(),
        36
    );
}

/// A Python eclipse-zenoh process posing as an rmw_zenoh robot drives an episode
/// through the edge and the cloud (each a Zenoh session of its own on loopback) and
/// reads the PoseStamped goals back. Its task carries the labelled attachment of
/// rmw_zenoh Jazzy 0.2.0-0.2.3, which the edge must take (else no episode starts).
#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn a_python_rmw_zenoh_robot_drives_an_episode() {
    // Before any session: a missing Python package fails here, clearly.
    oracle(&["hashes"]);
    let rig = ros2_edge::Rig::start("ros1", "ros2-test").await;
    let endpoint = rig.endpoint();
    let robot = tokio::task::spawn_blocking(move || {
        Command::new("python3")
            .arg(script())
            .args(["robot", "--connect", &endpoint, "--timeout", "60"])
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .output()
            .expect("python3 runs")
    });
    let out = tokio::time::timeout(Duration::from_secs(90), robot)
        .await
        .expect("the Python robot finished in time")
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "python robot failed: {}\n{text}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_str(text.trim()).expect("JSON");

    // The graph showed the edge as a ROS 2 node with its topics.
    let tokens: Vec<&str> = v["tokens"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(|t| t.as_str())
        .collect();
    assert!(
        tokens.iter().any(|t| t.ends_with("/NN/%/%/sfco_edge")),
        "{tokens:?}"
    );
    let goal_hash = msgs::type_hash(PoseStamped::TYPE).unwrap();
    for (kind, topic, ty) in [
        ("MP", "%goal_pose", "geometry_msgs::msg::dds_::PoseStamped_"),
        ("MP", "%sfco%status", "std_msgs::msg::dds_::String_"),
        ("MS", "%sfco%task", "std_msgs::msg::dds_::String_"),
        (
            "MS",
            "%sfco%detections",
            "vision_msgs::msg::dds_::Detection3DArray_",
        ),
        (
            "MS",
            "%sfco%waypoints",
            "geometry_msgs::msg::dds_::PoseArray_",
        ),
    ] {
        let part = format!("/{kind}/%/%/sfco_edge/{topic}/{ty}/");
        assert!(
            tokens.iter().any(|t| t.contains(&part)),
            "{part} in {tokens:?}"
        );
    }
    assert!(tokens.iter().any(|t| t.contains(&format!(
        "%goal_pose/geometry_msgs::msg::dds_::PoseStamped_/{goal_hash}/"
    ))));

    // Goals: each one of the offered waypoints (or the stop), in base_link, with the
    // attachment and increasing sequence numbers from one GID.
    let goals = v["goals"].as_array().unwrap();
    assert!(goals.len() >= 2, "{v}");
    assert_eq!(v["stopped"], true, "{v}");
    let mut last_seq = 0;
    let gid = goals[0]["attachment"]["gid"].as_str().unwrap().to_owned();
    for g in goals {
        assert_eq!(g["frame"], "base_link");
        assert_ne!(g["kind"], "unknown", "{g}");
        if g["kind"] == "move" {
            assert_eq!(g["yaw_matches"], true, "{g}");
        }
        let seq = g["attachment"]["seq"].as_i64().expect("an attachment");
        assert!(seq > last_seq);
        last_seq = seq;
        assert_eq!(g["attachment"]["gid"].as_str().unwrap(), gid);
    }
    assert_eq!(goals.last().unwrap()["kind"], "stop");
    let report = &v["report"];
    assert_eq!(report["episode"], "ros2-1", "{v}");
    assert!(report["planner_calls"].as_u64().unwrap() >= 1);
    assert!(v["statuses"].as_u64().unwrap() >= 1);

    let stats = rig.stop().await;
    let r = stats.ros2.expect("ros2 stats");
    // The noise the robot sent: one message that is not CDR, one in the map frame.
    assert_eq!(r.bad_messages, 1, "{r:?}");
    assert_eq!(r.wrong_frame, 1, "{r:?}");
    assert_eq!(r.no_attachment, 0, "every input had its attachment");
    // The task came with an older rmw_zenoh's labelled attachment: taken and counted.
    assert_eq!(r.bad_attachments, 1, "{r:?}");
    assert_eq!(r.goals as usize, goals.len());
    assert_eq!(stats.episodes, 1);
    assert!(stats.bad_messages >= 2);
}
