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
        ],
        &d,
    );
    let r = robustness(&out);
    // UDDS peaks near 3240 rpm (the passing manoeuvre, which was checked before, at 5321 rpm).
    assert!((700.0..800.0).contains(&r), "{out}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["maneuver"], "udds");
    assert_eq!(v["duration_s"], 1369.0);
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
}
