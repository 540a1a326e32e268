//! The cloud's async shell: a Zenoh queryable that serves plan requests.
//!
//! Each replica serves `sfco/planner/{replica}/plan` and holds the liveliness token
//! `sfco/alive/planner/{replica}`, so edges can find it and spread load over replicas.
//! At most `max_concurrency` requests are planned at once (others wait in Zenoh's queue).
//! A payload that does not decode is answered with a Zenoh error reply and counted; it
//! never stops the service. A request over the [`RequestLimits`] (instruction, history,
//! perceived list) is answered with a non-retryable failure before any tokenising, and
//! counted. Shutdown stops taking queries, lets in-flight ones finish (bounded by
//! `drain_ms`), drops the token and returns the totals. The counts are
//! [`crate::metrics::Metrics`] (atomics, and a fixed-size latency histogram, so a
//! replica's memory does not grow with the requests it serves); the replica also answers
//! `sfco/planner/{replica}/stats` with them as JSON.

use crate::backend::Backend;
use crate::metrics::{Metrics, Outcome};
use anyhow::anyhow;
use serde::{Deserialize, Serialize};
use sfco_shared::msg::{PlanFailure, PlanReply, PlanRequest};
use sfco_shared::{keys, wire};
use std::future::Future;
use std::sync::Arc;
use std::time::{Duration, Instant};
use tokio::sync::Semaphore;
use tracing::Instrument;
use zenoh::Session;

pub use crate::metrics::{Latency, ServeStats};

/// What a replica accepts in one request; checked before planning.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RequestLimits {
    /// Characters of the instruction.
    pub max_instruction_chars: usize,
    /// Subgoals in the history.
    pub max_history: usize,
    /// Objects in the perceived list.
    pub max_perceived: usize,
    /// Characters of one label (history entry or perceived object).
    pub max_label_chars: usize,
    /// Waypoints of the world, visited and frontier each, and subgoals reached in it.
    pub max_world_waypoints: usize,
    /// Labels and neighbours of one world waypoint, each.
    pub max_world_labels: usize,
    /// Bytes of one world waypoint's caption (`scene`).
    pub max_scene_bytes: usize,
}

impl Default for RequestLimits {
    fn default() -> Self {
        RequestLimits {
            max_instruction_chars: 4_000,
            max_history: 64,
            max_perceived: 64,
            max_label_chars: 64,
            max_world_waypoints: sfco_shared::msg::MAX_WORLD_WAYPOINTS,
            max_world_labels: sfco_shared::msg::MAX_WORLD_LABELS,
            max_scene_bytes: sfco_shared::msg::MAX_SCENE_BYTES,
        }
    }
}

/// A request over the [`RequestLimits`].
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum OverLimit {
    #[error("the instruction has {chars} characters, more than the {max} accepted")]
    Instruction { chars: usize, max: usize },
    #[error("the history has {len} subgoals, more than the {max} accepted")]
    History { len: usize, max: usize },
    #[error("the perceived list has {len} objects, more than the {max} accepted")]
    Perceived { len: usize, max: usize },
    #[error("a label has {chars} characters, more than the {max} accepted")]
    Label { chars: usize, max: usize },
    #[error("the world lists {len} {what}, more than the {max} accepted")]
    World {
        what: &'static str,
        len: usize,
        max: usize,
    },
    #[error("a world waypoint has a position that is not a finite number")]
    WorldPosition,
    #[error("a world waypoint's caption has {bytes} bytes, more than the {max} accepted")]
    Scene { bytes: usize, max: usize },
}

impl RequestLimits {
    /// Checks a request against the limits (pure; nothing is tokenised).
    pub fn check(&self, req: &PlanRequest) -> Result<(), OverLimit> {
        let chars = req.instruction.chars().count();
        if chars > self.max_instruction_chars {
            return Err(OverLimit::Instruction {
                chars,
                max: self.max_instruction_chars,
            });
        }
        if req.history.len() > self.max_history {
            return Err(OverLimit::History {
                len: req.history.len(),
                max: self.max_history,
            });
        }
        if req.perceived.len() > self.max_perceived {
            return Err(OverLimit::Perceived {
                len: req.perceived.len(),
                max: self.max_perceived,
            });
        }
        let none = sfco_shared::msg::WorldView::default();
        let world = req.world.as_ref().unwrap_or(&none);
        let waypoints = || world.visited.iter().chain(&world.frontier);
        for (what, len) in [
            ("visited waypoints", world.visited.len()),
            ("frontier waypoints", world.frontier.len()),
            ("reached subgoals", world.reached.len()),
        ] {
            if len > self.max_world_waypoints {
                return Err(OverLimit::World {
                    what,
                    len,
                    max: self.max_world_waypoints,
                });
            }
        }
        for w in waypoints() {
            for (what, len) in [
                ("labels at one waypoint", w.labels.len()),
                ("neighbours of one waypoint", w.edges.len()),
            ] {
                if len > self.max_world_labels {
                    return Err(OverLimit::World {
                        what,
                        len,
                        max: self.max_world_labels,
                    });
                }
            }
            if !w.position_m.iter().all(|v| v.is_finite()) {
                return Err(OverLimit::WorldPosition);
            }
            if let Some(bytes) =
                (w.scene.as_ref().map(String::len)).filter(|&b| b > self.max_scene_bytes)
            {
                return Err(OverLimit::Scene {
                    bytes,
                    max: self.max_scene_bytes,
                });
            }
        }
        let labels = req
            .history
            .iter()
            .map(String::as_str)
            .chain(req.perceived.iter().map(|p| p.label.as_str()))
            .chain(waypoints().flat_map(|w| {
                std::iter::once(w.id.as_str())
                    .chain(w.labels.iter().map(String::as_str))
                    .chain(w.edges.iter().map(String::as_str))
            }))
            .chain(world.at.iter().map(String::as_str))
            .chain((world.reached.iter()).flat_map(|r| [r.object.as_str(), r.waypoint.as_str()]));
        if let Some(chars) = labels
            .map(|l| l.chars().count())
            .find(|&n| n > self.max_label_chars)
        {
            return Err(OverLimit::Label {
                chars,
                max: self.max_label_chars,
            });
        }
        Ok(())
    }
}

/// Percentile (nearest rank) of unsorted samples; 0 when empty.
pub use sfco_shared::percentile;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ServiceConfig {
    /// Replica id: `[A-Za-z0-9_.-]{1,64}`.
    pub replica: String,
    /// Requests planned at once.
    pub max_concurrency: usize,
    /// Time in-flight requests get to finish at shutdown, milliseconds.
    pub drain_ms: u64,
    /// Serve `GET /metrics` (Prometheus text) on this address; None: off.
    pub metrics: Option<std::net::SocketAddr>,
    /// What one request may hold.
    pub limits: RequestLimits,
}

impl Default for ServiceConfig {
    fn default() -> Self {
        ServiceConfig {
            replica: "cloud1".into(),
            max_concurrency: 64,
            drain_ms: 5_000,
            metrics: None,
            limits: RequestLimits::default(),
        }
    }
}

/// What is wrong with a [`ServiceConfig`].
#[derive(Debug, PartialEq, Eq, thiserror::Error)]
pub enum ServiceConfigError {
    #[error("replica: {0}")]
    Replica(#[source] keys::KeyError),
    #[error("max_concurrency must be >= 1")]
    NoConcurrency,
}

impl ServiceConfig {
    /// Checks the values (pure).
    pub fn validate(&self) -> Result<(), ServiceConfigError> {
        keys::validate_id(&self.replica).map_err(ServiceConfigError::Replica)?;
        if self.max_concurrency == 0 {
            return Err(ServiceConfigError::NoConcurrency);
        }
        Ok(())
    }
}

/// Serves plan requests on `session` until `shutdown` resolves.
pub async fn serve(
    session: Session,
    cfg: ServiceConfig,
    planner: Arc<dyn Backend>,
    shutdown: impl Future<Output = ()>,
) -> anyhow::Result<ServeStats> {
    serve_recorded(session, cfg, planner, None, shutdown).await
}

/// Logs one served request into a Rerun recording, under the request's episode:
/// `{episode}/cloud/requests` (text), `cloud/latency_ms` and `cloud/tokens` (scalars), on
/// the `step` timeline at the request's step.
fn log_served(
    rec: &rerun::RecordingStream,
    episode: &str,
    replica: &str,
    req: &PlanRequest,
    ms: f64,
    result: &Result<sfco_shared::msg::Plan, crate::backend::PlanError>,
) {
    let path = |leaf: &str| {
        rerun::EntityPath::new(vec![
            rerun::EntityPathPart::new(episode),
            "cloud".into(),
            leaf.into(),
        ])
    };
    rec.set_time_sequence("step", i64::from(req.step));
    let (text, level, tokens) = match result {
        Ok(plan) => (
            format!(
                "{replica}: request {} from {} ({:?}) -> {} subgoals by {} in {ms:.1} ms",
                req.request_id,
                req.robot,
                req.trigger,
                plan.chain.len(),
                plan.planner
            ),
            rerun::TextLogLevel::INFO,
            Some(u64::from(plan.usage.prompt_tokens) + u64::from(plan.usage.completion_tokens)),
        ),
        Err(e) => (
            format!(
                "{replica}: request {} from {} failed in {ms:.1} ms: {e}",
                req.request_id, req.robot
            ),
            rerun::TextLogLevel::ERROR,
            None,
        ),
    };
    let mut logged = rec.log(
        path("requests"),
        &rerun::TextLog::new(text).with_level(level),
    );
    logged = logged.and(rec.log(path("latency_ms"), &rerun::Scalars::single(ms)));
    if let Some(t) = tokens {
        logged = logged.and(rec.log(path("tokens"), &rerun::Scalars::single(t as f64)));
    }
    if let Err(e) = logged {
        tracing::warn!(%e, "rerun log failed");
    }
}

/// The recording a request of an episode goes to (None: that episode is not recorded):
/// one stream for everything, or one per episode (`sfco-sim eval --rrd-dir`), and the
/// name the episode is recorded under (its id, or the name the simulator gave it).
pub type RecordingFor = Arc<dyn Fn(&str) -> Option<(rerun::RecordingStream, String)> + Send + Sync>;

/// [`serve`], also logging each request to `rec` when it is `Some`.
pub async fn serve_recorded(
    session: Session,
    cfg: ServiceConfig,
    planner: Arc<dyn Backend>,
    rec: Option<rerun::RecordingStream>,
    shutdown: impl Future<Output = ()>,
) -> anyhow::Result<ServeStats> {
    let route = rec.map(|r| -> RecordingFor {
        Arc::new(move |episode: &str| Some((r.clone(), episode.to_owned())))
    });
    serve_routed(session, cfg, planner, route, shutdown).await
}

/// [`serve`], logging each request to the recording `rec` gives for its episode.
pub async fn serve_routed(
    session: Session,
    cfg: ServiceConfig,
    planner: Arc<dyn Backend>,
    rec: Option<RecordingFor>,
    shutdown: impl Future<Output = ()>,
) -> anyhow::Result<ServeStats> {
    let llm = planner.llm_metrics().unwrap_or_default();
    let metrics = Arc::new(Metrics::with_llm(&cfg.replica, &planner.name(), llm));
    serve_metered(session, cfg, planner, rec, metrics, shutdown).await
}

/// [`serve_routed`], counting into `metrics` (which `sfco-cloud --metrics` also serves
/// over HTTP); the same numbers answer queries on `sfco/planner/{replica}/stats`.
pub async fn serve_metered(
    session: Session,
    cfg: ServiceConfig,
    planner: Arc<dyn Backend>,
    rec: Option<RecordingFor>,
    metrics: Arc<Metrics>,
    shutdown: impl Future<Output = ()>,
) -> anyhow::Result<ServeStats> {
    cfg.validate().map_err(|e| anyhow!(e))?;
    let z = |e: zenoh::Error| anyhow!(e);
    let key = keys::planner(&cfg.replica)?;
    let queryable = session.declare_queryable(&key).await.map_err(z)?;
    let stats_queryable = session
        .declare_queryable(keys::planner_stats(&cfg.replica)?)
        .await
        .map_err(z)?;
    let token = session
        .liveliness()
        .declare_token(keys::planner_alive(&cfg.replica)?)
        .await
        .map_err(z)?;
    tracing::info!(
        replica = cfg.replica,
        key,
        planner = planner.name(),
        "planner serving"
    );
    let stats_task = tokio::spawn(answer_stats(stats_queryable, metrics.clone()));

    let permits = Arc::new(Semaphore::new(cfg.max_concurrency));
    tokio::pin!(shutdown);
    loop {
        let permit = tokio::select! {
            () = &mut shutdown => break,
            p = permits.clone().acquire_owned() => match p {
                Ok(p) => p,
                Err(_) => break,
            },
        };
        let query = tokio::select! {
            () = &mut shutdown => break,
            q = queryable.recv_async() => match q {
                Ok(q) => q,
                Err(_) => break,
            },
        };
        let planner = planner.clone();
        let metrics = metrics.clone();
        let replica = cfg.replica.clone();
        let rec = rec.clone();
        let limits = cfg.limits.clone();
        tokio::spawn(async move {
            let _permit = permit;
            let arrived = Instant::now();
            let _in_flight = metrics.start();
            let outcome = handle(&query, planner, &limits, &replica, rec).await;
            metrics.finish(outcome.0, arrived.elapsed());
            if let Some((prompt, completion)) = outcome.1 {
                metrics.tokens(prompt, completion);
            }
        });
    }
    // Drain: take every permit back, or give up after drain_ms.
    let all = u32::try_from(cfg.max_concurrency).unwrap_or(u32::MAX);
    let drained = tokio::time::timeout(
        Duration::from_millis(cfg.drain_ms),
        permits.acquire_many(all),
    )
    .await;
    if drained.is_err() {
        tracing::warn!("shutdown: in-flight requests did not finish in time");
    }
    token.undeclare().await.map_err(z)?;
    queryable.undeclare().await.map_err(z)?;
    stats_task.abort();
    Ok(metrics.snapshot())
}

/// Answers every query on the stats key with the JSON snapshot of `metrics`.
async fn answer_stats(
    queryable: zenoh::query::Queryable<zenoh::handlers::FifoChannelHandler<zenoh::query::Query>>,
    metrics: Arc<Metrics>,
) {
    while let Ok(query) = queryable.recv_async().await {
        let sent = match serde_json::to_vec(&metrics.snapshot()) {
            Ok(json) => query.reply(query.key_expr().clone(), json).await,
            Err(e) => query.reply_err(e.to_string()).await,
        };
        if let Err(e) = sent {
            tracing::warn!(%e, "stats reply failed");
        }
    }
}

/// Handles one plan query: decodes, checks the limits, plans, replies. Returns how it
/// ended and, for a plan, its prompt and completion tokens.
async fn handle(
    query: &zenoh::query::Query,
    planner: Arc<dyn Backend>,
    limits: &RequestLimits,
    replica: &str,
    rec: Option<RecordingFor>,
) -> (Outcome, Option<(u64, u64)>) {
    let bytes = query
        .payload()
        .map(|p| p.to_bytes().into_owned())
        .unwrap_or_default();
    let req: PlanRequest = match wire::decode(&bytes) {
        Ok(r) => r,
        Err(e) => {
            tracing::warn!(%e, "bad plan request");
            if let Err(e) = query.reply_err(e.to_string()).await {
                tracing::warn!(%e, "error reply failed");
            }
            return (Outcome::Refused, None);
        }
    };
    // One span per request: everything logged while it is handled names it.
    let span = tracing::info_span!(
        "plan",
        request = req.request_id,
        robot = %req.robot,
        episode = %req.episode,
        step = req.step,
    );
    async move {
        if let Err(e) = limits.check(&req) {
            tracing::warn!(%e, "request over the limits");
            let reply = PlanReply {
                request_id: req.request_id,
                replica: replica.to_owned(),
                result: Err(PlanFailure {
                    message: e.to_string(),
                    retryable: false,
                }),
            };
            send_reply(query, &reply).await;
            return (Outcome::OverLimits, None);
        }
        let start = Instant::now();
        let result = planner.plan(&req).await;
        let ms = start.elapsed().as_secs_f64() * 1e3;
        if let Some((rec, name)) = rec.as_ref().and_then(|route| route(&req.episode)) {
            log_served(&rec, &name, replica, &req, ms, &result);
        }
        let outcome = match &result {
            Ok(plan) => (
                Outcome::Ok,
                Some((
                    u64::from(plan.usage.prompt_tokens),
                    u64::from(plan.usage.completion_tokens),
                )),
            ),
            Err(e) => {
                tracing::warn!(%e, "planner failed");
                (Outcome::Error, None)
            }
        };
        let reply = PlanReply {
            request_id: req.request_id,
            replica: replica.to_owned(),
            result: result.map_err(|e| PlanFailure {
                message: e.to_string(),
                retryable: e.retryable(),
            }),
        };
        send_reply(query, &reply).await;
        outcome
    }
    .instrument(span)
    .await
}

/// Answers `query` with `reply` (an error reply when it does not encode); a reply that
/// cannot be sent is logged: the requester's timeout and retries take it from there.
async fn send_reply(query: &zenoh::query::Query, reply: &PlanReply) {
    let sent = match wire::encode(reply) {
        Ok(bytes) => query.reply(query.key_expr().clone(), bytes).await,
        Err(e) => query.reply_err(e.to_string()).await,
    };
    if let Err(e) = sent {
        tracing::warn!(%e, "reply failed");
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentile_nearest_rank() {
        let v: Vec<f64> = (1..=100).map(f64::from).collect();
        assert_eq!(percentile(&v, 50.0), 50.0);
        assert_eq!(percentile(&v, 99.0), 99.0);
        assert_eq!(percentile(&v, 100.0), 100.0);
        assert_eq!(percentile(&[], 50.0), 0.0);
        assert_eq!(percentile(&[3.0], 99.0), 3.0);
    }

    #[test]
    fn limits_name_what_is_over() {
        let req = |instruction: &str, history: usize, perceived: usize| PlanRequest {
            robot: "r".into(),
            episode: "e".into(),
            request_id: 1,
            step: 0,
            trigger: sfco_shared::msg::Trigger::Initial,
            instruction: instruction.into(),
            history: vec!["sofa".into(); history],
            perceived: vec![
                sfco_shared::msg::SeenObject {
                    label: "chair".into(),
                    dist_m: 1.0,
                    bearing_rad: 0.0,
                };
                perceived
            ],
            options: Default::default(),
            world: None,
        };
        let l = RequestLimits::default();
        assert!(l.check(&req("walk", 64, 64)).is_ok());
        let long = "x".repeat(4001);
        assert_eq!(
            l.check(&req(&long, 0, 0)),
            Err(OverLimit::Instruction {
                chars: 4001,
                max: 4000
            })
        );
        assert!(matches!(
            l.check(&req("w", 65, 0)),
            Err(OverLimit::History { len: 65, .. })
        ));
        assert!(matches!(
            l.check(&req("w", 0, 65)),
            Err(OverLimit::Perceived { len: 65, .. })
        ));
        let mut r = req("w", 1, 0);
        r.history[0] = "y".repeat(65);
        assert!(l
            .check(&r)
            .unwrap_err()
            .to_string()
            .contains("65 characters"));

        // The world: as many waypoints, labels and neighbours as the edge sends at most.
        use sfco_shared::msg::{
            Waypoint, WorldView, MAX_SCENE_BYTES, MAX_WORLD_LABELS, MAX_WORLD_WAYPOINTS,
        };
        let wp = |i: usize| Waypoint {
            id: format!("w{i}"),
            position_m: [i as f32, 0.0, 0.0],
            step: Some(i as u32),
            labels: vec!["sofa".into(); MAX_WORLD_LABELS],
            edges: vec!["w0".into(); 8],
            scene: None,
        };
        let mut r = req("w", 0, 0);
        r.world = Some(WorldView {
            visited: (0..MAX_WORLD_WAYPOINTS).map(wp).collect(),
            frontier: (0..MAX_WORLD_WAYPOINTS).map(wp).collect(),
            at: Some("w3".into()),
            reached: Vec::new(),
        });
        assert_eq!(l.check(&r), Ok(()));
        let world = |r: &mut PlanRequest| r.world.as_mut().unwrap().clone();
        let mut over = r.clone();
        let mut w = world(&mut over);
        w.visited.push(wp(99));
        over.world = Some(w);
        assert!(matches!(
            l.check(&over),
            Err(OverLimit::World {
                what: "visited waypoints",
                len: 65,
                max: 64
            })
        ));
        let mut over = r.clone();
        let mut w = world(&mut over);
        w.frontier[5].labels.push("lamp".into());
        over.world = Some(w);
        assert!(l
            .check(&over)
            .unwrap_err()
            .to_string()
            .contains("labels at one waypoint"));
        let mut over = r.clone();
        let mut w = world(&mut over);
        w.visited[0].position_m[1] = f32::NAN;
        over.world = Some(w);
        assert_eq!(l.check(&over), Err(OverLimit::WorldPosition));
        // A caption at the limit passes; one byte over is refused, naming its size.
        let mut over = r.clone();
        let mut w = world(&mut over);
        w.frontier[2].scene = Some("k".repeat(MAX_SCENE_BYTES));
        over.world = Some(w.clone());
        assert_eq!(l.check(&over), Ok(()));
        w.frontier[2].scene = Some("k".repeat(MAX_SCENE_BYTES + 1));
        over.world = Some(w);
        assert_eq!(
            l.check(&over),
            Err(OverLimit::Scene {
                bytes: MAX_SCENE_BYTES + 1,
                max: MAX_SCENE_BYTES
            })
        );
        let mut over = r.clone();
        let mut w = world(&mut over);
        w.at = Some("z".repeat(65));
        over.world = Some(w);
        assert!(matches!(
            l.check(&over),
            Err(OverLimit::Label { chars: 65, .. })
        ));
    }

    #[test]
    fn config_validation() {
        assert!(ServiceConfig::default().validate().is_ok());
        let bad = ServiceConfig {
            replica: "a*b".into(),
            ..ServiceConfig::default()
        };
        let e = bad.validate().unwrap_err();
        assert!(matches!(e, ServiceConfigError::Replica(_)), "{e}");
        assert!(e.to_string().contains("replica"), "{e}");
    }
}
