//! What an edge tells about itself on its stats queryable, `sfco/robot/{robot}/stats`
//! (JSON), and what `sfco-cloud status` lists for a robot. The edge fills it; the same
//! key-value pairs go on `/diagnostics` in `--ros2` mode.

use serde::{Deserialize, Serialize};

/// One robot's state and counters, as its edge last saw them.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct RobotStats {
    pub robot: String,
    /// The episode being run, or the last one ("" before the first task).
    pub episode: String,
    /// Steps taken in that episode.
    pub step: u32,
    /// The last step's trigger confidence C_t (None before the first step).
    pub last_confidence: Option<f64>,
    /// The last action sent, e.g. `forward` or `stop`.
    pub last_action: Option<String>,
    /// True while no planner replica is alive and the edge plans locally.
    pub degraded: bool,
    /// Plans received, from the cloud or the local planner: `planner_calls - fallbacks`
    /// came from the cloud.
    pub planner_calls: u64,
    /// Plans made by the local planner because the cloud did not answer.
    pub fallbacks: u64,
    /// Episodes finished, steps taken, messages rejected, replies that came too late.
    pub episodes: u64,
    pub steps: u64,
    pub bad_messages: u64,
    pub stale_replies: u64,
    /// Edge step latency and plan round trip, milliseconds.
    pub step_ms_p50: f64,
    pub step_ms_p99: f64,
    pub plan_rtt_ms_p50: f64,
    pub plan_rtt_ms_p99: f64,
}
