//! A whole car: every component's parameters and the solver settings, in one serialisable,
//! validated structure. Presets are values of it; vehicle files (TOML) deserialise into it.

use serde::{Deserialize, Serialize};

use crate::control::driver::DriverParams;
use crate::control::lockup::LockupParams;
use crate::control::shift::ShiftParams;
use crate::error::{syntax_error, FileError, ParamError};
use crate::powertrain::driveline::Driveline;
use crate::powertrain::engine::EngineParams;
use crate::powertrain::gearbox::{GearboxInertia, GearboxParams};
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

impl VehicleConfig {
    /// Parses and validates a vehicle file's text.
    pub fn from_toml_str(text: &str, source_name: &str) -> Result<Self, FileError> {
        let c: VehicleConfig =
            toml::from_str(text).map_err(|e| syntax_error(source_name, text, &e))?;
        c.validate().map_err(|error| FileError::Invalid {
            source_name: source_name.to_string(),
            error,
        })?;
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
