//! The simulation loop: the plant's equations, the controller ticks, events and recording.
//!
//! States (`[f64; NX]`, SI):
//!
//! ```text
//! 0 w_e   engine + pump speed              6 W_e   engine work
//! 1 w_g   gearbox output (wheel side)      7 W_tc  converter loss
//! 2 w_v   wheel speed                      8 W_d   damping loss
//! 3 phi   driveline twist                  9 W_r   road-load work
//! 4 w_t   turbine speed                   10 W_br  brake work
//! 5 x     distance                        11 W_lim limiter work
//!                                         12 m_f   fuel burnt, g
//!                                         13 W_cl  lock-up clutch loss
//!                                         14 W_sc  shift clutch loss
//!                                         15 W_acc accessory loss
//!                                         16 W_tx  transmission pump, spin and mesh loss
//! ```
//!
//! Equations (see the component modules for each term). Four bodies: engine and pump `J_e`,
//! turbine `J_in`, gearbox output `J_out` (wheel side; with `J_out + J_in r^2 = J_g`) and the
//! wheels and body `J_v`, joined by the converter (torques `T_b`, `T_t`), the lock-up clutch
//! (torque `T_c`), the shift clutches (torques `tau_k` over ratios `r_k`, see
//! [`shift_clutch`](crate::powertrain::shift_clutch)) and the driveline:
//!
//! ```text
//! J_e   dw_e/dt = T_e - T_b - T_c                 (limited to the engine-speed range)
//! J_in  dw_t/dt = T_t + T_c - sum_k tau_k
//! J_out dw_g/dt = sum_k r_k tau_k - T_x
//! J_v   dw_v/dt = T_x - T_f - (F_a + F_g) r_w,   T_x = k_d phi + c_d (w_g - w_v), dphi/dt = w_g - w_v
//! rigid driveline: w_g = w_v, one body J_out + J_v
//! dx/dt = w_v r_w;   T_f: friction torque of rolling resistance and brake (vehicle module)
//! ```
//!
//! A stuck clutch joins the bodies on its two sides into one (their speeds in the clutch's
//! ratio); its torque is then the one that keeps them together, found from the joined body's
//! acceleration. In gear the gear's clutch is stuck (`w_t = r w_g`); a slipping clutch
//! transmits its capacity in the direction of its slip. Stick-slip changes, the off-going
//! clutch's break-away and the on-coming clutch's synchronisation are state events located
//! inside the step (bisection on the continuous extension).
//!
//! The loop: the shift controller ticks every `T_c` seconds (`t = k T_c`); the integrator lands
//! exactly on every tick, on every input jump (and, when adaptive, every input kink) and on the
//! end. A gear change starts at the tick that decides it: instantly (the benchmark) or as a
//! clutch-to-clutch shift that ends when the on-coming clutch sticks. Output samples at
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
use crate::powertrain::shift_clutch::{ShiftClutchParams, ShiftPlan};
use crate::powertrain::torque_converter::{ConverterHints, TorqueConverter};
use crate::scenario::cycle::Cycle;
use crate::scenario::{Interpolation, Scenario, Signal};
use crate::solver::{OdeSystem, SolverError, SolverStats, StepEnd, Stepper};
use crate::table::Hint2d;
use crate::units::{rad_s_to_rpm, rpm_to_rad_s};
use crate::vehicle::Vehicle;

/// Number of integrated states.
pub const NX: usize = 17;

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
    /// Turbine speed, rad/s.
    pub const W_T: usize = 4;
    /// Distance, m.
    pub const X: usize = 5;
    /// Engine work, J.
    pub const E_ENGINE: usize = 6;
    /// Converter loss, J.
    pub const E_CONVERTER: usize = 7;
    /// Damping loss, J.
    pub const E_DAMPING: usize = 8;
    /// Road-load work, J.
    pub const E_ROAD: usize = 9;
    /// Brake work, J.
    pub const E_BRAKE: usize = 10;
    /// Limiter work, J.
    pub const E_LIMITER: usize = 11;
    /// Fuel burnt, g.
    pub const FUEL: usize = 12;
    /// Lock-up clutch loss, J.
    pub const E_CLUTCH: usize = 13;
    /// Shift clutch loss, J.
    pub const E_SHIFT_CLUTCH: usize = 14;
    /// Accessory loss, J (losses module).
    pub const E_ACCESSORY: usize = 15;
    /// Transmission pump, spin and gear-mesh loss, J (losses module).
    pub const E_TRANSMISSION: usize = 16;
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
    /// Turbine-side inertia `J_in`.
    j_in: f64,
    /// Output-side inertia `J_out` per gear (wheel side).
    j_out: Vec<f64>,
    /// Clutch-to-clutch shifts.
    shift_clutches: Option<ShiftClutchParams>,
    /// In gear: the inertia of the body holding the output, `J_in r^2 + J_out` (+ `J_v` when
    /// rigid), and its inverse, per gear.
    in_gear_inertia: Vec<(f64, f64)>,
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
        let j_in = config.turbine_inertia_kgm2();
        let j_v = if compliance.is_some() {
            0.0
        } else {
            config.vehicle.inertia()
        };
        let in_gear_inertia = (1..=n)
            .map(|i| {
                let r = g.overall_ratio(i);
                let j = j_in * r * r + config.output_inertia_kgm2(i) + j_v;
                (j, 1.0 / j)
            })
            .collect();
        Ok(Model {
            in_gear_inertia,
            lockup: config.lockup.clone(),
            inv_engine_inertia: 1.0 / config.engine.inertia_kgm2,
            j_in: config.turbine_inertia_kgm2(),
            j_out: (1..=n).map(|i| config.output_inertia_kgm2(i)).collect(),
            shift_clutches: config.shift_clutches.clone(),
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
        let mut hints = ConverterHints::default();
        let tc = self.converter.torques(w_e, y[idx::W_T], &mut hints);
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

    /// Kinetic plus spring energy of a state in gear `gear` (the off-going gear in a shift), J.
    fn stored_energy(&self, y: &[f64; NX], gear: usize) -> (f64, f64) {
        let ke = 0.5 * self.engine.inertia * y[idx::W_E] * y[idx::W_E]
            + 0.5 * self.j_in * y[idx::W_T] * y[idx::W_T]
            + 0.5 * self.j_out[gear - 1] * y[idx::W_G] * y[idx::W_G]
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
    /// Torque of the clutch of the engaged gear (the off-going one in a shift), at the turbine
    /// shaft, N m.
    pub gear_clutch_nm: f64,
    /// Torque of the on-coming clutch during a clutch-to-clutch shift (0 otherwise), N m.
    pub oncoming_clutch_nm: f64,
    /// 0 in gear, 1 while the off-going clutch still holds (torque phase), 2 while both slip
    /// (inertia phase).
    pub shift_phase: u8,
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
    ("gear_clutch_nm", |s| s.gear_clutch_nm),
    ("oncoming_clutch_nm", |s| s.oncoming_clutch_nm),
    ("shift_phase", |s| f64::from(s.shift_phase)),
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
    "gear_clutch_nm",
    "oncoming_clutch_nm",
    "shift_phase",
];

/// A gear change.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ShiftEvent {
    /// Time it was commanded, s.
    pub time_s: f64,
    /// How long it took until the on-coming clutch stuck, s (0 for an instant ratio change).
    pub duration_s: f64,
    /// Energy dissipated in the shift clutches, J (for an instant change: the kinetic energy
    /// the ratio step took away).
    pub clutch_energy_j: f64,
    /// Largest vehicle jerk `|da/dt|` from the sampled acceleration, from the command to 0.5 s
    /// after the end, m/s^3.
    pub peak_jerk_mps3: f64,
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
    #[error(transparent)]
    Invalid(#[from] ParamError),
    /// The integrator failed.
    #[error("integration failed: {0}")]
    Solver(SolverError),
}

// By hand rather than `#[from]`: the message already contains the solver's, so the error has no
// separate source (a printed chain would repeat it).
impl From<SolverError> for SimError {
    fn from(e: SolverError) -> Self {
        SimError::Solver(e)
    }
}

#[derive(Debug, Clone, Copy, Default)]
struct Hints {
    throttle: usize,
    brake: usize,
    grade: usize,
    engine: Hint2d,
    converter: ConverterHints,
}

/// A clutch-to-clutch shift in progress.
#[derive(Debug, Clone, Copy)]
struct ActiveShift {
    from: usize,
    to: usize,
    r_off: f64,
    r_on: f64,
    plan: ShiftPlan,
    /// The off-going clutch: stuck until it breaks away.
    off: ClutchMode,
    /// Direction of the on-coming clutch's slip.
    on_direction: f64,
    /// A downshift after synchronisation: the on-coming clutch holds and the off-going one
    /// lets go of its torque, `(sync time, off-going capacity then)`.
    released_from: Option<(f64, f64)>,
    /// Shift-clutch loss when it started, J.
    loss0: f64,
    /// Record index in the tracker.
    record: usize,
}

/// A shift that just ended (for the loop: the lock-up schedule and the shift record).
#[derive(Debug, Clone, Copy)]
struct Completed {
    t: f64,
    record: usize,
    energy_j: f64,
}

/// The plant's equations, with the inputs.
struct Plant<'a> {
    m: &'a Model,
    sc: &'a Scenario,
    /// Gear engaged (the off-going one during a shift).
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
    /// Clutch-to-clutch shift in progress.
    shift: Option<ActiveShift>,
    /// Kinetic-energy steps of ratio changes, J.
    shift_j: f64,
    /// Set when a shift ends inside a step.
    completed: Option<Completed>,
    // --- cars hook: thermal state (powertrain::thermal), advanced at controller ticks ---
    /// Engine temperature, C (`None` without a thermal model).
    temp_c: Option<f64>,
    /// Fuel integral at the last temperature update, g.
    fuel_at_tick_g: f64,
}

impl Plant<'_> {
    /// Output speed `w_g` (the wheel speed when rigid).
    #[inline(always)]
    fn w_out(&self, y: &[f64; NX]) -> f64 {
        if self.m.compliance.is_some() {
            y[idx::W_G]
        } else {
            y[idx::W_V]
        }
    }

    /// The ratio of the stuck gear clutch, if one is stuck.
    #[inline(always)]
    fn stuck_ratio(&self) -> Option<f64> {
        match &self.shift {
            None => Some(self.m.overall_ratio[self.gear - 1]),
            Some(sh) if sh.released_from.is_some() => Some(sh.r_on),
            Some(sh) => match sh.off {
                ClutchMode::Stuck => Some(sh.r_off),
                ClutchMode::Slipping { .. } => None,
            },
        }
    }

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
        let w_t = y[idx::W_T];
        let w_v = y[idx::W_V];
        let compliant = m.compliance.is_some();
        let w_o = if compliant { y[idx::W_G] } else { w_v };
        let i_s = m.overall_ratio[self.gear - 1];
        let r = m.vehicle.params.wheel_radius_m;

        let (_, t_e, fuel_rate) = m
            .engine
            .operate_at(throttle, w_e, self.temp_c, &mut h.engine);
        // --- cars hook: engine-side parasitic losses (powertrain::losses) ---
        let (t_acc, t_pump) = match &m.config.losses {
            Some(l) => l.engine_side_nm(w_e),
            None => (0.0, 0.0),
        };
        let tc = m.converter.torques(w_e, w_t, &mut h.converter);
        let v = w_v * r;
        let rf = m.vehicle.road_forces(v, grade);
        let capacity = rf.rolling_n * r + brake;
        let t_road = (rf.drag_n + rf.grade_n) * r;
        let j_e = m.engine.inertia;
        let j_in = m.j_in;
        let j_out = m.j_out[self.gear - 1];
        let j_v = m.vehicle.inertia;

        // Lock-up clutch across the converter: slipping it adds T_c to the turbine side and
        // takes it from the engine; stuck, engine and turbine turn as one.
        let lock_cap = match &m.lockup {
            Some(_) => self.lockup_ramp.at(t),
            None => 0.0,
        };
        let lock_stuck = matches!(self.clutch, ClutchMode::Stuck);
        // The direction is held over a step (set from the slip at its start), so that no stage
        // sees the friction law's jump; the zero crossing is located as an event instead.
        let t_c_slip = match self.clutch {
            ClutchMode::Slipping { direction } if lock_cap > 0.0 => {
                slipping_torque(lock_cap, 0.0, direction)
            }
            _ => 0.0,
        };
        // Gear clutches: in gear one is stuck; in a shift the off-going one may slip and the
        // on-coming one slips until it synchronises.
        let (stuck_r, tau_off_slip, tau_on, r_on, phase) = match &self.shift {
            None => (Some(i_s), 0.0, 0.0, i_s, 0u8),
            Some(sh) if sh.released_from.is_some() => {
                // Torque phase of a downshift, after synchronisation: the on-coming clutch
                // holds (its torque is the stuck one), the off-going one lets go.
                let c_off = sh
                    .released_from
                    .map_or(0.0, |(t_sync, c)| sh.plan.release_capacity(t, t_sync, c));
                let direction = match sh.off {
                    ClutchMode::Slipping { direction } => direction,
                    ClutchMode::Stuck => 1.0,
                };
                (
                    Some(sh.r_on),
                    slipping_torque(c_off, 0.0, direction),
                    0.0,
                    sh.r_on,
                    1,
                )
            }
            Some(sh) => {
                let (c_off, c_on) = sh.plan.capacities(t, tc.turbine_nm);
                let tau_on = slipping_torque(c_on, 0.0, sh.on_direction);
                match sh.off {
                    ClutchMode::Stuck => (Some(sh.r_off), 0.0, tau_on, sh.r_on, 1),
                    ClutchMode::Slipping { direction } => (
                        None,
                        slipping_torque(c_off, 0.0, direction),
                        tau_on,
                        sh.r_on,
                        2,
                    ),
                }
            }
        };
        let released = self.shift.is_some_and(|sh| sh.released_from.is_some());
        let slip_in = tau_off_slip + tau_on;
        let slip_out = i_s * tau_off_slip + r_on * tau_on;
        // Torques on each body other than those of stuck clutches.
        let f_e = t_e - t_acc - t_pump - tc.pump_nm - t_c_slip;
        // --- cars hook: turbine-side spin and mesh loss; the gear set carries the turbine and
        // lock-up torques (the engine's net torque when locked) ---
        let t_tx = match &m.config.losses {
            Some(l) => {
                let carried = if lock_stuck {
                    f_e + tc.turbine_nm
                } else {
                    tc.turbine_nm + t_c_slip
                };
                l.turbine_side_nm(w_t, carried)
            }
            None => 0.0,
        };
        let f_t = tc.turbine_nm + t_c_slip - slip_in - t_tx;
        let (t_spring, damping_power, dphi) = match m.compliance {
            Some((k, c)) => {
                let slip = w_o - w_v;
                (k * y[idx::PHI] + c * slip, c * slip * slip, slip)
            }
            None => (0.0, 0.0, 0.0),
        };
        let f_o = slip_out - if compliant { t_spring } else { t_road };
        let j_o = if compliant { j_out } else { j_out + j_v };
        // The body that holds the output: with a rigid driveline it carries the wheels, so the
        // friction of rolling and brake acts on it.
        let out_body = |drive: f64, j: f64| -> (f64, f64) {
            if compliant {
                (drive / j, 0.0)
            } else {
                let fr = m.vehicle.friction_torque(w_v, drive, capacity, j);
                ((drive - fr) / j, fr)
            }
        };
        let (a_e, a_t, a_o, fr_o) = match (lock_stuck, stuck_r) {
            (true, Some(rr)) => {
                let (a, fr) = out_body(rr * (f_e + f_t) + f_o, (j_e + j_in) * rr * rr + j_o);
                (rr * a, rr * a, a, fr)
            }
            (true, None) => {
                let a_et = (f_e + f_t) / (j_e + j_in);
                let (a, fr) = out_body(f_o, j_o);
                (a_et, a_et, a, fr)
            }
            (false, Some(rr)) if self.shift.is_none() => {
                // In gear (the common case): the joined inertia is a constant of the gear.
                let a_e = m.engine.limited_derivative(w_e, f_e * m.inv_engine_inertia);
                let drive = rr * f_t + f_o;
                let (j, inv_j) = m.in_gear_inertia[self.gear - 1];
                let (a, fr) = if compliant {
                    (drive * inv_j, 0.0)
                } else {
                    let fr = m.vehicle.friction_torque(w_v, drive, capacity, j);
                    ((drive - fr) * inv_j, fr)
                };
                (a_e, rr * a, a, fr)
            }
            (false, Some(rr)) => {
                let a_e = m.engine.limited_derivative(w_e, f_e * m.inv_engine_inertia);
                let (a, fr) = out_body(rr * f_t + f_o, j_in * rr * rr + j_o);
                (a_e, rr * a, a, fr)
            }
            (false, None) => {
                let a_e = m.engine.limited_derivative(w_e, f_e * m.inv_engine_inertia);
                let (a, fr) = out_body(f_o, j_o);
                (a_e, f_t / j_in, a, fr)
            }
        };
        let (a_v, friction) = if compliant {
            let drive = t_spring - t_road;
            let fr = m.vehicle.friction_torque(w_v, drive, capacity, j_v);
            ((drive - fr) / j_v, fr)
        } else {
            (a_o, fr_o)
        };
        // Torques of the stuck clutches, from the bodies' equations.
        let t_c = if lock_stuck {
            f_e - j_e * a_e
        } else {
            t_c_slip
        };
        let tau_g = match stuck_r {
            Some(_) => tc.turbine_nm + t_c - slip_in - j_in * a_t,
            None => tau_off_slip,
        };
        let t_x = if compliant {
            t_spring
        } else {
            let into = match stuck_r {
                Some(rr) => rr * tau_g + slip_out,
                None => slip_out,
            };
            into - j_out * a_o
        };
        let rolling_share = if capacity > 0.0 {
            rf.rolling_n * r / capacity
        } else {
            0.0
        };
        let friction_power = friction * w_v;

        dy[idx::W_E] = a_e;
        dy[idx::W_G] = a_o;
        dy[idx::W_V] = a_v;
        dy[idx::PHI] = dphi;
        dy[idx::W_T] = a_t;
        dy[idx::X] = v;
        dy[idx::E_ENGINE] = t_e * w_e;
        dy[idx::E_CONVERTER] = tc.pump_nm * w_e - tc.turbine_nm * w_t;
        dy[idx::E_DAMPING] = damping_power;
        dy[idx::E_ROAD] = t_road * w_v + rolling_share * friction_power;
        dy[idx::E_BRAKE] = (1.0 - rolling_share) * friction_power;
        dy[idx::E_LIMITER] = if lock_stuck {
            0.0
        } else {
            (f_e - j_e * a_e) * w_e
        };
        dy[idx::FUEL] = fuel_rate;
        dy[idx::E_CLUTCH] = t_c * (w_e - w_t);
        dy[idx::E_SHIFT_CLUTCH] = tau_off_slip * (w_t - i_s * w_o) + tau_on * (w_t - r_on * w_o);
        dy[idx::E_ACCESSORY] = t_acc * w_e;
        dy[idx::E_TRANSMISSION] = t_pump * w_e + t_tx * w_t;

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
                acceleration_mps2: a_v * r,
                distance_m: y[idx::X],
                driveline_twist_rad: y[idx::PHI],
                friction_torque_nm: friction,
                fuel_rate_gps: fuel_rate,
                fuel_g: y[idx::FUEL],
                lockup_torque_nm: t_c,
                lockup_locked: lock_stuck,
                gear_clutch_nm: if released { tau_off_slip } else { tau_g } + 0.0,
                oncoming_clutch_nm: if released { tau_g } else { tau_on } + 0.0,
                shift_phase: phase,
            };
        }
    }

    /// Lock-up slip `w_e - w_t`, rad/s.
    fn lockup_slip(&self, y: &[f64; NX]) -> f64 {
        y[idx::W_E] - y[idx::W_T]
    }

    /// Slips `(s_off, s_on)` of the shift clutches, rad/s (zero without a shift).
    fn shift_slips(&self, y: &[f64; NX]) -> (f64, f64) {
        match &self.shift {
            Some(sh) => {
                let w_o = self.w_out(y);
                (y[idx::W_T] - sh.r_off * w_o, y[idx::W_T] - sh.r_on * w_o)
            }
            None => (0.0, 0.0),
        }
    }

    fn sample(&mut self, t: f64, y: &[f64; NX]) -> Sample {
        let mut dy = [0.0; NX];
        let mut s = Sample::default();
        self.eval(t, y, &mut dy, Some(&mut s));
        s
    }

    /// Holds the slipping clutches' directions to their slips at the start of a step.
    fn orient_clutches(&mut self, y: &[f64; NX]) -> bool {
        let mut changed = false;
        if self.m.lockup.is_some() {
            if let ClutchMode::Slipping { direction } = self.clutch {
                let slip = self.lockup_slip(y);
                if slip != 0.0 && slip.signum() != direction {
                    self.clutch = ClutchMode::Slipping {
                        direction: slip.signum(),
                    };
                    changed = true;
                }
            }
        }
        let (s_off, s_on) = self.shift_slips(y);
        if let Some(sh) = self.shift.as_mut() {
            if let ClutchMode::Slipping { direction } = sh.off {
                if s_off != 0.0 && s_off.signum() != direction {
                    sh.off = ClutchMode::Slipping {
                        direction: s_off.signum(),
                    };
                    changed = true;
                }
            }
            if s_on != 0.0 && s_on.signum() != sh.on_direction {
                sh.on_direction = s_on.signum();
                changed = true;
            }
        }
        changed
    }

    /// Ends the shift in progress at `t` in state `y` (the on-coming clutch sticks): the new
    /// gear is engaged, the state is put on the new gear's constraint, and the output-side
    /// inertia step (lumped gearboxes) is booked.
    fn complete_shift(&mut self, t: f64, y: &mut [f64; NX]) {
        if let Some(sh) = self.shift.take() {
            let w_o = self.w_out(y);
            let dj = self.m.j_out[sh.from - 1] - self.m.j_out[sh.to - 1];
            self.shift_j += 0.5 * dj * w_o * w_o;
            self.gear = sh.to;
            self.limit(y);
            self.completed = Some(Completed {
                t,
                record: sh.record,
                energy_j: y[idx::E_SHIFT_CLUTCH] - sh.loss0,
            });
        }
    }
}

impl OdeSystem<NX> for Plant<'_> {
    // Distance and the energy integrals are quadratures: the equations read w_e, w_g, w_v, phi
    // and w_t.
    const FEEDBACK: usize = 5;

    #[inline]
    fn rhs(&mut self, t: f64, y: &[f64; NX], dy: &mut [f64; NX]) {
        self.eval(t, y, dy, None);
    }

    #[inline]
    fn limit(&self, y: &mut [f64; NX]) {
        if let Some(rr) = self.stuck_ratio() {
            // A stuck gear clutch: the turbine turns with the output.
            y[idx::W_T] = rr * self.w_out(y);
        }
        if matches!(self.clutch, ClutchMode::Stuck) {
            // Stuck lock-up: the engine turns with the turbine.
            y[idx::W_E] = y[idx::W_T];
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

/// A clutch mode change found inside a step.
#[derive(Debug, Clone, Copy, PartialEq)]
enum ClutchEvent {
    /// The lock-up slip crosses zero.
    LockupSync,
    /// The stuck lock-up clutch cannot hold (or the engine would leave its speed range).
    LockupBreak,
    /// The off-going shift clutch cannot hold.
    OffgoingBreak,
    /// The on-coming shift clutch's slip crosses zero: the shift ends.
    OncomingSync,
}

/// Bisection on the continuous extension for the first sign change of `g` in `(t0, t1]`.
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

/// A zero crossing of a slip between two states (sign change or exact zero at the end).
fn crosses(s0: f64, s1: f64) -> bool {
    s0 != 0.0 && (s1 == 0.0 || s0.signum() != s1.signum())
}

/// Locates the earliest clutch mode change inside the last step and cuts the step there; the
/// caller takes the samples before it and then switches the mode with [`apply_event`].
fn find_event(plant: &mut Plant, stepper: &mut Stepper<NX>) -> Option<(f64, ClutchEvent)> {
    let (t0, y0) = stepper.previous();
    let (t0, y0) = (t0, *y0);
    let t1 = stepper.t();
    let y1 = *stepper.y();
    if t1 <= t0 {
        return None;
    }
    let lock_margin = |p: &mut Plant, t: f64, y: &[f64; NX]| {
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
    let off_margin = |p: &mut Plant, t: f64, y: &[f64; NX]| {
        let s = p.sample(t, y);
        let c_off = match &p.shift {
            Some(sh) => sh.plan.capacities(t, s.turbine_torque_nm).0,
            None => 0.0,
        };
        c_off - s.gear_clutch_nm.abs()
    };
    let mut best: Option<(f64, ClutchEvent)> = None;
    let mut consider = |t: f64, e: ClutchEvent| {
        if best.is_none_or(|(tb, _)| t < tb) {
            best = Some((t, e));
        }
    };
    if plant.m.lockup.is_some() {
        match plant.clutch {
            ClutchMode::Slipping { .. } => {
                let (s0, s1) = (plant.lockup_slip(&y0), plant.lockup_slip(&y1));
                if plant.lockup_ramp.at(t1) > 0.0 && crosses(s0, s1) {
                    let t = if s1 == 0.0 {
                        t1
                    } else {
                        locate(plant, stepper, t0, t1, |p, _, y| p.lockup_slip(y))
                    };
                    consider(t, ClutchEvent::LockupSync);
                }
            }
            ClutchMode::Stuck => {
                if lock_margin(plant, t1, &y1) < 0.0 {
                    consider(
                        locate(plant, stepper, t0, t1, lock_margin),
                        ClutchEvent::LockupBreak,
                    );
                }
            }
        }
    }
    if let Some(sh) = plant.shift {
        if sh.off == ClutchMode::Stuck && off_margin(plant, t1, &y1) < 0.0 {
            consider(
                locate(plant, stepper, t0, t1, off_margin),
                ClutchEvent::OffgoingBreak,
            );
        }
        let (s0, s1) = (plant.shift_slips(&y0).1, plant.shift_slips(&y1).1);
        if sh.released_from.is_none() && crosses(s0, s1) {
            let t = if s1 == 0.0 {
                t1
            } else {
                locate(plant, stepper, t0, t1, |p, _, y| p.shift_slips(y).1)
            };
            consider(t, ClutchEvent::OncomingSync);
        }
    }
    let (t_star, event) = best?;
    if t_star < t1 {
        stepper.truncate(plant, t_star);
    }
    Some((t_star, event))
}

/// Switches the clutch mode at the event `(t_star, event)` found by [`find_event`].
fn apply_event(plant: &mut Plant, stepper: &mut Stepper<NX>, t_star: f64, event: ClutchEvent) {
    let mut y = *stepper.y();
    match event {
        ClutchEvent::LockupSync => {
            // Stick if the clutch can hold what keeping the sides together needs.
            plant.clutch = ClutchMode::Stuck;
            plant.limit(&mut y);
            let need = plant.sample(t_star, &y).lockup_torque_nm;
            if need.abs() > plant.lockup_ramp.at(t_star) {
                plant.clutch = ClutchMode::Slipping {
                    direction: need.signum(),
                };
            } else {
                stepper.set_state(y);
            }
        }
        ClutchEvent::LockupBreak => {
            let need = plant.sample(t_star, &y).lockup_torque_nm;
            plant.clutch = ClutchMode::Slipping {
                direction: need.signum(),
            };
        }
        ClutchEvent::OffgoingBreak => {
            let need = plant.sample(t_star, &y).gear_clutch_nm;
            if let Some(sh) = plant.shift.as_mut() {
                sh.off = ClutchMode::Slipping {
                    direction: need.signum(),
                };
            }
        }
        ClutchEvent::OncomingSync => {
            let s = plant.sample(t_star, &y);
            let release = match plant.shift {
                Some(sh) if !sh.plan.up => sh.plan.capacities(t_star, s.turbine_torque_nm).0,
                _ => 0.0,
            };
            match plant.shift.as_mut() {
                Some(sh) if release > 0.0 => {
                    // A downshift: the on-coming clutch sticks and the off-going one hands its
                    // torque over within the torque-phase time.
                    sh.released_from = Some((t_star, release));
                    sh.off = ClutchMode::Slipping {
                        direction: (sh.r_on - sh.r_off).signum(),
                    };
                    plant.limit(&mut y);
                }
                _ => plant.complete_shift(t_star, &mut y),
            }
            stepper.set_state(y);
        }
    }
    stepper.invalidate();
}

/// Largest number of shift records open at once (in progress or in their jerk window).
const OPEN_RECORDS: usize = 4;

/// How long after a shift its jerk is still watched, s.
const JERK_WINDOW_S: f64 = 0.5;

/// A shift being recorded: its event, and when it ended (NaN while in progress).
#[derive(Debug, Clone, Copy)]
struct ShiftRecord {
    event: ShiftEvent,
    end_s: f64,
}

/// Running extremes over the samples, and the shift records with their jerk.
struct Tracker<'r, R: Recorder + ?Sized> {
    rec: &'r mut R,
    max_speed: f64,
    max_rpm: f64,
    count: usize,
    /// Previous sample's (time, acceleration).
    last: Option<(f64, f64)>,
    /// Open shift records (ring by id).
    open: [Option<(usize, ShiftRecord)>; OPEN_RECORDS],
    next_id: usize,
}

impl<R: Recorder + ?Sized> Tracker<'_, R> {
    fn push(&mut self, s: &Sample) {
        self.max_speed = self.max_speed.max(s.vehicle_speed_mps);
        self.max_rpm = self.max_rpm.max(s.engine_speed_rpm);
        self.count += 1;
        if let Some((t0, a0)) = self.last {
            let dt = s.time_s - t0;
            if dt > 0.0 {
                let jerk = ((s.acceleration_mps2 - a0) / dt).abs();
                for (_, r) in self.open.iter_mut().flatten() {
                    if s.time_s > r.event.time_s
                        && (r.end_s.is_nan() || s.time_s <= r.end_s + JERK_WINDOW_S)
                        && jerk > r.event.peak_jerk_mps3
                    {
                        r.event.peak_jerk_mps3 = jerk;
                    }
                }
            }
        }
        self.last = Some((s.time_s, s.acceleration_mps2));
        self.rec.sample(s);
        self.flush(s.time_s);
    }

    /// Opens a record; returns its id.
    fn open(&mut self, event: ShiftEvent) -> usize {
        let id = self.next_id;
        self.next_id += 1;
        let slot = id % OPEN_RECORDS;
        if let Some((_, r)) = self.open[slot].take() {
            self.rec.shift(&r.event);
        }
        self.open[slot] = Some((
            id,
            ShiftRecord {
                event,
                end_s: f64::NAN,
            },
        ));
        id
    }

    /// Ends record `id` at `t` with the clutch energy.
    fn close(&mut self, id: usize, t: f64, energy_j: f64) {
        if let Some((i, r)) = self.open[id % OPEN_RECORDS].as_mut() {
            if *i == id {
                r.end_s = t;
                r.event.duration_s = t - r.event.time_s;
                r.event.clutch_energy_j = energy_j;
            }
        }
    }

    /// Sends the records whose jerk window has passed at `t`, oldest first.
    fn flush(&mut self, t: f64) {
        loop {
            let oldest = self
                .open
                .iter()
                .flatten()
                .filter(|(_, r)| t > r.end_s + JERK_WINDOW_S)
                .map(|(i, _)| *i)
                .min();
            let Some(id) = oldest else { break };
            if let Some((_, r)) = self.open[id % OPEN_RECORDS].take() {
                self.rec.shift(&r.event);
            }
        }
    }

    /// Sends every open record (the end of the run); one still in progress lasts until `t`.
    fn finish(&mut self, t: f64) {
        let mut recs: Vec<(usize, ShiftRecord)> =
            self.open.iter_mut().filter_map(Option::take).collect();
        recs.sort_by_key(|(i, _)| *i);
        for (_, mut r) in recs {
            if r.end_s.is_nan() {
                r.event.duration_s = t - r.event.time_s;
            }
            self.rec.shift(&r.event);
        }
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
    let adaptive = cfg.solver.is_adaptive();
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
    let overspeed_rpm = crate::control::shift::overspeed_limit_rpm(&cfg.engine);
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
        shift: None,
        shift_j: 0.0,
        completed: None,
        temp_c: cfg.engine.thermal.as_ref().map(|t| t.initial_temp_c),
        fuel_at_tick_g: 0.0,
    };
    // The turbine starts on the initial gear's constraint.
    plant.limit(&mut y0);
    let (ke0, se0) = model.stored_energy(&y0, plant.gear);
    let mut stepper = Stepper::new(cfg.solver.clone(), 0.0, y0).map_err(|e| e.within("solver"))?;
    let mut shift_count = 0;

    rec.begin(n_samples);
    let mut out = Tracker {
        rec,
        max_speed: f64::NEG_INFINITY,
        max_rpm: f64::NEG_INFINITY,
        count: 0,
        last: None,
        open: [None; OPEN_RECORDS],
        next_id: 0,
    };
    let eps = 1e-9;
    let sample_time = |k: usize| k as f64 * sp;
    let events = model.lockup.is_some() || model.shift_clutches.is_some();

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
        // The shift clutches' capacity profiles have kinks at the end of the torque phase and
        // at the forced synchronisation: land on them.
        let t_kink = match &plant.shift {
            Some(sh) => match sh.released_from {
                Some((t_sync, _)) => sh.plan.release_end(t_sync),
                None => sh
                    .plan
                    .kinks()
                    .into_iter()
                    .find(|&k| k > stepper.t() + eps)
                    .unwrap_or(f64::INFINITY),
            },
            None => f64::INFINITY,
        };
        let seg_end = t_tick.min(t_bp).min(t_drv).min(t_kink).min(duration);
        plant.left_at = seg_end;
        loop {
            if events && plant.orient_clutches(stepper.y()) {
                stepper.invalidate();
            }
            let mut end = stepper.step(&mut plant, seg_end)?;
            let event = if events {
                find_event(&mut plant, &mut stepper)
            } else {
                None
            };
            if event.is_some() {
                end = StepEnd::Advanced;
            }
            let t_new = stepper.t();
            // Samples inside the step, in the mode it was taken in.
            while next_sample < n_samples && sample_time(next_sample) < t_new - eps {
                let ts = sample_time(next_sample);
                let y = stepper.dense(&mut plant, ts);
                out.push(&plant.sample(ts, &y));
                next_sample += 1;
            }
            if let Some((t_star, e)) = event {
                apply_event(&mut plant, &mut stepper, t_star, e);
            }
            if let Some(end) = plant.shift.and_then(|sh| {
                sh.released_from
                    .map(|(t_sync, _)| sh.plan.release_end(t_sync))
            }) {
                if stepper.t() >= end - eps {
                    let mut y = *stepper.y();
                    let t = stepper.t();
                    plant.complete_shift(t, &mut y);
                    stepper.set_state(y);
                }
            }
            if let Some(c) = plant.completed.take() {
                out.close(c.record, c.t, c.energy_j);
                if model.lockup.is_some() {
                    // The lock-up schedule counts its delay from the end of the shift.
                    lockup.shifted(c.t);
                    plant.lockup_ramp = lockup.ramp;
                }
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
            // --- cars hook: the engine warms with the fuel burnt since the last tick ---
            if let (Some(th), Some(f), Some(temp)) = (
                cfg.engine.thermal.as_ref(),
                cfg.engine.fuel.as_ref(),
                plant.temp_c,
            ) {
                let next = th.warmed(
                    temp,
                    y[idx::FUEL] - plant.fuel_at_tick_g,
                    f.lower_heating_value_mj_per_kg,
                );
                plant.fuel_at_tick_g = y[idx::FUEL];
                if next != temp {
                    plant.temp_c = Some(next);
                    stepper.invalidate();
                }
            }
            let throttle = match plant.command {
                Some((thr, _)) => thr,
                None => {
                    let mut h = plant.hints.throttle;
                    scenario.throttle_pct.eval(seg_end, false, &mut h)
                }
            };
            let speed = y[idx::W_V] * cfg.vehicle.wheel_radius_m;
            let desired = match prescribed(seg_end) {
                Some(g) => g,
                None => {
                    // cars hook: overspeed protection (control::shift::tick_protected), in
                    // gear only (during a shift the engine speed belongs to neither gear).
                    if plant.shift.is_none() && ctrl.gear() == plant.gear {
                        ctrl.tick_protected(
                            &cfg.shift,
                            throttle,
                            speed,
                            rad_s_to_rpm(y[idx::W_E]),
                            &cfg.gearbox.ratios,
                            overspeed_rpm,
                        );
                    } else {
                        ctrl.tick(&cfg.shift, throttle, speed);
                    }
                    ctrl.gear()
                }
            };
            if plant.shift.is_none() && desired != plant.gear {
                let (from, to) = (plant.gear, desired);
                shift_count += 1;
                if model.lockup.is_some() {
                    lockup.shifted(seg_end);
                    plant.lockup_ramp = lockup.ramp;
                    plant.clutch = ClutchMode::Slipping { direction: 0.0 };
                }
                let mut event = ShiftEvent {
                    time_s: seg_end,
                    duration_s: 0.0,
                    clutch_energy_j: 0.0,
                    peak_jerk_mps3: 0.0,
                    from_gear: from,
                    to_gear: to,
                    vehicle_speed_mps: speed,
                    throttle_pct: throttle,
                };
                let mut y = y;
                let w_o = plant.w_out(&y);
                match &model.shift_clutches {
                    Some(p) => {
                        let carried = plant.sample(seg_end, &y).gear_clutch_nm;
                        let (r_off, r_on) =
                            (model.overall_ratio[from - 1], model.overall_ratio[to - 1]);
                        let record = out.open(event);
                        plant.shift = Some(ActiveShift {
                            from,
                            to,
                            r_off,
                            r_on,
                            plan: ShiftPlan::new(p, seg_end, carried, w_o, r_off, r_on, model.j_in),
                            off: ClutchMode::Stuck,
                            on_direction: (y[idx::W_T] - r_on * w_o).signum(),
                            released_from: None,
                            loss0: y[idx::E_SHIFT_CLUTCH],
                            record,
                        });
                        if (y[idx::W_T] - r_on * w_o).abs() < 1e-9 {
                            // Nothing to synchronise (the output stands still).
                            plant.complete_shift(seg_end, &mut y);
                            if let Some(c) = plant.completed.take() {
                                out.close(c.record, c.t, c.energy_j);
                            }
                        }
                    }
                    None => {
                        // An instant ratio change: w_g is continuous, the turbine speed jumps,
                        // and the kinetic energy the turbine side loses,
                        // J_in (r_old^2 - r_new^2) w_g^2 / 2 (plus any output-side step), is
                        // what the shift takes away.
                        let (ke_a, _) = model.stored_energy(&y, from);
                        plant.gear = to;
                        plant.limit(&mut y);
                        let (ke_b, _) = model.stored_energy(&y, to);
                        plant.shift_j += ke_a - ke_b;
                        event.clutch_energy_j = ke_a - ke_b;
                        let id = out.open(event);
                        out.close(id, seg_end, ke_a - ke_b);
                    }
                }
                stepper.set_state(y);
            } else if let (Some(lp), None) = (&model.lockup, &plant.shift) {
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
        let y = *stepper.y();
        while next_sample < n_samples && sample_time(next_sample) <= seg_end + eps {
            out.push(&plant.sample(sample_time(next_sample), &y));
            next_sample += 1;
        }
        if seg_end >= duration - eps {
            break;
        }
    }
    out.finish(duration);

    let y = *stepper.y();
    let (ke1, se1) = model.stored_energy(&y, plant.gear);
    let fuel_energy_j = cfg.engine.fuel.as_ref().map_or(0.0, |f| {
        y[idx::FUEL] / 1000.0 * f.lower_heating_value_mj_per_kg * 1e6
    });
    let energy = EnergyAudit {
        fuel_energy_j,
        engine_work_j: y[idx::E_ENGINE],
        kinetic_j: ke1 - ke0,
        spring_j: se1 - se0,
        converter_loss_j: y[idx::E_CONVERTER],
        driveline_damping_j: y[idx::E_DAMPING],
        road_load_j: y[idx::E_ROAD],
        brake_j: y[idx::E_BRAKE],
        shift_j: plant.shift_j,
        limiter_j: y[idx::E_LIMITER] + plant.clamp_j,
        clutch_j: y[idx::E_CLUTCH],
        shift_clutch_j: y[idx::E_SHIFT_CLUTCH],
        accessory_j: y[idx::E_ACCESSORY],
        transmission_j: y[idx::E_TRANSMISSION],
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
