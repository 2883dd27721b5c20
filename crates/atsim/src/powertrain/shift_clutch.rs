//! Clutch-to-clutch gear shifts: the off-going clutch of the old gear hands the torque over to
//! the on-coming clutch of the new one.
//!
//! The gearbox is reduced to two torque paths between the turbine shaft (speed `w_t`, inertia
//! `J_in`) and the gearbox output (speed `w_g`, inertia `J_out`, wheel side): the old gear with
//! overall ratio `r_off` and the new one with `r_on`. Each path has a friction clutch (the
//! [`clutch`](super::clutch) element); its torque `tau` is taken from the turbine shaft and
//! `r tau` delivered to the output. Slip is measured at the turbine side:
//!
//! ```text
//! J_in  dw_t/dt = T_t - tau_off - tau_on
//! J_out dw_g/dt = r_off tau_off + r_on tau_on - T_x
//! s_k = w_t - r_k w_g;   slipping: tau_k = C_k(t) sgn(s_k);   stuck: w_t = r_k w_g
//! P_loss = tau_off s_off + tau_on s_on >= 0
//! ```
//!
//! In gear one clutch is stuck and `J_g = J_out + J_in r^2` is the reflected inertia of the
//! gearbox module. A shift commanded at `t_0` runs in phases, with `f = (t - t_0) / t_tq`,
//! `T_t^+ = max(T_t, 0)`, `T_0` the torque the old gear carried at `t_0` (at least
//! `min_torque_nm`), `m` the capacity margin and `alpha = |r_off - r_on| w_g(t_0) / t_in` the
//! turbine acceleration that synchronises the new gear in the inertia phase time `t_in`:
//!
//! ```text
//! upshift (r_on < r_off)
//!   torque phase,  f < 1:  C_on  = f T_t^+,                  C_off = (1 - f)(1 + m) T_0
//!   inertia phase, f >= 1: C_on  = T_t^+ + b J_in alpha,     C_off = 0
//!                          (b rises from 0 to 1 over the first 0.05 s)
//! downshift (r_on > r_off), with D = T_t - J_in alpha (what the clutches must carry so that
//! the turbine speeds up at alpha)
//!   release,       f < 1:  C_off = (1 - f)(1 + m) T_0 + f max(D, 0),  C_on = f max(-D, 0)
//!   inertia phase, f >= 1: C_off = max(D, 0),                C_on  = max(-D, 0)
//! ```
//!
//! The off-going clutch stays stuck until the torque it must carry exceeds its falling capacity
//! (then it slips); the on-coming clutch slips until its slip crosses zero, where it is applied
//! at full pressure and sticks. An upshift is then complete. A downshift that still has
//! off-going capacity at that moment (power on) goes through its torque phase after
//! synchronisation: the on-coming clutch holds, and the off-going one, slipping, lets go of its
//! torque linearly over `t_tq` (`C_off = C_sync (1 - (t - t_sync) / t_tq)`), after which the
//! shift is complete. A shift that has not synchronised
//! after `max_shift_s` gets its on-coming capacity ramped to `capacity_nm` within 0.1 s. All
//! capacities are capped at `capacity_nm`. The capacities are what a shift controller's
//! feed-forward commands from its input-torque estimate: here the model's own turbine torque.

use serde::{Deserialize, Serialize};

use crate::error::{non_negative, positive, ParamError};

/// Shift-clutch parameters: present in a vehicle file, shifts are clutch-to-clutch; absent, a
/// shift changes the ratio instantly (the benchmark).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ShiftClutchParams {
    /// Torque phase (upshift) or release (downshift) ramp time `t_tq`, s.
    pub torque_phase_s: f64,
    /// Target inertia phase time `t_in`, s.
    pub inertia_phase_s: f64,
    /// Capacity margin `m` of the off-going clutch at the start of the shift (0.2 = 20 %).
    pub capacity_margin: f64,
    /// Smallest torque `T_0` the off-going clutch is given at the start, N m.
    pub min_torque_nm: f64,
    /// Largest capacity of a shift clutch, at the turbine shaft, N m.
    pub capacity_nm: f64,
    /// Time after which an unfinished shift is forced to synchronise, s.
    pub max_shift_s: f64,
    /// Turbine-side inertia `J_in`, kg m^2, for a gearbox whose inertia is lumped or given per
    /// gear (the output side is then `J_g - J_in r^2`). Not allowed with `parts`, which gives
    /// `J_in = J_2` itself.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub turbine_inertia_kgm2: Option<f64>,
}

impl ShiftClutchParams {
    /// Checks every rule.
    pub fn validate(&self) -> Result<(), ParamError> {
        positive("torque_phase_s", self.torque_phase_s)?;
        positive("inertia_phase_s", self.inertia_phase_s)?;
        non_negative("capacity_margin", self.capacity_margin)?;
        positive("min_torque_nm", self.min_torque_nm)?;
        positive("capacity_nm", self.capacity_nm)?;
        positive("max_shift_s", self.max_shift_s)?;
        if self.max_shift_s <= self.torque_phase_s {
            return Err(ParamError::new(
                "max_shift_s",
                self.max_shift_s,
                format!("must exceed torque_phase_s ({} s)", self.torque_phase_s),
            ));
        }
        if let Some(j) = self.turbine_inertia_kgm2 {
            positive("turbine_inertia_kgm2", j)?;
        }
        Ok(())
    }
}

/// How long the upshift's inertia torque `J_in alpha` takes to come in, s.
pub const BLEND_S: f64 = 0.05;

/// The clutch capacities of one shift in progress.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShiftPlan {
    /// Command time `t_0`, s.
    pub t0: f64,
    /// Upshift (`r_on < r_off`).
    pub up: bool,
    /// `1 / t_tq`.
    inv_torque_phase: f64,
    /// `t_tq`, s.
    torque_phase_s: f64,
    /// `(1 + m) T_0`.
    start_capacity: f64,
    /// `J_in alpha`.
    inertia_torque: f64,
    /// Capacity cap, N m.
    cap: f64,
    /// Forced synchronisation from this time, s.
    t_force: f64,
}

impl ShiftPlan {
    /// The plan for a shift commanded at `t0` with the old gear carrying `carried_nm`, the
    /// output at `w_g`, ratios `r_off -> r_on` and turbine inertia `j_in`.
    pub fn new(
        p: &ShiftClutchParams,
        t0: f64,
        carried_nm: f64,
        w_g: f64,
        r_off: f64,
        r_on: f64,
        j_in: f64,
    ) -> Self {
        let t0_nm = carried_nm.abs().max(p.min_torque_nm);
        let alpha = (r_off - r_on).abs() * w_g.abs() / p.inertia_phase_s;
        ShiftPlan {
            t0,
            up: r_on < r_off,
            inv_torque_phase: 1.0 / p.torque_phase_s,
            torque_phase_s: p.torque_phase_s,
            start_capacity: ((1.0 + p.capacity_margin) * t0_nm).min(p.capacity_nm),
            inertia_torque: j_in * alpha,
            cap: p.capacity_nm,
            t_force: t0 + p.max_shift_s,
        }
    }

    /// Capacities `(C_off, C_on)` at `t` with turbine torque `turbine_nm`, N m.
    #[inline]
    pub fn capacities(&self, t: f64, turbine_nm: f64) -> (f64, f64) {
        let f = ((t - self.t0) * self.inv_torque_phase).clamp(0.0, 1.0);
        let (off, on) = if self.up {
            let tp = turbine_nm.max(0.0);
            if f < 1.0 {
                (f64::max(1.0 - f, 0.0) * self.start_capacity, f * tp)
            } else {
                // The inertia torque comes in over BLEND_S, not as a step.
                let g = ((t - self.ramp_end()) / BLEND_S).clamp(0.0, 1.0);
                (0.0, tp + g * self.inertia_torque)
            }
        } else {
            let d = turbine_nm - self.inertia_torque;
            (
                (1.0 - f) * self.start_capacity + f * d.max(0.0),
                f * (-d).max(0.0),
            )
        };
        let on = if t > self.t_force {
            let g = ((t - self.t_force) * 10.0).min(1.0);
            on + g * (self.cap - on).max(0.0)
        } else {
            on
        };
        (off.min(self.cap), on.min(self.cap))
    }

    /// When the torque phase (upshift) or release ramp (downshift) ends, s.
    pub fn ramp_end(&self) -> f64 {
        self.t0 + 1.0 / self.inv_torque_phase
    }

    /// Off-going capacity at `t` while it lets go after a downshift synchronised at `t_sync`
    /// with capacity `c_sync`: `C_sync (1 - (t - t_sync) / t_tq)`, down to 0, N m.
    #[inline]
    pub fn release_capacity(&self, t: f64, t_sync: f64, c_sync: f64) -> f64 {
        c_sync * (1.0 - (t - t_sync) / self.torque_phase_s).clamp(0.0, 1.0)
    }

    /// When that release is over (and the downshift complete), s.
    pub fn release_end(&self, t_sync: f64) -> f64 {
        t_sync + self.torque_phase_s
    }

    /// Times where the capacities have kinks (the integrator lands on them), in order.
    pub fn kinks(&self) -> [f64; 4] {
        [
            self.ramp_end(),
            self.ramp_end() + BLEND_S,
            self.t_force,
            self.t_force + 0.1,
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn params() -> ShiftClutchParams {
        ShiftClutchParams {
            torque_phase_s: 0.2,
            inertia_phase_s: 0.4,
            capacity_margin: 0.25,
            min_torque_nm: 20.0,
            capacity_nm: 500.0,
            max_shift_s: 1.5,
            turbine_inertia_kgm2: None,
        }
    }

    #[test]
    fn upshift_hands_the_torque_over_then_pulls_the_turbine_down() {
        let p = params();
        let s = ShiftPlan::new(&p, 1.0, 100.0, 50.0, 7.0, 4.0, 0.06);
        assert!(s.up);
        // Start: the old gear holds 125 N m, the new one nothing.
        assert_eq!(s.capacities(1.0, 100.0), (125.0, 0.0));
        // Half way through the torque phase.
        let (off, on) = s.capacities(1.1, 100.0);
        assert!((off - 62.5).abs() < 1e-9 && (on - 50.0).abs() < 1e-9);
        // Inertia phase: turbine torque plus J_in alpha = 0.06 * 3 * 50 / 0.4 = 22.5, coming
        // in over 0.05 s.
        let (_, on) = s.capacities(1.225, 100.0);
        assert!((on - 111.25).abs() < 1e-9, "{on}");
        let (off, on) = s.capacities(1.3, 100.0);
        assert_eq!(off, 0.0);
        assert!((on - 122.5).abs() < 1e-9, "{on}");
        // Forced synchronisation ramps to the full capacity.
        assert_eq!(s.capacities(3.0, 100.0).1, 500.0);
    }

    #[test]
    fn downshift_releases_and_pulls_up_when_coasting() {
        let p = params();
        let s = ShiftPlan::new(&p, 0.0, 80.0, 30.0, 4.0, 7.0, 0.06);
        assert!(!s.up);
        // Power on: the off-going clutch carries T_t - J_in alpha, the on-coming nothing.
        let (off, on) = s.capacities(0.5, 100.0);
        assert!((off - (100.0 - 0.06 * 3.0 * 30.0 / 0.4)).abs() < 1e-9 && on == 0.0);
        // Coasting: the on-coming clutch pulls the turbine up.
        let (off, on) = s.capacities(0.5, -10.0);
        assert!(off == 0.0 && (on - (10.0 + 13.5)).abs() < 1e-9);
        // Every capacity is capped.
        let (off, on) = s.capacities(0.0, 1e4);
        assert!(off <= 500.0 && on <= 500.0);
    }

    #[test]
    fn validation_names_the_field() {
        let mut p = params();
        p.max_shift_s = 0.1;
        assert!(p
            .validate()
            .unwrap_err()
            .to_string()
            .contains("max_shift_s"));
        let mut p = params();
        p.turbine_inertia_kgm2 = Some(-1.0);
        assert!(p
            .validate()
            .unwrap_err()
            .to_string()
            .contains("turbine_inertia_kgm2"));
    }
}
