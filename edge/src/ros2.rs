//! `sfco-edge --ros2`: the edge as an rmw_zenoh ROS 2 node, over the `sfco-ros2` crate
//! (keys, CDR, messages, conversions, node machinery; its docs list the topics).
//!
//! [`EdgeNode`] is the edge's node: its three inputs, its two outputs and the
//! [`Adapter`] between them and the edge's messages. The native `sfco/robot/<id>/*` keys
//! keep working beside it.

use sfco_ros2::convert::{Adapter, Rejection};
use sfco_ros2::msgs::{
    CancelGoalResponse, Detection3DArray, DiagnosticArray, DiagnosticStatus, GoalStatusArray,
    Header, OdometryMsg, PoseArray, PoseStamped, StringMsg, TfMessage, Time, CANCEL_GOAL,
};
use sfco_ros2::node::{now_ns, NodeError, RmwClient, RmwNode, RmwPublisher};
use sfco_ros2::{PoseSource, Ros2Config, Ros2Stats, TF_TOPIC};
use sfco_shared::msg::{
    Action, Candidates, Detections, EpisodeReport, MoveOutcome, Odometry, Task, Telemetry,
};
use std::sync::atomic::{AtomicU32, Ordering};
use std::sync::Arc;
use zenoh::handlers::FifoChannelHandler;
use zenoh::pubsub::Subscriber;
use zenoh::sample::Sample;
use zenoh::Session;

/// An input the edge's event loop takes from the ROS side.
#[derive(Debug, Clone, PartialEq)]
pub enum Input {
    Task(Task),
    Detections(Detections),
    Candidates(Candidates),
    /// `nav_msgs/Odometry`: the closed loop.
    Odometry(Odometry),
    /// A goal's outcome, from Nav2's status topic.
    Outcome(MoveOutcome),
    /// A message that was dropped (and counted).
    Dropped,
}

/// The edge's ROS 2 node.
pub struct EdgeNode {
    adapter: Adapter,
    task: Subscriber<FifoChannelHandler<Sample>>,
    detections: Subscriber<FifoChannelHandler<Sample>>,
    waypoints: Subscriber<FifoChannelHandler<Sample>>,
    scene: Subscriber<FifoChannelHandler<Sample>>,
    /// `nav_msgs/Odometry`, or `/tf` ([`PoseSource`]).
    odom: Subscriber<FifoChannelHandler<Sample>>,
    pose_source: PoseSource,
    goal_status: Subscriber<FifoChannelHandler<Sample>>,
    cancel: RmwClient,
    cancel_timeout: std::time::Duration,
    /// Cancel requests that got no answer or an error (they run in tasks of their own).
    failed_cancels: Arc<AtomicU32>,
    goal: RmwPublisher,
    status: RmwPublisher,
    /// `/diagnostics` (`diagnostic_msgs/DiagnosticArray`), absolute as ROS 2 has it.
    diagnostics: RmwPublisher,
    _node: RmwNode,
}

impl EdgeNode {
    /// Declares the node, its subscriptions and publishers for `robot`.
    pub async fn declare(
        session: &Session,
        robot: &str,
        cfg: &Ros2Config,
    ) -> Result<Self, NodeError> {
        cfg.validate()?;
        let topics = cfg.topics()?;
        let mut node = RmwNode::new(
            session,
            cfg.domain_id,
            &cfg.namespace,
            &cfg.node_name,
            cfg.distro,
        )
        .await?;
        let task = node.subscriber::<StringMsg>(&topics.task).await?;
        let detections = node
            .subscriber_qos::<Detection3DArray>(&topics.detections, cfg.detections_qos.keyexpr())
            .await?;
        let odom = match cfg.pose_source {
            PoseSource::Odom => node.subscriber::<OdometryMsg>(&topics.odom).await?,
            PoseSource::Tf => node.subscriber::<TfMessage>(TF_TOPIC).await?,
        };
        let goal_status = node
            .subscriber::<GoalStatusArray>(&topics.goal_status)
            .await?;
        let cancel = node.client(&topics.cancel, CANCEL_GOAL).await?;
        let waypoints = node.subscriber::<PoseArray>(&topics.waypoints).await?;
        let scene = node.subscriber::<StringMsg>(&topics.scene).await?;
        let goal = node.publisher::<PoseStamped>(&topics.goal).await?;
        let status = node.publisher::<StringMsg>(&topics.status).await?;
        let diagnostics = node.publisher::<DiagnosticArray>(DIAGNOSTICS).await?;
        tracing::info!(
            node = cfg.node_name,
            namespace = cfg.namespace,
            distro = ?cfg.distro,
            goal = goal.key(),
            "ros2 node ready"
        );
        Ok(EdgeNode {
            adapter: Adapter::new(robot, cfg),
            task,
            detections,
            waypoints,
            scene,
            odom,
            pose_source: cfg.pose_source,
            goal_status,
            cancel,
            cancel_timeout: std::time::Duration::from_secs_f64(cfg.cancel_timeout_s),
            failed_cancels: Arc::default(),
            goal,
            status,
            diagnostics,
            _node: node,
        })
    }

    pub fn stats(&self) -> Ros2Stats {
        let mut s = self.adapter.stats.clone();
        s.failed_cancels = self.failed_cancels.load(Ordering::Relaxed);
        s
    }

    /// Cancels the goal under way through Nav2's cancel service, without waiting: the
    /// answer is logged, and a failure counted.
    pub fn cancel_goal(&mut self) {
        let Some(request) = self.adapter.cancel_request() else {
            return;
        };
        self.adapter.stats.cancels += 1;
        let (client, timeout) = (self.cancel.clone(), self.cancel_timeout);
        let failed = self.failed_cancels.clone();
        tokio::spawn(async move {
            match client
                .call::<_, CancelGoalResponse>(&request, timeout)
                .await
            {
                Ok(r) => tracing::info!(
                    return_code = r.return_code,
                    canceling = r.goals_canceling.len(),
                    "nav2 goal cancel answered"
                ),
                Err(e) => {
                    failed.fetch_add(1, Ordering::Relaxed);
                    tracing::warn!(%e, "nav2 goal cancel failed");
                }
            }
        });
    }

    fn rejected<T>(r: Result<T, Rejection>, what: &str) -> Option<T> {
        match r {
            Ok(t) => Some(t),
            Err(e) => {
                tracing::warn!(%e, topic = what, "ros2 message rejected");
                None
            }
        }
    }

    /// The next input; `None` once the session is closed. Cancel-safe: a scene text is
    /// taken in as it arrives (it is kept for its step's detections and waypoints, and
    /// is no input of its own).
    pub async fn recv(&mut self) -> Option<Input> {
        let sample = loop {
            let sample = tokio::select! {
                biased;
                s = self.task.recv_async() => (0, s.ok()?),
                // Ahead of the observations: the pose and the outcome they are read with.
                s = self.odom.recv_async() => (4, s.ok()?),
                s = self.goal_status.recv_async() => (5, s.ok()?),
                s = self.scene.recv_async() => (3, s.ok()?),
                s = self.detections.recv_async() => (1, s.ok()?),
                s = self.waypoints.recv_async() => (2, s.ok()?),
            };
            if sample.0 == 5 {
                let Some(m) = (self.adapter.stats).take::<GoalStatusArray>(&sample.1, "status")
                else {
                    return Some(Input::Dropped);
                };
                let now = u64::try_from(now_ns()).unwrap_or(0);
                // A status that ends no goal of the edge's is no input.
                match self.adapter.goal_status(&m, now) {
                    Some(o) => return Some(Input::Outcome(o)),
                    None => continue,
                }
            }
            if sample.0 == 4 && self.pose_source == PoseSource::Tf {
                let Some(m) = self.adapter.stats.take::<TfMessage>(&sample.1, "tf") else {
                    return Some(Input::Dropped);
                };
                match self.adapter.tf(&m) {
                    Ok(Some(o)) => return Some(Input::Odometry(o)),
                    // Transforms of other frames are no input.
                    Ok(None) => continue,
                    Err(e) => {
                        tracing::warn!(%e, topic = "tf", "ros2 message rejected");
                        return Some(Input::Dropped);
                    }
                }
            }
            if sample.0 != 3 {
                break sample;
            }
            if let Some(m) = self.adapter.stats.take::<StringMsg>(&sample.1, "scene") {
                if Self::rejected(self.adapter.scene(&m), "scene").is_none() {
                    return Some(Input::Dropped);
                }
            } else {
                return Some(Input::Dropped);
            }
        };
        let input = match sample {
            (0, s) => self
                .adapter
                .stats
                .take::<StringMsg>(&s, "task")
                .and_then(|m| Self::rejected(self.adapter.task(&m), "task"))
                .map(Input::Task),
            (4, s) => self
                .adapter
                .stats
                .take::<OdometryMsg>(&s, "odom")
                .and_then(|m| Self::rejected(self.adapter.odometry(&m), "odom"))
                .map(Input::Odometry),
            (1, s) => self
                .adapter
                .stats
                .take::<Detection3DArray>(&s, "detections")
                .and_then(|m| Self::rejected(self.adapter.detections(&m), "detections"))
                .map(Input::Detections),
            (_, s) => self
                .adapter
                .stats
                .take::<PoseArray>(&s, "waypoints")
                .and_then(|m| Self::rejected(self.adapter.waypoints(&m), "waypoints"))
                .map(Input::Candidates),
        };
        Some(input.unwrap_or(Input::Dropped))
    }

    /// Publishes the goal of an action.
    pub async fn on_action(&mut self, action: &Action) -> Result<(), NodeError> {
        match self.adapter.goal(action) {
            Some(goal) => {
                tracing::debug!(step = action.step, frame = goal.header.frame_id, pose = ?goal.pose.position, "goal");
                self.goal.put(&goal).await
            }
            None => {
                tracing::debug!(step = action.step, "action of no ros2 observation");
                Ok(())
            }
        }
    }

    pub async fn on_telemetry(&mut self, t: &Telemetry) -> Result<(), NodeError> {
        let msg = self.adapter.status_step(t);
        self.status.put(&msg).await
    }

    pub async fn on_report(&mut self, r: &EpisodeReport) -> Result<(), NodeError> {
        let msg = self.adapter.status_report(r);
        self.status.put(&msg).await
    }

    /// Publishes the robot's status on `/diagnostics`, stamped now.
    pub async fn on_diagnostics(&mut self, status: DiagnosticStatus) -> Result<(), NodeError> {
        let msg = DiagnosticArray {
            header: Header {
                stamp: Time::from_ns(u64::try_from(now_ns()).unwrap_or(0)),
                frame_id: String::new(),
            },
            status: vec![status],
        };
        self.diagnostics.put(&msg).await
    }
}

/// The diagnostics topic every ROS 2 aggregator and `rqt_robot_monitor` read.
pub const DIAGNOSTICS: &str = "/diagnostics";

/// The next input of an optional node; never resolves without one.
pub async fn recv(node: Option<&mut EdgeNode>) -> Option<Input> {
    match node {
        Some(n) => n.recv().await,
        None => std::future::pending().await,
    }
}
