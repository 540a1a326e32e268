//! Recorded SFCo-Nav episodes, read back with rerun's own decoder: one file per episode
//! (`--rrd-dir`), a chosen few (`--rrd-episodes`), several in one file (one tab each),
//! each with its layout (blueprint) and the story of its wrong turns.

use sfco_edge::client::ClientConfig;
use sfco_edge::episode::CoreConfig;
use sfco_record::{episode_file, RecordArgs, Recorder, RecorderConfig};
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
        robot: sfco_sim::robot::RobotModel::preset(sfco_sim::robot::Preset::Ideal),
        seed: 7,
        oracle_moves: 0,
        first_moves: None,
        connect: vec![],
        planner: Some(Arc::new(rules)),
        fallback: None,
        recorder,
        config_files: Vec::new(),
    }
}

/// The first two episodes of R2R val-seen: the first keeps to its route, the second
/// leaves it (with the default config and seed 7).
fn episodes() -> Vec<Episode> {
    let mut eps = load_split(&data(), &SplitSpec::Named("r2r_val_seen".into())).expect("split");
    eps.truncate(2);
    eps
}

async fn run_all(recorder: Option<Recorder>) -> RunOutput {
    let world = Arc::new(World::new(data(), WorldConfig::default()));
    tokio::time::timeout(
        Duration::from_secs(120),
        run(world, episodes(), config(recorder), |_, _| {}),
    )
    .await
    .expect("run finished in time")
    .expect("run succeeded")
}

fn open(args: RecordArgs) -> Recorder {
    Recorder::open(&args, &RecorderConfig::default())
        .expect("recorder opens")
        .expect("recording is on")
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
    /// `(step, value)` of its `Scalars` rows.
    scalars: Vec<(i64, f64)>,
}

/// What a file holds: application ids, entities of the recording, entity paths of the
/// blueprint, and whether a blueprint was activated.
#[derive(Debug, Default)]
struct Rrd {
    apps: BTreeSet<String>,
    entities: BTreeMap<String, Entity>,
    blueprint: BTreeSet<String>,
    activated: bool,
}

fn read_rrd(path: &Path) -> Rrd {
    let file = std::fs::File::open(path).expect("rrd exists");
    let decoder =
        re_log_encoding::DecoderApp::decode_eager(std::io::BufReader::new(file)).expect("rrd");
    let scalars = rerun::Scalars::descriptor_scalars().component;
    let mut out = Rrd::default();
    for msg in decoder {
        match msg.expect("message decodes") {
            re_log_types::LogMsg::ArrowMsg(store, arrow) => {
                let chunk = re_chunk::Chunk::from_arrow_msg(&arrow).expect("chunk");
                if store.kind() == re_log_types::StoreKind::Blueprint {
                    out.blueprint.insert(chunk.entity_path().to_string());
                    continue;
                }
                out.apps.insert(store.application_id().to_string());
                let e = out
                    .entities
                    .entry(chunk.entity_path().to_string())
                    .or_default();
                e.rows += chunk.num_rows();
                if chunk.is_static() {
                    e.static_rows += chunk.num_rows();
                }
                for (name, col) in chunk.timelines() {
                    if name.as_str() == "step" {
                        e.steps.extend_from_slice(col.times_raw());
                        let values = chunk.iter_slices::<f64>(scalars);
                        for (t, v) in col.times_raw().iter().zip(values) {
                            e.scalars.extend(v.iter().map(|x| (*t, *x)));
                        }
                    }
                }
            }
            re_log_types::LogMsg::BlueprintActivationCommand(cmd) => {
                out.activated |= cmd.make_active && cmd.make_default;
            }
            re_log_types::LogMsg::SetStoreInfo(_) => {}
        }
    }
    out
}

impl Entity {
    fn temporal(&self) -> usize {
        self.rows - self.static_rows
    }
}

impl Rrd {
    fn entity(&self, p: &str) -> &Entity {
        self.entities.get(p).unwrap_or_else(|| {
            panic!(
                "{p} missing; recorded: {:?}",
                self.entities.keys().collect::<Vec<_>>()
            )
        })
    }

    /// Blueprint views (`/view/<uuid>` with a view blueprint) and containers.
    fn views(&self) -> usize {
        self.blueprint
            .iter()
            .filter(|p| p.starts_with("/view/") && p.matches('/').count() == 2)
            .count()
    }

    fn containers(&self) -> usize {
        self.blueprint
            .iter()
            .filter(|p| p.starts_with("/container/"))
            .count()
    }
}

/// Views in one episode's layout (see `sfco_record::blueprint`).
const VIEWS_PER_EPISODE: usize = 10;
/// Containers in one episode's layout.
const CONTAINERS_PER_EPISODE: usize = 6;

/// Every entity of an episode is there, and its story adds up: the candidates have
/// scores, and the route marker sits on the first step more than 3 m off the route.
/// Returns whether the episode left its route.
fn check_episode(rrd: &Rrd, id: &str, planner_calls: u32) -> bool {
    for leaf in [
        "task",
        "outcome",
        "events",
        "world/nav_graph",
        "world/nav_graph/edges",
        "world/start",
        "world/goal",
        "world/reference",
        "world/trajectory",
        "world/trajectory/current",
        "world/agent",
        "world/agent/heading",
        "world/agent/candidates",
        "world/agent/candidates/rays",
        "world/objects",
        "route/off_path_m",
        "route/limit_m",
        "graph/perceived",
        "graph/imagined",
        "bridge/confidence",
        "bridge/alignment",
        "bridge/psi_a",
        "bridge/psi_u",
        "bridge/threshold",
        "bridge/trigger",
        "bridge/requests",
        "decision",
        "plan/chain",
        "plan/reasoning",
        "planner/latency_ms",
        "planner/tokens",
        "cloud/requests",
        "cloud/latency_ms",
        "cloud/tokens",
    ] {
        let p = format!("/{id}/{leaf}");
        assert!(rrd.entity(&p).rows > 0, "{p} is empty");
    }
    let e = |leaf: &str| rrd.entity(&format!("/{id}/{leaf}"));
    assert!(e("world/nav_graph").static_rows > 0);
    assert!(e("outcome").static_rows > 0);

    // One observation per step the simulator drove, plus the final position; the pose
    // and heading on every one of them.
    let mut traj = e("world/trajectory").steps.clone();
    traj.sort_unstable();
    let steps = traj.len() as i64 - 1;
    assert!(steps >= 1, "the agent moved");
    assert_eq!(traj, (0..=steps).collect::<Vec<_>>());
    let mut heading = e("world/agent/heading").steps.clone();
    heading.sort_unstable();
    assert_eq!(heading, traj);
    // Exactly one confidence value per step, on steps 0..steps.
    let conf = e("bridge/confidence");
    let mut conf_steps = conf.steps.clone();
    conf_steps.sort_unstable();
    assert_eq!(conf.temporal(), steps as usize);
    assert_eq!(conf_steps, (0..steps).collect::<Vec<_>>());
    // The trigger's C_t (the learned trigger's 1 - P(off the route), by default) is a
    // probability, logged beside the bridge's own alignment at every step.
    let alignment: std::collections::HashMap<i64, f64> =
        e("bridge/alignment").scalars.iter().copied().collect();
    assert_eq!(alignment.len(), conf.temporal());
    for &(t, c) in &conf.scalars {
        assert!(alignment.contains_key(&t), "step {t}: no alignment");
        assert!(
            (0.0..=1.0).contains(&c),
            "step {t}: C_t {c} is not a probability"
        );
    }
    // One reasoning per planner call, the first on step 0.
    let plans = e("plan/reasoning");
    assert_eq!(plans.temporal(), planner_calls as usize);
    assert!(plans.steps.contains(&0));
    // One request mark per request (a request can still be in flight at the end).
    assert_eq!(
        e("bridge/requests").temporal(),
        e("bridge/trigger").temporal()
    );
    assert!(e("bridge/requests").temporal() >= planner_calls as usize);
    // A low-confidence request goes out at C_t <= tau only (other requests mark 1).
    let tau: std::collections::HashMap<i64, f64> =
        e("bridge/threshold").scalars.iter().copied().collect();
    let c_t: std::collections::HashMap<i64, f64> = conf.scalars.iter().copied().collect();
    for &(t, mark) in &e("bridge/requests").scalars {
        if mark < 1.0 {
            let (c, limit) = (c_t[&t], tau[&t]);
            assert!(
                c <= limit + 1e-9,
                "step {t}: a request at C_t {c} over tau {limit}"
            );
        }
    }
    // Candidates and a decision table every acted step (cleared at the end).
    assert!(e("decision").temporal() >= steps as usize);
    assert!(e("world/agent/candidates").temporal() > steps as usize);

    // The route: a distance per position; the marker on the first one past 3 m.
    let mut off = e("route/off_path_m").scalars.clone();
    off.sort_by_key(|(t, _)| *t);
    assert_eq!(off.len(), traj.len());
    assert_eq!(off[0].1, 0.0, "the start is on the route");
    let first_off = off.iter().find(|(_, d)| *d > 3.0).map(|(t, _)| *t);
    match first_off {
        Some(step) => {
            assert_eq!(e("route/left_at").steps, vec![step]);
            assert_eq!(e("world/left_route").steps, vec![step]);
            true
        }
        None => {
            assert!(!rrd
                .entities
                .contains_key(&format!("/{id}/world/left_route")));
            assert_eq!(e("route/left_at").temporal(), 0);
            false
        }
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn one_file_per_episode_each_with_its_layout_and_story() {
    let base = temp_dir("dir");
    // A folder that does not exist yet: it is created.
    let dir = base.join("new/folder");
    let recorder = open(RecordArgs {
        rrd_dir: Some(dir.clone()),
        ..RecordArgs::default()
    });
    let out = run_all(Some(recorder)).await;
    let mut files: Vec<String> = std::fs::read_dir(&dir)
        .expect("dir")
        .map(|f| f.expect("entry").file_name().to_string_lossy().into_owned())
        .collect();
    files.sort();
    let mut expected: Vec<String> = out
        .driven
        .iter()
        .map(|(e, _)| episode_file(&e.instr_id))
        .collect();
    expected.sort();
    assert_eq!(files, expected);

    let mut left = 0;
    for (ep, driven) in &out.driven {
        assert!(driven.report_received && !driven.timed_out);
        let rrd = read_rrd(&dir.join(episode_file(&ep.instr_id)));
        assert_eq!(rrd.apps, BTreeSet::from(["sfco_nav".to_owned()]));
        // Only this episode in its file.
        assert!(
            rrd.entities
                .keys()
                .all(|p| p.starts_with(&format!("/{}/", ep.instr_id)) || p == "/__properties"),
            "{:?}",
            rrd.entities.keys().collect::<Vec<_>>()
        );
        // Its layout: a blueprint store with the viewport, the panels, one episode's
        // views and containers, activated.
        assert!(rrd.activated, "no blueprint activation");
        for p in ["/viewport", "/time_panel"] {
            assert!(rrd.blueprint.contains(p), "{p}: {:?}", rrd.blueprint);
        }
        assert_eq!(rrd.views(), VIEWS_PER_EPISODE, "{:?}", rrd.blueprint);
        assert_eq!(rrd.containers(), CONTAINERS_PER_EPISODE);
        assert!(rrd.blueprint.iter().any(|p| p.ends_with("/EyeControls3D")));
        left += usize::from(check_episode(
            &rrd,
            &ep.instr_id,
            driven.report.planner_calls,
        ));
    }
    assert!(left > 0, "no test episode leaves its route: pick another");

    // Recording changes nothing the agent does.
    let plain = run_all(None).await;
    for ((_, a), (_, b)) in out.driven.iter().zip(&plain.driven) {
        assert_eq!(a.trajectory, b.trajectory);
    }
    let _ = std::fs::remove_dir_all(&base);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn only_the_episodes_asked_for_are_recorded() {
    let dir = temp_dir("only");
    let wanted = episodes()[1].instr_id.clone();
    let recorder = open(RecordArgs {
        rrd_dir: Some(dir.clone()),
        rrd_episodes: vec![wanted.clone()],
        ..RecordArgs::default()
    });
    let out = run_all(Some(recorder)).await;
    assert_eq!(out.driven.len(), 2, "both episodes still run");
    let files: Vec<String> = std::fs::read_dir(&dir)
        .expect("dir")
        .map(|f| f.expect("entry").file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(files, vec![episode_file(&wanted)]);
    let rrd = read_rrd(&dir.join(episode_file(&wanted)));
    assert!(rrd.entities.contains_key(&format!("/{wanted}/decision")));
    let _ = std::fs::remove_dir_all(&dir);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn several_episodes_in_one_file_get_one_tab_each() {
    let base = temp_dir("one");
    let path = base.join("missing/run.rrd");
    let out = run_all(Some(open(RecordArgs {
        rrd: Some(path.clone()),
        ..RecordArgs::default()
    })))
    .await;
    let rrd = read_rrd(&path);
    for (ep, driven) in &out.driven {
        check_episode(&rrd, &ep.instr_id, driven.report.planner_calls);
    }
    assert!(rrd.activated);
    assert_eq!(rrd.views(), 2 * VIEWS_PER_EPISODE);
    // Each episode's containers, and the tabs above them.
    assert_eq!(rrd.containers(), 2 * CONTAINERS_PER_EPISODE + 1);
    let _ = std::fs::remove_dir_all(&base);
}
