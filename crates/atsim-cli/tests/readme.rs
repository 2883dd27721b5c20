//! The README's examples, run: every `$ atsim ...` line in a fenced block of `README.md` is
//! executed and its output compared with the lines shown under it, so that the README cannot
//! drift from the tool.
//!
//! Rules (stated in the README's "Conventions" section):
//!
//! - The examples run in order, in one scratch folder, so a file one example writes is there for
//!   the next. A fenced block whose first line is `# file: NAME` is written to `NAME` first.
//! - The lines under a `$ atsim ...` line, up to the next `$` line or the end of the block, are
//!   its output: standard output, then standard error. `...` inside a line stands for any text
//!   (timings); a line that is only `...` ends the comparison (the rest is elided). An example
//!   with no lines under it must only succeed.
//! - An example whose output starts with `error:` must fail; every other must succeed.

use std::path::Path;
use std::process::Command;

mod common;

/// One `$ atsim` example: the arguments, the expected lines, where it is in the README.
struct Example {
    line: usize,
    command: String,
    args: Vec<String>,
    expected: Vec<String>,
}

/// Splits a command line into words: blanks separate, `'...'` and `"..."` quote.
fn words(line: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut cur = String::new();
    let mut quote: Option<char> = None;
    let mut any = false;
    for c in line.chars() {
        match (quote, c) {
            (Some(q), c) if c == q => quote = None,
            (Some(_), c) => cur.push(c),
            (None, '\'' | '"') => {
                quote = Some(c);
                any = true;
            }
            (None, c) if c.is_whitespace() => {
                if any || !cur.is_empty() {
                    out.push(std::mem::take(&mut cur));
                    any = false;
                }
            }
            (None, c) => cur.push(c),
        }
    }
    if any || !cur.is_empty() {
        out.push(cur);
    }
    out
}

/// The fenced blocks of `text`: (line number of the first content line, lines).
fn blocks(text: &str) -> Vec<(usize, Vec<&str>)> {
    let mut out = Vec::new();
    let mut current: Option<(usize, Vec<&str>)> = None;
    for (i, line) in text.lines().enumerate() {
        if line.trim_start().starts_with("```") {
            match current.take() {
                Some(b) => out.push(b),
                None => current = Some((i + 2, Vec::new())),
            }
        } else if let Some((_, lines)) = current.as_mut() {
            lines.push(line);
        }
    }
    out
}

fn examples(blocks: &[(usize, Vec<&str>)]) -> Vec<Example> {
    let mut out: Vec<Example> = Vec::new();
    for (first, lines) in blocks {
        let mut open = false;
        for (k, line) in lines.iter().enumerate() {
            if let Some(cmd) = line.strip_prefix("$ ") {
                open = false;
                let w = words(cmd);
                if w.first().map(String::as_str) == Some("atsim") {
                    out.push(Example {
                        line: first + k,
                        command: cmd.to_string(),
                        args: w[1..].to_vec(),
                        expected: Vec::new(),
                    });
                    open = true;
                }
            } else if open {
                out.last_mut().unwrap().expected.push(line.to_string());
            }
        }
    }
    out
}

/// Whether `actual` matches the `expected` line, where `...` stands for any text.
fn line_matches(expected: &str, actual: &str) -> bool {
    let parts: Vec<&str> = expected.split("...").collect();
    if parts.len() == 1 {
        return expected == actual;
    }
    let mut rest = actual;
    for (i, p) in parts.iter().enumerate() {
        if i == 0 {
            match rest.strip_prefix(p) {
                Some(r) => rest = r,
                None => return false,
            }
        } else if i == parts.len() - 1 {
            return rest.ends_with(p);
        } else {
            match rest.find(p) {
                Some(at) => rest = &rest[at + p.len()..],
                None => return false,
            }
        }
    }
    true
}

fn compare(expected: &[String], actual: &str) -> Result<(), String> {
    let actual: Vec<&str> = actual.lines().map(str::trim_end).collect();
    for (i, e) in expected.iter().enumerate() {
        if e.trim() == "..." {
            return Ok(());
        }
        let Some(a) = actual.get(i) else {
            return Err(format!("line {}: expected `{e}`, output ended", i + 1));
        };
        if !line_matches(e.trim_end(), a) {
            return Err(format!(
                "line {}:\n  expected `{e}`\n  got      `{a}`",
                i + 1
            ));
        }
    }
    if actual.len() > expected.len() {
        return Err(format!(
            "{} more output lines than shown, first `{}`",
            actual.len() - expected.len(),
            actual[expected.len()]
        ));
    }
    Ok(())
}

#[test]
fn helpers_split_and_match() {
    assert_eq!(
        words("atsim check --spec 'always (rpm < 4000)' x"),
        ["atsim", "check", "--spec", "always (rpm < 4000)", "x"]
    );
    assert!(line_matches("a ... ms (2 steps)", "a 3.1 ms (2 steps)"));
    assert!(!line_matches("a ... ms (2 steps)", "a 3.1 ms (3 steps)"));
    assert!(compare(&["x".into(), "...".into()], "x\ny\nz").is_ok());
    assert!(compare(&["x".into()], "x\ny").is_err());
}

#[test]
fn readme_examples_run_as_shown() {
    let readme_path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../README.md");
    let text = std::fs::read_to_string(&readme_path).unwrap();
    let blocks = blocks(&text);
    let dir = common::tmp("readme");
    for (_, lines) in &blocks {
        if let Some(name) = lines.first().and_then(|l| l.strip_prefix("# file: ")) {
            let body: Vec<&str> = lines[1..].to_vec();
            std::fs::write(dir.join(name.trim()), body.join("\n") + "\n").unwrap();
        }
    }
    let examples = examples(&blocks);
    assert!(
        examples.len() >= 8,
        "only {} examples found",
        examples.len()
    );
    let mut failures = Vec::new();
    for ex in &examples {
        let o = Command::new(env!("CARGO_BIN_EXE_atsim"))
            .args(&ex.args)
            .current_dir(&dir)
            .output()
            .unwrap();
        let output = format!(
            "{}{}",
            String::from_utf8_lossy(&o.stdout),
            String::from_utf8_lossy(&o.stderr)
        );
        let wants_error = ex.expected.first().is_some_and(|l| l.starts_with("error:"));
        if o.status.success() == wants_error {
            failures.push(format!(
                "README.md:{}: `$ {}` {} (status {:?}):\n{output}",
                ex.line,
                ex.command,
                if wants_error { "should fail" } else { "failed" },
                o.status.code()
            ));
            continue;
        }
        if ex.expected.is_empty() {
            continue;
        }
        if let Err(e) = compare(&ex.expected, &output) {
            failures.push(format!("README.md:{}: `$ {}`: {e}", ex.line, ex.command));
        }
    }
    assert!(failures.is_empty(), "\n{}", failures.join("\n\n"));
}
