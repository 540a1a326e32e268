//! The rules planner's call, `Local<RulesPlanner>::plan_now`, over a stream of
//! requests like the cloud's (R2R train instructions, two plans per episode, some
//! history and perceived objects), counted the cloud's way (`o200k_cached`: the fixed
//! texts once, then each line once per thread while it stays in the line cache) and with
//! every text recounted (`o200k_uncached`, the old path), in one run; and the same two on
//! requests carrying the world of their episode so far (4 or 8 waypoints stood on and 8
//! on the frontier, whose map the prompt renders and counts). The parts: the planner's
//! body alone, and the counting alone (prompt + reply). At the world's caps (64 waypoints
//! stood on and 64 on the frontier, 12 labels and 8 neighbours each): the body, which
//! aligns the instruction's landmarks with the 64 visits, and the whole call. The cost
//! of the replica's metrics, in the same run: the cached call alone
//! (`plan_now_o200k_cached`) and through what the service records per request
//! (`plan_now_o200k_cached_metered`: the in-flight gauge, the outcome counter, the
//! latency histogram and the token counters of [`sfco_cloud::metrics::Metrics`]), while
//! another thread encodes `/metrics` every 100 ms as a busy Prometheus would.
//!
//! ```text
//! cargo bench --workspace --bench plan
//! ```
//! One iteration is one request, in the order of a stream of 40,000: episodes of two
//! plans of one R2R train instruction each (the default threshold's rate).

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use sfco_benchdata::{load_r2r, resolve_data_dir};
use sfco_cloud::metrics::{Metrics, Outcome};
use sfco_cloud::tokens::{O200k, O200kUncached};
use sfco_cloud::Local;
use sfco_planner::prompt::build_messages;
use sfco_planner::reply::render_reply;
use sfco_planner::{Planner, RulesConfig, RulesPlanner, TokenCounter};
use sfco_shared::msg::{PlanOptions, PlanRequest, SeenObject, Trigger};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

const SEEN: [&str; 8] = [
    "door", "table", "chair", "sofa", "lamp", "picture", "stairs", "bed",
];

/// Requests per episode: the default threshold asks 1.92 times per R2R val-seen episode.
const PER_EPISODE: usize = 2;

/// `n` requests in episodes of [`PER_EPISODE`] plans of one instruction each, the
/// instructions of R2R train in order.
fn requests(n: usize) -> Vec<PlanRequest> {
    let data = resolve_data_dir(None).expect("the benchmark data (../shared/data)");
    // R2R train's 14,039 instructions: more than the counter's line cache keeps, so an
    // instruction that comes round again is counted again.
    let r2r = load_r2r(&data.join("r2r/R2R_train.json")).unwrap();
    let instructions: Vec<&String> = r2r.iter().flat_map(|p| p.instructions.iter()).collect();
    (0..n)
        .map(|k| PlanRequest {
            robot: "bench-0".into(),
            episode: format!("ep{}", k / PER_EPISODE),
            request_id: k as u64 + 1,
            step: (k % PER_EPISODE) as u32,
            trigger: if k % PER_EPISODE == 0 {
                Trigger::Initial
            } else {
                Trigger::LowConfidence { confidence: 0.4 }
            },
            instruction: instructions[(k / PER_EPISODE) % instructions.len()].clone(),
            history: SEEN[..(k % 7).min(3)]
                .iter()
                .map(|s| (*s).to_owned())
                .collect(),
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

/// The requests, each carrying the world of its episode so far: 4 waypoints stood on
/// at the episode's first request and 4 more at each later one, 8 frontier waypoints,
/// 6 labels each, positions of their own per episode. An episode's second request shares
/// the map lines of its first; episodes share none, and there are too many of them for
/// the counter's line cache to keep.
fn with_world(reqs: &[PlanRequest]) -> Vec<PlanRequest> {
    use sfco_shared::msg::{Waypoint, WorldView};
    (0..reqs.len())
        .map(|k| {
            let (episode, step) = (k / PER_EPISODE, k % PER_EPISODE);
            let wp = |i: usize, stood: Option<u32>| Waypoint {
                id: format!("{:032x}", (episode * 1000 + i) as u128 * 0x9e37_79b9),
                position_m: [
                    i as f32 * 1.9 + (episode % 1009) as f32 * 0.01,
                    (i % 3) as f32 * 0.7 - (episode / 1009) as f32 * 0.01,
                    0.0,
                ],
                step: stood,
                labels: (0..6)
                    .map(|j| SEEN[(i + j + episode) % SEEN.len()].to_owned())
                    .collect(),
                edges: vec![],

                scene: None,
            };
            let mut r = reqs[k % reqs.len()].clone();
            r.step = step as u32;
            r.world = Some(WorldView {
                visited: (0..4 + 4 * step).map(|i| wp(i, Some(i as u32))).collect(),
                frontier: (0..8).map(|i| wp(100 + i, None)).collect(),
                at: Some(wp(3 + 4 * step, None).id),
                reached: vec![],
            });
            r
        })
        .collect()
}

/// The requests with a world at its caps: 64 waypoints stood on, 64 on the frontier, 12
/// labels and 8 neighbours each, labels of their own per episode.
fn at_caps(reqs: &[PlanRequest], labels: &[&str]) -> Vec<PlanRequest> {
    use sfco_shared::msg::{Waypoint, WorldView, MAX_WORLD_EDGES, MAX_WORLD_WAYPOINTS};
    (0..reqs.len())
        .map(|k| {
            let wp = |i: usize, stood: Option<u32>| Waypoint {
                id: format!("{:032x}", (k * 1000 + i) as u128 * 0x9e37_79b9),
                position_m: [i as f32 * 1.9, (i % 3) as f32 * 0.7, 0.0],
                step: stood,
                labels: (0..12)
                    .map(|j| labels[(i * 7 + j * 13 + k) % labels.len()].to_owned())
                    .collect(),
                edges: (0..MAX_WORLD_EDGES)
                    .map(|j| format!("{:032x}", (k * 1000 + (i + j) % 128) as u128 * 0x9e37_79b9))
                    .collect(),
                scene: None,
            };
            let mut r = reqs[k].clone();
            r.step = MAX_WORLD_WAYPOINTS as u32;
            r.world = Some(WorldView {
                visited: (0..MAX_WORLD_WAYPOINTS)
                    .map(|i| wp(i, Some(i as u32)))
                    .collect(),
                frontier: (0..MAX_WORLD_WAYPOINTS).map(|i| wp(64 + i, None)).collect(),
                at: Some(wp(MAX_WORLD_WAYPOINTS - 1, None).id),
                reached: vec![],
            });
            r
        })
        .collect()
}

/// Benches `f` over `reqs` in order, one request per iteration, round and round.
fn stream<T>(
    g: &mut criterion::BenchmarkGroup<'_, criterion::measurement::WallTime>,
    name: &str,
    reqs: &[PlanRequest],
    f: impl Fn(&PlanRequest) -> T,
) {
    let mut k = 0;
    g.bench_function(name, |b| {
        b.iter(|| {
            k = (k + 1) % reqs.len();
            black_box(f(black_box(&reqs[k])))
        })
    });
}

fn bench(c: &mut Criterion) {
    let data = resolve_data_dir(None).unwrap();
    let stats = sfco_benchdata::stats::train_stats(&data).unwrap();
    let rules = RulesPlanner::new(stats, RulesConfig::default()).unwrap();
    let cached = Local::new(rules.clone(), Arc::new(O200k::warmed()));
    let uncached = Local::new(rules.clone(), Arc::new(O200kUncached));
    let reqs = requests(40_000);
    let plans: Vec<_> = reqs.iter().map(|r| cached.plan_now(r).unwrap()).collect();

    let mut g = c.benchmark_group("plan");
    stream(&mut g, "plan_now_o200k_cached", &reqs, |r| {
        cached.plan_now(r).unwrap()
    });
    // The same call, recorded as the service records a request, with /metrics scraped.
    let metrics = Arc::new(Metrics::new("bench", "rules"));
    let scraping = Arc::new(AtomicBool::new(true));
    let scraper = {
        let (metrics, scraping) = (metrics.clone(), scraping.clone());
        std::thread::spawn(move || {
            while scraping.load(Ordering::Relaxed) {
                black_box(metrics.encode().unwrap());
                std::thread::sleep(Duration::from_millis(100));
            }
        })
    };
    stream(&mut g, "plan_now_o200k_cached_metered", &reqs, |r| {
        let arrived = Instant::now();
        let _in_flight = metrics.start();
        let plan = cached.plan_now(r).unwrap();
        metrics.finish(Outcome::Ok, arrived.elapsed());
        metrics.tokens(
            u64::from(plan.usage.prompt_tokens),
            u64::from(plan.usage.completion_tokens),
        );
        plan
    });
    scraping.store(false, Ordering::Relaxed);
    scraper.join().unwrap();
    stream(&mut g, "plan_now_o200k_uncached", &reqs, |r| {
        uncached.plan_now(r).unwrap()
    });
    // With the world of the episode so far: its map is counted too. Requests in order,
    // so that an episode's plans follow each other.
    let world_reqs = with_world(&reqs);
    for (name, local) in [("o200k_cached", &cached), ("o200k_uncached", &uncached)] {
        stream(
            &mut g,
            &format!("plan_now_{name}_world"),
            &world_reqs,
            |r| local.plan_now(r).unwrap(),
        );
    }
    stream(&mut g, "body_only", &reqs, |r| rules.plan(r).unwrap());
    // At the world's caps, over 2,000 requests (each 64 + 64 waypoints).
    let vocabulary: Vec<&str> = rules.stats().vocabulary().map(|(l, _)| l).collect();
    let capped = at_caps(&reqs[..2_000], &vocabulary);
    stream(&mut g, "body_world_64", &capped, |r| rules.plan(r).unwrap());
    stream(&mut g, "plan_now_o200k_cached_world_64", &capped, |r| {
        cached.plan_now(r).unwrap()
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
