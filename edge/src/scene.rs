//! What the robot's captioner says, read into what the navigator and the bridge use.
//!
//! A robot with a captioner sends a caption of the view ahead (`Detections::scene`) and
//! of the view towards each candidate (`Candidate::scene`). The edge reads them with the
//! lexicon's room table ([`sfco_planner::places`]):
//!
//! - each candidate's view labels gain the rooms its caption names; where the navigator
//!   scores a candidate by its view it also reads the caption's words, normalised
//!   (`navigator::explore`), so a candidate whose view "is a kitchen with a stove" scores
//!   for the kitchen and the stove;
//! - the perceived graph gains one node per room named: at the candidate's position for a
//!   candidate's view, and where the robot stands for the view ahead. So "into the
//!   kitchen" is reached when the view ahead says kitchen, the navigator heads for a
//!   candidate whose view says it, and the bridge's confidence falls when the rooms the
//!   plan expects never appear.
//!
//! Without captions nothing changes.

use sfco_planner::places::Places;
use sfco_shared::graph::PerceivedObject;
use sfco_shared::msg::{Candidate, Detections};

/// Score of a room node: a captioner's word, weaker evidence than a detector's box.
pub const PLACE_SCORE: f32 = 0.5;

/// The rooms the scene texts of one step named.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct SceneRooms {
    /// Named by the caption of the view ahead.
    pub ahead: Vec<String>,
    /// Named by any caption of the step (ahead or a candidate's), each once.
    pub around: Vec<String>,
}

/// Adds the rooms and labels of the scene texts to `objects` (the perceived graph's
/// nodes of this step) and to each candidate's view labels, and returns the rooms named.
pub fn read_scenes(
    places: &Places,
    det: &Detections,
    objects: &mut Vec<PerceivedObject>,
    cands: &mut [Candidate],
) -> SceneRooms {
    let mut seen = SceneRooms::default();
    let node =
        |label: String, position_m: [f32; 3], dist_m: f32, bearing_rad: f32| PerceivedObject {
            label,
            score: PLACE_SCORE,
            position_m,
            dist_m,
            bearing_rad,
            elevation_rad: 0.0,
            last_seen: det.step,
        };
    if let Some(text) = det.scene.as_deref() {
        for room in places.in_text(text) {
            seen.ahead.push(room.clone());
            objects.push(node(room, [0.0; 3], 0.0, 0.0));
        }
        seen.around.clone_from(&seen.ahead);
    }
    for c in cands.iter_mut() {
        let Some(text) = c.scene.as_deref() else {
            continue;
        };
        let rooms = places.in_text(text);
        for room in &rooms {
            if !c.view_labels.contains(room) {
                c.view_labels.push(room.clone());
            }
            if !seen.around.contains(room) {
                seen.around.push(room.clone());
            }
        }
        for room in rooms {
            objects.push(node(room, c.position_m, c.dist_m, c.bearing_rad));
        }
    }
    seen
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cand(id: &str, bearing: f32, scene: Option<&str>) -> Candidate {
        Candidate {
            id: id.into(),
            position_m: [2.0 * bearing.cos(), 2.0 * bearing.sin(), 0.0],
            dist_m: 2.0,
            bearing_rad: bearing,
            elevation_rad: 0.0,
            view_labels: vec![],
            free_m: 0.0,
            scene: scene.map(str::to_owned),
        }
    }

    fn det(scene: Option<&str>) -> Detections {
        Detections {
            robot: "r".into(),
            step: 3,
            stamp_ns: 0,
            objects: vec![],
            detect_s: 0.0,
            vision_tokens: 0,
            scene: scene.map(str::to_owned),
        }
    }

    #[test]
    fn rooms_become_nodes_where_they_are_seen_and_labels_of_their_candidate() {
        let places = Places::builtin();
        let mut objects = Vec::new();
        let mut cands = vec![
            cand("a", 0.0, Some("a kitchen with a stove and a refrigerator")),
            cand("b", 1.5, None),
        ];
        let rooms = read_scenes(
            places,
            &det(Some("a long hallway with a door")),
            &mut objects,
            &mut cands,
        );
        assert_eq!(rooms.ahead, ["hallway"]);
        assert_eq!(rooms.around, ["hallway", "kitchen"]);
        let labels: Vec<(&str, f32)> = objects
            .iter()
            .map(|o| (o.label.as_str(), o.dist_m))
            .collect();
        assert_eq!(labels, [("hallway", 0.0), ("kitchen", 2.0)]);
        assert!(objects
            .iter()
            .all(|o| o.last_seen == 3 && o.score == PLACE_SCORE));
        assert_eq!(objects[1].position_m, cands[0].position_m);
        // The caption's other words are the navigator's to read (`navigator::explore`).
        assert_eq!(cands[0].view_labels, ["kitchen"]);
        assert!(cands[1].view_labels.is_empty());
    }

    #[test]
    fn without_captions_nothing_changes() {
        let places = Places::builtin();
        let mut objects = Vec::new();
        let mut cands = vec![cand("a", 0.0, None)];
        let before = cands.clone();
        let rooms = read_scenes(places, &det(None), &mut objects, &mut cands);
        assert_eq!(rooms, SceneRooms::default());
        assert!(objects.is_empty());
        assert_eq!(cands, before);
    }
}
