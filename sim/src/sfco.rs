//! The SFCo-Nav agent in the harness: the simulator plays the robot over Zenoh for
//! `sfco-edge`, which plans with `sfco-cloud`.
//!
//! `sfco-sim eval --agent sfco` runs, by default, everything in this process as separate
//! Zenoh peers on loopback: a simulator session (listening on a free port), an edge
//! session hosting one edge per simulated robot, and a cloud session serving the planner.
//! With `--connect ENDPOINT` the cloud is external (the edge and robots stay here).
//! `sfco-sim serve` plays one robot for an external edge with [`drive_episode`].

use crate::config::DetectorConfig;
use crate::env::EpisodeSim;
use crate::episodes::Episode;
use crate::record_world;
use crate::stats::train_stats;
use crate::world::World;
use anyhow::{anyhow, Context};
use sfco_cloud::service::{self, ServeStats, ServiceConfig};
use sfco_cloud::Backend;
use sfco_edge::client::{ClientConfig, PlanClient};
use sfco_edge::episode::CoreConfig;
use sfco_net as net;
use sfco_record::Recorder;
use sfco_shared::msg::{Action, ActionKind, EpisodeReport, Task};
use sfco_shared::{keys, wire};
use std::collections::VecDeque;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tokio::sync::watch;
use zenoh::handlers::FifoChannelHandler;
use zenoh::pubsub::Subscriber;
use zenoh::sample::Sample;
use zenoh::Session;

/// How the harness drives robots.
#[derive(Debug, Clone)]
pub struct DriveConfig {
    /// Observation re-sent when no action came back in this time (lost messages, an edge
    /// that started late), milliseconds.
    pub resend_ms: u64,
    /// Give up on a step after this long without an action, milliseconds.
    pub step_timeout_ms: u64,
    /// Hard step cap on the simulator side (the edge has its own).
    pub max_steps: u32,
    /// Wait this long for the edge's episode report after the final action.
    pub report_timeout_ms: u64,
}

impl Default for DriveConfig {
    fn default() -> Self {
        DriveConfig {
            resend_ms: 1_000,
            step_timeout_ms: 60_000,
            max_steps: 40,
            report_timeout_ms: 5_000,
        }
    }
}

/// What driving one episode produced.
#[derive(Debug, Clone)]
pub struct Driven {
    pub trajectory: Vec<(String, f64, f64)>,
    /// The edge's report (default when it never came).
    pub report: EpisodeReport,
    pub report_received: bool,
    /// Detector wall time measured by the simulator, seconds.
    pub v_time_s: f64,
    /// Actions the simulator refused (not a neighbour, ...).
    pub invalid_actions: u32,
    /// The edge stopped answering mid-episode.
    pub timed_out: bool,
    pub wall_s: f64,
    /// Per step answered at the first send: the simulator's view of the edge step, from
    /// its last input published (the candidates' put returned) to the action received,
    /// microseconds. Across processes this includes both Zenoh hops.
    pub action_rtt_us: Vec<u32>,
    /// Per observation sent: its step, the viewpoint it was made at and that viewpoint's
    /// distance from the reference path, metres.
    pub observed: Vec<(u32, String, f64)>,
}

/// Where the robot stands at `step` and how far that is from the reference path (an
/// entry of [`Driven::observed`]).
pub(crate) fn observed_at(
    sim: &EpisodeSim,
    step: u32,
    reference: &[[f64; 3]],
) -> (u32, String, f64) {
    let here = sim.scan().positions_m[sim.at()];
    (
        step,
        sim.viewpoint().to_owned(),
        crate::route::off_route_m(here, reference),
    )
}

/// One simulated robot's Zenoh endpoints.
pub struct RobotLink {
    robot: String,
    session: Session,
    actions: Subscriber<FifoChannelHandler<Sample>>,
    reports: Subscriber<FifoChannelHandler<Sample>>,
}

impl RobotLink {
    pub async fn new(session: Session, robot: &str) -> anyhow::Result<Self> {
        let z = |e: zenoh::Error| anyhow!(e);
        Ok(RobotLink {
            robot: robot.to_owned(),
            actions: session
                .declare_subscriber(keys::action(robot)?)
                .await
                .map_err(z)?,
            reports: session
                .declare_subscriber(keys::report(robot)?)
                .await
                .map_err(z)?,
            session,
        })
    }

    async fn put<M: sfco_shared::msg::Message>(&self, key: String, msg: &M) -> anyhow::Result<()> {
        self.session
            .put(key, wire::encode(msg)?)
            .await
            .map_err(|e| anyhow!(e))
    }
}

/// Plays one episode for the edge listening on `link`'s robot id.
pub async fn drive_episode(
    link: &RobotLink,
    sim: EpisodeSim,
    episode: &Episode,
    cfg: &DriveConfig,
) -> anyhow::Result<Driven> {
    drive_episode_recorded(link, sim, episode, cfg, None).await
}

/// [`drive_episode`], also logging the world-frame entities (`world/*`) to `rec`.
pub async fn drive_episode_recorded(
    link: &RobotLink,
    mut sim: EpisodeSim,
    episode: &Episode,
    cfg: &DriveConfig,
    rec: Option<&Recorder>,
) -> anyhow::Result<Driven> {
    let start = Instant::now();
    let robot = link.robot.as_str();
    // Reports of an earlier episode that arrived late must not be taken for this one.
    while let Ok(Some(_)) = link.reports.try_recv() {}
    while let Ok(Some(_)) = link.actions.try_recv() {}
    let task = Task {
        robot: robot.to_owned(),
        episode: episode.instr_id.clone(),
        instruction: episode.instruction.clone(),
        kind: episode.kind,
    };
    // Recording only: the episode's own recorder (None when it is not recorded).
    let rec = rec.filter(|r| r.records(&episode.instr_id));
    let mut route = rec.map(|r| record_world::log_world(r, &sim, episode));
    link.put(keys::task(robot)?, &task).await?;

    let mut invalid_actions = 0;
    let mut timed_out = false;
    let mut action_rtt_us = Vec::new();
    let mut observed = Vec::new();
    let reference = crate::route::reference_positions(sim.scan(), episode);
    let mut step: u32 = 0;
    let mut stopped = false;
    while !stopped && !sim.is_done() && step < cfg.max_steps {
        let (det, cands) = sim.observe(robot, step);
        observed.push(observed_at(&sim, step, &reference));
        if let (Some(r), Some(route)) = (rec, route.as_mut()) {
            record_world::log_world_step(r, route, &sim, episode, step, Some(&det));
        }
        let det_bytes = wire::encode(&det)?;
        let cand_bytes = wire::encode(&cands)?;
        let step_start = Instant::now();
        let mut sends = 0u32;
        let action = loop {
            sends += 1;
            link.session
                .put(keys::detections(robot)?, det_bytes.clone())
                .await
                .map_err(|e| anyhow!(e))?;
            link.session
                .put(keys::candidates(robot)?, cand_bytes.clone())
                .await
                .map_err(|e| anyhow!(e))?;
            let sent = Instant::now();
            match next_action(
                link,
                &episode.instr_id,
                step,
                Duration::from_millis(cfg.resend_ms),
            )
            .await?
            {
                Some(a) => {
                    if sends == 1 {
                        action_rtt_us.push(micros(sent.elapsed()));
                    }
                    break Some(a);
                }
                None if step_start.elapsed() >= Duration::from_millis(cfg.step_timeout_ms) => {
                    break None
                }
                None => tracing::debug!(robot, step, "no action yet, re-sending observation"),
            }
        };
        let Some(action) = action else {
            tracing::warn!(
                robot,
                episode = episode.instr_id,
                step,
                "edge did not answer"
            );
            timed_out = true;
            break;
        };
        match sim.apply(&action.kind) {
            Ok(done) => stopped = done || matches!(action.kind, ActionKind::Stop),
            Err(e) => {
                invalid_actions += 1;
                tracing::warn!(robot, step, %e, "action refused");
            }
        }
        step += 1;
    }
    if let (Some(r), Some(route)) = (rec, route.as_mut()) {
        // Where the last action took the agent.
        record_world::log_world_step(r, route, &sim, episode, step, None);
    }
    let (report, report_received) = if timed_out {
        (EpisodeReport::default(), false)
    } else {
        if !stopped {
            // The simulator's cap ended it: tell the edge by starting nothing new; its own
            // report comes when it is cancelled by the next task, so do not wait.
            (EpisodeReport::default(), false)
        } else {
            match wait_report(
                link,
                &episode.instr_id,
                Duration::from_millis(cfg.report_timeout_ms),
            )
            .await?
            {
                Some(r) => (r, true),
                None => (EpisodeReport::default(), false),
            }
        }
    };
    if let (Some(r), Some(route)) = (rec, route.as_ref()) {
        // How the episode ended; after the edge's report, so that the edge has logged
        // its last step before the episode's own file is completed.
        record_world::finish(r, route, &sim, episode, step);
    }
    Ok(Driven {
        trajectory: sim.trajectory().to_vec(),
        report,
        report_received,
        v_time_s: sim.v_time_s(),
        invalid_actions,
        timed_out,
        wall_s: start.elapsed().as_secs_f64(),
        action_rtt_us,
        observed,
    })
}

/// A duration in whole microseconds, saturating.
fn micros(d: Duration) -> u32 {
    u32::try_from(d.as_micros()).unwrap_or(u32::MAX)
}

async fn next_action(
    link: &RobotLink,
    episode: &str,
    step: u32,
    wait: Duration,
) -> anyhow::Result<Option<Action>> {
    let deadline = tokio::time::Instant::now() + wait;
    loop {
        let sample = match tokio::time::timeout_at(deadline, link.actions.recv_async()).await {
            Err(_) => return Ok(None),
            Ok(Err(e)) => return Err(anyhow!("action subscriber closed: {e}")),
            Ok(Ok(s)) => s,
        };
        match wire::decode::<Action>(&sample.payload().to_bytes()) {
            Ok(a) if a.episode == episode && a.step == step => return Ok(Some(a)),
            Ok(_) => {} // an older step's or episode's action
            Err(e) => tracing::warn!(%e, "bad action ignored"),
        }
    }
}

async fn wait_report(
    link: &RobotLink,
    episode: &str,
    wait: Duration,
) -> anyhow::Result<Option<EpisodeReport>> {
    let deadline = tokio::time::Instant::now() + wait;
    loop {
        let sample = match tokio::time::timeout_at(deadline, link.reports.recv_async()).await {
            Err(_) => return Ok(None),
            Ok(Err(e)) => return Err(anyhow!("report subscriber closed: {e}")),
            Ok(Ok(s)) => s,
        };
        match wire::decode::<EpisodeReport>(&sample.payload().to_bytes()) {
            Ok(r) if r.episode == episode => return Ok(Some(r)),
            Ok(_) => {}
            Err(e) => tracing::warn!(%e, "bad report ignored"),
        }
    }
}

/// Settings of a whole SFCo-Nav run.
#[derive(Clone)]
pub struct RunConfig {
    /// Simulated robots driven in parallel.
    pub robots: usize,
    pub core: CoreConfig,
    pub client: ClientConfig,
    pub drive: DriveConfig,
    pub detector: DetectorConfig,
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
            Arc::new(move |episode: &str| r.stream_for(episode))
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
    for link in links {
        let queue = queue.clone();
        let results = results.clone();
        let world = world.clone();
        let on_done = on_done.clone();
        let cfg = cfg.clone();
        workers.push(tokio::spawn(async move {
            loop {
                let next = queue.lock().unwrap_or_else(|p| p.into_inner()).pop_front();
                let Some((i, ep)) = next else { break };
                let mut sim = EpisodeSim::from_world(&world, &ep, &cfg.detector, cfg.seed)?
                    .lead_along(&ep, cfg.oracle_moves);
                if let Some(to) = cfg.first_moves.as_ref().and_then(|m| m.get(&ep.instr_id)) {
                    sim = sim.lead_path(vec![ep.start.clone(), to.clone()]);
                }
                let driven =
                    drive_episode_recorded(&link, sim, &ep, &cfg.drive, cfg.recorder.as_ref())
                        .await?;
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

impl Driven {
    /// The harness record of this episode.
    pub fn record(&self, episode: &Episode) -> crate::eval::EpisodeRecord {
        let note = if self.timed_out {
            Some("the edge stopped answering".to_owned())
        } else if !self.report_received {
            Some("no episode report from the edge".to_owned())
        } else {
            None
        };
        crate::eval::EpisodeRecord {
            instr_id: episode.instr_id.clone(),
            trajectory: self.trajectory.clone(),
            planner_calls: self.report.planner_calls,
            fallbacks: self.report.fallbacks,
            l_tok: self.report.l_tok,
            v_tok: self.report.v_tok,
            l_time_s: self.report.l_time_s,
            v_time_s: self.v_time_s,
            steps: self.trajectory.len().saturating_sub(1) as u32,
            note,
            trace: self.trace(),
        }
    }

    /// The edge's per-step marks joined with where the simulator had the robot.
    fn trace(&self) -> Vec<crate::eval::StepRecord> {
        let marks: std::collections::HashMap<u32, &sfco_shared::msg::StepMark> =
            self.report.trace.iter().map(|m| (m.step, m)).collect();
        self.observed
            .iter()
            .filter_map(|(step, viewpoint, route_m)| {
                let m = marks.get(step)?;
                Some(crate::eval::StepRecord {
                    step: *step,
                    viewpoint: viewpoint.clone(),
                    confidence: m.confidence,
                    requested: m.requested,
                    route_m: *route_m,
                })
            })
            .collect()
    }
}

/// The system figures of one run of the full stack, as `summary.json` fields.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct RunFigures {
    /// Wall time of the run, seconds.
    pub run_wall_s: f64,
    pub episodes_per_s: f64,
    /// Episodes where the edge stopped answering.
    pub timed_out: usize,
    /// Actions the simulator refused, over all episodes.
    pub invalid_actions: u32,
    /// Edge step latency (the step's last input in -> action out), microseconds; 0
    /// without samples.
    pub edge_step_us_p50: f64,
    pub edge_step_us_p99: f64,
    /// The edge's wait for a step's inputs (first of detections and candidates in -> the
    /// other in), microseconds; 0 without samples.
    pub edge_input_wait_us_p50: f64,
    pub edge_input_wait_us_p99: f64,
    /// The decision alone (bridge, trigger rule, navigator; no decoding or publishing)
    /// of the steps in `edge_step_us_*`, microseconds, as the in-process edges measured
    /// it (the slowest edge's percentile); 0 with an external edge.
    pub edge_decide_us_p50: f64,
    pub edge_decide_us_p99: f64,
    /// The simulator's view of the edge step (its last input published -> the action
    /// received; with the edge in its own process this crosses Zenoh twice),
    /// microseconds; 0 without samples.
    pub sim_action_rtt_us_p50: f64,
    pub sim_action_rtt_us_p99: f64,
    /// Plan request round trip edge -> cloud -> edge, milliseconds; 0 without samples.
    pub trigger_rtt_ms_p50: f64,
    pub trigger_rtt_ms_p99: f64,
    pub rejected_detections_per_episode: f64,
    /// Candidates the edge dropped as invalid, over all episodes.
    pub rejected_candidates: u64,
    /// Plan replies dropped because their request was no longer pending, over all
    /// episodes.
    pub stale_replies: u64,
    /// The embedded cloud's totals (absent with an external cloud).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub cloud: Option<ServeStats>,
}

/// The run's system figures.
pub fn describe(out: &RunOutput) -> RunFigures {
    let n = out.driven.len().max(1) as f64;
    // Every per-step sample of one kind over the run's episodes, as f64.
    let samples = |f: fn(&Driven) -> &[u32]| -> Vec<f64> {
        (out.driven.iter())
            .flat_map(|(_, d)| f(d).iter().map(|&u| f64::from(u)))
            .collect()
    };
    let steps_us = samples(|d| &d.report.step_us);
    let waits_us = samples(|d| &d.report.input_wait_us);
    let action_rtt_us = samples(|d| &d.action_rtt_us);
    let rtt_ms: Vec<f64> = (out.driven.iter())
        .flat_map(|(_, d)| d.report.trigger_rtt_ms.iter().map(|&m| f64::from(m)))
        .collect();
    let rejected: u32 = out
        .driven
        .iter()
        .map(|(_, d)| d.report.rejected_detections)
        .sum();
    let total = |f: fn(&EpisodeReport) -> u32| -> u64 {
        out.driven
            .iter()
            .map(|(_, d)| u64::from(f(&d.report)))
            .sum()
    };
    use sfco_cloud::service::percentile;
    let worst_edge = |f: fn(&sfco_edge::app::EdgeStats) -> u32| -> f64 {
        out.edges
            .iter()
            .map(|e| f64::from(f(e)))
            .fold(0.0, f64::max)
    };
    RunFigures {
        run_wall_s: out.wall_s,
        episodes_per_s: out.driven.len() as f64 / out.wall_s.max(1e-9),
        timed_out: out.driven.iter().filter(|(_, d)| d.timed_out).count(),
        invalid_actions: out.driven.iter().map(|(_, d)| d.invalid_actions).sum(),
        edge_step_us_p50: percentile(&steps_us, 50.0),
        edge_step_us_p99: percentile(&steps_us, 99.0),
        edge_input_wait_us_p50: percentile(&waits_us, 50.0),
        edge_input_wait_us_p99: percentile(&waits_us, 99.0),
        edge_decide_us_p50: worst_edge(|e| e.decide_us_p50),
        edge_decide_us_p99: worst_edge(|e| e.decide_us_p99),
        sim_action_rtt_us_p50: percentile(&action_rtt_us, 50.0),
        sim_action_rtt_us_p99: percentile(&action_rtt_us, 99.0),
        trigger_rtt_ms_p50: percentile(&rtt_ms, 50.0),
        trigger_rtt_ms_p99: percentile(&rtt_ms, 99.0),
        rejected_detections_per_episode: f64::from(rejected) / n,
        rejected_candidates: total(|r| r.rejected_candidates),
        stale_replies: total(|r| r.stale_replies),
        cloud: out.cloud.clone(),
    }
}

/// The `--agent sfco` flags of `sfco-sim eval`.
#[derive(Debug, Clone, Default, clap::Args)]
pub struct SfcoArgs {
    /// [sfco] Simulated robots driven in parallel
    #[arg(long, default_value_t = 4)]
    pub robots: usize,
    /// [sfco] Edge config file (default: config/edge.toml when present)
    #[arg(long, value_name = "FILE")]
    pub edge_config: Option<std::path::PathBuf>,
    /// [sfco] Cloud config file for the embedded cloud (default: config/cloud.toml when present)
    #[arg(long, value_name = "FILE")]
    pub cloud_config: Option<std::path::PathBuf>,
    /// [sfco] Confidence threshold tau (1.0: plan every step)
    #[arg(long)]
    pub tau: Option<f64>,
    /// [sfco] Error bound: paper or psi
    #[arg(long, value_parser = sfco_edge::cli::parse_bound)]
    pub bound: Option<sfco_shared::bridge::BoundKind>,
    /// [sfco] Embedded cloud's planner: rules or openai
    #[arg(long)]
    pub planner: Option<sfco_cloud::config::PlannerKind>,
    /// [sfco] Record the embedded planner's exchanges to this JSON-lines file
    #[arg(long, value_name = "FILE")]
    pub record: Option<std::path::PathBuf>,
    /// [sfco] Answer plan requests from a recorded JSON-lines file
    #[arg(long, value_name = "FILE")]
    pub replay: Option<std::path::PathBuf>,
    /// [sfco] Use an external sfco-cloud (or router) at this endpoint instead of the
    /// embedded one (repeatable)
    #[arg(long, value_name = "ENDPOINT")]
    pub connect: Vec<String>,
    /// [sfco] No local fallback planner on the edge
    #[arg(long)]
    pub no_fallback: bool,
    /// [sfco] A first-move model file instead of the one the build embeds (from
    /// `sfco-sim fit-first-move --out FILE`)
    #[arg(long, value_name = "FILE")]
    pub first_move: Option<std::path::PathBuf>,
    /// [sfco] A pacing prior file instead of the one the build embeds (from `sfco-sim
    /// fit-pacing --out FILE`)
    #[arg(long, value_name = "FILE")]
    pub pacing: Option<std::path::PathBuf>,
    /// [sfco] Analysis: lead the robot along the first N moves of the reference path
    /// (its only candidate is the path's next viewpoint); it still decides when to stop
    #[arg(long, value_name = "N", default_value_t = 0)]
    pub oracle_moves: usize,
    /// [sfco] Rerun recording of the run: --rrd FILE, --rrd-dir DIR, --rrd-episodes ID,..,
    /// --rerun ADDR, --recording-id ID
    #[command(flatten)]
    pub rerun_rec: sfco_record::RecordArgs,
}

fn default_file(name: &str) -> Option<std::path::PathBuf> {
    let p = std::path::Path::new("config").join(name);
    p.exists().then_some(p)
}

impl SfcoArgs {
    /// The run settings: config files, then these flags on top.
    pub fn run_config(
        &self,
        sim: &crate::config::SimConfig,
        data: &std::path::Path,
    ) -> anyhow::Result<RunConfig> {
        let edge_file = self
            .edge_config
            .clone()
            .or_else(|| default_file("edge.toml"));
        let mut edge = match &edge_file {
            Some(p) => sfco_edge::config::EdgeConfig::load(p)?,
            None => sfco_edge::config::EdgeConfig::default(),
        };
        if let Some(t) = self.tau {
            edge.core.tau = t;
        }
        if let Some(b) = self.bound {
            edge.core.bound = b;
        }
        edge.core.navigator.max_steps = edge.core.navigator.max_steps.min(sim.eval.max_steps);
        if self.no_fallback {
            edge.client.fallback = false;
        }
        if let Some(p) = &self.first_move {
            edge.first_move = Some(p.clone());
        }
        if let Some(p) = &self.pacing {
            edge.pacing = Some(p.clone());
        }
        edge.load_learned().map_err(|e| anyhow!(e))?;
        for (what, file) in [
            ("first-move model", &edge.first_move),
            ("pacing prior", &edge.pacing),
        ] {
            if let Some(f) = file {
                eprintln!("{what} from {} instead of the embedded one", f.display());
            }
        }
        if self.oracle_moves > 0 {
            eprintln!(
                "analysis run: the robot is led along the first {} moves of the reference \
                 path (--oracle-moves); these are not the agent's scores",
                self.oracle_moves
            );
        }
        edge.validate().map_err(|e| anyhow!(e))?;

        let mut planner = None;
        if self.connect.is_empty() {
            let cloud_file = self
                .cloud_config
                .clone()
                .or_else(|| default_file("cloud.toml"));
            let mut cloud = match &cloud_file {
                Some(p) => sfco_cloud::config::CloudConfig::load(p)?,
                None => sfco_cloud::config::CloudConfig::default(),
            };
            if let Some(p) = self.planner {
                cloud.planner = p;
            }
            cloud.record = self.record.clone().or(cloud.record);
            cloud.replay = self.replay.clone().or(cloud.replay);
            cloud.validate().map_err(|e| anyhow!(e))?;
            let stats = match (cloud.planner, &cloud.stats) {
                // A statistics file named in the cloud config wins; else the training scans.
                (sfco_cloud::config::PlannerKind::Rules, None) => Some(train_stats(data)?),
                _ => None,
            };
            planner = Some(cloud.planner_with(stats)?);
        }
        let fallback: Option<Arc<dyn sfco_planner::Planner>> = if edge.client.fallback {
            Some(Arc::new(sfco_planner::RulesPlanner::new(
                train_stats(data)?,
                edge.fallback_rules.clone(),
            )?))
        } else {
            None
        };
        Ok(RunConfig {
            robots: self.robots,
            core: edge.core,
            client: edge.client,
            drive: DriveConfig {
                max_steps: sim.eval.max_steps + 1,
                ..DriveConfig::default()
            },
            detector: sim.detector.clone(),
            seed: sim.eval.seed,
            oracle_moves: self.oracle_moves,
            first_moves: None,
            connect: self.connect.clone(),
            planner,
            fallback,
            recorder: Recorder::open(&self.rerun_rec, &edge.recorder)?,
        })
    }
}
