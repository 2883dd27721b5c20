//! A whole car: every component's parameters and the solver settings, in one serialisable,
//! validated structure. Presets are values of it; vehicle files (TOML) deserialise into it.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::control::driver::DriverParams;
use crate::control::lockup::LockupParams;
use crate::control::shift::ShiftParams;
use crate::error::{inner_key, key_path_at, key_position, syntax_error, FileError, ParamError};
use crate::powertrain::driveline::Driveline;
use crate::powertrain::engine::EngineParams;
use crate::powertrain::gearbox::{GearboxInertia, GearboxParams};
use crate::powertrain::losses::LossParams;
use crate::powertrain::shift_clutch::ShiftClutchParams;
use crate::powertrain::torque_converter::TorqueConverterParams;
use crate::powertrain::tyre::TyreParams;
use crate::solver::SolverConfig;
use crate::vehicle::VehicleParams;

/// The parameters of one car and how to simulate it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VehicleConfig {
    /// Short name (the preset's name).
    pub name: String,
    /// One line saying what it is.
    pub description: String,
    /// Engine.
    pub engine: EngineParams,
    /// Torque converter.
    pub converter: TorqueConverterParams,
    /// Gearbox and final drive.
    pub gearbox: GearboxParams,
    /// Driveline between gearbox output and wheels.
    pub driveline: Driveline,
    /// Body, wheels and road load.
    pub vehicle: VehicleParams,
    /// Shift map and controller.
    pub shift: ShiftParams,
    /// Integrator.
    pub solver: SolverConfig,
    /// The driver that follows drive cycles (default settings when absent).
    #[serde(default)]
    pub driver: DriverParams,
    /// Torque-converter lock-up clutch and its schedule (none: no lock-up).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lockup: Option<LockupParams>,
    /// Clutch-to-clutch shifts (none: a shift changes the ratio instantly).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shift_clutches: Option<ShiftClutchParams>,
    /// Parasitic losses: accessories, transmission pump, spin and gear mesh (none: lossless).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub losses: Option<LossParams>,
    /// Longitudinal tyre of the driven axle (none: no grip limit, wheels and body as one).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tyre: Option<TyreParams>,
}

impl VehicleConfig {
    /// Turbine-side inertia `J_in`, kg m^2: `J_2` of a gearbox given by parts, else the shift
    /// clutches' `turbine_inertia_kgm2` (0 without either).
    pub fn turbine_inertia_kgm2(&self) -> f64 {
        match (&self.gearbox.inertia, &self.shift_clutches) {
            (
                GearboxInertia::Parts {
                    input_side_kgm2, ..
                },
                _,
            ) => *input_side_kgm2,
            (_, Some(c)) => c.turbine_inertia_kgm2.unwrap_or(0.0),
            _ => 0.0,
        }
    }

    /// Output-side inertia `J_out = J_g - J_in r^2` in gear `g` (wheel side), kg m^2.
    pub fn output_inertia_kgm2(&self, g: usize) -> f64 {
        let r = self.gearbox.overall_ratio(g);
        self.gearbox.reflected_inertia(g) - self.turbine_inertia_kgm2() * r * r
    }

    /// Checks every rule of every component; the error's field is the full key path.
    pub fn validate(&self) -> Result<(), ParamError> {
        let n = self.name.chars().count();
        if self.name.trim().is_empty()
            || n > MAX_NAME_CHARS
            || self.name.chars().any(char::is_control)
        {
            return Err(ParamError::new(
                "name",
                format!("{:?}", self.name),
                format!("must be 1..{MAX_NAME_CHARS} characters of text (no line breaks): it names the car in every output"),
            ));
        }
        self.engine.validate().map_err(|e| e.within("engine"))?;
        self.converter
            .validate()
            .map_err(|e| e.within("converter"))?;
        self.gearbox.validate().map_err(|e| e.within("gearbox"))?;
        self.driveline
            .validate()
            .map_err(|e| e.within("driveline"))?;
        self.vehicle.validate().map_err(|e| e.within("vehicle"))?;
        if let Some(t) = &self.tyre {
            t.validate().map_err(|e| e.within("tyre"))?;
            if self.vehicle.wheel_inertia_kgm2 <= 0.0 {
                return Err(ParamError::new(
                    "vehicle.wheel_inertia_kgm2",
                    self.vehicle.wheel_inertia_kgm2,
                    "must be positive with a [tyre] table (the wheels turn apart from the body)",
                ));
            }
        }
        self.shift
            .validate(self.gearbox.gear_count())
            .map_err(|e| e.within("shift"))?;
        self.solver.validate().map_err(|e| e.within("solver"))?;
        self.driver.validate().map_err(|e| e.within("driver"))?;
        if let Some(l) = &self.losses {
            l.validate().map_err(|e| e.within("losses"))?;
        }
        if let Some(l) = &self.lockup {
            l.validate(self.gearbox.gear_count())
                .map_err(|e| e.within("lockup"))?;
        }
        if let Some(c) = &self.shift_clutches {
            c.validate().map_err(|e| e.within("shift_clutches"))?;
            let parts = matches!(self.gearbox.inertia, GearboxInertia::Parts { .. });
            match (parts, c.turbine_inertia_kgm2) {
                (true, Some(j)) => {
                    return Err(ParamError::new(
                        "shift_clutches.turbine_inertia_kgm2",
                        j,
                        "is given by gearbox.inertia.input_side_kgm2 when the gearbox inertia is kind = \"parts\"; remove it",
                    ))
                }
                (false, None) => {
                    return Err(ParamError::new(
                        "shift_clutches.turbine_inertia_kgm2",
                        "missing",
                        "is needed to split a lumped or per-gear gearbox inertia into turbine and output sides",
                    ))
                }
                _ => {}
            }
            let j_in = self.turbine_inertia_kgm2();
            if j_in <= 0.0 {
                return Err(ParamError::new(
                    "gearbox.inertia.input_side_kgm2",
                    j_in,
                    "must be > 0 with shift clutches (the turbine turns on its own during a shift)",
                ));
            }
            for g in 1..=self.gearbox.gear_count() {
                let j_out = self.output_inertia_kgm2(g);
                let needs_output = matches!(self.driveline, Driveline::Compliant { .. });
                if j_out < 0.0 || (needs_output && j_out <= 0.0) {
                    return Err(ParamError::new(
                        "shift_clutches.turbine_inertia_kgm2",
                        j_in,
                        format!("leaves the gearbox output side J_g - J_in r^2 = {j_out} kg m^2 in gear {g}; it must stay > 0"),
                    ));
                }
            }
        }
        if matches!(self.driveline, Driveline::Compliant { .. }) {
            for g in 1..=self.gearbox.gear_count() {
                if self.gearbox.reflected_inertia(g) <= 0.0 {
                    return Err(ParamError::new(
                        "gearbox.inertia",
                        self.gearbox.reflected_inertia(g),
                        format!("a compliant driveline needs a reflected inertia J_g > 0 in every gear (gear {g})"),
                    ));
                }
            }
        }
        Ok(())
    }
}

/// The base a vehicle file extends: `base = "NAME"` (a preset, or a file relative to the file
/// when the name ends in `.toml`), or `None`. The text must be TOML.
pub fn base_of(text: &str, source_name: &str) -> Result<Option<String>, FileError> {
    let t: toml::Table = toml::from_str(text).map_err(|e| syntax_error(source_name, text, &e))?;
    match t.get("base") {
        None => Ok(None),
        Some(toml::Value::String(b)) => Ok(Some(b.clone())),
        Some(v) => Err(FileError::Invalid {
            source_name: source_name.to_string(),
            position: crate::error::field_position(text, "base"),
            error: ParamError::new("base", v, "must be a preset name or a file name in quotes"),
        }),
    }
}

/// Most levels of base files one vehicle file may stack (`base = "other.toml"` in each).
pub const MAX_BASE_LEVELS: usize = 8;

/// What [`resolve_vehicle`] needs of the files around a vehicle file: the caller's I/O (the
/// library reads no file).
pub trait BaseFiles {
    /// The identity of the file at `path` (its canonical path; `path` itself when it has none),
    /// by which a file that names itself, directly or through others, is found.
    fn identity(&self, path: &Path) -> PathBuf;
    /// The text of the file at `path`, or the one-line reason it cannot be read.
    fn read(&mut self, path: &Path) -> Result<String, String>;
}

/// Why a vehicle file's chain of bases does not resolve.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BaseError {
    /// A file of the chain is malformed or breaks a rule.
    #[error(transparent)]
    File(#[from] FileError),
    /// The chain: a base that cannot be read, an unknown preset, a file that names itself, a
    /// cycle, too many levels (the message names the file and its `base`).
    #[error("{0}")]
    Chain(String),
}

/// A vehicle file's configuration with its bases resolved, as every front end reads it:
/// `base = "NAME"` extends the preset NAME, `base = "FILE.toml"` the file FILE.toml (relative
/// to the folder of the file that names it), which may have a base of its own, up to
/// [`MAX_BASE_LEVELS`] levels. `text` is the file's text and `name` its name in messages;
/// `path` where it was read from (`None` for text given directly: its bases are relative to
/// the working folder).
pub fn resolve_vehicle(
    text: &str,
    name: &str,
    path: Option<&Path>,
    files: &mut dyn BaseFiles,
) -> Result<VehicleConfig, BaseError> {
    // Text given directly counts as a level too; its identity (empty) is no file's.
    let id = path.map_or_else(PathBuf::new, |p| files.identity(p));
    let mut chain = vec![(name.to_string(), id)];
    let dir = path.map_or(Path::new("."), |p| p.parent().unwrap_or(Path::new(".")));
    resolve_in(text, name, dir, &mut chain, files)
}

fn resolve_in(
    text: &str,
    name: &str,
    dir: &Path,
    chain: &mut Vec<(String, PathBuf)>,
    files: &mut dyn BaseFiles,
) -> Result<VehicleConfig, BaseError> {
    let Some(b) = base_of(text, name)? else {
        return Ok(VehicleConfig::from_toml_str(text, name)?);
    };
    let here = |rule: String| BaseError::Chain(format!("{name}: base = \"{b}\": {rule}"));
    if chain.len() > MAX_BASE_LEVELS {
        return Err(here(format!(
            "more than {MAX_BASE_LEVELS} levels of base files"
        )));
    }
    let base = if b.ends_with(".toml") {
        let p = dir.join(&b);
        let id = files.identity(&p);
        if let Some(i) = chain.iter().position(|(_, c)| *c == id) {
            if i + 1 == chain.len() {
                return Err(here("names the file itself".into()));
            }
            let names: Vec<&str> = chain[i..].iter().map(|(n, _)| n.as_str()).collect();
            return Err(here(format!(
                "a cycle of base files: {} -> {b}",
                names.join(" -> ")
            )));
        }
        let within = |e: String| BaseError::Chain(format!("{name}: base: {e}"));
        let t = files.read(&p).map_err(within)?;
        let base_name = p.display().to_string();
        chain.push((base_name.clone(), id));
        let parent = p.parent().unwrap_or(Path::new("."));
        resolve_in(&t, &base_name, parent, chain, files).map_err(|e| within(e.to_string()))?
    } else {
        crate::preset::by_name(&b).ok_or_else(|| {
            let shown: String = b.chars().take(60).collect();
            let more = if b.chars().count() > 60 { "..." } else { "" };
            here(format!(
                "unknown preset '{shown}{more}'; valid presets: {}",
                crate::preset::PRESETS
                    .iter()
                    .map(|p| p.name)
                    .collect::<Vec<_>>()
                    .join(", ")
            ))
        })?
    };
    Ok(VehicleConfig::from_toml_str_with_base(text, name, &base)?)
}

/// The keys that name a table's variant: `kind` (road load, driveline, gearbox inertia,
/// standstill) and `method` (`[solver]`).
const VARIANT_KEYS: [&str; 2] = ["kind", "method"];

/// Overlays the tables of `top` on `base`: a key of `top` replaces the base's, a table merges
/// key by key, except a table whose variant (`kind` or `method`) differs from
/// the base's, which replaces it whole. `base` (the key) is dropped.
pub fn overlay(base: &mut toml::Table, top: toml::Table) {
    for (k, v) in top {
        if k == "base" {
            continue;
        }
        match (base.get_mut(&k), v) {
            (Some(toml::Value::Table(b)), toml::Value::Table(t))
                if VARIANT_KEYS
                    .iter()
                    .all(|key| t.get(*key).is_none() || b.get(*key) == t.get(*key)) =>
            {
                overlay(b, t)
            }
            (_, v) => {
                base.insert(k, v);
            }
        }
    }
}

/// The error of a file that extends a base, found in the merged document `merged` (written by
/// `toml::to_string`): the key path at the error, and its line and column in the file's own
/// `text` (line 1, column 1 when the file does not have the key).
fn merged_error(source_name: &str, text: &str, merged: &str, e: &toml::de::Error) -> FileError {
    let span = e.span();
    let message = crate::error::message_as_written(
        text,
        crate::error::readable_message(e.message(), span.clone().and_then(|s| merged.get(s))),
    );
    let path = span.and_then(|s| key_path_at(merged, s.start));
    // A table's own check names the key inside it (`engine.torque_map_nm.speed_rpm[1] = 500:
    // ...`, `... .values has 2 values: ...`): that key, without its index, is the place, and
    // the message needs no prefix.
    let inner = path.as_deref().and_then(|p| inner_key(&message, p));
    let (line, column) = inner
        .as_deref()
        .and_then(|k| key_position(text, k))
        .or_else(|| path.as_deref().and_then(|p| key_position(text, p)))
        .unwrap_or((1, 1));
    FileError::Syntax {
        source_name: source_name.to_string(),
        line,
        column,
        message: match (path, inner) {
            (Some(p), None) => format!("{p}: {message}"),
            _ => message,
        },
    }
}

/// Longest car name, characters.
pub const MAX_NAME_CHARS: usize = 200;

impl VehicleConfig {
    /// A vehicle file's text that extends `base` (its `base = ...` already resolved to the
    /// complete configuration `base`): parsed, overlaid (see [`overlay`]) and validated.
    pub fn from_toml_str_with_base(
        text: &str,
        source_name: &str,
        base: &VehicleConfig,
    ) -> Result<Self, FileError> {
        let top: toml::Table =
            toml::from_str(text).map_err(|e| syntax_error(source_name, text, &e))?;
        let mut merged = toml::Table::try_from(base).map_err(|e| FileError::Invalid {
            source_name: source_name.to_string(),
            position: None,
            error: ParamError::new("base", "unserialisable", e.to_string()),
        })?;
        overlay(&mut merged, top);
        let merged_text = toml::to_string(&merged).unwrap_or_default();
        let c: VehicleConfig = toml::from_str(&merged_text)
            .map_err(|e| merged_error(source_name, text, &merged_text, &e))?;
        c.validate()
            .map_err(|error| crate::error::invalid_in(source_name, text, error))?;
        Ok(c)
    }

    /// Parses and validates a vehicle file's text.
    pub fn from_toml_str(text: &str, source_name: &str) -> Result<Self, FileError> {
        let c: VehicleConfig =
            toml::from_str(text).map_err(|e| syntax_error(source_name, text, &e))?;
        c.validate()
            .map_err(|error| crate::error::invalid_in(source_name, text, error))?;
        Ok(c)
    }

    /// The configuration as TOML, every number exactly (it reads back bit for bit), matrices one
    /// row per line, with `notes` as comments: `("section.key", text)` goes above that key,
    /// `("section", text)` above that table's header, `("", text)` at the top.
    pub fn to_toml(&self, notes: &[(&str, &str)]) -> String {
        // Plain data always serialises.
        let compact = toml::to_string(self).unwrap_or_default();
        let note = |path: &str, out: &mut String| {
            for (p, text) in notes {
                if *p == path {
                    for l in text.lines() {
                        out.push_str("# ");
                        out.push_str(l);
                        out.push('\n');
                    }
                }
            }
        };
        let mut out = String::new();
        note("", &mut out);
        let mut section = String::new();
        for line in compact.lines() {
            if let Some(h) = line.strip_prefix('[').and_then(|l| l.strip_suffix(']')) {
                section = h.to_string();
                note(&section, &mut out);
                out.push_str(line);
                out.push('\n');
                continue;
            }
            if let Some((key, value)) = line.split_once(" = ") {
                let path = if section.is_empty() {
                    key.to_string()
                } else {
                    format!("{section}.{key}")
                };
                note(&path, &mut out);
                if value.starts_with("[[") && value.ends_with("]]") {
                    out.push_str(key);
                    out.push_str(" = [\n");
                    let inner = &value[1..value.len() - 1];
                    for row in inner.split("], ") {
                        let row = row.trim_end_matches(']');
                        out.push_str("    ");
                        out.push_str(row);
                        out.push_str("],\n");
                    }
                    out.push_str("]\n");
                    continue;
                }
            }
            out.push_str(line);
            out.push('\n');
        }
        out
    }
}

/// One step of a key path: a table key or an array index.
enum PathStep<'a> {
    Key(&'a str),
    Index(usize),
}

/// Splits `gearbox.ratios[1]` into `gearbox`, `ratios`, `[1]`; `None` when it is not a key path.
fn key_path(path: &str) -> Option<Vec<PathStep<'_>>> {
    let mut steps = Vec::new();
    for part in path.split('.') {
        let (key, mut rest) = part.split_at(part.find('[').unwrap_or(part.len()));
        let key_ok = !key.is_empty()
            && key
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-');
        if !key_ok {
            return None;
        }
        steps.push(PathStep::Key(key));
        while let Some(r) = rest.strip_prefix('[') {
            let (index, after) = r.split_once(']')?;
            steps.push(PathStep::Index(index.parse().ok()?));
            rest = after;
        }
        if !rest.is_empty() {
            return None;
        }
    }
    Some(steps)
}

/// Sets `path` in `doc` to `value`: every table and array on the way must exist; the last key
/// may be new (a field the car leaves out, or an unknown one the deserialiser refuses).
fn set_key_path(doc: &mut toml::Value, path: &str, value: toml::Value) -> Result<(), ParamError> {
    let bad = |rule: String| ParamError::new(path, &value, rule);
    let steps = key_path(path).ok_or_else(|| {
        bad(
            "is not a key path (keys joined by '.', array elements as [i], e.g. gearbox.ratios[1])"
                .into(),
        )
    })?;
    let mut at = doc;
    let mut walked = String::new();
    let last = steps.len() - 1;
    for (i, step) in steps.iter().enumerate() {
        match step {
            PathStep::Key(k) => {
                let toml::Value::Table(t) = at else {
                    return Err(bad(format!("`{walked}` is not a table")));
                };
                if i == last {
                    t.insert((*k).to_string(), value);
                    return Ok(());
                }
                if !t.contains_key(*k) {
                    let mut valid: Vec<&str> = t.keys().map(String::as_str).collect();
                    valid.sort_unstable();
                    let within = if walked.is_empty() {
                        "the vehicle file".to_string()
                    } else {
                        format!("`{walked}`")
                    };
                    return Err(bad(format!(
                        "unknown key `{k}` in {within}; expected one of `{}`",
                        valid.join("`, `")
                    )));
                }
                if !walked.is_empty() {
                    walked.push('.');
                }
                walked.push_str(k);
                at = t.get_mut(*k).expect("checked above");
            }
            PathStep::Index(n) => {
                let toml::Value::Array(a) = at else {
                    return Err(bad(format!("`{walked}` is not an array")));
                };
                let len = a.len();
                let Some(slot) = a.get_mut(*n) else {
                    return Err(bad(format!(
                        "index {n} is out of range: `{walked}` has {len} elements"
                    )));
                };
                walked.push_str(&format!("[{n}]"));
                if i == last {
                    *slot = value;
                    return Ok(());
                }
                at = slot;
            }
        }
    }
    Ok(())
}

impl VehicleConfig {
    /// This car with `overrides` applied: each `(key path, value)` sets one entry of the car's
    /// vehicle file (`vehicle.mass_kg`, `gearbox.ratios[1]`, `shift.upshift.matrix[0][2]`,
    /// `lockup = {...}` for a whole table), then the document is read and validated exactly as a
    /// file is, so every rule and message is the file's.
    ///
    /// # Errors
    ///
    /// A malformed key path, a table or array on the way that the file does not have, an index
    /// out of range, a value the key cannot hold (its field is the key path of the override that
    /// made the document unreadable), or any rule of [`VehicleConfig::validate`].
    pub fn with_overrides<K: AsRef<str>>(
        &self,
        overrides: &[(K, toml::Value)],
    ) -> Result<VehicleConfig, ParamError> {
        let base = toml::Value::try_from(self)
            .map_err(|e| ParamError::new("", "(vehicle)", e.to_string()))?;
        let mut doc = base.clone();
        for (path, value) in overrides {
            set_key_path(&mut doc, path.as_ref(), value.clone())?;
        }
        let read = |doc: toml::Value| -> Result<VehicleConfig, String> {
            doc.try_into()
                .map_err(|e: toml::de::Error| crate::error::readable_message(e.message(), None))
        };
        let config = match read(doc) {
            Ok(c) => c,
            Err(message) => {
                // Name the first override that makes the document unreadable.
                let mut doc = base;
                for (path, value) in overrides {
                    set_key_path(&mut doc, path.as_ref(), value.clone())?;
                    if let Err(m) = read(doc.clone()) {
                        return Err(ParamError::new(path.as_ref(), value, m));
                    }
                }
                return Err(ParamError::new("", "(overrides)", message));
            }
        };
        config.validate()?;
        Ok(config)
    }
}

#[cfg(test)]
mod override_tests {
    use super::*;
    use crate::preset;

    fn set(c: &VehicleConfig, path: &str, v: toml::Value) -> Result<VehicleConfig, ParamError> {
        c.with_overrides(&[(path, v)])
    }

    #[test]
    fn overrides_set_numbers_and_array_elements() {
        let base = preset::seed();
        let c = base
            .with_overrides(&[
                ("vehicle.mass_kg", toml::Value::Integer(1450)),
                ("gearbox.final_drive_ratio", toml::Value::Float(4.1)),
                ("gearbox.ratios[0]", toml::Value::Float(3.0)),
            ])
            .unwrap();
        assert_eq!(c.vehicle.mass_kg, 1450.0);
        assert_eq!(c.gearbox.final_drive_ratio, 4.1);
        assert_eq!(c.gearbox.ratios[0], 3.0);
        assert_eq!(c.gearbox.ratios[1..], base.gearbox.ratios[1..]);
        assert_eq!(base.with_overrides::<&str>(&[]).unwrap(), base);
    }

    #[test]
    fn override_errors_are_the_files() {
        let base = preset::seed();
        // The same rule and message as a vehicle file with that value.
        let e = set(&base, "gearbox.ratios[1]", toml::Value::Float(0.0)).unwrap_err();
        assert_eq!(
            e.to_string(),
            "gearbox.ratios[1] = 0: must be a finite number greater than 0"
        );
        let mut text = base.to_toml(&[]);
        let at = text.find("ratios = [").unwrap();
        let end = at + text[at..].find(']').unwrap() + 1;
        let ratios: Vec<String> = base
            .gearbox
            .ratios
            .iter()
            .enumerate()
            .map(|(i, r)| if i == 1 { "0".into() } else { r.to_string() })
            .collect();
        text.replace_range(at..end, &format!("ratios = [{}]", ratios.join(", ")));
        let file = VehicleConfig::from_toml_str(&text, "car.toml").unwrap_err();
        // With the line and column of the key in the file.
        let line = text[..at].lines().count() + 1;
        assert_eq!(file.to_string(), format!("car.toml:{line}:1: {e}"));

        let e = set(&base, "vehicle.mass_kg", toml::Value::Float(f64::NAN)).unwrap_err();
        assert_eq!(e.field, "vehicle.mass_kg");
        assert!(e.rule.contains("finite"), "{e}");
        let e = set(
            &base,
            "vehicle.mass_kg",
            toml::Value::String("heavy".into()),
        )
        .unwrap_err();
        assert_eq!(e.field, "vehicle.mass_kg");
        assert_eq!(e.value, "\"heavy\"");
        assert!(e.rule.contains("invalid type"), "{e}");
        let e = set(&base, "vehicle.mass", toml::Value::Float(1.0)).unwrap_err();
        assert_eq!(e.field, "vehicle.mass");
        assert!(e.rule.contains("unknown field `mass`"), "{e}");
        let e = set(&base, "vehicel.mass_kg", toml::Value::Float(1.0)).unwrap_err();
        assert!(e.rule.contains("unknown key `vehicel`"), "{e}");
        let e = set(&base, "gearbox.ratios[9]", toml::Value::Float(1.0)).unwrap_err();
        assert!(e.rule.contains("out of range"), "{e}");
        let e = set(&base, "gearbox..ratios", toml::Value::Float(1.0)).unwrap_err();
        assert!(e.rule.contains("not a key path"), "{e}");
        let e = set(&base, "vehicle.mass_kg[0]", toml::Value::Float(1.0)).unwrap_err();
        assert!(e.rule.contains("not an array"), "{e}");
    }
}

#[cfg(test)]
mod base_tests {
    use super::*;

    /// Files in memory, by path; the identity of `./x` and `y/../x` is `x`.
    struct Mem(Vec<(&'static str, &'static str)>);

    impl BaseFiles for Mem {
        fn identity(&self, path: &Path) -> PathBuf {
            let mut id = PathBuf::new();
            for c in path.components() {
                match c {
                    std::path::Component::CurDir => {}
                    std::path::Component::ParentDir => {
                        id.pop();
                    }
                    c => id.push(c),
                }
            }
            id
        }
        fn read(&mut self, path: &Path) -> Result<String, String> {
            let id = self.identity(path);
            self.0
                .iter()
                .find(|(p, _)| Path::new(p) == id)
                .map(|(_, t)| t.to_string())
                .ok_or_else(|| format!("cannot read vehicle file '{}'", path.display()))
        }
    }

    fn resolve(
        top: &'static str,
        files: Vec<(&'static str, &'static str)>,
    ) -> Result<VehicleConfig, BaseError> {
        let mut m = Mem(files);
        let text = m.read(Path::new(top)).unwrap();
        resolve_vehicle(&text, top, Some(Path::new(top)), &mut m)
    }

    #[test]
    fn a_chain_of_bases_resolves_relative_to_each_file_and_refuses_loops() {
        let c = resolve(
            "cars/light.toml",
            vec![
                (
                    "cars/light.toml",
                    "base = \"../car.toml\"\n[vehicle]\nmass_kg = 1100\n",
                ),
                (
                    "car.toml",
                    "base = \"compact\"\n[gearbox]\nfinal_drive_ratio = 4.1\n",
                ),
            ],
        )
        .unwrap();
        assert_eq!(
            (c.vehicle.mass_kg, c.gearbox.final_drive_ratio),
            (1100.0, 4.1)
        );
        assert_eq!(c.engine, crate::preset::compact().engine);
        // Text given directly: its bases are relative to the working folder.
        let mut m = Mem(vec![("car.toml", "base = \"compact\"\n")]);
        let t = resolve_vehicle("base = \"car.toml\"\n", "<text>", None, &mut m).unwrap();
        assert_eq!(t, crate::preset::compact());
        let e = |r: Result<VehicleConfig, BaseError>| r.unwrap_err().to_string();
        assert_eq!(
            e(resolve(
                "self.toml",
                vec![("self.toml", "base = \"self.toml\"\n")]
            )),
            "self.toml: base = \"self.toml\": names the file itself"
        );
        assert_eq!(
            e(resolve(
                "a.toml",
                vec![("a.toml", "base = \"b.toml\"\n"), ("b.toml", "base = \"./a.toml\"\n")]
            )),
            "a.toml: base: b.toml: base = \"./a.toml\": a cycle of base files: a.toml -> b.toml -> ./a.toml"
        );
        assert_eq!(
            e(resolve(
                "a.toml",
                vec![("a.toml", "base = \"gone.toml\"\n")]
            )),
            "a.toml: base: cannot read vehicle file 'gone.toml'"
        );
        assert!(e(resolve("a.toml", vec![("a.toml", "base = \"nope\"\n")]))
            .starts_with("a.toml: base = \"nope\": unknown preset 'nope'; valid presets: seed,"));
        // A key the base file gets wrong is named in that file.
        assert!(e(resolve(
            "a.toml",
            vec![
                ("a.toml", "base = \"b.toml\"\n"),
                ("b.toml", "base = \"compact\"\ncolour = 1\n")
            ]
        ))
        .starts_with("a.toml: base: b.toml:2:1"));
    }

    #[test]
    fn at_most_eight_levels_of_base_files() {
        let names = [
            "l0.toml", "l1.toml", "l2.toml", "l3.toml", "l4.toml", "l5.toml", "l6.toml", "l7.toml",
            "l8.toml",
        ];
        let texts = [
            "base = \"l1.toml\"\n",
            "base = \"l2.toml\"\n",
            "base = \"l3.toml\"\n",
            "base = \"l4.toml\"\n",
            "base = \"l5.toml\"\n",
            "base = \"l6.toml\"\n",
            "base = \"l7.toml\"\n",
            "base = \"l8.toml\"\n",
            "base = \"compact\"\n",
        ];
        let files: Vec<_> = names.iter().copied().zip(texts.iter().copied()).collect();
        // l1 .. l8: eight files with a base each, the last a preset.
        assert!(resolve("l1.toml", files.clone()).is_ok());
        let e = resolve("l0.toml", files).unwrap_err().to_string();
        assert!(e.ends_with("more than 8 levels of base files"), "{e}");
    }

    #[test]
    fn a_file_with_a_base_may_change_the_solver_method() {
        // '[solver] method = "fixed_dormand_prince"' over compact's adaptive solver merged key by
        // key: 'solver: unknown field `atol`, expected `step_s`'. (compact's solver is the
        // Rosenbrock method since branch roscompact; the rule is the same.)
        let text =
            "base = \"compact\"\n[solver]\nmethod = \"fixed_dormand_prince\"\nstep_s = 0.001\n";
        let c = VehicleConfig::from_toml_str_with_base(text, "c.toml", &crate::preset::compact())
            .unwrap();
        assert_eq!(
            c.solver,
            crate::solver::SolverConfig::FixedDormandPrince { step_s: 0.001 }
        );
        // The same method merges key by key.
        let text = "base = \"compact\"\n[solver]\nrtol = 1e-7\n";
        let c = VehicleConfig::from_toml_str_with_base(text, "c.toml", &crate::preset::compact())
            .unwrap();
        let crate::solver::SolverConfig::Rosenbrock {
            rtol,
            atol,
            max_step_s,
            ..
        } = c.solver
        else {
            panic!("{:?}", c.solver)
        };
        assert_eq!((rtol, atol, max_step_s), (1e-7, 5e-4, 1.0));
    }

    #[test]
    fn a_tables_own_error_in_a_file_with_a_base_is_named_once_at_its_key() {
        // It said 'c.toml:2:1: engine.torque_map_nm: engine.torque_map_nm.speed_rpm[1] = 500:
        // ...': the key path twice, at the table's header.
        let text = "base = \"compact\"\n[engine.torque_map_nm]\nthrottle_pct = [0.0, 100.0]\n\
                    speed_rpm = [500.0, 500.0]\ntorque_nm = [[1.0, 1.0], [2.0, 2.0]]\n";
        let e = VehicleConfig::from_toml_str_with_base(text, "c.toml", &crate::preset::compact())
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with("c.toml:4:1: engine.torque_map_nm.speed_rpm[1] = 500.0: breakpoints must be strictly increasing (the one before is 500.0)"),
            "{e}"
        );
    }

    #[test]
    fn a_file_extends_a_preset_with_only_the_changed_keys() {
        let base = crate::preset::compact();
        let text = "base = \"compact\"\nname = \"c410\"\n[gearbox]\nfinal_drive_ratio = 4.1\n[vehicle]\nmass_kg = 1400\n";
        assert_eq!(base_of(text, "c.toml").unwrap().as_deref(), Some("compact"));
        let c = VehicleConfig::from_toml_str_with_base(text, "c.toml", &base).unwrap();
        assert_eq!(c.gearbox.final_drive_ratio, 4.1);
        assert_eq!(c.vehicle.mass_kg, 1400.0);
        assert_eq!(c.name, "c410");
        let mut expect = base.clone();
        expect.gearbox.final_drive_ratio = 4.1;
        expect.vehicle.mass_kg = 1400.0;
        expect.name = "c410".into();
        assert_eq!(c, expect);
        // Another road-load kind replaces the table whole.
        let t2 = "base = \"compact\"\n[vehicle.road_load]\nkind = \"coastdown\"\nf0_n = 100\nf1_n_per_mps = 0\nf2_n_per_mps2 = 0.4\n";
        let c2 = VehicleConfig::from_toml_str_with_base(t2, "c.toml", &base).unwrap();
        assert!(matches!(
            c2.vehicle.road_load,
            crate::vehicle::RoadLoad::Coastdown { .. }
        ));
        // Errors still name the key path.
        let bad = "base = \"compact\"\n[gearbox]\nfinal_drive_ratio = -1\n";
        let e = VehicleConfig::from_toml_str_with_base(bad, "c.toml", &base).unwrap_err();
        assert!(e.to_string().contains("gearbox.final_drive_ratio"), "{e}");
        assert!(base_of("base = 3", "c.toml").is_err());
        // Unknown keys and values of the wrong type: the key path and its line in the file.
        for (text, want) in [
            (
                "base = \"compact\"\ncolour = \"red\"\n",
                "c.toml:2:1: colour: unknown field `colour`",
            ),
            (
                "base = \"compact\"\n\n[vehicle]\n  mass_kg = \"heavy\"\n",
                "c.toml:4:3: vehicle.mass_kg: invalid type: string \"heavy\", expected f64",
            ),
            (
                "base = \"compact\"\nshift.initial_gear = 1e300\n",
                "c.toml:2:1: shift.initial_gear: invalid type: floating point `1e300`, expected a whole number >= 0",
            ),
        ] {
            let e = VehicleConfig::from_toml_str_with_base(text, "c.toml", &base).unwrap_err();
            assert!(e.to_string().starts_with(want), "{e}");
        }
    }
}
