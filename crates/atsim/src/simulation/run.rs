//! The run loop: the integrator's steps, the controllers' ticks on the continuous extension,
//! gear changes and samples.

use super::events::{apply_event, ClutchEvent};
use super::plant::{ActiveShift, Hints, Plant};
use super::records::{Halt, Tracker, OPEN_RECORDS};
use super::reduced::RigidHints;
use super::*;
use crate::control::shift::overspeed_limit_rpm;

/// A controller's clock: it ticks at `t = k period`; `k` is the next tick.
#[derive(Debug, Clone, Copy)]
pub(super) struct Clock {
    pub(super) period: f64,
    pub(super) k: u64,
}

impl Clock {
    pub(super) fn next(&self) -> f64 {
        self.k as f64 * self.period
    }
}

/// A controller tick's decision that changes the plant.
#[derive(Debug, Clone, Copy)]
pub(super) enum TickAction {
    /// The driver starts (true) or stops holding the car at rest.
    Hold(bool),
    /// A gear change to this gear starts.
    Shift(usize),
    /// The lock-up schedule changed its command.
    Lockup(Lockup),
}

/// Time tolerance of landings and ticks, s.
pub(super) const EPS: f64 = 1e-9;

/// How far above standstill the trace must be for the driver's ticks to be skipped, m/s
/// ([`Run::skip_driving_ticks`]; far more than the interpolation's rounding).
const SKIP_MARGIN_MPS: f64 = 1e-6;

/// One run in progress: the plant, the integrator, the controllers and the recorder.
///
/// The loop ([`Run::advance`]) takes one integrator step at a time, never past the next input
/// breakpoint, clutch-profile kink or the end. The stepper locates the first clutch event
/// inside each step and cuts the step there ([`StepEnd::Root`], the plant's root functions in
/// [`ClutchEvent::ROOTS`]); the loop then evaluates the controllers' ticks that fall inside
/// the step on the continuous extension ([`Run::first_action`]: [`Run::driver_tick`],
/// [`Run::chart_tick`]); a tick that decides nothing new costs no stop. The step is cut at the earliest tick whose decision changes the plant, the samples
/// before it are taken, and the decision is applied there ([`Run::apply`]); an event's mode
/// change ([`apply_event`]) and the end of a shift ([`Run::end_shift`]) follow the samples. With a fixed-step
/// method the steps land on every tick instead (the benchmark's exact ticks).
pub(super) struct Run<'a, 'r, R: Sink + ?Sized> {
    pub(super) model: &'a Model,
    pub(super) scenario: &'a Scenario,
    pub(super) plant: Plant<'a>,
    pub(super) stepper: Stepper<NX>,
    pub(super) ctrl: ShiftController,
    pub(super) lockup: Lockup,
    /// The shift chart and lock-up schedule.
    pub(super) chart: Clock,
    /// The driver's standstill decision (drive-cycle runs).
    pub(super) driver: Option<Clock>,
    /// Steps land on every tick (fixed-step methods).
    pub(super) land_on_ticks: bool,
    pub(super) out: Tracker<'r, R>,
    pub(super) shift_count: usize,
    pub(super) gear_hint: usize,
    pub(super) sample_period: f64,
    pub(super) n_samples: usize,
    pub(super) next_sample: usize,
}

impl<R: Sink + ?Sized> Run<'_, '_, R> {
    pub(super) fn sample_time(&self, k: usize) -> f64 {
        k as f64 * self.sample_period
    }

    /// Takes the samples strictly before `t` from the last step's continuous extension; false
    /// when the sink ended the run (at a stop the step is cut back to the sample's time).
    pub(super) fn samples_before(&mut self, t: f64) -> bool {
        while self.next_sample < self.n_samples && self.sample_time(self.next_sample) < t - EPS {
            let ts = self.sample_time(self.next_sample);
            let y = self
                .stepper
                .dense_states(&mut self.plant, ts, &Plant::SAMPLE_STATES);
            let s = self.plant.sample(ts, &y);
            self.next_sample += 1;
            if !self.out.push(&s) {
                self.stepper.truncate(&mut self.plant, ts);
                return false;
            }
        }
        true
    }

    /// Takes the samples up to `t` (the present) from the current state.
    pub(super) fn samples_at(&mut self, t: f64) {
        let mut s = Sample::default();
        while self.next_sample < self.n_samples && self.sample_time(self.next_sample) <= t + EPS {
            let ts = self.sample_time(self.next_sample);
            self.plant.sample_now(ts, &mut self.stepper, &mut s);
            self.next_sample += 1;
            if !self.out.push(&s) {
                return;
            }
        }
    }

    /// The next pending tick: its time and whether it is the driver's (first at equal times).
    pub(super) fn next_tick(&self) -> (f64, bool) {
        let tc = self.chart.next();
        match self.driver {
            Some(d) if d.next() <= tc + EPS => (d.next(), true),
            _ => (tc, false),
        }
    }

    /// Runs the pending ticks up to the present on the last step's continuous extension and
    /// returns the first whose decision changes the plant (its tick is consumed; the earlier
    /// ones are committed: the chart's counters advance as at every tick).
    pub(super) fn first_action(&mut self) -> Option<(f64, TickAction)> {
        loop {
            let (t, is_driver) = self.next_tick();
            if t > self.stepper.t() + EPS {
                return None;
            }
            let action = if is_driver {
                self.driver_tick(t)
            } else {
                self.chart_tick(t)
            };
            if let Some(a) = action {
                return Some((t, a));
            }
        }
    }

    /// The driver's tick at `t`: whether it starts or stops holding the car at rest.
    fn driver_tick(&mut self, t: f64) -> Option<TickAction> {
        if let Some(d) = self.driver.as_mut() {
            d.k += 1;
        }
        let speed = self.plant.trace?;
        if !self.plant.hold && self.skip_driving_ticks(speed, t) {
            return None;
        }
        let r = self.model.vehicle.params.wheel_radius_m;
        let p = &self.model.config.driver;
        let h = &mut self.plant.hints;
        let target = speed.eval(t, false, &mut h.target);
        let ahead = speed.eval(t + p.look_ahead_s, false, &mut h.ahead);
        let at_rest = target <= p.standstill_speed_mps && ahead <= p.standstill_speed_mps && {
            let w = self.stepper.dense_one(&mut self.plant, t, idx::W_V);
            driver::at_rest(p, target, ahead, w * r)
        };
        (at_rest != self.plant.hold).then_some(TickAction::Hold(at_rest))
    }

    /// The car not held, the driver's ticks from `t` (just consumed) to the present decide
    /// nothing where the trace is above standstill (the car is at rest only where the trace
    /// is at standstill): when it is, by [`SKIP_MARGIN_MPS`], over all of them, they are
    /// consumed at once (true).
    fn skip_driving_ticks(&mut self, speed: &Signal, t: f64) -> bool {
        let Some(d) = self.driver.as_mut() else {
            return false;
        };
        let t_now = self.stepper.t();
        // The first tick after the present (as `first_action` finds it).
        let mut k_end = d.k;
        while k_end as f64 * d.period <= t_now + EPS {
            k_end += 1;
        }
        let t_last = (k_end - 1) as f64 * d.period;
        let low = speed.min_over(t, t_last, &mut self.plant.hints.target);
        let moving = low > self.model.config.driver.standstill_speed_mps + SKIP_MARGIN_MPS;
        if moving {
            d.k = k_end;
        }
        moving
    }

    /// The shift chart's and the lock-up schedule's tick at `t`: a gear change or a new lock-up
    /// command, if either decides one.
    fn chart_tick(&mut self, t: f64) -> Option<TickAction> {
        let r = self.model.vehicle.params.wheel_radius_m;
        self.chart.k += 1;
        // (With the tyre reduced the wheels turn at the rim speed of the quasi-steady slip.)
        let speed = self.stepper.dense_one(&mut self.plant, t, idx::W_V) * r;
        let (in_shift, gear) = (self.plant.shift.is_some(), self.plant.gear);
        // Overspeed protection acts in gear only (during a shift the engine speed belongs
        // to neither gear).
        let protect = !in_shift && self.ctrl.gear() == gear;
        let engine_rpm = if protect {
            rad_s_to_rpm(self.stepper.dense_one(&mut self.plant, t, idx::W_E))
        } else {
            0.0
        };
        let (plant, stepper) = (&mut self.plant, &mut self.stepper);
        let mut inputs = None;
        let mut commands = || {
            *inputs.get_or_insert_with(|| {
                if plant.trace.is_none() {
                    // What `Plant::commands` returns without a driver (it reads no state), with
                    // no state formed.
                    plant.scenario_inputs(t, false)
                } else {
                    let y = stepper.dense_listed(plant, t, Plant::TICK_STATES);
                    plant.tick_commands(t, &y)
                }
            })
        };
        let desired = match self.scenario.gear.as_ref() {
            Some(g) => g.eval(t, false, &mut self.gear_hint) as usize,
            None => {
                let cfg = &self.model.config;
                if protect {
                    self.ctrl.tick_protected(
                        &cfg.shift,
                        speed,
                        || commands().0,
                        engine_rpm,
                        &cfg.gearbox.ratios,
                        overspeed_limit_rpm(&cfg.engine),
                    );
                } else {
                    self.ctrl.tick_with(&cfg.shift, speed, || commands().0);
                }
                self.ctrl.gear()
            }
        };
        if !in_shift && desired != gear {
            return Some(TickAction::Shift(desired));
        }
        if let (Some(lp), false) = (&self.model.lockup, in_shift) {
            let mut l = self.lockup;
            if l.tick_with(lp, t, gear, speed, &mut commands) {
                return Some(TickAction::Lockup(l));
            }
        }
        None
    }

    /// Restarts the step size after a discontinuity that excites the fast modes
    /// ([`Stepper::restart`]; the co-simulation restarts at the same events and input changes).
    pub(super) fn restart(&mut self) {
        self.stepper.restart();
    }

    /// Applies a tick's decision at the present time `t` (and restarts the step size, see
    /// [`Stepper::restart`]). A lock-up release and a shift's start with the lock-up stuck step
    /// the lock-up torque; the driver's hold, a lock-up apply and a shift's start with the
    /// lock-up open step no torque (their ramps start from zero or from the carried torque) but
    /// start a fast phase, and without the restart its samples and the shift ticks lose accuracy
    /// (measured: README, Speed, "Restarts examined one by one").
    pub(super) fn apply(&mut self, t: f64, action: TickAction) {
        match action {
            TickAction::Hold(hold) => {
                self.plant.hold = hold;
                let mut y = *self.stepper.y();
                if hold {
                    y[idx::DRIVER_I] = 0.0;
                    if self.plant.stop_speed(&y) == 0.0 && self.plant.may_rest(&y) {
                        // Held where it stands still (the run's start): at rest at once.
                        self.plant.come_to_rest(&mut y);
                    }
                } else {
                    // The car leaves rest on the state it stood in.
                    self.plant.expand(t, &mut y);
                }
                self.stepper.set_state(y);
            }
            TickAction::Shift(to) => {
                let mut y = *self.stepper.y();
                self.plant.expand(t, &mut y);
                self.stepper.set_state(y);
                self.start_shift(t, to);
            }
            TickAction::Lockup(l) => {
                self.lockup = l;
                self.plant.lockup_ramp = l.ramp;
                if !l.applied {
                    if self.plant.reduced {
                        // The release steps the torque: the fast modes return to their states.
                        let mut y = *self.stepper.y();
                        self.plant.expand(t, &mut y);
                        self.stepper.set_state(y);
                    }
                    self.plant.lockup_clutch = FrictionClutch::OPEN;
                }
                self.stepper.invalidate();
            }
        }
        self.restart();
    }

    /// Starts the gear change to `to` at `t`: a clutch-to-clutch shift, or an instant ratio
    /// change without shift clutches.
    pub(super) fn start_shift(&mut self, t: f64, to: usize) {
        let model = self.model;
        let plant = &mut self.plant;
        let mut y = *self.stepper.y();
        let (throttle, _) = plant.commands(t, &y);
        let from = plant.gear;
        let speed = y[idx::W_V] * model.vehicle.params.wheel_radius_m;
        self.shift_count += 1;
        if model.lockup.is_some() {
            self.lockup.shifted(t);
            plant.lockup_ramp = self.lockup.ramp;
            plant.lockup_clutch = FrictionClutch::OPEN;
        }
        let mut event = ShiftEvent {
            time_s: t,
            duration_s: 0.0,
            clutch_energy_j: 0.0,
            peak_jerk_mps3: 0.0,
            from_gear: from,
            to_gear: to,
            vehicle_speed_mps: speed,
            throttle_pct: throttle,
        };
        let w_o = plant.w_out(&y);
        match &model.shift_clutches {
            Some(p) => {
                let carried = plant.sample(t, &y).gear_clutch_nm;
                let (r_off, r_on) = (model.overall_ratio[from - 1], model.overall_ratio[to - 1]);
                let record = self.out.open(event);
                plant.shift = Some(ActiveShift {
                    from,
                    to,
                    r_off,
                    r_on,
                    plan: ShiftPlan::new(p, t, carried, w_o, r_off, r_on, model.j_in),
                    off: FrictionClutch::STUCK,
                    on: FrictionClutch::slipping((y[idx::W_T] - r_on * w_o).signum()),
                    released_from: None,
                    loss0: y[idx::E_SHIFT_CLUTCH],
                    record,
                });
                if (y[idx::W_T] - r_on * w_o).abs() < 1e-9 {
                    // Nothing to synchronise (the output stands still).
                    plant.complete_shift(t, &mut y);
                    if let Some(c) = plant.completed.take() {
                        self.out.close(c.record, c.t, c.energy_j);
                    }
                }
            }
            None => {
                // An instant ratio change: w_g is continuous, the turbine speed jumps, and the
                // kinetic energy the turbine side loses, J_in (r_old^2 - r_new^2) w_g^2 / 2
                // (plus any output-side step), is what the shift takes away.
                let (ke_a, _) = model.stored_energy(&y, from);
                plant.gear = to;
                plant.limit(&mut y);
                let (ke_b, _) = model.stored_energy(&y, to);
                plant.shift_j += ke_a - ke_b;
                event.clutch_energy_j = ke_a - ke_b;
                let id = self.out.open(event);
                self.out.close(id, t, ke_a - ke_b);
            }
        }
        self.stepper.set_state(y);
    }

    /// The end of the current segment: the next breakpoint, clutch-profile kink or the end
    /// (and, landing on ticks, the next tick).
    pub(super) fn segment_end(&self, t_bp: f64, duration: f64) -> f64 {
        // The shift clutches' capacity profiles have kinks at the end of the torque phase and
        // at the forced synchronisation: land on them.
        let t_kink = match &self.plant.shift {
            Some(sh) => match sh.released_from {
                Some((t_sync, _)) => sh.plan.release_end(t_sync),
                None => sh
                    .plan
                    .kinks()
                    .into_iter()
                    .find(|&k| k > self.stepper.t() + EPS)
                    .unwrap_or(f64::INFINITY),
            },
            None => f64::INFINITY,
        };
        let t_tick = if self.land_on_ticks {
            self.next_tick().0
        } else {
            f64::INFINITY
        };
        t_bp.min(t_kink).min(t_tick).min(duration)
    }

    /// One integrator step towards `seg_end` with its events, ticks and samples; true when it
    /// reached `seg_end`.
    pub(super) fn advance(&mut self, seg_end: f64) -> Result<bool, SimError> {
        if self.plant.has_events() {
            let mut y = *self.stepper.y();
            if self.plant.orient_clutches(self.stepper.t(), &mut y) {
                if y == *self.stepper.y() {
                    self.stepper.invalidate();
                } else {
                    self.stepper.set_state(y);
                }
            }
        }
        let mut end = self.stepper.step(&mut self.plant, seg_end)?;
        let mut event = match end {
            StepEnd::Root { t_s, index } => Some((t_s, ClutchEvent::ROOTS[index])),
            _ => None,
        };
        let mut action = self.first_action();
        if let Some((t_k, _)) = action {
            if t_k < self.stepper.t() - EPS {
                // The tick comes before the step's end (and before any clutch event in it).
                if !self.samples_before(t_k) {
                    return Ok(false);
                }
                self.stepper.truncate(&mut self.plant, t_k);
                event = None;
                end = StepEnd::Advanced;
            }
        }
        // Samples inside the step, in the mode it was taken in.
        if !self.samples_before(self.stepper.t()) {
            return Ok(false);
        }
        if let Some((t_star, e)) = event {
            if apply_event(&mut self.plant, &mut self.stepper, t_star, e) {
                self.restart();
            }
        }
        let t = self.stepper.t();
        self.end_shift(t);
        // The tick's decision, then any other tick at the same time.
        while let Some((t_k, a)) = action {
            self.apply(t_k, a);
            action = self.first_action();
        }
        self.reduce_if_settled();
        if end == StepEnd::ReachedLimit {
            return Ok(true);
        }
        self.samples_at(t);
        Ok(false)
    }

    /// Ends the shift at `t` when a downshift's release is over, and books a shift that ended
    /// (here or at the on-coming clutch's sync): its record, and the lock-up schedule's delay.
    fn end_shift(&mut self, t: f64) {
        if let Some(release_end) = self.plant.shift.and_then(|sh| {
            sh.released_from
                .map(|(t_sync, _)| sh.plan.release_end(t_sync))
        }) {
            if t >= release_end - EPS {
                let mut y = *self.stepper.y();
                self.plant.complete_shift(t, &mut y);
                self.stepper.set_state(y);
            }
        }
        if let Some(c) = self.plant.completed.take() {
            // (Redundant on the drive cycles, measured: an upshift's end restarted at the
            // on-coming clutch's sync, a downshift's release end at the landing on its kink.)
            self.restart();
            self.plant.excited_at = c.t;
            self.out.close(c.record, c.t, c.energy_j);
            if self.model.lockup.is_some() {
                // The lock-up schedule counts its delay from the end of the shift.
                self.lockup.shifted(c.t);
                self.plant.lockup_ramp = self.lockup.ramp;
            }
        }
    }

    /// Reduces the fast modes when they have settled (after a step, its events and ticks).
    fn reduce_if_settled(&mut self) {
        if !self.model.reducible() {
            return;
        }
        let t = self.stepper.t();
        let mut y = *self.stepper.y();
        if self.plant.settled(t, &y) && self.plant.reduce(t, &mut y) {
            self.stepper.set_state(y);
        }
    }
}

/// The run's duration and number of samples, after checking the scenario and the options.
fn run_length(scenario: &Scenario, opts: &RunOptions) -> Result<(f64, usize), SimError> {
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
    Ok((duration, n_samples_f as usize))
}

impl<R: Sink + ?Sized> Run<'_, '_, R> {
    /// Ends the run at `duration` (or where the sink stopped it): sends the open shift records
    /// and closes the energy audit against the stored energy `(ke0, se0)` at the start.
    fn finish(mut self, duration: f64, ke0: f64, se0: f64) -> Result<RunResult, SimError> {
        let model = self.model;
        let cfg = model.config();
        let (duration, stopped) = match &self.out.halt {
            Some(Halt::Stop(t)) => (*t, true),
            _ => (duration, false),
        };
        self.out.finish(duration);
        if let Some(Halt::Error(e)) = self.out.halt.take() {
            return Err(e.into());
        }
        let run = self;

        let y = *run.stepper.y();
        let plant = &run.plant;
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
            tyre_slip_j: y[idx::E_TYRE],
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
            stopped,
            final_speed_mps: model.body_speed(&y),
            max_speed_mps: run.out.max_speed,
            max_engine_speed_rpm: run.out.max_rpm,
            distance_m: y[idx::X],
            shift_count: run.shift_count,
            final_gear: plant.gear,
            samples: run.out.count,
            solver: run.stepper.stats(),
            energy,
            trace: None,
            fuel,
        })
    }
}

/// The shift controller of a run: the scenario's gear schedule (checked against the
/// gearbox) fixes the initial gear, else the car's shift table does.
fn controller(cfg: &VehicleConfig, scenario: &Scenario) -> Result<ShiftController, SimError> {
    let gears = cfg.gearbox.gear_count();
    scenario.check_gears(gears)?;
    Ok(
        match scenario.gear.as_ref().map(|g| g.eval(0.0, false, &mut 0)) {
            Some(g0) => ShiftController::new(
                &ShiftParams {
                    initial_gear: g0 as usize,
                    ..cfg.shift.clone()
                },
                gears,
            ),
            None => ShiftController::new(&cfg.shift, gears),
        },
    )
}

impl<'a, 'r, R: Sink + ?Sized> Run<'a, 'r, R> {
    /// A run at `t = 0`, before its first ticks: the engine at its initial speed, the turbine
    /// on the initial gear's constraint, the lock-up clutch open.
    fn new(
        model: &'a Model,
        scenario: &'a Scenario,
        trace: Option<&'a Signal>,
        opts: &RunOptions,
        rec: &'r mut R,
        n_samples: usize,
    ) -> Result<Self, SimError> {
        let cfg = model.config();
        let ctrl = controller(cfg, scenario)?;
        let plant = Plant {
            m: model,
            sc: scenario,
            gear: ctrl.gear(),
            left_at: f64::INFINITY,
            hints: Hints {
                rigid: RigidHints::for_run(model, scenario),
                ..Hints::default()
            },
            clamp_j: 0.0,
            trace,
            hold: false,
            lockup_clutch: FrictionClutch::OPEN,
            lockup_ramp: Ramp::OPEN,
            shift: None,
            shift_j: 0.0,
            completed: None,
            reduced: false,
            at_rest: false,
            excited_at: 0.0,
            rim_ahead_mps: 0.0,
        };
        let mut y0 = [0.0; NX];
        y0[idx::W_E] = rpm_to_rad_s(cfg.engine.initial_speed_rpm);
        plant.limit(&mut y0);
        let stepper = Stepper::new(cfg.solver.clone(), 0.0, y0).map_err(|e| e.within("solver"))?;
        rec.begin(n_samples);
        let out = Tracker {
            rec,
            halt: None,
            max_speed: f64::NEG_INFINITY,
            max_rpm: f64::NEG_INFINITY,
            count: 0,
            last: None,
            open: [None; OPEN_RECORDS],
            next_id: 0,
        };
        Ok(Run {
            model,
            scenario,
            plant,
            stepper,
            ctrl,
            lockup: Lockup::default(),
            chart: Clock {
                period: cfg.shift.sample_period_s,
                k: 1,
            },
            driver: trace.map(|_| Clock {
                period: cfg.driver.sample_period_s,
                k: 0,
            }),
            land_on_ticks: !cfg.solver.is_adaptive(),
            out,
            shift_count: 0,
            gear_hint: 0,
            sample_period: opts.sample_period_s,
            n_samples,
            next_sample: 0,
        })
    }

    /// `t = 0`: the driver's first decision, the chart's first tick enters its defaults, and
    /// the first sample.
    fn start(&mut self) {
        while let Some((t, a)) = self.first_action() {
            self.apply(t, a);
        }
        let mut h0 = 0;
        self.ctrl.tick(
            &self.model.config().shift,
            self.scenario.throttle_pct.eval(0.0, false, &mut h0),
            0.0,
        );
        let s0 = self.plant.sample(0.0, self.stepper.y());
        self.out.push(&s0);
        self.next_sample = 1;
    }
}

pub(super) fn run<R: Sink + ?Sized>(
    model: &Model,
    scenario: &Scenario,
    trace: Option<&Signal>,
    opts: &RunOptions,
    rec: &mut R,
) -> Result<RunResult, SimError> {
    let (duration, n_samples) = run_length(scenario, opts)?;
    let adaptive = model.config().solver.is_adaptive();
    let breakpoints: Vec<(f64, bool)> = scenario
        .breakpoints()
        .into_iter()
        .filter(|&(t, jump)| (adaptive || jump) && t < duration)
        .collect();
    let mut run = Run::new(model, scenario, trace, opts, rec, n_samples)?;
    let (ke0, se0) = model.stored_energy(run.stepper.y(), run.plant.gear);
    run.start();
    let mut bp_i = 0;
    // The loop ends early when the sink stops the run (or fails).
    while !run.out.halted() {
        // The segment's end is found anew at every step: an event or a tick may have moved it.
        let (t_bp, jump) = breakpoints
            .get(bp_i)
            .copied()
            .unwrap_or((f64::INFINITY, false));
        let seg_end = run.segment_end(t_bp, duration);
        run.plant.left_at = seg_end;
        if !run.advance(seg_end)? {
            continue;
        }
        run.plant.left_at = f64::INFINITY;
        if (seg_end - t_bp).abs() <= EPS {
            bp_i += 1;
            run.stepper.invalidate();
            if jump {
                // An input's step excites the driveline like a shift does.
                run.restart();
            }
        } else if seg_end < duration - EPS {
            // A shift clutch's capacity profile has a kink here: the torque is continuous, its
            // slope is not. The restart resolves the phase that starts (without it UDDS lost a
            // shift pair at rtol 5e-4: README, Speed, "Restarts examined one by one").
            run.restart();
        }
        run.samples_at(seg_end);
        if seg_end >= duration - EPS {
            break;
        }
    }
    run.finish(duration, ke0, se0)
}
