//! Load bench: N simulated robots (default 32), each with its own Zenoh session on
//! loopback, sending plan requests to one embedded `sfco-cloud` service with the rules
//! planner, through a Zenoh router (a session in `mode: router` inside the bench: the
//! deployment the README recommends), one request at a time per robot (closed loop, no think time: the worst case
//! of every robot replanning at once). Prints plan round-trip p50/p99/max over all
//! requests and the lost ones (no valid reply within the timeout).
//!
//! ```text
//! cargo bench --workspace --bench load                # 32 robots x 50 requests
//! SFCO_LOAD_ROBOTS=64 SFCO_LOAD_REQUESTS=100 SFCO_LOAD_GAP_MS=5 cargo bench --workspace --bench load
//! ```
//! `SFCO_LOAD_MODE` is a comma-separated list of topologies, run one after the other in
//! the same process (default `router,direct`): `router`, robots and cloud are clients
//! of the router; `direct`, robots are clients of the cloud's peer session (the old
//! bench); `peer`, robots are peers (gossip meshes them with each other).
//! `SFCO_LOAD_COUNT=uncached` recounts the whole prompt on every call (the old path).
//! `SFCO_LOAD_METRICS` (default `off,on`) runs each topology once per setting, one after
//! the other: `on` is `sfco-cloud --metrics`, the replica also serving `GET /metrics`,
//! which the bench scrapes every 100 ms during the measured window; `off` serves none.
//! The replica records its metrics either way (the `stats` queryable reads them). With
//! `SFCO_LOAD_ROUNDS=N` (default 1) the settings alternate N times, and a last line per
//! topology gives each setting's p99 over all its rounds.
//! Each robot sends `SFCO_LOAD_WARMUP` (2) uncounted requests first.
//! Each robot plans episodes of two requests (the default threshold's rate), each
//! episode with an R2R train instruction of its own (`../shared/data`, or `$SFCO_DATA`),
//! so prompts and replies have realistic sizes and the cloud's line cache only helps
//! within an episode, as in a fleet.

use anyhow::{anyhow, Result};
use sfco_cloud::metrics::Metrics;
use sfco_cloud::service::{self, percentile, ServiceConfig};
use sfco_net as net;
use sfco_planner::RulesConfig;
use sfco_shared::msg::{PlanOptions, PlanReply, PlanRequest, SeenObject, Trigger};
use sfco_shared::{keys, wire};
use std::sync::Arc;
use std::time::{Duration, Instant};

fn env_or(name: &str, default: u64) -> u64 {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

/// The instructions of R2R train, in order: more than any run uses, so no two episodes
/// of a run share one (the cloud's line cache sees what a fleet shows it).
fn instructions(data: &std::path::Path) -> Result<Vec<String>> {
    let train = sfco_benchdata::load_r2r(&data.join("r2r/R2R_train.json"))?;
    let out: Vec<String> = train.into_iter().flat_map(|p| p.instructions).collect();
    if out.is_empty() {
        return Err(anyhow!("R2R train has no instructions"));
    }
    Ok(out)
}

/// Plans per episode: the default threshold asks 1.92 times per R2R val-seen episode.
const PER_EPISODE: u64 = 2;

struct RobotResult {
    rtt_ms: Vec<f64>,
    lost: u64,
}

#[allow(clippy::too_many_arguments)]
async fn robot(
    r: usize,
    port: u16,
    requests: u64,
    gap: Duration,
    timeout: Duration,
    instructions: Arc<Vec<String>>,
    start: Arc<tokio::sync::Barrier>,
    mode: Mode,
    warmup: u64,
    robots: usize,
) -> Result<RobotResult> {
    // Robots are Zenoh clients of the cloud (as behind a router): as peers, gossip would
    // mesh all N robots with each other (N^2 links), which no fleet deploys.
    let cfg = if mode == Mode::Peer {
        net::loopback(None, &[port])
    } else {
        net::zenoh_config(&net::NetArgs {
            mode: Some("client".into()),
            connect: vec![format!("tcp/127.0.0.1:{port}")],
            no_multicast: true,
            ..net::NetArgs::default()
        })
    }
    .map_err(|e| anyhow!(e))?;
    let session = zenoh::open(cfg).await.map_err(|e| anyhow!(e))?;
    let ok = net::wait_for_token(&session, &keys::planner_alive("load")?, timeout * 5)
        .await
        .map_err(|e| anyhow!(e))?;
    if !ok {
        return Err(anyhow!("robot {r}: the planner never came up"));
    }
    let key = keys::planner("load")?;
    let mut out = RobotResult {
        rtt_ms: Vec::with_capacity(requests as usize),
        lost: 0,
    };
    // The first `warmup` requests (before the common start) are not counted.
    for k in 0..warmup + requests {
        if k == warmup {
            start.wait().await;
            // Stagger the robots over one gap, so they do not replan in lockstep.
            tokio::time::sleep(gap * r as u32 / robots as u32).await;
        }
        let req = PlanRequest {
            robot: format!("load-{r}"),
            episode: format!("ep{r}_{}", k / PER_EPISODE),
            request_id: k + 1,
            step: (k % PER_EPISODE) as u32,
            trigger: if k % PER_EPISODE == 0 {
                Trigger::Initial
            } else {
                Trigger::LowConfidence { confidence: 0.4 }
            },
            // An instruction of its own per episode (robot, episode number).
            instruction: instructions[(r * (warmup + requests) as usize + k as usize)
                / PER_EPISODE as usize
                % instructions.len()]
            .clone(),
            history: Vec::new(),
            perceived: ["door", "table", "chair", "sofa", "lamp", "picture"]
                .iter()
                .enumerate()
                .map(|(i, l)| SeenObject {
                    label: (*l).into(),
                    dist_m: 1.0 + i as f32,
                    bearing_rad: 0.3 * i as f32,
                })
                .collect(),
            options: PlanOptions::default(),
            world: None,
        };
        let payload = wire::encode(&req)?;
        let t0 = Instant::now();
        let got = async {
            let replies = session
                .get(&key)
                .payload(payload)
                .timeout(timeout)
                .await
                .map_err(|e| anyhow!(e))?;
            let reply = tokio::time::timeout(timeout, replies.recv_async())
                .await
                .map_err(|_| anyhow!("timeout"))?
                .map_err(|e| anyhow!("no reply: {e}"))?;
            let sample = reply
                .result()
                .map_err(|e| anyhow!("error reply: {:?}", e.payload().to_bytes()))?;
            let reply: PlanReply = wire::decode(&sample.payload().to_bytes())?;
            if reply.request_id != req.request_id {
                return Err(anyhow!("reply to request {}", reply.request_id));
            }
            reply.result.map_err(|f| anyhow!(f.message))?;
            anyhow::Ok(())
        }
        .await;
        match got {
            _ if k < warmup => {}
            Ok(()) => out.rtt_ms.push(t0.elapsed().as_secs_f64() * 1e3),
            Err(e) => {
                out.lost += 1;
                eprintln!("robot {r} request {}: {e}", k + 1);
            }
        }
        if !gap.is_zero() {
            tokio::time::sleep(gap).await;
        }
    }
    session.close().await.map_err(|e| anyhow!(e))?;
    Ok(out)
}

/// How robots reach the cloud.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Mode {
    /// Robots and cloud are clients of a router.
    Router,
    /// Robots are clients of the cloud's peer session.
    Direct,
    /// Robots are peers.
    Peer,
}

impl Mode {
    fn parse(s: &str) -> Result<Self> {
        match s.trim() {
            "router" => Ok(Self::Router),
            "direct" | "client" => Ok(Self::Direct),
            "peer" => Ok(Self::Peer),
            other => Err(anyhow!("SFCO_LOAD_MODE: unknown topology {other:?}")),
        }
    }
    fn name(self) -> &'static str {
        match self {
            Self::Router => "clients through a router",
            Self::Direct => "clients of the cloud",
            Self::Peer => "peers",
        }
    }
}

/// A session in `mode: router` listening on `port` (loopback only).
fn router_config(port: u16) -> Result<zenoh::Config> {
    let mut cfg = zenoh::Config::default();
    for (k, v) in [
        ("mode", "\"router\"".to_owned()),
        ("listen/endpoints", format!("[\"tcp/127.0.0.1:{port}\"]")),
        ("scouting/multicast/enabled", "false".to_owned()),
    ] {
        cfg.insert_json5(k, &v).map_err(|e| anyhow!("{k}: {e}"))?;
    }
    Ok(cfg)
}

async fn run() -> Result<()> {
    let modes = std::env::var("SFCO_LOAD_MODE").unwrap_or_else(|_| "router,direct".into());
    let settings = std::env::var("SFCO_LOAD_METRICS").unwrap_or_else(|_| "off,on".into());
    let settings: Vec<bool> = settings
        .split(',')
        .map(|s| match s.trim() {
            "on" => Ok(true),
            "off" => Ok(false),
            other => Err(anyhow!("SFCO_LOAD_METRICS: {other:?} is not on or off")),
        })
        .collect::<Result<_>>()?;
    let rounds = env_or("SFCO_LOAD_ROUNDS", 1);
    for mode in modes.split(',') {
        let mode = Mode::parse(mode)?;
        let mut pooled: Vec<(bool, Vec<f64>)> = settings.iter().map(|&m| (m, vec![])).collect();
        for _ in 0..rounds {
            for (metrics, rtt) in pooled.iter_mut() {
                rtt.extend(run_mode(mode, *metrics).await?);
            }
        }
        if rounds > 1 || settings.len() > 1 {
            let line: Vec<String> = pooled
                .iter()
                .map(|(m, rtt)| {
                    format!(
                        "metrics {}: p50 {:.3} ms, p99 {:.3} ms over {} replies",
                        if *m { "on" } else { "off" },
                        percentile(rtt, 50.0),
                        percentile(rtt, 99.0),
                        rtt.len()
                    )
                })
                .collect();
            println!(
                "{} over {rounds} round(s): {}\n",
                mode.name(),
                line.join("; ")
            );
        }
    }
    Ok(())
}

/// Scrapes `GET /metrics` on `addr` every 100 ms until `stop`; the number of scrapes.
async fn scrape(addr: std::net::SocketAddr, mut stop: tokio::sync::watch::Receiver<bool>) -> u64 {
    use tokio::io::{AsyncReadExt, AsyncWriteExt};
    let mut scrapes = 0;
    while !*stop.borrow() {
        let got = async {
            let mut s = tokio::net::TcpStream::connect(addr).await?;
            s.write_all(b"GET /metrics HTTP/1.1\r\nHost: bench\r\nConnection: close\r\n\r\n")
                .await?;
            let mut body = Vec::new();
            s.read_to_end(&mut body).await?;
            std::io::Result::Ok(body.starts_with(b"HTTP/1.1 200"))
        }
        .await;
        match got {
            Ok(true) => scrapes += 1,
            other => eprintln!("scrape /metrics: {other:?}"),
        }
        tokio::select! {
            () = tokio::time::sleep(Duration::from_millis(100)) => {}
            _ = stop.changed() => {}
        }
    }
    scrapes
}

/// One run of `mode`, with the `/metrics` endpoint served and scraped or not: the round
/// trips of the replies.
async fn run_mode(mode: Mode, with_metrics: bool) -> Result<Vec<f64>> {
    let robots = env_or("SFCO_LOAD_ROBOTS", 32) as usize;
    let requests = env_or("SFCO_LOAD_REQUESTS", 50);
    let gap = Duration::from_millis(env_or("SFCO_LOAD_GAP_MS", 0));
    let timeout = Duration::from_millis(env_or("SFCO_LOAD_TIMEOUT_MS", 2_000));
    let warmup = env_or("SFCO_LOAD_WARMUP", 2);
    let uncached = std::env::var("SFCO_LOAD_COUNT").is_ok_and(|m| m == "uncached");
    let data = sfco_benchdata::resolve_data_dir(None)?;
    let stats = sfco_benchdata::stats::train_stats(&data).unwrap();
    let rules = sfco_planner::RulesPlanner::new(stats, RulesConfig::default())?;
    let planner: Arc<dyn sfco_cloud::Backend> = if uncached {
        Arc::new(sfco_cloud::Local::new(
            rules,
            Arc::new(sfco_cloud::tokens::O200kUncached),
        ))
    } else {
        Arc::new(sfco_cloud::Local::new(
            rules,
            Arc::new(sfco_cloud::O200k::warmed()),
        ))
    };
    let instructions = Arc::new(instructions(&data)?);

    let port = net::free_port()?;
    let (router, cloud_cfg) = if mode == Mode::Router {
        let router = zenoh::open(router_config(port)?)
            .await
            .map_err(|e| anyhow!(e))?;
        let cfg = net::zenoh_config(&net::NetArgs {
            mode: Some("client".into()),
            connect: vec![format!("tcp/127.0.0.1:{port}")],
            no_multicast: true,
            ..net::NetArgs::default()
        })
        .map_err(|e| anyhow!(e))?;
        (Some(router), cfg)
    } else {
        (
            None,
            net::loopback(Some(port), &[]).map_err(|e| anyhow!(e))?,
        )
    };
    let cloud = zenoh::open(cloud_cfg).await.map_err(|e| anyhow!(e))?;
    let (stop_tx, mut stop_rx) = tokio::sync::watch::channel(false);
    let metrics = Arc::new(Metrics::new("load", &planner.name()));
    // `--metrics 127.0.0.1:0`: the endpoint, and a scraper that starts with the robots.
    let http = match with_metrics {
        true => {
            let listener = sfco_cloud::metrics::bind("127.0.0.1:0".parse()?).await?;
            let addr = listener.local_addr()?;
            let mut stop = stop_tx.subscribe();
            let server = tokio::spawn(sfco_cloud::metrics::serve_http(
                listener,
                metrics.clone(),
                async move {
                    let _ = stop.wait_for(|s| *s).await;
                },
            ));
            Some((addr, server))
        }
        false => None,
    };
    let svc = tokio::spawn(service::serve_metered(
        cloud.clone(),
        ServiceConfig {
            replica: "load".into(),
            ..ServiceConfig::default()
        },
        planner,
        None,
        metrics,
        async move {
            let _ = stop_rx.wait_for(|s| *s).await;
        },
    ));

    let barrier = Arc::new(tokio::sync::Barrier::new(robots + 1));
    let tasks: Vec<_> = (0..robots)
        .map(|r| {
            tokio::spawn(robot(
                r,
                port,
                requests,
                gap,
                timeout,
                instructions.clone(),
                barrier.clone(),
                mode,
                warmup,
                robots,
            ))
        })
        .collect();
    barrier.wait().await;
    let scraper = http
        .as_ref()
        .map(|(addr, _)| tokio::spawn(scrape(*addr, stop_tx.subscribe())));
    let t0 = Instant::now();
    let cpu0 = cpu_time_s();
    let mut rtt = Vec::new();
    let mut lost = 0;
    for t in tasks {
        let r = t.await.map_err(|e| anyhow!(e))??;
        rtt.extend(r.rtt_ms);
        lost += r.lost;
    }
    let wall = t0.elapsed().as_secs_f64();
    let cpu = cpu_time_s() - cpu0;
    let _ = stop_tx.send(true);
    let scrapes = match scraper {
        Some(s) => Some(s.await?),
        None => None,
    };
    if let Some((_, server)) = http {
        server.await?;
    }
    let stats = svc.await.map_err(|e| anyhow!(e))??;
    cloud.close().await.map_err(|e| anyhow!(e))?;
    if let Some(router) = router {
        router.close().await.map_err(|e| anyhow!(e))?;
    }

    let total = robots as u64 * requests;
    println!(
        "load: {robots} robots ({}) x {requests} requests after {warmup} warm-up (gap {} ms, timeout {} ms, {} counting, {} build, {})",
        mode.name(),
        gap.as_millis(),
        timeout.as_millis(),
        if uncached { "uncached" } else { "cached" },
        if cfg!(debug_assertions) {
            "debug"
        } else {
            "release"
        },
        match scrapes {
            Some(n) => format!("--metrics, /metrics scraped {n} times"),
            None => "no --metrics".into(),
        }
    );
    println!(
        "plan round trip: p50 {:.3} ms, p99 {:.3} ms, max {:.3} ms over {} replies",
        percentile(&rtt, 50.0),
        percentile(&rtt, 99.0),
        percentile(&rtt, 100.0),
        rtt.len()
    );
    println!(
        "lost {lost} of {total}; {:.0} plans/s; cloud planner latency p50 {:.3} ms, p99 {:.3} ms; served {}, errors {}",
        rtt.len() as f64 / wall.max(1e-9),
        stats.latency_ms_p50,
        stats.latency_ms_p99,
        stats.served,
        stats.errors
    );
    // Robots, router and cloud share this process: its CPU time over the measured window
    // says whether the machine's cores, not the replica, set the pace.
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    println!(
        "cpu: {:.2} of {cores} cores busy over {:.3} s; {:.0} us of CPU per request (robots, router and cloud together); the planner call took {:.0} us p50 of wall time under this load",
        cpu / wall.max(1e-9),
        wall,
        cpu / (rtt.len().max(1) as f64) * 1e6,
        stats.latency_ms_p50 * 1e3,
    );
    Ok(rtt)
}

/// User plus system CPU time of this process so far, seconds.
fn cpu_time_s() -> f64 {
    // SAFETY: getrusage writes into the zeroed struct we own; RUSAGE_SELF is valid.
    let mut u: libc::rusage = unsafe { std::mem::zeroed() };
    if unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut u) } != 0 {
        return 0.0;
    }
    let s = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
    s(u.ru_utime) + s(u.ru_stime)
}

fn main() -> Result<()> {
    // `cargo bench` passes `--bench` (and filters); this bench takes its settings from
    // the environment only.
    tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()?
        .block_on(run())
}
