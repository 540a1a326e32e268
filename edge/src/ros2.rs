//! `sfco-edge --ros2`: the edge as an rmw_zenoh ROS 2 node, over the `sfco-ros2` crate
//! (keys, CDR, messages, conversions, node machinery; its docs list the topics).
//!
//! [`EdgeNode`] is the edge's node: its three inputs, its two outputs and the
//! [`Adapter`] between them and the edge's messages. The native `sfco/robot/<id>/*` keys
//! keep working beside it.

use sfco_ros2::convert::{Adapter, Rejection};
use sfco_ros2::msgs::{
    Detection3DArray, DiagnosticArray, DiagnosticStatus, Header, PoseArray, PoseStamped, StringMsg,
    Time,
};
use sfco_ros2::node::{now_ns, NodeError, RmwNode, RmwPublisher};
use sfco_ros2::{Ros2Config, Ros2Stats};
use sfco_shared::msg::{Action, Candidates, Detections, EpisodeReport, Task, Telemetry};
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
            .subscriber::<Detection3DArray>(&topics.detections)
            .await?;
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
            goal,
            status,
            diagnostics,
            _node: node,
        })
    }

    pub fn stats(&self) -> &Ros2Stats {
        &self.adapter.stats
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
                s = self.scene.recv_async() => (3, s.ok()?),
                s = self.detections.recv_async() => (1, s.ok()?),
                s = self.waypoints.recv_async() => (2, s.ok()?),
            };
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
            Some(goal) => self.goal.put(&goal).await,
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
