//! The fast reactive navigator `pi_fast`: turns the current subgoal `(o_t, sk_t, G^i_t)`
//! and the perceived graph into a move to one navigable candidate, or a stop.
//!
//! Pure and deterministic: no I/O, no clock, no randomness. Ties are broken by candidate
//! id so the same inputs always give the same action.
//!
//! Per skill:
//! - `approach o` / `through o`: when `o` is perceived, move to the candidate that brings
//!   the agent nearest to it; the subgoal is reached (and popped) within `reach_m`
//!   (`through` also takes one more step past it);
//! - `turn_left` / `turn_right`: take the candidate whose bearing is nearest 90 degrees
//!   to that side, then pop;
//! - `turn_around`: take the candidate nearest straight behind, then pop;
//! - `forward`: take the candidate nearest straight ahead (past `o` when it is given);
//! - `up` / `down`: take the steepest candidate upwards / downwards while there is one;
//! - `stop`: approach `o` if it is perceived beyond `reach_m`, then stop;
//! - the object unseen: explore towards the candidate whose view (detections within
//!   `view_half_angle_rad` of its bearing) holds the most imagined objects, avoiding
//!   revisits.
//!
//! - exploring scores each candidate by the labels in its view (each label once: the
//!   subgoal object 2, its imagined graph `imagined_weight`, later subgoals' objects
//!   `lookahead_weight` halved per subgoal), plus `forward_weight * cos(bearing)` (paths rarely double back),
//!   minus the revisit penalty;
//! - a re-plan that keeps the active subgoal keeps its move count (`keep_progress`), so
//!   a planner called every step cannot hold the agent on one subgoal;
//! - only the last `stop` of a chain ends the episode (`stop_only_at_end`); it may search
//!   `search_moves` moves for a goal not perceived yet.
//!
//! - with `memory` (the default), a [`TopoMap`] of the episode: exploring goes to the best
//!   frontier anywhere on the known graph (its score: the labels remembered within
//!   `frontier_radius_m` of it, the same weights as above, plus the forward bias, minus
//!   `frontier_cost_per_m` per metre of path), and the final `stop` ends at the known
//!   waypoint nearest the goal object, seen now or remembered (moving while one is
//!   `stop_closer_m` nearer);
//! - a subgoal before the final `stop` gets a share of `pace_moves` (the chain is paced
//!   to end in a planned stop, not at the step cap), and the first exploring move
//!   avoids candidates cluttered with objects (`first_move_clutter`);
//! - object-goal tasks (REVERIE) run with [`ObjectGoalConfig`]'s overrides.
//!
//! The episode stops when the chain is done or at `max_steps`.

use crate::topo::{planar, MapObject, TopoMap};
use serde::{Deserialize, Serialize};
use sfco_shared::graph::{wrap_angle, PerceivedGraph};
use sfco_shared::msg::{Candidate, Plan, Skill, StopReason, Subgoal};
use std::cell::RefCell;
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
    /// half way. 0 turns pacing off.
    pub pace_moves: u32,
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
    /// than the agent is, metres (0 stops as soon as the object is within `reach_m`).
    pub stop_closer_m: f32,
    /// A re-plan whose first subgoal is the active one keeps the moves made on it.
    pub keep_progress: bool,
    /// The final `stop` with its object not perceived: explore this many moves looking
    /// for it before stopping (0 stops at once).
    pub search_moves: u32,
    /// Keep a topological memory of the episode ([`crate::topo`]): explore towards the
    /// best frontier anywhere on the known graph (not only the current candidates), and
    /// go back to the final stop's object when it was seen earlier but is out of view now.
    pub memory: bool,
    /// With `memory`: path length cost of reaching a frontier, score per metre.
    pub frontier_cost_per_m: f32,
    /// With `memory`: a remembered object this close to a frontier counts in its view,
    /// metres.
    pub frontier_radius_m: f32,
    /// The first exploring move: score lost per object within `near_candidate_m` of a
    /// candidate. The way on from the start is through free floor, not into the
    /// furniture around the robot. Later moves do not use it: their frontiers were seen
    /// from different places, so their object counts do not compare.
    pub first_move_clutter: f32,
}

impl Default for NavigatorConfig {
    fn default() -> Self {
        NavigatorConfig {
            reach_m: 3.0,
            max_steps: 8,
            view_half_angle_rad: 0.6,
            revisit_penalty: 2.0,
            stairs_elevation_rad: 0.15,
            max_moves_per_subgoal: 4,
            pace_moves: 7,
            forward_weight: 1.0,
            lookahead_weight: 0.5,
            imagined_weight: 0.0,
            near_candidate_m: 1.5,
            stop_only_at_end: true,
            stop_closer_m: 1.0,
            keep_progress: true,
            search_moves: 0,
            memory: true,
            frontier_cost_per_m: 0.5,
            frontier_radius_m: 4.0,
            first_move_clutter: 1.0,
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
    pub search_moves: u32,
    pub memory: bool,
    pub forward_weight: f32,
    pub imagined_weight: f32,
    pub frontier_radius_m: f32,
    pub frontier_cost_per_m: f32,
    pub stop_closer_m: f32,
    pub first_move_clutter: f32,
}

impl Default for ObjectGoalConfig {
    fn default() -> Self {
        ObjectGoalConfig {
            max_steps: 30,
            max_moves_per_subgoal: 5,
            pace_moves: 0,
            search_moves: 20,
            memory: true,
            forward_weight: 6.0,
            imagined_weight: 1.0,
            frontier_radius_m: 5.0,
            frontier_cost_per_m: 0.35,
            stop_closer_m: 0.0,
            first_move_clutter: 0.0,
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
            search_moves: base.search_moves,
            memory: base.memory,
            forward_weight: base.forward_weight,
            imagined_weight: base.imagined_weight,
            frontier_radius_m: base.frontier_radius_m,
            frontier_cost_per_m: base.frontier_cost_per_m,
            stop_closer_m: base.stop_closer_m,
            first_move_clutter: base.first_move_clutter,
        }
    }

    /// `base` with these fields replaced.
    pub fn apply(&self, base: &NavigatorConfig) -> NavigatorConfig {
        NavigatorConfig {
            max_steps: self.max_steps,
            max_moves_per_subgoal: self.max_moves_per_subgoal,
            pace_moves: self.pace_moves,
            search_moves: self.search_moves,
            memory: self.memory,
            forward_weight: self.forward_weight,
            imagined_weight: self.imagined_weight,
            frontier_radius_m: self.frontier_radius_m,
            frontier_cost_per_m: self.frontier_cost_per_m,
            stop_closer_m: self.stop_closer_m,
            first_move_clutter: self.first_move_clutter,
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
    /// A `through` subgoal whose object was reached: one more step past it.
    passing: bool,
    visits: HashMap<String, u32>,
    map: TopoMap,
    /// Recording only (see [`Navigator::keep_scores`]): off, nothing is kept.
    keep_scores: bool,
    scores: RefCell<Vec<(String, f32)>>,
}

impl Navigator {
    pub fn new(cfg: NavigatorConfig) -> Self {
        Navigator {
            cfg,
            goal: String::new(),
            chain: Vec::new(),
            idx: 0,
            steps: 0,
            moves_on_subgoal: 0,
            passing: false,
            visits: HashMap::new(),
            map: TopoMap::new(),
            keep_scores: false,
            scores: RefCell::new(Vec::new()),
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
        self.idx = 0;
        if !keep {
            self.moves_on_subgoal = 0;
            self.passing = false;
        }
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

    fn pop(&mut self, reached: &mut Vec<String>) {
        if let Some(sg) = self.chain.get(self.idx) {
            if !sg.object.is_empty() {
                reached.push(sg.object.clone());
            }
        }
        self.idx += 1;
        self.moves_on_subgoal = 0;
        self.passing = false;
    }

    /// Decides the action for one observation; `at` is where the agent is.
    pub fn decide(&mut self, at: &str, g: &PerceivedGraph, cands: &[Candidate]) -> Step {
        *self.visits.entry(at.to_owned()).or_default() += 1;
        if self.cfg.memory {
            self.map.observe(at, g, cands);
        }
        let mut reached = Vec::new();
        if self.steps >= self.cfg.max_steps {
            return Step {
                decision: Decision::Stop(StopReason::StepCap),
                reached,
            };
        }
        // Each iteration either returns or pops one subgoal, so this ends.
        loop {
            let Some(sg) = self.chain.get(self.idx).cloned() else {
                let reason = if self.goal_in_reach(g) || reached.contains(&self.goal) {
                    StopReason::GoalReached
                } else {
                    StopReason::ChainDone
                };
                return Step {
                    decision: Decision::Stop(reason),
                    reached,
                };
            };
            let final_stop = sg.skill == Skill::Stop && self.idx + 1 == self.chain.len();
            if self.moves_on_subgoal >= self.move_budget() && !final_stop {
                self.pop(&mut reached);
                continue;
            }
            let target = sfco_shared::labels::normalize(&sg.object);
            let seen = (!target.is_empty()).then(|| g.nearest(&target)).flatten();
            let last = self.idx + 1 == self.chain.len();
            let skill = if sg.skill == Skill::Stop && self.cfg.stop_only_at_end && !last {
                Skill::Approach
            } else {
                sg.skill
            };
            // "Turn right at the sofa and wait", "walk past the table and stop": the final
            // stop's object was left behind by the subgoal before it, so the robot stops
            // where it is rather than walking back to it.
            let behind = skill == Skill::Stop
                && self.idx > 0
                && self.chain.get(self.idx - 1).is_some_and(|p| {
                    p.object == sg.object
                        && matches!(
                            p.skill,
                            Skill::TurnLeft | Skill::TurnRight | Skill::TurnAround | Skill::Forward
                        )
                });
            if behind {
                return self.planned_stop(reached);
            }
            let choice = match skill {
                // With memory: stop at the known waypoint nearest to the goal object, seen
                // now or remembered. Only the stop's object is recalled: an earlier
                // landmark seen before and out of view now has most likely been passed,
                // and walking back to it undoes the route (R2R val-seen SR +1.2, train
                // +0.6, REVERIE +1.1 against recalling every subgoal's object).
                Skill::Stop if self.cfg.memory => {
                    let goal_at = match seen {
                        Some(o) => Some(self.map.to_odom(o.position_m)),
                        None if !target.is_empty() => {
                            self.map.nearest_object(&target).map(|m| m.position_m)
                        }
                        None => None,
                    };
                    let next = match goal_at {
                        Some(p) => self
                            .map
                            .hop_towards(p, self.cfg.stop_closer_m)
                            .and_then(|id| cands.iter().position(|c| c.id == id)),
                        None if !target.is_empty()
                            && self.moves_on_subgoal < self.cfg.search_moves =>
                        {
                            self.explore(&sg, g, cands)
                        }
                        None => None,
                    };
                    if next.is_none() {
                        return self.planned_stop(reached);
                    }
                    next
                }
                Skill::Stop => match seen {
                    Some(o) if o.dist_m > self.cfg.reach_m => self.towards(o.position_m, cands),
                    // The goal not seen yet: search for it a little before stopping.
                    None if !target.is_empty() && self.moves_on_subgoal < self.cfg.search_moves => {
                        self.explore(&sg, g, cands)
                    }
                    _ => match seen.and_then(|o| self.closer(o.position_m, cands)) {
                        Some(i) => Some(i),
                        None => return self.planned_stop(reached),
                    },
                },
                Skill::Approach | Skill::Through => match seen {
                    Some(o) if o.dist_m <= self.cfg.reach_m => {
                        if skill == Skill::Through && !self.passing {
                            self.passing = true;
                            self.beyond(o.position_m, cands)
                        } else {
                            self.pop(&mut reached);
                            continue;
                        }
                    }
                    Some(o) => self.towards(o.position_m, cands),
                    None if self.passing => {
                        self.pop(&mut reached);
                        continue;
                    }
                    None => self.explore(&sg, g, cands),
                },
                Skill::TurnLeft | Skill::TurnRight => {
                    if self.moves_on_subgoal > 0 {
                        self.pop(&mut reached);
                        continue;
                    }
                    let side = if sg.skill == Skill::TurnLeft {
                        1.0
                    } else {
                        -1.0
                    };
                    self.best(cands, |c| {
                        -(wrap_angle(c.bearing_rad - side * FRAC_PI_2)).abs()
                    })
                }
                Skill::TurnAround => {
                    if self.moves_on_subgoal > 0 {
                        self.pop(&mut reached);
                        continue;
                    }
                    self.best(cands, |c| c.bearing_rad.abs())
                }
                Skill::Forward => match seen {
                    Some(o) if o.dist_m > self.cfg.reach_m => self.towards(o.position_m, cands),
                    _ if self.moves_on_subgoal > 0 && seen.is_none() => {
                        self.pop(&mut reached);
                        continue;
                    }
                    _ => self.best(cands, |c| -c.bearing_rad.abs()),
                },
                Skill::Up | Skill::Down => {
                    let sign = if sg.skill == Skill::Up { 1.0 } else { -1.0 };
                    let thr = self.cfg.stairs_elevation_rad;
                    let stairs: Vec<usize> = (0..cands.len())
                        .filter(|&i| sign * cands[i].elevation_rad > thr)
                        .collect();
                    if stairs.is_empty() {
                        if self.moves_on_subgoal > 0 {
                            self.pop(&mut reached);
                            continue;
                        }
                        self.explore(&sg, g, cands)
                    } else {
                        self.best_of(&stairs, cands, |c| sign * c.elevation_rad)
                    }
                }
            };
            return match choice {
                Some(index) => {
                    self.steps += 1;
                    self.moves_on_subgoal += 1;
                    if self.cfg.memory {
                        self.map.moved(&cands[index]);
                    }
                    Step {
                        decision: Decision::Move { index },
                        reached,
                    }
                }
                // No candidate at all: nowhere to go.
                None => Step {
                    decision: Decision::Stop(StopReason::ChainDone),
                    reached,
                },
            };
        }
    }

    /// Ends the episode at the active `stop` subgoal, as planned.
    fn planned_stop(&mut self, mut reached: Vec<String>) -> Step {
        self.pop(&mut reached);
        Step {
            decision: Decision::Stop(StopReason::Planned),
            reached,
        }
    }

    /// Moves the active subgoal may take before it is given up (see `pace_moves`).
    fn move_budget(&self) -> u32 {
        let cap = self.cfg.max_moves_per_subgoal;
        if self.cfg.pace_moves == 0 {
            return cap;
        }
        // Subgoals left before the final stop, the active one included.
        let before_stop = self.chain.len().saturating_sub(self.idx + 1).max(1) as u32;
        let moves_left = self.cfg.pace_moves.saturating_sub(self.steps);
        moves_left.div_ceil(before_stop).clamp(1, cap)
    }

    fn goal_in_reach(&self, g: &PerceivedGraph) -> bool {
        g.nearest(&self.goal)
            .is_some_and(|o| o.dist_m <= self.cfg.reach_m)
    }

    fn visits(&self, c: &Candidate) -> f32 {
        self.visits.get(&c.id).copied().unwrap_or(0) as f32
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
        if self.keep_scores {
            let penalty = |c: &Candidate| self.cfg.revisit_penalty * self.visits(c);
            let mut kept = self.scores.borrow_mut();
            kept.clear();
            kept.extend(among.iter().map(|&i| {
                let c = &cands[i];
                (c.id.clone(), score(c) - penalty(c))
            }));
        }
        among
            .iter()
            .copied()
            .map(|i| {
                let c = &cands[i];
                (score(c) - self.cfg.revisit_penalty * self.visits(c), i)
            })
            .filter(|(s, _)| s.is_finite())
            .max_by(|(sa, ia), (sb, ib)| {
                sa.total_cmp(sb)
                    .then_with(|| cands[*ib].id.cmp(&cands[*ia].id))
            })
            .map(|(_, i)| i)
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
            .filter(|&i| self.visits(&cands[i]) == 0.0)
            .filter(|&i| planar(cands[i].position_m, p) < here - gain)
            .min_by(|&a, &b| {
                planar(cands[a].position_m, p)
                    .total_cmp(&planar(cands[b].position_m, p))
                    .then_with(|| cands[a].id.cmp(&cands[b].id))
            })
    }

    /// Whether a perceived object lies in a candidate's view: within
    /// `view_half_angle_rad` of its bearing, or within `near_candidate_m` of it.
    fn in_view(&self, o: &sfco_shared::graph::PerceivedObject, c: &Candidate) -> bool {
        wrap_angle(o.bearing_rad - c.bearing_rad).abs() <= self.cfg.view_half_angle_rad
            || planar(o.position_m, c.position_m) <= self.cfg.near_candidate_m
    }

    /// The candidate whose view holds the most imagined objects (the current subgoal's
    /// object counting most, later subgoals' objects less), biased towards going on the
    /// way the agent faces.
    fn explore(&self, sg: &Subgoal, g: &PerceivedGraph, cands: &[Candidate]) -> Option<usize> {
        let target = sfco_shared::labels::normalize(&sg.object);
        let imagined: Vec<String> = sg
            .imagined
            .nodes
            .iter()
            .map(|n| sfco_shared::labels::normalize(n))
            .collect();
        // Objects of the later subgoals, with their weights.
        let mut ahead: Vec<(String, f32)> = Vec::new();
        if self.cfg.lookahead_weight > 0.0 {
            let mut w = self.cfg.lookahead_weight;
            for later in self.chain.iter().skip(self.idx + 1) {
                let l = sfco_shared::labels::normalize(&later.object);
                if !l.is_empty() && l != target && !ahead.iter().any(|(x, _)| *x == l) {
                    ahead.push((l, w));
                }
                w *= 0.5;
            }
        }
        let weight = |label: &str| -> f32 {
            if label == target {
                2.0
            } else if imagined.iter().any(|i| i == label) {
                self.cfg.imagined_weight
            } else {
                ahead
                    .iter()
                    .find(|(l, _)| l == label)
                    .map_or(0.0, |(_, w)| *w)
            }
        };
        let forward = self.cfg.forward_weight;
        // Weight of the objects near a candidate or frontier: on the first move only.
        let clutter_w = if self.steps == 0 {
            self.cfg.first_move_clutter
        } else {
            0.0
        };
        // The clutter term of a point, given the objects' positions in the same frame.
        let clutter = |objects: &mut dyn Iterator<Item = [f32; 3]>, p: [f32; 3]| -> f32 {
            if clutter_w == 0.0 {
                return 0.0;
            }
            let r = self.cfg.near_candidate_m;
            clutter_w * objects.filter(|o| planar(*o, p) <= r).count() as f32
        };
        if self.cfg.memory {
            let r = self.cfg.frontier_radius_m;
            // Only objects whose label weighs something can change a frontier's score.
            let relevant: Vec<&MapObject> = (self.map.objects().iter())
                .filter(|o| weight(&o.label) != 0.0)
                .collect();
            // At the first move every frontier is a candidate one hop away, so the path
            // cost would only count edge lengths against the long ones: it is left out
            // (R2R: val-seen SR +1.2, the first 3,000 train episodes +0.4).
            let cost = if self.steps == 0 {
                0.0
            } else {
                self.cfg.frontier_cost_per_m
            };
            let mut kept = self.keep_scores.then(|| self.scores.borrow_mut());
            let by_hop = kept.as_deref_mut();
            let frontier = self.map.best_frontier_by_hop(cost, by_hop, |p, local| {
                let near = relevant
                    .iter()
                    .filter(|o| planar(o.position_m, p) <= r)
                    .map(|o| o.label.as_str());
                let bearing = local[1].atan2(local[0]);
                let objects = &mut self.map.objects().iter().map(|o| o.position_m);
                forward * bearing.cos() + each_label_once(near, &weight) - clutter(objects, p)
            });
            drop(kept);
            if let Some(i) = frontier.and_then(|(id, _)| cands.iter().position(|c| c.id == id)) {
                return Some(i);
            }
        }
        self.best(cands, |c| {
            let labels = (g.objects.iter())
                .filter(|o| self.in_view(o, c))
                .map(|o| o.label.as_str())
                .chain(c.view_labels.iter().map(String::as_str));
            let objects = &mut g.objects.iter().map(|o| o.position_m);
            forward * c.bearing_rad.cos() + each_label_once(labels, &weight)
                - clutter(objects, c.position_m)
        })
    }
}

/// What the recorder reads: the scores behind the last decision and the active subgoal.
impl Navigator {
    /// Keep, from now on, the score of every candidate the navigator weighs (off by
    /// default: the recorder turns it on; it never changes a decision).
    pub fn keep_scores(&mut self, on: bool) {
        self.keep_scores = on;
    }

    /// The scores of the last choice among candidates, by candidate id, and clears them.
    /// A move scored over candidates: `score - revisit_penalty * visits`, the figure the
    /// navigator maximised; a frontier move: for each first hop, the best frontier score
    /// (`value - frontier_cost_per_m * path length`) reachable through it. Empty when the
    /// step made no scored choice (a known stop, a hop towards a remembered goal).
    pub fn take_scores(&mut self) -> Vec<(String, f32)> {
        std::mem::take(self.scores.get_mut())
    }

    /// Index in the chain of the subgoal being executed now (None: the chain is done).
    pub fn active_index(&self) -> Option<usize> {
        (self.idx < self.chain.len()).then_some(self.idx)
    }
}

/// The summed weight of the distinct labels: ten pictures are no better a sign than one.
fn each_label_once<'a>(labels: impl Iterator<Item = &'a str>, weight: impl Fn(&str) -> f32) -> f32 {
    let mut labels: Vec<&str> = labels.collect();
    labels.sort_unstable();
    labels.dedup();
    labels.into_iter().map(weight).sum()
}

#[cfg(test)]
mod tests {
    use super::*;
    use sfco_shared::graph::PerceivedObject;
    use sfco_shared::msg::{ImaginedGraph, Usage};

    fn cand(id: &str, bearing: f32, dist: f32, elev: f32) -> Candidate {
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
        }
    }

    fn obj(label: &str, bearing: f32, dist: f32) -> PerceivedObject {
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
        let mut nav = Navigator::new(NavigatorConfig::default());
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
        let mut nav = Navigator::new(NavigatorConfig::default());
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
    fn turns_to_the_named_side() {
        let mut nav = Navigator::new(NavigatorConfig::default());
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
        let mut nav = Navigator::new(NavigatorConfig::default());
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
    fn with_memory_the_final_stop_goes_on_to_a_goal_out_of_view() {
        let stop_at_sink = plan(&[("sink", Skill::Stop, &[])]);
        for memory in [true, false] {
            let mut nav = Navigator::new(NavigatorConfig {
                memory,
                ..NavigatorConfig::default()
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
        let mut nav = Navigator::new(NavigatorConfig::default());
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
        let mut nav = Navigator::new(NavigatorConfig::default());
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
        let mut nav = Navigator::new(NavigatorConfig::default());
        nav.set_plan(&plan(&[("sofa", Skill::Stop, &[])]));
        let s = nav.decide(
            "r",
            &graph(vec![obj("sofa", 0.0, 4.0)]),
            &[cand("a", 0.0, 2.0, 0.0)],
        );
        assert_eq!(s.decision, Decision::Move { index: 0 });
    }

    #[test]
    fn the_first_exploring_move_avoids_clutter() {
        for memory in [true, false] {
            let mut nav = Navigator::new(NavigatorConfig {
                memory,
                ..NavigatorConfig::default()
            });
            nav.set_plan(&plan(&[
                ("sofa", Skill::Approach, &[]),
                ("sofa", Skill::Stop, &[]),
            ]));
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
            let mut nav = Navigator::new(NavigatorConfig {
                memory,
                first_move_clutter: 0.0,
                ..NavigatorConfig::default()
            });
            nav.set_plan(&plan(&[
                ("sofa", Skill::Approach, &[]),
                ("sofa", Skill::Stop, &[]),
            ]));
            let s = nav.decide("a", &cluttered, &cands);
            assert_eq!(s.decision, Decision::Move { index: 0 }, "memory {memory}");
        }
    }

    #[test]
    fn an_earlier_landmark_out_of_view_is_not_walked_back_to() {
        let mut nav = Navigator::new(NavigatorConfig::default());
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
                ..NavigatorConfig::default()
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
    fn object_goal_overrides_only_their_fields() {
        let base = NavigatorConfig {
            reach_m: 2.5,
            ..NavigatorConfig::default()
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
            ..NavigatorConfig::default()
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
            ..NavigatorConfig::default()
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
            ..NavigatorConfig::default()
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
        let mut nav = Navigator::new(NavigatorConfig::default());
        nav.set_plan(&plan(&[("piano", Skill::Approach, &[])]));
        assert_eq!(
            nav.decide("a", &graph(vec![]), &[]).decision,
            Decision::Stop(StopReason::ChainDone)
        );
    }

    #[test]
    fn a_stop_before_the_end_of_the_chain_does_not_end_the_episode() {
        let mut nav = Navigator::new(NavigatorConfig::default());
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
            ..NavigatorConfig::default()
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
            ..NavigatorConfig::default()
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
        let mut nav = Navigator::new(NavigatorConfig::default());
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
        let mut nav = Navigator::new(NavigatorConfig::default());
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
        let mut nav = Navigator::new(NavigatorConfig::default());
        nav.set_plan(&p);
        assert_eq!(
            nav.decide("a", &graph(vec![]), &cands).decision,
            Decision::Stop(StopReason::Planned)
        );
        let mut nav = Navigator::new(NavigatorConfig {
            search_moves: 1,
            imagined_weight: 1.0,
            ..NavigatorConfig::default()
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

    #[test]
    fn config_validation_names_the_field() {
        let bad = NavigatorConfig {
            reach_m: f32::NAN,
            ..NavigatorConfig::default()
        };
        assert!(bad.validate().unwrap_err().contains("reach_m"));
        assert!(NavigatorConfig::default().validate().is_ok());
    }
}
