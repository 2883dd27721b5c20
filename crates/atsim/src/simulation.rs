//! The simulation loop: the plant's equations, the controller ticks, events and recording.
//!
//! States (`[f64; NX]`, SI):
//!
//! ```text
//! 0 w_e   engine + pump speed              5 W_e   engine work
//! 1 w_g   gearbox output (wheel side)      6 W_tc  converter loss
//! 2 w_v   wheel speed                      7 W_d   damping loss
//! 3 phi   driveline twist                  8 W_r   road-load work
//! 4 x     distance                         9 W_br  brake work
//!                                         10 W_lim limiter work
//!                                         11 m_f   fuel burnt, g
//!                                         12 W_cl  lock-up clutch loss
//! ```
//!
//! Equations (see the component modules for each term):
//!
//! ```text
//! J_e dw_e/dt = T_e - T_b                          (limited to the engine-speed range)
//! compliant:  J_g dw_g/dt = T_t i_S - T_x,   J_v dw_v/dt = T_x - T_f - (F_a + F_g) r_w
//!             T_x = k_d phi + c_d (w_g - w_v),  dphi/dt = w_g - w_v
//! rigid:      (J_g + J_v) dw_v/dt = T_t i_S - T_f - (F_a + F_g) r_w,  w_g = w_v,
//!             T_x = T_t i_S - J_g dw_v/dt
//! dx/dt = w_v r_w;   T_f: friction torque of rolling resistance and brake (vehicle module)
//! ```
//!
//! The loop: the shift controller ticks every `T_c` seconds (`t = k T_c`); the integrator lands
//! exactly on every tick, on every input jump (and, when adaptive, every input kink) and on the
//! end. A gear change takes effect at the tick that decides it. Output samples at
//! `t = k * sample_period` are taken from the step that contains them (the continuous
//! extension between steps); a sample on a tick is taken after the tick. Samples go to a
//! [`Recorder`]; the loop itself owns no I/O and allocates nothing per step.

use crate::analysis::EnergyAudit;
use crate::config::VehicleConfig;
use crate::control::driver::{Driver, DriverParams, DriverView};
use crate::control::lockup::{Lockup, LockupParams, Ramp};
use crate::control::shift::{ShiftController, ShiftParams};
use crate::error::ParamError;
use crate::powertrain::clutch::{slipping_torque, ClutchMode};
use crate::powertrain::driveline::Driveline;
use crate::powertrain::engine::Engine;
use crate::powertrain::torque_converter::{ConverterHints, TorqueConverter};
use crate::scenario::cycle::Cycle;
use crate::scenario::{Interpolation, Scenario, Signal};
use crate::solver::{OdeSystem, SolverConfig, SolverError, SolverStats, StepEnd, Stepper};
use crate::table::Hint2d;
use crate::units::{rad_s_to_rpm, rpm_to_rad_s};
use crate::vehicle::Vehicle;

/// Number of integrated states.
pub const NX: usize = 13;

/// State indices.
pub mod idx {
    /// Engine speed, rad/s.
    pub const W_E: usize = 0;
    /// Gearbox output speed (wheel side), rad/s.
    pub const W_G: usize = 1;
    /// Wheel speed, rad/s.
    pub const W_V: usize = 2;
    /// Driveline twist, rad.
    pub const PHI: usize = 3;
    /// Distance, m.
    pub const X: usize = 4;
    /// Engine work, J.
    pub const E_ENGINE: usize = 5;
    /// Converter loss, J.
    pub const E_CONVERTER: usize = 6;
    /// Damping loss, J.
    pub const E_DAMPING: usize = 7;
    /// Road-load work, J.
    pub const E_ROAD: usize = 8;
    /// Brake work, J.
    pub const E_BRAKE: usize = 9;
    /// Limiter work, J.
    pub const E_LIMITER: usize = 10;
    /// Fuel burnt, g.
    pub const FUEL: usize = 11;
    /// Lock-up clutch loss, J.
    pub const E_CLUTCH: usize = 12;
}

/// A validated car with its derived constants, shareable between threads.
#[derive(Debug, Clone)]
pub struct Model {
    config: VehicleConfig,
    engine: Engine,
    converter: TorqueConverter,
    vehicle: Vehicle,
    /// `i_S` per gear.
    overall_ratio: Vec<f64>,
    /// `J_g` per gear.
    gearbox_inertia: Vec<f64>,
    /// `(k_d, c_d)` when compliant.
    compliance: Option<(f64, f64)>,
    /// `1 / J_e`.
    inv_engine_inertia: f64,
    /// Lock-up clutch and schedule.
    lockup: Option<LockupParams>,
    /// `1 / J` of the wheel equation per gear (`J_v`, or `J_g + J_v` when rigid).
    inv_wheel_inertia: Vec<f64>,
    /// `1 / J_g` per gear (compliant; 0 when rigid).
    inv_gearbox_inertia: Vec<f64>,
}

impl Model {
    /// Validates the configuration and derives the constants.
    pub fn new(config: VehicleConfig) -> Result<Self, ParamError> {
        config.validate()?;
        let g = &config.gearbox;
        let n = g.gear_count();
        let compliance = match config.driveline {
            Driveline::Rigid => None,
            Driveline::Compliant {
                stiffness_nm_per_rad,
                damping_nms_per_rad,
            } => Some((stiffness_nm_per_rad, damping_nms_per_rad)),
        };
        let gearbox_inertia: Vec<f64> = (1..=n).map(|i| g.reflected_inertia(i)).collect();
        let j_v = config.vehicle.inertia();
        let inv_wheel_inertia = gearbox_inertia
            .iter()
            .map(|j_g| match compliance {
                Some(_) => 1.0 / j_v,
                None => 1.0 / (j_g + j_v),
            })
            .collect();
        let inv_gearbox_inertia = gearbox_inertia
            .iter()
            .map(|j_g| if compliance.is_some() { 1.0 / j_g } else { 0.0 })
            .collect();
        Ok(Model {
            lockup: config.lockup.clone(),
            inv_engine_inertia: 1.0 / config.engine.inertia_kgm2,
            inv_wheel_inertia,
            inv_gearbox_inertia,
            engine: Engine::new(config.engine.clone()).map_err(|e| e.within("engine"))?,
            converter: TorqueConverter::new(config.converter.clone())
                .map_err(|e| e.within("converter"))?,
            vehicle: Vehicle::new(config.vehicle.clone()).map_err(|e| e.within("vehicle"))?,
            overall_ratio: (1..=n).map(|i| g.overall_ratio(i)).collect(),
            gearbox_inertia,
            compliance,
            config,
        })
    }

    /// The configuration it was built from.
    pub fn config(&self) -> &VehicleConfig {
        &self.config
    }

    /// The driver's command at `t` in state `y` (drive-cycle runs).
    fn drive(
        &self,
        driver: &mut Driver,
        p: &DriverParams,
        speed: &Signal,
        t: f64,
        y: &[f64; NX],
        gear: usize,
    ) -> (f64, f64) {
        let r = self.vehicle.params.wheel_radius_m;
        let v = y[idx::W_V] * r;
        let mut h = 0;
        let target = speed.eval(t, false, &mut h);
        let ahead = speed.eval(t + p.look_ahead_s, false, &mut h);
        let i_s = self.overall_ratio[gear - 1];
        let w_e = y[idx::W_E];
        let w_g = if self.compliance.is_some() {
            y[idx::W_G]
        } else {
            y[idx::W_V]
        };
        let mut hints = ConverterHints::default();
        let tc = self.converter.torques(w_e, w_g * i_s, &mut hints);
        let tr = if tc.pump_nm.abs() > 1e-9 {
            tc.turbine_nm / tc.pump_nm
        } else {
            1.0
        };
        let mut eh = Hint2d::default();
        let coast = self.engine.torque(0.0, w_e, &mut eh) * tr * i_s;
        let rf = self.vehicle.road_forces(v, 0.0);
        let j_total = self.gearbox_inertia[gear - 1] + self.vehicle.inertia;
        let view = DriverView {
            speed_mps: v,
            target_mps: target,
            target_ahead_mps: ahead,
            effective_mass_kg: j_total / (r * r),
            road_force_n: rf.drag_n + rf.grade_n + rf.rolling_n * v.signum().max(0.0),
            wheel_radius_m: r,
            torque_gain: tr * i_s,
            coast_wheel_torque_nm: coast,
        };
        let map = &self.config.engine.torque_map_nm;
        let n_e = rad_s_to_rpm(w_e);
        let cmd = driver.tick(p, &view, |te| invert_throttle(map, n_e, te));
        (cmd.throttle_pct, cmd.brake_nm)
    }

    /// Kinetic plus spring energy of a state in gear `gear`, J.
    fn stored_energy(&self, y: &[f64; NX], gear: usize) -> (f64, f64) {
        let jg = self.gearbox_inertia[gear - 1];
        let ke = 0.5 * self.engine.inertia * y[idx::W_E] * y[idx::W_E]
            + 0.5 * jg * y[idx::W_G] * y[idx::W_G]
            + 0.5 * self.vehicle.inertia * y[idx::W_V] * y[idx::W_V];
        let se = match self.compliance {
            Some((k, _)) => 0.5 * k * y[idx::PHI] * y[idx::PHI],
            None => 0.0,
        };
        (ke, se)
    }
}

/// The throttle at which the engine map gives `torque` at `n_rpm` (the map rises with
/// throttle at every speed); 0 or 100 % when out of reach.
pub fn invert_throttle(map: &crate::table::Table2d, n_rpm: f64, torque: f64) -> f64 {
    let rows = map.rows();
    let mut h = Hint2d::default();
    let mut prev = (rows[0], map.eval_hint(rows[0], n_rpm, &mut h));
    if torque <= prev.1 {
        return rows[0].max(0.0);
    }
    for &u in &rows[1..] {
        let tq = map.eval_hint(u, n_rpm, &mut h);
        if torque <= tq {
            let f = if tq > prev.1 {
                (torque - prev.1) / (tq - prev.1)
            } else {
                1.0
            };
            return prev.0 + f * (u - prev.0);
        }
        prev = (u, tq);
    }
    rows[rows.len() - 1].min(100.0)
}

/// One output sample, SI plus the customary rpm and km/h.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Sample {
    /// Time, s.
    pub time_s: f64,
    /// Throttle, %.
    pub throttle_pct: f64,
    /// Brake torque demand at the wheels, N m.
    pub brake_nm: f64,
    /// Road grade, %.
    pub grade_pct: f64,
    /// Gear engaged (1-based).
    pub gear: usize,
    /// Engine speed, rpm.
    pub engine_speed_rpm: f64,
    /// Engine torque, N m.
    pub engine_torque_nm: f64,
    /// Pump (impeller) torque, N m.
    pub impeller_torque_nm: f64,
    /// Turbine speed, rpm.
    pub turbine_speed_rpm: f64,
    /// Turbine torque, N m.
    pub turbine_torque_nm: f64,
    /// Converter speed ratio.
    pub speed_ratio: f64,
    /// Torque delivered to the wheels by the driveline, N m.
    pub traction_torque_nm: f64,
    /// Vehicle speed, m/s.
    pub vehicle_speed_mps: f64,
    /// Vehicle speed, km/h.
    pub vehicle_speed_kmh: f64,
    /// Vehicle acceleration, m/s^2.
    pub acceleration_mps2: f64,
    /// Distance travelled, m.
    pub distance_m: f64,
    /// Driveline twist, rad.
    pub driveline_twist_rad: f64,
    /// Friction torque of rolling resistance and brake acting at the wheels, N m.
    pub friction_torque_nm: f64,
    /// Fuel rate, g/s.
    pub fuel_rate_gps: f64,
    /// Fuel burnt since the start, g.
    pub fuel_g: f64,
    /// Torque carried by the lock-up clutch, N m.
    pub lockup_torque_nm: f64,
    /// The lock-up clutch is stuck (converter bridged).
    pub lockup_locked: bool,
}

/// Reads one column of a sample.
pub type SampleGetter = fn(&Sample) -> f64;

/// The columns of a sample, in the order of `signals.csv`: name and getter.
pub const SAMPLE_COLUMNS: &[(&str, SampleGetter)] = &[
    ("time_s", |s| s.time_s),
    ("throttle_pct", |s| s.throttle_pct),
    ("brake_nm", |s| s.brake_nm),
    ("grade_pct", |s| s.grade_pct),
    ("gear", |s| s.gear as f64),
    ("engine_speed_rpm", |s| s.engine_speed_rpm),
    ("engine_torque_nm", |s| s.engine_torque_nm),
    ("impeller_torque_nm", |s| s.impeller_torque_nm),
    ("turbine_speed_rpm", |s| s.turbine_speed_rpm),
    ("turbine_torque_nm", |s| s.turbine_torque_nm),
    ("speed_ratio", |s| s.speed_ratio),
    ("traction_torque_nm", |s| s.traction_torque_nm),
    ("vehicle_speed_mps", |s| s.vehicle_speed_mps),
    ("vehicle_speed_kmh", |s| s.vehicle_speed_kmh),
    ("acceleration_mps2", |s| s.acceleration_mps2),
    ("distance_m", |s| s.distance_m),
    ("driveline_twist_rad", |s| s.driveline_twist_rad),
    ("friction_torque_nm", |s| s.friction_torque_nm),
    ("fuel_rate_gps", |s| s.fuel_rate_gps),
    ("fuel_g", |s| s.fuel_g),
    ("lockup_torque_nm", |s| s.lockup_torque_nm),
    ("lockup_locked", |s| f64::from(u8::from(s.lockup_locked))),
];

/// Number of [`SAMPLE_COLUMNS`].
pub const SAMPLE_COLUMN_COUNT: usize = SAMPLE_COLUMNS.len();

const _: () = assert!(SAMPLE_COLUMN_COUNT == SIGNAL_COLUMNS.len());

/// The names of [`SAMPLE_COLUMNS`].
pub const SIGNAL_COLUMNS: &[&str] = &[
    "time_s",
    "throttle_pct",
    "brake_nm",
    "grade_pct",
    "gear",
    "engine_speed_rpm",
    "engine_torque_nm",
    "impeller_torque_nm",
    "turbine_speed_rpm",
    "turbine_torque_nm",
    "speed_ratio",
    "traction_torque_nm",
    "vehicle_speed_mps",
    "vehicle_speed_kmh",
    "acceleration_mps2",
    "distance_m",
    "driveline_twist_rad",
    "friction_torque_nm",
    "fuel_rate_gps",
    "fuel_g",
    "lockup_torque_nm",
    "lockup_locked",
];

/// A gear change.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShiftEvent {
    /// Time, s.
    pub time_s: f64,
    /// Gear before.
    pub from_gear: usize,
    /// Gear after.
    pub to_gear: usize,
    /// Vehicle speed at the shift, m/s.
    pub vehicle_speed_mps: f64,
    /// Throttle at the shift, %.
    pub throttle_pct: f64,
}

/// Receives what a run produces.
pub trait Recorder {
    /// Called once before the first sample with the number of samples that will follow.
    fn begin(&mut self, _samples: usize) {}
    /// One output sample.
    fn sample(&mut self, s: &Sample);
    /// One gear change.
    fn shift(&mut self, _e: &ShiftEvent) {}
}

/// Discards everything (benchmarks).
#[derive(Debug, Default, Clone, Copy)]
pub struct NullRecorder;

impl Recorder for NullRecorder {
    fn sample(&mut self, _s: &Sample) {}
}

/// Keeps everything in memory, column by column, allocated once at the start.
#[derive(Debug, Default, Clone)]
pub struct MemoryRecorder {
    /// The samples.
    pub samples: Vec<Sample>,
    /// The gear changes.
    pub shifts: Vec<ShiftEvent>,
}

impl Recorder for MemoryRecorder {
    fn begin(&mut self, samples: usize) {
        self.samples.clear();
        self.samples.reserve_exact(samples);
        self.shifts.clear();
    }
    fn sample(&mut self, s: &Sample) {
        self.samples.push(*s);
    }
    fn shift(&mut self, e: &ShiftEvent) {
        self.shifts.push(*e);
    }
}

/// Options of one run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RunOptions {
    /// Output sample period, s.
    pub sample_period_s: f64,
    /// Overrides the scenario's duration, s.
    pub duration_s: Option<f64>,
}

impl Default for RunOptions {
    fn default() -> Self {
        RunOptions {
            sample_period_s: 0.01,
            duration_s: None,
        }
    }
}

/// What a run produced besides its samples.
#[derive(Debug, Clone, PartialEq)]
pub struct RunResult {
    /// Simulated time, s.
    pub duration_s: f64,
    /// Speed at the end, m/s.
    pub final_speed_mps: f64,
    /// Highest sampled speed, m/s.
    pub max_speed_mps: f64,
    /// Highest sampled engine speed, rpm.
    pub max_engine_speed_rpm: f64,
    /// Distance at the end, m.
    pub distance_m: f64,
    /// Number of gear changes.
    pub shift_count: usize,
    /// Gear at the end.
    pub final_gear: usize,
    /// Number of samples recorded.
    pub samples: usize,
    /// Integrator work.
    pub solver: SolverStats,
    /// The energy audit.
    pub energy: EnergyAudit,
    /// How well the driver followed the trace (drive-cycle runs).
    pub trace: Option<TraceMetrics>,
    /// Fuel used (cars with a fuel model).
    pub fuel: Option<FuelSummary>,
}

/// Fuel used over a run or part of it.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct FuelSummary {
    /// Fuel mass, g.
    pub fuel_g: f64,
    /// Fuel volume, L.
    pub fuel_l: f64,
    /// Distance, m.
    pub distance_m: f64,
    /// L/100 km.
    pub l_per_100km: f64,
    /// US miles per gallon.
    pub mpg_us: f64,
    /// g CO2 per km.
    pub co2_g_per_km: f64,
    /// Chemical energy of the fuel (lower heating value), J.
    pub fuel_energy_j: f64,
    /// Mean engine efficiency: engine work / fuel energy.
    pub engine_efficiency: f64,
    /// Per phase (WLTC phases, FTP-75 bags).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub phases: Vec<PhaseFuel>,
    /// FTP-75 only: the EPA bag-weighted result, `0.43 (b1+b2)/(d1+d2) + 0.57 (b3+b2)/(d3+d2)`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ftp75_weighted_l_per_100km: Option<f64>,
    /// The same in US mpg.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ftp75_weighted_mpg_us: Option<f64>,
}

/// Fuel over one named phase.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct PhaseFuel {
    /// Phase name.
    pub name: String,
    /// Fuel, g.
    pub fuel_g: f64,
    /// Distance, m.
    pub distance_m: f64,
    /// L/100 km.
    pub l_per_100km: f64,
}

/// L/100 km from litres and metres (NaN over no distance).
fn l_per_100km(litres: f64, metres: f64) -> f64 {
    if metres > 0.0 {
        litres / (metres / 1e5)
    } else {
        f64::NAN
    }
}

/// US mpg from L/100 km (235.214583 = 100 km/L in mpg).
fn mpg(l100: f64) -> f64 {
    235.214_583_333_333_34 / l100
}

impl FuelSummary {
    fn new(
        p: &crate::powertrain::engine::FuelParams,
        fuel_g: f64,
        distance_m: f64,
        work: f64,
    ) -> Self {
        let litres = fuel_g / 1000.0 / p.density_kg_per_l;
        let l100 = l_per_100km(litres, distance_m);
        let energy = fuel_g / 1000.0 * p.lower_heating_value_mj_per_kg * 1e6;
        FuelSummary {
            fuel_g,
            fuel_l: litres,
            distance_m,
            l_per_100km: l100,
            mpg_us: mpg(l100),
            co2_g_per_km: if distance_m > 0.0 {
                fuel_g * p.co2_kg_per_kg / (distance_m / 1000.0)
            } else {
                f64::NAN
            },
            fuel_energy_j: energy,
            engine_efficiency: if energy > 0.0 {
                work / energy
            } else {
                f64::NAN
            },
            phases: vec![],
            ftp75_weighted_l_per_100km: None,
            ftp75_weighted_mpg_us: None,
        }
    }
}

/// How well a drive-cycle run followed its speed trace.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct TraceMetrics {
    /// Root-mean-square speed error over the samples, km/h.
    pub speed_rmse_kmh: f64,
    /// Largest speed deviation, km/h.
    pub max_deviation_kmh: f64,
    /// Time of the largest deviation, s.
    pub max_deviation_time_s: f64,
    /// Distance driven minus the trace's distance, m.
    pub distance_error_m: f64,
    /// The same as a fraction of the trace's distance.
    pub distance_error_rel: f64,
    /// Time outside the EPA tolerance band (+-2 mph, +-1 s), s.
    pub time_outside_band_s: f64,
    /// Part of it with the throttle wide open (the car lacks the power), s.
    pub time_outside_band_full_throttle_s: f64,
    /// The intervals outside the band: `[start_s, end_s, fraction at full throttle]`.
    pub outside_band: Vec<[f64; 3]>,
}

/// Why a run failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SimError {
    /// A run option or the scenario broke a rule.
    #[error("{0}")]
    Invalid(#[from] ParamError),
    /// The integrator failed.
    #[error("integration failed: {0}")]
    Solver(#[from] SolverError),
}

#[derive(Debug, Clone, Copy, Default)]
struct Hints {
    throttle: usize,
    brake: usize,
    grade: usize,
    engine: Hint2d,
    converter: ConverterHints,
}

/// The plant's equations in one gear, with the inputs.
struct Plant<'a> {
    m: &'a Model,
    sc: &'a Scenario,
    gear: usize,
    /// Inputs are evaluated as left limits at and after this time (the end of the segment).
    left_at: f64,
    hints: Hints,
    /// Energy removed by clamping the engine speed after steps.
    clamp_j: f64,
    /// Throttle and brake held by the driver (overrides the scenario's signals).
    command: Option<(f64, f64)>,
    /// Lock-up clutch mode.
    clutch: ClutchMode,
    /// Lock-up clutch capacity over time.
    lockup_ramp: Ramp,
}

impl Plant<'_> {
    /// Derivatives and, when `out` is given, the output sample.
    #[inline(always)]
    fn eval(&mut self, t: f64, y: &[f64; NX], dy: &mut [f64; NX], out: Option<&mut Sample>) {
        let m = self.m;
        let left = t >= self.left_at;
        let h = &mut self.hints;
        let (throttle, brake) = match self.command {
            Some(c) => c,
            None => (
                self.sc.throttle_pct.eval(t, left, &mut h.throttle),
                self.sc.brake_nm.eval(t, left, &mut h.brake),
            ),
        };
        let grade = self.sc.grade_pct.eval(t, left, &mut h.grade);

        let w_e = y[idx::W_E];
        let w_v = y[idx::W_V];
        let w_g = if m.compliance.is_some() {
            y[idx::W_G]
        } else {
            w_v
        };
        let i_s = m.overall_ratio[self.gear - 1];
        let j_g = m.gearbox_inertia[self.gear - 1];
        let r = m.vehicle.params.wheel_radius_m;

        let (_, t_e, fuel_rate) = m.engine.operate(throttle, w_e, &mut h.engine);
        let w_t = w_g * i_s;
        let tc = m.converter.torques(w_e, w_t, &mut h.converter);
        let v = w_v * r;
        let rf = m.vehicle.road_forces(v, grade);
        let capacity = rf.rolling_n * r + brake;
        let t_road = (rf.drag_n + rf.grade_n) * r;
        let j_e = m.engine.inertia;

        // Lock-up clutch across the converter: slipping it adds T_c to the turbine side and
        // takes it from the engine; stuck, engine and gearbox turn as one.
        let lock_cap = match &m.lockup {
            Some(_) => self.lockup_ramp.at(t),
            None => 0.0,
        };
        let stuck = matches!(self.clutch, ClutchMode::Stuck);
        // The direction is held over a step (set from the slip at its start), so that no stage
        // sees the friction law's jump; the zero crossing is located as an event instead.
        let t_c_slip = match self.clutch {
            ClutchMode::Slipping { direction } if lock_cap > 0.0 => {
                slipping_torque(lock_cap, 0.0, direction)
            }
            _ => 0.0,
        };
        // Engine plus converter torque that reaches the gearbox when stuck.
        let through = (tc.turbine_nm + t_e - tc.pump_nm) * i_s;

        let (dw_e, dw_g, dw_v, dphi, t_x, friction, damping_power, t_c) = match m.compliance {
            Some((k, c)) => {
                let slip = w_g - w_v;
                let t_x = k * y[idx::PHI] + c * slip;
                let drive = t_x - t_road;
                let j_v = m.vehicle.inertia;
                let friction = m.vehicle.friction_torque(w_v, drive, capacity, j_v);
                let dw_v = (drive - friction) * m.inv_wheel_inertia[self.gear - 1];
                if stuck {
                    let dw_g = (through - t_x) / (j_g + j_e * i_s * i_s);
                    let dw_e = i_s * dw_g;
                    let t_c = t_e - tc.pump_nm - j_e * dw_e;
                    (dw_e, dw_g, dw_v, slip, t_x, friction, c * slip * slip, t_c)
                } else {
                    let dw_e = m.engine.limited_derivative(
                        w_e,
                        (t_e - tc.pump_nm - t_c_slip) * m.inv_engine_inertia,
                    );
                    let dw_g = ((tc.turbine_nm + t_c_slip) * i_s - t_x)
                        * m.inv_gearbox_inertia[self.gear - 1];
                    (
                        dw_e,
                        dw_g,
                        dw_v,
                        slip,
                        t_x,
                        friction,
                        c * slip * slip,
                        t_c_slip,
                    )
                }
            }
            None => {
                let j = j_g + m.vehicle.inertia;
                if stuck {
                    let j = j + j_e * i_s * i_s;
                    let drive = through - t_road;
                    let friction = m.vehicle.friction_torque(w_v, drive, capacity, j);
                    let dw_v = (drive - friction) / j;
                    let dw_e = i_s * dw_v;
                    let t_c = t_e - tc.pump_nm - j_e * dw_e;
                    let t_x = (tc.turbine_nm + t_c) * i_s - j_g * dw_v;
                    (dw_e, dw_v, dw_v, 0.0, t_x, friction, 0.0, t_c)
                } else {
                    let dw_e = m.engine.limited_derivative(
                        w_e,
                        (t_e - tc.pump_nm - t_c_slip) * m.inv_engine_inertia,
                    );
                    let drive_out = (tc.turbine_nm + t_c_slip) * i_s;
                    let drive = drive_out - t_road;
                    let friction = m.vehicle.friction_torque(w_v, drive, capacity, j);
                    let dw_v = (drive - friction) * m.inv_wheel_inertia[self.gear - 1];
                    let t_x = drive_out - j_g * dw_v;
                    (dw_e, dw_v, dw_v, 0.0, t_x, friction, 0.0, t_c_slip)
                }
            }
        };
        let net_e = t_e - tc.pump_nm - t_c;
        let rolling_share = if capacity > 0.0 {
            rf.rolling_n * r / capacity
        } else {
            0.0
        };
        let friction_power = friction * w_v;

        dy[idx::W_E] = dw_e;
        dy[idx::W_G] = dw_g;
        dy[idx::W_V] = dw_v;
        dy[idx::PHI] = dphi;
        dy[idx::X] = v;
        dy[idx::E_ENGINE] = t_e * w_e;
        dy[idx::E_CONVERTER] = tc.pump_nm * w_e - tc.turbine_nm * w_t;
        dy[idx::E_DAMPING] = damping_power;
        dy[idx::E_ROAD] = t_road * w_v + rolling_share * friction_power;
        dy[idx::E_BRAKE] = (1.0 - rolling_share) * friction_power;
        dy[idx::E_LIMITER] = if stuck {
            0.0
        } else {
            (net_e - j_e * dw_e) * w_e
        };
        dy[idx::FUEL] = fuel_rate;
        dy[idx::E_CLUTCH] = t_c * (w_e - w_t);

        if let Some(s) = out {
            *s = Sample {
                time_s: t,
                throttle_pct: throttle,
                brake_nm: brake,
                grade_pct: grade,
                gear: self.gear,
                engine_speed_rpm: rad_s_to_rpm(w_e),
                engine_torque_nm: t_e,
                impeller_torque_nm: tc.pump_nm,
                turbine_speed_rpm: rad_s_to_rpm(w_t),
                turbine_torque_nm: tc.turbine_nm,
                speed_ratio: tc.speed_ratio,
                traction_torque_nm: t_x,
                vehicle_speed_mps: v,
                vehicle_speed_kmh: v * 3.6,
                acceleration_mps2: dw_v * r,
                distance_m: y[idx::X],
                driveline_twist_rad: y[idx::PHI],
                friction_torque_nm: friction,
                fuel_rate_gps: fuel_rate,
                fuel_g: y[idx::FUEL],
                lockup_torque_nm: t_c,
                lockup_locked: stuck,
            };
        }
    }

    /// Lock-up slip `w_e - w_t`, rad/s.
    fn lockup_slip(&self, y: &[f64; NX]) -> f64 {
        let w_g = if self.m.compliance.is_some() {
            y[idx::W_G]
        } else {
            y[idx::W_V]
        };
        y[idx::W_E] - w_g * self.m.overall_ratio[self.gear - 1]
    }

    fn sample(&mut self, t: f64, y: &[f64; NX]) -> Sample {
        let mut dy = [0.0; NX];
        let mut s = Sample::default();
        self.eval(t, y, &mut dy, Some(&mut s));
        s
    }
}

impl OdeSystem<NX> for Plant<'_> {
    // Distance and the energy integrals are quadratures: the equations read w_e, w_g, w_v, phi.
    const FEEDBACK: usize = 4;

    #[inline]
    fn rhs(&mut self, t: f64, y: &[f64; NX], dy: &mut [f64; NX]) {
        self.eval(t, y, dy, None);
    }

    #[inline]
    fn limit(&self, y: &mut [f64; NX]) {
        if matches!(self.clutch, ClutchMode::Stuck) {
            // Stuck lock-up: the engine turns with the turbine.
            let w_g = if self.m.compliance.is_some() {
                y[idx::W_G]
            } else {
                y[idx::W_V]
            };
            y[idx::W_E] = w_g * self.m.overall_ratio[self.gear - 1];
        } else {
            y[idx::W_E] = self.m.engine.clamp(y[idx::W_E]);
        }
    }

    fn on_accept(&mut self, raw: &[f64; NX], limited: &[f64; NX]) {
        let (a, b) = (raw[idx::W_E], limited[idx::W_E]);
        if a != b {
            self.clamp_j += 0.5 * self.m.engine.inertia * (a * a - b * b);
        }
    }
}

/// Locates a lock-up clutch mode change inside the last step, cuts the step there and switches
/// the mode. Returns whether the step was cut.
fn clutch_event(plant: &mut Plant, stepper: &mut Stepper<NX>) -> bool {
    let (t0, y0) = stepper.previous();
    let (t0, y0) = (t0, *y0);
    let t1 = stepper.t();
    let y1 = *stepper.y();
    if t1 <= t0 {
        return false;
    }
    // Bisection on the continuous extension for the first sign change of g.
    fn locate(
        plant: &mut Plant,
        stepper: &mut Stepper<NX>,
        t0: f64,
        t1: f64,
        g: impl Fn(&mut Plant, f64, &[f64; NX]) -> f64,
    ) -> f64 {
        let (mut a, mut b) = (t0, t1);
        let ya = stepper.dense(plant, a);
        let ga = g(plant, a, &ya);
        for _ in 0..60 {
            let mid = 0.5 * (a + b);
            if mid <= a || mid >= b {
                break;
            }
            let ym = stepper.dense(plant, mid);
            let gm = g(plant, mid, &ym);
            if (gm > 0.0) == (ga > 0.0) && gm != 0.0 {
                a = mid;
            } else {
                b = mid;
            }
        }
        b
    }
    match plant.clutch {
        ClutchMode::Slipping { .. } => {
            if plant.lockup_ramp.at(t1) <= 0.0 {
                return false;
            }
            let s0 = plant.lockup_slip(&y0);
            let s1 = plant.lockup_slip(&y1);
            if s0 == 0.0 || (s1 != 0.0 && s0.signum() == s1.signum()) {
                return false;
            }
            let t_star = if s1 == 0.0 {
                t1
            } else {
                locate(plant, stepper, t0, t1, |p, _, y| p.lockup_slip(y))
            };
            if t_star < t1 {
                stepper.truncate(plant, t_star);
            }
            // Stick if the clutch can hold what keeping the sides together needs.
            plant.clutch = ClutchMode::Stuck;
            let mut y = *stepper.y();
            plant.limit(&mut y);
            let need = plant.sample(t_star, &y).lockup_torque_nm;
            if need.abs() > plant.lockup_ramp.at(t_star) {
                plant.clutch = ClutchMode::Slipping {
                    direction: need.signum(),
                };
            } else {
                stepper.set_state(y);
            }
            stepper.invalidate();
            true
        }
        ClutchMode::Stuck => {
            let margin = |p: &mut Plant, t: f64, y: &[f64; NX]| {
                let w_e = y[idx::W_E];
                let e = &p.m.engine;
                let inside = (w_e - e.w_min).min(e.w_max - w_e);
                let held = p.lockup_ramp.at(t) - p.sample(t, y).lockup_torque_nm.abs();
                // Break free when the torque exceeds the capacity or the engine would leave its
                // speed range.
                if inside <= 0.0 {
                    inside
                } else {
                    held
                }
            };
            if margin(plant, t1, &y1) >= 0.0 {
                return false;
            }
            let t_star = locate(plant, stepper, t0, t1, margin);
            if t_star < t1 {
                stepper.truncate(plant, t_star);
            }
            let y = *stepper.y();
            let need = plant.sample(t_star, &y).lockup_torque_nm;
            plant.clutch = ClutchMode::Slipping {
                direction: need.signum(),
            };
            stepper.invalidate();
            true
        }
    }
}

/// Running extremes over the samples.
struct Tracker<'r, R: Recorder + ?Sized> {
    rec: &'r mut R,
    max_speed: f64,
    max_rpm: f64,
    count: usize,
}

impl<R: Recorder + ?Sized> Tracker<'_, R> {
    fn push(&mut self, s: &Sample) {
        self.max_speed = self.max_speed.max(s.vehicle_speed_mps);
        self.max_rpm = self.max_rpm.max(s.engine_speed_rpm);
        self.count += 1;
        self.rec.sample(s);
    }
}

/// Runs `scenario` on `model`, sending samples and shifts to `rec`.
pub fn simulate<R: Recorder + ?Sized>(
    model: &Model,
    scenario: &Scenario,
    opts: &RunOptions,
    rec: &mut R,
) -> Result<RunResult, SimError> {
    run(model, scenario, None, opts, rec)
}

/// Drives `cycle` on `model` with the configuration's driver, sending samples and shifts to
/// `rec`. The result's `trace` tells how well the trace was followed.
pub fn simulate_cycle<R: Recorder + ?Sized>(
    model: &Model,
    cycle: &Cycle,
    opts: &RunOptions,
    rec: &mut R,
) -> Result<RunResult, SimError> {
    simulate_cycle_with_gears(model, cycle, None, opts, rec)
}

/// As [`simulate_cycle`], with the gear prescribed by `gear` (a `previous`-interpolated
/// signal of whole gear numbers) instead of the shift map when it is given.
pub fn simulate_cycle_with_gears<R: Recorder + ?Sized>(
    model: &Model,
    cycle: &Cycle,
    gear: Option<&Signal>,
    opts: &RunOptions,
    rec: &mut R,
) -> Result<RunResult, SimError> {
    let pts = |v: &[f64]| -> Vec<[f64; 2]> {
        cycle.time_s.iter().zip(v).map(|(&t, &x)| [t, x]).collect()
    };
    let t0 = cycle.time_s[0];
    let scenario = Scenario {
        duration_s: cycle.time_s[cycle.time_s.len() - 1] - t0.min(0.0),
        throttle_pct: Signal::constant(0.0),
        brake_nm: Signal::constant(0.0),
        grade_pct: match &cycle.grade_pct {
            Some(g) => Signal::new(Interpolation::Linear, pts(g)),
            None => Signal::constant(0.0),
        },
        gear: gear.cloned(),
    };
    let speed = Signal::new(Interpolation::Linear, pts(&cycle.speed_mps));
    let mut trace = TraceRecorder {
        inner: rec,
        speed: &speed,
        hint: 0,
        sq_sum: 0.0,
        n: 0,
        max_dev: 0.0,
        max_dev_t: 0.0,
        last_t: 0.0,
        outside: Vec::new(),
        sample_period: opts.sample_period_s,
        boundaries: {
            let mut b: Vec<f64> = cycle
                .phases
                .iter()
                .flat_map(|p| [p.start_s, p.end_s])
                .collect();
            b.sort_by(f64::total_cmp);
            b.dedup();
            b
        },
        marks: Vec::new(),
    };
    let mut result = run(model, &scenario, Some(&speed), opts, &mut trace)?;
    let trace_distance = cycle.stats().distance_m;
    let outside = trace.outside_intervals();
    let time_outside: f64 = outside.iter().map(|o| o[1] - o[0]).sum::<f64>() + 0.0;
    let time_full: f64 = outside.iter().map(|o| (o[1] - o[0]) * o[2]).sum::<f64>() + 0.0;
    result.trace = Some(TraceMetrics {
        speed_rmse_kmh: 3.6 * (trace.sq_sum / trace.n.max(1) as f64).sqrt(),
        max_deviation_kmh: 3.6 * trace.max_dev,
        max_deviation_time_s: trace.max_dev_t,
        distance_error_m: result.distance_m - trace_distance,
        distance_error_rel: if trace_distance > 0.0 {
            (result.distance_m - trace_distance) / trace_distance
        } else {
            0.0
        },
        time_outside_band_s: time_outside,
        time_outside_band_full_throttle_s: time_full,
        outside_band: outside,
    });
    if let (Some(fuel), Some(p)) = (result.fuel.as_mut(), model.config().engine.fuel.as_ref()) {
        let mark = |t: f64| trace.marks.iter().find(|m| (m.0 - t).abs() < 1e-6).copied();
        for ph in &cycle.phases {
            if let (Some(a), Some(b)) = (mark(ph.start_s), mark(ph.end_s)) {
                let (g, d) = (b.1 - a.1, b.2 - a.2);
                fuel.phases.push(PhaseFuel {
                    name: ph.name.to_string(),
                    fuel_g: g,
                    distance_m: d,
                    l_per_100km: l_per_100km(g / 1000.0 / p.density_kg_per_l, d),
                });
            }
        }
        let bag = |n: &str| fuel.phases.iter().find(|x| x.name == n).cloned();
        if let (Some(b1), Some(b2), Some(b3)) = (bag("bag1"), bag("bag2"), bag("bag3")) {
            let cold = (b1.fuel_g + b2.fuel_g) / (b1.distance_m + b2.distance_m);
            let hot = (b3.fuel_g + b2.fuel_g) / (b3.distance_m + b2.distance_m);
            let g_per_m = 0.43 * cold + 0.57 * hot;
            let l100 = g_per_m * 1e5 / 1000.0 / p.density_kg_per_l;
            fuel.ftp75_weighted_l_per_100km = Some(l100);
            fuel.ftp75_weighted_mpg_us = Some(mpg(l100));
        }
    }
    Ok(result)
}

/// Collects the trace-following metrics while passing samples on.
struct TraceRecorder<'a, R: Recorder + ?Sized> {
    inner: &'a mut R,
    speed: &'a Signal,
    hint: usize,
    sq_sum: f64,
    n: usize,
    max_dev: f64,
    max_dev_t: f64,
    last_t: f64,
    /// Samples outside the band: (time, full throttle).
    outside: Vec<(f64, bool)>,
    sample_period: f64,
    /// Phase boundaries still to mark, s.
    boundaries: Vec<f64>,
    /// (time, fuel g, distance m) at the phase boundaries.
    marks: Vec<(f64, f64, f64)>,
}

impl<R: Recorder + ?Sized> TraceRecorder<'_, R> {
    /// The EPA band at `t`: the trace's extremes over `[t - 1, t + 1]`, widened by 2 mph.
    fn band(&mut self, t: f64) -> (f64, f64) {
        let mut lo = f64::INFINITY;
        let mut hi = f64::NEG_INFINITY;
        let mut h = self.hint;
        for tt in [t - 1.0, t, t + 1.0] {
            let v = self.speed.eval(tt, false, &mut h);
            lo = lo.min(v);
            hi = hi.max(v);
        }
        let pts = &self.speed.points;
        let start = pts.partition_point(|p| p[0] <= t - 1.0);
        for p in pts[start..].iter().take_while(|p| p[0] < t + 1.0) {
            lo = lo.min(p[1]);
            hi = hi.max(p[1]);
        }
        let tol = 2.0 * crate::units::MPS_PER_MPH;
        (lo - tol, hi + tol)
    }

    fn outside_intervals(&self) -> Vec<[f64; 3]> {
        let mut out: Vec<[f64; 3]> = Vec::new();
        let mut full = 0usize;
        let mut count = 0usize;
        for &(t, f) in &self.outside {
            match out.last_mut() {
                Some(last) if t - last[1] <= 1.5 * self.sample_period => {
                    last[1] = t;
                }
                _ => {
                    if let Some(last) = out.last_mut() {
                        last[2] = full as f64 / count.max(1) as f64;
                    }
                    full = 0;
                    count = 0;
                    out.push([t, t, 0.0]);
                }
            }
            count += 1;
            full += usize::from(f);
        }
        if let Some(last) = out.last_mut() {
            last[2] = full as f64 / count.max(1) as f64;
            // An interval of n samples lasts n sample periods.
        }
        for o in &mut out {
            o[1] += self.sample_period;
        }
        out
    }
}

impl<R: Recorder + ?Sized> Recorder for TraceRecorder<'_, R> {
    fn begin(&mut self, samples: usize) {
        self.inner.begin(samples);
    }
    fn sample(&mut self, s: &Sample) {
        let target = self.speed.eval(s.time_s, false, &mut self.hint);
        let dev = s.vehicle_speed_mps - target;
        self.sq_sum += dev * dev;
        self.n += 1;
        if dev.abs() > self.max_dev {
            self.max_dev = dev.abs();
            self.max_dev_t = s.time_s;
        }
        let (lo, hi) = self.band(s.time_s);
        if s.vehicle_speed_mps < lo || s.vehicle_speed_mps > hi {
            self.outside.push((s.time_s, s.throttle_pct >= 99.9));
        }
        self.last_t = s.time_s;
        while let Some(&b) = self.boundaries.get(self.marks.len()) {
            if s.time_s >= b - 1e-9 {
                self.marks.push((b, s.fuel_g, s.distance_m));
            } else {
                break;
            }
        }
        self.inner.sample(s);
    }
    fn shift(&mut self, e: &ShiftEvent) {
        self.inner.shift(e);
    }
}

fn run<R: Recorder + ?Sized>(
    model: &Model,
    scenario: &Scenario,
    trace: Option<&Signal>,
    opts: &RunOptions,
    rec: &mut R,
) -> Result<RunResult, SimError> {
    scenario.validate()?;
    let duration = opts.duration_s.unwrap_or(scenario.duration_s);
    if !(duration.is_finite() && duration > 0.0) {
        return Err(ParamError::new(
            "duration_s",
            duration,
            "must be a finite number greater than 0",
        )
        .into());
    }
    let sp = opts.sample_period_s;
    if !(sp.is_finite() && sp > 0.0) {
        return Err(ParamError::new(
            "sample_period_s",
            sp,
            "must be a finite number greater than 0",
        )
        .into());
    }
    let n_samples_f = (duration / sp + 1e-9).floor() + 1.0;
    if n_samples_f > 1e8 {
        return Err(ParamError::new(
            "sample_period_s",
            sp,
            format!("gives {n_samples_f:.0} samples over {duration} s; at most 1e8 are allowed"),
        )
        .into());
    }
    let n_samples = n_samples_f as usize;
    let cfg = model.config();
    let tc = cfg.shift.sample_period_s;
    let td = cfg.driver.sample_period_s;
    let mut driver = Driver::default();
    let mut lockup = Lockup::default();
    let mut driver_k: u64 = 0;
    let adaptive = matches!(cfg.solver, SolverConfig::AdaptiveDormandPrince { .. });
    let breakpoints: Vec<f64> = scenario
        .breakpoints()
        .into_iter()
        .filter(|&(t, jump)| (adaptive || jump) && t < duration)
        .map(|(t, _)| t)
        .collect();

    let mut y0 = [0.0; NX];
    y0[idx::W_E] = rpm_to_rad_s(cfg.engine.initial_speed_rpm);
    let gears = cfg.gearbox.gear_count();
    if let Some(g) = &scenario.gear {
        if let Some((i, p)) = g
            .points
            .iter()
            .enumerate()
            .find(|(_, p)| p[1] as usize > gears)
        {
            return Err(ParamError::new(
                format!("gear.points[{i}]"),
                p[1],
                format!("the gearbox has gears 1..={gears}"),
            )
            .into());
        }
    }
    let mut gear_hint = 0;
    let mut prescribed = |t: f64| -> Option<usize> {
        scenario
            .gear
            .as_ref()
            .map(|g| g.eval(t, false, &mut gear_hint) as usize)
    };
    let mut ctrl = match prescribed(0.0) {
        Some(g0) => ShiftController::new(
            &ShiftParams {
                initial_gear: g0,
                ..cfg.shift.clone()
            },
            gears,
        ),
        None => ShiftController::new(&cfg.shift, gears),
    };
    let mut plant = Plant {
        m: model,
        sc: scenario,
        gear: ctrl.gear(),
        left_at: f64::INFINITY,
        hints: Hints::default(),
        clamp_j: 0.0,
        command: None,
        clutch: ClutchMode::Slipping { direction: 0.0 },
        lockup_ramp: Ramp::OPEN,
    };
    let (ke0, se0) = model.stored_energy(&y0, plant.gear);
    let mut stepper = Stepper::new(cfg.solver.clone(), 0.0, y0).map_err(|e| e.within("solver"))?;
    let mut shift_j = 0.0;
    let mut shift_count = 0;

    rec.begin(n_samples);
    let mut out = Tracker {
        rec,
        max_speed: f64::NEG_INFINITY,
        max_rpm: f64::NEG_INFINITY,
        count: 0,
    };
    let eps = 1e-9;
    let sample_time = |k: usize| k as f64 * sp;

    if let Some(speed) = trace {
        let cmd = model.drive(&mut driver, &cfg.driver, speed, 0.0, &y0, plant.gear);
        plant.command = Some(cmd);
        driver_k = 1;
    }
    // t = 0: the controller's first tick enters its defaults.
    let mut h0 = 0;
    ctrl.tick(
        &cfg.shift,
        scenario.throttle_pct.eval(0.0, false, &mut h0),
        0.0,
    );
    out.push(&plant.sample(0.0, &y0));
    let mut next_sample = 1;
    let mut tick_k: u64 = 1;
    let mut bp_i = 0;

    loop {
        let t_tick = tick_k as f64 * tc;
        let t_bp = breakpoints.get(bp_i).copied().unwrap_or(f64::INFINITY);
        let t_drv = if trace.is_some() {
            driver_k as f64 * td
        } else {
            f64::INFINITY
        };
        let seg_end = t_tick.min(t_bp).min(t_drv).min(duration);
        plant.left_at = seg_end;
        loop {
            if model.lockup.is_some() {
                if let ClutchMode::Slipping { direction } = plant.clutch {
                    let slip = plant.lockup_slip(stepper.y());
                    if slip != 0.0 && slip.signum() != direction {
                        plant.clutch = ClutchMode::Slipping {
                            direction: slip.signum(),
                        };
                        stepper.invalidate();
                    }
                }
            }
            let mut end = stepper.step(&mut plant, seg_end)?;
            if model.lockup.is_some() && clutch_event(&mut plant, &mut stepper) {
                end = StepEnd::Advanced;
            }
            let t_new = stepper.t();
            while next_sample < n_samples && sample_time(next_sample) < t_new - eps {
                let ts = sample_time(next_sample);
                let y = stepper.dense(&mut plant, ts);
                out.push(&plant.sample(ts, &y));
                next_sample += 1;
            }
            if end == StepEnd::ReachedLimit {
                break;
            }
            while next_sample < n_samples && sample_time(next_sample) <= t_new + eps {
                let y = *stepper.y();
                out.push(&plant.sample(sample_time(next_sample), &y));
                next_sample += 1;
            }
        }
        plant.left_at = f64::INFINITY;
        let y = *stepper.y();
        if let (Some(speed), true) = (trace, (seg_end - t_drv).abs() <= eps) {
            let cmd = model.drive(&mut driver, &cfg.driver, speed, seg_end, &y, plant.gear);
            plant.command = Some(cmd);
            stepper.invalidate();
            driver_k += 1;
        }
        if (seg_end - t_tick).abs() <= eps {
            let throttle = match plant.command {
                Some((thr, _)) => thr,
                None => {
                    let mut h = plant.hints.throttle;
                    scenario.throttle_pct.eval(seg_end, false, &mut h)
                }
            };
            let speed = y[idx::W_V] * cfg.vehicle.wheel_radius_m;
            let change = match prescribed(seg_end) {
                Some(g) if g != plant.gear => Some((plant.gear, g)),
                Some(_) => None,
                None => ctrl.tick(&cfg.shift, throttle, speed),
            };
            if let Some((from, to)) = change {
                // w_g is continuous across the ratio change; the kinetic energy the reflected
                // inertia loses (J_g,old - J_g,new) w_g^2 / 2 is what the shift takes away.
                let dj = model.gearbox_inertia[from - 1] - model.gearbox_inertia[to - 1];
                shift_j += 0.5 * dj * y[idx::W_G] * y[idx::W_G];
                plant.gear = to;
                shift_count += 1;
                if model.lockup.is_some() {
                    lockup.shifted(seg_end);
                    plant.lockup_ramp = lockup.ramp;
                    plant.clutch = ClutchMode::Slipping { direction: 0.0 };
                }
                stepper.invalidate();
                out.rec.shift(&ShiftEvent {
                    time_s: seg_end,
                    from_gear: from,
                    to_gear: to,
                    vehicle_speed_mps: speed,
                    throttle_pct: throttle,
                });
            } else if let Some(lp) = &model.lockup {
                let brake = match plant.command {
                    Some((_, b)) => b,
                    None => {
                        let mut h = plant.hints.brake;
                        scenario.brake_nm.eval(seg_end, false, &mut h)
                    }
                };
                if lockup.tick(lp, seg_end, plant.gear, speed, throttle, brake) {
                    plant.lockup_ramp = lockup.ramp;
                    if !lockup.applied {
                        plant.clutch = ClutchMode::Slipping { direction: 0.0 };
                    }
                    stepper.invalidate();
                }
            }
            tick_k += 1;
        }
        if (seg_end - t_bp).abs() <= eps {
            bp_i += 1;
            stepper.invalidate();
        }
        while next_sample < n_samples && sample_time(next_sample) <= seg_end + eps {
            out.push(&plant.sample(sample_time(next_sample), &y));
            next_sample += 1;
        }
        if seg_end >= duration - eps {
            break;
        }
    }

    let y = *stepper.y();
    let (ke1, se1) = model.stored_energy(&y, plant.gear);
    let energy = EnergyAudit {
        engine_work_j: y[idx::E_ENGINE],
        kinetic_j: ke1 - ke0,
        spring_j: se1 - se0,
        converter_loss_j: y[idx::E_CONVERTER],
        driveline_damping_j: y[idx::E_DAMPING],
        road_load_j: y[idx::E_ROAD],
        brake_j: y[idx::E_BRAKE],
        shift_j,
        limiter_j: y[idx::E_LIMITER] + plant.clamp_j,
        clutch_j: y[idx::E_CLUTCH],
        ..Default::default()
    }
    .close();
    let fuel = cfg
        .engine
        .fuel
        .as_ref()
        .map(|f| FuelSummary::new(f, y[idx::FUEL], y[idx::X], energy.engine_work_j));
    Ok(RunResult {
        duration_s: duration,
        final_speed_mps: y[idx::W_V] * cfg.vehicle.wheel_radius_m,
        max_speed_mps: out.max_speed,
        max_engine_speed_rpm: out.max_rpm,
        distance_m: y[idx::X],
        shift_count,
        final_gear: plant.gear,
        samples: out.count,
        solver: stepper.stats(),
        energy,
        trace: None,
        fuel,
    })
}

#[cfg(test)]
mod tests;
