//! The Zenoh side of a ROS 2 node as rmw_zenoh shapes it: liveliness tokens for the node
//! and each of its publishers and subscriptions, CDR payloads on rmw_zenoh topic keys,
//! and the attachment (sequence number, source time, GID) on every publication.
//!
//! [`RmwNode`] is the generic part (the simulator plays a robot with it too);
//! [`EdgeNode`] is the edge's node: its three inputs, its two outputs and the
//! [`Adapter`] between them and the edge's messages.

use super::cdr::CdrError;
use super::convert::{Adapter, Rejection};
use super::keys::{self, Attachment, EntityKind, NodeId};
use super::msgs::{Detection3DArray, PoseArray, PoseStamped, RosMessage, StringMsg};
use super::{Distro, Ros2Config, Ros2Error, Ros2Stats};
use sfco_shared::msg::{Action, Candidates, Detections, EpisodeReport, Task, Telemetry};
use std::time::{SystemTime, UNIX_EPOCH};
use thiserror::Error;
use zenoh::handlers::FifoChannelHandler;
use zenoh::liveliness::LivelinessToken;
use zenoh::pubsub::{Publisher, Subscriber};
use zenoh::sample::Sample;
use zenoh::Session;

#[derive(Debug, Error)]
pub enum NodeError {
    #[error(transparent)]
    Ros2(#[from] Ros2Error),
    #[error("zenoh: {0}")]
    Zenoh(String),
}

fn z(e: zenoh::Error) -> NodeError {
    NodeError::Zenoh(e.to_string())
}

/// Why a received sample was not taken.
#[derive(Debug, Error, PartialEq)]
pub enum SampleError {
    #[error(transparent)]
    Cdr(#[from] CdrError),
    #[error(transparent)]
    Attachment(#[from] Ros2Error),
}

fn now_ns() -> i64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| i64::try_from(d.as_nanos()).unwrap_or(i64::MAX))
        .unwrap_or(0)
}

/// A decoded sample and its attachment, if it had one.
pub fn decode_sample<M: RosMessage>(s: &Sample) -> Result<(M, Option<Attachment>), SampleError> {
    let att = match s.attachment() {
        Some(a) => Some(Attachment::from_bytes(&a.to_bytes())?),
        None => None,
    };
    Ok((M::from_cdr(&s.payload().to_bytes())?, att))
}

/// One publisher of a node: its key, GID and sequence counter.
pub struct RmwPublisher {
    publisher: Publisher<'static>,
    gid: [u8; 16],
    sequence: i64,
}

impl RmwPublisher {
    /// Publishes `msg` as CDR with the attachment.
    pub async fn put<M: RosMessage>(&mut self, msg: &M) -> Result<(), NodeError> {
        self.sequence += 1;
        let att = Attachment {
            sequence: self.sequence,
            stamp_ns: now_ns(),
            gid: self.gid,
        };
        self.publisher
            .put(msg.to_cdr())
            .attachment(att.to_bytes().to_vec())
            .await
            .map_err(z)
    }

    pub fn key(&self) -> String {
        self.publisher.key_expr().to_string()
    }

    pub fn gid(&self) -> [u8; 16] {
        self.gid
    }
}

/// A ROS 2 node on a Zenoh session, announced as rmw_zenoh does.
pub struct RmwNode {
    session: Session,
    id: NodeId,
    distro: Distro,
    next_entity: u32,
    tokens: Vec<LivelinessToken>,
}

impl RmwNode {
    /// Declares the node's liveliness token.
    pub async fn new(
        session: &Session,
        domain_id: u32,
        namespace: &str,
        name: &str,
        distro: Distro,
    ) -> Result<Self, NodeError> {
        keys::node_name(name)?;
        let id = NodeId {
            domain_id,
            session: session.zid().to_string(),
            node: 0,
            namespace: keys::namespace(namespace)?,
            name: name.to_owned(),
        };
        let token = session
            .liveliness()
            .declare_token(keys::node_token(&id))
            .await
            .map_err(z)?;
        Ok(RmwNode {
            session: session.clone(),
            id,
            distro,
            next_entity: 1,
            tokens: vec![token],
        })
    }

    pub fn id(&self) -> &NodeId {
        &self.id
    }

    async fn announce(
        &mut self,
        kind: EntityKind,
        fq_topic: &str,
        type_name: &str,
    ) -> Result<String, NodeError> {
        let entity = self.next_entity;
        self.next_entity += 1;
        let token = keys::entity_token(&self.id, entity, kind, fq_topic, type_name, self.distro)?;
        let t = self
            .session
            .liveliness()
            .declare_token(token.clone())
            .await
            .map_err(z)?;
        self.tokens.push(t);
        Ok(token)
    }

    /// A publisher of `M` on the fully qualified topic `fq_topic`.
    pub async fn publisher<M: RosMessage>(
        &mut self,
        fq_topic: &str,
    ) -> Result<RmwPublisher, NodeError> {
        let key = keys::topic(self.id.domain_id, fq_topic, M::TYPE, self.distro)?;
        let publisher = self.session.declare_publisher(key).await.map_err(z)?;
        let token = self
            .announce(EntityKind::Publisher, fq_topic, M::TYPE)
            .await?;
        Ok(RmwPublisher {
            publisher,
            gid: keys::gid(&token),
            sequence: 0,
        })
    }

    /// A subscription to `M` on the fully qualified topic `fq_topic`.
    pub async fn subscriber<M: RosMessage>(
        &mut self,
        fq_topic: &str,
    ) -> Result<Subscriber<FifoChannelHandler<Sample>>, NodeError> {
        let key = keys::topic(self.id.domain_id, fq_topic, M::TYPE, self.distro)?;
        let sub = self.session.declare_subscriber(key).await.map_err(z)?;
        self.announce(EntityKind::Subscription, fq_topic, M::TYPE)
            .await?;
        Ok(sub)
    }
}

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
    goal: RmwPublisher,
    status: RmwPublisher,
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
        let goal = node.publisher::<PoseStamped>(&topics.goal).await?;
        let status = node.publisher::<StringMsg>(&topics.status).await?;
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
            goal,
            status,
            _node: node,
        })
    }

    pub fn stats(&self) -> &Ros2Stats {
        &self.adapter.stats
    }

    fn take<M: RosMessage>(&mut self, s: &Sample, what: &str) -> Option<M> {
        self.adapter.stats.received += 1;
        match decode_sample::<M>(s) {
            Ok((m, att)) => {
                if att.is_none() {
                    self.adapter.stats.no_attachment += 1;
                }
                Some(m)
            }
            Err(e) => {
                self.adapter.stats.bad_messages += 1;
                tracing::warn!(%e, topic = what, "bad ros2 message dropped");
                None
            }
        }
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

    /// The next input; `None` once the session is closed. Cancel-safe.
    pub async fn recv(&mut self) -> Option<Input> {
        let sample = tokio::select! {
            biased;
            s = self.task.recv_async() => (0, s.ok()?),
            s = self.detections.recv_async() => (1, s.ok()?),
            s = self.waypoints.recv_async() => (2, s.ok()?),
        };
        let input = match sample {
            (0, s) => self
                .take::<StringMsg>(&s, "task")
                .and_then(|m| Self::rejected(self.adapter.task(&m), "task"))
                .map(Input::Task),
            (1, s) => self
                .take::<Detection3DArray>(&s, "detections")
                .and_then(|m| Self::rejected(self.adapter.detections(&m), "detections"))
                .map(Input::Detections),
            (_, s) => self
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
}

/// The next input of an optional node; never resolves without one.
pub async fn recv(node: Option<&mut EdgeNode>) -> Option<Input> {
    match node {
        Some(n) => n.recv().await,
        None => std::future::pending().await,
    }
}
