//! Hostile bytes against every decoder: arbitrary inputs and mutated valid frames must
//! give an error (or a valid message), never a panic or a huge allocation.
//!
//! Short by default (proptest's 256 cases); the long run is
//! `PROPTEST_CASES=1000000 cargo test --release -p sfco-shared --test fuzz`.

use proptest::prelude::*;
use sfco_shared::msg::*;
use sfco_shared::wire;

fn decode_all(bytes: &[u8]) {
    let _ = wire::decode::<Task>(bytes);
    let _ = wire::decode::<Detections>(bytes);
    let _ = wire::decode::<Candidates>(bytes);
    let _ = wire::decode::<Action>(bytes);
    let _ = wire::decode::<PlanRequest>(bytes);
    let _ = wire::decode::<PlanReply>(bytes);
    let _ = wire::decode::<Telemetry>(bytes);
    let _ = wire::decode::<EpisodeReport>(bytes);
    let _ = wire::decode_json::<Task>(bytes);
    let _ = wire::decode_json::<Detections>(bytes);
    let _ = wire::decode_json::<Candidates>(bytes);
    let _ = wire::decode_json::<EpisodeReport>(bytes);
}

/// Valid frames to mutate.
fn seeds() -> Vec<Vec<u8>> {
    let det = Detections {
        robot: "r1".into(),
        step: 3,
        stamp_ns: 17,
        objects: (0..5)
            .map(|i| Detection {
                label: format!("chair{i}"),
                score: 0.5,
                position_m: [1.0, 2.0, 0.0],
                dist_m: 2.2,
                bearing_rad: 1.1,
                elevation_rad: 0.0,
                track_id: Some("7".into()),
            })
            .collect(),
        detect_s: 0.1,
        vision_tokens: 0,
        scene: Some("a bedroom with a bed and a blue chair".into()),
    };
    let req = PlanRequest {
        robot: "r1".into(),
        episode: "e".into(),
        request_id: 9,
        step: 2,
        trigger: Trigger::LowConfidence { confidence: 0.3 },
        instruction: "walk past the sofa".into(),
        history: vec!["sofa".into()],
        perceived: vec![SeenObject {
            label: "tv".into(),
            dist_m: 1.0,
            bearing_rad: 0.0,
        }],
        options: PlanOptions::default(),
        world: None,
    };
    let reply = PlanReply {
        request_id: 9,
        replica: "c".into(),
        result: Ok(Plan {
            route_m: None,
            goal: "fridge".into(),
            reasoning: "r".into(),
            chain: vec![Subgoal {
                object: "fridge".into(),
                skill: Skill::Stop,
                imagined: ImaginedGraph {
                    nodes: vec!["fridge".into(), "oven".into()],
                    edges: vec![[0, 1]],
                },
            }],
            usage: Usage::default(),
            planner: "rules".into(),
        }),
    };
    let cands = Candidates {
        robot: "r1".into(),
        step: 3,
        stamp_ns: 17,
        at: "a".into(),
        candidates: vec![Candidate {
            id: "b".into(),
            dist_m: 1.0,
            free_m: 2.0,
            scene: None,
            view_labels: vec!["stairs".into()],
            ..Default::default()
        }],
    };
    let report = EpisodeReport {
        step_us: vec![1, 2],
        trace: vec![StepMark::default()],
        ..Default::default()
    };
    vec![
        // Older robot versions' layouts too.
        wire::encode_version(&cands, OLDEST_ROBOT_PROTOCOL_VERSION).unwrap(),
        wire::encode(&cands).unwrap(),
        wire::encode_version(&report, OLDEST_ROBOT_PROTOCOL_VERSION).unwrap(),
        wire::encode_version(&report, 2).unwrap(),
        wire::encode(&det).unwrap(),
        wire::encode(&req).unwrap(),
        wire::encode(&reply).unwrap(),
        wire::encode_json(&det).unwrap(),
    ]
}

proptest! {
    #[test]
    fn arbitrary_bytes_never_panic(bytes in prop::collection::vec(any::<u8>(), 0..2048)) {
        decode_all(&bytes);
    }

    #[test]
    fn mutated_frames_never_panic(
        which in any::<prop::sample::Index>(),
        flips in prop::collection::vec((any::<prop::sample::Index>(), any::<u8>()), 0..8),
        cut in any::<prop::sample::Index>(),
        tail in prop::collection::vec(any::<u8>(), 0..16),
    ) {
        let seeds = seeds();
        let mut bytes = seeds[which.index(seeds.len())].clone();
        for (at, value) in flips {
            let i = at.index(bytes.len());
            bytes[i] = value;
        }
        bytes.truncate(cut.index(bytes.len() + 1));
        bytes.extend(tail);
        decode_all(&bytes);
    }
}
