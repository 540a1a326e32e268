//! SFCo-Nav cloud: the slow planner.
//!
//! Planners live behind one trait ([`planner::Planner`]):
//! - [`rules::RulesPlanner`]: offline, deterministic, the default; parses the instruction
//!   into ordered landmarks and skills and imagines object graphs from the co-occurrence
//!   statistics of the R2R training scans ([`stats`]).
//! - [`openai::OpenAiPlanner`]: any OpenAI-compatible chat-completions endpoint.
//! - [`record::Recording`] / [`record::ReplayPlanner`]: record exchanges to a JSON-lines
//!   file and answer from it later, exactly.
//!
//! Both real planners share the prompt ([`prompt`]), the reply parser and validator
//! ([`reply`], the JSON Schema is `cloud/plan.schema.json`) and the L-Tok counter
//! ([`tokens`]).

pub mod cli;
pub mod config;
pub mod openai;
pub mod planner;
pub mod prompt;
pub mod record;
pub mod reply;
pub mod rules;
pub mod service;
pub mod stats;
pub mod tokens;

pub use openai::{OpenAiConfig, OpenAiPlanner};
pub use planner::{Exchange, PlanError, PlanFuture, Planner};
pub use record::{Recording, ReplayPlanner};
pub use rules::{RulesConfig, RulesPlanner};
pub use stats::ObjectStats;
