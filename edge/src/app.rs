//! The edge's async shell: one robot's inputs (task, detections, candidates, plan
//! replies, shutdown) merged into one event loop that drives [`EpisodeCore`].

use crate::client::{Outcome, PlanClient};
use crate::episode::{CoreConfig, Effects, EpisodeCore};
use anyhow::{anyhow, Context};
use serde::{Deserialize, Serialize};
use sfco_record::Recorder;
use sfco_shared::msg::{Candidates, Detections, EpisodeReport, Message, Task};
use sfco_shared::{keys, wire};
use std::collections::BTreeMap;
use std::future::Future;
use std::sync::Arc;
use std::time::Instant;
use tokio::sync::mpsc;
use zenoh::bytes::Encoding;
use zenoh::sample::Sample;
use zenoh::Session;

/// Totals over the edge's lifetime, printed on exit.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct EdgeStats {
    pub episodes: u32,
    pub steps: u32,
    pub planner_calls: u32,
    pub fallbacks: u32,
    /// Messages that could not be decoded (logged, then dropped).
    pub bad_messages: u32,
    /// Detections dropped as invalid (the episode reports' sum), and detections messages
    /// refused whole for a text over its limit.
    pub rejected_detections: u32,
    /// Candidates dropped as invalid (the episode reports' sum), and candidates messages
    /// refused whole for a text over its limit.
    pub rejected_candidates: u32,
    /// Plan replies that answered a request no longer pending.
    pub stale_replies: u32,
    /// The edge step (the step's last input in -> action published) over the latest
    /// steps acted on at once ([`Recent::CAP`] at most), microseconds.
    #[serde(default)]
    pub step_us_p50: u32,
    #[serde(default)]
    pub step_us_p99: u32,
    /// Of the same steps: the decision alone (bridge, trigger rule, navigator), without
    /// decoding, pairing and publishing, microseconds.
    #[serde(default)]
    pub decide_us_p50: u32,
    #[serde(default)]
    pub decide_us_p99: u32,
    /// The ROS 2 side's counts, when `--ros2` is on.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ros2: Option<sfco_ros2::Ros2Stats>,
}

/// The latest samples of a per-step figure, bounded, for the exit line's percentiles.
#[derive(Default)]
struct Recent(std::collections::VecDeque<u32>);

impl Recent {
    const CAP: usize = 8192;

    fn push(&mut self, v: u32) {
        if self.0.len() == Self::CAP {
            self.0.pop_front();
        }
        self.0.push_back(v);
    }

    /// Nearest-rank percentile ([`sfco_shared::percentile`]; 0 without samples).
    fn percentile(&self, p: f64) -> u32 {
        let v: Vec<f64> = self.0.iter().map(|&u| f64::from(u)).collect();
        sfco_shared::percentile(&v, p) as u32
    }
}

/// Decodes an input, with the robot protocol version it was written in.
fn decode<M: Message>(sample: &Sample) -> Result<(M, u16), wire::WireError> {
    let json = sample.encoding() == &Encoding::APPLICATION_JSON;
    wire::decode_any_versioned(&sample.payload().to_bytes(), json)
}

/// Observations waiting for their other half, by step (bounded), each with the instant
/// its message arrived (taken on receipt, before decoding).
#[derive(Default)]
struct Pairing {
    det: BTreeMap<u32, (Detections, Instant)>,
    cands: BTreeMap<u32, (Candidates, Instant)>,
}

const MAX_UNPAIRED: usize = 8;

/// A step whose two inputs are both in.
struct Paired {
    det: Detections,
    cands: Candidates,
    /// The arrival of the step's first input.
    first: Instant,
    /// The arrival of its last input: where the edge step starts.
    last: Instant,
}

impl Pairing {
    fn trim(&mut self) {
        while self.det.len() > MAX_UNPAIRED {
            self.det.pop_first();
        }
        while self.cands.len() > MAX_UNPAIRED {
            self.cands.pop_first();
        }
    }

    fn take(&mut self, step: u32) -> Option<Paired> {
        if self.det.contains_key(&step) && self.cands.contains_key(&step) {
            let (det, td) = self.det.remove(&step)?;
            let (cands, tc) = self.cands.remove(&step)?;
            // Anything older can never be used now.
            self.det.retain(|s, _| *s > step);
            self.cands.retain(|s, _| *s > step);
            return Some(Paired {
                det,
                cands,
                first: td.min(tc),
                last: td.max(tc),
            });
        }
        None
    }
}

/// Microseconds from `from` to `to`, saturating at `u32::MAX`.
fn micros(from: Instant, to: Instant) -> u32 {
    u32::try_from(to.saturating_duration_since(from).as_micros()).unwrap_or(u32::MAX)
}

/// How the edge writes its outputs (action, telemetry, report).
#[derive(Debug, Clone, Copy)]
struct Outputs {
    /// JSON (`application/json`) for robots without bincode.
    json: bool,
    /// The robot protocol version of the robot's latest observation (today's before any):
    /// an older robot gets frames of the version it speaks.
    version: u16,
}

/// Encodes an output message as `out` says.
fn encode_out<M: Message>(msg: &M, out: Outputs) -> Result<(Vec<u8>, Encoding), wire::WireError> {
    if out.json {
        Ok((
            wire::encode_json_version(msg, out.version)?,
            Encoding::APPLICATION_JSON,
        ))
    } else {
        Ok((
            wire::encode_version(msg, out.version)?,
            Encoding::ZENOH_BYTES,
        ))
    }
}

/// Runs one robot's edge until `shutdown` resolves. With `json_outputs`, actions,
/// telemetry and reports are JSON (`application/json`) instead of bincode.
pub async fn run(
    robot: String,
    cfg: CoreConfig,
    json_outputs: bool,
    session: Session,
    client: Arc<PlanClient>,
    shutdown: impl Future<Output = ()>,
) -> anyhow::Result<EdgeStats> {
    run_recorded(robot, cfg, json_outputs, session, client, None, shutdown).await
}

/// [`run`], also logging every step, trigger and plan to `recorder` when it is `Some`.
pub async fn run_recorded(
    robot: String,
    cfg: CoreConfig,
    json_outputs: bool,
    session: Session,
    client: Arc<PlanClient>,
    recorder: Option<Recorder>,
    shutdown: impl Future<Output = ()>,
) -> anyhow::Result<EdgeStats> {
    run_with(
        robot,
        cfg,
        json_outputs,
        session,
        client,
        recorder,
        None,
        shutdown,
    )
    .await
}

/// [`run_recorded`], also speaking ROS 2 (rmw_zenoh) through `ros2` when it is `Some`:
/// its inputs drive the same episodes as the native keys, and every action, step and
/// report also goes out on its topics.
#[allow(clippy::too_many_arguments)]
pub async fn run_with(
    robot: String,
    cfg: CoreConfig,
    json_outputs: bool,
    session: Session,
    client: Arc<PlanClient>,
    recorder: Option<Recorder>,
    mut ros2: Option<crate::ros2::EdgeNode>,
    shutdown: impl Future<Output = ()>,
) -> anyhow::Result<EdgeStats> {
    cfg.validate().map_err(|e| anyhow!(e))?;
    let key = |k: Result<String, keys::KeyError>| k.with_context(|| format!("robot id {robot:?}"));
    let z = |e: zenoh::Error| anyhow!(e);
    let task_sub = session
        .declare_subscriber(key(keys::task(&robot))?)
        .await
        .map_err(z)?;
    let det_sub = session
        .declare_subscriber(key(keys::detections(&robot))?)
        .await
        .map_err(z)?;
    let cand_sub = session
        .declare_subscriber(key(keys::candidates(&robot))?)
        .await
        .map_err(z)?;
    let action_pub = session
        .declare_publisher(key(keys::action(&robot))?)
        .await
        .map_err(z)?;
    let tele_pub = session
        .declare_publisher(key(keys::telemetry(&robot))?)
        .await
        .map_err(z)?;
    let report_pub = session
        .declare_publisher(key(keys::report(&robot))?)
        .await
        .map_err(z)?;
    let _alive = session
        .liveliness()
        .declare_token(key(keys::edge_alive(&robot))?)
        .await
        .map_err(z)?;
    tracing::info!(robot, tau = cfg.tau, "edge ready");

    let (plan_tx, mut plan_rx) = mpsc::unbounded_channel::<Outcome>();
    let mut core: Option<EpisodeCore> = None;
    let mut pairing = Pairing::default();
    let mut stats = EdgeStats::default();
    let mut out = Outputs {
        json: json_outputs,
        version: sfco_shared::ROBOT_PROTOCOL_VERSION,
    };
    let (mut step_recent, mut decide_recent) = (Recent::default(), Recent::default());
    // Recording only: the step each outstanding request was made at.
    let mut request_steps: BTreeMap<u64, u32> = BTreeMap::new();
    tokio::pin!(shutdown);

    // Carries out what the core asked for.
    macro_rules! apply {
        ($fx:expr, $since:expr) => {{
            let fx: Effects = $fx;
            if let Some(req) = fx.request {
                if let Some(r) = &recorder {
                    r.log_request(&req);
                    request_steps.insert(req.request_id, req.step);
                    while request_steps.len() > MAX_UNPAIRED {
                        request_steps.pop_first();
                    }
                }
                let client = client.clone();
                let tx = plan_tx.clone();
                tokio::spawn(async move {
                    let outcome = client.request(&req).await;
                    let _ = tx.send(outcome);
                });
            }
            if let Some(action) = &fx.action {
                let (bytes, enc) = encode_out(action, out)?;
                action_pub.put(bytes).encoding(enc).await.map_err(z)?;
                // `$since`: the step's (first, last) input arrivals, for a fresh action.
                let since: Option<(Instant, Instant)> = $since;
                if let (Some((first, last)), Some(c)) = (since, core.as_mut()) {
                    let step_us = micros(last, Instant::now());
                    c.record_step_latency(step_us, micros(first, last));
                    step_recent.push(step_us);
                }
                if let Some(n) = ros2.as_mut() {
                    n.on_action(action).await?;
                }
            }
            if let Some(tel) = &fx.telemetry {
                if let (Some(r), Some(c)) = (&recorder, core.as_ref()) {
                    r.log_step(tel, cfg.tau, c.last_graph(), c.current_subgoal(), c.last_trace());
                }
                let (bytes, enc) = encode_out(tel, out)?;
                tele_pub.put(bytes).encoding(enc).await.map_err(z)?;
                if let Some(n) = ros2.as_mut() {
                    n.on_telemetry(tel).await?;
                }
            }
            if let Some(report) = fx.report {
                let report: EpisodeReport = report;
                stats.episodes += 1;
                stats.steps += report.steps;
                stats.planner_calls += report.planner_calls;
                stats.fallbacks += report.fallbacks;
                stats.rejected_detections += report.rejected_detections;
                stats.rejected_candidates += report.rejected_candidates;
                stats.stale_replies += report.stale_replies;
                tracing::info!(episode = report.episode, steps = report.steps, calls = report.planner_calls, stop = ?report.stop, "episode done");
                let (bytes, enc) = encode_out(&report, out)?;
                report_pub.put(bytes).encoding(enc).await.map_err(z)?;
                if let Some(n) = ros2.as_mut() {
                    n.on_report(&report).await?;
                }
            }
        }};
    }

    // Starts the episode of a task (from the native key or from ROS 2).
    macro_rules! start {
        ($task:expr) => {{
            let task: Task = $task;
            if let Some(old) = core.as_mut() {
                let fx = old.cancel();
                apply!(fx, None);
            }
            // The last report goes out before the new episode starts.
            tracing::info!(episode = task.episode, "episode start");
            pairing = Pairing::default();
            if let Some(r) = &recorder {
                r.log_task(&task);
            }
            // Request ids keep increasing across episodes, so a late reply to the last
            // episode can never be taken for one of this episode.
            let first_id = core.as_ref().map_or(1, EpisodeCore::next_request_id);
            let recorded = recorder.as_ref().is_some_and(|r| r.records(&task.episode));
            // The initial plan request goes out with the episode's first observation.
            let route = client.route_estimate(&task.instruction);
            let mut c = EpisodeCore::start(cfg.clone(), task, first_id).with_route_estimate(route);
            if recorded {
                c.keep_trace();
            }
            core = Some(c);
        }};
    }

    loop {
        // Biased: a task is handled before observations that arrived after it (Zenoh
        // delivers in order, but into separate channels).
        tokio::select! {
            biased;
            () = &mut shutdown => break,
            s = task_sub.recv_async() => {
                let Ok(s) = s else { break };
                let task: Task = match decode(&s) {
                    Ok((t, _)) => t,
                    Err(e) => { stats.bad_messages += 1; tracing::warn!(%e, "bad task"); continue }
                };
                if task.robot != robot {
                    stats.bad_messages += 1;
                    tracing::warn!(robot = task.robot, "task for another robot ignored");
                    continue;
                }
                start!(task);
            }
            Some(input) = crate::ros2::recv(ros2.as_mut()) => {
                use crate::ros2::Input;
                match input {
                    Input::Task(task) => { start!(task); continue }
                    Input::Detections(d) => { pairing.det.insert(d.step, (d, Instant::now())); }
                    Input::Candidates(c) => { pairing.cands.insert(c.step, (c, Instant::now())); }
                    Input::Dropped => { stats.bad_messages += 1; continue }
                }
                pairing.trim();
            }
            s = det_sub.recv_async() => {
                let Ok(s) = s else { break };
                let arrived = Instant::now();
                match decode::<Detections>(&s) {
                    Ok((d, v)) => { out.version = v; pairing.det.insert(d.step, (d, arrived)); }
                    Err(e) if e.is_invalid_content() => { stats.rejected_detections += 1; tracing::warn!(%e, "detections refused"); continue }
                    Err(e) => { stats.bad_messages += 1; tracing::warn!(%e, "bad detections"); continue }
                }
                pairing.trim();
            }
            s = cand_sub.recv_async() => {
                let Ok(s) = s else { break };
                let arrived = Instant::now();
                match decode::<Candidates>(&s) {
                    Ok((c, v)) => { out.version = v; pairing.cands.insert(c.step, (c, arrived)); }
                    Err(e) if e.is_invalid_content() => { stats.rejected_candidates += 1; tracing::warn!(%e, "candidates refused"); continue }
                    Err(e) => { stats.bad_messages += 1; tracing::warn!(%e, "bad candidates"); continue }
                }
                pairing.trim();
            }
            Some(outcome) = plan_rx.recv() => {
                let Some(c) = core.as_mut() else { continue };
                match outcome.result {
                    Ok(plan) => {
                        if let Some(r) = &recorder {
                            let step = request_steps.remove(&outcome.request_id);
                            if c.pending() == Some(outcome.request_id) {
                                let ep = c.task().episode.clone();
                                let rtt_ms = outcome.rtt.as_secs_f64() * 1e3;
                                r.log_plan(&ep, step.unwrap_or(0), &plan, outcome.source, rtt_ms);
                            }
                        }
                        let fx = c.on_plan(outcome.request_id, &plan, outcome.source, outcome.rtt.as_secs_f64());
                        apply!(fx, None);
                    }
                    Err(e) => {
                        // No cloud and no fallback: the episode cannot go on.
                        tracing::error!(%e, "no plan");
                        let fx = c.cancel();
                        apply!(fx, None);
                    }
                }
                continue;
            }
        }
        // A detection or candidates message arrived: act if its step is complete.
        let ready = pairing
            .det
            .keys()
            .rev()
            .copied()
            .find(|s| pairing.cands.contains_key(s));
        if let (Some(step), Some(c)) = (ready, core.as_mut()) {
            if let Some(p) = pairing.take(step) {
                let decide_start = Instant::now();
                let fx = c.on_observation(&p.det, p.cands);
                let decide_us = micros(decide_start, Instant::now());
                let held = fx.action.is_none() || fx.resent;
                if !held {
                    decide_recent.push(decide_us);
                }
                apply!(fx, if held { None } else { Some((p.first, p.last)) });
            }
        }
    }
    if let Some(c) = core.as_mut() {
        let fx = c.cancel();
        apply!(fx, None);
    }
    stats.ros2 = ros2.as_ref().map(|n| n.stats().clone());
    stats.step_us_p50 = step_recent.percentile(50.0);
    stats.step_us_p99 = step_recent.percentile(99.0);
    stats.decide_us_p50 = decide_recent.percentile(50.0);
    stats.decide_us_p99 = decide_recent.percentile(99.0);
    Ok(stats)
}
