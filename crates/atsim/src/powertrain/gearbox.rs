//! Planetary gearbox and final drive, lumped at the wheel side.
//!
//! ```text
//! i_S(g) = i_g(g) * i_0                         overall ratio in gear g
//! w_t    = w_g * i_S                            turbine speed from the gearbox-output speed w_g
//!                                               (w_g is measured on the wheel side of the final drive)
//! J_g(g) = J_2 (i_g i_0)^2 + J_3 i_0^2 + J_4     reflected inertia (paper, Sec. 2)
//! J_g dw_g/dt = T_t i_S - T_x                   (2, 4)
//! ```
//!
//! Any number of forward gears. The reflected inertia is either one lumped value (the paper's
//! Table 1 gives 19.086 kg m^2), one value per gear, or built from the parts `J_2`, `J_3`, `J_4`,
//! in which case it depends on the gear. A shift changes the ratio instantly; `w_g` is continuous
//! across it (the turbine speed jumps), and when `J_g` changes with the gear the kinetic-energy
//! step is booked in the energy audit: `shift_j = 0.5 (J_g,old - J_g,new) w_g^2`, the energy the shift
//! takes away.

use serde::{Deserialize, Serialize};

use crate::error::{non_negative, positive, ParamError};

/// How the reflected inertia `J_g` is given.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields, tag = "kind")]
pub enum GearboxInertia {
    /// One value for every gear, at the wheel side.
    Lumped {
        /// `J_g`, kg m^2.
        reflected_inertia_kgm2: f64,
    },
    /// One value per gear, at the wheel side.
    PerGear {
        /// `J_g(g)`, kg m^2, one per forward gear.
        reflected_inertia_kgm2: Vec<f64>,
    },
    /// From the parts: `J_g = J_2 (i_g i_0)^2 + J_3 i_0^2 + J_4`.
    Parts {
        /// `J_2`: turbine, shaft and gearbox input, kg m^2.
        input_side_kgm2: f64,
        /// `J_3`: gearbox output shaft, kg m^2.
        output_shaft_kgm2: f64,
        /// `J_4`: final drive and differential, kg m^2.
        final_drive_kgm2: f64,
    },
}

/// Gearbox and final-drive parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GearboxParams {
    /// Forward gear ratios `i_g`, first gear first.
    pub ratios: Vec<f64>,
    /// Final-drive ratio `i_0`.
    pub final_drive_ratio: f64,
    /// Reflected inertia downstream of the converter.
    pub inertia: GearboxInertia,
}

/// The smallest gear or final-drive ratio a vehicle file may give (a car's overdrives reach
/// about 0.5, its final drives 2..6).
pub const MIN_RATIO: f64 = 0.1;
/// The largest gear or final-drive ratio (a truck's crawler gear is about 15).
pub const MAX_RATIO: f64 = 20.0;

/// The ratios' order (`ratios[i] < ratios[i - 1]`), the rule of every gearbox (a vehicle file's
/// and a spec's): an upshift lowers the ratio, and the shift map, the overspeed protection and
/// the kickdown all take gear n + 1 to be taller than gear n.
pub fn falling_ratios(ratios: &[f64]) -> Result<(), ParamError> {
    for i in 1..ratios.len() {
        if ratios[i] >= ratios[i - 1] {
            return Err(ParamError::new(
                format!("ratios[{i}]"),
                ratios[i],
                format!(
                    "ratios must fall from gear to gear (gear {} has {})",
                    i,
                    ratios[i - 1]
                ),
            ));
        }
    }
    Ok(())
}

impl GearboxParams {
    /// Checks every rule.
    pub fn validate(&self) -> Result<(), ParamError> {
        if self.ratios.is_empty() {
            return Err(ParamError::new(
                "ratios",
                "[]",
                "needs at least one forward gear",
            ));
        }
        for (i, &r) in self.ratios.iter().enumerate() {
            positive(&format!("ratios[{i}]"), r)?;
            crate::error::within(
                &format!("ratios[{i}]"),
                r,
                MIN_RATIO,
                MAX_RATIO,
                "a car gearbox's ratio",
            )?;
        }
        falling_ratios(&self.ratios)?;
        positive("final_drive_ratio", self.final_drive_ratio)?;
        crate::error::within(
            "final_drive_ratio",
            self.final_drive_ratio,
            MIN_RATIO,
            MAX_RATIO,
            "a car's final drive",
        )?;
        match &self.inertia {
            GearboxInertia::Lumped {
                reflected_inertia_kgm2,
            } => non_negative("inertia.reflected_inertia_kgm2", *reflected_inertia_kgm2)?,
            GearboxInertia::PerGear {
                reflected_inertia_kgm2,
            } => {
                if reflected_inertia_kgm2.len() != self.ratios.len() {
                    return Err(ParamError::new(
                        "inertia.reflected_inertia_kgm2",
                        format!("{} values", reflected_inertia_kgm2.len()),
                        format!("needs one value per gear ({})", self.ratios.len()),
                    ));
                }
                for (i, &j) in reflected_inertia_kgm2.iter().enumerate() {
                    non_negative(&format!("inertia.reflected_inertia_kgm2[{i}]"), j)?;
                }
            }
            GearboxInertia::Parts {
                input_side_kgm2,
                output_shaft_kgm2,
                final_drive_kgm2,
            } => {
                non_negative("inertia.input_side_kgm2", *input_side_kgm2)?;
                non_negative("inertia.output_shaft_kgm2", *output_shaft_kgm2)?;
                non_negative("inertia.final_drive_kgm2", *final_drive_kgm2)?;
            }
        }
        Ok(())
    }

    /// Number of forward gears.
    pub fn gear_count(&self) -> usize {
        self.ratios.len()
    }

    /// Overall ratio `i_S = i_g i_0` in gear `g` (1-based).
    pub fn overall_ratio(&self, g: usize) -> f64 {
        self.ratios[g - 1] * self.final_drive_ratio
    }

    /// Reflected inertia `J_g` in gear `g` (1-based), kg m^2.
    pub fn reflected_inertia(&self, g: usize) -> f64 {
        match &self.inertia {
            GearboxInertia::Lumped {
                reflected_inertia_kgm2,
            } => *reflected_inertia_kgm2,
            GearboxInertia::PerGear {
                reflected_inertia_kgm2,
            } => reflected_inertia_kgm2[g - 1],
            GearboxInertia::Parts {
                input_side_kgm2,
                output_shaft_kgm2,
                final_drive_kgm2,
            } => {
                let i0 = self.final_drive_ratio;
                let is = self.overall_ratio(g);
                input_side_kgm2 * is * is + output_shaft_kgm2 * i0 * i0 + final_drive_kgm2
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parts_inertia_depends_on_gear() {
        let g = GearboxParams {
            ratios: vec![3.0, 1.0],
            final_drive_ratio: 3.0,
            inertia: GearboxInertia::Parts {
                input_side_kgm2: 0.1,
                output_shaft_kgm2: 0.2,
                final_drive_kgm2: 0.3,
            },
        };
        g.validate().unwrap();
        assert!((g.reflected_inertia(1) - (0.1 * 81.0 + 0.2 * 9.0 + 0.3)).abs() < 1e-12);
        assert!((g.reflected_inertia(2) - (0.1 * 9.0 + 0.2 * 9.0 + 0.3)).abs() < 1e-12);
    }

    #[test]
    fn refuses_bad_gearboxes() {
        let mut g = GearboxParams {
            ratios: vec![],
            final_drive_ratio: 3.0,
            inertia: GearboxInertia::Lumped {
                reflected_inertia_kgm2: 1.0,
            },
        };
        assert_eq!(g.validate().unwrap_err().field, "ratios");
        g.ratios = vec![2.0, -1.0];
        assert_eq!(g.validate().unwrap_err().field, "ratios[1]");
        // A gear no taller than the one before ran, the limiter holding the engine.
        for r in [vec![1.0, 1.62, 3.06, 0.7], vec![3.0, 2.0, 2.0, 1.0]] {
            g.ratios = r;
            let e = g.validate().unwrap_err();
            assert!(e.rule.starts_with("ratios must fall"), "{e:?}");
        }
        g.ratios = vec![1.0, 1.62, 3.06, 0.7];
        assert_eq!(g.validate().unwrap_err().field, "ratios[1]");
        g.ratios = vec![2.0, 1.0];
        g.inertia = GearboxInertia::PerGear {
            reflected_inertia_kgm2: vec![1.0],
        };
        assert_eq!(
            g.validate().unwrap_err().field,
            "inertia.reflected_inertia_kgm2"
        );
    }
}
