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
