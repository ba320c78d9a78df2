//! Per-measurement update cost and per-cycle solve (with the rank analysis), full and reduced sets.
//! Targets: update ≤ 50 ns per measurement, full solve with rank analysis ≤ 20 µs.

use criterion::{BatchSize, Criterion, Throughput, criterion_group, criterion_main};
use estimator::{Accumulator, Consider, Measurement, Prior, solve, solve_with_consider};
use model::{MeasurementKind, ParamSet};
use std::hint::black_box;

const SIGMAS: [f64; 3] = [0.05, 2.4e-5, 30.0];

fn measurements(n: usize) -> Vec<Measurement> {
    (0..n)
        .map(|k| {
            let kind = MeasurementKind::ALL[k % 3];
            Measurement { t_s: (k / 3) as f64, kind, value: 1e-3 * (k as f64).sin(), sigma: SIGMAS[kind.index()] }
        })
        .collect()
}

fn prior() -> Prior {
    let s = [4.9e-4, 4.85e-8, 0.5, 1e-4, 100.0, 0.1, 5e-5, 50.0];
    Prior::from_sigmas(&s.map(Some)).unwrap()
}

fn update(c: &mut Criterion) {
    let data = measurements(3 * 3600);
    let mut group = c.benchmark_group("update");
    group.throughput(Throughput::Elements(data.len() as u64));
    for (name, set) in [("full", ParamSet::FULL), ("reduced", ParamSet::REDUCED_DEFAULT)] {
        group.bench_function(name, |b| {
            b.iter_batched_ref(
                || Accumulator::new(0.0, set),
                |acc| {
                    for m in &data {
                        acc.add(black_box(m)).unwrap();
                    }
                },
                BatchSize::SmallInput,
            )
        });
    }
    group.finish();
}

fn cycle_solve(c: &mut Criterion) {
    let data = measurements(3 * 3600);
    let fill = |set| {
        let mut acc = Accumulator::new(0.0, set);
        data.iter().for_each(|m| acc.add(m).unwrap());
        acc
    };
    let full = fill(ParamSet::FULL);
    let reduced = fill(ParamSet::REDUCED_DEFAULT);
    let prior = prior();
    let mut group = c.benchmark_group("solve");
    group.bench_function("full_with_prior_and_rank", |b| {
        b.iter(|| solve(black_box(&full), ParamSet::FULL, &prior).unwrap())
    });
    group.bench_function("reduced_with_rank", |b| {
        b.iter(|| solve(black_box(&reduced), ParamSet::REDUCED_DEFAULT, &Prior::none()).unwrap())
    });
    let posterior = solve(&full, ParamSet::FULL, &prior).unwrap();
    let consider =
        Consider { params: ParamSet::FULL.minus(ParamSet::REDUCED_DEFAULT), covariance: posterior.covariance };
    group.bench_function("reduced_with_consider", |b| {
        b.iter(|| {
            solve_with_consider(black_box(&full), ParamSet::REDUCED_DEFAULT, &Prior::none(), Some(&consider)).unwrap()
        })
    });
    group.finish();
}

criterion_group!(benches, update, cycle_solve);
criterion_main!(benches);
