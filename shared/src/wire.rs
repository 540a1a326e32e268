//! The only place that touches the codec.
//!
//! A frame is the protocol version (bincode varint `u16`) followed by the message (bincode 2,
//! standard config, serde). [`decode`] rejects, with a typed [`WireError`]: frames over
//! [`MAX_FRAME_BYTES`] (before any allocation), a version the message's protocol does not
//! read, truncated or malformed bodies, trailing bytes, and texts over their limit
//! ([`Message::check`]). The codec's own allocation limit is the same number, so a length
//! prefix inside a small frame cannot make it allocate more.
//!
//! Robots that do not speak bincode may send JSON instead ([`decode_json`]): the message's
//! fields plus `"version": N` (the protocol version) at the top level.
//!
//! # Versions
//! Each message belongs to a [`Protocol`]:
//! - **robot** ([`ROBOT_PROTOCOL_VERSION`]: `Task`, `Detections`, `Candidates`, `Action`,
//!   `Telemetry`, `EpisodeReport`): every version from [`OLDEST_ROBOT_PROTOCOL_VERSION`]
//!   up is read, in bincode and in JSON, in the layout that version had, and converted to
//!   today's message (a field added since takes its default, which means "not known").
//!   A version only ever adds optional fields, so an older robot's message means what
//!   it meant. [`decode_versioned`] also returns the version read, and
//!   [`encode_version`] / [`encode_json_version`] write a message in an older version's
//!   layout, so the edge answers a robot in the version it spoke. A JSON reply carries
//!   today's fields under the older version number; a reader that ignores unknown
//!   fields, as the robot protocol asks of JSON readers, reads it as that version;
//! - **edge-cloud** ([`CLOUD_PROTOCOL_VERSION`]: `PlanRequest`, `PlanReply`): edge and
//!   cloud ship together, so only this exact version is read; any other is refused with
//!   [`WireError::Version`].
//!
//! [`ROBOT_PROTOCOL_VERSION`]: crate::msg::ROBOT_PROTOCOL_VERSION
//! [`OLDEST_ROBOT_PROTOCOL_VERSION`]: crate::msg::OLDEST_ROBOT_PROTOCOL_VERSION
//! [`CLOUD_PROTOCOL_VERSION`]: crate::msg::CLOUD_PROTOCOL_VERSION

use crate::msg::{Message, Protocol, TextTooLong};
use serde::de::DeserializeSeed;
use serde::{Deserializer, Serialize, Serializer};
use std::marker::PhantomData;
use thiserror::Error;

/// Largest frame accepted, bytes (4 MiB: ~50,000 detections).
pub const MAX_FRAME_BYTES: usize = 4 * 1024 * 1024;

type Config = bincode::config::Configuration<
    bincode::config::LittleEndian,
    bincode::config::Varint,
    bincode::config::Limit<MAX_FRAME_BYTES>,
>;

const fn config() -> Config {
    bincode::config::standard().with_limit::<MAX_FRAME_BYTES>()
}

#[derive(Debug, Error)]
pub enum WireError {
    #[error("{what}: frame of {len} bytes exceeds the limit of {limit} bytes")]
    TooLarge {
        what: &'static str,
        len: usize,
        limit: usize,
    },
    #[error("{what}: empty frame")]
    Empty { what: &'static str },
    #[error("{what}: {protocol} protocol version {got}, this build reads {}", protocol.range())]
    Version {
        what: &'static str,
        protocol: Protocol,
        got: u16,
    },
    #[error("{what}: malformed frame: {source}")]
    Malformed {
        what: &'static str,
        #[source]
        source: bincode::error::DecodeError,
    },
    #[error("{what}: {extra} trailing bytes after the message")]
    TrailingBytes { what: &'static str, extra: usize },
    #[error("{what}: malformed JSON: {source}")]
    Json {
        what: &'static str,
        #[source]
        source: serde_json::Error,
    },
    #[error("{what}: JSON message needs a top-level \"version\" number")]
    JsonVersion { what: &'static str },
    #[error("{what} refused: {source}")]
    TextTooLong {
        what: &'static str,
        #[source]
        source: TextTooLong,
    },
    #[error("encoding failed: {0}")]
    Encode(#[from] bincode::error::EncodeError),
}

impl WireError {
    /// True when the frame decoded but its content broke a limit (the message is refused
    /// as invalid, not as garbage).
    pub fn is_invalid_content(&self) -> bool {
        matches!(self, WireError::TextTooLong { .. })
    }
}

/// `msg` as `version` lays it out ([`Message::serialize_version`]).
struct AsVersion<'a, M>(&'a M, u16);

impl<M: Message> Serialize for AsVersion<'_, M> {
    fn serialize<S: Serializer>(&self, ser: S) -> Result<S::Ok, S::Error> {
        self.0.serialize_version(self.1, ser)
    }
}

/// Reads an `M` as `version` laid it out ([`Message::deserialize_version`]).
struct InVersion<M>(u16, PhantomData<M>);

impl<'de, M: Message> DeserializeSeed<'de> for InVersion<M> {
    type Value = M;
    fn deserialize<D: Deserializer<'de>>(self, de: D) -> Result<M, D::Error> {
        M::deserialize_version(self.0, de)
    }
}

fn check_version<M: Message>(version: u16) -> Result<(), WireError> {
    if M::PROTOCOL.reads(version) {
        Ok(())
    } else {
        Err(WireError::Version {
            what: M::NAME,
            protocol: M::PROTOCOL,
            got: version,
        })
    }
}

fn check_content<M: Message>(msg: M) -> Result<M, WireError> {
    msg.check().map_err(|source| WireError::TextTooLong {
        what: M::NAME,
        source,
    })?;
    Ok(msg)
}

/// Encodes one message into a frame of its protocol's current version.
pub fn encode<M: Message>(msg: &M) -> Result<Vec<u8>, WireError> {
    encode_version(msg, M::PROTOCOL.current())
}

/// Encodes one message into a frame of `version` (one its protocol reads), in the layout
/// of that version.
pub fn encode_version<M: Message>(msg: &M, version: u16) -> Result<Vec<u8>, WireError> {
    check_version::<M>(version)?;
    let mut out = bincode::serde::encode_to_vec(version, config())?;
    let body = bincode::serde::encode_to_vec(AsVersion(msg, version), config())?;
    if out.len() + body.len() > MAX_FRAME_BYTES {
        return Err(WireError::TooLarge {
            what: M::NAME,
            len: out.len() + body.len(),
            limit: MAX_FRAME_BYTES,
        });
    }
    out.extend_from_slice(&body);
    Ok(out)
}

/// Decodes one versioned frame; see the module docs for what is rejected.
pub fn decode<M: Message>(bytes: &[u8]) -> Result<M, WireError> {
    decode_versioned(bytes).map(|(msg, _)| msg)
}

/// [`decode`], also returning the protocol version the frame was written in.
pub fn decode_versioned<M: Message>(bytes: &[u8]) -> Result<(M, u16), WireError> {
    let what = M::NAME;
    check_len(what, bytes.len())?;
    let malformed = |source| WireError::Malformed { what, source };
    let (version, used): (u16, usize) =
        bincode::serde::decode_from_slice(bytes, config()).map_err(malformed)?;
    check_version::<M>(version)?;
    let body = &bytes[used..];
    let (msg, read): (M, usize) =
        bincode::serde::seed_decode_from_slice(InVersion(version, PhantomData), body, config())
            .map_err(malformed)?;
    if read != body.len() {
        return Err(WireError::TrailingBytes {
            what,
            extra: body.len() - read,
        });
    }
    Ok((check_content(msg)?, version))
}

/// Encodes one message as JSON with a top-level `"version"` (its protocol's current one).
pub fn encode_json<M: Message>(msg: &M) -> Result<Vec<u8>, WireError> {
    encode_json_version(msg, M::PROTOCOL.current())
}

/// Encodes one message as JSON in `version`'s layout, with `"version": version`.
pub fn encode_json_version<M: Message>(msg: &M, version: u16) -> Result<Vec<u8>, WireError> {
    check_version::<M>(version)?;
    let json = |source| WireError::Json {
        what: M::NAME,
        source,
    };
    let mut value = serde_json::to_value(AsVersion(msg, version)).map_err(json)?;
    if let Some(map) = value.as_object_mut() {
        map.insert("version".into(), version.into());
    }
    serde_json::to_vec(&value).map_err(json)
}

/// Decodes a JSON message with a top-level `"version"` (unknown fields are ignored so that
/// robots may add their own).
pub fn decode_json<M: Message>(bytes: &[u8]) -> Result<M, WireError> {
    decode_json_versioned(bytes).map(|(msg, _)| msg)
}

/// [`decode_json`], also returning the protocol version the message said.
pub fn decode_json_versioned<M: Message>(bytes: &[u8]) -> Result<(M, u16), WireError> {
    let what = M::NAME;
    check_len(what, bytes.len())?;
    let json = |source| WireError::Json { what, source };
    let mut value: serde_json::Value = serde_json::from_slice(bytes).map_err(json)?;
    let version = value
        .as_object_mut()
        .and_then(|m| m.remove("version"))
        .and_then(|v| v.as_u64())
        .ok_or(WireError::JsonVersion { what })?;
    let version = u16::try_from(version).unwrap_or(u16::MAX);
    check_version::<M>(version)?;
    let msg = InVersion(version, PhantomData)
        .deserialize(value)
        .map_err(json)?;
    Ok((check_content(msg)?, version))
}

/// Decodes either form: JSON when the sender said so (Zenoh encoding `application/json`).
pub fn decode_any<M: Message>(bytes: &[u8], is_json: bool) -> Result<M, WireError> {
    decode_any_versioned(bytes, is_json).map(|(msg, _)| msg)
}

/// [`decode_any`], also returning the protocol version read.
pub fn decode_any_versioned<M: Message>(
    bytes: &[u8],
    is_json: bool,
) -> Result<(M, u16), WireError> {
    if is_json {
        decode_json_versioned(bytes)
    } else {
        decode_versioned(bytes)
    }
}

fn check_len(what: &'static str, len: usize) -> Result<(), WireError> {
    if len > MAX_FRAME_BYTES {
        return Err(WireError::TooLarge {
            what,
            len,
            limit: MAX_FRAME_BYTES,
        });
    }
    if len == 0 {
        return Err(WireError::Empty { what });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::msg::*;

    fn task() -> Task {
        Task {
            robot: "r1".into(),
            episode: "4332_0".into(),
            instruction: "Walk past the sofa and stop at the fridge.".into(),
            kind: TaskKind::R2r,
        }
    }

    #[test]
    fn round_trip() {
        let t = task();
        assert_eq!(decode::<Task>(&encode(&t).unwrap()).unwrap(), t);
        assert_eq!(decode_json::<Task>(&encode_json(&t).unwrap()).unwrap(), t);
    }

    #[test]
    fn a_plan_request_with_its_world_round_trips_captioned_or_not() {
        use crate::msg::{PlanOptions, PlanRequest, Trigger, Waypoint, WorldView};
        let wp = |id: &str, scene: Option<&str>| Waypoint {
            id: id.into(),
            position_m: [1.0, -2.0, 0.0],
            step: scene.is_none().then_some(3),
            labels: vec!["sofa".into()],
            edges: vec!["a".into()],
            scene: scene.map(str::to_owned),
        };
        let req = PlanRequest {
            robot: "r1".into(),
            episode: "e".into(),
            request_id: 4,
            step: 3,
            trigger: Trigger::Initial,
            instruction: "Walk into the kitchen.".into(),
            history: vec![],
            perceived: vec![],
            options: PlanOptions::default(),
            world: Some(WorldView {
                visited: vec![wp("a", None)],
                frontier: vec![wp("b", Some("a kitchen with a stove")), wp("c", None)],
                at: Some("a".into()),
                reached: vec![],
            }),
        };
        // bincode is not self-describing: every field is written, a None included.
        assert_eq!(decode::<PlanRequest>(&encode(&req).unwrap()).unwrap(), req);
        assert_eq!(
            decode_json::<PlanRequest>(&encode_json(&req).unwrap()).unwrap(),
            req
        );
    }

    #[test]
    fn rejects_trailing_truncated_version_and_oversize() {
        let mut bytes = encode(&task()).unwrap();
        bytes.push(0);
        assert!(matches!(
            decode::<Task>(&bytes),
            Err(WireError::TrailingBytes { extra: 1, .. })
        ));
        bytes.truncate(bytes.len() - 3);
        assert!(matches!(
            decode::<Task>(&bytes),
            Err(WireError::Malformed { .. })
        ));
        for v in [0, ROBOT_PROTOCOL_VERSION + 1] {
            let mut other = bincode::serde::encode_to_vec(v, config()).unwrap();
            other.extend(bincode::serde::encode_to_vec(task(), config()).unwrap());
            let err = decode::<Task>(&other).unwrap_err();
            assert!(
                matches!(err, WireError::Version { got, protocol: Protocol::Robot, .. } if got == v),
                "{err}"
            );
            assert!(err.to_string().contains(&format!(
                "robot protocol version {v}, this build reads 1 to {ROBOT_PROTOCOL_VERSION}"
            )));
        }
        let huge = vec![0u8; MAX_FRAME_BYTES + 1];
        assert!(matches!(
            decode::<Task>(&huge),
            Err(WireError::TooLarge { .. })
        ));
        assert!(matches!(decode::<Task>(&[]), Err(WireError::Empty { .. })));
    }

    #[test]
    fn a_length_prefix_cannot_force_a_huge_allocation() {
        // the version, then a string length of 2^40 and nothing else.
        let mut bytes = bincode::serde::encode_to_vec(ROBOT_PROTOCOL_VERSION, config()).unwrap();
        bytes.extend(bincode::serde::encode_to_vec(1u64 << 40, config()).unwrap());
        assert!(decode::<Task>(&bytes).is_err());
    }

    #[test]
    fn json_needs_a_version() {
        let err = decode_json::<Task>(br#"{"robot":"r","episode":"e","instruction":"i"}"#);
        assert!(matches!(err, Err(WireError::JsonVersion { .. })));
        let text = format!(
            r#"{{"version":{ROBOT_PROTOCOL_VERSION},"robot":"r","episode":"e","instruction":"i","extra":3}}"#
        );
        let ok = decode_json::<Task>(text.as_bytes()).unwrap();
        assert_eq!(ok.kind, TaskKind::R2r);
    }

    fn reply() -> PlanReply {
        PlanReply {
            request_id: 7,
            replica: "c1".into(),
            result: Err(PlanFailure {
                message: "busy".into(),
                retryable: true,
            }),
        }
    }

    #[test]
    fn the_edge_cloud_protocol_reads_only_its_own_version() {
        let r = reply();
        assert_eq!(decode::<PlanReply>(&encode(&r).unwrap()).unwrap(), r);
        for v in [1, CLOUD_PROTOCOL_VERSION - 1, CLOUD_PROTOCOL_VERSION + 1] {
            let mut other = bincode::serde::encode_to_vec(v, config()).unwrap();
            other.extend(bincode::serde::encode_to_vec(&r, config()).unwrap());
            let err = decode::<PlanReply>(&other).unwrap_err();
            assert!(
                matches!(err, WireError::Version { got, protocol: Protocol::Cloud, .. } if got == v),
                "{err}"
            );
            assert_eq!(
                err.to_string(),
                format!(
                    "PlanReply: edge-cloud protocol version {v}, this build reads {CLOUD_PROTOCOL_VERSION}"
                )
            );
            let mut json: serde_json::Value =
                serde_json::from_slice(&encode_json(&r).unwrap()).unwrap();
            json["version"] = v.into();
            let err = decode_json::<PlanReply>(&serde_json::to_vec(&json).unwrap()).unwrap_err();
            assert!(matches!(err, WireError::Version { .. }), "{err}");
            assert!(
                encode_version(&r, v).is_err(),
                "no frame of another version"
            );
        }
    }

    fn candidates() -> Candidates {
        Candidates {
            robot: "r1".into(),
            step: 3,
            stamp_ns: 9,
            at: "wp-17".into(),
            candidates: vec![Candidate {
                id: "wp-18".into(),
                position_m: [1.8, -0.2, 0.0],
                dist_m: 1.81,
                bearing_rad: -0.11,
                elevation_rad: 0.1,
                view_labels: vec!["stairs".into()],
                free_m: 7.5,
                scene: Some("a hallway with a door and a carpeted floor".into()),
            }],
        }
    }

    #[test]
    fn every_robot_version_reads_back_with_the_later_fields_at_their_defaults() {
        let c = candidates();
        let report = EpisodeReport {
            robot: "r1".into(),
            steps: 4,
            step_us: vec![5, 6],
            input_wait_us: vec![1, 2],
            rejected_detections: 3,
            rejected_candidates: 2,
            stale_replies: 1,
            trace: vec![StepMark {
                step: 1,
                confidence: 0.5,
                requested: true,
            }],
            ..Default::default()
        };
        for v in OLDEST_ROBOT_PROTOCOL_VERSION..=ROBOT_PROTOCOL_VERSION {
            let mut want = c.clone();
            if v < 5 {
                want.candidates[0].free_m = 0.0;
            }
            if v < 6 {
                want.candidates[0].scene = None;
            }
            let (got, read) =
                decode_versioned::<Candidates>(&encode_version(&c, v).unwrap()).unwrap();
            assert_eq!((got, read), (want.clone(), v), "bincode, version {v}");
            let got = decode_json::<Candidates>(&encode_json_version(&c, v).unwrap()).unwrap();
            assert_eq!(got, want, "JSON, version {v}");

            let mut want = report.clone();
            if v < 3 {
                want.trace.clear();
            }
            if v < 2 {
                want.input_wait_us.clear();
                want.rejected_candidates = 0;
                want.stale_replies = 0;
            }
            let got = decode::<EpisodeReport>(&encode_version(&report, v).unwrap()).unwrap();
            assert_eq!(got, want, "bincode, version {v}");
            let t = task();
            assert_eq!(decode::<Task>(&encode_version(&t, v).unwrap()).unwrap(), t);
        }
        // An older frame is smaller: the later fields are not in it.
        assert!(encode_version(&c, 4).unwrap().len() < encode_version(&c, 5).unwrap().len());
    }

    #[test]
    fn an_older_json_message_ignores_a_field_only_a_later_version_defines() {
        let text = |v: u16| {
            format!(
                r#"{{"version":{v},"robot":"r","step":1,"stamp_ns":2,"at":"a","candidates":[
                {{"id":"b","position_m":[1,0,0],"dist_m":1,"bearing_rad":0,"free_m":3}}]}}"#
            )
        };
        let old = decode_json::<Candidates>(text(4).as_bytes()).unwrap();
        assert_eq!(old.candidates[0].free_m, 0.0, "version 4 had no free space");
        let new = decode_json::<Candidates>(text(5).as_bytes()).unwrap();
        assert_eq!(new.candidates[0].free_m, 3.0);
    }

    #[test]
    fn an_over_long_scene_text_is_refused_naming_it() {
        let det = Detections {
            robot: "r1".into(),
            scene: Some("a kitchen ".repeat(100_000)),
            ..Default::default()
        };
        for (err, json) in [
            (
                decode::<Detections>(&encode(&det).unwrap()).unwrap_err(),
                false,
            ),
            (
                decode_json::<Detections>(&encode_json(&det).unwrap()).unwrap_err(),
                true,
            ),
        ] {
            assert!(err.is_invalid_content(), "{err}");
            assert_eq!(
                err.to_string(),
                format!(
                    "Detections refused: scene has 1000000 bytes, over the limit of {MAX_SCENE_BYTES} bytes"
                ),
                "json {json}"
            );
        }
        let mut c = candidates();
        c.candidates.push(Candidate {
            id: "wp-19".into(),
            scene: Some("x".repeat(MAX_SCENE_BYTES + 1)),
            ..Default::default()
        });
        let err = decode::<Candidates>(&encode(&c).unwrap()).unwrap_err();
        assert!(
            matches!(&err, WireError::TextTooLong { source, .. } if source.field == "candidates[1].scene"),
            "{err}"
        );
        // At the limit, it is read.
        c.candidates[1].scene = Some("x".repeat(MAX_SCENE_BYTES));
        assert_eq!(decode::<Candidates>(&encode(&c).unwrap()).unwrap(), c);
        // Garbage is not invalid content.
        assert!(!decode::<Candidates>(&[1, 2, 3])
            .unwrap_err()
            .is_invalid_content());
    }
}
