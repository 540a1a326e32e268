//! `sfco-planner`: the slow planner's logic, pure and synchronous.
//!
//! - [`Planner`]: the one trait: a [`PlanRequest`] in, a [`PlanBody`] out, no clock, no
//!   I/O. The caller measures latency and counts tokens ([`finish`]).
//! - [`rules::RulesPlanner`]: the offline, deterministic planner, over the instruction
//!   grammar (`grammar`: sentences, landmarks, cues and the goal); its word lists are data
//!   ([`lexicon`]).
//! - [`stats::ObjectStats`]: the object statistics the rules planner imagines with, a
//!   small versioned file made by `sfco-sim stats` and loaded by path.
//! - [`alignment`]: where the robot is on the route it was told (the chain's landmarks
//!   aligned with the waypoints it stood on); [`route_prior`]: how long a route is,
//!   judged from the length of its instruction.
//! - [`prompt`] and [`reply`]: the chat prompt every model planner sends and the
//!   validator of its replies (the JSON Schema is `planner/plan.schema.json`), which
//!   name the robot's waypoints alike ([`waypoints`]).
//! - [`tokens`]: token counting behind a trait, so the cloud counts with o200k and the
//!   robot's fallback links no tokenizer.
//!
//! Nothing here opens a socket, reads the benchmark or looks at the time.

pub mod alignment;
mod grammar;
pub mod lexicon;
pub mod places;
pub mod prompt;
pub mod reply;
pub mod route_prior;
pub mod rules;
pub mod stats;
#[cfg(test)]
mod testkit;
pub mod tokens;
pub mod waypoints;

pub use alignment::ProgressConfig;
pub use reply::{PlanBody, ReplyError};
pub use route_prior::RoutePrior;
pub use rules::{RulesConfig, RulesConfigError, RulesPlanner};
pub use stats::{ObjectStats, StatsError};
pub use tokens::TokenCounter;

use sfco_shared::msg::{Plan, PlanRequest, Usage};
use thiserror::Error;

/// A synchronous slow planner.
pub trait Planner: Send + Sync {
    /// Name for logs and for [`Plan::planner`], e.g. `rules`.
    fn name(&self) -> &str;

    /// Plans for one request (deterministic for a deterministic planner).
    fn plan(&self, req: &PlanRequest) -> Result<PlanBody, PlanError>;

    /// How long the route of `instruction` is expected to be, metres, without planning
    /// (None: the planner cannot say). The edge uses its local planner's estimate when a
    /// plan from the cloud carries none ([`sfco_shared::msg::Plan::route_m`]).
    fn route_estimate(&self, _instruction: &str) -> Option<f32> {
        None
    }
}

impl<P: Planner + ?Sized> Planner for std::sync::Arc<P> {
    fn name(&self) -> &str {
        (**self).name()
    }
    fn plan(&self, req: &PlanRequest) -> Result<PlanBody, PlanError> {
        (**self).plan(req)
    }
    fn route_estimate(&self, instruction: &str) -> Option<f32> {
        (**self).route_estimate(instruction)
    }
}

impl<P: Planner + ?Sized> Planner for Box<P> {
    fn name(&self) -> &str {
        (**self).name()
    }
    fn plan(&self, req: &PlanRequest) -> Result<PlanBody, PlanError> {
        (**self).plan(req)
    }
    fn route_estimate(&self, instruction: &str) -> Option<f32> {
        (**self).route_estimate(instruction)
    }
}

/// Why a plan request cannot be planned for.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum RequestError {
    /// The instruction has no words.
    #[error("the instruction is empty")]
    EmptyInstruction,
}

/// Why a pure planner could not plan.
#[derive(Debug, Error)]
pub enum PlanError {
    /// The request cannot be planned for (e.g. an empty instruction).
    #[error("invalid plan request: {0}")]
    InvalidRequest(RequestError),
    /// The planner configuration is invalid.
    #[error("invalid planner config: {0}")]
    Config(#[from] RulesConfigError),
    /// The statistics name no object, so there is nothing to plan with.
    #[error("invalid planner config: the object vocabulary is empty")]
    EmptyVocabulary,
    /// The statistics the planner needs could not be loaded.
    #[error(transparent)]
    Stats(#[from] StatsError),
}

/// A complete [`Plan`] from a planner's body: tokens of the prompt [`prompt`] would send
/// and of the JSON reply the plan corresponds to, counted by `counter`; `calls = 0` (no
/// model was called) and `latency_ms = 0` (the caller measures it).
pub fn finish(
    body: PlanBody,
    req: &PlanRequest,
    planner: &str,
    counter: &dyn TokenCounter,
) -> Plan {
    let mut plan = body.into_plan(Usage::default(), planner);
    plan.usage.prompt_tokens = counter.count_messages(&prompt::build_messages(req));
    plan.usage.completion_tokens = counter.count_text(&reply::render_reply(&plan));
    plan.usage.calls = 0;
    plan
}
