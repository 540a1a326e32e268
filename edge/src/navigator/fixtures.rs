//! What the navigator's tests share.

use super::{Learned, Navigator, NavigatorConfig, Step};
use crate::fixtures::cand;
use sfco_shared::graph::{PerceivedGraph, PerceivedObject};
use sfco_shared::msg::{ImaginedGraph, Plan, Skill, Subgoal, Usage};

/// The route defaults without what is learned (the first-move model, the pacing
/// prior), so the policy tests do not move with a refit; the learned parts have
/// tests of their own.
pub(super) fn policy_cfg() -> NavigatorConfig {
    NavigatorConfig {
        first_move_model: false,
        pace_moves: 7,
        ..NavigatorConfig::default()
    }
}

/// A navigator deciding with the embedded learned files.
pub(super) fn navigator(cfg: NavigatorConfig) -> Navigator {
    Navigator::new(cfg, Learned::embedded())
}

pub(super) fn plan(chain: &[(&str, Skill, &[&str])]) -> Plan {
    Plan {
        route_m: None,
        goal: chain.last().map(|c| c.0).unwrap_or("").into(),
        reasoning: String::new(),
        chain: chain
            .iter()
            .map(|(o, s, im)| Subgoal {
                object: (*o).into(),
                skill: *s,
                imagined: ImaginedGraph {
                    nodes: im.iter().map(|x| (*x).into()).collect(),
                    edges: vec![],
                },
            })
            .collect(),
        usage: Usage::default(),
        planner: "test".into(),
    }
}

pub(super) fn graph(objects: Vec<PerceivedObject>) -> PerceivedGraph {
    PerceivedGraph { step: 0, objects }
}

/// At `a` the robot sees `seen` and has one way on, to `b` 2 m ahead; at `b` it sees
/// nothing, with `a` behind and `ahead_id` `ahead_m` ahead. Returns both steps.
pub(super) fn see_then_lose(
    nav: &mut Navigator,
    seen: PerceivedObject,
    ahead_id: &str,
    ahead_m: f32,
) -> (Step, Step) {
    let first = nav.decide("a", &graph(vec![seen]), &[cand("b", 0.0, 2.0, 0.0)]);
    let second = nav.decide(
        "b",
        &graph(vec![]),
        &[
            cand("a", std::f32::consts::PI, 2.0, 0.0),
            cand(ahead_id, 0.0, ahead_m, 0.0),
        ],
    );
    (first, second)
}

/// A navigator on "approach the sofa, stop at it".
pub(super) fn to_the_sofa(cfg: NavigatorConfig) -> Navigator {
    let mut nav = navigator(cfg);
    nav.set_plan(&plan(&[
        ("sofa", Skill::Approach, &[]),
        ("sofa", Skill::Stop, &[]),
    ]));
    nav
}

pub(super) fn subgoal(object: &str, skill: Skill, imagined: &[&str]) -> Subgoal {
    plan(&[(object, skill, imagined)]).chain.remove(0)
}

pub(super) fn approx(a: f32, b: f32) -> bool {
    (a - b).abs() < 1e-5
}
