//! Robots keep working across releases: today's edge, over a real Zenoh session on
//! loopback (multicast scouting off, every await under a timeout), answers a robot that
//! speaks robot protocol version 1 exactly as `docs/robot.md` described it at 368e24f,
//! and one that speaks today's version, each in the version it spoke.

mod common;
use common::{bounded, peer};
use serde_json::Value;
use sfco_edge::client::{ClientConfig, PlanClient};
use sfco_edge::episode::CoreConfig;
use sfco_net as net;
use sfco_shared::msg::{Candidates, Detections, Task, ROBOT_PROTOCOL_VERSION};
use sfco_shared::{keys, wire};
use std::sync::Arc;
use std::time::Duration;
use zenoh::bytes::Encoding;
use zenoh::Session;

const ROBOT: &str = "spot1";

/// The edge's own local planner, on the statistics the build embeds.
fn fallback() -> Arc<dyn sfco_planner::Planner> {
    sfco_edge::fallback_planner(None, &Default::default()).expect("embedded statistics")
}

/// The task, detections and candidates of `docs/robot.md` at 368e24f, word for word.
const V1_TASK: &str = r#"{"version": 1, "robot": "spot1", "episode": "demo-1", "instruction":
"Walk past the sofa and stop at the fridge.", "kind": "r2r"}"#;

const V1_DETECTIONS: &str = r#"{
  "version": 1,
  "robot": "spot1",
  "step": 3,
  "stamp_ns": 1765650000000000000,
  "objects": [
    {"label": "couch", "score": 0.87, "position_m": [2.1, 0.4, -0.3],
     "dist_m": 2.16, "bearing_rad": 0.19, "elevation_rad": -0.14}
  ],
  "detect_s": 0.031,
  "vision_tokens": 0
}"#;

const V1_CANDIDATES: &str = r#"{
  "version": 1,
  "robot": "spot1",
  "step": 3,
  "stamp_ns": 1765650000000000000,
  "at": "wp-17",
  "candidates": [
    {"id": "wp-18", "position_m": [1.8, -0.2, 0.0], "dist_m": 1.81,
     "bearing_rad": -0.11, "elevation_rad": 0.0},
    {"id": "wp-22", "position_m": [0.1, 2.4, 0.9], "dist_m": 2.56,
     "bearing_rad": 1.53, "elevation_rad": 0.36, "view_labels": ["stairs"]}
  ]
}"#;

/// The same observation in today's version, written by today's codec (with the fields
/// added since version 1).
fn current(episode: &str) -> [Vec<u8>; 3] {
    let task: Task = wire::decode_json(V1_TASK.as_bytes()).unwrap();
    let task = Task {
        episode: episode.into(),
        ..task
    };
    let mut det: Detections = wire::decode_json(V1_DETECTIONS.as_bytes()).unwrap();
    det.scene = Some("a living room with a couch and a coffee table".into());
    let mut cands: Candidates = wire::decode_json(V1_CANDIDATES.as_bytes()).unwrap();
    cands.candidates[0].free_m = 7.5;
    cands.candidates[1].scene = Some("a staircase with a wooden railing".into());
    [
        wire::encode_json(&task).unwrap(),
        wire::encode_json(&det).unwrap(),
        wire::encode_json(&cands).unwrap(),
    ]
}

/// Sends one episode's task and step-3 observation as JSON; returns the action's JSON.
async fn drive(
    robot: &Session,
    actions: &zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>>,
    msgs: [Vec<u8>; 3],
) -> Value {
    let [task, det, cands] = msgs;
    let keys = [
        keys::task(ROBOT).unwrap(),
        keys::detections(ROBOT).unwrap(),
        keys::candidates(ROBOT).unwrap(),
    ];
    for (key, bytes) in keys.into_iter().zip([task, det, cands]) {
        let put = robot.put(key, bytes).encoding(Encoding::APPLICATION_JSON);
        bounded("put", put).await.unwrap();
    }
    let sample = bounded("action", actions.recv_async()).await.unwrap();
    assert_eq!(sample.encoding(), &Encoding::APPLICATION_JSON);
    serde_json::from_slice(&sample.payload().to_bytes()).unwrap()
}

fn check_action(action: &Value, episode: &str, version: u16) {
    assert_eq!(action["version"], version, "{action}");
    assert_eq!(action["episode"], episode, "{action}");
    assert_eq!(action["step"], 3, "{action}");
    assert_eq!(action["robot"], ROBOT, "{action}");
    let kind = &action["kind"];
    if let Some(to) = kind.get("MoveTo") {
        let id = to["candidate"].as_str().unwrap();
        assert!(["wp-18", "wp-22"].contains(&id), "{action}");
    } else {
        assert_eq!(kind, "Stop", "{action}");
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn a_version_1_robot_and_a_current_one_get_their_actions_from_the_same_edge() {
    let port = net::free_port().unwrap();
    let robot = peer(Some(port), &[]).await;
    let edge_s = peer(None, &[port]).await;
    let cfg = ClientConfig {
        fallback: true,
        ..Default::default()
    };
    let client = Arc::new(
        bounded(
            "client",
            PlanClient::new(edge_s.clone(), cfg, Some(fallback())),
        )
        .await
        .unwrap(),
    );
    let (stop_tx, mut stop_rx) = tokio::sync::watch::channel(false);
    let edge = tokio::spawn(sfco_edge::app::run(
        ROBOT.into(),
        CoreConfig::default(),
        true,
        edge_s.clone(),
        client.clone(),
        async move {
            let _ = stop_rx.wait_for(|s| *s).await;
        },
    ));
    let actions = bounded(
        "subscribe",
        robot.declare_subscriber(keys::action(ROBOT).unwrap()),
    )
    .await
    .unwrap();
    let alive = keys::edge_alive(ROBOT).unwrap();
    let up = net::wait_for_token(&robot, &alive, Duration::from_secs(10));
    assert!(
        bounded("liveliness", up).await.unwrap(),
        "edge liveliness token"
    );

    // A robot written against the robot doc of a week ago.
    let v1 = [V1_TASK, V1_DETECTIONS, V1_CANDIDATES].map(|s| s.as_bytes().to_vec());
    let action = drive(&robot, &actions, v1).await;
    check_action(&action, "demo-1", 1);

    // Today's robot, on the same edge.
    let action = drive(&robot, &actions, current("demo-2")).await;
    check_action(&action, "demo-2", ROBOT_PROTOCOL_VERSION);

    // And the old one again: the edge answers each in the version it spoke.
    let mut v1 = [V1_TASK, V1_DETECTIONS, V1_CANDIDATES].map(|s| s.as_bytes().to_vec());
    v1[0] = String::from_utf8(v1[0].clone())
        .unwrap()
        .replace("demo-1", "demo-3")
        .into_bytes();
    let action = drive(&robot, &actions, v1).await;
    check_action(&action, "demo-3", 1);

    // A 1 MB caption: the message is refused and counted, the edge goes on.
    let mut det: Detections = wire::decode_json(V1_DETECTIONS.as_bytes()).unwrap();
    det.step = 4;
    det.scene = Some("a kitchen ".repeat(100_000));
    let put = robot
        .put(
            keys::detections(ROBOT).unwrap(),
            wire::encode(&det).unwrap(),
        )
        .encoding(Encoding::ZENOH_BYTES);
    bounded("put", put).await.unwrap();
    let action = drive(&robot, &actions, current("demo-4")).await;
    check_action(&action, "demo-4", ROBOT_PROTOCOL_VERSION);

    let _ = stop_tx.send(true);
    let stats = bounded("edge stop", edge).await.unwrap().unwrap();
    assert_eq!(stats.bad_messages, 0, "every message was read: {stats:?}");
    assert_eq!(stats.episodes, 4, "{stats:?}");
    assert_eq!(stats.rejected_detections, 1, "the 1 MB caption: {stats:?}");
    drop(client);
    for s in [robot, edge_s] {
        bounded("close", s.close()).await.unwrap();
    }
}
