//! Observations the edge's unit tests share.

use sfco_shared::graph::PerceivedObject;
use sfco_shared::msg::Candidate;

pub(crate) fn cand(id: &str, bearing: f32, dist: f32, elev: f32) -> Candidate {
    Candidate {
        id: id.into(),
        position_m: [
            dist * bearing.cos(),
            dist * bearing.sin(),
            dist * elev.sin(),
        ],
        dist_m: dist,
        bearing_rad: bearing,
        elevation_rad: elev,
        view_labels: vec![],
        free_m: 0.0,
        scene: None,
    }
}

pub(crate) fn obj(label: &str, bearing: f32, dist: f32) -> PerceivedObject {
    PerceivedObject {
        label: label.into(),
        score: 1.0,
        position_m: [dist * bearing.cos(), dist * bearing.sin(), 0.0],
        dist_m: dist,
        bearing_rad: bearing,
        elevation_rad: 0.0,
        last_seen: 0,
    }
}
