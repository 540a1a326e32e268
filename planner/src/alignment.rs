//! Progress along the instruction: where the robot is on the route it was told (pure).
//!
//! The chain's landmarks are aligned with the waypoints the robot stood on, in order: a
//! monotone alignment (landmark `i + 1` is matched at the same waypoint as landmark `i`
//! or a later one), found by dynamic programming, that maximises the summed evidence.
//! A landmark may stay unmatched. The evidence of landmark `i` at waypoint `j` is the
//! weight of the best label of the landmark among those remembered near `j`:
//! - a label's weight is its information in the training scans, `ln(V / n) / ln(V)`
//!   for a label seen from `n` of `V` viewpoints, so a chair (seen almost everywhere)
//!   says little and a piano says a lot;
//! - the labels are nearest first, and the `r`-th counts `1 / (1 + r / 4)` of its
//!   weight.
//!
//! A match below [`ProgressConfig::min_match`] is no match. What the planner decides from
//! the alignment is the rules planner's ([`crate::rules`]).

use serde::{Deserialize, Serialize};
use sfco_shared::msg::Skill;
use thiserror::Error;

/// Settings of the progress estimate.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ProgressConfig {
    /// Use the robot's world when the request carries one (false: plan from the
    /// instruction and the history only, as with `no_world`).
    pub enabled: bool,
    /// Evidence below this is no match (a label's weight is in (0, 1]).
    pub min_match: f32,
    /// Moves since the robot last stood where it made progress (the last landmark seen
    /// in order or the last subgoal reached; the start when there is neither) without
    /// the next landmark appearing, after which it is taken to be off the route and sent
    /// back there (0: never).
    pub patience_moves: u32,
}

impl Default for ProgressConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            min_match: 0.35,
            patience_moves: 0,
        }
    }
}

/// What is wrong with a [`ProgressConfig`].
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ProgressConfigError {
    #[error("progress.min_match must be in (0, 1], got {0}")]
    MinMatch(f32),
}

impl ProgressConfig {
    /// Checks the values (pure).
    pub fn validate(&self) -> Result<(), ProgressConfigError> {
        if !(self.min_match.is_finite() && self.min_match > 0.0 && self.min_match <= 1.0) {
            return Err(ProgressConfigError::MinMatch(self.min_match));
        }
        Ok(())
    }
}

/// The labels that show one landmark, each with its weight in (0, 1] (none for a
/// landmark that seeing does not pass, such as stairs to climb), and the step's skill:
/// two landmarks alike in both are two of a kind ("up the stairs, then up the next
/// stairs") and need two waypoints.
#[derive(Debug, Clone, PartialEq)]
pub struct Evidence {
    pub labels: Vec<(String, f32)>,
    pub skill: Skill,
}

impl Evidence {
    /// The evidence of this landmark among `labels` (nearest first).
    pub fn score(&self, labels: &[String]) -> f32 {
        let mut best = 0.0f32;
        for (rank, seen) in labels.iter().enumerate() {
            if let Some((_, w)) = self.labels.iter().find(|(l, _)| l == seen) {
                best = best.max(w / (1.0 + rank as f32 / 4.0));
            }
        }
        best
    }
}

/// A monotone alignment of landmarks to visited waypoints.
#[derive(Debug, Clone, PartialEq)]
pub struct Alignment {
    /// Per landmark: the index in `visited` it is matched at, and the evidence there.
    pub matched: Vec<Option<(usize, f32)>>,
    /// The summed evidence of the matches.
    pub score: f32,
}

#[derive(Clone, Copy, PartialEq, Eq)]
enum Choice {
    /// The landmark is matched further back (the best is at an earlier waypoint).
    Earlier,
    /// The landmark is matched at this waypoint.
    Here,
    /// The landmark is not matched.
    Skip,
}

/// The best monotone alignment of `landmarks` to the label lists of the waypoints stood
/// on, in order (`visited[j]`: the labels near the `j`-th, nearest first). Of equal
/// alignments, taken from the last landmark back, a landmark is rather left unmatched
/// than matched at an earlier waypoint, and rather matched at an earlier waypoint than
/// at this one. O(landmarks × waypoints).
pub fn align<L: AsRef<[String]>>(
    landmarks: &[Evidence],
    visited: &[L],
    min_match: f32,
) -> Alignment {
    let (k, n) = (landmarks.len(), visited.len());
    let w = n + 1;
    // best[i * w + j]: landmarks 0..i aligned within waypoints 0..j.
    let mut best = vec![0.0f32; (k + 1) * w];
    let mut choice = vec![Choice::Skip; (k + 1) * w];
    // A landmark alike the one before it ("up the stairs, then up the next stairs") is
    // another one: the earlier landmarks lie before its waypoint.
    let again: Vec<bool> = (0..k)
        .map(|i| i > 0 && landmarks[i] == landmarks[i - 1])
        .collect();
    for i in 1..=k {
        for j in 0..=n {
            let skip = best[(i - 1) * w + j];
            let mut here = f32::NEG_INFINITY;
            if j > 0 {
                let s = landmarks[i - 1].score(visited[j - 1].as_ref());
                let before = if again[i - 1] { j - 1 } else { j };
                if s >= min_match {
                    here = best[(i - 1) * w + before] + s;
                }
            }
            let earlier = if j > 0 {
                best[i * w + j - 1]
            } else {
                f32::NEG_INFINITY
            };
            let (v, c) = if skip >= earlier && skip >= here {
                (skip, Choice::Skip)
            } else if earlier >= here {
                (earlier, Choice::Earlier)
            } else {
                (here, Choice::Here)
            };
            best[i * w + j] = v;
            choice[i * w + j] = c;
        }
    }
    let mut matched = vec![None; k];
    let (mut i, mut j) = (k, n);
    while i > 0 {
        match choice[i * w + j] {
            Choice::Earlier => j -= 1,
            Choice::Here => {
                matched[i - 1] = Some((j - 1, landmarks[i - 1].score(visited[j - 1].as_ref())));
                if again[i - 1] {
                    j -= 1;
                }
                i -= 1;
            }
            Choice::Skip => i -= 1,
        }
    }
    Alignment {
        matched,
        score: best[k * w + n],
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn wp(_id: &str, labels: &[&str]) -> Vec<String> {
        labels.iter().map(|s| (*s).to_owned()).collect()
    }

    fn ev(label: &str) -> Evidence {
        Evidence {
            labels: vec![(label.to_owned(), 1.0)],
            skill: Skill::Approach,
        }
    }

    /// The waypoint each landmark is matched at.
    fn at(a: &Alignment) -> Vec<Option<usize>> {
        a.matched.iter().map(|m| m.map(|(j, _)| j)).collect()
    }

    #[test]
    fn landmarks_align_in_order_and_out_of_order_sightings_are_dropped() {
        let visited = [
            wp("a", &["bed"]),
            wp("b", &["sofa", "bed"]),
            wp("c", &["sink"]),
            wp("d", &["sofa"]),
        ];
        // bed, sink, sofa: the sofa seen at b comes before the sink, so it is the one
        // at d that counts.
        let a = align(&[ev("bed"), ev("sink"), ev("sofa")], &visited, 0.5);
        assert_eq!(at(&a), vec![Some(0), Some(2), Some(3)]);
        assert!((a.score - 3.0).abs() < 1e-6);
        // sofa, bed, sink: the sofa at b, then bed at b (same waypoint), then sink.
        let a = align(&[ev("sofa"), ev("bed"), ev("sink")], &visited, 0.5);
        assert_eq!(at(&a), vec![Some(1), Some(1), Some(2)]);
    }

    #[test]
    fn the_same_landmark_twice_needs_two_waypoints() {
        let one = [wp("a", &[]), wp("b", &["stairs"])];
        let a = align(&[ev("stairs"), ev("stairs")], &one, 0.5);
        assert_eq!(a.matched.iter().filter(|m| m.is_some()).count(), 1);
        let two = [wp("a", &["stairs"]), wp("b", &["stairs"])];
        let a = align(&[ev("stairs"), ev("stairs")], &two, 0.5);
        assert_eq!(at(&a), vec![Some(0), Some(1)]);
    }

    #[test]
    fn a_landmark_never_seen_stays_unmatched_and_weak_evidence_is_none() {
        let visited = [wp(
            "a",
            &["chair", "x", "y", "z", "w", "v", "u", "t", "lamp"],
        )];
        let lamp = ev("lamp");
        // The lamp is ninth nearest: 1 / (1 + 8 / 4) = 0.33 < 0.5.
        let a = align(&[ev("piano"), lamp.clone()], &visited, 0.5);
        assert_eq!(a.matched, vec![None, None]);
        let a = align(&[ev("piano"), lamp], &visited, 0.3);
        assert_eq!(a.matched[1].map(|(j, _)| j), Some(0));
    }
}
