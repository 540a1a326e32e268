//! What a step weighed, kept for recordings.

/// What the navigator weighed at the step acted on last (for the recorder).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct DecisionTrace {
    /// The step's candidates, as observed.
    pub candidates: Vec<sfco_shared::msg::Candidate>,
    /// The navigator's score per candidate id (see
    /// [`crate::navigator::Step::candidate_scores`]); empty when the step did not explore.
    pub scores: Vec<(String, f32)>,
    /// The candidate moved to; None: the episode stopped.
    pub chosen: Option<String>,
    /// Index in the plan's chain of the subgoal active after the decision.
    pub active: Option<usize>,
    /// Moves made after the decision, and the route's move budget (None: not paced by
    /// moves; see [`crate::navigator::NavigatorConfig::pace_prior`]).
    pub pace: Option<(u32, u32)>,
}
