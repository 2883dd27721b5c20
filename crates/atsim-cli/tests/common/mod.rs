//! Helpers shared by the end-to-end tests: run the binary, scratch folders, one-line errors.
#![allow(dead_code)] // each test file uses a part

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// Runs `atsim args` in `dir`.
pub fn atsim(args: &[&str], dir: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_atsim"))
        .args(args)
        .current_dir(dir)
        .output()
        .expect("the binary runs")
}

/// A fresh, empty scratch folder for one test: `target/tmp/<test file>-<name>`, emptied when the
/// test starts, so a rerun reuses it (named by process, the folders of every run piled up in the
/// system's temporary folder: 60 GB by 2026-12-25). Names are unique within a test file.
pub fn tmp(name: &str) -> PathBuf {
    let d =
        Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("{}-{name}", env!("CARGO_CRATE_NAME")));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The standard error of a run.
pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Runs a command that must succeed and returns its standard output.
pub fn ok(args: &[&str], dir: &Path) -> String {
    let o = atsim(args, dir);
    assert!(o.status.success(), "{args:?}: {}", stderr(&o));
    String::from_utf8(o.stdout).unwrap()
}

/// Runs a failing command and returns its one-line error.
pub fn fails(args: &[&str], dir: &Path) -> String {
    let o = atsim(args, dir);
    let e = stderr(&o);
    assert!(!o.status.success(), "{args:?} should fail");
    assert!(!e.contains("panicked"), "{args:?} panicked: {e}");
    assert_eq!(
        e.trim_end().lines().count(),
        1,
        "{args:?}: not one line: {e}"
    );
    e
}

/// The names in folder `d`, sorted.
pub fn files(d: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(d)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

/// `preset`'s vehicle file with the first line `key = ...` set to `value`, written to `d`.
pub fn preset_with(d: &Path, preset: &str, key: &str, value: &str) -> String {
    let text = ok(&["preset", "show", preset], d);
    let mut done = false;
    let out: Vec<String> = text
        .lines()
        .map(|l| {
            if !done && l.starts_with(&format!("{key} = ")) {
                done = true;
                format!("{key} = {value}")
            } else {
                l.to_string()
            }
        })
        .collect();
    assert!(done, "no line {key} = ...");
    let name = format!("{preset}-{key}-{value}.toml");
    std::fs::write(d.join(&name), out.join("\n") + "\n").unwrap();
    name
}

/// Runs `preset` with the first line `key = ...` set to `value` for 5 s and returns its error,
/// which must name `field` (the key path, and what else the caller gives) and a range.
pub fn refused_by_range(d: &Path, preset: &str, key: &str, value: &str, field: &str) -> String {
    let f = preset_with(d, preset, key, value);
    let e = fails(
        &["run", "--vehicle", &f, "--duration", "5", "--plots", "none"],
        d,
    );
    assert!(
        e.contains(field) && e.contains("must lie within"),
        "{key}: {e}"
    );
    e
}
