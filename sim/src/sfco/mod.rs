//! The SFCo-Nav agent in the harness: the simulator plays the robot over Zenoh for
//! `sfco-edge`, which plans with `sfco-cloud`.
//!
//! `sfco-sim eval --agent sfco` runs, by default, everything in this process as separate
//! Zenoh peers on loopback: a simulator session (listening on a free port), an edge
//! session hosting one edge per simulated robot, and a cloud session serving the planner.
//! With `--connect ENDPOINT` the cloud is external (the edge and robots stay here).
//! The episode itself is [`crate::drive`]'s; `sfco-sim serve` drives it for an external edge.

mod args;
mod figures;

pub use crate::drive::{DriveConfig, Driven};
pub use args::SfcoArgs;
pub use figures::{describe, RunFigures};

use crate::config::DetectorConfig;
use crate::drive::{drive_episode, RobotLink};
use crate::env::EpisodeSim;
use crate::episodes::Episode;
use crate::world::World;
use anyhow::{anyhow, Context};
use sfco_cloud::service::{self, ServeStats, ServiceConfig};
use sfco_cloud::Backend;
use sfco_edge::client::{ClientConfig, PlanClient};
use sfco_edge::episode::CoreConfig;
use sfco_net as net;
use sfco_record::Recorder;
use sfco_shared::keys;
use std::collections::VecDeque;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tokio::sync::watch;

/// Settings of a whole SFCo-Nav run.
#[derive(Clone)]
pub struct RunConfig {
    /// Simulated robots driven in parallel.
    pub robots: usize,
    pub core: CoreConfig,
    pub client: ClientConfig,
    pub drive: DriveConfig,
    pub detector: DetectorConfig,
    /// The simulated robot's body ([`crate::robot`]).
    pub robot: crate::robot::RobotModel,
    pub seed: u64,
    /// Lead the robot along the first this many moves of the reference path (analysis
    /// only; [`EpisodeSim::lead_along`]).
    pub oracle_moves: usize,
    /// Lead the episode of each `instr_id` here to this viewpoint on its first move
    /// (analysis only, as `oracle_moves`; `sfco-sim fit-first-move` labels ways on so).
    pub first_moves: Option<Arc<std::collections::HashMap<String, String>>>,
    /// External zenoh endpoints (an external `sfco-cloud` or router); empty: embedded.
    pub connect: Vec<String>,
    /// The planner of the embedded cloud (ignored with `connect`).
    pub planner: Option<Arc<dyn Backend>>,
    /// The edge's fallback planner.
    pub fallback: Option<Arc<dyn sfco_planner::Planner>>,
    /// Rerun recording of the whole run (simulator, edges and embedded cloud log into it);
    /// None: off.
    pub recorder: Option<Recorder>,
    /// The edge and cloud config files this was read from (for the run's provenance).
    pub config_files: Vec<crate::provenance::ConfigFile>,
}

/// What a run produced, in episode order.
pub struct RunOutput {
    pub driven: Vec<(Episode, Driven)>,
    /// The in-process edges' totals (empty with an external edge).
    pub edges: Vec<sfco_edge::app::EdgeStats>,
    /// The embedded cloud's totals (None with an external cloud).
    pub cloud: Option<ServeStats>,
    pub wall_s: f64,
}

fn session_config(
    listen: Option<u16>,
    connect_ports: &[u16],
    external: &[String],
) -> anyhow::Result<zenoh::Config> {
    let mut args = net::NetArgs {
        mode: Some("peer".into()),
        listen: vec![format!("tcp/127.0.0.1:{}", listen.unwrap_or(0))],
        connect: connect_ports
            .iter()
            .map(|p| format!("tcp/127.0.0.1:{p}"))
            .collect(),
        no_multicast: true,
        ..net::NetArgs::default()
    };
    args.connect.extend(external.iter().cloned());
    net::zenoh_config(&args).map_err(|e| anyhow!(e))
}

/// Runs `episodes` through simulator, edge and cloud; `on_done` is called per episode
/// (progress bars).
pub async fn run(
    world: Arc<World>,
    episodes: Vec<Episode>,
    cfg: RunConfig,
    on_done: impl Fn(&Episode, &Driven) + Send + Sync + 'static,
) -> anyhow::Result<RunOutput> {
    let start = Instant::now();
    let z = |e: zenoh::Error| anyhow!(e);
    let port = net::free_port()?;
    let sim_session = zenoh::open(session_config(Some(port), &[], &cfg.connect)?)
        .await
        .map_err(z)
        .context("simulator zenoh session")?;
    let (stop_tx, stop_rx) = watch::channel(false);
    let stopped = |mut rx: watch::Receiver<bool>| async move {
        let _ = rx.wait_for(|s| *s).await;
    };

    let mut cloud_task = None;
    let mut cloud_session = None;
    if cfg.connect.is_empty() {
        let planner = cfg
            .planner
            .clone()
            .ok_or_else(|| anyhow!("embedded run without a planner"))?;
        let session = zenoh::open(session_config(None, &[port], &[])?)
            .await
            .map_err(z)
            .context("cloud zenoh session")?;
        let svc = ServiceConfig {
            replica: format!("embedded-{}", std::process::id()),
            ..ServiceConfig::default()
        };
        let route = cfg.recorder.clone().map(|r| -> service::RecordingFor {
            Arc::new(move |episode: &str| Some((r.stream_for(episode)?, r.name(episode))))
        });
        cloud_task = Some(tokio::spawn(service::serve_routed(
            session.clone(),
            svc,
            planner,
            route,
            stopped(stop_rx.clone()),
        )));
        cloud_session = Some(session);
    }

    let edge_session = zenoh::open(session_config(None, &[port], &cfg.connect)?)
        .await
        .map_err(z)
        .context("edge zenoh session")?;
    let client = Arc::new(
        PlanClient::new(
            edge_session.clone(),
            cfg.client.clone(),
            cfg.fallback.clone(),
        )
        .await?,
    );
    if !client.wait_for_replicas(1, Duration::from_secs(10)).await {
        tracing::warn!("no planner replica alive after 10 s; the edge will use its fallback");
    }

    let nonce = format!("{:x}", std::process::id());
    let robots = cfg.robots.max(1).min(episodes.len().max(1));
    let mut edges = Vec::new();
    let mut links = Vec::new();
    for r in 0..robots {
        let robot = format!("sim{nonce}-{r}");
        edges.push(tokio::spawn(sfco_edge::app::run_recorded(
            robot.clone(),
            cfg.core.clone(),
            false,
            edge_session.clone(),
            client.clone(),
            cfg.recorder.clone(),
            stopped(stop_rx.clone()),
        )));
        links.push(RobotLink::new(sim_session.clone(), &robot).await?);
    }
    // Wait for every edge's liveliness token so no task is published into the void.
    for r in 0..robots {
        let key = keys::edge_alive(&format!("sim{nonce}-{r}"))?;
        if !net::wait_for_token(&sim_session, &key, Duration::from_secs(10))
            .await
            .map_err(|e| anyhow!(e))?
        {
            return Err(anyhow!("edge {key} did not come up"));
        }
    }

    let queue: Arc<Mutex<VecDeque<(usize, Episode)>>> =
        Arc::new(Mutex::new(episodes.into_iter().enumerate().collect()));
    let results: Arc<Mutex<Vec<(usize, Episode, Driven)>>> = Arc::new(Mutex::new(Vec::new()));
    let on_done = Arc::new(on_done);
    let mut workers = Vec::new();
    for mut link in links {
        let queue = queue.clone();
        let results = results.clone();
        let world = world.clone();
        let on_done = on_done.clone();
        let cfg = cfg.clone();
        workers.push(tokio::spawn(async move {
            // This robot's clock, which never goes back from one episode to the next.
            let mut clock_ns = 0u64;
            loop {
                let next = queue.lock().unwrap_or_else(|p| p.into_inner()).pop_front();
                let Some((i, ep)) = next else { break };
                let mut sim = EpisodeSim::from_world(&world, &ep, &cfg.detector, cfg.seed)?
                    .lead_along(&ep, cfg.oracle_moves)
                    .with_robot(
                        &cfg.robot,
                        cfg.seed,
                        &ep.instr_id,
                        crate::robot::next_clock(clock_ns),
                    );
                if let Some(to) = cfg.first_moves.as_ref().and_then(|m| m.get(&ep.instr_id)) {
                    sim = sim.lead_path(vec![ep.start.clone(), to.clone()]);
                }
                let driven =
                    drive_episode(&mut link, sim, &ep, &cfg.drive, cfg.recorder.as_ref()).await?;
                clock_ns = driven.clock_ns;
                on_done(&ep, &driven);
                results
                    .lock()
                    .unwrap_or_else(|p| p.into_inner())
                    .push((i, ep, driven));
            }
            anyhow::Ok(())
        }));
    }
    let mut first_err = None;
    for w in workers {
        match w.await {
            Ok(Ok(())) => {}
            Ok(Err(e)) => first_err = first_err.or(Some(e)),
            Err(e) => first_err = first_err.or(Some(anyhow!("worker panicked: {e}"))),
        }
    }
    let _ = stop_tx.send(true);
    let mut edge_stats = Vec::new();
    for e in edges {
        match e.await {
            Ok(Ok(stats)) => {
                tracing::debug!(?stats, "edge done");
                edge_stats.push(stats);
            }
            Ok(Err(e)) => tracing::warn!(%e, "edge failed"),
            Err(e) => tracing::warn!(%e, "edge task panicked"),
        }
    }
    let cloud = match cloud_task {
        Some(t) => Some(t.await.map_err(|e| anyhow!(e))??),
        None => None,
    };
    drop(client);
    edge_session.close().await.map_err(z)?;
    if let Some(s) = cloud_session {
        s.close().await.map_err(z)?;
    }
    sim_session.close().await.map_err(z)?;
    if let Some(r) = &cfg.recorder {
        r.finish_run();
    }
    if let Some(e) = first_err {
        return Err(e);
    }
    let mut results = std::mem::take(&mut *results.lock().unwrap_or_else(|p| p.into_inner()));
    results.sort_by_key(|(i, _, _)| *i);
    Ok(RunOutput {
        driven: results.into_iter().map(|(_, e, d)| (e, d)).collect(),
        edges: edge_stats,
        cloud,
        wall_s: start.elapsed().as_secs_f64(),
    })
}
