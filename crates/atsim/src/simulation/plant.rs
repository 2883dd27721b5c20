//! The plant: the equations of the bodies and clutches with the inputs (see the module
//! documentation of [`crate::simulation`]).

use super::events::ClutchEvent;
use super::reduced::Piece;
use super::*;
use crate::vehicle::RoadForces;

#[derive(Debug, Clone, Copy, Default)]
pub(super) struct Hints {
    pub(super) throttle: usize,
    pub(super) brake: usize,
    pub(super) grade: usize,
    pub(super) engine: Hint2d,
    pub(super) converter: ConverterHints,
    pub(super) target: usize,
    pub(super) ahead: usize,
    /// The trace and its look-ahead at the last time the driver read them: `(t bits, target,
    /// ahead)` (the run's trace does not change).
    pub(super) trace_at: Option<(u64, f64, f64)>,
    pub(super) coast: Hint2d,
    pub(super) map: Hint2d,
    /// The fuel map's segments.
    pub(super) fuel: Hint2d,
    /// The present pieces of the scenario's throttle, brake and grade (to be looked up anew
    /// when the scenario changes).
    pub(super) inputs: [Piece; 3],
    /// The last evaluations of the engine, the converter and the tyre's friction.
    pub(super) memo: Memo,
    /// The rigid plant's inputs and converter tables.
    pub(super) rigid: super::reduced::RigidHints,
    /// The output sample the roots of a step read at one point: the bits of `(t, y)` and the
    /// sample ([`Plant::root_sample`]; forgotten at [`OdeSystem::begin_roots`]).
    pub(super) root_sample: Option<([u64; NX + 1], Sample)>,
}

/// One-entry memos of the components' pure functions: the bits of the last arguments and the
/// values found for them. A Jacobian column perturbs one state at a time, so most of its
/// evaluations meet the engine, the converter and the tyre at the arguments of the one before
/// (the speeds a column does not move); the values are those the functions give, bit for bit.
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct Memo {
    /// `(throttle %, w_e, temperature)` -> `(T_e, fuel rate)`.
    engine: Option<([u64; 3], (f64, f64))>,
    /// `(w_e, w_t)` -> the converter's torques.
    converter: Option<([u64; 2], ConverterTorques)>,
    /// `kappa` -> `mu(kappa)`.
    mu: Option<(u64, f64)>,
    /// Neither read nor written (the output samples between steps, whose states the
    /// integrator's evaluations seldom meet).
    off: bool,
}

impl Memo {
    /// The converter's torques at `(w_e, w_t)`.
    #[inline(always)]
    pub(super) fn converter(
        &mut self,
        m: &Model,
        w_e: f64,
        w_t: f64,
        hints: &mut ConverterHints,
    ) -> ConverterTorques {
        let key = [w_e.to_bits(), w_t.to_bits()];
        match self.converter {
            _ if self.off => m.converter.torques(w_e, w_t, hints),
            Some((k, tc)) if k == key => tc,
            _ => {
                let tc = m.converter.torques(w_e, w_t, hints);
                self.converter = Some((key, tc));
                tc
            }
        }
    }

    /// The engine's torque and fuel rate at `throttle` % (before the idle controller), speed
    /// `w_e` and temperature `temp_c` ([`Engine::operate_hinted`]).
    #[inline(always)]
    fn engine(
        &mut self,
        m: &Model,
        (throttle, w_e, temp_c): (f64, f64, Option<f64>),
        hint: &mut Hint2d,
        fuel_hint: &mut Hint2d,
    ) -> (f64, f64) {
        // No temperature is a NaN (whose bits no finite temperature has).
        let key = [
            throttle.to_bits(),
            w_e.to_bits(),
            temp_c.unwrap_or(f64::NAN).to_bits(),
        ];
        match self.engine {
            _ if self.off => {
                let (_, t_e, fuel) = m
                    .engine
                    .operate_hinted(throttle, w_e, temp_c, hint, fuel_hint);
                (t_e, fuel)
            }
            Some((k, v)) if k == key => v,
            _ => {
                let (_, t_e, fuel) = m
                    .engine
                    .operate_hinted(throttle, w_e, temp_c, hint, fuel_hint);
                self.engine = Some((key, (t_e, fuel)));
                (t_e, fuel)
            }
        }
    }

    /// The tyre's friction coefficient at slip `kappa`.
    #[inline(always)]
    fn mu(&mut self, ty: &TyreParams, kappa: f64) -> f64 {
        let key = kappa.to_bits();
        match self.mu {
            _ if self.off => ty.mu(kappa),
            Some((k, mu)) if k == key => mu,
            _ => {
                let mu = ty.mu(kappa);
                self.mu = Some((key, mu));
                mu
            }
        }
    }
}

/// A clutch-to-clutch shift in progress.
#[derive(Debug, Clone, Copy)]
pub(super) struct ActiveShift {
    pub(super) from: usize,
    pub(super) to: usize,
    pub(super) r_off: f64,
    pub(super) r_on: f64,
    pub(super) plan: ShiftPlan,
    /// The off-going clutch: stuck until it breaks away.
    pub(super) off: FrictionClutch,
    /// The on-coming clutch: slipping until it synchronises.
    pub(super) on: FrictionClutch,
    /// A downshift after synchronisation: the on-coming clutch holds and the off-going one
    /// lets go of its torque, `(sync time, off-going capacity then)`.
    pub(super) released_from: Option<(f64, f64)>,
    /// Shift-clutch loss when it started, J.
    pub(super) loss0: f64,
    /// Record index in the tracker.
    pub(super) record: usize,
}

/// A shift that just ended (for the loop: the lock-up schedule and the shift record).
#[derive(Debug, Clone, Copy)]
pub(super) struct Completed {
    pub(super) t: f64,
    pub(super) record: usize,
    pub(super) energy_j: f64,
}

/// The plant's equations, with the inputs.
pub(super) struct Plant<'a> {
    pub(super) m: &'a Model,
    pub(super) sc: &'a Scenario,
    /// Gear engaged (the off-going one during a shift).
    pub(super) gear: usize,
    /// Inputs are evaluated as left limits at and after this time (the end of the segment).
    pub(super) left_at: f64,
    pub(super) hints: Hints,
    /// Energy removed by clamping the engine speed after steps.
    pub(super) clamp_j: f64,
    /// The trace the driver follows (drive-cycle runs): throttle and brake are then the
    /// driver's law of the state instead of the scenario's signals.
    pub(super) trace: Option<&'a Signal>,
    /// The driver holds the car at rest.
    pub(super) hold: bool,
    /// The lock-up clutch.
    pub(super) lockup_clutch: FrictionClutch,
    /// Lock-up clutch capacity over time.
    pub(super) lockup_ramp: Ramp,
    /// Clutch-to-clutch shift in progress.
    pub(super) shift: Option<ActiveShift>,
    /// Kinetic-energy steps of ratio changes, J.
    pub(super) shift_j: f64,
    /// Set when a shift ends inside a step.
    pub(super) completed: Option<Completed>,
    /// The fast modes are reduced to their quasi-steady values (see "Fast modes" in the module
    /// documentation of [`crate::simulation`]).
    pub(super) reduced: bool,
    /// The held car at rest: the fast modes reduced with the wheels, the driveline's output
    /// and the body exactly at rest, held by the brake's static friction ([`Plant::come_to_rest`]).
    pub(super) at_rest: bool,
    /// Time of the last excitation of the fast modes (a shift or lock-up event, the switch back
    /// to the full states), s.
    pub(super) excited_at: f64,
    /// With the tyre reduced: how far the rim (and the driveline) runs ahead of the body,
    /// `w_v r_w - v = max(|v|, v_min) kappa_qs`, m/s, held over a step and renewed at its start
    /// ([`Plant::orient_clutches`]).
    pub(super) rim_ahead_mps: f64,
}

/// The speeds and flags of one evaluation of the plant.
#[derive(Debug, Clone, Copy)]
struct Frame {
    w_e: f64,
    w_t: f64,
    w_v: f64,
    phi: f64,
    /// Output speed `w_g` (`w_v` when rigid).
    w_o: f64,
    /// The driveline's twist is a state (compliant and not reduced).
    compliant: bool,
    /// The tyre's slip is a state (a tyre model, not reduced).
    tyre_on: bool,
    /// Ratio of the engaged gear.
    i_s: f64,
    /// Wheel radius, m.
    r: f64,
}

/// Engine, parasitic and road loads (see [`Plant::loads`]).
#[derive(Debug, Clone, Copy)]
struct Loads {
    t_e: f64,
    fuel_rate: f64,
    t_acc: f64,
    t_pump: f64,
    /// Body speed, m/s.
    v: f64,
    rf: RoadForces,
    /// Friction capacity of rolling resistance and brake, N m.
    capacity: f64,
    /// Load on the wheels, N m.
    t_road: f64,
    /// With the tyre's slip a state: `(kappa, F_x, body acceleration)`.
    tyre: Option<(f64, f64, f64)>,
}

/// The clutches' slipping torques and stuck set (see [`Plant::clutch_torques`]).
#[derive(Debug, Clone, Copy)]
struct ClutchTorques {
    lock_stuck: bool,
    /// Slipping lock-up torque `T_c`, N m.
    t_c_slip: f64,
    /// The ratio of the stuck gear clutch, if one is stuck.
    stuck_r: Option<f64>,
    tau_off_slip: f64,
    tau_on: f64,
    r_on: f64,
    phase: u8,
    /// A downshift's release after synchronisation.
    released: bool,
}

/// The torques on the bodies other than the stuck clutches' (see [`Plant::body_torques`]).
#[derive(Debug, Clone, Copy)]
struct BodyTorques {
    slip_in: f64,
    slip_out: f64,
    f_e: f64,
    t_tx: f64,
    f_t: f64,
    t_spring: f64,
    damping_power: f64,
    dphi: f64,
    f_o: f64,
}

/// Accelerations and the torques found from them (see [`Plant::motion`]).
#[derive(Debug, Clone, Copy)]
struct Motion {
    a_e: f64,
    a_t: f64,
    a_o: f64,
    a_v: f64,
    friction: f64,
    slip_qs: f64,
    /// The reduced tyre's traction force, N.
    f_x_qs: f64,
    t_c: f64,
    tau_g: f64,
    t_x: f64,
}

/// Largest twist rate `|w_g - w_v|` at which the driveline counts as settled, rad/s.
const SETTLED_TWIST_RATE: f64 = 0.05;
/// Largest distance `|w_v r_w - v - max(|v|, v_min) kappa|` of the tyre from its quasi-steady
/// slip at which it counts as settled, m/s.
const SETTLED_SLIP_SPEED: f64 = 0.02;
/// Largest step of the traction torque a reduction may make, N m.
const SETTLED_TORQUE_NM: f64 = 15.0;
/// Largest step of the acceleration a reduction may make, m/s^2.
const SETTLED_ACCEL_MPS2: f64 = 0.03;
/// Change of the reduced tyre's quasi-steady rim lead below which it is held, m/s.
const RIM_AHEAD_TOLERANCE_MPS: f64 = 1e-3;
/// Share of the peak friction below which the tyre may be reduced.
const REDUCE_BELOW_MU: f64 = 0.4;
/// Multiple of the tyre's `v_min` above which it may be reduced (it returns to its states at
/// `v_min`, an event).
const REDUCE_ABOVE_SPEED: f64 = 2.0;
/// Share of the peak friction at which the reduced tyre returns to its states (an event).
pub(super) const EXPAND_AT_MU: f64 = 0.6;
/// Least time in the full states after an excitation before the modes are reduced again, s.
const SETTLE_DWELL_S: f64 = 0.1;

impl Plant<'_> {
    /// The energy the limit takes out when it clamps the engine speed from `raw_w_e` to
    /// `limited_w_e` (of the states the limit changes only this one is accounted).
    #[inline]
    pub(super) fn account_clamp(&mut self, raw_w_e: f64, limited_w_e: f64) {
        let (a, b) = (raw_w_e, limited_w_e);
        if a != b {
            self.clamp_j += 0.5 * self.m.engine.inertia * (a * a - b * b);
        }
    }

    /// The converter's torques at the speeds of `y`.
    #[inline(always)]
    fn converter_torques(&mut self, y: &[f64; NX]) -> ConverterTorques {
        let h = &mut self.hints;
        h.memo
            .converter(self.m, y[idx::W_E], y[idx::W_T], &mut h.converter)
    }

    /// Output speed `w_g` (the wheel speed when rigid).
    #[inline(always)]
    pub(super) fn w_out(&self, y: &[f64; NX]) -> f64 {
        if self.m.compliance.is_some() {
            y[idx::W_G]
        } else {
            y[idx::W_V]
        }
    }

    /// The ratio of the stuck gear clutch, if one is stuck.
    #[inline(always)]
    pub(super) fn stuck_ratio(&self) -> Option<f64> {
        match &self.shift {
            None => Some(self.m.overall_ratio[self.gear - 1]),
            Some(sh) if sh.released_from.is_some() => Some(sh.r_on),
            Some(sh) if sh.off.is_stuck() => Some(sh.r_off),
            Some(_) => None,
        }
    }

    /// Derivatives and, when `out` is given, the output sample: the inputs, the loads
    /// ([`Plant::loads`]), the clutches' torques ([`Plant::clutch_torques`]), the bodies'
    /// torques ([`Plant::body_torques`]) and accelerations ([`Plant::motion`]), then the
    /// derivatives ([`Plant::derivatives`]) and the sample ([`Plant::output`]).
    #[inline(always)]
    pub(super) fn eval(
        &mut self,
        t: f64,
        y: &[f64; NX],
        dy: &mut [f64; NX],
        out: Option<&mut Sample>,
    ) {
        let left = t >= self.left_at;
        let tc = self.converter_torques(y);
        let (throttle, brake, d_integral) = self.inputs(t, y, left, &tc);
        let grade = {
            let h = &mut self.hints;
            h.inputs[2].eval(&self.sc.grade_pct, t, left, &mut h.grade)
        };
        let at = self.frame(y);
        let loads = self.loads(y, &at, throttle, brake, grade);
        let cl = self.clutch_torques(t, &tc);
        let b = self.body_torques(&at, &tc, &loads, &cl);
        let mo = self.motion(&at, &tc, &loads, &cl, &b);
        self.derivatives(&at, &tc, &loads, &cl, &b, &mo, dy);
        dy[idx::DRIVER_I] = d_integral;
        if let Some(s) = out {
            *s = Sample {
                time_s: t,
                throttle_pct: throttle,
                brake_nm: brake,
                grade_pct: grade,
                ..self.output(y, &at, &tc, &loads, &cl, &mo)
            };
        }
    }

    /// The speeds and the configuration's flags of one evaluation at `y`.
    #[inline(always)]
    fn frame(&self, y: &[f64; NX]) -> Frame {
        let m = self.m;
        let w_v = y[idx::W_V];
        let compliant = m.compliance.is_some() && !self.reduced;
        Frame {
            w_e: y[idx::W_E],
            w_t: y[idx::W_T],
            w_v,
            phi: y[idx::PHI],
            w_o: if compliant { y[idx::W_G] } else { w_v },
            compliant,
            tyre_on: m.tyre.is_some() && !self.reduced,
            i_s: m.overall_ratio[self.gear - 1],
            r: m.vehicle.params.wheel_radius_m,
        }
    }

    /// The normal load `m g cos(beta)` from the grade force `m g sin(beta)`, N.
    #[inline(always)]
    fn normal_n(&self, grade_n: f64) -> f64 {
        let p = &self.m.vehicle.params;
        let weight = p.mass_kg * p.gravity_mps2;
        (weight * weight - grade_n * grade_n).sqrt()
    }

    /// The engine's torque and fuel rate, the parasitic losses, and the road's load on the
    /// wheels (or with a tyre model the tyre's traction force, drag and grade then acting on
    /// the body).
    #[inline(always)]
    fn loads(&mut self, y: &[f64; NX], at: &Frame, throttle: f64, brake: f64, grade: f64) -> Loads {
        let m = self.m;
        // The engine's temperature (cold start): a function of the fuel burnt so far.
        let temp_c = m
            .config
            .engine
            .thermal
            .as_ref()
            .map(|th| match &m.config.engine.fuel {
                Some(f) => th.warmed(
                    th.initial_temp_c,
                    y[idx::FUEL],
                    f.lower_heating_value_mj_per_kg,
                ),
                None => th.initial_temp_c,
            });
        let h = &mut self.hints;
        let (t_e, fuel_rate) =
            h.memo
                .engine(m, (throttle, at.w_e, temp_c), &mut h.engine, &mut h.fuel);
        // Engine-side parasitic losses (accessories, transmission pump).
        let (t_acc, t_pump) = match &m.config.losses {
            Some(l) => l.engine_side_nm(at.w_e),
            None => (0.0, 0.0),
        };
        let r = at.r;
        let v = if m.tyre.is_some() {
            y[idx::V_B]
        } else {
            at.w_v * r
        };
        let rf = m.vehicle.road_forces(v, grade);
        let capacity = rf.rolling_n * r + brake;
        let (t_road, tyre) = match &m.tyre {
            Some(ty) if at.tyre_on => {
                let kappa = y[idx::KAPPA];
                let mu = self.hints.memo.mu(ty, kappa);
                let (f_x, _) = ty.force_at_mu(mu, self.normal_n(rf.grade_n), rf.drag_n);
                let resist = rf.drag_n + rf.grade_n;
                (
                    f_x * r,
                    Some((kappa, f_x, (f_x - resist) / m.vehicle.params.mass_kg)),
                )
            }
            _ => ((rf.drag_n + rf.grade_n) * r, None),
        };
        Loads {
            t_e,
            fuel_rate,
            t_acc,
            t_pump,
            v,
            rf,
            capacity,
            t_road,
            tyre,
        }
    }

    /// The slipping clutches' torques and which clutches are stuck: the lock-up clutch across
    /// the converter (slipping, it adds `T_c` to the turbine side and takes it from the engine;
    /// stuck, engine and turbine turn as one) and the gear clutches (in gear one is stuck; in a
    /// shift the off-going one may slip and the on-coming one slips until it synchronises).
    #[inline(always)]
    fn clutch_torques(&self, t: f64, tc: &ConverterTorques) -> ClutchTorques {
        let m = self.m;
        let i_s = m.overall_ratio[self.gear - 1];
        let lock_cap = match &m.lockup {
            Some(_) => self.lockup_ramp.at(t),
            None => 0.0,
        };
        // The direction is held over a step (set from the slip at its start), so that no stage
        // sees the friction law's jump; the zero crossing is located as an event instead.
        let t_c_slip = if lock_cap > 0.0 {
            self.lockup_clutch.slip_torque(lock_cap)
        } else {
            0.0
        };
        let (stuck_r, tau_off_slip, tau_on, r_on, phase) = match &self.shift {
            None => (Some(i_s), 0.0, 0.0, i_s, 0u8),
            Some(sh) if sh.released_from.is_some() => {
                // Torque phase of a downshift, after synchronisation: the on-coming clutch
                // holds (its torque is the stuck one), the off-going one lets go.
                let c_off = sh
                    .released_from
                    .map_or(0.0, |(t_sync, c)| sh.plan.release_capacity(t, t_sync, c));
                let direction = match sh.off.mode {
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
                let tau_on = sh.on.slip_torque(c_on);
                if sh.off.is_stuck() {
                    (Some(sh.r_off), 0.0, tau_on, sh.r_on, 1)
                } else {
                    (None, sh.off.slip_torque(c_off), tau_on, sh.r_on, 2)
                }
            }
        };
        ClutchTorques {
            lock_stuck: self.lockup_clutch.is_stuck(),
            t_c_slip,
            stuck_r,
            tau_off_slip,
            tau_on,
            r_on,
            phase,
            released: self.shift.is_some_and(|sh| sh.released_from.is_some()),
        }
    }

    /// The torques on each body other than those of stuck clutches, and the driveline spring's.
    #[inline(always)]
    fn body_torques(
        &self,
        at: &Frame,
        tc: &ConverterTorques,
        l: &Loads,
        cl: &ClutchTorques,
    ) -> BodyTorques {
        let m = self.m;
        let slip_in = cl.tau_off_slip + cl.tau_on;
        let slip_out = at.i_s * cl.tau_off_slip + cl.r_on * cl.tau_on;
        let f_e = l.t_e - l.t_acc - l.t_pump - tc.pump_nm - cl.t_c_slip;
        // Turbine-side spin and mesh loss; the gear set carries the turbine and lock-up torques
        // (the engine's net torque when locked).
        let t_tx = match &m.config.losses {
            Some(loss) => {
                let carried = if cl.lock_stuck {
                    f_e + tc.turbine_nm
                } else {
                    tc.turbine_nm + cl.t_c_slip
                };
                loss.turbine_side_nm(at.w_t, carried)
            }
            None => 0.0,
        };
        let f_t = tc.turbine_nm + cl.t_c_slip - slip_in - t_tx;
        let (t_spring, damping_power, dphi) = match m.compliance {
            Some((k, c)) if at.compliant => {
                let slip = at.w_o - at.w_v;
                (k * at.phi + c * slip, c * slip * slip, slip)
            }
            _ => (0.0, 0.0, 0.0),
        };
        let f_o = slip_out - if at.compliant { t_spring } else { l.t_road };
        BodyTorques {
            slip_in,
            slip_out,
            f_e,
            t_tx,
            f_t,
            t_spring,
            damping_power,
            dphi,
            f_o,
        }
    }

    /// The output body's acceleration under `drive` with inertia `j` and its friction torque:
    /// with a rigid driveline it carries the wheels, so the friction of rolling and brake acts
    /// on it.
    #[inline(always)]
    fn out_body(&self, at: &Frame, l: &Loads, drive: f64, j: f64) -> (f64, f64) {
        if at.compliant {
            (drive / j, 0.0)
        } else {
            let fr = self.m.vehicle.friction_torque(at.w_v, drive, l.capacity, j);
            ((drive - fr) / j, fr)
        }
    }

    /// The accelerations `(a_e, a_t, a_o)` and the output body's friction under the output
    /// torque `f_o`, the stuck clutches joining their bodies.
    #[inline(always)]
    fn accelerations(
        &self,
        at: &Frame,
        l: &Loads,
        cl: &ClutchTorques,
        b: &BodyTorques,
        f_o: f64,
    ) -> (f64, f64, f64, f64) {
        let m = self.m;
        let (j_e, j_in) = (m.engine.inertia, m.j_in);
        let j_out = m.j_out[self.gear - 1];
        let j_v = if self.reduced { m.j_rigid } else { m.j_wheel };
        let j_o = if at.compliant { j_out } else { j_out + j_v };
        let (f_e, f_t) = (b.f_e, b.f_t);
        match (cl.lock_stuck, cl.stuck_r) {
            (true, Some(rr)) => {
                let (a, fr) =
                    self.out_body(at, l, rr * (f_e + f_t) + f_o, (j_e + j_in) * rr * rr + j_o);
                (rr * a, rr * a, a, fr)
            }
            (true, None) => {
                let a_et = (f_e + f_t) / (j_e + j_in);
                let (a, fr) = self.out_body(at, l, f_o, j_o);
                (a_et, a_et, a, fr)
            }
            (false, Some(rr)) if self.shift.is_none() => {
                // In gear (the common case): the joined inertia is a constant of the gear.
                let a_e = m
                    .engine
                    .limited_derivative(at.w_e, f_e * m.inv_engine_inertia);
                let drive = rr * f_t + f_o;
                let in_gear = if self.reduced {
                    &m.in_gear_inertia_rigid
                } else {
                    &m.in_gear_inertia
                };
                let (j, inv_j) = in_gear[self.gear - 1];
                let (a, fr) = if at.compliant {
                    (drive * inv_j, 0.0)
                } else {
                    let fr = m.vehicle.friction_torque(at.w_v, drive, l.capacity, j);
                    ((drive - fr) * inv_j, fr)
                };
                (a_e, rr * a, a, fr)
            }
            (false, Some(rr)) => {
                let a_e = m
                    .engine
                    .limited_derivative(at.w_e, f_e * m.inv_engine_inertia);
                let (a, fr) = self.out_body(at, l, rr * f_t + f_o, j_in * rr * rr + j_o);
                (a_e, rr * a, a, fr)
            }
            (false, None) => {
                let a_e = m
                    .engine
                    .limited_derivative(at.w_e, f_e * m.inv_engine_inertia);
                let (a, fr) = self.out_body(at, l, f_o, j_o);
                (a_e, f_t / j_in, a, fr)
            }
        }
    }

    /// The bodies' accelerations, the reduced tyre's quasi-steady slip and traction force, and
    /// the stuck clutches' torques (from the bodies' equations).
    #[inline(always)]
    fn motion(
        &self,
        at: &Frame,
        tc: &ConverterTorques,
        l: &Loads,
        cl: &ClutchTorques,
        b: &BodyTorques,
    ) -> Motion {
        let m = self.m;
        let r = at.r;
        let (a_e, a_t, a_o, fr_o) = self.accelerations(at, l, cl, b, b.f_o);
        // The reduced tyre: the traction force the joined wheels and body need and its
        // quasi-steady slip.
        let (mut slip_qs, mut f_x_qs) = (0.0, 0.0);
        if let (Some(ty), true) = (&m.tyre, self.reduced) {
            let rf = &l.rf;
            f_x_qs = rf.drag_n + rf.grade_n + m.vehicle.params.mass_kg * a_o * r;
            slip_qs = ty.slip_for_mu(ty.mu_for_force(f_x_qs, self.normal_n(rf.grade_n), rf.drag_n));
        }
        let (a_v, friction) = if at.compliant {
            let j_v = m.j_wheel;
            let drive = b.t_spring - l.t_road;
            let fr = m.vehicle.friction_torque(at.w_v, drive, l.capacity, j_v);
            ((drive - fr) / j_v, fr)
        } else {
            (a_o, fr_o)
        };
        let t_c = if cl.lock_stuck {
            b.f_e - m.engine.inertia * a_e
        } else {
            cl.t_c_slip
        };
        let tau_g = match cl.stuck_r {
            Some(_) => tc.turbine_nm + t_c - b.slip_in - m.j_in * a_t,
            None => cl.tau_off_slip,
        };
        let t_x = if at.compliant {
            b.t_spring
        } else {
            let into = match cl.stuck_r {
                Some(rr) => rr * tau_g + b.slip_out,
                None => b.slip_out,
            };
            into - m.j_out[self.gear - 1] * a_o
        };
        Motion {
            a_e,
            a_t,
            a_o,
            a_v,
            friction,
            slip_qs,
            f_x_qs,
            t_c,
            tau_g,
            t_x,
        }
    }

    /// Writes the derivatives of the states (the driver's integral apart).
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn derivatives(
        &self,
        at: &Frame,
        tc: &ConverterTorques,
        l: &Loads,
        cl: &ClutchTorques,
        b: &BodyTorques,
        mo: &Motion,
        dy: &mut [f64; NX],
    ) {
        let m = self.m;
        let (w_e, w_t, w_v, r, v) = (at.w_e, at.w_t, at.w_v, at.r, l.v);
        let rf = &l.rf;
        let rolling_share = if l.capacity > 0.0 {
            rf.rolling_n * r / l.capacity
        } else {
            0.0
        };
        let friction_power = mo.friction * w_v;
        dy[idx::W_E] = mo.a_e;
        dy[idx::W_G] = mo.a_o;
        dy[idx::W_V] = mo.a_v;
        dy[idx::PHI] = b.dphi;
        dy[idx::W_T] = mo.a_t;
        dy[idx::X] = v;
        if let (Some((kappa, f_x, a_b)), Some(ty)) = (l.tyre, &m.tyre) {
            dy[idx::V_B] = a_b;
            dy[idx::KAPPA] = ty.slip_rate(w_v * r, v, kappa);
            dy[idx::E_TYRE] = f_x * (w_v * r - v);
        } else if self.reduced && m.tyre.is_some() {
            // The driveline turns ahead of the body by `rim_ahead_mps`: the traction force's
            // power over that speed is the slip loss.
            dy[idx::V_B] = mo.a_v * r;
            dy[idx::KAPPA] = 0.0;
            dy[idx::E_TYRE] = mo.f_x_qs * (w_v * r - v);
        }
        dy[idx::E_ENGINE] = l.t_e * w_e;
        dy[idx::E_CONVERTER] = tc.pump_nm * w_e - tc.turbine_nm * w_t;
        dy[idx::E_DAMPING] = b.damping_power;
        dy[idx::E_ROAD] = match l.tyre {
            None if self.reduced && m.tyre.is_some() => (rf.drag_n + rf.grade_n) * v,
            None => l.t_road * w_v,
            Some(_) => (rf.drag_n + rf.grade_n) * v,
        } + rolling_share * friction_power;
        dy[idx::E_BRAKE] = (1.0 - rolling_share) * friction_power;
        dy[idx::E_LIMITER] = if cl.lock_stuck {
            0.0
        } else {
            (b.f_e - m.engine.inertia * mo.a_e) * w_e
        };
        dy[idx::FUEL] = l.fuel_rate;
        dy[idx::E_CLUTCH] = mo.t_c * (w_e - w_t);
        dy[idx::E_SHIFT_CLUTCH] =
            cl.tau_off_slip * (w_t - at.i_s * at.w_o) + cl.tau_on * (w_t - cl.r_on * at.w_o);
        dy[idx::E_ACCESSORY] = l.t_acc * w_e;
        dy[idx::E_TRANSMISSION] = l.t_pump * w_e + b.t_tx * w_t;
    }

    /// The output sample (the inputs apart).
    #[inline(always)]
    fn output(
        &self,
        y: &[f64; NX],
        at: &Frame,
        tc: &ConverterTorques,
        l: &Loads,
        cl: &ClutchTorques,
        mo: &Motion,
    ) -> Sample {
        let v = l.v;
        Sample {
            gear: self.gear,
            engine_speed_rpm: rad_s_to_rpm(at.w_e),
            engine_torque_nm: l.t_e,
            impeller_torque_nm: tc.pump_nm,
            turbine_speed_rpm: rad_s_to_rpm(at.w_t),
            turbine_torque_nm: tc.turbine_nm,
            speed_ratio: tc.speed_ratio,
            traction_torque_nm: mo.t_x,
            vehicle_speed_mps: v,
            vehicle_speed_kmh: v * 3.6,
            acceleration_mps2: l.tyre.map_or(mo.a_v * at.r, |t| t.2),
            wheel_slip: l.tyre.map_or(mo.slip_qs, |t| t.0),
            distance_m: y[idx::X],
            driveline_twist_rad: y[idx::PHI],
            friction_torque_nm: mo.friction,
            fuel_rate_gps: l.fuel_rate,
            fuel_g: y[idx::FUEL],
            lockup_torque_nm: mo.t_c,
            lockup_locked: cl.lock_stuck,
            gear_clutch_nm: if cl.released {
                cl.tau_off_slip
            } else {
                mo.tau_g
            } + 0.0,
            oncoming_clutch_nm: if cl.released { mo.tau_g } else { cl.tau_on } + 0.0,
            shift_phase: cl.phase,
            ..Sample::default()
        }
    }

    /// Throttle %, brake N m and the driver integral's derivative at `(t, y)`; `left` takes the
    /// scenario's inputs as left limits.
    #[inline(always)]
    pub(super) fn inputs(
        &mut self,
        t: f64,
        y: &[f64; NX],
        left: bool,
        tc: &ConverterTorques,
    ) -> (f64, f64, f64) {
        let Some(speed) = self.trace else {
            let (thr, brake) = self.scenario_inputs(t, left);
            return (thr, brake, 0.0);
        };
        if self.hold {
            let c = driver::hold(&self.m.config.driver);
            return (c.throttle_pct, c.brake_nm, 0.0);
        }
        let h = &mut self.hints;
        let m = self.m;
        let p = &m.config.driver;
        let view = m.driver_view(p, speed, t, y, self.gear, tc, h);
        let n_e = rad_s_to_rpm(y[idx::W_E]);
        let mut col = h.map.col;
        let (cmd, di) = driver::law(p, &view, y[idx::DRIVER_I], |te| {
            throttle_from(&m.torque_inverse, n_e, te, &mut col)
        });
        h.map.col = col;
        (cmd.throttle_pct, cmd.brake_nm, di)
    }

    /// The scenario's throttle and brake at `t` (`left`: the left limits), which need no state:
    /// the inputs of a run without a driver.
    #[inline(always)]
    pub(super) fn scenario_inputs(&mut self, t: f64, left: bool) -> (f64, f64) {
        let (sc, h) = (self.sc, &mut self.hints);
        (
            h.inputs[0].eval(&sc.throttle_pct, t, left, &mut h.throttle),
            h.inputs[1].eval(&sc.brake_nm, t, left, &mut h.brake),
        )
    }

    /// Throttle and brake at `(t, y)`, the scenario's inputs as right limits (controller ticks).
    pub(super) fn commands(&mut self, t: f64, y: &[f64; NX]) -> (f64, f64) {
        if self.trace.is_none() {
            // What `inputs` returns without a driver, with no converter torques formed.
            return self.scenario_inputs(t, false);
        }
        let tc = self.converter_torques(y);
        let (thr, brake, _) = self.inputs(t, y, false, &tc);
        (thr, brake)
    }

    /// [`Plant::commands`] at a controller tick between steps, bypassing the memos (as the
    /// output samples do: the states there are seldom the integrator's, and the memos keep
    /// the entries the next step's evaluations meet).
    pub(super) fn tick_commands(&mut self, t: f64, y: &[f64; NX]) -> (f64, f64) {
        self.hints.memo.off = true;
        let c = self.commands(t, y);
        self.hints.memo.off = false;
        c
    }

    /// Lock-up slip `w_e - w_t`, rad/s.
    pub(super) fn lockup_slip(&self, y: &[f64; NX]) -> f64 {
        y[idx::W_E] - y[idx::W_T]
    }

    /// Slips `(s_off, s_on)` of the shift clutches, rad/s (zero without a shift).
    pub(super) fn shift_slips(&self, y: &[f64; NX]) -> (f64, f64) {
        match &self.shift {
            Some(sh) => {
                let w_o = self.w_out(y);
                (y[idx::W_T] - sh.r_off * w_o, y[idx::W_T] - sh.r_on * w_o)
            }
            None => (0.0, 0.0),
        }
    }

    /// The states an output sample reads (see [`Plant::sample`]): the feedback states, the
    /// distance and the fuel; the samples between steps interpolate only these
    /// ([`Stepper::dense_states`]).
    pub(super) const SAMPLE_STATES: [usize; 10] = [
        idx::W_E,
        idx::W_G,
        idx::W_V,
        idx::PHI,
        idx::W_T,
        idx::DRIVER_I,
        idx::V_B,
        idx::KAPPA,
        idx::X,
        idx::FUEL,
    ];

    /// The states [`Plant::tick_commands`] reads, with those [`OdeSystem::limit`] reads: the
    /// engine, turbine, output and wheel speeds, the body speed and the driver's integral (a
    /// controller tick interpolates only these, [`Stepper::dense_listed`]).
    pub(super) const TICK_STATES: [usize; 6] = [
        idx::W_E,
        idx::W_G,
        idx::W_V,
        idx::W_T,
        idx::DRIVER_I,
        idx::V_B,
    ];

    /// The output sample at `(t, y)`: the plant's full evaluation.
    pub(super) fn sample(&mut self, t: f64, y: &[f64; NX]) -> Sample {
        let mut dy = [0.0; NX];
        let mut s = Sample::default();
        if self.rigid() {
            self.eval_rigid(t, y, &mut dy, Some(&mut s));
        } else {
            self.hints.memo.off = true;
            self.eval(t, y, &mut dy, Some(&mut s));
            self.hints.memo.off = false;
        }
        s
    }

    /// Holds the slipping clutches' directions to their slips at the start of a step at
    /// `(t, y)`, and renews how far the reduced tyre's rim runs ahead of the body
    /// ([`Plant::renew_rim_ahead`]); true when either changed.
    pub(super) fn orient_clutches(&mut self, t: f64, y: &mut [f64; NX]) -> bool {
        let mut changed = self.renew_rim_ahead(t, y);
        if self.m.lockup.is_some() {
            let slip = self.lockup_slip(y);
            changed |= self.lockup_clutch.orient(slip);
        }
        let (s_off, s_on) = self.shift_slips(y);
        if let Some(sh) = self.shift.as_mut() {
            changed |= sh.off.orient(s_off);
            changed |= sh.on.orient(s_on);
        }
        changed
    }

    /// Ends the shift in progress at `t` in state `y` (the on-coming clutch sticks): the new
    /// gear is engaged, the state is put on the new gear's constraint, and the output-side
    /// inertia step (lumped gearboxes) is booked.
    pub(super) fn complete_shift(&mut self, t: f64, y: &mut [f64; NX]) {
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

/// The fast modes: when they may be reduced, and the switches between the full states and the
/// reduced ones (see "Fast modes" in the module documentation of [`crate::simulation`]).
impl Plant<'_> {
    /// Whether the fast modes at `(t, y)` (full states) have settled on their quasi-steady
    /// values: no shift in progress, the last excitation at least [`SETTLE_DWELL_S`] ago, the
    /// twist rate and the tyre's distance from its quasi-steady slip small, and the tyre well
    /// below its peak.
    pub(super) fn settled(&self, t: f64, y: &[f64; NX]) -> bool {
        let m = self.m;
        if self.reduced
            || self.shift.is_some()
            || t < self.excited_at + SETTLE_DWELL_S
            || m.fast_modes != FastModes::Reduced
        {
            return false;
        }
        if m.compliance.is_some() && (y[idx::W_G] - y[idx::W_V]).abs() > SETTLED_TWIST_RATE {
            return false;
        }
        match &m.tyre {
            Some(ty) => {
                let r = m.vehicle.params.wheel_radius_m;
                let v = y[idx::V_B];
                let kappa = y[idx::KAPPA];
                let off = y[idx::W_V] * r - v - v.abs().max(ty.min_speed_mps) * kappa;
                off.abs() <= SETTLED_SLIP_SPEED
                    && ty.mu(kappa).abs() <= REDUCE_BELOW_MU * ty.peak_mu
                    && v.abs() >= REDUCE_ABOVE_SPEED * ty.min_speed_mps
            }
            None => m.compliance.is_some(),
        }
    }

    /// The gearbox-side inertia on the output speed in gear (with the engine when the lock-up
    /// clutch is stuck), kg m^2.
    fn gearbox_side_inertia(&self) -> f64 {
        let m = self.m;
        let rr = m.overall_ratio[self.gear - 1];
        let locked = self.lockup_clutch.is_stuck();
        let j_e = if locked { m.engine.inertia } else { 0.0 };
        m.j_out[self.gear - 1] + (m.j_in + j_e) * rr * rr
    }

    /// Reduces the fast modes at `(t, y)` if the reduced solution starts where the full one
    /// is (traction torque within [`SETTLED_TORQUE_NM`], acceleration within
    /// [`SETTLED_ACCEL_MPS2`]; else nothing changes and it returns false): the driveline's two
    /// sides join as in an inelastic collision (momentum kept), the body keeps its speed and the
    /// rim runs ahead of it by what it does ([`Plant::rim_ahead_mps`]). The kinetic-energy step
    /// of the join is booked as damping loss; the twist is held (its spring energy stays
    /// stored).
    pub(super) fn reduce(&mut self, t: f64, y: &mut [f64; NX]) -> bool {
        let m = self.m;
        let before = self.sample(t, y);
        let mut y1 = *y;
        let (ke0, _) = m.stored_energy(&y1, self.gear);
        if m.compliance.is_some() && y1[idx::W_V] != 0.0 {
            let (ja, jb) = (self.gearbox_side_inertia(), m.j_wheel);
            y1[idx::W_V] = (ja * y1[idx::W_G] + jb * y1[idx::W_V]) / (ja + jb);
        }
        let ahead = self.rim_ahead_mps;
        if m.tyre.is_some() {
            self.rim_ahead_mps = y1[idx::W_V] * m.vehicle.params.wheel_radius_m - y1[idx::V_B];
        }
        self.reduced = true;
        self.limit(&mut y1);
        let after = self.sample(t, &y1);
        if (after.traction_torque_nm - before.traction_torque_nm).abs() > SETTLED_TORQUE_NM
            || (after.acceleration_mps2 - before.acceleration_mps2).abs() > SETTLED_ACCEL_MPS2
        {
            (self.reduced, self.rim_ahead_mps) = (false, ahead);
            return false;
        }
        let (ke1, _) = m.stored_energy(&y1, self.gear);
        y1[idx::E_DAMPING] += ke0 - ke1;
        *y = y1;
        #[cfg(test)]
        probe::record(t, false, before, before, after);
        true
    }

    /// Renews, with the tyre reduced, how far the rim runs ahead of the body to the
    /// quasi-steady slip at `(t, y)`, `w_v r_w - v = |v| kappa_qs` (the body keeps its speed, the
    /// driveline moves; the kinetic-energy step is booked against the tyre slip loss), when it
    /// has moved by more than [`RIM_AHEAD_TOLERANCE_MPS`]; true if it did.
    pub(super) fn renew_rim_ahead(&mut self, t: f64, y: &mut [f64; NX]) -> bool {
        let m = self.m;
        if !self.reduced || m.tyre.is_none() {
            return false;
        }
        let v = y[idx::V_B];
        let ahead = v.abs() * self.sample(t, y).wheel_slip;
        if (ahead - self.rim_ahead_mps).abs() <= RIM_AHEAD_TOLERANCE_MPS {
            return false;
        }
        let (ke0, _) = m.stored_energy(y, self.gear);
        self.rim_ahead_mps = ahead;
        y[idx::W_V] = (v + ahead) / m.vehicle.params.wheel_radius_m;
        self.limit(y);
        let (ke1, _) = m.stored_energy(y, self.gear);
        y[idx::E_TYRE] -= ke1 - ke0;
        true
    }

    /// Whether the held car may come to rest exactly at `(t, y)` ([`Plant::come_to_rest`]): the
    /// driver holds it, its fast modes are full (with a compliant driveline or a tyre; without
    /// either the wheel equation's own stick law keeps it at rest), no shift is in progress,
    /// the lock-up clutch is open and the wheels turn within the brake's stick band.
    pub(super) fn may_rest(&self, y: &[f64; NX]) -> bool {
        let m = self.m;
        self.rest_watched()
            && !self.lockup_clutch.is_stuck()
            && m.vehicle
                .stick_band_mps()
                .is_some_and(|band| (y[idx::W_V] * m.vehicle.params.wheel_radius_m).abs() <= band)
    }

    /// Whether the held car's stop is watched for ([`ClutchEvent::Rest`](super::events::ClutchEvent)):
    /// held, its fast modes full, no shift in progress, a car that comes to rest exactly.
    pub(super) fn rest_watched(&self) -> bool {
        self.hold && !self.reduced && self.shift.is_none() && self.m.rest_reducible()
    }

    /// The speed whose zero is the held car's stop: the body's with a tyre (the wheels lock
    /// before it stops), else the wheels' rim speed, m/s.
    pub(super) fn stop_speed(&self, y: &[f64; NX]) -> f64 {
        if self.m.tyre.is_some() {
            y[idx::V_B]
        } else {
            y[idx::W_V] * self.m.vehicle.params.wheel_radius_m
        }
    }

    /// Puts the held car exactly at rest at `(t, y)` (the body's speed has come to zero, see
    /// [`ClutchEvent::Rest`](super::events::ClutchEvent)): the wheels, the driveline's output
    /// (and the turbine in gear) and the body stop, the brake's static friction holds them (the
    /// wheel equation's stick law at `w_v = 0`) and the fast modes are reduced on that state
    /// (`phi` held, the tyre's slip unread, its lead `w_v r_w - v` zero), so the car stands
    /// still exactly instead of rocking on the tyre's relaxation spring and the driveline's
    /// twist. The kinetic energy the stop removes (the wheels' and the driveline's ring, a few
    /// J at most) is booked as brake work. The car leaves rest ([`Plant::expand`]) when the
    /// driver lets go of it, or when the wheels break away (the drive exceeds the friction).
    pub(super) fn come_to_rest(&mut self, y: &mut [f64; NX]) {
        let m = self.m;
        let (ke0, _) = m.stored_energy(y, self.gear);
        y[idx::W_V] = 0.0;
        y[idx::W_G] = 0.0;
        if m.tyre.is_some() {
            y[idx::V_B] = 0.0;
        }
        self.rim_ahead_mps = 0.0;
        self.reduced = true;
        self.at_rest = true;
        self.limit(y);
        let (ke1, _) = m.stored_energy(y, self.gear);
        y[idx::E_BRAKE] += ke0 - ke1;
    }

    /// Returns to the full states at `(t, y)`, starting them on the reduced solution: the rim
    /// lead is renewed to the quasi-steady slip ([`Plant::renew_rim_ahead`]), the speeds are
    /// kept (the wheels ahead of the body by `|v| kappa_qs`), the tyre takes `kappa = kappa_qs`
    /// and the twist the quasi-steady value of the torque the rigid driveline carried,
    /// `phi = T_x / k_d`. The steps of spring and kinetic energy this makes are booked against
    /// the damping and the tyre slip loss.
    pub(super) fn expand(&mut self, t: f64, y: &mut [f64; NX]) {
        if !self.reduced {
            return;
        }
        self.renew_rim_ahead(t, y);
        #[cfg(test)]
        let before = self.sample(t, y);
        let m = self.m;
        let s = self.sample(t, y);
        #[cfg(test)]
        let renewed = s;
        let (ke0, se0) = m.stored_energy(y, self.gear);
        self.reduced = false;
        self.at_rest = false;
        if let Some((k, _)) = m.compliance {
            y[idx::PHI] = s.traction_torque_nm / k;
        }
        if m.tyre.is_some() {
            // The reduced solution: the body at its speed, the wheels (and the driveline) ahead
            // of it by the quasi-steady slip.
            y[idx::KAPPA] = s.wheel_slip;
            y[idx::W_G] = y[idx::W_V];
        }
        self.limit(y);
        let (ke1, se1) = m.stored_energy(y, self.gear);
        y[idx::E_DAMPING] -= se1 - se0;
        y[idx::E_TYRE] -= ke1 - ke0;
        self.excited_at = t;
        #[cfg(test)]
        probe::record(t, true, before, renewed, self.sample(t, y));
    }
}

impl Plant<'_> {
    /// The driver's law reads the state: it follows the trace and does not hold the car.
    #[inline]
    fn follows_trace(&self) -> bool {
        self.trace.is_some() && !self.hold
    }
}

impl OdeSystem<NX> for Plant<'_> {
    // Distance and the energy integrals are quadratures: the equations read w_e, w_g, w_v, phi,
    // w_t, the driver's integral, the body speed and the tyre slip. One exception, by design:
    // with a thermal model the engine's temperature is a function of the fuel burnt so far
    // (`ThermalParams::warmed`), read from the fuel quadrature, whose stage values the methods
    // do not form, so within a step the temperature is the step start's. The lag is at most
    // `dT/dm_fuel * m_fuel_rate * h`: 0.16 K/g (`compact`: 30 % of 43 kJ/g into 80 kJ/K) times
    // about 0.5 g/s in town and 5 g/s at full load, i.e. 0.002-0.04 K over a 0.026-0.05 s
    // Dormand-Prince step and under 0.1 K over a 1 s Rosenbrock step in cruise, against a 65 K
    // warm-up: the friction and enrichment it sets move by less than 1e-3 of themselves.
    const FEEDBACK: usize = 8;

    /// Without a tyre model the body speed and the slip are unused (see the module docs).
    fn feedback(&self) -> usize {
        if self.m.tyre.is_some() {
            8
        } else {
            6
        }
    }

    fn norm_states(&self) -> usize {
        if self.m.tyre.is_some() {
            NX
        } else {
            NX - 3
        }
    }

    /// The driver's integral is read by nothing without a trace to follow or while the driver
    /// holds the car (its commands are then constants); with the fast modes reduced the twist
    /// and the tyre's slip are read by nothing (rigid driveline, quasi-steady tyre).
    fn reads(&self, j: usize) -> bool {
        match j {
            idx::DRIVER_I => self.follows_trace(),
            idx::PHI | idx::KAPPA => !self.reduced,
            _ => true,
        }
    }

    /// Time enters the equations through the scenario's inputs, the driver's trace (not while
    /// it holds the car), the shift clutches' capacity profiles and the lock-up clutch's ramp
    /// only: with no trace followed and no shift in progress the equations are the same at
    /// `t + dt` when the inputs and the lock-up capacity are (the rigid plant's own input pieces
    /// are not compared: false).
    fn steady_at(&mut self, t: f64, dt: f64) -> bool {
        if self.follows_trace() || self.shift.is_some() || self.rigid() {
            return false;
        }
        let t1 = t + dt;
        if self.m.lockup.is_some() && self.lockup_ramp.at(t) != self.lockup_ramp.at(t1) {
            return false;
        }
        let (l0, l1) = (t >= self.left_at, t1 >= self.left_at);
        let grade = &self.sc.grade_pct;
        let g0 = grade.eval(t, l0, &mut self.hints.grade);
        let g1 = grade.eval(t1, l1, &mut self.hints.grade);
        g0 == g1 && self.scenario_inputs(t, l0) == self.scenario_inputs(t1, l1)
    }

    #[inline]
    fn rhs(&mut self, t: f64, y: &[f64; NX], dy: &mut [f64; NX]) {
        if self.rigid() {
            self.eval_rigid(t, y, dy, None);
        } else {
            self.eval(t, y, dy, None);
        }
    }

    #[inline]
    fn fixed_stages(
        &mut self,
        t: f64,
        h: f64,
        y: &[f64; NX],
        k: &mut [[f64; NX]; 7],
        k0_valid: bool,
        y1: &mut [f64; NX],
    ) -> bool {
        self.rigid() && self.rigid_stages(t, h, y, k, k0_valid, y1)
    }

    #[inline]
    fn limit(&self, y: &mut [f64; NX]) {
        if self.reduced {
            // Rigid driveline, wheels and body as one, the rim ahead of the body by
            // `rim_ahead_mps` (a rigid driveline's `w_g` mirrors `w_v`).
            y[idx::W_G] = y[idx::W_V];
            if self.m.tyre.is_some() {
                y[idx::V_B] =
                    y[idx::W_V] * self.m.vehicle.params.wheel_radius_m - self.rim_ahead_mps;
            }
        }
        if let Some(rr) = self.stuck_ratio() {
            // A stuck gear clutch: the turbine turns with the output.
            y[idx::W_T] = rr * self.w_out(y);
        }
        if self.lockup_clutch.is_stuck() {
            // Stuck lock-up: the engine turns with the turbine.
            y[idx::W_E] = y[idx::W_T];
        } else {
            y[idx::W_E] = self.m.engine.clamp(y[idx::W_E]);
        }
    }

    /// The clutch elements' and the reduced tyre's events ([`ClutchEvent::ROOTS`]).
    #[inline]
    fn root_count(&self) -> usize {
        if self.has_events() {
            ClutchEvent::ROOTS.len()
        } else {
            0
        }
    }

    #[inline]
    fn root_kind(&self, index: usize, t_end: f64) -> Option<RootKind> {
        self.event_kind(ClutchEvent::ROOTS[index], t_end)
    }

    #[inline]
    fn root(&mut self, index: usize, t: f64, y: &[f64; NX]) -> f64 {
        self.event_root(ClutchEvent::ROOTS[index], t, y)
    }

    fn begin_roots(&mut self) {
        self.hints.root_sample = None;
    }

    fn on_accept(&mut self, raw: &[f64; NX], limited: &[f64; NX]) {
        self.account_clamp(raw[idx::W_E], limited[idx::W_E]);
    }
}

/// The switches between the full and the reduced states a test run made, with the output
/// samples just before and after each (per thread: each test runs on its own).
#[cfg(test)]
pub(super) mod probe {
    use super::Sample;
    use std::cell::RefCell;

    /// One switch: its time, its direction and the samples on either side.
    #[derive(Debug, Clone, Copy)]
    pub(in crate::simulation) struct Switch {
        pub(in crate::simulation) t: f64,
        /// Back to the full states (else into the reduced ones).
        pub(in crate::simulation) expand: bool,
        pub(in crate::simulation) before: Sample,
        /// After the renewal of the tyre's rim lead that an expansion starts with (`before`
        /// at a reduction).
        pub(in crate::simulation) renewed: Sample,
        pub(in crate::simulation) after: Sample,
    }

    thread_local! {
        static SWITCHES: RefCell<Vec<Switch>> = const { RefCell::new(Vec::new()) };
    }

    pub(super) fn record(t: f64, expand: bool, before: Sample, renewed: Sample, after: Sample) {
        SWITCHES.with(|s| {
            s.borrow_mut().push(Switch {
                t,
                expand,
                before,
                renewed,
                after,
            })
        });
    }

    /// The switches recorded on this thread since the last call.
    pub(in crate::simulation) fn take() -> Vec<Switch> {
        SWITCHES.with(|s| std::mem::take(&mut *s.borrow_mut()))
    }
}
