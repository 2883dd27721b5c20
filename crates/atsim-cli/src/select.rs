//! Choosing what to simulate: a preset (or vehicle file) and a manoeuvre (or scenario file).

use std::path::{Path, PathBuf};

use anyhow::{anyhow, bail, Context, Result};
use atsim::control::shift::ShiftParams;
use atsim::scenario::cycle::Cycle;
use atsim::scenario::{Scenario, MANEUVERS};
use atsim::simulation::{simulate, simulate_cycle, Model, Recorder, RunOptions, RunResult};
use atsim::{preset, scenario};
use clap::Args;

#[derive(Args, Clone)]
pub struct Selection {
    /// Preset (see `atsim list`).
    #[arg(long, default_value = "seed")]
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
    #[arg(long, value_name = "S", allow_negative_numbers = true)]
    pub duration: Option<f64>,
    /// Shift map file (a TOML file with a `[shift]` table, as `atsim shiftmap` writes) that
    /// replaces the car's shift map.
    #[arg(long, value_name = "FILE")]
    pub shift_map: Option<PathBuf>,
}

/// The car alone: a preset or a vehicle file, optionally with another shift map.
#[derive(Args, Clone)]
pub struct CarSelection {
    /// Preset (see `atsim list`).
    #[arg(long, default_value = "seed")]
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
}

impl Loaded {
    /// Runs the selection.
    pub fn simulate<R: Recorder + ?Sized>(
        &self,
        opts: &RunOptions,
        rec: &mut R,
    ) -> Result<RunResult, atsim::simulation::SimError> {
        match &self.cycle {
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
            "unknown cycle '{spec}'; valid cycles: {} (or a CSV file time_s,speed_mps[,grade_pct])",
            names(atsim::scenario::cycle::BUILTIN.iter().map(|c| c.name))
        );
    }
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("cannot read cycle file '{spec}'"))?;
    Ok(Cycle::from_csv_str(&text, spec)?)
}

pub fn names<'a>(it: impl Iterator<Item = &'a str>) -> String {
    it.collect::<Vec<_>>().join(", ")
}

pub fn check_positive(flag: &str, v: f64) -> Result<()> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        bail!("{flag} = {v}: must be a finite number greater than 0")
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
    let model = Model::new(config).map_err(|e| anyhow!("preset '{preset_name}': {e}"))?;
    let cycle = match &sel.cycle {
        Some(spec) => Some(read_cycle(spec)?),
        None => None,
    };
    let (maneuver_name, mut scenario) = match (&sel.maneuver, &sel.scenario) {
        (_, Some(path)) => (path.display().to_string(), read_scenario(path)?),
        (name, None) => {
            let name = name.as_deref().unwrap_or("passing");
            let s = scenario::maneuver(name).ok_or_else(|| {
                anyhow!(
                    "unknown maneuver '{name}'; valid maneuvers: {}",
                    names(MANEUVERS.iter().map(|m| m.name))
                )
            })?;
            (name.to_string(), s)
        }
    };
    if let Some(d) = sel.duration {
        check_positive("--duration", d)?;
        scenario.duration_s = d;
    }
    let maneuver_name = match &sel.cycle {
        Some(spec) => spec.clone(),
        None => maneuver_name,
    };
    Ok(Loaded {
        preset_name,
        maneuver_name,
        model,
        scenario,
        cycle,
        duration: sel.duration,
    })
}

pub fn read_scenario(path: &Path) -> Result<Scenario> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("cannot read scenario file '{}'", path.display()))?;
    Ok(Scenario::from_toml_str(&text, &path.display().to_string())?)
}

/// The preset `name`, or an error listing the valid names.
pub fn preset_by_name(name: &str) -> Result<atsim::VehicleConfig> {
    preset::by_name(name).ok_or_else(|| {
        anyhow!(
            "unknown preset '{name}'; valid presets: {}",
            names(preset::PRESETS.iter().map(|p| p.name))
        )
    })
}

/// Reads and validates a vehicle file; one with `base = "NAME"` extends a preset or another
/// file (relative to it, when NAME ends in `.toml`), up to 8 levels.
pub fn read_vehicle(path: &Path) -> Result<atsim::VehicleConfig> {
    read_vehicle_depth(path, 0)
}

fn read_vehicle_depth(path: &Path, depth: usize) -> Result<atsim::VehicleConfig> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("cannot read vehicle file '{}'", path.display()))?;
    let name = path.display().to_string();
    match atsim::config::base_of(&text, &name)? {
        None => Ok(atsim::VehicleConfig::from_toml_str(&text, &name)?),
        Some(b) => {
            if depth >= 8 {
                bail!("{name}: base = \"{b}\": more than 8 levels of base files (a cycle?)");
            }
            let base = if b.ends_with(".toml") {
                let p = path.parent().unwrap_or(Path::new(".")).join(&b);
                read_vehicle_depth(&p, depth + 1).with_context(|| format!("{name}: base"))?
            } else {
                preset_by_name(&b).with_context(|| format!("{name}: base"))?
            };
            Ok(atsim::VehicleConfig::from_toml_str_with_base(
                &text, &name, &base,
            )?)
        }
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
pub fn read_shift_map(path: &Path, gears: usize) -> Result<ShiftParams> {
    let name = path.display().to_string();
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("cannot read shift map file '{name}'"))?;
    parse_shift_map(&text, &name, gears)
}

/// Parses and validates the text of a shift-map file called `name`.
pub fn parse_shift_map(text: &str, name: &str, gears: usize) -> Result<ShiftParams> {
    let f: ShiftFile =
        toml::from_str(text).map_err(|e| atsim::error::syntax_error(name, text, &e))?;
    f.shift
        .validate(gears)
        .map_err(|error| atsim::error::FileError::Invalid {
            source_name: name.to_string(),
            error: error.within("shift"),
        })?;
    Ok(f.shift)
}
