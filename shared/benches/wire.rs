//! The wire codec on the two messages that matter for latency: a `Detections` of 20
//! objects (every control step) and a `PlanReply` with a 5-subgoal chain (every plan),
//! bincode (the default) and JSON (foreign robots).

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use sfco_shared::msg::{
    Detection, Detections, ImaginedGraph, Plan, PlanReply, Skill, Subgoal, Usage,
};
use sfco_shared::wire;

const LABELS: [&str; 20] = [
    "sofa", "table", "chair", "lamp", "door", "window", "picture", "plant", "cabinet", "shelf",
    "bed", "pillow", "rug", "stairs", "sink", "mirror", "towel", "toilet", "counter", "stool",
];

fn detections() -> Detections {
    Detections {
        robot: "sim1-0".into(),
        step: 12,
        stamp_ns: 1_765_000_000_000_000_000,
        objects: (0..20)
            .map(|i| {
                let a = i as f32 * 0.31;
                let d = 1.0 + i as f32 * 0.4;
                Detection {
                    label: LABELS[i].into(),
                    score: 0.5 + 0.02 * i as f32,
                    position_m: [d * a.cos(), d * a.sin(), 0.3],
                    dist_m: d,
                    bearing_rad: a,
                    elevation_rad: 0.05,
                    track_id: Some(format!("{}_{i}", LABELS[i])),
                }
            })
            .collect(),
        detect_s: 0.012,
        vision_tokens: 0,
        scene: None,
    }
}

fn plan_reply() -> PlanReply {
    let skills = [
        Skill::Through,
        Skill::Approach,
        Skill::TurnLeft,
        Skill::Up,
        Skill::Stop,
    ];
    let chain = (0..5)
        .map(|k| Subgoal {
            object: LABELS[k * 3].into(),
            skill: skills[k],
            imagined: ImaginedGraph {
                nodes: (0..6)
                    .map(|j| LABELS[(k * 3 + j) % 20].to_string())
                    .collect(),
                edges: (1..6).map(|j| [0, j]).collect(),
            },
        })
        .collect();
    PlanReply {
        request_id: 42,
        replica: "cloud1".into(),
        result: Ok(Plan {
            route_m: None,
            goal: "bed".into(),
            reasoning: "The goal is the bed. Plan: walk through the door; then approach the \
                        chair; then turn left; then go up the stairs; then stop at the bed."
                .into(),
            chain,
            usage: Usage {
                prompt_tokens: 612,
                completion_tokens: 148,
                latency_ms: 0.4,
                calls: 1,
            },
            planner: "rules".into(),
        }),
    }
}

fn bench(c: &mut Criterion) {
    let det = detections();
    let reply = plan_reply();
    let det_bin = wire::encode(&det).unwrap();
    let reply_bin = wire::encode(&reply).unwrap();
    let det_json = wire::encode_json(&det).unwrap();
    let reply_json = wire::encode_json(&reply).unwrap();
    eprintln!(
        "sizes: detections(20) bincode {} B, json {} B; plan reply(5) bincode {} B, json {} B",
        det_bin.len(),
        det_json.len(),
        reply_bin.len(),
        reply_json.len()
    );
    let mut g = c.benchmark_group("wire");
    g.bench_function("detections20_encode", |b| {
        b.iter(|| wire::encode(black_box(&det)).unwrap())
    });
    g.bench_function("detections20_decode", |b| {
        b.iter(|| wire::decode::<Detections>(black_box(&det_bin)).unwrap())
    });
    g.bench_function("plan_reply5_encode", |b| {
        b.iter(|| wire::encode(black_box(&reply)).unwrap())
    });
    g.bench_function("plan_reply5_decode", |b| {
        b.iter(|| wire::decode::<PlanReply>(black_box(&reply_bin)).unwrap())
    });
    g.bench_function("detections20_decode_json", |b| {
        b.iter(|| wire::decode_json::<Detections>(black_box(&det_json)).unwrap())
    });
    g.bench_function("plan_reply5_decode_json", |b| {
        b.iter(|| wire::decode_json::<PlanReply>(black_box(&reply_json)).unwrap())
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
