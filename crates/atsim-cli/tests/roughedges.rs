//! End-to-end tests of small rough edges that two new-user passes noticed: an output file given
//! as a folder, scenario points beyond any run, figures that print a placeholder.

mod common;
use common::*;

#[test]
fn vehicle_resolve_and_from_spec_refuse_a_folder_as_the_file_to_write() {
    let d = tmp("out-folder");
    std::fs::write(d.join("c410.toml"), "base = \"compact\"\n").unwrap();
    std::fs::create_dir(d.join("dd")).unwrap();
    // Before: "cannot write 'dd': Is a directory (os error 21)".
    let e = fails(&["vehicle", "resolve", "c410.toml", "--out", "dd"], &d);
    assert_eq!(
        e.trim_end(),
        "error: --out = dd: is a folder; must be the vehicle file to write (e.g. --out dd/c410-full.toml)"
    );
    // The folder is refused before the spec file is read.
    let e = fails(&["vehicle", "from-spec", "c410.toml", "--out", "dd"], &d);
    assert_eq!(
        e.trim_end(),
        "error: --out = dd: is a folder; must be the vehicle file to write (e.g. --out dd/c410.toml)"
    );
    assert!(files(&d.join("dd")).is_empty());
    // A file path still works, and says what it wrote.
    let out = ok(
        &["vehicle", "resolve", "c410.toml", "--out", "dd/full.toml"],
        &d,
    );
    assert!(out.contains("wrote dd/full.toml"), "{out}");
}

#[test]
fn performance_names_an_unsettled_top_speed_without_a_placeholder_gear() {
    let d = tmp("perf-unsettled");
    // A 9 t compact still climbs after 300 s at full throttle: the table said "top speed
    // not reached in gear -".
    let text = ok(&["preset", "show", "compact"], &d);
    let heavy: String = text
        .lines()
        .map(|l| {
            if l.starts_with("mass_kg = ") {
                "mass_kg = 9000\n".to_string()
            } else {
                format!("{l}\n")
            }
        })
        .collect();
    std::fs::write(d.join("heavy.toml"), heavy).unwrap();
    let out = ok(&["performance", "--vehicle", "heavy.toml"], &d);
    assert!(!out.contains("gear -") && !out.contains("-> -"), "{out}");
    let line = out.lines().find(|l| l.contains("top speed")).unwrap();
    assert!(
        line.starts_with("  top speed           not settled (road load = full load: "),
        "{line}"
    );
    assert!(
        out.contains("note: top_speed_kmh: not settled after 300 s"),
        "{out}"
    );
}

#[test]
fn performance_says_a_stall_force_beyond_the_weight_has_no_grade_limit() {
    let d = tmp("perf-stall");
    // seed's stall force (21 kN) exceeds its weight: the table said "stall force: not
    // reached", the opposite of the note below it.
    let out = ok(&["performance", "--preset", "seed"], &d);
    let line = out.lines().find(|l| l.contains("start grade")).unwrap();
    assert!(
        line.contains("(stall force: no limit, more than the weight; tyre grip"),
        "{line}"
    );
    assert!(!out.contains("not reached"), "{out}");
    // A figure that exists is still printed (compact).
    let out = ok(&["performance", "--preset", "compact"], &d);
    let line = out.lines().find(|l| l.contains("start grade")).unwrap();
    assert!(
        line.contains("(stall force: ") && line.contains(" %; tyre grip"),
        "{line}"
    );
}
