//! `atsim`: simulate automatic-transmission car powertrains from the shell.

/// `eprintln!` that never panics: a closed standard error (`2>&-`) loses the text, nothing else.
#[macro_export]
macro_rules! note {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stderr(), $($arg)*);
    }};
}

mod check;
mod compare;
mod decimal;
mod design;
mod falsify;
mod finite;
mod fleet;
mod fmu;
mod interactive;
mod optimize;
mod output;
mod plots;
mod progress;
mod reference;
mod report;
mod select;
mod vehicle;

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use anyhow::{bail, Result};
use atsim::preset;
use atsim::scenario::MANEUVERS;
use atsim::simulation::{FastModes, NullRecorder, RunOptions};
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
    List(JsonFlag),
    /// List the built-in drive cycles: name, duration, distance, top speed.
    Cycles(JsonFlag),
    /// Time the simulation in-process (no files written).
    Bench(BenchArgs),
    /// Evaluate STL requirements (built-in AT1..AT6abc or --spec) on a run.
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
    /// Export the car as an FMI 3.0 co-simulation FMU (for Simulink, OpenModelica, FMPy, ...).
    Fmu(fmu::FmuArgs),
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
struct JsonFlag {
    /// Print one JSON object instead of a table.
    #[arg(long)]
    json: bool,
}

#[derive(Args)]
struct RunArgs {
    #[command(flatten)]
    sel: Selection,
    /// Output sample period in seconds (default 0.01; 0.1 for drive cycles).
    #[arg(long, value_name = "S", allow_hyphen_values = true)]
    sample_period: Option<f64>,
    /// The gear change shown by the `shift_detail` figure: the N-th of the run (1-based;
    /// default: the longest).
    #[arg(long, value_name = "N")]
    shift_detail: Option<usize>,
    /// Output folder (replaced when the run completes).
    #[arg(long, value_name = "DIR", default_value = "out")]
    out: PathBuf,
    /// Format of signals and shifts.
    #[arg(long, value_enum, default_value = "csv")]
    format: output::Format,
    /// Figures: the paper's Figs. 11-17, overview, shift map, engine map, converter.
    #[arg(long, value_enum, default_value_t = plots::PlotsArg::Png)]
    plots: plots::PlotsArg,
    /// How the fast modes (compliant driveline, tyre slip) are integrated: `full` states always
    /// (the default), or `reduced` to their quasi-steady values while nothing excites them
    /// (about half the steps on Dormand-Prince; none saved on the Rosenbrock method of `seed` and
    /// `compact`, which steps over the fast modes anyway; see README "The model").
    #[arg(long, value_name = "MODE", default_value = "full")]
    fast_modes: FastModesArg,
    /// Print the summary (summary.json) instead of two lines.
    #[arg(long)]
    json: bool,
}

#[derive(Args)]
struct BenchArgs {
    #[command(flatten)]
    sel: Selection,
    /// Number of timed runs.
    #[arg(
        long,
        value_name = "N",
        default_value_t = 100,
        allow_hyphen_values = true
    )]
    runs: usize,
    /// Output sample period in seconds (samples are computed, then discarded).
    #[arg(
        long,
        value_name = "S",
        default_value_t = 0.01,
        allow_hyphen_values = true
    )]
    sample_period: f64,
    /// How the fast modes (compliant driveline, tyre slip) are integrated: `full` states always
    /// (the default), or `reduced` to their quasi-steady values while nothing excites them
    /// (about half the steps on Dormand-Prince; none saved on the Rosenbrock method of `seed` and
    /// `compact`, which steps over the fast modes anyway; see README "The model").
    #[arg(long, value_name = "MODE", default_value = "full")]
    fast_modes: FastModesArg,
    /// Print one JSON object instead of a line.
    #[arg(long)]
    json: bool,
}

/// `--fast-modes`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum FastModesArg {
    Reduced,
    Full,
}

fn cmd_run(a: &RunArgs) -> Result<()> {
    let sample_period = a.sample_period.unwrap_or(if a.sel.cycle.is_some() {
        output::CYCLE_SAMPLE_PERIOD_S
    } else {
        output::SAMPLE_PERIOD_S
    });
    check_positive("--sample-period", sample_period)?;
    if a.shift_detail == Some(0) {
        bail!("--shift-detail = 0: gear changes are counted from 1");
    }
    let mut l = load(&a.sel)?;
    if l.quasi.is_some() && a.sample_period.is_some() {
        bail!("--sample-period with --model quasi-static: the quasi-static model samples at the cycle's own points");
    }
    select::check_sample_period(sample_period, l.duration_s())?;
    if a.fast_modes == FastModesArg::Reduced {
        l.model = l.model.clone().with_fast_modes(FastModes::Reduced);
    }
    // The samples stay in memory only for the figures, the report's time plots and Parquet;
    // `--plots none` with CSV streams them to the file and keeps none.
    let keep_samples = a.plots.format().is_some() || a.format == output::Format::Parquet;
    l.check_work(
        sample_period,
        if keep_samples {
            std::mem::size_of::<atsim::simulation::Sample>()
        } else {
            0
        },
    )?;
    if a.format == output::Format::Csv {
        output::check_csv_size(l.duration_s(), sample_period)?;
    }
    let opts = RunOptions {
        sample_period_s: sample_period,
        duration_s: None,
    };
    let reference = l.cycle.as_ref().map(reference::Reference::new);
    let staging = output::Staging::new(&a.out)?;
    let tables =
        output::RunTables::create(&staging, &a.out, a.format, reference.as_ref(), keep_samples)?;
    let mut sink = progress::Progress::new(tables);
    let start = Instant::now();
    let result = l.simulate(&opts, &mut sink);
    let wall = start.elapsed().as_secs_f64();
    let tables = sink.finish();
    let r = result?;
    let mut summary =
        output::Summary::new(&l.preset_name, &l.maneuver_name, sample_period, &r, wall);
    summary.model = l.cycle_model().name();
    if let (Some(_), Some(t)) = (&l.quasi, &r.trace) {
        if t.time_outside_band_s > 0.0 {
            // The backward model follows the trace whatever the engine gives: its speeds are
            // the trace's, not the car's (a 15 % grade at 100 km/h printed 'final speed 100.0
            // km/h' for a car that cannot hold 94).
            summary.warnings.push(format!(
                "the car cannot drive this trace: for {:.1} s of the {} s full throttle does not give the torque the trace demands; the quasi-static model follows the trace regardless, so its speeds are the trace's and its fuel lacks that work (--model dynamic shows what the car does)",
                t.time_outside_band_s, r.duration_s
            ));
        }
    }
    if l.quasi.is_some() && r.solver.steps > 0 {
        // One sample per point of the cycle: the mean step.
        summary.sample_period_s = r.duration_s / r.solver.steps as f64;
    }
    let rec = tables.finish(&staging, &mut summary)?;
    if let Some(n) = a.shift_detail {
        plots::check_shift_detail(n, &rec)?;
    }
    let fig_opts = plots::FigureOptions {
        reference: reference.as_ref(),
        shift_detail: a.shift_detail,
    };
    let figures = match a.plots.format() {
        Some(f) => plots::write_figures(staging.dir(), &rec, l.model.config(), f, &fig_opts)?,
        None => vec![],
    };
    summary.outputs.extend(figures.iter().cloned());
    summary.outputs.push("report.html".into());
    let mut json = serde_json::to_value(&summary)?;
    if let Some(list) = json.get_mut("outputs").and_then(|v| v.as_array_mut()) {
        list.push("summary.json".into());
    }
    report::write_report(
        &staging.path(output::OutFile::Report),
        &json,
        &rec,
        l.model.config(),
        reference.as_ref(),
        staging.dir(),
        &figures,
    )?;
    output::write_summary(&staging, &mut summary)?;
    staging.commit()?;
    if a.json {
        return emit(&format!("{}\n", serde_json::to_string_pretty(&summary)?));
    }
    emit(&format!(
        "{} / {}: {} s simulated in {:.2} ms ({} steps), {} shifts, final speed {:.1} km/h, energy residual {:.1e}\n",
        l.preset_name,
        l.maneuver_name,
        r.duration_s,
        wall * 1e3,
        r.solver.steps,
        r.shift_count,
        // A car at rest creeps back by micrometres per second: '0.0 km/h', not '-0.0 km/h'.
        rounded_zero(r.final_speed_mps * 3.6, 0.05),
        r.energy.residual_rel
    ))?;
    if let Some(line) = output::cycle_line(&r) {
        emit(&line)?;
    }
    for w in &summary.warnings {
        emit(&format!("warning: {w}\n"))?;
    }
    emit(&format!(
        "wrote {}/{{{}}}\n",
        a.out.display(),
        summary.outputs.join(", ")
    ))
}

/// `x`, or 0 when it would print as `0.0` or `-0.0` (|x| below `half_unit`).
fn rounded_zero(x: f64, half_unit: f64) -> f64 {
    if x.abs() < half_unit {
        0.0
    } else {
        x
    }
}

fn cmd_list(a: &JsonFlag) -> Result<()> {
    if a.json {
        let item = |name: &str, description: &str| serde_json::json!({ "name": name, "description": description });
        let j = serde_json::json!({
            "default_preset": select::DEFAULT_PRESET,
            "presets": preset::PRESETS.iter().map(|p| item(p.name, p.description)).collect::<Vec<_>>(),
            "maneuvers": MANEUVERS.iter().map(|m| item(m.name, m.description)).collect::<Vec<_>>(),
        });
        return emit(&format!("{}\n", serde_json::to_string_pretty(&j)?));
    }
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

/// Most timed runs of `bench`.
const MAX_BENCH_RUNS: usize = 100_000;
/// Most simulated time of all `bench` runs together, s: 100 000 runs of the 30 s passing
/// manoeuvre (a run of 24 h may be timed 34 times).
const MAX_BENCH_SIMULATED_S: f64 = 3e6;

fn cmd_bench(a: &BenchArgs) -> Result<()> {
    check_positive("--sample-period", a.sample_period)?;
    if a.runs == 0 {
        bail!("--runs = 0: must be at least 1");
    }
    if a.runs > MAX_BENCH_RUNS {
        bail!("--runs = {}: must be at most {MAX_BENCH_RUNS}", a.runs);
    }
    let mut l = load(&a.sel)?;
    if a.fast_modes == FastModesArg::Reduced {
        l.model = l.model.clone().with_fast_modes(FastModes::Reduced);
    }
    l.check_work(a.sample_period, 0)?;
    let total_s = a.runs as f64 * l.duration_s();
    if total_s > MAX_BENCH_SIMULATED_S {
        bail!(
            "--runs = {} of {} s: {total_s:.3e} s simulated in all, more than the limit of {MAX_BENCH_SIMULATED_S:e} s",
            a.runs,
            l.duration_s()
        );
    }
    let opts = RunOptions {
        sample_period_s: a.sample_period,
        duration_s: None,
    };
    // One untimed warm-up run.
    let first = l.simulate(&opts, &mut NullRecorder)?;
    let floor = floor_loop(&l);
    let mut times = Vec::with_capacity(a.runs);
    let mut floor_times = Vec::with_capacity(a.runs);
    for _ in 0..a.runs {
        let start = Instant::now();
        let r = l.simulate(&opts, &mut NullRecorder)?;
        times.push(start.elapsed().as_secs_f64());
        std::hint::black_box(r);
        if let Some(run) = floor {
            let start = Instant::now();
            std::hint::black_box(run());
            floor_times.push(start.elapsed().as_secs_f64());
        }
    }
    let median = sorted_median(&mut times);
    let n = times.len();
    let floor_median = floor.map(|_| sorted_median(&mut floor_times));
    let mut out = serde_json::json!({
        "preset": l.preset_name,
        "maneuver": l.maneuver_name,
        "model": l.cycle_model().name(),
        "runs": a.runs,
        "median_s": median,
        "min_s": times[0],
        "max_s": times[n - 1],
        "fast_modes": format!("{:?}", a.fast_modes).to_lowercase(),
        "integrator_steps": first.solver.steps,
        "rhs_evaluations": first.solver.rhs_evals,
        "simulated_s": first.duration_s,
    });
    if let Some(m) = floor_median {
        out["c_loop_median_s"] = m.into();
    }
    if a.json {
        return emit(&format!("{}\n", serde_json::to_string_pretty(&out)?));
    }
    let beside = match floor_median {
        Some(m) => format!(
            "; the C loop interleaved: median {:.3} ms (atsim / C = {:.2})",
            m * 1e3,
            median / m
        ),
        None => String::new(),
    };
    emit(&format!(
        "{} / {}{}: {} runs of {} s, median {:.3} ms (min {:.3}, max {:.3}), {} steps, {} RHS evaluations{beside}\n",
        l.preset_name,
        l.maneuver_name,
        match l.quasi {
            Some(_) => " (quasi-static)",
            None => "",
        },
        a.runs,
        first.duration_s,
        median * 1e3,
        times[0] * 1e3,
        times[n - 1] * 1e3,
        first.solver.steps,
        first.solver.rhs_evals
    ))
}

/// Sorts `times` and returns their median.
fn sorted_median(times: &mut [f64]) -> f64 {
    times.sort_by(f64::total_cmp);
    let n = times.len();
    if n % 2 == 1 {
        times[n / 2]
    } else {
        0.5 * (times[n / 2 - 1] + times[n / 2])
    }
}

/// The C loop of the benchmark model's arithmetic (crate `atsim-floor`, in builds with
/// `--features floor`) when the selection is exactly its run: the `sldemo` preset as built in,
/// its passing manoeuvre over 30 s.
#[cfg(feature = "floor")]
fn floor_loop(l: &select::Loaded) -> Option<fn() -> f64> {
    let same = l.model.config() == &preset::sldemo()
        && l.cycle.is_none()
        && l.quasi.is_none()
        && atsim::scenario::maneuver("passing").is_some_and(|p| p == l.scenario)
        && l.duration.is_none_or(|d| d == 30.0);
    same.then_some(atsim_floor::run as fn() -> f64)
}

/// Without the `floor` feature there is no C loop to time.
#[cfg(not(feature = "floor"))]
fn floor_loop(_: &select::Loaded) -> Option<fn() -> f64> {
    None
}

fn cmd_cycles(a: &JsonFlag) -> Result<()> {
    use atsim::scenario::cycle::{Cycle, BUILTIN};
    use std::fmt::Write as _;
    if a.json {
        let list: Vec<serde_json::Value> = BUILTIN
            .iter()
            .filter_map(|b| {
                let s = Cycle::builtin(b.name)?.stats();
                Some(serde_json::json!({
                    "name": b.name,
                    "aliases": atsim::scenario::cycle::aliases_of(b.name),
                    "duration_s": s.duration_s,
                    "distance_km": s.distance_m / 1000.0,
                    "top_speed_kmh": s.top_speed_mps * 3.6,
                    "description": b.description,
                }))
            })
            .collect();
        let j = serde_json::json!({ "cycles": list });
        return emit(&format!("{}\n", serde_json::to_string_pretty(&j)?));
    }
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
                {
                    let aliases = atsim::scenario::cycle::aliases_of(b.name);
                    if aliases.is_empty() {
                        b.description.to_string()
                    } else {
                        format!("{} (also: {})", b.description, aliases.join(", "))
                    }
                }
            )?;
        }
    }
    emit(&out)
}

/// Writes `text` to stdout; a closed pipe (`atsim ... | head`) is not an error. The last guard
/// of every printed result: text with a NaN or infinite number is refused, not printed.
pub fn emit(text: &str) -> Result<()> {
    use std::io::Write as _;
    output::refuse_non_finite(text)?;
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

/// Exit status of a command-line usage error (clap's convention); every other error is 1.
const USAGE_EXIT: u8 = 2;

/// A usage error as one line: clap's message, its tip if any, and where the help is.
/// `--help` and `--version` print their text and exit 0.
fn usage_error(e: clap::Error) -> ExitCode {
    use clap::error::ErrorKind;
    if matches!(e.kind(), ErrorKind::DisplayHelp | ErrorKind::DisplayVersion) {
        let _ = e.print();
        return ExitCode::SUCCESS;
    }
    if e.kind() == ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand {
        use clap::CommandFactory as _;
        let names: Vec<String> = Cli::command()
            .get_subcommands()
            .map(|c| c.get_name().to_string())
            .collect();
        crate::note!(
            "error: a command is required: one of {}; see atsim --help",
            names.join(", ")
        );
        return ExitCode::from(USAGE_EXIT);
    }
    // clap's text: `error: MESSAGE`, indented details, `tip:` lines, then `Usage: ...`.
    let text = e.render().to_string();
    let mut parts: Vec<String> = Vec::new();
    let mut tips: Vec<&str> = Vec::new();
    for line in text.lines().map(str::trim) {
        if line.starts_with("Usage:") || line.starts_with("For more information") {
            break;
        }
        if let Some(t) = line.strip_prefix("tip: ") {
            tips.push(t);
        } else if !line.is_empty() {
            parts.push(line.strip_prefix("error: ").unwrap_or(line).to_string());
        }
    }
    let first = if parts.is_empty() {
        "invalid command line".to_string()
    } else {
        readable_parse_error(&parts.join(" "))
    };
    let first = first.as_str();
    let command = {
        use clap::CommandFactory as _;
        let cmd = Cli::command();
        let names: Vec<String> = cmd
            .get_subcommands()
            .map(|c| c.get_name().to_string())
            .collect();
        std::env::args()
            .skip(1)
            .find(|a| names.iter().any(|n| n == a))
            .map_or("atsim".to_string(), |n| format!("atsim {n}"))
    };
    let tip = if tips.is_empty() {
        String::new()
    } else {
        format!(" ({})", tips.join("; "))
    };
    crate::note!(
        "error: {}{}; see {command} --help",
        shorten_line(first),
        shorten_line(&tip)
    );
    ExitCode::from(USAGE_EXIT)
}

/// clap's message for a value its parser refused, with the rule instead of Rust's parse error:
/// every whole-number option is unsigned (`--runs -1`, `--budget 1.5`: "invalid digit found in
/// string"), every other number a float.
fn readable_parse_error(message: &str) -> String {
    const RULES: [(&str, &str); 5] = [
        (
            "invalid digit found in string",
            "must be a whole number >= 0",
        ),
        (
            "cannot parse integer from empty string",
            "must be a whole number >= 0",
        ),
        (
            "number too large to fit in target type",
            "must be a whole number, this one is too large",
        ),
        ("invalid float literal", "must be a number"),
        ("cannot parse float from empty string", "must be a number"),
    ];
    RULES
        .iter()
        .find_map(|(rust, rule)| {
            message
                .strip_suffix(rust)
                .map(|head| format!("{head}{rule}"))
        })
        .unwrap_or_else(|| message.to_string())
}

/// The last guard against echoing huge values: any word longer than 120 characters is cut.
fn shorten_line(text: &str) -> String {
    const MAX: usize = 120;
    text.split(' ')
        .map(|w| {
            let n = w.chars().count();
            if n > MAX {
                let head: String = w.chars().take(40).collect();
                format!("{head}... ({n} characters)")
            } else {
                w.to_string()
            }
        })
        .collect::<Vec<_>>()
        .join(" ")
}

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => return usage_error(e),
    };
    let result = match &cli.command {
        Command::Run(a) => cmd_run(a),
        Command::List(a) => cmd_list(a),
        Command::Bench(a) => cmd_bench(a),
        Command::Cycles(a) => cmd_cycles(a),
        Command::Check(a) => check::run(a),
        Command::Falsify(a) => falsify::run(a),
        Command::OptimizeGears(a) => optimize::run(a),
        Command::Preset(PresetCommand::Show { name }) => cmd_preset_show(name),
        Command::CompareSchedules(a) => compare::run(a),
        Command::Shiftmap(a) => design::run_shiftmap(a),
        Command::Performance(a) => design::run_performance(a),
        Command::Vehicle(c) => vehicle::run(c),
        Command::Fleet(a) => fleet::run(a),
        Command::Fmu(a) => fmu::run(a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            let text = format!("{e:#}");
            let one_line = text.lines().map(str::trim).collect::<Vec<_>>().join(" ");
            crate::note!("error: {}", shorten_line(&one_line));
            ExitCode::FAILURE
        }
    }
}
