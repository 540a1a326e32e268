//! Cleaning untrusted navigable candidates, as [`crate::graph`] cleans detections.
//!
//! A candidate is dropped, with a [`CandidateRejected`] reason, when its id is empty or
//! longer than [`MAX_ID_CHARS`], repeats an earlier candidate's id, any of its position,
//! distance, bearing or elevation is NaN or infinite, its distance is negative, or it is
//! farther than [`MAX_RANGE_M`] (a waypoint the robot can move to next is metres away, and
//! a bounded step keeps the odometry the memory integrates bounded). When more than
//! [`MAX_CANDIDATES`] remain, the nearest are kept. Valid candidates keep their order and
//! values, so clean input passes through unchanged. A free space (`free_m`) that is NaN,
//! infinite or negative is only a bad range reading: the candidate stays, with its free
//! space unknown (0) and a [`CandidateRejected::BadFreeSpace`] note; one beyond
//! [`MAX_FREE_M`] is cut to it. A scene text over [`MAX_SCENE_BYTES`] (the wire refuses
//! such a message; this is for candidates that did not come over it) is forgotten, the
//! candidate kept, with a [`CandidateRejected::SceneTooLong`] note.

use crate::msg::{Candidate, MAX_SCENE_BYTES};

/// Most candidates kept per step.
pub const MAX_CANDIDATES: usize = 64;
/// Farthest candidate accepted, metres.
pub const MAX_RANGE_M: f32 = 50.0;
/// Longest candidate id, in characters.
pub const MAX_ID_CHARS: usize = 128;
/// Most free space counted along a candidate, metres.
pub const MAX_FREE_M: f32 = 100.0;

/// Why a candidate was dropped.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum CandidateRejected {
    BadId {
        index: usize,
    },
    DuplicateId {
        index: usize,
    },
    NonFinite {
        index: usize,
    },
    NegativeDistance {
        index: usize,
    },
    OutOfRange {
        index: usize,
    },
    Clipped {
        dropped: usize,
    },
    /// Kept, with its free space unknown.
    BadFreeSpace {
        index: usize,
    },
    /// Kept, without its scene text.
    SceneTooLong {
        index: usize,
    },
}

impl std::fmt::Display for CandidateRejected {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::BadId { index } => {
                write!(
                    f,
                    "candidate {index}: empty id or longer than {MAX_ID_CHARS}"
                )
            }
            Self::DuplicateId { index } => write!(f, "candidate {index}: id seen before"),
            Self::NonFinite { index } => write!(
                f,
                "candidate {index}: NaN or infinite position, distance, bearing or elevation"
            ),
            Self::NegativeDistance { index } => write!(f, "candidate {index}: negative distance"),
            Self::OutOfRange { index } => {
                write!(f, "candidate {index}: farther than {MAX_RANGE_M} m")
            }
            Self::BadFreeSpace { index } => write!(
                f,
                "candidate {index}: NaN, infinite or negative free space ignored (kept)"
            ),
            Self::SceneTooLong { index } => write!(
                f,
                "candidate {index}: scene text over {MAX_SCENE_BYTES} bytes ignored (kept)"
            ),
            Self::Clipped { dropped } => write!(
                f,
                "{dropped} farthest candidates dropped (limit {MAX_CANDIDATES})"
            ),
        }
    }
}

/// The valid candidates, in their order, and what was dropped.
pub fn sanitize(candidates: Vec<Candidate>) -> (Vec<Candidate>, Vec<CandidateRejected>) {
    let mut rejected = Vec::new();
    let mut kept: Vec<Candidate> = Vec::with_capacity(candidates.len().min(MAX_CANDIDATES));
    // Ids kept so far: a set, since a frame may carry very many candidates.
    let mut ids: std::collections::HashSet<String> = std::collections::HashSet::new();
    for (index, mut c) in candidates.into_iter().enumerate() {
        let finite = c.position_m.iter().all(|v| v.is_finite())
            && c.dist_m.is_finite()
            && c.bearing_rad.is_finite()
            && c.elevation_rad.is_finite();
        let reason = if c.id.is_empty() || c.id.chars().count() > MAX_ID_CHARS {
            Some(CandidateRejected::BadId { index })
        } else if !finite {
            Some(CandidateRejected::NonFinite { index })
        } else if c.dist_m < 0.0 {
            Some(CandidateRejected::NegativeDistance { index })
        } else if c.dist_m > MAX_RANGE_M || c.position_m.iter().any(|v| v.abs() > MAX_RANGE_M) {
            Some(CandidateRejected::OutOfRange { index })
        } else if ids.contains(&c.id) {
            Some(CandidateRejected::DuplicateId { index })
        } else {
            None
        };
        match reason {
            Some(r) => rejected.push(r),
            None => {
                // Only a kept candidate's free space is worth a note.
                if !(c.free_m.is_finite() && c.free_m >= 0.0) {
                    c.free_m = 0.0;
                    rejected.push(CandidateRejected::BadFreeSpace { index });
                }
                c.free_m = c.free_m.min(MAX_FREE_M);
                if c.scene.as_ref().is_some_and(|t| t.len() > MAX_SCENE_BYTES) {
                    c.scene = None;
                    rejected.push(CandidateRejected::SceneTooLong { index });
                }
                ids.insert(c.id.clone());
                kept.push(c);
            }
        }
    }
    if kept.len() > MAX_CANDIDATES {
        // The nearest stay, in their original order.
        let mut by_dist: Vec<usize> = (0..kept.len()).collect();
        by_dist.sort_by(|&a, &b| kept[a].dist_m.total_cmp(&kept[b].dist_m).then(a.cmp(&b)));
        let mut keep = vec![false; kept.len()];
        for &i in by_dist.iter().take(MAX_CANDIDATES) {
            keep[i] = true;
        }
        rejected.push(CandidateRejected::Clipped {
            dropped: kept.len() - MAX_CANDIDATES,
        });
        let mut i = 0;
        kept.retain(|_| {
            i += 1;
            keep[i - 1]
        });
    }
    (kept, rejected)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cand(id: &str, x: f32, y: f32) -> Candidate {
        Candidate {
            id: id.into(),
            position_m: [x, y, 0.0],
            dist_m: x.hypot(y),
            bearing_rad: y.atan2(x),
            elevation_rad: 0.0,
            view_labels: vec![],
            free_m: 0.0,
            scene: None,
        }
    }

    #[test]
    fn clean_candidates_pass_unchanged() {
        let cs = vec![
            cand("a", 1.0, 0.0),
            cand("b", 0.0, 2.0),
            cand("c", -3.0, 1.0),
        ];
        let (kept, rejected) = sanitize(cs.clone());
        assert_eq!(kept, cs);
        assert!(rejected.is_empty());
    }

    #[test]
    fn each_kind_of_bad_candidate_is_dropped_and_named() {
        let mut nan = cand("nan", 1.0, 0.0);
        nan.position_m[1] = f32::NAN;
        let mut inf_bearing = cand("inf", 1.0, 0.0);
        inf_bearing.bearing_rad = f32::INFINITY;
        let mut negative = cand("neg", 1.0, 0.0);
        negative.dist_m = -1.0;
        let far = cand("far", 500.0, 0.0);
        let long = cand(&"x".repeat(MAX_ID_CHARS + 1), 1.0, 0.0);
        let cs = vec![
            cand("a", 1.0, 0.0),
            nan,
            inf_bearing,
            negative,
            far,
            cand("", 1.0, 1.0),
            long,
            cand("a", 2.0, 0.0),
        ];
        let (kept, rejected) = sanitize(cs);
        assert_eq!(kept.len(), 1);
        assert_eq!(kept[0].id, "a");
        assert_eq!(
            rejected,
            vec![
                CandidateRejected::NonFinite { index: 1 },
                CandidateRejected::NonFinite { index: 2 },
                CandidateRejected::NegativeDistance { index: 3 },
                CandidateRejected::OutOfRange { index: 4 },
                CandidateRejected::BadId { index: 5 },
                CandidateRejected::BadId { index: 6 },
                CandidateRejected::DuplicateId { index: 7 },
            ]
        );
        assert!(rejected[0].to_string().contains("NaN"));
    }

    #[test]
    fn a_bad_free_space_is_forgotten_but_its_candidate_kept() {
        let mut nan = cand("nan", 1.0, 0.0);
        nan.free_m = f32::NAN;
        let mut negative = cand("neg", 2.0, 0.0);
        negative.free_m = -3.0;
        let mut huge = cand("huge", 3.0, 0.0);
        huge.free_m = 1e30;
        let mut fine = cand("fine", 4.0, 0.0);
        fine.free_m = 7.5;
        let (kept, rejected) = sanitize(vec![nan, negative, huge, fine]);
        let free: Vec<f32> = kept.iter().map(|c| c.free_m).collect();
        assert_eq!(free, [0.0, 0.0, MAX_FREE_M, 7.5]);
        assert_eq!(
            rejected,
            vec![
                CandidateRejected::BadFreeSpace { index: 0 },
                CandidateRejected::BadFreeSpace { index: 1 },
            ]
        );
        assert!(rejected[0].to_string().contains("kept"));
        // A candidate dropped for another reason is named once, for that reason.
        let mut both = cand("both", 1.0, 0.0);
        both.free_m = f32::NAN;
        both.dist_m = -1.0;
        let (kept, rejected) = sanitize(vec![both]);
        assert!(kept.is_empty());
        assert_eq!(
            rejected,
            vec![CandidateRejected::NegativeDistance { index: 0 }]
        );
    }

    #[test]
    fn a_scene_text_passes_through_and_an_over_long_one_is_forgotten() {
        let mut captioned = cand("kitchen", 1.0, 0.0);
        captioned.scene = Some("a kitchen with a fridge".into());
        let mut long = cand("long", 2.0, 0.0);
        long.scene = Some("x".repeat(MAX_SCENE_BYTES + 1));
        let (kept, rejected) = sanitize(vec![captioned.clone(), long]);
        assert_eq!(kept[0], captioned);
        assert_eq!(
            (kept[1].id.as_str(), kept[1].scene.as_deref()),
            ("long", None)
        );
        assert_eq!(rejected, vec![CandidateRejected::SceneTooLong { index: 1 }]);
        assert!(rejected[0].to_string().contains("512 bytes"));
    }

    #[test]
    fn too_many_candidates_keep_the_nearest_in_order() {
        let cs: Vec<Candidate> = (0..100)
            .map(|i| cand(&format!("c{i}"), 1.0 + (99 - i) as f32 * 0.1, 0.0))
            .collect();
        let (kept, rejected) = sanitize(cs);
        assert_eq!(kept.len(), MAX_CANDIDATES);
        assert_eq!(
            rejected,
            vec![CandidateRejected::Clipped {
                dropped: 100 - MAX_CANDIDATES
            }]
        );
        // The nearest are the last ids; their order is kept.
        assert_eq!(kept[0].id, format!("c{}", 100 - MAX_CANDIDATES));
        assert_eq!(kept.last().unwrap().id, "c99");
    }
}
