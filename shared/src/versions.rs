//! The robot protocol's older layouts, frozen, and the [`Message`] impls of the robot
//! messages whose layout changed since [`OLDEST_ROBOT_PROTOCOL_VERSION`].
//!
//! bincode has no field names, so a message of an older version is read in the layout
//! that version wrote and then converted: a field added since takes its default (the
//! value that means "not known"). JSON takes the same path, so a field an older robot
//! sends under a name that only a later version defined is ignored, as it was then.
//! Writing an older version leaves the later fields out (for replies to an older robot).
//!
//! | message | layouts |
//! |---|---|
//! | `Detections` | 1-5: no `scene`; 6: today's |
//! | `Candidates` | 1-4: no `free_m`; 5: no `scene`; 6: today's |
//! | `EpisodeReport` | 1; 2: `input_wait_us`, `rejected_candidates`, `stale_replies`; 3-6: `trace`; 7: today's (`moves`) |
//! | `Task`, `Action`, `Telemetry` | one layout in every version |
//! | `Odometry`, `MoveOutcome`, `Cancel` | new in 7 |
//!
//! To add an optional field to a robot message: add it with `#[serde(default)]` (and
//! `Default` on the struct), bump [`ROBOT_PROTOCOL_VERSION`], freeze the layout it had
//! here as `vN` (the version before), add its line to the message's `layouts!` below, and
//! add a line to `docs/robot.md`'s "Versions". The conversions fill new fields from
//! `Default`, so older layouts need no change.
//!
//! [`OLDEST_ROBOT_PROTOCOL_VERSION`]: crate::msg::OLDEST_ROBOT_PROTOCOL_VERSION
//! [`ROBOT_PROTOCOL_VERSION`]: crate::msg::ROBOT_PROTOCOL_VERSION

use crate::msg::{self, Message, Protocol, StopReason, TextTooLong};
use serde::{Deserialize, Deserializer, Serialize, Serializer};

/// Reads `Old`'s layout and converts it up.
fn read<'de, Old, New, D>(de: D) -> Result<New, D::Error>
where
    Old: Deserialize<'de> + Into<New>,
    D: Deserializer<'de>,
{
    Old::deserialize(de).map(Into::into)
}

/// Writes `msg` in `Old`'s layout.
fn write<'a, Old, New, S>(msg: &'a New, ser: S) -> Result<S::Ok, S::Error>
where
    Old: Serialize + From<&'a New>,
    S: Serializer,
{
    Old::from(msg).serialize(ser)
}

/// The [`Message`] impl of a robot message with older layouts: each pattern of versions
/// reads and writes its frozen layout, the versions after them today's.
macro_rules! layouts {
    ($t:ident { $($versions:pat => $old:ty,)* } $(check: $check:ident)?) => {
        impl Message for msg::$t {
            const NAME: &'static str = stringify!($t);
            const PROTOCOL: Protocol = Protocol::Robot;

            fn deserialize_version<'de, D: Deserializer<'de>>(
                version: u16,
                de: D,
            ) -> Result<Self, D::Error> {
                match version {
                    $($versions => read::<$old, _, _>(de),)*
                    _ => Self::deserialize(de),
                }
            }

            fn serialize_version<S: Serializer>(
                &self,
                version: u16,
                ser: S,
            ) -> Result<S::Ok, S::Error> {
                match version {
                    $($versions => write::<$old, _, _>(self, ser),)*
                    _ => self.serialize(ser),
                }
            }

            $(fn check(&self) -> Result<(), TextTooLong> {
                self.$check()
            })?
        }
    };
}

layouts!(Detections {
    1..=5 => v5::Detections,
} check: check_scene);

layouts!(Candidates {
    1..=4 => CandidatesOf<v4::Candidate>,
    5 => CandidatesOf<v5::Candidate>,
} check: check_scenes);

layouts!(EpisodeReport {
    1 => v1::EpisodeReport,
    2 => v2::EpisodeReport,
    3..=6 => v6::EpisodeReport,
});

/// `Candidates` with the `Candidate` layout `C` of an older version (the message around
/// its candidates never changed).
#[derive(Serialize, Deserialize)]
struct CandidatesOf<C> {
    robot: String,
    step: u32,
    stamp_ns: u64,
    at: String,
    candidates: Vec<C>,
}

impl<C: Into<msg::Candidate>> From<CandidatesOf<C>> for msg::Candidates {
    fn from(c: CandidatesOf<C>) -> Self {
        msg::Candidates {
            robot: c.robot,
            step: c.step,
            stamp_ns: c.stamp_ns,
            at: c.at,
            candidates: c.candidates.into_iter().map(Into::into).collect(),
        }
    }
}

impl<'a, C: From<&'a msg::Candidate>> From<&'a msg::Candidates> for CandidatesOf<C> {
    fn from(c: &'a msg::Candidates) -> Self {
        CandidatesOf {
            robot: c.robot.clone(),
            step: c.step,
            stamp_ns: c.stamp_ns,
            at: c.at.clone(),
            candidates: c.candidates.iter().map(Into::into).collect(),
        }
    }
}

/// A frozen layout: a struct of `$name`'s fields as they were then, in their order (a
/// few to a line, grouped as in the message), read
/// into today's `msg::$name` (the later fields from `Default`) and written from it.
macro_rules! frozen {
    ($name:ident { $($(#[$attr:meta])* $field:ident: $ty:ty,)* }) => {
        #[derive(Serialize, Deserialize)]
        pub struct $name {
            $($(#[$attr])* $field: $ty,)*
        }

        impl From<$name> for msg::$name {
            fn from(old: $name) -> Self {
                msg::$name {
                    $($field: old.$field,)*
                    ..Default::default()
                }
            }
        }

        impl From<&msg::$name> for $name {
            fn from(new: &msg::$name) -> Self {
                $name {
                    $($field: Clone::clone(&new.$field),)*
                }
            }
        }
    };
}

/// Robot protocol 1 (`EpisodeReport` before the candidate and stale-reply counts).
mod v1 {
    use super::*;

    frozen!(EpisodeReport {
        robot: String, episode: String, steps: u32, stop: Option<StopReason>,
        planner_calls: u32, fallbacks: u32, l_tok: u64, v_tok: u64, l_time_s: f64, v_time_s: f64,
        step_us: Vec<u32>, trigger_rtt_ms: Vec<f32>, rejected_detections: u32,
    });
}

/// Robot protocol 2 (`EpisodeReport` before its trace). Version 2 first went out without
/// `input_wait_us`; this is its last layout, the one version 3 built on.
mod v2 {
    use super::*;

    frozen!(EpisodeReport {
        robot: String, episode: String, steps: u32, stop: Option<StopReason>,
        planner_calls: u32, fallbacks: u32, l_tok: u64, v_tok: u64, l_time_s: f64, v_time_s: f64,
        step_us: Vec<u32>, input_wait_us: Vec<u32>, trigger_rtt_ms: Vec<f32>,
        rejected_detections: u32, rejected_candidates: u32, stale_replies: u32,
    });
}

/// Robot protocol 3 to 6 (`EpisodeReport` before its move counts).
mod v6 {
    use super::*;

    frozen!(EpisodeReport {
        robot: String, episode: String, steps: u32, stop: Option<StopReason>,
        planner_calls: u32, fallbacks: u32, l_tok: u64, v_tok: u64, l_time_s: f64, v_time_s: f64,
        step_us: Vec<u32>, input_wait_us: Vec<u32>, trigger_rtt_ms: Vec<f32>,
        rejected_detections: u32, rejected_candidates: u32, stale_replies: u32,
        trace: Vec<msg::StepMark>,
    });
}

/// Robot protocol 4 and before (`Candidate` before `free_m`).
mod v4 {
    use super::*;

    frozen!(Candidate {
        id: String, position_m: [f32; 3], dist_m: f32, bearing_rad: f32,
        #[serde(default)] elevation_rad: f32,
        #[serde(default)] view_labels: Vec<String>,
    });
}

/// Robot protocol 5 and before (`Detections` before its scene text); 5 (`Candidate`
/// before its scene text).
mod v5 {
    use super::*;

    frozen!(Detections {
        robot: String, step: u32, stamp_ns: u64, objects: Vec<msg::Detection>,
        #[serde(default)] detect_s: f64,
        #[serde(default)] vision_tokens: u32,
    });

    frozen!(Candidate {
        id: String, position_m: [f32; 3], dist_m: f32, bearing_rad: f32,
        #[serde(default)] elevation_rad: f32,
        #[serde(default)] view_labels: Vec<String>,
        #[serde(default)] free_m: f32,
    });
}
