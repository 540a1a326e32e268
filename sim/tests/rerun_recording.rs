//! A recorded SFCo-Nav episode, read back with rerun's own decoder.

use sfco_edge::client::ClientConfig;
use sfco_edge::core::CoreConfig;
use sfco_edge::recorder::{RecordArgs, Recorder};
use sfco_sim::config::{DetectorConfig, WorldConfig};
use sfco_sim::episodes::{load_split, Episode, SplitSpec};
use sfco_sim::sfco::{run, DriveConfig, RunConfig, RunOutput};
use sfco_sim::world::World;
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Duration;

fn data() -> PathBuf {
    sfco_sim::data::resolve_data_dir(None).expect("benchmark data in ../shared/data")
}

fn config(recorder: Option<Recorder>) -> RunConfig {
    let rules = sfco_cloud::rules_backend(
        sfco_sim::stats::train_stats(&data()).unwrap(),
        Default::default(),
    )
    .expect("rules");
    RunConfig {
        robots: 1,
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
        seed: 7,
        connect: vec![],
        planner: Some(Arc::new(rules)),
        fallback: None,
        recorder,
    }
}

fn episode() -> Episode {
    load_split(&data(), &SplitSpec::Named("r2r_val_seen".into()))
        .expect("split")
        .remove(0)
}

async fn run_one(recorder: Option<Recorder>) -> RunOutput {
    let world = Arc::new(World::new(data(), WorldConfig::default()));
    tokio::time::timeout(
        Duration::from_secs(120),
        run(world, vec![episode()], config(recorder), |_, _| {}),
    )
    .await
    .expect("run finished in time")
    .expect("run succeeded")
}

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("sfco-rrd-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("temp dir");
    dir
}

/// Per entity path: rows, and the `step` values of its temporal rows.
#[derive(Debug, Default)]
struct Entity {
    rows: usize,
    static_rows: usize,
    steps: Vec<i64>,
}

fn read_rrd(path: &Path) -> (BTreeSet<String>, BTreeMap<String, Entity>) {
    let file = std::fs::File::open(path).expect("rrd exists");
    let decoder =
        re_log_encoding::DecoderApp::decode_eager(std::io::BufReader::new(file)).expect("rrd");
    let mut apps = BTreeSet::new();
    let mut entities: BTreeMap<String, Entity> = BTreeMap::new();
    for msg in decoder {
        let msg = msg.expect("message decodes");
        if let re_log_types::LogMsg::ArrowMsg(store, arrow) = msg {
            apps.insert(store.application_id().to_string());
            let chunk = re_chunk::Chunk::from_arrow_msg(&arrow).expect("chunk");
            let e = entities.entry(chunk.entity_path().to_string()).or_default();
            e.rows += chunk.num_rows();
            if chunk.is_static() {
                e.static_rows += chunk.num_rows();
            }
            for (name, col) in chunk.timelines() {
                if name.as_str() == "step" {
                    e.steps.extend_from_slice(col.times_raw());
                }
            }
        }
    }
    (apps, entities)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn one_recorded_episode_reads_back_with_every_entity() {
    let dir = temp_dir("on");
    let path = dir.join("episode.rrd");
    let recorder = Recorder::open(&RecordArgs {
        rrd: Some(path.clone()),
        ..RecordArgs::default()
    })
    .expect("recorder opens")
    .expect("recording is on");
    let out = run_one(Some(recorder)).await;
    let (ep, driven) = &out.driven[0];
    assert!(driven.report_received && !driven.timed_out);
    let (apps, entities) = read_rrd(&path);
    assert_eq!(apps, BTreeSet::from(["sfco_nav".to_owned()]));

    let id = &ep.instr_id;
    for leaf in [
        "task",
        "world/nav_graph",
        "world/nav_graph/edges",
        "world/goal",
        "world/trajectory",
        "world/trajectory/current",
        "world/objects",
        "graph/perceived",
        "graph/imagined",
        "bridge/confidence",
        "bridge/psi_a",
        "bridge/psi_u",
        "bridge/threshold",
        "bridge/trigger",
        "plan/chain",
        "plan/reasoning",
        "planner/latency_ms",
        "planner/tokens",
        "cloud/requests",
        "cloud/latency_ms",
        "cloud/tokens",
    ] {
        let p = format!("/{id}/{leaf}");
        assert!(
            entities.get(&p).is_some_and(|e| e.rows > 0),
            "{p} missing; recorded: {:?}",
            entities.keys().collect::<Vec<_>>()
        );
    }
    assert!(entities[&format!("/{id}/world/nav_graph")].static_rows > 0);

    // One observation per step the simulator drove, plus the final position.
    let mut traj = entities[&format!("/{id}/world/trajectory")].steps.clone();
    traj.sort_unstable();
    let steps = traj.len() as i64 - 1;
    assert!(steps >= 1, "the agent moved");
    assert_eq!(traj, (0..=steps).collect::<Vec<_>>());
    // Exactly one confidence value per step, on steps 0..steps.
    let conf = &entities[&format!("/{id}/bridge/confidence")];
    let mut conf_steps = conf.steps.clone();
    conf_steps.sort_unstable();
    assert_eq!(conf.rows, steps as usize);
    assert_eq!(conf_steps, (0..steps).collect::<Vec<_>>());
    // One plan per planner call, the first on step 0.
    let plans = &entities[&format!("/{id}/plan/chain")];
    assert_eq!(plans.rows, driven.report.planner_calls as usize);
    assert!(plans.steps.contains(&0));

    let _ = std::fs::remove_dir_all(&dir);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn recording_off_writes_nothing() {
    let dir = temp_dir("off");
    let args = RecordArgs::default();
    assert!(!args.is_on());
    let recorder = Recorder::open(&args).expect("no error");
    assert!(recorder.is_none());
    let out = run_one(recorder).await;
    assert!(out.driven[0].1.report_received);
    let written: Vec<_> = std::fs::read_dir(&dir).expect("dir").collect();
    assert!(written.is_empty(), "{written:?}");
    let _ = std::fs::remove_dir_all(&dir);
}
