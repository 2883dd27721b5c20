//! Choosing what to simulate: a preset (or vehicle file) and a manoeuvre (or scenario file).

use std::fs;
use std::path::{Path, PathBuf};

use anyhow::{anyhow, bail, Context, Result};
use atsim::control::shift::ShiftParams;
use atsim::error::shorten;
use atsim::quasi::{simulate_cycle_quasi_static, CycleModel, QuasiCar};
use atsim::scenario::cycle::Cycle;
use atsim::scenario::{Scenario, MANEUVERS};
use atsim::simulation::{simulate, simulate_cycle, Model, RunOptions, RunResult, Sink};
use atsim::{preset, scenario};
use clap::Args;

/// The preset every command uses when neither `--preset` nor `--vehicle` is given.
pub const DEFAULT_PRESET: &str = "seed";

#[derive(Args, Clone)]
pub struct Selection {
    /// Preset (see `atsim list`).
    #[arg(long, default_value = DEFAULT_PRESET)]
    pub preset: String,
    /// Vehicle file (TOML, as `atsim preset show` prints) instead of a preset.
    #[arg(long, value_name = "FILE", conflicts_with = "preset")]
    pub vehicle: Option<PathBuf>,
    /// Built-in manoeuvre (see `atsim list`); default `passing`.
    #[arg(long, conflicts_with = "scenario")]
    pub maneuver: Option<String>,
    /// Scenario file (TOML) instead of a manoeuvre.
    #[arg(long, value_name = "FILE", conflicts_with = "cycle")]
    pub scenario: Option<PathBuf>,
    /// Drive cycle to follow with the driver: a name from `atsim cycles` or a CSV file
    /// (`time_s,speed_mps[,grade_pct]`).
    #[arg(long, value_name = "NAME|FILE", conflicts_with = "maneuver")]
    pub cycle: Option<String>,
    /// Simulated time in seconds (default: the scenario's).
    #[arg(long, value_name = "S", allow_hyphen_values = true)]
    pub duration: Option<f64>,
    /// Shift map file (a TOML file with a `[shift]` table, as `atsim shiftmap` writes) that
    /// replaces the car's shift map.
    #[arg(long, value_name = "FILE")]
    pub shift_map: Option<PathBuf>,
    /// Model of a drive-cycle run: `dynamic` (the forward simulation with the driver) or
    /// `quasi-static` (backward from the trace at the cycle's own points; needs --cycle).
    #[arg(long, value_enum, default_value = "dynamic")]
    pub model: ModelArg,
}

/// `--model`.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum ModelArg {
    /// The forward simulation with the driver.
    Dynamic,
    /// The backward quasi-static model (drive cycles only).
    QuasiStatic,
}

impl ModelArg {
    /// The library's model.
    pub fn model(self) -> CycleModel {
        match self {
            ModelArg::Dynamic => CycleModel::Dynamic,
            ModelArg::QuasiStatic => CycleModel::QuasiStatic,
        }
    }
}

/// The car alone: a preset or a vehicle file, optionally with another shift map.
#[derive(Args, Clone)]
pub struct CarSelection {
    /// Preset (see `atsim list`).
    #[arg(long, default_value = DEFAULT_PRESET)]
    pub preset: String,
    /// Vehicle file (TOML, as `atsim preset show` prints) instead of a preset.
    #[arg(long, value_name = "FILE", conflicts_with = "preset")]
    pub vehicle: Option<PathBuf>,
}

impl CarSelection {
    /// The car and its name.
    pub fn load(&self) -> Result<(atsim::VehicleConfig, String)> {
        match &self.vehicle {
            Some(path) => {
                let c = read_vehicle(path)?;
                let name = c.name.clone();
                Ok((c, name))
            }
            None => Ok((preset_by_name(&self.preset)?, self.preset.clone())),
        }
    }
}

/// The car, the scenario and their names.
pub struct Loaded {
    pub preset_name: String,
    pub maneuver_name: String,
    pub model: Model,
    pub scenario: Scenario,
    /// The drive cycle, when one was chosen (then `scenario` is unused).
    pub cycle: Option<Cycle>,
    /// `--duration`, which shortens a cycle too.
    pub duration: Option<f64>,
    /// The quasi-static car, when `--model quasi-static` runs the cycle.
    pub quasi: Option<QuasiCar>,
}

impl Loaded {
    /// The simulated time of the selection, s.
    pub fn duration_s(&self) -> f64 {
        match &self.cycle {
            Some(c) => self.duration.unwrap_or_else(|| c.stats().duration_s),
            None => self.scenario.duration_s,
        }
    }

    /// Refuses what would not fit (see [`check_work`]); `bytes_per_sample` is 0 when the
    /// samples are not kept.
    pub fn check_work(&self, sample_period_s: f64, bytes_per_sample: usize) -> Result<()> {
        check_work(
            self.model.config(),
            self.duration_s(),
            sample_period_s,
            "--sample-period",
            bytes_per_sample,
        )
    }

    /// The model that runs the selection.
    pub fn cycle_model(&self) -> CycleModel {
        match self.quasi {
            Some(_) => CycleModel::QuasiStatic,
            None => CycleModel::Dynamic,
        }
    }

    /// Runs the selection.
    pub fn simulate<R: Sink + ?Sized>(
        &self,
        opts: &RunOptions,
        rec: &mut R,
    ) -> Result<RunResult, atsim::simulation::SimError> {
        match &self.cycle {
            Some(c) if self.quasi.is_some() => {
                let car = self.quasi.as_ref().expect("checked");
                simulate_cycle_quasi_static(car, c, self.duration.or(opts.duration_s), rec)
            }
            Some(c) => {
                let opts = RunOptions {
                    duration_s: self.duration.or(opts.duration_s),
                    ..*opts
                };
                simulate_cycle(&self.model, c, &opts, rec)
            }
            None => simulate(&self.model, &self.scenario, opts, rec),
        }
    }
}

/// The cycle `spec`: a built-in name or a CSV file.
pub fn read_cycle(spec: &str) -> Result<Cycle> {
    if let Some(c) = Cycle::builtin(spec) {
        return Ok(c);
    }
    let path = Path::new(spec);
    if !path.exists() && !spec.ends_with(".csv") {
        bail!(
            "unknown cycle '{}'; valid cycles: {} (any case; aliases in `atsim cycles`), or a CSV file time_s,speed_mps[,grade_pct]",
            shorten(spec.to_string()),
            names(atsim::scenario::cycle::BUILTIN.iter().map(|c| c.name))
        );
    }
    let text = read_input(path, "cycle file")?;
    Ok(Cycle::from_csv_str(&text, spec)?)
}

/// Largest input file, bytes (a cycle at 0.01 s over 24 h is about 100 MB; every real input is far
/// smaller).
pub const MAX_INPUT_BYTES: u64 = 128 << 20;

/// Reads the text of an input file (`what`: "cycle file", ...): a regular file of at most
/// [`MAX_INPUT_BYTES`]; a FIFO, a device or a folder is refused before it is opened, so that
/// nothing blocks or reads without end.
pub fn read_input(path: &Path, what: &str) -> Result<String> {
    use std::io::Read as _;
    let shown = path.display().to_string();
    let meta = std::fs::metadata(path).with_context(|| format!("cannot read {what} '{shown}'"))?;
    if !meta.is_file() {
        bail!("cannot read {what} '{shown}': not a regular file (a folder, FIFO or device)");
    }
    if meta.len() > MAX_INPUT_BYTES {
        bail!(
            "{what} '{shown}': {} bytes, more than the limit of {MAX_INPUT_BYTES} bytes",
            meta.len()
        );
    }
    let f = std::fs::File::open(path).with_context(|| format!("cannot read {what} '{shown}'"))?;
    let mut bytes = Vec::new();
    f.take(MAX_INPUT_BYTES + 1)
        .read_to_end(&mut bytes)
        .with_context(|| format!("cannot read {what} '{shown}'"))?;
    if bytes.len() as u64 > MAX_INPUT_BYTES {
        bail!("{what} '{shown}': more than the limit of {MAX_INPUT_BYTES} bytes");
    }
    String::from_utf8(bytes).map_err(|e| {
        anyhow!(
            "cannot read {what} '{shown}': not UTF-8 text (invalid byte at offset {})",
            e.utf8_error().valid_up_to()
        )
    })
}

/// Most integrator steps or controller ticks a run may take.
pub const MAX_STEPS: f64 = 1e8;
/// Most memory the samples of one run may take, bytes.
pub const MAX_SAMPLE_BYTES: f64 = 2.0 * (1u64 << 30) as f64;

/// Refuses a run of `duration_s` that would not fit: more than [`MAX_STEPS`] fixed steps or
/// controller ticks, or (when the samples are kept, `bytes_per_sample > 0`) samples taking more
/// than [`MAX_SAMPLE_BYTES`]. `period_flag` names what sets the sample period.
pub fn check_work(
    config: &atsim::VehicleConfig,
    duration_s: f64,
    sample_period_s: f64,
    period_flag: &str,
    bytes_per_sample: usize,
) -> Result<()> {
    let ticks = |period: f64| duration_s / period;
    let mut counts = vec![(
        "[shift] sample_period_s",
        config.shift.sample_period_s,
        ticks(config.shift.sample_period_s),
    )];
    if let atsim::solver::SolverConfig::FixedDormandPrince { step_s } = config.solver {
        counts.push(("[solver] step_s", step_s, ticks(step_s)));
    }
    for (what, period, n) in counts {
        if n > MAX_STEPS {
            bail!(
                "{what} = {period} over {duration_s} s: {n:.3e} steps, more than the limit of {MAX_STEPS:e}"
            );
        }
    }
    let samples = ticks(sample_period_s) + 1.0;
    if samples > MAX_STEPS {
        bail!(
            "{period_flag} = {} over {duration_s} s: {samples:.3e} samples, more than the limit of {MAX_STEPS:e}",
            shorten(sample_period_s.to_string())
        );
    }
    let bytes = samples * bytes_per_sample as f64;
    if bytes > MAX_SAMPLE_BYTES {
        bail!(
            "{period_flag} = {} over {duration_s} s: {samples:.3e} samples, about {:.1} GB in memory, more than the limit of {:.1} GB",
            shorten(sample_period_s.to_string()),
            bytes / 1e9,
            MAX_SAMPLE_BYTES / 1e9
        );
    }
    Ok(())
}

/// Shortest `--duration`, s.
pub const MIN_DURATION_S: f64 = 1e-3;

/// Refuses a sample period longer than the run: only t = 0 would be sampled.
pub fn check_sample_period(period_s: f64, duration_s: f64) -> Result<()> {
    if period_s > duration_s {
        bail!(
            "--sample-period = {}: must be at most the run's duration ({} s), else only t = 0 is sampled",
            shorten(period_s.to_string()),
            crate::output::num(duration_s),
        );
    }
    Ok(())
}

pub fn names<'a>(it: impl Iterator<Item = &'a str>) -> String {
    it.collect::<Vec<_>>().join(", ")
}

pub fn check_positive(flag: &str, v: f64) -> Result<()> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        bail!(
            "{flag} = {}: must be a finite number greater than 0",
            shorten(v.to_string())
        )
    }
}

pub fn load(sel: &Selection) -> Result<Loaded> {
    let (mut config, preset_name) = CarSelection {
        preset: sel.preset.clone(),
        vehicle: sel.vehicle.clone(),
    }
    .load()?;
    if let Some(path) = &sel.shift_map {
        config.shift = read_shift_map(path, config.gearbox.gear_count())?;
    }
    if let Some(w) = atsim::control::shift::map_misfit(&config) {
        eprintln!("warning: {preset_name}: {w}");
    }
    if sel.model == ModelArg::QuasiStatic && sel.cycle.is_none() {
        bail!(
            "--model quasi-static: needs --cycle (the quasi-static model runs drive cycles only)"
        );
    }
    let quasi = match sel.model {
        ModelArg::QuasiStatic => {
            Some(QuasiCar::new(&config).map_err(|e| anyhow!("preset '{preset_name}': {e}"))?)
        }
        ModelArg::Dynamic => None,
    };
    let model = Model::new(config).map_err(|e| anyhow!("preset '{preset_name}': {e}"))?;
    let cycle = match &sel.cycle {
        Some(spec) => Some(read_cycle(spec)?),
        None => None,
    };
    let (maneuver_name, mut scenario) = match (&sel.maneuver, &sel.scenario) {
        (_, Some(path)) => {
            let s = read_scenario(path)?;
            // The run refuses it too, but without the file: say which file and car.
            let gears = model.config().gearbox.gear_count();
            if let Err(e) = s.check_gears(gears) {
                bail!(
                    "{}: {} = {}: the gearbox of '{preset_name}' has gears 1..={gears}",
                    path.display(),
                    e.field,
                    e.value
                );
            }
            (path.display().to_string(), s)
        }
        (name, None) => {
            let name = name.as_deref().unwrap_or("passing");
            let s = scenario::maneuver(name).ok_or_else(|| {
                anyhow!(
                    "unknown maneuver '{}'; valid maneuvers: {}",
                    shorten(name.to_string()),
                    names(MANEUVERS.iter().map(|m| m.name))
                )
            })?;
            (name.to_string(), s)
        }
    };
    if let Some(d) = sel.duration {
        check_positive("--duration", d)?;
        if d < MIN_DURATION_S {
            bail!(
                "--duration = {}: must be at least {MIN_DURATION_S} s (a run of at least one controller tick)",
                shorten(d.to_string())
            );
        }
        if d > scenario::MAX_DURATION_S {
            bail!(
                "--duration = {}: must be at most {} s (24 h)",
                shorten(d.to_string()),
                scenario::MAX_DURATION_S
            );
        }
        scenario.duration_s = d;
        if let Some(c) = &cycle {
            let end = c.stats().duration_s;
            if d > end {
                // A figure labelled with the cycle's name that is not the cycle's: udds
                // --duration 2000 gave 10.36 L/100 km against the cycle's 8.57, without a word.
                crate::note!(
                    "note: --duration = {} s runs {} s past the end of {} ({} s): the trace's last speed ({:.1} km/h) holds that long, and the run's figures (fuel per distance, trace metrics) include it",
                    crate::output::num(d),
                    crate::output::num(((d - end) * 1e6).round() / 1e6),
                    c.name,
                    crate::output::num(end),
                    c.speed_mps.last().copied().unwrap_or(0.0) * 3.6
                );
            }
        }
    }
    let maneuver_name = match (&sel.cycle, &cycle) {
        (Some(spec), Some(c)) if atsim::scenario::cycle::builtin(spec).is_some() => c.name.clone(),
        (Some(spec), _) => spec.clone(),
        (None, _) => maneuver_name,
    };
    Ok(Loaded {
        preset_name,
        maneuver_name,
        model,
        scenario,
        cycle,
        duration: sel.duration,
        quasi,
    })
}

pub fn read_scenario(path: &Path) -> Result<Scenario> {
    let text = read_input(path, "scenario file")?;
    Ok(Scenario::from_toml_str(&text, &path.display().to_string())?)
}

/// The preset `name`, or an error listing the valid names.
pub fn preset_by_name(name: &str) -> Result<atsim::VehicleConfig> {
    preset::by_name(name).ok_or_else(|| {
        anyhow!(
            "unknown preset '{}'; valid presets: {}",
            shorten(name.to_string()),
            names(preset::PRESETS.iter().map(|p| p.name))
        )
    })
}

/// Reads and validates a vehicle file; one with `base = "NAME"` extends a preset or another
/// file (relative to it, when NAME ends in `.toml`), up to 8 levels.
/// A file that names itself, directly or through others, is refused as such.
pub fn read_vehicle(path: &Path) -> Result<atsim::VehicleConfig> {
    let text = read_input(path, "vehicle file")?;
    let name = path.display().to_string();
    Ok(atsim::config::resolve_vehicle(
        &text,
        &name,
        Some(path),
        &mut Files,
    )?)
}

/// The files a vehicle file's bases name, read as every input is ([`read_input`]).
struct Files;

impl atsim::config::BaseFiles for Files {
    fn identity(&self, path: &Path) -> PathBuf {
        fs::canonicalize(path).unwrap_or_else(|_| path.to_path_buf())
    }

    fn read(&mut self, path: &Path) -> std::result::Result<String, String> {
        read_input(path, "vehicle file").map_err(|e| format!("{e:#}"))
    }
}

/// A shift-map file: only a `[shift]` table with the keys of a vehicle file's `[shift]`.
#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct ShiftFile {
    shift: ShiftParams,
}

/// Reads a shift-map file and validates it for a gearbox with `gears` gears; errors name the
/// file and the key.
/// A folder (as `atsim shiftmap --out DIR` writes) means its `shift_map.toml`.
pub fn read_shift_map(path: &Path, gears: usize) -> Result<ShiftParams> {
    let in_folder = path.join("shift_map.toml");
    let path = if path.is_dir() {
        in_folder.as_path()
    } else {
        path
    };
    let name = path.display().to_string();
    let text = read_input(path, "shift map file")?;
    parse_shift_map(&text, &name, gears)
}

/// Parses and validates the text of a shift-map file called `name`.
pub fn parse_shift_map(text: &str, name: &str, gears: usize) -> Result<ShiftParams> {
    let f: ShiftFile =
        toml::from_str(text).map_err(|e| atsim::error::syntax_error(name, text, &e))?;
    f.shift
        .validate(gears)
        .map_err(|error| atsim::error::invalid_in(name, text, error.within("shift")))?;
    Ok(f.shift)
}
