//! SFCo-Nav on ROS 2: the rmw_zenoh wire layer both `sfco-edge --ros2` (the edge as a
//! ROS 2 node) and `sfco-sim serve --ros2` (a simulated ROS 2 robot) speak, so a ROS 2
//! robot (`RMW_IMPLEMENTATION=rmw_zenoh_cpp`) talks to the edge with no relay.
//!
//! | topic (default) | type | direction |
//! |---|---|---|
//! | `sfco/task` | `std_msgs/msg/String` | robot / operator -> edge |
//! | `sfco/detections` | `vision_msgs/msg/Detection3DArray` | detector -> edge |
//! | `sfco/waypoints` | `geometry_msgs/msg/PoseArray` | waypoint generator -> edge |
//! | `goal_pose` | `geometry_msgs/msg/PoseStamped` | edge -> Nav2 |
//! | `sfco/status` | `std_msgs/msg/String` (JSON) | edge -> anyone |
//! | `sfco/scene` | `std_msgs/msg/String` (JSON, [`convert::SceneText`]) | captioner -> edge |
//! | `odom` | `nav_msgs/msg/Odometry` | robot -> edge (the closed loop) |
//! | `navigate_to_pose/_action/status` | `action_msgs/msg/GoalStatusArray` | Nav2 -> edge |
//! | `navigate_to_pose/_action/cancel_goal` | `action_msgs/srv/CancelGoal` (service) | edge -> Nav2 |
//!
//! With odometry the edge closes the loop as on the native keys (`docs/robot.md`, "The
//! closed loop"): goals go out in the odometry frame, each goal's outcome is read from
//! Nav2's status topic (the first goal id that appears after a goal is sent is that
//! goal's), and a new task cancels the goal under way through the action's cancel
//! service. Without odometry the edge plays the open loop of robot protocol 6 (goals in
//! the base frame, steps paired by stamp).
//!
//! The CDR codec and the message structs are this crate's own, not `cdr-encoding` (serde
//! CDR) or `zenoh-ros-type`: the keys need each type's REP-2011 description for its
//! RIHS01 hash, which neither crate has, so a serde struct would be a second
//! description of every type beside [`msgs::TYPES`] that could drift from it; and
//! `zenoh-ros-type` (0.3) has no `nav_msgs` or `vision_msgs` and brings its own `zenoh`
//! with the `unstable` feature. The codec is checked byte for byte against Python
//! `rosbags` (`tests/ros2.rs`), and each hash against rosbags or ROS 2's own files.
//!
//! Relative names resolve under `[ros2] namespace`. Modules:
//! - [`cdr`]: the CDR codec; [`msgs`]: the messages and their RIHS01 type hashes;
//! - [`keys`]: rmw_zenoh's topic keys, liveliness tokens and attachment;
//! - [`convert`]: ROS messages <-> `sfco_shared::msg` messages (pure: frames, step
//!   pairing, waypoint ids);
//! - [`diagnostics`]: the edge's `/diagnostics` status (pure: level, message, pairs);
//! - [`node`]: the Zenoh side of a node (liveliness tokens, publishers, subscriptions,
//!   received samples).

pub mod cdr;
pub mod convert;
pub mod diagnostics;
pub mod keys;
pub mod msgs;
pub mod node;

use serde::{Deserialize, Serialize};
use thiserror::Error;

/// The ROS 2 distribution the robot runs: it decides the type-hash field of every key.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Distro {
    /// Jazzy and later: `RIHS01_<sha256>` type hashes.
    #[default]
    Jazzy,
    /// Humble: `TypeHashNotSupported`.
    Humble,
}

impl std::str::FromStr for Distro {
    type Err = Ros2Error;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.trim().to_ascii_lowercase().as_str() {
            "jazzy" => Ok(Distro::Jazzy),
            "humble" => Ok(Distro::Humble),
            _ => Err(Ros2Error::Distro(s.to_owned())),
        }
    }
}

/// A name, value or message the ROS 2 side refused.
#[derive(Debug, Clone, Error, PartialEq, Eq)]
pub enum Ros2Error {
    #[error("unknown ROS 2 distro {0:?}: expected jazzy or humble")]
    Distro(String),
    #[error("{what} {name:?} {why}")]
    Name {
        what: &'static str,
        name: String,
        why: String,
    },
    #[error("no type description for {0}")]
    UnknownType(String),
    #[error("rmw_zenoh attachment of {0} bytes is not 8 + 8 + 1 + 16 (GID length 16)")]
    Attachment(usize),
    #[error("[ros2] {0}")]
    Config(String),
}

/// `[ros2]` in `config/edge.toml`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Ros2Config {
    /// Speak rmw_zenoh beside the native keys (`--ros2`).
    pub enabled: bool,
    /// `ROS_DOMAIN_ID`.
    pub domain_id: u32,
    /// Namespace of the node and of relative topic names (`""`: the root).
    pub namespace: String,
    pub node_name: String,
    pub distro: Distro,
    /// REP-105 base frame: every input's `header.frame_id` must be this.
    pub base_frame: String,
    pub task_topic: String,
    pub detections_topic: String,
    pub waypoints_topic: String,
    pub goal_topic: String,
    pub status_topic: String,
    /// `std_msgs/msg/String`: what the robot's captioner says of the step's views (see
    /// [`convert::SceneText`]). A robot without a captioner never publishes it.
    pub scene_topic: String,
    /// A waypoint this close (metres, in the edge's odometry frame) to one seen before
    /// gets that waypoint's id.
    pub waypoint_match_m: f64,
    /// Where the robot's pose comes from: `odom` (`nav_msgs/msg/Odometry` on
    /// `odom_topic`) or `tf` (`odom_frame -> base_frame` on `/tf`).
    pub pose_source: PoseSource,
    /// `nav_msgs/msg/Odometry` of the base in the odometry frame: the closed loop.
    pub odom_topic: String,
    /// REP-105 odometry frame: odometry's `header.frame_id`, and the frame of goals
    /// with the closed loop.
    pub odom_frame: String,
    /// Nav2's `navigate_to_pose` status topic (`action_msgs/msg/GoalStatusArray`).
    pub goal_status_topic: String,
    /// Nav2's `navigate_to_pose` cancel service (`action_msgs/srv/CancelGoal`).
    pub cancel_service: String,
    /// QoS of the detections subscription: `sensor_data` (best effort, keep-last 5, as
    /// a camera-rate detector publishes) or `reliable`.
    pub detections_qos: Qos,
    /// How long a cancel request waits for Nav2's answer, seconds.
    pub cancel_timeout_s: f64,
}

/// Where the closed loop's pose comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PoseSource {
    /// `nav_msgs/msg/Odometry` on `odom_topic`.
    #[default]
    Odom,
    /// The `odom_frame -> base_frame` transform on `/tf` (`tf2_msgs/msg/TFMessage`).
    Tf,
}

/// The topic every tf broadcaster publishes on.
pub const TF_TOPIC: &str = "/tf";

/// A subscription's QoS profile.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Qos {
    /// `rclcpp::SensorDataQoS`: best effort, volatile, keep-last 5.
    #[default]
    SensorData,
    /// Reliable, volatile, keep-last 10.
    Reliable,
}

impl Qos {
    /// rmw_zenoh's QoS field of a liveliness token.
    pub fn keyexpr(self) -> &'static str {
        match self {
            Qos::SensorData => keys::QOS_SENSOR_DATA,
            Qos::Reliable => keys::QOS_KEEP_LAST_10,
        }
    }
}

impl Default for Ros2Config {
    fn default() -> Self {
        Ros2Config {
            enabled: false,
            domain_id: 0,
            namespace: String::new(),
            node_name: "sfco_edge".into(),
            distro: Distro::Jazzy,
            base_frame: "base_link".into(),
            task_topic: "sfco/task".into(),
            detections_topic: "sfco/detections".into(),
            waypoints_topic: "sfco/waypoints".into(),
            goal_topic: "goal_pose".into(),
            status_topic: "sfco/status".into(),
            scene_topic: "sfco/scene".into(),
            waypoint_match_m: 0.25,
            pose_source: PoseSource::Odom,
            odom_topic: "odom".into(),
            odom_frame: "odom".into(),
            goal_status_topic: "navigate_to_pose/_action/status".into(),
            cancel_service: "navigate_to_pose/_action/cancel_goal".into(),
            detections_qos: Qos::SensorData,
            cancel_timeout_s: 2.0,
        }
    }
}

/// The fully qualified topic names of one configuration.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Topics {
    pub task: String,
    pub detections: String,
    pub waypoints: String,
    pub goal: String,
    pub status: String,
    pub scene: String,
    pub odom: String,
    pub goal_status: String,
    pub cancel: String,
}

impl Ros2Config {
    /// Checks names and values (pure).
    pub fn validate(&self) -> Result<(), Ros2Error> {
        keys::namespace(&self.namespace)?;
        keys::node_name(&self.node_name)?;
        self.topics()?;
        if self.base_frame.trim().is_empty() || self.odom_frame.trim().is_empty() {
            return Err(Ros2Error::Config(
                "base_frame or odom_frame is empty".into(),
            ));
        }
        if !(self.cancel_timeout_s.is_finite() && self.cancel_timeout_s > 0.0) {
            return Err(Ros2Error::Config(format!(
                "cancel_timeout_s {} must be a positive number of seconds",
                self.cancel_timeout_s
            )));
        }
        // ROS_DOMAIN_ID: 0..=232 is what DDS allows; rmw_zenoh takes any, keep it sane.
        if self.domain_id > 232 {
            return Err(Ros2Error::Config(format!(
                "domain_id {} is over 232",
                self.domain_id
            )));
        }
        if !(self.waypoint_match_m.is_finite() && self.waypoint_match_m > 0.0) {
            return Err(Ros2Error::Config(format!(
                "waypoint_match_m {} must be a positive number of metres",
                self.waypoint_match_m
            )));
        }
        Ok(())
    }

    pub fn topics(&self) -> Result<Topics, Ros2Error> {
        let fq = |t: &str| keys::fully_qualified(&self.namespace, t);
        Ok(Topics {
            task: fq(&self.task_topic)?,
            detections: fq(&self.detections_topic)?,
            waypoints: fq(&self.waypoints_topic)?,
            goal: fq(&self.goal_topic)?,
            status: fq(&self.status_topic)?,
            scene: fq(&self.scene_topic)?,
            odom: fq(&self.odom_topic)?,
            goal_status: fq(&self.goal_status_topic)?,
            cancel: fq(&self.cancel_service)?,
        })
    }
}

/// What the ROS 2 side of a node counted over its lifetime.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default)]
pub struct Ros2Stats {
    /// Messages received on the input topics.
    pub received: u32,
    /// Messages that did not decode (CDR, JSON task): dropped.
    pub bad_messages: u32,
    /// Messages in another frame than the base frame: dropped.
    pub wrong_frame: u32,
    /// Observations older than the step being played, or with an invalid stamp.
    pub stale: u32,
    /// Single detections dropped (no hypothesis, another frame).
    pub rejected_detections: u32,
    /// Waypoints dropped (NaN or infinite position).
    pub rejected_waypoints: u32,
    /// Scene texts refused (not the scene JSON, or a caption over `MAX_SCENE_BYTES`),
    /// and scene messages of no step played (dropped).
    pub rejected_scenes: u32,
    /// Inputs that came without an rmw_zenoh attachment (accepted).
    pub no_attachment: u32,
    /// Inputs whose attachment is not rmw_zenoh's 33-byte layout, e.g. the labelled one
    /// of rmw_zenoh Jazzy 0.2.0-0.2.3 (accepted: nothing reads the attachment's values).
    pub bad_attachments: u32,
    pub goals: u32,
    pub statuses: u32,
    /// Odometry messages taken (the closed loop).
    pub odometry: u32,
    /// Transforms of `/tf` that were the base's pose in the odometry frame.
    pub tf_poses: u32,
    /// Odometry refused (another frame, NaN or infinite pose).
    pub rejected_odometry: u32,
    /// Goal outcomes read from Nav2's status topic.
    pub outcomes: u32,
    /// Cancel requests sent to Nav2, and those that got no answer or an error.
    pub cancels: u32,
    pub failed_cancels: u32,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_validate_and_resolve() {
        let c = Ros2Config::default();
        c.validate().unwrap();
        let t = c.topics().unwrap();
        assert_eq!(t.goal, "/goal_pose");
        assert_eq!(t.detections, "/sfco/detections");
        let c = Ros2Config {
            namespace: "/robot1".into(),
            ..Ros2Config::default()
        };
        assert_eq!(c.topics().unwrap().goal, "/robot1/goal_pose");
    }

    #[test]
    fn an_unknown_distro_is_a_clear_error() {
        assert_eq!(
            "foxy".parse::<Distro>().unwrap_err().to_string(),
            "unknown ROS 2 distro \"foxy\": expected jazzy or humble"
        );
        assert_eq!("Humble".parse::<Distro>().unwrap(), Distro::Humble);
        let e = toml::from_str::<Ros2Config>("distro = \"iron\"").unwrap_err();
        assert!(e.to_string().contains("jazzy"), "{e}");
    }

    #[test]
    fn bad_values_are_refused() {
        for c in [
            Ros2Config {
                namespace: "robot1".into(),
                ..Ros2Config::default()
            },
            Ros2Config {
                goal_topic: "goal/*".into(),
                ..Ros2Config::default()
            },
            Ros2Config {
                base_frame: " ".into(),
                ..Ros2Config::default()
            },
            Ros2Config {
                waypoint_match_m: f64::NAN,
                ..Ros2Config::default()
            },
            Ros2Config {
                domain_id: 1000,
                ..Ros2Config::default()
            },
        ] {
            assert!(c.validate().is_err(), "{c:?}");
        }
    }
}
