//! End-to-end tests of a cycle run's outputs: the target-speed column, the coarser default
//! sample period, the fuel and trace line on stdout, `--shift-detail` and the report.

mod common;
use common::*;

/// The first 120 s of UDDS on the compact car, figures as `plots`.
fn udds(d: &std::path::Path, out: &str, plots: &str, extra: &[&str]) -> String {
    let mut args = vec![
        "run",
        "--preset",
        "compact",
        "--cycle",
        "udds",
        "--duration",
        "120",
        "--plots",
        plots,
        "--out",
        out,
    ];
    args.extend_from_slice(extra);
    ok(&args, d)
}

#[test]
fn cycle_runs_write_the_target_speed_every_tenth_of_a_second() {
    let d = tmp("target");
    let stdout = udds(&d, "c", "none", &[]);
    let csv = std::fs::read_to_string(d.join("c/signals.csv")).unwrap();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    assert_eq!(header.last(), Some(&"target_speed_mps"));
    let speed = header
        .iter()
        .position(|c| *c == "vehicle_speed_mps")
        .unwrap();
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|x| x.parse().unwrap()).collect())
        .collect();
    // 0.1 s by default for cycles: 0, 0.1, ..., 120.
    assert_eq!(rows.len(), 1201);
    assert_eq!(rows[1][0], 0.1);
    // UDDS (data/cycles/udds.csv): idle to 20 s, 1.34114 m/s at 21 s, 2.63758 m/s at 22 s,
    // linear between.
    let target = |i: usize| rows[i][header.len() - 1];
    assert_eq!(target(100), 0.0);
    assert!((target(210) - 1.34114).abs() < 1e-12);
    assert!((target(215) - 0.5 * (1.34114 + 2.63758)).abs() < 1e-12);
    // The driver follows it.
    let worst = rows
        .iter()
        .map(|r| (r[speed] - r[header.len() - 1]).abs())
        .fold(0.0, f64::max);
    assert!(worst < 1.0, "largest deviation {worst} m/s");
    // Fuel and trace quality on stdout.
    let line = stdout.lines().nth(1).unwrap();
    for want in [
        "L/100 km",
        "mpg US",
        " g; ",
        "trace RMSE ",
        "km/h",
        "s outside the EPA band",
    ] {
        assert!(line.contains(want), "{want} missing from {line}");
    }
    assert!(!line.contains("NaN") && !line.contains("inf"), "{line}");
    // An explicit sample period still wins; manoeuvres keep 0.01 s and have no target column.
    udds(&d, "fine", "none", &["--sample-period", "0.05"]);
    let fine = std::fs::read_to_string(d.join("fine/signals.csv")).unwrap();
    assert_eq!(fine.lines().count(), 1 + 2401);
    ok(
        &["run", "--duration", "1", "--plots", "none", "--out", "m"],
        &d,
    );
    let m = std::fs::read_to_string(d.join("m/signals.csv")).unwrap();
    assert_eq!(m.lines().count(), 1 + 101);
    assert!(!m.lines().next().unwrap().contains("target_speed_mps"));
    let out = ok(
        &["run", "--duration", "1", "--plots", "none", "--out", "m"],
        &d,
    );
    assert_eq!(out.lines().count(), 2, "manoeuvre stdout: {out}");
}

#[test]
fn shift_detail_shows_the_chosen_shift() {
    let d = tmp("detail");
    udds(&d, "s", "svg", &["--shift-detail", "3"]);
    let svg = std::fs::read_to_string(d.join("s/shift_detail.svg")).unwrap();
    let shifts = std::fs::read_to_string(d.join("s/shifts.csv")).unwrap();
    let n = shifts.lines().count() - 1;
    assert!(n >= 3, "{n} shifts");
    let third: Vec<&str> = shifts.lines().nth(3).unwrap().split(',').collect();
    let title = format!("Shift 3 of {n}, {}→{} at ", third[1], third[2]);
    assert!(svg.contains(&title), "{title} not in the figure");
    // Out of range, zero, not a number: one-line errors, no output folder.
    let e = fails(
        &[
            "run",
            "--preset",
            "compact",
            "--cycle",
            "udds",
            "--duration",
            "120",
            "--shift-detail",
            "999",
            "--out",
            "x",
        ],
        &d,
    );
    assert!(
        e.contains("--shift-detail = 999") && e.contains(&format!("1..{n}")),
        "{e}"
    );
    let e = fails(&["run", "--shift-detail", "0", "--out", "x"], &d);
    assert!(e.contains("--shift-detail = 0"), "{e}");
    let e = fails(
        &[
            "run",
            "--duration",
            "1",
            "--shift-detail",
            "1",
            "--out",
            "x",
        ],
        &d,
    );
    assert!(e.contains("no gear change"), "{e}");
    assert!(!d.join("x").exists());
}
