//! Cloud loss with external processes: `sfco-cloud` is killed (SIGKILL) in the middle of
//! an eval run and started again later. Every episode still completes (the edge retries,
//! then plans with its local fallback), the fallbacks are counted, and after the restart
//! the edge uses the cloud again without being restarted.

use sfco_edge::client::ClientConfig;
use sfco_edge::episode::CoreConfig;
use sfco_net as net;
use sfco_sim::config::{DetectorConfig, WorldConfig};
use sfco_sim::episodes::{load_split, SplitSpec};
use sfco_sim::sfco::{run, DriveConfig, RunConfig};
use sfco_sim::world::World;
use std::io::Read;
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

mod common;

fn cloud(hub: u16, stats: &Path) -> Child {
    cloud_replica("lossy", hub, stats)
}

/// An external `sfco-cloud` process serving as `replica`, a client of the hub.
fn cloud_replica(replica: &str, hub: u16, stats: &Path) -> Child {
    let bin = Path::new(env!("CARGO_BIN_EXE_sfco-sim")).with_file_name("sfco-cloud");
    assert!(
        bin.exists(),
        "build the workspace first: {} is missing",
        bin.display()
    );
    Command::new(bin)
        .args([
            "--replica",
            replica,
            "--no-multicast",
            "--listen",
            "tcp/127.0.0.1:0",
        ])
        .arg("--stats")
        .arg(stats)
        .arg("--connect")
        .arg(format!("tcp/127.0.0.1:{hub}"))
        .env("RUST_LOG", "warn")
        .stdout(Stdio::piped())
        .spawn()
        .unwrap()
}

const EPISODES: usize = 16;
const KILL_AT: usize = 3;
const RESTART_AT: usize = 8;

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn episodes_complete_through_a_cloud_outage_and_the_cloud_is_used_again() {
    let data = sfco_sim::data::resolve_data_dir(None).unwrap();
    let world = Arc::new(World::new(&data, WorldConfig::default()));
    let episodes: Vec<_> = load_split(&data, &SplitSpec::Named("r2r_val_seen".into()))
        .unwrap()
        .into_iter()
        .step_by(31)
        .take(EPISODES)
        .collect();

    // A hub the cloud processes connect to (the run's own sessions connect to it too).
    let hub_port = net::free_port().unwrap();
    let hub = zenoh::open(net::loopback(Some(hub_port), &[]).unwrap())
        .await
        .unwrap();
    let stats = common::stats_file().to_path_buf();
    let first = Arc::new(Mutex::new(Some(cloud(hub_port, &stats))));
    let second: Arc<Mutex<Option<Child>>> = Arc::new(Mutex::new(None));
    assert!(net::wait_for_token(
        &hub,
        &sfco_shared::keys::planner_alive("lossy").unwrap(),
        Duration::from_secs(30)
    )
    .await
    .unwrap());

    let fallback = sfco_edge::fallback_planner(Some(stats.as_path()), &Default::default()).unwrap();
    let cfg = RunConfig {
        robots: 1,
        core: CoreConfig::default(),
        client: ClientConfig {
            timeout_ms: 1_000,
            retries: 1,
            backoff_ms: 20,
            backoff_max_ms: 100,
            fallback: true,
        },
        drive: DriveConfig::default(),
        detector: DetectorConfig::default(),
        robot: sfco_sim::robot::RobotModel::preset(sfco_sim::robot::Preset::Ideal),
        seed: 1,
        oracle_moves: 0,
        first_moves: None,
        connect: vec![format!("tcp/127.0.0.1:{hub_port}")],
        planner: None,
        fallback: Some(fallback),
        recorder: None,
        config_files: Vec::new(),
    };
    let done = Arc::new(AtomicUsize::new(0));
    let (f, s, d) = (first.clone(), second.clone(), done.clone());
    let stats_again = stats.clone();
    let on_done = move |_: &sfco_sim::episodes::Episode, _: &sfco_sim::sfco::Driven| {
        let n = d.fetch_add(1, Ordering::SeqCst) + 1;
        if n == KILL_AT {
            if let Some(mut c) = f.lock().unwrap().take() {
                c.kill().unwrap(); // SIGKILL: no goodbye
                c.wait().unwrap();
            }
        }
        if n == RESTART_AT {
            *s.lock().unwrap() = Some(cloud(hub_port, &stats_again));
            // Give the new process time to load its statistics and announce itself.
            std::thread::sleep(Duration::from_secs(5));
        }
    };
    let out = tokio::time::timeout(
        Duration::from_secs(240),
        run(world, episodes.clone(), cfg, on_done),
    )
    .await
    .expect("run finished in time")
    .expect("run succeeded");

    assert_eq!(out.driven.len(), EPISODES);
    for (ep, d) in &out.driven {
        assert!(
            d.report_received && !d.timed_out,
            "{} did not complete",
            ep.instr_id
        );
    }
    let fallbacks: Vec<u32> = out.driven.iter().map(|(_, d)| d.report.fallbacks).collect();
    assert!(
        fallbacks[..KILL_AT - 1].iter().all(|&f| f == 0),
        "{fallbacks:?}"
    );
    assert!(
        fallbacks[KILL_AT..RESTART_AT].iter().all(|&f| f > 0),
        "the outage episodes fell back: {fallbacks:?}"
    );
    let tail = &out.driven[RESTART_AT + 1..];
    assert!(
        tail.iter()
            .all(|(_, d)| d.report.fallbacks == 0 && d.report.planner_calls > 0),
        "after the restart the cloud answers again: {fallbacks:?}"
    );

    let mut restarted = second.lock().unwrap().take().expect("restarted cloud");
    Command::new("kill")
        .args(["-TERM", &restarted.id().to_string()])
        .status()
        .unwrap();
    let status = restarted.wait().unwrap();
    let mut stdout = String::new();
    restarted
        .stdout
        .take()
        .unwrap()
        .read_to_string(&mut stdout)
        .unwrap();
    assert!(status.success(), "{stdout}");
    let stats: serde_json::Value = serde_json::from_str(stdout.lines().last().unwrap()).unwrap();
    let served_after: u32 = tail.iter().map(|(_, d)| d.report.planner_calls).sum();
    assert!(
        stats["served"].as_u64().unwrap() >= u64::from(served_after),
        "{stats}"
    );
    hub.close().await.unwrap();
}

/// Runs `episodes` against an external cloud at `hub`; with `kill_after`, the cloud is
/// SIGKILLed once that many episodes are done (so the kill always falls inside the run,
/// after the edge has seen the cloud). Returns the wall time and the episodes that fell
/// back.
async fn timed_run(
    world: Arc<World>,
    episodes: Vec<sfco_sim::episodes::Episode>,
    hub_port: u16,
    stats: &Path,
    kill_after: Option<usize>,
) -> (Duration, usize) {
    let hub = zenoh::open(net::loopback(Some(hub_port), &[]).unwrap())
        .await
        .unwrap();
    let replica = format!("timed{}", hub_port);
    let mut cloud = cloud_replica(&replica, hub_port, stats);
    assert!(net::wait_for_token(
        &hub,
        &sfco_shared::keys::planner_alive(&replica).unwrap(),
        Duration::from_secs(30)
    )
    .await
    .unwrap());
    let cfg = RunConfig {
        robots: 8,
        core: CoreConfig::default(),
        client: ClientConfig::default(),
        drive: DriveConfig::default(),
        detector: DetectorConfig::default(),
        robot: sfco_sim::robot::RobotModel::preset(sfco_sim::robot::Preset::Ideal),
        seed: 1,
        oracle_moves: 0,
        first_moves: None,
        connect: vec![format!("tcp/127.0.0.1:{hub_port}")],
        planner: None,
        fallback: Some(sfco_edge::fallback_planner(Some(stats), &Default::default()).unwrap()),
        recorder: None,
        config_files: Vec::new(),
    };
    let pid = cloud.id();
    let done = AtomicUsize::new(0);
    let on_done = move |_: &sfco_sim::episodes::Episode, _: &sfco_sim::sfco::Driven| {
        let n = done.fetch_add(1, Ordering::SeqCst) + 1;
        if Some(n) == kill_after {
            // SIGKILL: no goodbye.
            let _ = Command::new("kill")
                .args(["-KILL", &pid.to_string()])
                .status();
        }
    };
    let t0 = std::time::Instant::now();
    let out = tokio::time::timeout(Duration::from_secs(600), run(world, episodes, cfg, on_done))
        .await
        .expect("run finished in time")
        .expect("run succeeded");
    let wall = t0.elapsed();
    let _ = cloud.kill();
    let _ = cloud.wait();
    hub.close().await.unwrap();
    assert!(out
        .driven
        .iter()
        .all(|(_, d)| d.report_received && !d.timed_out));
    let fell_back = out
        .driven
        .iter()
        .filter(|(_, d)| d.report.fallbacks > 0)
        .count();
    (wall, fell_back)
}

/// Degraded mode costs no time: a run whose cloud is SIGKILLed early takes at most twice
/// the wall time of the same run with a healthy cloud (the fallback answers at once while
/// liveliness shows no replica, instead of waiting through backoffs). The episode count
/// can be raised with `SFCO_DEGRADED_EPISODES` (the README's figure uses 2,000).
#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn a_dead_cloud_costs_at_most_twice_the_wall_time_of_a_healthy_one() {
    let n: usize = std::env::var("SFCO_DEGRADED_EPISODES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(300);
    let data = sfco_sim::data::resolve_data_dir(None).unwrap();
    let world = Arc::new(World::new(&data, WorldConfig::default()));
    let episodes: Vec<_> = load_split(&data, &SplitSpec::Named("r2r_train".into()))
        .unwrap()
        .into_iter()
        .take(n)
        .collect();
    let stats = common::stats_file().to_path_buf();
    let (healthy, healthy_fb) = timed_run(
        world.clone(),
        episodes.clone(),
        net::free_port().unwrap(),
        &stats,
        None,
    )
    .await;
    // Early in the run: after a tenth of the episodes.
    let kill_after = (n / 10).max(1);
    let (killed, killed_fb) = timed_run(
        world,
        episodes,
        net::free_port().unwrap(),
        &stats,
        Some(kill_after),
    )
    .await;
    let ratio = killed.as_secs_f64() / healthy.as_secs_f64();
    eprintln!(
        "{n} episodes: healthy {healthy:?} ({healthy_fb} fell back), cloud killed after \
         {kill_after} episodes: {killed:?} ({killed_fb} fell back), ratio {ratio:.2}"
    );
    assert_eq!(healthy_fb, 0, "the healthy run never fell back");
    assert!(
        killed_fb > n / 2,
        "most episodes ran after the kill: {killed_fb}"
    );
    assert!(
        ratio <= 2.0,
        "degraded run {killed:?} vs healthy {healthy:?}: x{ratio:.2}"
    );
}

/// The edge's fallback planner plans with the rules it is given (`sfco-edge` and
/// `sfco-sim` give it the edge config's `[fallback_rules]`), not with built-in settings.
#[test]
fn the_fallback_planner_plans_with_the_rules_it_is_given() {
    use sfco_shared::msg::{PlanOptions, PlanRequest, Trigger};
    let req = PlanRequest {
        robot: "r1".into(),
        episode: "e1".into(),
        request_id: 1,
        step: 0,
        trigger: Trigger::Initial,
        instruction: "Walk past the sofa, through the doorway, up the stairs, past the \
                      piano and stop at the bed."
            .into(),
        history: vec![],
        perceived: vec![],
        options: PlanOptions::default(),
        world: None,
    };
    let stats = common::stats_file();
    let chain = |cfg: &sfco_planner::RulesConfig| {
        let planner = sfco_edge::fallback_planner(Some(stats), cfg).unwrap();
        planner.plan(&req).unwrap().chain.len()
    };
    let default = chain(&Default::default());
    assert!(
        default > 2,
        "the instruction names five landmarks: {default}"
    );
    let short = sfco_planner::RulesConfig {
        max_chain: 2,
        ..Default::default()
    };
    assert_eq!(chain(&short), 2);
}
