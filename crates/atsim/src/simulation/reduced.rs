//! The rigid plant: the equations of [`Plant::eval`] specialised to a car that has only the
//! benchmark's states (the `sldemo` preset and any car like it).
//!
//! A car qualifies ([`Model::rigid_plant`]) when it has a rigid driveline, no tyre model, no
//! lock-up clutch, no clutch-to-clutch shifts, no parasitic losses and no thermal model, and is
//! integrated with the fixed-step `ode5`; the run must follow the scenario's inputs (no driver).
//! Its equations are then, with `w_t = i_S w_v` held by the stuck gear clutch,
//!
//! ```text
//! f_e = T_e(u, w_e) - T_p(w_e, w_t)
//! dw_e/dt = limited(w_e, f_e / J_e)
//! drive = i_S T_t(w_e, w_t) + (0 - (F_drag + F_grade) r_w)
//! dw_v/dt = (drive - T_f(w_v, drive, F_roll r_w + T_b)) / (J_in i_S^2 + J_out + J_v)
//! dw_t/dt = i_S dw_v/dt,  dx/dt = w_v r_w
//! ```
//!
//! and the energy integrals of the general plant. Every expression is evaluated in the order
//! the general plant evaluates it for such a car, so the derivatives are bit-identical (a test
//! checks it); only the branches the car cannot take are left out. The fixed-step `ode5`
//! integrates only the [`RIGID_STATES`] (see [`OdeSystem::fixed_stages`]): the others have zero
//! derivatives and keep their values. Only the engine and wheel speeds are formed at the
//! stages; the inputs' pieces are carried from call to call ([`Piece`]); an output sample at a
//! step's end hands its derivative to the next step ([`Stepper::with_end_derivative`]). What
//! holds for the whole run is decided once ([`RigidHints::for_run`]): constant brake and grade
//! signals give constant `F_roll r_w + T_b`, `F_grade` and friction shares; the converter's two
//! tables on one axis share their segment lookup; the benchmark's converter rule and an engine
//! with only its torque map take their short forms. Of the 11 states, the gearbox output speed
//! takes the wheel speed's update (same derivatives, same start) and the turbine speed the
//! limit's `i_S w_v`.

use super::plant::Plant;
use super::*;
use crate::powertrain::torque_converter::OverrunRule;
use crate::solver::OdeSystem;
use crate::solver::DORMAND_PRINCE;
use crate::units::RPM_PER_RAD_S;

/// The states with nonzero derivatives in the rigid plant: engine, gearbox-output, wheel and
/// turbine speed, distance, and the engine, converter, road, brake, limiter and fuel integrals.
pub(super) const RIGID_STATES: [usize; 11] = [
    idx::W_E,
    idx::W_G,
    idx::W_V,
    idx::W_T,
    idx::X,
    idx::E_ENGINE,
    idx::E_CONVERTER,
    idx::E_ROAD,
    idx::E_BRAKE,
    idx::E_LIMITER,
    idx::FUEL,
];

/// The [`RIGID_STATES`] whose update [`Plant::rigid_stages`] forms: all but the gearbox
/// output speed (the wheel speed's, when they start equal) and the turbine speed (the limit's).
const UPDATED_STATES: [usize; 9] = [
    idx::W_E,
    idx::W_V,
    idx::X,
    idx::E_ENGINE,
    idx::E_CONVERTER,
    idx::E_ROAD,
    idx::E_BRAKE,
    idx::E_LIMITER,
    idx::FUEL,
];

impl Model {
    /// Whether the car has only the states of the rigid plant (see the module documentation of
    /// `simulation::reduced`).
    pub(super) fn has_rigid_plant(config: &VehicleConfig) -> bool {
        matches!(config.driveline, Driveline::Rigid)
            && config.tyre.is_none()
            && config.lockup.is_none()
            && config.shift_clutches.is_none()
            && config.losses.is_none()
            && config.engine.thermal.is_none()
            && !config.solver.is_adaptive()
    }
}

/// A scenario signal's present piece, carried from call to call: strictly inside `(lo, hi)` the
/// signal is `v0 + (t - lo) / dt * dv` (a linear piece) or `v0`, the arithmetic of
/// [`Signal::eval`]; at the ends and outside it is evaluated by [`Signal::eval`] and the piece
/// is looked up again.
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct Piece {
    lo: f64,
    hi: f64,
    v0: f64,
    dt: f64,
    dv: f64,
    linear: bool,
}

impl Piece {
    /// The signal `s` at `t` (`left`: the left limit), bit for bit [`Signal::eval`].
    #[inline(always)]
    pub(super) fn eval(&mut self, s: &Signal, t: f64, left: bool, hint: &mut usize) -> f64 {
        if t > self.lo && t < self.hi {
            return if self.linear {
                self.v0 + (t - self.lo) / self.dt * self.dv
            } else {
                self.v0
            };
        }
        let v = s.eval(t, left, hint);
        self.find(s, t, *hint);
        v
    }

    /// The piece with `t` strictly inside (none at a breakpoint: the next call looks again).
    #[cold]
    fn find(&mut self, s: &Signal, t: f64, hint: usize) {
        let p = &s.points;
        let n = p.len();
        let constant = |lo: f64, hi: f64, v0: f64| Piece {
            lo,
            hi,
            v0,
            dt: 1.0,
            dv: 0.0,
            linear: false,
        };
        *self = if n == 1 {
            constant(f64::NEG_INFINITY, f64::INFINITY, p[0][1])
        } else if t < p[0][0] {
            constant(f64::NEG_INFINITY, p[0][0], p[0][1])
        } else if t > p[n - 1][0] {
            constant(p[n - 1][0], f64::INFINITY, p[n - 1][1])
        } else {
            let i = hint.min(n - 2);
            if p[i][0] < t && t < p[i + 1][0] {
                Piece {
                    lo: p[i][0],
                    hi: p[i + 1][0],
                    v0: p[i][1],
                    dt: p[i + 1][0] - p[i][0],
                    dv: p[i + 1][1] - p[i][1],
                    linear: s.interpolation == Interpolation::Linear,
                }
            } else {
                Piece::default()
            }
        };
    }
}

/// The rigid plant's lookup state: the pieces of the three inputs (throttle, brake, grade) and
/// the segments of the converter's two tables, and what is decided once per run
/// ([`RigidHints::for_run`]; the default decides nothing and takes the general functions).
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct RigidHints {
    pieces: [Piece; 3],
    k: usize,
    tr: usize,
    /// Brake and grade are constant over the run: the loads that do not depend on the speed.
    steady: Option<SteadyLoads>,
    /// The converter follows the benchmark's rule ([`OverrunRule::Benchmark`]).
    benchmark_rule: bool,
    /// ... and its two tables share their breakpoints: one segment lookup serves both.
    shared_axis: bool,
    /// The engine has only its torque map (no idle control, rev limiter or fuel map).
    torque_map_only: bool,
}

/// The loads of a run whose brake and grade signals are constant (one point each): the
/// values the general plant computes at every evaluation, computed once with the same
/// arithmetic.
#[derive(Debug, Clone, Copy)]
struct SteadyLoads {
    brake: f64,
    grade: f64,
    /// `F_grade`, N.
    grade_n: f64,
    /// `F_roll r_w + T_b`, N m.
    capacity: f64,
    /// The rolling resistance's share of the friction, and `1 -` it (the brake's).
    rolling_share: f64,
    brake_share: f64,
}

impl RigidHints {
    /// The hints of a run of `m` over `sc`, with the choices that hold for the whole run made
    /// here instead of at every evaluation.
    pub(super) fn for_run(m: &Model, sc: &Scenario) -> Self {
        let constant = |s: &Signal| (s.points.len() == 1).then(|| s.points[0][1]);
        let steady = match (constant(&sc.brake_nm), constant(&sc.grade_pct)) {
            (Some(brake), Some(grade)) => {
                let r = m.vehicle.params.wheel_radius_m;
                // `rolling_n` and `grade_n` do not depend on the speed.
                let rf = m.vehicle.road_forces(0.0, grade);
                let capacity = rf.rolling_n * r + brake;
                let rolling_share = if capacity > 0.0 {
                    rf.rolling_n * r / capacity
                } else {
                    0.0
                };
                Some(SteadyLoads {
                    brake,
                    grade,
                    grade_n: rf.grade_n,
                    capacity,
                    rolling_share,
                    brake_share: 1.0 - rolling_share,
                })
            }
            _ => None,
        };
        let cp = &m.converter.params;
        let e = &m.engine.params;
        RigidHints {
            steady,
            benchmark_rule: cp.overrun == OverrunRule::Benchmark,
            shared_axis: cp
                .capacity_factor_rpm_per_sqrt_nm
                .same_axis(&cp.torque_ratio),
            torque_map_only: e.idle.is_none() && e.rev_limiter.is_none() && e.fuel.is_none(),
            ..RigidHints::default()
        }
    }
}

/// The inputs and road loads of one evaluation of the rigid plant.
#[derive(Debug, Clone, Copy)]
struct RigidLoads {
    brake: f64,
    grade: f64,
    /// `F_roll r_w + T_b`, N m.
    capacity: f64,
    /// `(F_drag + F_grade) r_w`, N m.
    t_road: f64,
    /// The rolling resistance's share of the friction, and `1 -` it (the brake's).
    rolling_share: f64,
    brake_share: f64,
}

/// What one evaluation of the rigid plant gives: its derivatives and the sample's quantities.
#[derive(Debug, Clone, Copy)]
struct Rates {
    throttle: f64,
    brake: f64,
    grade: f64,
    tc: ConverterTorques,
    t_e: f64,
    fuel_rate: f64,
    v: f64,
    friction: f64,
    a_v: f64,
    a_t: f64,
    /// The derivatives of [`RIGID_STATES`], in its order.
    d: [f64; 11],
}

impl Plant<'_> {
    /// Whether this run integrates the rigid plant: a rigid-plant car following the
    /// scenario's inputs, in gear.
    #[inline(always)]
    pub(super) fn rigid(&self) -> bool {
        self.m.rigid_plant && self.trace.is_none() && self.shift.is_none() && !self.reduced
    }

    /// The converter's torques at `w_e`, `w_t`: [`TorqueConverter::torques`], for the
    /// benchmark's rule with the run's hints here.
    #[inline(always)]
    fn rigid_converter(&mut self, w_e: f64, w_t: f64) -> ConverterTorques {
        let m = self.m;
        let h = &mut self.hints;
        let cp = &m.converter.params;
        if h.rigid.benchmark_rule {
            // [`TorqueConverter::torques`] for the benchmark's rule, with the hints here.
            let sr = w_t / w_e;
            let (k, ratio) = if h.rigid.shared_axis {
                cp.capacity_factor_rpm_per_sqrt_nm.eval_pair_hint(
                    &cp.torque_ratio,
                    sr,
                    &mut h.rigid.k,
                )
            } else {
                (
                    cp.capacity_factor_rpm_per_sqrt_nm
                        .eval_hint(sr, &mut h.rigid.k),
                    cp.torque_ratio.eval_hint(sr, &mut h.rigid.tr),
                )
            };
            let r = w_e * RPM_PER_RAD_S / k;
            let pump = r * r;
            ConverterTorques {
                speed_ratio: sr,
                pump_nm: pump,
                turbine_nm: ratio * pump,
            }
        } else {
            m.converter.torques(w_e, w_t, &mut h.converter)
        }
    }

    /// The engine's torque and fuel rate at `throttle` and `w_e`.
    #[inline(always)]
    fn rigid_engine(&mut self, throttle: f64, w_e: f64) -> (f64, f64) {
        let m = self.m;
        let h = &mut self.hints;
        if h.rigid.torque_map_only {
            // [`Engine::operate_at`] of an engine with only its torque map: no idle control,
            // rev limiter, fuel map or thermal model.
            (m.engine.torque(throttle, w_e, &mut h.engine), 0.0)
        } else {
            let (_, t_e, fuel_rate) = m.engine.operate_at(throttle, w_e, None, &mut h.engine);
            (t_e, fuel_rate)
        }
    }

    /// The brake, the grade and the road's loads at time `t` (`left`: the inputs' left limits)
    /// and speed `v`.
    #[inline(always)]
    fn rigid_loads(&mut self, t: f64, left: bool, v: f64) -> RigidLoads {
        let m = self.m;
        let sc = self.sc;
        let h = &mut self.hints;
        let pieces = &mut h.rigid.pieces;
        let r = m.vehicle.params.wheel_radius_m;
        match h.rigid.steady {
            Some(l) => {
                // The drag does not depend on the grade.
                let drag_n = m.vehicle.road_forces(v, 0.0).drag_n;
                RigidLoads {
                    brake: l.brake,
                    grade: l.grade,
                    capacity: l.capacity,
                    t_road: (drag_n + l.grade_n) * r,
                    rolling_share: l.rolling_share,
                    brake_share: l.brake_share,
                }
            }
            None => {
                let brake = pieces[1].eval(&sc.brake_nm, t, left, &mut h.brake);
                let grade = pieces[2].eval(&sc.grade_pct, t, left, &mut h.grade);
                let rf = m.vehicle.road_forces(v, grade);
                let capacity = rf.rolling_n * r + brake;
                let t_road = (rf.drag_n + rf.grade_n) * r;
                let rolling_share = if capacity > 0.0 {
                    rf.rolling_n * r / capacity
                } else {
                    0.0
                };
                RigidLoads {
                    brake,
                    grade,
                    capacity,
                    t_road,
                    rolling_share,
                    brake_share: 1.0 - rolling_share,
                }
            }
        }
    }

    /// The rigid plant at time `t` with engine, turbine and wheel speeds `w_e`, `w_t`, `w_v`:
    /// the general plant's expressions in its order, for such a car.
    #[inline(always)]
    fn rates(&mut self, t: f64, w_e: f64, w_t: f64, w_v: f64) -> Rates {
        let m = self.m;
        let left = t >= self.left_at;
        let tc = self.rigid_converter(w_e, w_t);
        let sc = self.sc;
        let h = &mut self.hints;
        let throttle = h.rigid.pieces[0].eval(&sc.throttle_pct, t, left, &mut h.throttle);

        let r = m.vehicle.params.wheel_radius_m;
        let (t_e, fuel_rate) = self.rigid_engine(throttle, w_e);
        let v = w_v * r;
        let RigidLoads {
            brake,
            grade,
            capacity,
            t_road,
            rolling_share,
            brake_share,
        } = self.rigid_loads(t, left, v);
        let gear = self.gear - 1;
        let i_s = m.overall_ratio[gear];
        let j_e = m.engine.inertia;

        // No lock-up clutch, no shift in progress, no losses: the general plant's zero terms
        // are kept where they can change a sign of zero.
        let t_c_slip = 0.0;
        let (tau_off_slip, tau_on) = (0.0, 0.0);
        let slip_in = tau_off_slip + tau_on;
        // `i_S tau_off + i_S tau_on` of zero torques and a positive ratio: `+0`.
        let slip_out = 0.0;
        let f_e = t_e - tc.pump_nm;
        let f_t = tc.turbine_nm + t_c_slip - slip_in;
        let f_o = slip_out - t_road;

        // In gear: the joined inertia is a constant of the gear.
        let a_e = m.engine.limited_derivative(w_e, f_e * m.inv_engine_inertia);
        let drive = i_s * f_t + f_o;
        let (j, inv_j) = m.in_gear_inertia[gear];
        let friction = m.vehicle.friction_torque(w_v, drive, capacity, j);
        let a_v = (drive - friction) * inv_j;
        let a_t = i_s * a_v;

        let friction_power = friction * w_v;
        Rates {
            throttle,
            brake,
            grade,
            tc,
            t_e,
            fuel_rate,
            v,
            friction,
            a_v,
            a_t,
            d: [
                a_e,
                a_v,
                a_v,
                a_t,
                v,
                t_e * w_e,
                tc.pump_nm * w_e - tc.turbine_nm * w_t,
                t_road * w_v + rolling_share * friction_power,
                brake_share * friction_power,
                (f_e - j_e * a_e) * w_e,
                fuel_rate,
            ],
        }
    }

    /// [`Plant::eval`] for a rigid-plant car: the same derivatives, bit for bit, in every
    /// component the general plant writes, and the same sample.
    #[inline(always)]
    pub(super) fn eval_rigid(
        &mut self,
        t: f64,
        y: &[f64; NX],
        dy: &mut [f64; NX],
        out: Option<&mut Sample>,
    ) {
        let (w_e, w_t, w_v) = (y[idx::W_E], y[idx::W_T], y[idx::W_V]);
        let k = self.rates(t, w_e, w_t, w_v);
        let i_s = self.m.overall_ratio[self.gear - 1];
        let w_o = w_v;
        let (tau_off_slip, tau_on, r_on) = (0.0, 0.0, i_s);
        let t_c = 0.0;
        for (&n, &d) in RIGID_STATES.iter().zip(&k.d) {
            dy[n] = d;
        }
        dy[idx::PHI] = 0.0;
        dy[idx::DRIVER_I] = 0.0;
        dy[idx::E_DAMPING] = 0.0;
        dy[idx::E_CLUTCH] = t_c * (w_e - w_t);
        dy[idx::E_SHIFT_CLUTCH] = tau_off_slip * (w_t - i_s * w_o) + tau_on * (w_t - r_on * w_o);
        dy[idx::E_ACCESSORY] = 0.0 * w_e;
        dy[idx::E_TRANSMISSION] = 0.0 * w_e + 0.0 * w_t;
        // The tyre's states stay; `dy` may be the stepper's own buffer, so they are written.
        dy[idx::V_B] = 0.0;
        dy[idx::KAPPA] = 0.0;
        dy[idx::E_TYRE] = 0.0;

        if let Some(s) = out {
            let m = self.m;
            let tc = k.tc;
            let slip_in = tau_off_slip + tau_on;
            let slip_out = i_s * tau_off_slip + r_on * tau_on;
            // Torques of the stuck gear clutch and on the wheels, from the bodies' equations.
            let tau_g = tc.turbine_nm + t_c - slip_in - m.j_in * k.a_t;
            let t_x = i_s * tau_g + slip_out - m.j_out[self.gear - 1] * k.a_v;
            *s = Sample {
                time_s: t,
                throttle_pct: k.throttle,
                brake_nm: k.brake,
                grade_pct: k.grade,
                gear: self.gear,
                engine_speed_rpm: rad_s_to_rpm(w_e),
                engine_torque_nm: k.t_e,
                impeller_torque_nm: tc.pump_nm,
                turbine_speed_rpm: rad_s_to_rpm(w_t),
                turbine_torque_nm: tc.turbine_nm,
                speed_ratio: tc.speed_ratio,
                traction_torque_nm: t_x,
                vehicle_speed_mps: k.v,
                vehicle_speed_kmh: k.v * 3.6,
                acceleration_mps2: k.a_v * m.vehicle.params.wheel_radius_m,
                wheel_slip: 0.0,
                distance_m: y[idx::X],
                driveline_twist_rad: y[idx::PHI],
                friction_torque_nm: k.friction,
                fuel_rate_gps: k.fuel_rate,
                fuel_g: y[idx::FUEL],
                lockup_torque_nm: t_c,
                lockup_locked: false,
                gear_clutch_nm: tau_g + 0.0,
                oncoming_clutch_nm: tau_on + 0.0,
                shift_phase: 0,
            };
        }
    }

    /// [`Plant::sample`] at time `t` of `stepper`'s present state, written into `s`: the rigid
    /// plant hands the derivative it evaluates there to the stepper, whose next step starts
    /// from it.
    pub(super) fn sample_now(&mut self, t: f64, stepper: &mut Stepper<NX>, s: &mut Sample) {
        if !self.rigid() || t != stepper.t() {
            *s = self.sample(t, stepper.y());
            return;
        }
        stepper.with_end_derivative(t, |y, dy| self.eval_rigid(t, y, dy, Some(s)));
    }

    /// [`OdeSystem::fixed_stages`] for the rigid plant: the stages of `ode5` on the
    /// [`RIGID_STATES`], with only the engine and wheel speeds formed at the stages (the
    /// turbine's is the limit's `i_S w_v`; nothing else feeds back).
    #[inline(always)]
    pub(super) fn rigid_stages(
        &mut self,
        t: f64,
        h: f64,
        y: &[f64; NX],
        k: &mut [[f64; NX]; 7],
        k0_valid: bool,
        y1: &mut [f64; NX],
    ) -> bool {
        let tab = &DORMAND_PRINCE;
        if !k0_valid {
            self.eval_rigid(t, y, &mut k[0], None);
        }
        let i_s = self.m.overall_ratio[self.gear - 1];
        for i in 1..6 {
            let a = &tab.a[i];
            let (mut acc_e, mut acc_v) = (0.0, 0.0);
            for j in 0..i {
                acc_e += a[j] * k[j][idx::W_E];
                acc_v += a[j] * k[j][idx::W_V];
            }
            let w_v = y[idx::W_V] + h * acc_v;
            let w_e = self.m.engine.clamp(y[idx::W_E] + h * acc_e);
            let r = self.rates(t + tab.c[i] * h, w_e, i_s * w_v, w_v);
            for (&n, &d) in RIGID_STATES.iter().zip(&r.d) {
                k[i][n] = d;
            }
        }
        let b = &tab.b;
        let update = |n: usize| {
            y[n] + h
                * (b[0] * k[0][n]
                    + b[2] * k[2][n]
                    + b[3] * k[3][n]
                    + b[4] * k[4][n]
                    + b[5] * k[5][n])
        };
        for n in UPDATED_STATES {
            y1[n] = update(n);
        }
        // The gearbox output speed has the wheel speed's derivatives: from the same start
        // it reaches the same value. The turbine speed is the limit's (the stuck gear
        // clutch's `i_S w_v`).
        y1[idx::W_G] = if y[idx::W_G].to_bits() == y[idx::W_V].to_bits() {
            y1[idx::W_V]
        } else {
            update(idx::W_G)
        };
        // The limit and its accounting ([`OdeSystem::on_accept`]: of the states the limit
        // changes only the engine speed's clamp is accounted), without a copy of the state.
        let raw_w_e = y1[idx::W_E];
        self.limit(y1);
        self.account_clamp(raw_w_e, y1[idx::W_E]);
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::preset;
    use crate::scenario::maneuver;

    /// A run of `model` as `(result, samples, shifts)` printed with every bit (`{:?}` of
    /// `f64` round-trips).
    fn record(model: &Model, sc: &Scenario, sample_period_s: f64) -> (String, String, String) {
        let mut rec = MemoryRecorder::default();
        let opts = RunOptions {
            sample_period_s,
            duration_s: None,
        };
        let r = simulate(model, sc, &opts, &mut rec).unwrap();
        (
            format!("{r:?}"),
            format!("{:?}", rec.samples),
            format!("{:?}", rec.shifts),
        )
    }

    fn scenario(throttle: f64, brake: f64, grade: f64) -> Scenario {
        Scenario {
            duration_s: 20.0,
            throttle_pct: Signal::constant(throttle),
            brake_nm: Signal::constant(brake),
            grade_pct: Signal::constant(grade),
            gear: None,
        }
    }

    #[test]
    fn sldemo_has_the_rigid_plant_and_the_others_do_not() {
        assert!(Model::new(preset::sldemo()).unwrap().rigid_plant);
        assert!(!Model::new(preset::seed()).unwrap().rigid_plant);
        assert!(!Model::new(preset::compact()).unwrap().rigid_plant);
    }

    /// The rigid plant and its 11 states give the general plant's run bit for bit: samples,
    /// shifts, energy audit and solver statistics (right-hand-side counts included), at three
    /// sample periods.
    #[test]
    fn rigid_plant_runs_are_bit_identical_to_the_general_plant() {
        let rigid = Model::new(preset::sldemo()).unwrap();
        let mut general = rigid.clone();
        general.rigid_plant = false;
        let mut cases: Vec<Scenario> = ["passing", "full-throttle"]
            .iter()
            .map(|n| maneuver(n).unwrap())
            .collect();
        // Closed throttle and brakes (the speed chatters around zero), a grade rolling back.
        cases.push(scenario(0.0, 300.0, 0.0));
        cases.push(scenario(10.0, 0.0, 12.0));
        cases.push(scenario(35.0, 50.0, -4.0));
        // Throttle steps (breakpoints the steps land on) and a brake ramp whose kinks fall
        // inside steps and on stage times.
        cases.push(Scenario {
            throttle_pct: Signal::new(
                Interpolation::Previous,
                vec![[0.0, 20.0], [5.0, 60.0], [12.5, 0.0], [16.0, 45.0]],
            ),
            brake_nm: Signal::new(
                Interpolation::Linear,
                vec![[0.0, 0.0], [12.5, 0.0], [13.002, 400.0], [15.0, 0.0]],
            ),
            ..scenario(0.0, 0.0, 0.0)
        });
        for sc in &cases {
            // The steps' own samples (their derivatives reused), samples inside the steps
            // (the continuous extension) and samples on the chart's ticks only.
            for sample_period_s in [0.01, 0.003, 0.04] {
                let a = record(&rigid, sc, sample_period_s);
                let b = record(&general, sc, sample_period_s);
                assert!(!a.1.is_empty());
                assert_eq!(a, b, "sample period {sample_period_s}");
            }
        }
    }
}
