//! Whole-run benchmarks: the benchmark model's and the seed paper's passing manoeuvre, the
//! `compact` car over UDDS (driver, lock-up, clutch shifts), and the least-fuel gear DP over UDDS.
//!
//! `cargo bench -p atsim` (criterion). `atsim bench` gives the same figures from the shell.

use atsim::design::dp;
use atsim::scenario::cycle::Cycle;
use atsim::scenario::maneuver;
use atsim::simulation::{
    simulate, simulate_cycle, MemoryRecorder, Model, NullRecorder, RunOptions,
};
use atsim::{preset, VehicleConfig};
use criterion::{criterion_group, criterion_main, Criterion};
use std::hint::black_box;

fn bench_preset(c: &mut Criterion, config: VehicleConfig) {
    let name = config.name.clone();
    let model = Model::new(config).expect("preset is valid");
    let passing = maneuver("passing").expect("built in");
    let opts = RunOptions::default();
    c.bench_function(&format!("{name}/passing"), |b| {
        b.iter(|| simulate(black_box(&model), &passing, &opts, &mut NullRecorder))
    });
    let mut rec = MemoryRecorder::default();
    c.bench_function(&format!("{name}/passing+record"), |b| {
        b.iter(|| simulate(black_box(&model), &passing, &opts, &mut rec))
    });
}

fn bench_cycles(c: &mut Criterion) {
    let config = preset::compact();
    let model = Model::new(config.clone()).expect("preset is valid");
    let udds = Cycle::builtin("udds").expect("built in");
    let mut g = c.benchmark_group("compact");
    g.sample_size(10);
    g.bench_function("udds", |b| {
        b.iter(|| {
            simulate_cycle(
                black_box(&model),
                &udds,
                &RunOptions::default(),
                &mut NullRecorder,
            )
        })
    });
    g.bench_function("udds/optimize-gears", |b| {
        b.iter(|| {
            let problem = dp::Problem::new(black_box(&config), &udds, &dp::DpOptions::default())
                .expect("valid");
            dp::optimize(&problem)
        })
    });
    g.finish();
}

fn benches(c: &mut Criterion) {
    bench_preset(c, preset::sldemo());
    bench_preset(c, preset::seed());
    bench_cycles(c);
}

criterion_group!(simulate_benches, benches);
criterion_main!(simulate_benches);
