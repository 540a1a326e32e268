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

use crate::msgs::{Detection3DArray, Header, Pose, PoseArray, PoseStamped, StringMsg, Time};
use crate::{Ros2Config, Ros2Stats};
use sfco_shared::msg::MAX_SCENE_BYTES;
use sfco_shared::msg::{
    Action, ActionKind, Candidate, Candidates, Detection, Detections, EpisodeReport, Task,
    TaskKind, Telemetry,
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
}

/// Steps remembered for pairing and re-sends.
const MAX_STEPS_KEPT: usize = 16;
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
    /// Step -> the candidates built for it and the poses they came from.
    offered: BTreeMap<u32, (Candidates, Vec<Pose>)>,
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

    fn step_of(&mut self, stamp: Time) -> Result<(u32, u64), Rejection> {
        let ns = stamp.to_ns().ok_or(Rejection::BadStamp(stamp))?;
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
        let (s, c) = self.yaw_rad.sin_cos();
        [
            self.position_m[0] + c * p[0] - s * p[1],
            self.position_m[1] + s * p[0] + c * p[1],
            self.position_m[2] + p[2],
        ]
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
    episode: Option<Episode>,
    tasks: u32,
    pub stats: Ros2Stats,
}

impl Adapter {
    pub fn new(robot: &str, cfg: &Ros2Config) -> Self {
        Adapter {
            robot: robot.to_owned(),
            base_frame: cfg.base_frame.clone(),
            match_m: cfg.waypoint_match_m,
            episode: None,
            tasks: 0,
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
        let r = self.episode()?.step_of(stamp);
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
        let scenes = (self.scene_of(stamp_ns)).map_or_else(Vec::new, |t| t.waypoints.clone());
        let ep = self.episode()?;
        if let Some((c, _)) = ep.offered.get(&step) {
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
                view_labels: Vec::new(),
                free_m: 0.0,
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
        ep.offered.insert(step, (out.clone(), poses));
        while ep.offered.len() > MAX_STEPS_KEPT {
            ep.offered.pop_first();
        }
        self.stats.rejected_waypoints += rejected;
        Ok(out)
    }

    /// The goal for an action, and the dead-reckoning update a move implies.
    pub fn goal(&mut self, action: &Action) -> Option<PoseStamped> {
        let frame = self.base_frame.clone();
        let ep = self.episode.as_mut().filter(|e| e.id == action.episode)?;
        let stamp = Time::from_ns(*ep.stamps.get(&action.step)?);
        let pose = match &action.kind {
            ActionKind::Stop => Pose::IDENTITY,
            ActionKind::MoveTo { candidate, .. } => {
                let (cands, poses) = ep.offered.get(&action.step)?;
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
