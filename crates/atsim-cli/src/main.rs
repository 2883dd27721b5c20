//! `atsim`: simulate automatic-transmission car powertrains from the shell.

mod check;
mod compare;
mod design;
mod falsify;
mod fleet;
mod optimize;
mod output;
mod plots;
mod progress;
mod report;
mod select;
mod vehicle;

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use anyhow::{bail, Result};
use atsim::preset;
use atsim::scenario::MANEUVERS;
use atsim::simulation::{MemoryRecorder, NullRecorder, RunOptions};
use clap::{Args, Parser, Subcommand};
use select::{check_positive, load, Selection};

#[derive(Parser)]
#[command(
    name = "atsim",
    version,
    about = "Simulate automatic-transmission car powertrains: engine map, torque converter, planetary gearbox, compliant driveline, shift control."
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Simulate a manoeuvre or scenario and write signals.csv, shifts.csv and summary.json.
    Run(RunArgs),
    /// List the presets and manoeuvres.
    List,
    /// List the built-in drive cycles: name, duration, distance, top speed.
    Cycles,
    /// Time the simulation in-process (no files written) and print JSON.
    Bench(BenchArgs),
    /// Evaluate STL requirements (built-in AT1..AT6abc or --spec) on a run and print JSON.
    Check(check::CheckArgs),
    /// Search the benchmark's throttle and brake inputs for a violation of a requirement.
    Falsify(falsify::FalsifyArgs),
    /// Least-fuel gear sequence over a drive cycle (dynamic programming), against the shift map.
    OptimizeGears(optimize::OptimizeArgs),
    /// Compare the car's shift map, the designed performance/economy/balanced maps and the DP bound over drive cycles.
    CompareSchedules(compare::CompareArgs),
    /// Design a shift map (performance, economy or balanced) from the car's own maps.
    Shiftmap(design::ShiftmapArgs),
    /// Performance figures by simulation: 0-100 km/h, 0-400 m, 80-120 km/h kickdown, top speed, start grade.
    Performance(design::PerformanceArgs),
    /// Presets as vehicle files.
    #[command(subcommand)]
    Preset(PresetCommand),
    /// Vehicle files from a car's public specs.
    #[command(subcommand)]
    Vehicle(vehicle::VehicleCommand),
    /// Every car of an EPA Test Car List from its specs through FTP-75 and HWFET, against EPA's measurements.
    Fleet(fleet::FleetArgs),
}

#[derive(Subcommand)]
enum PresetCommand {
    /// Print the complete preset as a TOML vehicle file, with where each number comes from.
    Show {
        /// Preset name (see `atsim list`).
        name: String,
    },
}

#[derive(Args)]
struct RunArgs {
    #[command(flatten)]
    sel: Selection,
    /// Output sample period in seconds.
    #[arg(
        long,
        value_name = "S",
        default_value_t = 0.01,
        allow_negative_numbers = true
    )]
    sample_period: f64,
    /// Output folder (replaced when the run completes).
    #[arg(long, value_name = "DIR", default_value = "out")]
    out: PathBuf,
    /// Format of signals and shifts.
    #[arg(long, value_enum, default_value = "csv")]
    format: output::Format,
    /// Figures: the paper's Figs. 11-17, overview, shift map, engine map, converter.
    #[arg(long, value_enum, default_value_t = plots::PlotsArg::Png)]
    plots: plots::PlotsArg,
}

#[derive(Args)]
struct BenchArgs {
    #[command(flatten)]
    sel: Selection,
    /// Number of timed runs.
    #[arg(long, value_name = "N", default_value_t = 100)]
    runs: usize,
    /// Output sample period in seconds (samples are computed, then discarded).
    #[arg(
        long,
        value_name = "S",
        default_value_t = 0.01,
        allow_negative_numbers = true
    )]
    sample_period: f64,
}

fn cmd_run(a: &RunArgs) -> Result<()> {
    check_positive("--sample-period", a.sample_period)?;
    let l = load(&a.sel)?;
    let opts = RunOptions {
        sample_period_s: a.sample_period,
        duration_s: None,
    };
    let mut rec = progress::Progress::new(MemoryRecorder::default());
    let start = Instant::now();
    let result = l.simulate(&opts, &mut rec);
    let wall = start.elapsed().as_secs_f64();
    let rec = rec.finish();
    let r = result?;
    let staging = output::Staging::new(&a.out)?;
    let mut summary =
        output::Summary::new(&l.preset_name, &l.maneuver_name, a.sample_period, &r, wall);
    output::write_tables(&staging, &rec, a.format, &mut summary)?;
    let figures = match a.plots.format() {
        Some(f) => plots::write_figures(&staging.path(""), &rec, l.model.config(), f)?,
        None => vec![],
    };
    summary.outputs.extend(figures.iter().cloned());
    summary.outputs.push("report.html".into());
    let mut json = serde_json::to_value(&summary)?;
    if let Some(list) = json.get_mut("outputs").and_then(|v| v.as_array_mut()) {
        list.push("summary.json".into());
    }
    report::write_report(
        &staging.path("report.html"),
        &json,
        &rec,
        l.model.config(),
        &staging.path(""),
        &figures,
    )?;
    output::write_summary(&staging, &mut summary)?;
    staging.commit()?;
    emit(&format!(
        "{} / {}: {} s simulated in {:.2} ms ({} steps), {} shifts, final speed {:.1} km/h, energy residual {:.1e}\n",
        l.preset_name,
        l.maneuver_name,
        r.duration_s,
        wall * 1e3,
        r.solver.steps,
        r.shift_count,
        r.final_speed_mps * 3.6,
        r.energy.residual_rel
    ))?;
    emit(&format!(
        "wrote {}/{{{}}}\n",
        a.out.display(),
        summary.outputs.join(", ")
    ))
}

fn cmd_list() -> Result<()> {
    let mut out = String::from("presets:\n");
    for p in preset::PRESETS {
        out += &format!("  {:<22} {}\n", p.name, p.description);
    }
    out += "maneuvers:\n";
    for m in MANEUVERS {
        out += &format!("  {:<22} {}\n", m.name, m.description);
    }
    emit(&out)
}

fn cmd_bench(a: &BenchArgs) -> Result<()> {
    check_positive("--sample-period", a.sample_period)?;
    if a.runs == 0 {
        bail!("--runs = 0: must be at least 1");
    }
    let l = load(&a.sel)?;
    let opts = RunOptions {
        sample_period_s: a.sample_period,
        duration_s: None,
    };
    // One untimed warm-up run.
    let first = l.simulate(&opts, &mut NullRecorder)?;
    let mut times = Vec::with_capacity(a.runs);
    for _ in 0..a.runs {
        let start = Instant::now();
        let r = l.simulate(&opts, &mut NullRecorder)?;
        times.push(start.elapsed().as_secs_f64());
        std::hint::black_box(r);
    }
    times.sort_by(f64::total_cmp);
    let n = times.len();
    let median = if n % 2 == 1 {
        times[n / 2]
    } else {
        0.5 * (times[n / 2 - 1] + times[n / 2])
    };
    let out = serde_json::json!({
        "preset": l.preset_name,
        "maneuver": l.maneuver_name,
        "runs": a.runs,
        "median_s": median,
        "min_s": times[0],
        "max_s": times[n - 1],
        "integrator_steps": first.solver.steps,
        "rhs_evaluations": first.solver.rhs_evals,
        "simulated_s": first.duration_s,
    });
    emit(&format!("{out}\n"))
}

fn cmd_cycles() -> Result<()> {
    use atsim::scenario::cycle::{Cycle, BUILTIN};
    use std::fmt::Write as _;
    let mut out = String::new();
    writeln!(
        out,
        "{:<24} {:>10} {:>12} {:>13}  description",
        "name", "duration_s", "distance_km", "top_speed_kmh"
    )?;
    for b in BUILTIN {
        if let Some(c) = Cycle::builtin(b.name) {
            let s = c.stats();
            writeln!(
                out,
                "{:<24} {:>10} {:>12.3} {:>13.1}  {}",
                b.name,
                s.duration_s,
                s.distance_m / 1000.0,
                s.top_speed_mps * 3.6,
                b.description
            )?;
        }
    }
    emit(&out)
}

/// Writes `text` to stdout; a closed pipe (`atsim ... | head`) is not an error.
pub fn emit(text: &str) -> Result<()> {
    use std::io::Write as _;
    let mut out = std::io::stdout().lock();
    match out.write_all(text.as_bytes()).and_then(|_| out.flush()) {
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(()),
        r => Ok(r?),
    }
}

fn cmd_preset_show(name: &str) -> Result<()> {
    let config = select::preset_by_name(name)?;
    emit(&config.to_toml(preset::notes(name)))
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match &cli.command {
        Command::Run(a) => cmd_run(a),
        Command::List => cmd_list(),
        Command::Bench(a) => cmd_bench(a),
        Command::Cycles => cmd_cycles(),
        Command::Check(a) => check::run(a),
        Command::Falsify(a) => falsify::run(a),
        Command::OptimizeGears(a) => optimize::run(a),
        Command::Preset(PresetCommand::Show { name }) => cmd_preset_show(name),
        Command::CompareSchedules(a) => compare::run(a),
        Command::Shiftmap(a) => design::run_shiftmap(a),
        Command::Performance(a) => design::run_performance(a),
        Command::Vehicle(c) => vehicle::run(c),
        Command::Fleet(a) => fleet::run(a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
