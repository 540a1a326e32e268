//! What the Zenoh service asks for a plan, and its error type.
//!
//! A backend turns a [`PlanRequest`] into a [`Plan`] (Final Object Identifier, Policy
//! Analyzer, Subgoal Chain Generator). The trait is object safe and returns boxed futures,
//! because the `openai` backend waits on HTTP; a pure [`sfco_planner::Planner`] becomes a
//! backend through [`Local`], which answers with a ready future, measures the planner's
//! latency and counts its tokens with o200k ([`crate::tokens`]).

use serde::{Deserialize, Serialize};
use sfco_planner::prompt::ChatMessage;
use sfco_planner::reply::ReplyError;
use sfco_planner::TokenCounter;
use sfco_shared::msg::{Plan, PlanRequest};
use std::future::Future;
use std::path::PathBuf;
use std::pin::Pin;
use std::sync::Arc;
use std::time::Instant;
use thiserror::Error;

/// A boxed, sendable future resolving to `Result<T, PlanError>`.
pub type BoxFuture<'a, T> = Pin<Box<dyn Future<Output = Result<T, PlanError>> + Send + 'a>>;

/// What [`Backend::plan`] returns.
pub type PlanFuture<'a> = BoxFuture<'a, Plan>;

/// Token usage as reported by a model provider.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct ProviderUsage {
    #[serde(default)]
    pub prompt_tokens: u64,
    #[serde(default)]
    pub completion_tokens: u64,
    #[serde(default)]
    pub total_tokens: u64,
}

impl ProviderUsage {
    pub fn add(&mut self, other: ProviderUsage) {
        self.prompt_tokens += other.prompt_tokens;
        self.completion_tokens += other.completion_tokens;
        self.total_tokens += other.total_tokens;
    }
}

/// One planner exchange: the plan together with what was (or would have been) sent and
/// received. [`crate::record::Recording`] writes these down.
#[derive(Debug, Clone, PartialEq)]
pub struct Exchange {
    pub plan: Plan,
    /// The prompt of the request ([`sfco_planner::prompt::build_messages`]); the request
    /// hash is computed over it.
    pub messages: Vec<ChatMessage>,
    /// The raw reply text the plan was parsed from (for `rules`: the JSON reply the plan
    /// corresponds to).
    pub reply: String,
    /// Token usage as reported by the provider, summed over all calls, when it reported
    /// any.
    pub provider_usage: Option<ProviderUsage>,
}

/// What a failed exchange sent and received, for the recording ([`crate::record`]).
#[derive(Debug, Clone, PartialEq)]
pub struct FailedTrace {
    /// The prompt of the first call.
    pub messages: Vec<ChatMessage>,
    /// Every raw reply received, in order (the first one and the repaired one).
    pub replies: Vec<String>,
    /// Tokens and calls spent on the exchange (o200k), and its wall time.
    pub usage: sfco_shared::msg::Usage,
    pub provider_usage: Option<ProviderUsage>,
}

/// A failed exchange: the error, and what was exchanged when a model was asked.
#[derive(Debug)]
pub struct Failed {
    pub error: PlanError,
    pub trace: Option<Box<FailedTrace>>,
}

impl From<PlanError> for Failed {
    fn from(error: PlanError) -> Self {
        Failed { error, trace: None }
    }
}

/// What [`Backend::plan_traced`] returns.
pub type TracedFuture<'a> = Pin<Box<dyn Future<Output = Result<Exchange, Failed>> + Send + 'a>>;

/// A slow planner as the service sees it.
pub trait Backend: Send + Sync {
    /// Name for logs and for [`Plan::planner`], e.g. `rules` or `openai:gpt-4o`.
    fn name(&self) -> String;

    /// Plans for one request.
    fn plan<'a>(&'a self, req: &'a PlanRequest) -> PlanFuture<'a>;

    /// Plans for one request and returns the whole exchange. The default renders the
    /// plan as the JSON reply it corresponds to; planners that talk to a model override it
    /// to return the raw reply.
    fn plan_exchange<'a>(&'a self, req: &'a PlanRequest) -> BoxFuture<'a, Exchange> {
        Box::pin(async move {
            let plan = self.plan(req).await?;
            Ok(Exchange {
                messages: sfco_planner::prompt::build_messages(req),
                reply: sfco_planner::reply::render_reply(&plan),
                provider_usage: None,
                plan,
            })
        })
    }

    /// [`Backend::plan_exchange`], and on failure what was exchanged with the model
    /// (planners that talk to one override it; the default has no trace).
    fn plan_traced<'a>(&'a self, req: &'a PlanRequest) -> TracedFuture<'a> {
        Box::pin(async move { self.plan_exchange(req).await.map_err(Failed::from) })
    }

    /// The LLM counters this planner updates, if it talks to a model; the service
    /// serves them with its own ([`crate::metrics::Metrics::with_llm`]).
    fn llm_metrics(&self) -> Option<crate::metrics::LlmMetrics> {
        None
    }
}

impl<P: Backend + ?Sized> Backend for Box<P> {
    fn name(&self) -> String {
        (**self).name()
    }
    fn plan<'a>(&'a self, req: &'a PlanRequest) -> PlanFuture<'a> {
        (**self).plan(req)
    }
    fn plan_exchange<'a>(&'a self, req: &'a PlanRequest) -> BoxFuture<'a, Exchange> {
        (**self).plan_exchange(req)
    }
    fn plan_traced<'a>(&'a self, req: &'a PlanRequest) -> TracedFuture<'a> {
        (**self).plan_traced(req)
    }
    fn llm_metrics(&self) -> Option<crate::metrics::LlmMetrics> {
        (**self).llm_metrics()
    }
}

impl<P: Backend + ?Sized> Backend for Arc<P> {
    fn name(&self) -> String {
        (**self).name()
    }
    fn plan<'a>(&'a self, req: &'a PlanRequest) -> PlanFuture<'a> {
        (**self).plan(req)
    }
    fn plan_exchange<'a>(&'a self, req: &'a PlanRequest) -> BoxFuture<'a, Exchange> {
        (**self).plan_exchange(req)
    }
    fn plan_traced<'a>(&'a self, req: &'a PlanRequest) -> TracedFuture<'a> {
        (**self).plan_traced(req)
    }
    fn llm_metrics(&self) -> Option<crate::metrics::LlmMetrics> {
        (**self).llm_metrics()
    }
}

/// A pure planner served on the spot: its latency measured around the call, its tokens
/// counted by `tokens` (o200k in the cloud).
pub struct Local<P> {
    planner: P,
    tokens: Arc<dyn TokenCounter>,
}

impl<P: sfco_planner::Planner> Local<P> {
    pub fn new(planner: P, tokens: Arc<dyn TokenCounter>) -> Self {
        Self { planner, tokens }
    }

    /// The plan for `req`, with usage and the measured latency.
    pub fn plan_now(&self, req: &PlanRequest) -> Result<Plan, PlanError> {
        let t0 = Instant::now();
        let body = self.planner.plan(req)?;
        let mut plan = sfco_planner::finish(body, req, self.planner.name(), &*self.tokens);
        plan.usage.latency_ms = t0.elapsed().as_secs_f64() * 1e3;
        Ok(plan)
    }

    pub fn inner(&self) -> &P {
        &self.planner
    }
}

impl<P: sfco_planner::Planner> Backend for Local<P> {
    fn name(&self) -> String {
        self.planner.name().to_owned()
    }

    fn plan<'a>(&'a self, req: &'a PlanRequest) -> PlanFuture<'a> {
        Box::pin(std::future::ready(self.plan_now(req)))
    }
}

/// A model planner whose replies that are not a plan even after the repair re-ask are
/// planned by the rules planner instead (`[openai] on_invalid = "rules"`): the plan is
/// named `rules (on invalid NAME)` and carries the tokens the model spent.
pub struct RulesOnInvalid<P> {
    inner: P,
    rules: Arc<dyn Backend>,
    llm: Option<crate::metrics::LlmMetrics>,
}

impl<P: Backend> RulesOnInvalid<P> {
    pub fn new(inner: P, rules: Arc<dyn Backend>) -> Self {
        let llm = inner.llm_metrics();
        Self { inner, rules, llm }
    }

    async fn traced(&self, req: &PlanRequest) -> Result<Exchange, Failed> {
        let failed = match self.inner.plan_traced(req).await {
            Ok(ex) => return Ok(ex),
            Err(f) if f.error.is_invalid_reply() => f,
            Err(f) => return Err(f),
        };
        let t0 = Instant::now();
        let mut ex = self.rules.plan_exchange(req).await.map_err(Failed::from)?;
        tracing::warn!(error = %failed.error, "no valid plan from the model; planned by rules");
        if let Some(m) = &self.llm {
            m.reply("fallback");
        }
        ex.plan.planner = format!("rules (on invalid {})", self.inner.name());
        if let Some(trace) = failed.trace {
            let mut usage = trace.usage;
            usage.latency_ms += t0.elapsed().as_secs_f64() * 1e3;
            ex.plan.usage = usage;
            ex.provider_usage = trace.provider_usage;
        }
        Ok(ex)
    }
}

impl<P: Backend> Backend for RulesOnInvalid<P> {
    fn name(&self) -> String {
        self.inner.name()
    }
    fn plan<'a>(&'a self, req: &'a PlanRequest) -> PlanFuture<'a> {
        Box::pin(async move { self.traced(req).await.map(|e| e.plan).map_err(|f| f.error) })
    }
    fn plan_exchange<'a>(&'a self, req: &'a PlanRequest) -> BoxFuture<'a, Exchange> {
        Box::pin(async move { self.traced(req).await.map_err(|f| f.error) })
    }
    fn plan_traced<'a>(&'a self, req: &'a PlanRequest) -> TracedFuture<'a> {
        Box::pin(self.traced(req))
    }
    fn llm_metrics(&self) -> Option<crate::metrics::LlmMetrics> {
        self.llm.clone()
    }
}

/// Why a plan could not be made. Messages never contain an API key.
#[derive(Debug, Error)]
pub enum PlanError {
    /// The endpoint could not be reached or the connection broke.
    #[error("cannot reach the planner endpoint {url}: {message}")]
    Transport { url: String, message: String },
    /// One call took longer than the per-call timeout.
    #[error("planner call to {url} timed out after {timeout_ms} ms")]
    Timeout { url: String, timeout_ms: u64 },
    /// The endpoint answered with a non-success HTTP status.
    #[error("planner endpoint {url} answered HTTP {status}: {body}")]
    Http {
        url: String,
        status: u16,
        /// The start of the response body.
        body: String,
    },
    /// Retryable failures until the retry budget ran out.
    #[error("gave up after {attempts} attempts; last error: {last}")]
    RetriesExhausted { attempts: u32, last: Box<PlanError> },
    /// A 2xx answer that is not a chat completion (no `choices[0].message.content`).
    #[error("the response of {url} is not a chat completion: {message}")]
    BadResponse { url: String, message: String },
    /// The model's reply is not a valid plan.
    #[error("the reply is not a valid plan: {0}")]
    InvalidReply(#[from] ReplyError),
    /// The model's reply was not a valid plan, and neither was its answer to the repair
    /// re-ask.
    #[error(
        "the reply is not a valid plan, even after one repair re-ask: first reply: {first}; \
         repaired reply: {second}"
    )]
    InvalidAfterRepair {
        first: ReplyError,
        second: ReplyError,
    },
    /// A replay file has no exchange for this request.
    #[error(
        "no recorded exchange for request hash {hash} in {path} (the prompt of this \
         request was never recorded)"
    )]
    NoReplayEntry { hash: String, path: PathBuf },
    /// A replay file could not be read or is malformed.
    #[error("cannot use the replay file {path}: {message}")]
    ReplayFile { path: PathBuf, message: String },
    /// A recording could not be written.
    #[error("cannot append to the recording {path}: {source}")]
    Record {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// The environment variable that should hold the API key is not set.
    #[error("the API key environment variable {var} is not set (or is not valid unicode)")]
    MissingApiKey { var: String },
    /// The planner configuration is invalid.
    #[error("invalid planner config: {0}")]
    Config(#[from] crate::openai::config::OpenAiConfigError),
    /// The HTTP client could not be built (no TLS backend, for instance).
    #[error("cannot build the HTTP client: {0}")]
    HttpClient(#[source] reqwest::Error),
    /// The pure planner refused (an empty instruction, a bad config, no statistics).
    #[error(transparent)]
    Planner(#[from] sfco_planner::PlanError),
    /// Every LLM slot is busy and the queue is full: refused at once, so that the edge
    /// falls back instead of waiting into its timeout.
    #[error(
        "the planner is busy: {in_flight} LLM call(s) running and {queued} request(s) \
         queued, the most it takes"
    )]
    Busy { in_flight: usize, queued: usize },
    /// A newer request of the same robot arrived; this one was dropped.
    #[error("stale: superseded by a newer plan request of robot {robot}")]
    Superseded { robot: String },
    /// The prompt cannot fit the model's context window, even cut.
    #[error(
        "the prompt needs about {prompt_tokens} tokens, which leaves no room for a reply in \
         context_tokens = {context_tokens}"
    )]
    ContextTooSmall {
        prompt_tokens: u32,
        context_tokens: u32,
    },
    /// A failure replayed from a recording: the message and retryability recorded.
    #[error("{message}")]
    Recorded {
        /// [`PlanError::kind`] of the recorded error.
        kind: String,
        message: String,
        retryable: bool,
    },
}

impl PlanError {
    /// True when asking again later may work (timeouts, rate limits, server errors,
    /// broken connections).
    pub fn retryable(&self) -> bool {
        match self {
            PlanError::Transport { .. } | PlanError::Timeout { .. } => true,
            PlanError::Http { status, .. } => *status == 429 || *status >= 500,
            PlanError::RetriesExhausted { last, .. } => last.retryable(),
            PlanError::BadResponse { .. }
            | PlanError::InvalidReply(_)
            | PlanError::InvalidAfterRepair { .. }
            | PlanError::NoReplayEntry { .. }
            | PlanError::ReplayFile { .. }
            | PlanError::Record { .. }
            | PlanError::MissingApiKey { .. }
            | PlanError::Config(_)
            | PlanError::HttpClient(_)
            | PlanError::Planner(_)
            | PlanError::Busy { .. }
            | PlanError::Superseded { .. }
            | PlanError::ContextTooSmall { .. } => false,
            PlanError::Recorded { retryable, .. } => *retryable,
        }
    }

    /// A fixed name for the kind of error (recordings, logs).
    pub fn kind(&self) -> &str {
        match self {
            PlanError::Transport { .. } => "transport",
            PlanError::Timeout { .. } => "timeout",
            PlanError::Http { .. } => "http",
            PlanError::RetriesExhausted { .. } => "retries_exhausted",
            PlanError::BadResponse { .. } => "bad_response",
            PlanError::InvalidReply(_) => "invalid_reply",
            PlanError::InvalidAfterRepair { .. } => "invalid_after_repair",
            PlanError::NoReplayEntry { .. } => "no_replay_entry",
            PlanError::ReplayFile { .. } => "replay_file",
            PlanError::Record { .. } => "record",
            PlanError::MissingApiKey { .. } => "missing_api_key",
            PlanError::Config(_) => "config",
            PlanError::HttpClient(_) => "http_client",
            PlanError::Planner(_) => "planner",
            PlanError::Busy { .. } => "busy",
            PlanError::Superseded { .. } => "superseded",
            PlanError::ContextTooSmall { .. } => "context_too_small",
            PlanError::Recorded { kind, .. } => kind.as_str(),
        }
    }

    /// True when the model answered, but not with a plan, even after the repair re-ask
    /// (also when that was recorded).
    pub fn is_invalid_reply(&self) -> bool {
        matches!(self.kind(), "invalid_reply" | "invalid_after_repair")
    }

    /// The error as sent back to the edge.
    pub fn to_failure(&self) -> sfco_shared::msg::PlanFailure {
        sfco_shared::msg::PlanFailure {
            message: self.to_string(),
            retryable: self.retryable(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn retryable_classification() {
        let http = |status| PlanError::Http {
            url: "u".into(),
            status,
            body: String::new(),
        };
        assert!(http(429).retryable());
        assert!(http(500).retryable());
        assert!(http(503).retryable());
        assert!(!http(400).retryable());
        assert!(!http(401).retryable());
        assert!(!http(404).retryable());
        let t = PlanError::Timeout {
            url: "u".into(),
            timeout_ms: 5,
        };
        assert!(t.retryable());
        let ex = PlanError::RetriesExhausted {
            attempts: 3,
            last: Box::new(http(502)),
        };
        assert!(ex.retryable());
        assert!(ex.to_string().contains("3 attempts"));
        assert!(ex.to_string().contains("HTTP 502"));
        let none = PlanError::NoReplayEntry {
            hash: "abc".into(),
            path: "x.jsonl".into(),
        };
        assert!(!none.retryable());
        assert!(none.to_failure().message.contains("abc"));
        assert!(!none.to_failure().retryable);
    }
}
