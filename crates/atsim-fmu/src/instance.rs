//! One FMU instance in safe Rust: the FMI 3.0 co-simulation state machine over a
//! [`CoSim`].
//!
//! Modes: instantiated -> initialization (`enter_initialization`) -> step
//! (`exit_initialization`) -> terminated; `reset` goes back to instantiated. Inputs and
//! parameters may be set in every mode but terminated; a parameter set in step mode rebuilds the
//! model (a tuned run keeps its state, see [`CoSim::set_model`]). Every error is a message
//! naming the variable, its value and the rule; the caller logs it and returns `fmi3Error`.

use atsim::simulation::{
    CoSim, CoSimState, Inputs, Model, BRAKE_RANGE, GRADE_RANGE, THROTTLE_RANGE,
};
use atsim::units::rpm_to_rad_s;
use atsim::VehicleConfig;

use atsim::scenario::MAX_DURATION_S;

use crate::description::{variables, vr, Causality, Tunables, Variable};

/// The instance's mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// After instantiation or reset.
    Instantiated,
    /// Between `EnterInitializationMode` and `ExitInitializationMode`.
    Initialization,
    /// Stepping.
    Step,
    /// After `Terminate`.
    Terminated,
}

/// A saved FMU state (`fmi3GetFMUState`).
#[derive(Debug, Clone)]
pub struct Snapshot {
    sim: CoSimState,
    tunables: Tunables,
    inputs: Inputs,
    gear_command: i32,
    mode: Mode,
    start_s: f64,
}

/// One FMU instance.
#[derive(Debug)]
pub struct Instance {
    base: VehicleConfig,
    /// The tunable parameters as the model description declares them (names, ranges).
    parameters: Vec<Variable>,
    tunables: Tunables,
    /// The tunables the running model was built with.
    built: Tunables,
    inputs: Inputs,
    gear_command: i32,
    mode: Mode,
    start_s: f64,
    sim: CoSim,
}

type Result<T> = std::result::Result<T, String>;

/// `v` within the declared range of parameter `p` (its `min`/`max` in the model description);
/// the error names the parameter.
fn check_range(p: &Variable, v: f64) -> Result<()> {
    let ok = v.is_finite() && p.min.is_none_or(|m| v >= m) && p.max.is_none_or(|m| v <= m);
    if ok {
        return Ok(());
    }
    let rule = match (p.min, p.max) {
        (Some(lo), Some(hi)) => format!(" in {lo}..={hi}"),
        (Some(lo), None) => format!(" >= {lo}"),
        (None, Some(hi)) => format!(" <= {hi}"),
        (None, None) => String::new(),
    };
    Err(format!(
        "{} = {v}: must be a finite number{rule} (the model description's range)",
        p.name
    ))
}

fn model_of(base: &VehicleConfig, t: &Tunables) -> Result<Model> {
    let c = t.apply(base);
    Model::new(c).map_err(|e| format!("parameter {e}"))
}

impl Instance {
    /// An instance of the vehicle `base` (the FMU's resource).
    pub fn new(base: VehicleConfig) -> Result<Instance> {
        let tunables = Tunables::of(&base);
        let model = model_of(&base, &tunables)?;
        let inputs = Inputs::default();
        let sim = CoSim::new(model, &inputs).map_err(|e| e.to_string())?;
        let parameters = variables(&base)
            .into_iter()
            .filter(|v| v.causality == Causality::Parameter)
            .collect();
        Ok(Instance {
            base,
            parameters,
            tunables,
            built: tunables,
            inputs,
            gear_command: 0,
            mode: Mode::Instantiated,
            start_s: 0.0,
            sim,
        })
    }

    /// The mode.
    pub fn mode(&self) -> Mode {
        self.mode
    }

    /// Back to the state after instantiation.
    pub fn reset(&mut self) -> Result<()> {
        *self = Instance::new(self.base.clone())?;
        Ok(())
    }

    /// `fmi3EnterInitializationMode` (FMI 2.0: with `fmi2SetupExperiment`'s times): a
    /// defined `stop_s` must not come before `start_s`, nor more than the longest run
    /// ([`MAX_DURATION_S`], 24 h) after it, so a run that could not reach it fails here and
    /// not at the step that crosses the limit.
    pub fn enter_initialization(&mut self, start_s: f64, stop_s: Option<f64>) -> Result<()> {
        if self.mode != Mode::Instantiated {
            return Err(format!(
                "EnterInitializationMode in mode {:?}: only after instantiation or reset",
                self.mode
            ));
        }
        if !start_s.is_finite() {
            return Err(format!("startTime {start_s} must be a finite number"));
        }
        if let Some(stop) = stop_s {
            if !(stop.is_finite() && stop >= start_s && stop - start_s <= MAX_DURATION_S) {
                return Err(format!(
                    "stopTime {stop} s must be a finite time from startTime {start_s} s to \
                     {MAX_DURATION_S} s (24 h) after it"
                ));
            }
        }
        self.start_s = start_s;
        self.mode = Mode::Initialization;
        Ok(())
    }

    /// `fmi3ExitInitializationMode`: the run starts at rest with the inputs and parameters set.
    pub fn exit_initialization(&mut self) -> Result<()> {
        if self.mode != Mode::Initialization {
            return Err(format!(
                "ExitInitializationMode in mode {:?}: only in initialization mode",
                self.mode
            ));
        }
        self.restart()?;
        self.mode = Mode::Step;
        Ok(())
    }

    /// A fresh run at rest with the present inputs and parameters.
    fn restart(&mut self) -> Result<()> {
        let model = model_of(&self.base, &self.tunables)?;
        self.sim = CoSim::new(model, &self.inputs).map_err(|e| e.to_string())?;
        self.built = self.tunables;
        Ok(())
    }

    /// `fmi3Terminate`.
    pub fn terminate(&mut self) -> Result<()> {
        self.mode = Mode::Terminated;
        Ok(())
    }

    /// `fmi3DoStep` from `t` over `h`.
    pub fn do_step(&mut self, t: f64, h: f64) -> Result<()> {
        if self.mode != Mode::Step {
            return Err(format!(
                "DoStep in mode {:?}: only after ExitInitializationMode",
                self.mode
            ));
        }
        let now = self.time_s();
        if !(h.is_finite() && h > 0.0) {
            return Err(format!(
                "communicationStepSize {h} must be a finite number greater than 0"
            ));
        }
        if !(t.is_finite() && (t - now).abs() <= 1e-9 * now.abs().max(1.0)) {
            return Err(format!(
                "currentCommunicationPoint {t} s is not the FMU's time {now} s"
            ));
        }
        let end = (now - self.start_s) + h;
        self.sim
            .advance_to(end, &self.inputs)
            .map_err(|e| format!("doStep from {t} s over {h} s: {e}"))
    }

    /// The FMU's time, s.
    pub fn time_s(&self) -> f64 {
        self.start_s + self.sim.time_s()
    }

    fn check_settable(&self, what: &str) -> Result<()> {
        if self.mode == Mode::Terminated {
            return Err(format!("setting {what} after Terminate"));
        }
        Ok(())
    }

    /// Sets a `Float64` variable (an input or a parameter).
    pub fn set_f64(&mut self, r: u32, v: f64) -> Result<()> {
        match r {
            vr::THROTTLE => {
                self.check_settable("throttle_pct")?;
                self.inputs.throttle_pct = THROTTLE_RANGE.check(v).map_err(|e| e.to_string())?;
            }
            vr::BRAKE => {
                self.check_settable("brake_nm")?;
                self.inputs.brake_nm = BRAKE_RANGE.check(v).map_err(|e| e.to_string())?;
            }
            vr::GRADE => {
                self.check_settable("grade_pct")?;
                self.inputs.grade_pct = GRADE_RANGE.check(v).map_err(|e| e.to_string())?;
            }
            _ => {
                let mut t = self.tunables;
                let Some(p) = self.parameters.iter().find(|p| p.vr == r) else {
                    return Err(format!(
                        "value reference {r} is not a Float64 input or parameter"
                    ));
                };
                self.check_settable(p.name)?;
                check_range(p, v)?;
                t.set(r, v);
                // Checked now (the model is built from it), so a bad value is refused here.
                let model = model_of(&self.base, &t)?;
                self.tunables = t;
                if self.mode == Mode::Step {
                    self.sim
                        .set_model(model)
                        .map_err(|e| format!("parameter {e}"))?;
                    self.built = t;
                }
            }
        }
        Ok(())
    }

    /// Sets an `Int32` variable (the commanded gear).
    pub fn set_i32(&mut self, r: u32, v: i32) -> Result<()> {
        if r != vr::GEAR_COMMAND {
            return Err(format!("value reference {r} is not an Int32 input"));
        }
        self.check_settable("gear_command")?;
        let gears = self.base.gearbox.gear_count() as i32;
        if !(0..=gears).contains(&v) {
            return Err(format!(
                "gear_command = {v}: must be 0 (the shift map) or a gear 1..={gears}"
            ));
        }
        self.gear_command = v;
        self.inputs.gear = (v > 0).then_some(v as usize);
        Ok(())
    }

    /// Reads a `Float64` variable.
    pub fn get_f64(&self, r: u32) -> Result<f64> {
        let s = self.sim.outputs();
        Ok(match r {
            vr::TIME => self.time_s(),
            vr::THROTTLE => self.inputs.throttle_pct,
            vr::BRAKE => self.inputs.brake_nm,
            vr::GRADE => self.inputs.grade_pct,
            vr::VEHICLE_SPEED => s.vehicle_speed_mps,
            vr::ACCELERATION => s.acceleration_mps2,
            vr::DISTANCE => s.distance_m,
            vr::ENGINE_SPEED => rpm_to_rad_s(s.engine_speed_rpm),
            vr::TURBINE_SPEED => rpm_to_rad_s(s.turbine_speed_rpm),
            vr::ENGINE_TORQUE => s.engine_torque_nm,
            vr::IMPELLER_TORQUE => s.impeller_torque_nm,
            vr::TURBINE_TORQUE => s.turbine_torque_nm,
            vr::TRACTION_TORQUE => s.traction_torque_nm,
            vr::FUEL_RATE => s.fuel_rate_gps / 1000.0,
            vr::FUEL_MASS => s.fuel_g / 1000.0,
            vr::SPEED_RATIO => s.speed_ratio,
            vr::LOCKUP_TORQUE => s.lockup_torque_nm,
            vr::GEAR_CLUTCH_TORQUE => s.gear_clutch_nm,
            vr::ONCOMING_CLUTCH_TORQUE => s.oncoming_clutch_nm,
            vr::LAST_SHIFT_TIME => self.sim.last_shift().map_or(0.0, |l| self.start_s + l.0),
            _ => match self.tunables.get(r) {
                Some(v) => v,
                None => return Err(format!("value reference {r} is not a Float64 variable")),
            },
        })
    }

    /// Reads an `Int32` variable.
    pub fn get_i32(&self, r: u32) -> Result<i32> {
        let s = self.sim.outputs();
        Ok(match r {
            vr::GEAR_COMMAND => self.gear_command,
            vr::GEAR => s.gear as i32,
            vr::SHIFT_PHASE => i32::from(s.shift_phase),
            vr::SHIFT_COUNT => self.sim.shift_count() as i32,
            _ => return Err(format!("value reference {r} is not an Int32 variable")),
        })
    }

    /// `fmi3GetFMUState`.
    pub fn snapshot(&self) -> Snapshot {
        Snapshot {
            sim: self.sim.state(),
            tunables: self.tunables,
            inputs: self.inputs,
            gear_command: self.gear_command,
            mode: self.mode,
            start_s: self.start_s,
        }
    }

    /// `fmi3GetFMUState` into an existing snapshot (no allocation beyond the state's own).
    pub fn snapshot_into(&self, s: &mut Snapshot) {
        *s = self.snapshot();
    }

    /// `fmi3SetFMUState`.
    pub fn restore(&mut self, s: &Snapshot) -> Result<()> {
        if s.tunables != self.built {
            let model = model_of(&self.base, &s.tunables)?;
            self.sim = CoSim::new(model, &s.inputs).map_err(|e| e.to_string())?;
            self.built = s.tunables;
        }
        self.sim.set_state(&s.sim);
        self.tunables = s.tunables;
        self.inputs = s.inputs;
        self.gear_command = s.gear_command;
        self.mode = s.mode;
        self.start_s = s.start_s;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use atsim::preset;

    fn stepping() -> Instance {
        let mut i = Instance::new(preset::seed()).unwrap();
        i.enter_initialization(0.0, None).unwrap();
        i.set_f64(vr::THROTTLE, 100.0).unwrap();
        i.exit_initialization().unwrap();
        i
    }

    #[test]
    fn steps_accelerate_the_car_and_shift() {
        let mut i = stepping();
        for k in 0..100 {
            i.do_step(k as f64 * 0.1, 0.1).unwrap();
        }
        assert!((i.time_s() - 10.0).abs() < 1e-9);
        assert!(i.get_f64(vr::VEHICLE_SPEED).unwrap() > 20.0);
        assert!(i.get_i32(vr::GEAR).unwrap() >= 2);
        assert!(i.get_i32(vr::SHIFT_COUNT).unwrap() >= 1);
        assert!(i.get_f64(vr::ENGINE_SPEED).unwrap() > 100.0);
    }

    #[test]
    fn bad_inputs_and_calls_are_refused_with_the_rule() {
        let mut i = stepping();
        for (r, v, what) in [
            (vr::THROTTLE, 101.0, "throttle_pct = 101"),
            (vr::THROTTLE, f64::NAN, "throttle_pct = NaN"),
            (vr::BRAKE, -1.0, "brake_nm = -1"),
            (vr::BRAKE, f64::MAX, "brake_nm = "),
            (vr::BRAKE, 2e5, "brake_nm = 200000"),
            (vr::GRADE, f64::INFINITY, "grade_pct = inf"),
            (vr::MASS, -5.0, "mass_kg"),
            (vr::SOLVER, 5.0, "rtol"),
            (99, 1.0, "value reference 99"),
        ] {
            let e = i.set_f64(r, v).unwrap_err();
            assert!(e.contains(what), "{e}");
        }
        assert!(i
            .set_i32(vr::GEAR_COMMAND, 9)
            .unwrap_err()
            .contains("gear_command = 9"));
        assert!(i
            .do_step(5.0, 0.1)
            .unwrap_err()
            .contains("not the FMU's time"));
        assert!(i
            .do_step(0.0, -0.1)
            .unwrap_err()
            .contains("communicationStepSize"));
        assert_eq!(i.get_f64(vr::THROTTLE).unwrap(), 100.0);
        i.do_step(0.0, 0.1).unwrap();
    }

    #[test]
    fn parameters_outside_the_described_range_are_refused_by_name() {
        let mut i = Instance::new(preset::seed()).unwrap();
        for (r, v, what) in [
            (vr::MASS, f64::NAN, "mass_kg = NaN"),
            (
                vr::MASS,
                0.5,
                "mass_kg = 0.5: must be a finite number in 100..=50000",
            ),
            (
                vr::MASS,
                6e4,
                "mass_kg = 60000: must be a finite number in 100..=50000",
            ),
            (
                vr::SHIFT_SPEED_SCALE,
                1e6,
                "shift_speed_scale = 1000000: must be a finite number in 0.1..=10",
            ),
            (vr::FINAL_DRIVE, 25.0, "final_drive_ratio = 25"),
            (vr::ROAD_LOAD_SCALE, f64::INFINITY, "road_load_scale = inf"),
        ] {
            let e = i.set_f64(r, v).unwrap_err();
            assert!(e.contains(what), "{e}");
        }
        // What the description allows is taken.
        i.set_f64(vr::MASS, 100.0).unwrap();
        i.set_f64(vr::SHIFT_SPEED_SCALE, 10.0).unwrap();
        assert_eq!(i.get_f64(vr::MASS).unwrap(), 100.0);
    }

    #[test]
    fn a_stop_time_before_the_start_or_past_a_day_is_refused() {
        let mut i = Instance::new(preset::seed()).unwrap();
        let e = i.enter_initialization(5.0, Some(1.0)).unwrap_err();
        assert!(e.contains("stopTime 1 s"), "{e}");
        let e = i.enter_initialization(0.0, Some(1e6)).unwrap_err();
        assert!(e.contains("stopTime 1000000 s"), "{e}");
        let e = i.enter_initialization(0.0, Some(f64::NAN)).unwrap_err();
        assert!(e.contains("stopTime NaN"), "{e}");
        assert_eq!(i.mode(), Mode::Instantiated);
        i.enter_initialization(-10.0, Some(86_390.0)).unwrap();
    }

    #[test]
    fn a_snapshot_rolls_back_and_parameters_tune_the_run() {
        let mut i = stepping();
        i.do_step(0.0, 2.0).unwrap();
        let s = i.snapshot();
        i.do_step(2.0, 1.0).unwrap();
        let v = i.get_f64(vr::VEHICLE_SPEED).unwrap();
        i.restore(&s).unwrap();
        assert_eq!(i.time_s(), 2.0);
        i.do_step(2.0, 1.0).unwrap();
        assert_eq!(i.get_f64(vr::VEHICLE_SPEED).unwrap(), v);
        i.restore(&s).unwrap();
        i.set_f64(vr::MASS, 3000.0).unwrap();
        i.do_step(2.0, 1.0).unwrap();
        assert!(i.get_f64(vr::VEHICLE_SPEED).unwrap() < v);
        assert_eq!(i.get_f64(vr::MASS).unwrap(), 3000.0);
    }
}
