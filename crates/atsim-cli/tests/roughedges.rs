//! End-to-end tests of small rough edges that two new-user passes noticed: an output file given
//! as a folder, scenario points beyond any run, figures that print a placeholder; then (the
//! next pass) a four-speed spec with its ratios.

mod common;
use common::*;

#[test]
fn vehicle_resolve_and_from_spec_refuse_a_folder_as_the_file_to_write() {
    let d = tmp("out-folder");
    std::fs::write(d.join("c410.toml"), "base = \"compact\"\n").unwrap();
    std::fs::create_dir(d.join("dd")).unwrap();
    // Before: "cannot write 'dd': Is a directory (os error 21)".
    let e = fails(&["vehicle", "resolve", "c410.toml", "--out", "dd"], &d);
    assert_eq!(
        e.trim_end(),
        "error: --out = dd: is a folder; must be the vehicle file to write (e.g. --out dd/c410-full.toml)"
    );
    // The folder is refused before the spec file is read.
    let e = fails(&["vehicle", "from-spec", "c410.toml", "--out", "dd"], &d);
    assert_eq!(
        e.trim_end(),
        "error: --out = dd: is a folder; must be the vehicle file to write (e.g. --out dd/c410.toml)"
    );
    assert!(files(&d.join("dd")).is_empty());
    // A file path still works, and says what it wrote.
    let out = ok(
        &["vehicle", "resolve", "c410.toml", "--out", "dd/full.toml"],
        &d,
    );
    assert!(out.contains("wrote dd/full.toml"), "{out}");
}

#[test]
fn performance_names_an_unsettled_top_speed_without_a_placeholder_gear() {
    let d = tmp("perf-unsettled");
    // A 9 t compact still climbs after 300 s at full throttle: the table said "top speed
    // not reached in gear -".
    let text = ok(&["preset", "show", "compact"], &d);
    let heavy: String = text
        .lines()
        .map(|l| {
            if l.starts_with("mass_kg = ") {
                "mass_kg = 9000\n".to_string()
            } else {
                format!("{l}\n")
            }
        })
        .collect();
    std::fs::write(d.join("heavy.toml"), heavy).unwrap();
    let out = ok(&["performance", "--vehicle", "heavy.toml"], &d);
    assert!(!out.contains("gear -") && !out.contains("-> -"), "{out}");
    let line = out.lines().find(|l| l.contains("top speed")).unwrap();
    assert!(
        line.starts_with("  top speed           not settled (road load = full load: "),
        "{line}"
    );
    assert!(
        out.contains("note: top_speed_kmh: not settled after 300 s"),
        "{out}"
    );
}

#[test]
fn performance_says_a_stall_force_beyond_the_weight_has_no_grade_limit() {
    let d = tmp("perf-stall");
    // seed's stall force (21 kN) exceeds its weight: the table said "stall force: not
    // reached", the opposite of the note below it.
    let out = ok(&["performance", "--preset", "seed"], &d);
    let line = out.lines().find(|l| l.contains("start grade")).unwrap();
    assert!(
        line.contains("(stall force: no limit, more than the weight; tyre grip"),
        "{line}"
    );
    assert!(!out.contains("not reached"), "{out}");
    // A figure that exists is still printed (compact).
    let out = ok(&["performance", "--preset", "compact"], &d);
    let line = out.lines().find(|l| l.contains("start grade")).unwrap();
    assert!(
        line.contains("(stall force: ") && line.contains(" %; tyre grip"),
        "{line}"
    );
}

#[test]
fn from_spec_takes_a_four_speed_whose_ratios_are_given() {
    let d = tmp("spec-4-gears");
    let spec = "name = \"old4\"\ntest_weight_lb = 3375\ndisplacement_l = 2.5\nrated_power_hp = 186\ngears = 4\nratios = [3.06, 1.63, 1.0, 0.70]\naxle_ratio = 3.2\nnv_ratio = 32.0\n[road_load]\nunits = \"epa\"\na_lbf = 27.5\nb_lbf_per_mph = -0.05\nc_lbf_per_mph2 = 0.0175\n";
    std::fs::write(d.join("s4.toml"), spec).unwrap();
    // Before: "gears = 4: must lie within 5..10 (the ratio sets atsim knows)", with the ratios
    // given.
    let out = ok(&["vehicle", "from-spec", "s4.toml", "--out", "c4.toml"], &d);
    assert!(out.contains("4 gears"), "{out}");
    ok(
        &[
            "run",
            "--vehicle",
            "c4.toml",
            "--cycle",
            "ftp75",
            "--plots",
            "none",
            "--out",
            "r4",
        ],
        &d,
    );
    // Without ratios the message says what is missing.
    std::fs::write(
        d.join("s4n.toml"),
        spec.replace("ratios = [3.06, 1.63, 1.0, 0.70]\n", ""),
    )
    .unwrap();
    let e = fails(&["vehicle", "from-spec", "s4n.toml", "--out", "c.toml"], &d);
    assert!(
        e.contains("gears = 4: must lie within 5..10 without ratios") && e.contains("give ratios"),
        "{e}"
    );
    std::fs::write(
        d.join("s1.toml"),
        spec.replace("gears = 4", "gears = 2")
            .replace("[3.06, 1.63, 1.0, 0.70]", "[1.5, 1.0]"),
    )
    .unwrap();
    let e = fails(&["vehicle", "from-spec", "s1.toml", "--out", "c.toml"], &d);
    assert!(
        e.contains("gears = 2: must lie within 3..10 with ratios given"),
        "{e}"
    );
}

#[test]
fn compare_schedules_says_a_car_that_cannot_move_off_cannot_move() {
    let d = tmp("compare-no-move");
    // Before: "'compact': economy shift map: the designed map is refused:
    // shift.downshift_speed_mps = 0 m/s at 0 % throttle: the 2->1 downshift line must stay below
    // the 1->2 upshift line (0 m/s there), or the gear hunts between 1 and 2".
    std::fs::write(
        d.join("loose.toml"),
        "base = \"compact\"\n[converter.capacity_factor_rpm_per_sqrt_nm]\n\
         speed_ratio = [0.0, 0.5, 0.95]\nvalues = [5000.0, 5000.0, 5000.0]\n",
    )
    .unwrap();
    let e = fails(&["compare-schedules", "--vehicle", "loose.toml"], &d);
    assert_eq!(
        e.trim_end(),
        "error: 'compact': the car cannot move off: at full throttle in 1st its wheel force at rest is 115 N, no more than the road load of 122 N there, so there are no shift maps to compare"
    );
}

#[test]
fn vehicle_epa_words_its_trace_warning_for_the_model_that_ran() {
    let d = tmp("epa-quasi-warning");
    let f = preset_with(&d, "compact", "mass_kg", "50000");
    // Before, with --model quasi-static: "left EPA's speed tolerance band (+-2 mph, +-1 s) for
    // 1320.0 s ...": that model's speeds are the trace's, it leaves no band.
    let o = atsim(
        &["vehicle", "epa", "--vehicle", &f, "--model", "quasi-static"],
        &d,
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let e = stderr(&o);
    assert!(
        e.starts_with("warning: compact cannot drive the cycles: for 1320.0 s of the three runs full throttle does not give the torque the trace demands; the quasi-static model follows the trace regardless")
            && e.contains("not comparable with EPA's (--model dynamic shows what the car does)"),
        "{e}"
    );
    assert!(!e.contains("band"), "{e}");
    // The dynamic model's warning still names the band.
    let o = atsim(&["vehicle", "epa", "--vehicle", &f], &d);
    assert!(
        stderr(&o).starts_with("warning: compact left EPA's speed tolerance band"),
        "{}",
        stderr(&o)
    );
    // fleet's: a copy of the first car with 40 hp instead of 255.
    let file =
        include_str!("../../../data/vehicles/epa_2022_test_car_list_conventional_AT_train.csv");
    let mut lines = file.lines();
    let header = lines.next().unwrap();
    let slow: Vec<String> = lines
        .take(2)
        .map(|l| {
            l.replacen(",Both,255,", ",Both,40,", 1)
                .replacen("8B66909", "SLOWCAR", 1)
        })
        .collect();
    std::fs::write(
        d.join("list.csv"),
        format!("{header}\n{}\n", slow.join("\n")),
    )
    .unwrap();
    let o = atsim(
        &[
            "fleet",
            "list.csv",
            "--out",
            "res",
            "--model",
            "quasi-static",
        ],
        &d,
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let e = stderr(&o);
    assert!(
        e.starts_with("warning: 1 of 1 cars cannot drive the cycles: on the three runs full throttle does not give the torque the trace demands")
            && e.contains("SLOWCAR")
            && !e.contains("band (")
            && !e.contains("of it at full throttle"),
        "{e}"
    );
}

#[test]
fn a_cycle_that_starts_after_0_s_is_refused_at_its_first_row() {
    let d = tmp("cycle-late-start");
    // Before: ran (exit 0) with a standstill from 0 to 5 s that the file does not have.
    std::fs::write(
        d.join("late.csv"),
        "time_s,speed_mps\n5,0\n15,10\n25,10\n35,0\n",
    )
    .unwrap();
    let e = fails(&["run", "--cycle", "late.csv", "--plots", "none"], &d);
    assert_eq!(
        e.trim_end(),
        "error: late.csv:2:1: time_s = 5: the first time must be 0 (a run starts at 0 s; add a row at 0 s or shift the times)"
    );
}

#[test]
fn a_byte_order_mark_does_not_shift_the_column() {
    let d = tmp("bom-column");
    // Before: "bom.toml:1:12: extra `=`" (the editor's column 11) and "spec.toml:1:10".
    std::fs::write(d.join("bom.toml"), "\u{feff}mass_kg = = 3\n").unwrap();
    let e = fails(&["run", "--vehicle", "bom.toml", "--plots", "none"], &d);
    assert!(e.starts_with("error: bom.toml:1:11: "), "{e}");
    std::fs::write(d.join("spec.toml"), "\u{feff}gears = = 4\n").unwrap();
    let e = fails(
        &["vehicle", "from-spec", "spec.toml", "--out", "c.toml"],
        &d,
    );
    assert!(e.starts_with("error: spec.toml:1:9: "), "{e}");
}

#[test]
fn a_tables_error_about_one_key_points_at_that_key() {
    let d = tmp("table-key-line");
    // Before: "t.toml:3:1: converter.capacity_factor_rpm_per_sqrt_nm.values has 2 values: ..."
    // (the table's header line) for the `values` on line 5.
    std::fs::write(
        d.join("t.toml"),
        "base = \"compact\"\n\n[converter.capacity_factor_rpm_per_sqrt_nm]\n\
         speed_ratio = [0.0, 0.5, 0.95]\nvalues = [5000.0, 5000.0]\n",
    )
    .unwrap();
    let e = fails(&["run", "--vehicle", "t.toml", "--plots", "none"], &d);
    assert_eq!(
        e.trim_end(),
        "error: t.toml:5:1: converter.capacity_factor_rpm_per_sqrt_nm.values has 2 values: needs one per speed_ratio breakpoint (3)"
    );
    // The same in a complete file (no base): line 103, not the header's 101.
    let text = ok(&["preset", "show", "compact"], &d);
    let full = text.replacen(
        "values = [144.4, 144.3, 144.6,",
        "values = [144.3, 144.6,",
        1,
    );
    std::fs::write(d.join("full.toml"), full).unwrap();
    let e = fails(&["run", "--vehicle", "full.toml", "--plots", "none"], &d);
    let at = text
        .lines()
        .position(|l| l.starts_with("values = [144.4, 144.3,"))
        .unwrap()
        + 1;
    assert!(
        e.starts_with(&format!(
            "error: full.toml:{at}:1: converter.capacity_factor_rpm_per_sqrt_nm.values has 27 values"
        )),
        "{e}"
    );
}

#[test]
fn value_errors_echo_the_number_as_written() {
    let d = tmp("value-as-written");
    // Before: "solver.rtol = 0.000000000000001: must lie within 1e-12..=0.1".
    let f = preset_with(&d, "compact", "rtol", "1e-15");
    let e = fails(&["run", "--vehicle", &f, "--plots", "none"], &d);
    assert!(e.contains(": solver.rtol = 1e-15: must lie within"), "{e}");
    // In a file with a base, too.
    std::fs::write(
        d.join("b.toml"),
        "base = \"compact\"\n[solver]\nrtol = 1e-15\n",
    )
    .unwrap();
    let e = fails(&["run", "--vehicle", "b.toml", "--plots", "none"], &d);
    // With the line and column of its key (before: none).
    assert!(
        e.starts_with("error: b.toml:3:1: solver.rtol = 1e-15: "),
        "{e}"
    );
    // A field the file takes from its base has no line in it: the message names no line.
    std::fs::write(
        d.join("c.toml"),
        "base = \"compact\"\n[gearbox]\nratios = [3.0, 2.0, 1.4, 1.0, 0.8]\n",
    )
    .unwrap();
    let e = fails(&["run", "--vehicle", "c.toml", "--plots", "none"], &d);
    assert!(e.starts_with("error: c.toml: "), "{e}");
}

#[test]
fn a_number_the_parser_refuses_gets_the_rule() {
    let d = tmp("parse-rules");
    // Before: "invalid digit found in string", "invalid float literal" (Rust's parse errors).
    for (args, expected) in [
        (
            vec!["bench", "--runs", "-1"],
            "error: invalid value '-1' for '--runs <N>': must be a whole number >= 0; see atsim bench --help",
        ),
        (
            vec!["falsify", "--budget", "1.5"],
            "error: invalid value '1.5' for '--budget <N>': must be a whole number >= 0; see atsim falsify --help",
        ),
        (
            vec!["run", "--sample-period", "x"],
            "error: invalid value 'x' for '--sample-period <S>': must be a number; see atsim run --help",
        ),
        (
            vec!["run", "--sample-period", ""],
            "error: invalid value '' for '--sample-period <S>': must be a number; see atsim run --help",
        ),
    ] {
        let o = atsim(&args, &d);
        assert_eq!(o.status.code(), Some(2), "{args:?}");
        assert_eq!(stderr(&o).trim_end(), expected, "{args:?}");
    }
}
