//! The cloud's async shell: a Zenoh queryable that serves plan requests.
//!
//! Each replica serves `sfco/planner/{replica}/plan` and holds the liveliness token
//! `sfco/alive/planner/{replica}`, so edges can find it and spread load over replicas.
//! At most `max_concurrency` requests are planned at once (others wait in Zenoh's queue).
//! A payload that does not decode is answered with a Zenoh error reply and counted; it
//! never stops the service. Shutdown stops taking queries, lets in-flight ones finish
//! (bounded by `drain_ms`), drops the token and returns the totals.

use crate::planner::Planner;
use anyhow::anyhow;
use serde::{Deserialize, Serialize};
use sfco_shared::msg::{PlanFailure, PlanReply, PlanRequest};
use sfco_shared::{keys, wire};
use std::future::Future;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tokio::sync::Semaphore;
use tracing::Instrument;
use zenoh::Session;

/// What one replica did over its lifetime; printed as one JSON line at shutdown.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct ServeStats {
    pub replica: String,
    pub planner: String,
    /// Requests answered with a plan.
    pub served: u64,
    /// Requests answered with a planner error, plus undecodable ones.
    pub errors: u64,
    /// Of the errors: payloads that were not a valid PlanRequest.
    pub bad_requests: u64,
    pub prompt_tokens: u64,
    pub completion_tokens: u64,
    pub latency_ms_p50: f64,
    pub latency_ms_p99: f64,
}

#[derive(Default)]
struct Tally {
    stats: ServeStats,
    latencies_ms: Vec<f64>,
}

/// Percentile (nearest rank) of unsorted samples; 0 when empty.
pub fn percentile(samples: &[f64], p: f64) -> f64 {
    if samples.is_empty() {
        return 0.0;
    }
    let mut v = samples.to_vec();
    v.sort_by(f64::total_cmp);
    let rank = ((p / 100.0) * v.len() as f64).ceil() as usize;
    v[rank.clamp(1, v.len()) - 1]
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ServiceConfig {
    /// Replica id: `[A-Za-z0-9_.-]{1,64}`.
    pub replica: String,
    /// Requests planned at once.
    pub max_concurrency: usize,
    /// Time in-flight requests get to finish at shutdown, milliseconds.
    pub drain_ms: u64,
}

impl Default for ServiceConfig {
    fn default() -> Self {
        ServiceConfig {
            replica: "cloud1".into(),
            max_concurrency: 64,
            drain_ms: 5_000,
        }
    }
}

impl ServiceConfig {
    pub fn validate(&self) -> Result<(), String> {
        keys::validate_id(&self.replica).map_err(|e| format!("replica: {e}"))?;
        if self.max_concurrency == 0 {
            return Err("max_concurrency must be >= 1".into());
        }
        Ok(())
    }
}

/// Serves plan requests on `session` until `shutdown` resolves.
pub async fn serve(
    session: Session,
    cfg: ServiceConfig,
    planner: Arc<dyn Planner>,
    shutdown: impl Future<Output = ()>,
) -> anyhow::Result<ServeStats> {
    serve_recorded(session, cfg, planner, None, shutdown).await
}

/// Logs one served request into a Rerun recording, under the request's episode:
/// `{episode}/cloud/requests` (text), `cloud/latency_ms` and `cloud/tokens` (scalars), on
/// the `step` timeline at the request's step.
fn log_served(
    rec: &rerun::RecordingStream,
    replica: &str,
    req: &PlanRequest,
    ms: f64,
    result: &Result<sfco_shared::msg::Plan, crate::planner::PlanError>,
) {
    let path = |leaf: &str| {
        rerun::EntityPath::new(vec![
            rerun::EntityPathPart::new(req.episode.as_str()),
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
/// one stream for everything, or one per episode (`sfco-sim eval --rrd-dir`).
pub type RecordingFor = Arc<dyn Fn(&str) -> Option<rerun::RecordingStream> + Send + Sync>;

/// [`serve`], also logging each request to `rec` when it is `Some`.
pub async fn serve_recorded(
    session: Session,
    cfg: ServiceConfig,
    planner: Arc<dyn Planner>,
    rec: Option<rerun::RecordingStream>,
    shutdown: impl Future<Output = ()>,
) -> anyhow::Result<ServeStats> {
    let route = rec.map(|r| -> RecordingFor { Arc::new(move |_: &str| Some(r.clone())) });
    serve_routed(session, cfg, planner, route, shutdown).await
}

/// [`serve`], logging each request to the recording `rec` gives for its episode.
pub async fn serve_routed(
    session: Session,
    cfg: ServiceConfig,
    planner: Arc<dyn Planner>,
    rec: Option<RecordingFor>,
    shutdown: impl Future<Output = ()>,
) -> anyhow::Result<ServeStats> {
    cfg.validate().map_err(|e| anyhow!(e))?;
    let z = |e: zenoh::Error| anyhow!(e);
    let key = keys::planner(&cfg.replica)?;
    let queryable = session.declare_queryable(&key).await.map_err(z)?;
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

    let tally = Arc::new(Mutex::new(Tally {
        stats: ServeStats {
            replica: cfg.replica.clone(),
            planner: planner.name(),
            ..ServeStats::default()
        },
        latencies_ms: Vec::new(),
    }));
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
        let tally = tally.clone();
        let replica = cfg.replica.clone();
        let rec = rec.clone();
        tokio::spawn(async move {
            let _permit = permit;
            let bytes = query
                .payload()
                .map(|p| p.to_bytes().into_owned())
                .unwrap_or_default();
            let req: PlanRequest = match wire::decode(&bytes) {
                Ok(r) => r,
                Err(e) => {
                    tracing::warn!(%e, "bad plan request");
                    lock(&tally).stats.errors += 1;
                    lock(&tally).stats.bad_requests += 1;
                    if let Err(e) = query.reply_err(e.to_string()).await {
                        tracing::warn!(%e, "error reply failed");
                    }
                    return;
                }
            };
            let span = tracing::info_span!("plan", robot = req.robot, request = req.request_id);
            let start = Instant::now();
            let result = planner.plan(&req).instrument(span).await;
            let ms = start.elapsed().as_secs_f64() * 1e3;
            if let Some(rec) = rec.as_ref().and_then(|route| route(&req.episode)) {
                log_served(&rec, &replica, &req, ms, &result);
            }
            {
                let mut t = lock(&tally);
                t.latencies_ms.push(ms);
                match &result {
                    Ok(plan) => {
                        t.stats.served += 1;
                        t.stats.prompt_tokens += u64::from(plan.usage.prompt_tokens);
                        t.stats.completion_tokens += u64::from(plan.usage.completion_tokens);
                    }
                    Err(e) => {
                        t.stats.errors += 1;
                        tracing::warn!(%e, "planner failed");
                    }
                }
            }
            let reply = PlanReply {
                request_id: req.request_id,
                replica,
                result: result.map_err(|e| PlanFailure {
                    message: e.to_string(),
                    retryable: e.retryable(),
                }),
            };
            let sent = match wire::encode(&reply) {
                Ok(bytes) => query.reply(query.key_expr().clone(), bytes).await,
                Err(e) => query.reply_err(e.to_string()).await,
            };
            if let Err(e) = sent {
                tracing::warn!(%e, "reply failed");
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
    let t = lock(&tally);
    let mut stats = t.stats.clone();
    stats.latency_ms_p50 = percentile(&t.latencies_ms, 50.0);
    stats.latency_ms_p99 = percentile(&t.latencies_ms, 99.0);
    Ok(stats)
}

fn lock(t: &Mutex<Tally>) -> std::sync::MutexGuard<'_, Tally> {
    t.lock().unwrap_or_else(|p| p.into_inner())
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
    fn config_validation() {
        assert!(ServiceConfig::default().validate().is_ok());
        let bad = ServiceConfig {
            replica: "a*b".into(),
            ..ServiceConfig::default()
        };
        assert!(bad.validate().unwrap_err().contains("replica"));
    }
}
