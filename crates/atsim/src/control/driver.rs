//! A closed-loop driver that follows a speed trace with throttle and brake.
//!
//! The driver is a continuous-time law. With the measured speed `v`, the trace `v_ref(t)`, a
//! look-ahead `t_la` and the integral `I` of the speed error (a state of the simulation):
//!
//! ```text
//! e      = v_ref(t) - v                                    speed error
//! a_ff   = (v_ref(t + t_la) - v_ref(t)) / t_la             feed-forward acceleration (look-ahead)
//! a_des  = a_ff + e / tau_p + I / (tau_p tau_i)            PI on the speed error, dI/dt = e
//! F_dem  = m_eff a_des + F_road(v) + F_grade               feed-forward from inertia and road load
//! T_dem  = F_dem r_w                                       wheel torque demand
//! ```
//!
//! `m_eff = J_total / r_w^2` includes the rotating inertias. The demand is split smoothly between
//! throttle and brake: the wheel torque the powertrain delivers with the throttle closed,
//! `T_coast = T_e(0, n_e) g(SR) i_S`, is the hand-over point. Above it, the throttle is the
//! engine-map inverse of `T_dem / (g(SR) i_S)` at the current engine speed (a quasi-static
//! inversion of engine and converter; the integral action removes what it misses); below it, the
//! throttle is closed and the brake supplies `T_coast - T_dem`. Both commands are continuous
//! functions of the state, so the hand-over is smooth and the integrator's steps are not cut.
//!
//! The gain `g` is the converter's torque multiplication as the feed-forward estimates it
//! (`Model::driver_view`):
//!
//! ```text
//! g(SR) = T_t / T_b = TR(SR)    SR < 1   (below the coupling point: the drive table's ratio)
//! g(SR) = TR(1)                 SR >= 1  (at and beyond it: held at the coupling point)
//! ```
//!
//! Beyond the coupling point the converter multiplies nothing: it is a coupling, and in coast
//! (the turbine driving the pump) its ratio `|T_t| / |T_b|` (e.g. 1 / 0.987) is a loss of about
//! 1 %, which the integral corrects like any other error of the estimate. Using that coast ratio
//! would make `g` jump where the speed ratio crosses 1 (1 -> 1 / 0.987 on the drive table's
//! `TR(1) = 1`), and with it the throttle and the engine torque: a right-hand side discontinuous in
//! the state, where the lock-up clutch near sync sticks and breaks at every step. `TR` is a
//! continuous table, so `g` is continuous in every state.
//!
//! Anti-windup: `dI/dt = 0` while the throttle is wide open and the car is too slow, while the
//! brake is at its limit and the car too fast, and at the bound `|I| <= max_integral_accel_mps2
//! tau_p tau_i` in the direction that would pass it. At standstill (`v_ref(t) <= v_rest`,
//! `v_ref(t + t_la) <= v_rest` and `|v| <= 0.5 m/s`) the driver holds the car with
//! `hold_brake_nm` and the integral is reset to zero; that decision is discrete, taken every
//! `T_d` seconds (`t = k T_d`), and held in between.

use serde::{Deserialize, Serialize};

use crate::error::{non_negative, positive, ParamError};

/// Driver parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DriverParams {
    /// Period `T_d` of the standstill decision, s.
    pub sample_period_s: f64,
    /// Look-ahead `t_la` for the feed-forward acceleration, s.
    pub look_ahead_s: f64,
    /// Proportional time constant `tau_p`, s: a speed error `e` asks for `e / tau_p` m/s^2.
    pub proportional_time_s: f64,
    /// Integral time `tau_i`, s.
    pub integral_time_s: f64,
    /// Bound of the integral action, m/s^2.
    pub max_integral_accel_mps2: f64,
    /// Largest brake torque at the wheels, N m.
    pub max_brake_nm: f64,
    /// Brake torque that holds the car at rest, N m.
    pub hold_brake_nm: f64,
    /// Below this target and actual speed the car is "at rest", m/s.
    pub standstill_speed_mps: f64,
}

impl Default for DriverParams {
    fn default() -> Self {
        DriverParams {
            sample_period_s: 0.02,
            look_ahead_s: 0.3,
            proportional_time_s: 0.2,
            integral_time_s: 6.0,
            max_integral_accel_mps2: 1.0,
            max_brake_nm: 8000.0,
            hold_brake_nm: 1500.0,
            standstill_speed_mps: 0.05,
        }
    }
}

impl DriverParams {
    /// Checks every rule.
    pub fn validate(&self) -> Result<(), ParamError> {
        crate::error::within(
            "sample_period_s",
            self.sample_period_s,
            crate::error::MIN_CONTROL_PERIOD_S,
            crate::error::MAX_CONTROL_PERIOD_S,
            "s, a controller period",
        )?;
        positive("look_ahead_s", self.look_ahead_s)?;
        positive("proportional_time_s", self.proportional_time_s)?;
        positive("integral_time_s", self.integral_time_s)?;
        non_negative("max_integral_accel_mps2", self.max_integral_accel_mps2)?;
        positive("max_brake_nm", self.max_brake_nm)?;
        non_negative("hold_brake_nm", self.hold_brake_nm)?;
        non_negative("standstill_speed_mps", self.standstill_speed_mps)?;
        // What a driver does (a faster correction chatters between throttle and brake:
        // proportional_time_s = 0.01 burnt 47 % more fuel on HWFET with the trace still met).
        for (k, v, lo, hi, what) in [
            (
                "look_ahead_s",
                self.look_ahead_s,
                0.01,
                10.0,
                "s, a driver's look-ahead",
            ),
            (
                "proportional_time_s",
                self.proportional_time_s,
                0.05,
                100.0,
                "s, the time a driver takes to correct a speed error",
            ),
            (
                "integral_time_s",
                self.integral_time_s,
                0.1,
                1e4,
                "s, the driver's integral time",
            ),
            (
                "max_brake_nm",
                self.max_brake_nm,
                0.0,
                1e5,
                "N m, a car's wheel brakes",
            ),
            (
                "hold_brake_nm",
                self.hold_brake_nm,
                0.0,
                1e5,
                "N m, a car's wheel brakes",
            ),
            (
                "standstill_speed_mps",
                self.standstill_speed_mps,
                0.0,
                1.0,
                "m/s, below which the driver holds the car",
            ),
        ] {
            crate::error::within(k, v, lo, hi, what)?;
        }
        Ok(())
    }
}

/// What the driver knows about the car at a tick (computed by the simulation).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DriverView {
    /// Measured speed, m/s.
    pub speed_mps: f64,
    /// Trace now and at the look-ahead, m/s.
    pub target_mps: f64,
    /// Trace at `t + t_la`, m/s.
    pub target_ahead_mps: f64,
    /// Effective mass `J_total / r_w^2`, kg.
    pub effective_mass_kg: f64,
    /// Road forces at the current speed, grade included, N (+ resisting).
    pub road_force_n: f64,
    /// Wheel radius, m.
    pub wheel_radius_m: f64,
    /// Wheel torque per N m of engine torque now (`g(SR) i_S`, the module docs).
    pub torque_gain: f64,
    /// Wheel torque with the throttle closed, N m.
    pub coast_wheel_torque_nm: f64,
}

/// A command: throttle and brake.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Command {
    /// Throttle, %.
    pub throttle_pct: f64,
    /// Brake at the wheels, N m.
    pub brake_nm: f64,
    /// Engine torque the driver asks for, N m (the caller inverts the engine map).
    pub engine_torque_nm: f64,
    /// Whether the throttle is used (else the brake).
    pub drive: bool,
}

/// The standstill condition: the trace now and ahead and the speed all at rest.
pub fn at_rest(p: &DriverParams, target_mps: f64, target_ahead_mps: f64, speed_mps: f64) -> bool {
    target_mps <= p.standstill_speed_mps
        && target_ahead_mps <= p.standstill_speed_mps
        && speed_mps.abs() <= 0.5
}

/// The command while holding the car at rest.
pub fn hold(p: &DriverParams) -> Command {
    Command {
        throttle_pct: 0.0,
        brake_nm: p.hold_brake_nm,
        engine_torque_nm: 0.0,
        drive: false,
    }
}

/// The law: the command for the integral state `integral` (m) and `dI/dt` with anti-windup.
/// `invert` maps a demanded engine torque to a throttle in 0..100 at the current engine speed.
pub fn law(
    p: &DriverParams,
    v: &DriverView,
    integral: f64,
    mut invert: impl FnMut(f64) -> f64,
) -> (Command, f64) {
    let e = v.target_mps - v.speed_mps;
    let bound = p.max_integral_accel_mps2 * p.proportional_time_s * p.integral_time_s;
    let integral = integral.clamp(-bound, bound);
    let a_ff = (v.target_ahead_mps - v.target_mps) / p.look_ahead_s;
    let a_des =
        a_ff + e / p.proportional_time_s + integral / (p.proportional_time_s * p.integral_time_s);
    let t_dem = (v.effective_mass_kg * a_des + v.road_force_n) * v.wheel_radius_m;
    let cmd = if t_dem >= v.coast_wheel_torque_nm && v.torque_gain > 0.0 {
        let te = t_dem / v.torque_gain;
        Command {
            throttle_pct: invert(te).clamp(0.0, 100.0),
            brake_nm: 0.0,
            engine_torque_nm: te,
            drive: true,
        }
    } else {
        Command {
            throttle_pct: 0.0,
            brake_nm: (v.coast_wheel_torque_nm - t_dem).clamp(0.0, p.max_brake_nm),
            engine_torque_nm: 0.0,
            drive: false,
        }
    };
    let frozen = (cmd.throttle_pct >= 100.0 && e > 0.0)
        || (cmd.brake_nm >= p.max_brake_nm && e < 0.0)
        || (integral >= bound && e > 0.0)
        || (integral <= -bound && e < 0.0);
    (cmd, if frozen { 0.0 } else { e })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn view(target: f64, speed: f64) -> DriverView {
        DriverView {
            speed_mps: speed,
            target_mps: target,
            target_ahead_mps: target,
            effective_mass_kg: 1500.0,
            road_force_n: 300.0,
            wheel_radius_m: 0.3,
            torque_gain: 10.0,
            coast_wheel_torque_nm: -200.0,
        }
    }

    #[test]
    fn steady_cruise_asks_for_road_load_through_the_throttle() {
        let p = DriverParams::default();
        let (c, di) = law(&p, &view(20.0, 20.0), 0.0, |te| te); // identity "map"
        assert!(c.drive && c.brake_nm == 0.0);
        assert!((c.engine_torque_nm - 300.0 * 0.3 / 10.0).abs() < 1e-9);
        assert_eq!(di, 0.0);
    }

    #[test]
    fn too_fast_brakes_continuously_through_the_hand_over() {
        let p = DriverParams::default();
        let mut prev: Option<Command> = None;
        // Sweep the error: throttle falls to zero exactly where the brake starts.
        for k in 0..2000 {
            let speed = 20.0 + k as f64 * 0.001;
            let (c, _) = law(&p, &view(20.0, speed), 0.0, |te| {
                (te * 2.0).clamp(0.0, 100.0)
            });
            if let Some(q) = prev {
                assert!((c.throttle_pct - q.throttle_pct).abs() < 2.0);
                assert!((c.brake_nm - q.brake_nm).abs() < 50.0);
            }
            assert!(c.throttle_pct == 0.0 || c.brake_nm == 0.0);
            prev = Some(c);
        }
        assert!(prev.unwrap().brake_nm > 0.0);
    }

    #[test]
    fn holds_the_car_at_rest() {
        let p = DriverParams::default();
        assert!(!at_rest(&p, 5.0, 5.0, 0.0));
        assert!(!at_rest(&p, 0.0, 0.0, 1.0));
        assert!(at_rest(&p, 0.0, 0.0, 0.0));
        assert_eq!(hold(&p).brake_nm, p.hold_brake_nm);
    }

    #[test]
    fn integral_does_not_wind_up() {
        let p = DriverParams::default();
        // Wide open and too slow: frozen.
        assert_eq!(law(&p, &view(40.0, 10.0), 0.0, |_| 100.0).1, 0.0);
        // Not saturated: integrates the error, until the bound.
        assert_eq!(law(&p, &view(40.0, 10.0), 0.0, |_| 50.0).1, 30.0);
        let bound = p.max_integral_accel_mps2 * p.proportional_time_s * p.integral_time_s;
        assert_eq!(law(&p, &view(40.0, 10.0), bound, |_| 50.0).1, 0.0);
        assert_eq!(law(&p, &view(39.0, 40.0), bound, |_| 50.0).1, -1.0);
    }
}
