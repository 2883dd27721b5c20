use super::*;
use crate::control::shift::ShiftParams;
use crate::powertrain::gearbox::GearboxInertia;
use crate::powertrain::torque_converter::OverrunRule;
use crate::preset;
use crate::scenario::{maneuver, Interpolation, Signal};
use crate::solver::SolverConfig;
use crate::table::{Extrapolation, Table1d, Table2d};
use crate::units::{MPS_PER_MPH, STANDARD_GRAVITY};
use crate::vehicle::{RoadLoad, Standstill};

fn run(config: VehicleConfig, sc: &Scenario) -> (RunResult, MemoryRecorder) {
    run_with(config, sc, RunOptions::default())
}

fn run_with(config: VehicleConfig, sc: &Scenario, opts: RunOptions) -> (RunResult, MemoryRecorder) {
    let model = Model::new(config).unwrap();
    let mut rec = MemoryRecorder::default();
    let r = simulate(&model, sc, &opts, &mut rec).unwrap();
    (r, rec)
}

/// A run with the fast modes integrated as states throughout.
fn run_reduced(config: VehicleConfig, sc: &Scenario) -> (RunResult, MemoryRecorder) {
    let model = Model::new(config)
        .unwrap()
        .with_fast_modes(FastModes::Reduced);
    let mut rec = MemoryRecorder::default();
    let r = simulate(&model, sc, &RunOptions::default(), &mut rec).unwrap();
    (r, rec)
}

fn run_full(config: VehicleConfig, sc: &Scenario) -> (RunResult, MemoryRecorder) {
    let model = Model::new(config).unwrap().with_fast_modes(FastModes::Full);
    let mut rec = MemoryRecorder::default();
    let r = simulate(&model, sc, &RunOptions::default(), &mut rec).unwrap();
    (r, rec)
}

/// The seed car on the adaptive Dormand-Prince 5(4) at rtol 1e-7 (its solver before the preset
/// moved to the Rosenbrock method): the physics cross-checks below compare the model with itself
/// (fixed against adaptive, reduced against full, the audit to 1e-6), which needs a solution
/// far more accurate than the preset's rtol 3e-5.
fn seed_dp() -> VehicleConfig {
    let mut c = preset::seed();
    c.solver = SolverConfig::AdaptiveDormandPrince {
        rtol: 1e-7,
        atol: 1e-7,
        initial_step_s: 1e-3,
        max_step_s: 0.02,
        min_step_s: 1e-9,
    };
    c
}

fn shift_times(rec: &MemoryRecorder) -> Vec<(f64, usize, usize)> {
    rec.shifts
        .iter()
        .map(|s| (s.time_s, s.from_gear, s.to_gear))
        .collect()
}

fn at(rec: &MemoryRecorder, t: f64) -> Sample {
    *rec.samples
        .iter()
        .min_by(|a, b| (a.time_s - t).abs().total_cmp(&(b.time_s - t).abs()))
        .unwrap()
}

/// The benchmark's published narrative for the passing manoeuvre (MathWorks): 1->2 at about
/// 2 s, 2->3 and 3->4 at about 4 and 8 s; at 15 s a downshift to third with the engine jumping
/// from about 2600 to about 3700 rpm; about 100 mph and fourth again at about 21 s.
#[test]
fn sldemo_passing_follows_the_published_narrative() {
    let (r, rec) = run(preset::sldemo(), &maneuver("passing").unwrap());
    let s = shift_times(&rec);
    assert_eq!(s.len(), 5, "{s:?}");
    let expect = [
        (2.0, 1, 2),
        (4.0, 2, 3),
        (8.0, 3, 4),
        (15.0, 4, 3),
        (21.0, 3, 4),
    ];
    for ((t, f, to), (te, fe, toe)) in s.iter().zip(expect) {
        assert_eq!((*f, *to), (fe, toe));
        assert!(
            (t - te).abs() < 0.6,
            "shift {f}->{to} at {t} s, narrative {te} s"
        );
        // Shifts happen on the chart's 0.04 s ticks.
        let k = t / 0.04;
        assert!((k - k.round()).abs() < 1e-9, "{t} is not a tick");
    }
    let before = at(&rec, 14.9).engine_speed_rpm;
    let after = at(&rec, 16.0).engine_speed_rpm;
    assert!((2400.0..2800.0).contains(&before), "{before}");
    assert!((3500.0..4100.0).contains(&after), "{after}");
    let v_up = rec.shifts[4].vehicle_speed_mps / MPS_PER_MPH;
    assert!(
        (95.0..105.0).contains(&v_up),
        "{v_up} mph at the 3->4 upshift"
    );
    assert_eq!(r.samples, 3001);
    assert_eq!(r.solver.steps, 3000);
}

/// Golden run of the benchmark preset: these are the exact tick times our ode5 reproduces.
#[test]
fn sldemo_passing_golden() {
    let (r, rec) = run(preset::sldemo(), &maneuver("passing").unwrap());
    let times: Vec<f64> = rec
        .shifts
        .iter()
        .map(|s| (s.time_s * 100.0).round() / 100.0)
        .collect();
    assert_eq!(times, vec![1.80, 4.24, 7.80, 15.08, 20.48]);
    assert!(
        (r.final_speed_mps - 55.008_910).abs() < 1e-4,
        "{}",
        r.final_speed_mps
    );
    assert!((r.distance_m - 1056.467).abs() < 1e-2, "{}", r.distance_m);
}

/// Constant full throttle violates AT1 and AT2 by small margins (ARCH-COMP).
#[test]
fn sldemo_full_throttle_exceeds_at1_and_at2_limits() {
    let (_, rec) = run(preset::sldemo(), &maneuver("full-throttle").unwrap());
    let max_mph_20 = rec
        .samples
        .iter()
        .filter(|s| s.time_s <= 20.0)
        .map(|s| s.vehicle_speed_mps / MPS_PER_MPH)
        .fold(0.0, f64::max);
    let max_rpm_10 = rec
        .samples
        .iter()
        .filter(|s| s.time_s <= 10.0)
        .map(|s| s.engine_speed_rpm)
        .fold(0.0, f64::max);
    assert!((120.0..125.0).contains(&max_mph_20), "{max_mph_20}");
    assert!((4750.0..4900.0).contains(&max_rpm_10), "{max_rpm_10}");
}

/// The paper: upshifts before ~3 s, ~6 s and ~11 s, kickdown to third at 15 s, fourth again
/// near 28 s, about 160 km/h at 30 s.
#[test]
fn seed_passing_reproduces_the_paper() {
    let (r, rec) = run(preset::seed(), &maneuver("passing").unwrap());
    let s = shift_times(&rec);
    assert_eq!(
        s.iter().map(|x| (x.1, x.2)).collect::<Vec<_>>(),
        vec![(1, 2), (2, 3), (3, 4), (4, 3), (3, 4)]
    );
    assert!(s[0].0 < 3.0, "{s:?}");
    assert!((5.0..7.0).contains(&s[1].0), "{s:?}");
    assert!((10.0..12.0).contains(&s[2].0), "{s:?}");
    assert!((15.0..15.2).contains(&s[3].0), "{s:?}");
    assert!((25.0..29.5).contains(&s[4].0), "{s:?}");
    let kmh = r.final_speed_mps * 3.6;
    assert!((kmh - 160.0).abs() < 0.05 * 160.0, "{kmh} km/h");
    assert!(r.energy.residual_rel < 1e-4, "{:?}", r.energy);
}

#[test]
fn energy_audit_closes_on_every_manoeuvre() {
    for m in crate::scenario::MANEUVERS {
        let sc = maneuver(m.name).unwrap();
        for cfg in [preset::seed(), preset::sldemo()] {
            let name = cfg.name.clone();
            let (r, _) = run(cfg, &sc);
            let e = r.energy;
            assert!(e.engine_work_j.abs() > 1e4, "{name}/{}: {e:?}", m.name);
            assert!(e.residual_rel < 1e-4, "{name}/{}: {e:?}", m.name);
            assert!(e.converter_loss_j >= 0.0 && e.driveline_damping_j >= 0.0);
        }
    }
}

#[test]
fn seed_brakes_and_converter_absorb_energy_when_braking() {
    let (r, rec) = run(preset::seed(), &maneuver("hard-braking").unwrap());
    assert!(r.energy.brake_j > 1e5, "{:?}", r.energy);
    // The manoeuvre's 440.6 N m brake is below the idle creep torque at the wheels (about
    // 505 N m from the idling engine through the stalled converter in 1st): the car slows to a
    // steady crawl against the brake, never backwards.
    let last = rec.samples.last().unwrap();
    assert!(
        last.vehicle_speed_kmh < 4.0 && last.acceleration_mps2.abs() < 0.01,
        "{last:?}"
    );
    assert!(rec.samples.iter().all(|s| s.vehicle_speed_mps >= 0.0));
}

#[test]
fn coasting_drags_the_engine_in_overrun() {
    // Throttle released at 4.8 s: the wheels drive the engine (SR > 1, negative pump torque).
    let (_, rec) = run(preset::seed(), &maneuver("coasting").unwrap());
    let s = at(&rec, 6.0);
    assert!(s.speed_ratio > 1.0, "{s:?}");
    assert!(
        s.impeller_torque_nm < 0.0 && s.traction_torque_nm < 0.0,
        "{s:?}"
    );
    // The benchmark keeps T_b >= 0.
    let (_, rec) = run(preset::sldemo(), &maneuver("coasting").unwrap());
    assert!(rec.samples.iter().all(|s| s.impeller_torque_nm >= 0.0));
}

fn scenario(duration: f64, throttle: f64, brake: f64, grade: f64) -> Scenario {
    Scenario {
        duration_s: duration,
        throttle_pct: Signal::constant(throttle),
        brake_nm: Signal::constant(brake),
        grade_pct: Signal::constant(grade),
        gear: None,
    }
}

#[test]
fn a_braked_car_at_rest_stays_at_rest() {
    for throttle in [0.0, 20.0] {
        let (r, rec) = run(preset::seed(), &scenario(10.0, throttle, 3000.0, 0.0));
        assert!(
            rec.samples.iter().all(|s| s.vehicle_speed_mps == 0.0),
            "throttle {throttle}: moved"
        );
        assert_eq!(r.distance_m, 0.0);
        // ... and the engine keeps running against the stalled converter.
        assert!(r.max_engine_speed_rpm >= 600.0);
    }
}

#[test]
fn grade_rolls_an_unbraked_car_back_but_friction_never_pushes_it() {
    // 40 % uphill, throttle closed, no brake: creep is too weak, the car rolls back.
    let (_, rec) = run(preset::seed(), &scenario(5.0, 0.0, 0.0, 40.0));
    assert!(rec.samples.last().unwrap().vehicle_speed_mps < -0.5);
    // Flat road, closed throttle: idle creep moves the car forwards, never backwards.
    let (_, rec) = run(preset::seed(), &scenario(5.0, 0.0, 0.0, 0.0));
    assert!(rec.samples.iter().all(|s| s.vehicle_speed_mps >= 0.0));
}

#[test]
fn benchmark_car_creeps_and_chatters_as_the_benchmark_does() {
    // sgn(0) = 0: no load at rest, so the idling converter creeps the car at zero throttle...
    let (r, _) = run(preset::sldemo(), &scenario(10.0, 0.0, 0.0, 0.0));
    assert!(r.final_speed_mps > 0.1, "{}", r.final_speed_mps);
    // ... and under a brake the speed chatters around zero instead of sticking.
    let (_, rec) = run(preset::sldemo(), &maneuver("hard-braking").unwrap());
    let tail: Vec<f64> = rec.samples[4000..]
        .iter()
        .map(|s| s.vehicle_speed_mps)
        .collect();
    assert!(tail.iter().any(|&v| v < 0.0) && tail.iter().any(|&v| v > 0.0));
    assert!(tail.iter().all(|v| v.abs() < 0.1));
}

/// A test car: constant engine torque `t0` N m, converter with constant K and TR = 1, one gear,
/// rigid, no road load. With K = 1000 rpm / sqrt(t0) the engine starts in equilibrium at 1000
/// rpm, the pump absorbs exactly `t0`, and the car accelerates uniformly:
/// `v(t) = t0 i_S r t / J` exactly.
fn constant_torque_car(t0: f64, solver: SolverConfig) -> VehicleConfig {
    let mut c = preset::sldemo();
    c.engine.torque_map_nm = Table2d::new(
        vec![0.0, 100.0],
        vec![0.0, 10000.0],
        vec![vec![t0, t0], vec![t0, t0]],
        Extrapolation::Clamp,
    )
    .unwrap();
    c.engine.speed_min_rpm = 1.0;
    c.engine.speed_max_rpm = 20000.0;
    let k = 1000.0 / t0.sqrt();
    c.converter.capacity_factor_rpm_per_sqrt_nm =
        Table1d::new(vec![0.0, 1.0], vec![k, k], Extrapolation::Clamp).unwrap();
    c.converter.torque_ratio =
        Table1d::new(vec![0.0, 1.0], vec![1.0, 1.0], Extrapolation::Clamp).unwrap();
    c.converter.overrun = OverrunRule::Benchmark;
    c.gearbox.ratios = vec![2.0];
    c.gearbox.final_drive_ratio = 3.0;
    c.gearbox.inertia = GearboxInertia::Lumped {
        reflected_inertia_kgm2: 5.0,
    };
    c.vehicle.road_load = RoadLoad::Coastdown {
        f0_n: 0.0,
        f1_n_per_mps: 0.0,
        f2_n_per_mps2: 0.0,
    };
    c.shift = ShiftParams {
        upshift_throttle_pct: vec![0.0],
        upshift_speed_mps: vec![vec![1e6]],
        downshift_throttle_pct: vec![0.0],
        downshift_speed_mps: vec![vec![0.0]],
        sample_period_s: 0.04,
        confirm_ticks: 2,
        reversal_delay_s: 0.0,
        initial_gear: 1,
    };
    c.solver = solver;
    c
}

#[test]
fn constant_torque_launch_is_uniform_acceleration() {
    for solver in [
        SolverConfig::FixedDormandPrince { step_s: 0.01 },
        preset::seed().solver,
    ] {
        let c = constant_torque_car(150.0, solver);
        let j = 5.0 + c.vehicle.inertia();
        let r_w = c.vehicle.wheel_radius_m;
        let (r, rec) = run(c, &scenario(20.0, 50.0, 0.0, 0.0));
        let a = 150.0 * 6.0 * r_w / j;
        for s in rec.samples.iter().step_by(250) {
            assert!((s.vehicle_speed_mps - a * s.time_s).abs() < 1e-9, "{s:?}");
            assert!((s.acceleration_mps2 - a).abs() < 1e-9);
            assert!((s.distance_m - 0.5 * a * s.time_s * s.time_s).abs() < 1e-8);
        }
        assert!(r.energy.residual_rel < 1e-9);
    }
}

#[test]
fn rolling_back_down_a_grade_matches_newton() {
    // Engine decoupled (tiny pump capacity): the car rolls back down a 10 % grade with
    // a = g sin(beta) - f0/m; friction opposes the backward motion.
    let mut c = constant_torque_car(1e-12, SolverConfig::FixedDormandPrince { step_s: 0.01 });
    let m = c.vehicle.mass_kg;
    c.vehicle.road_load = RoadLoad::Coastdown {
        f0_n: 100.0,
        f1_n_per_mps: 0.0,
        f2_n_per_mps2: 0.0,
    };
    c.vehicle.standstill = Standstill::StickSlip {
        band_mps: 0.01,
        time_constant_s: 0.02,
    };
    c.gearbox.inertia = GearboxInertia::Lumped {
        reflected_inertia_kgm2: 0.0,
    };
    let beta = (0.1f64).atan();
    let a = -(STANDARD_GRAVITY * beta.sin() * m - 100.0) / c.vehicle.inertia()
        * c.vehicle.wheel_radius_m.powi(2);
    let (_, rec) = run(c, &scenario(10.0, 0.0, 0.0, 10.0));
    let s = rec.samples.last().unwrap();
    assert!(
        (s.acceleration_mps2 - a).abs() < 1e-6,
        "{} vs {a}",
        s.acceleration_mps2
    );
    assert!(s.vehicle_speed_mps < 0.0);
}

#[test]
fn seed_fixed_and_adaptive_integrators_agree() {
    let sc = maneuver("passing").unwrap();
    // (A fixed step integrates the fast modes' states throughout; so does the adaptive run here.)
    let (ra, reca) = run_full(seed_dp(), &sc);
    let mut fixed = seed_dp();
    // In a clutch shift's inertia phase the converter's speed ratio sweeps across several
    // breakpoints of its (piecewise-linear) tables within 0.3 s; a fixed step does not land on
    // those kinks, so it converges at low order there: 0.002 s puts the synchronisation of the
    // 1-2 shift 150 us late, 0.0005 s 28 us.
    fixed.solver = SolverConfig::FixedDormandPrince { step_s: 0.0005 };
    let (rf, recf) = run(fixed, &sc);
    assert_eq!(shift_times(&reca), shift_times(&recf));
    assert!(
        (ra.final_speed_mps - rf.final_speed_mps).abs() < 1e-6 * ra.final_speed_mps,
        "{} vs {}",
        ra.final_speed_mps,
        rf.final_speed_mps
    );
    assert!((ra.distance_m - rf.distance_m).abs() < 1e-5 * ra.distance_m);
    // In gear the two agree to 0.01 rpm; inside an inertia phase the engine moves at
    // ~3000 rpm/s, so there the comparison is of the shifts' durations.
    let mut compared = 0;
    for (a, f) in reca.samples.iter().zip(&recf.samples).step_by(97) {
        if a.shift_phase == 0 && f.shift_phase == 0 {
            assert!(
                (a.engine_speed_rpm - f.engine_speed_rpm).abs() < 1e-2,
                "{a:?} {f:?}"
            );
            compared += 1;
        }
    }
    assert!(compared > 25, "{compared}");
    for (a, f) in reca.shifts.iter().zip(&recf.shifts) {
        assert!(a.duration_s > 0.3 && a.duration_s < 0.8, "{a:?}");
        assert!((a.duration_s - f.duration_s).abs() < 1e-4, "{a:?} {f:?}");
    }
}

#[test]
fn sldemo_halving_the_step_changes_little() {
    let sc = maneuver("passing").unwrap();
    let (r1, rec1) = run(preset::sldemo(), &sc);
    let mut half = preset::sldemo();
    half.solver = SolverConfig::FixedDormandPrince { step_s: 0.005 };
    let (r2, rec2) = run(half, &sc);
    assert_eq!(shift_times(&rec1), shift_times(&rec2));
    assert!((r1.final_speed_mps - r2.final_speed_mps).abs() < 1e-5);
}

#[test]
fn output_sampling_does_not_change_the_solution() {
    // The fixed-step grid is independent of the output grid: same end state, bit for bit.
    let sc = maneuver("passing").unwrap();
    let (a, _) = run(preset::sldemo(), &sc);
    let (b, rec) = run_with(
        preset::sldemo(),
        &sc,
        RunOptions {
            sample_period_s: 0.025,
            duration_s: None,
        },
    );
    assert_eq!(a.final_speed_mps, b.final_speed_mps);
    assert_eq!(rec.samples.len(), 1201);
    assert!((rec.samples[7].time_s - 0.175).abs() < 1e-12);
    // And samples between steps come from the continuous extension, close to the fine run.
    let (_, fine) = run(preset::sldemo(), &sc);
    let s = rec.samples[7];
    let lo = fine.samples[17];
    let hi = fine.samples[18];
    assert!(s.engine_speed_rpm > lo.engine_speed_rpm.min(hi.engine_speed_rpm) - 1e-6);
    assert!(s.engine_speed_rpm < lo.engine_speed_rpm.max(hi.engine_speed_rpm) + 1e-6);
}

#[test]
fn samples_cover_the_run_inclusive() {
    let sc = maneuver("passing").unwrap();
    let (r, rec) = run_with(
        preset::seed(),
        &sc,
        RunOptions {
            sample_period_s: 0.1,
            duration_s: Some(2.05),
        },
    );
    assert_eq!(r.samples, 21);
    assert_eq!(rec.samples.len(), 21);
    for (k, s) in rec.samples.iter().enumerate() {
        assert!((s.time_s - k as f64 * 0.1).abs() < 1e-12);
    }
    assert_eq!(r.duration_s, 2.05);
}

#[test]
fn previous_interpolated_inputs_jump_between_steps() {
    let sc = Scenario {
        duration_s: 3.0,
        throttle_pct: Signal::new(Interpolation::Previous, vec![[0.0, 30.0], [1.005, 90.0]]),
        brake_nm: Signal::constant(0.0),
        grade_pct: Signal::constant(0.0),
        gear: None,
    };
    for cfg in [preset::seed(), preset::sldemo()] {
        let (_, rec) = run(cfg, &sc);
        assert_eq!(at(&rec, 1.0).throttle_pct, 30.0);
        assert_eq!(at(&rec, 1.01).throttle_pct, 90.0);
    }
}

#[test]
fn bad_run_options_are_refused() {
    let model = Model::new(preset::seed()).unwrap();
    let sc = maneuver("passing").unwrap();
    for (sp, d) in [
        (0.0, None),
        (f64::NAN, None),
        (-1.0, None),
        (0.01, Some(0.0)),
        (0.01, Some(f64::INFINITY)),
    ] {
        let e = simulate(
            &model,
            &sc,
            &RunOptions {
                sample_period_s: sp,
                duration_s: d,
            },
            &mut NullRecorder,
        )
        .unwrap_err();
        assert!(matches!(e, SimError::Invalid(_)), "{e}");
    }
}

#[test]
fn models_are_send_and_sync() {
    fn check<T: Send + Sync>() {}
    check::<Model>();
    check::<Scenario>();
}

#[test]
fn column_names_and_getters_agree() {
    assert_eq!(SAMPLE_COLUMNS.len(), SIGNAL_COLUMNS.len());
    for (c, m) in SAMPLE_COLUMNS.iter().zip(SIGNAL_COLUMNS) {
        assert_eq!(c.name, *m);
    }
}

fn seed_with_lockup() -> VehicleConfig {
    let mut c = preset::seed();
    c.lockup = Some(crate::control::lockup::LockupParams {
        capacity_nm: 500.0,
        min_gear: 3,
        engage_speed_mps: vec![1e3, 1e3, 20.0, 22.0],
        release_speed_mps: vec![0.0, 0.0, 15.0, 17.0],
        max_throttle_pct: 70.0,
        release_brake_nm: 10.0,
        engage_ramp_s: 1.0,
        release_ramp_s: 0.2,
        shift_delay_s: 0.5,
    });
    c
}

#[test]
fn lockup_locks_in_top_gear_and_opens_on_kickdown() {
    let (r, rec) = run(seed_with_lockup(), &maneuver("passing").unwrap());
    let locked: Vec<&Sample> = rec.samples.iter().filter(|s| s.lockup_locked).collect();
    assert!(!locked.is_empty(), "never locked");
    let first = locked[0].time_s;
    let last = locked[locked.len() - 1].time_s;
    assert!(first > 5.5 && first < 12.0, "locked first at {first}");
    assert!(last < 15.1, "still locked after the kickdown at {last}");
    for s in &locked {
        // Bridged converter: pump and turbine turn together.
        assert!(
            (s.engine_speed_rpm - s.turbine_speed_rpm).abs() < 1e-6,
            "{s:?}"
        );
        assert!(s.lockup_torque_nm.abs() <= 500.0 + 1e-6);
        assert!(s.gear >= 3 && s.vehicle_speed_mps > 15.0, "{s:?}");
    }
    assert!(r.energy.clutch_j > 0.0, "{:?}", r.energy);
    assert!(r.energy.residual_rel < 1e-4, "{:?}", r.energy);
    // Locking saves the converter's slip loss compared with the open converter.
    let (open, _) = run(preset::seed(), &maneuver("passing").unwrap());
    assert!(r.energy.converter_loss_j + r.energy.clutch_j < open.energy.converter_loss_j);
}

#[test]
fn lockup_releases_when_braking_and_audit_closes_on_every_manoeuvre() {
    for m in crate::scenario::MANEUVERS {
        let (r, rec) = run(seed_with_lockup(), &maneuver(m.name).unwrap());
        assert!(r.energy.residual_rel < 1e-4, "{}: {:?}", m.name, r.energy);
        if m.name == "hard-braking" {
            assert!(rec
                .samples
                .iter()
                .filter(|s| s.time_s > 10.1)
                .all(|s| !s.lockup_locked));
        }
    }
}

#[test]
fn a_prescribed_gear_signal_overrides_the_shift_map() {
    let model = Model::new(crate::preset::by_name("compact").unwrap()).unwrap();
    let cycle = crate::scenario::cycle::Cycle::builtin("hwfet").unwrap();
    let gear = Signal::new(
        Interpolation::Previous,
        vec![[0.0, 1.0], [20.0, 2.0], [40.0, 3.0]],
    );
    let opts = RunOptions {
        duration_s: Some(80.0),
        ..RunOptions::default()
    };
    let mut rec = MemoryRecorder::default();
    let r = simulate_cycle_with_gears(&model, &cycle, Some(&gear), &opts, &mut rec).unwrap();
    assert_eq!(r.shift_count, 2);
    assert_eq!(rec.shifts[0].to_gear, 2);
    assert!((rec.shifts[0].time_s - 20.0).abs() < 1e-9);
    assert!((rec.shifts[1].time_s - 40.0).abs() < 1e-9);
    assert!(rec.samples.iter().all(|s| s.gear <= 3));
    let bad = Signal::new(Interpolation::Previous, vec![[0.0, 1.0], [20.0, 7.0]]);
    let err = simulate_cycle_with_gears(&model, &cycle, Some(&bad), &opts, &mut rec).unwrap_err();
    assert!(err.to_string().contains("gear.points[1]"), "{err}");
}

mod shift_clutches {
    use super::*;
    use crate::scenario::cycle::Cycle;

    fn udds(config: VehicleConfig) -> (RunResult, MemoryRecorder) {
        let model = Model::new(config).unwrap();
        let mut rec = MemoryRecorder::default();
        let cycle = Cycle::builtin("udds").unwrap();
        let r = simulate_cycle(&model, &cycle, &RunOptions::default(), &mut rec).unwrap();
        (r, rec)
    }

    #[test]
    fn the_audit_closes_with_clutch_losses_and_fuel_over_udds() {
        // On Dormand-Prince at 1e-6 (the preset's Rosenbrock method at rtol 5e-4 closes the
        // audit to about 1e-3, the quadratures' own error: README "Speed").
        let (r, rec) = udds(preset::compact_dormand_prince());
        let e = &r.energy;
        assert!(e.residual_rel < 1e-4, "{e:?}");
        // Ticks that decide nothing cost no steps (79 500 without the tyre model when every
        // tick stopped the integrator; the tyre's slip mode adds about 17 000 to the 45 000),
        // and the shifts still start on the chart's ticks.
        assert!(r.solver.steps < 70_000, "{:?}", r.solver);
        for s in &rec.shifts {
            let k = s.time_s / 0.04;
            assert!((k - k.round()).abs() < 1e-6, "{s:?}");
        }
        assert!(e.shift_clutch_j > 1e4, "{e:?}");
        assert!(e.clutch_j > 0.0, "{e:?}");
        // The fuel level: chemical energy = shaft work + engine heat, with a plausible
        // engine efficiency.
        let fuel = r.fuel.as_ref().unwrap();
        assert!((e.fuel_energy_j - fuel.fuel_energy_j).abs() < 1e-6 * e.fuel_energy_j);
        assert!(
            (e.fuel_energy_j - e.engine_work_j - e.engine_loss_j).abs() < 1e-6 * e.fuel_energy_j
        );
        let eff = e.engine_work_j / e.fuel_energy_j;
        assert!(eff > 0.1 && eff < 0.35, "{eff}");
        // Every shift took time, dissipated energy in the clutches, and its parts add up.
        assert_eq!(rec.shifts.len(), r.shift_count);
        let sum: f64 = rec.shifts.iter().map(|s| s.clutch_energy_j).sum();
        assert!(
            (sum - e.shift_clutch_j).abs() < 1e-6 * e.shift_clutch_j,
            "{sum} vs {e:?}"
        );
        for s in &rec.shifts {
            assert!(s.duration_s > 0.0 && s.duration_s < 1.6, "{s:?}");
            assert!(s.clutch_energy_j >= 0.0, "{s:?}");
            assert!(s.peak_jerk_mps3.is_finite(), "{s:?}");
        }
    }

    #[test]
    fn the_gear_column_changes_when_the_oncoming_clutch_sticks() {
        let (_, rec) = run(preset::seed(), &maneuver("passing").unwrap());
        let first = rec.shifts[0];
        let changed = rec
            .samples
            .iter()
            .find(|s| s.gear == 2)
            .map(|s| s.time_s)
            .unwrap();
        let end = first.time_s + first.duration_s;
        assert!(
            changed >= end - 1e-9 && changed < end + 0.011,
            "{changed} vs {end}"
        );
        // Torque phase, then inertia phase, then in gear.
        let phases: Vec<u8> = rec
            .samples
            .iter()
            .filter(|s| s.time_s >= first.time_s && s.time_s <= end + 0.05)
            .map(|s| s.shift_phase)
            .collect();
        let mut order = phases.clone();
        order.dedup();
        assert_eq!(order, vec![1, 2, 0], "{phases:?}");
        // In the inertia phase the engine slows down: the upshift pulls it to the new gear.
        let before = at(&rec, first.time_s).engine_speed_rpm;
        let after = at(&rec, end + 0.02).engine_speed_rpm;
        assert!(after < before - 500.0, "{before} -> {after}");
    }

    #[test]
    fn a_longer_inertia_phase_makes_a_longer_softer_shift() {
        let mut soft = preset::seed();
        if let Some(c) = soft.shift_clutches.as_mut() {
            c.inertia_phase_s = 0.7;
        }
        let (_, fast) = run(preset::seed(), &maneuver("passing").unwrap());
        let (_, slow) = run(soft, &maneuver("passing").unwrap());
        let (a, b) = (fast.shifts[0], slow.shifts[0]);
        assert!(b.duration_s > a.duration_s + 0.2, "{a:?} {b:?}");
        // A slower slip heats the on-coming clutch longer (the converter keeps pulling).
        assert!(b.clutch_energy_j > a.clutch_energy_j, "{a:?} {b:?}");
    }

    #[test]
    fn a_kickdown_hands_over_after_synchronisation() {
        let (_, rec) = run(preset::seed(), &maneuver("passing").unwrap());
        let kd = rec
            .shifts
            .iter()
            .find(|s| s.to_gear < s.from_gear)
            .copied()
            .unwrap();
        // After the new gear has synchronised the on-coming clutch holds while the off-going one
        // lets go of its torque: phase 1 again, with both clutches carrying torque.
        let after: Vec<&Sample> = rec
            .samples
            .iter()
            .filter(|s| s.time_s > kd.time_s + 0.2 && s.time_s < kd.time_s + kd.duration_s)
            .collect();
        let handover: Vec<&&Sample> = after.iter().filter(|s| s.shift_phase == 1).collect();
        assert!(!handover.is_empty(), "no hand-over phase");
        assert!(handover
            .iter()
            .all(|s| s.gear_clutch_nm > 0.0 && s.oncoming_clutch_nm > 0.0));
        // Smooth: the acceleration does not step when the gear is caught.
        assert!(kd.peak_jerk_mps3 < 20.0, "{kd:?}");
    }

    #[test]
    fn the_benchmark_keeps_its_instant_ratio_change() {
        let (r, rec) = run(preset::sldemo(), &maneuver("passing").unwrap());
        assert!(rec.shifts.iter().all(|s| s.duration_s == 0.0));
        assert_eq!(r.energy.shift_clutch_j, 0.0);
    }

    #[test]
    fn a_shift_at_standstill_is_only_the_hand_over() {
        // The shift mechanics alone: no parasitic losses, a warm engine.
        let mut c = preset::by_name("compact").unwrap();
        c.lockup = None;
        c.losses = None;
        c.engine.thermal = None;
        let sc = Scenario {
            duration_s: 3.0,
            throttle_pct: Signal::constant(0.0),
            brake_nm: Signal::constant(2000.0),
            grade_pct: Signal::constant(0.0),
            gear: Some(Signal::new(
                Interpolation::Previous,
                vec![[0.0, 2.0], [1.0, 1.0]],
            )),
        };
        let (r, rec) = run(c, &sc);
        // Nothing turns, so there is (almost) nothing to synchronise: what remains is the
        // downshift's hand-over after synchronisation (torque_phase_s), with next to no loss.
        assert_eq!(rec.shifts.len(), 1);
        let sh = rec.shifts[0];
        let tq = preset::by_name("compact")
            .unwrap()
            .shift_clutches
            .unwrap()
            .torque_phase_s;
        assert!(sh.duration_s < tq + 0.05, "{sh:?}");
        assert!(sh.clutch_energy_j < 10.0, "{sh:?}");
        assert_eq!(r.final_gear, 1);
        assert!(r.final_speed_mps.abs() < 1e-12);
        assert!(r.energy.residual_rel < 1e-4);
    }

    #[test]
    fn a_lumped_gearbox_needs_a_turbine_inertia_that_fits() {
        let mut c = preset::seed();
        if let Some(s) = c.shift_clutches.as_mut() {
            s.turbine_inertia_kgm2 = None;
        }
        let e = Model::new(c).unwrap_err().to_string();
        assert!(e.contains("shift_clutches.turbine_inertia_kgm2"), "{e}");
        let mut c = preset::seed();
        if let Some(s) = c.shift_clutches.as_mut() {
            s.turbine_inertia_kgm2 = Some(1.0);
        }
        let e = Model::new(c).unwrap_err().to_string();
        assert!(e.contains("in gear 1"), "{e}");
    }
}

mod tyre {
    use super::*;

    /// `seed` and `compact` on Dormand-Prince ([`seed_dp`], [`preset::compact_dormand_prince`]):
    /// the audit is checked to 1e-6.
    fn launch(name: &str, throttle: f64) -> (Model, RunResult, MemoryRecorder) {
        let config = match name {
            "seed" => seed_dp(),
            "compact" => preset::compact_dormand_prince(),
            _ => preset::by_name(name).unwrap(),
        };
        let model = Model::new(config).unwrap();
        let mut rec = MemoryRecorder::default();
        let sc = scenario(6.0, throttle, 0.0, 0.0);
        let r = simulate(&model, &sc, &RunOptions::default(), &mut rec).unwrap();
        (model, r, rec)
    }

    fn peak_acceleration(rec: &MemoryRecorder) -> f64 {
        rec.samples
            .iter()
            .map(|s| s.acceleration_mps2)
            .fold(f64::MIN, f64::max)
    }

    /// A full-throttle launch is held to `mu g psi / (1 + mu h/L)` (drag is small at launch).
    #[test]
    fn a_full_throttle_launch_is_grip_limited() {
        for name in ["seed", "compact"] {
            let (model, r, rec) = launch(name, 100.0);
            let limit = model.grip_limit_mps2().unwrap();
            let t = model.config().tyre.as_ref().unwrap();
            let expect = t.peak_mu * 0.6 * STANDARD_GRAVITY / (1.0 + t.peak_mu * 0.21);
            assert!(
                (limit - expect).abs() < 1e-3 * expect,
                "{name}: {limit} vs {expect}"
            );
            let a = peak_acceleration(&rec);
            assert!(
                a <= limit * 1.001,
                "{name}: {a} above the grip limit {limit}"
            );
            if name == "seed" {
                assert!(
                    a >= limit * 0.97,
                    "{name}: {a} well under the grip limit {limit}"
                );
            }
            assert!(r.energy.residual_rel < 1e-6, "{name}: {:?}", r.energy);
            assert!(r.energy.tyre_slip_j > 0.0, "{name}");
        }
    }

    #[test]
    fn the_wheels_spin_when_the_torque_exceeds_the_grip() {
        let (model, _, rec) = launch("seed", 100.0);
        let (peak_slip, _) = model.config().tyre.as_ref().unwrap().peak();
        let max_slip = rec
            .samples
            .iter()
            .map(|s| s.wheel_slip)
            .fold(f64::MIN, f64::max);
        assert!(max_slip > 2.0 * peak_slip, "{max_slip} vs peak {peak_slip}");
        // A gentle start stays on the rising branch.
        let (_, _, rec) = launch("compact", 20.0);
        let max_slip = rec.samples.iter().map(|s| s.wheel_slip).fold(0.0, f64::max);
        assert!(max_slip > 0.0 && max_slip < peak_slip, "{max_slip}");
    }

    #[test]
    fn seed_at_sixty_percent_stays_within_the_grip() {
        let (model, r, rec) = launch("seed", 60.0);
        let limit = model.grip_limit_mps2().unwrap();
        let a = peak_acceleration(&rec);
        assert!(a <= limit * 1.001, "{a} vs {limit}");
        assert!(r.energy.residual_rel < 1e-6, "{:?}", r.energy);
    }

    #[test]
    fn without_a_tyre_table_nothing_slips_and_no_tyre_loss_is_booked() {
        let mut c = preset::by_name("seed").unwrap();
        c.tyre = None;
        let (r, rec) = run(c, &scenario(6.0, 100.0, 0.0, 0.0));
        assert_eq!(r.energy.tyre_slip_j, 0.0);
        assert!(rec.samples.iter().all(|s| s.wheel_slip == 0.0));
        assert!(peak_acceleration(&rec) > 6.0);
    }

    #[test]
    fn a_tyre_needs_wheel_inertia() {
        let mut c = preset::by_name("seed").unwrap();
        c.vehicle.wheel_inertia_kgm2 = 0.0;
        let e = Model::new(c).unwrap_err();
        assert_eq!(e.field, "vehicle.wheel_inertia_kgm2");
        let mut c = preset::by_name("compact").unwrap();
        c.tyre.as_mut().unwrap().peak_mu = -1.0;
        assert_eq!(Model::new(c).unwrap_err().field, "tyre.peak_mu");
    }
}

/// The reduced fast modes against the full states at a tight tolerance.
mod fast_modes {
    use super::*;
    use crate::scenario::cycle::Cycle;

    fn tight(mut config: VehicleConfig) -> VehicleConfig {
        config.solver = SolverConfig::AdaptiveDormandPrince {
            rtol: 1e-9,
            atol: 1e-9,
            initial_step_s: 1e-4,
            max_step_s: 0.05,
            min_step_s: 1e-12,
        };
        config
    }

    fn cycle_run(model: &Model) -> RunResult {
        cycle_run_rec(model).0
    }

    fn cycle_run_rec(model: &Model) -> (RunResult, MemoryRecorder) {
        let cycle = Cycle::builtin("udds").unwrap();
        let opts = RunOptions {
            sample_period_s: 1.0,
            ..Default::default()
        };
        let mut rec = MemoryRecorder::default();
        let r = simulate_cycle(model, &cycle, &opts, &mut rec).unwrap();
        (r, rec)
    }

    /// On `compact`'s former solver, Dormand-Prince at 1e-6 ([`preset::compact_dormand_prince`]):
    /// the reduction is made for an explicit method, whose steps the fast modes bound.
    #[test]
    fn compact_udds_reduced_agrees_with_the_full_model() {
        let (reduced, reduced_rec) = cycle_run_rec(
            &Model::new(preset::compact_dormand_prince())
                .unwrap()
                .with_fast_modes(FastModes::Reduced),
        );
        let (full, full_rec) = cycle_run_rec(
            &Model::new(tight(preset::compact()))
                .unwrap()
                .with_fast_modes(FastModes::Full),
        );
        let preset_full = cycle_run(
            &Model::new(preset::compact_dormand_prince())
                .unwrap()
                .with_fast_modes(FastModes::Full),
        );
        let (fr, ff) = (
            reduced.fuel.as_ref().unwrap().fuel_g,
            full.fuel.as_ref().unwrap().fuel_g,
        );
        let (tr, tf) = (reduced.trace.unwrap(), full.trace.unwrap());
        eprintln!(
            "UDDS: fuel {fr:.3} vs {ff:.3} g ({:+.3} %), shifts {} vs {}, RMSE {:.4} vs {:.4} km/h, \
             distance {:+.4} %, steps {} (full at the preset's tolerance {}), residual {:.1e}",
            100.0 * (fr / ff - 1.0),
            reduced.shift_count,
            full.shift_count,
            tr.speed_rmse_kmh,
            tf.speed_rmse_kmh,
            100.0 * (reduced.distance_m / full.distance_m - 1.0),
            reduced.solver.steps,
            preset_full.solver.steps,
            reduced.energy.residual_rel
        );
        // Measured: fuel +0.016 %, 80 = 80 shifts, RMSE 0.2559 vs 0.2557 km/h, distance
        // +0.0001 % (before the driveline ran ahead of the body by the slip: -0.06 %, 80 = 80);
        // with the driver's gain continuous through the coupling point: fuel -0.029 %, 80 vs
        // 78 shifts, RMSE 0.2560 vs 0.2559 km/h, distance +0.0002 %.
        assert!((fr / ff - 1.0).abs() < 5e-4, "fuel {fr} vs {ff}");
        // The rule: shift counts within 2 and every shift in both within 3 ticks but
        // UDDS's knife-edge pair (the reduced run makes it, the full one at 1e-9 does not).
        use crate::simulation::shift_agreement::{unmatched, UDDS_KNIFE_EDGE};
        assert!(reduced.shift_count.abs_diff(full.shift_count) <= 2);
        let off = unmatched(&reduced_rec, &full_rec, 3.0, &UDDS_KNIFE_EDGE);
        assert!(off.is_empty(), "shifts of one run only: {off:?}");
        assert!(tr.speed_rmse_kmh <= tf.speed_rmse_kmh + 0.005);
        assert!((reduced.distance_m / full.distance_m - 1.0).abs() < 1e-4);
        assert!(reduced.energy.residual_rel < 1e-6, "{:?}", reduced.energy);
        assert!(10 * reduced.solver.steps < 7 * preset_full.solver.steps);
    }

    #[test]
    fn passing_reduced_agrees_with_the_full_model() {
        let sc = maneuver("passing").unwrap();
        for (name, config) in [
            ("seed", seed_dp()),
            ("compact", preset::compact_dormand_prince()),
        ] {
            let (r, rec) = run_reduced(config.clone(), &sc);
            let (f, recf) = run_full(tight(config.clone()), &sc);
            let (p, _) = run_full(config, &sc);
            let dt = shift_times(&rec)
                .iter()
                .zip(shift_times(&recf))
                .map(|(a, b)| {
                    assert_eq!((a.1, a.2), (b.1, b.2), "{name}");
                    (a.0 - b.0).abs()
                })
                .fold(0.0, f64::max);
            // The traction torque sample by sample, away from the shifts (0.5 s after each
            // start, in either run: the shifts' own transients at times up to dt apart).
            let near_shift = |t: f64| {
                shift_times(&rec)
                    .iter()
                    .chain(&shift_times(&recf))
                    .any(|s| t >= s.0 - 0.05 && t <= s.0 + 0.5)
            };
            let dev = rec
                .samples
                .iter()
                .zip(&recf.samples)
                .filter(|(a, _)| !near_shift(a.time_s))
                .map(|(a, b)| {
                    (
                        (a.traction_torque_nm - b.traction_torque_nm).abs(),
                        a.time_s,
                    )
                })
                .fold((0.0, 0.0), |m, x| if x.0 > m.0 { x } else { m });
            let (dev, dev_t) = dev;
            eprintln!(
                "{name} passing: final speed {:+.4} %, distance {:+.4} %, shift times within {:.4} s, \
                 traction within {dev:.1} N m away from shifts (at {dev_t:.2} s), steps {} (full {}), \
                 residual {:.1e}",
                100.0 * (r.final_speed_mps / f.final_speed_mps - 1.0),
                100.0 * (r.distance_m / f.distance_m - 1.0),
                dt,
                r.solver.steps,
                p.solver.steps,
                r.energy.residual_rel
            );
            assert_eq!(r.shift_count, f.shift_count, "{name}");
            // Measured: seed within 0.04 s (one chart tick), +0.017 % final speed, +0.032 %
            // distance; compact 0 s, +0.009 %, +0.013 % (before the driveline ran ahead of the
            // body by the slip: 0.08 s, -0.25 %, -0.13 %; 0.12 s, -0.65 %, -0.56 %). The
            // traction torque differs most (about 100 N m of 1200) in the kickdown's throttle
            // rise just before 15 s, a transient of the full states the reduced ones follow
            // quasi-statically.
            assert!(dt <= 0.05, "{name}: shift times {dt} s apart");
            assert!((r.final_speed_mps / f.final_speed_mps - 1.0).abs() < 1e-3);
            assert!((r.distance_m / f.distance_m - 1.0).abs() < 1e-3);
            assert!(
                dev < 130.0,
                "{name}: traction torque {dev} N m apart at {dev_t} s"
            );
            assert!(r.energy.residual_rel < 1e-6, "{name}: {:?}", r.energy);
            assert!(r.solver.steps < p.solver.steps, "{name}");
        }
    }
}

/// Step counts pinned: a change of the loop, the solver or the fast modes that moves them shows
/// here first (re-pin with the reason).
/// The driver's command (throttle, brake and the engine torque asked for) is continuous in
/// the state where the converter's speed ratio crosses 1: `compact`'s coast ratio `1 / 0.987`
/// beyond the coupling point made the feed-forward gain, and with it the command, jump by 1.3 %
/// there, which made the lock-up clutch chatter near sync on US06.
#[test]
fn the_drivers_command_is_continuous_through_the_coupling_point() {
    let m = Model::new(preset::compact()).unwrap();
    let p = &m.config.driver;
    let trace = Signal::constant(15.0);
    let w_e = 2000.0 / crate::units::RPM_PER_RAD_S;
    // The car slower than the trace (throttle), at it and faster (brake).
    for v in [13.0, 15.0, 17.0] {
        for gear in 1..=m.overall_ratio.len() {
            let command = |sr: f64| {
                let mut y = [0.0; NX];
                y[idx::W_E] = w_e;
                y[idx::W_T] = w_e * sr;
                y[idx::V_B] = v;
                let mut h = Hints::default();
                let tc = m.converter.torques(w_e, w_e * sr, &mut h.converter);
                let view = m.driver_view(p, &trace, 1.0, &y, gear, &tc, &mut h);
                let mut col = 0;
                let (c, _) = driver::law(p, &view, 0.0, |te| {
                    throttle_from(&m.torque_inverse, 2000.0, te, &mut col)
                });
                (
                    view.torque_gain,
                    c.throttle_pct,
                    c.brake_nm,
                    c.engine_torque_nm,
                )
            };
            let (below, at, above) = (command(1.0 - 1e-9), command(1.0), command(1.0 + 1e-9));
            for (a, b) in [(below, at), (at, above)] {
                let d = [a.0 - b.0, a.1 - b.1, a.2 - b.2, a.3 - b.3];
                assert!(
                    d.iter().all(|d| d.abs() < 1e-6),
                    "v {v} gear {gear}: (gain, throttle %, brake N m, engine N m) {a:?} -> {b:?}"
                );
            }
        }
    }
}

#[test]
fn step_counts_are_pinned() {
    let sc = maneuver("passing").unwrap();
    assert_eq!(run(preset::sldemo(), &sc).0.solver.steps, 3000);
    // 5536 -> 5585 when the reduced driveline ran ahead of the body by the tyre's slip (the
    // rim lead's renewals, the reductions only where they start on the full solution).
    // The seed car on Dormand-Prince ([`seed_dp`], the preset's solver until it moved to the
    // Rosenbrock method).
    assert_eq!(run_reduced(seed_dp(), &sc).0.solver.steps, 5585);
    assert_eq!(run(seed_dp(), &sc).0.solver.steps, 18037);
    // The preset: Rosenbrock at rtol 3e-5, restarted at every discontinuity. 537 -> 538 when
    // the stages moved to the transformed variables (the same method, rounded differently: the
    // step-size controller amplifies the round-off to the tolerance's size).
    assert_eq!(run(preset::seed(), &sc).0.solver.steps, 538);
    // 523 -> 581 when the reduced fast modes restarted the step size at excitations too (the
    // one rule; a renewal of the tyre's rim lead is no excitation and restarts nothing), then
    // 583 with the transformed stages, 579 when events were located by the Illinois method
    // instead of bisection (the same bracket to the last bit, or a few ulp from it where the
    // root function is flat to round-off; the restarted step sizes amplify that).
    assert_eq!(run_reduced(preset::seed(), &sc).0.solver.steps, 579);
    let cycle = crate::scenario::cycle::Cycle::builtin("udds").unwrap();
    let udds_steps = |config: VehicleConfig, fast: FastModes| {
        let model = Model::new(config).unwrap().with_fast_modes(fast);
        let r = simulate_cycle(&model, &cycle, &RunOptions::default(), &mut NullRecorder).unwrap();
        r.solver.steps
    };
    // The compact car on Dormand-Prince at 1e-6 ([`preset::compact_dormand_prince`], the
    // preset's solver until it moved to the Rosenbrock method). 61510 -> 61688 when compact got
    // its losses and cold start, 61487 when the driver's feed-forward gain became continuous
    // through the converter's coupling point (each of these four counts moved with it), 60006
    // when the held car stood exactly at rest (the stops' ring-down gone; each count moved: alone
    // that change gave 60248, 40764, 12672 and 13568 on the model before the continuous gain).
    let dp = preset::compact_dormand_prince();
    assert_eq!(udds_steps(dp.clone(), FastModes::Full), 60006);
    // 34006 before compact's losses and cold start, 34102 after; 42240 when the reduced driveline
    // ran ahead of the body by the slip (reductions only where they start on the full solution),
    // 42199 with the continuous gain.
    assert_eq!(udds_steps(dp, FastModes::Reduced), 40709);
    // The preset: Rosenbrock at rtol 5e-4, restarted at every discontinuity. 14234 -> 14209 and
    // 15270 -> 15201 with the continuous gain.
    assert_eq!(udds_steps(preset::compact(), FastModes::Full), 12534);
    assert_eq!(udds_steps(preset::compact(), FastModes::Reduced), 13486);
}

/// The switches between the full and the reduced fast modes are consistent: the full states
/// start on the reduced solution (the driveline ahead of the body by the quasi-steady slip, the
/// twist at the transmitted torque), and a reduction is taken only where the reduced solution
/// starts on the full one, so no output steps there (before the fix the expansions stepped by
/// up to 100 N m, 0.26 m/s^2 and 44 rpm at the turbine).
mod fast_mode_switches {
    use super::*;
    use crate::scenario::cycle::Cycle;
    use crate::simulation::plant::probe;

    /// The largest steps at the switches into the reduced states, at the renewal of the rim
    /// lead an expansion starts with, and at the expansion proper (from the renewed state to
    /// the full states), each `[traction N m, acceleration m/s^2, engine rpm, turbine rpm]`,
    /// and the number of switches.
    fn jumps(name: &str) -> ([[f64; 4]; 3], usize) {
        let switches = probe::take();
        let mut worst = [[0.0f64; 4]; 3];
        let mut worst_at = [0.0; 3];
        let step = |a: &Sample, b: &Sample| {
            [
                b.traction_torque_nm - a.traction_torque_nm,
                b.acceleration_mps2 - a.acceleration_mps2,
                b.engine_speed_rpm - a.engine_speed_rpm,
                b.turbine_speed_rpm - a.turbine_speed_rpm,
            ]
        };
        for s in &switches {
            let parts = if s.expand {
                [(1, &s.before, &s.renewed), (2, &s.renewed, &s.after)]
            } else {
                [(0, &s.before, &s.after), (0, &s.before, &s.after)]
            };
            for (k, a, b) in parts {
                let d = step(a, b);
                if d[0].abs() > worst[k][0] {
                    worst_at[k] = s.t;
                }
                for (w, d) in worst[k].iter_mut().zip(d) {
                    *w = w.max(d.abs());
                }
            }
        }
        for ((dir, w), t) in ["reduce", "renew", "expand"]
            .iter()
            .zip(worst)
            .zip(worst_at)
        {
            eprintln!(
                "{name}: {} switches; {dir}: traction {:.2} N m (at {t:.2} s), acceleration \
                 {:.4} m/s2, engine {:.2} rpm, turbine {:.2} rpm",
                switches.len(),
                w[0],
                w[1],
                w[2],
                w[3]
            );
        }
        (worst, switches.len())
    }

    fn assert_small(name: &str, (worst, n): ([[f64; 4]; 3], usize)) {
        assert!(n >= 8, "{name}: {n} switches");
        // Into the reduced states: within the tolerances the switch checks (15 N m, 0.03 m/s^2).
        let [r, l, e] = worst;
        assert!(
            r[0] <= 15.0 && r[1] <= 0.03,
            "{name}: reductions step by {r:?}"
        );
        assert!(r[2] < 2.0 && r[3] < 2.0, "{name}: reductions step by {r:?}");
        // The rim lead's renewal an expansion starts with: the reduced solution's own step at
        // every renewal, the lead held over a step having drifted from the quasi-steady slip
        // (by up to a few mm/s in a long step; 1e-3 m/s is the drift that starts a renewal at a
        // step's start). Its torque step is that drift times `i_S^2 dT_t/dw_t / r_w`, largest in
        // first gear near the converter's coupling point, where the pump torque tapers to zero
        // over 0.95 < SR < 1 (`compact` UDDS at 1271.44 s, first gear, 55 % throttle, SR 0.977:
        // the rim 4 mm/s slower, the turbine 1.4 rpm, 9.7 N m, 0.025 m/s^2). Bounded by the
        // steps a reduction may make.
        assert!(
            l[0] <= 15.0 && l[1] <= 0.03,
            "{name}: renewals step by {l:?}"
        );
        assert!(l[2] < 5.0 && l[3] < 5.0, "{name}: renewals step by {l:?}");
        // Back to the full states: the full states start on the reduced solution.
        assert!(
            e[0] < 5.0 && e[1] < 0.015,
            "{name}: expansions step by {e:?}"
        );
        assert!(e[2] < 5.0 && e[3] < 5.0, "{name}: expansions step by {e:?}");
    }

    #[test]
    fn seed_passing_switches_without_a_step() {
        probe::take();
        run_reduced(preset::seed(), &maneuver("passing").unwrap());
        assert_small("seed passing", jumps("seed passing"));
    }

    #[test]
    fn compact_udds_switches_without_a_step() {
        probe::take();
        let model = Model::new(preset::compact())
            .unwrap()
            .with_fast_modes(FastModes::Reduced);
        let cycle = Cycle::builtin("udds").unwrap();
        simulate_cycle(&model, &cycle, &RunOptions::default(), &mut NullRecorder).unwrap();
        assert_small("compact UDDS", jumps("compact UDDS"));
    }
}

/// The held car comes to rest exactly ([`Plant::come_to_rest`](super::plant)): once its body
/// has stopped it stands still, speeds and twist rate exactly zero, instead of rocking on the
/// tyre's relaxation spring and the driveline's twist; the audit closes across it; and when the
/// brake cannot hold the drive the wheels break away.
mod held_at_rest {
    use super::*;
    use crate::scenario::cycle::Cycle;

    fn udds(config: VehicleConfig, duration: f64) -> (RunResult, MemoryRecorder) {
        let model = Model::new(config).unwrap();
        let mut rec = MemoryRecorder::default();
        let cycle = Cycle::builtin("udds").unwrap();
        let opts = RunOptions {
            duration_s: Some(duration),
            ..Default::default()
        };
        let r = simulate_cycle(&model, &cycle, &opts, &mut rec).unwrap();
        (r, rec)
    }

    #[test]
    fn a_held_car_stands_exactly_still() {
        for (name, config, residual) in [
            ("Rosenbrock", preset::compact(), 5e-3),
            ("Dormand-Prince", preset::compact_dormand_prince(), 1e-4),
        ] {
            let (r, rec) = udds(config, 170.0);
            assert!(r.energy.residual_rel < residual, "{name}: {:?}", r.energy);
            // Held from the start (at rest at once) and after the stop at 125 s (the body
            // stops within about 0.2 s of the hold).
            let still = |s: &&Sample| s.time_s < 19.0 || (s.time_s > 125.5 && s.time_s < 162.0);
            let held: Vec<&Sample> = rec.samples.iter().filter(still).collect();
            assert!(held.len() > 1000, "{name}");
            for s in held {
                assert_eq!(s.vehicle_speed_mps, 0.0, "{name}: {s:?}");
                assert_eq!(s.acceleration_mps2, 0.0, "{name}: {s:?}");
                assert_eq!(s.turbine_speed_rpm, 0.0, "{name}: {s:?}");
                assert_eq!(s.brake_nm, 1500.0, "{name}: {s:?}");
            }
            // It drives off again and follows the trace.
            assert!(at(&rec, 30.0).vehicle_speed_mps > 3.0, "{name}");
            assert!(at(&rec, 140.0).engine_speed_rpm > 600.0, "{name}");
        }
    }

    #[test]
    fn the_wheels_break_away_when_the_brake_cannot_hold() {
        // A hold brake weaker than the converter's creep at idle: the held car creeps off.
        let mut config = preset::compact();
        config.driver.hold_brake_nm = 30.0;
        let (r, rec) = udds(config, 19.0);
        assert!(r.energy.residual_rel < 5e-3, "{:?}", r.energy);
        let last = rec.samples.last().unwrap();
        assert_eq!(last.brake_nm, 30.0, "{last:?}");
        assert!(last.vehicle_speed_mps > 0.01, "{last:?}");
    }
}
