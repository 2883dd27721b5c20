use super::*;
use crate::optim::rng::Rng;
use crate::preset;

/// Every step in an allowed cell (feasible or the fallback) and every gear held `D` steps.
fn admissible(p: &Problem, gears: &[usize]) -> bool {
    let plan = GearPlan::evaluate(p, gears).unwrap();
    plan.dwell_violations == 0
        && gears.iter().enumerate().all(|(k, &g)| {
            let c = p.cell(k, g);
            c.feasible || c.fallback
        })
}

fn udds(options: &DpOptions) -> Problem {
    Problem::new(
        &preset::compact(),
        &Cycle::builtin("udds").unwrap(),
        options,
    )
    .unwrap()
}

#[test]
fn hand_checked_two_gear_case() {
    // Costs per step: gear 1 [1, 5, 1, 1], gear 2 [3, 1, 2.5, 3].
    let c = [[1.0, 5.0, 1.0, 1.0], [3.0, 1.0, 2.5, 3.0]];
    let cost = |k: usize, g: usize| c[g - 1][k];
    // No dwell: take the cheaper gear everywhere, 1 2 1 1 = 4.
    assert_eq!(
        solve_costs(4, 2, 1, false, 0.0, cost),
        (vec![1, 2, 1, 1], 4.0)
    );
    // Dwell 2 steps: gear 2 for one step is not allowed; 1 2 2 1 = 5.5 beats 2 2 1 1 = 6 and
    // 1 1 1 1 = 8.
    assert_eq!(
        solve_costs(4, 2, 2, false, 0.0, cost),
        (vec![1, 2, 2, 1], 5.5)
    );
    // With 1 g per shift: 1 2 2 1 costs 7.5, 2 2 1 1 costs 7 (one shift), 1 1 1 1 costs 8.
    assert_eq!(
        solve_costs(4, 2, 2, false, 1.0, cost),
        (vec![2, 2, 1, 1], 7.0)
    );
    // Dwell longer than the cycle: the initial gear counts as established, so one shift out of
    // it is allowed and none after: 2 2 1 1 = 6 (1 2 2 2 = 7.5, 1 1 1 1 = 8).
    assert_eq!(
        solve_costs(4, 2, 5, false, 0.0, cost),
        (vec![2, 2, 1, 1], 6.0)
    );
}

#[test]
fn single_steps_forbid_skip_shifts() {
    // Three gears; the cheap path jumps 1 -> 3 -> 1.
    let c = [[1.0, 9.0, 1.0], [9.0, 5.0, 9.0], [9.0, 1.0, 9.0]];
    let cost = |k: usize, g: usize| c[g - 1][k];
    assert_eq!(solve_costs(3, 3, 1, false, 0.0, cost), (vec![1, 3, 1], 3.0));
    assert_eq!(solve_costs(3, 3, 1, true, 0.0, cost), (vec![1, 2, 1], 7.0));
}

/// Every sequence of `gears` over `steps` (gears^steps of them).
fn all_sequences(steps: usize, gears: usize) -> Vec<Vec<usize>> {
    let mut out = vec![vec![]];
    for _ in 0..steps {
        out = out
            .into_iter()
            .flat_map(|s| {
                (1..=gears).map(move |g| {
                    let mut t = s.clone();
                    t.push(g);
                    t
                })
            })
            .collect();
    }
    out
}

#[test]
fn solve_costs_matches_brute_force() {
    let mut rng = Rng::new(7);
    for case in 0..200 {
        let steps = 1 + rng.below(6);
        let gears = 1 + rng.below(3);
        let dwell = 1 + rng.below(3);
        let single = rng.below(2) == 1;
        let penalty = if rng.below(2) == 1 {
            rng.uniform()
        } else {
            0.0
        };
        let table: Vec<f64> = (0..steps * gears).map(|_| rng.uniform()).collect();
        let cost = |k: usize, g: usize| table[k * gears + g - 1];
        let (path, best) = solve_costs(steps, gears, dwell, single, penalty, cost);
        let mut brute = f64::INFINITY;
        for s in all_sequences(steps, gears) {
            let (mut j, mut held, mut ok) = (0.0, dwell, true);
            for k in 0..steps {
                if k > 0 && s[k] != s[k - 1] {
                    ok &= held >= dwell && (!single || s[k].abs_diff(s[k - 1]) == 1);
                    j += penalty;
                    held = 1;
                } else if k > 0 {
                    held += 1;
                }
                j += cost(k, s[k]);
            }
            if ok {
                brute = brute.min(j);
            }
        }
        assert!(
            (best - brute).abs() < 1e-12,
            "case {case}: dp {best}, brute force {brute}"
        );
        // The path realises the objective.
        let mut j = cost(0, path[0]);
        for k in 1..steps {
            j += cost(k, path[k]) + if path[k] != path[k - 1] { penalty } else { 0.0 };
        }
        assert!(
            (j - best).abs() < 1e-12,
            "case {case}: path costs {j}, objective {best}"
        );
    }
}

#[test]
fn dp_beats_the_shift_map_fixed_gears_and_perturbed_sequences() {
    // (1) Default limits: the DP is feasible throughout UDDS and admissible.
    let p = udds(&DpOptions::default());
    let plan = optimize(&p);
    assert_eq!(plan.infeasible_s, 0.0, "{}", plan.infeasible_s);
    assert!(admissible(&p, &plan.gear_per_step));
    assert_eq!(
        evaluate_gears(&p, &plan.gear_per_step).unwrap(),
        plan.fuel_g
    );

    // (2) Seeded random perturbations of the optimum that stay admissible: never cheaper.
    let mut rng = Rng::new(2024);
    let n = p.steps();
    let (mut tried, mut kept) = (0, 0);
    while kept < 300 && tried < 20_000 {
        tried += 1;
        let mut s = plan.gear_per_step.clone();
        let a = rng.below(n);
        let len = 1 + rng.below(30);
        let g = 1 + rng.below(p.gear_count());
        for x in s.iter_mut().skip(a).take(len) {
            *x = g;
        }
        if s == plan.gear_per_step || !admissible(&p, &s) {
            continue;
        }
        kept += 1;
        let f = evaluate_gears(&p, &s).unwrap();
        assert!(
            plan.fuel_g <= f + 1e-9,
            "perturbation at step {a} ({len} steps in {g}) burns {f} g < DP {} g",
            plan.fuel_g
        );
    }
    assert!(
        kept >= 100,
        "only {kept} admissible perturbations in {tried}"
    );

    // (3) Limits relaxed so that the preset's shift map and fixed gears are admissible (no
    // dwell rule, no speed floor, no torque reserve): the DP is below each of them.
    let relaxed = DpOptions {
        min_dwell_s: 0.0,
        reserve_pct: 0.0,
        min_engine_speed_rpm: 0.0,
        ..DpOptions::default()
    };
    let q = udds(&relaxed);
    let best = optimize(&q);
    assert!(
        best.fuel_g <= plan.fuel_g + 1e-9,
        "fewer limits cannot cost more"
    );
    let map = schedule_gears(&q, &preset::compact().shift);
    assert!(
        admissible(&q, &map),
        "the shift map breaks the relaxed limits"
    );
    let map_fuel = evaluate_gears(&q, &map).unwrap();
    assert!(
        best.fuel_g < map_fuel,
        "DP {} g, shift map {map_fuel} g",
        best.fuel_g
    );
    let mut fixed_admissible = 0;
    for g in 1..=q.gear_count() {
        let s = vec![g; q.steps()];
        if admissible(&q, &s) {
            fixed_admissible += 1;
            let f = evaluate_gears(&q, &s).unwrap();
            assert!(
                best.fuel_g <= f,
                "fixed gear {g}: {f} g < DP {} g",
                best.fuel_g
            );
        }
    }
    assert!(fixed_admissible >= 1);
    // Random admissible sequences under the relaxed limits (any gear, any time).
    let mut rng = Rng::new(99);
    for _ in 0..200 {
        let mut s = map.clone();
        for _ in 0..20 {
            let a = rng.below(q.steps());
            let len = 1 + rng.below(60);
            let g = 1 + rng.below(q.gear_count());
            for x in s.iter_mut().skip(a).take(len) {
                *x = g;
            }
        }
        if admissible(&q, &s) {
            let f = evaluate_gears(&q, &s).unwrap();
            assert!(
                best.fuel_g <= f + 1e-9,
                "random sequence {f} g < DP {} g",
                best.fuel_g
            );
        }
    }
}

#[test]
fn forward_simulation_of_the_dp_trace_is_close_to_the_bound() {
    use crate::scenario::{Interpolation, Signal};
    use crate::simulation::{simulate_cycle_with_gears, Model, NullRecorder, RunOptions};
    let c = preset::compact();
    let cycle = Cycle::builtin("udds").unwrap();
    let p = Problem::new(&c, &cycle, &DpOptions::default()).unwrap();
    let plan = optimize(&p);
    let gear = Signal::new(
        Interpolation::Previous,
        plan.time_s
            .iter()
            .zip(&plan.gear_per_step)
            .map(|(&t, &g)| [t, g as f64])
            .collect(),
    );
    // Warm, as the cells are.
    let model = Model::new(crate::design::warm_engine(&c)).unwrap();
    let opts = RunOptions {
        sample_period_s: 1.0,
        duration_s: None,
    };
    let r =
        simulate_cycle_with_gears(&model, &cycle, Some(&gear), &opts, &mut NullRecorder).unwrap();
    assert_eq!(r.shift_count, plan.shifts);
    assert!(r.trace.as_ref().unwrap().speed_rmse_kmh < 0.5);
    let forward = r.fuel.unwrap().fuel_g;
    let gap = 100.0 * (forward / plan.fuel_g - 1.0);
    // Measured: DP 578.3 g, forward 570.5 g, gap -1.35 % (the forward run's driver and
    // converter differ from the quasi-static steady states in both directions).
    assert!(
        gap.abs() < 5.0,
        "forward {forward:.1} g vs DP {:.1} g: gap {gap:+.2} % (bound 5 %)",
        plan.fuel_g
    );
}

#[test]
fn cells_follow_the_stated_equations() {
    let c = preset::compact();
    let p = udds(&DpOptions::default());
    // Standstill at the start: idle fuel in every gear, feasible.
    assert_eq!(p.speed_mps()[0], 0.0);
    let idle = *p.cell(0, 1);
    assert!((600.0..750.0).contains(&idle.engine_speed_rpm), "{idle:?}");
    assert!((0.15..0.35).contains(&idle.fuel_rate_gps), "{idle:?}");
    for g in 2..=4 {
        assert_eq!(*p.cell(0, g), idle);
    }
    let l = c.lockup.as_ref().unwrap();
    let r = c.vehicle.wheel_radius_m;
    let engine_losses_nm = |n_rpm: f64| {
        let (t_acc, t_pump) = c.losses.as_ref().map_or((0.0, 0.0), |l| {
            l.engine_side_nm(n_rpm / crate::units::RPM_PER_RAD_S)
        });
        t_acc + t_pump
    };
    for k in 0..p.steps() {
        let v = p.speed_mps()[k];
        for g in 1..=4 {
            let cell = p.cell(k, g);
            let w_t = v / r * c.gearbox.overall_ratio(g);
            if cell.locked {
                assert!(g >= l.min_gear && v > l.engage_speed_mps[g - 1]);
                assert!((cell.engine_speed_rpm - rad_s_to_rpm(w_t)).abs() < 1e-9);
            } else if v > 0.0 && cell.engine_torque_nm > engine_losses_nm(cell.engine_speed_rpm) {
                // Converter in drive (the engine drives the pump after the accessories and the
                // oil pump): the pump turns faster than the turbine.
                assert!(
                    cell.engine_speed_rpm >= rad_s_to_rpm(w_t) - 1e-6,
                    "{k} {g} {cell:?}"
                );
            }
            if cell.feasible && g > 1 && v > 0.0 {
                assert!(cell.engine_speed_rpm >= 1000.0);
            }
        }
    }
    // Fuel cut on a deceleration in a gear that keeps the engine fast.
    let k = (0..p.steps())
        .find(|&k| p.accel_mps2()[k] < -1.0 && p.speed_mps()[k] > 10.0)
        .unwrap();
    let coast = p.cell(k, 2);
    assert!(
        coast.engine_speed_rpm > 1100.0 && coast.fuel_rate_gps == 0.0,
        "{coast:?}"
    );
}

#[test]
fn grid_resamples_and_keeps_the_distance() {
    let c = preset::compact();
    // 0.5 s samples, 10.25 s long: steps of 1 s and a last one of 0.25 s.
    let mut text = String::from("time_s,speed_mps\n");
    for i in 0..=20 {
        let t = i as f64 * 0.5;
        text += &format!("{t},{}\n", (t * 1.5).min(10.0));
    }
    text += "10.25,10\n";
    let cycle = Cycle::from_csv_str(&text, "c.csv").unwrap();
    let p = Problem::new(&c, &cycle, &DpOptions::default()).unwrap();
    assert_eq!(p.steps(), 11);
    assert_eq!(p.time_s()[10], 10.0);
    assert!((p.dt_s()[10] - 0.25).abs() < 1e-12);
    assert!((p.distance_m() - cycle.stats().distance_m).abs() < 0.2);
}

#[test]
fn bad_options_and_cars_name_the_field() {
    let cycle = Cycle::builtin("udds").unwrap();
    let c = preset::compact();
    let field = |o: DpOptions| Problem::new(&c, &cycle, &o).unwrap_err().field;
    assert_eq!(
        field(DpOptions {
            step_s: 0.0,
            ..Default::default()
        }),
        "step_s"
    );
    assert_eq!(
        field(DpOptions {
            min_dwell_s: -1.0,
            ..Default::default()
        }),
        "min_dwell_s"
    );
    assert_eq!(
        field(DpOptions {
            reserve_pct: 100.0,
            ..Default::default()
        }),
        "reserve_pct"
    );
    assert_eq!(
        field(DpOptions {
            shift_penalty_g: f64::NAN,
            ..Default::default()
        }),
        "shift_penalty_g"
    );
    let e = Problem::new(&preset::seed(), &cycle, &DpOptions::default()).unwrap_err();
    assert_eq!(e.field, "engine.fuel");
    let p = udds(&DpOptions::default());
    assert_eq!(evaluate_gears(&p, &[1]).unwrap_err().field, "gears");
    let mut s = vec![1; p.steps()];
    s[3] = 5;
    assert_eq!(evaluate_gears(&p, &s).unwrap_err().field, "gears[3]");
}
