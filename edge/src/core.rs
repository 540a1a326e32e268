//! One robot's episode: bridge + navigator + the trigger rule, as a pure state machine.
//!
//! The async shell ([`crate::app`]) feeds it observations and plan replies and carries
//! out what it returns; nothing in here blocks, sleeps or reads a clock (the shell passes
//! durations in), so a plan request never stalls the control loop: it is returned as data
//! and answered later through [`EpisodeCore::on_plan`].
//!
//! Per step (Algorithm 2): build `G^p_t`, push it with the active subgoal's `G^i_t` into
//! the bridge, and when `C_t <= tau` ask for a plan (at most once per step). While a
//! request is pending the [`PendingPolicy`] decides: `wait` holds the step until the plan
//! arrives (the paper), `continue` keeps executing the current chain.
//!
//! Under `wait` a run is deterministic whatever the network timing: an observation that
//! arrives while a request is pending is not looked at (not even by the bridge) until the
//! reply is in, so every step sees the same plan state. `continue` trades that for never
//! holding an action.

use crate::navigator::{Decision, Navigator, NavigatorConfig, ObjectGoalConfig};
use serde::{Deserialize, Serialize};
use sfco_shared::align::{BoundKind, Bridge, BridgeReport};
use sfco_shared::candidates;
use sfco_shared::graph::PerceivedGraph;
use sfco_shared::msg::{
    Action, ActionKind, Candidates, Detections, EpisodeReport, Plan, PlanOptions, PlanRequest,
    SeenObject, StepMark, StopReason, Task, TaskKind, Telemetry, Trigger, MAX_TRACE,
};

/// What the edge does while a plan request is outstanding.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PendingPolicy {
    /// Hold the action until the plan arrives (Algorithm 2).
    #[default]
    Wait,
    /// Keep executing the current chain; switch when the plan arrives.
    Continue,
}

/// Settings of the pure core.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CoreConfig {
    /// Confidence threshold `tau`: plan when `C_t <= tau` (1.0: every step).
    pub tau: f64,
    pub bound: BoundKind,
    pub pending: PendingPolicy,
    pub options: PlanOptions,
    /// Perceived objects sent to the planner, nearest first.
    pub max_seen_in_request: usize,
    /// The navigator for route instructions ([`TaskKind::R2r`]).
    pub navigator: NavigatorConfig,
    /// The navigator for object-goal instructions ([`TaskKind::Reverie`]), which name
    /// where to end but not how to get there.
    pub object_goal: ObjectGoalConfig,
    /// What goes into the bridge's graphs, and when it may trigger.
    pub bridge: BridgeConfig,
}

/// When the bridge's time nodes start over.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Restart {
    /// Never: the whole episode is one history (the paper).
    #[default]
    Episode,
    /// At every plan received: the evidence is about the plan being followed.
    Plan,
    /// At every subgoal switch: the evidence is about the subgoal being walked to.
    Subgoal,
}

/// The inputs of the bridge and the evidence the trigger needs.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BridgeConfig {
    /// Only perceived objects within this distance go into `G^p_t`, metres (0: all
    /// that were detected).
    pub perceived_within_m: f32,
    /// When the history restarts.
    pub restart: Restart,
    /// What `G^i_t` holds.
    pub imagined: ImaginedSource,
    /// A low-confidence request needs at least this many steps seen by the bridge since
    /// the last plan arrived (0: none). Right after a plan the bridge has one time node,
    /// no pairs and `C_t = 0`: that says nothing about the plan. `tau = 1.0` (plan every
    /// step, SF-Nav) ignores it.
    pub min_evidence_steps: u32,
    /// The progress term of the trigger's confidence (0: off, the paper's bridge
    /// alone). With an estimate of the route's length (the plan's [`Plan::route_m`], else
    /// the edge's own, [`EpisodeCore::with_route_estimate`]), the trigger's `C_t` is
    /// `min(C_bridge, exp(-(d / (s route_m))^2))`, `d` the metres travelled and `s` this
    /// scale: a robot that has gone its route's length without stopping is likely lost,
    /// whatever it sees. A vacuous bound (`bound = 1`, `C_bridge
    /// = 0`: not enough agreement to say anything) abstains then, so the robot does not
    /// call at the start only because it has seen little yet.
    ///
    /// [`Plan::route_m`]: sfco_shared::msg::Plan::route_m
    pub progress_scale: f32,
}

impl Default for BridgeConfig {
    fn default() -> Self {
        BridgeConfig {
            perceived_within_m: 0.0,
            restart: Restart::Episode,
            min_evidence_steps: 2,
            imagined: ImaginedSource::Subgoal,
            progress_scale: 1.0,
        }
    }
}

/// Where the bridge's imagined graph comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ImaginedSource {
    /// The active subgoal's imagined graph (its object and the objects the planner
    /// expects near it; the paper).
    #[default]
    Subgoal,
    /// The landmarks still ahead: the objects of the active subgoal and of every later
    /// one in the chain.
    Chain,
}

impl Default for CoreConfig {
    fn default() -> Self {
        CoreConfig {
            tau: 0.85,
            bound: BoundKind::Paper,
            pending: PendingPolicy::Wait,
            options: PlanOptions::default(),
            max_seen_in_request: 24,
            navigator: NavigatorConfig::default(),
            object_goal: ObjectGoalConfig::default(),
            bridge: BridgeConfig::default(),
        }
    }
}

impl CoreConfig {
    pub fn validate(&self) -> Result<(), String> {
        if !(0.0..=1.0).contains(&self.tau) {
            return Err(format!("tau must lie in [0, 1], got {}", self.tau));
        }
        let within = self.bridge.perceived_within_m;
        if !(within.is_finite() && within >= 0.0) {
            return Err(format!(
                "bridge.perceived_within_m must be a distance >= 0, got {within}"
            ));
        }
        let scale = self.bridge.progress_scale;
        if !(scale.is_finite() && scale >= 0.0) {
            return Err(format!(
                "bridge.progress_scale must be a number >= 0 (0: off), got {scale}"
            ));
        }
        self.navigator.validate()?;
        self.object_goal
            .apply(&self.navigator)
            .validate()
            .map_err(|e| e.replace("navigator.", "object_goal."))
    }
}

pub use sfco_shared::trace::{DecisionTrace, PlanSource};

/// What the shell must do after a call into the core.
#[derive(Debug, Clone, Default)]
pub struct Effects {
    /// Send this plan request (without waiting for it).
    pub request: Option<PlanRequest>,
    /// Publish this action.
    pub action: Option<Action>,
    /// Publish this telemetry record.
    pub telemetry: Option<Telemetry>,
    /// The episode ended: publish this report.
    pub report: Option<EpisodeReport>,
    /// `action` repeats the answer to an observation seen before (the robot re-sent it,
    /// so the first action was probably lost).
    pub resent: bool,
}

struct Held {
    graph: PerceivedGraph,
    cands: Candidates,
    report: BridgeReport,
    triggered: bool,
}

pub struct EpisodeCore {
    cfg: CoreConfig,
    task: Task,
    bridge: Bridge,
    /// Steps the bridge saw since the last plan arrived.
    since_plan: u32,
    /// The subgoals reached so far, with where and when (for the plan request's world).
    reached: Vec<sfco_shared::msg::Reached>,
    /// The bridge starts over at its next step.
    restart_due: bool,
    /// The subgoal (chain position and object) the bridge's last step was made under.
    bridge_subgoal: Option<(usize, String)>,
    nav: Navigator,
    history: Vec<String>,
    next_request: u64,
    pending: Option<u64>,
    /// The last action, re-sent when its observation comes again.
    last_action: Option<Action>,
    /// Step at which the chain ran out and a new one was asked for (once per step).
    exhausted_at: Option<u32>,
    /// An observation that arrived while a request was pending, not yet processed.
    queued: Option<(Detections, Candidates)>,
    /// The initial plan request went out (with the first observation).
    initial_asked: bool,
    /// A processed step waiting for the plan it triggered.
    held: Option<Held>,
    last_step: Option<u32>,
    done: bool,
    report: EpisodeReport,
    /// `G^p_t` of the step acted on last (read by the recorder).
    last_graph: PerceivedGraph,
    /// Recording only: the last decision's trace, kept once [`EpisodeCore::keep_trace`].
    trace: Option<DecisionTrace>,
    keep_trace: bool,
}

impl EpisodeCore {
    /// Starts an episode. The initial plan request goes out with the first observation
    /// ([`Self::on_observation`]), so the planner sees what the robot sees from where it
    /// starts (Algorithm 2, line 3).
    pub fn start(cfg: CoreConfig, task: Task, first_request_id: u64) -> Self {
        let report = EpisodeReport {
            robot: task.robot.clone(),
            episode: task.episode.clone(),
            ..EpisodeReport::default()
        };
        EpisodeCore {
            bridge: Bridge::new(cfg.bound),
            since_plan: 0,
            reached: Vec::new(),
            restart_due: false,
            bridge_subgoal: None,
            nav: Navigator::new(match task.kind {
                TaskKind::R2r => cfg.navigator.clone(),
                TaskKind::Reverie => cfg.object_goal.apply(&cfg.navigator),
            }),
            cfg,
            task,
            history: Vec::new(),
            next_request: first_request_id,
            pending: None,
            last_action: None,
            exhausted_at: None,
            queued: None,
            initial_asked: false,
            held: None,
            last_step: None,
            done: false,
            report,
            last_graph: PerceivedGraph::default(),
            trace: None,
            keep_trace: false,
        }
    }

    /// The edge's own estimate of the route's length, metres (its local planner's; see
    /// [`sfco_planner::Planner::route_estimate`]), for a plan that carries none: an LLM
    /// may leave `route_m` out, and the progress term and plan pacing then use this.
    pub fn with_route_estimate(mut self, route_m: Option<f32>) -> Self {
        self.nav.set_route_estimate(route_m);
        self
    }

    pub fn task(&self) -> &Task {
        &self.task
    }

    pub fn is_done(&self) -> bool {
        self.done
    }

    pub fn pending(&self) -> Option<u64> {
        self.pending
    }

    /// `G^p_t` of the step acted on last (empty before the first step).
    pub fn last_graph(&self) -> &PerceivedGraph {
        &self.last_graph
    }

    /// The subgoal being executed now (after the last step's decision), if any.
    pub fn current_subgoal(&self) -> Option<&sfco_shared::msg::Subgoal> {
        self.nav.current()
    }

    /// Keep a [`DecisionTrace`] of every step from now on (the recorder asks; decisions
    /// do not change).
    pub fn keep_trace(&mut self) {
        self.keep_trace = true;
        self.nav.keep_scores(true);
    }

    /// The trace of the step acted on last (None unless [`Self::keep_trace`]).
    pub fn last_trace(&self) -> Option<&DecisionTrace> {
        self.trace.as_ref()
    }

    pub fn config(&self) -> &CoreConfig {
        &self.cfg
    }

    /// Id the next plan request will carry.
    pub fn next_request_id(&self) -> u64 {
        self.next_request
    }

    /// The initial plan request, with the first observation: the objects in view and
    /// the memory as it will be once the observation is taken in. The observation
    /// itself waits for the plan.
    fn ask_initial(&mut self, det: &Detections, cands: &Candidates) -> PlanRequest {
        let (graph, _) = PerceivedGraph::from_detections(det);
        let (valid, _) = candidates::sanitize(cands.candidates.clone());
        let world = self.nav.world_seeing(&cands.at, &graph, &valid);
        self.initial_asked = true;
        self.request_with(det.step, Trigger::Initial, &graph, world)
    }

    fn request(&mut self, step: u32, trigger: Trigger, g: &PerceivedGraph) -> PlanRequest {
        let world = self.nav.world();
        self.request_with(step, trigger, g, world)
    }

    fn request_with(
        &mut self,
        step: u32,
        trigger: Trigger,
        g: &PerceivedGraph,
        world: Option<sfco_shared::msg::WorldView>,
    ) -> PlanRequest {
        let id = self.next_request;
        self.next_request += 1;
        self.pending = Some(id);
        let seen = seen_objects(g, self.cfg.max_seen_in_request);
        PlanRequest {
            robot: self.task.robot.clone(),
            episode: self.task.episode.clone(),
            request_id: id,
            step,
            trigger,
            instruction: self.task.instruction.clone(),
            history: self.history.clone(),
            perceived: seen,
            options: self.cfg.options,
            world: world.filter(|_| !self.cfg.options.no_world).map(|mut w| {
                w.reached = self.reached.clone();
                w
            }),
        }
    }

    /// One observation (detections and candidates of the same step).
    pub fn on_observation(&mut self, det: &Detections, cands: Candidates) -> Effects {
        let mut fx = Effects::default();
        if self.last_step == Some(det.step) {
            // The robot re-sent its latest observation: our action was lost on the way.
            if let Some(a) = self.last_action.as_ref().filter(|a| a.step == det.step) {
                fx.action = Some(a.clone());
                fx.resent = true;
            }
            return fx;
        }
        if self.done || self.last_step.is_some_and(|s| det.step < s) {
            return fx; // late
        }
        self.last_step = Some(det.step);
        if !self.initial_asked {
            fx.request = Some(self.ask_initial(det, &cands));
        }
        let waiting = self.pending.is_some()
            && (self.cfg.pending == PendingPolicy::Wait || !self.nav.has_plan());
        if waiting {
            // Looked at when the reply is in; a newer observation replaces an older one.
            self.queued = Some((det.clone(), cands));
        } else {
            self.process(det, cands, &mut fx);
        }
        fx
    }

    /// Bridge, trigger rule, then act (or hold for the plan just requested).
    fn process(&mut self, det: &Detections, mut cands: Candidates, fx: &mut Effects) {
        let (graph, rejected) = PerceivedGraph::from_detections(det);
        self.report.rejected_detections += rejected.len() as u32;
        let (valid, rejected) = candidates::sanitize(std::mem::take(&mut cands.candidates));
        if !rejected.is_empty() {
            tracing::debug!(step = det.step, ?rejected, "invalid candidates dropped");
        }
        self.report.rejected_candidates += rejected.len() as u32;
        cands.candidates = valid;
        self.report.v_time_s += det.detect_s.max(0.0);
        self.report.v_tok += u64::from(det.vision_tokens);

        // Only `restart = "subgoal"` needs the subgoal of the last bridge step.
        if self.cfg.bridge.restart == Restart::Subgoal {
            let subgoal =
                (self.nav.active_index()).zip(self.nav.current().map(|s| s.object.as_str()));
            if subgoal != self.bridge_subgoal.as_ref().map(|(i, o)| (*i, o.as_str())) {
                self.restart_due = true;
                self.bridge_subgoal = subgoal.map(|(i, o)| (i, o.to_owned()));
            }
        }
        if std::mem::take(&mut self.restart_due) {
            self.bridge = Bridge::new(self.cfg.bound);
        }
        let within = self.cfg.bridge.perceived_within_m;
        // G^i_t without copying its labels: one of the two sources is empty.
        let (subgoal, chain) = match self.cfg.bridge.imagined {
            ImaginedSource::Subgoal => (self.nav.imagined(), None),
            ImaginedSource::Chain => (&[][..], Some(self.nav.ahead())),
        };
        let imagined = (subgoal.iter().map(String::as_str))
            .chain(chain.into_iter().flatten().map(|s| s.object.as_str()));
        let report = self.bridge.push(
            graph
                .objects
                .iter()
                .filter(|o| within <= 0.0 || o.dist_m <= within)
                .map(|o| o.label.as_str()),
            imagined,
        );
        let report = BridgeReport {
            confidence: self.trigger_confidence(&report),
            ..report
        };
        self.since_plan = self.since_plan.saturating_add(1);
        let mut triggered = false;
        if self.pending.is_none()
            && report.confidence <= self.cfg.tau
            && self.nav.has_plan()
            && (self.cfg.tau >= 1.0 || self.since_plan >= self.cfg.bridge.min_evidence_steps)
        {
            triggered = true;
            let confidence = report.confidence;
            fx.request =
                Some(self.request(det.step, Trigger::LowConfidence { confidence }, &graph));
        }
        if self.report.trace.len() < MAX_TRACE {
            self.report.trace.push(StepMark {
                step: det.step,
                confidence: report.confidence as f32,
                requested: triggered,
            });
        }
        let held = Held {
            graph,
            cands,
            report,
            triggered,
        };
        let wait = self.pending.is_some()
            && (self.cfg.pending == PendingPolicy::Wait || !self.nav.has_plan());
        if wait {
            self.held = Some(held);
        } else {
            self.act(held, fx);
        }
    }

    /// The trigger's `C_t`: the bridge's confidence, capped by the progress term
    /// (see [`BridgeConfig::progress_scale`]).
    fn trigger_confidence(&self, report: &BridgeReport) -> f64 {
        let scale = f64::from(self.cfg.bridge.progress_scale);
        let Some(x) = self.nav.progress().filter(|_| scale > 0.0) else {
            return report.confidence;
        };
        let on_route = (-(f64::from(x) / scale).powi(2)).exp();
        // A vacuous bound abstains.
        let bridge = if report.alignment() <= 0.0 {
            1.0
        } else {
            report.confidence
        };
        bridge.min(on_route)
    }

    /// A plan reply (or the fallback's plan) for request `request_id`; `rtt_s` is the
    /// round trip the shell measured.
    pub fn on_plan(
        &mut self,
        request_id: u64,
        plan: &Plan,
        source: PlanSource,
        rtt_s: f64,
    ) -> Effects {
        let mut fx = Effects::default();
        if self.done || self.pending != Some(request_id) {
            // A reply to a request that is no longer pending: an older request, or one
            // this episode never sent.
            self.report.stale_replies += 1;
            return fx;
        }
        self.pending = None;
        self.since_plan = 0;
        if self.cfg.bridge.restart == Restart::Plan {
            self.restart_due = true;
        }
        self.report.planner_calls += 1;
        if source == PlanSource::Fallback {
            self.report.fallbacks += 1;
        }
        self.report.l_tok +=
            u64::from(plan.usage.prompt_tokens) + u64::from(plan.usage.completion_tokens);
        self.report.l_time_s += rtt_s;
        self.report.trigger_rtt_ms.push((rtt_s * 1e3) as f32);
        self.nav.set_plan(plan);
        if let Some(held) = self.held.take() {
            self.act(held, &mut fx);
        } else if let Some((det, cands)) = self.queued.take() {
            self.process(&det, cands, &mut fx);
        }
        fx
    }

    /// Records the shell-measured latency of the step just acted on (`step_us`, last
    /// input in to action out) and how long its inputs took to come in (`input_wait_us`,
    /// first input to last).
    pub fn record_step_latency(&mut self, step_us: u32, input_wait_us: u32) {
        self.report.step_us.push(step_us);
        self.report.input_wait_us.push(input_wait_us);
    }

    /// Ends the episode early (a new task arrived, or shutdown).
    pub fn cancel(&mut self) -> Effects {
        if self.done {
            return Effects::default();
        }
        self.finish(StopReason::Cancelled)
    }

    fn finish(&mut self, reason: StopReason) -> Effects {
        self.done = true;
        self.pending = None;
        self.queued = None;
        self.held = None;
        self.report.stop = Some(reason);
        self.report.steps = self.nav.steps();
        Effects {
            report: Some(self.report.clone()),
            ..Effects::default()
        }
    }

    fn act(&mut self, held: Held, fx: &mut Effects) {
        let step = held.graph.step;
        let mut decision = self
            .nav
            .decide(&held.cands.at, &held.graph, &held.cands.candidates);
        let scores = self
            .keep_trace
            .then(|| std::mem::take(&mut decision.candidate_scores));
        for object in &decision.reached {
            if self.reached.len() < sfco_shared::msg::MAX_WORLD_WAYPOINTS {
                self.reached.push(sfco_shared::msg::Reached {
                    object: object.clone(),
                    waypoint: held.cands.at.clone(),
                    step: held.cands.step,
                });
            }
        }
        self.history.extend(decision.reached.iter().cloned());
        let exhausted = decision.decision == Decision::Stop(StopReason::ChainDone);
        if exhausted
            && self.pending.is_none()
            && self.exhausted_at != Some(step)
            && !held.cands.candidates.is_empty()
        {
            // The chain ran out short of the goal (e.g. a planner that returns only the
            // immediate subgoal): ask for the rest instead of stopping, once per step.
            self.exhausted_at = Some(step);
            fx.request = Some(self.request(step, Trigger::ChainExhausted, &held.graph));
            self.held = Some(held);
            return;
        }
        let subgoal = self
            .nav
            .current()
            .map(|s| format!("{} {}", s.skill, s.object));
        fx.telemetry = Some(Telemetry {
            robot: self.task.robot.clone(),
            episode: self.task.episode.clone(),
            step,
            at: held.cands.at.clone(),
            bridge: held.report,
            triggered: held.triggered,
            subgoal,
            step_us: 0,
        });
        if tracing::enabled!(tracing::Level::DEBUG) {
            let seen: Vec<&str> = held.graph.labels().collect();
            tracing::debug!(
                episode = self.task.episode,
                step,
                at = held.cands.at,
                subgoal = ?fx.telemetry.as_ref().and_then(|t| t.subgoal.as_deref()),
                reached = ?decision.reached,
                left = self.nav.chain_left(),
                goal = self.nav.goal(),
                budget = ?self.nav.pace_budget(),
                ?seen,
                decision = ?decision.decision,
                "step"
            );
        }
        if tracing::enabled!(tracing::Level::TRACE) {
            tracing::trace!(
                episode = self.task.episode,
                step,
                cands = %serde_json::to_string(&held.cands.candidates).unwrap_or_default(),
                objects = %serde_json::to_string(&held.graph.objects).unwrap_or_default(),
                "obs"
            );
        }
        if let Some(scores) = scores {
            self.trace = Some(DecisionTrace {
                candidates: held.cands.candidates.clone(),
                scores,
                chosen: match decision.decision {
                    Decision::Move { index } => Some(held.cands.candidates[index].id.clone()),
                    Decision::Stop(_) => None,
                },
                active: self.nav.active_index(),
                pace: self.nav.pace_budget().map(|b| (self.nav.steps(), b)),
            });
        }
        let kind = match decision.decision {
            Decision::Move { index } => {
                let c = &held.cands.candidates[index];
                ActionKind::MoveTo {
                    candidate: c.id.clone(),
                    position_m: c.position_m,
                    bearing_rad: c.bearing_rad,
                }
            }
            Decision::Stop(reason) => {
                let end = self.finish(reason);
                fx.report = end.report;
                ActionKind::Stop
            }
        };
        let action = Action {
            robot: self.task.robot.clone(),
            episode: self.task.episode.clone(),
            step,
            kind,
        };
        self.last_action = Some(action.clone());
        fx.action = Some(action);
        self.last_graph = held.graph;
    }
}

/// What a plan request says the robot sees (`G^p_t`, summarised): each label once, at
/// its nearest, nearest first, at most `max`.
fn seen_objects(g: &PerceivedGraph, max: usize) -> Vec<SeenObject> {
    let mut seen: Vec<SeenObject> = (g.objects.iter())
        .map(|o| SeenObject {
            label: o.label.clone(),
            dist_m: o.dist_m,
            bearing_rad: o.bearing_rad,
        })
        .collect();
    seen.sort_by(|a, b| a.dist_m.total_cmp(&b.dist_m).then(a.label.cmp(&b.label)));
    seen.dedup_by(|a, b| a.label == b.label);
    seen.truncate(max);
    seen
}

#[cfg(test)]
mod tests {
    use super::*;
    use sfco_shared::msg::{Candidate, Detection, ImaginedGraph, Skill, Subgoal, TaskKind, Usage};

    fn task() -> Task {
        Task {
            robot: "r1".into(),
            episode: "e1".into(),
            instruction: "go to the sofa".into(),
            kind: TaskKind::R2r,
        }
    }

    fn plan() -> Plan {
        Plan {
            route_m: None,
            goal: "sofa".into(),
            reasoning: "walk to the sofa".into(),
            chain: vec![Subgoal {
                object: "sofa".into(),
                skill: Skill::Approach,
                imagined: ImaginedGraph {
                    nodes: vec!["sofa".into(), "table".into()],
                    edges: vec![[0, 1]],
                },
            }],
            usage: Usage {
                prompt_tokens: 100,
                completion_tokens: 20,
                latency_ms: 1.0,
                calls: 1,
            },
            planner: "test".into(),
        }
    }

    fn obs(step: u32, labels: &[&str]) -> (Detections, Candidates) {
        let det = Detections {
            robot: "r1".into(),
            step,
            stamp_ns: 0,
            objects: labels
                .iter()
                .map(|l| Detection {
                    label: (*l).into(),
                    score: 0.9,
                    position_m: [5.0, 0.0, 0.0],
                    dist_m: 5.0,
                    bearing_rad: 0.0,
                    elevation_rad: 0.0,
                    track_id: None,
                })
                .collect(),
            detect_s: 0.01,
            vision_tokens: 0,
        };
        let cands = Candidates {
            robot: "r1".into(),
            step,
            stamp_ns: 0,
            at: format!("vp{step}"),
            candidates: vec![Candidate {
                id: format!("vp{}", step + 1),
                position_m: [2.0, 0.0, 0.0],
                dist_m: 2.0,
                bearing_rad: 0.0,
                elevation_rad: 0.0,
                view_labels: vec![],
                free_m: 0.0,
            }],
        };
        (det, cands)
    }

    /// Answers the request `fx` carries, if any, and returns the effects of the answer.
    fn answer(core: &mut EpisodeCore, fx: &Effects) -> Option<Effects> {
        let req = fx.request.as_ref()?;
        Some(core.on_plan(req.request_id, &plan(), PlanSource::Cloud, 0.001))
    }

    #[test]
    fn waits_for_the_initial_plan_then_acts() {
        let mut cfg = CoreConfig::default();
        cfg.bridge.min_evidence_steps = 2;
        let mut core = EpisodeCore::start(cfg, task(), 7);
        let (d, c) = obs(0, &["sofa"]);
        let fx = core.on_observation(&d, c);
        // The initial request goes out with the first observation, which it describes.
        let req = fx.request.clone().expect("initial request");
        assert_eq!(
            (req.request_id, req.trigger, req.step),
            (7, Trigger::Initial, 0)
        );
        assert_eq!(req.perceived.len(), 1);
        assert_eq!(req.perceived[0].label, "sofa");
        let world = req
            .world
            .as_ref()
            .expect("the memory, with the first observation");
        assert_eq!(world.at.as_deref(), Some("vp0"));
        // The sofa, 5 m ahead, is out of the start's 4 m and 3 m from the candidate.
        assert_eq!(world.visited.len(), 1);
        assert!(world.visited[0].labels.is_empty());
        assert_eq!(world.frontier.len(), 1);
        assert_eq!(world.frontier[0].id, "vp1");
        assert_eq!(world.frontier[0].labels, ["sofa"]);
        assert!(
            fx.action.is_none() && fx.telemetry.is_none(),
            "the observation waits for the plan"
        );
        // The same observation again is no second initial request.
        let (d, c) = obs(0, &["sofa"]);
        assert!(core.on_observation(&d, c).request.is_none());
        // A stale reply is ignored.
        assert!(core
            .on_plan(99, &plan(), PlanSource::Cloud, 0.001)
            .action
            .is_none());
        // The initial plan is in: step 0 is looked at now. C_0 = 0, but one time node
        // is no evidence about the plan, so no second request goes out.
        let fx = answer(&mut core, &fx).unwrap();
        assert_eq!(core.bridge.last().confidence, 0.0);
        assert!(
            fx.request.is_none(),
            "no request at step 0 but the initial one"
        );
        let action = fx.action.expect("action once the plan is in");
        assert!(matches!(action.kind, ActionKind::MoveTo { .. }));
        assert!(!fx.telemetry.unwrap().triggered);
    }

    #[test]
    fn the_trace_shows_the_moves_made_of_the_routes_budget() {
        for (pace_moves, pace_prior, want) in [(5, false, Some(5)), (0, false, None)] {
            let mut cfg = CoreConfig::default();
            cfg.navigator.pace_moves = pace_moves;
            cfg.navigator.pace_prior = pace_prior;
            let mut core = EpisodeCore::start(cfg, task(), 1);
            core.keep_trace();
            let (d, c) = obs(0, &[]);
            let fx = core.on_observation(&d, c);
            let fx = answer(&mut core, &fx).unwrap();
            assert!(matches!(fx.action.unwrap().kind, ActionKind::MoveTo { .. }));
            let pace = core.last_trace().expect("a trace").pace;
            assert_eq!(pace, want.map(|b| (1, b)), "pace_moves {pace_moves}");
        }
    }

    #[test]
    fn a_low_confidence_request_needs_evidence_since_the_last_plan() {
        for min in [0, 1, 2, 3] {
            let mut cfg = CoreConfig {
                tau: 0.99,
                ..CoreConfig::default()
            };
            cfg.bridge.min_evidence_steps = min;
            let mut core = EpisodeCore::start(cfg, task(), 0);
            let (d, c) = obs(0, &["chair"]);
            let fx = core.on_observation(&d, c);
            // Steps seen since the plan arrived, at the first request.
            let mut fx = answer(&mut core, &fx).unwrap();
            let mut first = fx.request.is_some().then_some(1);
            for step in 1..6 {
                if first.is_some() {
                    break;
                }
                let (d, c) = obs(step, &["sofa", "table"]);
                fx = core.on_observation(&d, c);
                if fx.request.is_some() {
                    first = Some(step + 1);
                }
            }
            // Every C_t here is below 0.99: the evidence rule alone decides.
            assert_eq!(first, Some(min.max(1)), "min_evidence_steps {min}");
            // The wait starts over with every plan: the next step is the first seen
            // since this one arrived.
            answer(&mut core, &fx).unwrap();
            let (d, c) = obs(10, &["sofa", "table"]);
            let next = core.on_observation(&d, c);
            assert_eq!(next.request.is_some(), min <= 1, "min {min}");
        }
    }

    #[test]
    fn plans_exactly_when_confidence_is_at_most_tau() {
        for tau in [1.0, 0.0] {
            let mut cfg = CoreConfig {
                tau,
                ..CoreConfig::default()
            };
            cfg.bridge.min_evidence_steps = 0;
            let mut core = EpisodeCore::start(cfg, task(), 0);
            let (d, c) = obs(0, &["chair"]);
            let fx = core.on_observation(&d, c);
            let fx = answer(&mut core, &fx).unwrap();
            answer(&mut core, &fx);
            for step in 1..4 {
                let (d, c) = obs(step, &["sofa", "table"]);
                let fx = core.on_observation(&d, c);
                let c_t = core.bridge.last().confidence;
                assert_eq!(
                    fx.request.is_some(),
                    c_t <= tau,
                    "tau {tau} step {step} C {c_t}"
                );
                if tau == 1.0 {
                    assert!(fx.request.is_some(), "tau 1.0 plans every step");
                }
                answer(&mut core, &fx);
            }
        }
    }

    #[test]
    fn a_robot_past_its_routes_length_asks_again_whatever_the_bridge_says() {
        // A 4 m route; every move is 2 m; the plan's landmarks are never seen. The
        // bridge's bound is vacuous at step 0 and then tighter than the progress term.
        let route = Plan {
            route_m: Some(4.0),
            chain: vec![
                Subgoal {
                    object: "door".into(),
                    skill: Skill::Approach,
                    imagined: ImaginedGraph {
                        nodes: vec!["door".into()],
                        edges: vec![],
                    },
                },
                Subgoal {
                    object: "bed".into(),
                    skill: Skill::Stop,
                    imagined: ImaginedGraph {
                        nodes: vec!["bed".into()],
                        edges: vec![],
                    },
                },
            ],
            ..plan()
        };
        // The same route estimate from the plan, or from the edge when the plan has none.
        let unestimated = Plan {
            route_m: None,
            ..route.clone()
        };
        let cases = [
            (1.0_f32, &route, None),
            (1.0, &unestimated, Some(4.0)),
            (0.0, &route, None),
        ];
        for (scale, route, own) in cases {
            let mut cfg = CoreConfig {
                tau: 0.5,
                ..CoreConfig::default()
            };
            cfg.bridge.min_evidence_steps = 0;
            cfg.bridge.progress_scale = scale;
            let mut core = EpisodeCore::start(cfg, task(), 0).with_route_estimate(own);
            let (d, c) = obs(0, &["sofa"]);
            let mut fx = core.on_observation(&d, c);
            let mut asked = Vec::new();
            for step in 0..4 {
                if step > 0 {
                    let (d, c) = obs(step, &["sofa", "table"]);
                    fx = core.on_observation(&d, c);
                }
                while let Some(req) = fx.request.take() {
                    if req.trigger != Trigger::Initial {
                        asked.push(step);
                    }
                    fx = core.on_plan(req.request_id, route, PlanSource::Cloud, 0.001);
                }
            }
            let marks: Vec<(u32, f32)> = (core.report.trace.iter())
                .map(|m| (m.step, m.confidence))
                .collect();
            assert_eq!(marks.len(), 4, "{marks:?}");
            if scale > 0.0 {
                // C_t = exp(-(d / 4 m)^2) at 0, 2, 4 and 6 m: a request from 4 m on.
                let want = [1.0, (-0.25_f32).exp(), (-1.0_f32).exp(), (-2.25_f32).exp()];
                for ((step, c), w) in marks.iter().zip(want) {
                    assert!((c - w).abs() < 1e-5, "step {step}: C_t {c}, want {w}");
                }
                assert_eq!(asked, [2, 3]);
            } else {
                // The bridge alone: vacuous at step 0 (C_0 = 0, a request), then surer
                // with every step the robot walks past its route (sofa and table seen
                // again and again, the door imagined again and again): no request.
                assert_eq!(marks[0].1, 0.0);
                assert!(marks.windows(2).all(|w| w[1].1 > w[0].1), "{marks:?}");
                assert!(marks[3].1 > 0.9, "{marks:?}");
                assert_eq!(asked, [0]);
            }
            assert!(core
                .report
                .trace
                .iter()
                .all(|m| m.requested == asked.contains(&m.step)));
        }
    }

    #[test]
    fn continue_policy_acts_while_a_request_is_pending() {
        let cfg = CoreConfig {
            tau: 1.0,
            pending: PendingPolicy::Continue,
            ..CoreConfig::default()
        };
        let mut core = EpisodeCore::start(cfg, task(), 0);
        let (d, c) = obs(0, &["chair"]);
        let fx = core.on_observation(&d, c);
        assert!(fx.action.is_none(), "no plan yet: must wait");
        let fx = answer(&mut core, &fx).unwrap();
        assert!(fx.request.is_some(), "step 0 triggers");
        assert!(
            fx.action.is_some(),
            "continue: acts on the current chain meanwhile"
        );
        let (d, c) = obs(1, &["chair"]);
        let fx1 = core.on_observation(&d, c);
        assert!(fx1.request.is_none(), "one request in flight at a time");
        assert!(fx1.action.is_some());
        answer(&mut core, &fx);
        let (d, c) = obs(2, &["chair"]);
        let fx2 = core.on_observation(&d, c);
        assert!(fx2.request.is_some() && fx2.action.is_some());
    }

    #[test]
    fn counts_fallbacks_tokens_and_reports_at_the_end() {
        let mut core = EpisodeCore::start(CoreConfig::default(), task(), 0);
        let (d, c) = obs(0, &["sofa"]);
        let fx = core.on_observation(&d, c);
        core.on_plan(
            fx.request.unwrap().request_id,
            &plan(),
            PlanSource::Fallback,
            0.5,
        );
        let fx = core.cancel();
        let report = fx.report.unwrap();
        assert_eq!(report.planner_calls, 1);
        assert_eq!(report.fallbacks, 1);
        assert_eq!(report.l_tok, 120);
        assert!((report.l_time_s - 0.5).abs() < 1e-9);
        assert_eq!(report.stop, Some(StopReason::Cancelled));
        assert!(core.is_done());
    }

    #[test]
    fn duplicate_and_late_observations_are_ignored() {
        let cfg = CoreConfig {
            pending: PendingPolicy::Continue,
            ..CoreConfig::default()
        };
        let mut core = EpisodeCore::start(cfg, task(), 0);
        let (d, c) = obs(3, &["sofa"]);
        let fx = core.on_observation(&d, c.clone());
        let first = core.on_plan(
            fx.request.unwrap().request_id,
            &plan(),
            PlanSource::Cloud,
            0.0,
        );
        let action = first.action.expect("acts");
        assert!(!first.resent);
        // The same observation again: the action was lost, so it is sent again, unchanged.
        let again = core.on_observation(&d, c);
        assert!(again.resent && again.request.is_none() && again.telemetry.is_none());
        assert_eq!(again.action, Some(action));
        let (d, c) = obs(2, &["sofa"]);
        assert!(core.on_observation(&d, c).action.is_none(), "late");
    }

    #[test]
    fn an_exhausted_chain_asks_for_the_rest_instead_of_stopping() {
        let cfg = CoreConfig {
            tau: 0.0,
            pending: PendingPolicy::Wait,
            ..CoreConfig::default()
        };
        let mut core = EpisodeCore::start(cfg, task(), 0);
        // Step 0 with the sofa right here: the one-subgoal chain ("approach sofa") is done
        // at once, but the goal is the fridge.
        let mut partial = plan();
        partial.goal = "fridge".into();
        let reply = |core: &mut EpisodeCore, fx: &Effects| {
            let id = fx.request.as_ref().expect("a request").request_id;
            core.on_plan(id, &partial, PlanSource::Cloud, 0.001)
        };
        let (mut d, c) = obs(0, &["sofa"]);
        d.objects[0].position_m = [0.5, 0.0, 0.0];
        d.objects[0].dist_m = 0.5;
        let fx = core.on_observation(&d, c);
        let mut fx = reply(&mut core, &fx);
        if matches!(
            fx.request.as_ref().map(|r| r.trigger),
            Some(Trigger::LowConfidence { .. })
        ) {
            fx = reply(&mut core, &fx);
        }
        let req = fx
            .request
            .clone()
            .expect("a request for the rest of the chain");
        assert_eq!(req.trigger, Trigger::ChainExhausted);
        assert_eq!(
            req.history,
            ["sofa"],
            "the reached subgoal is in the history"
        );
        assert!(fx.action.is_none() && !core.is_done());
        // The planner has nothing new: this time the edge stops.
        let fx = reply(&mut core, &fx);
        assert_eq!(fx.action.map(|a| a.kind), Some(ActionKind::Stop));
        assert!(core.is_done());
    }
}
