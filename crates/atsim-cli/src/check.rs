//! `atsim check`: evaluates STL requirements on one run and prints JSON.
//!
//! The run is chosen as for `atsim run` (`--preset/--vehicle`, `--maneuver/--scenario`,
//! `--duration`) and sampled every `--sample-period` seconds (0.01 s, the grid `atsim falsify`
//! uses). Requirements are built-in names (`--requirements AT1,AT2,...` or `all`) and/or
//! formulas (`--spec "always[0,20] (speed_mph < 120)"`, repeatable). For each, the JSON gives
//! the canonical formula, the robustness at time 0 (`"inf"`/`"-inf"` as strings when a window
//! is empty), whether it holds (robustness > 0) and the time of the sample that decides it.
//! The exit status is 0 whether or not the requirements hold; 1 on bad input.
//!
//! `--trace FILE.csv` checks a trace from outside instead of a run (a measurement, another
//! tool's output, a `signals.csv`): the first column is the time in seconds, the others are
//! signals by their header names (see [`atsim::analysis::trace`]); formulas may use any of
//! them, and `speed_mph`/`rpm` are derived from `vehicle_speed_mps`/`engine_speed_rpm` when
//! absent.

use anyhow::{anyhow, bail, Result};
use atsim::analysis::stl::{Formula, Robustness, BUILTIN_NAMES};
use atsim::falsify::TraceRecorder;
use atsim::simulation::{simulate, RunOptions};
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
        long,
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
        allow_negative_numbers = true
    )]
    sample_period: f64,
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

/// A named requirement.
pub struct Requirement {
    pub name: String,
    pub formula: Formula,
}

/// The built-in requirement `name` (case-insensitive).
pub fn builtin(name: &str) -> Result<Requirement> {
    let name = name.trim();
    let formula = Formula::builtin(name).map_err(|e| anyhow!("--requirements: {e}"))?;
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
    let formula = Formula::parse(text).map_err(|e| anyhow!("--spec '{text}': {e}"))?;
    atsim::falsify::check_signals(&formula).map_err(|e| anyhow!("--spec '{text}': {e}"))?;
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
                "--requirements: empty name; valid: {}",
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
        bail!("nothing to check: give --requirements NAMES or --spec FORMULA");
    }
    Ok(out)
}

fn verdict(r: &Requirement, rob: Robustness) -> Verdict {
    Verdict {
        name: r.name.clone(),
        formula: r.formula.to_string(),
        robustness: json_value(rob.value),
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
        return check_trace(path, &reqs);
    }
    let l = load(&a.sel)?;
    if !a.requirements.is_empty() && l.preset_name != "sldemo" {
        eprintln!(
            "note: the built-in requirements are the ARCH-COMP AT benchmark's, meant for --preset sldemo (this run uses '{}')",
            l.preset_name
        );
    }
    let mut rec = TraceRecorder::for_formulas(reqs.iter().map(|r| &r.formula))?;
    let opts = RunOptions {
        sample_period_s: a.sample_period,
        duration_s: None,
    };
    let run = simulate(&l.model, &l.scenario, &opts, &mut rec)?;
    let mut verdicts = Vec::with_capacity(reqs.len());
    for r in &reqs {
        let rob = r
            .formula
            .robustness(&rec)
            .map_err(|e| anyhow!("{}: {e}", r.name))?;
        verdicts.push(verdict(r, rob));
    }
    let out = CheckOutput {
        preset: &l.preset_name,
        maneuver: &l.maneuver_name,
        duration_s: run.duration_s,
        sample_period_s: a.sample_period,
        requirements: verdicts,
    };
    println!("{}", serde_json::to_string_pretty(&out)?);
    Ok(())
}

/// `--trace FILE.csv`: the requirements on a trace read from a file.
fn check_trace(path: &std::path::Path, reqs: &[Requirement]) -> Result<()> {
    use atsim::analysis::stl::SignalSource as _;
    let name = path.display().to_string();
    let text = std::fs::read_to_string(path)
        .map_err(|e| anyhow!("cannot read trace file '{name}': {e}"))?;
    let trace = atsim::analysis::trace::Trace::from_csv_str(&text, &name)?.with_benchmark_signals();
    let mut verdicts = Vec::with_capacity(reqs.len());
    for r in reqs {
        let rob = r
            .formula
            .robustness(&trace)
            .map_err(|e| anyhow!("{}: {e}", r.name))?;
        verdicts.push(verdict(r, rob));
    }
    let t = trace.time_s();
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
    println!("{}", serde_json::to_string_pretty(&out)?);
    Ok(())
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
