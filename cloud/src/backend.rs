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
            | PlanError::Planner(_) => false,
        }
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
