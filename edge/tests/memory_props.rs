//! Whatever candidates a robot sends, the topological memory's pose stays finite and
//! bounded once they pass [`sfco_shared::candidates::sanitize`] (as the edge's core does
//! with every candidates message).

use proptest::prelude::*;
use sfco_edge::topo::TopoMap;
use sfco_shared::candidates::{sanitize, MAX_RANGE_M};
use sfco_shared::graph::PerceivedGraph;
use sfco_shared::msg::Candidate;

fn any_f32() -> impl Strategy<Value = f32> {
    prop_oneof![
        4 => -60.0f32..60.0,
        1 => Just(f32::NAN),
        1 => Just(f32::INFINITY),
        1 => Just(f32::NEG_INFINITY),
        1 => Just(f32::MAX),
        1 => Just(-1e30f32),
        1 => any::<f32>(),
    ]
}

fn candidate() -> impl Strategy<Value = Candidate> {
    (
        prop_oneof![Just(String::new()), "[a-d]{1,2}", "x{200}"],
        [any_f32(), any_f32(), any_f32()],
        any_f32(),
        any_f32(),
        any_f32(),
    )
        .prop_map(
            |(id, position_m, dist_m, bearing_rad, elevation_rad)| Candidate {
                id,
                position_m,
                dist_m,
                bearing_rad,
                elevation_rad,
                view_labels: vec![],
                free_m: 0.0,
                scene: None,
            },
        )
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    #[test]
    fn the_pose_stays_finite_and_bounded(
        steps in prop::collection::vec(
            (prop::collection::vec(candidate(), 0..80), any::<prop::sample::Index>()),
            1..24,
        )
    ) {
        let mut map = TopoMap::new();
        let mut at = "start".to_owned();
        let graph = PerceivedGraph::default();
        for (n, (raw, pick)) in steps.into_iter().enumerate() {
            let (cands, _) = sanitize(raw);
            map.observe(&at, &graph, &cands);
            if cands.is_empty() {
                continue;
            }
            let c = &cands[pick.index(cands.len())];
            map.moved(c);
            at = c.id.clone();
            let (p, yaw) = map.pose();
            prop_assert!(p.iter().all(|v| v.is_finite()) && yaw.is_finite(), "{p:?} {yaw}");
            let bound = (n as f32 + 1.0) * MAX_RANGE_M * 3f32.sqrt() + 1e-3;
            let norm = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt();
            prop_assert!(norm <= bound, "|pose| {norm} > {bound} after {} moves", n + 1);
        }
    }
}
