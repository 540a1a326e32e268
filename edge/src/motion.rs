//! The closed loop with the robot's motion stack (pure): a move's outcome before the next
//! step, the pose from odometry, and a step made of the freshest inputs stamped after the
//! robot arrived (`[core.motion]`).
//!
//! A robot of protocol 7 that sends [`Odometry`] or [`MoveOutcome`] gets the loop (with
//! `closed_loop = "auto"`, the default); an older robot keeps today's contract: a step is
//! the detections and candidates of one step number, and the pose is dead reckoning.
//!
//! With the loop, after each move the edge waits for its outcome:
//! - **arrived**: the next step is the freshest detections and candidates stamped at or
//!   after the arrival (a streaming detector never makes a step by itself: between a move
//!   and its outcome nothing is acted on);
//! - **aborted**, or no outcome in `move_timeout_s` (the move is cancelled first): the
//!   move is sent again as it was, up to `retries` times; after that the next step is
//!   made where the robot stopped, without the failed goal among its candidates.
//!
//! [`Odometry`]: sfco_shared::msg::Odometry
//! [`MoveOutcome`]: sfco_shared::msg::MoveOutcome

use crate::places::PlaceConfig;
use serde::{Deserialize, Serialize};
use sfco_shared::msg::{Action, ActionKind, MoveCounts, MoveOutcome, MoveStatus};

/// When the edge closes the loop with the robot's motion stack.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ClosedLoop {
    /// Once the robot has sent odometry or a move outcome (robot protocol 7).
    #[default]
    Auto,
    /// Never: steps pair by step number and the pose is dead reckoning, whatever the
    /// robot sends (the ablation `sfco-sim eval --ablate open-loop`).
    Off,
}

/// `[core.motion]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MotionConfig {
    pub closed_loop: ClosedLoop,
    /// A move with no outcome after this long is cancelled and handled as aborted,
    /// seconds (on the edge's clock).
    pub move_timeout_s: f64,
    /// A failed move is sent again this many times before the robot chooses anew.
    pub retries: u32,
    /// How places are matched by position ([`crate::places`]).
    pub places: PlaceConfig,
}

impl Default for MotionConfig {
    fn default() -> Self {
        MotionConfig {
            closed_loop: ClosedLoop::Auto,
            move_timeout_s: 120.0,
            retries: 1,
            places: PlaceConfig::default(),
        }
    }
}

impl MotionConfig {
    pub fn validate(&self) -> Result<(), String> {
        if !(self.move_timeout_s.is_finite() && self.move_timeout_s > 0.0) {
            return Err(format!(
                "motion.move_timeout_s must be a time > 0, got {}",
                self.move_timeout_s
            ));
        }
        self.places
            .validate()
            .map_err(|e| format!("motion.places: {e}"))
    }
}

/// Where the loop stands.
#[derive(Debug, Clone, PartialEq)]
pub enum Phase {
    /// The next step may be made of inputs stamped at or after this (robot clock, ns).
    Ready { after_ns: u64 },
    /// A step was taken; its action (or stop) has not gone out yet.
    Deciding,
    /// A move is under way.
    Moving {
        action: Action,
        /// Times it was sent again.
        retried: u32,
    },
    /// The episode is over (a stop went out).
    Done,
}

/// What to do about an outcome or a timeout.
#[derive(Debug, Clone, PartialEq)]
pub enum Next {
    /// Nothing (an outcome of another move, or of no move).
    Ignore,
    /// Make the next step from inputs stamped at or after `after_ns`; `blocked` is the
    /// goal that failed (its candidate id), to leave out of that step.
    Step {
        after_ns: u64,
        blocked: Option<String>,
    },
    /// Send this action again.
    Resend(Action),
}

/// The closed loop of one episode.
#[derive(Debug, Clone)]
pub struct Motion {
    retries: u32,
    pub phase: Phase,
    pub counts: MoveCounts,
}

impl Motion {
    pub fn new(cfg: &MotionConfig) -> Self {
        Motion {
            retries: cfg.retries,
            phase: Phase::Ready { after_ns: 0 },
            counts: MoveCounts::default(),
        }
    }

    /// A step was taken from the inputs: none other is until its action has gone out
    /// and, for a move, its outcome has come.
    pub fn deciding(&mut self) {
        self.phase = Phase::Deciding;
    }

    /// An action went out.
    pub fn sent(&mut self, action: &Action) {
        self.phase = match action.kind {
            ActionKind::Stop => Phase::Done,
            ActionKind::MoveTo { .. } => Phase::Moving {
                action: action.clone(),
                retried: 0,
            },
        };
    }

    /// The step the robot may be observed for: inputs stamped at or after this count.
    pub fn ready_after(&self) -> Option<u64> {
        match self.phase {
            Phase::Ready { after_ns } => Some(after_ns),
            _ => None,
        }
    }

    /// The move under way, if any.
    pub fn moving(&self) -> Option<&Action> {
        match &self.phase {
            Phase::Moving { action, .. } => Some(action),
            _ => None,
        }
    }

    /// A move's outcome came.
    pub fn on_outcome(&mut self, o: &MoveOutcome) -> Next {
        let Phase::Moving { action, .. } = &self.phase else {
            return Next::Ignore;
        };
        if o.step != action.step || o.episode != action.episode {
            return Next::Ignore;
        }
        match o.status {
            MoveStatus::Arrived => {
                self.counts.arrived += 1;
                self.phase = Phase::Ready {
                    after_ns: o.stamp_ns,
                };
                Next::Step {
                    after_ns: o.stamp_ns,
                    blocked: None,
                }
            }
            MoveStatus::Aborted | MoveStatus::Cancelled => {
                self.counts.aborted += 1;
                self.failed(o.stamp_ns)
            }
        }
    }

    /// The move under way took too long (the caller cancels it); `now_ns` on the robot's
    /// clock as last seen.
    pub fn on_timeout(&mut self, now_ns: u64) -> Next {
        if !matches!(self.phase, Phase::Moving { .. }) {
            return Next::Ignore;
        }
        self.counts.timed_out += 1;
        self.failed(now_ns)
    }

    fn failed(&mut self, stamp_ns: u64) -> Next {
        let Phase::Moving { action, retried } = &mut self.phase else {
            return Next::Ignore;
        };
        if *retried < self.retries {
            *retried += 1;
            self.counts.retried += 1;
            return Next::Resend(action.clone());
        }
        let blocked = match &action.kind {
            ActionKind::MoveTo { candidate, .. } => Some(candidate.clone()),
            ActionKind::Stop => None,
        };
        self.counts.rechosen += 1;
        self.phase = Phase::Ready { after_ns: stamp_ns };
        Next::Step {
            after_ns: stamp_ns,
            blocked,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn action(step: u32) -> Action {
        Action {
            robot: "r".into(),
            episode: "e".into(),
            step,
            kind: ActionKind::MoveTo {
                candidate: "w".into(),
                position_m: [1.0, 0.0, 0.0],
                bearing_rad: 0.0,
            },
        }
    }

    fn outcome(step: u32, status: MoveStatus, stamp_ns: u64) -> MoveOutcome {
        MoveOutcome {
            robot: "r".into(),
            episode: "e".into(),
            step,
            status,
            stamp_ns,
        }
    }

    #[test]
    fn an_arrival_opens_the_next_step_after_its_stamp() {
        let mut m = Motion::new(&MotionConfig::default());
        assert_eq!(m.ready_after(), Some(0));
        m.sent(&action(0));
        assert_eq!(m.ready_after(), None, "nothing is acted on while moving");
        let other = outcome(7, MoveStatus::Arrived, 5);
        assert_eq!(m.on_outcome(&other), Next::Ignore);
        let next = m.on_outcome(&outcome(0, MoveStatus::Arrived, 9));
        assert_eq!(
            next,
            Next::Step {
                after_ns: 9,
                blocked: None
            }
        );
        assert_eq!(m.ready_after(), Some(9));
        assert_eq!(m.counts.arrived, 1);
    }

    #[test]
    fn an_abort_is_retried_then_rechosen_without_its_goal() {
        let mut m = Motion::new(&MotionConfig::default());
        m.sent(&action(3));
        let next = m.on_outcome(&outcome(3, MoveStatus::Aborted, 4));
        assert_eq!(next, Next::Resend(action(3)));
        assert_eq!(m.ready_after(), None);
        let next = m.on_timeout(8);
        assert_eq!(
            next,
            Next::Step {
                after_ns: 8,
                blocked: Some("w".into())
            }
        );
        let c = m.counts;
        assert_eq!(
            (c.aborted, c.timed_out, c.retried, c.rechosen),
            (1, 1, 1, 1)
        );
        assert_eq!(m.on_timeout(9), Next::Ignore, "no move under way");
    }
}
