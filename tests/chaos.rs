//! The fleet survives its router: the real `zenohd` (see `common/zenohd.rs`), two
//! `sfco-cloud` replicas and two `sfco-edge` robots, each a client of the router, each
//! robot played by `sfco-sim serve` over stretches of R2R val-seen. Mid-run the router is
//! SIGKILLed and started again on the same port.
//!
//! Each edge is a peer that connects to the router and listens on a loopback port of its
//! own, where its simulator (and this test's watcher) connect as clients: killing the
//! router cuts edge <-> cloud only, as on a robot whose sensors sit next to its edge (a
//! client cannot take clients in zenoh 1.10: "north-north client-client configuration").
//! robot1 speaks the native keys; robot2 is a ROS 2 robot (`--ros2` on both sides) whose
//! `/diagnostics` the test reads too.
//!
//! Checked: every episode of every stretch completes; each edge goes degraded (its stats
//! queryable, `sfco-cloud status` asked on the robot's own link, and robot2's
//! `/diagnostics`) within 2 s of the kill and plans locally while the router is down; its
//! requests are answered by the cloud again within 5 s of the restart, and the status
//! through the router shows it not degraded again. Loopback only, free ports, multicast
//! scouting off, every wait bounded, every process killed on drop. The figures are
//! printed (`--nocapture`).

#[path = "common/procs.rs"]
mod procs;
#[path = "common/zenohd.rs"]
mod zenohd;

use procs::{bin, Guard};
use serde_json::Value;
use sfco_ros2::msgs::{DiagnosticArray, RosMessage};
use sfco_shared::stats::RobotStats;
use std::path::Path;
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// Episodes per `sfco-sim serve` run: one stretch, about a second of driving.
const STRETCH: usize = 20;
/// How long the router stays down.
const OUTAGE: Duration = Duration::from_millis(3_200);
/// The bounds under test.
const DEGRADED_WITHIN: Duration = Duration::from_secs(2);
const RECOVERED_WITHIN: Duration = Duration::from_secs(5);

/// A log file in `dir` (appended to), for a process's stderr.
fn log(dir: &Path, name: &str) -> std::fs::File {
    std::fs::create_dir_all(dir).unwrap();
    std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(dir.join(format!("{name}.log")))
        .unwrap()
}

/// Sets its flag when dropped: the players stop (and kill their simulator) when the
/// test fails.
struct SetOnDrop(Arc<AtomicBool>);

impl Drop for SetOnDrop {
    fn drop(&mut self) {
        self.0.store(true, Ordering::SeqCst);
    }
}

fn endpoint(port: u16) -> String {
    format!("tcp/127.0.0.1:{port}")
}

fn replica(id: &str, router: u16, logs: &Path) -> Guard {
    Guard::spawn(
        Command::new(bin("sfco-cloud"))
            .args(["--replica", id, "--mode", "client", "--no-multicast"])
            .args(["--connect", &endpoint(router)])
            .env("RUST_LOG", "warn")
            .stdout(Stdio::null())
            .stderr(log(logs, id)),
    )
}

/// An edge: a peer of the router that listens on its own port for its robot. Gossip is
/// off, as between robots on machines of their own: the two edges do not link up.
fn edge(robot: &Robot, router: u16, logs: &Path) -> Guard {
    let config = logs.join("edge.json5");
    std::fs::write(&config, "{ scouting: { gossip: { enabled: false } } }").unwrap();
    let mut cmd = Command::new(bin("sfco-edge"));
    cmd.args(["--robot", robot.id, "--no-multicast"])
        .arg("--zenoh-config")
        .arg(&config)
        .args(["--listen", &endpoint(robot.port)])
        .args(["--connect", &endpoint(router)])
        .args(robot.ros2_args())
        .env("RUST_LOG", "warn")
        .stdout(Stdio::null())
        .stderr(log(logs, &format!("edge-{}", robot.id)));
    Guard::spawn(&mut cmd)
}

struct Robot {
    id: &'static str,
    /// The edge's own loopback port.
    port: u16,
    ros2: bool,
    /// The first episode of its first stretch.
    skip: usize,
}

impl Robot {
    fn ros2_args(&self) -> Vec<String> {
        match self.ros2 {
            true => vec![
                "--ros2".into(),
                "--ros2-namespace".into(),
                format!("/{}", self.id),
            ],
            false => vec![],
        }
    }
}

/// One `sfco-sim serve` run: its episodes as (planner calls, fallbacks).
#[derive(Debug)]
struct Stretch {
    started: Instant,
    episodes: Vec<(u64, u64)>,
}

/// Plays `robot` one stretch after another until `stop`, each run a client of the
/// edge's own port; every run must exit 0 with all its episodes done.
fn play(robot: &Robot, out: &Path, stop: &AtomicBool, abort: &AtomicBool) -> Vec<Stretch> {
    let mut stretches = Vec::new();
    let mut skip = robot.skip;
    while !stop.load(Ordering::SeqCst) {
        let dir = out.join(format!("{}-{}", robot.id, stretches.len()));
        let started = Instant::now();
        let mut cmd = Command::new(bin("sfco-sim"));
        cmd.args(["serve", "--robot", robot.id, "--split", "r2r_val_seen"])
            .args(["--skip", &skip.to_string(), "--limit", &STRETCH.to_string()])
            .args(["--no-progress", "--mode", "client", "--no-multicast"])
            .args(["--connect", &endpoint(robot.port)])
            .args(robot.ros2_args())
            .arg("--out")
            .arg(&dir)
            .env("RUST_LOG", "warn")
            .stdout(Stdio::null())
            .stderr(log(out, &format!("sim-{}", robot.id)));
        let mut sim = Guard::spawn(&mut cmd);
        let deadline = Instant::now() + Duration::from_secs(120);
        let status = loop {
            if let Some(status) = sim.0.try_wait().unwrap() {
                break status;
            }
            // The test failed elsewhere: the guard kills the simulator.
            if abort.load(Ordering::SeqCst) {
                return stretches;
            }
            assert!(
                Instant::now() < deadline,
                "{}: sfco-sim serve hangs",
                robot.id
            );
            std::thread::sleep(Duration::from_millis(20));
        };
        assert!(
            status.success(),
            "{}: sfco-sim serve failed: {status}",
            robot.id
        );
        let summary: Value =
            serde_json::from_slice(&std::fs::read(dir.join("summary.json")).unwrap()).unwrap();
        assert_eq!(summary["episodes"], STRETCH, "{}: {summary}", robot.id);
        assert_eq!(summary["timed_out"], 0, "{}: {summary}", robot.id);
        let episodes = std::fs::read_to_string(dir.join("episodes.jsonl"))
            .unwrap()
            .lines()
            .map(|l| {
                let r = &serde_json::from_str::<Value>(l).unwrap()["record"];
                (
                    r["planner_calls"].as_u64().unwrap(),
                    r["fallbacks"].as_u64().unwrap(),
                )
            })
            .collect();
        stretches.push(Stretch { started, episodes });
        // val-seen has 1,021 episodes.
        skip = (skip + STRETCH) % 1_000;
    }
    stretches
}

/// What a watcher saw of one robot: its stats, asked every 50 ms on the edge's own port.
type Seen = Arc<Mutex<Vec<(Instant, RobotStats)>>>;

async fn watch(session: zenoh::Session, robot: &'static str, seen: Seen, stop: Arc<AtomicBool>) {
    let key = sfco_shared::keys::robot_stats(robot).unwrap();
    while !stop.load(Ordering::SeqCst) {
        let asked = Instant::now();
        // Replies as they come, as `sfco-cloud status` takes them (see cloud/src/status.rs).
        let get = session
            .get(&key)
            .consolidation(zenoh::query::ConsolidationMode::None)
            .timeout(Duration::from_millis(500));
        if let Ok(replies) = get.await {
            let reply =
                tokio::time::timeout(Duration::from_millis(600), replies.recv_async()).await;
            if let Ok(Ok(reply)) = reply {
                if let Ok(sample) = reply.result() {
                    let stats: RobotStats =
                        serde_json::from_slice(&sample.payload().to_bytes()).unwrap();
                    // Stamped when asked: the state is at least that recent.
                    seen.lock().unwrap().push((asked, stats));
                }
            }
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

/// The first stats of `seen` asked at or after `since` for which `holds` is true.
fn first_after(
    seen: &Seen,
    since: Instant,
    holds: impl Fn(&RobotStats) -> bool,
) -> Option<(Instant, RobotStats)> {
    seen.lock()
        .unwrap()
        .iter()
        .find(|(t, s)| *t >= since && holds(s))
        .cloned()
}

/// The latest stats of `seen`.
fn latest(seen: &Seen) -> Option<RobotStats> {
    seen.lock().unwrap().last().map(|(_, s)| s.clone())
}

/// Polls `f` every 20 ms until it is Some, for at most `limit`.
async fn until<T>(what: &str, limit: Duration, mut f: impl FnMut() -> Option<T>) -> T {
    let deadline = Instant::now() + limit;
    loop {
        if let Some(v) = f() {
            return v;
        }
        assert!(Instant::now() < deadline, "{what}: not within {limit:?}");
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
}

/// `sfco-cloud status --json` as a client of `port`, once.
fn status(port: u16) -> Value {
    procs::status(port, 1000).0
}

/// The robot row `id` of a status, when listed and answering.
fn robot_row<'a>(s: &'a Value, id: &str) -> Option<&'a Value> {
    s["robots"]
        .as_array()?
        .iter()
        .find(|r| r["id"] == id && r["state"] == "ok")
}

/// Asks the status on `port` (off the async threads) until `done` holds, for at most
/// `limit`.
async fn status_until(port: u16, what: &str, limit: Duration, done: impl Fn(&Value) -> bool) {
    let deadline = Instant::now() + limit;
    loop {
        let s = tokio::task::spawn_blocking(move || status(port))
            .await
            .unwrap();
        if done(&s) {
            return;
        }
        assert!(Instant::now() < deadline, "{what}: last status {s}");
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
}

/// Levels and messages of robot2's `/diagnostics`, as they arrive.
type Diagnostics = Arc<Mutex<Vec<(Instant, u8, String)>>>;

async fn listen_diagnostics(
    session: &zenoh::Session,
    into: Diagnostics,
) -> zenoh::pubsub::Subscriber<()> {
    let cfg = sfco_ros2::Ros2Config::default();
    let key = sfco_ros2::keys::topic(
        cfg.domain_id,
        sfco_edge::ros2::DIAGNOSTICS,
        DiagnosticArray::TYPE,
        cfg.distro,
    )
    .unwrap();
    session
        .declare_subscriber(key)
        .callback(move |sample| {
            if let Ok(msg) = DiagnosticArray::from_cdr(&sample.payload().to_bytes()) {
                for s in msg.status {
                    into.lock()
                        .unwrap()
                        .push((Instant::now(), s.level, s.message));
                }
            }
        })
        .await
        .unwrap()
}

fn ms(d: Duration) -> u128 {
    d.as_millis()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_fleet_rides_out_a_router_restart() {
    let out = std::env::temp_dir().join(format!("sfco-chaos-{}", std::process::id()));
    let router_port = sfco_net::free_port().unwrap();
    let mut router = zenohd::Zenohd::start(None, &endpoint(router_port), router_port, &[]);
    let _replicas = [
        replica("cloud1", router_port, &out),
        replica("cloud2", router_port, &out),
    ];
    let robots = Arc::new([
        Robot {
            id: "robot1",
            port: sfco_net::free_port().unwrap(),
            ros2: false,
            skip: 0,
        },
        Robot {
            id: "robot2",
            port: sfco_net::free_port().unwrap(),
            ros2: true,
            skip: 500,
        },
    ]);
    let _edges: Vec<Guard> = robots.iter().map(|r| edge(r, router_port, &out)).collect();
    for r in robots.iter() {
        procs::wait_listening(r.port, Duration::from_secs(30));
    }

    // A watcher per robot on the edge's own port: it sees the edge through the outage.
    let stop_watching = Arc::new(AtomicBool::new(false));
    let mut watchers = Vec::new();
    let mut seen: Vec<Seen> = Vec::new();
    let mut watch_sessions = Vec::new();
    for r in robots.iter() {
        let cfg = sfco_net::zenoh_config(&sfco_net::NetArgs {
            mode: Some("client".into()),
            connect: vec![endpoint(r.port)],
            no_multicast: true,
            ..Default::default()
        })
        .unwrap();
        let session = tokio::time::timeout(Duration::from_secs(10), zenoh::open(cfg))
            .await
            .unwrap()
            .unwrap();
        let s = Seen::default();
        watchers.push(tokio::spawn(watch(
            session.clone(),
            r.id,
            s.clone(),
            stop_watching.clone(),
        )));
        seen.push(s);
        watch_sessions.push(session);
    }
    let diagnostics = Diagnostics::default();
    let _diag_sub = listen_diagnostics(&watch_sessions[1], diagnostics.clone()).await;

    // The robots drive, stretch after stretch, until told to stop.
    let stop_playing = Arc::new(AtomicBool::new(false));
    let abort = Arc::new(AtomicBool::new(false));
    let _abort_on_failure = SetOnDrop(abort.clone());
    let players: Vec<_> = (0..robots.len())
        .map(|i| {
            let (robots, out) = (robots.clone(), out.clone());
            let (stop, abort) = (stop_playing.clone(), abort.clone());
            std::thread::spawn(move || play(&robots[i], &out, &stop, &abort))
        })
        .collect();

    // Everyone up: both robots planning in the cloud, both replicas serving.
    for (r, s) in robots.iter().zip(&seen) {
        until(
            &format!("{} in the cloud", r.id),
            Duration::from_secs(60),
            || latest(s).filter(|s| !s.degraded && s.planner_calls > s.fallbacks + 3),
        )
        .await;
    }
    status_until(
        router_port,
        "2 replicas serving and 2 robots, not degraded",
        Duration::from_secs(30),
        |s| {
            let served = s["replicas"].as_array().is_some_and(|r| {
                r.len() == 2
                    && r.iter()
                        .all(|r| r["state"] == "ok" && r["stats"]["served"] != 0)
            });
            served
                && robots.iter().all(|r| {
                    robot_row(s, r.id).is_some_and(|row| row["stats"]["degraded"] == false)
                })
        },
    )
    .await;

    // The router dies.
    let killed = Instant::now();
    router.kill();
    let mut to_degraded = Vec::new();
    let mut cloud_plans_at_kill = Vec::new();
    for (r, s) in robots.iter().zip(&seen) {
        let (t, stats) = until(
            &format!("{} degraded", r.id),
            Duration::from_secs(10),
            || first_after(s, killed, |s| s.degraded),
        )
        .await;
        to_degraded.push(t.saturating_duration_since(killed));
        cloud_plans_at_kill.push(stats.planner_calls - stats.fallbacks);
    }
    // /diagnostics says so too (robot2, at 1 Hz).
    let diag_warn = until(
        "robot2 /diagnostics WARN degraded",
        Duration::from_secs(5),
        || {
            diagnostics
                .lock()
                .unwrap()
                .iter()
                .find(|(t, level, m)| *t >= killed && *level == 1 && m.starts_with("degraded"))
                .map(|(t, ..)| t.saturating_duration_since(killed))
        },
    )
    .await;
    // The status, asked on a robot's own link, lists it degraded and no replica.
    for r in robots.iter() {
        let id = r.id;
        let s = tokio::task::spawn_blocking({
            let port = r.port;
            move || status(port)
        })
        .await
        .unwrap();
        let row = robot_row(&s, id).unwrap_or_else(|| panic!("{id} in {s}"));
        assert_eq!(row["stats"]["degraded"], true, "{s}");
        assert_eq!(s["replicas"].as_array().unwrap().len(), 0, "{s}");
    }
    let fallbacks_at_kill: Vec<u64> = seen
        .iter()
        .map(|s| first_after(s, killed, |s| s.degraded).unwrap().1.fallbacks)
        .collect();
    tokio::time::sleep(OUTAGE.saturating_sub(killed.elapsed())).await;

    // The router comes back on the same port.
    let restarted = Instant::now();
    router.restart();
    let listening = restarted.elapsed();
    let mut to_cloud = Vec::new();
    let mut to_undegraded = Vec::new();
    for (i, (r, s)) in robots.iter().zip(&seen).enumerate() {
        // The outage's plans were local ones.
        let before = first_after(s, killed, |_| true).unwrap().1;
        let during = seen[i]
            .lock()
            .unwrap()
            .iter()
            .rfind(|(t, _)| *t < restarted)
            .unwrap()
            .1
            .clone();
        assert!(
            during.fallbacks > fallbacks_at_kill[i],
            "{}: no local plans during the outage ({before:?} .. {during:?})",
            r.id
        );
        assert_eq!(
            during.planner_calls - during.fallbacks,
            cloud_plans_at_kill[i],
            "{}: cloud plans while the router was down",
            r.id
        );
        let (t, _) = until(
            &format!("{} not degraded", r.id),
            Duration::from_secs(30),
            || first_after(s, restarted, |s| !s.degraded),
        )
        .await;
        to_undegraded.push(t.saturating_duration_since(restarted));
        let (t, _) = until(
            &format!("{} planning in the cloud", r.id),
            Duration::from_secs(30),
            || {
                first_after(s, restarted, |s| {
                    s.planner_calls - s.fallbacks > cloud_plans_at_kill[i]
                })
            },
        )
        .await;
        to_cloud.push(t.saturating_duration_since(restarted));
    }
    let diag_ok = until("robot2 /diagnostics OK", Duration::from_secs(30), || {
        diagnostics
            .lock()
            .unwrap()
            .iter()
            .find(|(t, level, _)| *t >= restarted && *level == 0)
            .map(|(t, ..)| t.saturating_duration_since(restarted))
    })
    .await;
    // Through the router again: both replicas, both robots, not degraded.
    status_until(
        router_port,
        "after the restart: 2 replicas and 2 robots, not degraded",
        Duration::from_secs(30),
        |s| {
            s["replicas"]
                .as_array()
                .is_some_and(|r| r.len() == 2 && r.iter().all(|r| r["state"] == "ok"))
                && robots.iter().all(|r| {
                    robot_row(s, r.id).is_some_and(|row| row["stats"]["degraded"] == false)
                })
        },
    )
    .await;
    let recovered = Instant::now();

    // One more stretch each after the recovery, then stop.
    tokio::time::sleep(Duration::from_millis(200)).await;
    stop_playing.store(true, Ordering::SeqCst);
    let mut played = Vec::new();
    for p in players {
        played.push(p.join().expect("a robot's player panicked"));
    }
    stop_watching.store(true, Ordering::SeqCst);
    for w in watchers {
        tokio::time::timeout(Duration::from_secs(5), w)
            .await
            .expect("watcher stops")
            .unwrap();
    }

    let episodes: usize = played.iter().flatten().map(|s| s.episodes.len()).sum();
    for (r, stretches) in robots.iter().zip(&played) {
        // The stretches that started after the recovery planned in the cloud.
        let after: Vec<&Stretch> = stretches.iter().filter(|s| s.started > recovered).collect();
        for s in &after {
            let (calls, falls) = s
                .episodes
                .iter()
                .fold((0, 0), |(c, f), (ci, fi)| (c + ci, f + fi));
            assert!(calls > 0 && falls == 0, "{}: {s:?}", r.id);
        }
        // Some episodes planned locally: those of the outage.
        let local: u64 = stretches
            .iter()
            .flat_map(|s| &s.episodes)
            .map(|e| e.1)
            .sum();
        assert!(local > 0, "{}: no fallback in any episode", r.id);
    }
    println!(
        "chaos: {episodes} episodes completed ({} and {} stretches of {STRETCH}); router down \
         {} ms (listening {} ms after its restart began); degraded after the kill: {:?} ms \
         (robot2 /diagnostics WARN after {} ms); not degraded after the restart: {:?} ms; \
         first cloud plan after the restart: {:?} ms (robot2 /diagnostics OK after {} ms)",
        played[0].len(),
        played[1].len(),
        ms(restarted - killed),
        ms(listening),
        to_degraded.iter().map(|d| ms(*d)).collect::<Vec<_>>(),
        ms(diag_warn),
        to_undegraded.iter().map(|d| ms(*d)).collect::<Vec<_>>(),
        to_cloud.iter().map(|d| ms(*d)).collect::<Vec<_>>(),
        ms(diag_ok),
    );
    for (r, d) in robots.iter().zip(&to_degraded) {
        assert!(*d < DEGRADED_WITHIN, "{} degraded after {d:?}", r.id);
    }
    assert!(
        diag_warn < DEGRADED_WITHIN + Duration::from_secs(1),
        "{diag_warn:?}"
    );
    for (r, d) in robots.iter().zip(&to_cloud) {
        assert!(
            *d < RECOVERED_WITHIN,
            "{} back in the cloud after {d:?}",
            r.id
        );
    }
    for s in watch_sessions {
        let _ = tokio::time::timeout(Duration::from_secs(5), s.close()).await;
    }
    std::fs::remove_dir_all(&out).ok();
}
