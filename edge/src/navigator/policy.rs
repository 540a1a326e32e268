//! Stage 3, the skill policies: what the active subgoal's skill does with what is in view.

use super::explore::best_candidate;
use super::select::Active;
use super::Navigator;
use crate::topo::planar;
use sfco_shared::graph::{wrap_angle, PerceivedGraph, PerceivedObject};
use sfco_shared::msg::{Candidate, Skill};
use std::f32::consts::FRAC_PI_2;

/// What a skill policy (stage 3) decided for the active subgoal.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Action {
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

impl Navigator {
    pub(super) fn policy(&mut self, a: &Active, g: &PerceivedGraph, cands: &[Candidate]) -> Action {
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
                .and_then(|o| self.nearer(o.position_m, cands)),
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
            Some(o)
                if o.dist_m > self.cfg.reach_m && self.nearer(o.position_m, cands).is_some() =>
            {
                Action::move_to(self.nearer(o.position_m, cands))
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

    pub(super) fn goal_in_reach(&self, g: &PerceivedGraph) -> bool {
        g.nearest(&self.goal)
            .is_some_and(|o| o.dist_m <= self.cfg.reach_m)
    }

    pub(super) fn visit_count(&self, id: &str) -> u32 {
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

    /// [`Self::towards`], but only a candidate nearer to `p` than the robot is: the final
    /// `stop` closes in on its object and never walks away from it.
    fn nearer(&self, p: [f32; 3], cands: &[Candidate]) -> Option<usize> {
        let here = planar([0.0; 3], p);
        self.towards(p, cands)
            .filter(|&i| planar(cands[i].position_m, p) < here)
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
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fixtures::{cand, obj};
    use crate::navigator::fixtures::*;
    use crate::navigator::{Decision, NavigatorConfig};
    use sfco_shared::msg::{Skill, StopReason};

    #[test]
    fn approaches_a_seen_object_then_stops_when_reached() {
        let mut nav = navigator(policy_cfg());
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
        let mut nav = navigator(policy_cfg());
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
        let mut nav = navigator(policy_cfg());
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
        let mut nav = navigator(policy_cfg());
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
        let mut nav = navigator(policy_cfg());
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
        let mut nav = navigator(policy_cfg());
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
        let mut nav = navigator(policy_cfg());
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
            let mut nav = navigator(NavigatorConfig {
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
        let mut nav = navigator(policy_cfg());
        nav.set_plan(&stop_at_sink);
        let near = [cand("b", 0.0, 1.5, 0.0)];
        let s = nav.decide("a", &graph(vec![obj("sink", 0.0, 0.8)]), &near);
        assert_eq!(s.decision, Decision::Stop(StopReason::Planned));
    }

    #[test]
    fn told_to_go_to_the_fridge_the_robot_closes_in_and_never_walks_away() {
        let stop_at_fridge = plan(&[("refrigerator", Skill::Stop, &[])]);
        let cfg = NavigatorConfig::default();
        assert_eq!(cfg.reach_m, 1.0, "a robot's reach");
        // The fridge 2.1 m ahead and in view; b brings the robot to 0.7 m of it, c (to
        // the side) takes it further away.
        let fridge = || graph(vec![obj("refrigerator", 0.0, 2.1)]);
        let ways = [cand("c", 1.6, 2.0, 0.0), cand("b", 0.0, 1.4, 0.0)];
        for memory in [false, true] {
            let mut nav = navigator(NavigatorConfig {
                memory,
                ..policy_cfg()
            });
            nav.set_plan(&stop_at_fridge);
            let s = nav.decide("a", &fridge(), &ways);
            assert_eq!(s.decision, Decision::Move { index: 1 }, "memory {memory}");
            // Only a way that takes it further from the fridge: it stops where it is.
            let mut nav = navigator(NavigatorConfig {
                memory,
                ..policy_cfg()
            });
            nav.set_plan(&stop_at_fridge);
            let s = nav.decide("a", &fridge(), &ways[..1]);
            assert_eq!(
                s.decision,
                Decision::Stop(StopReason::Planned),
                "memory {memory}"
            );
        }
    }

    #[test]
    fn with_memory_the_final_stop_goes_on_to_a_goal_out_of_view() {
        let stop_at_sink = plan(&[("sink", Skill::Stop, &[])]);
        for memory in [true, false] {
            let mut nav = navigator(NavigatorConfig {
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
    fn a_final_stop_after_turning_from_its_object_does_not_walk_back() {
        let mut nav = navigator(policy_cfg());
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
        let mut nav = navigator(policy_cfg());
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
        let mut nav = navigator(policy_cfg());
        nav.set_plan(&plan(chain));
        let s = nav.decide("a", &graph(vec![]), &[wall.clone(), corridor.clone()]);
        assert_eq!(s.decision, Decision::Move { index: 1 });
        // Underway (after a first move for another subgoal) forward is straight on.
        let mut nav = navigator(policy_cfg());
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
    fn an_earlier_landmark_out_of_view_is_not_walked_back_to() {
        let mut nav = navigator(policy_cfg());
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
    fn a_stop_before_the_end_of_the_chain_does_not_end_the_episode() {
        let mut nav = navigator(policy_cfg());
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
        let mut nav = navigator(NavigatorConfig {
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
    fn the_final_stop_searches_for_an_unseen_goal_when_asked() {
        let p = plan(&[("sink", Skill::Stop, &["sink", "towel"])]);
        let cands = [cand("x", 0.0, 2.0, 0.0), cand("y", 1.5, 2.0, 0.0)];
        let mut nav = navigator(policy_cfg());
        nav.set_plan(&p);
        assert_eq!(
            nav.decide("a", &graph(vec![]), &cands).decision,
            Decision::Stop(StopReason::Planned)
        );
        let mut nav = navigator(NavigatorConfig {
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
}
