//! The rules planner on real instructions of R2R and REVERIE val-seen.

use sfco_benchdata::stats::{stats_of_scans, train_scans, train_stats};
use sfco_benchdata::{load_r2r, load_reverie, resolve_data_dir};
use sfco_cloud::{rules_backend, Backend, Local};
use sfco_planner::reply::{parse_reply, render_reply, MAX_CHAIN};
use sfco_planner::{RulesConfig, RulesPlanner};
use sfco_shared::labels::normalize;
use sfco_shared::msg::{Plan, PlanOptions, PlanRequest, Skill, Trigger};
use std::path::PathBuf;
use std::sync::OnceLock;

fn data() -> PathBuf {
    resolve_data_dir(None).expect("the benchmark data folder (../shared/data)")
}

fn with_config(cfg: RulesConfig) -> Local<RulesPlanner> {
    rules_backend(train_stats(&data()).unwrap(), cfg).unwrap()
}

fn planner() -> &'static Local<RulesPlanner> {
    static P: OnceLock<Local<RulesPlanner>> = OnceLock::new();
    P.get_or_init(|| with_config(RulesConfig::default()))
}

fn req(instruction: &str) -> PlanRequest {
    PlanRequest {
        robot: "r1".into(),
        episode: "e1".into(),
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

fn chain(plan: &Plan) -> Vec<(Skill, &str)> {
    plan.chain
        .iter()
        .map(|s| (s.skill, s.object.as_str()))
        .collect()
}

fn plan(instruction: &str) -> Plan {
    planner().plan_now(&req(instruction)).unwrap()
}

/// Finds an instruction of the real data that contains `needle`.
fn real_instruction(needle: &str) -> String {
    let d = data();
    let r2r = load_r2r(&d.join("r2r/R2R_val_seen.json")).unwrap();
    let rev = load_reverie(&d.join("reverie/REVERIE_val_seen.json")).unwrap();
    r2r.iter()
        .flat_map(|p| p.instructions.iter())
        .chain(rev.iter().flat_map(|p| p.instructions.iter()))
        .find(|i| i.contains(needle))
        .cloned()
        .unwrap_or_else(|| panic!("no val-seen instruction contains {needle:?}"))
}

#[test]
fn hand_checked_example() {
    use Skill::*;
    let p = plan("Walk past the sofa, turn left and go up the stairs. Stop at the fridge.");
    let c = chain(&p);
    assert_eq!(
        c.iter().map(|s| s.0).collect::<Vec<_>>(),
        [Forward, TurnLeft, Up, Approach, Stop],
        "{c:?}"
    );
    assert_eq!(c[0], (Forward, "sofa"));
    assert_eq!(c[2], (Up, "stairs"));
    assert_eq!(c[3], (Approach, "refrigerator"));
    assert_eq!(c[4], (Stop, "refrigerator"));
    assert_eq!(p.goal, "refrigerator");
    assert_eq!(p.planner, "rules");
    assert_eq!(p.usage.calls, 0);
    assert!(p.reasoning.contains("past the sofa"), "{}", p.reasoning);
}

#[test]
fn real_r2r_instructions() {
    use Skill::*;
    // R2R val-seen: "Walk out of the bathroom and wait on the stairs that are on the right."
    let i = real_instruction("Walk out of the bathroom and wait on the stairs");
    let p = plan(&i);
    assert_eq!(
        chain(&p),
        [(Through, "doorway"), (Approach, "stairs"), (Stop, "stairs")],
        "{i}"
    );
    // "Exit the bedroom, cross the room to the left and stop near the room divider ..."
    let i = real_instruction("Exit the bedroom, cross the room to the left");
    let p = plan(&i);
    let c = chain(&p);
    assert_eq!(c[0], (Through, "doorway"), "{i}: {c:?}");
    assert_eq!(c[1].0, TurnLeft, "{i}: {c:?}");
    assert_eq!(
        &c[c.len() - 2..],
        [(Approach, "room divider"), (Stop, "room divider")]
    );
    assert_eq!(p.goal, "room divider");
    // "Walk into bedroom. Walk past bedroom door. Wait at laundry room door."
    let i = real_instruction("Walk past bedroom door");
    let p = plan(&i);
    let c = chain(&p);
    assert_eq!(c[0], (Approach, "bed"), "{i}: {c:?}");
    assert_eq!(c[1], (Forward, "doorway"), "{i}: {c:?}");
    assert_eq!(c.last(), Some(&(Stop, "doorway")), "{i}: {c:?}");
    // "Turn around and go down the stairs. ..."
    let i =
        real_instruction("Turn around and go down the stairs. At the bottom turn slightly right");
    let c = chain(&plan(&i))
        .into_iter()
        .map(|(s, o)| (s, o.to_owned()))
        .collect::<Vec<_>>();
    assert_eq!(c[0], (TurnAround, "stairs".to_owned()), "{i}: {c:?}");
    assert_eq!(c[1], (Down, "stairs".to_owned()), "{i}: {c:?}");
    assert_eq!(c[2].0, TurnRight, "{i}: {c:?}");
    assert!(
        c.iter().any(|s| s.0 == Forward && s.1 == "tv"),
        "{i}: {c:?}"
    );
    assert_eq!(c.last().map(|s| s.0), Some(Stop));
}

#[test]
fn real_reverie_instructions() {
    use Skill::*;
    let i = real_instruction("Go to the foyer and wipe down the coffee table");
    let p = plan(&i);
    assert_eq!(p.goal, "coffee table");
    let c = chain(&p);
    // The foyer is a room: its anchor object (a doorway) stands for it.
    assert_eq!(c.len(), 3, "{c:?}");
    assert_eq!(
        &c[1..],
        [(Approach, "coffee table"), (Stop, "coffee table")]
    );
    assert!(p.reasoning.contains("foyer"), "{}", p.reasoning);
    // the acted-on object, not the last landmark ("... further from the chair")
    let i = real_instruction("pull out the coffee table further from the chair");
    assert_eq!(plan(&i).goal, "coffee table", "{i}");
    let i = real_instruction("Go to the office and clean the picture above the yellow stapler");
    let p = plan(&i);
    assert_eq!(p.goal, "picture");
    assert_eq!(chain(&p)[0], (Approach, "desk"));
}

#[test]
fn deterministic() {
    let i = real_instruction("Turn around and go down the stairs");
    // The pure planner has no clock: the same request gives the same body.
    let a = sfco_planner::Planner::plan(planner().inner(), &req(&i)).unwrap();
    let b = sfco_planner::Planner::plan(planner().inner(), &req(&i)).unwrap();
    assert_eq!(a, b);
    // a fresh planner agrees too
    let other = with_config(RulesConfig::default());
    let c = sfco_planner::Planner::plan(other.inner(), &req(&i)).unwrap();
    assert_eq!(a, c);
}

#[test]
fn history_skips_reached_subgoals() {
    let i = "Walk past the sofa, turn left and go up the stairs. Stop at the fridge.";
    let mut r = req(i);
    r.history = vec!["couch".into()];
    let p = planner().plan_now(&r).unwrap();
    assert_eq!(p.chain[0].skill, Skill::TurnLeft, "{:?}", chain(&p));
    assert_eq!(p.chain.len(), 4);
    r.history = vec!["sofa".into(), "stairs".into(), "stairs".into()];
    let p = planner().plan_now(&r).unwrap();
    assert_eq!(
        chain(&p),
        [
            (Skill::Approach, "refrigerator"),
            (Skill::Stop, "refrigerator")
        ]
    );
    assert!(
        p.reasoning
            .contains("Already reached: sofa, stairs, stairs"),
        "{}",
        p.reasoning
    );
    // Everything reached: the final stop is never dropped.
    r.history = vec!["sofa", "stairs", "stairs", "refrigerator", "refrigerator"]
        .into_iter()
        .map(String::from)
        .collect();
    let p = planner().plan_now(&r).unwrap();
    assert_eq!(chain(&p), [(Skill::Stop, "refrigerator")]);
    // Unknown history entries are ignored.
    r.history = vec!["piano".into()];
    assert_eq!(planner().plan_now(&r).unwrap().chain.len(), 5);
}

#[test]
fn options_are_honoured() {
    let i = "Walk past the sofa, turn left and go up the stairs. Stop at the fridge.";
    let mut r = req(i);
    r.options.no_chain = true;
    let p = planner().plan_now(&r).unwrap();
    assert_eq!(chain(&p), [(Skill::Forward, "sofa")]);
    assert_eq!(p.goal, "refrigerator");
    r.options = PlanOptions {
        no_object_skill: true,
        ..PlanOptions::default()
    };
    let p = planner().plan_now(&r).unwrap();
    assert_eq!(p.chain.len(), 5);
    assert!(p.chain.iter().all(|s| s.skill == Skill::Approach));
}

#[test]
fn imagined_graphs_are_stars_of_train_vocabulary() {
    let stats = planner().inner().stats();
    let i = real_instruction("Go to the bedroom");
    let p = plan(&i);
    for sg in &p.chain {
        let g = &sg.imagined;
        assert_eq!(g.nodes[0], sg.object);
        assert!(g.nodes.len() <= 1 + RulesConfig::default().imagined_k);
        assert!(g.nodes.len() > 1, "{sg:?}");
        for n in &g.nodes {
            assert!(stats.contains(n), "{n} is not a train-scan label");
        }
        let star: Vec<[u16; 2]> = (1..g.nodes.len() as u16).map(|k| [0, k]).collect();
        assert_eq!(g.edges, star);
    }
    let k3 = with_config(RulesConfig {
        imagined_k: 3,
        ..Default::default()
    });
    let p = k3.plan_now(&req(&i)).unwrap();
    assert!(p.chain.iter().all(|s| s.imagined.nodes.len() <= 4));
}

#[test]
fn statistics_come_from_train_scans_only() {
    let d = data();
    let train = train_scans(&d).unwrap();
    assert_eq!(train.len(), 61);
    let all = sfco_benchdata::load_scans(&d).unwrap();
    let others: Vec<String> = all.into_iter().filter(|s| !train.contains(s)).collect();
    assert!(!others.is_empty());
    let stats = planner().inner().stats();
    let held_out = stats_of_scans(&d, &others).unwrap();
    // Some labels occur only in held-out scans; none of them leaks in.
    let only_held_out: Vec<&str> = held_out
        .vocabulary()
        .map(|(l, _)| l)
        .filter(|l| !stats.contains(l))
        .collect();
    assert!(!only_held_out.is_empty());
    let (scans, viewpoints) = stats.sources();
    assert_eq!(scans, 61);
    assert!(viewpoints > 1000);
    assert!(stats.vocabulary_len() > 300);
    assert!(stats.count("stairs") > 100);
    assert!(stats.cooccurrence("refrigerator", "kitchen cabinet") > 10);
    let kitchen = stats.room_objects("kitchen").unwrap();
    assert_eq!(kitchen[0], "kitchen cabinet");
    assert!(kitchen.iter().any(|o| o == "refrigerator"));
    for (room, objects) in stats.rooms() {
        assert!(!objects.is_empty(), "{room}");
        assert!(
            objects.iter().all(|o| stats.contains(o)),
            "{room}: {objects:?}"
        );
    }
    // The route prior: every R2R train instruction, and longer ones describe longer
    // routes (the medians rise from the shortest band to the longest).
    let route = stats.route();
    route.validate().unwrap();
    let train_paths = load_r2r(&d.join("r2r/R2R_train.json")).unwrap();
    let instructions: usize = train_paths.iter().map(|p| p.instructions.len()).sum();
    assert_eq!(route.samples.iter().sum::<u32>() as usize, instructions);
    let (short, long) = (
        route.metres(5, 0.5).unwrap(),
        route.metres(80, 0.5).unwrap(),
    );
    assert!(short > 3.0 && long > short + 2.0, "{short} m, {long} m");
}

#[test]
fn loading_is_fast() {
    let t0 = std::time::Instant::now();
    let d = data();
    let s = stats_of_scans(&d, &train_scans(&d).unwrap()).unwrap();
    let dt = t0.elapsed();
    assert!(s.vocabulary_len() > 300);
    // < 1 s in release; debug builds are much slower.
    let limit = if cfg!(debug_assertions) { 20.0 } else { 1.0 };
    assert!(dt.as_secs_f64() < limit, "loading took {dt:?}");
    eprintln!("train statistics loaded in {dt:?}");
}

#[test]
fn every_val_seen_plan_is_valid() {
    let d = data();
    let r2r = load_r2r(&d.join("r2r/R2R_val_seen.json")).unwrap();
    let rev = load_reverie(&d.join("reverie/REVERIE_val_seen.json")).unwrap();
    let instructions: Vec<&String> = r2r
        .iter()
        .flat_map(|p| p.instructions.iter())
        .chain(
            rev.iter()
                .flat_map(|p| p.instructions.iter().chain(p.instructions_l.iter())),
        )
        .collect();
    assert!(instructions.len() > 2000);
    let stats = planner().inner().stats();
    let t0 = std::time::Instant::now();
    let (mut prompt, mut completion, mut subgoals) = (0u64, 0u64, 0usize);
    for i in &instructions {
        let p = planner().plan_now(&req(i)).unwrap();
        assert!(!p.chain.is_empty() && p.chain.len() <= MAX_CHAIN, "{i}");
        assert_eq!(p.chain.last().map(|s| s.skill), Some(Skill::Stop), "{i}");
        assert_eq!(
            p.chain.last().map(|s| s.object.as_str()),
            Some(p.goal.as_str()),
            "{i}"
        );
        assert!(!p.goal.is_empty() && normalize(&p.goal) == p.goal, "{i}");
        for sg in &p.chain {
            assert!(Skill::ALL.contains(&sg.skill));
            assert!(
                !sg.object.is_empty() && normalize(&sg.object) == sg.object,
                "{i}: {sg:?}"
            );
            assert!(
                sg.imagined.nodes.iter().all(|n| stats.contains(n)),
                "{i}: {sg:?}"
            );
        }
        // The plan is exactly what its JSON reply parses to.
        let back = parse_reply(&render_reply(&p), PlanOptions::default())
            .unwrap_or_else(|e| panic!("{i}: {e}"))
            .into_plan(p.usage, "rules");
        assert_eq!(back, p, "{i}");
        assert!(p.usage.prompt_tokens > 100 && p.usage.completion_tokens > 20);
        prompt += u64::from(p.usage.prompt_tokens);
        completion += u64::from(p.usage.completion_tokens);
        subgoals += p.chain.len();
    }
    let n = instructions.len() as f64;
    eprintln!(
        "{} instructions: {:.3} ms/plan, {:.1} prompt + {:.1} completion tokens/plan, {:.2} subgoals/plan",
        instructions.len(),
        t0.elapsed().as_secs_f64() * 1e3 / n,
        prompt as f64 / n,
        completion as f64 / n,
        subgoals as f64 / n
    );
}

#[test]
fn empty_instruction_is_a_clear_error() {
    let e = planner().plan_now(&req("  ")).unwrap_err();
    assert!(e.to_string().contains("instruction is empty"), "{e}");
    assert!(!e.retryable());
    // no landmark at all: still a valid plan
    let p = plan("Turn left and walk forward.");
    assert!(!p.chain.is_empty());
    assert_eq!(p.chain.last().map(|s| s.skill), Some(Skill::Stop));
}

#[test]
fn trait_object_answers() {
    let p: &dyn Backend = planner();
    assert_eq!(p.name(), "rules");
    let rt = tokio::runtime::Builder::new_current_thread()
        .build()
        .unwrap();
    let plan = rt.block_on(p.plan(&req("Stop at the fridge."))).unwrap();
    assert_eq!(
        chain(&plan),
        [
            (Skill::Approach, "refrigerator"),
            (Skill::Stop, "refrigerator")
        ]
    );
    assert!(plan.usage.latency_ms >= 0.0);
}

#[test]
fn turning_around_keeps_the_next_landmark() {
    use Skill::*;
    let p = plan("Turn around and walk to the sofa. Stop at the sofa.");
    let c = chain(&p);
    assert_eq!(c[0], (TurnAround, "sofa"), "{c:?}");
    assert_eq!(c.last(), Some(&(Stop, "sofa")), "{c:?}");
    // "u turn left" is one turn, not a turn around and a left.
    let p = plan("Make a u turn left and stop at the bed.");
    let c = chain(&p);
    assert_eq!(c[0].0, TurnAround, "{c:?}");
    assert!(!c.iter().any(|s| s.0 == TurnLeft), "{c:?}");
    // Walking around an object is not turning around.
    let p = plan("Walk around the table and stop at the bed.");
    assert!(
        !chain(&p).iter().any(|s| s.0 == TurnAround),
        "{:?}",
        chain(&p)
    );
}

#[test]
fn act_verbs_used_as_adjectives_or_motion_are_not_acts() {
    use Skill::*;
    // An act ends the plan at its object; these are routes.
    let p = plan("Move forward in front of the TV. Turn left and exit the room. Stop at the bed.");
    let c = chain(&p);
    assert_eq!(p.goal, "bed", "{c:?}");
    assert!(c.iter().any(|s| s.0 == TurnLeft), "{c:?}");
    assert_eq!(c.last(), Some(&(Stop, "bed")), "{c:?}");
    let p = plan("Go through the open door and wait by the sink.");
    assert_eq!(chain(&p)[0], (Through, "doorway"), "{:?}", chain(&p));
    assert_eq!(p.goal, "sink");
    let p = plan("Walk past the water fountain and stop close to the window.");
    assert_eq!(p.goal, "window", "{:?}", chain(&p));
    // A real act still names the goal (REVERIE).
    let p = plan("Go to the kitchen and open the refrigerator.");
    assert_eq!(p.goal, "refrigerator", "{:?}", chain(&p));
    let p = plan("Go to the bedroom and move the chair next to the desk.");
    assert_eq!(p.goal, "chair", "{:?}", chain(&p));
}

#[test]
fn sides_are_places_not_turns_and_step_can_be_a_verb() {
    use Skill::*;
    let p = plan("Walk past the left side of the table and stop next to the chair.");
    let c = chain(&p);
    assert!(!c.iter().any(|s| s.0 == TurnLeft), "{c:?}");
    assert_eq!(c[0], (Forward, "table"), "{c:?}");
    // A turn verb still turns.
    let p = plan("Turn to the left of the stairs and walk to the sofa.");
    assert_eq!(chain(&p)[0].0, TurnLeft, "{:?}", chain(&p));
    // "step into" is the verb; "down the steps" the stairs.
    let p = plan("Step into the kitchen and stop at the sink.");
    assert!(
        !chain(&p).iter().any(|s| s.1 == "stairs"),
        "{:?}",
        chain(&p)
    );
    let p = plan("Go down the steps and stop at the sofa.");
    assert_eq!(chain(&p)[0], (Down, "stairs"), "{:?}", chain(&p));
}

#[test]
fn leaving_an_unnamed_room_goes_through_a_doorway() {
    use Skill::*;
    let p =
        plan("Exit the room then go slightly left and straight until you get to the treadmill.");
    let c = chain(&p);
    assert_eq!(c[0], (Through, "doorway"), "{c:?}");
    assert_eq!(c.last(), Some(&(Stop, "treadmill")), "{c:?}");
    // A named exit is not doubled.
    let p = plan("Walk out of the bedroom and stop at the sofa.");
    let c = chain(&p);
    assert_eq!(c.iter().filter(|s| s.1 == "doorway").count(), 1, "{c:?}");
}

#[test]
fn turn_right_at_a_landmark_turns() {
    use Skill::*;
    let p = plan("Turn right at the bookshelf. Wait next to the desk.");
    let c = chain(&p);
    assert_eq!(c[0], (Approach, "bookshelf"), "{c:?}");
    assert_eq!(c[1].0, TurnRight, "{c:?}");
    // Without a turn verb, "right at" is "exactly at".
    let p = plan("Walk to the sofa and stop right at the lamp.");
    assert!(
        !chain(&p).iter().any(|s| s.0 == TurnRight),
        "{:?}",
        chain(&p)
    );
}

#[test]
fn a_room_is_reached_a_hallway_gone_through() {
    use Skill::*;
    let p = plan("Walk into the bedroom and turn left. Stop at the window.");
    let c = chain(&p);
    assert_eq!(c[0], (Approach, "bed"), "{c:?}");
    let p = plan("Walk down the hallway and stop at the window.");
    let c = chain(&p);
    assert_eq!(c[0].0, Through, "{c:?}");
    // A doorway is still passed through.
    let p = plan("Go through the doorway and stop at the sink.");
    assert_eq!(chain(&p)[0], (Through, "doorway"), "{:?}", chain(&p));
}

#[test]
fn the_statistics_file_plans_exactly_like_the_training_scans() {
    let stats = train_stats(&data()).unwrap();
    let path = std::env::temp_dir().join(format!("sfco-stats-rt-{}.json", std::process::id()));
    stats.save(&path).unwrap();
    let loaded = sfco_planner::ObjectStats::load(&path).unwrap();
    assert_eq!(&loaded, stats.as_ref());
    let from_file = RulesPlanner::new(std::sync::Arc::new(loaded), RulesConfig::default()).unwrap();
    let d = data();
    let r2r = load_r2r(&d.join("r2r/R2R_val_seen.json")).unwrap();
    for p in r2r.iter().take(50) {
        let r = req(&p.instructions[0]);
        assert_eq!(
            sfco_planner::Planner::plan(&from_file, &r).unwrap(),
            sfco_planner::Planner::plan(planner().inner(), &r).unwrap()
        );
    }
    let bytes = std::fs::metadata(&path).unwrap().len();
    assert!(bytes < 4 << 20, "the statistics file is {bytes} bytes");
    std::fs::remove_file(&path).ok();
}

/// 1,000 plan requests of R2R val-seen (its instructions, with a growing history and a
/// few perceived objects): the requests the cloud sees in a sweep, give or take.
pub fn val_seen_requests(n: usize) -> Vec<PlanRequest> {
    use sfco_shared::msg::SeenObject;
    let r2r = load_r2r(&data().join("r2r/R2R_val_seen.json")).unwrap();
    const SEEN: [&str; 8] = [
        "door", "table", "chair", "sofa", "lamp", "picture", "stairs", "bed",
    ];
    r2r.iter()
        .flat_map(|p| p.instructions.iter())
        .take(n)
        .enumerate()
        .map(|(k, instruction)| PlanRequest {
            request_id: k as u64 + 1,
            step: (k % 7) as u32,
            trigger: if k % 7 == 0 {
                Trigger::Initial
            } else {
                Trigger::LowConfidence { confidence: 0.4 }
            },
            history: SEEN[..k % 4].iter().map(|s| (*s).to_owned()).collect(),
            perceived: (0..k % 8)
                .map(|i| SeenObject {
                    label: SEEN[(k + i) % SEEN.len()].into(),
                    dist_m: 1.0 + i as f32,
                    bearing_rad: 0.3 * i as f32,
                })
                .collect(),
            ..req(instruction)
        })
        .collect()
}

#[test]
fn cached_counting_equals_a_full_recount_on_1000_val_seen_requests() {
    // Twice over: the second pass counts from the line cache.
    use sfco_cloud::tokens::O200kUncached;
    use sfco_planner::prompt::build_messages;
    use sfco_planner::TokenCounter;
    // Half of them carry a world, whose map is counted line by line.
    let mut requests = val_seen_requests(1_000);
    assert_eq!(requests.len(), 1_000);
    for (k, r) in requests.iter_mut().enumerate().filter(|(k, _)| k % 2 == 1) {
        use sfco_shared::msg::{Reached, Waypoint, WorldView};
        const LABELS: [&str; 10] = [
            "door",
            "kitchen#cabinet",
            "wash basin",
            "Sofa",
            "picture/frame",
            "stairs",
            "bed",
            "tv_monitor",
            "café table",
            "lamp",
        ];
        let wp = |i: usize, step: Option<u32>| Waypoint {
            id: format!("{:032x}", (k * 131 + i) as u128 * 0x9e37_79b9_7f4a),
            position_m: [
                (k % 13) as f32 * 0.37 + i as f32 * 1.91,
                (i % 5) as f32 * -0.83,
                0.0,
            ],
            step,
            labels: (0..(k + i) % 7)
                .map(|j| LABELS[(k + i + j) % 10].into())
                .collect(),
            edges: vec![],
            scene: None,
        };
        let visits = 1 + k % 11;
        r.world = Some(WorldView {
            visited: (0..visits).map(|i| wp(i, Some(i as u32))).collect(),
            frontier: (0..k % 9).map(|i| wp(50 + i, None)).collect(),
            at: Some(wp(visits - 1, None).id),
            reached: (0..k % 3)
                .map(|i| Reached {
                    object: LABELS[i].into(),
                    waypoint: wp(i, None).id,
                    step: i as u32,
                })
                .collect(),
        });
    }
    let cached = planner();
    let uncached = Local::new(cached.inner().clone(), std::sync::Arc::new(O200kUncached));
    for r in requests.iter().chain(&requests) {
        let a = cached.plan_now(r).unwrap();
        let b = uncached.plan_now(r).unwrap();
        assert_eq!(
            a.usage.prompt_tokens, b.usage.prompt_tokens,
            "{}",
            r.instruction
        );
        assert_eq!(a.usage.completion_tokens, b.usage.completion_tokens);
        assert_eq!(
            a.usage.prompt_tokens,
            O200kUncached.count_messages(&build_messages(r))
        );
        assert_eq!(
            a.usage.completion_tokens,
            O200kUncached.count_text(&render_reply(&a))
        );
    }
}
