//! One robot's episode: bridge + navigator + the trigger rule, as a pure state machine.
//!
//! The async shell (the `app` module) feeds it observations and plan replies and carries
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

mod config;
#[cfg(test)]
mod tests;

pub use config::{
    BridgeConfig, CoreConfig, CoreConfigError, ImaginedSource, PendingPolicy, Restart, TriggerKind,
};
pub use sfco_shared::trace::{DecisionTrace, PlanSource};

use crate::navigator::{Decision, Navigator};
use sfco_shared::bridge::{Bridge, BridgeReport};
use sfco_shared::candidates;
use sfco_shared::graph::PerceivedGraph;
use sfco_shared::msg::{
    Action, ActionKind, Candidates, Detections, EpisodeReport, Plan, PlanOptions, PlanRequest,
    SeenObject, StepMark, StopReason, Task, TaskKind, Telemetry, Trigger, MAX_TRACE,
};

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
    /// The robot sent scene text in this episode: places are landmarks it can find.
    describes_places: bool,
    /// What the learned trigger's features are made of.
    evidence: crate::trigger::Evidence,
    /// The step and trigger features of the latest step processed.
    trigger_features: Option<(u32, [f32; crate::trigger::N_FEATURES])>,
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

/// An episode's progress while it runs ([`EpisodeCore::live_stats`]).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct LiveStats {
    /// Steps acted on.
    pub steps: u32,
    /// `C_t` of the latest step with a trace mark.
    pub confidence: Option<f32>,
    /// Plans received, from the cloud or the local planner.
    pub planner_calls: u32,
    /// Plans the local planner made.
    pub fallbacks: u32,
    /// Plan replies dropped as stale.
    pub stale_replies: u32,
}

/// What one observation shows once its bad entries are dropped: the perceived graph
/// `G^p_t` with the places its scene texts name, and the valid candidates with their
/// scene words among their view labels.
struct Perceived {
    graph: PerceivedGraph,
    candidates: Vec<sfco_shared::msg::Candidate>,
    rejected_detections: u32,
    rejected_candidates: u32,
    /// The rooms the step's scene texts named.
    rooms: crate::scene::SceneRooms,
}

fn perceive(det: &Detections, cands: Vec<sfco_shared::msg::Candidate>) -> Perceived {
    let (mut graph, rejected_dets) = PerceivedGraph::from_detections(det);
    let (mut valid, rejected) = candidates::sanitize(cands);
    if !rejected.is_empty() {
        tracing::debug!(step = det.step, ?rejected, "invalid candidates dropped");
    }
    let rooms = crate::scene::read_scenes(
        sfco_planner::places::Places::builtin(),
        det,
        &mut graph.objects,
        &mut valid,
    );
    Perceived {
        graph,
        rooms,
        candidates: valid,
        rejected_detections: rejected_dets.len() as u32,
        rejected_candidates: rejected.len() as u32,
    }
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
        let evidence = crate::trigger::Evidence::new(
            sfco_planner::places::Places::builtin(),
            &task.instruction,
        );
        EpisodeCore {
            bridge: Bridge::new(cfg.bound),
            since_plan: 0,
            reached: Vec::new(),
            restart_due: false,
            bridge_subgoal: None,
            nav: Navigator::new(
                match task.kind {
                    TaskKind::R2r => cfg.navigator.clone(),
                    TaskKind::Reverie => cfg.object_goal.clone(),
                },
                cfg.learned.clone(),
            ),
            cfg,
            task,
            history: Vec::new(),
            next_request: first_request_id,
            pending: None,
            last_action: None,
            exhausted_at: None,
            queued: None,
            initial_asked: false,
            describes_places: false,
            evidence,
            trigger_features: None,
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

    /// The episode so far, for the edge's stats queryable.
    pub fn live_stats(&self) -> LiveStats {
        LiveStats {
            steps: self.nav.steps(),
            confidence: self.report.trace.last().map(|m| m.confidence),
            planner_calls: self.report.planner_calls,
            fallbacks: self.report.fallbacks,
            stale_replies: self.report.stale_replies,
        }
    }

    /// Id the next plan request will carry.
    pub fn next_request_id(&self) -> u64 {
        self.next_request
    }

    /// The initial plan request, with the first observation: the objects in view and
    /// the memory as it will be once the observation is taken in. The observation
    /// itself waits for the plan.
    fn ask_initial(&mut self, det: &Detections, cands: &Candidates) -> PlanRequest {
        let seen = perceive(det, cands.candidates.clone());
        let (graph, valid) = (seen.graph, seen.candidates);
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
            options: PlanOptions {
                places: self.describes_places,
                ..self.cfg.options
            },
            world: world.filter(|_| !self.cfg.options.no_world).map(|mut w| {
                w.reached = self.reached.clone();
                w
            }),
        }
    }

    /// The robot's pose in the `odom` frame (corrected by [`crate::places`]), before the
    /// observation made there: with the closed loop ([`crate::motion`]) the memory takes
    /// it instead of dead reckoning over the moves.
    pub fn set_pose(&mut self, pose: crate::places::Pose) {
        self.nav.set_pose(pose.position_m, pose.yaw_rad);
    }

    /// One observation (detections and candidates of the same step).
    pub fn on_observation(&mut self, det: &Detections, cands: Candidates) -> Effects {
        let mut fx = Effects::default();
        self.describes_places |=
            det.scene.is_some() || cands.candidates.iter().any(|c| c.scene.is_some());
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
        let seen = perceive(det, std::mem::take(&mut cands.candidates));
        self.report.rejected_detections += seen.rejected_detections;
        self.report.rejected_candidates += seen.rejected_candidates;
        let graph = seen.graph;
        self.evidence.observe(&cands.at, &seen.rooms);
        cands.candidates = seen.candidates;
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
        let (confidence, features) = self.trigger_confidence(&report);
        self.trigger_features = Some((det.step, features));
        let report = BridgeReport {
            confidence,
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

    /// The trigger's `C_t`, and the learned trigger's features (made either way, for
    /// [`Self::trigger_features`]): `1 - P(off the route)` of the learned model
    /// ([`TriggerKind::Learned`]), or the bridge's confidence capped by the progress
    /// term (see [`BridgeConfig::progress_scale`]).
    fn trigger_confidence(
        &self,
        report: &BridgeReport,
    ) -> (f64, [f32; crate::trigger::N_FEATURES]) {
        // A vacuous bound abstains.
        let bridge = if report.alignment() <= 0.0 {
            1.0
        } else {
            report.confidence
        };
        let f = self.evidence.features(crate::trigger::StepFacts {
            travelled_m: self.nav.travelled_m(),
            steps: self.nav.steps(),
            bridge: bridge as f32,
            chain_done: self.nav.chain_done(),
            describes: self.describes_places,
        });
        if self.cfg.bridge.trigger == TriggerKind::Learned {
            return (1.0 - self.cfg.learned.trigger.p_off(&f), f);
        }
        let scale = f64::from(self.cfg.bridge.progress_scale);
        let Some(x) = self.nav.progress().filter(|_| scale > 0.0) else {
            return (report.confidence, f);
        };
        let on_route = (-(f64::from(x) / scale).powi(2)).exp();
        (bridge.min(on_route), f)
    }

    /// The step and the learned trigger's features of the latest step processed (for
    /// `sfco-sim fit-trigger`; with either trigger).
    pub fn trigger_features(&self) -> Option<(u32, [f32; crate::trigger::N_FEATURES])> {
        self.trigger_features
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
