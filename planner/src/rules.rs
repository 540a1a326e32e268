//! The `rules` planner: offline, deterministic, the default (pure).
//!
//! It answers the three stages of the slow planner without a model. The instruction's
//! grammar ([`crate::grammar`]) gives the chain of steps and the goal (sentences and
//! clauses, landmarks, skills from their cue words, the Final Object Identifier); over
//! it, the planner:
//! 1. History: subgoals already reached (matched in order) are not repeated.
//! 2. World: landmarks the robot saw in order are passed, and a landmark that does not
//!    appear sends it back ([`crate::alignment`]).
//! 3. Each subgoal's imagined graph: the object as node 0, then (after the describing
//!    landmarks) the top-k co-occurring objects, star edges from node 0; for rooms, the
//!    room's typical objects.
//!
//! It returns the plan's body; [`crate::finish`] adds the usage (the tokens of the prompt
//! [`crate::prompt`] would send and of the JSON reply the plan corresponds to).

use crate::alignment::{align, Evidence, ProgressConfig, ProgressConfigError};
use crate::grammar::{Grammar, Step};
use crate::lexicon::Lexicon;
use crate::reply::{star_graph, PlanBody, MAX_CHAIN, MAX_IMAGINED, MAX_REASONING_CHARS};
use crate::route_prior::words;
use crate::stats::ObjectStats;
use crate::{PlanError, Planner, RequestError};
use serde::{Deserialize, Serialize};
use sfco_shared::labels::normalize;
use sfco_shared::msg::{PlanRequest, Skill, Subgoal, Waypoint, WorldView};
use std::sync::Arc;
use thiserror::Error;

/// Configuration of the rules planner.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RulesConfig {
    /// Co-occurring objects added to each imagined graph (besides the subgoal object).
    pub imagined_k: usize,
    /// Most subgoals in a chain (at most 16).
    pub max_chain: usize,
    /// How the robot's world moves the plan on ([`crate::alignment`]).
    pub progress: ProgressConfig,
    /// Quantile of the route prior given as the route's length ([`crate::route_prior`]; the
    /// plan has none when the statistics have no prior).
    pub route_quantile: f32,
    /// For a robot that describes what it sees ([`sfco_shared::msg::PlanOptions::places`]),
    /// a room's subgoal is the room by name instead of an object typical of it. Off by
    /// default: measured, it has not yet paid (docs/benchmark.md).
    pub rooms_by_name: bool,
}

impl Default for RulesConfig {
    fn default() -> Self {
        Self {
            imagined_k: 6,
            max_chain: MAX_CHAIN,
            progress: ProgressConfig::default(),
            route_quantile: 0.5,
            rooms_by_name: false,
        }
    }
}

/// What is wrong with a [`RulesConfig`].
#[derive(Debug, Clone, PartialEq, Error)]
pub enum RulesConfigError {
    #[error(
        "imagined_k = {0} is more than the {max} imagined labels a subgoal may have",
        max = MAX_IMAGINED
    )]
    ImaginedK(usize),
    #[error("max_chain = {0} must be between 2 and {max}", max = MAX_CHAIN)]
    MaxChain(usize),
    #[error("route_quantile = {0} must be between 0 and 1")]
    RouteQuantile(f32),
    #[error(transparent)]
    Progress(#[from] ProgressConfigError),
}

impl RulesConfig {
    /// Checks the limits (pure).
    pub fn validate(&self) -> Result<(), RulesConfigError> {
        if self.imagined_k > MAX_IMAGINED {
            return Err(RulesConfigError::ImaginedK(self.imagined_k));
        }
        if self.max_chain < 2 || self.max_chain > MAX_CHAIN {
            return Err(RulesConfigError::MaxChain(self.max_chain));
        }
        if !(0.0..=1.0).contains(&self.route_quantile) {
            return Err(RulesConfigError::RouteQuantile(self.route_quantile));
        }
        Ok(self.progress.validate()?)
    }
}

/// What the robot's world changes in a plan ([`RulesPlanner::read_world`]).
struct FromWorld<'r> {
    /// Steps passed (reached or seen).
    start: usize,
    /// The waypoint to go back to first.
    back: Option<&'r str>,
    /// The judgement, for the reasoning.
    note: String,
}

/// The rules planner.
#[derive(Debug, Clone)]
pub struct RulesPlanner {
    stats: Arc<ObjectStats>,
    cfg: RulesConfig,
    grammar: Grammar,
}

impl RulesPlanner {
    /// Builds the planner on statistics already loaded, with the shipped lexicon.
    pub fn new(stats: Arc<ObjectStats>, cfg: RulesConfig) -> Result<Self, PlanError> {
        Self::with_lexicon(stats, cfg, Arc::new(Lexicon::builtin().clone()))
    }

    /// Builds the planner on statistics already loaded and a lexicon of its own.
    pub fn with_lexicon(
        stats: Arc<ObjectStats>,
        cfg: RulesConfig,
        lex: Arc<Lexicon>,
    ) -> Result<Self, PlanError> {
        cfg.validate()?;
        let grammar = Grammar::new(stats.clone(), lex)?;
        Ok(Self {
            stats,
            cfg,
            grammar,
        })
    }

    pub fn stats(&self) -> &ObjectStats {
        &self.stats
    }

    pub fn config(&self) -> &RulesConfig {
        &self.cfg
    }

    fn imagined(&self, step: &Step) -> sfco_shared::msg::ImaginedGraph {
        let k = self.cfg.imagined_k;
        let mut labels: Vec<String> = Vec::new();
        let add = |l: &str, labels: &mut Vec<String>| {
            if labels.len() < k
                && l != step.object
                && !labels.iter().any(|x| x == l)
                && self.stats.contains(l)
            {
                labels.push(l.to_owned());
            }
        };
        for c in &step.context {
            add(c, &mut labels);
        }
        if let Some(objs) = step.room.as_ref().and_then(|r| self.stats.room_objects(r)) {
            for o in objs {
                add(o, &mut labels);
            }
        }
        for o in self.stats.top_cooccurring(&step.object, k + 2) {
            add(o, &mut labels);
        }
        star_graph(&step.object, labels)
    }

    /// The request's world, when the plan reads it: progress on, not ablated, and the
    /// robot has moved.
    fn world_of<'r>(&self, req: &'r PlanRequest) -> Option<&'r WorldView> {
        (self.cfg.progress.enabled && !req.options.no_world)
            .then_some(req.world.as_ref())
            .flatten()
            .filter(|w| w.visited.len() >= 2)
    }

    /// Information of a label in the training scans, in (0, 1]: `ln(V / n) / ln(V)` for
    /// a label seen from `n` of `V` viewpoints.
    fn information(&self, label: &str) -> f32 {
        let v = self.stats.sources().1.max(2) as f32;
        let n = self.stats.count(label).max(1) as f32;
        ((v / n).ln() / v.ln()).clamp(0.01, 1.0)
    }

    /// What shows a step's landmark: its object, and for a room its typical objects at
    /// half weight. Seeing is passing only for a landmark to go to, past or stop at:
    /// stairs to climb, a doorway to go through and a turn to make are passed when the
    /// navigator reports them reached.
    fn evidence(&self, step: &Step) -> Evidence {
        let skill = step.skill;
        if !matches!(step.skill, Skill::Approach | Skill::Forward | Skill::Stop) {
            return Evidence {
                labels: Vec::new(),
                skill,
            };
        }
        let mut labels = vec![(step.object.clone(), self.information(&step.object))];
        if let Some(objects) = step
            .room
            .as_deref()
            .and_then(|r| self.stats.room_objects(r))
        {
            for o in objects.iter().take(4) {
                if !labels.iter().any(|(l, _)| l == o) {
                    labels.push((o.clone(), 0.5 * self.information(o)));
                }
            }
        }
        Evidence { labels, skill }
    }

    /// The waypoint the robot last made progress at: the later of `aligned` (where the
    /// last landmark passed by sight was seen) and the last subgoal the navigator
    /// reached; the start when there is neither.
    fn anchor<'w>(&self, world: &'w WorldView, aligned: Option<usize>) -> Option<&'w Waypoint> {
        let aligned = aligned.and_then(|j| world.visited.get(j));
        let reached = world.reached.last().and_then(|r| {
            (world.visited.iter())
                .rfind(|w| w.id == r.waypoint && w.step.is_some_and(|s| s <= r.step))
        });
        match (aligned, reached) {
            (Some(a), Some(r)) => Some(if r.step > a.step { r } else { a }),
            (a, r) => a.or(r).or(world.visited.first()),
        }
    }

    /// What the robot's world changes in the plan of `steps`, the first `start` of them
    /// reached (see [`crate::alignment`]):
    /// - passed: the landmarks from `start` on, as long as each was seen, in order, and
    ///   after the last subgoal reached (what the robot saw before that shows the way to
    ///   it, not the landmarks after it);
    /// - the goal counts as found only when every landmark before it was: a goal-like
    ///   object near the start is most often another one;
    /// - with `patience_moves`, back to where the robot last made progress when the next
    ///   landmark has not appeared for that long.
    fn read_world<'r>(
        &self,
        req: &'r PlanRequest,
        world: &'r WorldView,
        steps: &[Step],
        start: usize,
    ) -> FromWorld<'r> {
        let evidence: Vec<Evidence> = steps.iter().map(|s| self.evidence(s)).collect();
        // The labels as the planner's own (a robot may send raw ones). The landmarks
        // after the subgoals reached come after them on the route: what the robot saw
        // before it reached the last one does not show them.
        let since = world.reached.last().map(|r| r.step);
        let before = |w: &Waypoint| matches!((w.step, since), (Some(at), Some(s)) if at < s);
        let labels: Vec<Vec<String>> = (world.visited.iter())
            .map(|w| {
                if before(w) {
                    Vec::new()
                } else {
                    w.labels.iter().map(|l| normalize(l)).collect()
                }
            })
            .collect();
        let a = align(&evidence, &labels, self.cfg.progress.min_match);
        let last = steps.len() - 1;
        let seen = start
            + a.matched[start..]
                .iter()
                .take_while(|m| m.is_some())
                .count();
        if seen > last {
            return FromWorld {
                start: last,
                back: None,
                note: format!(
                    " The {} was seen on the way: going to it.",
                    steps[last].object
                ),
            };
        }
        let mut out = FromWorld {
            start,
            back: None,
            note: String::new(),
        };
        let mut aligned = None;
        if seen > start {
            let names: Vec<&str> = steps[start..seen]
                .iter()
                .map(|s| s.object.as_str())
                .collect();
            out.note = format!(" Seen on the way: {}.", names.join(", "));
            aligned = a.matched[seen - 1].map(|(j, _)| j);
            out.start = seen;
        }
        let patience = self.cfg.progress.patience_moves;
        if patience == 0 || req.options.no_chain {
            return out;
        }
        let Some(anchor) = self.anchor(world, aligned) else {
            return out;
        };
        let now = world
            .visited
            .last()
            .and_then(|w| w.step)
            .unwrap_or(req.step);
        // Since the robot last stood there (it may have come back before).
        let left = (world.visited.iter())
            .filter(|w| w.id == anchor.id)
            .filter_map(|w| w.step)
            .max()
            .unwrap_or(now);
        if now.saturating_sub(left) >= patience && world.at.as_deref() != Some(anchor.id.as_str()) {
            out.note.push_str(&format!(
                " No {} since {}: back there for another way.",
                steps[out.start].object, anchor.id
            ));
            out.back = Some(anchor.id.as_str());
        }
        out
    }

    /// The plan body for a request (pure and deterministic).
    pub fn plan_body(&self, req: &PlanRequest) -> Result<PlanBody, PlanError> {
        if req.instruction.trim().is_empty() {
            return Err(PlanError::InvalidRequest(RequestError::EmptyInstruction));
        }
        let (mut steps, mut goal) = self.grammar.steps(&req.instruction);
        if req.options.places && self.cfg.rooms_by_name {
            crate::grammar::rooms_by_name(&mut steps, &mut goal);
        }
        // History: skip the subgoals already reached, matched in order.
        let mut start = 0;
        let mut reached: Vec<String> = Vec::new();
        for h in &req.history {
            let h = normalize(h);
            if let Some(k) = steps[start..].iter().position(|s| s.object == h) {
                // Never skip the final stop.
                if start + k + 1 < steps.len() {
                    start += k + 1;
                    reached.push(h);
                }
            }
        }
        // The world: landmarks seen along the way are passed; the goal seen is gone to;
        // a next landmark that does not appear sends the robot back.
        let mut back: Option<&str> = None;
        let mut judged = String::new();
        if let Some(world) = self.world_of(req) {
            let w = self.read_world(req, world, &steps, start);
            (start, back, judged) = (w.start, w.back, w.note);
        }
        steps.drain(..start);
        if steps.len() > self.cfg.max_chain {
            let last = steps.split_off(self.cfg.max_chain - 1);
            if let Some(stop) = last.into_iter().last() {
                steps.push(stop);
            }
        }
        if req.options.no_chain {
            steps.truncate(1);
        }
        let mut chain: Vec<Subgoal> = steps
            .iter()
            .map(|s| Subgoal {
                object: s.object.clone(),
                skill: s.skill,
                imagined: self.imagined(s),
            })
            .collect();
        if req.options.no_object_skill {
            for sg in &mut chain {
                sg.skill = Skill::Approach;
            }
        }
        if let Some(id) = back {
            // Room for it within max_chain, the final stop kept.
            if chain.len() >= self.cfg.max_chain {
                chain.remove(chain.len() - 2);
            }
            chain.insert(
                0,
                Subgoal {
                    object: id.to_owned(),
                    skill: Skill::Return,
                    imagined: star_graph(id, Vec::new()),
                },
            );
        }
        let mut reasoning = format!("The goal is the {goal}.");
        if !reached.is_empty() {
            reasoning.push_str(&format!(" Already reached: {}.", reached.join(", ")));
        }
        let plan_steps: Vec<String> = steps
            .iter()
            .map(|s| match &s.room {
                Some(r) if !s.phrase.contains(r.as_str()) => format!("{} (in the {r})", s.phrase),
                _ => s.phrase.clone(),
            })
            .collect();
        reasoning.push_str(&judged);
        reasoning.push_str(&format!(" Plan: {}.", plan_steps.join("; then ")));
        let reasoning: String = reasoning.chars().take(MAX_REASONING_CHARS).collect();
        let route_m = self.route_estimate(&req.instruction);
        Ok(PlanBody {
            goal,
            reasoning,
            chain,
            route_m,
        })
    }
}

impl Planner for RulesPlanner {
    fn name(&self) -> &str {
        "rules"
    }

    /// The `route_quantile` of the route prior for an instruction of this many words,
    /// in whole decimetres (an estimate, not a measurement).
    fn route_estimate(&self, instruction: &str) -> Option<f32> {
        (self.stats.route())
            .metres(words(instruction), self.cfg.route_quantile)
            .map(|m| (m * 10.0).round() / 10.0)
    }

    fn plan(&self, req: &PlanRequest) -> Result<PlanBody, PlanError> {
        self.plan_body(req)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    use crate::testkit::{body, chain, has, request, tiny, tiny_stats};
    use Skill::*;

    /// A request whose world is the given visits, in order, the robot at the last one.
    fn with_world(instruction: &str, visits: &[&[&str]]) -> PlanRequest {
        use sfco_shared::msg::{Waypoint, WorldView};
        let mut req = request(instruction);
        let visited: Vec<Waypoint> = (visits.iter().enumerate())
            .map(|(i, labels)| Waypoint {
                id: format!("w{i}"),
                step: Some(i as u32),
                labels: labels.iter().map(|l| (*l).to_owned()).collect(),
                ..Waypoint::default()
            })
            .collect();
        req.step = visits.len().saturating_sub(1) as u32;
        req.world = Some(WorldView {
            at: visited.last().map(|w| w.id.clone()),
            visited,
            frontier: vec![],
            reached: vec![],
        });
        req
    }

    fn planned(p: &RulesPlanner, req: &PlanRequest) -> Vec<(Skill, String)> {
        (p.plan(req).unwrap().chain.into_iter())
            .map(|s| (s.skill, s.object))
            .collect()
    }

    #[test]
    fn landmarks_seen_in_order_are_passed_and_the_goal_after_them_is_gone_to() {
        let p = tiny();
        let text = "Walk past the sofa, go to the bed and stop at the toilet.";
        let plain = chain(text);
        assert_eq!(
            plain.first().map(|(_, o)| o.as_str()),
            Some("sofa"),
            "{plain:?}"
        );
        // The sofa was seen after the start: the plan goes on from the bed.
        let req = with_world(text, &[&[], &["sofa"]]);
        let c = planned(&p, &req);
        assert_eq!(c.first().map(|(_, o)| o.as_str()), Some("bed"), "{c:?}");
        assert_eq!(c.last(), plain.last());
        // Everything seen, in order: only the final stop is left.
        let c = planned(&p, &with_world(text, &[&["sofa"], &["bed"], &["toilet"]]));
        assert_eq!(c, vec![(Stop, "toilet".to_owned())]);
        // The goal seen before the landmarks that lead to it: another toilet.
        let c = planned(&p, &with_world(text, &[&["toilet"], &[]]));
        assert_eq!(c, plain);
        // Seen out of order (the bed before the sofa): only the sofa is passed.
        let c = planned(&p, &with_world(text, &[&["bed"], &["sofa"]]));
        assert_eq!(c.first().map(|(_, o)| o.as_str()), Some("bed"), "{c:?}");
        // Without the world (the ablation), or before the first move, nothing changes.
        let mut req = with_world(text, &[&["sofa"], &["bed"], &["toilet"]]);
        req.options.no_world = true;
        assert_eq!(planned(&p, &req), plain);
        assert_eq!(planned(&p, &with_world(text, &[&["sofa", "bed"]])), plain);
    }

    #[test]
    fn what_was_seen_before_the_last_subgoal_reached_does_not_pass_the_landmarks_after_it() {
        let p = tiny();
        let text = "Walk past the sofa, go to the bed and stop at the toilet.";
        // The bed and a toilet seen from the start; the sofa reached at step 2.
        let world = |after: &[&str]| {
            let mut req = with_world(text, &[&["bed", "toilet"], &[], &["sofa"], after]);
            req.history = vec!["sofa".into()];
            if let Some(w) = req.world.as_mut() {
                w.reached = vec![sfco_shared::msg::Reached {
                    object: "sofa".into(),
                    waypoint: "w2".into(),
                    step: 2,
                }];
            }
            req
        };
        // Without the world: the rest of the chain after the sofa.
        let mut blind = world(&[]);
        blind.options.no_world = true;
        let rest = planned(&p, &blind);
        assert_eq!(
            rest.first().map(|(_, o)| o.as_str()),
            Some("bed"),
            "{rest:?}"
        );
        // The start's bed and toilet were seen before the sofa was reached: they do not
        // show the bed and the toilet after it.
        assert_eq!(planned(&p, &world(&[])), rest);
        // The bed seen after the sofa is passed.
        assert_eq!(planned(&p, &world(&["bed"])), rest[1..].to_vec());
    }

    #[test]
    fn stairs_in_sight_are_not_stairs_climbed() {
        let p = tiny();
        let text = "Go up the stairs and stop at the bed.";
        let plain = chain(text);
        assert!(has(&plain, Up, "stairs"), "{plain:?}");
        let c = planned(&p, &with_world(text, &[&["stairs"], &["stairs", "bed"]]));
        assert_eq!(c, plain);
    }

    #[test]
    fn a_landmark_that_does_not_appear_sends_the_robot_back() {
        let cfg = RulesConfig {
            progress: ProgressConfig {
                patience_moves: 2,
                ..ProgressConfig::default()
            },
            ..RulesConfig::default()
        };
        let p = RulesPlanner::new(Arc::new(tiny_stats()), cfg).unwrap();
        let text = "Walk past the sofa, go to the bed and stop at the toilet.";
        // Sofa seen at w1, then two moves without a bed: back to w1, then the bed.
        let c = planned(&p, &with_world(text, &[&[], &["sofa"], &[], &[]]));
        assert_eq!(c[0], (Return, "w1".to_owned()), "{c:?}");
        assert_eq!(c[1].1, "bed", "{c:?}");
        // One move only: patience.
        let c = planned(&p, &with_world(text, &[&[], &["sofa"], &[]]));
        assert_eq!(c[0].1, "bed", "{c:?}");
        // Back at w1 after trying a branch: the count starts again.
        let mut req = with_world(text, &[&[], &["sofa"], &[], &[], &["sofa"]]);
        if let Some(w) = req.world.as_mut() {
            w.visited[4].id = "w1".into();
            w.at = Some("w1".into());
        }
        let c = planned(&p, &req);
        assert_eq!(c[0].1, "bed", "{c:?}");
        // A full chain keeps its final stop; no_chain asks for one subgoal, not a return.
        let short = RulesConfig {
            max_chain: 2,
            ..p.config().clone()
        };
        let p2 = RulesPlanner::new(Arc::new(tiny_stats()), short).unwrap();
        let req = with_world(text, &[&[], &["sofa"], &[], &[]]);
        let c = planned(&p2, &req);
        assert_eq!(
            c,
            vec![(Return, "w1".to_owned()), (Stop, "toilet".to_owned())]
        );
        let mut one = req.clone();
        one.options.no_chain = true;
        assert_eq!(planned(&p, &one).len(), 1);
        assert_ne!(planned(&p, &one)[0].0, Return);
        // Off by default.
        let c = planned(&tiny(), &with_world(text, &[&[], &["sofa"], &[], &[]]));
        assert_eq!(c[0].1, "bed", "{c:?}");
    }

    #[test]
    fn the_plan_carries_the_route_prior_when_the_statistics_have_one() {
        use crate::route_prior::RoutePrior;
        assert_eq!(body("Stop at the bed.").route_m, None);
        let prior = RoutePrior::fit((0..=10).map(|i| (4, i as f32)));
        let stats = tiny_stats().with_route(prior);
        let p = RulesPlanner::new(Arc::new(stats), RulesConfig::default()).unwrap();
        assert_eq!(
            p.plan(&request("Stop at the bed.")).unwrap().route_m,
            Some(5.0)
        );
        // The same estimate without planning, for an edge whose cloud gives none; a
        // planner without a prior cannot say.
        assert_eq!(p.route_estimate("Stop at the bed."), Some(5.0));
        assert_eq!(tiny().route_estimate("Stop at the bed."), None);
    }

    #[test]
    fn config_validation() {
        assert!(RulesConfig::default().validate().is_ok());
        assert_eq!(
            RulesConfig {
                imagined_k: 17,
                ..Default::default()
            }
            .validate(),
            Err(RulesConfigError::ImaginedK(17))
        );
        assert_eq!(
            RulesConfig {
                max_chain: 1,
                ..Default::default()
            }
            .validate(),
            Err(RulesConfigError::MaxChain(1))
        );
        assert!(RulesConfig {
            max_chain: 17,
            ..Default::default()
        }
        .validate()
        .is_err());
        let e = RulesConfig {
            route_quantile: 1.5,
            ..Default::default()
        }
        .validate()
        .unwrap_err();
        assert_eq!(
            e.to_string(),
            "route_quantile = 1.5 must be between 0 and 1"
        );
        let e = RulesConfig {
            progress: ProgressConfig {
                min_match: 0.0,
                ..ProgressConfig::default()
            },
            ..Default::default()
        }
        .validate()
        .unwrap_err();
        assert_eq!(e.to_string(), "progress.min_match must be in (0, 1], got 0");
        let cfg: RulesConfig = serde_json::from_str(r#"{"imagined_k": 3}"#).unwrap();
        assert_eq!(
            cfg,
            RulesConfig {
                imagined_k: 3,
                ..RulesConfig::default()
            }
        );
        assert!(serde_json::from_str::<RulesConfig>(r#"{"k": 3}"#).is_err());
    }
}
