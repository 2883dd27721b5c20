//! The simulation loop: the plant's equations, the controller ticks, events and recording.
//!
//! States (`[f64; NX]`, SI):
//!
//! ```text
//! 0 w_e   engine + pump speed              9 W_e   engine work
//! 1 w_g   gearbox output (wheel side)     10 W_tc  converter loss
//! 2 w_v   wheel speed                     11 W_d   damping loss
//! 3 phi   driveline twist                 12 W_r   road-load work
//! 4 w_t   turbine speed                   13 W_br  brake work
//! 5 I     driver's error integral, m      14 W_lim limiter work
//! 6 v     body speed (tyre model only)    15 m_f   fuel burnt, g
//! 7 kappa tyre slip (tyre model only)     16 W_cl  lock-up clutch loss
//! 8 x     distance                        17 W_sc  shift clutch loss
//!                                         18 W_ty  tyre slip loss (tyre model only)
//!                                        19 W_acc accessory loss
//!                                        20 W_tx  transmission pump, spin and mesh loss
//! ```
//!
//! Without a tyre model the three tyre states stay zero and are left out of the integration
//! and its error norm, so such runs are exactly those of a model without them.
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
//! With a `[tyre]` table ([`tyre`](crate::powertrain::tyre)) wheels and body part: `w_v` is
//! the wheels' speed (inertia `J_5`) and the body's speed `v` is a state of its own,
//!
//! ```text
//! J_5 dw_v/dt = T_x - T_f - F_x r_w,   m dv/dt = F_x - F_a - F_g,   dx/dt = v
//! F_x = mu(kappa) F_z,  sigma dkappa/dt = (w_v r_w - v) - max(|v|, v_min) kappa
//! ```
//!
//! A stuck clutch joins the bodies on its two sides into one (their speeds in the clutch's
//! ratio); its torque is then the one that keeps them together, found from the joined body's
//! acceleration. In gear the gear's clutch is stuck (`w_t = r w_g`); a slipping clutch
//! transmits its capacity in the direction of its slip. Stick-slip changes, the off-going
//! clutch's break-away and the on-coming clutch's synchronisation are state events: each clutch
//! element ([`FrictionClutch`]) names its root functions, the solver locates their first zero
//! inside the step (bisection on the continuous extension, [`StepEnd::Root`]) and cuts the step
//! there, and the element changes its mode.
//!
//! Fast modes: with an adaptive method the driveline's twist and the tyre's slip are replaced by
//! their quasi-steady values while they have settled (`Plant::reduced`): `w_g = w_v`, `phi` held,
//! one body `J_in r^2 + J_out + J_5 + m r_w^2` whose driveline (wheels, gearbox, turbine) runs
//! ahead of the body by the quasi-steady slip, `w_v r_w = v + |v| kappa_qs`, with `kappa_qs =
//! mu^-1(F_x / F_z)` of the force `F_x = m a + F_a + F_g` the body needs; the slip loss is
//! `F_x (w_v r_w - v)`. The lead is held over a step and renewed at its start and when it has
//! moved by 4 mm/s (an event). The run enters the reduced states after a settled step if the
//! reduced solution starts within 15 N m of traction torque and 0.03 m/s^2 of the full one
//! (the body keeps its speed, the driveline's sides join keeping momentum, the energy steps
//! booked as damping and tyre slip) and leaves them at a shift's start, at lock-up clutch
//! events and releases, when the tyre needs 0.6 of its peak friction and when the body slows to
//! the tyre's `v_min` (located events), with `phi = T_x / k_d` and `kappa = kappa_qs` (the full
//! states start on the reduced solution) and the energy steps booked against the same losses,
//! so the audit closes.
//!
//! A held car at rest (adaptive methods, a compliant driveline or a tyre, stick-slip friction at
//! standstill): when the driver holds the car and its body's speed crosses zero (a located
//! event; at once when it is held standing still), the wheels, the driveline's output, the
//! turbine in gear and the body are put exactly at rest, `w_v = w_g = w_t = v = 0` (their
//! kinetic energy, the ring of the stop, booked as brake work), and the fast modes are reduced
//! on that state: the brake's static friction holds the joined driveline (`T_f = T_d` while
//! `|T_d| <= R`), so `dw_v/dt = 0` exactly, `phi` and `kappa` are held and only the engine
//! against the stalled converter moves. The car leaves rest (back to the full states, `phi =
//! T_x / k_d`, `kappa = kappa_qs`) when the driver lets go, or when the wheels break away
//! (`|w_v r_w|` reaches 1 mm/s: the drive exceeds the friction). Without it the held body
//! rocks on the tyre's relaxation spring (`sigma dkappa/dt = -v - v_min kappa`, damping
//! `v_min / (2 sigma)` = 1.25 1/s, about 2.7 Hz) and the driveline rings against the held
//! wheel for 3-5 s after every stop, which the error test resolved with some 100 steps a stop.
//!
//! The loop (`Run`): the shift controller and the lock-up schedule tick every `T_c` seconds
//! (`t = k T_c`), the cycle driver's standstill decision every `T_d`. The integrator lands
//! exactly on every input jump (and, when adaptive, every input kink) and on the end. After each
//! accepted step the ticks inside it are evaluated on its continuous extension; a tick whose
//! decision changes nothing costs no stop, and the step is cut at the first one that does
//! (with a fixed-step method the steps land on every tick instead). The driver's ticks while the
//! car is not held and the trace stays above standstill over the step decide nothing whatever
//! the state: they are passed over at once, from the trace alone. A gear change starts at the
//! tick that decides it: instantly (the benchmark) or as a clutch-to-clutch shift that ends when
//! the on-coming clutch sticks. Output samples at `t = k * sample_period` are taken from the
//! step that contains them (the continuous extension between steps); a sample on a tick is taken
//! after the tick. Samples go to a
//! [`Sink`] (every [`Recorder`] is one); the loop itself owns no I/O and allocates nothing per
//! step. A sink may stop the run at a sample: the step is cut back to that sample's time and
//! the run ends there, its summary (energy audit, fuel, open shift records) taken at that
//! time, as if the run had been that long.

use crate::analysis::EnergyAudit;
use crate::config::VehicleConfig;
use crate::control::driver::{self, DriverParams, DriverView};
use crate::control::lockup::{Lockup, LockupParams, Ramp};
use crate::control::shift::{ShiftController, ShiftParams};
use crate::error::ParamError;
use crate::powertrain::clutch::{slipping_torque, ClutchMode, ClutchRoot, FrictionClutch};
use crate::powertrain::driveline::Driveline;
use crate::powertrain::engine::Engine;
use crate::powertrain::shift_clutch::{ShiftClutchParams, ShiftPlan};
use crate::powertrain::torque_converter::{ConverterHints, ConverterTorques, TorqueConverter};
use crate::powertrain::tyre::TyreParams;
use crate::scenario::cycle::Cycle;
use crate::scenario::{Interpolation, Scenario, Signal};
use crate::solver::{OdeSystem, RootKind, SolverError, SolverStats, StepEnd, Stepper};
use crate::table::{Hint2d, RowHit, RowInverse};
use crate::units::{rad_s_to_rpm, rpm_to_rad_s};
use crate::vehicle::Vehicle;

/// Number of integrated states.
pub const NX: usize = 21;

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
    /// The driver's integral of the speed error, m (drive-cycle runs; 0 otherwise).
    pub const DRIVER_I: usize = 5;
    /// Body speed, m/s (with a tyre model; 0 and unused otherwise, the body then moves with
    /// the wheels).
    pub const V_B: usize = 6;
    /// Tyre slip ratio (with a tyre model, relaxation-length lag; 0 and unused otherwise).
    pub const KAPPA: usize = 7;
    /// Distance, m.
    pub const X: usize = 8;
    /// Engine work, J.
    pub const E_ENGINE: usize = 9;
    /// Converter loss, J.
    pub const E_CONVERTER: usize = 10;
    /// Damping loss, J.
    pub const E_DAMPING: usize = 11;
    /// Road-load work, J.
    pub const E_ROAD: usize = 12;
    /// Brake work, J.
    pub const E_BRAKE: usize = 13;
    /// Limiter work, J.
    pub const E_LIMITER: usize = 14;
    /// Fuel burnt, g.
    pub const FUEL: usize = 15;
    /// Lock-up clutch loss, J.
    pub const E_CLUTCH: usize = 16;
    /// Shift clutch loss, J.
    pub const E_SHIFT_CLUTCH: usize = 17;
    /// Tyre slip loss, J (with a tyre model; 0 otherwise).
    pub const E_TYRE: usize = 18;
    /// Accessory loss, J (losses module).
    pub const E_ACCESSORY: usize = 19;
    /// Transmission pump, spin and gear-mesh loss, J (losses module).
    pub const E_TRANSMISSION: usize = 20;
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
    /// The engine's torque map read backwards along the throttle (the driver's throttle for a
    /// torque).
    torque_inverse: RowInverse,
    /// Turbine-side inertia `J_in`.
    j_in: f64,
    /// Output-side inertia `J_out` per gear (wheel side).
    j_out: Vec<f64>,
    /// Clutch-to-clutch shifts.
    shift_clutches: Option<ShiftClutchParams>,
    /// In gear: the inertia of the body holding the output, `J_in r^2 + J_out` (+ `J_v` when
    /// rigid), and its inverse, per gear.
    in_gear_inertia: Vec<(f64, f64)>,
    /// The driven axle's tyre (none: wheels and body move as one).
    tyre: Option<TyreParams>,
    /// Inertia on the wheel speed `w_v`: `J_v` without a tyre model, `J_5` with one.
    j_wheel: f64,
    /// [`Model::in_gear_inertia`] with the fast modes reduced (rigid driveline, wheels and
    /// body as one, `J_v = J_5 + m r_w^2`).
    in_gear_inertia_rigid: Vec<(f64, f64)>,
    /// `J_5 + m r_w^2`: wheels and body as one.
    j_rigid: f64,
    /// How the fast modes are integrated.
    fast_modes: FastModes,
    /// The car has only the rigid plant's states (see `simulation::reduced`).
    rigid_plant: bool,
    /// The converter's drive torque ratio at the coupling point, `TR(1)`: the driver's
    /// feed-forward gain at and beyond it (`control/driver.rs`).
    coupling_torque_ratio: f64,
}

/// How the fast modes of a compliant driveline and a tyre are integrated.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum FastModes {
    /// Replaced by their quasi-steady values while nothing excites them (see
    /// [`crate::simulation`], "Fast modes"): fewer steps, at the error stated there; the
    /// switches are consistent (no output steps by more than the stated tolerances).
    Reduced,
    /// Always integrated as states (the default: the faithful model).
    #[default]
    Full,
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
        let j_wheel = match config.tyre {
            Some(_) => config.vehicle.wheel_inertia_kgm2,
            None => config.vehicle.inertia(),
        };
        let j_v = if compliance.is_some() { 0.0 } else { j_wheel };
        let in_gear_inertia = (1..=n)
            .map(|i| {
                let r = g.overall_ratio(i);
                let j = j_in * r * r + config.output_inertia_kgm2(i) + j_v;
                (j, 1.0 / j)
            })
            .collect();
        let j_rigid = config.vehicle.inertia();
        let in_gear_inertia_rigid = (1..=n)
            .map(|i| {
                let r = g.overall_ratio(i);
                let j = j_in * r * r + config.output_inertia_kgm2(i) + j_rigid;
                (j, 1.0 / j)
            })
            .collect();
        Ok(Model {
            torque_inverse: RowInverse::new(&config.engine.torque_map_nm),
            rigid_plant: Model::has_rigid_plant(&config),
            coupling_torque_ratio: config.converter.torque_ratio.eval(1.0),
            in_gear_inertia,
            in_gear_inertia_rigid,
            j_rigid,
            fast_modes: FastModes::Full,
            tyre: config.tyre.clone(),
            j_wheel,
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

    /// The same model with its fast modes integrated as `modes` says (default
    /// [`FastModes::Full`]).
    pub fn with_fast_modes(mut self, modes: FastModes) -> Self {
        self.fast_modes = modes;
        self
    }

    /// Whether the model has fast modes that may be reduced: a compliant driveline or a tyre,
    /// integrated by an adaptive method (a fixed step gains nothing from the reduction).
    /// Whether a held car comes to rest exactly (see [`plant::Plant::come_to_rest`]): an adaptive
    /// method, a compliant driveline or a tyre (whose modes would ring at rest) and the
    /// brake's stick-slip friction at standstill.
    fn rest_reducible(&self) -> bool {
        self.config.solver.is_adaptive()
            && (self.compliance.is_some() || self.tyre.is_some())
            && self.vehicle.stick_band_mps().is_some()
    }

    fn reducible(&self) -> bool {
        self.fast_modes == FastModes::Reduced
            && self.config.solver.is_adaptive()
            && (self.compliance.is_some() || self.tyre.is_some())
    }

    /// What the driver sees at `t` in state `y` in gear `gear`, with the converter's torques
    /// `tc` (drive-cycle runs).
    #[allow(clippy::too_many_arguments)]
    fn driver_view(
        &self,
        p: &DriverParams,
        speed: &Signal,
        t: f64,
        y: &[f64; NX],
        gear: usize,
        tc: &ConverterTorques,
        hints: &mut Hints,
    ) -> DriverView {
        let r = self.vehicle.params.wheel_radius_m;
        let v = self.body_speed(y);
        // The stages and Jacobian columns at one time share the trace's values.
        let (target, ahead) = match hints.trace_at {
            Some((k, target, ahead)) if k == t.to_bits() => (target, ahead),
            _ => {
                let target = speed.eval(t, false, &mut hints.target);
                let ahead = speed.eval(t + p.look_ahead_s, false, &mut hints.ahead);
                hints.trace_at = Some((t.to_bits(), target, ahead));
                (target, ahead)
            }
        };
        let i_s = self.overall_ratio[gear - 1];
        let w_e = y[idx::W_E];
        // The feed-forward's torque ratio (`control/driver.rs`): the converter's `T_t / T_b`
        // below the coupling point, `TR(1)` at and beyond it, continuous through SR = 1.
        let tr = if tc.speed_ratio < 1.0 && tc.pump_nm.abs() > 1e-9 {
            tc.turbine_nm / tc.pump_nm
        } else {
            self.coupling_torque_ratio
        };
        let coast = self.engine.closed_torque(w_e, &mut hints.coast) * tr * i_s;
        let rf = self.vehicle.road_forces(v, 0.0);
        let j_total = self.gearbox_inertia[gear - 1] + self.vehicle.inertia;
        DriverView {
            speed_mps: v,
            target_mps: target,
            target_ahead_mps: ahead,
            effective_mass_kg: j_total / (r * r),
            road_force_n: rf.drag_n + rf.grade_n + rf.rolling_n * v.signum().max(0.0),
            wheel_radius_m: r,
            torque_gain: tr * i_s,
            coast_wheel_torque_nm: coast,
        }
    }

    /// The body's speed, m/s: its own state with a tyre model, else the wheels' rim speed.
    #[inline(always)]
    fn body_speed(&self, y: &[f64; NX]) -> f64 {
        match self.tyre {
            Some(_) => y[idx::V_B],
            None => y[idx::W_V] * self.vehicle.params.wheel_radius_m,
        }
    }

    /// The grip-limited launch acceleration on the level (no drag), m/s^2; `None` without a
    /// tyre model.
    pub fn grip_limit_mps2(&self) -> Option<f64> {
        let g = self.vehicle.params.gravity_mps2;
        self.tyre.as_ref().map(|t| t.launch_limit_mps2(g))
    }

    /// Kinetic plus spring energy of a state in gear `gear` (the off-going gear in a shift), J.
    fn stored_energy(&self, y: &[f64; NX], gear: usize) -> (f64, f64) {
        let ke = 0.5 * self.engine.inertia * y[idx::W_E] * y[idx::W_E]
            + 0.5 * self.j_in * y[idx::W_T] * y[idx::W_T]
            + 0.5 * self.j_out[gear - 1] * y[idx::W_G] * y[idx::W_G]
            + 0.5 * self.j_wheel * y[idx::W_V] * y[idx::W_V]
            + match self.tyre {
                Some(_) => 0.5 * self.vehicle.params.mass_kg * y[idx::V_B] * y[idx::V_B],
                None => 0.0,
            };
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
    throttle_from(&RowInverse::new(map), n_rpm, torque, &mut 0)
}

/// [`invert_throttle`] on the map read backwards ([`RowInverse`], built once), with the
/// column segment in `col_hint`.
#[inline]
fn throttle_from(inverse: &RowInverse, n_rpm: f64, torque: f64, col_hint: &mut usize) -> f64 {
    match inverse.solve(n_rpm, torque, col_hint) {
        RowHit::Below => inverse.first_row().max(0.0),
        RowHit::Above => inverse.last_row().min(100.0),
        RowHit::Inside(u) => u,
    }
}

mod cosim;
mod events;
mod plant;
mod records;
mod reduced;
mod run;

pub use cosim::{CoSim, CoSimState, InputRange, Inputs, BRAKE_RANGE, GRADE_RANGE, THROTTLE_RANGE};
use plant::Hints;
use records::TraceRecorder;
pub use records::{
    signal_info, Flow, MemoryRecorder, NullRecorder, Recorder, Sample, SampleGetter, ShiftEvent,
    SignalInfo, Sink, SinkError, StopWhen, DERIVED_SIGNALS, SAMPLE_COLUMNS, SAMPLE_COLUMN_COUNT,
    SIGNALS, SIGNAL_COLUMNS,
};
use run::run;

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
    /// Simulated time, s (where the sink stopped the run, when it did).
    pub duration_s: f64,
    /// The sink stopped the run ([`Flow::Stop`]) before its end.
    pub stopped: bool,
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
    /// L/100 km; NaN (`null` in JSON) over less than [`MIN_FUEL_DISTANCE_M`].
    #[serde(serialize_with = "finite_or_null")]
    pub l_per_100km: f64,
    /// US miles per gallon; NaN (`null`) as `l_per_100km`.
    #[serde(serialize_with = "finite_or_null")]
    pub mpg_us: f64,
    /// g CO2 per km; NaN (`null`) as `l_per_100km`.
    #[serde(serialize_with = "finite_or_null")]
    pub co2_g_per_km: f64,
    /// Chemical energy of the fuel (lower heating value), J.
    pub fuel_energy_j: f64,
    /// Mean engine efficiency: engine work / fuel energy; NaN (`null`) when no fuel was burnt.
    #[serde(serialize_with = "finite_or_null")]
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
    /// L/100 km; NaN (`null` in JSON) over less than [`MIN_FUEL_DISTANCE_M`].
    #[serde(serialize_with = "finite_or_null")]
    pub l_per_100km: f64,
}

/// The shortest distance over which a run's or phase's fuel per distance (L/100 km, mpg, g CO2
/// per km) is given, m: over less (a car held at rest, one that never moved off) the figure is
/// NaN, `null` in `summary.json`, rather than a division by (almost) nothing.
pub const MIN_FUEL_DISTANCE_M: f64 = 1.0;

/// A figure that may be undefined (NaN: fuel per distance over no distance) as JSON writes it:
/// the number, or `null`.
fn finite_or_null<S: serde::Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
    if v.is_finite() {
        s.serialize_f64(*v)
    } else {
        s.serialize_none()
    }
}

/// L/100 km from litres and metres (NaN over less than [`MIN_FUEL_DISTANCE_M`]).
fn l_per_100km(litres: f64, metres: f64) -> f64 {
    if metres >= MIN_FUEL_DISTANCE_M {
        litres / (metres / 1e5)
    } else {
        f64::NAN
    }
}

/// US mpg from L/100 km (235.214583 = 100 km/L in mpg).
fn mpg(l100: f64) -> f64 {
    235.214_583_333_333_34 / l100
}

impl PhaseFuel {
    /// The fuel `fuel_g` over `distance_m` of the phase `name`.
    pub fn new(
        p: &crate::powertrain::engine::FuelParams,
        name: String,
        fuel_g: f64,
        distance_m: f64,
    ) -> Self {
        PhaseFuel {
            name,
            fuel_g,
            distance_m,
            l_per_100km: l_per_100km(fuel_g / 1000.0 / p.density_kg_per_l, distance_m),
        }
    }
}

impl FuelSummary {
    /// The summary of `fuel_g` over `distance_m` with engine work `work` J (no phases).
    pub fn new(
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
            co2_g_per_km: if distance_m >= MIN_FUEL_DISTANCE_M {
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

impl FuelSummary {
    /// FTP-75: sets the EPA bag-weighted result when the phases hold `bag1`..`bag3`.
    pub fn weigh_ftp75(&mut self, p: &crate::powertrain::engine::FuelParams) {
        let bag = |n: &str| self.phases.iter().find(|x| x.name == n).cloned();
        if let (Some(b1), Some(b2), Some(b3)) = (bag("bag1"), bag("bag2"), bag("bag3")) {
            let cold = (b1.fuel_g + b2.fuel_g) / (b1.distance_m + b2.distance_m);
            let hot = (b3.fuel_g + b2.fuel_g) / (b3.distance_m + b2.distance_m);
            let g_per_m = 0.43 * cold + 0.57 * hot;
            let l100 = g_per_m * 1e5 / 1000.0 / p.density_kg_per_l;
            // A car that did not move through the bags has no weighted figure.
            if l100.is_finite() {
                self.ftp75_weighted_l_per_100km = Some(l100);
                self.ftp75_weighted_mpg_us = Some(mpg(l100));
            }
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
    /// The sink failed (e.g. an output could not be written).
    #[error(transparent)]
    Sink(#[from] SinkError),
}

// By hand rather than `#[from]`: the message already contains the solver's, so the error has no
// separate source (a printed chain would repeat it).
impl From<SolverError> for SimError {
    fn from(e: SolverError) -> Self {
        SimError::Solver(e)
    }
}

/// Runs `scenario` on `model`, sending samples and shifts to `rec` (any [`Sink`]: a
/// [`Recorder`], or one that may stop the run early).
pub fn simulate<R: Sink + ?Sized>(
    model: &Model,
    scenario: &Scenario,
    opts: &RunOptions,
    rec: &mut R,
) -> Result<RunResult, SimError> {
    run(model, scenario, None, opts, rec)
}

/// Drives `cycle` on `model` with the configuration's driver, sending samples and shifts to
/// `rec`. The result's `trace` tells how well the trace was followed.
pub fn simulate_cycle<R: Sink + ?Sized>(
    model: &Model,
    cycle: &Cycle,
    opts: &RunOptions,
    rec: &mut R,
) -> Result<RunResult, SimError> {
    simulate_cycle_with_gears(model, cycle, None, opts, rec)
}

/// As [`simulate_cycle`], with the gear prescribed by `gear` (a `previous`-interpolated
/// signal of whole gear numbers) instead of the shift map when it is given.
pub fn simulate_cycle_with_gears<R: Sink + ?Sized>(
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
        band_hints: [0; 3],
        band_start: 0,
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
        fuel.weigh_ftp75(p);
    }
    Ok(result)
}

#[cfg(test)]
mod tests;

/// Test support: the issue's rule for two runs of one cycle to agree shift by shift.
#[cfg(test)]
pub(crate) mod shift_agreement {
    use super::MemoryRecorder;

    /// UDDS's knife-edge pair, `(time s, from, to)`: the 2-3 upshift at 1227.28 s fires only if
    /// the wheel speed at that tick is above the 2-3 line at closed throttle (9.358334 m/s),
    /// which it passes at -0.54 m/s^2 within about a millisecond of the tick in every run
    /// (Dormand-Prince 1e-7: 0.26 mm/s below it; before the driver's gain was continuous
    /// through the coupling point, 0.46 mm/s above it), and the 3-2 at 1236.68 s follows from
    /// it. Made or not, the runs agree before and after.
    pub(crate) const UDDS_KNIFE_EDGE: [(f64, usize, usize); 2] = [(1227.28, 2, 3), (1236.68, 3, 2)];

    /// The shifts of either run that the other does not make within `ticks` shift ticks
    /// (0.04 s) with the same gears, as `(time s, from, to)`, minus the knife-edge pair
    /// `allowed` (a shift of it within one tick of its time).
    pub(crate) fn unmatched(
        a: &MemoryRecorder,
        b: &MemoryRecorder,
        ticks: f64,
        allowed: &[(f64, usize, usize)],
    ) -> Vec<(f64, usize, usize)> {
        let within = |t: f64, u: f64, n: f64| (t - u).abs() < n * 0.04 + 5e-3;
        let lone = |x: &MemoryRecorder, y: &MemoryRecorder| {
            x.shifts
                .iter()
                .filter(|s| {
                    !y.shifts.iter().any(|u| {
                        (s.from_gear, s.to_gear) == (u.from_gear, u.to_gear)
                            && within(s.time_s, u.time_s, ticks)
                    })
                })
                .map(|s| (s.time_s, s.from_gear, s.to_gear))
                .collect::<Vec<_>>()
        };
        let mut off = lone(a, b);
        off.extend(lone(b, a));
        off.retain(|&(t, f, g)| {
            !allowed
                .iter()
                .any(|&(u, f2, g2)| (f, g) == (f2, g2) && within(t, u, 1.0))
        });
        off
    }
}
