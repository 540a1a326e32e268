//! One edge control step on a realistic observation: `EpisodeCore::on_observation` (the
//! perceived graph, the bridge, the trigger rule and the navigator), alone and with the
//! wire codec on both sides (detections + candidates in, action out), at step 10 of an
//! episode with a 5-subgoal plan, 20 detected objects and 6 candidates; `core_act` once
//! more without the navigator's topological memory, for the ratio in one run; `act` and
//! `trigger_and_act` once more with captions (`_captions`: the view ahead and each
//! candidate's view described, as the simulator's describer sends them).
//!
//! A counting global allocator gives the allocations of one step first (printed as
//! `allocations per step`), measured on the same warmed core as the timings.

use criterion::{black_box, criterion_group, criterion_main, BatchSize, Criterion};
use sfco_edge::episode::{CoreConfig, EpisodeCore, PendingPolicy, PlanSource};
use sfco_shared::msg::{
    Action, Candidate, Candidates, Detection, Detections, ImaginedGraph, Plan, Skill, Subgoal,
    Task, TaskKind, Usage,
};
use sfco_shared::wire;
use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicU64, Ordering};

/// The system allocator, counting allocations (and reallocations) and their bytes.
struct Counting;

static ALLOCS: AtomicU64 = AtomicU64::new(0);
static BYTES: AtomicU64 = AtomicU64::new(0);

// SAFETY: every call is forwarded to `System` unchanged; the counters are only atomics.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCS.fetch_add(1, Ordering::Relaxed);
        BYTES.fetch_add(layout.size() as u64, Ordering::Relaxed);
        // SAFETY: the caller's contract is `System`'s.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: as above.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCS.fetch_add(1, Ordering::Relaxed);
        BYTES.fetch_add(new_size as u64, Ordering::Relaxed);
        // SAFETY: as above.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Allocations and bytes allocated by `f`.
fn allocations<T>(f: impl FnOnce() -> T) -> (u64, u64, T) {
    let (a0, b0) = (
        ALLOCS.load(Ordering::Relaxed),
        BYTES.load(Ordering::Relaxed),
    );
    let out = f();
    let (a1, b1) = (
        ALLOCS.load(Ordering::Relaxed),
        BYTES.load(Ordering::Relaxed),
    );
    (a1 - a0, b1 - b0, out)
}

const LABELS: [&str; 20] = [
    "sofa", "table", "chair", "lamp", "door", "window", "picture", "plant", "cabinet", "shelf",
    "bed", "pillow", "rug", "stairs", "sink", "mirror", "towel", "toilet", "counter", "stool",
];
const WARM_STEPS: u32 = 10;

fn task() -> Task {
    Task {
        robot: "bench-0".into(),
        episode: "4332_0".into(),
        instruction: "Walk through the door, pass the chair and go up the stairs. Stop at \
                      the bed in the bedroom."
            .into(),
        kind: TaskKind::R2r,
    }
}

fn plan() -> Plan {
    // The first target is never detected, so every measured step explores (scores the
    // candidates' views against the imagined graph) rather than popping subgoals.
    let steps = [
        ("fireplace", Skill::Through),
        ("chair", Skill::Approach),
        ("stairs", Skill::Up),
        ("cabinet", Skill::Approach),
        ("bed", Skill::Stop),
    ];
    Plan {
        route_m: None,
        goal: "bed".into(),
        reasoning: "The goal is the bed.".into(),
        chain: steps
            .iter()
            .enumerate()
            .map(|(k, (o, s))| Subgoal {
                object: (*o).into(),
                skill: *s,
                imagined: ImaginedGraph {
                    nodes: std::iter::once(o.to_string())
                        .chain((0..5).map(|j| LABELS[(k * 4 + j) % 20].to_string()))
                        .collect(),
                    edges: (1..6).map(|j| [0, j]).collect(),
                },
            })
            .collect(),
        usage: Usage {
            prompt_tokens: 600,
            completion_tokens: 150,
            latency_ms: 0.5,
            calls: 1,
        },
        planner: "rules".into(),
    }
}

/// Step `step`'s observation: 20 objects (a rotating subset of the labels, so the bridge
/// sees change) and 6 candidates around the agent, none of them the chain's first target.
/// Captions as BLIP writes them (`../shared/data/captions/`): about 50 characters a view.
const SCENES: [&str; 6] = [
    "a hallway with a door and a carpeted floor",
    "a kitchen with a stove and a refrigerator",
    "a living room with a couch and a television",
    "a bedroom with a bed and a blue chair",
    "a staircase leading up to a second floor",
    "a bathroom with a sink and a mirror",
];

/// [`observation`] as a robot with a captioner sends it: a caption of the view ahead and
/// of each candidate's view.
fn captioned(step: u32) -> (Detections, Candidates) {
    let (mut det, mut cands) = observation(step);
    det.scene = Some(SCENES[step as usize % SCENES.len()].into());
    for (k, c) in cands.candidates.iter_mut().enumerate() {
        c.scene = Some(SCENES[(k + step as usize) % SCENES.len()].into());
    }
    (det, cands)
}

fn observation(step: u32) -> (Detections, Candidates) {
    let objects = (0..20)
        .map(|i| {
            let label = LABELS[(i + step as usize * 3) % 20];
            let a = -3.0 + 0.3 * i as f32;
            let d = 1.5 + 0.35 * i as f32;
            Detection {
                label: if label == "door" { "doorway" } else { label }.into(),
                score: 0.6,
                position_m: [d * a.cos(), d * a.sin(), 0.2],
                dist_m: d,
                bearing_rad: a,
                elevation_rad: 0.0,
                track_id: None,
            }
        })
        .collect();
    let candidates = (0..6)
        .map(|k| {
            let a = -2.5 + k as f32;
            Candidate {
                id: format!("vp{step}_{k}"),
                position_m: [2.0 * a.cos(), 2.0 * a.sin(), 0.0],
                dist_m: 2.0,
                bearing_rad: a,
                elevation_rad: 0.0,
                view_labels: vec![LABELS[(k * 3) % 20].into(), LABELS[(k * 3 + 1) % 20].into()],
                free_m: 0.0,
                scene: None,
            }
        })
        .collect();
    (
        Detections {
            robot: "bench-0".into(),
            step,
            stamp_ns: 0,
            objects,
            detect_s: 0.01,
            vision_tokens: 0,
            scene: None,
        },
        Candidates {
            robot: "bench-0".into(),
            step,
            stamp_ns: 0,
            at: format!("vp{step}"),
            candidates,
        },
    )
}

/// A core that has its plan and has acted on `WARM_STEPS` observations.
fn warm(cfg: &CoreConfig) -> EpisodeCore {
    warm_on(cfg, observation)
}

/// [`warm`] on the observations `observe` makes.
fn warm_on(cfg: &CoreConfig, observe: fn(u32) -> (Detections, Candidates)) -> EpisodeCore {
    let mut cfg = cfg.clone();
    cfg.navigator.max_moves_per_subgoal = 1_000;
    cfg.navigator.max_steps = 1_000;
    let cfg = &cfg;
    let mut core = EpisodeCore::start(cfg.clone(), task(), 1);
    let mut pending = None;
    for step in 0..WARM_STEPS {
        // A reply may be answered by a further request (the observation it held).
        while let Some(id) = pending.take() {
            let fx = core.on_plan(id, &plan(), PlanSource::Cloud, 0.001);
            pending = fx.request.map(|r| r.request_id);
        }
        let (det, cands) = observe(step);
        let fx = core.on_observation(&det, cands);
        pending = fx.request.map(|r| r.request_id);
    }
    while let Some(id) = pending.take() {
        let fx = core.on_plan(id, &plan(), PlanSource::Cloud, 0.001);
        pending = fx.request.map(|r| r.request_id);
    }
    assert!(!core.is_done(), "the warm-up ended the episode");
    core
}

fn bench(c: &mut Criterion) {
    // `act`: the usual step (no trigger: tau 0 only triggers at confidence 0, and a
    // triggered step still acts under `continue`); `trigger_and_act`: tau 1 triggers
    // every step, the request is built and the navigator acts (policy `continue`).
    let act = CoreConfig {
        tau: 0.0,
        pending: PendingPolicy::Continue,
        ..CoreConfig::default()
    };
    let trigger = CoreConfig {
        tau: 1.0,
        pending: PendingPolicy::Continue,
        ..CoreConfig::default()
    };
    // The same step without the topological memory (local exploration only).
    let mut act_no_memory = act.clone();
    act_no_memory.navigator.memory = false;
    let (det, cands) = observation(WARM_STEPS);
    let det_bytes = wire::encode(&det).unwrap();
    let cand_bytes = wire::encode(&cands).unwrap();
    {
        let mut core = warm(&act);
        let fx = core.on_observation(&det, cands.clone());
        assert!(fx.action.is_some(), "the measured step must act");
        let mut core = warm(&trigger);
        let fx = core.on_observation(&det, cands.clone());
        assert!(fx.action.is_some() && fx.request.is_some());
    }

    // Allocations of one step (the input messages are built before, as the decoder
    // builds them; the action and telemetry are what the step must produce).
    for (name, cfg) in [("act", &act), ("trigger_and_act", &trigger)] {
        let mut core = warm(cfg);
        let cands = cands.clone();
        let (n, bytes, fx) = allocations(|| core.on_observation(&det, cands));
        println!("allocations per step: core_{name} {n} ({bytes} bytes)");
        drop(fx);
    }
    {
        let mut core = warm(&act);
        let (n, bytes, out) = allocations(|| {
            let det: Detections = wire::decode(&det_bytes).unwrap();
            let cands: Candidates = wire::decode(&cand_bytes).unwrap();
            let fx = core.on_observation(&det, cands);
            wire::encode(fx.action.as_ref().unwrap()).unwrap()
        });
        println!("allocations per step: wire_core_wire_act {n} ({bytes} bytes)");
        drop(out);
    }

    let mut g = c.benchmark_group("edge_step");
    for (name, cfg) in [
        ("act", &act),
        ("act_no_memory", &act_no_memory),
        ("trigger_and_act", &trigger),
    ] {
        g.bench_function(format!("core_{name}"), |b| {
            b.iter_batched(
                || (warm(cfg), cands.clone()),
                |(mut core, cands)| black_box(core.on_observation(black_box(&det), cands)),
                BatchSize::SmallInput,
            )
        });
    }
    // The same steps with captions (the view ahead and each candidate's), warmed on
    // captioned observations: what the describer costs the edge.
    let (cap_det, cap_cands) = captioned(WARM_STEPS);
    for (name, cfg) in [("act", &act), ("trigger_and_act", &trigger)] {
        g.bench_function(format!("core_{name}_captions"), |b| {
            b.iter_batched(
                || (warm_on(cfg, captioned), cap_cands.clone()),
                |(mut core, cands)| black_box(core.on_observation(black_box(&cap_det), cands)),
                BatchSize::SmallInput,
            )
        });
    }
    // Wire in, core, wire out: what `record_step_latency` measures minus Zenoh.
    g.bench_function("wire_core_wire_act", |b| {
        b.iter_batched(
            || warm(&act),
            |mut core| {
                let det: Detections = wire::decode(black_box(&det_bytes)).unwrap();
                let cands: Candidates = wire::decode(black_box(&cand_bytes)).unwrap();
                let fx = core.on_observation(&det, cands);
                let action: &Action = fx.action.as_ref().unwrap();
                black_box(wire::encode(action).unwrap())
            },
            BatchSize::SmallInput,
        )
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
