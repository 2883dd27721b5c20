//! Run analysis: the energy audit; [`stl`] requirements on sampled traces ([`trace`] holds a
//! trace from outside, e.g. a measurement or another tool's CSV).
//!
//! The audit integrates, alongside the states, every power flow of the machine:
//!
//! ```text
//! engine work        W_e   = int T_e w_e dt
//! converter loss     W_tc  = int (T_b w_e - T_t w_t) dt
//! driveline damping  W_d   = int c_d (w_g - w_v)^2 dt
//! road load          W_r   = int (F_a + F_g) v dt + int F_r-share of friction * w_v dt
//! brake              W_br  = int T_br-share of friction * w_v dt
//! limiter            W_lim = int ((T_e - T_b) - J_e dw_e/dt) w_e dt + clamp steps
//! lock-up clutch     W_cl  = int T_c (w_e - w_t) dt
//! shift clutches     W_sc  = int sum_k tau_k (w_t - r_k w_g) dt        (slipping clutches)
//! accessories        W_acc = int T_acc w_e dt                          (losses module)
//! transmission       W_tx  = int (T_pump w_e + (T_spin + T_mesh) w_t) dt
//! tyre slip          W_ty  = int F_x (w_v r_w - v) dt                  (with a tyre model)
//! shift              W_sh  = kinetic-energy steps of instant ratio changes (and of the
//!                            output-side inertia of lumped gearboxes at clutch shifts)
//! kinetic            dKE   = 0.5 (J_e w_e^2 + J_in w_t^2 + J_out w_g^2 + J_v w_v^2) |_0^T
//!                            (with a tyre model J_5 w_v^2 + m v^2 in place of J_v w_v^2)
//! spring             dSE   = 0.5 k_d phi^2 |_0^T
//! trace shortfall    W_ts  = int ((T_d - T_e) w_e + (T_t,d - T_t) w_t) dt  over the steps the
//!                            car misses (the quasi-static model's; T_d, T_t,d the engine and
//!                            turbine torques the trace demands)
//! residual           W_e + W_ts - (dKE + dSE + W_tc + W_d + W_r + W_br + W_lim + W_cl + W_sc + W_acc + W_tx + W_sh + W_ty)
//! ```
//!
//! With exact integration the residual is zero; what remains measures the integration error
//! (`residual_rel = |residual| / max(|W_e|, |accounted|)`, accounted the stored and lost terms).
//!
//! The trace shortfall is the backward-facing model's account of the points the car cannot
//! drive: there the engine works at full throttle while the speeds stay the trace's, so the
//! road, inertia and drive-line terms take the demanded work, and `W_ts` is what the engine
//! lacked of it (a source that is no part of the car). The dynamic model follows what the car
//! does: its `W_ts` is 0, as is that of a quasi-static run the car can drive.
//!
//! With a fuel model the audit starts one level up, at the fuel's chemical energy
//! `E_f = m_f LHV` (`m_f = int mdot_f dt`, integrated with the states): the engine turns
//! `W_e` of it into shaft work and the rest, `E_f - W_e`, into heat (`engine_loss_j`; the fuel
//! map gives no further split). Over a cycle with fuel cut-off on overrun `W_e` includes the
//! negative work of the motored engine, so the heat is then larger than the fuel burnt during
//! motoring would suggest.

pub mod stl;
pub mod trace;

use serde::{Deserialize, Serialize};

/// The energy balance of one run, J.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct EnergyAudit {
    /// Work done by the engine.
    pub engine_work_j: f64,
    /// Change of kinetic energy of every inertia.
    pub kinetic_j: f64,
    /// Change of driveline spring energy.
    pub spring_j: f64,
    /// Dissipated in the torque converter.
    pub converter_loss_j: f64,
    /// Dissipated in the driveline damper.
    pub driveline_damping_j: f64,
    /// Road load: aerodynamic drag, rolling resistance, grade.
    pub road_load_j: f64,
    /// Dissipated in the brakes.
    pub brake_j: f64,
    /// Kinetic-energy step at instantaneous ratio changes.
    pub shift_j: f64,
    /// Taken out by the engine-speed limits.
    pub limiter_j: f64,
    /// Dissipated in the lock-up clutch.
    pub clutch_j: f64,
    /// Dissipated in the shift clutches.
    pub shift_clutch_j: f64,
    /// Accessory load (alternator, water pump, ...).
    #[serde(default)]
    pub accessory_j: f64,
    /// Transmission oil pump, spin and gear-mesh losses.
    #[serde(default)]
    pub transmission_j: f64,
    /// Dissipated by tyre slip (0 without a tyre model; then not written).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub tyre_slip_j: f64,
    /// Work the trace demanded beyond what full throttle gave (quasi-static runs the car cannot
    /// drive; else 0, then not written).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub trace_shortfall_j: f64,
    /// Chemical energy of the fuel burnt (lower heating value); 0 without a fuel model.
    pub fuel_energy_j: f64,
    /// Engine heat: fuel energy minus engine work (0 without a fuel model).
    pub engine_loss_j: f64,
    /// Engine work not accounted for.
    pub residual_j: f64,
    /// `|residual| / |engine work|`.
    pub residual_rel: f64,
}

/// What a term of the audit is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AuditRole {
    /// Work put in: the engine's, and the trace's shortfall.
    Source,
    /// A change of stored energy.
    Stored,
    /// Work dissipated or taken out.
    Loss,
    /// The fuel level above the engine work (0 without a fuel model).
    Fuel,
    /// What is not accounted for, J.
    Residual,
    /// A ratio, not an energy.
    Ratio,
}

/// One row of the energy audit: its `summary.json` key, a label, its role and how to read it.
#[derive(Debug, Clone, Copy)]
pub struct AuditTerm {
    /// The key in `summary.json`'s `energy` (and `energy.KEY` among a sweep's figures).
    pub key: &'static str,
    /// What it is, for tables.
    pub label: &'static str,
    /// Source, stored, loss, fuel, residual or ratio.
    pub role: AuditRole,
    /// Its value.
    pub get: fn(&EnergyAudit) -> f64,
}

/// The rows of the energy audit in `summary.json` order: what the summary's figures and the
/// report's audit table are made from.
pub const AUDIT_TERMS: &[AuditTerm] = &[
    AuditTerm {
        key: "engine_work_j",
        label: "engine work",
        role: AuditRole::Source,
        get: |e| e.engine_work_j,
    },
    AuditTerm {
        key: "kinetic_j",
        label: "kinetic energy change",
        role: AuditRole::Stored,
        get: |e| e.kinetic_j,
    },
    AuditTerm {
        key: "spring_j",
        label: "driveline spring energy change",
        role: AuditRole::Stored,
        get: |e| e.spring_j,
    },
    AuditTerm {
        key: "converter_loss_j",
        label: "torque-converter loss",
        role: AuditRole::Loss,
        get: |e| e.converter_loss_j,
    },
    AuditTerm {
        key: "driveline_damping_j",
        label: "driveline damping",
        role: AuditRole::Loss,
        get: |e| e.driveline_damping_j,
    },
    AuditTerm {
        key: "road_load_j",
        label: "road load (aero, rolling, grade)",
        role: AuditRole::Loss,
        get: |e| e.road_load_j,
    },
    AuditTerm {
        key: "brake_j",
        label: "brakes",
        role: AuditRole::Loss,
        get: |e| e.brake_j,
    },
    AuditTerm {
        key: "shift_j",
        label: "ratio-change step",
        role: AuditRole::Loss,
        get: |e| e.shift_j,
    },
    AuditTerm {
        key: "limiter_j",
        label: "engine-speed limiter",
        role: AuditRole::Loss,
        get: |e| e.limiter_j,
    },
    AuditTerm {
        key: "clutch_j",
        label: "lock-up clutch",
        role: AuditRole::Loss,
        get: |e| e.clutch_j,
    },
    AuditTerm {
        key: "shift_clutch_j",
        label: "shift clutches",
        role: AuditRole::Loss,
        get: |e| e.shift_clutch_j,
    },
    AuditTerm {
        key: "accessory_j",
        label: "accessories",
        role: AuditRole::Loss,
        get: |e| e.accessory_j,
    },
    AuditTerm {
        key: "transmission_j",
        label: "transmission pump, spin and mesh",
        role: AuditRole::Loss,
        get: |e| e.transmission_j,
    },
    AuditTerm {
        key: "tyre_slip_j",
        label: "tyre slip",
        role: AuditRole::Loss,
        get: |e| e.tyre_slip_j,
    },
    AuditTerm {
        key: "trace_shortfall_j",
        label: "trace shortfall (demanded beyond full throttle)",
        role: AuditRole::Source,
        get: |e| e.trace_shortfall_j,
    },
    AuditTerm {
        key: "fuel_energy_j",
        label: "fuel energy (lower heating value)",
        role: AuditRole::Fuel,
        get: |e| e.fuel_energy_j,
    },
    AuditTerm {
        key: "engine_loss_j",
        label: "engine heat",
        role: AuditRole::Fuel,
        get: |e| e.engine_loss_j,
    },
    AuditTerm {
        key: "residual_j",
        label: "residual (not accounted for)",
        role: AuditRole::Residual,
        get: |e| e.residual_j,
    },
    AuditTerm {
        key: "residual_rel",
        label: "relative residual |residual| / engine work",
        role: AuditRole::Ratio,
        get: |e| e.residual_rel,
    },
];

/// Limiter work above which a run is flagged, J ([`EnergyAudit::limiter_warning`]).
pub const LIMITER_WARN_J: f64 = 1000.0;
/// Limiter work above which a run is flagged, as a share of the engine work.
pub const LIMITER_WARN_SHARE: f64 = 0.01;
/// Relative residual above which a run is flagged ([`EnergyAudit::residual_warning`]): the
/// presets' runs close to 1e-5 and better (sldemo's fixed-step UDDS 1.1e-3).
pub const RESIDUAL_WARN_REL: f64 = 0.01;

fn is_zero(v: &f64) -> bool {
    *v == 0.0
}

impl EnergyAudit {
    /// A warning when the engine-speed limits did work that the model's physics did not:
    /// `|W_lim| > max(LIMITER_WARN_J, LIMITER_WARN_SHARE |W_e|)` (more than 1 kJ and more than
    /// 1 % of the engine work). The clamps hold the engine speed inside its limits by adding or
    /// removing whatever torque it takes, so such a run's energy partly comes from (or goes
    /// into) no component of the car.
    pub fn limiter_warning(&self) -> Option<String> {
        let w = self.limiter_j;
        let limit = LIMITER_WARN_J.max(LIMITER_WARN_SHARE * self.engine_work_j.abs());
        (w.is_finite() && w.abs() > limit).then(|| {
            format!(
                "the engine-speed limiter {} {:.1} kJ (engine work {:.1} kJ): the engine speed was held at its limit by torque that no part of the car provides",
                if w < 0.0 { "supplied" } else { "absorbed" },
                w.abs() / 1e3,
                self.engine_work_j / 1e3
            )
        })
    }

    /// A warning when the audit does not close: `residual_rel > RESIDUAL_WARN_REL` (more than
    /// 1 % of the engine work is in no term), so the run's figures are not to be trusted.
    pub fn residual_warning(&self) -> Option<String> {
        let r = self.residual_rel;
        (!r.is_finite() || r > RESIDUAL_WARN_REL).then(|| {
            format!(
                "the energy audit does not close: {:.1} kJ, {:.1} % of the engine work, is in no term (at most {} % is expected), so this run's figures are not to be trusted",
                self.residual_j / 1e3,
                r * 100.0,
                RESIDUAL_WARN_REL * 100.0
            )
        })
    }

    /// Every warning of the audit: the limiter's and the residual's.
    pub fn warnings(&self) -> Vec<String> {
        self.limiter_warning()
            .into_iter()
            .chain(self.residual_warning())
            .collect()
    }

    /// Fills in the residual from the other terms.
    pub fn close(mut self) -> Self {
        let accounted = self.kinetic_j
            + self.spring_j
            + self.converter_loss_j
            + self.driveline_damping_j
            + self.road_load_j
            + self.brake_j
            + self.shift_j
            + self.limiter_j
            + self.clutch_j
            + self.shift_clutch_j
            + self.accessory_j
            + self.transmission_j
            + self.tyre_slip_j;
        if self.fuel_energy_j > 0.0 {
            self.engine_loss_j = self.fuel_energy_j - self.engine_work_j;
        }
        self.residual_j = self.engine_work_j + self.trace_shortfall_j - accounted;
        let scale = self.engine_work_j.abs().max(accounted.abs());
        self.residual_rel = if scale > 0.0 {
            self.residual_j.abs() / scale
        } else {
            0.0
        };
        self
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_audit_that_does_not_close_is_flagged() {
        let mut e = EnergyAudit {
            engine_work_j: 100e3,
            kinetic_j: 99.5e3,
            ..Default::default()
        }
        .close();
        assert!(e.residual_rel > 0.0 && e.warnings().is_empty(), "{e:?}");
        e.kinetic_j = 38e3;
        let e = e.close();
        let w = e.warnings();
        assert_eq!(w.len(), 1, "{w:?}");
        assert!(
            w[0].starts_with("the energy audit does not close: 62.0 kJ, 62.0 %"),
            "{w:?}"
        );
    }

    /// The table has every field of the audit, in `summary.json` order, and its stored and
    /// lost terms are those the residual closes over.
    #[test]
    fn audit_terms_are_the_fields_and_close_the_balance() {
        let mut e = EnergyAudit::default();
        let n = AUDIT_TERMS.len() as f64;
        // Distinct values in every field, read back through the table.
        let fields: [&mut f64; 16] = [
            &mut e.engine_work_j,
            &mut e.kinetic_j,
            &mut e.spring_j,
            &mut e.converter_loss_j,
            &mut e.driveline_damping_j,
            &mut e.road_load_j,
            &mut e.brake_j,
            &mut e.shift_j,
            &mut e.limiter_j,
            &mut e.clutch_j,
            &mut e.shift_clutch_j,
            &mut e.accessory_j,
            &mut e.transmission_j,
            &mut e.tyre_slip_j,
            &mut e.trace_shortfall_j,
            &mut e.fuel_energy_j,
        ];
        for (i, f) in fields.into_iter().enumerate() {
            *f = 1000.0 * n + i as f64;
        }
        let e = e.close();
        let json = serde_json::to_value(e).unwrap();
        let keys: Vec<&str> = json
            .as_object()
            .unwrap()
            .keys()
            .map(String::as_str)
            .collect();
        let mut table: Vec<&str> = AUDIT_TERMS.iter().map(|t| t.key).collect();
        let mut sorted = keys.clone();
        sorted.sort_unstable();
        table.sort_unstable();
        assert_eq!(sorted, table, "every field is a row");
        for t in AUDIT_TERMS {
            assert_eq!(json[t.key].as_f64(), Some((t.get)(&e)), "{}", t.key);
        }
        let sum = |roles: &[AuditRole]| -> f64 {
            AUDIT_TERMS
                .iter()
                .filter(|t| roles.contains(&t.role))
                .map(|t| (t.get)(&e))
                .sum()
        };
        let put_in = sum(&[AuditRole::Source]);
        let accounted = sum(&[AuditRole::Stored, AuditRole::Loss]);
        assert!((put_in - accounted - e.residual_j).abs() < 1e-6);
    }
}
