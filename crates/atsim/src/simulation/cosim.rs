//! Co-simulation: a resumable run whose inputs come from outside, one communication step at a
//! time (what an FMU's `doStep` needs).
//!
//! A master sets the inputs `u = (throttle %, brake N m, grade %, commanded gear)` and asks for
//! the state at `t_end`; each input has the range a scenario file's signal has (throttle
//! 0..=100 %, brake 0..=1e5 N m, grade -100..=100 %: [`THROTTLE_RANGE`], [`BRAKE_RANGE`],
//! [`GRADE_RANGE`]), a gear 1..=n of the box, and a value outside it is refused naming the input; the inputs are held constant over `[t, t_end]` (zero-order hold, the
//! FMI co-simulation convention). Inside the step the run is exactly [`simulate`]'s loop
//! (`Run`): the same integrator with its error control, the same clutch events located inside
//! the steps and the same controller ticks at `t = k T_c`, so the result depends on the
//! communication step only through the sampling of the inputs. The integrator lands on every
//! communication point (an input may jump there) and restarts its derivative there when the
//! inputs changed (and the Rosenbrock method's step size, as `simulate` does at an input's
//! jump). A controller tick that falls on a communication point is taken at the start
//! of the next step, with its inputs (a tick on an input jump sees the new value, as in
//! [`simulate`]); so a co-simulation equals `simulate` of the inputs as the master samples them,
//! and at 0.01 s steps the benchmark manoeuvres themselves (speeds within 0.1 %, the same
//! shifts; tested).
//!
//! The commanded gear, when given, replaces the shift map (an external TCU): the gear changes
//! at the next controller tick, as with a scenario's `gear` signal. Back to the shift map, the
//! controller resumes from the gear engaged.
//!
//! A co-simulation integrates the fast modes as states ([`FastModes::Full`]): the reduced
//! modes switch on step ends, which here would follow the master's communication step, so the
//! result would depend on it. It therefore equals `simulate` of the full model (`atsim run
//! --fast-modes full`).
//!
//! [`CoSim::state`] / [`CoSim::set_state`] take and restore a [`CoSimState`] (a clone of every
//! changing part: integrator, plant modes, controllers), so a master can roll back. A step
//! allocates nothing; only a change of the model or of the gear mode (shift map / commanded)
//! rebuilds the shift controller.

use super::plant::{ActiveShift, Hints, Plant};
use super::records::{ShiftRecord, Tracker, OPEN_RECORDS};
use super::run::{Clock, Run, EPS};
use super::*;
use crate::scenario::MAX_DURATION_S;

/// The inputs over one communication step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Inputs {
    /// Throttle, % (0..=100).
    pub throttle_pct: f64,
    /// Brake torque at the wheels, N m (0..=1e5).
    pub brake_nm: f64,
    /// Road grade, %, + uphill (|grade| <= 100).
    pub grade_pct: f64,
    /// Commanded gear (1-based): `None` lets the shift map choose.
    pub gear: Option<usize>,
}

impl Default for Inputs {
    fn default() -> Self {
        Inputs {
            throttle_pct: 0.0,
            brake_nm: 0.0,
            grade_pct: 0.0,
            gear: None,
        }
    }
}

/// The range of one co-simulation input (the FMU's `min`/`max` and its error text come from it).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InputRange {
    /// The input's name (the FMU's variable).
    pub name: &'static str,
    /// Smallest value accepted.
    pub min: f64,
    /// Largest value accepted.
    pub max: f64,
    /// The rule an error states.
    pub rule: &'static str,
}

impl InputRange {
    /// `v` if it is a finite number within the range, else an error naming the input.
    pub fn check(&self, v: f64) -> Result<f64, ParamError> {
        if v.is_finite() && (self.min..=self.max).contains(&v) {
            Ok(v)
        } else {
            Err(ParamError::new(self.name, v, self.rule))
        }
    }
}

/// Throttle: the scenario files' range.
pub const THROTTLE_RANGE: InputRange = InputRange {
    name: "throttle_pct",
    min: 0.0,
    max: 100.0,
    rule: "must be a number in 0..=100 %",
};

/// Brake torque at the wheels: the scenario files' bound `brake_nm <= 1e5 N m` (a car's wheel
/// brakes; see `Scenario::validate`).
pub const BRAKE_RANGE: InputRange = InputRange {
    name: "brake_nm",
    min: 0.0,
    max: 1e5,
    rule: "must be a number in 0..=1e5 N m (a car's wheel brakes)",
};

/// Road grade: the scenario files' range.
pub const GRADE_RANGE: InputRange = InputRange {
    name: "grade_pct",
    min: -100.0,
    max: 100.0,
    rule: "must be a number in -100..=100 %",
};

impl Inputs {
    /// Checks every input for a gearbox with `gears` gears; the error names the input.
    pub fn validate(&self, gears: usize) -> Result<(), ParamError> {
        THROTTLE_RANGE.check(self.throttle_pct)?;
        BRAKE_RANGE.check(self.brake_nm)?;
        GRADE_RANGE.check(self.grade_pct)?;
        if let Some(g) = self.gear {
            if g == 0 || g > gears {
                return Err(ParamError::new(
                    "gear",
                    g,
                    format!("the gearbox has gears 1..={gears}"),
                ));
            }
        }
        Ok(())
    }
}

/// Every changing part of a co-simulation: restore it with [`CoSim::set_state`].
#[derive(Debug, Clone)]
pub struct CoSimState {
    gear: usize,
    hints: Hints,
    clamp_j: f64,
    lockup_clutch: FrictionClutch,
    lockup_ramp: Ramp,
    shift: Option<ActiveShift>,
    shift_j: f64,
    stepper: Stepper<NX>,
    ctrl: ShiftController,
    lockup: Lockup,
    chart: Clock,
    shift_count: usize,
    max_speed: f64,
    max_rpm: f64,
    open: [Option<(usize, ShiftRecord)>; OPEN_RECORDS],
    next_id: usize,
    inputs: Inputs,
    out: Sample,
}

/// A resumable run driven by external inputs (see the module documentation).
#[derive(Debug, Clone)]
pub struct CoSim {
    model: Model,
    scenario: Scenario,
    /// The prescribed-gear signal while the shift map decides (kept to avoid reallocating).
    spare_gear: Option<Signal>,
    state: CoSimState,
}

impl CoSim {
    /// Starts at `t = 0` at rest with the inputs `u0` (the initial gear is `u0.gear` or the
    /// configuration's `shift.initial_gear`).
    pub fn new(model: Model, u0: &Inputs) -> Result<CoSim, SimError> {
        let model = model.with_fast_modes(FastModes::Full);
        let cfg = model.config();
        let gears = cfg.gearbox.gear_count();
        u0.validate(gears).map_err(|e| e.within("inputs"))?;
        let scenario = Scenario {
            duration_s: MAX_DURATION_S,
            throttle_pct: Signal::constant(u0.throttle_pct),
            brake_nm: Signal::constant(u0.brake_nm),
            grade_pct: Signal::constant(u0.grade_pct),
            gear: u0.gear.map(|g| Signal::constant(g as f64)),
        };
        let ctrl = ShiftController::new(
            &ShiftParams {
                initial_gear: u0.gear.unwrap_or(cfg.shift.initial_gear),
                ..cfg.shift.clone()
            },
            gears,
        );
        let mut y0 = [0.0; NX];
        y0[idx::W_E] = rpm_to_rad_s(cfg.engine.initial_speed_rpm);
        let stepper = Stepper::new(cfg.solver.clone(), 0.0, y0).map_err(|e| e.within("solver"))?;
        let state = CoSimState {
            gear: ctrl.gear(),
            hints: Hints::default(),
            clamp_j: 0.0,
            lockup_clutch: FrictionClutch::OPEN,
            lockup_ramp: Ramp::OPEN,
            shift: None,
            shift_j: 0.0,
            stepper,
            ctrl,
            lockup: Lockup::default(),
            chart: Clock {
                period: cfg.shift.sample_period_s,
                k: 1,
            },
            shift_count: 0,
            max_speed: f64::NEG_INFINITY,
            max_rpm: f64::NEG_INFINITY,
            open: [None; OPEN_RECORDS],
            next_id: 0,
            inputs: *u0,
            out: Sample::default(),
        };
        let mut co = CoSim {
            spare_gear: Some(Signal::constant(1.0)),
            model,
            scenario,
            state,
        };
        co.with_run(|run| {
            // The turbine starts on the initial gear's constraint.
            let mut y = *run.stepper.y();
            run.plant.limit(&mut y);
            run.stepper.set_state(y);
            // t = 0: the chart's first tick enters its defaults (as in `simulate`).
            while let Some((t, a)) = run.first_action() {
                run.apply(t, a);
            }
            let cfg = run.model.config();
            run.ctrl
                .tick(&cfg.shift, run.scenario.throttle_pct.points[0][1], 0.0);
            Ok(())
        })?;
        Ok(co)
    }

    /// The model it runs.
    pub fn model(&self) -> &Model {
        &self.model
    }

    /// The present time, s.
    pub fn time_s(&self) -> f64 {
        self.state.stepper.t()
    }

    /// The outputs at the present time (after the last step).
    pub fn outputs(&self) -> &Sample {
        &self.state.out
    }

    /// The integrated states at the present time (see [`idx`]).
    pub fn states(&self) -> &[f64; NX] {
        self.state.stepper.y()
    }

    /// Gear changes started so far.
    pub fn shift_count(&self) -> usize {
        self.state.shift_count
    }

    /// When the last gear change started, s, with its gears `(from, to)`.
    pub fn last_shift(&self) -> Option<(f64, usize, usize)> {
        let id = self.state.next_id.checked_sub(1)?;
        match &self.state.open[id % OPEN_RECORDS] {
            Some((i, r)) if *i == id => Some((r.event.time_s, r.event.from_gear, r.event.to_gear)),
            _ => None,
        }
    }

    /// A copy of every changing part (allocates: the shift controller's bounds).
    pub fn state(&self) -> CoSimState {
        self.state.clone()
    }

    /// Restores a state taken from a co-simulation of a model with the same gearbox.
    pub fn set_state(&mut self, state: &CoSimState) {
        self.state.clone_from(state);
        self.sync_gear_mode();
    }

    /// Replaces the model (tuned parameters) keeping the state: the gear count must stay; the
    /// turbine is put back on the engaged gear's ratio and the shift controller is rebuilt in
    /// the engaged gear with the new map.
    pub fn set_model(&mut self, model: Model) -> Result<(), ParamError> {
        let model = model.with_fast_modes(FastModes::Full);
        let gears = model.config().gearbox.gear_count();
        let had = self.model.config().gearbox.gear_count();
        if gears != had {
            return Err(ParamError::new(
                "gearbox.ratios",
                gears,
                format!("a tuned model must keep the {had} gears of the one it replaces"),
            ));
        }
        self.model = model;
        let cfg = self.model.config();
        let st = &mut self.state;
        let ctrl = ShiftController::new(
            &ShiftParams {
                initial_gear: st.ctrl.gear(),
                ..cfg.shift.clone()
            },
            gears,
        );
        st.ctrl = ctrl;
        // Its first tick enters its defaults (as at the start of a run): the next one decides.
        let (throttle, speed) = (st.inputs.throttle_pct, st.out.vehicle_speed_mps);
        st.ctrl.tick(&cfg.shift, throttle, speed);
        let (t, y) = (st.stepper.t(), *st.stepper.y());
        if st.chart.period != cfg.shift.sample_period_s {
            // The next tick on the new period's grid after the present.
            st.chart.period = cfg.shift.sample_period_s;
            st.chart.k = ((t / st.chart.period + EPS).floor() + 1.0) as u64;
        }
        // A new integrator with the tuned settings, from the present state.
        st.stepper = Stepper::new(cfg.solver.clone(), t, y).map_err(|e| e.within("solver"))?;
        let r = self.with_run(|run| {
            let mut y = *run.stepper.y();
            run.plant.limit(&mut y);
            run.stepper.set_state(y);
            Ok(())
        });
        r.map_err(|e| match e {
            SimError::Invalid(p) => p,
            SimError::Solver(s) => ParamError::new("solver", "(state)", s.to_string()),
            SimError::Sink(s) => ParamError::new("output", "(sink)", s.to_string()),
        })
    }

    /// Integrates to `t_end` with the inputs `u` held constant from the present time.
    ///
    /// # Errors
    ///
    /// An input out of its range, `t_end` not after the present time (or beyond 24 h), or the
    /// integrator failing. After an input or time error nothing has changed.
    pub fn advance_to(&mut self, t_end: f64, u: &Inputs) -> Result<(), SimError> {
        let gears = self.model.config().gearbox.gear_count();
        u.validate(gears).map_err(|e| e.within("inputs"))?;
        let t0 = self.time_s();
        if !(t_end.is_finite() && t_end > t0 + EPS && t_end <= MAX_DURATION_S) {
            return Err(ParamError::new(
                "t_end_s",
                t_end,
                format!(
                    "must come more than {EPS} s after the present time {t0} s and be at most \
                     {MAX_DURATION_S} s (24 h)"
                ),
            )
            .into());
        }
        let sc = &mut self.scenario;
        if *u != self.state.inputs {
            // The inputs jump at the communication point: no derivative carries over, and the
            // step size restarts as at an input's jump in `simulate` (the same steps, so the
            // same result with the Rosenbrock method too).
            self.state.stepper.invalidate();
            self.state.stepper.restart();
            sc.throttle_pct.points[0][1] = u.throttle_pct;
            sc.brake_nm.points[0][1] = u.brake_nm;
            sc.grade_pct.points[0][1] = u.grade_pct;
            if u.gear != self.state.inputs.gear {
                if let Some(g) = u.gear {
                    let mut s = sc
                        .gear
                        .take()
                        .or_else(|| self.spare_gear.take())
                        .unwrap_or_else(|| Signal::constant(1.0));
                    s.points[0][1] = g as f64;
                    sc.gear = Some(s);
                } else {
                    self.spare_gear = sc.gear.take();
                }
            }
            let back_to_map = u.gear.is_none() && self.state.inputs.gear.is_some();
            self.state.inputs = *u;
            if back_to_map {
                self.state.ctrl = ShiftController::new(
                    &ShiftParams {
                        initial_gear: self.state.gear,
                        ..self.model.config().shift.clone()
                    },
                    gears,
                );
                let speed = self.state.out.vehicle_speed_mps;
                let cfg = self.model.config();
                self.state.ctrl.tick(&cfg.shift, u.throttle_pct, speed);
            }
        }
        self.with_run(|run| {
            // A tick at the present time (the last step's end) sees the new inputs, as a tick
            // on an input jump does in `simulate` (inputs as right limits).
            while let Some((t, a)) = run.first_action() {
                run.apply(t, a);
            }
            let mut deferred = false;
            loop {
                if !deferred && (run.chart.next() - t_end).abs() <= EPS {
                    // The tick at the communication point waits for the next step's inputs.
                    run.chart.k += 1;
                    deferred = true;
                }
                let seg_end = run.segment_end(f64::INFINITY, t_end);
                run.plant.left_at = seg_end;
                let reached = run.advance(seg_end);
                if deferred
                    && (reached.is_err() || (matches!(reached, Ok(true)) && seg_end >= t_end - EPS))
                {
                    run.chart.k -= 1;
                }
                if !reached? {
                    continue;
                }
                run.plant.left_at = f64::INFINITY;
                if seg_end >= t_end - EPS {
                    return Ok(());
                }
            }
        })
    }

    /// The scenario's gear signal agrees with the state's inputs (after a restore).
    fn sync_gear_mode(&mut self) {
        let sc = &mut self.scenario;
        let u = self.state.inputs;
        sc.throttle_pct.points[0][1] = u.throttle_pct;
        sc.brake_nm.points[0][1] = u.brake_nm;
        sc.grade_pct.points[0][1] = u.grade_pct;
        match u.gear {
            Some(g) => {
                let mut s = sc
                    .gear
                    .take()
                    .or_else(|| self.spare_gear.take())
                    .unwrap_or_else(|| Signal::constant(1.0));
                s.points[0][1] = g as f64;
                sc.gear = Some(s);
            }
            None => {
                if let Some(s) = sc.gear.take() {
                    self.spare_gear = Some(s);
                }
            }
        }
    }

    /// Runs `f` on the loop built over the state, then takes the state back with the outputs
    /// at the present time.
    fn with_run(
        &mut self,
        f: impl FnOnce(&mut Run<'_, '_, NullRecorder>) -> Result<(), SimError>,
    ) -> Result<(), SimError> {
        let model = &self.model;
        let st = &mut self.state;
        let mut rec = NullRecorder;
        let placeholder = || ShiftController::new(&model.config().shift, 0);
        // A copy of plain arrays (the configuration holds only numbers): no allocation.
        let stepper = st.stepper.clone();
        let mut run = Run {
            model,
            scenario: &self.scenario,
            plant: Plant {
                m: model,
                sc: &self.scenario,
                gear: st.gear,
                left_at: f64::INFINITY,
                // The inputs may change between calls: their pieces are looked up anew.
                hints: Hints {
                    rigid: Default::default(),
                    inputs: Default::default(),
                    ..st.hints
                },
                clamp_j: st.clamp_j,
                trace: None,
                hold: false,
                lockup_clutch: st.lockup_clutch,
                lockup_ramp: st.lockup_ramp,
                shift: st.shift,
                shift_j: st.shift_j,
                completed: None,
                reduced: false,
                at_rest: false,
                excited_at: 0.0,
                rim_ahead_mps: 0.0,
            },
            stepper,
            ctrl: std::mem::replace(&mut st.ctrl, placeholder()),
            lockup: st.lockup,
            chart: st.chart,
            driver: None,
            land_on_ticks: !model.config().solver.is_adaptive(),
            out: Tracker {
                rec: &mut rec,
                max_speed: st.max_speed,
                max_rpm: st.max_rpm,
                count: 0,
                last: None,
                open: st.open,
                next_id: st.next_id,
                halt: None,
            },
            shift_count: st.shift_count,
            gear_hint: 0,
            sample_period: 1.0,
            n_samples: 0,
            next_sample: 0,
        };
        let r = f(&mut run);
        let t = run.stepper.t();
        let y = *run.stepper.y();
        let out = run.plant.sample(t, &y);
        st.gear = run.plant.gear;
        st.hints = run.plant.hints;
        st.clamp_j = run.plant.clamp_j;
        st.lockup_clutch = run.plant.lockup_clutch;
        st.lockup_ramp = run.plant.lockup_ramp;
        st.shift = run.plant.shift;
        st.shift_j = run.plant.shift_j;
        st.ctrl = run.ctrl;
        st.lockup = run.lockup;
        st.chart = run.chart;
        st.shift_count = run.shift_count;
        st.max_speed = run.out.max_speed.max(out.vehicle_speed_mps);
        st.max_rpm = run.out.max_rpm.max(out.engine_speed_rpm);
        st.open = run.out.open;
        st.next_id = run.out.next_id;
        st.stepper = run.stepper;
        st.out = out;
        r
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::preset;
    use crate::scenario::{maneuver, Interpolation};

    /// Drives `sc`'s inputs through a co-simulation at communication step `h` (sampled at the
    /// start of each step); returns the speed at every whole second and the shifts started.
    fn drive(model: &Model, sc: &Scenario, h: f64) -> (Vec<f64>, Vec<(f64, usize, usize)>) {
        let mut hints = [0; 3];
        let mut u_at = |t: f64| Inputs {
            throttle_pct: sc.throttle_pct.eval(t, false, &mut hints[0]),
            brake_nm: sc.brake_nm.eval(t, false, &mut hints[1]),
            grade_pct: sc.grade_pct.eval(t, false, &mut hints[2]),
            gear: None,
        };
        let mut co = CoSim::new(model.clone(), &u_at(0.0)).unwrap();
        let n = (sc.duration_s / h).round() as usize;
        let per_s = (1.0 / h).round() as usize;
        let (mut speeds, mut shifts) = (vec![co.outputs().vehicle_speed_mps], vec![]);
        for k in 0..n {
            let u = u_at(k as f64 * h);
            co.advance_to((k + 1) as f64 * h, &u).unwrap();
            if co.shift_count() > shifts.len() {
                shifts.push(co.last_shift().unwrap());
            }
            if (k + 1) % per_s == 0 {
                speeds.push(co.outputs().vehicle_speed_mps);
            }
        }
        (speeds, shifts)
    }

    fn reference(model: &Model, sc: &Scenario) -> (Vec<f64>, Vec<(f64, usize, usize)>) {
        let mut rec = MemoryRecorder::default();
        let opts = RunOptions {
            sample_period_s: 1.0,
            duration_s: None,
        };
        let full = model.clone().with_fast_modes(FastModes::Full);
        simulate(&full, sc, &opts, &mut rec).unwrap();
        let speeds = rec.samples.iter().map(|s| s.vehicle_speed_mps).collect();
        let shifts = rec
            .shifts
            .iter()
            .map(|s| (s.time_s, s.from_gear, s.to_gear))
            .collect();
        (speeds, shifts)
    }

    /// `sc` with its inputs sampled at `t = k h` and held (what a master feeds at step `h`).
    fn sampled(sc: &Scenario, h: f64) -> Scenario {
        let n = (sc.duration_s / h).round() as usize;
        let zoh = |s: &Signal| {
            let mut hint = 0;
            let pts = (0..n)
                .map(|k| {
                    let t = k as f64 * h;
                    [t, s.eval(t, false, &mut hint)]
                })
                .collect();
            Signal::new(Interpolation::Previous, pts)
        };
        Scenario {
            duration_s: sc.duration_s,
            throttle_pct: zoh(&sc.throttle_pct),
            brake_nm: zoh(&sc.brake_nm),
            grade_pct: zoh(&sc.grade_pct),
            gear: None,
        }
    }

    /// Shifts at the same ticks; speeds at every second within 0.1 %.
    fn assert_same(
        what: &str,
        (v, s): &(Vec<f64>, Vec<(f64, usize, usize)>),
        (v_ref, s_ref): &(Vec<f64>, Vec<(f64, usize, usize)>),
    ) {
        // At least two shifts (compact, with its losses, reaches 3rd in the 20 s).
        assert!(s_ref.len() >= 2, "{what}: {s_ref:?}");
        assert_eq!(s.len(), s_ref.len(), "{what}: {s:?} vs {s_ref:?}");
        for (a, b) in s.iter().zip(s_ref) {
            assert_eq!((a.1, a.2), (b.1, b.2), "{what}");
            assert!((a.0 - b.0).abs() < 1e-9, "{what}: shift {a:?} vs {b:?}");
        }
        assert_eq!(v.len(), v_ref.len());
        for (i, (a, b)) in v.iter().zip(v_ref).enumerate() {
            let tol = 1e-3 * b.abs().max(1.0);
            assert!((a - b).abs() <= tol, "{what}, t = {i} s: {a} vs {b} m/s");
        }
    }

    /// At 0.01 s the co-simulation matches `simulate` of the manoeuvre itself; at any step it
    /// matches `simulate` of the inputs as the master samples them.
    fn assert_matches(preset_name: &str, maneuver_name: &str, also_coarse: bool) {
        let model = Model::new(preset::by_name(preset_name).unwrap()).unwrap();
        let sc = maneuver(maneuver_name).unwrap();
        let what = |h: f64, r: &str| format!("{preset_name} {maneuver_name} h = {h} vs {r}");
        let fine = drive(&model, &sc, 0.01);
        assert_same(&what(0.01, "simulate"), &fine, &reference(&model, &sc));
        for h in [0.01, 0.1] {
            let co = drive(&model, &sc, h);
            let r = reference(&model, &sampled(&sc, h));
            assert_same(&what(h, "simulate of the sampled inputs"), &co, &r);
            if also_coarse {
                assert_same(&what(h, "simulate"), &co, &reference(&model, &sc));
            }
        }
    }

    #[test]
    fn passing_through_communication_steps_matches_simulate() {
        for p in ["sldemo", "seed", "compact"] {
            assert_matches(p, "passing", false);
        }
    }

    #[test]
    fn full_throttle_through_communication_steps_matches_simulate() {
        for p in ["sldemo", "seed", "compact"] {
            assert_matches(p, "full-throttle", true);
        }
    }

    #[test]
    fn a_restored_state_repeats_the_run() {
        let model = Model::new(preset::seed()).unwrap();
        let u = Inputs {
            throttle_pct: 80.0,
            ..Inputs::default()
        };
        let mut co = CoSim::new(model, &u).unwrap();
        co.advance_to(3.0, &u).unwrap();
        let saved = co.state();
        co.advance_to(6.0, &u).unwrap();
        let (a, shifts) = (*co.outputs(), co.shift_count());
        co.set_state(&saved);
        assert_eq!(co.time_s(), 3.0);
        co.advance_to(6.0, &u).unwrap();
        assert_eq!(*co.outputs(), a);
        assert_eq!(co.shift_count(), shifts);
        assert!(a.vehicle_speed_mps > 5.0, "{a:?}");
    }

    #[test]
    fn a_commanded_gear_overrides_the_map_and_bad_inputs_are_refused() {
        let model = Model::new(preset::seed()).unwrap();
        let mut u = Inputs {
            throttle_pct: 100.0,
            gear: Some(1),
            ..Inputs::default()
        };
        let mut co = CoSim::new(model, &u).unwrap();
        co.advance_to(4.0, &u).unwrap();
        assert_eq!(co.outputs().gear, 1);
        assert_eq!(co.shift_count(), 0);
        u.gear = Some(2);
        co.advance_to(4.5, &u).unwrap();
        assert_eq!(co.last_shift().map(|s| (s.1, s.2)), Some((1, 2)));
        u.gear = None;
        co.advance_to(8.0, &u).unwrap();
        assert!(co.outputs().gear >= 2);
        let before = *co.outputs();
        for (bad, field) in [
            (
                Inputs {
                    throttle_pct: 101.0,
                    ..u
                },
                "inputs.throttle_pct",
            ),
            (
                Inputs {
                    throttle_pct: f64::NAN,
                    ..u
                },
                "inputs.throttle_pct",
            ),
            (
                Inputs {
                    brake_nm: -1.0,
                    ..u
                },
                "inputs.brake_nm",
            ),
            (
                Inputs {
                    brake_nm: f64::MAX,
                    ..u
                },
                "inputs.brake_nm",
            ),
            (
                Inputs {
                    brake_nm: 1.0001e5,
                    ..u
                },
                "inputs.brake_nm",
            ),
            (
                Inputs {
                    grade_pct: -100.5,
                    ..u
                },
                "inputs.grade_pct",
            ),
            (Inputs { gear: Some(9), ..u }, "inputs.gear"),
        ] {
            let e = co.advance_to(9.0, &bad).unwrap_err().to_string();
            assert!(e.contains(field), "{e}");
        }
        let e = co.advance_to(7.0, &u).unwrap_err().to_string();
        assert!(e.contains("t_end_s"), "{e}");
        // A step too short to integrate says how short is too short.
        let e = co.advance_to(8.0 + 1e-10, &u).unwrap_err().to_string();
        assert!(
            e.contains("more than 0.000000001 s after the present time 8 s"),
            "{e}"
        );
        assert_eq!(*co.outputs(), before);
        assert_eq!(co.time_s(), 8.0);
    }

    #[test]
    fn a_tuned_model_keeps_the_state() {
        let config = preset::seed();
        let mut heavy = config.clone();
        heavy.vehicle.mass_kg *= 2.0;
        let u = Inputs {
            throttle_pct: 100.0,
            ..Inputs::default()
        };
        let mut a = CoSim::new(Model::new(config).unwrap(), &u).unwrap();
        a.advance_to(2.0, &u).unwrap();
        let mut b = a.clone();
        b.set_model(Model::new(heavy).unwrap()).unwrap();
        a.advance_to(3.0, &u).unwrap();
        b.advance_to(3.0, &u).unwrap();
        let (va, vb) = (a.outputs().vehicle_speed_mps, b.outputs().vehicle_speed_mps);
        assert!(vb < va, "{vb} !< {va}");
    }

    #[test]
    fn co_simulation_is_send() {
        fn send<T: Send>() {}
        send::<CoSim>();
        send::<CoSimState>();
    }
}
