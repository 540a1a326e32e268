//! The messages of every link, named by direction.
//!
//! Frames: the agent frame follows ROS REP-103: `x` forward, `y` left, `z` up, metres.
//! Bearings are measured in that frame, counter-clockwise positive (left is positive),
//! `bearing_rad = atan2(y, x)`; elevation is positive upwards. (The Matterport simulator's
//! heading grows clockwise; `sfco-sim` converts at its boundary.)
//!
//! Every message travels inside a versioned frame written by [`crate::wire`]. There are
//! two protocols, each with a version of its own ([`Protocol`]):
//! - the robot protocol ([`ROBOT_PROTOCOL_VERSION`]): [`Task`], [`Detections`],
//!   [`Candidates`], [`Action`], [`Telemetry`] and [`EpisodeReport`]. A reader takes every
//!   version from [`OLDEST_ROBOT_PROTOCOL_VERSION`] up, so a robot keeps working across
//!   releases: a field is only ever added, optional with a default, in a new version.
//!   The older layouts, where they differ from today's, live in the `versions` module,
//!   with these messages' [`Message`] impls;
//! - the edge-cloud protocol ([`CLOUD_PROTOCOL_VERSION`]): [`PlanRequest`] and
//!   [`PlanReply`]. Edge and cloud ship together, so another version is refused.

use serde::{Deserialize, Deserializer, Serialize, Serializer};
use thiserror::Error;

/// Version of the edge-cloud protocol ([`PlanRequest`], [`PlanReply`] and the plan types
/// inside them); bumped on any change to them. Only this exact version is read.
pub const CLOUD_PROTOCOL_VERSION: u16 = 7;

/// Version of the robot protocol (the messages a robot and its operator exchange with the
/// edge); bumped when one of them gains a field. What each version changed is listed in
/// `docs/robot.md` ("Versions").
pub const ROBOT_PROTOCOL_VERSION: u16 = 7;

/// Longest scene text accepted ([`Detections::scene`], [`Candidate::scene`]), bytes of
/// UTF-8: a caption of a view is a sentence. A message with a longer one is refused.
pub const MAX_SCENE_BYTES: usize = 512;

/// Oldest robot protocol version still read (its messages mean what they meant then).
pub const OLDEST_ROBOT_PROTOCOL_VERSION: u16 = 1;

/// The protocol a message belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Protocol {
    /// Robot and operator <-> edge: every version from [`OLDEST_ROBOT_PROTOCOL_VERSION`]
    /// to [`ROBOT_PROTOCOL_VERSION`] is read.
    Robot,
    /// Edge <-> cloud: only [`CLOUD_PROTOCOL_VERSION`] is read.
    Cloud,
}

impl Protocol {
    /// The version this build writes.
    pub const fn current(self) -> u16 {
        match self {
            Protocol::Robot => ROBOT_PROTOCOL_VERSION,
            Protocol::Cloud => CLOUD_PROTOCOL_VERSION,
        }
    }

    /// The oldest version this build reads.
    pub const fn oldest(self) -> u16 {
        match self {
            Protocol::Robot => OLDEST_ROBOT_PROTOCOL_VERSION,
            Protocol::Cloud => CLOUD_PROTOCOL_VERSION,
        }
    }

    /// True when this build reads (and can write) `version`.
    pub const fn reads(self, version: u16) -> bool {
        self.oldest() <= version && version <= self.current()
    }

    /// The versions read, as text: `5`, or `1 to 6`.
    pub fn range(self) -> String {
        if self.oldest() == self.current() {
            self.current().to_string()
        } else {
            format!("{} to {}", self.oldest(), self.current())
        }
    }
}

impl std::fmt::Display for Protocol {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Protocol::Robot => "robot",
            Protocol::Cloud => "edge-cloud",
        })
    }
}

/// A message text over its byte limit; the message is refused.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
#[error("{field} has {bytes} bytes, over the limit of {limit} bytes")]
pub struct TextTooLong {
    /// Which text, as a path into the message (`scene`, `candidates[2].scene`).
    pub field: String,
    pub bytes: usize,
    pub limit: usize,
}

/// Marker for the types that may cross the wire.
pub trait Message: Serialize + serde::de::DeserializeOwned {
    /// Human-readable name, used in errors.
    const NAME: &'static str;
    /// The protocol it belongs to, which decides the versions read.
    const PROTOCOL: Protocol;

    /// Reads the message as a peer speaking `version` (one [`Protocol::reads`]) laid it
    /// out. The default is today's layout, right for a message that never changed.
    fn deserialize_version<'de, D: Deserializer<'de>>(
        version: u16,
        de: D,
    ) -> Result<Self, D::Error> {
        let _ = version;
        Self::deserialize(de)
    }

    /// Writes the message as a peer speaking `version` reads it (the fields that version
    /// has). The default is today's layout.
    fn serialize_version<S: Serializer>(&self, version: u16, ser: S) -> Result<S::Ok, S::Error> {
        let _ = version;
        self.serialize(ser)
    }

    /// Checks the limits the codec alone does not (a text's bytes); a decoded message
    /// that fails is refused.
    fn check(&self) -> Result<(), TextTooLong> {
        Ok(())
    }
}

macro_rules! message {
    ($protocol:ident: $($t:ty => $name:literal),* $(,)?) => {
        $(impl Message for $t {
            const NAME: &'static str = $name;
            const PROTOCOL: Protocol = Protocol::$protocol;
        })*
    };
}

// The robot messages whose layout changed (Detections, Candidates, EpisodeReport)
// implement `Message` in the `versions` module, beside their older layouts.
message! {
    Robot: Task => "Task",
    Action => "Action",
    Telemetry => "Telemetry",
    Odometry => "Odometry",
    MoveOutcome => "MoveOutcome",
    Cancel => "Cancel",
}

message! {
    Cloud: PlanRequest => "PlanRequest",
    PlanReply => "PlanReply",
}

// ---------------------------------------------------------------------------------------
// operator_to_edge

/// What kind of instruction a task carries. It decides how success is judged and which
/// navigator preset the edge runs (`core.navigator` or `core.object_goal`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum TaskKind {
    /// A route to follow, step by step (R2R).
    #[default]
    R2r,
    /// An object to find, named with its room (REVERIE): the robot searches.
    Reverie,
}

/// Starts an episode on a robot.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Task {
    pub robot: String,
    pub episode: String,
    pub instruction: String,
    #[serde(default)]
    pub kind: TaskKind,
}

// ---------------------------------------------------------------------------------------
// robot_to_edge

/// One detected object.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Detection {
    /// Raw detector label; the edge normalises it with [`crate::labels::normalize`].
    pub label: String,
    /// Detector score in `[0, 1]`.
    pub score: f32,
    /// Position relative to the agent (REP-103 agent frame), metres.
    pub position_m: [f32; 3],
    /// Distance from the agent, metres.
    pub dist_m: f32,
    /// Bearing in the agent frame, radians, left positive.
    pub bearing_rad: f32,
    /// Elevation, radians, up positive.
    #[serde(default)]
    pub elevation_rad: f32,
    /// A detector-side track id, when the detector has one.
    #[serde(default)]
    pub track_id: Option<String>,
}

/// The objects a robot detected at one control step.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Detections {
    pub robot: String,
    /// Control step this observation belongs to; the edge pairs it with the
    /// [`Candidates`] of the same step.
    pub step: u32,
    /// Capture time, nanoseconds since the Unix epoch.
    pub stamp_ns: u64,
    pub objects: Vec<Detection>,
    /// Wall time the detector spent on this observation, seconds (V-Time).
    #[serde(default)]
    pub detect_s: f64,
    /// Image tokens sent to a VLM for this observation (V-Tok; 0 with a detector).
    #[serde(default)]
    pub vision_tokens: u32,
    /// A caption of the view ahead, from the robot's captioner (None: no captioner), at
    /// most [`MAX_SCENE_BYTES`]. Robot protocol 6.
    #[serde(default)]
    pub scene: Option<String>,
}

/// `text` at `field`, checked against [`MAX_SCENE_BYTES`].
fn check_scene(text: Option<&str>, field: impl FnOnce() -> String) -> Result<(), TextTooLong> {
    match text {
        Some(t) if t.len() > MAX_SCENE_BYTES => Err(TextTooLong {
            field: field(),
            bytes: t.len(),
            limit: MAX_SCENE_BYTES,
        }),
        _ => Ok(()),
    }
}

impl Detections {
    /// Checks the scene text's size ([`MAX_SCENE_BYTES`]).
    pub fn check_scene(&self) -> Result<(), TextTooLong> {
        check_scene(self.scene.as_deref(), || "scene".into())
    }
}

/// One navigable waypoint the robot could move to next.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Candidate {
    /// Stable id (a viewpoint id in the simulator, a waypoint id on a robot).
    pub id: String,
    /// Position relative to the agent (REP-103 agent frame), metres.
    pub position_m: [f32; 3],
    pub dist_m: f32,
    /// Bearing, radians, left positive.
    pub bearing_rad: f32,
    /// Elevation, radians, up positive (stairs show here).
    #[serde(default)]
    pub elevation_rad: f32,
    /// Labels (normalised or raw) of objects visible in the direction of this candidate,
    /// if the robot knows them; the edge also derives them from the detections.
    #[serde(default)]
    pub view_labels: Vec<String>,
    /// Free space seen beyond the candidate: how far the robot sees along its direction,
    /// metres, from the robot (a depth or laser range; 0: not known). Robot protocol 5.
    #[serde(default)]
    pub free_m: f32,
    /// A caption of the view towards the candidate, from the robot's captioner (None: no
    /// captioner), at most [`MAX_SCENE_BYTES`]. Robot protocol 6.
    #[serde(default)]
    pub scene: Option<String>,
}

/// The navigable candidates at one control step.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Candidates {
    pub robot: String,
    pub step: u32,
    pub stamp_ns: u64,
    /// Where the agent is (a viewpoint or waypoint id).
    pub at: String,
    pub candidates: Vec<Candidate>,
}

impl Candidates {
    /// Checks every candidate's scene text size ([`MAX_SCENE_BYTES`]).
    pub fn check_scenes(&self) -> Result<(), TextTooLong> {
        self.candidates.iter().enumerate().try_for_each(|(i, c)| {
            check_scene(c.scene.as_deref(), || format!("candidates[{i}].scene"))
        })
    }
}

/// The robot's pose from its odometry (or from tf, `odom -> base_link`): where the base
/// is in the `odom` frame (REP-105: continuous, drifting, never jumping). Robot protocol
/// 7. A robot that publishes it gets the edge's closed loop: its pose comes from here,
/// not from dead reckoning over the moves.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Odometry {
    pub robot: String,
    /// When the pose held, nanoseconds on the robot's clock (the clock its detections
    /// and candidates are stamped with).
    pub stamp_ns: u64,
    /// Base position in the `odom` frame, metres.
    pub position_m: [f32; 3],
    /// Base yaw in the `odom` frame, radians, left positive.
    pub yaw_rad: f32,
}

/// How a move ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MoveStatus {
    /// The robot reached the goal, within its controller's tolerance.
    Arrived,
    /// The motion stack gave up (no path, an obstacle, a stop short of the goal); the
    /// robot is wherever it stopped.
    Aborted,
    /// The move was cancelled (a [`Cancel`], a new task).
    Cancelled,
}

/// The outcome of the move an [`Action`] asked for (Nav2's goal status, in short).
/// Robot protocol 7: a robot that sends it gets the edge's closed loop, which waits for
/// it before the next step.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MoveOutcome {
    pub robot: String,
    pub episode: String,
    /// The step of the action the move carried out.
    pub step: u32,
    pub status: MoveStatus,
    /// When the move ended, nanoseconds on the robot's clock: the next step is made of
    /// detections and candidates stamped at or after it.
    pub stamp_ns: u64,
}

// ---------------------------------------------------------------------------------------
// edge_to_robot

/// Stops the move of `step`, when it still runs (a new task, a stop, a move that took
/// too long). Robot protocol 7; sent only to a robot that has sent a [`MoveOutcome`] or
/// [`Odometry`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Cancel {
    pub robot: String,
    pub episode: String,
    pub step: u32,
}

/// What the robot should do next.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum ActionKind {
    /// Move to a candidate, given by id and by its pose relative to the agent.
    MoveTo {
        candidate: String,
        position_m: [f32; 3],
        bearing_rad: f32,
    },
    /// The episode is over.
    Stop,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Action {
    pub robot: String,
    pub episode: String,
    /// The step this action answers.
    pub step: u32,
    pub kind: ActionKind,
}

// ---------------------------------------------------------------------------------------
// plan types (shared by requests, replies and planners)

/// The navigator's skills.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, PartialOrd, Ord)]
#[serde(rename_all = "snake_case")]
pub enum Skill {
    Approach,
    Through,
    Up,
    Down,
    TurnLeft,
    TurnRight,
    Forward,
    Stop,
    /// Turn back: head the way the robot came from (appended last, so the bincode
    /// indices of the others stay).
    TurnAround,
    /// Walk back over the known map to the waypoint named by the subgoal's `object` (a
    /// waypoint id of the request's [`WorldView`]), then go on with the chain.
    Return,
    /// Stop where the robot stands now (the subgoal's `object` is not looked for).
    StopHere,
}

impl Skill {
    pub const ALL: [Skill; 11] = [
        Skill::Approach,
        Skill::Through,
        Skill::Up,
        Skill::Down,
        Skill::TurnLeft,
        Skill::TurnRight,
        Skill::Forward,
        Skill::Stop,
        Skill::TurnAround,
        Skill::Return,
        Skill::StopHere,
    ];

    pub fn as_str(self) -> &'static str {
        match self {
            Skill::Approach => "approach",
            Skill::Through => "through",
            Skill::Up => "up",
            Skill::Down => "down",
            Skill::TurnLeft => "turn_left",
            Skill::TurnRight => "turn_right",
            Skill::Forward => "forward",
            Skill::Stop => "stop",
            Skill::TurnAround => "turn_around",
            Skill::Return => "return",
            Skill::StopHere => "stop_here",
        }
    }
}

impl std::fmt::Display for Skill {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// A skill name that is none of [`Skill::ALL`].
#[derive(Debug, Clone, PartialEq, Eq, Error)]
#[error("unknown skill {name:?}; expected one of {}", Skill::ALL.map(Skill::as_str).join(", "))]
pub struct UnknownSkill {
    /// The name as read (trimmed, lower case, `_` for spaces and dashes).
    pub name: String,
}

impl std::str::FromStr for Skill {
    type Err = UnknownSkill;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let name = s.trim().to_ascii_lowercase().replace([' ', '-'], "_");
        Skill::ALL
            .into_iter()
            .find(|k| k.as_str() == name)
            .ok_or(UnknownSkill { name })
    }
}

/// The planner's semantic prior for the scene around a subgoal: a small object graph.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct ImaginedGraph {
    /// Normalised object labels; node 0 is the subgoal object itself when present.
    pub nodes: Vec<String>,
    /// Undirected "near" relations between nodes, by index.
    #[serde(default)]
    pub edges: Vec<[u16; 2]>,
}

/// One element of the subgoal chain: `(object, skill, imagined graph)`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Subgoal {
    pub object: String,
    pub skill: Skill,
    pub imagined: ImaginedGraph,
}

/// Planner cost of one plan.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Usage {
    pub prompt_tokens: u32,
    pub completion_tokens: u32,
    /// Wall time of the planner call(s), milliseconds.
    pub latency_ms: f64,
    /// Number of LLM calls (retries and repairs included).
    #[serde(default)]
    pub calls: u32,
}

/// The output of the three stages of the slow planner.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Plan {
    /// Final Object Identifier: `o_goal`.
    pub goal: String,
    /// Policy Analyzer: reasoning trace `R_t`.
    pub reasoning: String,
    /// Subgoal Chain Generator: `[(o, sk, G^i)]`, immediate subgoal first.
    pub chain: Vec<Subgoal>,
    /// How long the planner expects the whole instructed route to be, from the start,
    /// metres (None: no estimate). The navigator spreads the chain over it.
    #[serde(default)]
    pub route_m: Option<f32>,
    pub usage: Usage,
    /// Which planner produced it (`rules`, `openai:<model>`, `replay`, ...).
    pub planner: String,
}

// ---------------------------------------------------------------------------------------
// edge_to_cloud

/// Why the edge asks for a plan.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum Trigger {
    /// Start of an episode (Algorithm 2, line 3).
    Initial,
    /// `C_t <= tau`.
    LowConfidence { confidence: f64 },
    /// The chain ran out before the goal was reached.
    ChainExhausted,
}

/// A perceived object, as summarised for the planner.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SeenObject {
    pub label: String,
    pub dist_m: f32,
    pub bearing_rad: f32,
}

/// Options that change what the planner returns (the paper's ablations).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct PlanOptions {
    /// Return only the immediate subgoal (`no-chain`).
    #[serde(default)]
    pub no_chain: bool,
    /// Every subgoal's skill is `approach` (`no-object-skill`).
    #[serde(default)]
    pub no_object_skill: bool,
    /// The edge sends no [`WorldView`] (`no-world`): the planner sees only the
    /// instruction, the subgoals reached and what the robot sees now.
    #[serde(default)]
    pub no_world: bool,
    /// The robot describes what it sees (scene text on its detections or candidates), so
    /// a place ("the kitchen") is a landmark it can find by name: the planner then gives
    /// a room's subgoal the room itself instead of an object typical of it. Set by the
    /// edge, not a config value.
    #[serde(default)]
    pub places: bool,
}

/// Waypoints a [`WorldView`] lists at most, of each kind.
pub const MAX_WORLD_WAYPOINTS: usize = 64;
/// Labels per [`Waypoint`] at most.
pub const MAX_WORLD_LABELS: usize = 12;
/// Neighbours per [`Waypoint`] at most.
pub const MAX_WORLD_EDGES: usize = 8;

/// What the robot knows of the episode so far, from its topological memory, bounded by
/// [`MAX_WORLD_WAYPOINTS`], [`MAX_WORLD_LABELS`] and [`MAX_WORLD_EDGES`].
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct WorldView {
    /// The waypoints stood on, in the order of the visits (the latest ones kept); a
    /// waypoint stood on twice appears twice.
    pub visited: Vec<Waypoint>,
    /// Waypoints seen as candidates but never stood on, nearest (by known path) first.
    pub frontier: Vec<Waypoint>,
    /// The waypoint the robot stands on now.
    pub at: Option<String>,
    /// The subgoals reached so far, oldest first, with where and when.
    pub reached: Vec<Reached>,
}

/// One waypoint of a [`WorldView`].
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Waypoint {
    pub id: String,
    /// In the odometry frame (the episode's start pose), metres.
    pub position_m: [f32; 3],
    /// The step it was stood on (None for a frontier waypoint).
    pub step: Option<u32>,
    /// Labels of remembered objects near it, nearest first.
    pub labels: Vec<String>,
    /// Known neighbours (waypoint ids).
    pub edges: Vec<String>,
    /// What the robot's captioner said of the view towards it, the last time it was a
    /// candidate (None: no captioner, or never seen as one), at most
    /// [`MAX_SCENE_BYTES`]. Edge-cloud protocol 7.
    #[serde(default)]
    pub scene: Option<String>,
}

/// A subgoal reached, and where.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Reached {
    pub object: String,
    pub waypoint: String,
    pub step: u32,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlanRequest {
    pub robot: String,
    pub episode: String,
    /// Unique per robot; the reply echoes it.
    pub request_id: u64,
    pub step: u32,
    pub trigger: Trigger,
    pub instruction: String,
    /// `H_{t-1}`: subgoal objects reached so far, oldest first.
    pub history: Vec<String>,
    /// `G^p_t`, summarised.
    pub perceived: Vec<SeenObject>,
    #[serde(default)]
    pub options: PlanOptions,
    /// The robot's map and progress (None without a topological memory, or with
    /// [`PlanOptions::no_world`]).
    #[serde(default)]
    pub world: Option<WorldView>,
}

// ---------------------------------------------------------------------------------------
// cloud_to_edge

/// Why a plan could not be made.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlanFailure {
    pub message: String,
    /// True when asking again later may work (timeouts, rate limits).
    pub retryable: bool,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlanReply {
    pub request_id: u64,
    /// Replica that answered.
    pub replica: String,
    pub result: Result<Plan, PlanFailure>,
}

// ---------------------------------------------------------------------------------------
// edge_to_operator

/// One record per control step, for dashboards and recordings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Telemetry {
    pub robot: String,
    pub episode: String,
    pub step: u32,
    pub at: String,
    /// The bridge at this step; its `confidence` is the trigger's `C_t` (the bridge's,
    /// capped by the edge's progress term when that is on).
    pub bridge: crate::bridge::BridgeReport,
    pub triggered: bool,
    /// The subgoal being executed, as `skill object`.
    pub subgoal: Option<String>,
    /// Always 0: telemetry goes out before the step's latency is known (it is in the
    /// episode's [`EpisodeReport::step_us`]).
    pub step_us: u32,
}

/// Why an episode ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StopReason {
    /// The goal was reached and the chain is done.
    GoalReached,
    /// The chain ran out.
    ChainDone,
    /// The step cap was hit.
    StepCap,
    /// The planner said stop.
    Planned,
    /// The operator cancelled (a new task arrived or the edge shut down).
    Cancelled,
}

/// Published by the edge once per episode, after its final action.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct EpisodeReport {
    pub robot: String,
    pub episode: String,
    pub steps: u32,
    pub stop: Option<StopReason>,
    /// Plans received (from the cloud or the local fallback).
    pub planner_calls: u32,
    /// Plans that came from the in-process fallback planner.
    pub fallbacks: u32,
    /// L-Tok: prompt plus completion tokens of every plan.
    pub l_tok: u64,
    /// V-Tok: image tokens reported by the detector.
    pub v_tok: u64,
    /// L-Time: planner wall time seen by the edge (request to reply), seconds.
    pub l_time_s: f64,
    /// V-Time: detector wall time reported by the detector, seconds.
    pub v_time_s: f64,
    /// Edge step latency, microseconds: from the arrival of the step's last input (its
    /// detections or its candidates, whichever came second) to the action's publication.
    pub step_us: Vec<u32>,
    /// The wait for the step's inputs, microseconds: from the arrival of its first input
    /// to the arrival of its last (one per entry of `step_us`, same order).
    pub input_wait_us: Vec<u32>,
    /// Trigger round trips edge -> cloud -> edge, milliseconds.
    pub trigger_rtt_ms: Vec<f32>,
    /// Detections dropped as invalid.
    pub rejected_detections: u32,
    /// Candidates dropped as invalid ([`crate::candidates`]).
    pub rejected_candidates: u32,
    /// Plan replies dropped because they answered a request that is no longer pending.
    pub stale_replies: u32,
    /// Per step the bridge looked at, in order (at most [`MAX_TRACE`]): its confidence
    /// and whether a low-confidence request went out at that step.
    pub trace: Vec<StepMark>,
    /// How the moves ended, with the closed loop (robot protocol 7; all 0 without it).
    #[serde(default)]
    pub moves: MoveCounts,
}

/// The moves of an episode by outcome, and what the edge did about the failed ones.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct MoveCounts {
    /// Moves whose outcome was [`MoveStatus::Arrived`].
    pub arrived: u32,
    /// Moves the robot aborted.
    pub aborted: u32,
    /// Moves with no outcome in `[core.motion] move_timeout_s` (cancelled, then handled
    /// as aborted).
    pub timed_out: u32,
    /// Failed moves sent again as they were.
    pub retried: u32,
    /// Failed moves after which the next step chose without their goal.
    pub rechosen: u32,
}

/// Steps an [`EpisodeReport::trace`] holds at most (the first ones).
pub const MAX_TRACE: usize = 512;

/// One step of an [`EpisodeReport::trace`].
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct StepMark {
    pub step: u32,
    /// `C_t` at this step.
    pub confidence: f32,
    /// A low-confidence plan request went out at this step.
    pub requested: bool,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn skills_parse_by_name_and_an_unknown_one_is_named() {
        assert_eq!("Turn-Left ".parse::<Skill>(), Ok(Skill::TurnLeft));
        assert_eq!("stop here".parse::<Skill>(), Ok(Skill::StopHere));
        let err = "fly".parse::<Skill>().unwrap_err();
        assert_eq!(err.name, "fly");
        assert!(err
            .to_string()
            .starts_with("unknown skill \"fly\"; expected one of approach,"));
    }
}
