//! The perceived object graph `G^p_t`: a star with the agent's time node at the centre and
//! one node per detected object, each edge carrying distance and bearing.
//!
//! Building it is also where untrusted detections are cleaned: labels are normalised,
//! and objects with an empty label, a non-finite position, a negative or non-finite
//! distance, or a score outside `[0, 1]` are dropped with a [`Rejected`] reason; when
//! more than [`MAX_OBJECTS`] remain, the best-scoring ones are kept. Nothing invalid ever
//! reaches the bridge or the navigator.

use crate::msg::Detections;
use serde::{Deserialize, Serialize};

/// Most objects kept per step.
pub const MAX_OBJECTS: usize = 256;

/// One object node of `G^p_t`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PerceivedObject {
    /// Normalised label.
    pub label: String,
    pub score: f32,
    /// Agent frame (REP-103), metres.
    pub position_m: [f32; 3],
    pub dist_m: f32,
    /// Left positive, radians, in `(-pi, pi]`.
    pub bearing_rad: f32,
    pub elevation_rad: f32,
    /// Step at which it was last observed.
    pub last_seen: u32,
}

/// `G^p_t`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct PerceivedGraph {
    pub step: u32,
    pub objects: Vec<PerceivedObject>,
}

/// Why a detection was dropped.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Rejected {
    EmptyLabel { index: usize },
    NonFinite { index: usize },
    NegativeDistance { index: usize },
    BadScore { index: usize },
    Clipped { dropped: usize },
}

impl std::fmt::Display for Rejected {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Rejected::EmptyLabel { index } => write!(f, "detection {index}: empty label"),
            Rejected::NonFinite { index } => {
                write!(
                    f,
                    "detection {index}: NaN or infinite position, distance or bearing"
                )
            }
            Rejected::NegativeDistance { index } => {
                write!(f, "detection {index}: negative distance")
            }
            Rejected::BadScore { index } => write!(f, "detection {index}: score outside [0, 1]"),
            Rejected::Clipped { dropped } => {
                write!(
                    f,
                    "{dropped} lowest-scoring detections dropped (limit {MAX_OBJECTS})"
                )
            }
        }
    }
}

/// Wraps an angle into `(-pi, pi]`.
pub fn wrap_angle(a: f32) -> f32 {
    use std::f32::consts::PI;
    let mut x = (a + PI).rem_euclid(2.0 * PI) - PI;
    if x <= -PI {
        x += 2.0 * PI;
    }
    x
}

impl PerceivedGraph {
    /// Builds `G^p_t` from one detection message; returns what was dropped and why.
    pub fn from_detections(det: &Detections) -> (PerceivedGraph, Vec<Rejected>) {
        let mut rejected = Vec::new();
        let mut objects = Vec::with_capacity(det.objects.len().min(MAX_OBJECTS));
        for (index, d) in det.objects.iter().enumerate() {
            let finite = d.position_m.iter().all(|v| v.is_finite())
                && d.dist_m.is_finite()
                && d.bearing_rad.is_finite()
                && d.elevation_rad.is_finite()
                && d.score.is_finite();
            if !finite {
                rejected.push(Rejected::NonFinite { index });
                continue;
            }
            if d.dist_m < 0.0 {
                rejected.push(Rejected::NegativeDistance { index });
                continue;
            }
            if !(0.0..=1.0).contains(&d.score) {
                rejected.push(Rejected::BadScore { index });
                continue;
            }
            let label = crate::labels::normalize(&d.label);
            if label.is_empty() {
                rejected.push(Rejected::EmptyLabel { index });
                continue;
            }
            objects.push(PerceivedObject {
                label,
                score: d.score,
                position_m: d.position_m,
                dist_m: d.dist_m,
                bearing_rad: wrap_angle(d.bearing_rad),
                elevation_rad: d.elevation_rad,
                last_seen: det.step,
            });
        }
        if objects.len() > MAX_OBJECTS {
            objects.sort_by(|a, b| b.score.total_cmp(&a.score));
            rejected.push(Rejected::Clipped {
                dropped: objects.len() - MAX_OBJECTS,
            });
            objects.truncate(MAX_OBJECTS);
        }
        (
            PerceivedGraph {
                step: det.step,
                objects,
            },
            rejected,
        )
    }

    /// Labels of the object nodes (may repeat).
    pub fn labels(&self) -> impl Iterator<Item = &str> {
        self.objects.iter().map(|o| o.label.as_str())
    }

    /// The nearest node with this (normalised) label.
    pub fn nearest(&self, label: &str) -> Option<&PerceivedObject> {
        self.objects
            .iter()
            .filter(|o| o.label == label)
            .min_by(|a, b| a.dist_m.total_cmp(&b.dist_m))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::msg::Detection;

    fn det(label: &str, pos: [f32; 3], dist: f32, score: f32) -> Detection {
        Detection {
            label: label.into(),
            score,
            position_m: pos,
            dist_m: dist,
            bearing_rad: 0.3,
            elevation_rad: 0.0,
            track_id: None,
        }
    }

    #[test]
    fn bad_detections_never_reach_the_graph() {
        let d = Detections {
            robot: "r".into(),
            step: 7,
            stamp_ns: 0,
            objects: vec![
                det("Couch", [1.0, 0.0, 0.0], 1.0, 0.9),
                det("chair", [f32::NAN, 0.0, 0.0], 1.0, 0.9),
                det("lamp", [1.0, 0.0, 0.0], -2.0, 0.9),
                det("#", [1.0, 0.0, 0.0], 1.0, 0.9),
                det("tv", [1.0, 0.0, 0.0], f32::INFINITY, 0.9),
                det("bed", [1.0, 0.0, 0.0], 1.0, 7.0),
            ],
            detect_s: 0.0,
            vision_tokens: 0,
            scene: None,
        };
        let (g, rejected) = PerceivedGraph::from_detections(&d);
        assert_eq!(g.labels().collect::<Vec<_>>(), ["sofa"]);
        assert_eq!(g.objects[0].last_seen, 7);
        assert_eq!(rejected.len(), 5);
        assert!(rejected.contains(&Rejected::NegativeDistance { index: 2 }));
        assert!(rejected.contains(&Rejected::EmptyLabel { index: 3 }));
    }

    #[test]
    fn ten_thousand_detections_are_clipped_to_the_best() {
        let objects = (0..10_000)
            .map(|i| det("chair", [1.0, 0.0, 0.0], 1.0, (i % 1000) as f32 / 1000.0))
            .collect();
        let d = Detections {
            robot: "r".into(),
            step: 0,
            stamp_ns: 0,
            objects,
            detect_s: 0.0,
            vision_tokens: 0,
            scene: None,
        };
        let (g, rejected) = PerceivedGraph::from_detections(&d);
        assert_eq!(g.objects.len(), MAX_OBJECTS);
        assert!(g.objects.iter().all(|o| o.score >= 0.97));
        assert_eq!(
            rejected,
            [Rejected::Clipped {
                dropped: 10_000 - MAX_OBJECTS
            }]
        );
    }

    #[test]
    fn wrap_angle_lands_in_range() {
        use std::f32::consts::PI;
        for a in [-7.0, -PI, 0.0, PI, 3.5, 100.0] {
            let w = wrap_angle(a);
            assert!(w > -PI - 1e-6 && w <= PI + 1e-6, "{a} -> {w}");
            assert!(((w - a) / (2.0 * PI)).round() * 2.0 * PI - (w - a) < 1e-3);
        }
    }
}
