//! What the edge decided and where its plans came from, as plain data: the edge's episode
//! core produces it and the recorder (`sfco-record`) draws it, so neither depends on the
//! other.

use crate::msg::Candidate;

/// Where a plan came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PlanSource {
    /// A cloud replica answered.
    Cloud,
    /// The edge's local fallback planner answered.
    Fallback,
}

/// What the navigator weighed at the step acted on last (for the recorder).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct DecisionTrace {
    /// The step's candidates, as observed.
    pub candidates: Vec<Candidate>,
    /// The navigator's score per candidate id (the navigator step's candidate scores);
    /// empty when the step did not explore.
    pub scores: Vec<(String, f32)>,
    /// The candidate moved to; None: the episode stopped.
    pub chosen: Option<String>,
    /// Index in the plan's chain of the subgoal active after the decision.
    pub active: Option<usize>,
    /// Moves made after the decision, and the route's move budget (None: not paced by
    /// moves, the navigator's `pace_prior` is off).
    pub pace: Option<(u32, u32)>,
}
