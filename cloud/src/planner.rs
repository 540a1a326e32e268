//! The one trait every planner implements, and its error type.
//!
//! A planner turns a [`PlanRequest`] into a [`Plan`] (Final Object Identifier, Policy
//! Analyzer, Subgoal Chain Generator). The trait is object safe and returns boxed futures,
//! so the Zenoh service can hold a `Box<dyn Planner>` chosen at start-up; offline planners
//! answer with a ready future.

use crate::reply::ReplyError;
use sfco_shared::msg::{Plan, PlanRequest};
use std::future::Future;
use std::path::PathBuf;
use std::pin::Pin;
use std::sync::Arc;
use thiserror::Error;

/// A boxed, sendable future resolving to `Result<T, PlanError>`.
pub type BoxFuture<'a, T> = Pin<Box<dyn Future<Output = Result<T, PlanError>> + Send + 'a>>;

/// What [`Planner::plan`] returns.
pub type PlanFuture<'a> = BoxFuture<'a, Plan>;

/// One planner exchange: the plan together with what was (or would have been) sent and
/// received. [`crate::record::Recording`] writes these down.
#[derive(Debug, Clone, PartialEq)]
pub struct Exchange {
    pub plan: Plan,
    /// The prompt of the request ([`crate::prompt::build_messages`]); the request hash is
    /// computed over it.
    pub messages: Vec<crate::prompt::ChatMessage>,
    /// The raw reply text the plan was parsed from (for `rules`: the JSON reply the plan
    /// corresponds to).
    pub reply: String,
    /// Token usage as reported by the provider, summed over all calls, when it reported
    /// any.
    pub provider_usage: Option<crate::openai::ProviderUsage>,
}

/// A slow planner.
pub trait Planner: Send + Sync {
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
                messages: crate::prompt::build_messages(req),
                reply: crate::reply::render_reply(&plan),
                provider_usage: None,
                plan,
            })
        })
    }
}

impl<P: Planner + ?Sized> Planner for Box<P> {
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

impl<P: Planner + ?Sized> Planner for Arc<P> {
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
    Config(String),
    /// The data a planner needs could not be loaded.
    #[error("cannot load planner data: {0}")]
    Data(#[from] sfco_shared::data::DataError),
    /// The request cannot be planned for (e.g. an empty instruction).
    #[error("invalid plan request: {0}")]
    InvalidRequest(String),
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
            | PlanError::Data(_)
            | PlanError::InvalidRequest(_) => false,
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
