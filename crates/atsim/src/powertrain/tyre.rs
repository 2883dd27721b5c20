//! Longitudinal tyre of the driven axle: slip, friction coefficient and load transfer.
//!
//! ```text
//! sigma dkappa/dt = (w_w r_w - v) - max(|v|, v_min) kappa   slip ratio with relaxation length sigma
//!                                    (steady state (w_w r_w - v) / max(|v|, v_min); v_min regularises standstill)
//! mu(kappa) = D sin(C atan(B k - E (B k - atan(B k)))),  k = clamp(kappa, -1, 1)
//!                                                           simplified Pacejka "magic formula"
//! F_z = psi m g cos(beta) - s (m a + m g sin(beta)) h_cg / L   normal load on the driven axle
//!       s = +1 front-wheel drive (load moves off it), -1 rear-wheel drive
//! F_x = mu(kappa) F_z                                       traction force on the body
//! J_5 dw_w/dt = T_x - T_f - F_x r_w                         wheels (T_f rolling resistance + brake)
//! m   dv/dt   = F_x - F_a - F_g                             body
//! tyre slip loss  W_ty = int F_x (w_w r_w - v) dt
//! ```
//!
//! The relaxation length (the distance the tread rolls before the force builds up) keeps the
//! wheel-body slip mode at about `sqrt((r_w^2/J_5 + 1/m) C_kappa / sigma)` rad/s
//! (`C_kappa = B C D F_z`) instead of the `(r_w^2/J_5 + 1/m) C_kappa / v` of an instantaneous slip,
//! which at low speed would be too stiff for the explicit integrator.
//!
//! The formula is fitted for `|kappa| <= 1`; a wheel spinning faster (a launch with
//! `v < v_min`) keeps the sliding friction `mu(+-1)` (about 0.9 of the peak on dry asphalt)
//! instead of the formula's further fall.
//!
//! The body's acceleration in the load transfer is that of its own equation,
//! `m a + m g sin(beta) = F_x - F_a`, so `F_x = mu F_z` is solved in closed form:
//! `F_x = mu (psi m g cos(beta) + s (h_cg/L) F_a) / (1 + s mu h_cg/L)` (uphill a front-driven car
//! loses grip). With full grip the launch on the level is limited to
//! `a_max = mu_peak psi g / (1 + s mu_peak h_cg / L)`.
//!
//! The defaults (`B = 10`, `C = 1.9`, `D = 1.0`, `E = 0.97`, dry asphalt, peak near
//! `kappa = 0.1`) are Pacejka's textbook values; `h_cg / L` of the presets is ours (a typical
//! hatchback, `h_cg = 0.55 m`, `L = 2.6 m`), not measured.

use serde::{Deserialize, Serialize};

use crate::error::{positive, ParamError};

/// Which axle is driven.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DrivenAxle {
    /// Front-wheel drive: accelerating takes load off the driven axle.
    Front,
    /// Rear-wheel drive: accelerating puts load on it.
    Rear,
}

/// Tyre parameters (`[tyre]` in a vehicle file).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TyreParams {
    /// The driven axle.
    pub driven_axle: DrivenAxle,
    /// `psi`: share of the car's weight on the driven axle at rest, (0, 1].
    pub static_load_share: f64,
    /// `h_cg / L`: height of the centre of gravity over the wheelbase, >= 0.
    pub cg_height_over_wheelbase: f64,
    /// `D`: peak friction coefficient, (0, 2].
    pub peak_mu: f64,
    /// `B`: stiffness factor, > 0.
    #[serde(default = "default_b")]
    pub stiffness_factor: f64,
    /// `C`: shape factor, (1, 2) (a peak and a falling branch).
    #[serde(default = "default_c")]
    pub shape_factor: f64,
    /// `E`: curvature factor, <= 1.
    #[serde(default = "default_e")]
    pub curvature_factor: f64,
    /// `v_min`: speed below which the slip's denominator is held, m/s, > 0.
    #[serde(default = "default_v_min")]
    pub min_speed_mps: f64,
    /// `sigma`: longitudinal relaxation length, m, > 0.
    #[serde(default = "default_sigma")]
    pub relaxation_length_m: f64,
}

fn default_b() -> f64 {
    10.0
}
fn default_c() -> f64 {
    1.9
}
fn default_e() -> f64 {
    0.97
}
fn default_v_min() -> f64 {
    1.0
}
fn default_sigma() -> f64 {
    0.4
}

impl TyreParams {
    /// Dry asphalt on the given axle with the given static share and `h_cg / L`.
    pub fn dry(
        driven_axle: DrivenAxle,
        static_load_share: f64,
        cg_height_over_wheelbase: f64,
    ) -> Self {
        TyreParams {
            driven_axle,
            static_load_share,
            cg_height_over_wheelbase,
            peak_mu: 1.0,
            stiffness_factor: default_b(),
            shape_factor: default_c(),
            curvature_factor: default_e(),
            min_speed_mps: default_v_min(),
            relaxation_length_m: default_sigma(),
        }
    }

    /// Checks every rule.
    pub fn validate(&self) -> Result<(), ParamError> {
        let share = self.static_load_share;
        if !(share > 0.0 && share <= 1.0) {
            return Err(ParamError::new(
                "static_load_share",
                share,
                "must be in (0, 1]",
            ));
        }
        let h = self.cg_height_over_wheelbase;
        if !(h.is_finite() && (0.0..=1.0).contains(&h)) {
            return Err(ParamError::new(
                "cg_height_over_wheelbase",
                h,
                "must be in [0, 1]",
            ));
        }
        let d = self.peak_mu;
        if !(d > 0.0 && d <= 2.0) {
            return Err(ParamError::new("peak_mu", d, "must be in (0, 2]"));
        }
        positive("stiffness_factor", self.stiffness_factor)?;
        crate::error::within(
            "stiffness_factor",
            self.stiffness_factor,
            0.0,
            100.0,
            "Pacejka's B of a road tyre is 5..20",
        )?;
        let c = self.shape_factor;
        if !(c > 1.0 && c < 2.0) {
            return Err(ParamError::new("shape_factor", c, "must be in (1, 2)"));
        }
        let e = self.curvature_factor;
        if !(e.is_finite() && e <= 1.0) {
            return Err(ParamError::new(
                "curvature_factor",
                e,
                "must be finite and at most 1",
            ));
        }
        positive("min_speed_mps", self.min_speed_mps)?;
        crate::error::within(
            "min_speed_mps",
            self.min_speed_mps,
            0.0,
            10.0,
            "the slip ratio's low-speed floor, m/s",
        )?;
        positive("relaxation_length_m", self.relaxation_length_m)?;
        crate::error::within(
            "relaxation_length_m",
            self.relaxation_length_m,
            0.01,
            10.0,
            "a tyre's is 0.1..1 m; 1e-4 m already takes 17 000 steps a second",
        )?;
        Ok(())
    }

    /// `mu(kappa)`, odd in `kappa`, held at `mu(+-1)` beyond `|kappa| = 1`.
    #[inline]
    pub fn mu(&self, kappa: f64) -> f64 {
        let bk = self.stiffness_factor * kappa.clamp(-1.0, 1.0);
        let e = self.curvature_factor;
        self.peak_mu * (self.shape_factor * (bk - e * (bk - bk.atan())).atan()).sin()
    }

    /// Steady-state slip ratio at wheel rim speed `w_w r_w` and body speed `v`, m/s.
    #[inline]
    pub fn slip(&self, rim_mps: f64, v_mps: f64) -> f64 {
        (rim_mps - v_mps) / v_mps.abs().max(self.min_speed_mps)
    }

    /// `dkappa/dt` of the relaxation-length lag at slip `kappa`, 1/s.
    #[inline]
    pub fn slip_rate(&self, rim_mps: f64, v_mps: f64, kappa: f64) -> f64 {
        (rim_mps - v_mps - v_mps.abs().max(self.min_speed_mps) * kappa) / self.relaxation_length_m
    }

    /// `s h_cg / L` (the signed load-transfer factor).
    #[inline]
    pub fn transfer(&self) -> f64 {
        match self.driven_axle {
            DrivenAxle::Front => self.cg_height_over_wheelbase,
            DrivenAxle::Rear => -self.cg_height_over_wheelbase,
        }
    }

    /// Traction force `F_x` and normal load `F_z`, N, at slip `kappa` for a car whose weight
    /// presses on the road with `normal_n = m g cos(beta)` under the drag `drag_n = F_a` (see
    /// the module docs; the load is not allowed below zero).
    #[inline]
    pub fn force(&self, kappa: f64, normal_n: f64, drag_n: f64) -> (f64, f64) {
        self.force_at_mu(self.mu(kappa), normal_n, drag_n)
    }

    /// [`TyreParams::force`] at the friction coefficient `mu = mu(kappa)`.
    #[inline]
    pub fn force_at_mu(&self, mu: f64, normal_n: f64, drag_n: f64) -> (f64, f64) {
        let s = self.transfer();
        let static_n = self.static_load_share * normal_n;
        let f_x = mu * (static_n + s * drag_n) / (1.0 + s * mu);
        // F_z = psi m g cos(beta) - s (F_x - F_a)  (m a + m g sin(beta) = F_x - F_a).
        let f_z = static_n - s * (f_x - drag_n);
        if f_z > 0.0 {
            (f_x, f_z)
        } else {
            (0.0, 0.0)
        }
    }

    /// Slip of the friction peak and the peak `mu` (found on a fine grid).
    pub fn peak(&self) -> (f64, f64) {
        let mut best = (0.0, 0.0);
        for i in 1..=4000 {
            let k = i as f64 * 0.00025;
            let mu = self.mu(k);
            if mu > best.1 {
                best = (k, mu);
            }
        }
        best
    }

    /// The slip on the rising branch at which the friction coefficient is `mu` (odd in `mu`;
    /// `|mu|` at or beyond the formula's peak `D` gives the peak's slip). Inverts
    /// `mu = D sin(C atan(g(B k)))`, `g(u) = (1 - E) u + E atan(u)`: `g = tan(asin(mu / D) / C)`,
    /// then Newton on `g(u)` (monotone: `g' = 1 - E + E / (1 + u^2) > 0` for `E <= 1`).
    #[inline]
    pub fn slip_for_mu(&self, mu: f64) -> f64 {
        let d = self.peak_mu;
        let x = (mu.abs() / d).min(1.0);
        let target = (x.asin() / self.shape_factor).tan();
        let e = self.curvature_factor;
        let mut u = target;
        for _ in 0..30 {
            let g = (1.0 - e) * u + e * u.atan() - target;
            let dg = 1.0 - e + e / (1.0 + u * u);
            let du = g / dg;
            u -= du;
            if du.abs() <= 1e-13 * (1.0 + u.abs()) {
                break;
            }
        }
        (u / self.stiffness_factor).min(1.0).copysign(mu)
    }

    /// The friction coefficient the tyre must use to carry `f_x` N under the load transfer of
    /// [`TyreParams::force`]: `mu = F_x / (psi m g cos(beta) + s F_a - s F_x)` (from
    /// `F_x = mu F_z`); infinite when the axle is unloaded.
    #[inline]
    pub fn mu_for_force(&self, f_x: f64, normal_n: f64, drag_n: f64) -> f64 {
        let s = self.transfer();
        let load = self.static_load_share * normal_n + s * (drag_n - f_x);
        if load > 0.0 {
            f_x / load
        } else {
            f64::INFINITY.copysign(f_x)
        }
    }

    /// The grip-limited launch acceleration on the level, m/s^2 (no drag, full grip).
    pub fn launch_limit_mps2(&self, gravity_mps2: f64) -> f64 {
        let (_, mu) = self.peak();
        mu * self.static_load_share * gravity_mps2 / (1.0 + self.transfer() * mu)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dry() -> TyreParams {
        TyreParams::dry(DrivenAxle::Front, 0.6, 0.2)
    }

    #[test]
    fn magic_formula_peaks_near_ten_percent_slip() {
        let t = dry();
        let (k, mu) = t.peak();
        assert!((0.05..0.2).contains(&k), "peak slip {k}");
        assert!((mu - 1.0).abs() < 1e-3, "peak mu {mu}");
        assert_eq!(t.mu(0.0), 0.0);
        assert!((t.mu(-0.3) + t.mu(0.3)).abs() < 1e-12);
        assert!(t.mu(1.0) < mu, "no falling branch");
        assert!(
            (0.85..0.95).contains(&t.mu(1.0)),
            "sliding mu {}",
            t.mu(1.0)
        );
        assert_eq!(t.mu(5.0), t.mu(1.0));
    }

    #[test]
    fn load_transfer_closes_the_body_equation() {
        let t = dry();
        let (w, drag) = (12000.0, 300.0);
        let (f_x, f_z) = t.force(0.1, w, drag);
        let a_times_m = f_x - drag;
        assert!((f_z - (0.6 * w - 0.2 * a_times_m)).abs() < 1e-9);
        assert!((f_x - t.mu(0.1) * f_z).abs() < 1e-9);
        let rear = TyreParams::dry(DrivenAxle::Rear, 0.6, 0.2);
        assert!(rear.force(0.1, w, drag).1 > f_z);
    }

    #[test]
    fn slip_for_force_inverts_the_force() {
        let (w, drag) = (12000.0, 300.0);
        for t in [dry(), TyreParams::dry(DrivenAxle::Rear, 0.5, 0.3)] {
            let (k_peak, _) = t.peak();
            for i in -20..=20 {
                let k = k_peak * i as f64 / 21.0;
                let (f_x, _) = t.force(k, w, drag);
                let back = t.slip_for_mu(t.mu_for_force(f_x, w, drag));
                assert!((back - k).abs() < 1e-10, "{k} -> {f_x} N -> {back}");
            }
            // At and beyond the peak: the peak's slip.
            assert!((t.slip_for_mu(t.peak_mu) - k_peak).abs() < 1e-3);
            assert!((t.slip_for_mu(-2.0 * t.peak_mu) + k_peak).abs() < 1e-3);
        }
        let mut t = dry();
        t.curvature_factor = -0.5;
        let k = t.slip_for_mu(t.mu(0.05));
        assert!((k - 0.05).abs() < 1e-10, "{k}");
    }

    #[test]
    fn bad_parameters_are_refused_by_key() {
        let mut t = dry();
        t.static_load_share = 1.5;
        assert_eq!(t.validate().unwrap_err().field, "static_load_share");
        let mut t = dry();
        t.shape_factor = 2.5;
        assert_eq!(t.validate().unwrap_err().field, "shape_factor");
        let mut t = dry();
        t.min_speed_mps = 0.0;
        assert_eq!(t.validate().unwrap_err().field, "min_speed_mps");
        let mut t = dry();
        t.relaxation_length_m = -0.1;
        assert_eq!(t.validate().unwrap_err().field, "relaxation_length_m");
        assert!(dry().validate().is_ok());
        let t = dry();
        assert_eq!(t.slip_rate(11.0, 10.0, t.slip(11.0, 10.0)), 0.0);
    }
}
