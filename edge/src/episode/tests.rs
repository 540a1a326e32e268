//! The episode state machine's tests.

use super::*;
use crate::learned::LearnedFile;
use sfco_shared::msg::{Candidate, Detection, ImaginedGraph, Skill, Subgoal, TaskKind, Usage};

fn task() -> Task {
    Task {
        robot: "r1".into(),
        episode: "e1".into(),
        instruction: "go to the sofa".into(),
        kind: TaskKind::R2r,
    }
}

fn plan() -> Plan {
    Plan {
        route_m: None,
        goal: "sofa".into(),
        reasoning: "walk to the sofa".into(),
        chain: vec![Subgoal {
            object: "sofa".into(),
            skill: Skill::Approach,
            imagined: ImaginedGraph {
                nodes: vec!["sofa".into(), "table".into()],
                edges: vec![[0, 1]],
            },
        }],
        usage: Usage {
            prompt_tokens: 100,
            completion_tokens: 20,
            latency_ms: 1.0,
            calls: 1,
        },
        planner: "test".into(),
    }
}

fn obs(step: u32, labels: &[&str]) -> (Detections, Candidates) {
    let det = Detections {
        robot: "r1".into(),
        step,
        stamp_ns: 0,
        objects: labels
            .iter()
            .map(|l| Detection {
                label: (*l).into(),
                score: 0.9,
                position_m: [5.0, 0.0, 0.0],
                dist_m: 5.0,
                bearing_rad: 0.0,
                elevation_rad: 0.0,
                track_id: None,
            })
            .collect(),
        detect_s: 0.01,
        vision_tokens: 0,
        scene: None,
    };
    let cands = Candidates {
        robot: "r1".into(),
        step,
        stamp_ns: 0,
        at: format!("vp{step}"),
        candidates: vec![Candidate {
            id: format!("vp{}", step + 1),
            position_m: [2.0, 0.0, 0.0],
            dist_m: 2.0,
            bearing_rad: 0.0,
            elevation_rad: 0.0,
            view_labels: vec![],
            free_m: 0.0,
            scene: None,
        }],
    };
    (det, cands)
}

/// Answers the request `fx` carries, if any, and returns the effects of the answer.
fn answer(core: &mut EpisodeCore, fx: &Effects) -> Option<Effects> {
    let req = fx.request.as_ref()?;
    Some(core.on_plan(req.request_id, &plan(), PlanSource::Cloud, 0.001))
}

#[test]
fn waits_for_the_initial_plan_then_acts() {
    let mut cfg = CoreConfig::default();
    cfg.bridge.min_evidence_steps = 2;
    let mut core = EpisodeCore::start(cfg, task(), 7);
    let (d, c) = obs(0, &["sofa"]);
    let fx = core.on_observation(&d, c);
    // The initial request goes out with the first observation, which it describes.
    let req = fx.request.clone().expect("initial request");
    assert_eq!(
        (req.request_id, req.trigger, req.step),
        (7, Trigger::Initial, 0)
    );
    assert_eq!(req.perceived.len(), 1);
    assert_eq!(req.perceived[0].label, "sofa");
    let world = req
        .world
        .as_ref()
        .expect("the memory, with the first observation");
    assert_eq!(world.at.as_deref(), Some("vp0"));
    // The sofa, 5 m ahead, is out of the start's 4 m and 3 m from the candidate.
    assert_eq!(world.visited.len(), 1);
    assert!(world.visited[0].labels.is_empty());
    assert_eq!(world.frontier.len(), 1);
    assert_eq!(world.frontier[0].id, "vp1");
    assert_eq!(world.frontier[0].labels, ["sofa"]);
    assert!(
        fx.action.is_none() && fx.telemetry.is_none(),
        "the observation waits for the plan"
    );
    // The same observation again is no second initial request.
    let (d, c) = obs(0, &["sofa"]);
    assert!(core.on_observation(&d, c).request.is_none());
    // A stale reply is ignored.
    assert!(core
        .on_plan(99, &plan(), PlanSource::Cloud, 0.001)
        .action
        .is_none());
    // The initial plan is in: step 0 is looked at now. C_0 = 0, but one time node
    // is no evidence about the plan, so no second request goes out.
    let fx = answer(&mut core, &fx).unwrap();
    assert_eq!(core.bridge.last().confidence, 0.0);
    assert!(
        fx.request.is_none(),
        "no request at step 0 but the initial one"
    );
    let action = fx.action.expect("action once the plan is in");
    assert!(matches!(action.kind, ActionKind::MoveTo { .. }));
    assert!(!fx.telemetry.unwrap().triggered);
}

#[test]
fn the_trace_shows_the_moves_made_of_the_routes_budget() {
    for (pace_moves, pace_prior, want) in [(5, false, Some(5)), (0, false, None)] {
        let mut cfg = CoreConfig::default();
        cfg.navigator.pace_moves = pace_moves;
        cfg.navigator.pace_prior = pace_prior;
        let mut core = EpisodeCore::start(cfg, task(), 1);
        core.keep_trace();
        let (d, c) = obs(0, &[]);
        let fx = core.on_observation(&d, c);
        let fx = answer(&mut core, &fx).unwrap();
        assert!(matches!(fx.action.unwrap().kind, ActionKind::MoveTo { .. }));
        let pace = core.last_trace().expect("a trace").pace;
        assert_eq!(pace, want.map(|b| (1, b)), "pace_moves {pace_moves}");
    }
}

#[test]
fn a_low_confidence_request_needs_evidence_since_the_last_plan() {
    for min in [0, 1, 2, 3] {
        let mut cfg = CoreConfig {
            tau: 0.99,
            ..CoreConfig::default()
        };
        cfg.bridge.min_evidence_steps = min;
        cfg.bridge.trigger = TriggerKind::Progress;
        let mut core = EpisodeCore::start(cfg, task(), 0);
        let (d, c) = obs(0, &["chair"]);
        let fx = core.on_observation(&d, c);
        // Steps seen since the plan arrived, at the first request.
        let mut fx = answer(&mut core, &fx).unwrap();
        let mut first = fx.request.is_some().then_some(1);
        for step in 1..6 {
            if first.is_some() {
                break;
            }
            let (d, c) = obs(step, &["sofa", "table"]);
            fx = core.on_observation(&d, c);
            if fx.request.is_some() {
                first = Some(step + 1);
            }
        }
        // Every C_t here is below 0.99: the evidence rule alone decides.
        assert_eq!(first, Some(min.max(1)), "min_evidence_steps {min}");
        // The wait starts over with every plan: the next step is the first seen
        // since this one arrived.
        answer(&mut core, &fx).unwrap();
        let (d, c) = obs(10, &["sofa", "table"]);
        let next = core.on_observation(&d, c);
        assert_eq!(next.request.is_some(), min <= 1, "min {min}");
    }
}

#[test]
fn plans_exactly_when_confidence_is_at_most_tau() {
    for tau in [1.0, 0.0] {
        let mut cfg = CoreConfig {
            tau,
            ..CoreConfig::default()
        };
        cfg.bridge.min_evidence_steps = 0;
        cfg.bridge.trigger = TriggerKind::Progress;
        let mut core = EpisodeCore::start(cfg, task(), 0);
        let (d, c) = obs(0, &["chair"]);
        let fx = core.on_observation(&d, c);
        let fx = answer(&mut core, &fx).unwrap();
        answer(&mut core, &fx);
        for step in 1..4 {
            let (d, c) = obs(step, &["sofa", "table"]);
            let fx = core.on_observation(&d, c);
            let c_t = core.bridge.last().confidence;
            assert_eq!(
                fx.request.is_some(),
                c_t <= tau,
                "tau {tau} step {step} C {c_t}"
            );
            if tau == 1.0 {
                assert!(fx.request.is_some(), "tau 1.0 plans every step");
            }
            answer(&mut core, &fx);
        }
    }
}

#[test]
fn the_learned_trigger_asks_when_the_model_says_the_robot_is_likely_lost() {
    // A model that only weighs the metres travelled: P(off) = sigmoid(ln(1 + d) - 2).
    let mut model = crate::trigger::TriggerModel::embedded();
    model.mean.iter_mut().for_each(|m| *m = 0.0);
    model.scale.iter_mut().for_each(|s| *s = 1.0);
    model.weights.iter_mut().for_each(|w| *w = 0.0);
    model.weights[0] = 1.0;
    model.bias = -2.0;
    let mut cfg = CoreConfig {
        tau: 0.75,
        ..CoreConfig::default()
    };
    assert_eq!(cfg.bridge.trigger, TriggerKind::Learned, "the default");
    cfg.bridge.min_evidence_steps = 0;
    cfg.learned.trigger = std::sync::Arc::new(model.clone());
    let mut core = EpisodeCore::start(cfg, task(), 0);
    let asked = walk(&mut core, &plan(), 4, |core, step| {
        let (at, f) = core.trigger_features().unwrap();
        assert_eq!(at, step);
        let travelled = core.nav.travelled_m();
        let before = core.report.trace.last().unwrap();
        // The features are those of the step, before its move.
        assert!(f[0] <= travelled.ln_1p() + 1e-6, "{f:?}");
        let want = 1.0 - model.p_off(&f) as f32;
        assert!((before.confidence - want).abs() < 1e-6, "step {step}");
    });
    let marks: Vec<f32> = core.report.trace.iter().map(|m| m.confidence).collect();
    // Surer the robot is lost with every metre; asks once C_t <= 0.75.
    assert!(marks.windows(2).all(|w| w[1] <= w[0]), "{marks:?}");
    let want: Vec<u32> = (0..4u32).filter(|s| marks[*s as usize] <= 0.75).collect();
    assert!(!want.is_empty() && want.len() < 4, "{marks:?}");
    assert_eq!(asked, want, "{marks:?}");
}

#[test]
fn a_robot_past_its_routes_length_asks_again_whatever_the_bridge_says() {
    // A 4 m route; every move is 2 m; the plan's landmarks are never seen. The
    // bridge's bound is vacuous at step 0 and then tighter than the progress term.
    let route = Plan {
        route_m: Some(4.0),
        chain: vec![
            Subgoal {
                object: "door".into(),
                skill: Skill::Approach,
                imagined: ImaginedGraph {
                    nodes: vec!["door".into()],
                    edges: vec![],
                },
            },
            Subgoal {
                object: "bed".into(),
                skill: Skill::Stop,
                imagined: ImaginedGraph {
                    nodes: vec!["bed".into()],
                    edges: vec![],
                },
            },
        ],
        ..plan()
    };
    // The same route estimate from the plan, or from the edge when the plan has none.
    let unestimated = Plan {
        route_m: None,
        ..route.clone()
    };
    let cases = [
        (1.0_f32, &route, None),
        (1.0, &unestimated, Some(4.0)),
        (0.0, &route, None),
    ];
    for (scale, route, own) in cases {
        let mut cfg = CoreConfig {
            tau: 0.5,
            ..CoreConfig::default()
        };
        cfg.bridge.min_evidence_steps = 0;
        cfg.bridge.progress_scale = scale;
        cfg.bridge.trigger = TriggerKind::Progress;
        let mut core = EpisodeCore::start(cfg, task(), 0).with_route_estimate(own);
        let asked = walk(&mut core, route, 4, |_, _| {});
        let marks: Vec<(u32, f32)> = (core.report.trace.iter())
            .map(|m| (m.step, m.confidence))
            .collect();
        assert_eq!(marks.len(), 4, "{marks:?}");
        if scale > 0.0 {
            // C_t = exp(-(d / 4 m)^2) at 0, 2, 4 and 6 m: a request from 4 m on.
            let want = [1.0, (-0.25_f32).exp(), (-1.0_f32).exp(), (-2.25_f32).exp()];
            for ((step, c), w) in marks.iter().zip(want) {
                assert!((c - w).abs() < 1e-5, "step {step}: C_t {c}, want {w}");
            }
            assert_eq!(asked, [2, 3]);
        } else {
            // The bridge alone: vacuous at step 0 (C_0 = 0, a request), then surer
            // with every step the robot walks past its route (sofa and table seen
            // again and again, the door imagined again and again): no request.
            assert_eq!(marks[0].1, 0.0);
            assert!(marks.windows(2).all(|w| w[1].1 > w[0].1), "{marks:?}");
            assert!(marks[3].1 > 0.9, "{marks:?}");
            assert_eq!(asked, [0]);
        }
        assert!(core
            .report
            .trace
            .iter()
            .all(|m| m.requested == asked.contains(&m.step)));
    }
}

#[test]
fn continue_policy_acts_while_a_request_is_pending() {
    let cfg = CoreConfig {
        tau: 1.0,
        pending: PendingPolicy::Continue,
        ..CoreConfig::default()
    };
    let mut core = EpisodeCore::start(cfg, task(), 0);
    let (d, c) = obs(0, &["chair"]);
    let fx = core.on_observation(&d, c);
    assert!(fx.action.is_none(), "no plan yet: must wait");
    let fx = answer(&mut core, &fx).unwrap();
    assert!(fx.request.is_some(), "step 0 triggers");
    assert!(
        fx.action.is_some(),
        "continue: acts on the current chain meanwhile"
    );
    let (d, c) = obs(1, &["chair"]);
    let fx1 = core.on_observation(&d, c);
    assert!(fx1.request.is_none(), "one request in flight at a time");
    assert!(fx1.action.is_some());
    answer(&mut core, &fx);
    let (d, c) = obs(2, &["chair"]);
    let fx2 = core.on_observation(&d, c);
    assert!(fx2.request.is_some() && fx2.action.is_some());
}

#[test]
fn counts_fallbacks_tokens_and_reports_at_the_end() {
    let mut core = EpisodeCore::start(CoreConfig::default(), task(), 0);
    let (d, c) = obs(0, &["sofa"]);
    let fx = core.on_observation(&d, c);
    core.on_plan(
        fx.request.unwrap().request_id,
        &plan(),
        PlanSource::Fallback,
        0.5,
    );
    let fx = core.cancel();
    let report = fx.report.unwrap();
    assert_eq!(report.planner_calls, 1);
    assert_eq!(report.fallbacks, 1);
    assert_eq!(report.l_tok, 120);
    assert!((report.l_time_s - 0.5).abs() < 1e-9);
    assert_eq!(report.stop, Some(StopReason::Cancelled));
    assert!(core.is_done());
}

#[test]
fn duplicate_and_late_observations_are_ignored() {
    let cfg = CoreConfig {
        pending: PendingPolicy::Continue,
        ..CoreConfig::default()
    };
    let mut core = EpisodeCore::start(cfg, task(), 0);
    let (d, c) = obs(3, &["sofa"]);
    let fx = core.on_observation(&d, c.clone());
    let first = core.on_plan(
        fx.request.unwrap().request_id,
        &plan(),
        PlanSource::Cloud,
        0.0,
    );
    let action = first.action.expect("acts");
    assert!(!first.resent);
    // The same observation again: the action was lost, so it is sent again, unchanged.
    let again = core.on_observation(&d, c);
    assert!(again.resent && again.request.is_none() && again.telemetry.is_none());
    assert_eq!(again.action, Some(action));
    let (d, c) = obs(2, &["sofa"]);
    assert!(core.on_observation(&d, c).action.is_none(), "late");
}

#[test]
fn an_exhausted_chain_asks_for_the_rest_instead_of_stopping() {
    let cfg = CoreConfig {
        tau: 0.0,
        pending: PendingPolicy::Wait,
        ..CoreConfig::default()
    };
    let mut core = EpisodeCore::start(cfg, task(), 0);
    // Step 0 with the sofa right here: the one-subgoal chain ("approach sofa") is done
    // at once, but the goal is the fridge.
    let mut partial = plan();
    partial.goal = "fridge".into();
    let reply = |core: &mut EpisodeCore, fx: &Effects| {
        let id = fx.request.as_ref().expect("a request").request_id;
        core.on_plan(id, &partial, PlanSource::Cloud, 0.001)
    };
    let (mut d, c) = obs(0, &["sofa"]);
    d.objects[0].position_m = [0.5, 0.0, 0.0];
    d.objects[0].dist_m = 0.5;
    let fx = core.on_observation(&d, c);
    let mut fx = reply(&mut core, &fx);
    if matches!(
        fx.request.as_ref().map(|r| r.trigger),
        Some(Trigger::LowConfidence { .. })
    ) {
        fx = reply(&mut core, &fx);
    }
    let req = fx
        .request
        .clone()
        .expect("a request for the rest of the chain");
    assert_eq!(req.trigger, Trigger::ChainExhausted);
    assert_eq!(
        req.history,
        ["sofa"],
        "the reached subgoal is in the history"
    );
    assert!(fx.action.is_none() && !core.is_done());
    // The planner has nothing new: this time the edge stops.
    let fx = reply(&mut core, &fx);
    assert_eq!(fx.action.map(|a| a.kind), Some(ActionKind::Stop));
    assert!(core.is_done());
}

#[test]
fn a_robot_that_sends_scene_text_is_planned_for_with_places() {
    // No scene text: the requests say so.
    let mut core = EpisodeCore::start(CoreConfig::default(), task(), 1);
    let (d, c) = obs(0, &["sofa"]);
    let fx = core.on_observation(&d, c);
    assert!(!fx.request.expect("initial request").options.places);
    // A caption on one candidate's view is enough, from the first request on.
    let mut core = EpisodeCore::start(CoreConfig::default(), task(), 1);
    let (d, mut c) = obs(0, &["sofa"]);
    c.candidates[0].scene = Some("a kitchen with a stove".into());
    let fx = core.on_observation(&d, c);
    let req = fx.request.expect("initial request");
    assert!(req.options.places);
    // The edge's own ablations are kept beside it.
    assert_eq!(
        PlanOptions {
            places: false,
            ..req.options
        },
        CoreConfig::default().options
    );
}

/// Plays `steps` observations (the sofa at step 0, then the sofa and a table), answering
/// every request with `plan` and calling `after` once each step is processed; returns the
/// steps at which a request other than the initial one went out.
fn walk(
    core: &mut EpisodeCore,
    plan: &Plan,
    steps: u32,
    mut after: impl FnMut(&EpisodeCore, u32),
) -> Vec<u32> {
    let mut asked = Vec::new();
    for step in 0..steps {
        let (d, c) = if step == 0 {
            obs(0, &["sofa"])
        } else {
            obs(step, &["sofa", "table"])
        };
        let mut fx = core.on_observation(&d, c);
        while let Some(req) = fx.request.take() {
            if req.trigger != Trigger::Initial {
                asked.push(step);
            }
            fx = core.on_plan(req.request_id, plan, PlanSource::Cloud, 0.001);
        }
        after(core, step);
    }
    asked
}
