//! End-to-end tests of the cases a fuzzer and a new user found (issue 10): what each command
//! simulates, specs beyond the trace, crash- and concurrency-safe output, usage errors, limits on
//! work and memory, non-physical input.

mod common;
use common::*;

use std::process::{Command, Stdio};

/// The robustness of the only requirement `check` printed.
fn robustness(out: &str) -> f64 {
    let v: serde_json::Value = serde_json::from_str(out).unwrap();
    v["requirements"][0]["robustness"].as_f64().unwrap()
}

#[test]
fn check_simulates_the_cycle_it_names() {
    let d = tmp("check-cycle");
    let out = ok(
        &[
            "check",
            "--preset",
            "compact",
            "--cycle",
            "udds",
            "--spec",
            "always (rpm < 4000)",
            "--json",
        ],
        &d,
    );
    let r = robustness(&out);
    // UDDS peaks near 3467 rpm from the cold start with the losses (3221 rpm before compact had
    // them; the passing manoeuvre, which was checked before, at 5321 rpm). A case and an alias
    // of the name give the same run.
    assert!((480.0..580.0).contains(&r), "{out}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["maneuver"], "udds");
    assert_eq!(v["duration_s"], 1369.0);
    let table = ok(
        &[
            "check",
            "--preset",
            "compact",
            "--cycle",
            "LA4",
            "--spec",
            "always (rpm < 4000)",
        ],
        &d,
    );
    assert!(table.starts_with("compact / udds: 1369 s"), "{table}");
    assert!(table.contains(&format!("{r:.6}")), "{table}");
}

#[test]
fn a_spec_beyond_the_trace_is_the_same_error_in_check_and_falsify() {
    let d = tmp("beyond");
    let spec = "eventually[31,40] rpm > 0";
    let e = fails(&["check", "--preset", "sldemo", "--spec", spec], &d);
    assert!(
        e.contains("looks 40 s ahead") && e.contains("lasts 30 s"),
        "{e}"
    );
    let e = fails(&["falsify", "--spec", spec, "--budget", "5"], &d);
    assert!(
        e.contains("looks 40 s ahead") && e.contains("lasts 30 s"),
        "{e}"
    );
    assert!(!d.join("falsify-out").exists());
    // The benchmark's own requirements reach past 30 s in inner windows only: still fine.
    ok(
        &[
            "check",
            "--preset",
            "sldemo",
            "--maneuver",
            "full-throttle",
            "--requirements",
            "AT52",
        ],
        &d,
    );
}

const QUICK: &[&str] = &[
    "run",
    "--preset",
    "sldemo",
    "--duration",
    "2",
    "--plots",
    "none",
];

fn quick(out: &str) -> Vec<&str> {
    let mut v = QUICK.to_vec();
    v.extend(["--out", out]);
    v
}

#[test]
fn a_crash_during_the_commit_is_repaired_by_the_next_run() {
    let d = tmp("crash");
    // A crash between the two renames: `out/` gone, its backup beside it.
    ok(&quick("out"), &d);
    std::fs::rename(d.join("out"), d.join(".out.old-99999999-0")).unwrap();
    // A crash of the old fixed-name scheme, and partial folders of dead processes.
    std::fs::create_dir(d.join(".out.old")).unwrap();
    std::fs::create_dir(d.join(".out.partial-99999998")).unwrap();
    std::fs::create_dir(d.join(".out.partial-99999997-3")).unwrap();
    std::fs::write(d.join(".out.partial-99999997-3/signals.csv"), "x").unwrap();
    // A later run only reading the folder sees it restored, the next commit replaces it.
    ok(&quick("out"), &d);
    assert_eq!(files(&d), ["out"], "{:?}", files(&d));
    assert!(files(&d.join("out")).contains(&"summary.json".to_string()));
    // A partial folder of a live process (this test) is left alone.
    let mine = format!(".out.partial-{}-0", std::process::id());
    std::fs::create_dir(d.join(&mine)).unwrap();
    ok(&quick("out"), &d);
    assert!(d.join(&mine).exists());
}

#[test]
fn concurrent_runs_on_one_out_all_succeed() {
    let d = tmp("concurrent");
    ok(&quick("out"), &d);
    let children: Vec<_> = (0..6)
        .map(|_| {
            Command::new(env!("CARGO_BIN_EXE_atsim"))
                .args(quick("out"))
                .current_dir(&d)
                .stdout(Stdio::null())
                .stderr(Stdio::piped())
                .spawn()
                .unwrap()
        })
        .collect();
    for c in children {
        let o = c.wait_with_output().unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    assert_eq!(files(&d), ["out"]);
    assert_eq!(
        files(&d.join("out")),
        ["report.html", "shifts.csv", "signals.csv", "summary.json"]
    );
    let rows = std::fs::read_to_string(d.join("out/signals.csv"))
        .unwrap()
        .lines()
        .count();
    assert_eq!(rows, 202);
}

#[test]
fn usage_errors_are_one_line_with_status_2() {
    let d = tmp("usage");
    for args in [
        &["run", "--durationn", "3"][..],
        &["run", "--plots", "jpg"],
        &["optimize-gears"],
        &["falsify", "--trials", "-5"],
        &["nope"],
        &[],
    ] {
        let o = atsim(args, &d);
        let e = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {e}");
        assert_eq!(e.trim_end().lines().count(), 1, "{args:?}: {e}");
        assert!(e.starts_with("error: ") && e.contains("--help"), "{e}");
    }
    let e = fails(&["optimize-gears"], &d);
    assert!(
        e.contains("--cycle") && e.contains("atsim optimize-gears --help"),
        "{e}"
    );
    // A negative or infinite number reaches the validation, which names the rule.
    let o = atsim(&["run", "--duration", "-inf"], &d);
    assert_eq!(o.status.code(), Some(1));
    assert!(
        stderr(&o).contains("--duration = -inf: must be"),
        "{}",
        stderr(&o)
    );
    // --help still prints the help and succeeds.
    let o = atsim(&["run", "--help"], &d);
    assert!(o.status.success());
    assert!(String::from_utf8_lossy(&o.stdout).contains("--sample-period"));
}

#[test]
fn a_closed_pipe_is_a_quiet_exit() {
    let d = tmp("pipe");
    let mut child = Command::new(env!("CARGO_BIN_EXE_atsim"))
        .args(["check", "--preset", "sldemo", "--requirements", "all"])
        .current_dir(&d)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take()); // the reader goes away before the output is written
    let o = child.wait_with_output().unwrap();
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(!e.contains("panicked") && !e.contains("Broken pipe"), "{e}");
    assert!(o.status.success(), "{e}");
}

#[test]
fn huge_values_are_shortened_in_errors() {
    let d = tmp("huge");
    let long = "x".repeat(100_000);
    let e = fails(&["run", "--preset", &long], &d);
    assert!(e.len() < 300 && e.contains("100000 characters"), "{e}");
    let e = fails(&["run", "--sample-period", &format!("{}", -1e308)], &d);
    assert!(e.len() < 200 && e.contains("-1e308"), "{e}");
    let spec = "rpm < 1 and ".repeat(10_000) + "(";
    let e = fails(&["check", "--spec", &spec], &d);
    assert!(e.len() < 400 && e.contains("(120001 characters)"), "{e}");
}

#[test]
fn a_killed_shift_map_design_leaves_nothing_behind_for_long() {
    let d = tmp("stale-design");
    std::fs::write(d.join(".eco.toml.partial-99999999"), "half").unwrap();
    ok(
        &[
            "shiftmap",
            "--preset",
            "compact",
            "--strategy",
            "economy",
            "--out",
            "eco.toml",
            "--plots",
            "png",
        ],
        &d,
    );
    // `--plots png` draws the map beside the file, as `run --plots png` does in its folder.
    assert_eq!(files(&d), ["eco.png", "eco.toml"]);
}

/// `preset show NAME` with the line that starts with `key =` (first after `after`) replaced.
fn edited_preset(d: &std::path::Path, preset: &str, after: &str, key: &str, value: &str) -> String {
    let text = ok(&["preset", "show", preset], d);
    let start = text.find(after).expect("section");
    let rel = text[start..].find(&format!("\n{key} =")).expect("key") + start + 1;
    let end = rel + text[rel..].find('\n').unwrap();
    let out = format!("{}{key} = {value}{}", &text[..rel], &text[end..]);
    let name = format!("{preset}-{key}-{}.toml", out.len());
    std::fs::write(d.join(&name), out).unwrap();
    name
}

#[test]
fn non_physical_parameters_are_refused() {
    let d = tmp("nonphysical");
    let f = edited_preset(&d, "compact", "[solver]", "rtol", "1000");
    let e = fails(&["run", "--vehicle", &f, "--plots", "none"], &d);
    assert!(e.contains("solver.rtol = 1000: must lie within"), "{e}");
    let text = ok(&["preset", "show", "compact"], &d);
    let at = text.find("[converter.torque_ratio]").unwrap();
    let text = format!(
        "{}{}",
        &text[..at],
        text[at..].replacen("values = [2.0,", "values = [-2.0,", 1)
    );
    std::fs::write(d.join("tr.toml"), text).unwrap();
    let e = fails(&["run", "--vehicle", "tr.toml", "--plots", "none"], &d);
    assert!(
        e.contains("converter.torque_ratio.values[0] = -2.0: torque ratios must be"),
        "{e}"
    );
    // Cycles a car cannot drive, in optimize-gears and run alike.
    for (name, csv, want) in [
        (
            "tiny.csv",
            "time_s,speed_mps\n0,0\n10,1e-300\n20,1e-300\n",
            "at least 1 m",
        ),
        (
            "fast.csv",
            "time_s,speed_mps\n0,0\n1000,1e4\n",
            "fast.csv:3:1: speed_mps = 10000",
        ),
        (
            "huge.csv",
            "time_s,speed_mps\n0,0\n1000,1e308\n",
            "speed_mps = 1e308",
        ),
        ("jump.csv", "time_s,speed_mps\n0,0\n1,30\n", "30 m/s^2"),
        (
            "long.csv",
            "time_s,speed_mps\n0,0\n100,10\n1e9,10\n",
            "time_s = 1000000000",
        ),
    ] {
        std::fs::write(d.join(name), csv).unwrap();
        for cmd in ["optimize-gears", "run"] {
            let e = fails(&[cmd, "--preset", "compact", "--cycle", name], &d);
            assert!(e.contains(want), "{cmd} {name}: {e}");
        }
    }
    assert!(!d.join("out").exists());
    // A capped figure is no figure.
    let out = ok(&["performance", "--preset", "seed", "--json"], &d);
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert!(v["max_start_grade_quasi_static_pct"].is_null(), "{out}");
    assert!(out.contains("no figure"), "{out}");
    assert!(!ok(&["performance", "--preset", "seed"], &d).contains("10000.0 %"));
}

#[test]
fn cycle_files_carry_their_unit_and_may_start_with_a_byte_order_mark() {
    let d = tmp("units");
    std::fs::write(
        d.join("kmh.csv"),
        "\u{feff}time_s,speed_kmh\n0,0\n10,36\n20,36\n30,0\n",
    )
    .unwrap();
    std::fs::write(
        d.join("mps.csv"),
        "time_s,speed_mps\n0,0\n10,10\n20,10\n30,0\n",
    )
    .unwrap();
    let a = ok(
        &[
            "run", "--preset", "compact", "--cycle", "kmh.csv", "--plots", "none", "--out", "a",
        ],
        &d,
    );
    let b = ok(
        &[
            "run", "--preset", "compact", "--cycle", "mps.csv", "--plots", "none", "--out", "b",
        ],
        &d,
    );
    let speed = |s: &str| {
        s.split("final speed ")
            .nth(1)
            .unwrap()
            .split(' ')
            .next()
            .unwrap()
            .to_string()
    };
    assert_eq!(speed(&a), speed(&b));
    std::fs::write(d.join("dup.csv"), "time_s,speed_mps,time_s\n0,0,0\n1,1,1\n").unwrap();
    let e = fails(&["run", "--cycle", "dup.csv"], &d);
    assert!(e.contains("time_s: the column appears twice"), "{e}");
}

#[test]
fn work_and_memory_beyond_the_limits_are_refused_before_starting() {
    let d = tmp("limits");
    let f = edited_preset(&d, "compact", "[shift]", "sample_period_s", "1e-9");
    let e = fails(&["run", "--vehicle", &f], &d);
    assert!(
        e.contains("shift.sample_period_s = 0.000000001: must lie within"),
        "{e}"
    );
    let f = edited_preset(&d, "sldemo", "[solver]", "step_s", "5e-324");
    let e = fails(&["run", "--vehicle", &f], &d);
    assert!(e.contains("solver.step_s = 5e-324"), "{e}");
    let f = edited_preset(&d, "sldemo", "[solver]", "step_s", "1e-5");
    let e = fails(
        &[
            "check",
            "--vehicle",
            &f,
            "--duration",
            "20000",
            "--requirements",
            "AT1",
        ],
        &d,
    );
    assert!(
        e.contains("2.000e9 steps, more than the limit of 1e8"),
        "{e}"
    );
    for (args, want) in [
        (
            &["run", "--sample-period", "1e-6"][..],
            "--sample-period = 0.000001 over 30 s: 3.000e7 samples, about",
        ),
        (
            &["run", "--sample-period", "1e-6"][..],
            "GB in memory, more than the limit",
        ),
        (
            &["run", "--sample-period", "1e-6", "--plots", "none"][..],
            "--sample-period = 0.000001 over 30 s: 3.000e7 rows, about 16.2 GB of signals.csv, more than the limit of 8.6 GB",
        ),
        (
            &["run", "--duration", "1e9"],
            "--duration = 1000000000: must be at most 86400 s",
        ),
        (
            &["falsify", "--requirement", "AT1", "--trials", "1000000000"],
            "--trials = 1000000000: must be at most",
        ),
        (
            &[
                "falsify",
                "--requirement",
                "AT1",
                "--trials",
                "5000",
                "--budget",
                "100000",
            ],
            "more than the limit of 1e7",
        ),
        (
            &["falsify", "--requirement", "AT1", "--jobs", "1000000"],
            "--jobs = 1000000: must lie within 1..=",
        ),
        (
            &[
                "optimize-gears",
                "--preset",
                "compact",
                "--cycle",
                "udds",
                "--step",
                "0.001",
            ],
            "GB, more than the limit",
        ),
        (&["run", "--scenario", "/dev/zero"], "not a regular file"),
        (
            &["bench", "--runs", "1000000000"],
            "--runs = 1000000000: must be at most",
        ),
    ] {
        let e = fails(args, &d);
        assert!(e.contains(want), "{args:?}: {e}");
    }
    // A FIFO is refused without blocking on it.
    let fifo = d.join("fifo.toml");
    let made = Command::new("mkfifo")
        .arg(&fifo)
        .status()
        .is_ok_and(|s| s.success());
    if made {
        let e = fails(&["run", "--scenario", "fifo.toml"], &d);
        assert!(e.contains("not a regular file"), "{e}");
    }
    assert!(!d.join("out").exists() && !d.join("falsify-out").exists());
}

#[test]
fn every_command_prints_one_json_object_with_json() {
    let d = tmp("json");
    let commands: &[&[&str]] = &[
        &["list", "--json"],
        &["cycles", "--json"],
        &[
            "run",
            "--preset",
            "sldemo",
            "--duration",
            "2",
            "--plots",
            "none",
            "--json",
        ],
        &[
            "bench",
            "--preset",
            "sldemo",
            "--duration",
            "2",
            "--runs",
            "2",
            "--json",
        ],
        &[
            "check",
            "--preset",
            "sldemo",
            "--requirement",
            "AT1",
            "--json",
        ],
        &[
            "falsify",
            "--preset",
            "sldemo",
            "--requirement",
            "AT53",
            "--budget",
            "5",
            "--json",
        ],
        &[
            "optimize-gears",
            "--preset",
            "compact",
            "--cycle",
            "ece15",
            "--json",
        ],
        &[
            "shiftmap",
            "--preset",
            "compact",
            "--strategy",
            "economy",
            "--out",
            "m.toml",
            "--json",
        ],
    ];
    for args in commands {
        let out = ok(args, &d);
        let v: serde_json::Value =
            serde_json::from_str(&out).unwrap_or_else(|e| panic!("{args:?}: {e}: {out}"));
        assert!(v.is_object(), "{args:?}");
        // And without --json, no JSON object.
        let plain: Vec<&str> = args.iter().copied().filter(|a| *a != "--json").collect();
        let text = ok(&plain, &d);
        assert!(!text.trim_start().starts_with('{'), "{plain:?}: {text}");
    }
    let v: serde_json::Value = serde_json::from_str(&ok(&["list", "--json"], &d)).unwrap();
    assert_eq!(v["default_preset"], "seed");
    let v: serde_json::Value = serde_json::from_str(&ok(&["cycles", "--json"], &d)).unwrap();
    let wltc = v["cycles"]
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["name"] == "wltc_class3b")
        .unwrap();
    assert!(wltc["aliases"].as_array().unwrap().contains(&"wltc".into()));
}

#[test]
fn old_flag_names_still_work() {
    let d = tmp("aliases");
    let new = ok(&["check", "--preset", "sldemo", "--requirement", "AT2"], &d);
    let old = ok(
        &["check", "--preset", "sldemo", "--requirements", "AT2"],
        &d,
    );
    assert_eq!(new, old);
    let out = ok(
        &[
            "falsify",
            "--preset",
            "sldemo",
            "--requirements",
            "AT53",
            "--budget",
            "5",
        ],
        &d,
    );
    assert!(out.starts_with("AT53: "), "{out}");
    ok(
        &[
            "shiftmap",
            "--preset",
            "compact",
            "--strategy",
            "economy",
            "--out",
            "m.toml",
            "--plot",
            "m.svg",
        ],
        &d,
    );
    assert!(d.join("m.svg").exists());
    // The canonical names are the ones --help shows.
    let help = ok(&["check", "--help"], &d);
    assert!(help.contains("--requirement <NAMES>") && !help.contains("--requirements"));
}

#[test]
fn out_is_a_folder_for_the_one_file_commands_too() {
    let d = tmp("out-folder");
    let out = ok(
        &[
            "shiftmap",
            "--preset",
            "compact",
            "--strategy",
            "balanced",
            "--out",
            "bal",
            "--plots",
            "svg",
        ],
        &d,
    );
    assert!(
        out.contains("written to bal/shift_map.toml (figure bal/shift_map.svg)"),
        "{out}"
    );
    assert_eq!(files(&d), ["bal"]);
    assert_eq!(files(&d.join("bal")), ["shift_map.svg", "shift_map.toml"]);
    // The folder reads back as the shift map, in every command that takes one.
    let by_dir = ok(
        &[
            "run",
            "--preset",
            "compact",
            "--duration",
            "5",
            "--plots",
            "none",
            "--shift-map",
            "bal",
            "--out",
            "a",
        ],
        &d,
    );
    let by_file = ok(
        &[
            "run",
            "--preset",
            "compact",
            "--duration",
            "5",
            "--plots",
            "none",
            "--shift-map",
            "bal/shift_map.toml",
            "--out",
            "b",
        ],
        &d,
    );
    let tail = |s: &str| {
        s.lines()
            .next()
            .unwrap()
            .split(" ms ")
            .nth(1)
            .unwrap()
            .to_string()
    };
    assert_eq!(tail(&by_dir), tail(&by_file));
    let e = fails(
        &[
            "shiftmap",
            "--preset",
            "compact",
            "--strategy",
            "balanced",
            "--out",
            "bal",
            "--plots",
            "x.png",
        ],
        &d,
    );
    assert!(e.contains("--plots = 'x.png'"), "{e}");
}
