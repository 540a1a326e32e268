//! The fast reactive navigator `pi_fast`: turns the current subgoal `(o_t, sk_t, G^i_t)`
//! and the perceived graph into a move to one navigable candidate, or a stop.
//!
//! Pure and deterministic: no I/O, no clock, no randomness. Ties are broken by candidate
//! id so the same inputs always give the same action.
//!
//! # One decision, four stages
//! [`Navigator::decide`] runs the same stages at every step, the first one included:
//!
//! 1. **Bookkeeping.** Count the visit to the current waypoint, add the observation to
//!    the episode's topological memory ([`TopoMap`], with `memory`), and stop at the
//!    step cap (`max_steps`).
//! 2. **Subgoal selection.** Give up the subgoals that have used their move budget
//!    (`max_moves_per_subgoal`; with `pace_moves`, their share of the moves left, so the
//!    chain ends in its final stop, where the robot stops on purpose, rather than at the
//!    step cap). The final `stop` is never given up. A chain that has run out ends the
//!    episode.
//! 3. **Skill policy.** The active subgoal's skill moves, stops, or declares the subgoal
//!    done; a done subgoal is popped and stage 2 runs again for the next one, so every
//!    step ends after at most one pass per subgoal.
//!    - `approach o` / `through o`: with `o` in view, move to the candidate nearest to
//!      it; within `reach_m` it is reached (`through` first takes one more step past it).
//!    - `turn_left` / `turn_right`: the candidate whose bearing is nearest 90 degrees to
//!      that side; `turn_around`: the one nearest straight behind. One move, then done.
//!    - `forward`: the candidate nearest straight ahead, or towards `o` while it is in
//!      view beyond `reach_m`; done after a move once `o` is out of view.
//!    - `up` / `down`: the steepest candidate upwards / downwards while there is one.
//!    - `stop`: go to the goal object and end the episode there (see
//!      [`Navigator::decide`] for the rules). Only the last `stop` of the chain ends the
//!      episode (`stop_only_at_end`): an earlier one acts as `approach`.
//!    - The object not in view (or a `stop` searching `search_moves` moves for a goal
//!      not seen yet, or no stairs in sight): stage 4.
//! 4. **Exploration.** An [`ExploreScorer`] scores each way on, the best one is taken.
//!    With `memory` the ways on are the frontiers of the map (waypoints seen, not yet
//!    visited), reached by the first hop of the known path; without it, or when no
//!    frontier is reachable through a current candidate, they are the current
//!    candidates. The scores of the last decision come back in [`Step::scores`].
//!
//! # State carried between steps
//! - The moves made on the active subgoal. A re-plan that keeps the active subgoal keeps
//!   them (`keep_progress`), so a planner called every step cannot hold the robot on one
//!   subgoal.
//! - The visits per waypoint (for the revisit penalty) and the [`TopoMap`].
//!
//! Object-goal tasks (REVERIE) run with [`NavigatorConfig::object_goal`], a preset over
//! the route settings.

mod config;
mod explore;
#[cfg(test)]
mod fixtures;
mod learned;
mod policy;
mod select;

pub use config::NavigatorConfig;
pub use config::NavigatorConfigError;
pub use explore::{ExploreScorer, Outset, WayOn, TARGET_WEIGHT};
pub use learned::{Learned, LearnedFilesError};

use crate::topo::TopoMap;
use policy::Action;
use sfco_shared::graph::PerceivedGraph;
use sfco_shared::msg::{Candidate, Plan, Skill, StopReason, Subgoal};
use std::collections::HashMap;

/// What the navigator decided for one step.
#[derive(Debug, Clone, PartialEq)]
pub enum Decision {
    /// Move to `candidates[index]`.
    Move {
        index: usize,
    },
    Stop(StopReason),
}

/// The output of one step.
#[derive(Debug, Clone, PartialEq)]
pub struct Step {
    pub decision: Decision,
    /// Subgoal objects reached (popped) during this step, in order.
    pub reached: Vec<String>,
    /// When this step explored (stage 4): every way on it scored, by id, in the order
    /// scored; the frontiers' waypoint ids when it explored the memory, the candidates'
    /// ids otherwise. The first move of a route with the learned model
    /// ([`NavigatorConfig::first_move_model`]): the model's score of every candidate.
    /// Empty when it did not explore, or without
    /// [`Navigator::keep_scores`]. For inspection only: the decision does not read it.
    pub scores: Vec<(String, f32)>,
    /// The same scores as the robot's candidates see them, by candidate id: each
    /// candidate's own score when the step explored the candidates, and the best frontier
    /// score reachable through each first-hop candidate when it explored the memory
    /// (sorted by id). For inspection only.
    pub candidate_scores: Vec<(String, f32)>,
}

/// Navigator state over one episode.
#[derive(Debug, Clone)]
pub struct Navigator {
    cfg: NavigatorConfig,
    /// The first-move model and the pacing prior.
    learned: Learned,
    goal: String,
    chain: Vec<Subgoal>,
    idx: usize,
    steps: u32,
    moves_on_subgoal: u32,
    /// The plan's estimate of the route's length, metres ([`Plan::route_m`]), else
    /// `own_route_m`.
    route_m: Option<f32>,
    /// The route's move budget, fixed by its first plan (`pace_moves`, else the learned
    /// prior's with `pace_prior`); None: not paced by moves.
    pace_budget: Option<u32>,
    /// The edge's own estimate, for plans that carry none ([`Self::set_route_estimate`]).
    own_route_m: Option<f32>,
    /// Metres moved so far (the candidates' distances).
    travelled_m: f32,
    /// The nearest candidate's distance before the first move (metres per move for
    /// pacing until a move is made; see [`Navigator::hop_m`]).
    first_hop_m: f32,
    /// A `through` subgoal whose object was reached: one more step past it.
    passing: bool,
    visits: HashMap<String, u32>,
    map: TopoMap,
    /// The exploration scores of the step being decided (see [`Step::scores`]).
    scores: Vec<(String, f32)>,
    /// Those scores by candidate (see [`Step::candidate_scores`]).
    candidate_scores: Vec<(String, f32)>,
    /// Build `scores` and `candidate_scores` (inspection only: off, exploring keeps none).
    keep_scores: bool,
}

/// A route length estimate that can be used: finite and positive.
fn length(route_m: Option<f32>) -> Option<f32> {
    route_m.filter(|m| m.is_finite() && *m > 0.0)
}

impl Navigator {
    /// A navigator for one episode, deciding with `learned`'s model and prior.
    pub fn new(cfg: NavigatorConfig, learned: Learned) -> Self {
        Navigator {
            cfg,
            learned,
            goal: String::new(),
            chain: Vec::new(),
            idx: 0,
            steps: 0,
            moves_on_subgoal: 0,
            route_m: None,
            pace_budget: None,
            own_route_m: None,
            travelled_m: 0.0,
            first_hop_m: 0.0,
            passing: false,
            visits: HashMap::new(),
            map: TopoMap::new(),
            scores: Vec::new(),
            candidate_scores: Vec::new(),
            keep_scores: false,
        }
    }

    /// Replaces the chain by a new plan's (Algorithm 2, line 3a).
    ///
    /// A re-plan that keeps the active subgoal (same object and skill) keeps its progress
    /// (moves made on it, a `through` in passing), so re-planning every step cannot keep
    /// the agent on one subgoal for ever.
    pub fn set_plan(&mut self, plan: &Plan) {
        let same = |a: &Subgoal, b: &Subgoal| a.object == b.object && a.skill == b.skill;
        let keep = self.cfg.keep_progress
            && matches!((self.current(), plan.chain.first()), (Some(a), Some(b)) if same(a, b));
        self.goal = sfco_shared::labels::normalize(&plan.goal);
        self.chain = plan.chain.clone();
        if self.pace_budget.is_none() {
            // The route's budget comes with its first plan and holds for the episode.
            self.pace_budget = if self.cfg.pace_moves > 0 {
                Some(self.cfg.pace_moves)
            } else if self.cfg.pace_prior {
                let n = crate::pacing::subgoals_before_stop(plan.chain.len());
                Some(self.learned.pacing.budget(n))
            } else {
                None
            };
        }
        self.route_m = length(plan.route_m).or(self.own_route_m);
        self.idx = 0;
        if !keep {
            self.moves_on_subgoal = 0;
            self.passing = false;
        }
    }

    /// Metres moved over the plan's estimate of the route's length ([`Plan::route_m`]):
    /// 0 at the start, 1 where the planner expects the route to end; None without an
    /// estimate.
    pub fn progress(&self) -> Option<f32> {
        self.route_m.map(|route| self.travelled_m / route)
    }

    /// The route's length estimate for plans that carry none (the edge's own; see
    /// `EpisodeCore::with_route_estimate`), from the next plan on.
    pub fn set_route_estimate(&mut self, route_m: Option<f32>) {
        self.own_route_m = length(route_m);
    }

    pub fn has_plan(&self) -> bool {
        !self.chain.is_empty()
    }

    pub fn current(&self) -> Option<&Subgoal> {
        self.chain.get(self.idx)
    }

    /// Labels of the imagined graph active now (empty without a plan).
    pub fn imagined(&self) -> &[String] {
        self.current().map_or(&[], |s| s.imagined.nodes.as_slice())
    }

    /// The route's move budget (see [`NavigatorConfig::pace_prior`]); None before the
    /// first plan, or when moves do not pace the route.
    pub fn pace_budget(&self) -> Option<u32> {
        self.pace_budget
    }

    pub fn steps(&self) -> u32 {
        self.steps
    }

    /// Metres moved so far.
    pub fn travelled_m(&self) -> f32 {
        self.travelled_m
    }

    /// Share of the chain's subgoals done (0 without a plan).
    pub fn chain_done(&self) -> f32 {
        if self.chain.is_empty() {
            0.0
        } else {
            self.idx.min(self.chain.len()) as f32 / self.chain.len() as f32
        }
    }

    /// Subgoals left in the chain, the active one included.
    pub fn chain_left(&self) -> usize {
        self.chain.len().saturating_sub(self.idx)
    }

    /// The plan's goal object (normalised).
    pub fn goal(&self) -> &str {
        &self.goal
    }

    /// Decides the action for one observation; `at` is where the agent is.
    ///
    /// The stages are those of the module doc. The `stop` policy (stage 3) goes to the
    /// goal object and ends the episode there:
    /// - with `memory`, towards the object while it is in view beyond `reach_m`, then
    ///   where the robot is (also when the object is only remembered); with
    ///   `stop_walks_on` (object-goal tasks), at the known waypoint nearest to it, seen
    ///   or remembered, moving while one is `stop_closer_m` nearer to it than the robot
    ///   is. Only the stop's own object is recalled: an earlier landmark seen before
    ///   and out of view now has most likely been passed, and walking back to it undoes
    ///   the route;
    /// - without it, towards the object while it is in view beyond `reach_m`, then to an
    ///   unvisited candidate `stop_closer_m` nearer to it, if any;
    /// - an object not seen (nor remembered) is searched for `search_moves` moves;
    /// - when the subgoal before the stop turned or went on from the stop's own object,
    ///   that object was left behind on purpose, and the robot stops where it is.
    pub fn decide(&mut self, at: &str, g: &PerceivedGraph, cands: &[Candidate]) -> Step {
        // Stage 1: bookkeeping.
        self.scores.clear();
        self.candidate_scores.clear();
        *self.visits.entry(at.to_owned()).or_default() += 1;
        if self.cfg.memory {
            self.map.observe(at, g, cands);
        }
        if self.steps == 0 && self.cfg.pace_from_plan {
            self.first_hop_m = nearest_hop(cands);
        }
        let mut reached = Vec::new();
        if self.steps >= self.cfg.max_steps {
            return self.step(Decision::Stop(StopReason::StepCap), reached);
        }
        // Each pass pops one subgoal or ends the step, so this ends.
        loop {
            // Stage 2: subgoal selection.
            let Some(active) = self.select_subgoal(&mut reached) else {
                let reason = if self.goal_in_reach(g) || reached.contains(&self.goal) {
                    StopReason::GoalReached
                } else {
                    StopReason::ChainDone
                };
                return self.step(Decision::Stop(reason), reached);
            };
            // Stages 3 and 4: the skill policy, exploring when its object is not in view.
            match self.policy(&active, g, cands) {
                Action::Done => self.pop(&mut reached),
                Action::Stop => {
                    self.pop(&mut reached);
                    return self.step(Decision::Stop(StopReason::Planned), reached);
                }
                Action::Move(index) => {
                    let index = self.first_move(g, cands, index).unwrap_or(index);
                    self.steps += 1;
                    self.moves_on_subgoal += 1;
                    self.travelled_m += cands[index].dist_m;
                    if self.cfg.memory {
                        self.map.moved(&cands[index]);
                    }
                    return self.step(Decision::Move { index }, reached);
                }
                Action::Stuck => return self.step(Decision::Stop(StopReason::ChainDone), reached),
            }
        }
    }

    /// The learned first move ([`NavigatorConfig::first_move_model`]): the way on the
    /// model scores best, before the first move only; `policy` is the active subgoal's
    /// own choice, one of the model's features.
    /// With [`Self::keep_scores`], the step's scores become the model's, since they
    /// decided.
    fn first_move(
        &mut self,
        g: &PerceivedGraph,
        cands: &[Candidate],
        policy: usize,
    ) -> Option<usize> {
        if self.steps > 0 || !self.cfg.first_move_model {
            return None;
        }
        let view = self.cfg.view_geometry();
        let ways = crate::first_move::features(cands, g, &self.chain, Some(policy), view);
        let model = &self.learned.first_move;
        let choice = model.choose(&ways)?;
        if self.keep_scores {
            let scores: Vec<(String, f32)> = (cands.iter().zip(&ways))
                .map(|(c, f)| (c.id.clone(), model.score(f)))
                .collect();
            self.candidate_scores = scores.clone();
            self.candidate_scores.sort_by(|a, b| a.0.cmp(&b.0));
            self.scores = scores;
        }
        Some(choice)
    }

    fn step(&mut self, decision: Decision, reached: Vec<String>) -> Step {
        Step {
            decision,
            reached,
            scores: std::mem::take(&mut self.scores),
            candidate_scores: std::mem::take(&mut self.candidate_scores),
        }
    }

    /// Index in the chain of the subgoal being carried out now (None: the chain is done).
    /// The robot's pose from odometry, before the next observation (the closed loop):
    /// the memory places what it sees from here rather than by dead reckoning.
    pub fn set_pose(&mut self, position_m: [f32; 3], yaw_rad: f32) {
        self.map.set_pose(position_m, yaw_rad);
    }

    /// What the topological memory knows, for a plan request (None without memory).
    pub fn world(&self) -> Option<sfco_shared::msg::WorldView> {
        self.cfg
            .memory
            .then(|| world_of(&self.map, self.cfg.frontier_radius_m))
    }

    /// What the memory will know once it has taken in an observation it has not seen
    /// yet, for a plan request sent before the step is decided (the memory itself is
    /// left as it is: [`Self::decide`] takes the observation in).
    pub fn world_seeing(
        &self,
        at: &str,
        g: &PerceivedGraph,
        cands: &[Candidate],
    ) -> Option<sfco_shared::msg::WorldView> {
        self.cfg.memory.then(|| {
            let mut map = self.map.clone();
            map.observe(at, g, cands);
            world_of(&map, self.cfg.frontier_radius_m)
        })
    }

    /// Keep the scores of each exploring step in [`Step::scores`] and
    /// [`Step::candidate_scores`] (for recordings and tests; the decision never reads
    /// them). Off by default: an exploring step then copies no ids.
    pub fn keep_scores(&mut self, on: bool) {
        self.keep_scores = on;
    }

    /// The active subgoal and every later one of the chain.
    pub fn ahead(&self) -> impl Iterator<Item = &Subgoal> {
        self.chain.iter().skip(self.idx)
    }

    pub fn active_index(&self) -> Option<usize> {
        (self.idx < self.chain.len()).then_some(self.idx)
    }

    fn pop(&mut self, reached: &mut Vec<String>) {
        if let Some(sg) = self.chain.get(self.idx) {
            // A waypoint walked back to, or a stop in place, is no landmark reached.
            if !sg.object.is_empty() && !matches!(sg.skill, Skill::Return | Skill::StopHere) {
                reached.push(sg.object.clone());
            }
        }
        self.idx += 1;
        self.moves_on_subgoal = 0;
        self.passing = false;
    }
}

/// The memory's [`sfco_shared::msg::WorldView`] at the request caps.
fn world_of(map: &TopoMap, radius_m: f32) -> sfco_shared::msg::WorldView {
    use sfco_shared::msg::{MAX_WORLD_EDGES, MAX_WORLD_LABELS, MAX_WORLD_WAYPOINTS};
    map.world(
        MAX_WORLD_WAYPOINTS,
        MAX_WORLD_LABELS,
        MAX_WORLD_EDGES,
        radius_m,
    )
}

/// Metres per move before the first one: the distance of the nearest candidate (the
/// graph's spacing; farther candidates are seen past nearer ones).
fn nearest_hop(cands: &[Candidate]) -> f32 {
    let d = cands.iter().map(|c| c.dist_m).fold(f32::INFINITY, f32::min);
    if d.is_finite() {
        d.max(0.0)
    } else {
        0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fixtures::cand;
    use crate::navigator::fixtures::*;
    use crate::navigator::{Decision, NavigatorConfig};
    use sfco_shared::msg::{Skill, StopReason};

    #[test]
    fn the_learned_first_move_overrules_the_policy_at_the_start_only() {
        use crate::first_move::features;
        let chain: &[(&str, Skill, &[&str])] = &[
            ("sofa", Skill::Approach, &[]),
            ("", Skill::TurnLeft, &[]),
            ("bed", Skill::Stop, &[]),
        ];
        let ways = |k: usize| -> Vec<Candidate> {
            (0..4)
                .map(|i| {
                    let mut c = cand(
                        &format!("{k}-{i}"),
                        -2.0 + i as f32 * 1.3,
                        1.0 + i as f32 * 0.4,
                        0.0,
                    );
                    c.free_m = [2.0, 9.0, 4.0, 6.0][(i + k) % 4];
                    c
                })
                .collect()
        };
        let g = graph(vec![]);
        let on = NavigatorConfig {
            first_move_model: true,
            ..policy_cfg()
        };
        let mut off = navigator(policy_cfg());
        off.set_plan(&plan(chain));
        let mut learned = navigator(on);
        learned.set_plan(&plan(chain));
        let start = ways(0);
        let Decision::Move { index: policy } = off.decide("a", &g, &start).decision else {
            panic!("the policy moves at the start");
        };
        // The first move is the model's choice over the start's features, the policy's
        // own choice among them.
        let expected = (learned.learned.first_move)
            .choose(&features(
                &start,
                &g,
                &learned.chain,
                Some(policy),
                learned.cfg.view_geometry(),
            ))
            .unwrap();
        learned.keep_scores(true);
        let first = learned.decide("a", &g, &start);
        assert_eq!(first.decision, Decision::Move { index: expected });
        // What a recording shows is the model's scores, the best being the move made.
        assert_eq!(first.candidate_scores.len(), start.len());
        let best = (first.candidate_scores.iter())
            .max_by(|a, b| a.1.total_cmp(&b.1))
            .unwrap();
        assert_eq!(best.0, start[expected].id);
        // Later moves are the policy's: the same as a navigator without the model that
        // was led to the same first waypoint (its only candidate at the start).
        let at = start[expected].id.clone();
        let mut plain = navigator(policy_cfg());
        plain.set_plan(&plan(chain));
        let led: Vec<Candidate> = start.iter().filter(|c| c.id == at).cloned().collect();
        plain.decide("a", &g, &led);
        let next = ways(1);
        let a = learned.decide(&at, &g, &next).decision;
        assert_eq!(a, plain.decide(&at, &g, &next).decision);
    }

    #[test]
    fn step_cap_and_empty_candidates_stop() {
        let cfg = NavigatorConfig {
            max_steps: 2,
            ..policy_cfg()
        };
        let mut nav = navigator(cfg);
        nav.set_plan(&plan(&[("piano", Skill::Approach, &[])]));
        let cands = [cand("x", 0.0, 2.0, 0.0)];
        assert!(matches!(
            nav.decide("a", &graph(vec![]), &cands).decision,
            Decision::Move { .. }
        ));
        assert!(matches!(
            nav.decide("b", &graph(vec![]), &cands).decision,
            Decision::Move { .. }
        ));
        assert_eq!(
            nav.decide("c", &graph(vec![]), &cands).decision,
            Decision::Stop(StopReason::StepCap)
        );
        let mut nav = navigator(policy_cfg());
        nav.set_plan(&plan(&[("piano", Skill::Approach, &[])]));
        assert_eq!(
            nav.decide("a", &graph(vec![]), &[]).decision,
            Decision::Stop(StopReason::ChainDone)
        );
    }
}
