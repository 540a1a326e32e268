use sfco_planner::{ObjectStats, RulesConfig, RulesPlanner};
use sfco_shared::msg::{PlanOptions, PlanRequest, Trigger};
use std::io::BufRead;
fn main() {
    let p = RulesPlanner::new(ObjectStats::embedded().unwrap(), RulesConfig::default()).unwrap();
    for line in std::io::stdin().lock().lines() {
        let line = line.unwrap();
        let req = PlanRequest {
            robot: "r".into(),
            episode: "e".into(),
            request_id: 0,
            step: 0,
            trigger: Trigger::Initial,
            instruction: line.clone(),
            history: vec![],
            perceived: vec![],
            options: PlanOptions {
                places: true,
                ..Default::default()
            },
            world: None,
        };
        let b = p.plan_body(&req).unwrap();
        println!(
            "{line}\n  goal={} :: {}",
            b.goal,
            b.chain
                .iter()
                .map(|s| format!(
                    "{:?} {} [{}]",
                    s.skill,
                    s.object,
                    s.imagined
                        .nodes
                        .iter()
                        .skip(1)
                        .take(4)
                        .cloned()
                        .collect::<Vec<_>>()
                        .join(",")
                ))
                .collect::<Vec<_>>()
                .join(" | ")
        );
    }
}
