//! End-to-end tests of `atsim vehicle from-spec` and `atsim fleet`.

mod common;
use common::*;

const SPEC: &str = r#"
name = "mazda3"
test_weight_lb = 3375
displacement_l = 2.5
rated_power_hp = 186
gears = 6
axle_ratio = 3.2
nv_ratio = 26.0
[road_load]
units = "epa"
a_lbf = 27.5
b_lbf_per_mph = -0.05
c_lbf_per_mph2 = 0.0175
"#;

#[test]
fn from_spec_writes_a_commented_vehicle_file_that_runs() {
    let d = tmp("from_spec");
    std::fs::write(d.join("spec.toml"), SPEC).unwrap();
    let out = ok(
        &["vehicle", "from-spec", "spec.toml", "--out", "car.toml"],
        &d,
    );
    assert!(out.contains("6 gears"), "{out}");
    let car = std::fs::read_to_string(d.join("car.toml")).unwrap();
    for k in ["[losses]", "[engine.thermal]", "# from N/V", "GM 6T40"] {
        assert!(car.contains(k), "{k}");
    }
    ok(
        &[
            "run",
            "--vehicle",
            "car.toml",
            "--maneuver",
            "passing",
            "--plots",
            "none",
            "--duration",
            "5",
        ],
        &d,
    );
    // A road load negative at speed is refused with the field and the rule; nothing is written.
    let bad = SPEC.replace("b_lbf_per_mph = -0.05", "b_lbf_per_mph = -3");
    std::fs::write(d.join("bad.toml"), bad).unwrap();
    let e = fails(
        &["vehicle", "from-spec", "bad.toml", "--out", "bad_car.toml"],
        &d,
    );
    assert!(
        e.contains("road_load.b_lbf_per_mph = -3") && e.contains("positive over 0..200 km/h"),
        "{e}"
    );
    assert!(!d.join("bad_car.toml").exists());
}

#[test]
fn fleet_models_the_good_rows_and_lists_the_bad_ones() {
    let d = tmp("fleet");
    let file =
        include_str!("../../../data/vehicles/epa_2022_test_car_list_conventional_AT_train.csv");
    let mut lines = file.lines();
    let header = lines.next().unwrap();
    // The first car's rows (its FTP and HWFE tests), then one row with a zero test weight.
    let first: Vec<&str> = lines.clone().take(2).collect();
    let bad = first[0]
        .replacen(",3875,", ",0,", 1)
        .replacen("8B66909", "BADCAR", 1);
    let text = format!("\u{feff}{header}\n{}\n{}\n{bad}\n", first[0], first[1]);
    std::fs::write(d.join("list.csv"), text).unwrap();
    // More workers asked for than cars: as many as cars (before: "on 100 threads" for one car).
    let out = ok(&["fleet", "list.csv", "--out", "res", "--jobs", "100"], &d);
    assert!(out.contains("1 cars modelled, 1 skipped"), "{out}");
    assert!(out.contains(" s on 1 thread\n"), "{out}");
    let mut f = files(&d.join("res"));
    f.sort();
    assert_eq!(f, ["fleet.csv", "fleet.png", "skipped.csv", "summary.json"]);
    let fleet = std::fs::read_to_string(d.join("res/fleet.csv")).unwrap();
    assert!(
        fleet.lines().next().unwrap().ends_with(",measured_note"),
        "{fleet}"
    );
    let row = fleet.lines().nth(1).unwrap();
    assert!(row.starts_with("8B66909,0,BMW,230i Coupe"), "{row}");
    let skipped = std::fs::read_to_string(d.join("res/skipped.csv")).unwrap();
    assert!(
        skipped.contains("BADCAR") && skipped.contains("Equivalent Test Weight"),
        "{skipped}"
    );
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("res/summary.json")).unwrap())
            .unwrap();
    let city = s["city"]["mae_pct"].as_f64().unwrap();
    assert!(city.is_finite() && city < 25.0, "{s}");
    assert_eq!(s["cars_without_reference"], 0, "{s}");
    // A file without EPA's columns is refused in one line and leaves nothing behind.
    std::fs::write(d.join("other.csv"), "a,b\n1,2\n").unwrap();
    let e = fails(&["fleet", "other.csv", "--out", "res2"], &d);
    assert!(e.contains("Test Vehicle ID"), "{e}");
    assert!(!d.join("res2").exists());
}

#[test]
fn fleet_flags_the_cars_that_leave_epas_speed_band() {
    let d = tmp("fleet-band");
    let file =
        include_str!("../../../data/vehicles/epa_2022_test_car_list_conventional_AT_train.csv");
    let mut lines = file.lines();
    let header = lines.next().unwrap();
    // The first car, and a copy of it with 40 hp instead of 255, which cannot keep up with
    // the cycles: before, fleet gave its figures with no word (only `vehicle epa` warned).
    let first: Vec<&str> = lines.take(2).collect();
    let slow: Vec<String> = first
        .iter()
        .map(|l| {
            l.replacen(",Both,255,", ",Both,40,", 1)
                .replacen("8B66909", "SLOWCAR", 1)
        })
        .collect();
    let text = format!("{header}\n{}\n{}\n{}\n", first.join("\n"), slow[0], slow[1]);
    std::fs::write(d.join("list.csv"), text).unwrap();
    let o = atsim(&["fleet", "list.csv", "--out", "res", "--jobs", "2"], &d);
    assert!(o.status.success(), "{}", stderr(&o));
    let e = stderr(&o);
    assert!(
        e.starts_with("warning: 1 of 2 cars left EPA's speed tolerance band")
            && e.contains("SLOWCAR")
            && !e.contains("8B66909"),
        "{e}"
    );
    let fleet = std::fs::read_to_string(d.join("res/fleet.csv")).unwrap();
    let head: Vec<&str> = fleet.lines().next().unwrap().split(',').collect();
    let col = |name: &str| head.iter().position(|h| *h == name).expect(name);
    let (band, wot) = (
        col("time_outside_band_s"),
        col("time_outside_band_full_throttle_s"),
    );
    for row in fleet.lines().skip(1) {
        let f: Vec<&str> = row.split(',').collect();
        let (t, w): (f64, f64) = (f[band].parse().unwrap(), f[wot].parse().unwrap());
        assert!(w <= t, "{row}");
        match f[0] {
            "SLOWCAR" => assert!(t > 10.0, "{row}"),
            _ => assert_eq!(t, 0.0, "{row}"),
        }
    }
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("res/summary.json")).unwrap())
            .unwrap();
    let out = s["cars_outside_band"]
        .as_array()
        .expect("cars_outside_band");
    assert_eq!(out.len(), 1, "{s}");
    assert_eq!(out[0]["test_vehicle_id"], "SLOWCAR", "{s}");
    assert!(
        out[0]["time_outside_band_s"].as_f64().unwrap() > 10.0,
        "{s}"
    );
}

#[test]
fn a_changed_final_drive_warns_and_does_not_strand_the_car() {
    let d = tmp("stranded");
    let car = ok(&["preset", "show", "compact"], &d)
        .replace("final_drive_ratio = 3.73\n", "final_drive_ratio = 4.1\n");
    assert!(car.contains("final_drive_ratio = 4.1\n"));
    std::fs::write(d.join("car.toml"), car).unwrap();
    let o = atsim(
        &[
            "run",
            "--vehicle",
            "car.toml",
            "--plots",
            "none",
            "--sample-period",
            "0.1",
        ],
        &d,
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let e = stderr(&o);
    assert!(e.contains("warning") && e.contains("does not fit"), "{e}");
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("out/summary.json")).unwrap())
            .unwrap();
    let rpm = s["max_engine_speed_rpm"].as_f64().unwrap();
    assert!(rpm < 6200.0, "{rpm}");
}

#[test]
fn vehicle_files_extend_a_preset_or_another_file() {
    let d = tmp("base");
    std::fs::create_dir_all(d.join("cars")).unwrap();
    std::fs::write(
        d.join("cars/c410.toml"),
        "base = \"compact\"\n[gearbox]\nfinal_drive_ratio = 4.1\n",
    )
    .unwrap();
    std::fs::write(
        d.join("cars/heavy.toml"),
        "base = \"c410.toml\"\nname = \"heavy\"\n[vehicle]\nmass_kg = 1500\n",
    )
    .unwrap();
    let args = [
        "run",
        "--vehicle",
        "cars/heavy.toml",
        "--plots",
        "none",
        "--duration",
        "5",
    ];
    let o = atsim(&args, &d);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(String::from_utf8_lossy(&o.stdout).starts_with("heavy / passing"));
    // The same car written out in full runs identically.
    let full = ok(&["preset", "show", "compact"], &d)
        .replace("final_drive_ratio = 3.73\n", "final_drive_ratio = 4.1\n")
        .replace("mass_kg = 1247.0\n", "mass_kg = 1500.0\n")
        .replace("name = \"compact\"\n", "name = \"heavy\"\n");
    std::fs::write(d.join("full.toml"), full).unwrap();
    let a = std::fs::read_to_string(d.join("out/summary.json")).unwrap();
    ok(
        &[
            "run",
            "--vehicle",
            "full.toml",
            "--plots",
            "none",
            "--duration",
            "5",
        ],
        &d,
    );
    let b = std::fs::read_to_string(d.join("out/summary.json")).unwrap();
    let strip = |s: &str| {
        let mut v: serde_json::Value = serde_json::from_str(s).unwrap();
        v.as_object_mut().unwrap().remove("wall_time_s");
        v["final_speed_mps"].clone()
    };
    assert_eq!(strip(&a), strip(&b));
    // A missing base is one clear error.
    std::fs::write(d.join("cars/bad.toml"), "base = \"nope\"\n").unwrap();
    let e = fails(&["run", "--vehicle", "cars/bad.toml"], &d);
    assert!(e.contains("unknown preset 'nope'"), "{e}");
}

#[test]
fn vehicle_resolve_writes_the_complete_file_that_runs_identically() {
    let d = tmp("resolve");
    std::fs::create_dir_all(d.join("cars")).unwrap();
    std::fs::write(
        d.join("cars/c410.toml"),
        "base = \"compact\"\n[gearbox]\nfinal_drive_ratio = 4.1\n",
    )
    .unwrap();
    std::fs::write(
        d.join("cars/heavy.toml"),
        "base = \"c410.toml\"\nname = \"heavy\"\n[vehicle]\nmass_kg = 1500\n",
    )
    .unwrap();
    let out = ok(
        &[
            "vehicle",
            "resolve",
            "cars/heavy.toml",
            "--out",
            "full.toml",
        ],
        &d,
    );
    assert!(
        out.contains("heavy: complete file") && out.contains("full.toml"),
        "{out}"
    );
    let full = std::fs::read_to_string(d.join("full.toml")).unwrap();
    assert!(!full.contains("\nbase ="), "{full}");
    assert!(full.contains("final_drive_ratio = 4.1\n"), "{full}");
    assert!(full.contains("mass_kg = 1500.0\n"), "{full}");
    // Only the changed keys differ from the preset's complete file.
    let preset = ok(&["preset", "show", "compact"], &d);
    assert!(preset.contains("[engine.fuel]") && full.contains("[engine.fuel]"));
    let run = |v: &str| {
        ok(
            &[
                "run",
                "--vehicle",
                v,
                "--cycle",
                "udds",
                "--duration",
                "120",
                "--plots",
                "none",
                "--sample-period",
                "0.5",
            ],
            &d,
        );
        let mut s: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(d.join("out/summary.json")).unwrap())
                .unwrap();
        s.as_object_mut().unwrap().remove("wall_time_s");
        s.as_object_mut().unwrap().remove("vehicle_file");
        s
    };
    assert_eq!(run("cars/heavy.toml"), run("full.toml"));
    // A file without a base resolves to itself; a missing file is one line naming it.
    ok(
        &["vehicle", "resolve", "full.toml", "--out", "again.toml"],
        &d,
    );
    assert_eq!(
        std::fs::read_to_string(d.join("again.toml"))
            .unwrap()
            .lines()
            .skip(2)
            .collect::<Vec<_>>(),
        full.lines().skip(2).collect::<Vec<_>>()
    );
    let e = fails(&["vehicle", "resolve", "nope.toml", "--out", "x.toml"], &d);
    assert!(e.contains("nope.toml") && e.lines().count() == 1, "{e}");
    assert!(!d.join("x.toml").exists());
}

#[test]
fn vehicle_epa_gives_compact_within_10_percent_of_the_saturn_sl2() {
    let d = tmp("vehicle_epa");
    let j: serde_json::Value = serde_json::from_str(&ok(
        &["vehicle", "epa", "--preset", "compact", "--json"],
        &d,
    ))
    .unwrap();
    assert_eq!(j["vehicle"], "compact");
    assert_eq!(j["model"], "dynamic");
    // Saturn SL2 4-speed automatic: label 24 / 34 mpg (pre-2008), unadjusted 24 / 0.9 and
    // 34 / 0.78. Measured 28.67 (+7.5 %) and 44.73 mpg (+2.6 %).
    let city = j["city_mpg"].as_f64().unwrap();
    let highway = j["highway_mpg"].as_f64().unwrap();
    assert!((city / (24.0 / 0.9) - 1.0).abs() < 0.10, "{j}");
    assert!((highway / (34.0 / 0.78) - 1.0).abs() < 0.10, "{j}");
    // The composite lies between the cold bag 1 and the hot bag 3.
    let (b1, b3) = (
        j["bag1_mpg"].as_f64().unwrap(),
        j["bag3_mpg"].as_f64().unwrap(),
    );
    assert!(b1 < city && city < b3, "{j}");
    // A vehicle file runs the same way; the text form names the car and both figures.
    std::fs::write(
        d.join("heavy.toml"),
        "base = \"compact\"\nname = \"heavy\"\n[vehicle]\nmass_kg = 1600.0\n",
    )
    .unwrap();
    let out = ok(&["vehicle", "epa", "--vehicle", "heavy.toml"], &d);
    assert!(
        out.starts_with("heavy: city ") && out.contains(" mpg (HWFET)"),
        "{out}"
    );
    let heavy_city: f64 = out["heavy: city ".len()..]
        .split(' ')
        .next()
        .unwrap()
        .parse()
        .unwrap();
    assert!(heavy_city < city, "{out}");
    // A car without a fuel model is refused by name.
    let e = fails(&["vehicle", "epa", "--preset", "seed"], &d);
    assert!(e.contains("seed") && e.contains("[engine.fuel]"), "{e}");
    let e = fails(&["vehicle", "epa", "--vehicle", "missing.toml"], &d);
    assert!(e.contains("missing.toml"), "{e}");
}
