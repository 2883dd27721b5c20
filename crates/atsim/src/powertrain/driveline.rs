//! Driveline between the gearbox output and the wheels.
//!
//! ```text
//! Compliant:  T_x = k_d phi + c_d (w_g - w_v),   dphi/dt = w_g - w_v       (the paper's model)
//!             spring energy 0.5 k_d phi^2, damping loss c_d (w_g - w_v)^2
//! Rigid:      w_g = w_v, phi = 0; J_g and J_v form one inertia and
//!             T_x = T_t i_S - J_g dw_v/dt                                    (the benchmark)
//! ```
//!
//! `k_d` is the stiffness (N m/rad, at most 1e7) and `c_d` the damping (N m s/rad, at most 1e5),
//! both at the wheel side. The
//! paper's Table 1 prints them as `C_d` and `K_d` with the letters swapped; the units decide.

use serde::{Deserialize, Serialize};

use crate::error::{positive, within, ParamError};

/// The largest driveline stiffness, N m/rad.
pub const MAX_STIFFNESS_NM_PER_RAD: f64 = 1e7;
/// The largest driveline damping, N m s/rad (1e6 already takes 0.35 s per simulated second).
pub const MAX_DAMPING_NMS_PER_RAD: f64 = 1e5;

/// Driveline model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields, tag = "kind")]
pub enum Driveline {
    /// No twist: gearbox output and wheels turn together.
    Rigid,
    /// A torsional spring-damper.
    Compliant {
        /// `k_d`, N m / rad.
        stiffness_nm_per_rad: f64,
        /// `c_d`, N m s / rad.
        damping_nms_per_rad: f64,
    },
}

impl Driveline {
    /// Checks every rule.
    pub fn validate(&self) -> Result<(), ParamError> {
        if let Driveline::Compliant {
            stiffness_nm_per_rad,
            damping_nms_per_rad,
        } = self
        {
            positive("stiffness_nm_per_rad", *stiffness_nm_per_rad)?;
            within(
                "stiffness_nm_per_rad",
                *stiffness_nm_per_rad,
                0.0,
                MAX_STIFFNESS_NM_PER_RAD,
                "a car's half-shafts and tyres give 1e4..1e5 N m/rad; stiffer is kind = \"rigid\"",
            )?;
            within(
                "damping_nms_per_rad",
                *damping_nms_per_rad,
                0.0,
                MAX_DAMPING_NMS_PER_RAD,
                "above it the driveline is rigid in effect, and its steps a hang; use kind = \"rigid\"",
            )?;
        }
        Ok(())
    }
}
