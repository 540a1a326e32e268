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
//! With the describer on (`--captions true`), the captions of the step's views go out
//! first, as a `std_msgs/msg/String` on `sfco/scene` ([`sfco_ros2::convert::SceneText`]:
//! the stamp, the view ahead, one caption per waypoint in the `PoseArray`'s order).

use crate::drive::{Answer, RobotPort};
use crate::episodes::Episode;
use anyhow::anyhow;
use sfco_ros2::keys;
use sfco_ros2::msgs::{
    dds_type_name, Detection3D, Detection3DArray, Header, Hypothesis, Pose, PoseArray, PoseStamped,
    RosMessage, StringMsg, Time,
};
use sfco_ros2::node::{decode_sample, RmwNode, RmwPublisher};
use sfco_ros2::{Distro, Ros2Config, Ros2Error};
use sfco_shared::msg::{ActionKind, Candidates, Detections, EpisodeReport};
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
    _node: RmwNode,
}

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

/// The captions of one step's views as the `sfco/scene` message; None when the robot
/// captioned nothing.
pub fn to_scene_text(
    d: &Detections,
    c: &Candidates,
    stamp_ns: u64,
) -> anyhow::Result<Option<StringMsg>> {
    if d.scene.is_none() && c.candidates.iter().all(|c| c.scene.is_none()) {
        return Ok(None);
    }
    let text = sfco_ros2::convert::SceneText {
        stamp: Time::from_ns(stamp_ns),
        ahead: d.scene.clone(),
        waypoints: c.candidates.iter().map(|c| c.scene.clone()).collect(),
    };
    Ok(Some(StringMsg {
        data: serde_json::to_string(&text)?,
    }))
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
    pub async fn new(session: &Session, cfg: &Ros2Config) -> anyhow::Result<Self> {
        let topics = cfg.topics()?;
        let mut node = RmwNode::new(
            session,
            cfg.domain_id,
            &cfg.namespace,
            "sfco_sim_robot",
            cfg.distro,
        )
        .await?;
        Ok(Ros2Robot {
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
        let stamp_ns = self.next_stamp();
        let frame = &self.cfg.base_frame;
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
        let deadline = tokio::time::Instant::now() + wait;
        let goal = loop {
            let s = match tokio::time::timeout_at(deadline, self.goals.recv_async()).await {
                Err(_) => return Ok(None),
                Ok(Err(e)) => return Err(anyhow!("goal subscriber closed: {e}")),
                Ok(Ok(s)) => s,
            };
            match decode_sample::<PoseStamped>(&s) {
                Ok((g, _)) if g.header.stamp == sent.stamp => break g,
                Ok(_) => {} // an older step's goal
                Err(e) => tracing::warn!(%e, "bad goal ignored"),
            }
        };
        Ok(Some(match action_of_goal(&goal, &sent.offered) {
            Some(kind) => Answer::Act(kind),
            None => Answer::NotOffered(format!("goal at {:?}", goal.pose.position)),
        }))
    }

    async fn action_from(
        &self,
        _: &str,
        _: u32,
        _: Duration,
    ) -> anyhow::Result<Option<(u32, Answer)>> {
        Err(anyhow::anyhow!(
            "the closed loop over ROS 2 (Nav2's goal status, odometry) is not built yet: \
             serve --ros2 plays the ideal robot only"
        ))
    }

    async fn send_odometry(&mut self, _: &sfco_shared::msg::Odometry) -> anyhow::Result<()> {
        Err(anyhow::anyhow!("serve --ros2 plays the ideal robot only"))
    }

    async fn send_outcome(&mut self, _: &sfco_shared::msg::MoveOutcome) -> anyhow::Result<()> {
        Err(anyhow::anyhow!("serve --ros2 plays the ideal robot only"))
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
