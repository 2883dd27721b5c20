use super::*;
use crate::powertrain::thermal::ThermalParams;
use crate::preset;
use crate::scenario::cycle::Cycle;
use crate::simulation::{
    simulate_cycle, MemoryRecorder, Model, NullRecorder, RunOptions, RunResult,
};

/// Quasi-static and dynamic results of `config` over `cycle`.
fn both(config: &VehicleConfig, cycle: &str) -> (RunResult, RunResult) {
    let cy = Cycle::builtin(cycle).unwrap();
    let q = simulate_cycle_quasi_static(
        &QuasiCar::new(config).unwrap(),
        &cy,
        None,
        &mut NullRecorder,
    )
    .unwrap();
    let d = simulate_cycle(
        &Model::new(config.clone()).unwrap(),
        &cy,
        &RunOptions {
            sample_period_s: 1.0,
            duration_s: None,
        },
        &mut NullRecorder,
    )
    .unwrap();
    (q, d)
}

fn fuel_g(r: &RunResult) -> f64 {
    r.fuel.as_ref().unwrap().fuel_g
}

/// The target of issue 11: the quasi-static fuel within 2 % of the dynamic model's on UDDS,
/// HWFET, US06 and WLTC. Measured (compact): +1.16 / +0.08 / -0.56 / +0.13 %.
#[test]
fn compact_fuel_is_within_two_percent_of_the_dynamic_model() {
    let c = preset::compact();
    for cy in ["udds", "hwfet", "us06", "wltc"] {
        let (q, d) = both(&c, cy);
        let rel = fuel_g(&q) / fuel_g(&d) - 1.0;
        eprintln!(
            "compact {cy}: quasi {:.2} g, dynamic {:.2} g, {:+.2} %, shifts {} vs {}",
            fuel_g(&q),
            fuel_g(&d),
            100.0 * rel,
            q.shift_count,
            d.shift_count
        );
        assert!(
            rel.abs() < 0.02,
            "{cy}: quasi {} g, dynamic {} g",
            fuel_g(&q),
            fuel_g(&d)
        );
        // The same trace: the same distance to the metre.
        assert!(
            (q.distance_m - d.distance_m).abs() < 0.005 * d.distance_m,
            "{cy}"
        );
        // Where the car cannot follow at full throttle (US06: 6 s with the losses and the cold
        // start, 3 s without) the work the engine lacks is the trace's shortfall; the audit
        // closes to the solver's tolerance everywhere.
        let missed = q.trace.as_ref().unwrap().time_outside_band_s;
        assert!(missed <= 8.0, "{cy}: {missed} s missed");
        assert_eq!(missed > 0.0, q.energy.trace_shortfall_j > 0.0, "{cy}");
        assert!(q.energy.residual_rel < 1e-5, "{cy}: {:?}", q.energy);
    }
}

/// `seed` has no fuel map: the engine work stands in for the fuel (the fuel map is a function
/// of the same operating points). Measured: see the README's "Drive cycles and fuel".
#[test]
fn seed_engine_work_is_within_two_percent_of_the_dynamic_model() {
    let c = preset::seed();
    for cy in ["udds", "hwfet", "us06", "wltc"] {
        let (q, d) = both(&c, cy);
        assert!(q.fuel.is_none());
        let rel = q.energy.engine_work_j / d.energy.engine_work_j - 1.0;
        eprintln!(
            "seed {cy}: engine work {rel:+.4}, shifts {} vs {}",
            q.shift_count, d.shift_count
        );
        assert!(
            rel.abs() < 0.02,
            "{cy}: {} vs {} J",
            q.energy.engine_work_j,
            d.energy.engine_work_j
        );
        assert!(q.energy.residual_rel < 1e-5, "{cy}: {:?}", q.energy);
    }
}

/// With accessory and transmission losses and a cold start, the quasi-static model follows
/// the dynamic one as closely, and both burn more than the warm car without losses.
#[test]
fn losses_and_cold_start_enter_as_in_the_dynamic_model() {
    let mut base = preset::compact();
    base.losses = None;
    base.engine.thermal = None;
    let mut c = base.clone();
    c.losses = Some(LossParams {
        accessory_power_w: 400.0,
        pump_torque_nm: 1.5,
        pump_torque_per_krpm_nm: 0.5,
        spin_torque_nm: 1.0,
        spin_torque_per_krpm_nm: 0.3,
        gear_efficiency: 0.97,
    });
    c.engine.thermal = Some(ThermalParams {
        initial_temp_c: 25.0,
        warm_temp_c: 90.0,
        reference_temp_c: 25.0,
        heat_capacity_j_per_k: 40_000.0,
        heat_fraction: 0.3,
        friction_factor: 0.5,
        enrichment: 0.3,
    });
    c.validate().unwrap();
    let (q, d) = both(&c, "udds");
    let rel = fuel_g(&q) / fuel_g(&d) - 1.0;
    assert!(
        rel.abs() < 0.02,
        "quasi {} g, dynamic {} g",
        fuel_g(&q),
        fuel_g(&d)
    );
    assert!(q.energy.accessory_j > 0.0 && q.energy.transmission_j > 0.0);
    let rel_acc = q.energy.accessory_j / d.energy.accessory_j - 1.0;
    assert!(
        rel_acc.abs() < 0.05,
        "accessory {} vs {}",
        q.energy.accessory_j,
        d.energy.accessory_j
    );
    assert!(q.energy.residual_rel < 1e-5, "{:?}", q.energy);
    let warm = simulate_cycle_quasi_static(
        &QuasiCar::new(&base).unwrap(),
        &Cycle::builtin("udds").unwrap(),
        None,
        &mut NullRecorder,
    )
    .unwrap();
    assert!(
        fuel_g(&q) > 1.05 * fuel_g(&warm),
        "{} vs {}",
        fuel_g(&q),
        fuel_g(&warm)
    );
}

/// The converter's steady state: the grid-started solve and the general bracket agree, and the
/// solution gives the demanded turbine torque.
#[test]
fn the_converter_steady_state_meets_the_demand() {
    let c = preset::compact();
    let car = QuasiCar::new(&c).unwrap();
    let e = car.engine();
    let cs = car.converter();
    let mut h = ConverterHints::default();
    let mut n = 0;
    for w_t in [20.0, 80.0, 200.0, 400.0] {
        for t in [-40.0, -5.0, 0.0, 10.0, 60.0, 150.0] {
            let p = cs.for_turbine_torque(w_t, t, e.w_min, e.w_max, &mut h);
            let g = cs.solve(w_t, e.w_min, e.w_max, &mut h, |p| p.turbine_nm - t);
            let inside = p.pump_speed_rad_s > e.w_min + 1e-6
                && p.pump_speed_rad_s < e.w_max - 1e-6
                && p.speed_ratio < 1.109;
            if inside {
                n += 1;
                assert!(
                    (p.turbine_nm - t).abs() < 1e-3 * t.abs().max(1.0),
                    "{w_t} {t}: {p:?}"
                );
                assert!(
                    (p.pump_speed_rad_s - g.pump_speed_rad_s).abs() < 1e-3,
                    "{w_t} {t}: {p:?} vs {g:?}"
                );
            }
        }
    }
    assert!(n > 12, "{n} points inside the engine's range");
}

#[test]
fn the_bracketed_secant_finds_roots_inside_the_bracket() {
    let f = |x: f64| x * x * x - 2.0;
    let r = crate::solver::bracketed_secant(f, (0.0, f(0.0)), (3.0, f(3.0)), 1e-12, 100);
    assert!((r - 2f64.cbrt()).abs() < 1e-9, "{r}");
    // Falling functions too.
    let g = |x: f64| (-x).exp() - 0.5;
    let r = crate::solver::bracketed_secant(g, (0.0, g(0.0)), (5.0, g(5.0)), 1e-12, 100);
    assert!((r - 2f64.ln()).abs() < 1e-9, "{r}");
}

/// The gear follows the map: no sample above the upshift line or below the downshift line of
/// its gear at its throttle (the step's gear decision), samples on the cycle's points.
#[test]
fn gears_follow_the_shift_map_and_samples_are_the_cycle_points() {
    let c = preset::compact();
    let car = QuasiCar::new(&c).unwrap();
    let cy = Cycle::builtin("udds").unwrap();
    let mut rec = MemoryRecorder::default();
    let r = simulate_cycle_quasi_static(&car, &cy, None, &mut rec).unwrap();
    assert_eq!(rec.samples.len(), cy.time_s.len());
    assert_eq!(rec.shifts.len(), r.shift_count);
    assert!(
        r.shift_count > 40 && r.shift_count < 120,
        "{}",
        r.shift_count
    );
    let (mut hu, mut hd) = (0, 0);
    for (k, s) in rec.samples.iter().enumerate().take(cy.time_s.len() - 1) {
        let v = 0.5 * (cy.speed_mps[k] + cy.speed_mps[k + 1]);
        let g = s.gear;
        if g < 4 && s.engine_speed_rpm < car.limit_speed_rpm() {
            assert!(
                v <= c.shift.speed_mps(Line::Up, g, s.throttle_pct, &mut hu) + 1e-9,
                "{k}"
            );
        }
        if g > 1 {
            let lower = s.engine_speed_rpm.max(s.turbine_speed_rpm) * car.overall_ratio(g - 1)
                / car.overall_ratio(g);
            let down = c.shift.speed_mps(Line::Down, g, s.throttle_pct, &mut hd);
            assert!(
                v >= down - 1e-9 || lower >= car.limit_speed_rpm(),
                "{k}: {v} < {down}"
            );
        }
        assert!(
            s.fuel_rate_gps >= 0.0 && s.engine_speed_rpm > 0.0,
            "{k}: {s:?}"
        );
    }
    // A shortened run stops at the duration.
    let short = simulate_cycle_quasi_static(&car, &cy, Some(100.0), &mut NullRecorder).unwrap();
    assert!(
        (short.duration_s - 100.0).abs() < 1e-9,
        "{}",
        short.duration_s
    );
    let bad = simulate_cycle_quasi_static(&car, &cy, Some(-1.0), &mut NullRecorder).unwrap_err();
    assert!(bad.to_string().contains("duration_s"), "{bad}");
}

/// The one-evaluation cells (`psi` quadratic within the tolerance) give the pump speed to
/// 1e-7 of the tight solve's, and most cells of the compact converter qualify.
#[test]
fn the_quadratic_cells_meet_the_solve_tolerance() {
    let c = preset::compact();
    let car = QuasiCar::new(&c).unwrap();
    let cs = car.converter();
    let (sr, psi) = cs.grid.as_ref().unwrap();
    let share = cs.curve.iter().filter(|c| !c.is_nan()).count() as f64 / psi.len() as f64;
    assert!(share > 0.5, "{share}");
    let mut h = ConverterHints::default();
    let w_t = 150.0;
    let mut n = 0;
    for j in (1..psi.len()).filter(|&j| !cs.curve[j].is_nan()).step_by(7) {
        for q in [0.1, 0.5, 0.9] {
            let target = w_t * w_t * (psi[j] + q * (psi[j - 1] - psi[j]));
            let p = cs.for_turbine_torque(w_t, target, 1.0, 1e4, &mut h);
            let (lo, hi) = (w_t / sr[j], w_t / sr[j - 1]);
            let f = |w: f64| cs.at(w, w_t, &mut ConverterHints::default()).turbine_nm - target;
            let exact = crate::solver::bracketed_secant(f, (lo, f(lo)), (hi, f(hi)), 1e-13, 200);
            assert!(
                (p.pump_speed_rad_s - exact).abs() <= 1e-7 * hi,
                "cell {j}: {} vs {exact}",
                p.pump_speed_rad_s
            );
            n += 1;
        }
    }
    assert!(n > 100, "{n}");
}

/// The search of a falling array by the bits of the target (and the blocked search where
/// the buckets would hold too many values) is the partition point: on falling arrays through
/// zero, without zero, with repeated magnitudes, and on the `psi` and `chi` grids of the
/// presets' converters, at every value, between values, next to them and outside.
#[test]
fn the_falling_search_is_the_partition_point() {
    let check = |v: &[f64], name: &str| {
        let f = super::Falling::new(v);
        let mut xs: Vec<f64> = v.to_vec();
        xs.extend(v.windows(2).map(|w| 0.5 * (w[0] + w[1])));
        xs.extend(
            v.iter()
                .flat_map(|&p| [p.next_up(), p.next_down(), -p, 2.0 * p, 0.5 * p]),
        );
        xs.extend([
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            4.0,
            -1e9,
            0.0,
            -0.0,
        ]);
        xs.extend([1e-300, -1e-300, f64::MIN_POSITIVE, 1e300, -1e300]);
        for x in xs {
            assert_eq!(
                f.partition(v, x),
                v.partition_point(|&p| p > x),
                "{name} {x}"
            );
        }
        f.bucketed()
    };
    let mut bucketed = 0;
    for n in [1, 5, 31, 32, 33, 64, 65, 1030] {
        let v: Vec<f64> = (0..n).map(|i| 3.0 - (i as f64).powf(1.3) * 0.01).collect();
        bucketed += usize::from(check(&v, &format!("through zero {n}")));
        let w: Vec<f64> = (0..n).map(|i| 5.0 * (-0.01 * i as f64).exp()).collect();
        bucketed += usize::from(check(&w, &format!("positive {n}")));
        let z: Vec<f64> = (0..n).map(|i| 1.0 - i as f64 / 8.0).collect();
        bucketed += usize::from(check(&z, &format!("with zero {n}")));
    }
    // Dense in one bucket: the blocked search.
    let dense: Vec<f64> = (0..100).map(|i| 1.0 - 1e-12 * i as f64).collect();
    assert!(!check(&dense, "dense"));
    assert!(bucketed > 20, "{bucketed}");
    for c in [preset::compact(), preset::seed(), preset::sldemo()] {
        let car = QuasiCar::new(&c).unwrap();
        let cs = car.converter();
        if let Some((_, psi)) = cs.grid.as_ref() {
            assert!(check(psi, "psi"));
            assert!(check(&cs.chi, "chi") || cs.chi.is_empty());
        }
    }
}

/// Where full throttle falls short of the trace (compact at 100 km/h up 15 %), the engine
/// works at full throttle while the speeds stay the trace's: the work the trace demands beyond
/// the engine's is the audit's `trace_shortfall_j`, so the audit closes as on a feasible run.
/// The shortfall is the sum over the missed steps of `(T_demand - T_e) w_e h`, stepped here
/// by hand.
#[test]
fn the_trace_shortfall_closes_the_audit_of_a_trace_the_car_cannot_drive() {
    let cy = Cycle::from_csv_str(
        "time_s,speed_kmh,grade_pct\n0,0,15\n30,100,15\n400,100,15\n",
        "climb.csv",
    )
    .unwrap();
    let car = QuasiCar::new(&preset::compact()).unwrap();
    let q = simulate_cycle_quasi_static(&car, &cy, None, &mut NullRecorder).unwrap();
    let e = q.energy;
    assert!(q.trace.as_ref().unwrap().time_outside_band_s > 0.0);
    assert!(e.trace_shortfall_j > 0.0, "{e:?}");
    assert!(e.residual_rel < 1e-5, "{e:?}");
    assert!(e.warnings().is_empty(), "{:?}", e.warnings());
    // The shortfall, demanded minus available, step by step.
    let mut s = car.initial_state();
    let mut short = 0.0;
    for k in 0..cy.time_s.len() - 1 {
        let h = cy.time_s[k + 1] - cy.time_s[k];
        let g = 0.5 * (cy.grade_pct.as_ref().unwrap()[k] + cy.grade_pct.as_ref().unwrap()[k + 1]);
        let (p, _) = car.step(
            &mut s,
            cy.time_s[k],
            h,
            cy.speed_mps[k],
            cy.speed_mps[k + 1],
            g,
        );
        if p.missed {
            short += (p.engine_demand_nm - p.engine_torque_nm) * p.engine_speed_rad_s * h
                + p.turbine_shortfall_nm * p.turbine_speed_rad_s * h;
        }
    }
    assert!(short > 0.0);
    assert!(
        (e.trace_shortfall_j - short).abs() <= 1e-12 * short,
        "{} vs {short}",
        e.trace_shortfall_j
    );
}

/// A 50 t compact on UDDS: full throttle falls short, and the converter, held at the engine's
/// speed limit, cannot give the turbine torque the trace demands; both are the shortfall
/// (before: residual 80 % of the engine work, then 3.7 % with the engine's part alone).
#[test]
fn the_trace_shortfall_includes_the_converter_at_the_speed_limit() {
    let mut c = preset::compact();
    c.vehicle.mass_kg = 50000.0;
    let car = QuasiCar::new(&c).unwrap();
    let cy = Cycle::builtin("udds").unwrap();
    let q = simulate_cycle_quasi_static(&car, &cy, None, &mut NullRecorder).unwrap();
    assert!(q.trace.as_ref().unwrap().time_outside_band_s > 0.0);
    assert!(q.energy.trace_shortfall_j > q.energy.engine_work_j);
    assert!(q.energy.residual_rel < 1e-5, "{:?}", q.energy);
}

/// A trace the car can drive has no shortfall, exactly; nor has the dynamic model.
#[test]
fn a_feasible_trace_has_no_shortfall() {
    let (q, d) = both(&preset::compact(), "udds");
    assert_eq!(q.trace.as_ref().unwrap().time_outside_band_s, 0.0);
    assert_eq!(q.energy.trace_shortfall_j, 0.0);
    assert_eq!(d.energy.trace_shortfall_j, 0.0);
}

/// The power balance of one point (the audit's terms per second, module docs): engine power
/// and shortfall less the sinks, and the converter's (or clutch's) loss on its own.
fn point_balance(car: &QuasiCar, p: &QuasiPoint, v: f64) -> (f64, f64) {
    let (w_e, w_t) = (p.engine_speed_rad_s, p.turbine_speed_rad_s);
    let r = car.vehicle().params.wheel_radius_m;
    let short = if p.missed {
        (p.engine_demand_nm - p.engine_torque_nm) * w_e + p.turbine_shortfall_nm * w_t
    } else {
        0.0
    };
    let tc = p.pump_nm * w_e - p.turbine_nm * w_t;
    let sinks = p.inertia_w
        + p.road_w
        + p.brake_nm / r * v
        + tc
        + p.accessory_nm * w_e
        + p.pump_loss_nm * w_e
        + p.turbine_loss_nm * w_t;
    (p.engine_torque_nm * w_e + short - sinks, tc)
}

/// Lock-up asked for with the turbine above the engine's speed limit (a top gear too short for
/// the trace): the clutch cannot hold the engine at the turbine's speed, and a loss
/// `T_b (w_e - w_t)` with `w_e < w_t` and a driving torque would be negative (work out of
/// nothing). Driving, cruising and coasting there, the converter's or clutch's loss is never
/// negative and the point's power balance closes.
#[test]
fn lock_up_above_the_engine_speed_limit_makes_no_work() {
    let car = QuasiCar::new(&preset::compact()).unwrap();
    let g = car.gears();
    let w_max = car.engine().w_max;
    for over in [1.02, 1.2, 1.5] {
        let v = over * w_max * car.vehicle().params.wheel_radius_m / car.overall_ratio(g);
        for a in [0.3, 0.0, -0.5, -2.0] {
            for locked in [true, false] {
                let p = car.point(
                    g,
                    v,
                    a,
                    0.0,
                    locked,
                    None,
                    &mut ConverterHints::default(),
                    &mut Hint2d::default(),
                );
                let (residual, tc) = point_balance(&car, &p, v);
                let what = format!("{over} x w_max, a = {a}, locked {locked}: {p:?}");
                let scale = (p.engine_torque_nm * p.engine_speed_rad_s)
                    .abs()
                    .max(p.road_w);
                assert!(tc >= -1e-9 * scale, "loss {tc} W; {what}");
                assert!(
                    residual.abs() <= 1e-6 * scale,
                    "residual {residual} W; {what}"
                );
                assert!(p.engine_speed_rad_s <= w_max * (1.0 + 1e-12), "{what}");
            }
        }
    }
}

/// A run above the engine's limit: the compact with a final drive of 8 cruising at 150 km/h
/// turns its turbine at about 7 400 rpm in top gear. The converter, held at the limit, drove
/// the pump harder than the closed-throttle engine takes, which no term booked (residual
/// 472 % of the engine work before); that part is the shortfall's engine part now.
#[test]
fn a_trace_above_the_engine_speed_limit_closes_the_audit() {
    let mut c = preset::compact();
    c.gearbox.final_drive_ratio = 8.0;
    let cy = Cycle::from_csv_str(
        "time_s,speed_kmh\n0,0\n40,150\n200,150\n240,0\n",
        "fast.csv",
    )
    .unwrap();
    let q = simulate_cycle_quasi_static(&QuasiCar::new(&c).unwrap(), &cy, None, &mut NullRecorder)
        .unwrap();
    assert!(q.trace.as_ref().unwrap().time_outside_band_s > 100.0);
    assert!(q.energy.residual_rel < 1e-6, "{:?}", q.energy);
    assert!(q.energy.converter_loss_j >= 0.0, "{:?}", q.energy);
}
