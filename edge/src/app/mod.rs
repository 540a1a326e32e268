//! The edge's async shell: one robot's inputs (task, detections, candidates, plan
//! replies, shutdown) merged into one event loop that drives
//! [`EpisodeCore`](crate::episode::EpisodeCore); the loop itself is `event_loop`.

mod event_loop;
mod pairing;

use crate::client::PlanClient;
use crate::episode::CoreConfig;
use crate::ros2::EdgeNode;
use event_loop::EdgeLoop;
use serde::{Deserialize, Serialize};
use sfco_record::Recorder;
use std::future::Future;
use std::sync::Arc;
use zenoh::Session;

/// Totals over the edge's lifetime, printed on exit.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct EdgeStats {
    pub episodes: u32,
    pub steps: u32,
    pub planner_calls: u32,
    pub fallbacks: u32,
    /// Messages that could not be decoded (logged, then dropped).
    pub bad_messages: u32,
    /// Detections dropped as invalid (the episode reports' sum), and detections messages
    /// refused whole for a text over its limit.
    pub rejected_detections: u32,
    /// Candidates dropped as invalid (the episode reports' sum), and candidates messages
    /// refused whole for a text over its limit.
    pub rejected_candidates: u32,
    /// Plan replies that answered a request no longer pending.
    pub stale_replies: u32,
    /// Outputs that could not be published (counted and logged; the edge keeps running).
    #[serde(default)]
    pub failed_publishes: u32,
    /// The moves by outcome over the episodes with the closed loop ([`crate::motion`]).
    #[serde(default)]
    pub moves: sfco_shared::msg::MoveCounts,
    /// The edge step (the step's last input in -> action published) over the latest
    /// steps acted on at once (8192 at most), microseconds.
    #[serde(default)]
    pub step_us_p50: u32,
    #[serde(default)]
    pub step_us_p99: u32,
    /// Of the same steps, those acted on while a plan request was in flight (the robot
    /// kept moving while the slow planner thought), and the edge step's p99 over them
    /// and over the others, microseconds.
    #[serde(default)]
    pub steps_in_flight: u32,
    #[serde(default)]
    pub step_us_p99_in_flight: u32,
    #[serde(default)]
    pub step_us_p99_idle: u32,
    /// Of the same steps: the decision alone (bridge, trigger rule, navigator), without
    /// decoding, pairing and publishing, microseconds.
    #[serde(default)]
    pub decide_us_p50: u32,
    #[serde(default)]
    pub decide_us_p99: u32,
    /// The ROS 2 side's counts, when `--ros2` is on.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ros2: Option<sfco_ros2::Ros2Stats>,
}

/// What one robot's edge runs on.
pub struct RunParts {
    pub robot: String,
    pub cfg: CoreConfig,
    /// Actions, telemetry and reports as JSON (`application/json`) instead of bincode.
    pub json_outputs: bool,
    pub session: Session,
    pub client: Arc<PlanClient>,
    /// Logs every step, trigger and plan when `Some`.
    pub recorder: Option<Recorder>,
    /// Speaks ROS 2 (rmw_zenoh) through this node when `Some`.
    pub ros2: Option<EdgeNode>,
}

/// Runs one robot's edge until `shutdown` resolves. With `json_outputs`, actions,
/// telemetry and reports are JSON (`application/json`) instead of bincode.
pub async fn run(
    robot: String,
    cfg: CoreConfig,
    json_outputs: bool,
    session: Session,
    client: Arc<PlanClient>,
    shutdown: impl Future<Output = ()>,
) -> anyhow::Result<EdgeStats> {
    run_recorded(robot, cfg, json_outputs, session, client, None, shutdown).await
}

/// [`run`], also logging every step, trigger and plan to `recorder` when it is `Some`.
pub async fn run_recorded(
    robot: String,
    cfg: CoreConfig,
    json_outputs: bool,
    session: Session,
    client: Arc<PlanClient>,
    recorder: Option<Recorder>,
    shutdown: impl Future<Output = ()>,
) -> anyhow::Result<EdgeStats> {
    let parts = RunParts {
        robot,
        cfg,
        json_outputs,
        session,
        client,
        recorder,
        ros2: None,
    };
    run_with(parts, shutdown).await
}

/// [`run_recorded`] on `parts`, also speaking ROS 2 (rmw_zenoh) through `parts.ros2`
/// when it is `Some`: its inputs drive the same episodes as the native keys, and every
/// action, step and report also goes out on its topics.
pub async fn run_with(
    parts: RunParts,
    shutdown: impl Future<Output = ()>,
) -> anyhow::Result<EdgeStats> {
    EdgeLoop::open(parts).await?.run(shutdown).await
}
