//! Torque-converter lock-up: the schedule that decides when the lock-up clutch engages, and
//! the capacity ramps that apply and release it.
//!
//! The clutch (see [`crate::powertrain::clutch`]) bridges pump and turbine. At every shift
//! controller tick the schedule asks for the clutch to be applied when
//!
//! ```text
//! gear >= min_gear  and  v > engage_speed_mps[gear-1]  and  throttle <= max_throttle_pct
//!                   and  brake <= release_brake_nm  and  the last shift is shift_delay_s ago
//! ```
//!
//! and released when `v < release_speed_mps[gear-1]`, on kickdown (`throttle >
//! max_throttle_pct`) or when braking; in between it keeps its state (hysteresis). The clutch
//! capacity follows the command as a ramp: applying raises it linearly from its present value to
//! `capacity_nm` over `engage_ramp_s` (the controlled slip-down: the clutch slips with rising
//! torque until the slip vanishes and it locks), releasing lowers it to zero over
//! `release_ramp_s`. A gear change opens the clutch at once.

use serde::{Deserialize, Serialize};

use crate::error::{non_negative, positive, ParamError};

/// Lock-up schedule and clutch parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LockupParams {
    /// Capacity of the fully applied clutch, N m.
    pub capacity_nm: f64,
    /// Lowest gear in which the clutch may be applied.
    pub min_gear: usize,
    /// Apply above this speed, one value per gear, m/s.
    pub engage_speed_mps: Vec<f64>,
    /// Release below this speed, one value per gear, m/s.
    pub release_speed_mps: Vec<f64>,
    /// Release above this throttle (kickdown), %.
    pub max_throttle_pct: f64,
    /// Release when the brake exceeds this torque, N m.
    pub release_brake_nm: f64,
    /// Time to raise the capacity from zero to full, s.
    pub engage_ramp_s: f64,
    /// Time to lower it from full to zero, s.
    pub release_ramp_s: f64,
    /// Wait after a gear change before applying again, s.
    pub shift_delay_s: f64,
}

impl LockupParams {
    /// Checks every rule for a gearbox with `gears` gears.
    pub fn validate(&self, gears: usize) -> Result<(), ParamError> {
        positive("capacity_nm", self.capacity_nm)?;
        if self.min_gear < 1 || self.min_gear > gears {
            return Err(ParamError::new(
                "min_gear",
                self.min_gear,
                format!("must be a gear of the gearbox, 1..={gears}"),
            ));
        }
        for (name, v) in [
            ("engage_speed_mps", &self.engage_speed_mps),
            ("release_speed_mps", &self.release_speed_mps),
        ] {
            if v.len() != gears {
                return Err(ParamError::new(
                    name,
                    format!("{} values", v.len()),
                    format!("needs one value per gear ({gears})"),
                ));
            }
            for (i, &x) in v.iter().enumerate() {
                non_negative(&format!("{name}[{i}]"), x)?;
            }
        }
        for g in 0..gears {
            if self.release_speed_mps[g] >= self.engage_speed_mps[g] {
                return Err(ParamError::new(
                    format!("release_speed_mps[{g}]"),
                    self.release_speed_mps[g],
                    format!(
                        "must be below engage_speed_mps[{g}] ({}), or the clutch would cycle",
                        self.engage_speed_mps[g]
                    ),
                ));
            }
        }
        non_negative("max_throttle_pct", self.max_throttle_pct)?;
        non_negative("release_brake_nm", self.release_brake_nm)?;
        positive("engage_ramp_s", self.engage_ramp_s)?;
        positive("release_ramp_s", self.release_ramp_s)?;
        non_negative("shift_delay_s", self.shift_delay_s)?;
        Ok(())
    }
}

/// The capacity as a function of time: a linear ramp from `from` at `t0` to `to`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ramp {
    /// Start time, s.
    pub t0: f64,
    /// Capacity at `t0`, N m.
    pub from: f64,
    /// Final capacity, N m.
    pub to: f64,
    /// Rate, N m/s (> 0).
    pub rate: f64,
}

impl Ramp {
    /// Zero capacity.
    pub const OPEN: Ramp = Ramp {
        t0: 0.0,
        from: 0.0,
        to: 0.0,
        rate: 1.0,
    };

    /// Capacity at `t`, N m.
    #[inline]
    pub fn at(&self, t: f64) -> f64 {
        let d = self.to - self.from;
        let moved = (self.rate * (t - self.t0).max(0.0)).min(d.abs());
        self.from + moved * d.signum()
    }

    /// When the ramp reaches its final value, s.
    pub fn end(&self) -> f64 {
        self.t0 + (self.to - self.from).abs() / self.rate
    }
}

/// The schedule's state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Lockup {
    /// Apply commanded.
    pub applied: bool,
    /// The capacity ramp.
    pub ramp: Ramp,
    /// Time of the last gear change, s.
    pub last_shift_s: f64,
}

impl Default for Lockup {
    fn default() -> Self {
        Lockup {
            applied: false,
            ramp: Ramp::OPEN,
            last_shift_s: f64::NEG_INFINITY,
        }
    }
}

impl Lockup {
    /// One schedule tick at `t`. Returns whether the ramp changed.
    pub fn tick(
        &mut self,
        p: &LockupParams,
        t: f64,
        gear: usize,
        speed_mps: f64,
        throttle_pct: f64,
        brake_nm: f64,
    ) -> bool {
        self.tick_with(p, t, gear, speed_mps, || (throttle_pct, brake_nm))
    }

    /// [`Lockup::tick`] with the throttle and brake asked for only when the decision needs them
    /// (below `min_gear` or the release speed the clutch is released whatever they are).
    pub fn tick_with(
        &mut self,
        p: &LockupParams,
        t: f64,
        gear: usize,
        speed_mps: f64,
        inputs: impl FnOnce() -> (f64, f64),
    ) -> bool {
        let g = gear - 1;
        let released = gear < p.min_gear || speed_mps < p.release_speed_mps[g];
        if released && !self.applied {
            return false;
        }
        let may_apply =
            speed_mps > p.engage_speed_mps[g] && t - self.last_shift_s >= p.shift_delay_s;
        if !(self.applied || may_apply) {
            // Open and not to be applied (too slow, or too soon after a shift), whatever the
            // pedals: the inputs are not asked for.
            return false;
        }
        let release = released || {
            let (throttle_pct, brake_nm) = inputs();
            throttle_pct > p.max_throttle_pct || brake_nm > p.release_brake_nm
        };
        let apply = !release && may_apply;
        let want = if release {
            false
        } else if apply {
            true
        } else {
            self.applied
        };
        if want == self.applied {
            return false;
        }
        self.applied = want;
        let now = self.ramp.at(t);
        self.ramp = if want {
            Ramp {
                t0: t,
                from: now,
                to: p.capacity_nm,
                rate: p.capacity_nm / p.engage_ramp_s,
            }
        } else {
            Ramp {
                t0: t,
                from: now,
                to: 0.0,
                rate: p.capacity_nm / p.release_ramp_s,
            }
        };
        true
    }

    /// A gear change at `t`: the clutch opens at once.
    pub fn shifted(&mut self, t: f64) {
        self.applied = false;
        self.ramp = Ramp {
            t0: t,
            ..Ramp::OPEN
        };
        self.last_shift_s = t;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn params() -> LockupParams {
        LockupParams {
            capacity_nm: 400.0,
            min_gear: 3,
            engage_speed_mps: vec![1e3, 1e3, 15.0, 18.0],
            release_speed_mps: vec![0.0, 0.0, 12.0, 14.0],
            max_throttle_pct: 60.0,
            release_brake_nm: 10.0,
            engage_ramp_s: 1.0,
            release_ramp_s: 0.2,
            shift_delay_s: 1.0,
        }
    }

    #[test]
    fn applies_with_a_ramp_and_releases_faster() {
        let p = params();
        let mut l = Lockup::default();
        assert!(!l.tick(&p, 0.0, 3, 14.0, 20.0, 0.0)); // below engage speed
        assert!(l.tick(&p, 1.0, 3, 16.0, 20.0, 0.0));
        assert_eq!(l.ramp.at(1.5), 200.0);
        assert_eq!(l.ramp.at(3.0), 400.0);
        assert!(!l.tick(&p, 2.0, 3, 13.0, 20.0, 0.0)); // hysteresis: keeps applied
        assert!(l.tick(&p, 3.0, 3, 16.0, 80.0, 0.0)); // kickdown releases
        assert!((l.ramp.at(3.1) - 200.0).abs() < 1e-9);
        assert_eq!(l.ramp.at(3.5), 0.0);
    }

    #[test]
    fn shift_opens_and_delays() {
        let p = params();
        let mut l = Lockup::default();
        l.tick(&p, 0.0, 3, 20.0, 20.0, 0.0);
        l.shifted(5.0);
        assert_eq!(l.ramp.at(5.0), 0.0);
        assert!(!l.tick(&p, 5.5, 4, 20.0, 20.0, 0.0));
        assert!(l.tick(&p, 6.0, 4, 20.0, 20.0, 0.0));
    }

    #[test]
    fn refuses_a_cycling_schedule() {
        let mut p = params();
        p.release_speed_mps[3] = 18.0;
        assert_eq!(p.validate(4).unwrap_err().field, "release_speed_mps[3]");
    }
}
