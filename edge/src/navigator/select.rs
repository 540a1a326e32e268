//! Stage 2, subgoal selection: the subgoal to act on, and the move budget that gives a
//! subgoal up (pacing).

use super::Navigator;
use sfco_shared::msg::{Skill, Subgoal};

/// The subgoal stage 2 selected, as the skill policies read it.
#[derive(Debug, Clone)]
pub(super) struct Active {
    pub(super) subgoal: Subgoal,
    /// Its object, normalised ("" for none).
    pub(super) target: String,
    /// The skill acted on: with `stop_only_at_end`, a `stop` before the end of the chain
    /// acts as `approach`.
    pub(super) skill: Skill,
}

impl Navigator {
    /// The subgoal to act on, after giving up (popping) those that have used their move
    /// budget; `None` when the chain has run out.
    pub(super) fn select_subgoal(&mut self, reached: &mut Vec<String>) -> Option<Active> {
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
}

#[cfg(test)]
mod tests {
    use crate::fixtures::cand;

    use crate::navigator::fixtures::*;
    use crate::navigator::{Decision, Learned, Navigator, NavigatorConfig};
    use sfco_shared::msg::{Skill, StopReason};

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
            let mut nav = navigator(NavigatorConfig {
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
        use crate::pacing::subgoals_before_stop;
        let prior = Learned::embedded().pacing;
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
        let mut nav = navigator(cfg.clone());
        assert_eq!(nav.pace_budget(), None);
        nav.set_plan(&plan(&long));
        let budget = prior.budget(subgoals_before_stop(long.len()));
        assert_eq!(nav.pace_budget(), Some(budget));
        // A re-plan with a shorter chain keeps the route's budget.
        nav.set_plan(&plan(&long[2..]));
        assert_eq!(nav.pace_budget(), Some(budget));
        // A fixed budget wins over the prior; neither: not paced by moves.
        let mut fixed = navigator(NavigatorConfig {
            pace_moves: 5,
            ..cfg.clone()
        });
        fixed.set_plan(&plan(&long));
        assert_eq!(fixed.pace_budget(), Some(5));
        let mut off = navigator(NavigatorConfig {
            pace_prior: false,
            ..cfg.clone()
        });
        off.set_plan(&plan(&long));
        assert_eq!(off.pace_budget(), None);
        // The prior is the one the navigator was made with.
        let mut own = (*prior).clone();
        own.groups.iter_mut().for_each(|g| g.moves = budget + 3);
        let learned = Learned {
            pacing: std::sync::Arc::new(own),
            ..Learned::embedded()
        };
        let mut refit = Navigator::new(cfg, learned);
        refit.set_plan(&plan(&long));
        assert_eq!(refit.pace_budget(), Some(budget + 3));
        // The route defaults pace by the prior, object-goal tasks not at all.
        let d = NavigatorConfig::default();
        assert!(d.pace_prior && d.pace_moves == 0);
        let og = d.object_goal();
        assert!(!og.pace_prior && og.pace_moves == 0 && !og.pace_from_plan);
    }

    #[test]
    fn replanning_the_same_subgoal_keeps_its_progress() {
        let cfg = NavigatorConfig {
            max_moves_per_subgoal: 2,
            ..policy_cfg()
        };
        let p = plan(&[("piano", Skill::Approach, &[]), ("piano", Skill::Stop, &[])]);
        let cands = [cand("x", 0.0, 2.0, 0.0), cand("y", 1.0, 2.0, 0.0)];
        let mut nav = navigator(cfg.clone());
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
        let mut nav = navigator(NavigatorConfig {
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
    fn subgoal_selection_gives_up_spent_subgoals_but_never_the_final_stop() {
        let mut nav = navigator(NavigatorConfig {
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
            let mut nav = navigator(NavigatorConfig {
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
        let mut nav = navigator(policy_cfg());
        assert!(nav.select_subgoal(&mut Vec::new()).is_none());
    }
}
