//! What one planner replica has done so far, readable while it runs: Prometheus text
//! (version 0.0.4, encoded by `prometheus-client`) on `GET /metrics` ([`serve_http`],
//! `sfco-cloud --metrics ADDR`), and the same numbers as a JSON [`ServeStats`] on the
//! Zenoh queryable `sfco/planner/{replica}/stats` (served by [`crate::service`]).
//!
//! | metric | type | what |
//! |---|---|---|
//! | `sfco_planner_requests_total{outcome}` | counter | requests answered, by outcome: `ok` (a plan), `error` (the planner failed), `over_limits` (refused unplanned, [`crate::service::RequestLimits`]), `refused` (not a valid plan request) |
//! | `sfco_planner_llm_calls_total` | counter | HTTP calls to the LLM endpoint (retries and repairs included) |
//! | `sfco_planner_llm_retries_total` | counter | calls that were retries |
//! | `sfco_planner_llm_repairs_total` | counter | repair re-asks after a reply that was not a plan |
//! | `sfco_planner_prompt_tokens_total`, `sfco_planner_completion_tokens_total` | counter | tokens of the plans served |
//! | `sfco_planner_plan_latency_seconds` | histogram | from a request's arrival to its reply, every outcome |
//! | `sfco_planner_llm_latency_seconds` | histogram | one LLM call (openai backend) |
//! | `sfco_planner_llm_tokens_total{dir,counter}` | counter | tokens of every LLM call, failed and repaired ones included: `dir` `prompt` or `completion`, `counter` `o200k` (counted here) or `provider` (the server's `usage`) |
//! | `sfco_planner_llm_replies_total{result}` | counter | LLM exchanges by result: `valid` (a plan at once), `repaired` (after the repair re-ask), `invalid` (not a plan even then), `fallback` (then planned by the rules planner, `[openai] on_invalid`) |
//! | `sfco_planner_invalid_replies_total{kind}` | counter | replies that were not a plan, by kind ([`sfco_planner::reply::ReplyError::KINDS`]) |
//! | `sfco_planner_prompt_cuts_total` | counter | prompts cut to fit `[openai] context_tokens` |
//! | `sfco_planner_llm_busy_total` | counter | requests refused at once: every LLM slot busy and the queue full |
//! | `sfco_planner_llm_superseded_total` | counter | LLM exchanges dropped for a newer request of the same robot |
//! | `sfco_planner_llm_queue_wait_seconds` | histogram | wait for an LLM slot (`[openai] max_in_flight`) |
//! | `sfco_planner_llm_response_format{mode}` | gauge | 1 for the `response_format` the server accepted (`json_schema`, `json_object_schema`, `json_object`, `text`) |
//! | `sfco_planner_in_flight` | gauge | requests being handled now |
//! | `sfco_planner_build_info{version}` | gauge | 1 |
//!
//! Every metric also carries `replica` and `backend` (`rules`, `openai` or `replay`):
//! the labels are few and fixed when the replica starts, never a value a client sends.
//! On the hot path counters and the gauge are atomics; the plan latency histogram is one
//! short lock per request (a fixed-size hdrhistogram, which also gives the p50 and p99
//! of the JSON snapshot); the LLM histogram one lock per LLM call.

use prometheus_client::encoding::{EncodeMetric, MetricEncoder, NoLabelSet};
use prometheus_client::metrics::counter::Counter;
use prometheus_client::metrics::family::Family;
use prometheus_client::metrics::gauge::Gauge;
use prometheus_client::metrics::histogram::Histogram;
use prometheus_client::metrics::MetricType;
use prometheus_client::registry::{Registry, Unit};
use serde::{Deserialize, Serialize};
use std::borrow::Cow;
use std::net::SocketAddr;
use std::sync::{Arc, Mutex};
use std::time::Duration;

/// What one replica did so far: the JSON snapshot of `sfco/planner/{replica}/stats`,
/// and the line `sfco-cloud` prints at shutdown.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct ServeStats {
    pub replica: String,
    pub planner: String,
    /// Requests answered with a plan.
    pub served: u64,
    /// Requests answered with a planner error, plus undecodable ones and those over the
    /// limits.
    pub errors: u64,
    /// Of the errors: payloads that were not a valid PlanRequest.
    pub bad_requests: u64,
    /// Of the errors: requests over the limits, refused unplanned.
    pub over_limits: u64,
    pub prompt_tokens: u64,
    pub completion_tokens: u64,
    /// Plan latency (arrival to reply, every outcome), milliseconds.
    pub latency_ms_p50: f64,
    pub latency_ms_p99: f64,
    /// LLM calls, of them retries, and repair re-asks (openai backend).
    #[serde(default)]
    pub llm_calls: u64,
    #[serde(default)]
    pub llm_retries: u64,
    #[serde(default)]
    pub llm_repairs: u64,
    /// Requests being handled when the snapshot was taken.
    #[serde(default)]
    pub in_flight: i64,
    /// Tokens of every LLM call, failed and repaired ones included, counted with o200k
    /// (L-Tok as this repository counts it) ...
    #[serde(default)]
    pub llm_prompt_tokens: u64,
    #[serde(default)]
    pub llm_completion_tokens: u64,
    /// ... and as the server reported them (`usage`; 0 when it reports none).
    #[serde(default)]
    pub provider_prompt_tokens: u64,
    #[serde(default)]
    pub provider_completion_tokens: u64,
    /// LLM exchanges: a plan at once, after the repair, not a plan even then, and of
    /// those planned by the rules planner instead (`[openai] on_invalid = "rules"`).
    #[serde(default)]
    pub llm_valid: u64,
    #[serde(default)]
    pub llm_repaired: u64,
    #[serde(default)]
    pub llm_invalid: u64,
    #[serde(default)]
    pub llm_fallback: u64,
    /// Replies that were not a plan, by kind (every kind listed, sorted).
    #[serde(default)]
    pub invalid_replies: std::collections::BTreeMap<String, u64>,
    /// Prompts cut to fit the model's context window.
    #[serde(default)]
    pub prompt_cuts: u64,
    /// Requests refused because every LLM slot was busy and the queue full.
    #[serde(default)]
    pub llm_busy: u64,
    /// LLM exchanges dropped for a newer request of the same robot.
    #[serde(default)]
    pub llm_superseded: u64,
    /// Wait for an LLM slot, milliseconds.
    #[serde(default)]
    pub queue_wait_ms_p50: f64,
    #[serde(default)]
    pub queue_wait_ms_p99: f64,
    /// The `response_format` the server accepted (None before the first reply).
    #[serde(default)]
    pub response_format: Option<String>,
}

/// How a request ended; the `outcome` label of `sfco_planner_requests_total`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Outcome {
    /// Answered with a plan.
    Ok,
    /// The planner failed.
    Error,
    /// Over the request limits: refused before planning.
    OverLimits,
    /// The payload was not a valid plan request.
    Refused,
}

impl Outcome {
    const ALL: [Outcome; 4] = [
        Outcome::Ok,
        Outcome::Error,
        Outcome::OverLimits,
        Outcome::Refused,
    ];

    pub fn label(self) -> &'static str {
        match self {
            Outcome::Ok => "ok",
            Outcome::Error => "error",
            Outcome::OverLimits => "over_limits",
            Outcome::Refused => "refused",
        }
    }
}

/// Latency samples in a fixed-size histogram: 1 us to 1 h, 3 significant digits.
pub struct Latency(Option<hdrhistogram::Histogram<u64>>);

impl Default for Latency {
    fn default() -> Self {
        // Constant bounds that hdrhistogram accepts; None would only record nothing.
        Latency(hdrhistogram::Histogram::new_with_bounds(1, 3_600_000_000, 3).ok())
    }
}

impl Latency {
    pub fn record_ms(&mut self, ms: f64) {
        let us = (ms * 1e3).round().clamp(1.0, 3.6e9) as u64;
        if let Some(h) = &mut self.0 {
            h.saturating_record(us);
        }
    }

    /// The `p`-th percentile in milliseconds; 0 when empty.
    pub fn percentile_ms(&self, p: f64) -> f64 {
        match &self.0 {
            Some(h) if !h.is_empty() => h.value_at_quantile(p / 100.0) as f64 / 1e3,
            _ => 0.0,
        }
    }

    /// Samples of at most `ms` milliseconds (to the histogram's precision).
    pub fn count_at_most_ms(&self, ms: f64) -> u64 {
        let us = (ms * 1e3).round().clamp(1.0, 3.6e9) as u64;
        self.0.as_ref().map_or(0, |h| h.count_between(0, us))
    }

    pub fn len(&self) -> u64 {
        self.0.as_ref().map_or(0, |h| h.len())
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// Upper bounds of the plan latency buckets, seconds (`+Inf` is added).
const PLAN_BUCKETS_S: [f64; 18] = [
    0.0001, 0.00025, 0.0005, 0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0, 2.5,
    5.0, 10.0, 30.0, 60.0,
];

#[derive(Default)]
struct PlanLatencyInner {
    hist: Latency,
    sum_s: f64,
}

/// The plan latency: one hdrhistogram behind one lock, encoded as a Prometheus
/// histogram with [`PLAN_BUCKETS_S`].
#[derive(Clone, Default)]
struct PlanLatency(Arc<Mutex<PlanLatencyInner>>);

impl std::fmt::Debug for PlanLatency {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("PlanLatency")
    }
}

impl PlanLatency {
    fn lock(&self) -> std::sync::MutexGuard<'_, PlanLatencyInner> {
        self.0.lock().unwrap_or_else(|p| p.into_inner())
    }

    fn observe(&self, elapsed: Duration) {
        let s = elapsed.as_secs_f64();
        let mut t = self.lock();
        t.hist.record_ms(s * 1e3);
        t.sum_s += s;
    }
}

impl EncodeMetric for PlanLatency {
    fn encode(&self, mut encoder: MetricEncoder) -> Result<(), std::fmt::Error> {
        let (sum, count, buckets) = {
            let t = self.lock();
            let mut below = 0;
            let buckets: Vec<(f64, u64)> = PLAN_BUCKETS_S
                .iter()
                .map(|&le| {
                    let upto = t.hist.count_at_most_ms(le * 1e3);
                    let n = upto.saturating_sub(below);
                    below = below.max(upto);
                    (le, n)
                })
                .collect();
            (t.sum_s, t.hist.len(), buckets)
        };
        encoder.encode_histogram::<NoLabelSet>(sum, count, &buckets, None)
    }

    fn metric_type(&self) -> MetricType {
        MetricType::Histogram
    }
}

/// The counters the openai planner updates: calls, retries, repairs, call latency,
/// tokens of every call, replies by result and kind, prompt cuts, the LLM queue.
#[derive(Debug, Clone)]
pub struct LlmMetrics {
    calls: Counter,
    retries: Counter,
    repairs: Counter,
    latency: Histogram,
    tokens: Family<[(&'static str, &'static str); 2], Counter>,
    replies: Family<Labels, Counter>,
    invalid: Family<Labels, Counter>,
    cuts: Counter,
    busy: Counter,
    superseded: Counter,
    queue_wait: PlanLatency,
    format: Family<Labels, Gauge>,
}

/// The `result` labels of `sfco_planner_llm_replies_total`.
const REPLY_RESULTS: [&str; 4] = ["valid", "repaired", "invalid", "fallback"];

/// The `mode` labels of `sfco_planner_llm_response_format`.
pub const FORMAT_MODES: [&str; 4] = ["json_schema", "json_object_schema", "json_object", "text"];

impl Default for LlmMetrics {
    fn default() -> Self {
        let m = LlmMetrics {
            calls: Counter::default(),
            retries: Counter::default(),
            repairs: Counter::default(),
            latency: Histogram::new([
                0.05, 0.1, 0.25, 0.5, 1.0, 2.0, 4.0, 8.0, 15.0, 30.0, 60.0, 120.0,
            ]),
            tokens: Family::default(),
            replies: Family::default(),
            invalid: Family::default(),
            cuts: Counter::default(),
            busy: Counter::default(),
            superseded: Counter::default(),
            queue_wait: PlanLatency::default(),
            format: Family::default(),
        };
        // Every label shows from the start, at 0.
        for dir in ["prompt", "completion"] {
            for counter in ["o200k", "provider"] {
                let _ = m
                    .tokens
                    .get_or_create(&[("dir", dir), ("counter", counter)]);
            }
        }
        for r in REPLY_RESULTS {
            let _ = m.replies.get_or_create(&[("result", r)]);
        }
        for k in sfco_planner::reply::ReplyError::KINDS {
            let _ = m.invalid.get_or_create(&[("kind", k)]);
        }
        m
    }
}

impl LlmMetrics {
    /// One HTTP call that took `elapsed` (answered or not).
    pub fn call(&self, elapsed: Duration) {
        self.calls.inc();
        self.latency.observe(elapsed.as_secs_f64());
    }
    pub fn retry(&self) {
        self.retries.inc();
    }
    pub fn repair(&self) {
        self.repairs.inc();
    }
    /// Tokens of one call: `dir` is `prompt` or `completion`, `counter` `o200k` or
    /// `provider`.
    pub fn tokens(&self, dir: &'static str, counter: &'static str, n: u64) {
        self.tokens
            .get_or_create(&[("dir", dir), ("counter", counter)])
            .inc_by(n);
    }
    /// An exchange ended with `result`: `valid`, `repaired`, `invalid` or `fallback`.
    pub fn reply(&self, result: &'static str) {
        self.replies.get_or_create(&[("result", result)]).inc();
    }
    /// A reply that was not a plan, of `kind` ([`sfco_planner::reply::ReplyError::kind`]).
    pub fn invalid(&self, kind: &'static str) {
        self.invalid.get_or_create(&[("kind", kind)]).inc();
    }
    pub fn prompt_cut(&self) {
        self.cuts.inc();
    }
    pub fn busy(&self) {
        self.busy.inc();
    }
    pub fn superseded(&self) {
        self.superseded.inc();
    }
    /// A wait for an LLM slot.
    pub fn queue_wait(&self, waited: Duration) {
        self.queue_wait.observe(waited);
    }
    /// The server accepted `mode` (one of [`FORMAT_MODES`]).
    pub fn response_format(&self, mode: &'static str) {
        for m in FORMAT_MODES {
            self.format
                .get_or_create(&[("mode", m)])
                .set(i64::from(m == mode));
        }
    }

    fn token_count(&self, dir: &'static str, counter: &'static str) -> u64 {
        self.tokens
            .get_or_create(&[("dir", dir), ("counter", counter)])
            .get()
    }

    fn count(family: &Family<Labels, Counter>, key: &'static str, value: &'static str) -> u64 {
        family.get_or_create(&[(key, value)]).get()
    }

    /// Fills the LLM fields of a snapshot.
    fn fill(&self, s: &mut ServeStats) {
        s.llm_calls = self.calls.get();
        s.llm_retries = self.retries.get();
        s.llm_repairs = self.repairs.get();
        s.llm_prompt_tokens = self.token_count("prompt", "o200k");
        s.llm_completion_tokens = self.token_count("completion", "o200k");
        s.provider_prompt_tokens = self.token_count("prompt", "provider");
        s.provider_completion_tokens = self.token_count("completion", "provider");
        s.llm_valid = Self::count(&self.replies, "result", "valid");
        s.llm_repaired = Self::count(&self.replies, "result", "repaired");
        s.llm_invalid = Self::count(&self.replies, "result", "invalid");
        s.llm_fallback = Self::count(&self.replies, "result", "fallback");
        s.invalid_replies = sfco_planner::reply::ReplyError::KINDS
            .iter()
            .map(|&k| (k.to_owned(), Self::count(&self.invalid, "kind", k)))
            .collect();
        s.prompt_cuts = self.cuts.get();
        s.llm_busy = self.busy.get();
        s.llm_superseded = self.superseded.get();
        {
            let t = self.queue_wait.lock();
            s.queue_wait_ms_p50 = t.hist.percentile_ms(50.0);
            s.queue_wait_ms_p99 = t.hist.percentile_ms(99.0);
        }
        s.response_format = FORMAT_MODES
            .into_iter()
            .find(|&m| self.format.get_or_create(&[("mode", m)]).get() == 1)
            .map(str::to_owned);
    }

    fn register(&self, registry: &mut Registry) {
        registry.register(
            "llm_calls",
            "Calls to the LLM endpoint, retries and repairs included",
            self.calls.clone(),
        );
        registry.register(
            "llm_retries",
            "LLM calls that were retries",
            self.retries.clone(),
        );
        registry.register(
            "llm_repairs",
            "Repair re-asks after an LLM reply that was not a plan",
            self.repairs.clone(),
        );
        registry.register_with_unit(
            "llm_latency",
            "Time of one LLM call",
            Unit::Seconds,
            self.latency.clone(),
        );
        registry.register(
            "llm_tokens",
            "Tokens of every LLM call (failed and repaired ones too), by direction and counter \
             (o200k, or the provider's usage)",
            self.tokens.clone(),
        );
        registry.register(
            "llm_replies",
            "LLM exchanges by result (valid, repaired, invalid, fallback)",
            self.replies.clone(),
        );
        registry.register(
            "invalid_replies",
            "LLM replies that were not a plan, by kind",
            self.invalid.clone(),
        );
        registry.register(
            "prompt_cuts",
            "Prompts cut to fit the model's context window",
            self.cuts.clone(),
        );
        registry.register(
            "llm_busy",
            "Requests refused at once: every LLM slot busy and the queue full",
            self.busy.clone(),
        );
        registry.register(
            "llm_superseded",
            "LLM exchanges dropped for a newer request of the same robot",
            self.superseded.clone(),
        );
        registry.register_with_unit(
            "llm_queue_wait",
            "Wait for an LLM slot",
            Unit::Seconds,
            self.queue_wait.clone(),
        );
        registry.register(
            "llm_response_format",
            "1 for the response_format the LLM server accepted",
            self.format.clone(),
        );
    }
}

type Labels = [(&'static str, &'static str); 1];

/// Every metric of one replica, and the registry that encodes them.
#[derive(Debug)]
pub struct Metrics {
    registry: Registry,
    replica: String,
    planner: String,
    requests: [Counter; 4],
    prompt_tokens: Counter,
    completion_tokens: Counter,
    plan_latency: PlanLatency,
    in_flight: Gauge,
    llm: LlmMetrics,
}

/// Decrements the in-flight gauge when the request is done, however it ends.
pub struct InFlight(Gauge);

impl Drop for InFlight {
    fn drop(&mut self) {
        self.0.dec();
    }
}

impl Metrics {
    /// The metrics of replica `replica` serving with `planner` (`rules`,
    /// `openai:gpt-4o`, ...); the `backend` label is the part before `:`.
    pub fn new(replica: &str, planner: &str) -> Self {
        Self::with_llm(replica, planner, LlmMetrics::default())
    }

    /// [`Metrics::new`], with the LLM counters the planner was built with
    /// ([`crate::OpenAiPlanner::with_metrics`]).
    pub fn with_llm(replica: &str, planner: &str, llm: LlmMetrics) -> Self {
        let backend = planner.split(':').next().unwrap_or(planner).to_owned();
        let labels = [
            (Cow::Borrowed("replica"), Cow::Owned(replica.to_owned())),
            (Cow::Borrowed("backend"), Cow::Owned(backend)),
        ];
        let mut registry = Registry::with_prefix_and_labels("sfco_planner", labels.into_iter());
        let family = Family::<Labels, Counter>::default();
        let requests = Outcome::ALL.map(|o| family.get_or_create_owned(&[("outcome", o.label())]));
        registry.register(
            "requests",
            "Plan requests answered, by outcome (ok, error, over_limits, refused)",
            family,
        );
        let prompt_tokens = Counter::default();
        let completion_tokens = Counter::default();
        let plan_latency = PlanLatency::default();
        let in_flight = Gauge::default();
        llm.register(&mut registry);
        registry.register(
            "prompt_tokens",
            "Prompt tokens of the plans served",
            prompt_tokens.clone(),
        );
        registry.register(
            "completion_tokens",
            "Completion tokens of the plans served",
            completion_tokens.clone(),
        );
        registry.register_with_unit(
            "plan_latency",
            "Time from a plan request's arrival to its reply, every outcome",
            Unit::Seconds,
            plan_latency.clone(),
        );
        registry.register(
            "in_flight",
            "Plan requests being handled",
            in_flight.clone(),
        );
        let build = Family::<Labels, Gauge>::default();
        build
            .get_or_create(&[("version", env!("CARGO_PKG_VERSION"))])
            .set(1);
        registry.register("build_info", "The replica's version and backend", build);
        Metrics {
            registry,
            replica: replica.to_owned(),
            planner: planner.to_owned(),
            requests,
            prompt_tokens,
            completion_tokens,
            plan_latency,
            in_flight,
            llm,
        }
    }

    /// A request has arrived: counted in flight until the guard drops.
    pub fn start(&self) -> InFlight {
        self.in_flight.inc();
        InFlight(self.in_flight.clone())
    }

    /// A request has been answered with `outcome`, `elapsed` after it arrived.
    pub fn finish(&self, outcome: Outcome, elapsed: Duration) {
        self.requests[outcome as usize].inc();
        self.plan_latency.observe(elapsed);
    }

    /// Tokens of a plan served.
    pub fn tokens(&self, prompt: u64, completion: u64) {
        self.prompt_tokens.inc_by(prompt);
        self.completion_tokens.inc_by(completion);
    }

    /// Requests that ended with `outcome` so far.
    pub fn requests(&self, outcome: Outcome) -> u64 {
        self.requests[outcome as usize].get()
    }

    /// The Prometheus text format, version 0.0.4.
    pub fn encode(&self) -> Result<String, std::fmt::Error> {
        let mut out = String::new();
        prometheus_client::encoding::prometheus_text::encode(&mut out, &self.registry)?;
        Ok(out)
    }

    /// The same numbers as one [`ServeStats`].
    pub fn snapshot(&self) -> ServeStats {
        let (p50, p99) = {
            let t = self.plan_latency.lock();
            (t.hist.percentile_ms(50.0), t.hist.percentile_ms(99.0))
        };
        let n = |o| self.requests(o);
        let mut s = ServeStats {
            replica: self.replica.clone(),
            planner: self.planner.clone(),
            served: n(Outcome::Ok),
            errors: n(Outcome::Error) + n(Outcome::OverLimits) + n(Outcome::Refused),
            bad_requests: n(Outcome::Refused),
            over_limits: n(Outcome::OverLimits),
            prompt_tokens: self.prompt_tokens.get(),
            completion_tokens: self.completion_tokens.get(),
            latency_ms_p50: p50,
            latency_ms_p99: p99,
            in_flight: self.in_flight.get(),
            ..ServeStats::default()
        };
        self.llm.fill(&mut s);
        s
    }
}

/// The content type of the Prometheus text format 0.0.4.
pub const CONTENT_TYPE: &str = "text/plain; version=0.0.4; charset=utf-8";

/// Binds `addr` for [`serve_http`]; fails at once when the address is taken.
pub async fn bind(addr: SocketAddr) -> std::io::Result<tokio::net::TcpListener> {
    tokio::net::TcpListener::bind(addr).await
}

/// Serves `GET /metrics` on `listener` (HTTP/1.1) until `shutdown` resolves; any other
/// path is 404, any other method 405. A connection gets 10 s.
pub async fn serve_http(
    listener: tokio::net::TcpListener,
    metrics: Arc<Metrics>,
    shutdown: impl std::future::Future<Output = ()>,
) {
    tokio::pin!(shutdown);
    loop {
        let stream = tokio::select! {
            () = &mut shutdown => break,
            accepted = listener.accept() => match accepted {
                Ok((stream, _)) => stream,
                Err(e) => {
                    tracing::warn!(%e, "metrics: accept failed");
                    tokio::time::sleep(Duration::from_millis(100)).await;
                    continue;
                }
            },
        };
        let metrics = metrics.clone();
        tokio::spawn(async move {
            let service = hyper::service::service_fn(move |req| {
                let metrics = metrics.clone();
                async move { Ok::<_, std::convert::Infallible>(respond(&metrics, &req)) }
            });
            let conn = hyper::server::conn::http1::Builder::new()
                .serve_connection(hyper_util::rt::TokioIo::new(stream), service);
            match tokio::time::timeout(Duration::from_secs(10), conn).await {
                Ok(Ok(())) => {}
                Ok(Err(e)) => tracing::debug!(%e, "metrics: connection failed"),
                Err(_) => tracing::debug!("metrics: connection timed out"),
            }
        });
    }
}

type Body = http_body_util::Full<hyper::body::Bytes>;

fn respond<B>(metrics: &Metrics, req: &hyper::Request<B>) -> hyper::Response<Body> {
    let reply = |status: u16, kind: &str, body: String| {
        let mut resp = hyper::Response::new(Body::from(body));
        *resp.status_mut() =
            hyper::StatusCode::from_u16(status).unwrap_or(hyper::StatusCode::INTERNAL_SERVER_ERROR);
        if let Ok(v) = hyper::header::HeaderValue::from_str(kind) {
            resp.headers_mut().insert(hyper::header::CONTENT_TYPE, v);
        }
        resp
    };
    let text = "text/plain; charset=utf-8";
    if req.uri().path() != "/metrics" {
        return reply(404, text, "not found: the metrics are at /metrics\n".into());
    }
    if req.method() != hyper::Method::GET && req.method() != hyper::Method::HEAD {
        return reply(405, text, "only GET /metrics\n".into());
    }
    match metrics.encode() {
        Ok(body) => reply(200, CONTENT_TYPE, body),
        Err(e) => reply(500, text, format!("cannot encode the metrics: {e}\n")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn latency_histogram_is_fixed_size_and_close_to_exact() {
        let mut h = Latency::default();
        assert_eq!(h.percentile_ms(50.0), 0.0);
        for i in 1..=1000 {
            h.record_ms(f64::from(i) * 0.01);
        }
        assert_eq!(h.len(), 1000);
        assert!((h.percentile_ms(50.0) - 5.0).abs() < 0.01);
        assert!((h.percentile_ms(99.0) - 9.9).abs() < 0.02);
        assert_eq!(h.count_at_most_ms(5.0), 500);
        // Out-of-range samples saturate instead of failing.
        h.record_ms(f64::NAN);
        h.record_ms(1e12);
        assert_eq!(h.len(), 1002);
    }

    #[test]
    fn outcomes_count_and_encode_with_the_replica_and_backend_only() {
        let llm = LlmMetrics::default();
        let m = Metrics::with_llm("cloud7", "openai:gpt-4o", llm.clone());
        let guard = m.start();
        m.finish(Outcome::Ok, Duration::from_millis(3));
        m.finish(Outcome::Ok, Duration::from_millis(30));
        m.finish(Outcome::Refused, Duration::from_micros(50));
        m.tokens(100, 20);
        llm.call(Duration::from_millis(200));
        llm.retry();
        let s = m.snapshot();
        assert_eq!((s.served, s.errors, s.bad_requests), (2, 1, 1));
        assert_eq!((s.prompt_tokens, s.llm_calls, s.llm_retries), (100, 1, 1));
        assert_eq!(s.in_flight, 1);
        let text = m.encode().unwrap();
        let has = |line: &str| text.lines().any(|l| l == line);
        let labels = r#"replica="cloud7",backend="openai""#;
        assert!(
            has(&format!(
                r#"sfco_planner_requests_total{{{labels},outcome="ok"}} 2"#
            )),
            "{text}"
        );
        assert!(has(&format!(
            "sfco_planner_plan_latency_seconds_count{{{labels}}} 3"
        )));
        assert!(has(&format!(
            r#"sfco_planner_plan_latency_seconds_bucket{{{labels},le="0.005"}} 2"#
        )));
        assert!(has(&format!(
            r#"sfco_planner_build_info{{{labels},version="{}"}} 1"#,
            env!("CARGO_PKG_VERSION")
        )));
        drop(guard);
        assert_eq!(m.snapshot().in_flight, 0);
    }
}
