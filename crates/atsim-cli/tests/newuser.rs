//! End-to-end tests of what the new-user passes found: figures that show nothing, TOML
//! errors that spell a number out in 300 digits, car parameters that ran to a wrong answer, and
//! output folders that every command can write again; then (the next pass) a car at rest whose
//! summary was refused, map and converter values that failed the integrator, output files
//! written over the file read, cars that do not move or cannot drive the trace, and runs past a
//! cycle's end.

mod common;
use common::*;

#[test]
fn a_car_without_a_fuel_model_gets_no_fuel_rate_figure() {
    let d = tmp("no-fuel-figure");
    // seed has no fuel model: fuel_rate.png was a flat line at zero.
    ok(&["run", "--duration", "3", "--out", "seed"], &d);
    assert!(!d.join("seed/fuel_rate.png").exists());
    assert!(d.join("seed/brake.png").exists());
    let summary = std::fs::read_to_string(d.join("seed/summary.json")).unwrap();
    assert!(!summary.contains("fuel_rate.png"), "{summary}");
    let html = std::fs::read_to_string(d.join("seed/report.html")).unwrap();
    assert!(!html.contains("fuel_rate.png"));
    ok(
        &[
            "run",
            "--preset",
            "compact",
            "--duration",
            "3",
            "--out",
            "compact",
        ],
        &d,
    );
    assert!(d.join("compact/fuel_rate.png").exists());
}

#[test]
fn toml_type_errors_echo_a_number_as_written() {
    let d = tmp("toml-echo");
    // `initial_gear = 1e300` said `100000000000000000000000000000000000000... (306 characters)
    // expected usize`.
    for (key, value) in [("initial_gear", "1e300"), ("confirm_ticks", "1.5e300")] {
        let f = preset_with(&d, "seed", key, value);
        let e = fails(&["run", "--vehicle", &f, "--plots", "none"], &d);
        assert!(
            e.contains(&format!("`{value}`")) && e.contains("a whole number >= 0"),
            "{e}"
        );
        assert!(!e.contains("characters") && !e.contains("usize"), "{e}");
    }
}

#[test]
fn car_parameters_beyond_any_car_are_refused_by_name() {
    let d = tmp("car-ranges");
    // Before: an engine of 1e300 kg m^2 ran with a 62 % energy residual and exit 0; a car of
    // 1e300 or 1e-300 kg, gravity 1e300, rolling coefficient 5 said "fuel.l_per_100km = NaN";
    // drag area or air density 1e300 said "integration failed".
    for (preset, key, value, field) in [
        ("inertia_kgm2", "1e300", "engine.inertia_kgm2 = 1e300"),
        ("mass_kg", "1e300", "vehicle.mass_kg = 1e300"),
        ("mass_kg", "1e-300", "vehicle.mass_kg = 1e-300"),
        (
            "wheel_inertia_kgm2",
            "1e300",
            "vehicle.wheel_inertia_kgm2 = 1e300",
        ),
        ("gravity_mps2", "1e300", "vehicle.gravity_mps2 = 1e300"),
        ("gravity_mps2", "1e-300", "vehicle.gravity_mps2 = 1e-300"),
        (
            "drag_area_m2",
            "1e300",
            "vehicle.road_load.drag_area_m2 = 1e300",
        ),
        (
            "air_density_kg_per_m3",
            "1e300",
            "vehicle.road_load.air_density_kg_per_m3 = 1e300",
        ),
        (
            "rolling_coefficient",
            "5",
            "vehicle.road_load.rolling_coefficient = 5",
        ),
    ]
    .map(|(k, v, f)| ("compact", k, v, f))
    .into_iter()
    .chain(
        [
            ("f0_n", "1e300", "vehicle.road_load.f0_n = 1e300"),
            (
                "f2_n_per_mps2",
                "1e300",
                "vehicle.road_load.f2_n_per_mps2 = 1e300",
            ),
            (
                "f1_n_per_mps",
                "-1e300",
                "vehicle.road_load.f1_n_per_mps = -1e300",
            ),
        ]
        .map(|(k, v, f)| ("sldemo", k, v, f)),
    ) {
        refused_by_range(&d, preset, key, value, field);
    }
    // A spec's EPA coefficients: a_lbf = 1e300 built a car file no car drives.
    std::fs::write(
        d.join("spec.toml"),
        "name = \"x\"\ntest_weight_lb = 3375\ndisplacement_l = 2.5\nrated_power_hp = 186\ngears = 6\naxle_ratio = 3.2\nnv_ratio = 26.0\ndrive = \"front\"\nlockup = true\n[road_load]\nunits = \"epa\"\na_lbf = 1e300\nb_lbf_per_mph = 0.12\nc_lbf_per_mph2 = 0.0175\n",
    )
    .unwrap();
    let e = fails(
        &["vehicle", "from-spec", "spec.toml", "--out", "car.toml"],
        &d,
    );
    assert!(
        e.contains("road_load.a_lbf = 1e300: as f0_n = ") && e.contains("must lie within"),
        "{e}"
    );
    assert!(!d.join("car.toml").exists());
}

/// Runs `args` (which end in `--out OUT`) twice: the second run must replace the folder the
/// first wrote, so every file and folder a command writes is one the output guard knows.
fn writes_again(d: &std::path::Path, args: &[&str]) {
    ok(args, d);
    let out = args[args.len() - 1];
    assert!(d.join(out).is_dir(), "{args:?} wrote no folder");
    let o = atsim(args, d);
    assert!(o.status.success(), "{args:?} again: {}", stderr(&o));
}

#[test]
fn every_output_folder_can_be_written_again() {
    let d = tmp("write-again");
    writes_again(&d, &["run", "--duration", "3", "--out", "run"]);
    writes_again(
        &d,
        &[
            "run",
            "--preset",
            "compact",
            "--duration",
            "3",
            "--plots",
            "svg",
            "--out",
            "svg",
        ],
    );
    writes_again(
        &d,
        &[
            "run",
            "--duration",
            "3",
            "--format",
            "parquet",
            "--plots",
            "none",
            "--out",
            "pq",
        ],
    );
    writes_again(
        &d,
        &[
            "optimize-gears",
            "--preset",
            "compact",
            "--cycle",
            "hwfet",
            "--out",
            "og",
        ],
    );
    writes_again(
        &d,
        &[
            "shiftmap",
            "--preset",
            "compact",
            "--strategy",
            "economy",
            "--plots",
            "png",
            "--out",
            "sm",
        ],
    );
    writes_again(
        &d,
        &[
            "falsify",
            "--requirement",
            "AT1",
            "--budget",
            "3",
            "--out",
            "fa",
        ],
    );
    writes_again(
        &d,
        &[
            "falsify",
            "--spec",
            "G[0,30](speed_mph < 50)",
            "--budget",
            "3",
            "--trials",
            "2",
            "--out",
            "campaign",
        ],
    );
    assert!(d.join("campaign/counterexamples").is_dir());
    writes_again(
        &d,
        &[
            "compare-schedules",
            "--preset",
            "compact",
            "--cycle",
            "hwfet",
            "--out",
            "cs",
        ],
    );
    let train = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../data/vehicles/epa_2022_test_car_list_conventional_AT_train.csv"
    );
    let text = std::fs::read_to_string(train).unwrap();
    let five: Vec<&str> = text.lines().take(6).collect();
    std::fs::write(d.join("five.csv"), five.join("\n") + "\n").unwrap();
    writes_again(&d, &["fleet", "five.csv", "--out", "fleet"]);
}

#[test]
fn a_bad_output_path_is_refused_before_the_work() {
    let d = tmp("out-is-a-file");
    std::fs::write(d.join("afile"), "mine\n").unwrap();
    std::fs::create_dir(d.join("mine")).unwrap();
    std::fs::write(d.join("mine/notes.txt"), "mine\n").unwrap();
    let train = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../data/vehicles/epa_2022_test_car_list_conventional_AT_train.csv"
    );
    // Before: fleet ran all 258 cars (minutes) and falsify its whole search, then refused.
    // A folder inside a file: after the work, "cannot create folder afile: File exists".
    for out in ["afile", "mine", "afile/sub"] {
        for args in [
            vec!["fleet", train],
            vec!["falsify", "--requirement", "AT1", "--trials", "5"],
            vec!["run", "--preset", "compact", "--cycle", "udds"],
            vec!["optimize-gears", "--preset", "compact", "--cycle", "udds"],
            vec!["compare-schedules", "--preset", "compact"],
            vec!["shiftmap", "--preset", "compact", "--strategy", "economy"],
        ] {
            let mut args = args.clone();
            args.extend(["--out", out]);
            let start = std::time::Instant::now();
            let e = fails(&args, &d);
            let wall = start.elapsed().as_secs_f64();
            let want = if out == "afile" {
                "output path afile exists and is not a folder".to_string()
            } else if out == "afile/sub" {
                "output path afile/sub: afile exists and is not a folder".to_string()
            } else {
                "output folder mine holds 'notes.txt', which atsim does not write".to_string()
            };
            assert!(e.contains(&want), "{args:?}: {e}");
            assert!(wall < 5.0, "{args:?}: refused after {wall:.1} s");
        }
    }
    assert_eq!(std::fs::read_to_string(d.join("afile")).unwrap(), "mine\n");
    assert_eq!(files(&d.join("mine")), ["notes.txt"]);
}

#[test]
fn a_huge_window_is_shown_as_written() {
    let d = tmp("stl-huge-window");
    // The table's formula column said `always[0,1000000000...` with 301 digits.
    let out = ok(&["check", "--spec", "always[0,1e300] speed_mph < 1e20"], &d);
    assert!(out.contains("always[0,1e300] speed_mph < 1e20"), "{out}");
    assert!(out.lines().all(|l| l.len() < 120), "{out}");
}

#[test]
fn optimize_gears_names_the_step_it_cannot_use() {
    let d = tmp("og-step");
    // Before: --step 1e-300 said "--min-dwell = 3: must be at most 1e6 grid steps", --step 1e300
    // "gear.points = []: needs at least one [time_s, value] point".
    for (step, want) in [
        ("1e-300", "--step = 1e-300: must lie within 0.001..=60.0"),
        ("1e300", "--step = 1e300: must lie within 0.001..=60.0"),
        (
            "60",
            "--step = 60: must be at most half the cycle's duration",
        ),
    ] {
        let f = "short.csv";
        std::fs::write(d.join(f), "time_s,speed_mps\n0,0\n30,10\n60,0\n").unwrap();
        let e = fails(
            &[
                "optimize-gears",
                "--preset",
                "compact",
                "--cycle",
                f,
                "--step",
                step,
            ],
            &d,
        );
        assert!(e.contains(want), "{step}: {e}");
    }
}

#[test]
fn a_fleet_with_no_car_to_plot_writes_no_empty_figure() {
    let d = tmp("fleet-empty");
    let train = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../data/vehicles/epa_2022_test_car_list_conventional_AT_train.csv"
    );
    let text = std::fs::read_to_string(train).unwrap();
    let mut lines = text.lines();
    // The header and one row whose test weight no car has: every car skipped. fleet.png was a
    // grey square on an axis of 10..10.5 mpg.
    let header = lines.next().unwrap();
    let at = header
        .split(',')
        .position(|h| h == "Equivalent Test Weight (lbs.)")
        .unwrap();
    // The row's fields, quotes kept ("2-Wheel Drive, Rear" holds a comma).
    let line = lines.next().unwrap();
    let mut row: Vec<String> = vec![String::new()];
    let mut quoted = false;
    for c in line.chars() {
        match c {
            '"' => {
                quoted = !quoted;
                row.last_mut().unwrap().push(c);
            }
            ',' if !quoted => row.push(String::new()),
            c => row.last_mut().unwrap().push(c),
        }
    }
    assert_eq!(row.len(), header.split(',').count());
    row[at] = "1e300".into();
    std::fs::write(d.join("none.csv"), format!("{header}\n{}\n", row.join(","))).unwrap();
    let out = ok(&["fleet", "none.csv", "--out", "f"], &d);
    assert!(
        out.contains("0 cars modelled, 1 skipped")
            && out.contains("wrote f/{fleet.csv, skipped.csv, summary.json}"),
        "{out}"
    );
    assert_eq!(
        files(&d.join("f")),
        ["fleet.csv", "skipped.csv", "summary.json"]
    );
    let summary = std::fs::read_to_string(d.join("f/summary.json")).unwrap();
    assert!(!summary.contains("fleet.png"), "{summary}");
}

#[test]
fn vehicle_epa_warns_of_a_car_that_did_not_drive_the_trace() {
    let d = tmp("epa-trace");
    // A 50 t car with compact's engine: "city 2.3 mpg ... as EPA drives them" without a word
    // that it never kept up with the cycles.
    let f = preset_with(&d, "compact", "mass_kg", "50000");
    let o = atsim(&["vehicle", "epa", "--vehicle", &f, "--json"], &d);
    assert!(o.status.success(), "{}", stderr(&o));
    let e = stderr(&o);
    assert!(
        e.starts_with("warning: ") && e.contains("left EPA's speed tolerance band"),
        "{e}"
    );
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!(j["time_outside_band_s"].as_f64().unwrap() > 100.0, "{j}");
    let o = atsim(&["vehicle", "epa", "--preset", "compact", "--json"], &d);
    assert!(
        o.status.success() && stderr(&o).is_empty(),
        "{}",
        stderr(&o)
    );
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(j["time_outside_band_s"].as_f64(), Some(0.0), "{j}");
}

#[test]
fn a_base_files_bad_key_is_named_at_its_line() {
    let d = tmp("base-key-line");
    // Before: "uk.toml:1:1: unknown field `colour`" (line 1 whatever the line) and
    // "uk.toml:1:1: invalid type: string "heavy", expected f64" (no key named).
    std::fs::write(d.join("uk.toml"), "base = \"compact\"\ncolour = \"red\"\n").unwrap();
    let e = fails(&["run", "--vehicle", "uk.toml"], &d);
    assert!(
        e.starts_with("error: uk.toml:2:1: colour: unknown field `colour`"),
        "{e}"
    );
    std::fs::write(
        d.join("uk2.toml"),
        "base = \"compact\"\n[vehicle]\nmass_kg = \"heavy\"\n",
    )
    .unwrap();
    let e = fails(&["run", "--vehicle", "uk2.toml"], &d);
    assert_eq!(
        e.trim_end(),
        "error: uk2.toml:3:1: vehicle.mass_kg: invalid type: string \"heavy\", expected f64"
    );
}

#[test]
fn a_car_name_that_names_nothing_or_fills_the_screen_is_refused() {
    let d = tmp("car-name");
    // Before: name = "" ran as " / passing: ..."; 5000 characters were printed in full in the
    // run's line, the report's title and every figure's.
    let long = "x".repeat(5000);
    for (value, shown) in [
        ("", "name = \"\""),
        ("  ", "name = \"  \""),
        (long.as_str(), "name = \"xxx"),
    ] {
        std::fs::write(
            d.join("n.toml"),
            format!("base = \"compact\"\nname = \"{value}\"\n"),
        )
        .unwrap();
        let e = fails(&["run", "--vehicle", "n.toml", "--plots", "none"], &d);
        assert!(
            e.contains(shown) && e.contains("must be 1..200 characters"),
            "{e}"
        );
        assert!(e.len() < 300, "{e}");
    }
    std::fs::write(d.join("n.toml"), "base = \"compact\"\nname = \"a\\nb\"\n").unwrap();
    let e = fails(&["run", "--vehicle", "n.toml", "--plots", "none"], &d);
    assert!(e.contains("no line breaks"), "{e}");
}

#[test]
fn check_refuses_a_sample_period_it_cannot_use_in_one_short_line() {
    let d = tmp("check-sample-period");
    // Before: 1e300 checked one sample, "sampled every 1000...000 s" with 301 digits; 100 s on
    // the 30 s run checked one sample too; 1e-300 echoed "0.000... (302 characters)".
    for (v, want) in [
        (
            "1e300",
            "--sample-period = 1e300: must be at most the run's duration (30 s)",
        ),
        (
            "100",
            "--sample-period = 100: must be at most the run's duration (30 s)",
        ),
        (
            "1e-300",
            "--sample-period = 1e-300 over 30 s: 3.000e301 samples",
        ),
    ] {
        let e = fails(&["check", "--requirement", "AT1", "--sample-period", v], &d);
        assert!(e.contains(want) && e.len() < 200, "{v}: {e}");
    }
}

#[test]
fn falsify_refuses_more_initial_samples_than_its_budget() {
    let d = tmp("falsify-initial");
    // Before: --initial-samples 1000000000 built a billion-point design (tens of GB) before the
    // first simulation and printed nothing for minutes; --bound-margin 1e300 echoed 302 digits.
    let start = std::time::Instant::now();
    let e = fails(
        &[
            "falsify",
            "--requirement",
            "AT1",
            "--initial-samples",
            "1000000000",
        ],
        &d,
    );
    assert!(
        e.contains("--initial-samples = 1000000000: must be at most --budget (300)"),
        "{e}"
    );
    assert!(start.elapsed().as_secs_f64() < 5.0);
    let e = fails(
        &["falsify", "--requirement", "AT1", "--bound-margin", "1e300"],
        &d,
    );
    assert!(
        e.contains("--bound-margin = 1e300: must lie within 0..10"),
        "{e}"
    );
    // As many as the budget is allowed.
    ok(
        &[
            "falsify",
            "--requirement",
            "AT1",
            "--budget",
            "5",
            "--initial-samples",
            "5",
        ],
        &d,
    );
}

#[test]
fn tiny_values_are_refused_or_echoed_in_exponent_notation() {
    let d = tmp("tiny-values");
    // Before: run --duration 1e-300 said "... the run's duration (0.000... (303 characters) s)",
    // bench --duration 1e-300 timed 100 runs of "0.000...1 s" with 300 digits.
    for args in [
        &["run", "--duration", "1e-300"][..],
        &["bench", "--duration", "1e-300"][..],
    ] {
        let e = fails(args, &d);
        assert!(
            e.contains("--duration = 1e-300: must be at least 0.001 s"),
            "{args:?}: {e}"
        );
    }
    // Legal tiny values of optimize-gears are printed as 1e-300.
    let out = ok(
        &[
            "optimize-gears",
            "--preset",
            "compact",
            "--cycle",
            "hwfet",
            "--min-dwell",
            "1e-300",
            "--reserve",
            "1e-300",
        ],
        &d,
    );
    let first = out.lines().next().unwrap();
    assert!(
        first.contains("min dwell 1e-300 s, reserve 1e-300 %") && first.len() < 250,
        "{first}"
    );
}

#[test]
fn a_car_held_at_rest_gets_its_fuel_without_a_per_distance_figure() {
    let d = tmp("held-at-rest");
    // compact idling 20 s on its brakes (an idle-fuel check) said 'summary.json: a result is not
    // a finite number (fuel.l_per_100km = NaN) ... nothing was written'.
    std::fs::write(
        d.join("idle.toml"),
        "duration_s = 20\n[throttle_pct]\ninterpolation = \"linear\"\npoints = [[0, 0]]\n\
         [brake_nm]\ninterpolation = \"previous\"\npoints = [[0, 3000]]\n",
    )
    .unwrap();
    let args = [
        "run",
        "--preset",
        "compact",
        "--scenario",
        "idle.toml",
        "--plots",
        "none",
        "--out",
        "idle",
    ];
    ok(&args, &d);
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("idle/summary.json")).unwrap())
            .unwrap();
    let fuel = &s["fuel"];
    // 20 s of idle at about 0.13..0.3 g/s.
    let g = fuel["fuel_g"].as_f64().unwrap();
    assert!((1.0..10.0).contains(&g), "{fuel}");
    for k in ["l_per_100km", "mpg_us", "co2_g_per_km"] {
        assert!(fuel[k].is_null(), "{k}: {fuel}");
    }
    assert!(s["distance_m"].as_f64().unwrap() < 1.0, "{s}");
    let json = ok(&[&args[..], &["--json"]].concat(), &d);
    assert!(json.contains("\"l_per_100km\": null"), "{json}");
}

#[test]
fn map_and_converter_values_beyond_any_car_are_refused_by_name() {
    let d = tmp("map-ranges");
    // Each ran to 'integration failed: step size ... fell below the minimum' without a field, or
    // crawled (K = 1: five million steps for 5 s), or ran with an inverted pedal or a fuel map of
    // a tonne per second (exit 0).
    let torque =
        "[engine.torque_map_nm]\nthrottle_pct = [0.0, 100.0]\nspeed_rpm = [500.0, 6000.0]\n";
    let k = "[converter.capacity_factor_rpm_per_sqrt_nm]\nspeed_ratio = [0.0, 0.5, 0.95]\n";
    let cases = [
        (
            format!("{torque}torque_nm = [[-10.0, -50.0], [1e300, 1e300]]"),
            "engine.torque_map_nm.torque_nm[1][0] = 1e300: must lie within",
        ),
        (
            format!("{torque}torque_nm = [[-1e5, -1e5], [100.0, 100.0]]"),
            "engine.torque_map_nm.torque_nm[0][0] = -100000: must lie within",
        ),
        (
            format!("{torque}torque_nm = [[100.0, 150.0], [-10.0, -50.0]]"),
            "engine.torque_map_nm.torque_nm[1][0] = -10: the torque at the highest throttle",
        ),
        (
            "[engine.fuel.rate_map_gps]\nspeed_rpm = [500.0, 6000.0]\ntorque_nm = [0.0, 150.0]\n\
             rate_gps = [[0.1, 1e6], [0.5, 5.0]]"
                .to_string(),
            "engine.fuel.rate_map_gps.rate_gps[0][1] = 1000000: must lie within",
        ),
        (
            format!("{k}values = [1e-300, 1e-300, 1e-300]"),
            "converter.capacity_factor_rpm_per_sqrt_nm.values[0] = 1e-300: must be at least 20",
        ),
        (
            format!("{k}values = [144.0, 1.0, 300.0]"),
            "converter.capacity_factor_rpm_per_sqrt_nm.values[1] = 1.0: must be at least 20",
        ),
        (
            "[converter.torque_ratio]\nspeed_ratio = [0.0, 1.0]\nvalues = [1e300, 1.0]"
                .to_string(),
            "converter.torque_ratio.values[0] = 1e300: must lie within",
        ),
        (
            "[converter.overrun.coast_table]\nspeed_ratio = [1.05, 1.1]\n\
             capacity_factor_rpm_per_sqrt_nm = [5.0, 300.0]\ntorque_ratio = 0.987"
                .to_string(),
            "converter.overrun.coast_table.capacity_factor_rpm_per_sqrt_nm[0] = 5.0: must be at least 20",
        ),
        // The coupling-point rule named an internal `.x`.
        (
            "[converter.capacity_factor_rpm_per_sqrt_nm]\nspeed_ratio = [0.0, 0.5, 1.0]\n\
             values = [144.0, 160.0, 300.0]"
                .to_string(),
            "converter.capacity_factor_rpm_per_sqrt_nm.speed_ratio[2] = 1.0: with overrun",
        ),
    ];
    for (i, (table, expected)) in cases.iter().enumerate() {
        let f = format!("map{i}.toml");
        std::fs::write(d.join(&f), format!("base = \"compact\"\n{table}\n")).unwrap();
        let e = fails(
            &["run", "--vehicle", &f, "--duration", "5", "--plots", "none"],
            &d,
        );
        assert!(e.contains(expected), "{table}\n{e}");
        assert_eq!(e.trim().lines().count(), 1, "{e}");
    }
}

/// A spec file with the given EPA road-load coefficients.
fn spec_with_road_load(a: &str, b: &str, c: &str) -> String {
    format!(
        "name = \"x\"\ntest_weight_lb = 3375\ndisplacement_l = 2.5\nrated_power_hp = 186\ngears = 6\n\
         axle_ratio = 3.2\nnv_ratio = 26.0\n[road_load]\nunits = \"epa\"\na_lbf = {a}\n\
         b_lbf_per_mph = {b}\nc_lbf_per_mph2 = {c}\n"
    )
}

#[test]
fn vehicle_files_are_not_written_over_the_file_they_read() {
    let d = tmp("out-is-input");
    // `from-spec spec.toml --out spec.toml` replaced the user's spec with the car file (exit 0).
    let spec = spec_with_road_load("27.5", "0.12", "0.0175");
    std::fs::write(d.join("spec.toml"), &spec).unwrap();
    for out in ["spec.toml", "./spec.toml"] {
        let e = fails(&["vehicle", "from-spec", "spec.toml", "--out", out], &d);
        assert_eq!(
            e.trim_end(),
            format!("error: --out = {out}: is the file read (spec.toml); must be another file (writing would replace it)")
        );
    }
    assert_eq!(std::fs::read_to_string(d.join("spec.toml")).unwrap(), spec);
    std::fs::write(d.join("c410.toml"), "base = \"compact\"\n").unwrap();
    let e = fails(
        &["vehicle", "resolve", "c410.toml", "--out", "c410.toml"],
        &d,
    );
    assert!(e.contains("is the file read (c410.toml)"), "{e}");
    assert_eq!(
        std::fs::read_to_string(d.join("c410.toml")).unwrap(),
        "base = \"compact\"\n"
    );
    ok(
        &["vehicle", "from-spec", "spec.toml", "--out", "car.toml"],
        &d,
    );
}

#[test]
fn a_spec_without_road_load_is_refused() {
    let d = tmp("spec-no-road-load");
    // A = B = C = 0 built a car with no road load at all (the README: 'the road load must be
    // positive over 0..200 km/h'); A = 0 with B < 0 said '= -0.000 N at 0.0 km/h'.
    for ((a, b, c), expected) in [
        (
            ("0", "0", "0"),
            "error: spec.toml:10:1: road_load.a_lbf = 0: with the other coefficients 0 the road load vanishes at every speed",
        ),
        (
            ("0", "-0.5", "0.0175"),
            "error: spec.toml:11:1: road_load.b_lbf_per_mph = -0.5: as f1_n_per_mps = -4.97",
        ),
    ] {
        std::fs::write(d.join("spec.toml"), spec_with_road_load(a, b, c)).unwrap();
        let e = fails(&["vehicle", "from-spec", "spec.toml", "--out", "car.toml"], &d);
        assert!(e.starts_with(expected), "{e}");
        assert_eq!(e.trim().lines().count(), 1, "{e}");
        assert!(!e.contains("-0.000"), "{e}");
        assert!(!d.join("car.toml").exists());
    }
    let e = fails(
        &["vehicle", "from-spec", "spec.toml", "--out", "car.toml"],
        &d,
    );
    assert!(e.contains("negative just above 0 km/h (f0 = 0)"), "{e}");
}

/// Writes `loose.toml`: `compact` with a converter too loose to move the car off (a capacity
/// factor of 5000 rpm/sqrt(N m) at every speed ratio).
fn write_loose_car(d: &std::path::Path) {
    std::fs::write(
        d.join("loose.toml"),
        "base = \"compact\"\n[converter.capacity_factor_rpm_per_sqrt_nm]\n\
         speed_ratio = [0.0, 0.5, 0.95]\nvalues = [5000.0, 5000.0, 5000.0]\n",
    )
    .unwrap();
}

#[test]
fn vehicle_epa_says_why_a_car_that_does_not_move_has_no_fuel_economy() {
    let d = tmp("epa-no-move");
    // A converter too loose to move the car off: 'the runs gave no finite fuel economy:
    // Predicted { city_mpg: 0.0, highway_mpg: NaN, bag_mpg: [0.0, 0.0, 0.0] }'.
    write_loose_car(&d);
    let e = fails(&["vehicle", "epa", "--vehicle", "loose.toml"], &d);
    assert_eq!(
        e.trim_end(),
        "error: compact: no fuel economy: the car drove 0 m in FTP-75's bags 1-2 (12 km long), 0 m in bag 3 (5.8 km) and 0 m in HWFET (16.5 km): it does not follow the cycles"
    );
}

#[test]
fn optimize_gears_says_why_a_car_that_does_not_move_has_no_comparison() {
    let d = tmp("dp-no-move");
    // 'the plan: a result is not a finite number (forward_dp_gears.l_per_100km = NaN): the input
    // is outside what the model computes; nothing was written'.
    write_loose_car(&d);
    let e = fails(
        &[
            "optimize-gears",
            "--vehicle",
            "loose.toml",
            "--cycle",
            "udds",
        ],
        &d,
    );
    assert_eq!(
        e.trim_end(),
        "error: the forward simulation with the DP's gears drove 0 m of the cycle's 11990 m: the car does not follow the cycle, so there is nothing to compare the bound with"
    );
}

#[test]
fn a_quasi_static_run_says_when_the_car_cannot_drive_the_trace() {
    let d = tmp("quasi-cannot");
    // 100 km/h up a 15 % grade: compact cannot hold it (the dynamic model ends at 93.5 km/h),
    // the quasi-static run printed 'final speed 100.0 km/h' and 'trace RMSE 0.00 km/h'.
    std::fs::write(
        d.join("climb.csv"),
        "time_s,speed_kmh,grade_pct\n0,0,15\n30,100,15\n400,100,15\n",
    )
    .unwrap();
    let args = [
        "run",
        "--preset",
        "compact",
        "--cycle",
        "climb.csv",
        "--model",
        "quasi-static",
        "--plots",
        "none",
    ];
    let out = ok(&args, &d);
    assert!(
        out.contains("warning: the car cannot drive this trace: for "),
        "{out}"
    );
    let s = std::fs::read_to_string(d.join("out/summary.json")).unwrap();
    assert!(s.contains("the car cannot drive this trace"), "{s}");
    // The work full throttle lacks is booked as the trace's shortfall: the audit closes.
    assert!(!out.contains("energy audit does not close"), "{out}");
    let j: serde_json::Value = serde_json::from_str(&s).unwrap();
    assert!(
        j["energy"]["trace_shortfall_j"].as_f64().unwrap() > 0.0,
        "{s}"
    );
    assert!(j["energy"]["residual_rel"].as_f64().unwrap() < 1e-5, "{s}");
    let html = std::fs::read_to_string(d.join("out/report.html")).unwrap();
    assert!(html.contains("<code>trace_shortfall_j</code>"));
    // A trace the car can drive gets no such warning.
    let out = ok(
        &[
            "run",
            "--preset",
            "compact",
            "--cycle",
            "udds",
            "--model",
            "quasi-static",
            "--plots",
            "none",
        ],
        &d,
    );
    assert!(!out.contains("cannot drive"), "{out}");
}

#[test]
fn a_car_at_rest_ends_at_zero_not_minus_zero() {
    let d = tmp("minus-zero");
    // A converter too loose to move compact off: 'final speed -0.0 km/h'.
    std::fs::write(
        d.join("loose.toml"),
        "base = \"compact\"\n[converter.capacity_factor_rpm_per_sqrt_nm]\n\
         speed_ratio = [0.0, 0.5, 0.95]\nvalues = [3000.0, 3000.0, 3000.0]\n",
    )
    .unwrap();
    let out = ok(&["run", "--vehicle", "loose.toml", "--plots", "none"], &d);
    assert!(out.contains(", final speed 0.0 km/h,"), "{out}");
}

#[test]
fn fmu_refuses_a_folder_its_own_vehicle_file_and_a_name_without_fmu() {
    let d = tmp("fmu-out");
    std::fs::write(
        d.join("heavy.toml"),
        "base = \"compact\"\n[vehicle]\nmass_kg = 1600.0\n",
    )
    .unwrap();
    std::fs::create_dir(d.join("dd")).unwrap();
    // `--out heavy.toml` wrote the FMU's zip over the vehicle file (exit 0); a folder said
    // 'cannot write dd: Is a directory (os error 21)'; `--out x.txt` wrote an FMU no importer
    // opens.
    let e = fails(
        &["fmu", "--vehicle", "heavy.toml", "--out", "heavy.toml"],
        &d,
    );
    assert!(
        e.contains("--out = heavy.toml: is the file read (heavy.toml)"),
        "{e}"
    );
    assert!(std::fs::read_to_string(d.join("heavy.toml"))
        .unwrap()
        .starts_with("base = "));
    let e = fails(&["fmu", "--vehicle", "heavy.toml", "--out", "dd"], &d);
    assert_eq!(
        e.trim_end(),
        "error: --out = dd: is a folder; must be the FMU to write (e.g. --out dd/heavy.fmu)"
    );
    let e = fails(&["fmu", "--out", "x.txt"], &d);
    assert_eq!(
        e.trim_end(),
        "error: --out = x.txt: an FMU's file name ends in .fmu (FMI 3.0 and 2.0 both require it; e.g. --out seed.fmu)"
    );
    assert!(!d.join("x.txt").exists());
    assert!(files(&d.join("dd")).is_empty());
}

#[test]
fn a_duration_past_the_cycles_end_is_said() {
    let d = tmp("past-the-end");
    // udds --duration 2000 printed 10.36 L/100 km (the cycle's: 8.57) as the run's fuel, with
    // 631 s of idle after the trace's end and no word of it.
    let o = atsim(
        &[
            "run",
            "--preset",
            "compact",
            "--cycle",
            "udds",
            "--duration",
            "1400",
            "--plots",
            "none",
        ],
        &d,
    );
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        stderr(&o).contains(
            "note: --duration = 1400 s runs 31 s past the end of udds (1369 s): the trace's last speed (0.0 km/h) holds that long"
        ),
        "{}",
        stderr(&o)
    );
    // Within the cycle: no note.
    let o = atsim(
        &[
            "run",
            "--preset",
            "compact",
            "--cycle",
            "udds",
            "--duration",
            "100",
            "--plots",
            "none",
        ],
        &d,
    );
    assert!(!stderr(&o).contains("past the end"), "{}", stderr(&o));
}
