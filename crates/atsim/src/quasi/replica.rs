//! The converter's torques for the steady-state solver: [`TorqueConverter::torques`] with the
//! same arithmetic in the same order (so the same values, bit for bit; a test compares them),
//! inlined into the solves, with one segment lookup for the capacity factor and the torque
//! ratio when their tables share the breakpoints ([`Table1d::eval_pair_hint`]) and the rule
//! decided when the car is built:
//!
//! ```text
//! SR = w_t / w_e,  n_e = w_e 60 / (2 pi)
//! drive (SR <= 1, or any SR for the benchmark's rule):
//!     T_b = (n_e / K(SR))^2, tapered to 0 from the table's last ratio SR_k to 1
//!           (T_b (1 - SR) / (1 - SR_k) with K(SR_k), not for the benchmark's rule),
//!     T_t = TR(SR) T_b
//! mirrored coupling (SR > 1): T_b = T_t = -T_b(1 / SR, n_t) of the drive side
//! coast table (SR > 1): |T_t| = n_e^2 / K_1^2 (SR - 1) / (SR_1 - 1) below SR_1,
//!     (n_e / K_c(SR))^2 above; T_t = -|T_t|, T_b = T_t min(TR_c, SR)
//! ```

use crate::powertrain::torque_converter::{
    ConverterHints, ConverterTorques, OverrunRule, TorqueConverter,
};
use crate::table::{Extrapolation, Table1d};
use crate::units::RPM_PER_RAD_S;

/// Segment hints of the quasi-static run's inlined copy of the converter's torques (`Replica`).
#[derive(Debug, Clone, Copy, Default)]
pub struct SteadyHints {
    k: usize,
    tr: usize,
    coast: usize,
}

/// The overrun rule, decided once.
#[derive(Debug, Clone)]
enum Overrun {
    Benchmark,
    Mirrored,
    Coast {
        k: Table1d,
        s1: f64,
        inv_k1_sq: f64,
        tr: f64,
    },
}

/// [`TorqueConverter::torques`] specialised when the car is built (module docs).
#[derive(Debug, Clone)]
pub(super) struct Replica {
    k: Table1d,
    tr: Table1d,
    shared_axis: bool,
    sr_taper: f64,
    overrun: Overrun,
}

/// A converter evaluation with its segment hints: the converter's own
/// ([`ConverterHints`], [`TorqueConverter::torques`]) or the solver's replica
/// ([`SteadyHints`]); both give the same values.
pub trait SteadyEval: Copy + Default {
    /// The torques at `w_e`, `w_t`.
    fn torques(&mut self, cs: &super::ConverterSteady, w_e: f64, w_t: f64) -> ConverterTorques;
    /// The hints of the `psi` grid's cell `j`.
    fn cell(cs: &super::ConverterSteady, j: usize) -> Self;
}

impl SteadyEval for ConverterHints {
    #[inline(always)]
    fn torques(&mut self, cs: &super::ConverterSteady, w_e: f64, w_t: f64) -> ConverterTorques {
        cs.converter.torques(w_e, w_t, self)
    }
    #[inline(always)]
    fn cell(cs: &super::ConverterSteady, j: usize) -> Self {
        cs.cell_hints[j]
    }
}

impl SteadyEval for SteadyHints {
    #[inline(always)]
    fn torques(&mut self, cs: &super::ConverterSteady, w_e: f64, w_t: f64) -> ConverterTorques {
        cs.replica.torques(w_e, w_t, self)
    }
    #[inline(always)]
    fn cell(cs: &super::ConverterSteady, j: usize) -> Self {
        cs.replica_hints[j]
    }
}

impl Replica {
    /// The replica of `c` (its tables as validated by [`TorqueConverter::new`]).
    pub(super) fn new(c: &TorqueConverter) -> Self {
        let p = &c.params;
        let k = p.capacity_factor_rpm_per_sqrt_nm.clone();
        let overrun = match &p.overrun {
            OverrunRule::Benchmark => Overrun::Benchmark,
            OverrunRule::MirroredCoupling => Overrun::Mirrored,
            OverrunRule::CoastTable {
                speed_ratio,
                capacity_factor_rpm_per_sqrt_nm,
                torque_ratio,
            } => {
                // The converter's coast table: a single breakpoint is a constant table.
                let (x, y) = if speed_ratio.len() == 1 {
                    (
                        vec![speed_ratio[0], speed_ratio[0] + 1.0],
                        vec![capacity_factor_rpm_per_sqrt_nm[0]; 2],
                    )
                } else {
                    (speed_ratio.clone(), capacity_factor_rpm_per_sqrt_nm.clone())
                };
                let k1 = capacity_factor_rpm_per_sqrt_nm[0];
                Overrun::Coast {
                    k: Table1d::new(x, y, Extrapolation::Clamp)
                        .unwrap_or_else(|e| unreachable!("validated coast table: {e}")),
                    s1: speed_ratio[0],
                    inv_k1_sq: 1.0 / (k1 * k1),
                    tr: *torque_ratio,
                }
            }
        };
        Replica {
            shared_axis: k.same_axis(&p.torque_ratio),
            sr_taper: k.x()[k.x().len() - 1],
            tr: p.torque_ratio.clone(),
            k,
            overrun,
        }
    }

    /// `(K(s), TR(s))`.
    #[inline(always)]
    fn k_tr(&self, s: f64, h: &mut SteadyHints) -> (f64, f64) {
        if self.shared_axis {
            let r = self.k.eval_pair_hint(&self.tr, s, &mut h.k);
            h.tr = h.k;
            r
        } else {
            (
                self.k.eval_hint(s, &mut h.k),
                self.tr.eval_hint(s, &mut h.tr),
            )
        }
    }

    /// The drive side at `s <= 1`: `(T_b, TR(s))`, tapered above the table.
    #[inline(always)]
    fn drive(&self, s: f64, n_rpm: f64, h: &mut SteadyHints) -> (f64, f64) {
        if s <= self.sr_taper {
            let (k, tr) = self.k_tr(s, h);
            let r = n_rpm / k;
            (r * r, tr)
        } else {
            let k = self.k.eval_hint(self.sr_taper, &mut h.k);
            let r = n_rpm / k;
            let pump = r * r * ((1.0 - s) / (1.0 - self.sr_taper)).max(0.0);
            (pump, self.tr.eval_hint(s, &mut h.tr))
        }
    }

    /// [`TorqueConverter::torques`] at `w_e`, `w_t` (`w_e > 0`).
    #[inline(always)]
    pub(super) fn torques(&self, w_e: f64, w_t: f64, h: &mut SteadyHints) -> ConverterTorques {
        let sr = w_t / w_e;
        match &self.overrun {
            Overrun::Benchmark => {
                let (k, tr) = self.k_tr(sr, h);
                let r = w_e * RPM_PER_RAD_S / k;
                let pump = r * r;
                ConverterTorques {
                    speed_ratio: sr,
                    pump_nm: pump,
                    turbine_nm: tr * pump,
                }
            }
            Overrun::Mirrored => {
                if sr <= 1.0 {
                    let (pump, tr) = self.drive(sr, w_e * RPM_PER_RAD_S, h);
                    ConverterTorques {
                        speed_ratio: sr,
                        pump_nm: pump,
                        turbine_nm: tr * pump,
                    }
                } else {
                    let pump = -self.taper_only(1.0 / sr, w_t * RPM_PER_RAD_S, h);
                    ConverterTorques {
                        speed_ratio: sr,
                        pump_nm: pump,
                        turbine_nm: pump,
                    }
                }
            }
            Overrun::Coast {
                k,
                s1,
                inv_k1_sq,
                tr,
            } => {
                let n_e = w_e * RPM_PER_RAD_S;
                if sr > 1.0 {
                    let turbine_mag = if sr < *s1 {
                        n_e * n_e * inv_k1_sq * (sr - 1.0) / (s1 - 1.0)
                    } else {
                        let r = n_e / k.eval_hint(sr, &mut h.coast);
                        r * r
                    };
                    let turbine = -turbine_mag;
                    ConverterTorques {
                        speed_ratio: sr,
                        pump_nm: turbine * tr.min(sr),
                        turbine_nm: turbine,
                    }
                } else {
                    let (pump, tr) = self.drive(sr, n_e, h);
                    ConverterTorques {
                        speed_ratio: sr,
                        pump_nm: pump,
                        turbine_nm: tr * pump,
                    }
                }
            }
        }
    }

    /// The drive side's pump torque alone (the mirrored coupling's overrun).
    #[inline(always)]
    fn taper_only(&self, s: f64, n_rpm: f64, h: &mut SteadyHints) -> f64 {
        let k = if s <= self.sr_taper {
            self.k.eval_hint(s, &mut h.k)
        } else {
            self.k.eval_hint(self.sr_taper, &mut h.k)
        };
        let r = n_rpm / k;
        if s <= self.sr_taper {
            r * r
        } else {
            r * r * ((1.0 - s) / (1.0 - self.sr_taper)).max(0.0)
        }
    }
}
