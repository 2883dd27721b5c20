//! End-to-end tests of `atsim shiftmap`, `--shift-map` and `atsim performance`.

mod common;
use common::*;

#[test]
fn shiftmap_writes_a_file_that_run_accepts_and_that_takes_effect() {
    let d = tmp("write");
    let mut shifts = Vec::new();
    for s in ["performance", "economy", "balanced"] {
        let file = format!("{s}.toml");
        let png = format!("{s}.png");
        let out = ok(
            &[
                "shiftmap",
                "--preset",
                "compact",
                "--strategy",
                s,
                "--out",
                &file,
                "--plots",
                &png,
            ],
            &d,
        );
        assert!(
            out.contains(&format!("{s} shift map written to {file}")),
            "{out}"
        );
        // Upshift speeds at 0 / 50 / 100 % for the three gear pairs, rising with throttle.
        for pair in ["1 -> 2", "2 -> 3", "3 -> 4"] {
            let line = out
                .lines()
                .find(|l| l.trim_start().starts_with(pair))
                .unwrap();
            let v: Vec<f64> = line
                .split_whitespace()
                .skip(3)
                .map(|x| x.parse().unwrap())
                .collect();
            assert_eq!(v.len(), 3, "{line}");
            assert!(
                v[0] > 10.0 && v[0] <= v[1] && v[1] <= v[2] && v[2] < 200.0,
                "{line}"
            );
        }
        let text = std::fs::read_to_string(d.join(&file)).unwrap();
        assert!(text.starts_with("# atsim shift map: strategy `"), "{text}");
        assert!(text.contains("\n[shift]\n"), "{text}");
        let png_bytes = std::fs::read(d.join(&png)).unwrap();
        assert_eq!(&png_bytes[1..4], b"PNG");
        ok(
            &[
                "run",
                "--preset",
                "compact",
                "--maneuver",
                "full-throttle",
                "--duration",
                "25",
                "--shift-map",
                &file,
                "--plots",
                "none",
                "--out",
                s,
            ],
            &d,
        );
        shifts.push(std::fs::read_to_string(d.join(s).join("shifts.csv")).unwrap());
    }
    // The maps differ, and so do the runs.
    assert_ne!(shifts[0], shifts[1]);
    assert_ne!(shifts[1], shifts[2]);
    // The drive-cycle form of the command line works too.
    ok(
        &[
            "run",
            "--preset",
            "compact",
            "--cycle",
            "udds",
            "--duration",
            "120",
            "--shift-map",
            "economy.toml",
            "--plots",
            "none",
            "--out",
            "udds",
        ],
        &d,
    );
    assert!(
        !files(&d).iter().any(|f| f.contains("partial")),
        "{:?}",
        files(&d)
    );
}

#[test]
fn the_shift_table_pasted_into_a_vehicle_file_gives_the_same_run() {
    let d = tmp("paste");
    ok(
        &[
            "shiftmap",
            "--preset",
            "compact",
            "--strategy",
            "economy",
            "--out",
            "eco.toml",
        ],
        &d,
    );
    let map = std::fs::read_to_string(d.join("eco.toml")).unwrap();
    let table = &map[map.find("\n[shift]\n").unwrap() + 1..];
    let car = ok(&["preset", "show", "compact"], &d);
    // Replace the vehicle file's [shift] table (up to the next table header) with the map's.
    let start = car.find("\n[shift]\n").unwrap() + 1;
    let rest = &car[start + "[shift]\n".len()..];
    let end = start + "[shift]\n".len() + rest.find("\n[").map_or(rest.len(), |i| i + 1);
    let edited = format!("{}{}{}", &car[..start], table, &car[end..]);
    assert_ne!(edited, car);
    std::fs::write(d.join("car.toml"), edited).unwrap();
    let run = |extra: &[&str], out: &str| {
        let mut args = vec![
            "run",
            "--maneuver",
            "full-throttle",
            "--duration",
            "20",
            "--plots",
            "none",
            "--out",
            out,
        ];
        args.extend_from_slice(extra);
        ok(&args, &d);
        std::fs::read_to_string(d.join(out).join("signals.csv")).unwrap()
    };
    let a = run(&["--vehicle", "car.toml"], "a");
    let b = run(&["--preset", "compact", "--shift-map", "eco.toml"], "b");
    let c = run(&["--preset", "compact"], "c");
    assert_eq!(a, b, "pasted table and --shift-map differ");
    assert_ne!(a, c, "the map made no difference");
}

#[test]
fn bad_input_gives_one_line_errors_and_no_output() {
    let d = tmp("bad");
    let e = fails(
        &[
            "shiftmap",
            "--preset",
            "compact",
            "--strategy",
            "fast",
            "--out",
            "x.toml",
        ],
        &d,
    );
    assert!(
        e.contains("--strategy = 'fast'") && e.contains("economy"),
        "{e}"
    );
    let e = fails(
        &[
            "shiftmap",
            "--preset",
            "nope",
            "--strategy",
            "economy",
            "--out",
            "x.toml",
        ],
        &d,
    );
    assert!(e.contains("'nope'"), "{e}");
    let e = fails(
        &[
            "shiftmap",
            "--preset",
            "compact",
            "--strategy",
            "economy",
            "--out",
            "x.toml",
            "--plot",
            "x.jpg",
        ],
        &d,
    );
    assert!(e.contains("--plots = 'x.jpg'") && e.contains(".png"), "{e}");
    let e = fails(
        &[
            "shiftmap",
            "--preset",
            "compact",
            "--strategy",
            "economy",
            "--out",
            "no/such/dir/x.toml",
        ],
        &d,
    );
    assert!(e.contains("no/such/dir/x.toml"), "{e}");
    assert!(files(&d).is_empty(), "{:?}", files(&d));

    // Shift-map files: unknown keys, malformed TOML, a missing file, a hunting map, the wrong
    // number of gears. Each error names the file.
    ok(
        &[
            "shiftmap",
            "--preset",
            "compact",
            "--strategy",
            "economy",
            "--out",
            "eco.toml",
        ],
        &d,
    );
    let good = std::fs::read_to_string(d.join("eco.toml")).unwrap();
    let hunting = {
        // Raise the 2->1 downshift at 100 % above the 1->2 upshift there.
        let i = good.rfind("    [0.0, ").unwrap();
        let j = i + good[i..].find(',').unwrap();
        let k = j + 2 + good[j + 2..].find(',').unwrap();
        format!("{}, 99.0{}", &good[..j], &good[k..])
    };
    let cases = [
        (
            "unknown",
            good.replace("initial_gear = 1", "initial_gear = 1\nfoo = 2"),
            "unknown field `foo`",
        ),
        (
            "malformed",
            good.replace("[shift]", "[shift"),
            "malformed.toml:",
        ),
        ("hunting", hunting, "hunts between 1 and 2"),
        (
            "gears",
            good.replace(", 447040.0]", "]"),
            "shift.upshift_speed_mps[0] = 3 columns",
        ),
        ("notable", "x = 1\n".to_string(), "unknown field `x`"),
    ];
    for (name, text, want) in cases {
        let file = format!("{name}.toml");
        std::fs::write(d.join(&file), text).unwrap();
        let e = fails(
            &[
                "run",
                "--preset",
                "compact",
                "--shift-map",
                &file,
                "--out",
                name,
            ],
            &d,
        );
        assert!(e.contains(&file) && e.contains(want), "{name}: {e}");
        assert!(!d.join(name).exists(), "{name}: output written");
        let e = fails(
            &["performance", "--preset", "compact", "--shift-map", &file],
            &d,
        );
        assert!(e.contains(want), "{name}: {e}");
    }
    let e = fails(&["run", "--shift-map", "missing.toml"], &d);
    assert!(e.contains("missing.toml"), "{e}");
}

#[test]
fn performance_prints_a_table_or_json() {
    let d = tmp("perf");
    let out = ok(&["performance", "--preset", "compact"], &d);
    for key in [
        "0-100 km/h",
        "0-400 m",
        "80-120 km/h",
        "top speed",
        "start grade",
    ] {
        assert!(out.contains(key), "{key}: {out}");
    }
    let j: serde_json::Value =
        serde_json::from_str(&ok(&["performance", "--preset", "compact", "--json"], &d)).unwrap();
    assert_eq!(j["preset"], "compact");
    assert!(j["shift_map"].is_null());
    let t100 = j["zero_to_100_kmh_s"].as_f64().unwrap();
    assert!((8.0..15.0).contains(&t100), "{j}");
    for key in [
        "zero_to_400_m_s",
        "speed_at_400_m_kmh",
        "kickdown_80_to_120_kmh_s",
        "top_speed_kmh",
        "top_speed_road_load_kmh",
        "max_start_grade_pct",
    ] {
        assert!(j[key].as_f64().unwrap() > 0.0, "{key}: {j}");
    }
    assert!(j["notes"].is_array());
    // With the performance schedule it is quicker than with the economy one.
    ok(
        &[
            "shiftmap",
            "--preset",
            "compact",
            "--strategy",
            "performance",
            "--out",
            "p.toml",
        ],
        &d,
    );
    ok(
        &[
            "shiftmap",
            "--preset",
            "compact",
            "--strategy",
            "economy",
            "--out",
            "e.toml",
        ],
        &d,
    );
    let t = |f: &str| {
        let j: serde_json::Value = serde_json::from_str(&ok(
            &[
                "performance",
                "--preset",
                "compact",
                "--shift-map",
                f,
                "--json",
            ],
            &d,
        ))
        .unwrap();
        assert_eq!(j["shift_map"], f);
        j["zero_to_100_kmh_s"].as_f64().unwrap()
    };
    assert!(t("p.toml") < t("e.toml"));
}

/// A car with one gear: the design tools run, `shiftmap` says its map never shifts (it printed
/// the table's heading over no rows) and writes a map that `run` accepts.
#[test]
fn a_one_gear_car_gets_a_map_that_never_shifts() {
    let d = tmp("one-gear");
    std::fs::write(
        d.join("one.toml"),
        "base = \"compact\"\n[gearbox]\nratios = [1.0]\n[shift]\nupshift_throttle_pct = [0.0, 100.0]\nupshift_speed_mps = [[447040.0], [447040.0]]\ndownshift_throttle_pct = [0.0, 100.0]\ndownshift_speed_mps = [[0.0], [0.0]]\n[lockup]\nmin_gear = 1\nengage_speed_mps = [15.0]\nrelease_speed_mps = [12.0]\n",
    )
    .unwrap();
    let out = ok(
        &[
            "shiftmap",
            "--vehicle",
            "one.toml",
            "--strategy",
            "economy",
            "--out",
            "sm",
        ],
        &d,
    );
    assert!(out.contains("one gear: the map never shifts"), "{out}");
    assert!(!out.contains("upshift speed"), "{out}");
    let run = ok(
        &[
            "run",
            "--vehicle",
            "one.toml",
            "--shift-map",
            "sm/shift_map.toml",
            "--plots",
            "none",
            "--out",
            "o",
        ],
        &d,
    );
    assert!(run.contains("0 shifts"), "{run}");
}
