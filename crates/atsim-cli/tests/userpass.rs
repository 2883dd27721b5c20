//! End-to-end tests of the fragile corners a second new-user pass found: options that make a
//! result meaningless, huge values echoed in full, base files that name themselves, sample
//! periods longer than the run, vehicle parameters beyond what a car does.

mod common;
use common::*;

#[test]
fn optimize_gears_refuses_a_min_engine_speed_at_or_above_the_max() {
    let d = tmp("og-min-rpm");
    // 1e9 rpm, and 6050 rpm (compact's overspeed limit): no gear above 1st is feasible, the
    // "bound" is no bound.
    for v in ["1e9", "6050"] {
        let e = fails(
            &[
                "optimize-gears",
                "--preset",
                "compact",
                "--cycle",
                "hwfet",
                "--min-engine-speed",
                v,
            ],
            &d,
        );
        assert!(
            e.contains("--min-engine-speed") && e.contains("6050"),
            "{v}: {e}"
        );
    }
}

#[test]
fn optimize_gears_bounds_the_shift_penalty_and_shortens_its_echo() {
    let d = tmp("og-penalty");
    let e = fails(
        &[
            "optimize-gears",
            "--preset",
            "compact",
            "--cycle",
            "hwfet",
            "--shift-penalty",
            "1e300",
        ],
        &d,
    );
    assert!(e.contains("--shift-penalty = 1e300"), "{e}");
    assert!(e.len() < 200, "{e}");
}

/// `compact`'s vehicle file with the first line `key = ...` set to `value`, written to `d`.
fn compact_with(d: &std::path::Path, key: &str, value: &str) -> String {
    preset_with(d, "compact", key, value)
}

#[test]
fn a_rev_limiter_that_cuts_below_the_lowest_engine_speed_is_refused() {
    let d = tmp("rev-limiter");
    // cut 1e-300 rpm: the limiter started at -150 rpm, every result was inf or NaN; band 1e9:
    // a limit of -999993800 rpm.
    for (key, value) in [("cut_speed_rpm", "1e-300"), ("band_rpm", "1e9")] {
        let f = compact_with(&d, key, value);
        let e = fails(
            &["run", "--vehicle", &f, "--duration", "5", "--plots", "none"],
            &d,
        );
        assert!(
            e.contains(&format!("engine.rev_limiter.{key}")) && e.contains("speed_min_rpm"),
            "{e}"
        );
        assert!(!e.contains("warning"), "{e}");
    }
}

#[test]
fn a_base_file_that_names_itself_or_closes_a_cycle_is_said_to_in_one_short_line() {
    let d = tmp("base-cycle");
    std::fs::write(d.join("self.toml"), "base = \"self.toml\"\n").unwrap();
    std::fs::write(d.join("a.toml"), "base = \"b.toml\"\n").unwrap();
    std::fs::write(d.join("b.toml"), "base = \"./a.toml\"\n").unwrap();
    let e = fails(&["run", "--vehicle", "self.toml"], &d);
    assert_eq!(
        e.trim_end(),
        "error: self.toml: base = \"self.toml\": names the file itself"
    );
    let e = fails(&["run", "--vehicle", "a.toml"], &d);
    assert!(
        e.contains("a cycle of base files: a.toml -> b.toml -> ./a.toml"),
        "{e}"
    );
    assert!(e.len() < 160, "{e}");
    // Eight files with a base each (the last one a preset) are allowed, nine are not.
    for i in 0..10 {
        let base = if i == 9 {
            "compact".to_string()
        } else {
            format!("l{}.toml", i + 1)
        };
        std::fs::write(d.join(format!("l{i}.toml")), format!("base = \"{base}\"\n")).unwrap();
    }
    ok(&["vehicle", "resolve", "l2.toml", "--out", "full.toml"], &d);
    let e = fails(&["vehicle", "resolve", "l1.toml", "--out", "full.toml"], &d);
    assert!(e.contains("more than 8 levels of base files"), "{e}");
}

#[test]
fn a_sample_period_longer_than_the_run_is_refused() {
    let d = tmp("long-sample-period");
    // 100 s over the 30 s passing run: signals.csv had the one row at t = 0 and every time
    // plot was empty.
    let e = fails(&["run", "--sample-period", "100", "--plots", "none"], &d);
    assert_eq!(
        e.trim_end(),
        "error: --sample-period = 100: must be at most the run's duration (30 s), else only t = 0 is sampled"
    );
    assert!(!d.join("out").exists());
    // As long as the run still gives its two samples, t = 0 and the end.
    ok(&["run", "--sample-period", "30", "--plots", "none"], &d);
    let csv = std::fs::read_to_string(d.join("out/signals.csv")).unwrap();
    assert_eq!(csv.lines().count(), 3, "{csv}");
}

#[test]
fn ratios_and_a_wheel_radius_that_no_car_has_are_refused_by_name() {
    let d = tmp("ratio-ranges");
    // final drive 1e9: a warning of 1501340482574 rpm, then NaN fuel figures; 1e300: 300 digits
    // of rpm, then a step-size failure; a wheel of 1e-300 m ran with a 166-digit rpm warning.
    for (key, value, field) in [
        (
            "final_drive_ratio",
            "1e9",
            "gearbox.final_drive_ratio = 1e9",
        ),
        (
            "final_drive_ratio",
            "1e300",
            "gearbox.final_drive_ratio = 1e300",
        ),
        (
            "wheel_radius_m",
            "1e-300",
            "vehicle.wheel_radius_m = 1e-300",
        ),
        ("wheel_radius_m", "30", "vehicle.wheel_radius_m = 30"),
    ] {
        let e = refused_by_range(&d, "compact", key, value, field);
        assert!(!e.contains("warning") && e.len() < 200, "{e}");
    }
    let text = ok(&["preset", "show", "compact"], &d);
    let at = text.find("ratios = [").unwrap();
    let end = at + text[at..].find(']').unwrap() + 1;
    let mut t = text.clone();
    t.replace_range(at..end, "ratios = [3.06, 1e300, 1.0, 0.7]");
    std::fs::write(d.join("r.toml"), t).unwrap();
    let e = fails(&["run", "--vehicle", "r.toml", "--duration", "5"], &d);
    assert!(
        e.contains("gearbox.ratios[1] = 1e300: must lie within"),
        "{e}"
    );
}

#[test]
fn performance_says_when_the_80_to_120_run_makes_no_kickdown() {
    let d = tmp("no-kickdown");
    // seed holds 3rd from 80 km/h at full throttle: the table said "kickdown 3 -> 3".
    let out = ok(&["performance", "--preset", "seed"], &d);
    let line = out.lines().find(|l| l.contains("80-120 km/h")).unwrap();
    assert!(line.ends_with("(in gear 3, no kickdown)"), "{line}");
}

#[test]
fn losses_driveline_tyre_and_cold_start_values_no_car_has_are_refused_by_name() {
    let d = tmp("physical-ranges");
    // Each ran for minutes (a hang: damping 1e7, spin torque 1e9, tyre min speed 1e9) or failed
    // with "integration failed: step size ... fell below the minimum", naming no field.
    for (key, value, field) in [
        (
            "damping_nms_per_rad",
            "1e7",
            "driveline.damping_nms_per_rad",
        ),
        (
            "stiffness_nm_per_rad",
            "1e300",
            "driveline.stiffness_nm_per_rad",
        ),
        ("spin_torque_nm", "1e9", "losses.spin_torque_nm"),
        (
            "spin_torque_per_krpm_nm",
            "1e9",
            "losses.spin_torque_per_krpm_nm",
        ),
        ("pump_torque_nm", "1e9", "losses.pump_torque_nm"),
        (
            "pump_torque_per_krpm_nm",
            "1e9",
            "losses.pump_torque_per_krpm_nm",
        ),
        ("accessory_power_w", "1e9", "losses.accessory_power_w"),
        ("min_speed_mps", "1e9", "tyre.min_speed_mps"),
        ("stiffness_factor", "1e9", "tyre.stiffness_factor"),
        ("idle_rate_gps", "1e9", "engine.fuel.idle_rate_gps"),
        ("friction_factor", "1e9", "engine.thermal.friction_factor"),
        ("enrichment", "1e9", "engine.thermal.enrichment"),
    ] {
        refused_by_range(&d, "compact", key, value, &format!("{field} = "));
    }
}

#[test]
fn a_scenario_point_with_more_or_fewer_than_two_numbers_is_refused() {
    let d = tmp("three-numbers");
    // [0, 60, 3] ran as [0, 60], the 3 dropped without a word.
    for (point, n) in [("[0, 60, 3]", 3), ("[0]", 1)] {
        std::fs::write(
            d.join("s.toml"),
            format!("duration_s = 10\n[throttle_pct]\npoints = [{point}]\n"),
        )
        .unwrap();
        let e = fails(&["run", "--scenario", "s.toml", "--plots", "none"], &d);
        assert!(
            e.starts_with("error: s.toml:3:")
                && e.contains(&format!(
                    "points[0] has {n} numbers: each point is [time_s, value]"
                )),
            "{e}"
        );
    }
}

#[test]
fn a_prescribed_gear_the_car_lacks_is_refused_with_the_file_name() {
    let d = tmp("gear-9");
    std::fs::write(
        d.join("s.toml"),
        "duration_s = 10\n[throttle_pct]\npoints = [[0, 60]]\n[gear]\ninterpolation = \"previous\"\npoints = [[0, 1], [2, 9]]\n",
    )
    .unwrap();
    let e = fails(&["run", "--scenario", "s.toml", "--plots", "none"], &d);
    assert_eq!(
        e.trim_end(),
        "error: s.toml: gear.points[1] = 9: the gearbox of 'seed' has gears 1..=4"
    );
}

#[test]
fn bench_refuses_more_simulated_time_in_all_than_its_limit() {
    let d = tmp("bench-total");
    // 100 000 runs of 24 h: 8.64e9 s simulated, five days of sldemo; it started.
    let e = fails(
        &[
            "bench",
            "--preset",
            "sldemo",
            "--runs",
            "100000",
            "--duration",
            "86400",
        ],
        &d,
    );
    assert_eq!(
        e.trim_end(),
        "error: --runs = 100000 of 86400 s: 8.640e9 s simulated in all, more than the limit of 3e6 s"
    );
    // Just over the limit: 35 runs of 24 h (34 are allowed).
    let e = fails(
        &[
            "bench",
            "--preset",
            "sldemo",
            "--runs",
            "35",
            "--duration",
            "86400",
        ],
        &d,
    );
    assert!(e.contains("3.024e6 s simulated in all"), "{e}");
}

#[test]
fn fuel_properties_in_the_wrong_unit_and_a_vanishing_relaxation_length_are_refused() {
    let d = tmp("fuel-units");
    // density 740 (g/L typed for kg/L) gave 1/1000 of the L/100 km; a heating value in J/kg a
    // 1e-6 engine efficiency; both ran with exit 0. A relaxation length of 1e-300 m ended in a
    // step-size failure naming no field.
    for (key, value, field) in [
        ("density_kg_per_l", "740", "engine.fuel.density_kg_per_l"),
        (
            "lower_heating_value_mj_per_kg",
            "42600000",
            "engine.fuel.lower_heating_value_mj_per_kg",
        ),
        ("co2_kg_per_kg", "3090", "engine.fuel.co2_kg_per_kg"),
        ("relaxation_length_m", "1e-300", "tyre.relaxation_length_m"),
    ] {
        refused_by_range(&d, "compact", key, value, &format!("{field} = "));
    }
}

#[test]
fn driver_gains_and_brakes_beyond_a_drivers_are_refused_by_name() {
    let d = tmp("driver-ranges");
    // On HWFET: proportional_time_s = 0.01 burnt 8.58 L/100 km instead of 5.85 (the driver
    // chattering between throttle and brake, trace RMSE 0.05 km/h: nothing showed it);
    // integral_time_s = 1e-300 9.59; standstill_speed_mps = 1e9 ended in NaN, hold_brake_nm = 1e9
    // in a step-size failure.
    for (key, value) in [
        ("proportional_time_s", "0.01"),
        ("integral_time_s", "1e-300"),
        ("look_ahead_s", "1e9"),
        ("standstill_speed_mps", "1e9"),
        ("hold_brake_nm", "1e9"),
        ("max_brake_nm", "1e300"),
    ] {
        let f = compact_with(&d, key, value);
        let e = fails(
            &[
                "run",
                "--vehicle",
                &f,
                "--cycle",
                "hwfet",
                "--plots",
                "none",
            ],
            &d,
        );
        assert!(
            e.contains(&format!("driver.{key} = ")) && e.contains("must lie within"),
            "{key}: {e}"
        );
    }
}

#[test]
fn an_output_folder_that_holds_other_files_is_not_replaced() {
    let d = tmp("precious");
    std::fs::create_dir(d.join("thesis")).unwrap();
    std::fs::write(d.join("thesis/thesis.tex"), "keep").unwrap();
    // `run --out thesis` deleted thesis.tex and put the run's files in its place, exit 0.
    let e = fails(&["run", "--out", "thesis", "--plots", "none"], &d);
    assert!(
        e.contains("output folder thesis holds 'thesis.tex', which atsim does not write"),
        "{e}"
    );
    assert_eq!(files(&d.join("thesis")), ["thesis.tex"]);
    assert_eq!(files(&d), ["thesis"], "nothing left beside it");
    // An earlier output folder, and an empty one, are replaced as before.
    for _ in 0..2 {
        ok(&["run", "--out", "out", "--duration", "2"], &d);
    }
    std::fs::create_dir(d.join("empty")).unwrap();
    ok(
        &["run", "--out", "empty", "--duration", "2", "--plots", "svg"],
        &d,
    );
    ok(
        &[
            "run",
            "--out",
            "empty",
            "--duration",
            "2",
            "--format",
            "parquet",
        ],
        &d,
    );
}

#[test]
fn a_fleet_with_no_measured_car_says_so_instead_of_failing_on_nan() {
    let d = tmp("fleet-header-only");
    // The training file's header alone: no car. It wrote summary.json, then failed with
    // "a result is not a finite number (NaN in 'city (FTP-75 composite): MAE NaN...')".
    let file = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../data/vehicles/epa_2022_test_car_list_conventional_AT_train.csv"
    );
    let header = std::fs::read_to_string(file)
        .unwrap()
        .lines()
        .next()
        .unwrap()
        .to_string();
    std::fs::write(d.join("h.csv"), header + "\n").unwrap();
    let out = ok(&["fleet", "h.csv", "--out", "f"], &d);
    assert!(out.contains("0 cars modelled, 0 skipped"), "{out}");
    assert!(
        out.contains("city (FTP-75 composite): no car with a measured figure"),
        "{out}"
    );
    assert!(!out.contains("NaN"), "{out}");
    for f in ["fleet.csv", "skipped.csv", "summary.json"] {
        assert!(d.join("f").join(f).exists(), "{f}");
    }
    // No car, no point: no empty figure (see newuser.rs).
    assert!(!d.join("f/fleet.png").exists());
}
