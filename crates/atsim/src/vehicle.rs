//! Vehicle body, wheels and road loads.
//!
//! ```text
//! J_v = J_5 + m_v r_w^2                                  wheel-side inertia of wheels and body
//! J_v dw_v/dt = T_x - T_br - (F_a + F_r + F_g) r_w        (3)
//! F_a = 0.5 rho_a C_a A_f v |v|                          aerodynamic drag (8)
//! F_r = m_v g f cos(beta)                                rolling resistance (9), opposes motion
//! F_g = m_v g sin(beta),  beta = atan(grade_pct / 100)   grade (10)
//! v = w_v r_w
//! ```
//!
//! A coast-down form `F = f0 + f1 v + f2 v|v|` replaces (8)-(9) when the road load is given that
//! way (the benchmark's `40 + 0.02 mph^2` lbf ft is one); `f0` then plays the part of `F_r`.
//!
//! Rolling resistance and brake are friction: they oppose motion and cannot push a stopped car
//! backwards. How the model treats standstill is a [`Standstill`] rule:
//!
//! - [`Standstill::StickSlip`] (physical presets): let `T_d` be the drive torque without friction,
//!   `R = F_r r_w + T_br` the friction capacity. Moving faster than `band_mps`, the friction torque
//!   is `R sgn(w_v)`. Inside the band, the friction torque that would bring the wheel to rest with
//!   time constant `tau`, `T_req = T_d + J w_v / tau`, is applied if `|T_req| <= R` (stick), else
//!   `R sgn(T_req)` (slip). A car at rest with `|T_d| <= R` has exactly zero acceleration: a braked
//!   car at rest stays at rest; grade can still roll it back when it exceeds the friction.
//! - [`Standstill::BenchmarkSign`]: friction `sgn(v) R` with `sgn(0) = 0`, as in the benchmark
//!   (the car creeps at zero throttle, speed chatters around zero under braking).

use serde::{Deserialize, Serialize};

use crate::error::{non_negative, positive, ParamError};
use crate::units::STANDARD_GRAVITY;

/// Road-load model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields, tag = "kind")]
pub enum RoadLoad {
    /// Drag area, air density and rolling coefficient.
    Physical {
        /// `C_a A_f`, m^2.
        drag_area_m2: f64,
        /// `rho_a`, kg/m^3.
        air_density_kg_per_m3: f64,
        /// `f`, dimensionless.
        rolling_coefficient: f64,
    },
    /// Coast-down coefficients `F = f0 + f1 v + f2 v|v|`.
    Coastdown {
        /// Constant part, N (acts as friction, like rolling resistance).
        f0_n: f64,
        /// Linear part, N / (m/s).
        f1_n_per_mps: f64,
        /// Quadratic part, N / (m/s)^2.
        f2_n_per_mps2: f64,
    },
}

/// How friction (rolling resistance and brake) behaves at standstill.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields, tag = "kind")]
pub enum Standstill {
    /// Stick-slip friction (see the module docs).
    StickSlip {
        /// Speed band in which the car may stick, m/s.
        band_mps: f64,
        /// Time constant with which sticking brings the residual speed to zero, s.
        time_constant_s: f64,
    },
    /// `sgn(v) * friction` with `sgn(0) = 0` (the benchmark).
    BenchmarkSign,
}

/// The masses a vehicle file may give, kg: beyond them no result is a car's.
pub const MASS_RANGE_KG: (f64, f64) = (100.0, 50_000.0);

/// Vehicle body parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VehicleParams {
    /// `m_v`, the translating mass, kg.
    pub mass_kg: f64,
    /// `r_w`, m.
    pub wheel_radius_m: f64,
    /// `J_5`: rotating wheels and half shafts, kg m^2.
    pub wheel_inertia_kgm2: f64,
    /// Road load.
    pub road_load: RoadLoad,
    /// Friction at standstill.
    pub standstill: Standstill,
    /// Gravity, m/s^2.
    #[serde(default = "default_gravity")]
    pub gravity_mps2: f64,
}

fn default_gravity() -> f64 {
    STANDARD_GRAVITY
}

impl VehicleParams {
    /// Checks every rule.
    pub fn validate(&self) -> Result<(), ParamError> {
        positive("mass_kg", self.mass_kg)?;
        crate::error::within(
            "mass_kg",
            self.mass_kg,
            MASS_RANGE_KG.0,
            MASS_RANGE_KG.1,
            "a road vehicle's mass, kg: compact car 1250, loaded truck 40000",
        )?;
        positive("wheel_radius_m", self.wheel_radius_m)?;
        crate::error::within(
            "wheel_radius_m",
            self.wheel_radius_m,
            0.05,
            2.0,
            "a road wheel's radius, m",
        )?;
        non_negative("wheel_inertia_kgm2", self.wheel_inertia_kgm2)?;
        crate::error::within(
            "wheel_inertia_kgm2",
            self.wheel_inertia_kgm2,
            0.0,
            500.0,
            "wheels and half shafts, kg m^2: a car's 1..5",
        )?;
        positive("gravity_mps2", self.gravity_mps2)?;
        crate::error::within(
            "gravity_mps2",
            self.gravity_mps2,
            1.0,
            30.0,
            "m/s^2: Earth 9.81, the Moon 1.62, Jupiter 24.8",
        )?;
        match &self.road_load {
            RoadLoad::Physical {
                drag_area_m2,
                air_density_kg_per_m3,
                rolling_coefficient,
            } => {
                non_negative("road_load.drag_area_m2", *drag_area_m2)?;
                non_negative("road_load.air_density_kg_per_m3", *air_density_kg_per_m3)?;
                non_negative("road_load.rolling_coefficient", *rolling_coefficient)?;
                for (field, v, hi, what) in [
                    (
                        "road_load.drag_area_m2",
                        *drag_area_m2,
                        20.0,
                        "C_d A in m^2: a car's 0.5..1, a truck's up to 10",
                    ),
                    (
                        "road_load.air_density_kg_per_m3",
                        *air_density_kg_per_m3,
                        5.0,
                        "kg/m^3: 1.2 at sea level",
                    ),
                    (
                        "road_load.rolling_coefficient",
                        *rolling_coefficient,
                        0.5,
                        "a tyre's on a road 0.007..0.015, on sand 0.3",
                    ),
                ] {
                    crate::error::within(field, v, 0.0, hi, what)?;
                }
            }
            RoadLoad::Coastdown {
                f0_n,
                f1_n_per_mps,
                f2_n_per_mps2,
            } => {
                check_coastdown(*f0_n, *f1_n_per_mps, *f2_n_per_mps2)
                    .map_err(|e| e.within("road_load"))?;
            }
        }
        if let Standstill::StickSlip {
            band_mps,
            time_constant_s,
        } = &self.standstill
        {
            positive("standstill.band_mps", *band_mps)?;
            positive("standstill.time_constant_s", *time_constant_s)?;
        }
        Ok(())
    }

    /// `J_v = J_5 + m r^2`.
    pub fn inertia(&self) -> f64 {
        self.wheel_inertia_kgm2 + self.mass_kg * self.wheel_radius_m * self.wheel_radius_m
    }
}

/// Checks coast-down coefficients: `f0 >= 0`, `f2 >= 0`, `f1` of either sign (coast-down fits
/// have negative ones) as long as `f0 + f1 v + f2 v^2 > 0` for `0 < v <= 200 km/h`.
pub fn check_coastdown(f0: f64, f1: f64, f2: f64) -> Result<(), ParamError> {
    non_negative("f0_n", f0)?;
    crate::error::finite("f1_n_per_mps", f1)?;
    non_negative("f2_n_per_mps2", f2)?;
    // Generous bounds around EPA's coefficients (a car's f0 ~ 150 N, f2 ~ 0.4 N/(m/s)^2, a
    // heavy pickup's twice that): beyond them the road load stops any car.
    crate::error::within("f0_n", f0, 0.0, 1e4, "N: a car's 100..300")?;
    crate::error::within("f1_n_per_mps", f1, -1e3, 1e3, "N/(m/s): a car's -5..10")?;
    crate::error::within(
        "f2_n_per_mps2",
        f2,
        0.0,
        10.0,
        "N/(m/s)^2: a car's 0.3..0.6",
    )?;
    let v_max = 200.0 / 3.6;
    let f = |v: f64| f0 + f1 * v + f2 * v * v;
    // The minimum over (0, v_max]: at the vertex if it lies inside, else at an end.
    let mut candidates = vec![v_max, 1e-9];
    if f2 > 0.0 {
        let v = -f1 / (2.0 * f2);
        if v > 0.0 && v < v_max {
            candidates.push(v);
        }
    }
    for v in candidates {
        if f(v) <= 0.0 && !(f0 == 0.0 && f1 == 0.0 && f2 == 0.0) {
            // Just above rest (f0 = 0 with f1 <= 0) the load is a few nN: say where, not
            // '-0.000 N at 0.0 km/h'.
            let at = if v < 1e-3 {
                "negative just above 0 km/h (f0 = 0)".to_string()
            } else {
                format!("= {:.3} N at {:.1} km/h", f(v), v * 3.6)
            };
            return Err(ParamError::new(
                "f1_n_per_mps",
                f1,
                format!(
                    "makes the road load f0 + f1 v + f2 v^2 {at}; it must be positive over 0..200 km/h"
                ),
            ));
        }
    }
    Ok(())
}

/// Road forces at one instant, N.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct RoadForces {
    /// Speed-dependent drag, signed with the motion.
    pub drag_n: f64,
    /// Grade force, + resisting forward motion uphill.
    pub grade_n: f64,
    /// Rolling resistance magnitude (acts as friction).
    pub rolling_n: f64,
}

/// The vehicle ready for the inner loop.
#[derive(Debug, Clone)]
pub struct Vehicle {
    /// Its parameters.
    pub params: VehicleParams,
    /// `J_v`.
    pub inertia: f64,
    drag_half_rho_cda: f64,
}

impl Vehicle {
    /// Validates and builds.
    pub fn new(params: VehicleParams) -> Result<Self, ParamError> {
        params.validate()?;
        let drag = match &params.road_load {
            RoadLoad::Physical {
                drag_area_m2,
                air_density_kg_per_m3,
                ..
            } => 0.5 * air_density_kg_per_m3 * drag_area_m2,
            RoadLoad::Coastdown { f2_n_per_mps2, .. } => *f2_n_per_mps2,
        };
        Ok(Vehicle {
            inertia: params.inertia(),
            drag_half_rho_cda: drag,
            params,
        })
    }

    /// Road forces at speed `v` (m/s) on `grade_pct`.
    #[inline]
    pub fn road_forces(&self, v: f64, grade_pct: f64) -> RoadForces {
        let p = &self.params;
        let (sin_b, cos_b) = if grade_pct == 0.0 {
            (0.0, 1.0)
        } else {
            let b = (grade_pct / 100.0).atan();
            (b.sin(), b.cos())
        };
        let grade_n = p.mass_kg * p.gravity_mps2 * sin_b;
        match &p.road_load {
            RoadLoad::Physical {
                rolling_coefficient,
                ..
            } => RoadForces {
                drag_n: self.drag_half_rho_cda * v * v.abs(),
                grade_n,
                rolling_n: p.mass_kg * p.gravity_mps2 * rolling_coefficient * cos_b,
            },
            RoadLoad::Coastdown {
                f0_n, f1_n_per_mps, ..
            } => RoadForces {
                drag_n: f1_n_per_mps * v + self.drag_half_rho_cda * v * v.abs(),
                grade_n,
                rolling_n: *f0_n,
            },
        }
    }

    /// The stick-slip friction's band (the rim speed within which the wheels stick), m/s;
    /// `None` under the benchmark's sign rule, which has no static friction.
    pub fn stick_band_mps(&self) -> Option<f64> {
        match &self.params.standstill {
            Standstill::StickSlip { band_mps, .. } => Some(*band_mps),
            Standstill::BenchmarkSign => None,
        }
    }

    /// Friction torque at the wheels (rolling plus brake), signed so that it opposes motion.
    ///
    /// `w` wheel speed rad/s, `drive` the wheel-side torque without friction, `capacity` the
    /// friction capacity `R >= 0`, `inertia` the inertia the wheel equation divides by.
    #[inline]
    pub fn friction_torque(&self, w: f64, drive: f64, capacity: f64, inertia: f64) -> f64 {
        match &self.params.standstill {
            Standstill::BenchmarkSign => {
                let s = if w > 0.0 {
                    1.0
                } else if w < 0.0 {
                    -1.0
                } else {
                    0.0
                };
                s * capacity
            }
            Standstill::StickSlip {
                band_mps,
                time_constant_s,
            } => {
                let v = w * self.params.wheel_radius_m;
                if v.abs() > *band_mps {
                    capacity * w.signum()
                } else {
                    let req = drive + inertia * w / time_constant_s;
                    req.clamp(-capacity, capacity)
                }
            }
        }
    }
}
