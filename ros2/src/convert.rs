//! ROS 2 messages <-> the edge's messages (pure, no I/O).
//!
//! - **Frames.** Every input's `header.frame_id` must be the configured base frame
//!   (REP-105 `base_link`, axes REP-103: x forward, y left, z up); anything else is a
//!   counted rejection. Detections inside a `Detection3DArray` may leave their own
//!   `frame_id` empty; a non-empty one must be the base frame too.
//! - **Steps.** `header.stamp` is the step time. Detections and waypoints with the same
//!   stamp are one observation. The first stamp after a task is step 0; each later,
//!   greater stamp is the next step; a stamp seen before keeps its step (so a re-sent
//!   observation is recognised); an older unseen stamp is stale and dropped.
//! - **Detections.** Each `Detection3D` becomes one object: its best-scoring hypothesis
//!   gives the label (`class_id`) and score, that hypothesis' pose position the
//!   agent-frame position; distance, bearing (`atan2(y, x)`, left positive) and
//!   elevation follow from it; `id` (when set) is the track id.
//! - **Waypoint ids.** A `PoseArray` has no ids, but the navigator's memory needs stable
//!   ones. The edge keeps the robot's pose in its own odometry frame (the frame of the
//!   first observation), by the same dead reckoning as its topological memory: a move to
//!   a waypoint puts the robot at that waypoint, facing the way it moved. A waypoint
//!   whose position in that frame is within `waypoint_match_m` of one seen before gets
//!   its id; otherwise a new id `wp<N>`. The start is `wp0`.
//! - **Goals.** A move is published as the chosen waypoint's pose exactly as it came in;
//!   a stop as the current pose (the identity in the base frame). The goal's stamp is
//!   the stamp of the observation it answers.
//! - **Task.** `std_msgs/String` holding the instruction as plain text, or a JSON object
//!   `{"instruction": ..., "episode": ..., "kind": "r2r" | "reverie"}`.
//! - **Scene text.** A robot with a captioner publishes, on `sfco/scene`, a
//!   `std_msgs/String` holding a [`SceneText`] JSON object: the step's stamp, the caption
//!   of the view ahead, and one caption per pose of that step's `PoseArray`, in its
//!   order (`null` or `""` for none). Publish it before the step's detections and
//!   waypoints: they take the captions of their stamp when they arrive, and a scene text
//!   of a step already played is dropped and counted. A caption over
//!   [`MAX_SCENE_BYTES`] refuses the whole message (counted); so does one that is not
//!   the object.

use crate::msgs::{
    CancelGoalRequest, Detection3DArray, GoalInfo, GoalState, GoalStatusArray, Header, OdometryMsg,
    Pose, PoseArray, PoseStamped, StringMsg, TfMessage, Time,
};
use crate::{Ros2Config, Ros2Stats};
use sfco_shared::msg::MAX_SCENE_BYTES;
use sfco_shared::msg::{
    Action, ActionKind, Candidate, Candidates, Detection, Detections, EpisodeReport, MoveOutcome,
    MoveStatus, Odometry, Task, TaskKind, Telemetry,
};
use std::collections::BTreeMap;
use thiserror::Error;

/// What the robot's captioner says of one step's views (the JSON of `sfco/scene`).
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneText {
    /// The step's stamp: that of its `Detection3DArray` and `PoseArray`.
    pub stamp: Time,
    /// The caption of the view ahead.
    #[serde(default)]
    pub ahead: Option<String>,
    /// The caption of the view towards each pose of the step's `PoseArray`, in order.
    #[serde(default)]
    pub waypoints: Vec<Option<String>>,
    /// Open space beyond each pose, metres, in the same order (`null`: not measured).
    /// Neither `vision_msgs` nor `geometry_msgs` has a field for a waypoint's
    /// attributes, so they ride with its captions.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub free_m: Vec<Option<f32>>,
    /// The labels the robot's detector sees in the view towards each pose, in order.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub view_labels: Vec<Vec<String>>,
}

/// Steps remembered for pairing and re-sends.
const MAX_STEPS_KEPT: usize = 16;
/// Most labels of one waypoint's view, and bytes of one label, in a scene text.
const MAX_VIEW_LABELS: usize = 64;
const MAX_LABEL_BYTES: usize = 128;
/// Waypoints remembered per episode.
const MAX_WAYPOINTS: usize = 4096;

/// Why an input was dropped.
#[derive(Debug, Clone, Error, PartialEq)]
pub enum Rejection {
    #[error("frame_id {got:?} is not the base frame {want:?}")]
    Frame { got: String, want: String },
    #[error("stamp {0:?} is before an observation already played")]
    Stale(Time),
    #[error("stamp {0:?} is not a valid time")]
    BadStamp(Time),
    #[error("task: {0}")]
    Task(String),
    #[error("no task yet")]
    NoTask,
    #[error("scene: {0}")]
    Scene(String),
    #[error("odometry: {0}")]
    Odometry(String),
}

#[derive(Debug, Clone)]
struct Waypoint {
    id: String,
    odom_m: [f64; 3],
}

/// One episode's state on the ROS side.
#[derive(Debug, Clone, Default)]
struct Episode {
    /// The edge's episode id of the task that started it.
    id: String,
    /// Stamp (ns) -> step.
    steps: BTreeMap<u64, u32>,
    next_step: u32,
    /// Step -> its stamp (for goals).
    stamps: BTreeMap<u32, u64>,
    /// Step -> the candidates built for it, the poses they came from, and (with the
    /// closed loop) the robot's odometry pose then.
    offered: BTreeMap<u32, (Candidates, Vec<Pose>, Option<OdomPose>)>,
    /// Stamp (ns) -> the scene text of a step not played yet.
    scenes: BTreeMap<u64, SceneText>,
    waypoints: Vec<Waypoint>,
    /// Robot pose in the odometry frame.
    position_m: [f64; 3],
    yaw_rad: f64,
    at: String,
    /// Last step whose move was applied to the pose.
    moved_step: Option<u32>,
}

impl Episode {
    fn new(id: String) -> Self {
        Episode {
            id,
            waypoints: vec![Waypoint {
                id: "wp0".into(),
                odom_m: [0.0; 3],
            }],
            at: "wp0".into(),
            ..Episode::default()
        }
    }

    fn step_of(&mut self, stamp: Time, closed: bool) -> Result<(u32, u64), Rejection> {
        let ns = stamp.to_ns().ok_or(Rejection::BadStamp(stamp))?;
        if closed {
            // The closed loop: every message is its own; the edge takes the freshest
            // stamped after the robot arrived, so nothing is paired or stale here (and
            // goals name no step's stamp).
            let s = self.next_step;
            self.next_step += 1;
            return Ok((s, ns));
        }
        if let Some(&s) = self.steps.get(&ns) {
            return Ok((s, ns));
        }
        if self
            .steps
            .last_key_value()
            .is_some_and(|(&last, _)| ns < last)
        {
            return Err(Rejection::Stale(stamp));
        }
        let s = self.next_step;
        self.next_step += 1;
        self.steps.insert(ns, s);
        self.stamps.insert(s, ns);
        while self.steps.len() > MAX_STEPS_KEPT {
            self.steps.pop_first();
        }
        while self.stamps.len() > MAX_STEPS_KEPT {
            self.stamps.pop_first();
        }
        Ok((s, ns))
    }

    fn to_odom(&self, p: [f64; 3]) -> [f64; 3] {
        in_frame(self.position_m, self.yaw_rad, p)
    }

    /// The id of a waypoint at `odom_m`, not one of `taken`.
    fn waypoint_id(&mut self, odom_m: [f64; 3], match_m: f64, taken: &[String]) -> String {
        let d = |w: &Waypoint| {
            let e = [
                w.odom_m[0] - odom_m[0],
                w.odom_m[1] - odom_m[1],
                w.odom_m[2] - odom_m[2],
            ];
            (e[0] * e[0] + e[1] * e[1] + e[2] * e[2]).sqrt()
        };
        let best = self
            .waypoints
            .iter()
            .filter(|w| !taken.contains(&w.id))
            .map(|w| (d(w), w))
            .filter(|(dist, _)| *dist <= match_m)
            .min_by(|a, b| a.0.total_cmp(&b.0));
        if let Some((_, w)) = best {
            return w.id.clone();
        }
        let id = format!("wp{}", self.waypoints.len());
        if self.waypoints.len() < MAX_WAYPOINTS {
            self.waypoints.push(Waypoint {
                id: id.clone(),
                odom_m,
            });
        }
        id
    }
}

/// The robot's pose in the odometry frame, from `nav_msgs/Odometry`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OdomPose {
    pub stamp_ns: u64,
    pub position_m: [f64; 3],
    pub yaw_rad: f64,
}

impl OdomPose {
    /// A base-frame pose in the odometry frame.
    fn compose(&self, p: &Pose) -> Pose {
        let position = in_frame(self.position_m, self.yaw_rad, p.position);
        Pose::from_yaw(position, self.yaw_rad + p.yaw_rad())
    }
}

/// A point `p` of a frame at `origin`, turned `yaw` about z, in the outer frame.
fn in_frame(origin: [f64; 3], yaw: f64, p: [f64; 3]) -> [f64; 3] {
    let (s, c) = yaw.sin_cos();
    [
        origin[0] + c * p[0] - s * p[1],
        origin[1] + s * p[0] + c * p[1],
        origin[2] + p[2],
    ]
}

/// The goal the edge sent last, waiting for Nav2 to name it in its status.
#[derive(Debug, Clone, PartialEq)]
struct Goal {
    episode: String,
    step: u32,
    /// Nav2's id of it, once a status named a goal not seen before.
    id: Option<[u8; 16]>,
}

/// Goal ids remembered (Nav2 keeps finished goals in its status for a while).
const MAX_GOAL_IDS: usize = 256;

/// Distance, bearing (left positive) and elevation of an agent-frame point.
fn polar(p: [f64; 3]) -> (f32, f32, f32) {
    let planar = p[0].hypot(p[1]);
    let dist = (planar * planar + p[2] * p[2]).sqrt();
    (
        dist as f32,
        p[1].atan2(p[0]) as f32,
        p[2].atan2(planar) as f32,
    )
}

fn f32s(p: [f64; 3]) -> [f32; 3] {
    p.map(|v| v as f32)
}

/// The ROS side of one robot's edge.
#[derive(Debug, Clone)]
pub struct Adapter {
    robot: String,
    base_frame: String,
    match_m: f64,
    odom_frame: String,
    episode: Option<Episode>,
    tasks: u32,
    /// The closed loop is on: odometry has come.
    closed: bool,
    odom: Option<OdomPose>,
    /// Every goal id seen in a status, oldest first.
    goal_ids: std::collections::VecDeque<[u8; 16]>,
    goal: Option<Goal>,
    pub stats: Ros2Stats,
}

impl Adapter {
    pub fn new(robot: &str, cfg: &Ros2Config) -> Self {
        Adapter {
            robot: robot.to_owned(),
            base_frame: cfg.base_frame.clone(),
            match_m: cfg.waypoint_match_m,
            odom_frame: cfg.odom_frame.clone(),
            episode: None,
            tasks: 0,
            closed: false,
            odom: None,
            goal_ids: std::collections::VecDeque::new(),
            goal: None,
            stats: Ros2Stats::default(),
        }
    }

    pub fn base_frame(&self) -> &str {
        &self.base_frame
    }

    fn check_frame(&mut self, h: &Header) -> Result<(), Rejection> {
        if h.frame_id != self.base_frame {
            self.stats.wrong_frame += 1;
            return Err(Rejection::Frame {
                got: h.frame_id.clone(),
                want: self.base_frame.clone(),
            });
        }
        Ok(())
    }

    fn episode(&mut self) -> Result<&mut Episode, Rejection> {
        self.episode.as_mut().ok_or(Rejection::NoTask)
    }

    fn step_of(&mut self, stamp: Time) -> Result<(u32, u64), Rejection> {
        let closed = self.closed;
        let r = self.episode()?.step_of(stamp, closed);
        if r.is_err() {
            self.stats.stale += 1;
        }
        r
    }

    /// A task message: starts a new episode on the ROS side.
    pub fn task(&mut self, msg: &StringMsg) -> Result<Task, Rejection> {
        let text = msg.data.trim();
        let (instruction, episode, kind) = if text.starts_with('{') {
            #[derive(serde::Deserialize)]
            struct Json {
                instruction: String,
                #[serde(default)]
                episode: Option<String>,
                #[serde(default)]
                kind: TaskKind,
            }
            let j: Json = serde_json::from_str(text).map_err(|e| {
                self.stats.bad_messages += 1;
                Rejection::Task(format!("not a task object: {e}"))
            })?;
            (j.instruction, j.episode, j.kind)
        } else {
            (text.to_owned(), None, TaskKind::R2r)
        };
        if instruction.trim().is_empty() {
            self.stats.bad_messages += 1;
            return Err(Rejection::Task("empty instruction".into()));
        }
        // The goal under way stays known: the edge cancels it as the new task starts.
        self.tasks += 1;
        let episode = episode.unwrap_or_else(|| format!("ros2-{}", self.tasks));
        self.episode = Some(Episode::new(episode.clone()));
        Ok(Task {
            robot: self.robot.clone(),
            episode,
            instruction,
            kind,
        })
    }

    /// A scene text (`sfco/scene`): kept for the detections and waypoints of its stamp.
    pub fn scene(&mut self, msg: &StringMsg) -> Result<(), Rejection> {
        let refuse = |stats: &mut Ros2Stats, why: String| {
            stats.rejected_scenes += 1;
            Rejection::Scene(why)
        };
        let text: SceneText = serde_json::from_str(msg.data.trim())
            .map_err(|e| refuse(&mut self.stats, format!("not a scene text object: {e}")))?;
        let longest = (text.ahead.iter().chain(text.waypoints.iter().flatten()))
            .map(String::len)
            .max()
            .unwrap_or(0);
        if longest > MAX_SCENE_BYTES {
            return Err(refuse(
                &mut self.stats,
                format!("a caption has {longest} bytes, over the limit of {MAX_SCENE_BYTES}"),
            ));
        }
        let labels = text.view_labels.iter().map(Vec::len).max().unwrap_or(0);
        let label_bytes = (text.view_labels.iter().flatten()).map(String::len).max();
        if labels > MAX_VIEW_LABELS || label_bytes.unwrap_or(0) > MAX_LABEL_BYTES {
            return Err(refuse(
                &mut self.stats,
                format!(
                    "view labels over the limits ({MAX_VIEW_LABELS} a view, \
                     {MAX_LABEL_BYTES} bytes a label)"
                ),
            ));
        }
        let Some(ns) = text.stamp.to_ns() else {
            return Err(refuse(
                &mut self.stats,
                format!("stamp {:?} is not a valid time", text.stamp),
            ));
        };
        let ep = self.episode()?;
        if ep.steps.contains_key(&ns)
            || ep
                .steps
                .last_key_value()
                .is_some_and(|(&last, _)| ns < last)
        {
            return Err(refuse(
                &mut self.stats,
                format!("stamp {:?} is of a step already played", text.stamp),
            ));
        }
        ep.scenes.insert(ns, text);
        while ep.scenes.len() > MAX_STEPS_KEPT {
            ep.scenes.pop_first();
        }
        Ok(())
    }

    /// The scene text kept for `stamp_ns`, if any.
    fn scene_of(&self, stamp_ns: u64) -> Option<&SceneText> {
        self.episode.as_ref()?.scenes.get(&stamp_ns)
    }

    /// A `Detection3DArray`: the step's detections.
    pub fn detections(&mut self, msg: &Detection3DArray) -> Result<Detections, Rejection> {
        self.check_frame(&msg.header)?;
        let (step, stamp_ns) = self.step_of(msg.header.stamp)?;
        let scene = (self.scene_of(stamp_ns))
            .and_then(|t| t.ahead.clone())
            .filter(|t| !t.is_empty());
        let mut objects = Vec::with_capacity(msg.detections.len());
        for d in &msg.detections {
            if !d.header.frame_id.is_empty() && d.header.frame_id != self.base_frame {
                self.stats.rejected_detections += 1;
                continue;
            }
            // The best hypothesis; the first one on ties.
            let best = d
                .results
                .iter()
                .reduce(|a, b| if b.score > a.score { b } else { a });
            let Some(h) = best else {
                self.stats.rejected_detections += 1;
                continue;
            };
            let p = h.pose.position;
            let (dist_m, bearing_rad, elevation_rad) = polar(p);
            objects.push(Detection {
                label: h.class_id.clone(),
                score: h.score as f32,
                position_m: f32s(p),
                dist_m,
                bearing_rad,
                elevation_rad,
                track_id: (!d.id.is_empty()).then(|| d.id.clone()),
            });
        }
        Ok(Detections {
            robot: self.robot.clone(),
            step,
            stamp_ns,
            objects,
            detect_s: 0.0,
            vision_tokens: 0,
            scene,
        })
    }

    /// A `PoseArray` of navigable waypoints: the step's candidates, with ids.
    pub fn waypoints(&mut self, msg: &PoseArray) -> Result<Candidates, Rejection> {
        self.check_frame(&msg.header)?;
        let (step, stamp_ns) = self.step_of(msg.header.stamp)?;
        let match_m = self.match_m;
        let robot = self.robot.clone();
        let text = self.scene_of(stamp_ns).cloned().unwrap_or_default();
        let scenes = text.waypoints;
        let odom = self.odom.filter(|_| self.closed);
        let ep = self.episode()?;
        if let Some(o) = odom {
            // The pose from odometry, not dead reckoning; the place stood on is the
            // waypoint seen nearest to it.
            (ep.position_m, ep.yaw_rad) = (o.position_m, o.yaw_rad);
            ep.at = ep.waypoint_id(o.position_m, match_m, &[]);
        }
        if let Some((c, _, _)) = ep.offered.get(&step) {
            // A re-sent observation: the ids it got the first time.
            return Ok(c.clone());
        }
        let mut ids: Vec<String> = Vec::new();
        let mut cands = Vec::new();
        let mut poses = Vec::new();
        let mut rejected = 0;
        for (k, pose) in msg.poses.iter().enumerate() {
            let p = pose.position;
            if !p.iter().chain(&pose.orientation).all(|v| v.is_finite()) {
                rejected += 1;
                continue;
            }
            let id = ep.waypoint_id(ep.to_odom(p), match_m, &ids);
            ids.push(id.clone());
            let (dist_m, bearing_rad, elevation_rad) = polar(p);
            cands.push(Candidate {
                id,
                position_m: f32s(p),
                dist_m,
                bearing_rad,
                elevation_rad,
                view_labels: text.view_labels.get(k).cloned().unwrap_or_default(),
                free_m: text
                    .free_m
                    .get(k)
                    .copied()
                    .flatten()
                    .filter(|f| f.is_finite() && *f >= 0.0)
                    .map_or(0.0, |f| f.min(sfco_shared::candidates::MAX_FREE_M)),
                scene: scenes.get(k).cloned().flatten().filter(|t| !t.is_empty()),
            });
            poses.push(*pose);
        }
        let out = Candidates {
            robot,
            step,
            stamp_ns,
            at: ep.at.clone(),
            candidates: cands,
        };
        ep.offered.insert(step, (out.clone(), poses, odom));
        while ep.offered.len() > MAX_STEPS_KEPT {
            ep.offered.pop_first();
        }
        self.stats.rejected_waypoints += rejected;
        Ok(out)
    }

    /// The goal for an action, and the dead-reckoning update a move implies. With the
    /// closed loop the goal is in the odometry frame: the waypoint's pose composed with
    /// the robot's odometry when the waypoint was offered (a stop: the pose now).
    pub fn goal(&mut self, action: &Action) -> Option<PoseStamped> {
        if self.closed {
            return self.closed_goal(action);
        }
        let frame = self.base_frame.clone();
        let ep = self.episode.as_mut().filter(|e| e.id == action.episode)?;
        let stamp = Time::from_ns(*ep.stamps.get(&action.step)?);
        let pose = match &action.kind {
            ActionKind::Stop => Pose::IDENTITY,
            ActionKind::MoveTo { candidate, .. } => {
                let (cands, poses, _) = ep.offered.get(&action.step)?;
                let i = cands.candidates.iter().position(|c| &c.id == candidate)?;
                let pose = *poses.get(i)?;
                if ep.moved_step.is_none_or(|s| action.step > s) {
                    ep.moved_step = Some(action.step);
                    let p = pose.position;
                    let odom = ep.to_odom(p);
                    let known = ep.waypoints.iter().find(|w| &w.id == candidate);
                    ep.position_m = known.map_or(odom, |w| w.odom_m);
                    ep.yaw_rad += p[1].atan2(p[0]);
                    ep.at = candidate.clone();
                }
                pose
            }
        };
        self.stats.goals += 1;
        Some(PoseStamped {
            header: Header {
                stamp,
                frame_id: frame,
            },
            pose,
        })
    }

    fn closed_goal(&mut self, action: &Action) -> Option<PoseStamped> {
        let now = self.odom?;
        let ep = self.episode.as_ref().filter(|e| e.id == action.episode)?;
        let (stamp_ns, pose) = match &action.kind {
            ActionKind::Stop => (now.stamp_ns, now.compose(&Pose::IDENTITY)),
            ActionKind::MoveTo { candidate, .. } => {
                // The newest offer of that waypoint: the edge names a place by the
                // robot's latest id for it.
                let (cands, poses, odom) = (ep.offered.values().rev())
                    .find(|o| o.0.candidates.iter().any(|c| &c.id == candidate))?;
                let i = cands.candidates.iter().position(|c| &c.id == candidate)?;
                let at = odom.unwrap_or(now);
                (cands.stamp_ns, at.compose(poses.get(i)?))
            }
        };
        if matches!(action.kind, ActionKind::MoveTo { .. }) {
            self.goal = Some(Goal {
                episode: action.episode.clone(),
                step: action.step,
                id: None,
            });
        }
        self.stats.goals += 1;
        Some(PoseStamped {
            header: Header {
                stamp: Time::from_ns(stamp_ns),
                frame_id: self.odom_frame.clone(),
            },
            pose,
        })
    }

    /// A `/tf` message: the base's pose in the odometry frame, when it holds the
    /// `odom_frame -> base_frame` transform (the latest of them); other transforms are
    /// no pose (`Ok(None)`).
    pub fn tf(&mut self, msg: &TfMessage) -> Result<Option<Odometry>, Rejection> {
        let Some(t) = (msg.transforms.iter().rev())
            .find(|t| t.header.frame_id == self.odom_frame && t.child_frame_id == self.base_frame)
        else {
            return Ok(None);
        };
        let as_odometry = OdometryMsg {
            header: t.header.clone(),
            child_frame_id: t.child_frame_id.clone(),
            pose: t.transform,
            ..OdometryMsg::default()
        };
        let o = self.odometry(&as_odometry)?;
        self.stats.tf_poses += 1;
        Ok(Some(o))
    }

    /// `nav_msgs/Odometry`: the robot's pose in the odometry frame. The first one turns
    /// the closed loop on.
    pub fn odometry(&mut self, msg: &OdometryMsg) -> Result<Odometry, Rejection> {
        let refuse = |stats: &mut Ros2Stats, why: String| {
            stats.rejected_odometry += 1;
            Rejection::Odometry(why)
        };
        if msg.header.frame_id != self.odom_frame {
            return Err(refuse(
                &mut self.stats,
                format!(
                    "frame_id {:?} is not the odometry frame {:?}",
                    msg.header.frame_id, self.odom_frame
                ),
            ));
        }
        if !msg.child_frame_id.is_empty() && msg.child_frame_id != self.base_frame {
            return Err(refuse(
                &mut self.stats,
                format!(
                    "child_frame_id {:?} is not the base frame {:?}",
                    msg.child_frame_id, self.base_frame
                ),
            ));
        }
        let p = &msg.pose;
        if !p
            .position
            .iter()
            .chain(&p.orientation)
            .all(|v| v.is_finite())
        {
            return Err(refuse(&mut self.stats, "a NaN or infinite pose".into()));
        }
        let Some(stamp_ns) = msg.header.stamp.to_ns() else {
            return Err(refuse(
                &mut self.stats,
                format!("stamp {:?} is not a valid time", msg.header.stamp),
            ));
        };
        let pose = OdomPose {
            stamp_ns,
            position_m: p.position,
            yaw_rad: p.yaw_rad(),
        };
        self.closed = true;
        self.odom = Some(pose);
        self.stats.odometry += 1;
        Ok(Odometry {
            robot: self.robot.clone(),
            stamp_ns,
            position_m: f32s(pose.position_m),
            yaw_rad: pose.yaw_rad as f32,
        })
    }

    /// Nav2's goal status: the outcome of the goal sent last, once it is over. The first
    /// goal id that appears after a goal went out is that goal's. The outcome is stamped
    /// with the latest odometry (the robot's clock), else `now_ns`.
    pub fn goal_status(&mut self, msg: &GoalStatusArray, now_ns: u64) -> Option<MoveOutcome> {
        let mut outcome = None;
        for st in &msg.status_list {
            let id = st.goal_info.goal_id;
            let new = !self.goal_ids.contains(&id);
            if new {
                if self.goal_ids.len() == MAX_GOAL_IDS {
                    self.goal_ids.pop_front();
                }
                self.goal_ids.push_back(id);
            }
            let Some(g) = self.goal.as_mut() else {
                continue;
            };
            if g.id.is_none() && new {
                g.id = Some(id);
            }
            if g.id != Some(id) {
                continue;
            }
            let status = match GoalState::of(st.status) {
                GoalState::Succeeded => MoveStatus::Arrived,
                GoalState::Aborted => MoveStatus::Aborted,
                GoalState::Canceled => MoveStatus::Cancelled,
                _ => continue,
            };
            outcome = Some(MoveOutcome {
                robot: self.robot.clone(),
                episode: g.episode.clone(),
                step: g.step,
                status,
                stamp_ns: self.odom.map_or(now_ns, |o| o.stamp_ns.max(1)),
            });
        }
        if outcome.is_some() {
            self.goal = None;
            self.stats.outcomes += 1;
        }
        outcome
    }

    /// The request that cancels the goal under way: by its id once Nav2 named it, else
    /// every goal (zero id and stamp). None when no goal is under way.
    pub fn cancel_request(&mut self) -> Option<CancelGoalRequest> {
        let g = self.goal.take()?;
        Some(CancelGoalRequest {
            goal_info: GoalInfo {
                goal_id: g.id.unwrap_or([0; 16]),
                stamp: Time::default(),
            },
        })
    }

    /// The status line of a step (JSON in a `std_msgs/String`).
    pub fn status_step(&mut self, t: &Telemetry) -> StringMsg {
        self.stats.statuses += 1;
        let v = serde_json::json!({
            "kind": "step",
            "robot": t.robot,
            "episode": t.episode,
            "step": t.step,
            "at": t.at,
            "subgoal": t.subgoal,
            "confidence": t.bridge.confidence,
            "triggered": t.triggered,
        });
        StringMsg {
            data: v.to_string(),
        }
    }

    /// The status line at the end of an episode: the whole report.
    pub fn status_report(&mut self, r: &EpisodeReport) -> StringMsg {
        self.stats.statuses += 1;
        let v = serde_json::json!({ "kind": "report", "report": r });
        StringMsg {
            data: v.to_string(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::msgs::{Detection3D, Hypothesis};

    fn adapter() -> Adapter {
        let mut a = Adapter::new("r1", &Ros2Config::default());
        a.task(&StringMsg {
            data: "go to the sofa".into(),
        })
        .unwrap();
        a
    }

    fn header(sec: i32) -> Header {
        Header {
            stamp: Time { sec, nanosec: 0 },
            frame_id: "base_link".into(),
        }
    }

    fn det(label: &str, p: [f64; 3], score: f64) -> Detection3D {
        Detection3D {
            header: Header::default(),
            results: vec![Hypothesis {
                class_id: label.into(),
                score,
                pose: Pose::from_yaw(p, 0.0),
                covariance: [0.0; 36],
            }],
            bbox_center: Pose::IDENTITY,
            bbox_size: [0.0; 3],
            id: String::new(),
        }
    }

    #[test]
    fn detections_map_to_agent_frame_objects() {
        let mut a = adapter();
        let mut d = det("chair", [1.0, 1.0, 0.0], 0.4);
        d.results.push(Hypothesis {
            class_id: "sofa".into(),
            score: 0.9,
            pose: Pose::from_yaw([0.0, 2.0, 0.0], 0.0),
            covariance: [0.0; 36],
        });
        d.id = "t7".into();
        let msg = Detection3DArray {
            header: header(10),
            detections: vec![d, Detection3D::default()],
        };
        let out = a.detections(&msg).unwrap();
        assert_eq!(out.step, 0);
        assert_eq!(out.stamp_ns, 10_000_000_000);
        assert_eq!(out.objects.len(), 1);
        let o = &out.objects[0];
        assert_eq!(o.label, "sofa");
        assert_eq!(o.score, 0.9);
        assert_eq!(o.dist_m, 2.0);
        // Straight left: bearing +pi/2 (REP-103, left positive).
        assert!((o.bearing_rad - std::f32::consts::FRAC_PI_2).abs() < 1e-6);
        assert_eq!(o.track_id.as_deref(), Some("t7"));
        assert_eq!(a.stats.rejected_detections, 1, "the one without hypotheses");
    }

    #[test]
    fn scene_texts_caption_their_steps_views_and_bad_ones_are_counted() {
        let mut a = adapter();
        let scene = |sec: i32, ahead: Option<&str>, ways: &[Option<&str>]| StringMsg {
            data: serde_json::to_string(&SceneText {
                stamp: Time { sec, nanosec: 0 },
                ahead: ahead.map(str::to_owned),
                waypoints: ways.iter().map(|w| w.map(str::to_owned)).collect(),
                ..SceneText::default()
            })
            .unwrap(),
        };
        a.scene(&scene(
            5,
            Some("a hallway with a door"),
            &[None, Some("a kitchen"), Some("")],
        ))
        .unwrap();
        let dets = a
            .detections(&Detection3DArray {
                header: header(5),
                detections: vec![],
            })
            .unwrap();
        assert_eq!(dets.scene.as_deref(), Some("a hallway with a door"));
        // The captions follow the poses' order, the NaN pose dropped in between.
        let nan = Pose::from_yaw([f64::NAN, 0.0, 0.0], 0.0);
        let arr = PoseArray {
            header: header(5),
            poses: vec![
                Pose::from_yaw([2.0, 0.0, 0.0], 0.0),
                nan,
                Pose::from_yaw([0.0, 3.0, 0.0], 0.0),
            ],
        };
        let c = a.waypoints(&arr).unwrap();
        let scenes: Vec<Option<&str>> = c.candidates.iter().map(|c| c.scene.as_deref()).collect();
        assert_eq!(
            scenes,
            [None, None],
            "pose 1 (captioned) was the NaN one; pose 2 is empty"
        );
        let arr = PoseArray {
            header: header(6),
            poses: vec![Pose::from_yaw([2.0, 0.0, 0.0], 0.0)],
        };
        // No scene text for step 1: no captions, as from a robot without a captioner.
        let c = a.waypoints(&arr).unwrap();
        assert_eq!(c.candidates[0].scene, None);
        assert_eq!(a.stats.rejected_scenes, 0);
        // Refused and counted: a step already played, a 1 MB caption, not the object.
        let late = a.scene(&scene(5, Some("a kitchen"), &[])).unwrap_err();
        assert!(late.to_string().contains("already played"), "{late}");
        let huge = "a kitchen ".repeat(100_000);
        let long = a.scene(&scene(9, None, &[Some(&huge)])).unwrap_err();
        assert!(long.to_string().contains("1000000 bytes"), "{long}");
        let bad = a
            .scene(&StringMsg {
                data: "a kitchen".into(),
            })
            .unwrap_err();
        assert!(bad.to_string().contains("not a scene text object"), "{bad}");
        assert_eq!(a.stats.rejected_scenes, 3);
        // Scene texts are kept for a bounded number of steps ahead.
        for sec in 10..10 + 2 * MAX_STEPS_KEPT as i32 {
            a.scene(&scene(sec, Some("a bedroom"), &[])).unwrap();
        }
        assert_eq!(a.episode.as_ref().unwrap().scenes.len(), MAX_STEPS_KEPT);
    }

    #[test]
    fn a_wrong_frame_is_a_counted_rejection() {
        let mut a = adapter();
        let mut h = header(1);
        h.frame_id = "map".into();
        let e = a
            .waypoints(&PoseArray {
                header: h,
                poses: vec![],
            })
            .unwrap_err();
        assert!(e.to_string().contains("\"map\""), "{e}");
        assert_eq!(a.stats.wrong_frame, 1);
    }

    #[test]
    fn stamps_pair_observations_into_steps() {
        let mut a = adapter();
        let w = |s| PoseArray {
            header: header(s),
            poses: vec![Pose::from_yaw([1.0, 0.0, 0.0], 0.0)],
        };
        let d = |s| Detection3DArray {
            header: header(s),
            detections: vec![],
        };
        assert_eq!(a.detections(&d(5)).unwrap().step, 0);
        assert_eq!(a.waypoints(&w(5)).unwrap().step, 0);
        assert_eq!(a.waypoints(&w(6)).unwrap().step, 1);
        assert_eq!(a.detections(&d(6)).unwrap().step, 1);
        // A re-send keeps its step; an older unseen stamp is stale.
        assert_eq!(a.detections(&d(5)).unwrap().step, 0);
        assert!(matches!(a.detections(&d(4)), Err(Rejection::Stale(_))));
        assert_eq!(a.stats.stale, 1);
        // Before any task there is no episode to pair into.
        let mut b = Adapter::new("r1", &Ros2Config::default());
        assert_eq!(b.detections(&d(1)).unwrap_err(), Rejection::NoTask);
    }

    #[test]
    fn waypoint_ids_are_stable_across_moves() {
        let mut a = adapter();
        // At wp0 facing +x: waypoints ahead (2, 0) and left (0, 3).
        let arr = PoseArray {
            header: header(1),
            poses: vec![
                Pose::from_yaw([2.0, 0.0, 0.0], 0.0),
                Pose::from_yaw([0.0, 3.0, 0.0], std::f64::consts::FRAC_PI_2),
            ],
        };
        let c = a.waypoints(&arr).unwrap();
        assert_eq!(c.at, "wp0");
        let ids: Vec<&str> = c.candidates.iter().map(|c| c.id.as_str()).collect();
        assert_eq!(ids, ["wp1", "wp2"]);
        let goal = a
            .goal(&Action {
                robot: "r1".into(),
                episode: "ros2-1".into(),
                step: 0,
                kind: ActionKind::MoveTo {
                    candidate: "wp1".into(),
                    position_m: [2.0, 0.0, 0.0],
                    bearing_rad: 0.0,
                },
            })
            .unwrap();
        assert_eq!(goal.pose, arr.poses[0]);
        assert_eq!(goal.header.stamp, Time { sec: 1, nanosec: 0 });
        // Now at wp1 facing +x: the start is 2 m behind, the left one at (-2, 3).
        let arr = PoseArray {
            header: header(2),
            poses: vec![
                Pose::from_yaw([-2.0, 0.0, 0.0], 0.0),
                Pose::from_yaw([-2.05, 3.0, 0.0], 0.0),
                Pose::from_yaw([4.0, 0.0, 0.0], 0.0),
            ],
        };
        let c = a.waypoints(&arr).unwrap();
        assert_eq!(c.at, "wp1");
        let ids: Vec<&str> = c.candidates.iter().map(|c| c.id.as_str()).collect();
        assert_eq!(ids, ["wp0", "wp2", "wp3"]);
        // Stop: the current pose, identity in the base frame.
        let stop = a
            .goal(&Action {
                robot: "r1".into(),
                episode: "ros2-1".into(),
                step: 1,
                kind: ActionKind::Stop,
            })
            .unwrap();
        assert_eq!(stop.pose, Pose::IDENTITY);
        assert_eq!(stop.header.frame_id, "base_link");
    }

    fn odom_msg(sec: i32, p: [f64; 3], yaw: f64) -> OdometryMsg {
        OdometryMsg {
            header: Header {
                stamp: Time { sec, nanosec: 0 },
                frame_id: "odom".into(),
            },
            child_frame_id: "base_link".into(),
            pose: Pose::from_yaw(p, yaw),
            ..OdometryMsg::default()
        }
    }

    fn status(entries: &[([u8; 16], GoalState)]) -> GoalStatusArray {
        GoalStatusArray {
            status_list: entries
                .iter()
                .map(|(id, st)| crate::msgs::GoalStatus {
                    goal_info: GoalInfo {
                        goal_id: *id,
                        stamp: Time::default(),
                    },
                    status: *st as i8,
                })
                .collect(),
        }
    }

    #[test]
    fn with_odometry_goals_are_in_the_odom_frame_and_nothing_is_stale() {
        let mut a = adapter();
        // Nav2 already ran a goal before this edge's first one: never taken for it.
        assert_eq!(
            a.goal_status(&status(&[([9; 16], GoalState::Succeeded)]), 1),
            None
        );
        // At (1, 2) facing +y.
        let o = a
            .odometry(&odom_msg(10, [1.0, 2.0, 0.0], std::f64::consts::FRAC_PI_2))
            .unwrap();
        assert_eq!(o.stamp_ns, 10_000_000_000);
        assert_eq!(a.stats.odometry, 1);
        let arr = PoseArray {
            header: header(11),
            poses: vec![Pose::from_yaw([2.0, 0.0, 0.0], 0.0)],
        };
        let c = a.waypoints(&arr).unwrap();
        // Each message is its own step: an older stamp is no longer stale.
        let older = a.detections(&Detection3DArray {
            header: header(3),
            detections: vec![],
        });
        assert!(older.is_ok(), "{older:?}");
        assert_eq!(a.stats.stale, 0);
        let id = c.candidates[0].id.clone();
        let move_to = |step| Action {
            robot: "r1".into(),
            episode: "ros2-1".into(),
            step,
            kind: ActionKind::MoveTo {
                candidate: id.clone(),
                position_m: [2.0, 0.0, 0.0],
                bearing_rad: 0.0,
            },
        };
        let g = a.goal(&move_to(0)).unwrap();
        assert_eq!(g.header.frame_id, "odom");
        assert_eq!(
            g.header.stamp,
            Time {
                sec: 11,
                nanosec: 0
            }
        );
        // 2 m ahead of (1, 2) facing +y is (1, 4), still facing +y.
        let p = g.pose.position;
        assert!(
            (p[0] - 1.0).abs() < 1e-9 && (p[1] - 4.0).abs() < 1e-9,
            "{p:?}"
        );
        assert!((g.pose.yaw_rad() - std::f64::consts::FRAC_PI_2).abs() < 1e-9);
        // The first new goal id after the goal is that goal's; its end is the outcome,
        // stamped with the latest odometry.
        let ours = [7u8; 16];
        let running = status(&[
            ([9; 16], GoalState::Succeeded),
            (ours, GoalState::Executing),
        ]);
        assert_eq!(a.goal_status(&running, 1), None);
        a.odometry(&odom_msg(14, [1.0, 3.9, 0.0], 1.6)).unwrap();
        let done = status(&[([9; 16], GoalState::Succeeded), (ours, GoalState::Aborted)]);
        let out = a.goal_status(&done, 1).unwrap();
        assert_eq!((out.step, out.status), (0, MoveStatus::Aborted));
        assert_eq!(out.stamp_ns, 14_000_000_000);
        assert_eq!(a.goal_status(&done, 1), None, "an outcome is given once");
        // Sent again, then a new task: the cancel names Nav2's id once known, else all.
        a.goal(&move_to(0)).unwrap();
        assert_eq!(a.cancel_request().unwrap().goal_info.goal_id, [0; 16]);
        a.goal(&move_to(1)).unwrap();
        let again = [8u8; 16];
        a.goal_status(&status(&[(again, GoalState::Executing)]), 1);
        assert_eq!(a.cancel_request().unwrap().goal_info.goal_id, again);
        assert_eq!(a.cancel_request(), None, "nothing under way");
        // A stop is a goal at the robot's own odometry pose.
        let stop = a
            .goal(&Action {
                robot: "r1".into(),
                episode: "ros2-1".into(),
                step: 2,
                kind: ActionKind::Stop,
            })
            .unwrap();
        assert_eq!(stop.pose.position, [1.0, 3.9, 0.0]);
        assert_eq!(a.cancel_request(), None, "a stop is no move to cancel");
    }

    #[test]
    fn the_odom_to_base_transform_of_tf_is_the_pose() {
        use crate::msgs::TransformStamped;
        let mut a = adapter();
        let t = |parent: &str, child: &str, x: f64| TransformStamped {
            header: Header {
                stamp: Time { sec: 3, nanosec: 0 },
                frame_id: parent.into(),
            },
            child_frame_id: child.into(),
            transform: Pose::from_yaw([x, 0.0, 0.0], 0.5),
        };
        let other = TfMessage {
            transforms: vec![t("map", "odom", 9.0), t("base_link", "laser", 0.1)],
        };
        assert_eq!(a.tf(&other), Ok(None));
        assert!(!a.closed, "no pose yet");
        let msg = TfMessage {
            transforms: vec![t("map", "odom", 9.0), t("odom", "base_link", 1.5)],
        };
        let o = a.tf(&msg).unwrap().unwrap();
        assert_eq!(o.position_m, [1.5, 0.0, 0.0]);
        assert!((o.yaw_rad - 0.5).abs() < 1e-6);
        assert!(a.closed);
        assert_eq!(a.stats.tf_poses, 1);
    }

    #[test]
    fn bad_odometry_is_refused_and_counted() {
        let mut a = adapter();
        let mut wrong = odom_msg(1, [0.0; 3], 0.0);
        wrong.header.frame_id = "map".into();
        let mut child = odom_msg(1, [0.0; 3], 0.0);
        child.child_frame_id = "camera".into();
        let nan = odom_msg(1, [f64::NAN, 0.0, 0.0], 0.0);
        let mut stamp = odom_msg(1, [0.0; 3], 0.0);
        stamp.header.stamp.nanosec = 2_000_000_000;
        for m in [wrong, child, nan, stamp] {
            let e = a.odometry(&m).unwrap_err();
            assert!(matches!(e, Rejection::Odometry(_)), "{e}");
        }
        assert_eq!(a.stats.rejected_odometry, 4);
        assert_eq!(a.stats.odometry, 0);
        // Without odometry the open loop stays: goals in the base frame.
        assert!(!a.closed);
    }

    #[test]
    fn scene_texts_carry_free_space_and_view_labels() {
        let mut a = adapter();
        let text = SceneText {
            stamp: Time { sec: 5, nanosec: 0 },
            ahead: None,
            waypoints: vec![],
            free_m: vec![Some(3.5), None, Some(f32::INFINITY)],
            view_labels: vec![
                vec!["sofa".into()],
                vec![],
                vec!["door".into(), "lamp".into()],
            ],
        };
        a.scene(&StringMsg {
            data: serde_json::to_string(&text).unwrap(),
        })
        .unwrap();
        let arr = PoseArray {
            header: header(5),
            poses: (0..3)
                .map(|k| Pose::from_yaw([1.0, k as f64, 0.0], 0.0))
                .collect(),
        };
        let c = a.waypoints(&arr).unwrap();
        let free: Vec<f32> = c.candidates.iter().map(|c| c.free_m).collect();
        // JSON has no infinity: it came as null, like the unmeasured one.
        assert_eq!(free, [3.5, 0.0, 0.0]);
        assert_eq!(c.candidates[2].view_labels, ["door", "lamp"]);
        let many = SceneText {
            stamp: Time { sec: 9, nanosec: 0 },
            view_labels: vec![vec!["x".into(); MAX_VIEW_LABELS + 1]],
            ..SceneText::default()
        };
        let e = a
            .scene(&StringMsg {
                data: serde_json::to_string(&many).unwrap(),
            })
            .unwrap_err();
        assert!(e.to_string().contains("view labels"), "{e}");
    }

    #[test]
    fn tasks_are_text_or_json() {
        let mut a = Adapter::new("r1", &Ros2Config::default());
        let t = a
            .task(&StringMsg {
                data: "Walk to the fridge.".into(),
            })
            .unwrap();
        assert_eq!((t.episode.as_str(), t.kind), ("ros2-1", TaskKind::R2r));
        let t = a
            .task(&StringMsg {
                data: r#"{"instruction": "find the sink", "episode": "e9", "kind": "reverie"}"#
                    .into(),
            })
            .unwrap();
        assert_eq!((t.episode.as_str(), t.kind), ("e9", TaskKind::Reverie));
        assert!(a.task(&StringMsg { data: "  ".into() }).is_err());
        assert!(a
            .task(&StringMsg {
                data: "{oops".into()
            })
            .is_err());
        assert_eq!(a.stats.bad_messages, 2);
    }
}
