//! Engine thermal state for cold starts: one lumped temperature (coolant and oil) that warms
//! with the heat of the fuel burnt, and raises friction and fuel while it is below the
//! thermostat's temperature.
//!
//! ```text
//! C dtheta/dt = f_h m_f' LHV            while theta < theta_w; the thermostat then holds theta = theta_w
//! c(theta)    = clamp((theta_w - theta) / (theta_w - theta_ref), 0, 1)          coldness, 1 at theta_ref
//! extra friction   dT_f = k_f c(theta) |T_ct(n)|       T_ct: the warm engine's closed-throttle torque
//! brake torque     T_e  = T_map(u, n) - dT_f
//! fuel             m_f' = map(n, T_e + dT_f) (1 + k_e c(theta))                 (enrichment k_e)
//! ```
//!
//! The fuel map is the warm engine's; a cold engine burns, at the same throttle, what the warm
//! one burns for the same indicated work, plus the enrichment, and delivers `dT_f` less. With no
//! heat loss below the thermostat the temperature is a function of the fuel burnt so far,
//! `theta = min(theta_w, theta_0 + f_h m_f LHV / C)`, which the plant evaluates from its
//! integrated fuel state at every evaluation (no state of its own).
//! Heat losses to the air are neglected below the thermostat (an engine warming up from 25 C
//! loses little), and nothing cools the engine in a run: FTP-75's 10-minute soak before bag 3
//! leaves a real engine close to warm.

use serde::{Deserialize, Serialize};

use crate::error::{non_negative, positive, ParamError};

/// Thermal-state parameters (see the module docs).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ThermalParams {
    /// Temperature at t = 0, C.
    pub initial_temp_c: f64,
    /// `theta_w`: the thermostat's (warm) temperature, C.
    pub warm_temp_c: f64,
    /// `theta_ref`: temperature at which the coldness is 1, C (< `warm_temp_c`).
    pub reference_temp_c: f64,
    /// `C`: lumped heat capacity of engine block, coolant and oil, J/K.
    pub heat_capacity_j_per_k: f64,
    /// `f_h`: share of the fuel's energy that heats the engine.
    pub heat_fraction: f64,
    /// `k_f`: extra friction at coldness 1, as a multiple of the closed-throttle torque.
    pub friction_factor: f64,
    /// `k_e`: extra fuel (enrichment) at coldness 1, as a fraction of the rate.
    pub enrichment: f64,
}

impl ThermalParams {
    /// Checks every rule; errors name the field.
    pub fn validate(&self) -> Result<(), ParamError> {
        for (k, v) in [
            ("initial_temp_c", self.initial_temp_c),
            ("warm_temp_c", self.warm_temp_c),
            ("reference_temp_c", self.reference_temp_c),
        ] {
            if !(v.is_finite() && (-60.0..=150.0).contains(&v)) {
                return Err(ParamError::new(
                    k,
                    v,
                    "must be a temperature within -60..150 C",
                ));
            }
        }
        if self.reference_temp_c >= self.warm_temp_c {
            return Err(ParamError::new(
                "reference_temp_c",
                self.reference_temp_c,
                format!("must be below warm_temp_c ({})", self.warm_temp_c),
            ));
        }
        positive("heat_capacity_j_per_k", self.heat_capacity_j_per_k)?;
        non_negative("heat_fraction", self.heat_fraction)?;
        if self.heat_fraction > 1.0 {
            return Err(ParamError::new(
                "heat_fraction",
                self.heat_fraction,
                "must lie within 0..1",
            ));
        }
        non_negative("friction_factor", self.friction_factor)?;
        non_negative("enrichment", self.enrichment)?;
        for (k, v) in [
            ("friction_factor", self.friction_factor),
            ("enrichment", self.enrichment),
        ] {
            crate::error::within(
                k,
                v,
                0.0,
                10.0,
                "a cold engine's extra friction and fuel are fractions",
            )?;
        }
        Ok(())
    }

    /// `c(theta)`, the coldness in 0..1.
    #[inline]
    pub fn coldness(&self, temp_c: f64) -> f64 {
        ((self.warm_temp_c - temp_c) / (self.warm_temp_c - self.reference_temp_c)).clamp(0.0, 1.0)
    }

    /// The cold engine's terms at `temp_c`, when it is cold (`c(theta) > 0`): the friction
    /// factor `f c(theta)` (the extra friction is that times `|T(0, w)|`) and the fuel
    /// enrichment `1 + e c(theta)`.
    #[inline(always)]
    pub fn cold_terms(&self, temp_c: f64) -> Option<(f64, f64)> {
        let c = self.coldness(temp_c);
        (c > 0.0).then_some((self.friction_factor * c, 1.0 + self.enrichment * c))
    }

    /// The temperature after `fuel_g` grams of fuel with lower heating value `lhv_mj_per_kg`
    /// have burnt, starting from `temp_c`.
    #[inline]
    pub fn warmed(&self, temp_c: f64, fuel_g: f64, lhv_mj_per_kg: f64) -> f64 {
        if temp_c >= self.warm_temp_c {
            return temp_c;
        }
        let heat_j = self.heat_fraction * fuel_g.max(0.0) * 1e-3 * lhv_mj_per_kg * 1e6;
        (temp_c + heat_j / self.heat_capacity_j_per_k).min(self.warm_temp_c)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p() -> ThermalParams {
        ThermalParams {
            initial_temp_c: 25.0,
            warm_temp_c: 90.0,
            reference_temp_c: 25.0,
            heat_capacity_j_per_k: 40_000.0,
            heat_fraction: 0.25,
            friction_factor: 1.0,
            enrichment: 0.1,
        }
    }

    #[test]
    fn warms_with_the_fuel_heat_and_stops_at_the_thermostat() {
        let p = p();
        // 10 g at 42.6 MJ/kg, a quarter of it into 40 kJ/K: +2.6625 K.
        let t = p.warmed(25.0, 10.0, 42.6);
        assert!((t - 27.6625).abs() < 1e-12, "{t}");
        assert_eq!(p.warmed(89.9, 1000.0, 42.6), 90.0);
        assert_eq!(p.warmed(90.0, 1000.0, 42.6), 90.0);
        // No fuel, no change; negative fuel (never integrated) does not cool.
        assert_eq!(p.warmed(40.0, -3.0, 42.6), 40.0);
    }

    #[test]
    fn coldness_is_one_at_the_reference_and_zero_warm() {
        let p = p();
        assert_eq!(p.coldness(25.0), 1.0);
        assert_eq!(p.coldness(-10.0), 1.0);
        assert_eq!(p.coldness(90.0), 0.0);
        assert!((p.coldness(57.5) - 0.5).abs() < 1e-12);
    }

    #[test]
    fn refuses_bad_values() {
        let mut t = p();
        t.reference_temp_c = 95.0;
        assert_eq!(t.validate().unwrap_err().field, "reference_temp_c");
        let mut t = p();
        t.heat_capacity_j_per_k = 0.0;
        assert_eq!(t.validate().unwrap_err().field, "heat_capacity_j_per_k");
        assert!(p().validate().is_ok());
    }
}
