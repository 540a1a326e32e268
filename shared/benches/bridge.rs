//! One incremental bridge step vs a full recomputation, at t = 200 steps and |O| = 100.

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use sfco_shared::bridge::{compute, BoundKind, Bridge};

const STEPS: usize = 200;
const OBJECTS: usize = 100;

/// Deterministic histories: 6 perceived and 5 imagined objects per step out of 100.
fn history() -> (Vec<Vec<String>>, Vec<Vec<String>>) {
    let names: Vec<String> = (0..OBJECTS)
        .map(|i| format!("object{}", char::from(b'a' + (i % 26) as u8)) + &"x".repeat(i / 26))
        .collect();
    let mut s = 0x2545f4914f6cdd1du64;
    let mut next = || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        (s % OBJECTS as u64) as usize
    };
    let mut gp = Vec::new();
    let mut gi = Vec::new();
    for _ in 0..=STEPS {
        gp.push((0..6).map(|_| names[next()].clone()).collect());
        gi.push((0..5).map(|_| names[next()].clone()).collect());
    }
    (gp, gi)
}

fn bench(c: &mut Criterion) {
    let (gp, gi) = history();
    let mut warm = Bridge::new(BoundKind::Paper);
    for t in 0..STEPS {
        warm.push(
            gp[t].iter().map(String::as_str),
            gi[t].iter().map(String::as_str),
        );
    }
    let mut group = c.benchmark_group("bridge_t200_o100");
    group.bench_function("incremental_step", |b| {
        b.iter_batched_ref(
            || warm.clone(),
            |bridge| {
                black_box(bridge.push(
                    gp[STEPS].iter().map(String::as_str),
                    gi[STEPS].iter().map(String::as_str),
                ))
            },
            criterion::BatchSize::SmallInput,
        )
    });
    group.bench_function("full_recompute", |b| {
        b.iter(|| black_box(compute(BoundKind::Paper, &gp[..=STEPS], &gi[..=STEPS])))
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
