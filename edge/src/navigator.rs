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
//! Object-goal tasks (REVERIE) run with [`ObjectGoalConfig`]'s overrides.

use crate::learned::LearnedFile;
use crate::topo::{planar, Frontier, MapObject, TopoMap};
use serde::{Deserialize, Serialize};
use sfco_shared::graph::{wrap_angle, PerceivedGraph, PerceivedObject};
use sfco_shared::msg::{Candidate, Plan, Skill, StopReason, Subgoal};
use std::collections::HashMap;
use std::f32::consts::FRAC_PI_2;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NavigatorConfig {
    /// A subgoal object is reached within this distance, metres.
    pub reach_m: f32,
    /// Step cap per episode.
    pub max_steps: u32,
    /// Half width of a candidate's view sector, radians.
    pub view_half_angle_rad: f32,
    /// Score subtracted per earlier visit of a candidate.
    pub revisit_penalty: f32,
    /// Elevation beyond which a candidate counts as stairs, radians.
    pub stairs_elevation_rad: f32,
    /// Moves after which an unreached subgoal is given up.
    pub max_moves_per_subgoal: u32,
    /// Pace the chain over this many moves: a subgoal before the final `stop` is given
    /// up after `ceil((pace_moves - moves made) / subgoals left before the stop)` moves
    /// (at least 1, at most `max_moves_per_subgoal`), so the chain reaches its final
    /// stop, where the robot stops on purpose, instead of running into the step cap
    /// half way. 0: no fixed budget ([`Self::pace_prior`] gives one, else pacing is
    /// off). [`Self::pace_from_plan`] paces over the plan's own estimate instead, and
    /// wins when the plan has one.
    pub pace_moves: u32,
    /// Without `pace_moves`: the budget is the learned prior's
    /// ([`crate::pacing::PacingPrior`], fitted on R2R training episodes by outcome by
    /// `sfco-sim fit-pacing`) for the number of subgoals before the stop in the route's
    /// first plan, fixed for the episode.
    pub pace_prior: bool,
    /// Pace the chain over the plan's estimate of the route's length
    /// ([`Plan::route_m`]), as `pace_moves` does over a fixed count: the moves left are
    /// `ceil((route_m - metres travelled) / metres per move)`, the metres per move being
    /// the mean of the moves made (before the first, the nearest candidate's distance). A plan
    /// without an estimate is not paced (unless `pace_moves` is set).
    pub pace_from_plan: bool,
    /// Weight of "keep going the way you face" (cosine of a candidate's bearing) when
    /// exploring: paths rarely double back.
    pub forward_weight: f32,
    /// Weight of the later subgoals' objects seen in a candidate's view when exploring
    /// (halved per subgoal further down the chain); 0 looks at the current subgoal only.
    pub lookahead_weight: f32,
    /// Weight of the current subgoal's imagined objects seen in a candidate's view when
    /// exploring (the subgoal object itself weighs 2).
    pub imagined_weight: f32,
    /// An object within this planar distance of a candidate's position counts as in its
    /// view, whatever its bearing, metres.
    pub near_candidate_m: f32,
    /// A `stop` subgoal that is not the last one of the chain is treated as `approach`
    /// (only the final landmark ends the episode).
    pub stop_only_at_end: bool,
    /// The final `stop`: move while a candidate is this much nearer to the goal object
    /// than the agent is, metres. Without `memory`, 0 stops as soon as the object is
    /// within `reach_m`; with it and `stop_walks_on`, 0 moves to any nearer waypoint.
    pub stop_closer_m: f32,
    /// With `memory`, the final `stop` walks on to the known waypoint nearest to its
    /// object, seen or remembered (while one is `stop_closer_m` nearer). Off, it goes
    /// towards the object only while it is in view beyond `reach_m`, and stops once it
    /// is within reach or only remembered: on a described route the robot is then most
    /// likely where the instruction ends, and closing in on an estimated position, or
    /// walking back to an object seen earlier, overshoots it. An object not known yet
    /// is searched for either way (`search_moves`).
    pub stop_walks_on: bool,
    /// A re-plan whose first subgoal is the active one keeps the moves made on it.
    pub keep_progress: bool,
    /// The final `stop` with its object not perceived: explore this many moves looking
    /// for it before stopping (0 stops at once).
    pub search_moves: u32,
    /// Keep a topological memory of the episode ([`crate::topo`]): explore towards the
    /// best frontier anywhere on the known graph (not only the current candidates), and
    /// go back to the final stop's object when it was seen earlier but is out of view now.
    pub memory: bool,
    /// With `memory`: path length cost of reaching a frontier, score per metre, once
    /// the robot has moved ([`Outset::Underway`]).
    pub frontier_cost_per_m: f32,
    /// With `memory`: a remembered object this close to a frontier counts in its view,
    /// metres.
    pub frontier_radius_m: f32,
    /// Exploring before the first move ([`Outset::Start`]): score lost per object
    /// within `near_candidate_m` of a way on. The way on from the start is through free
    /// floor, not into the furniture around the robot. Once the robot has moved it is
    /// not used: the frontiers were seen from different places, so their object counts
    /// do not compare.
    pub first_move_clutter: f32,
    /// Exploring before the first move ([`Outset::Start`]): score per metre of free
    /// space the robot sees along a way on ([`Candidate::free_m`]). At the start the
    /// robot has no way it came from to keep to, and the heading it was put down in
    /// says little; the way on is into open space rather than to the nearest wall.
    /// Underway it is not used: going on the way the robot faces says more.
    pub free_weight: f32,
    /// The first move of the episode goes where the learned first-move model
    /// ([`crate::first_move`], fitted on R2R training starts by `sfco-sim
    /// fit-first-move`) scores best, whatever the first subgoal's policy chose: before
    /// its first move the robot has no way it came from, and the model weighs the start's
    /// evidence (bearing, slope, free space, what is in view, the plan's objects and first
    /// skill) as the training routes did.
    pub first_move_model: bool,
}

impl Default for NavigatorConfig {
    fn default() -> Self {
        NavigatorConfig {
            reach_m: 3.0,
            max_steps: 15,
            view_half_angle_rad: 0.6,
            revisit_penalty: 2.0,
            stairs_elevation_rad: 0.15,
            max_moves_per_subgoal: 4,
            pace_moves: 0,
            pace_prior: true,
            pace_from_plan: false,
            forward_weight: 1.0,
            lookahead_weight: 0.5,
            imagined_weight: 0.0,
            near_candidate_m: 1.5,
            stop_only_at_end: true,
            stop_closer_m: 1.0,
            stop_walks_on: false,
            keep_progress: true,
            search_moves: 0,
            memory: true,
            frontier_cost_per_m: 0.5,
            frontier_radius_m: 4.0,
            first_move_clutter: 1.0,
            free_weight: 1.0,
            first_move_model: true,
        }
    }
}

/// What object-goal tasks (REVERIE: "go to the bathroom and clean the sink") change in
/// the navigator: the route is not described, so the robot searches longer, keeps going
/// the way it faces, judges frontiers by more of their surroundings, and lets the
/// imagined objects (the room's) guide it. A field left out of `[core.object_goal]`
/// keeps the value below, not the `[core.navigator]` one.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ObjectGoalConfig {
    pub max_steps: u32,
    pub max_moves_per_subgoal: u32,
    pub pace_moves: u32,
    pub pace_prior: bool,
    pub pace_from_plan: bool,
    pub search_moves: u32,
    pub memory: bool,
    pub forward_weight: f32,
    pub imagined_weight: f32,
    pub frontier_radius_m: f32,
    pub frontier_cost_per_m: f32,
    pub stop_closer_m: f32,
    pub stop_walks_on: bool,
    pub first_move_clutter: f32,
    pub free_weight: f32,
    pub first_move_model: bool,
}

impl Default for ObjectGoalConfig {
    fn default() -> Self {
        ObjectGoalConfig {
            max_steps: 30,
            max_moves_per_subgoal: 5,
            pace_moves: 0,
            pace_prior: false,
            pace_from_plan: false,
            search_moves: 20,
            memory: true,
            forward_weight: 6.0,
            imagined_weight: 1.0,
            frontier_radius_m: 5.0,
            frontier_cost_per_m: 0.35,
            stop_closer_m: 0.0,
            stop_walks_on: true,
            first_move_clutter: 0.0,
            free_weight: 0.0,
            first_move_model: false,
        }
    }
}

impl ObjectGoalConfig {
    /// The overrides that change nothing in `base`.
    pub fn same_as(base: &NavigatorConfig) -> Self {
        ObjectGoalConfig {
            max_steps: base.max_steps,
            max_moves_per_subgoal: base.max_moves_per_subgoal,
            pace_moves: base.pace_moves,
            pace_prior: base.pace_prior,
            pace_from_plan: base.pace_from_plan,
            search_moves: base.search_moves,
            memory: base.memory,
            forward_weight: base.forward_weight,
            imagined_weight: base.imagined_weight,
            frontier_radius_m: base.frontier_radius_m,
            frontier_cost_per_m: base.frontier_cost_per_m,
            stop_closer_m: base.stop_closer_m,
            stop_walks_on: base.stop_walks_on,
            first_move_clutter: base.first_move_clutter,
            free_weight: base.free_weight,
            first_move_model: base.first_move_model,
        }
    }

    /// `base` with these fields replaced.
    pub fn apply(&self, base: &NavigatorConfig) -> NavigatorConfig {
        NavigatorConfig {
            max_steps: self.max_steps,
            max_moves_per_subgoal: self.max_moves_per_subgoal,
            pace_moves: self.pace_moves,
            pace_prior: self.pace_prior,
            pace_from_plan: self.pace_from_plan,
            search_moves: self.search_moves,
            memory: self.memory,
            forward_weight: self.forward_weight,
            imagined_weight: self.imagined_weight,
            frontier_radius_m: self.frontier_radius_m,
            frontier_cost_per_m: self.frontier_cost_per_m,
            stop_closer_m: self.stop_closer_m,
            stop_walks_on: self.stop_walks_on,
            first_move_clutter: self.first_move_clutter,
            free_weight: self.free_weight,
            first_move_model: self.first_move_model,
            ..base.clone()
        }
    }
}

impl NavigatorConfig {
    pub fn validate(&self) -> Result<(), String> {
        let positive = [
            ("reach_m", self.reach_m),
            ("view_half_angle_rad", self.view_half_angle_rad),
            ("stairs_elevation_rad", self.stairs_elevation_rad),
        ];
        for (name, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!(
                    "navigator.{name} must be a positive number, got {v}"
                ));
            }
        }
        let non_negative = [
            ("revisit_penalty", self.revisit_penalty),
            ("forward_weight", self.forward_weight),
            ("lookahead_weight", self.lookahead_weight),
            ("imagined_weight", self.imagined_weight),
            ("near_candidate_m", self.near_candidate_m),
            ("stop_closer_m", self.stop_closer_m),
            ("frontier_cost_per_m", self.frontier_cost_per_m),
            ("frontier_radius_m", self.frontier_radius_m),
            ("first_move_clutter", self.first_move_clutter),
            ("free_weight", self.free_weight),
        ];
        for (name, v) in non_negative {
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!("navigator.{name} must be >= 0, got {v}"));
            }
        }
        if self.max_steps == 0 || self.max_moves_per_subgoal == 0 {
            return Err("navigator.max_steps and max_moves_per_subgoal must be >= 1".into());
        }
        Ok(())
    }
}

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

/// Weight of the active subgoal's own object in a way on's view.
pub const TARGET_WEIGHT: f32 = 2.0;

/// Where the robot explores from. Two terms of the exploration score depend on it (see
/// [`ExploreScorer::new`]); the rest of the decision does not.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Outset {
    /// No move made yet this episode: the robot stands where it started, and every way
    /// on it knows of is one of the candidates in front of it.
    Start,
    /// At least one move made.
    Underway,
}

impl Outset {
    /// The outset after `moves` moves.
    pub fn after(moves: u32) -> Self {
        if moves == 0 {
            Outset::Start
        } else {
            Outset::Underway
        }
    }
}

/// One way on, as the exploration scorer sees it: a current candidate, or (with
/// `memory`) a frontier of the map.
#[derive(Debug, Clone, PartialEq)]
pub struct WayOn<'a> {
    /// Direction from the robot, radians (left positive, 0 straight ahead).
    pub bearing_rad: f32,
    /// Labels seen in its view; a label seen more than once counts once.
    pub labels: Vec<&'a str>,
    /// Objects within `near_candidate_m` of it.
    pub clutter: usize,
    /// Length of the known path to it, metres (0 for a current candidate).
    pub path_m: f32,
    /// Free space seen beyond it, metres (0: not known).
    pub free_m: f32,
    /// Earlier visits of it (0 for a frontier, which is unvisited by definition).
    pub visits: u32,
}

/// Scores the ways on when the active subgoal's object is not in view. It owns every
/// weight of the score of a way on:
///
/// ```text
/// forward_weight * cos(bearing)           paths rarely double back
/// + label weights, each distinct label once  ten pictures are no better a sign than one
/// - clutter_weight * clutter
/// + free_weight * free_m                  into open space, not into a corner
/// - path_cost_per_m * path_m
/// - revisit_penalty * visits
/// ```
///
/// A label weighs [`TARGET_WEIGHT`] when it is the subgoal's object, `imagined_weight`
/// when it is one of the subgoal's imagined objects, and `lookahead_weight` when it is a
/// later subgoal's object, halved per subgoal further down the chain.
#[derive(Debug, Clone, PartialEq)]
pub struct ExploreScorer {
    forward_weight: f32,
    /// The active subgoal's object, normalised.
    target: String,
    /// The active subgoal's imagined objects, normalised.
    imagined: Vec<String>,
    imagined_weight: f32,
    /// The later subgoals' objects (normalised, each once, not the target) with their
    /// weights.
    ahead: Vec<(String, f32)>,
    clutter_weight: f32,
    free_weight: f32,
    path_cost_per_m: f32,
    revisit_penalty: f32,
}

impl ExploreScorer {
    /// The scorer for exploring on `active`, with the `later` subgoals of the chain after
    /// it, from `outset`.
    ///
    /// Two rules tie weights to the outset, because what the ways on are differs:
    /// - **Path cost only underway.** At the start every frontier is a candidate one hop
    ///   away, so a path cost would only rank them by edge length, against the long ones.
    ///   Once the robot has moved, frontiers lie at different depths of the map and the
    ///   walk to each is weighed (`frontier_cost_per_m`).
    /// - **Clutter only at the start.** The way on from the start is through free floor,
    ///   not into the furniture around the robot (`first_move_clutter`). Underway the
    ///   frontiers were seen from different places, so their object counts do not
    ///   compare.
    /// - **Free space only at the start.** With no way it came from, the robot heads for
    ///   open space (`free_weight`); underway, going on the way it faces says more, and
    ///   a frontier out of sight has no free space measured from here.
    ///
    /// None follows from the ways on alone (a frontier one hop away also pays its
    /// path once the robot has moved), so they are stated here, once.
    pub fn new(cfg: &NavigatorConfig, active: &Subgoal, later: &[Subgoal], outset: Outset) -> Self {
        let normalize = sfco_shared::labels::normalize;
        let target = normalize(&active.object);
        let imagined = active.imagined.nodes.iter().map(|n| normalize(n)).collect();
        let mut ahead: Vec<(String, f32)> = Vec::new();
        if cfg.lookahead_weight > 0.0 {
            let mut w = cfg.lookahead_weight;
            for sg in later {
                let l = normalize(&sg.object);
                if !l.is_empty() && l != target && !ahead.iter().any(|(x, _)| *x == l) {
                    ahead.push((l, w));
                }
                w *= 0.5;
            }
        }
        let (path_cost_per_m, clutter_weight, free_weight) = match outset {
            Outset::Start => (0.0, cfg.first_move_clutter, cfg.free_weight),
            Outset::Underway => (cfg.frontier_cost_per_m, 0.0, 0.0),
        };
        ExploreScorer {
            forward_weight: cfg.forward_weight,
            target,
            imagined,
            imagined_weight: cfg.imagined_weight,
            ahead,
            clutter_weight,
            free_weight,
            path_cost_per_m,
            revisit_penalty: cfg.revisit_penalty,
        }
    }

    /// The weight of one label seen in a way on's view.
    pub fn label_weight(&self, label: &str) -> f32 {
        if label == self.target {
            TARGET_WEIGHT
        } else if self.imagined.iter().any(|i| i == label) {
            self.imagined_weight
        } else {
            (self.ahead.iter())
                .find(|(l, _)| l == label)
                .map_or(0.0, |(_, w)| *w)
        }
    }

    /// Whether the clutter term counts (its weight is not 0).
    pub fn counts_clutter(&self) -> bool {
        self.clutter_weight != 0.0
    }

    /// Whether the free-space term counts (its weight is not 0).
    pub fn counts_free(&self) -> bool {
        self.free_weight != 0.0
    }

    /// The score of one way on (higher is better).
    pub fn score(&self, way: &WayOn<'_>) -> f32 {
        self.forward_weight * way.bearing_rad.cos()
            + each_label_once(way.labels.iter().copied(), |l| self.label_weight(l))
            - self.clutter_weight * way.clutter as f32
            + self.free_weight * way.free_m
            - self.path_cost_per_m * way.path_m
            - self.revisit_penalty * way.visits as f32
    }
}

/// The subgoal stage 2 selected, as the skill policies read it.
#[derive(Debug, Clone)]
struct Active {
    subgoal: Subgoal,
    /// Its object, normalised ("" for none).
    target: String,
    /// The skill acted on: with `stop_only_at_end`, a `stop` before the end of the chain
    /// acts as `approach`.
    skill: Skill,
}

/// What a skill policy (stage 3) decided for the active subgoal.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Action {
    /// Move to `candidates[index]`.
    Move(usize),
    /// The subgoal is done (reached, passed, turned, or nothing more to do): pop it and
    /// decide for the next one.
    Done,
    /// End the episode here, as the active `stop` plans.
    Stop,
    /// There is no candidate to move to.
    Stuck,
}

impl Action {
    fn move_to(index: Option<usize>) -> Self {
        index.map_or(Action::Stuck, Action::Move)
    }
}

/// Navigator state over one episode.
#[derive(Debug, Clone)]
pub struct Navigator {
    cfg: NavigatorConfig,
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
    pub fn new(cfg: NavigatorConfig) -> Self {
        // Parsed once per process, at an episode's start rather than in its first step.
        if cfg.first_move_model {
            crate::first_move::FirstMoveModel::active();
        }
        if cfg.pace_prior {
            crate::pacing::PacingPrior::active();
        }
        Navigator {
            cfg,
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
                Some(crate::pacing::PacingPrior::active().budget(n))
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
    /// [`crate::core::EpisodeCore::with_route_estimate`]), from the next plan on.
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
        let view = crate::first_move::ViewGeometry::of(&self.cfg);
        let ways = crate::first_move::features(cands, g, &self.chain, Some(policy), view);
        let model = crate::first_move::FirstMoveModel::active();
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

    // ---- Stage 2: subgoal selection ----

    /// The subgoal to act on, after giving up (popping) those that have used their move
    /// budget; `None` when the chain has run out.
    fn select_subgoal(&mut self, reached: &mut Vec<String>) -> Option<Active> {
        loop {
            let subgoal = self.chain.get(self.idx)?.clone();
            let last = self.idx + 1 == self.chain.len();
            // The final stop is where the episode ends on purpose: never given up.
            let final_stop = subgoal.skill == Skill::Stop && last;
            if self.moves_on_subgoal >= self.move_budget() && !final_stop {
                self.pop(reached);
                continue;
            }
            let skill = if subgoal.skill == Skill::Stop && self.cfg.stop_only_at_end && !last {
                Skill::Approach
            } else {
                subgoal.skill
            };
            let target = match skill {
                // A waypoint id, not a label.
                Skill::Return => subgoal.object.clone(),
                _ => sfco_shared::labels::normalize(&subgoal.object),
            };
            return Some(Active {
                target,
                skill,
                subgoal,
            });
        }
    }

    /// Moves the active subgoal may take before it is given up (see `pace_moves`,
    /// `pace_prior` and `pace_from_plan`).
    fn move_budget(&self) -> u32 {
        let cap = self.cfg.max_moves_per_subgoal;
        let hop = self.hop_m();
        let by_plan = self
            .route_m
            .filter(|_| self.cfg.pace_from_plan && hop > 0.0);
        let moves_left = match by_plan {
            Some(route) => ((route - self.travelled_m).max(0.0) / hop).ceil() as u32,
            None => match self.pace_budget {
                Some(budget) => budget.saturating_sub(self.steps),
                None => return cap,
            },
        };
        // Subgoals left before the final stop, the active one included.
        let before_stop = self.chain.len().saturating_sub(self.idx + 1).max(1) as u32;
        moves_left.div_ceil(before_stop).clamp(1, cap)
    }

    /// Metres per move for pacing: the mean of the moves made; before the first, the
    /// nearest candidate's distance.
    fn hop_m(&self) -> f32 {
        if self.steps > 0 {
            self.travelled_m / self.steps as f32
        } else {
            self.first_hop_m
        }
    }

    // ---- Stage 3: skill policies ----

    fn policy(&mut self, a: &Active, g: &PerceivedGraph, cands: &[Candidate]) -> Action {
        if self.stop_object_left_behind(a) {
            return Action::Stop;
        }
        let seen = (!a.target.is_empty())
            .then(|| g.nearest(&a.target))
            .flatten();
        match a.skill {
            Skill::StopHere => Action::Stop,
            Skill::Return => self.walk_back(&a.target, cands),
            Skill::Stop if self.cfg.memory => self.stop_with_memory(a, seen, g, cands),
            Skill::Stop => self.stop_in_view(a, seen, g, cands),
            Skill::Approach | Skill::Through => self.approach(a, seen, g, cands),
            Skill::TurnLeft | Skill::TurnRight | Skill::TurnAround => self.turn(a.skill, cands),
            Skill::Forward => self.forward(a, seen, g, cands),
            Skill::Up | Skill::Down => self.stairs(a, g, cands),
        }
    }

    /// `return`: the next hop of the shortest known path to the waypoint; done once
    /// there, or when the memory does not know a way (without memory it never does).
    fn walk_back(&self, waypoint: &str, cands: &[Candidate]) -> Action {
        if !self.cfg.memory || self.map.at_id() == Some(waypoint) {
            return Action::Done;
        }
        (self.map.hop_to(waypoint))
            .and_then(|id| cands.iter().position(|c| c.id == id))
            .map_or(Action::Done, Action::Move)
    }

    /// The rule for "turn right at the sofa and wait", "walk past the table and stop":
    /// when the subgoal before the active `stop` turned or went on from the stop's own
    /// object, that object was left behind on purpose, so the robot stops where it is
    /// rather than walking back to it.
    fn stop_object_left_behind(&self, a: &Active) -> bool {
        a.skill == Skill::Stop
            && self.idx > 0
            && self.chain.get(self.idx - 1).is_some_and(|p| {
                p.object == a.subgoal.object
                    && matches!(
                        p.skill,
                        Skill::TurnLeft | Skill::TurnRight | Skill::TurnAround | Skill::Forward
                    )
            })
    }

    /// Whether a `stop` whose object is not in view still searches for it.
    fn searching(&self, a: &Active) -> bool {
        !a.target.is_empty() && self.moves_on_subgoal < self.cfg.search_moves
    }

    /// `stop` with `memory`: with `stop_walks_on`, to the known waypoint nearest to the
    /// goal object, seen now or remembered, until none is `stop_closer_m` nearer;
    /// without, towards it while it is in view beyond `reach_m`.
    fn stop_with_memory(
        &mut self,
        a: &Active,
        seen: Option<&PerceivedObject>,
        g: &PerceivedGraph,
        cands: &[Candidate],
    ) -> Action {
        let goal_at = match seen {
            Some(o) => Some(self.map.to_odom(o.position_m)),
            None if !a.target.is_empty() => {
                self.map.nearest_object(&a.target).map(|m| m.position_m)
            }
            None => None,
        };
        let next = match goal_at {
            // In view beyond reach: go to it; within reach, or only remembered: here.
            Some(_) if !self.cfg.stop_walks_on => seen
                .filter(|o| o.dist_m > self.cfg.reach_m)
                .and_then(|o| self.towards(o.position_m, cands)),
            Some(p) => (self.map)
                .hop_towards(p, self.cfg.stop_closer_m)
                .and_then(|id| cands.iter().position(|c| c.id == id)),
            None if self.searching(a) => self.explore(a, g, cands),
            None => None,
        };
        next.map_or(Action::Stop, Action::Move)
    }

    /// `stop` without memory: towards the goal object while it is in view beyond
    /// `reach_m`, then to an unvisited candidate `stop_closer_m` nearer to it, if any.
    fn stop_in_view(
        &mut self,
        a: &Active,
        seen: Option<&PerceivedObject>,
        g: &PerceivedGraph,
        cands: &[Candidate],
    ) -> Action {
        match seen {
            Some(o) if o.dist_m > self.cfg.reach_m => {
                Action::move_to(self.towards(o.position_m, cands))
            }
            None if self.searching(a) => Action::move_to(self.explore(a, g, cands)),
            _ => seen
                .and_then(|o| self.closer(o.position_m, cands))
                .map_or(Action::Stop, Action::Move),
        }
    }

    /// `approach` / `through`: towards the object in view; within `reach_m` it is
    /// reached, and `through` takes one more step past it first.
    fn approach(
        &mut self,
        a: &Active,
        seen: Option<&PerceivedObject>,
        g: &PerceivedGraph,
        cands: &[Candidate],
    ) -> Action {
        match seen {
            Some(o) if o.dist_m <= self.cfg.reach_m => {
                if a.skill == Skill::Through && !self.passing {
                    self.passing = true;
                    Action::move_to(self.beyond(o.position_m, cands))
                } else {
                    Action::Done
                }
            }
            Some(o) => Action::move_to(self.towards(o.position_m, cands)),
            None if self.passing => Action::Done,
            None => Action::move_to(self.explore(a, g, cands)),
        }
    }

    /// `turn_left` / `turn_right` / `turn_around`: one move to the side named, then done.
    fn turn(&self, skill: Skill, cands: &[Candidate]) -> Action {
        if self.moves_on_subgoal > 0 {
            return Action::Done;
        }
        Action::move_to(match skill {
            Skill::TurnLeft => self.best(cands, |c| -(wrap_angle(c.bearing_rad - FRAC_PI_2)).abs()),
            Skill::TurnRight => {
                self.best(cands, |c| -(wrap_angle(c.bearing_rad + FRAC_PI_2)).abs())
            }
            // turn_around
            _ => self.best(cands, |c| c.bearing_rad.abs()),
        })
    }

    /// `forward`: towards the object while it is in view beyond `reach_m`, otherwise
    /// straight on; done after a move once the object is out of view.
    ///
    /// "Straight on" is the way the robot last moved. Before its first move there is none:
    /// the start heading is where the robot happens to face, not a direction of travel, so
    /// the first move explores as any other subgoal does (open space, the landmarks in
    /// view, the way it faces as one term among them). The turns keep the start heading:
    /// a side named relative to it is all they say.
    fn forward(
        &mut self,
        a: &Active,
        seen: Option<&PerceivedObject>,
        g: &PerceivedGraph,
        cands: &[Candidate],
    ) -> Action {
        match seen {
            Some(o) if o.dist_m > self.cfg.reach_m => {
                Action::move_to(self.towards(o.position_m, cands))
            }
            None if self.moves_on_subgoal > 0 => Action::Done,
            _ if self.steps == 0 => Action::move_to(self.explore(a, g, cands)),
            _ => Action::move_to(self.best(cands, |c| -c.bearing_rad.abs())),
        }
    }

    /// `up` / `down`: the steepest candidate that way while there is one; explore for
    /// stairs before the first move, done after.
    fn stairs(&mut self, a: &Active, g: &PerceivedGraph, cands: &[Candidate]) -> Action {
        let sign = if a.skill == Skill::Up { 1.0 } else { -1.0 };
        let thr = self.cfg.stairs_elevation_rad;
        let stairs: Vec<usize> = (0..cands.len())
            .filter(|&i| sign * cands[i].elevation_rad > thr)
            .collect();
        if !stairs.is_empty() {
            Action::move_to(self.best_of(&stairs, cands, |c| sign * c.elevation_rad))
        } else if self.moves_on_subgoal > 0 {
            Action::Done
        } else {
            Action::move_to(self.explore(a, g, cands))
        }
    }

    fn goal_in_reach(&self, g: &PerceivedGraph) -> bool {
        g.nearest(&self.goal)
            .is_some_and(|o| o.dist_m <= self.cfg.reach_m)
    }

    fn visit_count(&self, id: &str) -> u32 {
        self.visits.get(id).copied().unwrap_or(0)
    }

    /// The candidate maximising `score - revisit_penalty * visits`; ties by id.
    fn best(&self, cands: &[Candidate], score: impl Fn(&Candidate) -> f32) -> Option<usize> {
        let all: Vec<usize> = (0..cands.len()).collect();
        self.best_of(&all, cands, score)
    }

    fn best_of(
        &self,
        among: &[usize],
        cands: &[Candidate],
        score: impl Fn(&Candidate) -> f32,
    ) -> Option<usize> {
        let scored = among.iter().map(|&i| {
            let c = &cands[i];
            let visits = self.visit_count(&c.id) as f32;
            (score(c) - self.cfg.revisit_penalty * visits, i)
        });
        best_candidate(scored, cands)
    }

    /// The candidate nearest to a point of the agent frame.
    fn towards(&self, p: [f32; 3], cands: &[Candidate]) -> Option<usize> {
        self.best(cands, |c| -planar(c.position_m, p))
    }

    /// The candidate that continues past a point: far from the agent along the point's
    /// direction.
    fn beyond(&self, p: [f32; 3], cands: &[Candidate]) -> Option<usize> {
        let bearing = p[1].atan2(p[0]);
        self.best(cands, |c| -wrap_angle(c.bearing_rad - bearing).abs())
    }

    /// A candidate not visited yet that is `stop_closer_m` nearer to `p` than the agent.
    fn closer(&self, p: [f32; 3], cands: &[Candidate]) -> Option<usize> {
        let gain = self.cfg.stop_closer_m;
        if gain <= 0.0 {
            return None;
        }
        let here = planar([0.0; 3], p);
        (0..cands.len())
            .filter(|&i| self.visit_count(&cands[i].id) == 0)
            .filter(|&i| planar(cands[i].position_m, p) < here - gain)
            .min_by(|&a, &b| {
                planar(cands[a].position_m, p)
                    .total_cmp(&planar(cands[b].position_m, p))
                    .then_with(|| cands[a].id.cmp(&cands[b].id))
            })
    }

    // ---- Stage 4: exploration ----

    /// The candidate to move to when exploring on the active subgoal: towards the best
    /// frontier of the map with `memory` (when one is reachable through a current
    /// candidate), otherwise the best current candidate. Leaves the scores in
    /// `self.scores`.
    fn explore(&mut self, a: &Active, g: &PerceivedGraph, cands: &[Candidate]) -> Option<usize> {
        let later = self.chain.get(self.idx + 1..).unwrap_or_default();
        let scorer = ExploreScorer::new(&self.cfg, &a.subgoal, later, Outset::after(self.steps));
        if self.cfg.memory {
            if let Some(i) = self.explore_frontiers(&scorer, cands) {
                return Some(i);
            }
        }
        self.explore_candidates(&scorer, g, cands)
    }

    /// The candidate of the first hop towards the best frontier, if it is a current
    /// candidate. A frontier's view is the remembered objects within
    /// `frontier_radius_m` of it; its clutter, those within `near_candidate_m`.
    fn explore_frontiers(&mut self, scorer: &ExploreScorer, cands: &[Candidate]) -> Option<usize> {
        let frontiers = self.map.frontiers();
        let objects = self.map.objects();
        // Only objects whose label weighs something can change a frontier's score.
        let relevant: Vec<&MapObject> = (objects.iter())
            .filter(|o| scorer.label_weight(&o.label) != 0.0)
            .collect();
        let (r, near) = (self.cfg.frontier_radius_m, self.cfg.near_candidate_m);
        let scored: Vec<(f32, &Frontier)> = (frontiers.iter())
            .map(|f| {
                let way = WayOn {
                    bearing_rad: f.local_m[1].atan2(f.local_m[0]),
                    labels: (relevant.iter())
                        .filter(|o| planar(o.position_m, f.position_m) <= r)
                        .map(|o| o.label.as_str())
                        .collect(),
                    clutter: if scorer.counts_clutter() {
                        (objects.iter())
                            .filter(|o| planar(o.position_m, f.position_m) <= near)
                            .count()
                    } else {
                        0
                    },
                    path_m: f.path_m,
                    // Measured from here only for a frontier that is a current candidate.
                    free_m: if scorer.counts_free() {
                        (cands.iter())
                            .find(|c| c.id == f.id)
                            .map_or(0.0, |c| c.free_m)
                    } else {
                        0.0
                    },
                    visits: self.visit_count(&f.id),
                };
                (scorer.score(&way), f)
            })
            .collect();
        if self.keep_scores {
            self.scores = (scored.iter()).map(|(s, f)| (f.id.clone(), *s)).collect();
            let mut by_hop: std::collections::BTreeMap<&str, f32> =
                std::collections::BTreeMap::new();
            for (s, f) in &scored {
                let e = by_hop.entry(f.first_hop.as_str()).or_insert(*s);
                *e = e.max(*s);
            }
            self.candidate_scores = by_hop
                .into_iter()
                .map(|(id, s)| (id.to_owned(), s))
                .collect();
        }
        let best = best_frontier(scored.into_iter())?;
        cands.iter().position(|c| c.id == best.first_hop)
    }

    /// The best current candidate. A candidate's view is the perceived objects in it
    /// (see `in_view`) and its own view labels; its clutter, the perceived
    /// objects within `near_candidate_m` of it.
    fn explore_candidates(
        &mut self,
        scorer: &ExploreScorer,
        g: &PerceivedGraph,
        cands: &[Candidate],
    ) -> Option<usize> {
        let near = self.cfg.near_candidate_m;
        let scored: Vec<(f32, usize)> = (cands.iter().enumerate())
            .map(|(i, c)| {
                let way = WayOn {
                    bearing_rad: c.bearing_rad,
                    labels: (g.objects.iter())
                        .filter(|o| self.in_view(o, c))
                        .map(|o| o.label.as_str())
                        .chain(c.view_labels.iter().map(String::as_str))
                        .collect(),
                    clutter: if scorer.counts_clutter() {
                        (g.objects.iter())
                            .filter(|o| planar(o.position_m, c.position_m) <= near)
                            .count()
                    } else {
                        0
                    },
                    path_m: 0.0,
                    free_m: c.free_m,
                    visits: self.visit_count(&c.id),
                };
                (scorer.score(&way), i)
            })
            .collect();
        if self.keep_scores {
            self.scores = (scored.iter())
                .map(|(s, i)| (cands[*i].id.clone(), *s))
                .collect();
            self.candidate_scores = self.scores.clone();
        }
        best_candidate(scored.into_iter(), cands)
    }

    /// Whether a perceived object lies in a candidate's view: within
    /// `view_half_angle_rad` of its bearing, or within `near_candidate_m` of it.
    fn in_view(&self, o: &PerceivedObject, c: &Candidate) -> bool {
        wrap_angle(o.bearing_rad - c.bearing_rad).abs() <= self.cfg.view_half_angle_rad
            || planar(o.position_m, c.position_m) <= self.cfg.near_candidate_m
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

/// The candidate index of the highest finite score; ties to the smaller candidate id.
fn best_candidate(
    scored: impl Iterator<Item = (f32, usize)>,
    cands: &[Candidate],
) -> Option<usize> {
    scored
        .filter(|(s, _)| s.is_finite())
        .max_by(|(sa, ia), (sb, ib)| {
            sa.total_cmp(sb)
                .then_with(|| cands[*ib].id.cmp(&cands[*ia].id))
        })
        .map(|(_, i)| i)
}

/// The frontier of the highest finite score; ties to the smaller id.
fn best_frontier<'f>(scored: impl Iterator<Item = (f32, &'f Frontier)>) -> Option<&'f Frontier> {
    let mut best: Option<(f32, &Frontier)> = None;
    for (s, f) in scored.filter(|(s, _)| s.is_finite()) {
        let better = match best {
            None => true,
            Some((bs, bf)) => s > bs || (s == bs && f.id < bf.id),
        };
        if better {
            best = Some((s, f));
        }
    }
    best.map(|(_, f)| f)
}

/// The summed weight of the distinct labels: ten pictures are no better a sign than one.
fn each_label_once<'a>(labels: impl Iterator<Item = &'a str>, weight: impl Fn(&str) -> f32) -> f32 {
    let mut labels: Vec<&'a str> = labels.collect();
    labels.sort_unstable();
    labels.dedup();
    labels.into_iter().map(weight).sum()
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use sfco_shared::graph::PerceivedObject;
    use sfco_shared::msg::{ImaginedGraph, Usage};

    /// The route defaults without what is learned (the first-move model, the pacing
    /// prior), so the policy tests do not move with a refit; the learned parts have
    /// tests of their own.
    fn policy_cfg() -> NavigatorConfig {
        NavigatorConfig {
            first_move_model: false,
            pace_moves: 7,
            ..NavigatorConfig::default()
        }
    }

    pub(crate) fn cand(id: &str, bearing: f32, dist: f32, elev: f32) -> Candidate {
        Candidate {
            id: id.into(),
            position_m: [
                dist * bearing.cos(),
                dist * bearing.sin(),
                dist * elev.sin(),
            ],
            dist_m: dist,
            bearing_rad: bearing,
            elevation_rad: elev,
            view_labels: vec![],
            free_m: 0.0,
            scene: None,
        }
    }

    pub(crate) fn obj(label: &str, bearing: f32, dist: f32) -> PerceivedObject {
        PerceivedObject {
            label: label.into(),
            score: 1.0,
            position_m: [dist * bearing.cos(), dist * bearing.sin(), 0.0],
            dist_m: dist,
            bearing_rad: bearing,
            elevation_rad: 0.0,
            last_seen: 0,
        }
    }

    fn plan(chain: &[(&str, Skill, &[&str])]) -> Plan {
        Plan {
            route_m: None,
            goal: chain.last().map(|c| c.0).unwrap_or("").into(),
            reasoning: String::new(),
            chain: chain
                .iter()
                .map(|(o, s, im)| Subgoal {
                    object: (*o).into(),
                    skill: *s,
                    imagined: ImaginedGraph {
                        nodes: im.iter().map(|x| (*x).into()).collect(),
                        edges: vec![],
                    },
                })
                .collect(),
            usage: Usage::default(),
            planner: "test".into(),
        }
    }

    fn graph(objects: Vec<PerceivedObject>) -> PerceivedGraph {
        PerceivedGraph { step: 0, objects }
    }

    /// At `a` the robot sees `seen` and has one way on, to `b` 2 m ahead; at `b` it sees
    /// nothing, with `a` behind and `ahead_id` `ahead_m` ahead. Returns both steps.
    fn see_then_lose(
        nav: &mut Navigator,
        seen: PerceivedObject,
        ahead_id: &str,
        ahead_m: f32,
    ) -> (Step, Step) {
        let first = nav.decide("a", &graph(vec![seen]), &[cand("b", 0.0, 2.0, 0.0)]);
        let second = nav.decide(
            "b",
            &graph(vec![]),
            &[
                cand("a", std::f32::consts::PI, 2.0, 0.0),
                cand(ahead_id, 0.0, ahead_m, 0.0),
            ],
        );
        (first, second)
    }

    #[test]
    fn approaches_a_seen_object_then_stops_when_reached() {
        let mut nav = Navigator::new(policy_cfg());
        nav.set_plan(&plan(&[
            ("sofa", Skill::Approach, &[]),
            ("sofa", Skill::Stop, &[]),
        ]));
        let cands = [cand("left", 1.5, 2.0, 0.0), cand("ahead", 0.0, 2.0, 0.0)];
        let far = graph(vec![obj("sofa", 0.1, 6.0)]);
        let s = nav.decide("a", &far, &cands);
        assert_eq!(s.decision, Decision::Move { index: 1 });
        assert!(s.reached.is_empty());
        let near = graph(vec![obj("sofa", 0.1, 1.0)]);
        let s = nav.decide("b", &near, &cands);
        assert_eq!(s.decision, Decision::Stop(StopReason::Planned));
        assert_eq!(s.reached, ["sofa", "sofa"]);
    }

    #[test]
    fn turning_around_takes_the_candidate_behind_then_goes_on() {
        let mut nav = Navigator::new(policy_cfg());
        nav.set_plan(&plan(&[
            ("sofa", Skill::TurnAround, &[]),
            ("sofa", Skill::Stop, &[]),
        ]));
        let cands = [
            cand("left", 1.4, 2.0, 0.0),
            cand("behind", -3.0, 2.0, 0.0),
            cand("ahead", 0.0, 2.0, 0.0),
        ];
        let s = nav.decide("a", &graph(vec![]), &cands);
        assert_eq!(s.decision, Decision::Move { index: 1 });
        // Turned: the next subgoal is active.
        let s = nav.decide("b", &graph(vec![obj("sofa", 0.0, 1.0)]), &cands);
        assert_eq!(s.decision, Decision::Stop(StopReason::Planned));
        assert_eq!(s.reached.first().map(String::as_str), Some("sofa"));
    }

    #[test]
    fn returns_over_the_map_to_a_known_waypoint_then_goes_on() {
        let mut nav = Navigator::new(policy_cfg());
        // a -> b -> c, walking straight on towards a sofa far ahead.
        nav.set_plan(&plan(&[
            ("sofa", Skill::Approach, &[]),
            ("bed", Skill::Stop, &[]),
        ]));
        let sofa = |d: f32| graph(vec![obj("sofa", 0.0, d)]);
        let s = nav.decide("a", &sofa(20.0), &[cand("b", 0.0, 2.0, 0.0)]);
        assert_eq!(s.decision, Decision::Move { index: 0 });
        let back_to_a = cand("a", std::f32::consts::PI, 2.0, 0.0);
        let s = nav.decide(
            "b",
            &sofa(18.0),
            &[back_to_a.clone(), cand("c", 0.0, 2.0, 0.0)],
        );
        assert_eq!(s.decision, Decision::Move { index: 1 });
        // At c the planner sends it back to a, then on to the bed.
        nav.set_plan(&plan(&[
            ("a", Skill::Return, &[]),
            ("bed", Skill::Stop, &[]),
        ]));
        let at_c = [
            cand("b", std::f32::consts::PI, 2.0, 0.0),
            cand("d", 0.0, 2.0, 0.0),
        ];
        let s = nav.decide("c", &graph(vec![]), &at_c);
        assert_eq!(
            s.decision,
            Decision::Move { index: 0 },
            "the way back is through b"
        );
        let s = nav.decide("b", &graph(vec![]), &[back_to_a, cand("c", 0.0, 2.0, 0.0)]);
        assert_eq!(s.decision, Decision::Move { index: 0 }, "then a");
        // At a the return is done (no landmark reached), and the bed is next.
        let s = nav.decide(
            "a",
            &graph(vec![obj("bed", 0.0, 1.0)]),
            &[cand("b", 0.0, 2.0, 0.0)],
        );
        assert_eq!(s.decision, Decision::Stop(StopReason::Planned));
        assert_eq!(s.reached, ["bed"], "the waypoint is not a landmark reached");
        // A waypoint the memory does not know is skipped.
        let mut nav = Navigator::new(policy_cfg());
        nav.set_plan(&plan(&[
            ("nowhere", Skill::Return, &[]),
            ("", Skill::StopHere, &[]),
        ]));
        let s = nav.decide("a", &graph(vec![]), &[cand("b", 0.0, 2.0, 0.0)]);
        assert_eq!(s.decision, Decision::Stop(StopReason::Planned));
        assert!(s.reached.is_empty());
    }

    #[test]
    fn stop_here_stops_at_once() {
        let mut nav = Navigator::new(policy_cfg());
        nav.set_plan(&plan(&[("here", Skill::StopHere, &[])]));
        let s = nav.decide(
            "a",
            &graph(vec![obj("sofa", 0.0, 6.0)]),
            &[cand("b", 0.0, 2.0, 0.0)],
        );
        assert_eq!(s.decision, Decision::Stop(StopReason::Planned));
    }

    #[test]
    fn turns_to_the_named_side() {
        let mut nav = Navigator::new(policy_cfg());
        nav.set_plan(&plan(&[
            ("", Skill::TurnRight, &[]),
            ("bed", Skill::Stop, &[]),
        ]));
        let cands = [
            cand("left", 1.4, 2.0, 0.0),
            cand("ahead", 0.0, 2.0, 0.0),
            cand("right", -1.6, 2.0, 0.0),
        ];
        let s = nav.decide("a", &graph(vec![]), &cands);
        assert_eq!(s.decision, Decision::Move { index: 2 });
    }

    #[test]
    fn climbs_stairs_while_there_are_any() {
        let mut nav = Navigator::new(policy_cfg());
        nav.set_plan(&plan(&[
            ("stairs", Skill::Up, &[]),
            ("bed", Skill::Stop, &[]),
        ]));
        let up = [cand("flat", 0.0, 2.0, 0.0), cand("up", 2.0, 2.0, 0.5)];
        assert_eq!(
            nav.decide("a", &graph(vec![]), &up).decision,
            Decision::Move { index: 1 }
        );
        let flat = [cand("flat", 0.0, 2.0, 0.0), cand("down", 2.0, 2.0, -0.5)];
        // No more stairs up: the subgoal pops and the stop subgoal ends the episode.
        let s = nav.decide("b", &graph(vec![]), &flat);
        assert_eq!(s.decision, Decision::Stop(StopReason::Planned));
        assert_eq!(s.reached, ["stairs", "bed"]);
    }

    #[test]
    fn on_a_route_the_final_stop_goes_to_its_object_in_view_but_not_back_to_one_remembered() {
        let stop_at_sink = plan(&[("sink", Skill::Stop, &[])]);
        for walks_on in [false, true] {
            let mut nav = Navigator::new(NavigatorConfig {
                stop_walks_on: walks_on,
                ..policy_cfg()
            });
            nav.set_plan(&stop_at_sink);
            // The sink 4 m ahead, beyond reach: move to b, 2 m ahead, in either case. At
            // b the sink is hidden; d (1.5 m ahead) is 0.5 m from where it was seen.
            let (s0, s) = see_then_lose(&mut nav, obj("sink", 0.0, 4.0), "d", 1.5);
            assert_eq!(s0.decision, Decision::Move { index: 0 });
            // Remembered only: the route's stop stops here; walking on goes to d.
            let expected = if walks_on {
                Decision::Move { index: 1 }
            } else {
                Decision::Stop(StopReason::Planned)
            };
            assert_eq!(s.decision, expected, "walks_on {walks_on}");
        }
        // In view within reach: the route's stop stops, though a waypoint is nearer.
        let mut nav = Navigator::new(policy_cfg());
        nav.set_plan(&stop_at_sink);
        let near = [cand("b", 0.0, 2.0, 0.0)];
        let s = nav.decide("a", &graph(vec![obj("sink", 0.0, 2.5)]), &near);
        assert_eq!(s.decision, Decision::Stop(StopReason::Planned));
    }

    #[test]
    fn with_memory_the_final_stop_goes_on_to_a_goal_out_of_view() {
        let stop_at_sink = plan(&[("sink", Skill::Stop, &[])]);
        for memory in [true, false] {
            let mut nav = Navigator::new(NavigatorConfig {
                memory,
                stop_walks_on: true,
                ..policy_cfg()
            });
            nav.set_plan(&stop_at_sink);
            // The sink 4 m ahead: move to b, 2 m ahead. At b the sink is hidden; d
            // (1.5 m ahead) is 0.5 m from where it was seen.
            let (s0, s) = see_then_lose(&mut nav, obj("sink", 0.0, 4.0), "d", 1.5);
            assert_eq!(s0.decision, Decision::Move { index: 0 });
            if memory {
                assert_eq!(s.decision, Decision::Move { index: 1 });
                let s = nav.decide(
                    "d",
                    &graph(vec![]),
                    &[cand("b", std::f32::consts::PI, 1.5, 0.0)],
                );
                assert_eq!(s.decision, Decision::Stop(StopReason::Planned));
            } else {
                assert_eq!(s.decision, Decision::Stop(StopReason::Planned));
            }
        }
    }

    #[test]
    fn the_first_move_pays_no_path_cost_later_moves_do() {
        let mut nav = Navigator::new(policy_cfg());
        nav.set_plan(&plan(&[
            ("sofa", Skill::Approach, &[]),
            ("sofa", Skill::Stop, &[]),
        ]));
        // Straight ahead 3 m, or 0.3 rad off at 1 m: with a path cost of 0.5 per metre
        // the near one would win (0.955 - 0.5 > 1 - 1.5).
        let two = |a: &str, b: &str| [cand(a, 0.0, 3.0, 0.0), cand(b, 0.3, 1.0, 0.0)];
        let s = nav.decide("a", &graph(vec![]), &two("far", "near"));
        assert_eq!(s.decision, Decision::Move { index: 0 });
        let s = nav.decide("far", &graph(vec![]), &two("far2", "near2"));
        assert_eq!(s.decision, Decision::Move { index: 1 });
    }

    #[test]
    fn a_final_stop_after_turning_from_its_object_does_not_walk_back() {
        let mut nav = Navigator::new(policy_cfg());
        nav.set_plan(&plan(&[
            ("sofa", Skill::TurnRight, &[]),
            ("sofa", Skill::Stop, &[]),
        ]));
        // The sofa 2 m behind-left; turn right: the candidate on the right.
        let sofa = || graph(vec![obj("sofa", 2.5, 2.0)]);
        let s = nav.decide(
            "a",
            &sofa(),
            &[cand("l", 2.0, 2.0, 0.0), cand("r", -FRAC_PI_2, 2.0, 0.0)],
        );
        assert_eq!(s.decision, Decision::Move { index: 1 });
        // Wait here: not back towards the sofa.
        let s = nav.decide("r", &sofa(), &[cand("a", FRAC_PI_2, 2.0, 0.0)]);
        assert_eq!(s.decision, Decision::Stop(StopReason::Planned));
        // Without the turn, the stop goes on to the sofa.
        let mut nav = Navigator::new(policy_cfg());
        nav.set_plan(&plan(&[("sofa", Skill::Stop, &[])]));
        let s = nav.decide(
            "r",
            &graph(vec![obj("sofa", 0.0, 4.0)]),
            &[cand("a", 0.0, 2.0, 0.0)],
        );
        assert_eq!(s.decision, Decision::Move { index: 0 });
    }

    #[test]
    fn forward_at_the_start_explores_and_underway_goes_straight_on() {
        // "Walk forward, then turn left and stop at the bed."
        let chain: &[(&str, Skill, &[&str])] = &[
            ("", Skill::Forward, &[]),
            ("", Skill::TurnLeft, &[]),
            ("bed", Skill::Stop, &[]),
        ];
        let mut wall = cand("wall", 0.0, 2.0, 0.0);
        wall.free_m = 3.0;
        let mut corridor = cand("corridor", 1.5, 2.0, 0.0);
        corridor.free_m = 9.0;
        // At the start the way it faces is one term of the exploring score: the 9 m of
        // open space to the left win over the wall 3 m ahead.
        let mut nav = Navigator::new(policy_cfg());
        nav.set_plan(&plan(chain));
        let s = nav.decide("a", &graph(vec![]), &[wall.clone(), corridor.clone()]);
        assert_eq!(s.decision, Decision::Move { index: 1 });
        // Underway (after a first move for another subgoal) forward is straight on.
        let mut nav = Navigator::new(policy_cfg());
        nav.set_plan(&plan(&[
            ("", Skill::TurnRight, &[]),
            chain[0],
            chain[1],
            chain[2],
        ]));
        let right = cand("r", -1.6, 2.0, 0.0);
        let s = nav.decide("a", &graph(vec![]), &[right]);
        assert_eq!(s.decision, Decision::Move { index: 0 });
        let (mut ahead, mut side) = (wall, corridor);
        (ahead.id, side.id) = ("b".into(), "c".into());
        let s = nav.decide("r", &graph(vec![]), &[side, ahead]);
        assert_eq!(s.decision, Decision::Move { index: 1 });
    }

    #[test]
    fn the_first_exploring_move_heads_for_open_space_and_later_ones_keep_on() {
        for memory in [true, false] {
            let cfg = NavigatorConfig {
                memory,
                ..policy_cfg()
            };
            let mut nav = to_the_sofa(cfg.clone());
            // Straight ahead towards a wall 3 m off, or 1.5 rad left down a 9 m corridor.
            let mut wall = cand("wall", 0.0, 2.0, 0.0);
            wall.free_m = 3.0;
            let mut corridor = cand("corridor", 1.5, 2.0, 0.0);
            corridor.free_m = 9.0;
            let s = nav.decide("a", &graph(vec![]), &[wall.clone(), corridor.clone()]);
            assert_eq!(s.decision, Decision::Move { index: 1 }, "memory {memory}");
            // Underway the robot keeps the way it faces, whatever the free space.
            let (mut ahead, mut side) = (wall.clone(), corridor.clone());
            (ahead.id, side.id) = ("b".into(), "c".into());
            let s = nav.decide("corridor", &graph(vec![]), &[ahead, side]);
            assert_eq!(s.decision, Decision::Move { index: 0 }, "memory {memory}");
            // Without free space measured the first move is the straight one.
            let mut nav = to_the_sofa(cfg);
            (wall.free_m, corridor.free_m) = (0.0, 0.0);
            let s = nav.decide("a", &graph(vec![]), &[wall, corridor]);
            assert_eq!(s.decision, Decision::Move { index: 0 }, "memory {memory}");
        }
    }

    #[test]
    fn the_learned_first_move_overrules_the_policy_at_the_start_only() {
        use crate::first_move::{features, FirstMoveModel};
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
        let mut off = Navigator::new(policy_cfg());
        off.set_plan(&plan(chain));
        let mut learned = Navigator::new(on);
        learned.set_plan(&plan(chain));
        let start = ways(0);
        let Decision::Move { index: policy } = off.decide("a", &g, &start).decision else {
            panic!("the policy moves at the start");
        };
        // The first move is the model's choice over the start's features, the policy's
        // own choice among them.
        let expected = FirstMoveModel::embedded()
            .choose(&features(
                &start,
                &g,
                &learned.chain,
                Some(policy),
                crate::first_move::ViewGeometry::of(&learned.cfg),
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
        let mut plain = Navigator::new(policy_cfg());
        plain.set_plan(&plan(chain));
        let led: Vec<Candidate> = start.iter().filter(|c| c.id == at).cloned().collect();
        plain.decide("a", &g, &led);
        let next = ways(1);
        let a = learned.decide(&at, &g, &next).decision;
        assert_eq!(a, plain.decide(&at, &g, &next).decision);
    }

    /// A navigator on "approach the sofa, stop at it".
    fn to_the_sofa(cfg: NavigatorConfig) -> Navigator {
        let mut nav = Navigator::new(cfg);
        nav.set_plan(&plan(&[
            ("sofa", Skill::Approach, &[]),
            ("sofa", Skill::Stop, &[]),
        ]));
        nav
    }

    #[test]
    fn the_first_exploring_move_avoids_clutter() {
        for memory in [true, false] {
            let mut nav = to_the_sofa(NavigatorConfig {
                memory,
                ..policy_cfg()
            });
            // Straight ahead among a table and two chairs, or 1 rad off on free floor.
            let cluttered = graph(vec![
                obj("table", 0.1, 2.2),
                obj("chair", -0.2, 2.0),
                obj("chair", 0.3, 1.8),
            ]);
            let cands = [cand("busy", 0.0, 2.0, 0.0), cand("free", -1.0, 2.0, 0.0)];
            let s = nav.decide("a", &cluttered, &cands);
            assert_eq!(s.decision, Decision::Move { index: 1 }, "memory {memory}");
            // Without the penalty the straighter one wins.
            let mut nav = to_the_sofa(NavigatorConfig {
                memory,
                first_move_clutter: 0.0,
                ..policy_cfg()
            });
            let s = nav.decide("a", &cluttered, &cands);
            assert_eq!(s.decision, Decision::Move { index: 0 }, "memory {memory}");
        }
    }

    #[test]
    fn an_earlier_landmark_out_of_view_is_not_walked_back_to() {
        let mut nav = Navigator::new(policy_cfg());
        nav.set_plan(&plan(&[
            ("sofa", Skill::Approach, &[]),
            ("bed", Skill::Approach, &[]),
            ("bed", Skill::Stop, &[]),
        ]));
        // The sofa 4 m off to the left, one way on: move. At b the sofa is out of view,
        // and a is nearer to where it was: go on ahead anyway, not back to a.
        let (s0, s) = see_then_lose(&mut nav, obj("sofa", 1.6, 4.0), "c", 2.0);
        assert_eq!(s0.decision, Decision::Move { index: 0 });
        assert_eq!(s.decision, Decision::Move { index: 1 });
    }

    #[test]
    fn pacing_spreads_the_moves_over_the_chain() {
        // Five unseen landmarks then the stop, on a straight corridor.
        let chain: Vec<(&str, Skill, &[&str])> = vec![
            ("sofa", Skill::Approach, &[]),
            ("bed", Skill::Approach, &[]),
            ("sink", Skill::Approach, &[]),
            ("desk", Skill::Approach, &[]),
            ("lamp", Skill::Approach, &[]),
            ("tv", Skill::Stop, &[]),
        ];
        // The decide call at which the first subgoal is given up.
        let first_given_up = |pace_moves: u32| {
            let mut nav = Navigator::new(NavigatorConfig {
                pace_moves,
                pace_prior: false,
                ..policy_cfg()
            });
            nav.set_plan(&plan(&chain));
            (0..8)
                .find(|&k| {
                    let at = format!("w{k}");
                    let next = format!("w{}", k + 1);
                    let s = nav.decide(&at, &graph(vec![]), &[cand(&next, 0.0, 2.0, 0.0)]);
                    s.reached.first().is_some_and(|r| r == "sofa")
                })
                .expect("the first subgoal is given up")
        };
        // ceil(7 / 5) = 2 moves, against max_moves_per_subgoal (4) without pacing.
        assert_eq!(first_given_up(7), 2);
        assert_eq!(first_given_up(0), 4);
    }

    #[test]
    fn the_learned_budget_is_the_first_plans_and_holds_for_the_episode() {
        use crate::pacing::{subgoals_before_stop, PacingPrior};
        let prior = PacingPrior::embedded();
        let long = [
            ("sofa", Skill::Approach, &[][..]),
            ("desk", Skill::Approach, &[]),
            ("lamp", Skill::Approach, &[]),
            ("tv", Skill::Stop, &[]),
        ];
        let cfg = NavigatorConfig {
            pace_moves: 0,
            pace_prior: true,
            ..policy_cfg()
        };
        let mut nav = Navigator::new(cfg.clone());
        assert_eq!(nav.pace_budget(), None);
        nav.set_plan(&plan(&long));
        let budget = prior.budget(subgoals_before_stop(long.len()));
        assert_eq!(nav.pace_budget(), Some(budget));
        // A re-plan with a shorter chain keeps the route's budget.
        nav.set_plan(&plan(&long[2..]));
        assert_eq!(nav.pace_budget(), Some(budget));
        // A fixed budget wins over the prior; neither: not paced by moves.
        let mut fixed = Navigator::new(NavigatorConfig {
            pace_moves: 5,
            ..cfg.clone()
        });
        fixed.set_plan(&plan(&long));
        assert_eq!(fixed.pace_budget(), Some(5));
        let mut off = Navigator::new(NavigatorConfig {
            pace_prior: false,
            ..cfg
        });
        off.set_plan(&plan(&long));
        assert_eq!(off.pace_budget(), None);
        // The route defaults pace by the prior, object-goal tasks not at all.
        let d = NavigatorConfig::default();
        assert!(d.pace_prior && d.pace_moves == 0);
        let og = ObjectGoalConfig::default().apply(&d);
        assert!(!og.pace_prior && og.pace_moves == 0 && !og.pace_from_plan);
    }

    #[test]
    fn object_goal_overrides_only_their_fields() {
        let base = NavigatorConfig {
            reach_m: 2.5,
            ..policy_cfg()
        };
        let og: ObjectGoalConfig = toml::from_str("max_steps = 12").unwrap();
        let cfg = og.apply(&base);
        assert_eq!(cfg.max_steps, 12);
        assert_eq!(cfg.reach_m, 2.5);
        assert_eq!(cfg.search_moves, ObjectGoalConfig::default().search_moves);
        assert!(cfg.validate().is_ok());
        assert!(toml::from_str::<ObjectGoalConfig>("max_step = 12").is_err());
    }

    #[test]
    fn explores_towards_imagined_objects_and_avoids_revisits() {
        let mut nav = Navigator::new(NavigatorConfig {
            memory: false,
            imagined_weight: 1.0,
            ..policy_cfg()
        });
        nav.set_plan(&plan(&[(
            "oven",
            Skill::Approach,
            &["oven", "refrigerator", "sink"],
        )]));
        let cands = [cand("kitchen", 2.5, 2.0, 0.0), cand("hall", 0.0, 2.0, 0.0)];
        let g = graph(vec![
            obj("fridge", 2.4, 5.0),
            obj("sink", 2.6, 5.0),
            obj("lamp", 0.0, 3.0),
        ]);
        let g = PerceivedGraph {
            objects: g
                .objects
                .into_iter()
                .map(|mut o| {
                    o.label = sfco_shared::labels::normalize(&o.label);
                    o
                })
                .collect(),
            ..g
        };
        assert_eq!(
            nav.decide("a", &g, &cands).decision,
            Decision::Move { index: 0 }
        );
        // Imagined objects weighing nothing, the way ahead wins.
        let mut plain = Navigator::new(NavigatorConfig {
            memory: false,
            ..policy_cfg()
        });
        plain.set_plan(&plan(&[(
            "oven",
            Skill::Approach,
            &["oven", "refrigerator", "sink"],
        )]));
        assert_eq!(
            plain.decide("a", &g, &cands).decision,
            Decision::Move { index: 1 }
        );
        // Having been at "kitchen" three times, the navigator tries elsewhere.
        for _ in 0..3 {
            nav.visits
                .entry("kitchen".into())
                .and_modify(|v| *v += 1)
                .or_insert(1);
        }
        assert_eq!(
            nav.decide("a", &g, &cands).decision,
            Decision::Move { index: 1 }
        );
    }

    #[test]
    fn step_cap_and_empty_candidates_stop() {
        let cfg = NavigatorConfig {
            max_steps: 2,
            ..policy_cfg()
        };
        let mut nav = Navigator::new(cfg);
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
        let mut nav = Navigator::new(policy_cfg());
        nav.set_plan(&plan(&[("piano", Skill::Approach, &[])]));
        assert_eq!(
            nav.decide("a", &graph(vec![]), &[]).decision,
            Decision::Stop(StopReason::ChainDone)
        );
    }

    #[test]
    fn a_stop_before_the_end_of_the_chain_does_not_end_the_episode() {
        let mut nav = Navigator::new(policy_cfg());
        nav.set_plan(&plan(&[
            ("table", Skill::Stop, &[]),
            ("bed", Skill::Approach, &[]),
            ("bed", Skill::Stop, &[]),
        ]));
        let cands = [cand("ahead", 0.0, 2.0, 0.0)];
        // The table is reached (popped as an approach), the bed is far: move on.
        let g = graph(vec![obj("table", 0.0, 1.0), obj("bed", 0.0, 6.0)]);
        let s = nav.decide("a", &g, &cands);
        assert_eq!(s.decision, Decision::Move { index: 0 });
        assert_eq!(s.reached, ["table"]);
        // Off: the first stop ends the episode.
        let mut nav = Navigator::new(NavigatorConfig {
            stop_only_at_end: false,
            ..policy_cfg()
        });
        nav.set_plan(&plan(&[
            ("table", Skill::Stop, &[]),
            ("bed", Skill::Approach, &[]),
            ("bed", Skill::Stop, &[]),
        ]));
        assert_eq!(
            nav.decide("a", &g, &cands).decision,
            Decision::Stop(StopReason::Planned)
        );
    }

    #[test]
    fn replanning_the_same_subgoal_keeps_its_progress() {
        let cfg = NavigatorConfig {
            max_moves_per_subgoal: 2,
            ..policy_cfg()
        };
        let p = plan(&[("piano", Skill::Approach, &[]), ("piano", Skill::Stop, &[])]);
        let cands = [cand("x", 0.0, 2.0, 0.0), cand("y", 1.0, 2.0, 0.0)];
        let mut nav = Navigator::new(cfg.clone());
        nav.set_plan(&p);
        for at in ["a", "b"] {
            assert!(matches!(
                nav.decide(at, &graph(vec![]), &cands).decision,
                Decision::Move { .. }
            ));
            nav.set_plan(&p); // a re-plan every step
        }
        // Two moves on the unseen piano: given up, and the final stop ends the episode.
        let s = nav.decide("c", &graph(vec![]), &cands);
        assert_eq!(s.decision, Decision::Stop(StopReason::Planned));
        // Without keep_progress the re-plans restart the count: still searching.
        let mut nav = Navigator::new(NavigatorConfig {
            keep_progress: false,
            ..cfg
        });
        nav.set_plan(&p);
        for at in ["a", "b", "c"] {
            assert!(matches!(
                nav.decide(at, &graph(vec![]), &cands).decision,
                Decision::Move { .. }
            ));
            nav.set_plan(&p);
        }
    }

    #[test]
    fn exploring_looks_ahead_along_the_chain_and_keeps_going_forward() {
        let mut nav = Navigator::new(policy_cfg());
        nav.set_plan(&plan(&[
            ("doorway", Skill::Through, &[]),
            ("stairs", Skill::Up, &[]),
            ("bed", Skill::Stop, &[]),
        ]));
        let cands = [cand("left", 1.2, 2.0, 0.0), cand("right", -1.2, 2.0, 0.0)];
        // No doorway seen, but the stairs of the next subgoal are to the right.
        let g = graph(vec![obj("stairs", -1.2, 4.0)]);
        assert_eq!(
            nav.decide("a", &g, &cands).decision,
            Decision::Move { index: 1 }
        );
        // Nothing known: go on ahead rather than back.
        let mut nav = Navigator::new(policy_cfg());
        nav.set_plan(&plan(&[("doorway", Skill::Through, &[])]));
        let cands = [cand("back", 3.0, 2.0, 0.0), cand("ahead", 0.2, 2.0, 0.0)];
        assert_eq!(
            nav.decide("a", &graph(vec![]), &cands).decision,
            Decision::Move { index: 1 }
        );
    }

    #[test]
    fn the_final_stop_searches_for_an_unseen_goal_when_asked() {
        let p = plan(&[("sink", Skill::Stop, &["sink", "towel"])]);
        let cands = [cand("x", 0.0, 2.0, 0.0), cand("y", 1.5, 2.0, 0.0)];
        let mut nav = Navigator::new(policy_cfg());
        nav.set_plan(&p);
        assert_eq!(
            nav.decide("a", &graph(vec![]), &cands).decision,
            Decision::Stop(StopReason::Planned)
        );
        let mut nav = Navigator::new(NavigatorConfig {
            search_moves: 1,
            imagined_weight: 1.0,
            ..policy_cfg()
        });
        nav.set_plan(&p);
        let towel = graph(vec![obj("towel", 1.5, 4.0)]);
        assert_eq!(
            nav.decide("a", &towel, &cands).decision,
            Decision::Move { index: 1 }
        );
        // Seen within reach now: stop there.
        let s = nav.decide("b", &graph(vec![obj("sink", 0.0, 1.0)]), &cands);
        assert_eq!(s.decision, Decision::Stop(StopReason::Planned));
    }

    fn subgoal(object: &str, skill: Skill, imagined: &[&str]) -> Subgoal {
        plan(&[(object, skill, imagined)]).chain.remove(0)
    }

    fn approx(a: f32, b: f32) -> bool {
        (a - b).abs() < 1e-5
    }

    #[test]
    fn the_explore_score_is_the_sum_of_its_terms() {
        let cfg = NavigatorConfig {
            imagined_weight: 1.0,
            ..policy_cfg()
        };
        let active = subgoal("sofa", Skill::Approach, &["sofa", "cushion"]);
        let later = [
            subgoal("bed", Skill::Approach, &[]),
            subgoal("sofa", Skill::Approach, &[]),
            subgoal("lamp", Skill::Approach, &[]),
            subgoal("lamp", Skill::Stop, &[]),
        ];
        let underway = ExploreScorer::new(&cfg, &active, &later, Outset::Underway);
        // Lookahead: bed 0.5; the sofa is the target (skipped, the weight still halves);
        // lamp 0.125, once.
        let weights: Vec<f32> = ["sofa", "cushion", "bed", "lamp", "chair"]
            .iter()
            .map(|l| underway.label_weight(l))
            .collect();
        assert_eq!(weights, [2.0, 1.0, 0.5, 0.125, 0.0]);
        let way = WayOn {
            bearing_rad: 0.0,
            labels: vec!["sofa", "chair", "sofa", "cushion", "bed"],
            clutter: 3,
            path_m: 4.0,
            free_m: 0.0,
            visits: 1,
        };
        // 1 (ahead) + 2 + 1 + 0.5 (each label once) - 0.5 * 4 m - 2 * 1 visit; no clutter.
        assert_eq!(underway.score(&way), 0.5);
        // At the start: no path cost, 1 per object of clutter.
        let start = ExploreScorer::new(&cfg, &active, &later, Outset::Start);
        assert_eq!(start.score(&way), 1.0 + 3.5 - 3.0 - 2.0);
        // Free space counts at the start only: 6 m more of it is 6 * free_weight more.
        let open = WayOn {
            free_m: 6.0,
            ..way.clone()
        };
        assert!(approx(
            start.score(&open) - start.score(&way),
            6.0 * cfg.free_weight
        ));
        assert!(cfg.free_weight > 0.0);
        assert_eq!(underway.score(&open), underway.score(&way));
        // Straight behind: the forward term is -1.
        let behind = WayOn {
            bearing_rad: std::f32::consts::PI,
            ..way
        };
        assert!(approx(underway.score(&behind), -1.5));
        // No lookahead: the later subgoals' objects weigh nothing.
        let no_lookahead = NavigatorConfig {
            lookahead_weight: 0.0,
            ..cfg
        };
        let s = ExploreScorer::new(&no_lookahead, &active, &later, Outset::Underway);
        assert_eq!(s.label_weight("bed"), 0.0);
        assert_eq!(Outset::after(0), Outset::Start);
        assert_eq!(Outset::after(3), Outset::Underway);
    }

    #[test]
    fn subgoal_selection_gives_up_spent_subgoals_but_never_the_final_stop() {
        let mut nav = Navigator::new(NavigatorConfig {
            max_moves_per_subgoal: 1,
            pace_moves: 0,
            ..policy_cfg()
        });
        nav.set_plan(&plan(&[
            ("sofa", Skill::Approach, &[]),
            ("Bed", Skill::Stop, &[]),
        ]));
        let mut reached = Vec::new();
        let a = nav.select_subgoal(&mut reached).unwrap();
        assert_eq!((a.target.as_str(), a.skill), ("sofa", Skill::Approach));
        assert!(reached.is_empty());
        // One move spent on the sofa: given up, the final stop is active.
        nav.moves_on_subgoal = 1;
        let a = nav.select_subgoal(&mut reached).unwrap();
        assert_eq!((a.target.as_str(), a.skill), ("bed", Skill::Stop));
        assert_eq!(reached, ["sofa"]);
        // However long it searches, the final stop stays.
        nav.moves_on_subgoal = 5;
        let a = nav.select_subgoal(&mut reached).unwrap();
        assert_eq!(a.skill, Skill::Stop);
        assert_eq!(reached, ["sofa"]);
        // A stop before the end acts as approach, unless any stop may end the episode.
        for (stop_only_at_end, skill) in [(true, Skill::Approach), (false, Skill::Stop)] {
            let mut nav = Navigator::new(NavigatorConfig {
                stop_only_at_end,
                ..policy_cfg()
            });
            nav.set_plan(&plan(&[
                ("table", Skill::Stop, &[]),
                ("bed", Skill::Stop, &[]),
            ]));
            assert_eq!(nav.select_subgoal(&mut Vec::new()).unwrap().skill, skill);
        }
        // The chain run out: nothing to act on.
        let mut nav = Navigator::new(policy_cfg());
        assert!(nav.select_subgoal(&mut Vec::new()).is_none());
    }

    #[test]
    fn a_step_reports_the_scores_of_what_it_explored() {
        let p = plan(&[("sofa", Skill::Approach, &[]), ("sofa", Skill::Stop, &[])]);
        let cands = [cand("ahead", 0.0, 2.0, 0.0), cand("left", 1.0, 2.0, 0.0)];
        // Without memory: the current candidates, by the forward term alone.
        let mut nav = Navigator::new(NavigatorConfig {
            memory: false,
            ..policy_cfg()
        });
        nav.keep_scores(true);
        nav.set_plan(&p);
        let s = nav.decide("a", &graph(vec![]), &cands);
        assert_eq!(s.decision, Decision::Move { index: 0 });
        let ids: Vec<&str> = s.scores.iter().map(|(id, _)| id.as_str()).collect();
        assert_eq!(ids, ["ahead", "left"]);
        assert_eq!(s.scores[0].1, 1.0);
        assert!(approx(s.scores[1].1, 1.0f32.cos()));
        // Approaching a sofa in view explores nothing.
        let on = [cand("b", 0.0, 2.0, 0.0), cand("c", 1.0, 2.0, 0.0)];
        let s = nav.decide("ahead", &graph(vec![obj("sofa", 0.0, 5.0)]), &on);
        assert_eq!(s.decision, Decision::Move { index: 0 });
        assert!(s.scores.is_empty());

        // With memory: the frontiers. At the start they are the candidates, no path cost.
        let mut nav = Navigator::new(policy_cfg());
        nav.keep_scores(true);
        nav.set_plan(&p);
        let s = nav.decide("a", &graph(vec![]), &cands);
        assert_eq!(s.decision, Decision::Move { index: 0 });
        assert_eq!(s.scores.len(), 2);
        assert!(approx(s.scores[0].1, 1.0) && approx(s.scores[1].1, 1.0f32.cos()));
        // At "ahead", 2 m on: "far" 2 m straight ahead scores 1 - 0.5 * 2 m = 0. "left"
        // is 4 m away through a, and seen from here at cos(bearing) = -sin(0.5):
        // -sin(0.5) - 0.5 * 4 m.
        let s = nav.decide(
            "ahead",
            &graph(vec![]),
            &[
                cand("a", std::f32::consts::PI, 2.0, 0.0),
                cand("far", 0.0, 2.0, 0.0),
            ],
        );
        assert_eq!(s.decision, Decision::Move { index: 1 });
        assert_eq!(s.scores[0].0, "left");
        assert!(
            approx(s.scores[0].1, -(0.5f32.sin()) - 2.0),
            "{:?}",
            s.scores
        );
        assert_eq!(s.scores[1].0, "far");
        assert!(approx(s.scores[1].1, 0.0), "{:?}", s.scores);
    }

    #[test]
    fn config_validation_names_the_field() {
        let bad = NavigatorConfig {
            reach_m: f32::NAN,
            ..policy_cfg()
        };
        assert!(bad.validate().unwrap_err().contains("reach_m"));
        assert!(NavigatorConfig::default().validate().is_ok());
    }
}
