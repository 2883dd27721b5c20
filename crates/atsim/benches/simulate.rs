//! Whole-run benchmarks: the benchmark model's and the seed paper's passing manoeuvre, the
//! `compact` car over UDDS (driver, lock-up, clutch shifts), and the least-fuel gear DP over UDDS.
//!
//! `cargo bench -p atsim` (criterion). `atsim bench` gives the same figures from the shell.
//!
//! The group `floor` times the C loop of the benchmark model's arithmetic (crate `atsim-floor`)
//! and the `sldemo` passing run interleaved: each timed run of one is preceded by an untimed run
//! of the other, so both see the same machine load, and each sample is the median run
//! (`cargo bench -p atsim --bench simulate -- floor`).

use atsim::design::dp;
use atsim::scenario::cycle::Cycle;
use atsim::scenario::maneuver;
use atsim::simulation::{
    simulate, simulate_cycle, MemoryRecorder, Model, NullRecorder, RunOptions,
};
use atsim::{preset, VehicleConfig};
use criterion::{criterion_group, criterion_main, Criterion};
use std::hint::black_box;
use std::time::{Duration, Instant};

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

/// `iters` times the median of `iters` timed runs: on a shared machine the runs the process
/// was descheduled in do not count (a sum would include that time).
fn median_of(iters: u64, mut timed: impl FnMut() -> Duration) -> Duration {
    let mut times: Vec<Duration> = (0..iters).map(|_| timed()).collect();
    times.sort();
    times
        .get(times.len() / 2)
        .map_or(Duration::ZERO, |&m| m * iters as u32)
}

/// The C loop and `sldemo`'s passing run (no recording, 0.01 s samples computed), interleaved.
fn bench_floor(c: &mut Criterion) {
    let model = Model::new(preset::sldemo()).expect("preset is valid");
    let passing = maneuver("passing").expect("built in");
    let opts = RunOptions::default();
    let atsim_run = || simulate(black_box(&model), &passing, &opts, &mut NullRecorder);
    // The same manoeuvre: both end at the same speed (the C loop in mph, its own rounding).
    let v_mps = atsim_run().expect("runs").final_speed_mps;
    let v_c = atsim_floor::run() * 0.44704;
    assert!((v_mps - v_c).abs() < 1e-6 * v_c, "{v_mps} vs {v_c}");
    let mut g = c.benchmark_group("floor");
    g.bench_function("c-loop", |b| {
        b.iter_custom(|iters| {
            median_of(iters, || {
                black_box(atsim_run().is_ok());
                let start = Instant::now();
                black_box(atsim_floor::run());
                start.elapsed()
            })
        })
    });
    g.bench_function("sldemo/passing", |b| {
        b.iter_custom(|iters| {
            median_of(iters, || {
                black_box(atsim_floor::run());
                let start = Instant::now();
                black_box(atsim_run().is_ok());
                start.elapsed()
            })
        })
    });
    g.finish();
}

fn benches(c: &mut Criterion) {
    bench_floor(c);
    bench_preset(c, preset::sldemo());
    bench_preset(c, preset::seed());
    bench_cycles(c);
}

criterion_group!(simulate_benches, benches);
criterion_main!(simulate_benches);
