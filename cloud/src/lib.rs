//! SFCo-Nav cloud: the slow planner as a service.
//!
//! The planning logic is in [`sfco_planner`] (pure, synchronous); this crate adds what
//! does I/O around it:
//! - [`backend::Backend`]: what the service asks for a plan; [`backend::Local`] serves a
//!   pure planner (the offline `rules` planner by default), measuring its latency and
//!   counting its tokens with o200k ([`tokens`]);
//! - [`openai::OpenAiPlanner`]: any OpenAI-compatible chat-completions endpoint;
//! - [`record::Recording`] / [`record::ReplayPlanner`]: record exchanges to a JSON-lines
//!   file and answer from it later, exactly;
//! - [`service`]: the Zenoh queryable; [`metrics`]: its counters, as Prometheus text on
//!   `GET /metrics` and as JSON on `sfco/planner/{replica}/stats`; [`config`], [`cli`]:
//!   the `sfco-cloud` binary; [`status`]: `sfco-cloud status`, the fleet's replicas and
//!   robots.

pub mod backend;
pub mod cli;
pub mod config;
pub mod metrics;
pub mod openai;
pub mod record;
pub mod service;
pub mod status;
pub mod tokens;

pub use backend::{
    Backend, Exchange, Failed, FailedTrace, Local, PlanError, PlanFuture, ProviderUsage,
    RulesOnInvalid,
};
pub use openai::{OpenAiConfig, OpenAiPlanner};
pub use record::{Recording, ReplayPlanner};
pub use tokens::O200k;

use sfco_planner::{ObjectStats, RulesConfig, RulesPlanner};
use std::sync::Arc;

/// The offline `rules` planner as a backend, counting tokens with o200k.
pub fn rules_backend(
    stats: Arc<ObjectStats>,
    cfg: RulesConfig,
) -> Result<Local<RulesPlanner>, PlanError> {
    Ok(Local::new(
        RulesPlanner::new(stats, cfg)?,
        Arc::new(O200k::warmed()),
    ))
}
