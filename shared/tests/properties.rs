//! Property tests of the bridge and the codec.

use proptest::prelude::*;
use sfco_shared::bridge::{compute, BoundKind, Bridge};
use sfco_shared::msg::*;
use sfco_shared::wire;

const VOCAB: [&str; 12] = [
    "chair", "table", "sofa", "lamp", "bed", "sink", "tv", "plant", "rug", "vase", "oven", "desk",
];

/// Histories of up to 24 steps over a 12-word vocabulary.
fn history() -> impl Strategy<Value = (Vec<Vec<usize>>, Vec<Vec<usize>>)> {
    (1usize..24).prop_flat_map(|n| {
        let step = prop::collection::vec(0usize..VOCAB.len(), 0..6);
        (
            prop::collection::vec(step.clone(), n),
            prop::collection::vec(step, n),
        )
    })
}

fn names(h: &[Vec<usize>], map: &[&'static str]) -> Vec<Vec<&'static str>> {
    h.iter()
        .map(|s| s.iter().map(|&i| map[i]).collect())
        .collect()
}

fn kind() -> impl Strategy<Value = BoundKind> {
    prop_oneof![Just(BoundKind::Paper), Just(BoundKind::Psi)]
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 256,
        failure_persistence: Some(Box::new(
            proptest::test_runner::FileFailurePersistence::WithSource("regressions"),
        )),
        ..ProptestConfig::default()
    })]

    #[test]
    fn confidence_is_a_probability((gp, gi) in history(), kind in kind()) {
        let r = compute(kind, &names(&gp, &VOCAB), &names(&gi, &VOCAB));
        prop_assert!((0.0..=1.0).contains(&r.confidence), "{r:?}");
        prop_assert!((0.0..=1.0).contains(&r.bound));
        prop_assert!(r.psi_a >= 0.0 && r.psi_a <= 1.0);
        prop_assert!(r.psi_u >= 0.0 && r.psi_u <= 1.0);
    }

    #[test]
    fn incremental_equals_recomputation((gp, gi) in history(), kind in kind()) {
        let (gp, gi) = (names(&gp, &VOCAB), names(&gi, &VOCAB));
        let mut bridge = Bridge::new(kind);
        for t in 0..gp.len() {
            let inc = bridge.push(gp[t].iter().copied(), gi[t].iter().copied());
            let full = compute(kind, &gp[..=t], &gi[..=t]);
            prop_assert_eq!(inc, full, "step {}", t);
        }
    }

    #[test]
    fn invariant_under_consistent_renaming((gp, gi) in history(), seed in any::<u64>()) {
        // A permutation of the vocabulary, applied to both graphs.
        let mut perm: Vec<usize> = (0..VOCAB.len()).collect();
        let mut s = seed;
        for i in (1..perm.len()).rev() {
            s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            perm.swap(i, (s >> 33) as usize % (i + 1));
        }
        let renamed: Vec<&'static str> = perm.iter().map(|&i| VOCAB[i]).collect();
        let a = compute(BoundKind::Paper, &names(&gp, &VOCAB), &names(&gi, &VOCAB));
        let b = compute(BoundKind::Paper, &names(&gp, &renamed), &names(&gi, &renamed));
        prop_assert_eq!(a, b);
    }

    #[test]
    fn invariant_under_object_order((gp, gi) in history()) {
        let rev = |h: &[Vec<usize>]| -> Vec<Vec<usize>> {
            h.iter().map(|s| s.iter().rev().copied().collect()).collect()
        };
        let a = compute(BoundKind::Paper, &names(&gp, &VOCAB), &names(&gi, &VOCAB));
        let b = compute(BoundKind::Paper, &names(&rev(&gp), &VOCAB), &names(&rev(&gi), &VOCAB));
        prop_assert_eq!(a, b);
    }

    #[test]
    fn adding_agreement_never_lowers_psi_a((gp, gi) in history(), t in any::<prop::sample::Index>(), o in 0usize..VOCAB.len()) {
        // Make object o agree at step t: perceived where it was only imagined, or both
        // where neither held it.
        let t = t.index(gp.len());
        let before = compute(BoundKind::Paper, &names(&gp, &VOCAB), &names(&gi, &VOCAB));
        let (mut gp2, mut gi2) = (gp.clone(), gi.clone());
        let in_p = gp[t].contains(&o);
        let in_i = gi[t].contains(&o);
        if in_i && !in_p {
            gp2[t].push(o);
            let after = compute(BoundKind::Paper, &names(&gp2, &VOCAB), &names(&gi2, &VOCAB));
            // A 01 cell becomes 11: agreement up, disagreement down.
            prop_assert!(after.psi_a >= before.psi_a - 1e-12, "{before:?} -> {after:?}");
        } else if in_p && !in_i {
            gi2[t].push(o);
            let after = compute(BoundKind::Paper, &names(&gp2, &VOCAB), &names(&gi2, &VOCAB));
            prop_assert!(after.psi_a >= before.psi_a - 1e-12, "{before:?} -> {after:?}");
        }
    }

    #[test]
    fn decode_of_arbitrary_bytes_never_panics(bytes in prop::collection::vec(any::<u8>(), 0..512)) {
        let _ = wire::decode::<Detections>(&bytes);
        let _ = wire::decode::<Candidates>(&bytes);
        let _ = wire::decode::<PlanRequest>(&bytes);
        let _ = wire::decode::<PlanReply>(&bytes);
        let _ = wire::decode::<Action>(&bytes);
        let _ = wire::decode::<Task>(&bytes);
        let _ = wire::decode::<Telemetry>(&bytes);
        let _ = wire::decode::<EpisodeReport>(&bytes);
        let _ = wire::decode_json::<Detections>(&bytes);
    }

    #[test]
    fn detections_round_trip(d in detections()) {
        prop_assert_eq!(wire::decode::<Detections>(&wire::encode(&d).unwrap()).unwrap(), d.clone());
        prop_assert_eq!(wire::decode_json::<Detections>(&wire::encode_json(&d).unwrap()).unwrap(), d);
    }

    #[test]
    fn candidates_round_trip(c in candidates()) {
        prop_assert_eq!(wire::decode::<Candidates>(&wire::encode(&c).unwrap()).unwrap(), c);
    }

    #[test]
    fn candidates_of_every_robot_version_read_back(
        c in candidates(),
        v in OLDEST_ROBOT_PROTOCOL_VERSION..=ROBOT_PROTOCOL_VERSION,
    ) {
        // A version before 5 has no free space, before 6 no scene text: they read back
        // as not known.
        let mut want = c.clone();
        if v < 5 {
            want.candidates.iter_mut().for_each(|c| c.free_m = 0.0);
        }
        if v < 6 {
            want.candidates.iter_mut().for_each(|c| c.scene = None);
        }
        let (got, read) = wire::decode_versioned::<Candidates>(&wire::encode_version(&c, v).unwrap()).unwrap();
        prop_assert_eq!((got, read), (want.clone(), v));
        prop_assert_eq!(wire::decode_json::<Candidates>(&wire::encode_json_version(&c, v).unwrap()).unwrap(), want);
    }

    #[test]
    fn detections_of_every_robot_version_read_back(
        d in detections(),
        v in OLDEST_ROBOT_PROTOCOL_VERSION..=ROBOT_PROTOCOL_VERSION,
    ) {
        let want = Detections { scene: if v < 6 { None } else { d.scene.clone() }, ..d.clone() };
        prop_assert_eq!(wire::decode::<Detections>(&wire::encode_version(&d, v).unwrap()).unwrap(), want.clone());
        prop_assert_eq!(wire::decode_json::<Detections>(&wire::encode_json_version(&d, v).unwrap()).unwrap(), want);
    }

    #[test]
    fn an_over_long_scene_text_is_refused_never_a_panic(
        d in detections(),
        c in candidates(),
        extra in 1usize..4096,
        at in any::<prop::sample::Index>(),
    ) {
        let long = "k".repeat(MAX_SCENE_BYTES + extra);
        let d = Detections { scene: Some(long.clone()), ..d };
        let err = wire::decode::<Detections>(&wire::encode(&d).unwrap()).unwrap_err();
        prop_assert!(err.is_invalid_content(), "{}", err);
        let err = wire::decode_json::<Detections>(&wire::encode_json(&d).unwrap()).unwrap_err();
        prop_assert!(err.is_invalid_content(), "{}", err);
        let mut c = c;
        if !c.candidates.is_empty() {
            let i = at.index(c.candidates.len());
            c.candidates[i].scene = Some(long);
            let err = wire::decode::<Candidates>(&wire::encode(&c).unwrap()).unwrap_err();
            prop_assert!(err.to_string().contains(&format!("candidates[{i}].scene")), "{}", err);
        }
    }

    #[test]
    fn plan_messages_round_trip(req in plan_request(), reply in plan_reply()) {
        prop_assert_eq!(wire::decode::<PlanRequest>(&wire::encode(&req).unwrap()).unwrap(), req);
        prop_assert_eq!(wire::decode::<PlanReply>(&wire::encode(&reply).unwrap()).unwrap(), reply);
    }

    #[test]
    fn action_task_telemetry_round_trip(a in action(), t in task(), tel in telemetry()) {
        prop_assert_eq!(wire::decode::<Action>(&wire::encode(&a).unwrap()).unwrap(), a);
        prop_assert_eq!(wire::decode::<Task>(&wire::encode(&t).unwrap()).unwrap(), t);
        prop_assert_eq!(wire::decode::<Telemetry>(&wire::encode(&tel).unwrap()).unwrap(), tel);
    }

    #[test]
    fn every_strict_prefix_of_a_frame_is_rejected(d in detections()) {
        let bytes = wire::encode(&d).unwrap();
        for cut in 0..bytes.len() {
            prop_assert!(wire::decode::<Detections>(&bytes[..cut]).is_err());
        }
    }
}

fn finite() -> impl Strategy<Value = f32> {
    -100.0f32..100.0
}

fn label() -> impl Strategy<Value = String> {
    "[a-z#_ ]{0,16}"
}

/// A caption within [`MAX_SCENE_BYTES`] (at most 100 characters of up to 4 bytes), or none.
fn scene() -> impl Strategy<Value = Option<String>> {
    prop::option::of(".{0,100}")
}

fn detections() -> impl Strategy<Value = Detections> {
    let det = (
        label(),
        0.0f32..1.0,
        [finite(), finite(), finite()],
        0.0f32..50.0,
        finite(),
        finite(),
        prop::option::of("[a-z0-9]{1,8}"),
    )
        .prop_map(
            |(label, score, position_m, dist_m, bearing_rad, elevation_rad, track_id)| Detection {
                label,
                score,
                position_m,
                dist_m,
                bearing_rad,
                elevation_rad,
                track_id,
            },
        );
    (
        "[a-z0-9]{1,8}",
        any::<u32>(),
        any::<u64>(),
        prop::collection::vec(det, 0..20),
        0.0f64..10.0,
        any::<u32>(),
        scene(),
    )
        .prop_map(
            |(robot, step, stamp_ns, objects, detect_s, vision_tokens, scene)| Detections {
                robot,
                step,
                stamp_ns,
                objects,
                detect_s,
                vision_tokens,
                scene,
            },
        )
}

fn candidates() -> impl Strategy<Value = Candidates> {
    let cand = (
        "[a-f0-9]{32}",
        [finite(), finite(), finite()],
        0.0f32..10.0,
        finite(),
        finite(),
        prop::collection::vec(label(), 0..4),
        0.0f32..60.0,
        scene(),
    )
        .prop_map(
            |(id, position_m, dist_m, bearing_rad, elevation_rad, view_labels, free_m, scene)| {
                Candidate {
                    id,
                    position_m,
                    dist_m,
                    bearing_rad,
                    elevation_rad,
                    view_labels,
                    free_m,
                    scene,
                }
            },
        );
    (
        "[a-z0-9]{1,8}",
        any::<u32>(),
        any::<u64>(),
        "[a-f0-9]{32}",
        prop::collection::vec(cand, 0..12),
    )
        .prop_map(|(robot, step, stamp_ns, at, candidates)| Candidates {
            robot,
            step,
            stamp_ns,
            at,
            candidates,
        })
}

fn skill() -> impl Strategy<Value = Skill> {
    prop::sample::select(Skill::ALL.to_vec())
}

fn subgoal() -> impl Strategy<Value = Subgoal> {
    (
        label(),
        skill(),
        prop::collection::vec(label(), 0..6),
        prop::collection::vec([0u16..6, 0u16..6], 0..6),
    )
        .prop_map(|(object, skill, nodes, edges)| Subgoal {
            object,
            skill,
            imagined: ImaginedGraph { nodes, edges },
        })
}

fn plan() -> impl Strategy<Value = Plan> {
    (
        label(),
        ".{0,40}",
        prop::collection::vec(subgoal(), 0..5),
        any::<u32>(),
        any::<u32>(),
        0.0f64..1e4,
        any::<u32>(),
        "[a-z:0-9]{1,12}",
    )
        .prop_map(
            |(goal, reasoning, chain, p, c, latency_ms, calls, planner)| Plan {
                goal,
                reasoning,
                chain,
                route_m: None,
                usage: Usage {
                    prompt_tokens: p,
                    completion_tokens: c,
                    latency_ms,
                    calls,
                },
                planner,
            },
        )
}

fn plan_request() -> impl Strategy<Value = PlanRequest> {
    let trigger = prop_oneof![
        Just(Trigger::Initial),
        Just(Trigger::ChainExhausted),
        (0.0f64..1.0).prop_map(|confidence| Trigger::LowConfidence { confidence }),
    ];
    let seen =
        (label(), 0.0f32..20.0, finite()).prop_map(|(label, dist_m, bearing_rad)| SeenObject {
            label,
            dist_m,
            bearing_rad,
        });
    (
        "[a-z0-9]{1,8}",
        "[0-9_]{1,10}",
        any::<u64>(),
        any::<u32>(),
        trigger,
        ".{0,80}",
        prop::collection::vec(label(), 0..5),
        prop::collection::vec(seen, 0..8),
        any::<bool>(),
        any::<bool>(),
    )
        .prop_map(
            |(
                robot,
                episode,
                request_id,
                step,
                trigger,
                instruction,
                history,
                perceived,
                no_chain,
                no_object_skill,
            )| PlanRequest {
                robot,
                episode,
                request_id,
                step,
                trigger,
                instruction,
                history,
                perceived,
                options: PlanOptions {
                    no_chain,
                    no_object_skill,
                    no_world: false,
                    places: false,
                },
                world: None,
            },
        )
}

fn plan_reply() -> impl Strategy<Value = PlanReply> {
    let result = prop_oneof![
        plan().prop_map(Ok),
        (".{0,30}", any::<bool>())
            .prop_map(|(message, retryable)| Err(PlanFailure { message, retryable })),
    ];
    (any::<u64>(), "[a-z0-9]{1,8}", result).prop_map(|(request_id, replica, result)| PlanReply {
        request_id,
        replica,
        result,
    })
}

fn action() -> impl Strategy<Value = Action> {
    let kind = prop_oneof![
        Just(ActionKind::Stop),
        ("[a-f0-9]{32}", [finite(), finite(), finite()], finite()).prop_map(
            |(candidate, position_m, bearing_rad)| ActionKind::MoveTo {
                candidate,
                position_m,
                bearing_rad
            }
        ),
    ];
    ("[a-z0-9]{1,8}", "[0-9_]{1,10}", any::<u32>(), kind).prop_map(
        |(robot, episode, step, kind)| Action {
            robot,
            episode,
            step,
            kind,
        },
    )
}

fn task() -> impl Strategy<Value = Task> {
    ("[a-z0-9]{1,8}", "[0-9_]{1,10}", ".{0,80}", any::<bool>()).prop_map(
        |(robot, episode, instruction, rev)| Task {
            robot,
            episode,
            instruction,
            kind: if rev {
                TaskKind::Reverie
            } else {
                TaskKind::R2r
            },
        },
    )
}

fn telemetry() -> impl Strategy<Value = Telemetry> {
    (
        "[a-z0-9]{1,8}",
        "[0-9_]{1,10}",
        any::<u32>(),
        "[a-f0-9]{8}",
        history(),
        any::<bool>(),
        prop::option::of(".{0,20}"),
        any::<u32>(),
    )
        .prop_map(
            |(robot, episode, step, at, (gp, gi), triggered, subgoal, step_us)| Telemetry {
                robot,
                episode,
                step,
                at,
                bridge: compute(BoundKind::Paper, &names(&gp, &VOCAB), &names(&gi, &VOCAB)),
                triggered,
                subgoal,
                step_us,
            },
        )
}
