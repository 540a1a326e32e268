//! `sfco-sim serve --ros2`: the simulator plays a ROS 2 robot on rmw_zenoh for an
//! `sfco-edge --ros2`, in the form a real one would take.
//!
//! Per step it publishes the detections as `vision_msgs/msg/Detection3DArray` and the
//! navigable waypoints as `geometry_msgs/msg/PoseArray`, both in the base frame with the
//! step time as `header.stamp`; it takes the edge's `geometry_msgs/msg/PoseStamped`
//! goals back (a goal at the robot's own pose is a stop, any other must be one of the
//! waypoints it offered) and the episode report from the edge's status topic. The task
//! goes out as a JSON `std_msgs/msg/String` (instruction, episode id and kind).
//!
//! A waypoint's orientation is the heading the robot has on arrival: the direction of
//! travel, as the simulator turns the agent.
//!
//! Before them goes what the robot knows of the step's views, as a `std_msgs/msg/String`
//! on `sfco/scene` ([`sfco_ros2::convert::SceneText`]: the stamp, the view ahead, and per
//! waypoint in the `PoseArray`'s order its caption with the describer on, the open space
//! beyond it and the labels seen towards it).
//!
//! The realistic robot (`--robot-model realistic`) plays Nav2 as well: it publishes
//! `nav_msgs/msg/Odometry` on `odom` (frame `odom`, child `base_link`) and, per goal, a
//! new goal id on `navigate_to_pose/_action/status` (`action_msgs/msg/GoalStatusArray`,
//! executing, then succeeded or aborted, the last few goals kept as Nav2 keeps them); it
//! takes goals in the `odom` frame, and answers `navigate_to_pose/_action/cancel_goal`
//! (its moves are over when they are answered, so every cancel finds the goal
//! terminated). Its detections and waypoints carry the robot clock's stamps.

use crate::drive::{Answer, RobotPort};
use crate::episodes::Episode;
use anyhow::anyhow;
use sfco_ros2::keys;
use sfco_ros2::msgs::{
    dds_type_name, CancelGoalRequest, CancelGoalResponse, Detection3D, Detection3DArray, GoalInfo,
    GoalState, GoalStatus, GoalStatusArray, Header, Hypothesis, OdometryMsg, Pose, PoseArray,
    PoseStamped, RosMessage, StringMsg, Time, CANCEL_GOAL,
};
use sfco_ros2::node::{decode_sample, RmwNode, RmwPublisher};
use sfco_ros2::{Distro, Ros2Config, Ros2Error};
use sfco_shared::msg::{ActionKind, Candidates, Detections, EpisodeReport, MoveStatus, Odometry};
use std::time::Duration;
use zenoh::handlers::FifoChannelHandler;
use zenoh::pubsub::Subscriber;
use zenoh::sample::Sample;
use zenoh::Session;

/// The `--ros2` flags of `sfco-sim serve` (the same names as `sfco-edge`'s).
#[derive(Debug, Clone, Default, clap::Args)]
pub struct Ros2Args {
    /// Play the robot as a ROS 2 node on rmw_zenoh keys instead of the native keys
    /// (for an sfco-edge --ros2)
    #[arg(long)]
    pub ros2: bool,
    /// [ros2] ROS 2 distro of the keys: jazzy or humble
    #[arg(long, value_name = "DISTRO", value_parser = parse_distro)]
    pub ros2_distro: Option<Distro>,
    /// [ros2] ROS 2 domain id
    #[arg(long, value_name = "ID")]
    pub ros2_domain_id: Option<u32>,
    /// [ros2] ROS 2 namespace of the topics, e.g. /robot1
    #[arg(long, value_name = "NS")]
    pub ros2_namespace: Option<String>,
}

/// `--ros2-distro jazzy|humble`.
fn parse_distro(s: &str) -> Result<Distro, Ros2Error> {
    s.parse()
}

impl Ros2Args {
    /// The edge-side `[ros2]` settings these flags describe (defaults elsewhere).
    pub fn config(&self) -> anyhow::Result<Ros2Config> {
        let mut c = Ros2Config {
            enabled: self.ros2,
            ..Ros2Config::default()
        };
        if let Some(d) = self.ros2_distro {
            c.distro = d;
        }
        if let Some(d) = self.ros2_domain_id {
            c.domain_id = d;
        }
        if let Some(ns) = &self.ros2_namespace {
            c.namespace = ns.clone();
        }
        c.validate().map_err(|e| anyhow!(e))?;
        Ok(c)
    }
}

/// A simulated ROS 2 robot: its node, four publishers and two subscriptions.
pub struct Ros2Robot {
    cfg: Ros2Config,
    task: RmwPublisher,
    detections: RmwPublisher,
    waypoints: RmwPublisher,
    scene: RmwPublisher,
    goals: Subscriber<FifoChannelHandler<Sample>>,
    status: Subscriber<FifoChannelHandler<Sample>>,
    last_stamp_ns: u64,
    /// The closed loop: Nav2's side as well (odometry, goal status, cancel).
    nav2: Option<Nav2>,
    _node: RmwNode,
}

/// What the simulated robot plays of Nav2.
struct Nav2 {
    odom: RmwPublisher,
    goal_status: RmwPublisher,
    /// The last goals and their states, newest last.
    goals: Vec<GoalStatus>,
    next_goal: u64,
    /// The odometry last published, and the one the last waypoints were offered at.
    last_odom: Option<Odometry>,
    /// The episode's offers, newest last: a goal sent again after an abort names a
    /// waypoint of an earlier offer.
    offered: Vec<(Candidates, Option<Odometry>)>,
    /// Cancel requests answered.
    cancels: std::sync::Arc<std::sync::atomic::AtomicU32>,
}

/// Offers kept per episode.
const OFFERS_KEPT: usize = 128;

/// Goals kept in the status, as Nav2 keeps finished goals for a while.
const GOALS_KEPT: usize = 8;

fn header(frame: &str, stamp_ns: u64) -> Header {
    Header {
        stamp: Time::from_ns(stamp_ns),
        frame_id: frame.to_owned(),
    }
}

fn f64s(p: [f32; 3]) -> [f64; 3] {
    p.map(f64::from)
}

/// The detections as a `Detection3DArray`: one detection with one hypothesis per object.
pub fn to_detection_array(d: &Detections, frame: &str, stamp_ns: u64) -> Detection3DArray {
    Detection3DArray {
        header: header(frame, stamp_ns),
        detections: d
            .objects
            .iter()
            .map(|o| {
                let pose = Pose {
                    position: f64s(o.position_m),
                    ..Pose::IDENTITY
                };
                Detection3D {
                    header: header(frame, stamp_ns),
                    results: vec![Hypothesis {
                        class_id: o.label.clone(),
                        score: f64::from(o.score),
                        pose,
                        covariance: [0.0; 36],
                    }],
                    bbox_center: pose,
                    bbox_size: [0.0; 3],
                    id: o.track_id.clone().unwrap_or_default(),
                }
            })
            .collect(),
    }
}

/// What the robot knows of the step's views as the `sfco/scene` message (captions, open
/// space, labels in view); None when it knows nothing beyond the poses.
pub fn to_scene_text(
    d: &Detections,
    c: &Candidates,
    stamp_ns: u64,
) -> anyhow::Result<Option<StringMsg>> {
    let captions = d.scene.is_some() || c.candidates.iter().any(|c| c.scene.is_some());
    let free = c.candidates.iter().any(|c| c.free_m > 0.0);
    let labels = c.candidates.iter().any(|c| !c.view_labels.is_empty());
    if !(captions || free || labels) {
        return Ok(None);
    }
    let text = sfco_ros2::convert::SceneText {
        stamp: Time::from_ns(stamp_ns),
        ahead: d.scene.clone(),
        waypoints: c.candidates.iter().map(|c| c.scene.clone()).collect(),
        free_m: match free {
            true => c.candidates.iter().map(|c| Some(c.free_m)).collect(),
            false => Vec::new(),
        },
        view_labels: match labels {
            true => c.candidates.iter().map(|c| c.view_labels.clone()).collect(),
            false => Vec::new(),
        },
    };
    Ok(Some(StringMsg {
        data: serde_json::to_string(&text)?,
    }))
}

/// The odometry as `nav_msgs/Odometry` in `odom_frame`, of `base_frame`.
pub fn to_odometry_msg(o: &Odometry, odom_frame: &str, base_frame: &str) -> OdometryMsg {
    OdometryMsg {
        header: header(odom_frame, o.stamp_ns),
        child_frame_id: base_frame.to_owned(),
        pose: Pose::from_yaw(f64s(o.position_m), f64::from(o.yaw_rad)),
        ..OdometryMsg::default()
    }
}

/// A goal in the odometry frame as a base-frame point, seen from the odometry `at`.
pub fn goal_in_base(goal: &Pose, at: &Odometry) -> [f64; 3] {
    let o = f64s(at.position_m);
    let d = [
        goal.position[0] - o[0],
        goal.position[1] - o[1],
        goal.position[2] - o[2],
    ];
    let (s, c) = f64::from(at.yaw_rad).sin_cos();
    [c * d[0] + s * d[1], -s * d[0] + c * d[1], d[2]]
}

/// The candidates as a `PoseArray`, each facing the way the robot would move.
pub fn to_pose_array(c: &Candidates, frame: &str, stamp_ns: u64) -> PoseArray {
    PoseArray {
        header: header(frame, stamp_ns),
        poses: c
            .candidates
            .iter()
            .map(|c| Pose::from_yaw(f64s(c.position_m), f64::from(c.bearing_rad)))
            .collect(),
    }
}

/// What a goal means for the candidates offered: a stop (the robot's own pose) or a
/// move to one of them.
pub fn action_of_goal(goal: &PoseStamped, offered: &Candidates) -> Option<ActionKind> {
    let p = goal.pose.position;
    let norm = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt();
    if norm < 1e-6 {
        return Some(ActionKind::Stop);
    }
    let d = |c: &[f32; 3]| {
        let q = f64s(*c);
        ((q[0] - p[0]).powi(2) + (q[1] - p[1]).powi(2) + (q[2] - p[2]).powi(2)).sqrt()
    };
    let c = offered
        .candidates
        .iter()
        .min_by(|a, b| d(&a.position_m).total_cmp(&d(&b.position_m)))
        .filter(|c| d(&c.position_m) < 1e-3)?;
    Some(ActionKind::MoveTo {
        candidate: c.id.clone(),
        position_m: c.position_m,
        bearing_rad: c.bearing_rad,
    })
}

impl Ros2Robot {
    /// The robot's node; `closed`: it plays Nav2 too (the realistic robot).
    pub async fn new(session: &Session, cfg: &Ros2Config, closed: bool) -> anyhow::Result<Self> {
        let topics = cfg.topics()?;
        let mut node = RmwNode::new(
            session,
            cfg.domain_id,
            &cfg.namespace,
            "sfco_sim_robot",
            cfg.distro,
        )
        .await?;
        let nav2 = match closed {
            false => None,
            true => {
                let cancels = std::sync::Arc::<std::sync::atomic::AtomicU32>::default();
                let server = node.server(&topics.cancel, CANCEL_GOAL).await?;
                let answered = cancels.clone();
                // Every move is over when the edge hears of it: a cancel finds it done.
                tokio::spawn(async move {
                    while let Ok(q) = server.recv_async().await {
                        let request = q.payload().map(|p| p.to_bytes());
                        let ok = request.is_some_and(|b| CancelGoalRequest::from_cdr(&b).is_ok());
                        let response = CancelGoalResponse {
                            return_code: if ok { 3 } else { 1 },
                            goals_canceling: Vec::new(),
                        };
                        answered.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                        if let Err(e) = sfco_ros2::node::reply(&q, &response).await {
                            tracing::warn!(%e, "cancel reply failed");
                        }
                    }
                });
                Some(Nav2 {
                    odom: node.publisher::<OdometryMsg>(&topics.odom).await?,
                    goal_status: node
                        .publisher::<GoalStatusArray>(&topics.goal_status)
                        .await?,
                    goals: Vec::new(),
                    next_goal: 1,
                    last_odom: None,
                    offered: Vec::new(),
                    cancels,
                })
            }
        };
        Ok(Ros2Robot {
            nav2,
            task: node.publisher::<StringMsg>(&topics.task).await?,
            detections: node
                .publisher::<Detection3DArray>(&topics.detections)
                .await?,
            waypoints: node.publisher::<PoseArray>(&topics.waypoints).await?,
            scene: node.publisher::<StringMsg>(&topics.scene).await?,
            goals: node.subscriber::<PoseStamped>(&topics.goal).await?,
            status: node.subscriber::<StringMsg>(&topics.status).await?,
            cfg: cfg.clone(),
            last_stamp_ns: 0,
            _node: node,
        })
    }

    /// The liveliness key expression of an edge's subscription to the waypoints: a node
    /// that takes them is there.
    pub fn edge_key(&self) -> anyhow::Result<String> {
        let topics = self.cfg.topics()?;
        Ok(format!(
            "@ros2_lv/{}/*/*/*/MS/%/{}/*/{}/{}/{}/*",
            self.cfg.domain_id,
            keys::mangle(&keys::namespace(&self.cfg.namespace)?),
            keys::mangle(&topics.waypoints),
            dds_type_name(PoseArray::TYPE),
            keys::type_hash(self.cfg.distro, PoseArray::TYPE)?
        ))
    }

    /// The next goal within `wait` that `keep` takes (others are skipped; a goal that
    /// does not decode is logged and skipped); None when none came.
    async fn next_goal(
        &self,
        wait: Duration,
        keep: impl Fn(&PoseStamped) -> bool,
    ) -> anyhow::Result<Option<PoseStamped>> {
        let deadline = tokio::time::Instant::now() + wait;
        loop {
            let s = match tokio::time::timeout_at(deadline, self.goals.recv_async()).await {
                Err(_) => return Ok(None),
                Ok(Err(e)) => return Err(anyhow!("goal subscriber closed: {e}")),
                Ok(Ok(s)) => s,
            };
            match decode_sample::<PoseStamped>(&s) {
                Ok((g, _)) if keep(&g) => return Ok(Some(g)),
                Ok(_) => {}
                Err(e) => tracing::warn!(%e, "bad goal ignored"),
            }
        }
    }

    /// Cancel requests the robot's Nav2 answered (the closed loop).
    pub fn cancels_answered(&self) -> u32 {
        (self.nav2.as_ref()).map_or(0, |n| n.cancels.load(std::sync::atomic::Ordering::Relaxed))
    }

    /// A step time after the last one, nanoseconds since the epoch.
    fn next_stamp(&mut self) -> u64 {
        let now = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_nanos() as u64)
            .unwrap_or(0);
        self.last_stamp_ns = now.max(self.last_stamp_ns + 1);
        self.last_stamp_ns
    }
}

/// One step's observation as ROS 2 messages, with the candidates a goal must name.
pub struct Ros2Observation {
    /// The captions of the step's views, when the robot has any.
    scene: Option<StringMsg>,
    detections: Detection3DArray,
    waypoints: PoseArray,
    stamp: Time,
    offered: Candidates,
}

impl RobotPort for Ros2Robot {
    type Sent = Ros2Observation;

    fn robot(&self) -> &str {
        "ros2"
    }

    async fn begin(&mut self, episode: &Episode, id: &str) -> anyhow::Result<()> {
        if let Some(nav2) = self.nav2.as_mut() {
            nav2.offered.clear();
        }
        while let Ok(Some(_)) = self.status.try_recv() {}
        while let Ok(Some(_)) = self.goals.try_recv() {}
        let task = serde_json::json!({
            "instruction": episode.instruction,
            "episode": id,
            "kind": episode.kind,
        });
        self.task
            .put(&StringMsg {
                data: task.to_string(),
            })
            .await?;
        Ok(())
    }

    fn prepare(&mut self, det: &Detections, cands: &Candidates) -> anyhow::Result<Self::Sent> {
        let frame = &self.cfg.base_frame.clone();
        if let Some(nav2) = self.nav2.as_mut() {
            // The robot's clock stamps each stream; the edge takes the freshest.
            nav2.offered.push((cands.clone(), nav2.last_odom.clone()));
            if nav2.offered.len() > OFFERS_KEPT {
                nav2.offered.remove(0);
            }
            return Ok(Ros2Observation {
                scene: to_scene_text(det, cands, cands.stamp_ns)?,
                detections: to_detection_array(det, frame, det.stamp_ns),
                waypoints: to_pose_array(cands, frame, cands.stamp_ns),
                stamp: Time::from_ns(cands.stamp_ns),
                offered: cands.clone(),
            });
        }
        let stamp_ns = self.next_stamp();
        Ok(Ros2Observation {
            scene: to_scene_text(det, cands, stamp_ns)?,
            detections: to_detection_array(det, frame, stamp_ns),
            waypoints: to_pose_array(cands, frame, stamp_ns),
            stamp: Time::from_ns(stamp_ns),
            offered: cands.clone(),
        })
    }

    async fn send(&mut self, sent: &Self::Sent) -> anyhow::Result<()> {
        // Before its step's observation, which takes the captions of its stamp.
        if let Some(scene) = &sent.scene {
            self.scene.put(scene).await?;
        }
        self.detections.put(&sent.detections).await?;
        self.waypoints.put(&sent.waypoints).await?;
        Ok(())
    }

    async fn answer(
        &self,
        _episode: &str,
        _step: u32,
        sent: &Self::Sent,
        wait: Duration,
    ) -> anyhow::Result<Option<Answer>> {
        // An older step's goal is skipped.
        let Some(goal) = self
            .next_goal(wait, |g| g.header.stamp == sent.stamp)
            .await?
        else {
            return Ok(None);
        };
        Ok(Some(match action_of_goal(&goal, &sent.offered) {
            Some(kind) => Answer::Act(kind),
            None => Answer::NotOffered(format!("goal at {:?}", goal.pose.position)),
        }))
    }

    async fn action_from(
        &self,
        _episode: &str,
        min_step: u32,
        wait: Duration,
    ) -> anyhow::Result<Option<(u32, Answer)>> {
        let nav2 =
            (self.nav2.as_ref()).ok_or_else(|| anyhow!("the ideal robot has no closed loop"))?;
        let in_odom = |g: &PoseStamped| {
            let ok = g.header.frame_id == self.cfg.odom_frame;
            if !ok {
                tracing::warn!(frame = g.header.frame_id, "goal in another frame ignored");
            }
            ok
        };
        let Some(goal) = self.next_goal(wait, in_odom).await? else {
            return Ok(None);
        };
        tracing::debug!(goal = ?goal.pose.position, stamp = ?goal.header.stamp, "goal");
        let Some(now) = &nav2.last_odom else {
            let why = "a goal before any odometry".to_owned();
            return Ok(Some((min_step, Answer::NotOffered(why))));
        };
        // A goal at the robot's own pose is a stop.
        let here = goal_in_base(&goal.pose, now);
        if here.iter().map(|v| v * v).sum::<f64>().sqrt() < 1e-3 {
            return Ok(Some((min_step, Answer::Act(ActionKind::Stop))));
        }
        // Else one of the waypoints offered, the newest offer first.
        let found = nav2.offered.iter().rev().find_map(|(offered, at)| {
            let base = goal_in_base(&goal.pose, at.as_ref().unwrap_or(now));
            let probe = PoseStamped {
                header: goal.header.clone(),
                pose: Pose {
                    position: base,
                    ..goal.pose
                },
            };
            action_of_goal(&probe, offered)
        });
        Ok(Some((
            min_step,
            match found {
                Some(kind) => Answer::Act(kind),
                None => Answer::NotOffered(format!("goal at {:?} (odom)", goal.pose.position)),
            },
        )))
    }

    async fn send_odometry(&mut self, odom: &Odometry) -> anyhow::Result<()> {
        let (odom_frame, base_frame) = (self.cfg.odom_frame.clone(), self.cfg.base_frame.clone());
        let nav2 =
            (self.nav2.as_mut()).ok_or_else(|| anyhow!("the ideal robot has no odometry"))?;
        nav2.odom
            .put(&to_odometry_msg(odom, &odom_frame, &base_frame))
            .await?;
        nav2.last_odom = Some(odom.clone());
        Ok(())
    }

    async fn send_outcome(
        &mut self,
        outcome: &sfco_shared::msg::MoveOutcome,
    ) -> anyhow::Result<()> {
        let nav2 =
            (self.nav2.as_mut()).ok_or_else(|| anyhow!("the ideal robot has no goal status"))?;
        // A fresh goal id, as Nav2's action server gives every goal: executing, then
        // its end.
        let mut goal_id = [0u8; 16];
        goal_id[..8].copy_from_slice(&nav2.next_goal.to_le_bytes());
        goal_id[8..].copy_from_slice(b"sfco-sim");
        nav2.next_goal += 1;
        let info = GoalInfo {
            goal_id,
            stamp: Time::from_ns(outcome.stamp_ns),
        };
        let end = match outcome.status {
            MoveStatus::Arrived => GoalState::Succeeded,
            MoveStatus::Aborted => GoalState::Aborted,
            MoveStatus::Cancelled => GoalState::Canceled,
        };
        for state in [GoalState::Executing, end] {
            nav2.goals.retain(|g| g.goal_info.goal_id != goal_id);
            nav2.goals.push(GoalStatus {
                goal_info: info,
                status: state as i8,
            });
            if nav2.goals.len() > GOALS_KEPT {
                nav2.goals.remove(0);
            }
            let msg = GoalStatusArray {
                status_list: nav2.goals.clone(),
            };
            nav2.goal_status.put(&msg).await?;
        }
        Ok(())
    }

    async fn report(&self, episode: &str, wait: Duration) -> anyhow::Result<Option<EpisodeReport>> {
        #[derive(serde::Deserialize)]
        struct Status {
            kind: String,
            #[serde(default)]
            report: Option<EpisodeReport>,
        }
        let deadline = tokio::time::Instant::now() + wait;
        loop {
            let s = match tokio::time::timeout_at(deadline, self.status.recv_async()).await {
                Err(_) => return Ok(None),
                Ok(Err(e)) => return Err(anyhow!("status subscriber closed: {e}")),
                Ok(Ok(s)) => s,
            };
            let Ok((msg, _)) = decode_sample::<StringMsg>(&s) else {
                continue;
            };
            match serde_json::from_str::<Status>(&msg.data) {
                Ok(Status {
                    kind,
                    report: Some(r),
                }) if kind == "report" && r.episode == episode => return Ok(Some(r)),
                _ => {}
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use sfco_shared::msg::Candidate;

    fn cands() -> Candidates {
        let c = |id: &str, p: [f32; 3]| Candidate {
            id: id.into(),
            position_m: p,
            dist_m: 1.0,
            bearing_rad: p[1].atan2(p[0]),
            elevation_rad: 0.0,
            view_labels: vec![],
            free_m: 0.0,
            scene: None,
        };
        Candidates {
            robot: "r".into(),
            step: 0,
            stamp_ns: 0,
            at: "a".into(),
            candidates: vec![c("b", [1.0, 0.5, 0.0]), c("c", [-1.0, 2.0, 0.1])],
        }
    }

    #[test]
    fn goals_map_back_to_the_offered_waypoints() {
        let c = cands();
        let arr = to_pose_array(&c, "base_link", 5);
        let goal = |pose| PoseStamped {
            header: header("base_link", 5),
            pose,
        };
        let Some(ActionKind::MoveTo { candidate, .. }) = action_of_goal(&goal(arr.poses[1]), &c)
        else {
            panic!("a move")
        };
        assert_eq!(candidate, "c");
        assert_eq!(
            action_of_goal(&goal(Pose::IDENTITY), &c),
            Some(ActionKind::Stop)
        );
        assert_eq!(
            action_of_goal(&goal(Pose::from_yaw([3.0, 3.0, 0.0], 0.0)), &c),
            None
        );
        // Each waypoint faces the way the robot moves to it.
        assert!((arr.poses[0].yaw_rad() - 0.5f64.atan2(1.0)).abs() < 1e-6);
    }
}
