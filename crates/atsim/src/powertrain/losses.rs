//! Parasitic losses real cars have: accessories, the transmission's oil pump, its spin losses and
//! gear-mesh efficiency.
//!
//! ```text
//! accessories     T_acc  = P_acc / max(w_e, w_0)                       on the crankshaft (alternator, water pump, ...)
//! oil pump        T_pump = (p_0 + p_1 n_e/1000) * s(w_e)               on the crankshaft (the pump turns with the converter housing)
//! spin loss       T_spin = (s_0 + s_1 n_t/1000) * s(w_t)               on the turbine shaft (drag of open clutches, bearings, seals)
//! gear mesh       T_mesh = (1 - eta) |T_in| * s(w_t)                    on the turbine shaft; T_in the torque the gear set carries
//! s(w) = clamp(w / w_0, -1, 1),   w_0 = 10 rad/s                       so that no loss pushes a shaft at rest
//! power           P_acc = T_acc w_e,  P_tx = T_pump w_e + (T_spin + T_mesh) w_t   (both >= 0; audit rows accessory_j, transmission_j)
//! ```
//!
//! `n_e`, `n_t` engine and turbine speed in rpm. The transmission loss `T_spin + T_mesh` at the
//! input shaft reproduces the shape of ADVISOR's 4L60E efficiency map
//! (`data/transmission/advisor_4L60E_tx_eff_map_long.csv`, gear 3 at 2005 rpm: efficiency 0.77 /
//! 0.88 / 0.93 / 0.95 at 20 / 50 / 100 / 200 N m, i.e. a loss of 4.6 / 6.0 / 7.2 / 9.0 N m =
//! about 4 N m + 0.025 |T|); that 1990s box is one data point, a modern one loses less.

use serde::{Deserialize, Serialize};

use crate::error::{positive, within, ParamError};

/// The largest `accessory_power_w`, W.
pub const MAX_ACCESSORY_POWER_W: f64 = 20_000.0;
/// The largest loss torque or loss torque per 1000 rpm, N m.
pub const MAX_LOSS_TORQUE_NM: f64 = 100.0;

/// Speed below which the losses fade out linearly, rad/s.
pub const FADE_SPEED_RAD_S: f64 = 10.0;

/// Parameters of the parasitic losses (see the module docs).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LossParams {
    /// `P_acc`: accessory load on the crankshaft, W.
    pub accessory_power_w: f64,
    /// `p_0`: transmission oil-pump torque at zero speed, N m.
    pub pump_torque_nm: f64,
    /// `p_1`: pump torque rise per 1000 engine rpm, N m.
    pub pump_torque_per_krpm_nm: f64,
    /// `s_0`: spin-loss torque at the turbine shaft at zero speed, N m.
    pub spin_torque_nm: f64,
    /// `s_1`: spin-loss torque rise per 1000 turbine rpm, N m.
    pub spin_torque_per_krpm_nm: f64,
    /// `eta`: gear-mesh efficiency of the gear set, 0 < eta <= 1.
    pub gear_efficiency: f64,
}

impl LossParams {
    /// Checks every rule; errors name the field.
    pub fn validate(&self) -> Result<(), ParamError> {
        within(
            "accessory_power_w",
            self.accessory_power_w,
            0.0,
            MAX_ACCESSORY_POWER_W,
            "a car's accessories draw 0.3..5 kW",
        )?;
        for (k, v) in [
            ("pump_torque_nm", self.pump_torque_nm),
            ("pump_torque_per_krpm_nm", self.pump_torque_per_krpm_nm),
            ("spin_torque_nm", self.spin_torque_nm),
            ("spin_torque_per_krpm_nm", self.spin_torque_per_krpm_nm),
        ] {
            within(
                k,
                v,
                0.0,
                MAX_LOSS_TORQUE_NM,
                "a transmission's drag is a few N m",
            )?;
        }
        positive("gear_efficiency", self.gear_efficiency)?;
        if self.gear_efficiency > 1.0 {
            return Err(ParamError::new(
                "gear_efficiency",
                self.gear_efficiency,
                "must lie within 0 < eta <= 1",
            ));
        }
        Ok(())
    }

    /// `(T_acc, T_pump)`: the loss torques on the crankshaft at engine speed `w_e` (rad/s), N m.
    #[inline]
    pub fn engine_side_nm(&self, w_e: f64) -> (f64, f64) {
        let s = fade(w_e);
        let t_acc = if self.accessory_power_w > 0.0 {
            self.accessory_power_w / w_e.max(FADE_SPEED_RAD_S) * s
        } else {
            0.0
        };
        let krpm = w_e.abs() * crate::units::RPM_PER_RAD_S / 1000.0;
        let t_pump = (self.pump_torque_nm + self.pump_torque_per_krpm_nm * krpm) * s;
        (t_acc, t_pump)
    }

    /// `T_spin + T_mesh`: the loss torque on the turbine shaft at turbine speed `w_t` (rad/s)
    /// when the gear set carries `t_in` (N m at the turbine shaft).
    #[inline]
    pub fn turbine_side_nm(&self, w_t: f64, t_in: f64) -> f64 {
        let krpm = w_t.abs() * crate::units::RPM_PER_RAD_S / 1000.0;
        let spin = self.spin_torque_nm + self.spin_torque_per_krpm_nm * krpm;
        (spin + (1.0 - self.gear_efficiency) * t_in.abs()) * fade(w_t)
    }
}

/// `s(w) = clamp(w / w_0, -1, 1)`.
#[inline]
fn fade(w: f64) -> f64 {
    (w / FADE_SPEED_RAD_S).clamp(-1.0, 1.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p() -> LossParams {
        LossParams {
            accessory_power_w: 500.0,
            pump_torque_nm: 1.0,
            pump_torque_per_krpm_nm: 0.5,
            spin_torque_nm: 0.5,
            spin_torque_per_krpm_nm: 0.25,
            gear_efficiency: 0.97,
        }
    }

    #[test]
    fn accessory_power_is_constant_above_the_fade_speed() {
        for w in [20.0, 100.0, 600.0] {
            let (t, _) = p().engine_side_nm(w);
            assert!((t * w - 500.0).abs() < 1e-9, "{w}: {}", t * w);
        }
        // Below the fade speed the loss vanishes with the speed (nothing pushes a stopped shaft).
        let (t, pump) = p().engine_side_nm(0.0);
        assert_eq!((t, pump), (0.0, 0.0));
    }

    #[test]
    fn pump_and_spin_follow_their_lines_and_always_dissipate() {
        let w = 2000.0 / crate::units::RPM_PER_RAD_S;
        let (_, pump) = p().engine_side_nm(w);
        assert!((pump - 2.0).abs() < 1e-12);
        let t = p().turbine_side_nm(w, 100.0);
        assert!((t - (0.5 + 0.5 + 3.0)).abs() < 1e-12, "{t}");
        // Coasting (negative torque carried) loses as much as driving.
        assert_eq!(p().turbine_side_nm(w, -100.0), t);
        for w in [-50.0, -1.0, 0.0, 1.0, 50.0] {
            assert!(p().turbine_side_nm(w, 80.0) * w >= 0.0);
            assert!(p().engine_side_nm(w).1 * w >= 0.0);
        }
    }

    #[test]
    fn reproduces_the_4l60e_map_shape() {
        // ADVISOR's 4L60E, gear 3 at 2005 rpm: efficiency 0.77 / 0.93 at 20 / 100 N m.
        let l = LossParams {
            accessory_power_w: 0.0,
            pump_torque_nm: 0.0,
            pump_torque_per_krpm_nm: 0.0,
            spin_torque_nm: 4.0,
            spin_torque_per_krpm_nm: 0.0,
            gear_efficiency: 0.975,
        };
        let w = 2005.4 / crate::units::RPM_PER_RAD_S;
        for (t_in, eff) in [(20.0, 0.7655), (100.0, 0.9276), (200.0, 0.9528)] {
            let e = 1.0 - l.turbine_side_nm(w, t_in) / t_in;
            assert!((e - eff).abs() < 0.02, "{t_in}: {e} vs {eff}");
        }
    }

    #[test]
    fn refuses_bad_values() {
        let mut l = p();
        l.gear_efficiency = 1.2;
        assert_eq!(l.validate().unwrap_err().field, "gear_efficiency");
        let mut l = p();
        l.accessory_power_w = -1.0;
        assert_eq!(l.validate().unwrap_err().field, "accessory_power_w");
        assert!(p().validate().is_ok());
    }
}
