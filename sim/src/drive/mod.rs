//! One episode driver for every way the simulator plays a robot: `eval --agent sfco`
//! (in-process edges), `serve` (an external edge on the native keys) and `serve --ros2`
//! (an external edge as a ROS 2 robot). The driver owns the episode's loop (observe,
//! publish, re-send until an action comes back or the step times out, apply, wait for the
//! edge's report) and the optional world recording; a [`RobotPort`] owns only how
//! messages go out and come back.

mod native;

pub use native::RobotLink;

use crate::env::EpisodeSim;
use crate::episodes::Episode;
use crate::record_world;
use crate::robot::MoveEnd;
use sfco_record::Recorder;
use sfco_shared::msg::{
    ActionKind, Candidates, Detections, EpisodeReport, MoveOutcome, MoveStatus, Odometry,
};
use std::future::Future;
use std::time::{Duration, Instant};

/// How the harness drives robots.
#[derive(Debug, Clone)]
pub struct DriveConfig {
    /// Observation re-sent when no action came back in this time (lost messages, an edge
    /// that started late), milliseconds.
    pub resend_ms: u64,
    /// Give up on a step after this long without an action, milliseconds.
    pub step_timeout_ms: u64,
    /// Hard step cap on the simulator side (the edge has its own).
    pub max_steps: u32,
    /// Wait this long for the edge's episode report after the final action.
    pub report_timeout_ms: u64,
}

impl Default for DriveConfig {
    fn default() -> Self {
        DriveConfig {
            resend_ms: 1_000,
            step_timeout_ms: 60_000,
            max_steps: 40,
            report_timeout_ms: 5_000,
        }
    }
}

/// What driving one episode produced.
#[derive(Debug, Clone)]
pub struct Driven {
    /// The episode id the agent was given ([`EpisodeSim::agent_episode`]).
    pub agent_episode: String,
    pub trajectory: Vec<(String, f64, f64)>,
    /// The edge's report (default when it never came).
    pub report: EpisodeReport,
    pub report_received: bool,
    /// Detector wall time measured by the simulator, seconds.
    pub v_time_s: f64,
    /// Actions the simulator refused (not a neighbour, not an offered waypoint, ...).
    pub invalid_actions: u32,
    /// The edge stopped answering mid-episode.
    pub timed_out: bool,
    pub wall_s: f64,
    /// Per step answered at the first send: the simulator's view of the edge step, from
    /// its last input published to the action received, microseconds. Across processes
    /// this includes both Zenoh hops.
    pub action_rtt_us: Vec<u32>,
    /// Per observation sent: its step, the viewpoint it was made at and that viewpoint's
    /// distance from the reference path, metres.
    pub observed: Vec<(u32, String, f64)>,
    /// The robot's clock when the episode ended (nanoseconds; 0 for the ideal robot):
    /// the next episode of the same robot starts after it, as a robot's clock never goes
    /// back.
    pub clock_ns: u64,
}

/// What came back for a step.
#[derive(Debug, Clone, PartialEq)]
pub enum Answer {
    /// An action for the simulator to apply.
    Act(ActionKind),
    /// A reply that names no action the robot offered (a ROS 2 goal at no waypoint).
    NotOffered(String),
}

/// How one simulated robot talks to its edge: the message transport of
/// [`drive_episode`], with no episode logic of its own.
pub trait RobotPort {
    /// One step's observation in the form this port sends it, built once and re-sent as
    /// is.
    type Sent: Send + Sync;

    /// The robot id the simulator's messages carry.
    fn robot(&self) -> &str;

    /// Drops what an earlier episode left queued, then publishes `episode`'s task under
    /// the id the agent is given (`id`, [`EpisodeSim::agent_episode`]), never the
    /// dataset's.
    fn begin(
        &mut self,
        episode: &Episode,
        id: &str,
    ) -> impl Future<Output = anyhow::Result<()>> + Send;

    /// The step's observation, encoded for the wire.
    fn prepare(&mut self, det: &Detections, cands: &Candidates) -> anyhow::Result<Self::Sent>;

    /// Publishes (or re-publishes) an observation.
    fn send(&mut self, sent: &Self::Sent) -> impl Future<Output = anyhow::Result<()>> + Send;

    /// The answer to `step` of `episode` (the agent's id), or None when none came within
    /// `wait`.
    fn answer(
        &self,
        episode: &str,
        step: u32,
        sent: &Self::Sent,
        wait: Duration,
    ) -> impl Future<Output = anyhow::Result<Option<Answer>>> + Send;

    /// The closed loop's answer (robot protocol 7): the next action of `episode` whose
    /// step is at least `min_step` (a failed move may come again under its own step),
    /// with that step, or None when none came within `wait`.
    fn action_from(
        &self,
        episode: &str,
        min_step: u32,
        wait: Duration,
    ) -> impl Future<Output = anyhow::Result<Option<(u32, Answer)>>> + Send;

    /// Publishes the robot's odometry (robot protocol 7).
    fn send_odometry(&mut self, odom: &Odometry)
        -> impl Future<Output = anyhow::Result<()>> + Send;

    /// Publishes a move's outcome (robot protocol 7).
    fn send_outcome(
        &mut self,
        outcome: &MoveOutcome,
    ) -> impl Future<Output = anyhow::Result<()>> + Send;

    /// The edge's report of `episode` (the agent's id), or None when none came within
    /// `wait`.
    fn report(
        &self,
        episode: &str,
        wait: Duration,
    ) -> impl Future<Output = anyhow::Result<Option<EpisodeReport>>> + Send;
}

/// Where the robot stands at `step` and how far that is from the reference path (an
/// entry of [`Driven::observed`]).
fn observed_at(sim: &EpisodeSim, step: u32, reference: &[[f64; 3]]) -> (u32, String, f64) {
    let here = sim.scan().positions_m[sim.at()];
    (
        step,
        sim.viewpoint().to_owned(),
        crate::route::off_route_m(here, reference),
    )
}

/// A duration in whole microseconds, saturating.
fn micros(d: Duration) -> u32 {
    u32::try_from(d.as_micros()).unwrap_or(u32::MAX)
}

/// Plays one episode for the edge behind `port`, also logging the world-frame entities
/// (`world/*`) to `rec` when it records this episode.
pub async fn drive_episode<P: RobotPort>(
    port: &mut P,
    mut sim: EpisodeSim,
    episode: &Episode,
    cfg: &DriveConfig,
    rec: Option<&Recorder>,
) -> anyhow::Result<Driven> {
    let start = Instant::now();
    let robot = port.robot().to_owned();
    let agent_id = sim.agent_episode().to_owned();
    if let Some(r) = rec {
        // The edge and the cloud log under the agent's id; the recording names it by the
        // dataset's.
        r.name_episode(&agent_id, &episode.instr_id);
    }
    let rec = rec.filter(|r| r.records(&episode.instr_id));
    let mut route = rec.map(|r| record_world::log_world(r, &sim, episode));
    port.begin(episode, &agent_id).await?;

    let mut invalid_actions = 0;
    let mut timed_out = false;
    let mut action_rtt_us = Vec::new();
    let mut observed = Vec::new();
    let reference = crate::route::reference_positions(sim.scan(), episode);
    let mut step: u32 = 0;
    let mut stopped = false;
    // The closed loop (robot protocol 7): odometry before the first observation, and the
    // step of the action the robot may take next.
    let closed = sim.body().is_some_and(|b| b.model.closed_loop());
    let mut min_step = 0u32;
    if let Some(odom) = sim.odometry(&robot).filter(|_| closed) {
        port.send_odometry(&odom).await?;
    }
    while !stopped && !sim.is_done() && step < cfg.max_steps {
        let (det, cands) = sim.observe(&robot, step);
        observed.push(observed_at(&sim, step, &reference));
        if let (Some(r), Some(route)) = (rec, route.as_mut()) {
            record_world::log_world_step(r, route, &sim, episode, step, Some(&det));
        }
        let sent = port.prepare(&det, &cands)?;
        let step_start = Instant::now();
        let mut sends = 0u32;
        let mut action_step = step;
        let answer = loop {
            sends += 1;
            port.send(&sent).await?;
            let put = Instant::now();
            let wait = Duration::from_millis(cfg.resend_ms);
            let got = match closed {
                false => port.answer(&agent_id, step, &sent, wait).await?,
                true => (port.action_from(&agent_id, min_step, wait).await?).map(|(s, a)| {
                    action_step = s;
                    a
                }),
            };
            match got {
                Some(a) => {
                    if sends == 1 {
                        action_rtt_us.push(micros(put.elapsed()));
                    }
                    break Some(a);
                }
                None if step_start.elapsed() >= Duration::from_millis(cfg.step_timeout_ms) => {
                    break None
                }
                None => tracing::debug!(robot, step, "no action yet, re-sending observation"),
            }
        };
        let Some(answer) = answer else {
            tracing::warn!(
                robot,
                episode = episode.instr_id,
                step,
                "edge did not answer"
            );
            timed_out = true;
            break;
        };
        match answer {
            Answer::Act(kind) if closed && matches!(kind, ActionKind::MoveTo { .. }) => {
                let arrived = match sim.apply(&kind) {
                    Ok(_) => sim.last_move() == Some(MoveEnd::Arrived),
                    Err(e) => {
                        // A goal the motion stack cannot reach: it aborts.
                        invalid_actions += 1;
                        tracing::warn!(robot, step, %e, "goal refused");
                        false
                    }
                };
                let status = match arrived {
                    true => MoveStatus::Arrived,
                    false => MoveStatus::Aborted,
                };
                let body = sim.body().expect("a closed-loop robot has a body");
                let (now, frame_ns) = (body.clock_ns, body.next_frame_ns());
                if let Some(odom) = sim.odometry(&robot) {
                    port.send_odometry(&odom).await?;
                }
                let outcome = MoveOutcome {
                    robot: robot.clone(),
                    episode: agent_id.clone(),
                    step: action_step,
                    status,
                    stamp_ns: now,
                };
                port.send_outcome(&outcome).await?;
                // A frame captured on the way, delivered after the outcome: stamped before
                // it, so the edge must not take it for the next step.
                if frame_ns > now {
                    let stale_ns = now.saturating_sub(1);
                    let (mut d, mut c) = (det.clone(), cands.clone());
                    (d.stamp_ns, c.stamp_ns) = (stale_ns, stale_ns);
                    let stale = port.prepare(&d, &c)?;
                    port.send(&stale).await?;
                }
                // After an abort the edge may send the move again, under its own step.
                min_step = action_step + u32::from(arrived);
            }
            Answer::Act(kind) => match sim.apply(&kind) {
                Ok(done) => stopped = done || matches!(kind, ActionKind::Stop),
                Err(e) => {
                    invalid_actions += 1;
                    tracing::warn!(robot, step, %e, "action refused");
                }
            },
            Answer::NotOffered(what) => {
                invalid_actions += 1;
                tracing::warn!(robot, step, what, "reply names no offered candidate");
            }
        }
        step += 1;
    }
    if let (Some(r), Some(route)) = (rec, route.as_mut()) {
        // Where the last action took the agent.
        record_world::log_world_step(r, route, &sim, episode, step, None);
    }
    // With no stop (a timeout, or the simulator's cap ended it) the edge's report comes
    // only when the next task cancels the episode, so do not wait for it.
    let report = match timed_out || !stopped {
        true => None,
        false => {
            let wait = Duration::from_millis(cfg.report_timeout_ms);
            port.report(&agent_id, wait).await?
        }
    };
    if let (Some(r), Some(route)) = (rec, route.as_ref()) {
        // How the episode ended; after the edge's report, so that the edge has logged
        // its last step before the episode's own file is completed.
        record_world::finish(r, route, &sim, episode, step);
    }
    Ok(Driven {
        agent_episode: agent_id,
        trajectory: sim.trajectory().to_vec(),
        report_received: report.is_some(),
        report: report.unwrap_or_default(),
        v_time_s: sim.v_time_s(),
        invalid_actions,
        timed_out,
        wall_s: start.elapsed().as_secs_f64(),
        action_rtt_us,
        observed,
        clock_ns: sim.body().map_or(0, |b| b.clock_ns),
    })
}

impl Driven {
    /// The harness record of this episode.
    pub fn record(&self, episode: &Episode) -> crate::eval::EpisodeRecord {
        let note = if self.timed_out {
            Some("the edge stopped answering".to_owned())
        } else if !self.report_received {
            Some("no episode report from the edge".to_owned())
        } else {
            None
        };
        crate::eval::EpisodeRecord {
            instr_id: episode.instr_id.clone(),
            agent_episode: self.agent_episode.clone(),
            trajectory: self.trajectory.clone(),
            planner_calls: self.report.planner_calls,
            fallbacks: self.report.fallbacks,
            l_tok: self.report.l_tok,
            v_tok: self.report.v_tok,
            l_time_s: self.report.l_time_s,
            v_time_s: self.v_time_s,
            steps: self.trajectory.len().saturating_sub(1) as u32,
            note,
            trace: self.trace(),
        }
    }

    /// The edge's per-step marks joined with where the simulator had the robot.
    fn trace(&self) -> Vec<crate::eval::StepRecord> {
        let marks: std::collections::HashMap<u32, &sfco_shared::msg::StepMark> =
            self.report.trace.iter().map(|m| (m.step, m)).collect();
        self.observed
            .iter()
            .filter_map(|(step, viewpoint, route_m)| {
                let m = marks.get(step)?;
                Some(crate::eval::StepRecord {
                    step: *step,
                    viewpoint: viewpoint.clone(),
                    confidence: m.confidence,
                    requested: m.requested,
                    route_m: *route_m,
                })
            })
            .collect()
    }
}
