//! A whole vehicle from the specs that are public for a car (EPA's Test Car List has them all):
//! test mass, coast-down road load, displacement, rated power, gear count, axle and N/V ratio.
//! Everything else is filled by the generic rules below, the same for every car.
//!
//! ```text
//! mass            m = ETW (the dynamometer's inertia setting; 1 lb = 0.45359237 kg)
//! road load       F = A + B v + C v^2 (EPA lbf, mph) -> f0 = 4.448 A, f1 = 4.448 B / 0.44704, f2 = 4.448 C / 0.44704^2
//!                 refused unless F(v) > 0 for 0 < v <= 200 km/h (B < 0 is legal)
//! engine          engine_map: BMEP/FuMEP against n / n_rated from the four EPA engines, scaled to V_d and P_rated
//!                 n_rated = given, else 6000 rpm (NA) / 5500 rpm (turbo); turbo = given, else P_rated / V_d > 67 kW/L (90 hp/L)
//!                 T_wot(n) = min(k shape(n / n_rated) V_d / (4 pi), T_rated), k such that max T_wot w = P_rated
//!                 T(u, n) = T_ct(n) + (u/100)^1.3 (T_wot(n) - T_ct(n)),   idle 700 rpm, limiter from 1.08 n_rated
//!                 T_ct(n) = -FMEP(n) V_d / (4 pi), FMEP = 0.97 + 0.15 N + 0.05 N^2 bar (Barnes-Moss, N in 1000 rpm)
//!                 J_e = 0.08 + 0.04 V_d[L] kg m^2 (engine, flexplate, converter pump)
//! ratios          given (3..10 gears), else the set of the gear count (RATIO_SETS, 5..10 gears), scaled so that top gear matches N/V
//!                 when the tyre radius from N/V would fall outside 0.28..0.42 m
//! tyre            r_w = 60 i_top i_axle / (2 pi N/V) * 0.44704   (N/V in rpm per mph in top gear)
//! converter       4L60E K(SR), TR(SR) with K scaled to a stall speed of 2400 rpm at peak torque: K = 2400 / sqrt(T_max) at SR 0
//! lock-up         from 2nd (7+ gears; else 3rd) at a road speed per gear, v_g = n_g i_top / (NV_ref i_g) (mph), the speed
//!                 at which a car of the reference N/V (LOCKUP_REFERENCE_NV_RATIO) turns its turbine at n_g: n_g falls
//!                 linearly from LOCKUP_ENGAGE_RPM in the lowest lock-up gear to LOCKUP_ENGAGE_TOP_RPM in top gear;
//!                 released at 0.8 of that, above 80 % throttle and when braking; a car with less power reserve
//!                 R = P_rated / (F(50 mph) 50 mph) than R_ref = LOCKUP_REFERENCE_RESERVE (the file's median) locks up
//!                 later in town: v_g' = max(v_g, min(s v_g, v_top)), s = max(1, R_ref / R)^LOCKUP_RESERVE_EXPONENT
//!                 (exponent 1: the locked engine's power grows in proportion to its speed), never above the top
//!                 gear's generic v_top (above it the demand is the cruise's road load, not the reserve's)
//! shift map       design::shiftmap economy, never below SHIFT_MIN_RPM max(1, n_rated / 6000 rpm) after an upshift (the same
//!                 point of the torque curve for an engine rated high up; never above 85 % of the limit);
//!                 overspeed protection in control::shift
//! losses          LOSSES: accessories, transmission pump, spin, gear mesh (the same with 4WD/AWD: the drag behind the
//!                 gearbox is in the coast-down road load)
//! cold start      THERMAL (powertrain::thermal): 25 C at the start, the same heat capacity for every car
//! fuel            map x TECHNOLOGY_FACTOR (2022 engines against the 2013-2015 source maps) x TURBO_FUEL_FACTOR if
//!                 turbocharged (lower compression ratio) x the engine's duty 1 + LOAD_FUEL_COEFFICIENT
//!                 max(0, (F(50 mph) / V_d) / LOAD_REFERENCE_N_PER_L - 1) (an engine small for its car's road
//!                 load burns more than the generic map); while running at least the idle fuel
//!                 m_idle = IDLE_FUEL_GPS_PER_L V_d[L] (idle work = friction + pumping ~ FMEP V_d n_idle);
//!                 Tier 2 certification gasoline: 0.743 kg/L, 42.9 MJ/kg, 3.15 kg CO2/kg; overrun cut-off
//!                 above 1000 rpm
//! ```
//!
//! The constants marked fitted were fitted on the even rows (cars 0, 2, 4, ... in file order) of
//! EPA's 2022 Test Car List (`data/vehicles/`, see `docs/validation.md` for the error on the odd,
//! held-out rows), never per car.
//!
//! ```text
//! ```

pub mod engine_map;

use serde::{Deserialize, Serialize};

use crate::config::VehicleConfig;
use crate::control::lockup::LockupParams;
use crate::control::shift::ShiftParams;
use crate::design::shiftmap::{design_shift_map, DesignOptions, Strategy, NEVER_UPSHIFT_MPS};
use crate::error::{positive, ParamError};
use crate::powertrain::driveline::Driveline;
use crate::powertrain::engine::{EngineParams, FuelParams, IdleControl, RevLimiter};
use crate::powertrain::gearbox::{GearboxInertia, GearboxParams};
use crate::powertrain::losses::LossParams;
use crate::powertrain::thermal::ThermalParams;
use crate::powertrain::torque_converter::{OverrunRule, TorqueConverterParams};
use crate::preset;
use crate::solver::SolverConfig;
use crate::table::{Extrapolation, Table2d};
use crate::units::{MPS_PER_MPH, N_PER_LBF};
use crate::vehicle::{RoadLoad, Standstill, VehicleParams};

/// kg per lb.
pub const KG_PER_LB: f64 = 0.453_592_37;
/// W per hp (mechanical horsepower, 550 ft lbf/s).
pub const W_PER_HP: f64 = 745.699_872;

/// Typical ratio sets by gear count, with where each comes from.
pub const RATIO_SETS: &[(usize, &str, &[f64])] = &[
    (
        5,
        "Mercedes-Benz 722.6 (5G-Tronic)",
        &[3.93, 2.41, 1.49, 1.00, 0.83],
    ),
    (
        6,
        "GM 6T40 / 6T45 (Hydra-Matic)",
        &[4.584, 2.964, 1.912, 1.446, 1.000, 0.746],
    ),
    (
        7,
        "Mercedes-Benz 722.9 (7G-Tronic)",
        &[4.377, 2.859, 1.921, 1.368, 1.000, 0.820, 0.728],
    ),
    (
        8,
        "ZF 8HP (8HP45/8HP70)",
        &[4.696, 3.130, 2.104, 1.667, 1.285, 1.000, 0.839, 0.667],
    ),
    (
        9,
        "ZF 9HP (9HP48)",
        &[4.70, 2.84, 1.91, 1.38, 1.00, 0.81, 0.70, 0.58, 0.48],
    ),
    (
        10,
        "Ford/GM 10R80 / 10L80",
        &[
            4.696, 2.985, 2.146, 1.769, 1.520, 1.275, 1.000, 0.854, 0.689, 0.636,
        ],
    ),
];

/// Generic parasitic losses, the same for every car (accessories and the pump's speed term
/// fitted jointly with the other constants on the training file's even rows; the pump loss of a
/// fixed-displacement pump grows with its speed, the 4L60E map's shape).
pub const LOSSES: LossParams = LossParams {
    accessory_power_w: 630.0,
    pump_torque_nm: 1.5,
    pump_torque_per_krpm_nm: 1.5,
    spin_torque_nm: 0.5,
    spin_torque_per_krpm_nm: 0.25,
    gear_efficiency: 0.975,
};

/// Generic cold-start model (the same heat capacity for every car: the training file's bag 1 /
/// bag 3 ratio is the same for small turbocharged and large engines).
pub const THERMAL: ThermalParams = ThermalParams {
    initial_temp_c: 25.0,
    warm_temp_c: 90.0,
    reference_temp_c: 25.0,
    heat_capacity_j_per_k: 80_000.0,
    heat_fraction: 0.3,
    friction_factor: 0.3,
    enrichment: 0.35,
};

/// Turbine speed at which the lock-up clutch applies in the lowest lock-up gear, rpm, of a car
/// with the reference N/V ([`LOCKUP_REFERENCE_NV_RATIO`]; released at 0.8 of it; fitted jointly).
pub const LOCKUP_ENGAGE_RPM: f64 = 1900.0;

/// The rated speed of a naturally aspirated engine whose spec gives none, rpm (module docs).
pub const RATED_RPM_NA: f64 = 6000.0;

/// The rated speed of a turbocharged engine whose spec gives none, rpm (module docs).
pub const RATED_RPM_TURBO: f64 = 5500.0;

/// Road load as coast-down coefficients, EPA units or SI.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields, tag = "units")]
pub enum RoadLoadSpec {
    /// `F = A + B v + C v^2` in lbf with v in mph (EPA's target coefficients).
    Epa {
        /// A, lbf.
        a_lbf: f64,
        /// B, lbf/mph.
        b_lbf_per_mph: f64,
        /// C, lbf/mph^2.
        c_lbf_per_mph2: f64,
    },
    /// `F = f0 + f1 v + f2 v^2` in N with v in m/s.
    Si {
        /// f0, N.
        f0_n: f64,
        /// f1, N/(m/s).
        f1_n_per_mps: f64,
        /// f2, N/(m/s)^2.
        f2_n_per_mps2: f64,
    },
}

/// Driven wheels.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Drive {
    /// Front-wheel drive.
    Front,
    /// Rear-wheel drive.
    Rear,
    /// Four-wheel or all-wheel drive.
    All,
}

/// What is public for a car (see the module docs for how the rest is filled).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CarSpec {
    /// Short name.
    pub name: String,
    /// One line.
    #[serde(default)]
    pub description: String,
    /// Equivalent test weight, lb (or `test_mass_kg`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub test_weight_lb: Option<f64>,
    /// Test mass, kg (or `test_weight_lb`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub test_mass_kg: Option<f64>,
    /// Coast-down road load.
    pub road_load: RoadLoadSpec,
    /// Displacement, L.
    pub displacement_l: f64,
    /// Cylinders (documentation only; the maps scale with displacement).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cylinders: Option<u32>,
    /// Rated power, hp (or `rated_power_kw`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rated_power_hp: Option<f64>,
    /// Rated power, kW (or `rated_power_hp`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rated_power_kw: Option<f64>,
    /// Speed of rated power, rpm.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rated_speed_rpm: Option<f64>,
    /// Rated (peak) torque, N m.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rated_torque_nm: Option<f64>,
    /// Turbocharged (default: judged from the specific power).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub turbo: Option<bool>,
    /// Forward gears.
    pub gears: usize,
    /// Gear ratios (default: the typical set of the gear count).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ratios: Option<Vec<f64>>,
    /// Axle (final drive) ratio.
    pub axle_ratio: f64,
    /// Engine rpm per mph in top gear.
    pub nv_ratio: f64,
    /// Driven wheels.
    #[serde(default = "default_drive")]
    pub drive: Drive,
    /// Converter lock-up clutch.
    #[serde(default = "default_true")]
    pub lockup: bool,
}

fn default_drive() -> Drive {
    Drive::Front
}
fn default_true() -> bool {
    true
}

/// A vehicle built from a spec and the notes that say where each derived value comes from.
#[derive(Debug, Clone)]
pub struct Built {
    /// The vehicle.
    pub config: VehicleConfig,
    /// `(key path, comment)` for [`VehicleConfig::to_toml`].
    pub notes: Vec<(String, String)>,
}

impl Built {
    /// The notes as the borrowed pairs [`VehicleConfig::to_toml`] takes.
    pub fn note_refs(&self) -> Vec<(&str, &str)> {
        self.notes
            .iter()
            .map(|(a, b)| (a.as_str(), b.as_str()))
            .collect()
    }
}

fn range(field: &str, v: f64, lo: f64, hi: f64, what: &str) -> Result<(), ParamError> {
    if v.is_finite() && v >= lo && v <= hi {
        Ok(())
    } else {
        Err(ParamError::new(
            field,
            v,
            format!(
                "must be a finite number within {lo}..{hi}{}{what}",
                if what.is_empty() { "" } else { " " }
            ),
        ))
    }
}

impl CarSpec {
    /// The test mass, kg.
    pub fn mass_kg(&self) -> Result<f64, ParamError> {
        match (self.test_weight_lb, self.test_mass_kg) {
            (Some(lb), None) => {
                range("test_weight_lb", lb, 500.0, 15000.0, "lb")?;
                Ok(lb * KG_PER_LB)
            }
            (None, Some(kg)) => {
                range("test_mass_kg", kg, 250.0, 7000.0, "kg")?;
                Ok(kg)
            }
            (Some(_), Some(_)) => Err(ParamError::new(
                "test_mass_kg",
                "given with test_weight_lb",
                "give one of test_weight_lb and test_mass_kg",
            )),
            (None, None) => Err(ParamError::new(
                "test_weight_lb",
                "missing",
                "give test_weight_lb or test_mass_kg",
            )),
        }
    }

    /// Rated power, W.
    pub fn rated_power_w(&self) -> Result<f64, ParamError> {
        let w = match (self.rated_power_hp, self.rated_power_kw) {
            (Some(hp), None) => {
                range("rated_power_hp", hp, 20.0, 1500.0, "hp")?;
                hp * W_PER_HP
            }
            (None, Some(kw)) => {
                range("rated_power_kw", kw, 15.0, 1100.0, "kW")?;
                kw * 1e3
            }
            (Some(_), Some(_)) => {
                return Err(ParamError::new(
                    "rated_power_kw",
                    "given with rated_power_hp",
                    "give one of rated_power_hp and rated_power_kw",
                ))
            }
            (None, None) => {
                return Err(ParamError::new(
                    "rated_power_hp",
                    "missing",
                    "give rated_power_hp or rated_power_kw",
                ))
            }
        };
        Ok(w)
    }

    /// Road load in SI `(f0, f1, f2)`; refused unless positive over 0 < v <= 200 km/h.
    pub fn road_load_si(&self) -> Result<(f64, f64, f64), ParamError> {
        // The keys and values as the file gives them, for the errors: a coefficient in EPA's
        // units is named with its own key and value, not with the SI one derived from it.
        let (f0, f1, f2, given) = match self.road_load {
            RoadLoadSpec::Epa {
                a_lbf,
                b_lbf_per_mph,
                c_lbf_per_mph2,
            } => (
                a_lbf * N_PER_LBF,
                b_lbf_per_mph * N_PER_LBF / MPS_PER_MPH,
                c_lbf_per_mph2 * N_PER_LBF / (MPS_PER_MPH * MPS_PER_MPH),
                [
                    ("a_lbf", a_lbf),
                    ("b_lbf_per_mph", b_lbf_per_mph),
                    ("c_lbf_per_mph2", c_lbf_per_mph2),
                ],
            ),
            RoadLoadSpec::Si {
                f0_n,
                f1_n_per_mps,
                f2_n_per_mps2,
            } => (
                f0_n,
                f1_n_per_mps,
                f2_n_per_mps2,
                [
                    ("f0_n", f0_n),
                    ("f1_n_per_mps", f1_n_per_mps),
                    ("f2_n_per_mps2", f2_n_per_mps2),
                ],
            ),
        };
        for (k, v) in given {
            if !v.is_finite() {
                return Err(ParamError::new(
                    format!("road_load.{k}"),
                    v,
                    "must be a finite number",
                ));
            }
        }
        crate::vehicle::check_coastdown(f0, f1, f2).map_err(|e| {
            let i = ["f0_n", "f1_n_per_mps", "f2_n_per_mps2"]
                .iter()
                .position(|k| *k == e.field);
            match i {
                // EPA's coefficients are checked in SI: say the converted value the rule saw.
                Some(i) if given[i].0 != e.field => ParamError::new(
                    format!("road_load.{}", given[i].0),
                    given[i].1,
                    format!("as {} = {}: {}", e.field, e.value, e.rule),
                ),
                Some(i) => ParamError::new(
                    format!("road_load.{}", given[i].0),
                    given[i].1,
                    e.rule.clone(),
                ),
                None => e.within("road_load"),
            }
        })?;
        // A vehicle file may have no road load (a car in a vacuum, for tests); a real car's
        // EPA target coefficients never all vanish.
        if f0 == 0.0 && f1 == 0.0 && f2 == 0.0 {
            return Err(ParamError::new(
                format!("road_load.{}", given[0].0),
                given[0].1,
                "with the other coefficients 0 the road load vanishes at every speed; it must be positive over 0..200 km/h (a car's A is 20..50 lbf, C 0.015..0.03 lbf/mph^2)",
            ));
        }
        Ok((f0, f1, f2))
    }
}

/// Reads a spec file's text.
pub fn from_toml_str(text: &str, source_name: &str) -> Result<CarSpec, crate::error::FileError> {
    toml::from_str(text).map_err(|e| crate::error::syntax_error(source_name, text, &e))
}

/// Checks every field of `spec` against its rule (what [`build`] refuses), without building.
pub fn build_check(spec: &CarSpec) -> Result<(), ParamError> {
    spec.mass_kg()?;
    spec.road_load_si()?;
    range("displacement_l", spec.displacement_l, 0.5, 10.0, "L")?;
    if let Some(c) = spec.cylinders {
        if !(1..=16).contains(&c) {
            return Err(ParamError::new("cylinders", c, "must lie within 1..16"));
        }
    }
    let p_rated = spec.rated_power_w()?;
    let vd_l = spec.displacement_l;
    let specific_kw_per_l = p_rated / 1e3 / vd_l;
    if specific_kw_per_l > 200.0 {
        return Err(ParamError::new(
            "rated_power_hp",
            format!("{:.0} kW from {vd_l} L", p_rated / 1e3),
            "gives more than 200 kW per litre: not a road-car engine",
        ));
    }
    if let Some(n) = spec.rated_speed_rpm {
        range("rated_speed_rpm", n, 3000.0, 9000.0, "rpm")?;
    }
    if let Some(t) = spec.rated_torque_nm {
        range("rated_torque_nm", t, 30.0, 2000.0, "N m")?;
    }
    if spec.ratios.is_some() {
        if !(3..=10).contains(&spec.gears) {
            return Err(ParamError::new(
                "gears",
                spec.gears,
                "must lie within 3..10 with ratios given (the generic lock-up schedule starts in 3rd gear)",
            ));
        }
    } else if !(5..=10).contains(&spec.gears) {
        return Err(ParamError::new(
            "gears",
            spec.gears,
            "must lie within 5..10 without ratios (atsim has a typical ratio set for 5 to 10 gears); give ratios = [...] for another count",
        ));
    }
    // The axle ratio only sets the tyre radius with the N/V (held within 0.28..0.42 m, the
    // ratios scaled to keep N/V): a transaxle's listed ratio may be low (1.56 in the file).
    range("axle_ratio", spec.axle_ratio, 1.0, 7.0, "")?;
    range("nv_ratio", spec.nv_ratio, 10.0, 80.0, "rpm per mph")?;
    Ok(())
}

/// The generic rules' fitted constants (the same for every car; [`Rules::default`] is what
/// `atsim vehicle from-spec` and `atsim fleet` use).
#[derive(Debug, Clone, PartialEq)]
pub struct Rules {
    /// Parasitic losses (the same for every drive).
    pub losses: LossParams,
    /// Cold-start model (the same heat capacity for every car).
    pub thermal: ThermalParams,
    /// Turbine speed at which the lock-up clutch applies in the lowest lock-up gear, rpm, of a
    /// car with the reference N/V (the schedule is in road speed; released at 0.8 of it).
    pub lockup_engage_rpm: f64,
    /// Lowest turbine speed after an economy upshift, rpm.
    pub shift_min_rpm: f64,
    /// `f_tech`: fuel of a 2020s engine against the 2013-2015 source maps at the same point.
    pub technology_factor: f64,
    /// Turbine speed at which the lock-up clutch applies in the top gear, rpm, of a car with the
    /// reference N/V (the lowest gear with lock-up applies at `lockup_engage_rpm`, the gears
    /// between in proportion).
    pub lockup_engage_top_rpm: f64,
    /// `tau_soak`: time constant of the engine's cooling while it is off, s.
    pub soak_time_constant_s: f64,
    /// Idle fuel per litre of displacement, g/s/L: the lowest fuel rate of a running engine is
    /// this times the displacement.
    pub idle_fuel_gps_per_l: f64,
    /// `f_turbo`: fuel of a turbocharged engine against a naturally aspirated one at the same
    /// normalised point (lower compression ratio).
    pub turbo_fuel_factor: f64,
    /// `e_R`: exponent of the rise of the lock-up speeds for a car with less power reserve than
    /// the reference, `v_g' = max(v_g, min(s v_g, v_top))`, `s = max(1, R_ref / R)^e_R`, with
    /// `R = P_rated / (F(v_R) v_R)` at `v_R` = 50 mph, `R_ref` = [`LOCKUP_REFERENCE_RESERVE`] and
    /// `v_top` the generic top-gear lock-up speed: 1 from the locked engine's power growing in
    /// proportion to its speed (0 turns the rule off).
    pub lockup_reserve_exponent: f64,
    /// `a_L`: rise of the fuel map of an engine small for its car's road load, fuel times
    /// `1 + a_L max(0, L / L_ref - 1)` with the road-load force per litre `L = F(50 mph) / V_d` and
    /// `L_ref` = [`LOAD_REFERENCE_N_PER_L`] (0 turns the rule off; see [`LOAD_FUEL_COEFFICIENT`]).
    pub load_fuel_coefficient: f64,
}

impl Default for Rules {
    fn default() -> Self {
        Rules {
            losses: LOSSES,
            thermal: THERMAL,
            lockup_engage_rpm: LOCKUP_ENGAGE_RPM,
            shift_min_rpm: SHIFT_MIN_RPM,
            technology_factor: TECHNOLOGY_FACTOR,
            lockup_engage_top_rpm: LOCKUP_ENGAGE_TOP_RPM,
            soak_time_constant_s: SOAK_TIME_CONSTANT_S,
            idle_fuel_gps_per_l: IDLE_FUEL_GPS_PER_L,
            turbo_fuel_factor: TURBO_FUEL_FACTOR,
            lockup_reserve_exponent: LOCKUP_RESERVE_EXPONENT,
            load_fuel_coefficient: LOAD_FUEL_COEFFICIENT,
        }
    }
}

/// Builds the vehicle of `spec` by the module's rules.
pub fn build(spec: &CarSpec) -> Result<Built, ParamError> {
    build_with(spec, &Rules::default())
}

/// Builds the vehicle of `spec` with the constants `rules`.
pub fn build_with(spec: &CarSpec, rules: &Rules) -> Result<Built, ParamError> {
    build_check(spec)?;
    let mut notes: Vec<(String, String)> = Vec::new();
    let mut note = |k: &str, v: String| notes.push((k.to_string(), v));
    let mass = spec.mass_kg()?;
    let (f0, f1, f2) = spec.road_load_si()?;
    let p_rated = spec.rated_power_w()?;
    let vd_l = spec.displacement_l;
    let vd = vd_l * 1e-3;
    let specific_kw_per_l = p_rated / 1e3 / vd_l;
    let turbo = spec.turbo.unwrap_or(specific_kw_per_l > 67.0);
    // Power reserve: rated power over the road-load power at 50 mph (lock-up rule, module docs).
    let v_reserve = LOCKUP_RESERVE_SPEED_MPH * MPS_PER_MPH;
    let f_50 = f0 + f1 * v_reserve + f2 * v_reserve * v_reserve;
    let reserve = p_rated / (f_50 * v_reserve);
    // The engine's duty: the road-load force per litre against the file's median (module docs).
    let load_per_l = f_50 / vd_l;
    let load_factor =
        1.0 + rules.load_fuel_coefficient * (load_per_l / LOAD_REFERENCE_N_PER_L - 1.0).max(0.0);
    let lock_scale = (LOCKUP_REFERENCE_RESERVE / reserve)
        .max(1.0)
        .powf(rules.lockup_reserve_exponent);
    let n_rated = match spec.rated_speed_rpm {
        Some(n) => n,
        None if turbo => RATED_RPM_TURBO,
        None => RATED_RPM_NA,
    };

    // (the checks of every field are in build_check)
    // --- engine ---
    let n_idle = 700.0;
    let n_limit = 1.08 * n_rated;
    let n_max = n_limit + 300.0;
    let speeds: Vec<f64> = {
        let mut v = vec![500.0];
        let mut n = 750.0;
        while n < n_max {
            v.push(n);
            n += 250.0;
        }
        v.push(n_max);
        v
    };
    let nm_per_bar = 1e5 * vd / (4.0 * std::f64::consts::PI);
    let shape_nm: Vec<f64> = speeds
        .iter()
        .map(|&n| engine_map::full_load_shape(n / n_rated, turbo) * nm_per_bar)
        .collect();
    // Scale k so that the peak power of min(k shape, T_rated) is the rated power.
    let power = |k: f64| -> f64 {
        speeds
            .iter()
            .zip(&shape_nm)
            .filter(|(&n, _)| n <= n_limit)
            .map(|(&n, &s)| {
                let t = (k * s).min(spec.rated_torque_nm.unwrap_or(f64::INFINITY));
                t * n * std::f64::consts::PI / 30.0
            })
            .fold(0.0, f64::max)
    };
    let (mut lo, mut hi) = (0.1, 100.0);
    for _ in 0..80 {
        let mid = 0.5 * (lo + hi);
        if power(mid) < p_rated {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    let k = 0.5 * (lo + hi);
    if power(k) < 0.99 * p_rated {
        return Err(ParamError::new(
            "rated_torque_nm",
            spec.rated_torque_nm.unwrap_or(0.0),
            format!(
                "is too low for the rated power {:.0} kW below {n_limit:.0} rpm",
                p_rated / 1e3
            ),
        ));
    }
    let wot: Vec<f64> = shape_nm
        .iter()
        .map(|&s| (k * s).min(spec.rated_torque_nm.unwrap_or(f64::INFINITY)))
        .collect();
    let t_max = wot.iter().copied().fold(0.0, f64::max);
    let closed: Vec<f64> = speeds.iter().map(|&n| -fmep_bar(n) * nm_per_bar).collect();
    let throttle: Vec<f64> = (0..=10).map(|i| 10.0 * i as f64).collect();
    let torque_rows: Vec<Vec<f64>> = throttle
        .iter()
        .map(|&u| {
            let x = (u / 100.0_f64).powf(1.3);
            closed
                .iter()
                .zip(&wot)
                .map(|(&c, &w)| c + x * (w - c))
                .collect()
        })
        .collect();
    let torque_map = Table2d::new(
        throttle.clone(),
        speeds.clone(),
        torque_rows,
        Extrapolation::Clamp,
    )
    .map_err(|e| ParamError::new("engine.torque_map_nm", "generated", e.to_string()))?;
    let torque_cols: Vec<f64> = (0..=16).map(|i| t_max * 1.05 * i as f64 / 16.0).collect();
    let lhv = engine_map::LHV_MJ_PER_KG;
    let fuel_factor =
        rules.technology_factor * load_factor * if turbo { rules.turbo_fuel_factor } else { 1.0 };
    let fuel_rows: Vec<Vec<f64>> = speeds
        .iter()
        .map(|&n| {
            torque_cols
                .iter()
                .map(|&t| {
                    let fumep = engine_map::generic_fumep_bar(n / n_rated, t / nm_per_bar);
                    (fuel_factor * fumep * 1e5 * n * vd / 120.0 / (lhv * 1e6) * 1e3).max(0.0)
                })
                .collect()
        })
        .collect();
    let idle_rate = rules.idle_fuel_gps_per_l * vd_l;
    let fuel_map = Table2d::new(speeds.clone(), torque_cols, fuel_rows, Extrapolation::Clamp)
        .map_err(|e| ParamError::new("engine.fuel.rate_map_gps", "generated", e.to_string()))?;
    let rated = format!(
        "{vd_l} L{}, {:.0} kW ({:.0} hp) at {n_rated:.0} rpm{}",
        if turbo { " turbo" } else { "" },
        p_rated / 1e3,
        p_rated / W_PER_HP,
        if spec.rated_speed_rpm.is_none() {
            " (rated speed: the generic rule)"
        } else {
            ""
        }
    );
    note(
        "engine",
        format!("built by atsim::spec from {rated}; peak torque {t_max:.0} N m (generated)"),
    );
    note(
        "engine.inertia_kgm2",
        "0.08 + 0.04 x displacement in L (engine, flexplate and converter pump; generic rule)"
            .into(),
    );
    note("engine.torque_map_nm", format!(
        "T(u, n) = T_ct(n) + (u/100)^1.3 (T_wot(n) - T_ct(n)). T_wot: the {} full-load shape of the EPA ALPHA engines (BMEP against n / n_rated)\nscaled by {:.3} bar per unit to the rated power{}; T_ct = -FMEP V_d / (4 pi), FMEP = 0.97 + 0.15 N + 0.05 N^2 bar (Barnes-Moss, N in 1000 rpm)",
        if turbo { "turbocharged (2.7 L EcoBoost)" } else { "naturally aspirated (Mazda 2.0, GM 2.5, GM 4.3)" },
        k / 1e5 * 1e5,
        if spec.rated_torque_nm.is_some() { ", capped at the rated torque" } else { "" }
    ));
    note(
        "engine.speed_min_rpm",
        "integrator limits: 500 rpm and the limiter's full cut + 300 rpm".into(),
    );
    note(
        "engine.idle",
        "idle 700 rpm, proportional control 1.0 %/rpm (generic)".into(),
    );
    note(
        "engine.rev_limiter",
        format!(
            "fuel cut from 1.08 n_rated - 150 = {:.0} rpm, full at {n_limit:.0} rpm",
            n_limit - 150.0
        ),
    );
    note("engine.fuel", "EPA Tier 2 certification gasoline: 0.743 kg/L, LHV 42.9 MJ/kg, 3.15 kg CO2/kg; overrun cut-off above 1000 rpm".into());
    note("engine.fuel.rate_map_gps", format!("m_f' = {:.4} FuMEP_gen(n / n_rated, BMEP) n V_d / (120 LHV): the mean of the four EPA ALPHA engines' fitted fuel MEP (atsim::spec::engine_map),\ntimes the technology factor of 2022 engines against the 2013-2015 maps ({}, fitted){} and the engine's duty (below)", fuel_factor, rules.technology_factor,
        if turbo { format!(" and the turbocharged engines' factor ({}, fitted: lower compression ratio)", rules.turbo_fuel_factor) } else { String::new() }));
    note("engine.fuel.rate_map_gps", format!(
        "the engine's duty: 1 + {} max(0, L / {LOAD_REFERENCE_N_PER_L} - 1) = {load_factor:.4} with the road-load force per litre L = F(50 mph) / V_d = {load_per_l:.0} N/L\n(an engine small for its car's load burns more than the generic map; coefficient fitted, reference the training file's median)",
        rules.load_fuel_coefficient));
    note("engine.fuel.idle_rate_gps", format!("{} g/s per litre x {vd_l} L (generic idle fuel, fitted: the work at idle is friction and pumping, FMEP V_d n_idle)", rules.idle_fuel_gps_per_l));
    let th = &rules.thermal;
    note("engine.thermal", format!(
        "cold start (atsim::powertrain::thermal): {} C at the start, warm at {} C; heat capacity {:.0} J/K, {:.0} % of the fuel heat warms the engine;\nextra friction {} x the closed-throttle torque and {:.0} % enrichment when fully cold (generic, fitted to the training file's bag 1 / bag 3)",
        th.initial_temp_c, th.warm_temp_c, th.heat_capacity_j_per_k, 100.0 * th.heat_fraction, th.friction_factor, 100.0 * th.enrichment
    ));
    let engine = EngineParams {
        inertia_kgm2: 0.08 + 0.04 * vd_l,
        torque_map_nm: torque_map,
        speed_min_rpm: 500.0,
        speed_max_rpm: n_max,
        initial_speed_rpm: n_idle,
        idle: Some(IdleControl {
            target_speed_rpm: n_idle,
            gain_pct_per_rpm: 1.0,
            max_throttle_pct: 60.0,
        }),
        rev_limiter: Some(RevLimiter {
            cut_speed_rpm: n_limit,
            band_rpm: 150.0,
        }),
        fuel: Some(FuelParams {
            rate_map_gps: fuel_map,
            idle_rate_gps: idle_rate,
            overrun_cutoff: true,
            cutoff_min_speed_rpm: 1000.0,
            density_kg_per_l: 0.743,
            lower_heating_value_mj_per_kg: lhv,
            co2_kg_per_kg: 3.15,
        }),
        thermal: Some(rules.thermal.clone()),
    };

    // --- gearbox and tyre ---
    let (mut ratios, source) = match &spec.ratios {
        Some(r) => {
            if r.len() != spec.gears {
                return Err(ParamError::new(
                    "ratios",
                    format!("{} ratios", r.len()),
                    format!("must give one ratio per gear ({})", spec.gears),
                ));
            }
            for (i, &x) in r.iter().enumerate() {
                positive(&format!("ratios[{i}]"), x)?;
            }
            crate::powertrain::gearbox::falling_ratios(r)?;
            (r.clone(), "given".to_string())
        }
        None => {
            let set = RATIO_SETS
                .iter()
                .find(|s| s.0 == spec.gears)
                .map(|s| (s.2.to_vec(), format!("typical {}-speed set: {}", s.0, s.1)));
            set.unwrap_or_else(|| unreachable!("gear count checked above"))
        }
    };
    let tyre = |top: f64| {
        60.0 * top * spec.axle_ratio / (2.0 * std::f64::consts::PI * spec.nv_ratio) * MPS_PER_MPH
    };
    let top = ratios[ratios.len() - 1];
    let r_nv = tyre(top);
    let r_w = r_nv.clamp(0.28, 0.42);
    let mut tyre_note = format!(
        "from N/V: r_w = 60 i_top i_axle / (2 pi N/V) x 0.44704 = 60 x {top} x {} / (2 pi x {}) x 0.44704 = {r_nv:.4} m",
        spec.axle_ratio, spec.nv_ratio
    );
    if r_w != r_nv {
        let scale = r_w / r_nv;
        for x in &mut ratios {
            *x *= scale;
        }
        tyre_note.push_str(&format!(
            "; outside 0.28..0.42 m, so r_w = {r_w} m and the ratios are scaled by {scale:.4} to keep N/V"
        ));
    }
    note(
        "gearbox.ratios",
        format!(
            "{source}{}",
            if r_w != r_nv {
                " (scaled to N/V, see vehicle.wheel_radius_m)"
            } else {
                ""
            }
        ),
    );
    note("gearbox.final_drive_ratio", "the axle ratio".into());
    note(
        "gearbox.inertia",
        "estimates (turbine and input 0.06, output shaft 0.02, final drive 0.08 kg m^2)".into(),
    );
    note("vehicle.wheel_radius_m", tyre_note);
    note(
        "vehicle.mass_kg",
        format!(
            "equivalent test weight {:.0} lb (the dynamometer's inertia setting)",
            mass / KG_PER_LB
        ),
    );
    note("vehicle.road_load", format!(
        "coast-down target coefficients{}: f0 {f0:.2} N, f1 {f1:.4} N/(m/s), f2 {f2:.5} N/(m/s)^2",
        if matches!(spec.road_load, RoadLoadSpec::Epa { .. }) { " (EPA A/B/C in lbf, lbf/mph, lbf/mph^2, converted)" } else { "" }
    ));
    note(
        "vehicle.wheel_inertia_kgm2",
        "0: the test weight is the dynamometer's total inertia".into(),
    );

    // --- converter ---
    let base = preset::compact();
    let k_scale = 2400.0 / t_max.sqrt() / base.converter.capacity_factor_rpm_per_sqrt_nm.y()[0];
    let converter = TorqueConverterParams {
        capacity_factor_rpm_per_sqrt_nm: base
            .converter
            .capacity_factor_rpm_per_sqrt_nm
            .map_values(|v| v * k_scale)
            .map_err(|e| ParamError::new("converter", "generated", e.to_string()))?,
        torque_ratio: base.converter.torque_ratio.clone(),
        overrun: match &base.converter.overrun {
            OverrunRule::CoastTable {
                speed_ratio,
                capacity_factor_rpm_per_sqrt_nm,
                torque_ratio,
            } => OverrunRule::CoastTable {
                speed_ratio: speed_ratio.clone(),
                capacity_factor_rpm_per_sqrt_nm: capacity_factor_rpm_per_sqrt_nm
                    .iter()
                    .map(|v| v * k_scale)
                    .collect(),
                torque_ratio: *torque_ratio,
            },
            other => other.clone(),
        },
    };
    note("converter", format!(
        "GM 4L60E curves (ADVISOR) with K scaled by {k_scale:.3}: stall at 2400 rpm with the peak torque {t_max:.0} N m (K0 = 2400 / sqrt(T_max))"
    ));

    let gears = ratios.len();
    let gearbox = GearboxParams {
        ratios: ratios.clone(),
        final_drive_ratio: spec.axle_ratio,
        inertia: GearboxInertia::Parts {
            input_side_kgm2: 0.06,
            output_shaft_kgm2: 0.02,
            final_drive_kgm2: 0.08,
        },
    };
    // Lock-up at a road speed per gear: the speed at which a car of the reference N/V turns
    // its turbine at the schedule's rpm in gear g (module docs).
    let top_ratio = ratios[gears - 1];
    let speed_per_turbine_rpm =
        |g: usize| top_ratio / (LOCKUP_REFERENCE_NV_RATIO * ratios[g]) * MPS_PER_MPH;
    let min_gear = if gears >= 7 { 2 } else { 3 };
    // Lock-up speed per gear: from lockup_engage_rpm in min_gear down to lockup_engage_top_rpm in the top gear.
    let lock_speed_gen = |g: usize| {
        let x = if gears > min_gear {
            (g + 1 - min_gear) as f64 / (gears - min_gear) as f64
        } else {
            1.0
        };
        (rules.lockup_engage_rpm + x * (rules.lockup_engage_top_rpm - rules.lockup_engage_rpm))
            * speed_per_turbine_rpm(g)
    };
    // A car short of power reserve locks up later, but never later than the generic schedule
    // locks the top gear (above it the demand is the cruise's road load; module docs).
    let v_cruise = lock_speed_gen(gears - 1);
    let lock_speed =
        |g: usize| lock_speed_gen(g).max((lock_scale * lock_speed_gen(g)).min(v_cruise));
    let lockup = spec.lockup.then(|| LockupParams {
        capacity_nm: 2.0 * t_max,
        min_gear,
        engage_speed_mps: (0..gears)
            .map(|g| {
                if g + 1 >= min_gear {
                    lock_speed(g)
                } else {
                    1e3
                }
            })
            .collect(),
        release_speed_mps: (0..gears)
            .map(|g| {
                if g + 1 >= min_gear {
                    0.8 * lock_speed(g)
                } else {
                    0.0
                }
            })
            .collect(),
        max_throttle_pct: 80.0,
        release_brake_nm: 1.0,
        engage_ramp_s: 0.5,
        release_ramp_s: 0.2,
        shift_delay_s: 0.5,
    });
    if spec.lockup {
        note("lockup", format!(
            "generic schedule, in road speed: applied from gear {min_gear} at the speed where a car of N/V {LOCKUP_REFERENCE_NV_RATIO} turns its turbine at {:.0} rpm ({:.0} rpm in the top gear, the gears between in proportion),\neach speed times max(1, R_ref / R)^{} = {lock_scale:.3} for the power reserve R = P_rated / (F(50 mph) 50 mph) = {reserve:.1} against R_ref = {LOCKUP_REFERENCE_RESERVE},\nbut never above the top gear's generic {:.1} mph (a weaker car locks up later in town): gear {min_gear} at {:.1} mph (generic {:.1});\nthis car's turbine (generic schedule): {:.0} .. {:.0} rpm; released below 0.8 of that, above 80 % throttle and when braking;\ncapacity 2 x peak torque; 0.5 s apply ramp, 0.2 s release, 0.5 s after a shift",
            rules.lockup_engage_rpm,
            rules.lockup_engage_top_rpm,
            rules.lockup_reserve_exponent,
            v_cruise / MPS_PER_MPH,
            lock_speed(min_gear - 1) / MPS_PER_MPH,
            lock_speed_gen(min_gear - 1) / MPS_PER_MPH,
            rules.lockup_engage_rpm * spec.nv_ratio / LOCKUP_REFERENCE_NV_RATIO,
            rules.lockup_engage_top_rpm * spec.nv_ratio / LOCKUP_REFERENCE_NV_RATIO,
        ));
    }
    // The drag of everything behind the gearbox (propshaft, transfer case, axles, wheel bearings)
    // turns in the coast-down and is in the target road load already: no extra loss for 4WD/AWD.
    let losses = rules.losses.clone();
    note("losses", format!(
        "generic parasitic losses (atsim::powertrain::losses): accessories {} W; pump {} + {} N m per 1000 rpm; spin {} + {} N m per 1000 rpm; gear mesh efficiency {}\n(the drag behind the gearbox, 4WD/AWD included, is in the coast-down road load)",
        losses.accessory_power_w, losses.pump_torque_nm, losses.pump_torque_per_krpm_nm, losses.spin_torque_nm, losses.spin_torque_per_krpm_nm,
        losses.gear_efficiency
    ));

    // A placeholder map (turbine-rpm lines) to design the real one from.
    let placeholder = ShiftParams {
        upshift_throttle_pct: vec![0.0, 100.0],
        upshift_speed_mps: vec![
            (0..gears)
                .map(|g| {
                    if g + 1 < gears {
                        2000.0 * speed_per_turbine_rpm(g)
                    } else {
                        NEVER_UPSHIFT_MPS
                    }
                })
                .collect(),
            (0..gears)
                .map(|g| {
                    if g + 1 < gears {
                        0.9 * n_limit * speed_per_turbine_rpm(g)
                    } else {
                        NEVER_UPSHIFT_MPS
                    }
                })
                .collect(),
        ],
        downshift_throttle_pct: vec![0.0, 100.0],
        downshift_speed_mps: vec![
            (0..gears)
                .map(|g| {
                    if g == 0 {
                        0.0
                    } else {
                        1200.0 * speed_per_turbine_rpm(g - 1)
                    }
                })
                .collect(),
            (0..gears)
                .map(|g| {
                    if g == 0 {
                        0.0
                    } else {
                        0.6 * n_limit * speed_per_turbine_rpm(g - 1)
                    }
                })
                .collect(),
        ],
        sample_period_s: 0.04,
        confirm_ticks: 2,
        initial_gear: 1,
        reversal_delay_s: 1.5,
    };
    let name = spec.name.clone();
    let mut config = VehicleConfig {
        name: name.clone(),
        description: if spec.description.is_empty() {
            format!("{name}: built from its public specs by atsim vehicle from-spec")
        } else {
            spec.description.clone()
        },
        engine,
        converter,
        gearbox,
        driveline: Driveline::Rigid,
        vehicle: VehicleParams {
            mass_kg: mass,
            wheel_radius_m: r_w,
            wheel_inertia_kgm2: 0.0,
            road_load: RoadLoad::Coastdown {
                f0_n: f0,
                f1_n_per_mps: f1,
                f2_n_per_mps2: f2,
            },
            standstill: Standstill::StickSlip {
                band_mps: 0.05,
                time_constant_s: 0.02,
            },
            gravity_mps2: crate::units::STANDARD_GRAVITY,
        },
        shift: placeholder.clone(),
        solver: SolverConfig::AdaptiveDormandPrince {
            rtol: 1e-5,
            atol: 1e-5,
            initial_step_s: 1e-3,
            max_step_s: 0.05,
            min_step_s: 1e-9,
        },
        driver: Default::default(),
        lockup,
        shift_clutches: None,
        losses: Some(losses),
        // The fuel tests' gentle accelerations stay far inside the tyres' grip.
        tyre: None,
    };
    note(
        "driveline",
        "rigid: the fuel economy does not depend on the driveline's torsional mode".into(),
    );
    note(
        "solver",
        "adaptive Dormand-Prince 5(4), rtol = atol = 1e-5".into(),
    );
    // The shift floor at the same point of the torque curve, whose shape is in n / n_rated: an
    // engine rated above the generic 6000 rpm has its torque higher up (module docs).
    let shift_floor = rules.shift_min_rpm * (n_rated / RATED_RPM_NA).max(1.0);
    let opts = DesignOptions {
        economy_min_engine_speed_rpm: shift_floor,
        ..DesignOptions::default()
    };
    match design_shift_map(&config, Strategy::Economy, &opts) {
        Ok(s) => {
            config.shift = ShiftParams {
                reversal_delay_s: placeholder.reversal_delay_s,
                ..s
            };
            note("shift", format!(
                "designed by atsim::design::shiftmap, strategy economy (never below {} rpm after an upshift, never above 85 % of the limit);\nthe TCU's overspeed protection (control::shift) upshifts at the limiter whatever the map says. Controller 0.04 s, TWAIT 2, 1.5 s before a shift is undone",
                shift_floor.round()
            ));
        }
        Err(_) => {
            note("shift", "turbine-rpm lines (the economy design was refused for this car): up at 2000 rpm (0 %) .. 90 % of the limit (100 %), down at 1200 .. 60 % of the limit".into());
        }
    }
    config.validate()?;
    Ok(Built { config, notes })
}

/// Motoring friction mean effective pressure, bar: Barnes-Moss for SI engines,
/// `FMEP = 0.97 + 0.15 N + 0.05 N^2`, N in 1000 rpm (Heywood, *Internal Combustion Engine
/// Fundamentals*, 1988, ch. 13), as the `compact` preset uses.
pub fn fmep_bar(n_rpm: f64) -> f64 {
    let k = n_rpm / 1000.0;
    0.97 + 0.15 * k + 0.05 * k * k
}

/// Turbine speed at which the lock-up clutch applies in the top gear, rpm, of a car with the
/// reference N/V (fitted jointly).
pub const LOCKUP_ENGAGE_TOP_RPM: f64 = 890.0;

/// N/V ratio (rpm per mph in top gear) of the reference car of the lock-up schedule: the median
/// of the training file (25.7; 18.7 .. 36.6). The schedule is in road speed, as a TCU's lock-up
/// tables are (vehicle speed against throttle, per gear): a car geared shorter than the reference
/// locks at the same road speed, at a higher turbine speed.
pub const LOCKUP_REFERENCE_NV_RATIO: f64 = 25.7;
/// Reference power reserve of the lock-up schedule, `R_ref`: the training file's median of
/// `R = P_rated / (F(v_R) v_R)` at `v_R` = [`LOCKUP_RESERVE_SPEED_MPH`] (19.1; 8.3 .. 32), the
/// rated power against the road-load power of a 50 mph cruise. Judged (the median, as
/// [`LOCKUP_REFERENCE_NV_RATIO`]), not fitted.
pub const LOCKUP_REFERENCE_RESERVE: f64 = 19.1;
/// Speed of the road-load power in the power reserve `R`, mph.
pub const LOCKUP_RESERVE_SPEED_MPH: f64 = 50.0;
/// Exponent `e_R` of the rise of the lock-up speeds for a car with less power reserve than the
/// reference: `v_g' = max(v_g, min(s v_g, v_top))`, `s = max(1, R_ref / R)^e_R`, `v_g` the
/// generic road-speed schedule and `v_top` its top-gear speed. A TCU locks the converter once
/// the engine, locked, has the reserve to carry the demand without lugging. In town the demand
/// is the trace's acceleration, a share of the rated power that grows as `1 / R`; on the
/// torque plateau the locked engine's power grows in proportion to its speed, so the same
/// reserve needs a speed higher in proportion: `e_R` = 1, derived, not fitted (on the even
/// rows, uncapped, 0.7 / 1.0 / 1.3 give city + highway MAE 8.90 / 8.87 / 8.87). Above the
/// generic top-gear lock-up speed the car cruises: the demand is the road load itself, and the
/// locked engine's reserve `P_avail(n) / (F v)` does not grow with the speed, so no lock-up is
/// raised above it (uncapped, the weakest pick-ups would not lock up in top below 76-80 mph and
/// lose 7 % on HWFET). A car with more reserve than the reference keeps the generic schedule:
/// its lowest lock-up speeds are set by driveline noise and vibration, not by the reserve
/// (measured: the rule on both sides takes the Ghibli S Q4 from 20.8 to 21.7 % and gains less;
/// `docs/validation.md`, section fleetA).
pub const LOCKUP_RESERVE_EXPONENT: f64 = 1.0;
/// Reference road-load force per litre of displacement, `L_ref`, N/L: the training file's median
/// of `L = F(50 mph) / V_d` (185 N/L = 41.5 lbf/L; 87 .. 393 N/L). Judged (the median, as
/// [`LOCKUP_REFERENCE_RESERVE`]), not fitted.
pub const LOAD_REFERENCE_N_PER_L: f64 = 185.0;
/// `a_L`: rise of the fuel map of an engine small for its car's road load: fuel times
/// `1 + a_L max(0, L / L_ref - 1)`, `L = F(50 mph) / V_d` the road-load force of a 50 mph cruise
/// per litre of displacement and `L_ref` = [`LOAD_REFERENCE_N_PER_L`]. `L` is how hard the engine
/// works for its car (at one engine speed the BMEP of every steady demand grows with it). An
/// engine that spends its life near its torque limit is calibrated for that duty (knock margin,
/// spark retard and component-protection enrichment at the loads it sees most, a lower
/// compression ratio), and it passes more of its work through the transients a steady map lacks;
/// the generic map, the same normalised map for every car, cannot know either. On the training
/// file the residual error followed `L` (r +0.27 city, +0.34 bag 2 after the lock-up by power
/// reserve, +0.31 within makers), not the operating BMEP of the model (partial r -0.27 at one
/// `L`), so the rule is on the car's engine sizing. One-sided: a large engine for its car is not
/// given a better map. Fitted on the even rows with `f_tech` held (0.03 / 0.04 / 0.05 / 0.06:
/// city + highway MAE 8.77 / 8.74 / 8.73 / 8.73; `docs/validation.md`, section fleetD).
pub const LOAD_FUEL_COEFFICIENT: f64 = 0.05;
/// Idle fuel per litre of displacement, g/s/L: the lowest fuel rate of a running engine is this
/// times `V_d`. At idle the engine's indicated work only overcomes its friction and pumping, so
/// the idle fuel is about `FMEP_idle V_d n_idle / (120 eta_i LHV)`, proportional to the
/// displacement (Heywood 1988, ch. 13; Patton, Nitschke and Heywood, SAE 890836). The four EPA
/// ALPHA source engines at their lowest tested speed and torque, scaled to 700 rpm: 0.035 ..
/// 0.070 g/s/L; Argonne's no-load idle of a 2.0 L compact 0.063 g/s/L (DOE VTO Fact #861).
/// Fitted on the training file's even rows (`docs/validation.md`).
pub const IDLE_FUEL_GPS_PER_L: f64 = 0.07;
/// Time constant of the engine's cooling while it is off, s (generic).
pub const SOAK_TIME_CONSTANT_S: f64 = 1200.0;

/// `f_tech`: fuel of a 2020s engine against the 2013-2015 EPA source maps (fitted).
pub const TECHNOLOGY_FACTOR: f64 = 0.922;

/// `f_turbo`: fuel of a turbocharged engine against the generic (mostly naturally aspirated)
/// map at the same normalised point: a turbocharged engine's compression ratio is lower
/// (typically 9.5-10.5 against 11-13), which costs part-load efficiency. Fitted jointly on the
/// training file's even rows (1.05, with the 33 hybrids then in the file), then raised to 1.06,
/// the round value at which no car of the training file is worse than 20 % (the worst, a
/// Maserati Ghibli S Q4, 20.8 -> 19.7 % city) once the hybrids were skipped: a constrained
/// choice, not the even rows' optimum (their city and highway MAE are 0.04 and 0.05 point better at 1.05; the held-out
/// rows' city MAE is the same at both, highway +0.04). `docs/validation.md`, section fleetI.
pub const TURBO_FUEL_FACTOR: f64 = 1.06;

/// Lowest turbine speed after an economy upshift, rpm (fitted jointly).
pub const SHIFT_MIN_RPM: f64 = 1220.0;

#[cfg(test)]
mod tests;
