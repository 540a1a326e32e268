//! The rules planner's call, `Local<RulesPlanner>::plan_now`, over real requests of R2R
//! val-seen (their instructions, with some history and perceived objects), with the
//! fixed texts of the prompt counted once (`o200k_cached`, what the cloud runs) and
//! with every text recounted (`o200k_uncached`, the old path), in one run; and the
//! cached call on the same requests carrying a world (8 waypoints stood on, 8 on the
//! frontier, whose map the prompt renders and counts). The parts: the planner's body
//! alone, and the counting alone (prompt + reply).
//!
//! ```text
//! cargo bench --workspace --bench plan
//! ```
//! One iteration is one request; requests rotate over the first 1,000 of val-seen.

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use sfco_cloud::tokens::{O200k, O200kUncached};
use sfco_cloud::Local;
use sfco_planner::prompt::build_messages;
use sfco_planner::reply::render_reply;
use sfco_planner::{Planner, RulesConfig, RulesPlanner, TokenCounter};
use sfco_shared::msg::{PlanOptions, PlanRequest, SeenObject, Trigger};
use sfco_sim::data::{load_r2r, resolve_data_dir};
use std::sync::Arc;

const SEEN: [&str; 8] = [
    "door", "table", "chair", "sofa", "lamp", "picture", "stairs", "bed",
];

fn requests(n: usize) -> Vec<PlanRequest> {
    let data = resolve_data_dir(None).expect("the benchmark data (../shared/data)");
    let r2r = load_r2r(&data.join("r2r/R2R_val_seen.json")).unwrap();
    r2r.iter()
        .flat_map(|p| p.instructions.iter())
        .take(n)
        .enumerate()
        .map(|(k, instruction)| PlanRequest {
            robot: "bench-0".into(),
            episode: format!("ep{}", k / 7),
            request_id: k as u64 + 1,
            step: (k % 7) as u32,
            trigger: if k % 7 == 0 {
                Trigger::Initial
            } else {
                Trigger::LowConfidence { confidence: 0.4 }
            },
            instruction: instruction.clone(),
            history: SEEN[..k % 4].iter().map(|s| (*s).to_owned()).collect(),
            perceived: (0..k % 8)
                .map(|i| SeenObject {
                    label: SEEN[(k + i) % SEEN.len()].into(),
                    dist_m: 1.0 + i as f32,
                    bearing_rad: 0.3 * i as f32,
                })
                .collect(),
            options: PlanOptions::default(),
            world: None,
        })
        .collect()
}

/// The same requests carrying a world of `visits` waypoints stood on and as many on the
/// frontier, 6 labels each (a robot some way into its episode).
fn with_world(reqs: &[PlanRequest], visits: usize) -> Vec<PlanRequest> {
    use sfco_shared::msg::{Waypoint, WorldView};
    reqs.iter()
        .enumerate()
        .map(|(k, r)| {
            let wp = |i: usize, step: Option<u32>| Waypoint {
                id: format!("{:032x}", (k * 1000 + i) as u128 * 0x9e37_79b9),
                position_m: [i as f32 * 1.9, (i % 3) as f32 * 0.7, 0.0],
                step,
                labels: (0..6).map(|j| SEEN[(i + j) % SEEN.len()].to_owned()).collect(),
                edges: vec![],
            };
            let mut r = r.clone();
            r.world = Some(WorldView {
                visited: (0..visits).map(|i| wp(i, Some(i as u32))).collect(),
                frontier: (0..visits).map(|i| wp(100 + i, None)).collect(),
                at: Some(wp(visits.saturating_sub(1), None).id),
                reached: vec![],
            });
            r
        })
        .collect()
}

fn bench(c: &mut Criterion) {
    let data = resolve_data_dir(None).unwrap();
    let stats = sfco_sim::stats::train_stats(&data).unwrap();
    let rules = RulesPlanner::new(stats, RulesConfig::default()).unwrap();
    let cached = Local::new(rules.clone(), Arc::new(O200k::warmed()));
    let uncached = Local::new(rules.clone(), Arc::new(O200kUncached));
    let reqs = requests(1_000);
    let plans: Vec<_> = reqs.iter().map(|r| cached.plan_now(r).unwrap()).collect();

    let mut g = c.benchmark_group("plan");
    for (name, local) in [("o200k_cached", &cached), ("o200k_uncached", &uncached)] {
        let mut k = 0;
        g.bench_function(format!("plan_now_{name}"), |b| {
            b.iter(|| {
                k = (k + 1) % reqs.len();
                black_box(local.plan_now(black_box(&reqs[k])).unwrap())
            })
        });
    }
    // With a world of 8 visits and 8 frontier waypoints: its map is counted too.
    let world_reqs = with_world(&reqs, 8);
    let mut k = 0;
    g.bench_function("plan_now_o200k_cached_world8", |b| {
        b.iter(|| {
            k = (k + 1) % world_reqs.len();
            black_box(cached.plan_now(black_box(&world_reqs[k])).unwrap())
        })
    });
    let mut k = 0;
    g.bench_function("body_only", |b| {
        b.iter(|| {
            k = (k + 1) % reqs.len();
            black_box(rules.plan(black_box(&reqs[k])).unwrap())
        })
    });
    for (name, counter) in [
        ("o200k_cached", &O200k as &dyn TokenCounter),
        ("o200k_uncached", &O200kUncached),
    ] {
        let mut k = 0;
        g.bench_function(format!("count_only_{name}"), |b| {
            b.iter(|| {
                k = (k + 1) % reqs.len();
                let prompt = counter.count_messages(&build_messages(&reqs[k]));
                let reply = counter.count_text(&render_reply(&plans[k]));
                black_box(prompt + reply)
            })
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
