//! End to end over real Zenoh sessions on loopback: simulator, edge and cloud each in a
//! session of their own, multicast scouting off, every await under a timeout.

use sfco_cloud::record::{Recording, ReplayPlanner};
use sfco_cloud::Backend;
use sfco_cloud::Local;
use sfco_edge::client::ClientConfig;
use sfco_edge::episode::CoreConfig;
use sfco_net as net;
use sfco_planner::RulesPlanner;
use sfco_shared::msg::{Action, ActionKind, Candidate, Candidates, Detection, Detections, Task};
use sfco_shared::{keys, wire};
use sfco_sim::config::{DetectorConfig, WorldConfig};
use sfco_sim::episodes::{load_split, Episode, SplitSpec};
use sfco_sim::sfco::{run, DriveConfig, RunConfig, RunOutput};
use sfco_sim::world::World;
use std::path::PathBuf;
use std::sync::{Arc, OnceLock};
use std::time::Duration;
use zenoh::bytes::Encoding;

const TEST_TIMEOUT: Duration = Duration::from_secs(120);

fn data() -> PathBuf {
    sfco_sim::data::resolve_data_dir(None).expect("benchmark data in ../shared/data")
}

fn world() -> Arc<World> {
    static WORLD: OnceLock<Arc<World>> = OnceLock::new();
    WORLD
        .get_or_init(|| Arc::new(World::new(data(), WorldConfig::default())))
        .clone()
}

fn rules() -> Arc<Local<RulesPlanner>> {
    static RULES: OnceLock<Arc<Local<RulesPlanner>>> = OnceLock::new();
    RULES
        .get_or_init(|| {
            Arc::new(
                sfco_cloud::rules_backend(
                    sfco_sim::stats::train_stats(&data()).unwrap(),
                    Default::default(),
                )
                .expect("rules"),
            )
        })
        .clone()
}

fn episodes(split: &str, n: usize) -> Vec<Episode> {
    let all = load_split(&data(), &SplitSpec::Named(split.into())).expect("split");
    all.into_iter().step_by(37).take(n).collect()
}

fn config(robots: usize, planner: Arc<dyn Backend>) -> RunConfig {
    RunConfig {
        robots,
        core: CoreConfig::default(),
        client: ClientConfig {
            timeout_ms: 5_000,
            fallback: false,
            ..ClientConfig::default()
        },
        drive: DriveConfig {
            step_timeout_ms: 20_000,
            ..DriveConfig::default()
        },
        detector: DetectorConfig::default(),
        robot: sfco_sim::robot::RobotModel::preset(sfco_sim::robot::Preset::Ideal),
        seed: 7,
        oracle_moves: 0,
        first_moves: None,
        connect: vec![],
        planner: Some(planner),
        fallback: None,
        recorder: None,
        config_files: Vec::new(),
    }
}

async fn run_timed(eps: Vec<Episode>, cfg: RunConfig) -> RunOutput {
    tokio::time::timeout(TEST_TIMEOUT, run(world(), eps, cfg, |_, _| {}))
        .await
        .expect("run finished in time")
        .expect("run succeeded")
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn a_val_seen_episode_completes_and_triggers_the_planner() {
    let eps = episodes("r2r_val_seen", 1);
    let out = run_timed(eps.clone(), config(1, rules())).await;
    assert_eq!(out.driven.len(), 1);
    let (ep, d) = &out.driven[0];
    assert_eq!(ep.instr_id, eps[0].instr_id);
    assert!(d.report_received, "the edge reported the episode");
    assert!(!d.timed_out);
    assert!(d.report.planner_calls >= 1, "{:?}", d.report);
    assert_eq!(d.report.fallbacks, 0);
    assert!(d.report.l_tok > 0);
    assert!(
        d.trajectory.len() >= 2,
        "the agent moved: {:?}",
        d.trajectory
    );
    assert_eq!(d.trajectory[0].0, ep.start);
    assert_eq!(d.invalid_actions, 0);
    let cloud = out.cloud.expect("embedded cloud stats");
    assert_eq!(cloud.served, u64::from(d.report.planner_calls));
    assert_eq!(cloud.errors, 0);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn the_cloud_answers_several_robots_at_once() {
    let eps = episodes("r2r_val_seen", 8);
    let out = run_timed(eps, config(8, rules())).await;
    assert_eq!(out.driven.len(), 8);
    let calls: u32 = out.driven.iter().map(|(_, d)| d.report.planner_calls).sum();
    for (ep, d) in &out.driven {
        assert!(d.report_received && !d.timed_out, "{}", ep.instr_id);
        assert_eq!(d.report.fallbacks, 0, "{}", ep.instr_id);
        assert!(d.report.planner_calls >= 1);
    }
    let cloud = out.cloud.unwrap();
    assert_eq!(cloud.served, u64::from(calls));
    assert_eq!(cloud.errors, 0);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn replay_reproduces_a_recorded_run_exactly() {
    let dir = std::env::temp_dir().join(format!("sfco-e2e-replay-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("exchanges.jsonl");
    let _ = std::fs::remove_file(&file);
    let eps = episodes("r2r_val_seen", 3);
    let recorded = Arc::new(Recording::new(rules(), &file).unwrap());
    let first = run_timed(eps.clone(), config(1, recorded)).await;
    let replay = Arc::new(ReplayPlanner::load(&file).unwrap());
    assert!(!replay.is_empty());
    let second = run_timed(eps, config(1, replay)).await;
    for ((e1, a), (e2, b)) in first.driven.iter().zip(&second.driven) {
        assert_eq!(e1.instr_id, e2.instr_id);
        assert_eq!(a.trajectory, b.trajectory, "{}", e1.instr_id);
        assert_eq!(a.report.planner_calls, b.report.planner_calls);
        assert_eq!(a.report.l_tok, b.report.l_tok);
        assert_eq!(b.report.fallbacks, 0);
    }
    std::fs::remove_dir_all(&dir).ok();
}

/// A robot that is not the simulator: JSON in, action out.
#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn the_edge_accepts_json_detections_from_a_foreign_robot() {
    let port = net::free_port().unwrap();
    let open = |listen: Option<u16>, connect: &[u16]| {
        let cfg = net::loopback(listen, connect).unwrap();
        async move { zenoh::open(cfg).await.unwrap() }
    };
    let robot_s = open(Some(port), &[]).await;
    let cloud_s = open(None, &[port]).await;
    let edge_s = open(None, &[port]).await;
    let (stop_tx, stop_rx) = tokio::sync::watch::channel(false);
    let stopped = |mut rx: tokio::sync::watch::Receiver<bool>| async move {
        let _ = rx.wait_for(|s| *s).await;
    };
    let svc = sfco_cloud::service::ServiceConfig {
        replica: "json-test".into(),
        ..Default::default()
    };
    let cloud = tokio::spawn(sfco_cloud::service::serve(
        cloud_s.clone(),
        svc,
        rules(),
        stopped(stop_rx.clone()),
    ));
    let client = Arc::new(
        sfco_edge::client::PlanClient::new(
            edge_s.clone(),
            ClientConfig {
                fallback: false,
                ..Default::default()
            },
            None,
        )
        .await
        .unwrap(),
    );
    assert!(client.wait_for_replicas(1, Duration::from_secs(10)).await);
    let edge = tokio::spawn(sfco_edge::app::run(
        "py1".into(),
        CoreConfig::default(),
        false,
        edge_s.clone(),
        client.clone(),
        stopped(stop_rx.clone()),
    ));
    let actions = robot_s
        .declare_subscriber(keys::action("py1").unwrap())
        .await
        .unwrap();
    // Wait for the edge before talking to it.
    let alive = keys::edge_alive("py1").unwrap();
    let up = net::wait_for_token(&robot_s, &alive, Duration::from_secs(10))
        .await
        .unwrap();
    assert!(up, "edge liveliness token");
    let put_json = |key: String, bytes: Vec<u8>| {
        let s = robot_s.clone();
        async move {
            s.put(key, bytes)
                .encoding(Encoding::APPLICATION_JSON)
                .await
                .unwrap()
        }
    };
    let task = Task {
        robot: "py1".into(),
        episode: "json-1".into(),
        instruction: "Walk to the sofa and stop.".into(),
        kind: Default::default(),
    };
    put_json(
        keys::task("py1").unwrap(),
        wire::encode_json(&task).unwrap(),
    )
    .await;
    let det = Detections {
        robot: "py1".into(),
        step: 0,
        stamp_ns: 1,
        objects: vec![Detection {
            label: "couch".into(),
            score: 0.9,
            position_m: [6.0, 0.5, 0.0],
            dist_m: 6.02,
            bearing_rad: 0.083,
            elevation_rad: 0.0,
            track_id: None,
        }],
        detect_s: 0.01,
        vision_tokens: 0,
        scene: None,
    };
    let cands = Candidates {
        robot: "py1".into(),
        step: 0,
        stamp_ns: 1,
        at: "wp0".into(),
        candidates: vec![
            Candidate {
                id: "wp-ahead".into(),
                position_m: [2.0, 0.1, 0.0],
                dist_m: 2.0,
                bearing_rad: 0.05,
                elevation_rad: 0.0,
                view_labels: vec![],
                free_m: 0.0,
                scene: None,
            },
            Candidate {
                id: "wp-behind".into(),
                position_m: [-2.0, 0.0, 0.0],
                dist_m: 2.0,
                bearing_rad: 3.1,
                elevation_rad: 0.0,
                view_labels: vec![],
                free_m: 0.0,
                scene: None,
            },
        ],
    };
    // The robot publishes raw JSON text, as a Python node would.
    let det_json = String::from_utf8(wire::encode_json(&det).unwrap()).unwrap();
    assert!(det_json.contains(&format!(
        "\"version\":{}",
        sfco_shared::ROBOT_PROTOCOL_VERSION
    )));
    put_json(keys::detections("py1").unwrap(), det_json.into_bytes()).await;
    put_json(
        keys::candidates("py1").unwrap(),
        wire::encode_json(&cands).unwrap(),
    )
    .await;
    let sample = tokio::time::timeout(Duration::from_secs(20), actions.recv_async())
        .await
        .expect("an action in time")
        .unwrap();
    let action: Action = wire::decode(&sample.payload().to_bytes()).unwrap();
    assert_eq!((action.episode.as_str(), action.step), ("json-1", 0));
    match action.kind {
        ActionKind::MoveTo { candidate, .. } => assert_eq!(candidate, "wp-ahead"),
        ActionKind::Stop => panic!("the sofa is 6 m ahead: the edge should move towards it"),
    }
    let _ = stop_tx.send(true);
    let stats = tokio::time::timeout(Duration::from_secs(10), edge)
        .await
        .unwrap()
        .unwrap()
        .unwrap();
    assert_eq!(stats.bad_messages, 0);
    let served = tokio::time::timeout(Duration::from_secs(10), cloud)
        .await
        .unwrap()
        .unwrap()
        .unwrap();
    assert!(served.served >= 1);
    drop(client);
    for s in [robot_s, cloud_s, edge_s] {
        tokio::time::timeout(Duration::from_secs(10), s.close())
            .await
            .unwrap()
            .unwrap();
    }
}
