//! The Zenoh side of a ROS 2 node as rmw_zenoh shapes it: liveliness tokens for the node
//! and each of its publishers and subscriptions, CDR payloads on rmw_zenoh topic keys,
//! and the attachment (sequence number, source time, GID) on every publication.
//!
//! [`RmwNode`] declares a node and its entities; the edge's node and the simulator's
//! robot are both made with it. [`decode_sample`] and [`Ros2Stats::take`] read what a
//! subscription receives.

use crate::cdr::CdrError;
use crate::keys::{self, Attachment, EntityKind, NodeId};
use crate::msgs::RosMessage;
use crate::{Distro, Ros2Error, Ros2Stats};
use std::time::{SystemTime, UNIX_EPOCH};
use thiserror::Error;
use zenoh::handlers::FifoChannelHandler;
use zenoh::liveliness::LivelinessToken;
use zenoh::pubsub::{Publisher, Subscriber};
use zenoh::query::{Query, Queryable};
use zenoh::sample::Sample;
use zenoh::Session;

/// Why a node, one of its entities or a publication failed.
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

/// The wall clock, nanoseconds since the epoch: what rmw_zenoh stamps attachments with.
pub fn now_ns() -> i64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| i64::try_from(d.as_nanos()).unwrap_or(i64::MAX))
        .unwrap_or(0)
}

/// What a received sample carried where rmw_zenoh puts its attachment.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum SampleAttachment {
    /// No attachment (a plain Zenoh publisher).
    Missing,
    /// rmw_zenoh's attachment (Jazzy >= 0.2.5, Rolling >= 0.6.0).
    Parsed(Attachment),
    /// Bytes of another layout, such as the labelled one of rmw_zenoh Jazzy
    /// 0.2.0-0.2.3. The message is still good: nothing reads the attachment's values.
    Unparsed(Ros2Error),
}

/// A decoded sample and what came with it as its attachment. Only the payload can fail.
pub fn decode_sample<M: RosMessage>(s: &Sample) -> Result<(M, SampleAttachment), CdrError> {
    let msg = M::from_cdr(&s.payload().to_bytes())?;
    let att = match s.attachment() {
        None => SampleAttachment::Missing,
        Some(a) => match Attachment::from_bytes(&a.to_bytes()) {
            Ok(a) => SampleAttachment::Parsed(a),
            Err(e) => SampleAttachment::Unparsed(e),
        },
    };
    Ok((msg, att))
}

impl Ros2Stats {
    /// Takes a sample received on `topic`: counts it, and decodes it. A missing or
    /// unparsed attachment is counted and the message kept; a payload that does not
    /// decode is counted, logged and dropped (`None`).
    pub fn take<M: RosMessage>(&mut self, s: &Sample, topic: &str) -> Option<M> {
        self.received += 1;
        match decode_sample::<M>(s) {
            Ok((m, att)) => {
                match att {
                    SampleAttachment::Parsed(_) => {}
                    SampleAttachment::Missing => self.no_attachment += 1,
                    SampleAttachment::Unparsed(e) => {
                        self.bad_attachments += 1;
                        tracing::debug!(%e, topic, "ros2 attachment not parsed, message kept");
                    }
                }
                Some(m)
            }
            Err(e) => {
                self.bad_messages += 1;
                tracing::warn!(%e, topic, "bad ros2 message dropped");
                None
            }
        }
    }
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
        qos: &str,
    ) -> Result<String, NodeError> {
        let entity = self.next_entity;
        self.next_entity += 1;
        let token = keys::entity_token(
            &self.id,
            entity,
            kind,
            fq_topic,
            type_name,
            self.distro,
            qos,
        )?;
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
            .announce(
                EntityKind::Publisher,
                fq_topic,
                M::TYPE,
                keys::QOS_KEEP_LAST_10,
            )
            .await?;
        Ok(RmwPublisher {
            publisher,
            gid: keys::gid(&token),
            sequence: 0,
        })
    }

    /// A subscription to `M` on the fully qualified topic `fq_topic`, reliable.
    pub async fn subscriber<M: RosMessage>(
        &mut self,
        fq_topic: &str,
    ) -> Result<Subscriber<FifoChannelHandler<Sample>>, NodeError> {
        self.subscriber_qos::<M>(fq_topic, keys::QOS_KEEP_LAST_10)
            .await
    }

    /// A subscription to `M` announced with the QoS field `qos` (e.g.
    /// [`keys::QOS_SENSOR_DATA`]). rmw_zenoh matches publishers and subscriptions by key
    /// only, so the QoS is what graph tools (`ros2 topic info -v`) show.
    pub async fn subscriber_qos<M: RosMessage>(
        &mut self,
        fq_topic: &str,
        qos: &str,
    ) -> Result<Subscriber<FifoChannelHandler<Sample>>, NodeError> {
        let key = keys::topic(self.id.domain_id, fq_topic, M::TYPE, self.distro)?;
        let sub = self.session.declare_subscriber(key).await.map_err(z)?;
        self.announce(EntityKind::Subscription, fq_topic, M::TYPE, qos)
            .await?;
        Ok(sub)
    }

    /// A client of the service `service` (fully qualified) of type `service_type`
    /// (e.g. [`crate::msgs::CANCEL_GOAL`]): requests go as queries on its key.
    pub async fn client(
        &mut self,
        service: &str,
        service_type: &str,
    ) -> Result<RmwClient, NodeError> {
        let key = keys::topic(self.id.domain_id, service, service_type, self.distro)?;
        let token = (self.announce(
            EntityKind::Client,
            service,
            service_type,
            keys::QOS_KEEP_LAST_10,
        ))
        .await?;
        Ok(RmwClient {
            session: self.session.clone(),
            key,
            gid: keys::gid(&token),
            sequence: Default::default(),
        })
    }

    /// A server of the service `service` (fully qualified) of type `service_type`: a
    /// queryable on its key.
    pub async fn server(
        &mut self,
        service: &str,
        service_type: &str,
    ) -> Result<Queryable<FifoChannelHandler<Query>>, NodeError> {
        let key = keys::topic(self.id.domain_id, service, service_type, self.distro)?;
        let q = self
            .session
            .declare_queryable(key)
            .complete(true)
            .await
            .map_err(z)?;
        self.announce(
            EntityKind::Server,
            service,
            service_type,
            keys::QOS_KEEP_LAST_10,
        )
        .await?;
        Ok(q)
    }
}

/// A service client of a node: each request is a query with rmw_zenoh's attachment.
/// Clones share the sequence counter.
#[derive(Clone)]
pub struct RmwClient {
    session: Session,
    key: String,
    gid: [u8; 16],
    sequence: std::sync::Arc<std::sync::atomic::AtomicI64>,
}

impl RmwClient {
    /// Sends `request` and waits up to `timeout` for the first reply, decoded as `R`.
    pub async fn call<Q: RosMessage, R: RosMessage>(
        &self,
        request: &Q,
        timeout: std::time::Duration,
    ) -> Result<R, NodeError> {
        let sequence = 1 + (self.sequence).fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let att = Attachment {
            sequence,
            stamp_ns: now_ns(),
            gid: self.gid,
        };
        let replies = (self.session.get(&self.key))
            .payload(request.to_cdr())
            .attachment(att.to_bytes().to_vec())
            .timeout(timeout)
            .await
            .map_err(z)?;
        // The query's own timeout ends the reply channel.
        let reply = (replies.recv_async().await).map_err(|_| {
            NodeError::Zenoh(format!("no server answered on {} in {timeout:?}", self.key))
        })?;
        match reply.result() {
            Ok(s) => R::from_cdr(&s.payload().to_bytes())
                .map_err(|e| NodeError::Zenoh(format!("bad reply on {}: {e}", self.key))),
            Err(e) => Err(NodeError::Zenoh(format!(
                "error reply on {}: {}",
                self.key,
                e.payload().try_to_string().unwrap_or_default()
            ))),
        }
    }

    pub fn key(&self) -> &str {
        &self.key
    }
}

/// Answers a service query with `response`, with the query's attachment sent back (as
/// rmw_zenoh's servers do, so the client can match the reply to its request).
pub async fn reply<R: RosMessage>(query: &Query, response: &R) -> Result<(), NodeError> {
    let mut r = query.reply(query.key_expr().clone(), response.to_cdr());
    if let Some(a) = query.attachment() {
        r = r.attachment(a.to_bytes().to_vec());
    }
    r.await.map_err(z)
}
