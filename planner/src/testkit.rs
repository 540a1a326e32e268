//! Test fixtures of the rules planner: a hand-made house and the plans for it.

use crate::reply::PlanBody;
use crate::rules::{RulesConfig, RulesPlanner};
use crate::stats::ObjectStats;
use crate::Planner;
use sfco_shared::msg::{PlanOptions, PlanRequest, SeenObject, Skill, Trigger};
use std::collections::BTreeSet;
use std::sync::Arc;

/// A hand-made house: each group of labels is seen together from six viewpoints.
pub(crate) fn tiny_stats() -> ObjectStats {
    let groups: &[&[&str]] = &[
        &["sofa", "coffee table", "tv", "armchair"],
        &["refrigerator", "kitchen cabinet", "stove", "sink"],
        &["bed", "nightstand", "lamp", "pillow"],
        &["toilet", "sink", "towel", "bathtub"],
        &["stairs", "railing"],
        &["doorway", "picture"],
        &["desk", "office chair", "bookshelf"],
        &["plant", "bench"],
        &["dining table", "chair", "chandelier"],
        &["window", "curtain"],
        &["treadmill", "mirror"],
    ];
    let mut vps = Vec::new();
    for g in groups {
        for _ in 0..6 {
            vps.push(g.iter().map(|s| (*s).to_owned()).collect::<BTreeSet<_>>());
        }
    }
    ObjectStats::from_viewpoints(vps, 1)
}

pub(crate) fn tiny() -> RulesPlanner {
    RulesPlanner::new(Arc::new(tiny_stats()), RulesConfig::default()).unwrap()
}

pub(crate) fn request(instruction: &str) -> PlanRequest {
    PlanRequest {
        robot: "r".into(),
        episode: "e".into(),
        request_id: 1,
        step: 0,
        trigger: Trigger::Initial,
        instruction: instruction.into(),
        history: vec![],
        perceived: vec![],
        options: PlanOptions::default(),
        world: None,
    }
}

pub(crate) fn body(instruction: &str) -> PlanBody {
    tiny().plan(&request(instruction)).unwrap()
}

pub(crate) fn chain(instruction: &str) -> Vec<(Skill, String)> {
    body(instruction)
        .chain
        .into_iter()
        .map(|s| (s.skill, s.object))
        .collect()
}

pub(crate) fn has(c: &[(Skill, String)], skill: Skill, object: &str) -> bool {
    c.iter().any(|(s, o)| *s == skill && o == object)
}

/// A request with raw labels to normalise (the prompt tests' request).
pub(crate) fn prompt_request() -> PlanRequest {
    PlanRequest {
        robot: "r1".into(),
        episode: "e1".into(),
        request_id: 7,
        step: 3,
        trigger: Trigger::Initial,
        instruction: "  Walk past the couch,\n and stop at the fridge. ".into(),
        history: vec!["Couches".into()],
        perceived: vec![
            SeenObject {
                label: "kitchen#cabinet".into(),
                dist_m: 3.0,
                bearing_rad: 0.5,
            },
            SeenObject {
                label: "Fridge".into(),
                dist_m: 2.0,
                bearing_rad: -1.0,
            },
            SeenObject {
                label: "fridge".into(),
                dist_m: 5.0,
                bearing_rad: 0.0,
            },
        ],
        options: PlanOptions::default(),
        world: None,
    }
}

/// [`prompt_request`] with a world at its caps: 64 captioned visits, 64 frontier
/// waypoints and 40 subgoals reached (a prompt over any small context window).
pub(crate) fn big_world_request() -> PlanRequest {
    use sfco_shared::msg::{Waypoint, WorldView};
    let wp = |id: String, step: Option<u32>| Waypoint {
        id,
        position_m: [1.0, 2.0, 0.0],
        step,
        labels: vec!["refrigerator".into(); 12],
        edges: vec![],
        scene: Some("a kitchen with a stove and a window over the sink".into()),
    };
    let mut r = prompt_request();
    r.history = (0..40)
        .map(|i| format!("chair{}", "s".repeat(i % 2)))
        .collect();
    r.world = Some(WorldView {
        visited: (0..64).map(|i| wp(format!("v{i}"), Some(i))).collect(),
        frontier: (0..64).map(|i| wp(format!("f{i}"), None)).collect(),
        at: Some("v63".into()),
        reached: vec![],
    });
    r
}
