//! End-to-end tests of `atsim run`'s streamed `signals.csv`: the same bytes with and without
//! the in-memory copy, and a write error that ends the run with one line and leaves no output.

mod common;
use common::*;

use std::process::Command;

#[test]
fn the_streamed_signals_are_the_same_with_and_without_plots() {
    let d = tmp("stream-same");
    ok(&["run", "--duration", "8", "--out", "with"], &d);
    ok(
        &[
            "run",
            "--duration",
            "8",
            "--plots",
            "none",
            "--out",
            "without",
        ],
        &d,
    );
    let a = std::fs::read(d.join("with/signals.csv")).unwrap();
    let b = std::fs::read(d.join("without/signals.csv")).unwrap();
    assert_eq!(a.len(), b.len());
    assert!(a == b);
    assert_eq!(String::from_utf8(a).unwrap().lines().count(), 802);
    assert_eq!(
        files(&d.join("without")),
        ["report.html", "shifts.csv", "signals.csv", "summary.json"]
    );
    std::fs::remove_dir_all(&d).ok();
}

/// A file-size limit (`ulimit -f`, with SIGXFSZ ignored so the write fails with EFBIG) stands in
/// for a full disk.
#[cfg(target_os = "linux")]
#[test]
fn a_write_error_ends_the_run_with_one_line_and_leaves_no_output() {
    let d = tmp("stream-full");
    let o = Command::new("sh")
        .arg("-c")
        .arg(format!(
            "trap '' XFSZ; ulimit -f 200; exec '{}' run --plots none --out out",
            env!("CARGO_BIN_EXE_atsim")
        ))
        .current_dir(&d)
        .output()
        .unwrap();
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{e}");
    assert_eq!(e.trim_end().lines().count(), 1, "{e}");
    assert!(
        e.starts_with("error: cannot write out/signals.csv: File too large"),
        "{e}"
    );
    assert!(files(&d).is_empty(), "left behind: {:?}", files(&d));
    std::fs::remove_dir_all(&d).ok();
}
