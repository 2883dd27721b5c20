//! Hydraulic torque converter: pump (impeller) and turbine torques from the speed ratio.
//!
//! ```text
//! SR  = w_t / w_e                                   speed ratio
//! T_b = (n_e / K(SR))^2                             pump torque (6); K: capacity factor, rpm/sqrt(N m)
//!                                                   (equivalently k(SR) rho d^5 w_e^2, Fig. 5)
//! T_t = TR(SR) * T_b                                turbine torque (7); TR: torque ratio, Fig. 6
//! P_loss = T_b w_e - T_t w_t                        power dissipated in the fluid
//! ```
//!
//! What happens when the turbine overtakes the pump (SR > 1, the wheels driving the engine) is an
//! explicit [`OverrunRule`]:
//!
//! - [`OverrunRule::Benchmark`]: the formulas above for every SR, with the tables' extrapolation.
//!   `T_b >= 0` always, so the converter never brakes the engine: the benchmark's definition.
//! - [`OverrunRule::MirroredCoupling`]: the physical rule. Let `s_c` be the last capacity-factor
//!   breakpoint (`s_c < 1`). Between `s_c` and the coupling point the pump torque falls linearly
//!   to zero, `T_b = (n_e/K(s_c))^2 (1 - SR)/(1 - s_c)`, so that it vanishes at SR = 1. Beyond it
//!   the flow reverses and the turbine drives the pump as a fluid coupling with the mirrored
//!   characteristic: `T_b = T_t = -(n_t / K(1/SR))^2 * taper(1/SR)` (torque ratio 1). Torques are
//!   continuous through SR = 1 and the loss `T_b (w_e - w_t)` stays positive, so the wheels drag
//!   the engine (engine braking) and the energy audit still closes.
//! - [`OverrunRule::CoastTable`]: a measured coast (overrun) characteristic. For `SR <= 1` it is
//!   the mirrored rule above (the drive tables, tapered to zero between their last breakpoint and
//!   SR = 1). For `SR > 1` the turbine drives the pump and brakes the wheels:
//!
//!   ```text
//!   |T_t| = (n_e / K_c(SR))^2                     SR >= s_1 (K_c interpolated, clamped beyond s_n)
//!   |T_t| = (n_e / K_c(s_1))^2 (SR - 1)/(s_1 - 1)  1 < SR < s_1 (linear taper from 0 at SR = 1)
//!   T_t   = -|T_t|                                 the turbine brakes the gearbox input
//!   T_b   = TR_c T_t,  TR_c = min(torque_ratio, SR)
//!   P_loss = T_b w_e - T_t w_t = |T_t| w_e (SR - TR_c) >= 0
//!   ```
//!
//!   `s_1 < ... < s_n` (all > 1) are the coast speed-ratio breakpoints and `K_c` the coast
//!   capacity factor in rpm/sqrt(N m), referred to the *pump* speed and the *turbine* torque. The
//!   pump torque is the turbine torque times `TR_c`; capping `TR_c` at SR keeps the fluid from
//!   ever delivering power, so the energy audit closes for any table. Torques are continuous at
//!   SR = 1 (zero on both sides).
//!
//!   ADVISOR's 4L60E coast data (`TX_AUTO4`, one curve at turbine (output) torque -80 N m) give
//!   pump speed, turbine speed and `K = w_pump / sqrt(80 N m)`: that is this `K_c` (times
//!   `30/pi` for rpm/sqrt(N m)) at the data's SR = w_turbine / w_pump. Its fixed coast torque ratio
//!   `1/0.987` is read as `|T_t| / |T_b|`, i.e. `torque_ratio = 0.987`.

use serde::{Deserialize, Serialize};

use crate::error::ParamError;
use crate::table::{Extrapolation, Table1d};
use crate::units::RPM_PER_RAD_S;

/// What the converter does when the turbine runs faster than the pump.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum OverrunRule {
    /// Benchmark definition: `T_b = (n_e/K(SR))^2 >= 0` for every SR.
    Benchmark,
    /// Physical: taper to zero torque at SR = 1, reverse flow as a coupling beyond it.
    MirroredCoupling,
    /// Measured coast characteristic for SR > 1 (see the module docs); mirrored rule below 1.
    CoastTable {
        /// Coast speed-ratio breakpoints `s_i`, all > 1, strictly increasing.
        speed_ratio: Vec<f64>,
        /// Coast capacity factor `K_c(s_i)`, rpm / sqrt(N m) (pump speed, turbine torque), > 0.
        capacity_factor_rpm_per_sqrt_nm: Vec<f64>,
        /// Pump-to-turbine torque ratio in coast, `|T_b| / |T_t|` (capped at SR), > 0.
        torque_ratio: f64,
    },
}

/// Torque converter parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TorqueConverterParams {
    /// Capacity factor K against speed ratio, rpm / sqrt(N m). In files: `speed_ratio`,
    /// `values`, `extrapolation`.
    #[serde(with = "capacity_serde")]
    pub capacity_factor_rpm_per_sqrt_nm: Table1d,
    /// Torque ratio T_t / T_b against speed ratio. In files: `speed_ratio`, `values`,
    /// `extrapolation`.
    #[serde(with = "ratio_serde")]
    pub torque_ratio: Table1d,
    /// Behaviour for SR > 1.
    pub overrun: OverrunRule,
}

impl TorqueConverterParams {
    /// Checks every rule.
    pub fn validate(&self) -> Result<(), ParamError> {
        let k = &self.capacity_factor_rpm_per_sqrt_nm;
        if let Some(i) = k.y().iter().position(|&v| !(v.is_finite() && v > 0.0)) {
            return Err(ParamError::new(
                format!("capacity_factor_rpm_per_sqrt_nm.values[{i}]"),
                k.y()[i],
                "capacity factors must be greater than 0",
            ));
        }
        for (i, &v) in k.y().iter().enumerate() {
            capacity_in_range(&format!("capacity_factor_rpm_per_sqrt_nm.values[{i}]"), v)?;
        }
        let tr = &self.torque_ratio;
        if let Some(i) = tr.y().iter().position(|&v| !(v.is_finite() && v > 0.0)) {
            return Err(ParamError::new(
                format!("torque_ratio.values[{i}]"),
                tr.y()[i],
                "torque ratios must be finite and greater than 0 (the turbine torque has the sign of the pump torque)",
            ));
        }
        for (i, &v) in tr.y().iter().enumerate() {
            crate::error::within(
                &format!("torque_ratio.values[{i}]"),
                v,
                0.0,
                MAX_TORQUE_RATIO,
                "a converter multiplies the torque by 1.5..3 at stall",
            )?;
        }
        if self.overrun != OverrunRule::Benchmark {
            let n = k.x().len() - 1;
            let last = k.x()[n];
            if last >= 1.0 {
                return Err(ParamError::new(
                    format!("capacity_factor_rpm_per_sqrt_nm.speed_ratio[{n}]"),
                    last,
                    "with overrun = \"mirrored_coupling\" or \"coast_table\" the last speed-ratio breakpoint must be below 1 (the coupling point)",
                ));
            }
        }
        if let OverrunRule::CoastTable {
            speed_ratio,
            capacity_factor_rpm_per_sqrt_nm,
            torque_ratio,
        } = &self.overrun
        {
            coast_table(speed_ratio, capacity_factor_rpm_per_sqrt_nm, *torque_ratio)?;
        }
        Ok(())
    }
}

/// The smallest capacity factor a converter may have, rpm / sqrt(N m): a car's are 50..450 in
/// drive (the stall speed is `K sqrt(T)`), up to about 1400 in coast. Below it the converter
/// locks the engine to the wheels so stiffly that the integrator crawls (K = 1: five million
/// steps for 5 s) or fails. A large K is a loose converter (the car may not move off), which the
/// model computes.
pub const MIN_CAPACITY_FACTOR: f64 = 20.0;

/// The largest torque ratio a converter may give (at stall), T_t / T_b.
pub const MAX_TORQUE_RATIO: f64 = 10.0;

fn capacity_in_range(field: &str, v: f64) -> Result<(), ParamError> {
    if v >= MIN_CAPACITY_FACTOR {
        Ok(())
    } else {
        Err(ParamError::new(
            field,
            v,
            format!("must be at least {MIN_CAPACITY_FACTOR} rpm / sqrt(N m) (a car's converter: 50..450 in drive, up to 1400 in coast)"),
        ))
    }
}

/// Validates a coast table and builds its `K_c(SR)` lookup (clamped outside the breakpoints).
fn coast_table(sr: &[f64], k: &[f64], tr: f64) -> Result<Table1d, ParamError> {
    let base = "overrun.coast_table";
    if sr.is_empty() {
        return Err(ParamError::new(
            format!("{base}.speed_ratio"),
            "[]",
            "needs at least one breakpoint",
        ));
    }
    if k.len() != sr.len() {
        return Err(ParamError::new(
            format!("{base}.capacity_factor_rpm_per_sqrt_nm"),
            format!("{} values", k.len()),
            format!("needs one value per speed-ratio breakpoint ({})", sr.len()),
        ));
    }
    for (i, &s) in sr.iter().enumerate() {
        if !(s.is_finite() && s > 1.0) {
            return Err(ParamError::new(
                format!("{base}.speed_ratio[{i}]"),
                s,
                "coast speed ratios must be finite and greater than 1",
            ));
        }
        if i > 0 && s <= sr[i - 1] {
            return Err(ParamError::new(
                format!("{base}.speed_ratio[{i}]"),
                s,
                format!(
                    "breakpoints must be strictly increasing (previous is {})",
                    sr[i - 1]
                ),
            ));
        }
    }
    for (i, &v) in k.iter().enumerate() {
        if !(v.is_finite() && v > 0.0) {
            return Err(ParamError::new(
                format!("{base}.capacity_factor_rpm_per_sqrt_nm[{i}]"),
                v,
                "capacity factors must be finite and greater than 0",
            ));
        }
        capacity_in_range(&format!("{base}.capacity_factor_rpm_per_sqrt_nm[{i}]"), v)?;
    }
    if !(tr.is_finite() && tr > 0.0) {
        return Err(ParamError::new(
            format!("{base}.torque_ratio"),
            tr,
            "must be finite and greater than 0",
        ));
    }
    crate::error::within(
        &format!("{base}.torque_ratio"),
        tr,
        0.0,
        MAX_TORQUE_RATIO,
        "the pump-to-turbine torque ratio in coast, about 1",
    )?;
    // A single breakpoint is a constant table.
    let (x, y) = if sr.len() == 1 {
        (vec![sr[0], sr[0] + 1.0], vec![k[0], k[0]])
    } else {
        (sr.to_vec(), k.to_vec())
    };
    Table1d::new(x, y, Extrapolation::Clamp).map_err(|e| {
        ParamError::new(
            format!("{base}.speed_ratio"),
            format!("{sr:?}"),
            e.to_string(),
        )
    })
}

/// Pump and turbine torque at one operating point.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ConverterTorques {
    /// Speed ratio `w_t / w_e`.
    pub speed_ratio: f64,
    /// Pump (impeller) torque `T_b`, N m, load on the engine.
    pub pump_nm: f64,
    /// Turbine torque `T_t`, N m, drive on the gearbox input.
    pub turbine_nm: f64,
}

/// Segment hints for the converter's tables.
#[derive(Debug, Clone, Copy, Default)]
pub struct ConverterHints {
    k: usize,
    tr: usize,
    coast: usize,
}

/// The converter ready for the inner loop.
#[derive(Debug, Clone)]
pub struct TorqueConverter {
    /// Its parameters.
    pub params: TorqueConverterParams,
    /// Last capacity-factor breakpoint, start of the taper (mirrored rule).
    sr_taper: f64,
    /// The torque ratio's breakpoints begin with all of the capacity factor's (the same
    /// extrapolation): below the last of them one segment lookup serves both
    /// ([`Table1d::eval_prefix_pair_hint`]).
    shared_axis: bool,
    /// Coast rule: `K_c(SR)`, the first breakpoint `s_1`, `1 / K_c(s_1)^2` and `torque_ratio`.
    coast: Option<Coast>,
}

#[derive(Debug, Clone)]
struct Coast {
    k: Table1d,
    s1: f64,
    inv_k1_sq: f64,
    tr: f64,
}

impl TorqueConverter {
    /// Validates and builds.
    pub fn new(params: TorqueConverterParams) -> Result<Self, ParamError> {
        params.validate()?;
        let x = params.capacity_factor_rpm_per_sqrt_nm.x();
        let coast = match &params.overrun {
            OverrunRule::CoastTable {
                speed_ratio,
                capacity_factor_rpm_per_sqrt_nm,
                torque_ratio,
            } => {
                let k = coast_table(speed_ratio, capacity_factor_rpm_per_sqrt_nm, *torque_ratio)?;
                let k1 = capacity_factor_rpm_per_sqrt_nm[0];
                Some(Coast {
                    k,
                    s1: speed_ratio[0],
                    inv_k1_sq: 1.0 / (k1 * k1),
                    tr: *torque_ratio,
                })
            }
            _ => None,
        };
        Ok(TorqueConverter {
            sr_taper: x[x.len() - 1],
            shared_axis: params
                .capacity_factor_rpm_per_sqrt_nm
                .axis_prefix_of(&params.torque_ratio),
            coast,
            params,
        })
    }

    /// `(n / K)^2` with the taper of the mirrored rule, for `0 <= ... ` any `s`.
    #[inline(always)]
    fn tapered(&self, s: f64, n_rpm: f64, h: &mut usize) -> f64 {
        let k = &self.params.capacity_factor_rpm_per_sqrt_nm;
        if s <= self.sr_taper {
            let r = n_rpm / k.eval_hint(s, h);
            r * r
        } else {
            let r = n_rpm / k.eval_hint(self.sr_taper, h);
            r * r * ((1.0 - s) / (1.0 - self.sr_taper)).max(0.0)
        }
    }

    /// `(T_b, T_t)` of the drive tables at speed ratio `sr` and pump speed `n_rpm`: `T_b =
    /// (n / K(sr))^2` (tapered beyond K's last breakpoint when `tapered`), `T_t = TR(sr) T_b`.
    #[inline(always)]
    fn drive(&self, sr: f64, n_rpm: f64, tapered: bool, hints: &mut ConverterHints) -> (f64, f64) {
        let p = &self.params;
        let k = &p.capacity_factor_rpm_per_sqrt_nm;
        if self.shared_axis && sr < self.sr_taper {
            let (k, tr) = k.eval_prefix_pair_hint(&p.torque_ratio, sr, &mut hints.k);
            let r = n_rpm / k;
            let pump = r * r;
            return (pump, tr * pump);
        }
        let pump = if tapered {
            self.tapered(sr, n_rpm, &mut hints.k)
        } else {
            let r = n_rpm / k.eval_hint(sr, &mut hints.k);
            r * r
        };
        (pump, p.torque_ratio.eval_hint(sr, &mut hints.tr) * pump)
    }

    /// Torques at pump speed `w_e` and turbine speed `w_t`, rad/s (`w_e > 0`).
    #[inline(always)]
    pub fn torques(&self, w_e: f64, w_t: f64, hints: &mut ConverterHints) -> ConverterTorques {
        let sr = w_t / w_e;
        match self.params.overrun {
            OverrunRule::Benchmark => {
                let (pump, turbine) = self.drive(sr, w_e * RPM_PER_RAD_S, false, hints);
                ConverterTorques {
                    speed_ratio: sr,
                    pump_nm: pump,
                    turbine_nm: turbine,
                }
            }
            OverrunRule::MirroredCoupling => {
                if sr <= 1.0 {
                    let (pump, turbine) = self.drive(sr, w_e * RPM_PER_RAD_S, true, hints);
                    ConverterTorques {
                        speed_ratio: sr,
                        pump_nm: pump,
                        turbine_nm: turbine,
                    }
                } else {
                    let pump = -self.tapered(1.0 / sr, w_t * RPM_PER_RAD_S, &mut hints.k);
                    ConverterTorques {
                        speed_ratio: sr,
                        pump_nm: pump,
                        turbine_nm: pump,
                    }
                }
            }
            OverrunRule::CoastTable { .. } => {
                let n_e = w_e * RPM_PER_RAD_S;
                match (&self.coast, sr > 1.0) {
                    (Some(c), true) => {
                        let turbine_mag = if sr < c.s1 {
                            n_e * n_e * c.inv_k1_sq * (sr - 1.0) / (c.s1 - 1.0)
                        } else {
                            let r = n_e / c.k.eval_hint(sr, &mut hints.coast);
                            r * r
                        };
                        let turbine = -turbine_mag;
                        ConverterTorques {
                            speed_ratio: sr,
                            pump_nm: turbine * c.tr.min(sr),
                            turbine_nm: turbine,
                        }
                    }
                    _ => {
                        let (pump, turbine) = self.drive(sr, n_e, true, hints);
                        ConverterTorques {
                            speed_ratio: sr,
                            pump_nm: pump,
                            turbine_nm: turbine,
                        }
                    }
                }
            }
        }
    }
}

/// Speed-ratio tables in files.
mod sr_table {
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    use crate::table::{named, Extrapolation, Table1d};

    #[derive(Serialize, Deserialize)]
    #[serde(deny_unknown_fields)]
    struct Spec {
        speed_ratio: Vec<f64>,
        values: Vec<f64>,
        #[serde(default)]
        extrapolation: Extrapolation,
    }

    pub fn serialize<S: Serializer>(t: &Table1d, s: S) -> Result<S::Ok, S::Error> {
        Spec {
            speed_ratio: t.x().to_vec(),
            values: t.y().to_vec(),
            extrapolation: t.extrapolation(),
        }
        .serialize(s)
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D, path: &str) -> Result<Table1d, D::Error> {
        let s = Spec::deserialize(d)?;
        named::table1d(
            "speed_ratio",
            s.speed_ratio,
            "values",
            s.values,
            s.extrapolation,
        )
        .map_err(|e| serde::de::Error::custom(format!("{path}.{e}")))
    }
}

mod capacity_serde {
    pub use super::sr_table::serialize;
    pub fn deserialize<'de, D: serde::Deserializer<'de>>(
        d: D,
    ) -> Result<crate::table::Table1d, D::Error> {
        super::sr_table::deserialize(d, "converter.capacity_factor_rpm_per_sqrt_nm")
    }
}

mod ratio_serde {
    pub use super::sr_table::serialize;
    pub fn deserialize<'de, D: serde::Deserializer<'de>>(
        d: D,
    ) -> Result<crate::table::Table1d, D::Error> {
        super::sr_table::deserialize(d, "converter.torque_ratio")
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::preset;
    use crate::units::rpm_to_rad_s;

    #[test]
    fn mirrored_rule_is_continuous_through_coupling_and_brakes_in_overrun() {
        let tc = TorqueConverter::new(preset::seed().converter).unwrap();
        let mut h = ConverterHints::default();
        let we = rpm_to_rad_s(2000.0);
        let below = tc.torques(we, we * (1.0 - 1e-9), &mut h);
        let above = tc.torques(we, we * (1.0 + 1e-9), &mut h);
        assert!(below.pump_nm.abs() < 1e-4 && above.pump_nm.abs() < 1e-4);
        let over = tc.torques(we, we * 1.3, &mut h);
        assert!(over.pump_nm < 0.0 && over.turbine_nm < 0.0);
        // Loss is non-negative across the whole range.
        for i in 0..400 {
            let sr = -0.2 + i as f64 * 0.005;
            let t = tc.torques(we, we * sr, &mut h);
            let loss = t.pump_nm * we - t.turbine_nm * we * sr;
            assert!(loss >= -1e-9, "negative loss {loss} at SR {sr}");
        }
    }

    #[test]
    fn benchmark_rule_matches_k_factor_definition() {
        let tc = TorqueConverter::new(preset::sldemo().converter).unwrap();
        let mut h = ConverterHints::default();
        let we = rpm_to_rad_s(1000.0);
        let t = tc.torques(we, 0.0, &mut h);
        // (1000 rpm / 137.465 rpm/sqrt(lbf ft))^2 lbf ft in N m, TR(0) = 2.232.
        let expect = (1000.0f64 / 137.465_208_993_806_3).powi(2) * crate::units::NM_PER_LBF_FT;
        assert!((t.pump_nm - expect).abs() < 1e-9 * expect);
        assert!((t.turbine_nm - 2.232 * expect).abs() < 1e-9 * expect);
        // Still pumps (no braking) beyond SR = 1.
        assert!(tc.torques(we, we * 1.2, &mut h).pump_nm > 0.0);
    }

    fn coast_converter() -> TorqueConverter {
        let mut p = preset::seed().converter;
        p.overrun = OverrunRule::CoastTable {
            speed_ratio: vec![1.05, 1.08, 1.11],
            capacity_factor_rpm_per_sqrt_nm: vec![420.0, 250.0, 165.0],
            torque_ratio: 0.987,
        };
        TorqueConverter::new(p).unwrap()
    }

    #[test]
    fn coast_table_is_continuous_at_coupling_and_never_generates_power() {
        for tc in [
            coast_converter(),
            TorqueConverter::new(preset::compact().converter).unwrap(),
        ] {
            let mut h = ConverterHints::default();
            for rpm in [600.0, 2000.0, 6000.0] {
                let we = rpm_to_rad_s(rpm);
                let below = tc.torques(we, we * (1.0 - 1e-9), &mut h);
                let above = tc.torques(we, we * (1.0 + 1e-9), &mut h);
                for t in [below, above] {
                    assert!(t.pump_nm.abs() < 1e-4 && t.turbine_nm.abs() < 1e-4, "{t:?}");
                }
                // Non-negative loss over SR in [-0.2, 2], fine steps, both directions of the hints.
                let mut prev: Option<ConverterTorques> = None;
                for i in 0..=2200 {
                    let sr = -0.2 + i as f64 * 0.001;
                    let t = tc.torques(we, we * sr, &mut h);
                    let loss = t.pump_nm * we - t.turbine_nm * we * sr;
                    assert!(
                        loss >= -1e-9 * (1.0 + t.pump_nm.abs() * we),
                        "loss {loss} at SR {sr}"
                    );
                    if let Some(q) = prev {
                        // No jumps: the torques are continuous in SR.
                        let scale = (rpm / 150.0) * (rpm / 150.0);
                        assert!(
                            (t.turbine_nm - q.turbine_nm).abs() < 0.05 * scale,
                            "jump at SR {sr}"
                        );
                    }
                    prev = Some(t);
                }
            }
        }
    }

    #[test]
    fn coast_table_brakes_the_wheels_with_the_tabulated_capacity() {
        let tc = coast_converter();
        let mut h = ConverterHints::default();
        let we = rpm_to_rad_s(2000.0);
        // On a breakpoint: |T_t| = (n_e / K_c)^2, T_b = 0.987 T_t, both negative.
        let t = tc.torques(we, we * 1.08, &mut h);
        let expect = (2000.0f64 / 250.0).powi(2);
        assert!((t.turbine_nm + expect).abs() < 1e-9 * expect, "{t:?}");
        assert!((t.pump_nm - 0.987 * t.turbine_nm).abs() < 1e-9 * expect);
        assert!(t.pump_nm < 0.0 && t.turbine_nm < 0.0);
        // Halfway up the taper: half the first breakpoint's torque.
        let t = tc.torques(we, we * 1.025, &mut h);
        let first = (2000.0f64 / 420.0).powi(2);
        assert!((t.turbine_nm + 0.5 * first).abs() < 1e-9 * first);
        // Clamped beyond the last breakpoint.
        let t = tc.torques(we, we * 1.8, &mut h);
        assert!((t.turbine_nm + (2000.0f64 / 165.0).powi(2)).abs() < 1e-9);
        // TR_c = min(0.987, SR): below SR = 0.987 is impossible here (SR > 1), so 0.987.
        assert!((t.pump_nm / t.turbine_nm - 0.987).abs() < 1e-12);
        // Drive side unchanged from the mirrored rule.
        let m = TorqueConverter::new(preset::seed().converter).unwrap();
        for sr in [0.0, 0.5, 0.93, 0.97] {
            let a = tc.torques(we, we * sr, &mut h);
            let b = m.torques(we, we * sr, &mut ConverterHints::default());
            assert_eq!(a, b);
        }
    }

    #[test]
    fn coast_torque_ratio_above_sr_is_capped() {
        let mut p = preset::seed().converter;
        p.overrun = OverrunRule::CoastTable {
            speed_ratio: vec![1.1],
            capacity_factor_rpm_per_sqrt_nm: vec![200.0],
            torque_ratio: 1.5,
        };
        let tc = TorqueConverter::new(p).unwrap();
        let we = rpm_to_rad_s(3000.0);
        let t = tc.torques(we, we * 1.2, &mut ConverterHints::default());
        assert!((t.pump_nm / t.turbine_nm - 1.2).abs() < 1e-12);
        let loss = t.pump_nm * we - t.turbine_nm * we * 1.2;
        assert!(loss.abs() < 1e-9);
    }

    #[test]
    fn non_positive_ratios_and_capacities_are_refused() {
        let mut p = preset::compact().converter;
        let (x, mut y) = (p.torque_ratio.x().to_vec(), p.torque_ratio.y().to_vec());
        y[1] = -2.0;
        p.torque_ratio = Table1d::new(x, y, p.torque_ratio.extrapolation()).unwrap();
        let e = p.validate().unwrap_err();
        assert_eq!(e.field, "torque_ratio.values[1]");
        assert!(e.to_string().contains("= -2"), "{e}");
    }

    #[test]
    fn coast_table_validation_names_the_field() {
        let bad = |sr: Vec<f64>, k: Vec<f64>, tr: f64| {
            let mut p = preset::seed().converter;
            p.overrun = OverrunRule::CoastTable {
                speed_ratio: sr,
                capacity_factor_rpm_per_sqrt_nm: k,
                torque_ratio: tr,
            };
            p.validate().unwrap_err().field
        };
        assert_eq!(
            bad(vec![1.0, 1.1], vec![300.0, 300.0], 1.0),
            "overrun.coast_table.speed_ratio[0]"
        );
        assert_eq!(
            bad(vec![1.2, 1.1], vec![300.0, 300.0], 1.0),
            "overrun.coast_table.speed_ratio[1]"
        );
        assert_eq!(
            bad(vec![1.1, 1.2], vec![300.0, 0.0], 1.0),
            "overrun.coast_table.capacity_factor_rpm_per_sqrt_nm[1]"
        );
        assert_eq!(
            bad(vec![1.1, 1.2], vec![300.0], 1.0),
            "overrun.coast_table.capacity_factor_rpm_per_sqrt_nm"
        );
        assert_eq!(
            bad(vec![1.1], vec![300.0], f64::NAN),
            "overrun.coast_table.torque_ratio"
        );
        assert_eq!(bad(vec![], vec![], 1.0), "overrun.coast_table.speed_ratio");
        // Beyond any converter: the integrator crawled or failed without naming a field.
        assert_eq!(
            bad(vec![1.1, 1.2], vec![300.0, 1.0], 1.0),
            "overrun.coast_table.capacity_factor_rpm_per_sqrt_nm[1]"
        );
        assert_eq!(
            bad(vec![1.1], vec![300.0], 1e300),
            "overrun.coast_table.torque_ratio"
        );
    }

    #[test]
    fn coast_table_reads_back_from_toml() {
        let c = preset::compact();
        let text = c.to_toml(&[]);
        assert!(text.contains("coast_table"), "{text}");
        let back = crate::config::VehicleConfig::from_toml_str(&text, "x.toml").unwrap();
        assert_eq!(back.converter, c.converter);
        let bad = text.replace("torque_ratio = 0.987", "torque_ratio = 0.987\nnope = 1");
        assert!(crate::config::VehicleConfig::from_toml_str(&bad, "x.toml").is_err());
    }
}
