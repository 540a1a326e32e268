//! rmw_zenoh's key expressions, liveliness tokens and publication attachment. Every
//! ROS 2 key of the system is built here.
//!
//! The formats follow rmw_zenoh (github.com/ros2/rmw_zenoh) as of Jazzy 0.2.5 and
//! Rolling 0.6.0, the versions this speaks to:
//! - `docs/design.md`, sections "Topic and Service name mapping to Zenoh key
//!   expressions" and "Graph Cache" (the examples the tests below check);
//! - `rmw_zenoh_cpp/src/detail/liveliness_utils.cpp`: `TopicInfo::TopicInfo` builds the
//!   topic key, `Entity::Entity` the token key and the GID from it (with
//!   `simplified_xxhash3.cpp`), `qos_to_keyexpr` the QoS field, `mangle_name` the `%`;
//! - `rmw_zenoh_cpp/src/detail/attachment_helpers.cpp`:
//!   `AttachmentData::serialize_to_zbytes` writes the attachment, with the source time
//!   from `get_system_time_in_ns` in `rmw_zenoh_cpp/src/detail/zenoh_utils.cpp`.
//!
//! - Topic: `<domain_id>/<fully qualified topic, without the leading slash>/<DDS type
//!   name>/<type hash>`, e.g. `0/chatter/std_msgs::msg::dds_::String_/RIHS01_df66...`.
//! - Node token: `@ros2_lv/<domain_id>/<session id>/<node id>/<node id>/NN/<enclave>/
//!   <namespace>/<node name>`.
//! - Publisher (`MP`) or subscription (`MS`) token: `@ros2_lv/<domain_id>/<session id>/
//!   <node id>/<entity id>/<kind>/<enclave>/<namespace>/<node name>/<topic>/<type>/
//!   <type hash>/<qos>`.
//!
//! Names in tokens are mangled (`/` -> `%`; an empty namespace or enclave is `%`). The
//! QoS field lists, in rmw_zenoh's compact form, what differs from its defaults
//! (reliable, volatile, keep-last 42): the edge uses keep-last 10, `::,10:,:,:,,`.
//! An entity's GID is the XXH3-128 of its token key, low half first, as rmw_zenoh
//! derives it. The attachment is the sequence number and the source time (both `i64`
//! little-endian), then the GID with its length; rmw_zenoh Jazzy 0.2.0-0.2.3 wrote a
//! labelled layout instead (`"sequence_number"`, ...), which [`Attachment::from_bytes`]
//! refuses and a subscription still takes (see `node::SampleAttachment`).

use crate::{Distro, Ros2Error};

/// The hermetic admin space of rmw_zenoh's liveliness tokens.
const ADMIN_SPACE: &str = "@ros2_lv";

/// QoS of every edge entity: reliable, volatile, keep-last 10.
pub const QOS_KEEP_LAST_10: &str = "::,10:,:,:,,";

/// QoS of a sensor stream (`rclcpp::SensorDataQoS`): best effort, volatile, keep-last 5.
pub const QOS_SENSOR_DATA: &str = "2::,5:,:,:,,";

/// What a liveliness token announces.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EntityKind {
    Publisher,
    Subscription,
    /// A service client (`SC`).
    Client,
    /// A service server (`SS`).
    Server,
}

impl EntityKind {
    fn as_str(self) -> &'static str {
        match self {
            EntityKind::Publisher => "MP",
            EntityKind::Subscription => "MS",
            EntityKind::Client => "SC",
            EntityKind::Server => "SS",
        }
    }
}

/// Checks one ROS name token list: `[A-Za-z0-9_]` tokens separated by single `/`, no
/// token starting with a digit. Anything else (a `*`, `$`, `?`, `#`, `//`) could change
/// what a key expression matches, so it is refused.
fn check_name(what: &'static str, name: &str, absolute: bool) -> Result<(), Ros2Error> {
    let bad = |why: &str| Ros2Error::Name {
        what,
        name: name.to_owned(),
        why: why.to_owned(),
    };
    let body = if absolute {
        name.strip_prefix('/')
            .ok_or_else(|| bad("must start with '/'"))?
    } else {
        name
    };
    if body.is_empty() {
        return if absolute {
            Ok(())
        } else {
            Err(bad("is empty"))
        };
    }
    if name.len() > 255 {
        return Err(bad("is longer than 255 characters"));
    }
    for token in body.split('/') {
        if token.is_empty() {
            return Err(bad("has an empty token ('//' or a trailing '/')"));
        }
        if token.starts_with(|c: char| c.is_ascii_digit()) {
            return Err(bad("has a token starting with a digit"));
        }
        if !token
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b == b'_')
        {
            return Err(bad("may only hold ASCII letters, digits, '_' and '/'"));
        }
    }
    Ok(())
}

/// A namespace, normalised: `""` or `"/"` is the root (returned as `""`); otherwise it
/// must be absolute, e.g. `/robot1`.
pub fn namespace(ns: &str) -> Result<String, Ros2Error> {
    let ns = if ns == "/" { "" } else { ns };
    if ns.is_empty() {
        return Ok(String::new());
    }
    check_name("namespace", ns, true)?;
    Ok(ns.to_owned())
}

/// A node name: one token.
pub fn node_name(name: &str) -> Result<(), Ros2Error> {
    check_name("node name", name, false)?;
    if name.contains('/') {
        return Err(Ros2Error::Name {
            what: "node name",
            name: name.to_owned(),
            why: "may not hold '/'".into(),
        });
    }
    Ok(())
}

/// The fully qualified name of `topic` in namespace `ns` (ROS name resolution: an
/// absolute topic stays as it is, a relative one goes under the namespace).
pub fn fully_qualified(ns: &str, topic: &str) -> Result<String, Ros2Error> {
    let ns = namespace(ns)?;
    if topic.starts_with('/') {
        check_name("topic", topic, true)?;
        if topic.len() == 1 {
            return Err(Ros2Error::Name {
                what: "topic",
                name: topic.to_owned(),
                why: "is empty".into(),
            });
        }
        return Ok(topic.to_owned());
    }
    check_name("topic", topic, false)?;
    Ok(format!("{ns}/{topic}"))
}

/// The type hash field for `type_name` under `distro`.
pub fn type_hash(distro: Distro, type_name: &str) -> Result<String, Ros2Error> {
    match distro {
        Distro::Humble => Ok("TypeHashNotSupported".to_owned()),
        Distro::Jazzy => crate::msgs::type_hash(type_name)
            .ok_or_else(|| Ros2Error::UnknownType(type_name.to_owned())),
    }
}

/// The data key of a topic (`fq_topic` fully qualified).
pub fn topic(
    domain_id: u32,
    fq_topic: &str,
    type_name: &str,
    distro: Distro,
) -> Result<String, Ros2Error> {
    Ok(format!(
        "{domain_id}/{}/{}/{}",
        fq_topic.trim_start_matches('/'),
        crate::msgs::dds_type_name(type_name),
        type_hash(distro, type_name)?
    ))
}

/// `/` -> `%`; an empty name is `%`.
pub fn mangle(name: &str) -> String {
    if name.is_empty() {
        "%".to_owned()
    } else {
        name.replace('/', "%")
    }
}

/// Who announces the tokens: the Zenoh session and the node.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NodeId {
    pub domain_id: u32,
    /// The Zenoh session id, as Zenoh prints it.
    pub session: String,
    /// Node id within the session.
    pub node: u32,
    /// Normalised namespace (`""` for the root).
    pub namespace: String,
    pub name: String,
}

/// The liveliness token of the node (`NN`).
pub fn node_token(n: &NodeId) -> String {
    format!(
        "{ADMIN_SPACE}/{}/{}/{}/{}/NN/%/{}/{}",
        n.domain_id,
        n.session,
        n.node,
        n.node,
        mangle(&n.namespace),
        mangle(&n.name)
    )
}

/// The liveliness token of one publisher, subscription, service client or server of
/// the node, with its QoS field (e.g. [`QOS_KEEP_LAST_10`]).
pub fn entity_token(
    n: &NodeId,
    entity: u32,
    kind: EntityKind,
    fq_topic: &str,
    type_name: &str,
    distro: Distro,
    qos: &str,
) -> Result<String, Ros2Error> {
    Ok(format!(
        "{ADMIN_SPACE}/{}/{}/{}/{entity}/{}/%/{}/{}/{}/{}/{}/{qos}",
        n.domain_id,
        n.session,
        n.node,
        kind.as_str(),
        mangle(&n.namespace),
        mangle(&n.name),
        mangle(fq_topic),
        crate::msgs::dds_type_name(type_name),
        type_hash(distro, type_name)?
    ))
}

/// An entity's GID: XXH3-128 of its token key, low 64 bits first (little-endian).
pub fn gid(token: &str) -> [u8; 16] {
    xxhash_rust::xxh3::xxh3_128(token.as_bytes()).to_le_bytes()
}

/// The attachment of every publication.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Attachment {
    /// Per-publisher sequence number, from 1.
    pub sequence: i64,
    /// Source time, nanoseconds since the Unix epoch.
    pub stamp_ns: i64,
    pub gid: [u8; 16],
}

/// Bytes of an attachment: two `i64`, the GID length byte and the GID.
pub const ATTACHMENT_BYTES: usize = 8 + 8 + 1 + 16;

impl Attachment {
    /// Little-endian sequence number, little-endian timestamp, GID length (16), GID.
    pub fn to_bytes(&self) -> [u8; ATTACHMENT_BYTES] {
        let mut out = [0u8; ATTACHMENT_BYTES];
        out[..8].copy_from_slice(&self.sequence.to_le_bytes());
        out[8..16].copy_from_slice(&self.stamp_ns.to_le_bytes());
        out[16] = 16;
        out[17..].copy_from_slice(&self.gid);
        out
    }

    pub fn from_bytes(b: &[u8]) -> Result<Attachment, Ros2Error> {
        if b.len() != ATTACHMENT_BYTES || b[16] != 16 {
            return Err(Ros2Error::Attachment(b.len()));
        }
        let i64_at = |at: usize| {
            let mut x = [0u8; 8];
            x.copy_from_slice(&b[at..at + 8]);
            i64::from_le_bytes(x)
        };
        let sequence = i64_at(0);
        let stamp_ns = i64_at(8);
        let mut gid = [0u8; 16];
        gid.copy_from_slice(&b[17..]);
        Ok(Attachment {
            sequence,
            stamp_ns,
            gid,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn node() -> NodeId {
        NodeId {
            domain_id: 2,
            session: "8b20917502ee955ac4476e0266340d5c".into(),
            node: 0,
            namespace: String::new(),
            name: "talker".into(),
        }
    }

    #[test]
    fn keys_match_the_examples_of_rmw_zenoh_design_doc() {
        let hash = "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18";
        assert_eq!(
            topic(0, "/chatter", "std_msgs/msg/String", Distro::Jazzy).unwrap(),
            format!("0/chatter/std_msgs::msg::dds_::String_/{hash}")
        );
        let fq = fully_qualified("/robot1", "chatter").unwrap();
        assert_eq!(
            topic(0, &fq, "std_msgs/msg/String", Distro::Jazzy).unwrap(),
            format!("0/robot1/chatter/std_msgs::msg::dds_::String_/{hash}")
        );
        assert_eq!(
            node_token(&node()),
            "@ros2_lv/2/8b20917502ee955ac4476e0266340d5c/0/0/NN/%/%/talker"
        );
        // design.md's talker publisher has depth 7; ours is 10, the rest is the same.
        let t = entity_token(
            &node(),
            10,
            EntityKind::Publisher,
            "/chatter",
            "std_msgs/msg/String",
            Distro::Jazzy,
            QOS_KEEP_LAST_10,
        )
        .unwrap();
        assert_eq!(
            t,
            format!(
                "@ros2_lv/2/8b20917502ee955ac4476e0266340d5c/0/10/MP/%/%/talker/%chatter/\
                 std_msgs::msg::dds_::String_/{hash}/::,10:,:,:,,"
            )
        );
    }

    #[test]
    fn humble_keys_carry_no_type_hash() {
        assert_eq!(
            topic(0, "/a/b", "std_msgs/msg/String", Distro::Humble).unwrap(),
            "0/a/b/std_msgs::msg::dds_::String_/TypeHashNotSupported"
        );
    }

    #[test]
    fn names_that_could_change_a_key_expression_are_refused() {
        for bad in ["a/**", "a*", "$x", "a//b", "a/", "1a", "a?b", ""] {
            assert!(fully_qualified("", bad).is_err(), "{bad}");
        }
        assert!(namespace("robot1").is_err());
        assert!(namespace("/robot 1").is_err());
        assert_eq!(namespace("/").unwrap(), "");
        assert_eq!(fully_qualified("", "goal_pose").unwrap(), "/goal_pose");
        assert_eq!(fully_qualified("/r1", "/goal_pose").unwrap(), "/goal_pose");
        assert!(node_name("a/b").is_err());
    }

    #[test]
    fn attachment_layout_is_rmw_zenohs() {
        let a = Attachment {
            sequence: 1,
            stamp_ns: 0x0102,
            gid: [7; 16],
        };
        let b = a.to_bytes();
        assert_eq!(&b[..8], &[1, 0, 0, 0, 0, 0, 0, 0]);
        assert_eq!(&b[8..10], &[2, 1]);
        assert_eq!(b[16], 16);
        assert_eq!(&b[17..], &[7; 16]);
        assert_eq!(Attachment::from_bytes(&b).unwrap(), a);
        assert!(Attachment::from_bytes(&b[..20]).is_err());
        let mut wrong_len = b;
        wrong_len[16] = 24;
        assert!(Attachment::from_bytes(&wrong_len).is_err());
    }

    #[test]
    fn gids_differ_per_token() {
        assert_ne!(gid("a"), gid("b"));
        assert_eq!(gid("a"), gid("a"));
    }
}
