//! The agent knows only what a robot could: every message the simulated robots publish
//! during an eval (task, detections, candidates), taken off Zenoh and decoded, and every
//! plan request the cloud is asked carry no dataset id: not an episode's `instr_id`, nor
//! its path id, nor a REVERIE object id (the answer of a REVERIE episode is in its id).

use sfco_cloud::backend::{Backend, PlanFuture};
use sfco_cloud::service::{self, ServiceConfig};
use sfco_edge::client::ClientConfig;
use sfco_edge::episode::CoreConfig;
use sfco_net as net;
use sfco_shared::msg::{Candidates, Detections, PlanRequest, Task};
use sfco_shared::wire;
use sfco_sim::config::{DetectorConfig, WorldConfig};
use sfco_sim::episodes::{load_split, Episode, SplitSpec};
use sfco_sim::sfco::{run, DriveConfig, RunConfig};
use sfco_sim::world::World;
use std::collections::BTreeSet;
use std::sync::{Arc, Mutex};
use std::time::Duration;

/// Every put heard: its key and payload.
type Heard = Arc<Mutex<Vec<(String, Vec<u8>)>>>;

/// The rules planner, keeping every request it is asked.
struct Keeping {
    inner: Arc<dyn Backend>,
    asked: Arc<Mutex<Vec<PlanRequest>>>,
}

impl Backend for Keeping {
    fn name(&self) -> String {
        self.inner.name()
    }

    fn plan<'a>(&'a self, req: &'a PlanRequest) -> PlanFuture<'a> {
        self.asked.lock().unwrap().push(req.clone());
        self.inner.plan(req)
    }
}

fn episodes(data: &std::path::Path, split: &str, n: usize) -> Vec<Episode> {
    let all = load_split(data, &SplitSpec::Named(split.into())).unwrap();
    let step = all.len() / n;
    all.into_iter().step_by(step).take(n).collect()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn what_the_edge_and_the_cloud_receive_names_no_dataset_id() {
    let data = sfco_sim::data::resolve_data_dir(None).unwrap();
    let world = Arc::new(World::new(&data, WorldConfig::default()));
    let mut eps = episodes(&data, "reverie_val_seen", 8);
    eps.extend(episodes(&data, "r2r_val_seen", 4));

    // A hub that hosts the cloud and hears every put on the robots' keys.
    let hub_port = net::free_port().unwrap();
    let hub = zenoh::open(net::loopback(Some(hub_port), &[]).unwrap())
        .await
        .unwrap();
    let heard: Heard = Arc::default();
    let h = heard.clone();
    let _sub = hub
        .declare_subscriber("sfco/robot/**")
        .callback(move |s| {
            let bytes = s.payload().to_bytes().to_vec();
            h.lock().unwrap().push((s.key_expr().to_string(), bytes));
        })
        .await
        .unwrap();
    let asked: Arc<Mutex<Vec<PlanRequest>>> = Arc::default();
    let rules = sfco_cloud::rules_backend(
        sfco_sim::stats::train_stats(&data).unwrap(),
        Default::default(),
    )
    .unwrap();
    let planner = Arc::new(Keeping {
        inner: Arc::new(rules),
        asked: asked.clone(),
    });
    let (stop_tx, mut stop_rx) = tokio::sync::watch::channel(false);
    let cloud = tokio::spawn(service::serve(
        hub.clone(),
        ServiceConfig {
            replica: "honest".into(),
            ..ServiceConfig::default()
        },
        planner,
        async move {
            let _ = stop_rx.wait_for(|s| *s).await;
        },
    ));
    assert!(net::wait_for_token(
        &hub,
        &sfco_shared::keys::planner_alive("honest").unwrap(),
        Duration::from_secs(10)
    )
    .await
    .unwrap());

    let cfg = RunConfig {
        robots: 2,
        core: CoreConfig::default(),
        client: ClientConfig {
            timeout_ms: 5_000,
            fallback: false,
            ..ClientConfig::default()
        },
        drive: DriveConfig::default(),
        detector: DetectorConfig::default(),
        robot: sfco_sim::robot::RobotModel::preset(sfco_sim::robot::Preset::Ideal),
        seed: 3,
        oracle_moves: 0,
        first_moves: None,
        connect: vec![format!("tcp/127.0.0.1:{hub_port}")],
        planner: None,
        fallback: None,
        recorder: None,
        config_files: Vec::new(),
    };
    let out = tokio::time::timeout(
        Duration::from_secs(240),
        run(world.clone(), eps.clone(), cfg, |_, _| {}),
    )
    .await
    .expect("run finished in time")
    .expect("run succeeded");
    let _ = stop_tx.send(true);
    tokio::time::timeout(Duration::from_secs(10), cloud)
        .await
        .expect("cloud stopped")
        .unwrap()
        .unwrap();
    hub.close().await.unwrap();

    // What would name the dataset: the episodes' ids and path ids, and every REVERIE
    // object id of their scans.
    let instr_ids: Vec<&str> = eps.iter().map(|e| e.instr_id.as_str()).collect();
    let path_ids: Vec<String> = eps.iter().map(|e| format!("{}_", e.path_id)).collect();
    let mut object_ids = BTreeSet::new();
    for e in &eps {
        object_ids.extend(world.scan(&e.scan).unwrap().objects.keys().cloned());
    }
    let agent_ids: BTreeSet<&str> = out
        .driven
        .iter()
        .map(|(_, d)| d.agent_episode.as_str())
        .collect();
    assert_eq!(agent_ids.len(), eps.len(), "one opaque id per episode");
    let names_dataset = |text: &str| {
        instr_ids.iter().any(|i| text.contains(i)) || path_ids.iter().any(|p| text.contains(p))
    };

    let heard = heard.lock().unwrap();
    let (mut tasks, mut detections, mut candidates, mut tracks) = (0, 0, 0, 0);
    for (key, bytes) in heard.iter() {
        let raw = String::from_utf8_lossy(bytes);
        assert!(!names_dataset(&raw), "{key} carries a dataset id: {raw}");
        if key.ends_with("/task") {
            let t: Task = wire::decode(bytes).unwrap();
            assert!(agent_ids.contains(t.episode.as_str()), "{}", t.episode);
            assert!(!names_dataset(&t.episode));
            tasks += 1;
        } else if key.ends_with("/detections") {
            let d: Detections = wire::decode(bytes).unwrap();
            for o in &d.objects {
                let id = o.track_id.as_deref().unwrap_or_default();
                assert!(
                    !object_ids.contains(id),
                    "track id {id} is a REVERIE object id"
                );
                tracks += 1;
            }
            detections += 1;
        } else if key.ends_with("/candidates") {
            let c: Candidates = wire::decode(bytes).unwrap();
            assert!(c.candidates.iter().all(|c| !names_dataset(&c.id)));
            candidates += 1;
        }
    }
    assert_eq!(tasks, eps.len());
    assert!(detections > eps.len() && candidates > eps.len() && tracks > 0);

    let asked = asked.lock().unwrap();
    assert!(asked.len() >= eps.len(), "{} plan requests", asked.len());
    for req in asked.iter() {
        assert!(agent_ids.contains(req.episode.as_str()));
        let json = serde_json::to_string(req).unwrap();
        assert!(
            !names_dataset(&json),
            "a plan request names the dataset: {json}"
        );
    }
}
