//! The ROS 2 messages the edge speaks, their CDR codecs and their type descriptions.
//!
//! | type | use |
//! |---|---|
//! | `vision_msgs/msg/Detection3DArray` | detections in (vision_msgs 4.x, Humble and later) |
//! | `geometry_msgs/msg/PoseArray` | navigable waypoints in |
//! | `std_msgs/msg/String` | task in, status out |
//! | `geometry_msgs/msg/PoseStamped` | goals out (`goal_pose`) |
//! | `diagnostic_msgs/msg/DiagnosticArray` | health out (`/diagnostics`) |
//!
//! [`type_hash`] computes the RIHS01 hash of REP-2011 from the descriptions in
//! [`TYPES`]: SHA-256 over the JSON of the type and of every type it references, in the
//! layout `rosidl_generator_type_description` writes (Python's `json.dumps` separators,
//! referenced types sorted by name, field types as ROS `type_id` codes).

use crate::cdr::{CdrError, Reader, Writer};
use sha2::{Digest, Sha256};

// ---------------------------------------------------------------------------------------
// type descriptions

/// A field type, as REP-2011 encodes it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Ty {
    /// A primitive, by its `type_id` (`int32` 6, `uint32` 7, `float64` 11, `string` 17).
    Base(u8),
    /// A nested message type, by full name (`geometry_msgs/msg/Pose`).
    Nested(&'static str),
    /// A fixed-size array.
    Array(&'static Ty, u64),
    /// An unbounded sequence.
    Seq(&'static Ty),
    /// A sequence of at most this many elements.
    BoundedSeq(&'static Ty, u64),
}

const INT8: Ty = Ty::Base(2);
const UINT8: Ty = Ty::Base(3);
const INT64: Ty = Ty::Base(8);
const BYTE: Ty = Ty::Base(16);
const INT32: Ty = Ty::Base(6);
const UINT32: Ty = Ty::Base(7);
const FLOAT64: Ty = Ty::Base(11);
const STRING: Ty = Ty::Base(17);

/// One message type: full name and fields in order.
pub type TypeDesc = (&'static str, &'static [(&'static str, Ty)]);

/// Every type the edge uses, with the types they reference.
pub const TYPES: &[TypeDesc] = &[
    (
        "builtin_interfaces/msg/Time",
        &[("sec", INT32), ("nanosec", UINT32)],
    ),
    (
        "std_msgs/msg/Header",
        &[
            ("stamp", Ty::Nested("builtin_interfaces/msg/Time")),
            ("frame_id", STRING),
        ],
    ),
    ("std_msgs/msg/String", &[("data", STRING)]),
    (
        "diagnostic_msgs/msg/KeyValue",
        &[("key", STRING), ("value", STRING)],
    ),
    (
        "diagnostic_msgs/msg/DiagnosticStatus",
        &[
            ("level", BYTE),
            ("name", STRING),
            ("message", STRING),
            ("hardware_id", STRING),
            (
                "values",
                Ty::Seq(&Ty::Nested("diagnostic_msgs/msg/KeyValue")),
            ),
        ],
    ),
    (
        "diagnostic_msgs/msg/DiagnosticArray",
        &[
            ("header", Ty::Nested("std_msgs/msg/Header")),
            (
                "status",
                Ty::Seq(&Ty::Nested("diagnostic_msgs/msg/DiagnosticStatus")),
            ),
        ],
    ),
    (
        "geometry_msgs/msg/Point",
        &[("x", FLOAT64), ("y", FLOAT64), ("z", FLOAT64)],
    ),
    (
        "geometry_msgs/msg/Vector3",
        &[("x", FLOAT64), ("y", FLOAT64), ("z", FLOAT64)],
    ),
    (
        "geometry_msgs/msg/Quaternion",
        &[
            ("x", FLOAT64),
            ("y", FLOAT64),
            ("z", FLOAT64),
            ("w", FLOAT64),
        ],
    ),
    (
        "geometry_msgs/msg/Pose",
        &[
            ("position", Ty::Nested("geometry_msgs/msg/Point")),
            ("orientation", Ty::Nested("geometry_msgs/msg/Quaternion")),
        ],
    ),
    (
        "geometry_msgs/msg/PoseStamped",
        &[
            ("header", Ty::Nested("std_msgs/msg/Header")),
            ("pose", Ty::Nested("geometry_msgs/msg/Pose")),
        ],
    ),
    (
        "geometry_msgs/msg/PoseArray",
        &[
            ("header", Ty::Nested("std_msgs/msg/Header")),
            ("poses", Ty::Seq(&Ty::Nested("geometry_msgs/msg/Pose"))),
        ],
    ),
    (
        "geometry_msgs/msg/PoseWithCovariance",
        &[
            ("pose", Ty::Nested("geometry_msgs/msg/Pose")),
            ("covariance", Ty::Array(&FLOAT64, 36)),
        ],
    ),
    (
        "vision_msgs/msg/ObjectHypothesis",
        &[("class_id", STRING), ("score", FLOAT64)],
    ),
    (
        "vision_msgs/msg/ObjectHypothesisWithPose",
        &[
            ("hypothesis", Ty::Nested("vision_msgs/msg/ObjectHypothesis")),
            ("pose", Ty::Nested("geometry_msgs/msg/PoseWithCovariance")),
        ],
    ),
    (
        "vision_msgs/msg/BoundingBox3D",
        &[
            ("center", Ty::Nested("geometry_msgs/msg/Pose")),
            ("size", Ty::Nested("geometry_msgs/msg/Vector3")),
        ],
    ),
    (
        "vision_msgs/msg/Detection3D",
        &[
            ("header", Ty::Nested("std_msgs/msg/Header")),
            (
                "results",
                Ty::Seq(&Ty::Nested("vision_msgs/msg/ObjectHypothesisWithPose")),
            ),
            ("bbox", Ty::Nested("vision_msgs/msg/BoundingBox3D")),
            ("id", STRING),
        ],
    ),
    (
        "vision_msgs/msg/Detection3DArray",
        &[
            ("header", Ty::Nested("std_msgs/msg/Header")),
            (
                "detections",
                Ty::Seq(&Ty::Nested("vision_msgs/msg/Detection3D")),
            ),
        ],
    ),
    (
        "geometry_msgs/msg/Twist",
        &[
            ("linear", Ty::Nested("geometry_msgs/msg/Vector3")),
            ("angular", Ty::Nested("geometry_msgs/msg/Vector3")),
        ],
    ),
    (
        "geometry_msgs/msg/TwistWithCovariance",
        &[
            ("twist", Ty::Nested("geometry_msgs/msg/Twist")),
            ("covariance", Ty::Array(&FLOAT64, 36)),
        ],
    ),
    (
        "nav_msgs/msg/Odometry",
        &[
            ("header", Ty::Nested("std_msgs/msg/Header")),
            ("child_frame_id", STRING),
            ("pose", Ty::Nested("geometry_msgs/msg/PoseWithCovariance")),
            ("twist", Ty::Nested("geometry_msgs/msg/TwistWithCovariance")),
        ],
    ),
    (
        "geometry_msgs/msg/Transform",
        &[
            ("translation", Ty::Nested("geometry_msgs/msg/Vector3")),
            ("rotation", Ty::Nested("geometry_msgs/msg/Quaternion")),
        ],
    ),
    (
        "geometry_msgs/msg/TransformStamped",
        &[
            ("header", Ty::Nested("std_msgs/msg/Header")),
            ("child_frame_id", STRING),
            ("transform", Ty::Nested("geometry_msgs/msg/Transform")),
        ],
    ),
    (
        "tf2_msgs/msg/TFMessage",
        &[(
            "transforms",
            Ty::Seq(&Ty::Nested("geometry_msgs/msg/TransformStamped")),
        )],
    ),
    (
        "unique_identifier_msgs/msg/UUID",
        &[("uuid", Ty::Array(&UINT8, 16))],
    ),
    (
        "action_msgs/msg/GoalInfo",
        &[
            ("goal_id", Ty::Nested("unique_identifier_msgs/msg/UUID")),
            ("stamp", Ty::Nested("builtin_interfaces/msg/Time")),
        ],
    ),
    (
        "action_msgs/msg/GoalStatus",
        &[
            ("goal_info", Ty::Nested("action_msgs/msg/GoalInfo")),
            ("status", INT8),
        ],
    ),
    (
        "action_msgs/msg/GoalStatusArray",
        &[(
            "status_list",
            Ty::Seq(&Ty::Nested("action_msgs/msg/GoalStatus")),
        )],
    ),
    (
        "service_msgs/msg/ServiceEventInfo",
        &[
            ("event_type", UINT8),
            ("stamp", Ty::Nested("builtin_interfaces/msg/Time")),
            // `char` in a .msg file is ROS 2's alias of uint8.
            ("client_gid", Ty::Array(&UINT8, 16)),
            ("sequence_number", INT64),
        ],
    ),
    (
        "action_msgs/srv/CancelGoal_Request",
        &[("goal_info", Ty::Nested("action_msgs/msg/GoalInfo"))],
    ),
    (
        "action_msgs/srv/CancelGoal_Response",
        &[
            ("return_code", INT8),
            (
                "goals_canceling",
                Ty::Seq(&Ty::Nested("action_msgs/msg/GoalInfo")),
            ),
        ],
    ),
    (
        "action_msgs/srv/CancelGoal_Event",
        &[
            ("info", Ty::Nested("service_msgs/msg/ServiceEventInfo")),
            (
                "request",
                Ty::BoundedSeq(&Ty::Nested("action_msgs/srv/CancelGoal_Request"), 1),
            ),
            (
                "response",
                Ty::BoundedSeq(&Ty::Nested("action_msgs/srv/CancelGoal_Response"), 1),
            ),
        ],
    ),
    // A service is described as a type of three fields: its request, its response and
    // its event message (REP-2011); its hash is the one in the service's keys.
    (
        "action_msgs/srv/CancelGoal",
        &[
            (
                "request_message",
                Ty::Nested("action_msgs/srv/CancelGoal_Request"),
            ),
            (
                "response_message",
                Ty::Nested("action_msgs/srv/CancelGoal_Response"),
            ),
            (
                "event_message",
                Ty::Nested("action_msgs/srv/CancelGoal_Event"),
            ),
        ],
    ),
];

fn fields_of(name: &str) -> Option<&'static [(&'static str, Ty)]> {
    TYPES.iter().find(|(n, _)| *n == name).map(|(_, f)| *f)
}

/// `type_id`, capacity and nested type name of a field type (REP-2011: arrays add 48,
/// bounded sequences 96, unbounded sequences 144 to the element's id; a nested type is 1).
fn type_fields(ty: Ty) -> (u32, u64, &'static str) {
    let (inc, cap, elem) = match ty {
        Ty::Array(e, n) => (48, n, *e),
        Ty::Seq(e) => (144, 0, *e),
        Ty::BoundedSeq(e, n) => (96, n, *e),
        other => (0, 0, other),
    };
    match elem {
        Ty::Base(id) => (inc + u32::from(id), cap, ""),
        Ty::Nested(n) => (inc + 1, cap, n),
        // Nested arrays do not exist in ROS IDL; describe them as their element.
        Ty::Array(..) | Ty::Seq(..) | Ty::BoundedSeq(..) => (inc + 1, cap, ""),
    }
}

fn json_str(s: &str) -> String {
    serde_json::to_string(s).unwrap_or_else(|_| format!("\"{s}\""))
}

fn describe(name: &str, fields: &[(&str, Ty)]) -> String {
    let fields: Vec<String> = fields
        .iter()
        .map(|(f, ty)| {
            let (id, cap, nested) = type_fields(*ty);
            format!(
                "{{\"name\": {}, \"type\": {{\"type_id\": {id}, \"capacity\": {cap}, \
                 \"string_capacity\": 0, \"nested_type_name\": {}}}}}",
                json_str(f),
                json_str(nested)
            )
        })
        .collect();
    format!(
        "{{\"type_name\": {}, \"fields\": [{}]}}",
        json_str(name),
        fields.join(", ")
    )
}

fn collect_refs(name: &str, out: &mut std::collections::BTreeSet<&'static str>) -> bool {
    let Some(fields) = fields_of(name) else {
        return false;
    };
    for (_, ty) in fields {
        let (_, _, nested) = type_fields(*ty);
        if !nested.is_empty() && out.insert(nested) && !collect_refs(nested, out) {
            return false;
        }
    }
    true
}

/// The canonical JSON REP-2011 hashes for `name`, or `None` for a type not in [`TYPES`].
pub fn type_description_json(name: &str) -> Option<String> {
    let fields = fields_of(name)?;
    let mut refs = std::collections::BTreeSet::new();
    if !collect_refs(name, &mut refs) {
        return None;
    }
    refs.remove(name);
    let mut referenced = Vec::new();
    for r in refs {
        referenced.push(describe(r, fields_of(r)?));
    }
    Some(format!(
        "{{\"type_description\": {}, \"referenced_type_descriptions\": [{}]}}",
        describe(name, fields),
        referenced.join(", ")
    ))
}

/// The RIHS01 type hash of `name` (`RIHS01_` and 64 hex digits).
pub fn type_hash(name: &str) -> Option<String> {
    let json = type_description_json(name)?;
    let digest = Sha256::digest(json.as_bytes());
    let hex: String = digest.iter().map(|b| format!("{b:02x}")).collect();
    Some(format!("RIHS01_{hex}"))
}

/// The DDS name of a type, as rmw_zenoh puts it in keys:
/// `std_msgs/msg/String` -> `std_msgs::msg::dds_::String_`.
pub fn dds_type_name(name: &str) -> String {
    match name.rsplit_once('/') {
        Some((pkg_kind, ty)) => format!("{}::dds_::{ty}_", pkg_kind.replace('/', "::")),
        None => name.to_owned(),
    }
}

// ---------------------------------------------------------------------------------------
// messages

/// A ROS 2 message with a CDR codec.
pub trait RosMessage: Sized {
    /// Full type name, `package/msg/Type`.
    const TYPE: &'static str;
    fn write(&self, w: &mut Writer);
    fn read(r: &mut Reader<'_>) -> Result<Self, CdrError>;

    /// The CDR bytes, encapsulation header first.
    fn to_cdr(&self) -> Vec<u8> {
        let mut w = Writer::new();
        self.write(&mut w);
        w.into_bytes()
    }

    /// Decodes a whole message; trailing bytes beyond alignment padding are an error.
    fn from_cdr(bytes: &[u8]) -> Result<Self, CdrError> {
        let mut r = Reader::new(bytes)?;
        let m = Self::read(&mut r)?;
        r.finish()?;
        Ok(m)
    }
}

/// `builtin_interfaces/msg/Time`.
#[derive(
    Debug,
    Clone,
    Copy,
    PartialEq,
    Eq,
    Default,
    PartialOrd,
    Ord,
    Hash,
    serde::Serialize,
    serde::Deserialize,
)]
pub struct Time {
    pub sec: i32,
    pub nanosec: u32,
}

impl Time {
    /// Nanoseconds since the Unix epoch; `None` before the epoch or with `nanosec` past a
    /// second (not a valid ROS time).
    pub fn to_ns(self) -> Option<u64> {
        if self.sec < 0 || self.nanosec >= 1_000_000_000 {
            return None;
        }
        Some(self.sec as u64 * 1_000_000_000 + u64::from(self.nanosec))
    }

    /// The time of `ns` nanoseconds since the Unix epoch (saturating in 2038).
    pub fn from_ns(ns: u64) -> Time {
        let sec = (ns / 1_000_000_000).min(i32::MAX as u64) as i32;
        Time {
            sec,
            nanosec: (ns % 1_000_000_000) as u32,
        }
    }

    fn write(&self, w: &mut Writer) {
        w.i32(self.sec);
        w.u32(self.nanosec);
    }

    fn read(r: &mut Reader<'_>) -> Result<Self, CdrError> {
        Ok(Time {
            sec: r.i32("header.stamp.sec")?,
            nanosec: r.u32("header.stamp.nanosec")?,
        })
    }
}

/// `std_msgs/msg/Header`.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Header {
    pub stamp: Time,
    pub frame_id: String,
}

impl Header {
    fn write(&self, w: &mut Writer) {
        self.stamp.write(w);
        w.string(&self.frame_id);
    }

    fn read(r: &mut Reader<'_>) -> Result<Self, CdrError> {
        Ok(Header {
            stamp: Time::read(r)?,
            frame_id: r.string("header.frame_id")?,
        })
    }
}

/// `geometry_msgs/msg/Pose`: position (metres) and orientation (quaternion x, y, z, w).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    pub position: [f64; 3],
    pub orientation: [f64; 4],
}

impl Default for Pose {
    fn default() -> Self {
        Pose::IDENTITY
    }
}

impl Pose {
    pub const IDENTITY: Pose = Pose {
        position: [0.0; 3],
        orientation: [0.0, 0.0, 0.0, 1.0],
    };

    /// A pose at `position` turned `yaw_rad` about z (left positive).
    pub fn from_yaw(position: [f64; 3], yaw_rad: f64) -> Pose {
        let (s, c) = (yaw_rad / 2.0).sin_cos();
        Pose {
            position,
            orientation: [0.0, 0.0, s, c],
        }
    }

    /// The heading about z of the orientation, radians, left positive.
    pub fn yaw_rad(&self) -> f64 {
        let [x, y, z, w] = self.orientation;
        (2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z))
    }

    fn write(&self, w: &mut Writer) {
        for v in self.position.iter().chain(&self.orientation) {
            w.f64(*v);
        }
    }

    fn read(r: &mut Reader<'_>) -> Result<Self, CdrError> {
        let mut p = [0.0; 3];
        for v in &mut p {
            *v = r.f64("pose.position")?;
        }
        let mut q = [0.0; 4];
        for v in &mut q {
            *v = r.f64("pose.orientation")?;
        }
        Ok(Pose {
            position: p,
            orientation: q,
        })
    }
}

/// Bytes of a pose on the wire (seven `float64`).
const POSE_BYTES: usize = 56;

/// `geometry_msgs/msg/PoseStamped`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct PoseStamped {
    pub header: Header,
    pub pose: Pose,
}

impl RosMessage for PoseStamped {
    const TYPE: &'static str = "geometry_msgs/msg/PoseStamped";
    fn write(&self, w: &mut Writer) {
        self.header.write(w);
        self.pose.write(w);
    }
    fn read(r: &mut Reader<'_>) -> Result<Self, CdrError> {
        Ok(PoseStamped {
            header: Header::read(r)?,
            pose: Pose::read(r)?,
        })
    }
}

/// `geometry_msgs/msg/PoseArray`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct PoseArray {
    pub header: Header,
    pub poses: Vec<Pose>,
}

impl RosMessage for PoseArray {
    const TYPE: &'static str = "geometry_msgs/msg/PoseArray";
    fn write(&self, w: &mut Writer) {
        self.header.write(w);
        w.seq_len(self.poses.len());
        for p in &self.poses {
            p.write(w);
        }
    }
    fn read(r: &mut Reader<'_>) -> Result<Self, CdrError> {
        let header = Header::read(r)?;
        let n = r.seq_len("poses", POSE_BYTES)?;
        let mut poses = Vec::with_capacity(n);
        for _ in 0..n {
            poses.push(Pose::read(r)?);
        }
        Ok(PoseArray { header, poses })
    }
}

/// `std_msgs/msg/String`.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct StringMsg {
    pub data: String,
}

impl RosMessage for StringMsg {
    const TYPE: &'static str = "std_msgs/msg/String";
    fn write(&self, w: &mut Writer) {
        w.string(&self.data);
    }
    fn read(r: &mut Reader<'_>) -> Result<Self, CdrError> {
        Ok(StringMsg {
            data: r.string("data")?,
        })
    }
}

/// `diagnostic_msgs/msg/DiagnosticStatus` levels.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
#[repr(u8)]
pub enum Level {
    Ok = 0,
    Warn = 1,
    Error = 2,
    Stale = 3,
}

/// `diagnostic_msgs/msg/DiagnosticStatus` (its `values` as key-value pairs).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DiagnosticStatus {
    /// 0 OK, 1 WARN, 2 ERROR, 3 STALE ([`Level`]).
    pub level: u8,
    pub name: String,
    pub message: String,
    pub hardware_id: String,
    pub values: Vec<(String, String)>,
}

/// `diagnostic_msgs/msg/DiagnosticArray`.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct DiagnosticArray {
    pub header: Header,
    pub status: Vec<DiagnosticStatus>,
}

impl RosMessage for DiagnosticArray {
    const TYPE: &'static str = "diagnostic_msgs/msg/DiagnosticArray";
    fn write(&self, w: &mut Writer) {
        self.header.write(w);
        w.seq_len(self.status.len());
        for s in &self.status {
            w.u8(s.level);
            for text in [&s.name, &s.message, &s.hardware_id] {
                w.string(text);
            }
            w.seq_len(s.values.len());
            for (k, v) in &s.values {
                w.string(k);
                w.string(v);
            }
        }
    }
    fn read(r: &mut Reader<'_>) -> Result<Self, CdrError> {
        let header = Header::read(r)?;
        // A status is at least a level and three empty strings (1 + 3 + 3 * 5 bytes).
        let n = r.seq_len("status", 19)?;
        let mut status = Vec::with_capacity(n);
        for _ in 0..n {
            let level = r.u8("level")?;
            let name = r.string("name")?;
            let message = r.string("message")?;
            let hardware_id = r.string("hardware_id")?;
            let m = r.seq_len("values", 10)?;
            let mut values = Vec::with_capacity(m);
            for _ in 0..m {
                values.push((r.string("key")?, r.string("value")?));
            }
            status.push(DiagnosticStatus {
                level,
                name,
                message,
                hardware_id,
                values,
            });
        }
        Ok(DiagnosticArray { header, status })
    }
}

/// `vision_msgs/msg/ObjectHypothesisWithPose`, flattened.
#[derive(Debug, Clone, PartialEq)]
pub struct Hypothesis {
    pub class_id: String,
    pub score: f64,
    pub pose: Pose,
    /// Row-major 6x6 covariance of the pose.
    pub covariance: [f64; 36],
}

/// `vision_msgs/msg/Detection3D`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Detection3D {
    pub header: Header,
    pub results: Vec<Hypothesis>,
    /// `bbox.center` and `bbox.size`.
    pub bbox_center: Pose,
    pub bbox_size: [f64; 3],
    /// Tracking id (may be empty).
    pub id: String,
}

/// `vision_msgs/msg/Detection3DArray`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Detection3DArray {
    pub header: Header,
    pub detections: Vec<Detection3D>,
}

/// Fewest bytes a hypothesis takes (empty class id, score, pose, covariance).
const HYPOTHESIS_BYTES: usize = 5 + 8 + POSE_BYTES + 36 * 8;
/// Fewest bytes a detection takes (empty header and id, no results, a box).
const DETECTION_BYTES: usize = 8 + 5 + 4 + POSE_BYTES + 24 + 5;

impl RosMessage for Detection3DArray {
    const TYPE: &'static str = "vision_msgs/msg/Detection3DArray";
    fn write(&self, w: &mut Writer) {
        self.header.write(w);
        w.seq_len(self.detections.len());
        for d in &self.detections {
            d.header.write(w);
            w.seq_len(d.results.len());
            for h in &d.results {
                w.string(&h.class_id);
                w.f64(h.score);
                h.pose.write(w);
                for c in &h.covariance {
                    w.f64(*c);
                }
            }
            d.bbox_center.write(w);
            for s in &d.bbox_size {
                w.f64(*s);
            }
            w.string(&d.id);
        }
    }
    fn read(r: &mut Reader<'_>) -> Result<Self, CdrError> {
        let header = Header::read(r)?;
        let n = r.seq_len("detections", DETECTION_BYTES)?;
        let mut detections = Vec::with_capacity(n);
        for _ in 0..n {
            let header = Header::read(r)?;
            let m = r.seq_len("results", HYPOTHESIS_BYTES)?;
            let mut results = Vec::with_capacity(m);
            for _ in 0..m {
                let class_id = r.string("results.hypothesis.class_id")?;
                let score = r.f64("results.hypothesis.score")?;
                let pose = Pose::read(r)?;
                let mut covariance = [0.0; 36];
                for c in &mut covariance {
                    *c = r.f64("results.pose.covariance")?;
                }
                results.push(Hypothesis {
                    class_id,
                    score,
                    pose,
                    covariance,
                });
            }
            let bbox_center = Pose::read(r)?;
            let mut bbox_size = [0.0; 3];
            for s in &mut bbox_size {
                *s = r.f64("bbox.size")?;
            }
            let id = r.string("id")?;
            detections.push(Detection3D {
                header,
                results,
                bbox_center,
                bbox_size,
                id,
            });
        }
        Ok(Detection3DArray { header, detections })
    }
}

/// `nav_msgs/msg/Odometry`: the pose part is read and written in full, the twist as
/// linear and angular velocity (their covariances are written as zeros and skipped on
/// read).
#[derive(Debug, Clone, PartialEq)]
pub struct OdometryMsg {
    /// `header.frame_id` is the odometry frame (REP-105 `odom`).
    pub header: Header,
    /// The robot's base frame (`base_link`).
    pub child_frame_id: String,
    pub pose: Pose,
    /// Row-major 6x6 covariance of the pose.
    pub pose_covariance: [f64; 36],
    pub linear: [f64; 3],
    pub angular: [f64; 3],
}

impl Default for OdometryMsg {
    fn default() -> Self {
        OdometryMsg {
            header: Header::default(),
            child_frame_id: String::new(),
            pose: Pose::IDENTITY,
            pose_covariance: [0.0; 36],
            linear: [0.0; 3],
            angular: [0.0; 3],
        }
    }
}

impl RosMessage for OdometryMsg {
    const TYPE: &'static str = "nav_msgs/msg/Odometry";
    fn write(&self, w: &mut Writer) {
        self.header.write(w);
        w.string(&self.child_frame_id);
        self.pose.write(w);
        for c in self
            .pose_covariance
            .iter()
            .chain(&self.linear)
            .chain(&self.angular)
        {
            w.f64(*c);
        }
        for _ in 0..36 {
            w.f64(0.0);
        }
    }
    fn read(r: &mut Reader<'_>) -> Result<Self, CdrError> {
        let header = Header::read(r)?;
        let child_frame_id = r.string("child_frame_id")?;
        let pose = Pose::read(r)?;
        let mut pose_covariance = [0.0; 36];
        for c in &mut pose_covariance {
            *c = r.f64("pose.covariance")?;
        }
        let mut linear = [0.0; 3];
        for v in &mut linear {
            *v = r.f64("twist.twist.linear")?;
        }
        let mut angular = [0.0; 3];
        for v in &mut angular {
            *v = r.f64("twist.twist.angular")?;
        }
        for _ in 0..36 {
            r.f64("twist.covariance")?;
        }
        Ok(OdometryMsg {
            header,
            child_frame_id,
            pose,
            pose_covariance,
            linear,
            angular,
        })
    }
}

/// `geometry_msgs/msg/TransformStamped`: `child_frame_id`'s pose in `header.frame_id`
/// (translation and rotation, as a [`Pose`]).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct TransformStamped {
    pub header: Header,
    pub child_frame_id: String,
    pub transform: Pose,
}

/// `tf2_msgs/msg/TFMessage` (`/tf`).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct TfMessage {
    pub transforms: Vec<TransformStamped>,
}

impl RosMessage for TfMessage {
    const TYPE: &'static str = "tf2_msgs/msg/TFMessage";
    fn write(&self, w: &mut Writer) {
        w.seq_len(self.transforms.len());
        for t in &self.transforms {
            t.header.write(w);
            w.string(&t.child_frame_id);
            t.transform.write(w);
        }
    }
    fn read(r: &mut Reader<'_>) -> Result<Self, CdrError> {
        // A transform is at least a stamp, two empty strings and seven float64.
        let n = r.seq_len("transforms", 8 + 5 + 5 + POSE_BYTES)?;
        let mut transforms = Vec::with_capacity(n);
        for _ in 0..n {
            transforms.push(TransformStamped {
                header: Header::read(r)?,
                child_frame_id: r.string("child_frame_id")?,
                transform: Pose::read(r)?,
            });
        }
        Ok(TfMessage { transforms })
    }
}

/// `action_msgs/msg/GoalInfo`: a goal's UUID and when the server accepted it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Hash)]
pub struct GoalInfo {
    pub goal_id: [u8; 16],
    pub stamp: Time,
}

impl GoalInfo {
    fn write(&self, w: &mut Writer) {
        for b in self.goal_id {
            w.u8(b);
        }
        self.stamp.write(w);
    }
    fn read(r: &mut Reader<'_>) -> Result<Self, CdrError> {
        let mut goal_id = [0u8; 16];
        for b in &mut goal_id {
            *b = r.u8("goal_info.goal_id")?;
        }
        Ok(GoalInfo {
            goal_id,
            stamp: Time::read(r)?,
        })
    }
}

/// Bytes of a goal info on the wire (a UUID and a time).
const GOAL_INFO_BYTES: usize = 16 + 8;

/// `action_msgs/msg/GoalStatus` codes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(i8)]
pub enum GoalState {
    Unknown = 0,
    Accepted = 1,
    Executing = 2,
    Canceling = 3,
    Succeeded = 4,
    Canceled = 5,
    Aborted = 6,
}

impl GoalState {
    /// The state of a status code; an unknown code is [`GoalState::Unknown`].
    pub fn of(code: i8) -> GoalState {
        match code {
            1 => GoalState::Accepted,
            2 => GoalState::Executing,
            3 => GoalState::Canceling,
            4 => GoalState::Succeeded,
            5 => GoalState::Canceled,
            6 => GoalState::Aborted,
            _ => GoalState::Unknown,
        }
    }
}

/// `action_msgs/msg/GoalStatus`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct GoalStatus {
    pub goal_info: GoalInfo,
    /// A [`GoalState`] code.
    pub status: i8,
}

/// `action_msgs/msg/GoalStatusArray`: an action server's goals (`<action>/_action/status`).
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct GoalStatusArray {
    pub status_list: Vec<GoalStatus>,
}

impl RosMessage for GoalStatusArray {
    const TYPE: &'static str = "action_msgs/msg/GoalStatusArray";
    fn write(&self, w: &mut Writer) {
        w.seq_len(self.status_list.len());
        for s in &self.status_list {
            s.goal_info.write(w);
            w.u8(s.status as u8);
        }
    }
    fn read(r: &mut Reader<'_>) -> Result<Self, CdrError> {
        let n = r.seq_len("status_list", GOAL_INFO_BYTES + 1)?;
        let mut status_list = Vec::with_capacity(n);
        for _ in 0..n {
            let goal_info = GoalInfo::read(r)?;
            let status = r.u8("status_list.status")? as i8;
            status_list.push(GoalStatus { goal_info, status });
        }
        Ok(GoalStatusArray { status_list })
    }
}

/// The request of `action_msgs/srv/CancelGoal`: a zero UUID and a zero stamp cancel
/// every goal of the server.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct CancelGoalRequest {
    pub goal_info: GoalInfo,
}

impl RosMessage for CancelGoalRequest {
    const TYPE: &'static str = "action_msgs/srv/CancelGoal_Request";
    fn write(&self, w: &mut Writer) {
        self.goal_info.write(w);
    }
    fn read(r: &mut Reader<'_>) -> Result<Self, CdrError> {
        Ok(CancelGoalRequest {
            goal_info: GoalInfo::read(r)?,
        })
    }
}

/// The response of `action_msgs/srv/CancelGoal`.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct CancelGoalResponse {
    /// 0 none, 1 rejected, 2 unknown goal id, 3 goal terminated.
    pub return_code: i8,
    pub goals_canceling: Vec<GoalInfo>,
}

impl RosMessage for CancelGoalResponse {
    const TYPE: &'static str = "action_msgs/srv/CancelGoal_Response";
    fn write(&self, w: &mut Writer) {
        w.u8(self.return_code as u8);
        w.seq_len(self.goals_canceling.len());
        for g in &self.goals_canceling {
            g.write(w);
        }
    }
    fn read(r: &mut Reader<'_>) -> Result<Self, CdrError> {
        let return_code = r.u8("return_code")? as i8;
        let n = r.seq_len("goals_canceling", GOAL_INFO_BYTES)?;
        let mut goals_canceling = Vec::with_capacity(n);
        for _ in 0..n {
            goals_canceling.push(GoalInfo::read(r)?);
        }
        Ok(CancelGoalResponse {
            return_code,
            goals_canceling,
        })
    }
}

/// The service type of [`CancelGoalRequest`] and [`CancelGoalResponse`]: its name and
/// hash are in the service's keys.
pub const CANCEL_GOAL: &str = "action_msgs/srv/CancelGoal";

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn string_hash_is_the_one_in_rmw_zenoh_design_doc() {
        // The `chatter` example of rmw_zenoh's docs/design.md.
        assert_eq!(
            type_hash("std_msgs/msg/String").unwrap(),
            "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18"
        );
        assert_eq!(type_hash("no_such/msg/Type"), None);
        // What rosbags (ROS 2 Jazzy store) computes for /diagnostics' type.
        assert_eq!(
            type_hash(DiagnosticArray::TYPE).unwrap(),
            "RIHS01_5a8a36efb05fb25070fa0fb3810290c0e6cd4862b54a8fb975a1ee8dc55a333e"
        );
    }

    #[test]
    fn closed_loop_hashes_are_rosbags_and_the_generated_ones() {
        // rosbags 0.11 (ROS 2 Jazzy store) for the messages.
        assert_eq!(
            type_hash(OdometryMsg::TYPE).unwrap(),
            "RIHS01_3cc97dc7fb7502f8714462c526d369e35b603cfc34d946e3f2eda2766dfec6e0"
        );
        assert_eq!(
            type_hash(TfMessage::TYPE).unwrap(),
            "RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087"
        );
        assert_eq!(
            type_hash(GoalStatusArray::TYPE).unwrap(),
            "RIHS01_6c1684b00f177d37438febe6e709fc4e2b0d4248dca4854946f9ed8b30cda83e"
        );
        // rosbags has no services. Jazzy's own description of the service,
        // `share/action_msgs/srv/CancelGoal.json`, hashes to this (the hash of
        // `action_msgs::srv::dds_::CancelGoal_` in rmw_zenoh's cancel_goal keys).
        assert_eq!(
            type_hash(CANCEL_GOAL).unwrap(),
            "RIHS01_573d8b0a534451d7bc2ac8c5ffde8ac14b8593b7001175d0cd6516dcbeb8689a"
        );
    }

    #[test]
    fn every_referenced_type_is_described() {
        for (name, _) in TYPES {
            assert!(type_hash(name).is_some(), "{name}");
        }
    }

    #[test]
    fn dds_names_follow_rmw_zenoh() {
        assert_eq!(
            dds_type_name("vision_msgs/msg/Detection3DArray"),
            "vision_msgs::msg::dds_::Detection3DArray_"
        );
    }

    #[test]
    fn yaw_round_trips_through_the_quaternion() {
        for yaw in [-3.0, -1.0, 0.0, 0.5, 2.9] {
            let p = Pose::from_yaw([1.0, 2.0, 0.0], yaw);
            assert!((p.yaw_rad() - yaw).abs() < 1e-12, "{yaw}");
        }
        assert_eq!(Pose::IDENTITY.yaw_rad(), 0.0);
    }

    #[test]
    fn messages_round_trip() {
        let det = Detection3DArray {
            header: Header {
                stamp: Time { sec: 3, nanosec: 7 },
                frame_id: "base_link".into(),
            },
            detections: vec![Detection3D {
                header: Header::default(),
                results: vec![Hypothesis {
                    class_id: "sofa".into(),
                    score: 0.5,
                    pose: Pose::from_yaw([1.0, -2.0, 0.25], 0.0),
                    covariance: [0.0; 36],
                }],
                bbox_center: Pose::IDENTITY,
                bbox_size: [1.0, 1.0, 1.0],
                id: "obj-1".into(),
            }],
        };
        assert_eq!(Detection3DArray::from_cdr(&det.to_cdr()).unwrap(), det);
        let arr = PoseArray {
            header: det.header.clone(),
            poses: vec![Pose::IDENTITY, Pose::from_yaw([1.0, 0.0, 0.0], 1.0)],
        };
        assert_eq!(PoseArray::from_cdr(&arr.to_cdr()).unwrap(), arr);
        let s = StringMsg {
            data: "go to the kitchen".into(),
        };
        assert_eq!(StringMsg::from_cdr(&s.to_cdr()).unwrap(), s);
        let diag = DiagnosticArray {
            header: det.header.clone(),
            status: vec![DiagnosticStatus {
                level: Level::Warn as u8,
                name: "sfco_edge: robot1".into(),
                message: "degraded".into(),
                hardware_id: "robot1".into(),
                values: vec![
                    ("step".into(), "4".into()),
                    ("fallbacks".into(), "1".into()),
                ],
            }],
        };
        assert_eq!(DiagnosticArray::from_cdr(&diag.to_cdr()).unwrap(), diag);
        assert_eq!(Time::from_ns(3_000_000_007).to_ns(), Some(3_000_000_007));
        assert_eq!(
            Time {
                sec: -1,
                nanosec: 0
            }
            .to_ns(),
            None
        );
    }
}
