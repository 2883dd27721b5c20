//! End-to-end tests of `atsim check` and `atsim falsify`.

mod common;
use common::*;
use std::path::Path;
use std::process::Output;

use serde_json::Value;

fn json(o: &Output) -> Value {
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    serde_json::from_slice(&o.stdout).expect("stdout is JSON")
}

fn requirement<'a>(v: &'a Value, name: &str) -> &'a Value {
    v["requirements"]
        .as_array()
        .unwrap()
        .iter()
        .find(|r| r["name"] == name)
        .unwrap_or_else(|| panic!("{name} missing in {v}"))
}

#[test]
fn full_throttle_violates_at1_and_at2() {
    let d = tmp("full");
    let v = json(&atsim(
        &[
            "check",
            "--json",
            "--preset",
            "sldemo",
            "--maneuver",
            "full-throttle",
            "--requirements",
            "AT1,AT2,AT6a",
        ],
        &d,
    ));
    for name in ["AT1", "AT2"] {
        let r = requirement(&v, name);
        let rob = r["robustness"].as_f64().unwrap();
        assert!(rob < 0.0, "{name}: {r}");
        assert_eq!(r["holds"], false, "{name}");
        assert!(r["decisive_time_s"].as_f64().is_some());
    }
    let at1 = requirement(&v, "AT1");
    assert_eq!(at1["formula"], "always[0,20] speed_mph < 120");
    // Just above 120 mph at 20 s: a small violation, as the benchmark says.
    assert!(at1["robustness"].as_f64().unwrap() > -2.0);
    assert_eq!(at1["decisive_time_s"], 20.0);
    assert_eq!(requirement(&v, "AT6a")["holds"], true);
}

#[test]
fn spec_formulas_are_checked() {
    let d = tmp("spec");
    let v = json(&atsim(
        &[
            "check",
            "--json",
            "--preset",
            "sldemo",
            "--maneuver",
            "full-throttle",
            "--spec",
            "always[0,20] (speed_mph < 120)",
            "--spec",
            "eventually[0,30] (gear == 4) and always (vehicle_speed_mps > -1)",
        ],
        &d,
    ));
    let reqs = v["requirements"].as_array().unwrap();
    assert_eq!(reqs.len(), 2);
    let at1 = json(&atsim(
        &[
            "check",
            "--json",
            "--preset",
            "sldemo",
            "--maneuver",
            "full-throttle",
            "--requirements",
            "at1",
        ],
        &d,
    ));
    assert_eq!(reqs[0]["robustness"], at1["requirements"][0]["robustness"]);
    assert_eq!(reqs[1]["holds"], true, "{}", reqs[1]);
    assert_eq!(reqs[1]["name"], "spec2");
}

#[test]
fn check_bad_inputs() {
    let d = tmp("bad-check");
    let e = fails(
        &[
            "check",
            "--json",
            "--preset",
            "sldemo",
            "--requirements",
            "AT7",
        ],
        &d,
    );
    assert!(e.contains("AT7") && e.contains("AT6abc"), "{e}");
    let e = fails(
        &["check", "--json", "--spec", "always[0,20 speed_mph < 1"],
        &d,
    );
    assert!(e.contains("position 12"), "{e}");
    let e = fails(&["check", "--json", "--spec", "always speed < 1"], &d);
    assert!(
        e.contains("unknown signal `speed`") && e.contains("speed_mph"),
        "{e}"
    );
    let e = fails(
        &[
            "check",
            "--json",
            "--requirements",
            "AT1",
            "--sample-period",
            "0",
        ],
        &d,
    );
    assert!(e.contains("--sample-period"), "{e}");
    let o = atsim(&["check", "--json", "--preset", "sldemo"], &d);
    assert!(!o.status.success());
}

#[test]
fn falsify_bad_inputs() {
    let d = tmp("bad-falsify");
    let out = d.join("o");
    let out = out.to_str().unwrap();
    let base = ["falsify", "--out", out];
    let with = |extra: &[&str]| -> Vec<String> {
        base.iter().chain(extra).map(|s| s.to_string()).collect()
    };
    let cases: &[(&[&str], &str)] = &[
        (&["--requirement", "AT1", "--budget", "0"], "--budget"),
        (&["--requirement", "AT1", "--instance", "3"], "instance"),
        (&["--requirement", "AT1", "--trials", "0"], "--trials"),
        (&["--requirement", "nope"], "AT6abc"),
        (&["--spec", "always[0,5] x < 1"], "unknown signal"),
        (&["--spec", "always[0,5 rpm < 1"], "position"),
        (&["--requirement", "AT1", "--preset", "nope"], "sldemo"),
        (&["--requirement", "AT1", "--sigma0", "-1"], "--sigma0"),
        (&["--requirement", "AT1", "--jobs", "0"], "--jobs"),
    ];
    for (extra, want) in cases {
        let args = with(extra);
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        let e = fails(&args, &d);
        assert!(e.contains(want), "{extra:?}: {e}");
    }
    assert!(!Path::new(out).exists());
}

/// A short seeded search for AT1 (instance 2) finds a counterexample, and `atsim check` on the
/// written scenario file reproduces its robustness exactly.
#[test]
fn falsify_at1_and_reproduce() {
    let d = tmp("at1");
    let v = json(&atsim(
        &[
            "falsify",
            "--json",
            "--preset",
            "sldemo",
            "--requirement",
            "AT1",
            "--instance",
            "2",
            "--budget",
            "120",
            "--seed",
            "48",
            "--out",
            "cx",
        ],
        &d,
    ));
    assert_eq!(v["falsified"], true, "{v}");
    let rob = v["robustness"].as_f64().unwrap();
    assert!(rob < 0.0);
    let sims = v["simulations"].as_u64().unwrap();
    assert!((1..=120).contains(&sims));
    assert_eq!(v["requirement"], "AT1");
    assert_eq!(v["instance"], 2);
    assert!(v["wall_time_s"].as_f64().is_some());
    let file: Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("cx/falsification.json")).unwrap())
            .unwrap();
    assert_eq!(file, v);
    let brake = v["input"]["brake_lbf_ft"].as_array().unwrap();
    assert!(brake
        .iter()
        .all(|b| (0.0..=325.0).contains(&b.as_f64().unwrap())));

    let c = json(&atsim(
        &[
            "check",
            "--json",
            "--preset",
            "sldemo",
            "--scenario",
            "cx/counterexample.toml",
            "--requirements",
            "AT1",
        ],
        &d,
    ));
    let r = requirement(&c, "AT1");
    assert_eq!(r["robustness"].as_f64(), Some(rob), "{c} vs {v}");
    assert_eq!(r["holds"], false);

    // `atsim run` reads the same file.
    let o = atsim(
        &[
            "run",
            "--preset",
            "sldemo",
            "--scenario",
            "cx/counterexample.toml",
            "--out",
            "run",
        ],
        &d,
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(d.join("run/signals.csv").exists());
}

/// A tiny campaign: JSON statistics, the table without `--json` and the per-trial CSV.
#[test]
fn small_campaign() {
    let d = tmp("campaign");
    let o = atsim(
        &[
            "falsify",
            "--json",
            "--preset",
            "sldemo",
            "--requirement",
            "AT53",
            "--budget",
            "30",
            "--seed",
            "7",
            "--trials",
            "3",
            "--out",
            "camp",
        ],
        &d,
    );
    let v = json(&o);
    assert_eq!(v["trials"], 3);
    let successes = v["successes"].as_u64().unwrap();
    assert_eq!(v["success_rate"].as_f64(), Some(successes as f64 / 3.0));
    // Without --json: the table.
    let table = ok(
        &[
            "falsify",
            "--preset",
            "sldemo",
            "--requirement",
            "AT53",
            "--budget",
            "30",
            "--seed",
            "7",
            "--trials",
            "3",
            "--out",
            "camp",
        ],
        &d,
    );
    assert!(
        table.contains("median sims") && table.contains("AT53"),
        "{table}"
    );
    let csv = std::fs::read_to_string(d.join("camp/trials.csv")).unwrap();
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(lines.len(), 4);
    assert!(lines[0].starts_with("trial,seed,falsified,simulations"));
    assert!(lines[1].starts_with("0,7,") && lines[3].starts_with("2,9,"));
    assert!(d.join("camp/campaign.json").exists());
}

#[test]
fn falsify_takes_a_vehicle_file_and_its_reproduce_line_uses_it() {
    let d = tmp("vehicle");
    let car = ok(&["preset", "show", "sldemo"], &d);
    std::fs::write(d.join("car.toml"), car).unwrap();
    let o = atsim(
        &[
            "falsify",
            "--json",
            "--vehicle",
            "car.toml",
            "--requirement",
            "AT53",
            "--out",
            "f",
        ],
        &d,
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let report = json(&o);
    let line = report["reproduce"].as_str().unwrap();
    assert!(
        line.starts_with("atsim check --vehicle car.toml --scenario"),
        "{line}"
    );
    assert_eq!(report["preset"], "sldemo");
    let e = fails(
        &[
            "falsify",
            "--json",
            "--vehicle",
            "missing.toml",
            "--requirement",
            "AT1",
        ],
        &d,
    );
    assert!(e.contains("missing.toml"), "{e}");
}

#[test]
fn check_trace_reads_a_csv_like_the_run() {
    let d = tmp("trace");
    ok(
        &["run", "--preset", "sldemo", "--out", "o", "--plots", "none"],
        &d,
    );
    let reqs = "AT1,AT2,AT6abc";
    let run = json(&atsim(
        &[
            "check",
            "--preset",
            "sldemo",
            "--requirements",
            reqs,
            "--json",
        ],
        &d,
    ));
    let trace = json(&atsim(
        &[
            "check",
            "--trace",
            "o/signals.csv",
            "--requirements",
            reqs,
            "--json",
        ],
        &d,
    ));
    assert_eq!(trace["samples"], 3001);
    for name in ["AT1", "AT2", "AT6abc"] {
        assert_eq!(requirement(&trace, name), requirement(&run, name), "{name}");
    }
    // Any column of the file may be named by a formula.
    std::fs::write(d.join("m.csv"), "t,pressure_bar\n0,1\n1,3\n2,2\n").unwrap();
    let v = json(&atsim(
        &[
            "check",
            "--trace",
            "m.csv",
            "--spec",
            "always (pressure_bar < 5)",
            "--json",
        ],
        &d,
    ));
    assert_eq!(requirement(&v, "spec")["robustness"], 2.0);
    let e = fails(
        &["check", "--trace", "m.csv", "--spec", "always (x < 5)"],
        &d,
    );
    assert!(e.contains("x"), "{e}");
    std::fs::write(d.join("bad.csv"), "t,a\n0,1\n0,2\n").unwrap();
    let e = fails(
        &["check", "--trace", "bad.csv", "--spec", "always (a < 5)"],
        &d,
    );
    assert!(
        e.contains("bad.csv: time_s[1] = 0: times must be strictly increasing"),
        "{e}"
    );
    // A negated zero margin is 0, not -0.
    std::fs::write(d.join("one.csv"), "t,a\n0,1\n1,1\n").unwrap();
    let v = json(&atsim(
        &[
            "check",
            "--trace",
            "one.csv",
            "--spec",
            "not (a > 1)",
            "--json",
        ],
        &d,
    ));
    let r = requirement(&v, "spec")["robustness"].as_f64().unwrap();
    assert!(r == 0.0 && r.is_sign_positive(), "{v}");
    let out = ok(
        &["check", "--trace", "one.csv", "--spec", "not (a > 1)"],
        &d,
    );
    assert!(!out.contains("-0.0"), "{out}");
    // A byte-order mark (a spreadsheet's CSV) is no part of the first column's name.
    std::fs::write(d.join("bom.csv"), "\u{feff}t,a\n0,1\nx,2\n").unwrap();
    let e = fails(
        &["check", "--trace", "bom.csv", "--spec", "always (a < 5)"],
        &d,
    );
    assert!(e.contains("bom.csv:3:1: t = 'x': not a number"), "{e}");
    assert!(!e.contains('\u{feff}'), "{e}");
    let e = fails(
        &["check", "--trace", "nope.csv", "--spec", "always (a < 5)"],
        &d,
    );
    assert!(e.contains("cannot read trace file 'nope.csv'"), "{e}");
}

/// Instance 1, AT1: the search varies only the control points up to the 20 s horizon (11 per
/// input), its corner input (full throttle, no brake) falsifies at the first simulation, and a
/// campaign's outcome does not depend on the number of threads.
#[test]
fn instance_one_at1_is_trimmed_and_jobs_do_not_change_the_result() {
    let d = tmp("inst1");
    let v = json(&atsim(
        &[
            "falsify",
            "--preset",
            "sldemo",
            "--requirement",
            "AT1",
            "--instance",
            "1",
            "--out",
            "one",
            "--json",
        ],
        &d,
    ));
    assert_eq!(v["falsified"], true, "{v}");
    assert_eq!(v["simulations"], 1, "{v}");
    assert_eq!(v["search"]["dimension"], 22, "{v}");
    let throttle = v["input"]["throttle_pct"].as_array().unwrap();
    assert_eq!(throttle.len(), 16);
    assert!(throttle.iter().all(|t| t.as_f64() == Some(100.0)), "{v}");
    let run = |jobs: &str, out: &str| {
        let o = atsim(
            &[
                "falsify",
                "--preset",
                "sldemo",
                "--requirement",
                "AT6b",
                "--instance",
                "1",
                "--budget",
                "60",
                "--trials",
                "3",
                "--jobs",
                jobs,
                "--out",
                out,
            ],
            &d,
        );
        std::fs::read_to_string(d.join(out).join("trials.csv"))
            .unwrap_or_else(|e| panic!("{e}: {}", stderr(&o)))
            .lines()
            .map(|l| l.rsplit_once(',').unwrap().0.to_string())
            .collect::<Vec<_>>()
    };
    assert_eq!(run("1", "j1"), run("2", "j2"));
}
