//! End-to-end tests of `atsim compare-schedules` (short cycles: debug builds run in CI).

mod common;
use common::*;

const SCHEDULES: [&str; 5] = ["preset", "performance", "economy", "balanced", "dp"];

#[test]
fn table_csv_and_json_have_the_five_schedules() {
    let d = tmp("happy");
    let out = ok(
        &[
            "compare-schedules",
            "--preset",
            "compact",
            "--cycle",
            "ece15",
            "--out",
            "cmp",
        ],
        &d,
    );
    for s in SCHEDULES {
        let rows: Vec<&str> = out
            .lines()
            .filter(|l| l.split_whitespace().next() == Some(s))
            .collect();
        assert_eq!(rows.len(), 1, "{s}: {out}");
        // The DP has no shift map, so no performance figures.
        assert_eq!(rows[0].ends_with('–'), s == "dp", "{}", rows[0]);
    }
    assert!(out.contains("wrote cmp/comparison.csv"), "{out}");
    assert_eq!(files(&d), ["cmp"]);
    assert_eq!(files(&d.join("cmp")), ["comparison.csv"]);

    let csv = std::fs::read_to_string(d.join("cmp/comparison.csv")).unwrap();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    for unit in [
        "fuel_g",
        "l_per_100km",
        "shifts_per_km",
        "lockup_s",
        "lockup_pct",
        "rep_fuel_g",
        "rep_over_bound_pct",
        "zero_to_100_kmh_s",
        "kickdown_80_to_120_kmh_s",
    ] {
        assert!(header.contains(&unit), "{unit} missing: {header:?}");
    }
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), 5);
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let (over, fuel) = (col("rep_over_bound_pct"), col("rep_fuel_g"));
    let bound: f64 = rows[4][fuel].parse().unwrap();
    for (r, s) in rows.iter().zip(SCHEDULES) {
        assert_eq!(r.len(), header.len());
        assert_eq!(r[0], s);
        assert_eq!(r[1], "ece15");
        let margin: f64 = r[over].parse().unwrap();
        let f: f64 = r[fuel].parse().unwrap();
        assert!(
            margin >= 0.0 && f >= bound,
            "{s}: {margin} % {f} g vs {bound} g"
        );
    }
    assert_eq!(rows[4][col("zero_to_100_kmh_s")], "");

    let json: serde_json::Value = serde_json::from_str(&ok(
        &[
            "compare-schedules",
            "--preset",
            "compact",
            "--cycle",
            "ece15",
            "--json",
        ],
        &d,
    ))
    .unwrap();
    let schedules = json["schedules"].as_array().unwrap();
    let names: Vec<&str> = schedules
        .iter()
        .map(|s| s["schedule"].as_str().unwrap())
        .collect();
    assert_eq!(names, SCHEDULES);
    assert!(schedules[4]["zero_to_100_kmh_s"].is_null());
    assert!(schedules[1]["zero_to_100_kmh_s"].as_f64().unwrap() > 0.0);
    assert!(schedules[0]["cycles"][0]["simulated"]["lockup_pct"].is_number());
}

#[test]
fn bad_input_gives_one_line_errors_and_no_csv() {
    let d = tmp("bad");
    let e = fails(
        &[
            "compare-schedules",
            "--preset",
            "compact",
            "--cycle",
            "ece15,nope",
            "--out",
            "c.csv",
        ],
        &d,
    );
    assert!(
        e.contains("unknown cycle 'nope'") && e.contains("udds"),
        "{e}"
    );
    let e = fails(
        &["compare-schedules", "--preset", "nope", "--out", "c.csv"],
        &d,
    );
    assert!(
        e.contains("unknown preset 'nope'") && e.contains("compact"),
        "{e}"
    );
    let e = fails(
        &[
            "compare-schedules",
            "--preset",
            "seed",
            "--cycle",
            "ece15",
            "--out",
            "c.csv",
        ],
        &d,
    );
    assert!(e.contains("compare-schedules needs one"), "{e}");
    let e = fails(
        &[
            "compare-schedules",
            "--preset",
            "compact",
            "--cycle",
            "ece15,",
            "--out",
            "c.csv",
        ],
        &d,
    );
    assert!(e.contains("--cycle"), "{e}");
    let e = fails(
        &[
            "compare-schedules",
            "--preset",
            "compact",
            "--cycle",
            "ece15,ece15",
        ],
        &d,
    );
    assert!(e.contains("twice"), "{e}");
    assert!(files(&d).is_empty(), "{:?}", files(&d));
}

/// A car that cannot keep up with the cycle (20 t behind a compact's engine): the header gives
/// the cycle's own distance (it gave the first simulation's, 7.75 of US06's 12.89 km), and a
/// warning says the simulated figures cover a shorter drive than the DP's representation.
#[test]
fn a_car_that_cannot_keep_up_is_warned_and_the_header_is_the_cycles() {
    let d = tmp("slow");
    std::fs::write(
        d.join("heavy.toml"),
        "base = \"compact\"\n[vehicle]\nmass_kg = 20000\n",
    )
    .unwrap();
    std::fs::write(
        d.join("fast.csv"),
        "time_s,speed_kmh\n0,0\n20,100\n60,100\n80,0\n",
    )
    .unwrap();
    let o = atsim(
        &[
            "compare-schedules",
            "--vehicle",
            "heavy.toml",
            "--cycle",
            "fast.csv",
        ],
        &d,
    );
    let (out, err) = (String::from_utf8_lossy(&o.stdout), stderr(&o));
    assert!(o.status.success(), "{err}");
    assert!(out.contains("fast.csv (80 s, 1.67 km)"), "{out}");
    assert!(
        err.starts_with("warning: on fast.csv the car does not keep up with the cycle"),
        "{err}"
    );
    assert!(err.contains("preset"), "{err}");
    // A car that keeps up: no warning.
    let o = atsim(
        &[
            "compare-schedules",
            "--preset",
            "compact",
            "--cycle",
            "ece15",
        ],
        &d,
    );
    assert!(
        o.status.success() && stderr(&o).is_empty(),
        "{}",
        stderr(&o)
    );
}
