//! `atsim check`: evaluates STL requirements on one run.
//!
//! The run is chosen as for `atsim run` (`--preset/--vehicle`, `--maneuver/--scenario/--cycle`,
//! `--duration`) and sampled every `--sample-period` seconds (0.01 s, the grid `atsim falsify`
//! uses). Requirements are built-in names (`--requirement AT1,AT2,...` or `all`) and/or
//! formulas (`--spec "always[0,20] (speed_mph < 120)"`, repeatable). For each, the JSON gives
//! the canonical formula, the robustness at time 0 (`"inf"`/`"-inf"` as strings when a window
//! is empty), whether it holds (robustness > 0) and the time of the sample that decides it.
//! It prints a table, or with `--json` one JSON object. A formula whose verdict rests on an
//! empty window (it looks past the end of the run) is an error. The exit status is 0 whether or
//! not the requirements hold; 1 on bad input.
//!
//! `--trace FILE.csv` checks a trace from outside instead of a run (a measurement, another
//! tool's output, a `signals.csv`): the first column is the time in seconds, the others are
//! signals by their header names (see [`atsim::analysis::trace`]); formulas may use any of
//! them, and `speed_mph`/`rpm` are derived from `vehicle_speed_mps`/`engine_speed_rpm` when
//! absent.

use anyhow::{anyhow, bail, Result};
use atsim::analysis::stl::{empty_window, Formula, Robustness, BUILTIN_NAMES};
use atsim::falsify::TraceRecorder;
use atsim::simulation::RunOptions;
use clap::Args;
use serde::Serialize;

use crate::select::{check_positive, load, Selection};

#[derive(Args)]
pub struct CheckArgs {
    #[command(flatten)]
    sel: Selection,
    /// Built-in requirements, comma-separated: AT1, AT2, AT51..AT54, AT6a, AT6b, AT6c, AT6abc,
    /// or `all`.
    #[arg(
        long = "requirement",
        alias = "requirements",
        value_name = "NAMES",
        value_delimiter = ',',
        required_unless_present = "spec"
    )]
    requirements: Vec<String>,
    /// A requirement as an STL formula over the signals.csv columns, `speed_mph` and `rpm`
    /// (repeatable).
    #[arg(long, value_name = "FORMULA", allow_hyphen_values = true)]
    spec: Vec<String>,
    /// Sample period of the evaluated signals in seconds.
    #[arg(
        long,
        value_name = "S",
        default_value_t = 0.01,
        allow_hyphen_values = true
    )]
    sample_period: f64,
    /// Print one JSON object instead of a table.
    #[arg(long)]
    json: bool,
    /// Check this CSV trace (time column, then named signals) instead of simulating a run.
    #[arg(long, value_name = "FILE.csv", conflicts_with_all = ["maneuver", "scenario", "cycle", "duration", "vehicle", "shift_map"])]
    trace: Option<std::path::PathBuf>,
}

/// A robustness value in JSON: a number, or `"inf"` / `"-inf"`.
pub fn json_value(v: f64) -> serde_json::Value {
    if v.is_finite() {
        serde_json::json!(v)
    } else if v.is_nan() {
        serde_json::Value::Null
    } else if v > 0.0 {
        serde_json::json!("inf")
    } else {
        serde_json::json!("-inf")
    }
}

#[derive(Serialize)]
struct Verdict {
    name: String,
    formula: String,
    robustness: serde_json::Value,
    holds: bool,
    decisive_time_s: Option<f64>,
}

#[derive(Serialize)]
struct CheckOutput<'a> {
    preset: &'a str,
    maneuver: &'a str,
    duration_s: f64,
    sample_period_s: f64,
    requirements: Vec<Verdict>,
}

/// The longest formula an error echoes in full, characters.
const MAX_FORMULA_ECHO: usize = atsim::analysis::stl::FORMULA_ECHO_CHARS;

/// A named requirement.
pub struct Requirement {
    pub name: String,
    pub formula: Formula,
}

impl Requirement {
    /// How an error names the requirement: the built-in's name or `--spec`.
    pub fn label(&self) -> String {
        if self.name.starts_with("spec") {
            "--spec".to_string()
        } else {
            format!("requirement {}", self.name)
        }
    }
}

/// The built-in requirement `name` (case-insensitive).
pub fn builtin(name: &str) -> Result<Requirement> {
    let name = name.trim();
    let formula = Formula::builtin(name).map_err(|e| anyhow!("--requirement: {e}"))?;
    let canonical = BUILTIN_NAMES
        .iter()
        .find(|n| n.eq_ignore_ascii_case(name))
        .map_or(name.to_string(), |n| n.to_string());
    Ok(Requirement {
        name: canonical,
        formula,
    })
}

/// The formula `text` given with `--spec`.
pub fn spec(text: &str, name: String) -> Result<Requirement> {
    let shown = atsim::error::shorten_to(text.to_string(), MAX_FORMULA_ECHO);
    let formula = Formula::parse(text).map_err(|e| anyhow!("--spec '{shown}': {e}"))?;
    atsim::falsify::check_signals(&formula).map_err(|e| anyhow!("--spec '{shown}': {e}"))?;
    Ok(Requirement { name, formula })
}

fn requirements(a: &CheckArgs) -> Result<Vec<Requirement>> {
    let mut out = Vec::new();
    for n in &a.requirements {
        if n.trim().eq_ignore_ascii_case("all") {
            for b in BUILTIN_NAMES {
                out.push(builtin(b)?);
            }
        } else if n.trim().is_empty() {
            bail!(
                "--requirement: empty name; valid: {}",
                BUILTIN_NAMES.join(", ")
            );
        } else {
            out.push(builtin(n)?);
        }
    }
    let several = a.spec.len() > 1;
    for (i, text) in a.spec.iter().enumerate() {
        let name = if several {
            format!("spec{}", i + 1)
        } else {
            "spec".to_string()
        };
        if a.trace.is_some() {
            // Any of the trace's own signal names.
            let formula = Formula::parse(text).map_err(|e| anyhow!("--spec '{text}': {e}"))?;
            out.push(Requirement { name, formula });
        } else {
            out.push(spec(text, name)?);
        }
    }
    if out.is_empty() {
        bail!("nothing to check: give --requirement NAMES or --spec FORMULA");
    }
    Ok(out)
}

/// Refuses a verdict that rests on an empty window ([`atsim::analysis::stl::empty_window`]:
/// the formula looks past the end of `what`). `check` and `falsify` share this rule.
pub fn within_trace(r: &Requirement, robustness: f64, duration_s: f64, what: &str) -> Result<()> {
    let lengthen = if what == "the run" {
        " or lengthen the run (--duration)"
    } else {
        ""
    };
    match empty_window(
        &r.label(),
        &r.formula,
        robustness,
        what,
        duration_s,
        lengthen,
    ) {
        Some(m) => bail!("{m}"),
        None => Ok(()),
    }
}

fn verdict(r: &Requirement, rob: Robustness) -> Verdict {
    Verdict {
        name: r.name.clone(),
        formula: r.formula.to_string(),
        // `+ 0.0`: a negated zero margin (`not x > 1` at `x = 1`) is 0, not `-0.000000`.
        robustness: json_value(rob.value + 0.0),
        holds: rob.holds,
        decisive_time_s: rob
            .decisive_time_s
            .is_finite()
            .then(|| crate::output::tidy_time(rob.decisive_time_s)),
    }
}

pub fn run(a: &CheckArgs) -> Result<()> {
    check_positive("--sample-period", a.sample_period)?;
    let reqs = requirements(a)?;
    if let Some(path) = &a.trace {
        return check_trace(path, &reqs, a.json);
    }
    let l = load(&a.sel)?;
    crate::select::check_sample_period(a.sample_period, l.duration_s())?;
    l.check_work(
        a.sample_period,
        std::mem::size_of::<atsim::simulation::Sample>(),
    )?;
    if !a.requirements.is_empty() && l.preset_name != "sldemo" {
        crate::note!(
            "note: the built-in requirements are the ARCH-COMP AT benchmark's, meant for --preset sldemo (this run uses '{}')",
            l.preset_name
        );
    }
    let mut rec = TraceRecorder::for_formulas(reqs.iter().map(|r| &r.formula))?;
    let opts = RunOptions {
        sample_period_s: a.sample_period,
        duration_s: None,
    };
    let run = l.simulate(&opts, &mut rec)?;
    let mut verdicts = Vec::with_capacity(reqs.len());
    for r in &reqs {
        let rob = r
            .formula
            .robustness(&rec)
            .map_err(|e| anyhow!("{}: {e}", r.name))?;
        within_trace(r, rob.value, run.duration_s, "the run")?;
        verdicts.push(verdict(r, rob));
    }
    let out = CheckOutput {
        preset: &l.preset_name,
        maneuver: &l.maneuver_name,
        duration_s: run.duration_s,
        sample_period_s: a.sample_period,
        requirements: verdicts,
    };
    if a.json {
        crate::emit(&format!("{}\n", serde_json::to_string_pretty(&out)?))
    } else {
        let header = format!(
            "{} / {}: {} s sampled every {} s",
            out.preset, out.maneuver, out.duration_s, out.sample_period_s
        );
        crate::emit(&table(&header, &out.requirements))
    }
}

/// The human table of a check.
fn table(header: &str, requirements: &[Verdict]) -> String {
    use std::fmt::Write as _;
    let mut s = format!("{header}\n");
    let _ = writeln!(
        s,
        "{:<12} {:<5} {:>14} {:>11}  formula",
        "requirement", "holds", "robustness", "decided at"
    );
    for v in requirements {
        let rob = v
            .robustness
            .as_f64()
            .map_or_else(|| v.robustness.to_string(), |x| format!("{x:.6}"));
        let at = v
            .decisive_time_s
            .map_or("-".to_string(), |t| format!("{t} s"));
        let _ = writeln!(
            s,
            "{:<12} {:<5} {:>14} {:>11}  {}",
            v.name,
            if v.holds { "yes" } else { "no" },
            rob,
            at,
            v.formula
        );
    }
    s
}

/// `--trace FILE.csv`: the requirements on a trace read from a file.
fn check_trace(path: &std::path::Path, reqs: &[Requirement], json: bool) -> Result<()> {
    use atsim::analysis::stl::SignalSource as _;
    let name = path.display().to_string();
    let text = crate::select::read_input(path, "trace file")?;
    let trace = atsim::analysis::trace::Trace::from_csv_str(&text, &name)?.with_benchmark_signals();
    let t = trace.time_s();
    let mut verdicts = Vec::with_capacity(reqs.len());
    for r in reqs {
        let rob = r
            .formula
            .robustness(&trace)
            .map_err(|e| anyhow!("{}: {e}", r.name))?;
        within_trace(r, rob.value, t[t.len() - 1] - t[0], "the trace")?;
        verdicts.push(verdict(r, rob));
    }
    #[derive(Serialize)]
    struct TraceOutput {
        trace: String,
        samples: usize,
        start_s: f64,
        end_s: f64,
        requirements: Vec<Verdict>,
    }
    let out = TraceOutput {
        trace: name,
        samples: t.len(),
        start_s: t[0],
        end_s: t[t.len() - 1],
        requirements: verdicts,
    };
    if json {
        return crate::emit(&format!("{}\n", serde_json::to_string_pretty(&out)?));
    }
    let header = format!(
        "trace {}: {} samples, {} s to {} s",
        out.trace, out.samples, out.start_s, out.end_s
    );
    crate::emit(&table(&header, &out.requirements))
}

#[cfg(test)]
mod tests {
    use atsim::preset;
    use atsim::scenario::maneuver;
    use atsim::simulation::{simulate, MemoryRecorder, Model, RunOptions};

    /// The library's signal table agrees with the columns `atsim run` writes.
    #[test]
    fn library_signal_table_matches_signals_csv() {
        assert_eq!(
            atsim::falsify::SIGNAL_COLUMNS,
            crate::output::SIGNAL_COLUMNS
        );
        let m = Model::new(preset::sldemo()).unwrap();
        let sc = maneuver("passing").unwrap();
        let mut rec = MemoryRecorder::default();
        simulate(&m, &sc, &RunOptions::default(), &mut rec).unwrap();
        for s in rec.samples.iter().step_by(97) {
            let v = crate::output::sample_values(s);
            for (i, name) in crate::output::SIGNAL_COLUMNS.iter().enumerate() {
                assert_eq!(atsim::falsify::sample_value(s, name), Some(v[i]), "{name}");
            }
            assert_eq!(
                atsim::falsify::sample_value(s, "speed_mph"),
                Some(s.vehicle_speed_mps / 0.44704)
            );
            assert_eq!(
                atsim::falsify::sample_value(s, "rpm"),
                Some(s.engine_speed_rpm)
            );
        }
    }

    #[test]
    fn json_values() {
        assert_eq!(super::json_value(1.5), serde_json::json!(1.5));
        assert_eq!(super::json_value(f64::INFINITY), serde_json::json!("inf"));
        assert_eq!(
            super::json_value(f64::NEG_INFINITY),
            serde_json::json!("-inf")
        );
    }
}
