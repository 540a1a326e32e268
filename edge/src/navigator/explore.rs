//! Stage 4, exploration: the score of a way on, and the way on taken when the active
//! subgoal's object is not in view.

use super::select::Active;
use super::{Navigator, NavigatorConfig};
use crate::topo::{planar, Frontier, MapObject};
use sfco_shared::graph::{wrap_angle, PerceivedGraph, PerceivedObject};
use sfco_shared::msg::{Candidate, Subgoal};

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

impl Navigator {
    /// The candidate to move to when exploring on the active subgoal: towards the best
    /// frontier of the map with `memory` (when one is reachable through a current
    /// candidate), otherwise the best current candidate. Leaves the scores in
    /// `self.scores`.
    pub(super) fn explore(
        &mut self,
        a: &Active,
        g: &PerceivedGraph,
        cands: &[Candidate],
    ) -> Option<usize> {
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
    /// (see `in_view`), its own view labels (with the rooms its caption names) and the
    /// words of its caption; its clutter, the perceived objects within
    /// `near_candidate_m` of it.
    fn explore_candidates(
        &mut self,
        scorer: &ExploreScorer,
        g: &PerceivedGraph,
        cands: &[Candidate],
    ) -> Option<usize> {
        let near = self.cfg.near_candidate_m;
        let scored: Vec<(f32, usize)> = (cands.iter().enumerate())
            .map(|(i, c)| {
                // The caption's words are read here only, where they are scored.
                let words = caption_words(c);
                let way = WayOn {
                    bearing_rad: c.bearing_rad,
                    labels: (g.objects.iter())
                        .filter(|o| self.in_view(o, c))
                        .map(|o| o.label.as_str())
                        .chain(c.view_labels.iter().map(String::as_str))
                        .chain(words.iter().map(String::as_str))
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

/// The [`word_labels`](sfco_planner::places::word_labels) of a candidate's caption that
/// are not among its view labels already, in order.
fn caption_words(c: &Candidate) -> Vec<String> {
    let Some(text) = c.scene.as_deref() else {
        return Vec::new();
    };
    let mut words = sfco_planner::places::word_labels(text);
    words.retain(|w| !c.view_labels.contains(w));
    words
}

/// The candidate index of the highest finite score; ties to the smaller candidate id.
pub(super) fn best_candidate(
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
mod tests {
    use super::*;
    use crate::fixtures::{cand, obj};
    use crate::navigator::fixtures::*;
    use crate::navigator::{Decision, NavigatorConfig};
    use sfco_shared::msg::Skill;

    #[test]
    fn a_candidate_is_scored_on_the_words_of_its_caption() {
        let mut nav = navigator(NavigatorConfig {
            memory: false,
            ..policy_cfg()
        });
        nav.set_plan(&plan(&[
            ("refrigerator", Skill::Approach, &[]),
            ("refrigerator", Skill::Stop, &[]),
        ]));
        // Two ways on alike but for the caption of the second (the fridge is nowhere
        // perceived): the caption's words lead.
        let mut cands = [cand("plain", 0.4, 2.0, 0.0), cand("said", -0.4, 2.0, 0.0)];
        cands[1].scene = Some("a kitchen with a stove and a fridge".into());
        let s = nav.decide("a", &graph(vec![]), &cands);
        assert_eq!(s.decision, Decision::Move { index: 1 });
        let words = caption_words(&cands[1]);
        assert!(words.iter().any(|w| w == "refrigerator"), "{words:?}");
        assert!(caption_words(&cands[0]).is_empty());
        // A word already among the view labels is not read twice.
        cands[1].view_labels = vec!["stove".into()];
        assert!(!caption_words(&cands[1]).iter().any(|w| w == "stove"));
    }

    #[test]
    fn the_first_move_pays_no_path_cost_later_moves_do() {
        let mut nav = navigator(policy_cfg());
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
    fn explores_towards_imagined_objects_and_avoids_revisits() {
        let mut nav = navigator(NavigatorConfig {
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
        let mut plain = navigator(NavigatorConfig {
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
    fn exploring_looks_ahead_along_the_chain_and_keeps_going_forward() {
        let mut nav = navigator(policy_cfg());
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
        let mut nav = navigator(policy_cfg());
        nav.set_plan(&plan(&[("doorway", Skill::Through, &[])]));
        let cands = [cand("back", 3.0, 2.0, 0.0), cand("ahead", 0.2, 2.0, 0.0)];
        assert_eq!(
            nav.decide("a", &graph(vec![]), &cands).decision,
            Decision::Move { index: 1 }
        );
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
    fn a_step_reports_the_scores_of_what_it_explored() {
        let p = plan(&[("sofa", Skill::Approach, &[]), ("sofa", Skill::Stop, &[])]);
        let cands = [cand("ahead", 0.0, 2.0, 0.0), cand("left", 1.0, 2.0, 0.0)];
        // Without memory: the current candidates, by the forward term alone.
        let mut nav = navigator(NavigatorConfig {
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
        let mut nav = navigator(policy_cfg());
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
}
