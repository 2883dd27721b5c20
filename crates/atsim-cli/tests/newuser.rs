//! End-to-end tests of what a third new-user pass found: figures that show nothing, TOML
//! errors that spell a number out in 300 digits, car parameters that ran to a wrong answer, and
//! output folders that every command can write again.

mod common;
use common::*;

/// `preset`'s vehicle file with the first line `key = ...` set to `value`, written to `d`.
fn preset_with(d: &std::path::Path, preset: &str, key: &str, value: &str) -> String {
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

#[test]
fn toml_type_errors_echo_a_number_as_written() {
    let d = tmp("toml-echo");
    // `initial_gear = 1e300` said `100000000000000000000000000000000000000... (306 characters)
    // expected usize`.
    for (key, value) in [("initial_gear", "1e300"), ("confirm_ticks", "1.5e300")] {
        let f = preset_with(&d, "seed", key, value);
        let e = fails(&["run", "--vehicle", &f, "--plots", "none"], &d);
        assert!(
            e.contains(&format!("`{value}`")) && e.contains("a whole number >= 0"),
            "{e}"
        );
        assert!(!e.contains("characters") && !e.contains("usize"), "{e}");
    }
}
