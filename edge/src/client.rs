//! Plan requests from the edge to the cloud over Zenoh, with replica selection, retries
//! and the in-process fallback planner.
//!
//! Zenoh's `BestMatching` target always picks the nearest queryable, so replicas have keys
//! of their own (`sfco/planner/{replica}/plan`) and announce themselves with liveliness
//! tokens; this client tracks the live set and spreads requests over it round-robin,
//! moving on to the next replica when one times out or disappears.
//!
//! Liveliness is authoritative about who is there:
//! - **Degraded mode.** While no replica is alive, a request goes to the local fallback
//!   planner at once, without an attempt or a backoff; the watcher keeps following the
//!   tokens, and the first request after a replica reappears goes to it.
//! - **Retries** are for replicas that are alive but fail (timeouts, error replies):
//!   after `retries + 1` failed attempts, with exponential backoff between them, the
//!   request goes to the fallback, so the robot never stalls. Should the last replica
//!   vanish meanwhile, the request falls back without waiting out the backoff, and an
//!   attempt stops waiting as soon as its replica's token goes away.
//!
//! A reply must answer the request it was sent for (`request_id`); one that does not is
//! treated as a bad reply from that replica.

use crate::episode::PlanSource;
use anyhow::anyhow;
use serde::{Deserialize, Serialize};
use sfco_planner::Planner;
use sfco_shared::keys::{self, KeyError};
use sfco_shared::msg::{Plan, PlanFailure, PlanReply, PlanRequest};
use sfco_shared::wire::{self, WireError};
use std::collections::BTreeSet;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use thiserror::Error;
use tokio::sync::Notify;
use zenoh::sample::SampleKind;
use zenoh::Session;

/// How long start-up waits for the replicas already alive to answer, milliseconds.
const SEED_TIMEOUT_MS: u64 = 500;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ClientConfig {
    /// Time allowed for one attempt (query to reply), milliseconds.
    pub timeout_ms: u64,
    /// Further attempts after the first.
    pub retries: u32,
    /// First backoff, doubled per attempt up to `backoff_max_ms`.
    pub backoff_ms: u64,
    pub backoff_max_ms: u64,
    /// Use the in-process `rules` planner when the cloud cannot answer (it needs the
    /// statistics file, `stats` in the edge config).
    pub fallback: bool,
}

impl Default for ClientConfig {
    fn default() -> Self {
        ClientConfig {
            timeout_ms: 30_000,
            retries: 2,
            backoff_ms: 50,
            backoff_max_ms: 1_000,
            fallback: true,
        }
    }
}

/// What is wrong with the `[client]` settings.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum ClientConfigError {
    #[error("client.timeout_ms must be > 0")]
    ZeroTimeout,
    #[error("client.backoff_max_ms must be >= client.backoff_ms")]
    BackoffMax {
        backoff_ms: u64,
        backoff_max_ms: u64,
    },
}

impl ClientConfig {
    /// Checks the timeout and the backoff bounds.
    pub fn validate(&self) -> Result<(), ClientConfigError> {
        if self.timeout_ms == 0 {
            return Err(ClientConfigError::ZeroTimeout);
        }
        if self.backoff_max_ms < self.backoff_ms {
            return Err(ClientConfigError::BackoffMax {
                backoff_ms: self.backoff_ms,
                backoff_max_ms: self.backoff_max_ms,
            });
        }
        Ok(())
    }
}

/// Why the cloud gave no plan: the last failed attempt.
#[derive(Debug, Error)]
pub enum CloudError {
    /// No replica was alive for any attempt.
    #[error("no planner replica alive")]
    NoReplica,
    /// The request could not be encoded.
    #[error(transparent)]
    Encode(WireError),
    /// The replica's name makes no key.
    #[error(transparent)]
    Key(KeyError),
    #[error("query to {replica}: {error}")]
    Query {
        replica: String,
        error: zenoh::Error,
    },
    #[error("{replica}: no reply within {timeout:?}")]
    Timeout { replica: String, timeout: Duration },
    /// The replica's liveliness token went away before it answered.
    #[error("{replica} went away before it answered")]
    Gone { replica: String },
    /// An error reply (Zenoh's own timeout, or a request the replica cannot decode).
    #[error("{replica} answered with an error: {message}")]
    ErrorReply { replica: String, message: String },
    #[error("{replica}: bad reply: {error}")]
    BadReply { replica: String, error: WireError },
    /// A reply to another request.
    #[error("{replica}: the reply answers request {got} instead of {expected}")]
    WrongRequest {
        replica: String,
        expected: u64,
        got: u64,
    },
    /// The replica's planner answered that it cannot plan.
    #[error("{replica}: {}", failure.message)]
    Refused {
        replica: String,
        failure: PlanFailure,
    },
}

impl CloudError {
    /// True when another attempt (maybe on another replica) may succeed.
    pub fn retryable(&self) -> bool {
        match self {
            CloudError::Encode(_) | CloudError::Key(_) => false,
            CloudError::Refused { failure, .. } => failure.retryable,
            CloudError::NoReplica
            | CloudError::Query { .. }
            | CloudError::Timeout { .. }
            | CloudError::Gone { .. }
            | CloudError::ErrorReply { .. }
            | CloudError::BadReply { .. }
            | CloudError::WrongRequest { .. } => true,
        }
    }
}

/// Why a plan request ended without a plan, after the retries and the fallback.
#[derive(Debug, Error)]
pub enum NoPlan {
    /// The cloud could not answer and there is no fallback planner.
    #[error("{0}")]
    Cloud(CloudError),
    /// The cloud could not answer, and neither could the fallback planner.
    #[error("{cloud}; fallback failed too: {fallback}")]
    FallbackFailed {
        cloud: CloudError,
        fallback: sfco_planner::PlanError,
    },
}

/// The result of one plan request, after retries and fallback.
#[derive(Debug)]
pub struct Outcome {
    pub request_id: u64,
    pub result: Result<Plan, NoPlan>,
    pub source: PlanSource,
    /// Replica that answered (None for the fallback).
    pub replica: Option<String>,
    pub attempts: u32,
    pub rtt: Duration,
}

/// Live planner replicas, kept current by a liveliness subscriber.
#[derive(Default)]
struct Replicas {
    live: Mutex<BTreeSet<String>>,
    changed: Notify,
}

impl Replicas {
    fn snapshot(&self) -> Vec<String> {
        match self.live.lock() {
            Ok(g) => g.iter().cloned().collect(),
            Err(p) => p.into_inner().iter().cloned().collect(),
        }
    }

    fn update(&self, replica: &str, alive: bool) {
        let mut g = match self.live.lock() {
            Ok(g) => g,
            Err(p) => p.into_inner(),
        };
        if alive {
            g.insert(replica.to_owned());
        } else {
            g.remove(replica);
        }
        drop(g);
        self.changed.notify_waiters();
    }

    /// Resolves once `holds` is true of the live set (at once if it already is).
    async fn until(&self, holds: impl Fn(&[String]) -> bool) {
        loop {
            // Registered before the check, so a change in between is not missed.
            let changed = self.changed.notified();
            if holds(&self.snapshot()) {
                return;
            }
            changed.await;
        }
    }
}

pub struct PlanClient {
    session: Session,
    cfg: ClientConfig,
    replicas: Arc<Replicas>,
    next: AtomicUsize,
    fallback: Option<Arc<dyn Planner>>,
    watcher: tokio::task::JoinHandle<()>,
}

impl Drop for PlanClient {
    fn drop(&mut self) {
        self.watcher.abort();
    }
}

impl PlanClient {
    /// The local fallback planner's estimate of the route's length for `instruction`
    /// (see [`Planner::route_estimate`]); None without a fallback.
    pub fn route_estimate(&self, instruction: &str) -> Option<f32> {
        (self.fallback.as_ref()).and_then(|p| p.route_estimate(instruction))
    }

    /// Starts tracking planner replicas on `session`.
    pub async fn new(
        session: Session,
        cfg: ClientConfig,
        fallback: Option<Arc<dyn Planner>>,
    ) -> anyhow::Result<Self> {
        cfg.validate()?;
        let replicas = Arc::new(Replicas::default());
        let sub = session
            .liveliness()
            .declare_subscriber(keys::planner_alive_any())
            .history(true)
            .await
            .map_err(|e| anyhow!("liveliness subscriber: {e}"))?;
        // Seed the live set with the replicas already alive, so that requests right after
        // start-up do not fall back while the subscriber's history is on its way.
        if let Ok(replies) = session
            .liveliness()
            .get(keys::planner_alive_any())
            .timeout(Duration::from_millis(SEED_TIMEOUT_MS))
            .await
        {
            while let Ok(reply) = replies.recv_async().await {
                if let Ok(sample) = reply.result() {
                    if let Some(replica) = keys::replica_of_alive(sample.key_expr().as_str()) {
                        replicas.update(replica, true);
                    }
                }
            }
        }
        let r = replicas.clone();
        let watcher = tokio::spawn(async move {
            while let Ok(sample) = sub.recv_async().await {
                if let Some(replica) = keys::replica_of_alive(sample.key_expr().as_str()) {
                    let alive = sample.kind() == SampleKind::Put;
                    tracing::info!(replica, alive, "planner replica");
                    r.update(replica, alive);
                }
            }
        });
        Ok(PlanClient {
            session,
            cfg,
            replicas,
            next: AtomicUsize::new(0),
            fallback,
            watcher,
        })
    }

    /// Replicas currently alive, sorted.
    pub fn live_replicas(&self) -> Vec<String> {
        self.replicas.snapshot()
    }

    /// Waits until at least `n` replicas are alive, or the timeout passes.
    pub async fn wait_for_replicas(&self, n: usize, timeout: Duration) -> bool {
        tokio::time::timeout(timeout, self.replicas.until(|live| live.len() >= n))
            .await
            .is_ok()
    }

    fn pick(&self, live: &[String]) -> Option<String> {
        if live.is_empty() {
            return None;
        }
        let i = self.next.fetch_add(1, Ordering::Relaxed) % live.len();
        Some(live[i].clone())
    }

    /// One attempt against one replica.
    async fn attempt(
        &self,
        replica: &str,
        request_id: u64,
        payload: &[u8],
    ) -> Result<Plan, CloudError> {
        let timeout = Duration::from_millis(self.cfg.timeout_ms);
        let key = keys::planner(replica).map_err(CloudError::Key)?;
        let replies = self
            .session
            .get(key)
            .payload(payload.to_vec())
            .timeout(timeout)
            .await
            .map_err(|error| CloudError::Query {
                replica: replica.to_owned(),
                error,
            })?;
        // A replica whose token goes away will not answer: stop waiting for it then.
        let gone = self
            .replicas
            .until(|live| !live.iter().any(|r| r == replica));
        let reply = tokio::select! {
            r = tokio::time::timeout(timeout, replies.recv_async()) => match r {
                Err(_) | Ok(Err(_)) => {
                    return Err(CloudError::Timeout {
                        replica: replica.to_owned(),
                        timeout,
                    })
                }
                Ok(Ok(reply)) => reply,
            },
            () = gone => {
                return Err(CloudError::Gone {
                    replica: replica.to_owned(),
                })
            }
        };
        let sample = match reply.result() {
            Ok(sample) => sample,
            // Zenoh's own timeout arrives as an error reply too, and a replica of another
            // protocol version refuses what another replica may take: try the next one.
            Err(err) => {
                return Err(CloudError::ErrorReply {
                    replica: replica.to_owned(),
                    message: String::from_utf8_lossy(&err.payload().to_bytes()).into_owned(),
                });
            }
        };
        let reply: PlanReply =
            wire::decode(&sample.payload().to_bytes()).map_err(|error| CloudError::BadReply {
                replica: replica.to_owned(),
                error,
            })?;
        if reply.request_id != request_id {
            return Err(CloudError::WrongRequest {
                replica: replica.to_owned(),
                expected: request_id,
                got: reply.request_id,
            });
        }
        reply.result.map_err(|failure| CloudError::Refused {
            replica: replica.to_owned(),
            failure,
        })
    }

    /// Asks the cloud for a plan; falls back to the local planner after the retries.
    pub async fn request(&self, req: &PlanRequest) -> Outcome {
        let start = Instant::now();
        let payload = match wire::encode(req) {
            Ok(p) => p,
            Err(e) => return self.fail_over(req, start, 0, CloudError::Encode(e)).await,
        };
        let mut backoff = Duration::from_millis(self.cfg.backoff_ms);
        let mut last_error = CloudError::NoReplica;
        let attempts = self.cfg.retries + 1;
        for attempt in 0..attempts {
            if attempt > 0 {
                // Back off, unless the last replica vanishes meanwhile: then fall back now.
                let gone = self.replicas.until(<[String]>::is_empty);
                tokio::select! {
                    () = tokio::time::sleep(backoff) => {}
                    () = gone => {}
                }
                backoff = (backoff * 2).min(Duration::from_millis(self.cfg.backoff_max_ms));
            }
            let live = self.replicas.snapshot();
            // Degraded mode: nobody is alive, so nobody can answer.
            let Some(replica) = self.pick(&live) else {
                return self.fail_over(req, start, attempt, last_error).await;
            };
            match self.attempt(&replica, req.request_id, &payload).await {
                Ok(plan) => {
                    return Outcome {
                        request_id: req.request_id,
                        result: Ok(plan),
                        source: PlanSource::Cloud,
                        replica: Some(replica),
                        attempts: attempt + 1,
                        rtt: start.elapsed(),
                    }
                }
                Err(e) => {
                    tracing::warn!(request = req.request_id, attempt, msg = %e, "plan attempt failed");
                    let retryable = e.retryable();
                    last_error = e;
                    if !retryable {
                        return self.fail_over(req, start, attempt + 1, last_error).await;
                    }
                }
            }
        }
        self.fail_over(req, start, attempts, last_error).await
    }

    async fn fail_over(
        &self,
        req: &PlanRequest,
        start: Instant,
        attempts: u32,
        error: CloudError,
    ) -> Outcome {
        let result = match &self.fallback {
            Some(planner) => {
                tracing::warn!(request = req.request_id, %error, "cloud unavailable, local fallback planner");
                let t0 = Instant::now();
                planner
                    .plan(req)
                    .map(|body| {
                        // No model saw this plan: it costs no tokens, and no prompt is
                        // built to count them.
                        let usage = sfco_shared::msg::Usage {
                            latency_ms: t0.elapsed().as_secs_f64() * 1e3,
                            ..sfco_shared::msg::Usage::default()
                        };
                        body.into_plan(usage, planner.name())
                    })
                    .map_err(|fallback| NoPlan::FallbackFailed {
                        cloud: error,
                        fallback,
                    })
            }
            None => Err(NoPlan::Cloud(error)),
        };
        Outcome {
            request_id: req.request_id,
            result,
            source: PlanSource::Fallback,
            replica: None,
            attempts,
            rtt: start.elapsed(),
        }
    }
}
