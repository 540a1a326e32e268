//! The only place that touches the codec.
//!
//! A frame is the protocol version (bincode varint `u16`) followed by the message (bincode 2,
//! standard config, serde). [`decode`] rejects, with a typed [`WireError`]: frames over
//! [`MAX_FRAME_BYTES`] (before any allocation), another protocol version, truncated or
//! malformed bodies, and trailing bytes. The codec's own allocation limit is the same
//! number, so a length prefix inside a small frame cannot make it allocate more.
//!
//! Robots that do not speak bincode may send JSON instead ([`decode_json`]): the message's
//! fields plus `"version": 5` (the protocol version) at the top level.

use crate::msg::{Message, PROTOCOL_VERSION};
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
    #[error("{what}: protocol version {got}, this build speaks {expected}")]
    Version {
        what: &'static str,
        got: u16,
        expected: u16,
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
    #[error("encoding failed: {0}")]
    Encode(#[from] bincode::error::EncodeError),
}

/// Encodes one message into a versioned frame.
pub fn encode<M: Message>(msg: &M) -> Result<Vec<u8>, WireError> {
    let mut out = bincode::serde::encode_to_vec(PROTOCOL_VERSION, config())?;
    let body = bincode::serde::encode_to_vec(msg, config())?;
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
    let what = M::NAME;
    check_len(what, bytes.len())?;
    let malformed = |source| WireError::Malformed { what, source };
    let (version, used): (u16, usize) =
        bincode::serde::decode_from_slice(bytes, config()).map_err(malformed)?;
    if version != PROTOCOL_VERSION {
        return Err(WireError::Version {
            what,
            got: version,
            expected: PROTOCOL_VERSION,
        });
    }
    let body = &bytes[used..];
    let (msg, read): (M, usize) =
        bincode::serde::decode_from_slice(body, config()).map_err(malformed)?;
    if read != body.len() {
        return Err(WireError::TrailingBytes {
            what,
            extra: body.len() - read,
        });
    }
    Ok(msg)
}

/// Encodes one message as JSON with a top-level `"version"`.
pub fn encode_json<M: Message>(msg: &M) -> Result<Vec<u8>, WireError> {
    let json = |source| WireError::Json {
        what: M::NAME,
        source,
    };
    let mut value = serde_json::to_value(msg).map_err(json)?;
    if let Some(map) = value.as_object_mut() {
        map.insert("version".into(), PROTOCOL_VERSION.into());
    }
    serde_json::to_vec(&value).map_err(json)
}

/// Decodes a JSON message with a top-level `"version"` (unknown fields are ignored so that
/// robots may add their own).
pub fn decode_json<M: Message>(bytes: &[u8]) -> Result<M, WireError> {
    let what = M::NAME;
    check_len(what, bytes.len())?;
    let json = |source| WireError::Json { what, source };
    let mut value: serde_json::Value = serde_json::from_slice(bytes).map_err(json)?;
    let version = value
        .as_object_mut()
        .and_then(|m| m.remove("version"))
        .and_then(|v| v.as_u64())
        .ok_or(WireError::JsonVersion { what })?;
    if version != u64::from(PROTOCOL_VERSION) {
        return Err(WireError::Version {
            what,
            got: u16::try_from(version).unwrap_or(u16::MAX),
            expected: PROTOCOL_VERSION,
        });
    }
    serde_json::from_value(value).map_err(json)
}

/// Decodes either form: JSON when the sender said so (Zenoh encoding `application/json`).
pub fn decode_any<M: Message>(bytes: &[u8], is_json: bool) -> Result<M, WireError> {
    if is_json {
        decode_json(bytes)
    } else {
        decode(bytes)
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
        let mut other = bincode::serde::encode_to_vec(PROTOCOL_VERSION + 1, config()).unwrap();
        other.extend(bincode::serde::encode_to_vec(task(), config()).unwrap());
        assert!(matches!(
            decode::<Task>(&other),
            Err(WireError::Version { got, .. }) if got == PROTOCOL_VERSION + 1
        ));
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
        let mut bytes = bincode::serde::encode_to_vec(PROTOCOL_VERSION, config()).unwrap();
        bytes.extend(bincode::serde::encode_to_vec(1u64 << 40, config()).unwrap());
        assert!(decode::<Task>(&bytes).is_err());
    }

    #[test]
    fn json_needs_a_version() {
        let err = decode_json::<Task>(br#"{"robot":"r","episode":"e","instruction":"i"}"#);
        assert!(matches!(err, Err(WireError::JsonVersion { .. })));
        let text = format!(
            r#"{{"version":{PROTOCOL_VERSION},"robot":"r","episode":"e","instruction":"i","extra":3}}"#
        );
        let ok = decode_json::<Task>(text.as_bytes()).unwrap();
        assert_eq!(ok.kind, TaskKind::R2r);
    }
}
