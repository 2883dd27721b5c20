//! The quasi-static car: backward-facing, like FASTSim and VECTO, at the drive cycle's own
//! resolution. From the cycle's speed and acceleration it computes what the road needs, then the
//! gear (from the car's own shift map and hysteresis), the converter's steady state or the
//! lock-up clutch, the engine's speed and torque, and the fuel, with the same components, fuel
//! map, losses and cold start as the dynamic model ([`crate::simulation`]).
//!
//! # One step
//!
//! Step `k` is the interval `[t_k, t_k+1]` between two points of the cycle, driven in one gear
//! (`h_k = t_k+1 - t_k`):
//!
//! ```text
//! v   = (v_k + v_k+1) / 2,  a = (v_k+1 - v_k) / h_k      mean speed, forward difference
//! F_road = F_a(v) + F_g + F_r (F_r only while moving)    road load, Vehicle::road_forces
//! T_w = (J_v + J_out(g)) a / r_w + F_road r_w            wheel torque (J_v = J_5 + m r_w^2)
//! w_t = v i_S / r_w,  dw_t = a i_S / r_w                 turbine speed, acceleration (i_S = i_g i_0)
//! x   = T_w / i_S + J_in dw_t                            what the gear set needs at its input
//! T_t = (x + s S) / (1 - s (1 - eta))   (x + s S >= 0)   turbine torque with the spin loss S and the
//!     = (x + s S) / (1 + s (1 - eta))   (otherwise)      gear-mesh efficiency eta (LossParams),
//!                                                       s = clamp(w_t / w_0, -1, 1)
//! lock-up applied:  w_e = w_t,            T_b = T_t   (w_min <= w_t <= w_max; outside, the clutch
//!                                                    slips and the converter couples, so the
//!                                                    loss T_b w_e - T_t w_t is never negative)
//! converter open:   T_t(w_e, w_t) = T_t   solved for w_e (ConverterSteady; bracketed secant)
//! T_e = T_b + T_acc(w_e) + T_pump(w_e) + J_e dw_e,  dw_e = dw_t   engine torque (losses: LossParams;
//!                                                                 engine inertia taken as if locked)
//! ```
//!
//! The engine then works at `(w_e, T_e)`: the throttle is the torque map inverted there, after
//! the cold engine's extra friction and the rev limiter's blend ([`Engine::operate_at`] undone),
//! and the fuel is [`Engine::operate_at`] at that throttle (fuel map, idle fuel, overrun
//! cut-off, rev limiter, cold-start enrichment); where the throttle lies strictly inside the
//! map and the idle controller adds none, the map at that throttle gives back `T_e + dT_f`
//! (to round-off), so only the fuel map is read, at that torque. When `T_e` is below the
//! closed-throttle torque the engine runs at closed throttle and the brakes take the rest;
//! with the converter open the
//! engine speed is then where the closed-throttle engine balances the pump,
//! `T_e(0, w_e) - T_acc - T_pump - J_e dw_e = T_b(w_e, w_t)` (the same solver, started where
//! the pump torque on the tabulated `chi(SR)` equals the left side at the drive point, then a
//! Newton step with the table's slope; [`ConverterSteady`]). Beyond full
//! throttle the engine runs at full throttle and the step counts as missed (`trace`).
//! At standstill (`v_k = v_k+1 = 0`) the engine idles against the stalled converter: the speed
//! where the idle controller's torque less the losses equals the pump torque at `w_t = 0`
//! (while the engine is cold, warm-started from the previous standstill's idle speed:
//! `solver::warm_secant`, the same 1e-7 tolerance).
//!
//! The engine's temperature is the thermal model's function of the fuel burnt so far
//! ([`crate::powertrain::thermal`]), as in the dynamic model.
//!
//! # Gear and lock-up
//!
//! At the start of each step the shift map is read at the mean speed `v` and the throttle the
//! current gear needs ([`ShiftParams::speed_mps`](crate::control::shift::ShiftParams::speed_mps), the controller's lookup): above the upshift
//! line one gear up, below the downshift line one gear down, repeated (in one direction) while
//! the next gear is past its line too; the controller's overspeed protection
//! ([`crate::control::shift::overspeed_limit_rpm`]) shifts up at the limit and refuses a
//! downshift that would reach it. The confirmation ticks (`(N + 1) T_c`, 0.12 s on the presets)
//! are shorter than a step and left out. The lock-up schedule is the controller's own
//! ([`Lockup::tick_with`], with its hysteresis and its delay after a shift), ticked once per
//! step with that step's throttle and brake; its ramps are left out (the clutch is applied or
//! open for the whole step).
//!
//! # Energy audit
//!
//! ```text
//! W_e    = sum T_e w_e h                                   engine work
//! W_kin  = sum (J_w(g) a v / r_w^2 + J_in dw_t w_t + J_e dw_e w_e) h    inertia work (J_w = J_v + J_out)
//! W_road = sum F_road v h,   W_brake = sum T_brake v / r_w h
//! W_tc   = sum (T_b w_e - T_t w_t) h,   W_acc = sum T_acc w_e h,
//! W_tx   = sum (T_pump w_e + T_loss w_t) h                 T_loss = T_t - x, the spin and mesh loss
//! W_ts   = sum ((T_d - T_e) w_e + (T_t,d - T_t) w_t) h  over missed steps   trace shortfall
//! residual = W_e + W_ts - (W_kin + W_road + W_brake + W_tc + W_acc + W_tx)
//! ```
//!
//! With forward differences and mean speeds `sum m a v h` is exactly the change of `m v^2 / 2`
//! over a stretch in one gear. Where full throttle does not give the demanded torque `T_d`
//! (`time_outside_band_s`) the engine works at full throttle, `T_e < T_d`, while the speeds,
//! and so every other term, stay the trace's: the work the engine lacks is the trace shortfall
//! `W_ts` (`trace_shortfall_j`, 0 where the car can drive the trace). So is the turbine torque
//! an open converter held at the engine's speed limit cannot give, `T_t < T_t,d` (the demanded
//! `T_t` above; the step counts as missed), and, with the turbine above the engine's limit, the
//! pump torque the closed-throttle engine at its limit cannot take (`T_d < T_e`: that part is
//! negative; the step counts as missed). The residual then checks
//! the component torques against each other: it is the converter solve's tolerance (about
//! 1e-7 of the engine work).
//!
//! # What it leaves out
//!
//! Shift transients (torque and inertia phases, their clutch losses), lock-up ramps, converter
//! and driveline dynamics, tyre slip, the driver's deviations from the trace and the engine's
//! own acceleration while the converter slips.

use crate::config::VehicleConfig;
use crate::control::lockup::{Lockup, LockupParams};
use crate::control::shift::{overspeed_limit_rpm, Line};
use crate::error::ParamError;
use crate::powertrain::engine::Engine;
use crate::powertrain::losses::LossParams;
use crate::powertrain::torque_converter::{ConverterHints, OverrunRule, TorqueConverter};
use crate::table::{Hint2d, RowHit, RowInverse, Spaced1d, Spaced2d};
use crate::units::{rad_s_to_rpm, rpm_to_rad_s};
use crate::vehicle::Vehicle;

mod falling;
mod run;
use falling::Falling;
pub use run::simulate_cycle_quasi_static;

/// Which model runs a drive cycle.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum CycleModel {
    /// The forward simulation with the driver ([`crate::simulation::simulate_cycle`]).
    #[default]
    Dynamic,
    /// This module's backward quasi-static model ([`simulate_cycle_quasi_static`]).
    QuasiStatic,
}

impl CycleModel {
    /// The name on the command line and in `summary.json`.
    pub fn name(self) -> &'static str {
        match self {
            CycleModel::Dynamic => "dynamic",
            CycleModel::QuasiStatic => "quasi-static",
        }
    }
}

/// Iterations of the converter's steady state (bracketed secant; from a grid cell 2, on a wide
/// bracket about 6-10).
const ROOT_ITERATIONS: usize = 40;
/// Relative tolerance of the converter's steady state on the pump speed (the solve stops when
/// the next step would be smaller; before the bracketed secant, 1e-6 on the last step).
const ROOT_TOLERANCE: f64 = 1e-7;

/// Newton steps of a warm start before it gives up for the cold solve.
const WARM_STEPS: usize = 3;

/// The torque converter at steady state: the pump speed for a turbine-torque demand, or for
/// an engine that drives the pump. One solver, one bracket rule.
///
/// The converter's torques are homogeneous of degree 2 in the speeds at a given speed ratio
/// (`T = (n / K(SR))^2` times ratios), so `T_t(w_t / SR, w_t) = w_t^2 psi(SR)` with
/// `psi(SR) = T_t(1 / SR, 1)`. `psi` is tabulated once on a grid of speed ratios that holds
/// every breakpoint of the converter's tables (and their reciprocals, SR = 1 and the taper's
/// start), so that `psi` is smooth inside each cell; where it falls strictly (the drive and
/// coast range of every converter of the presets), the grid cell that holds `T_t / w_t^2` is an
/// exact bracket of the solution with both ends' residuals known, and the bracketed solve
/// ([`crate::solver::bracketed_secant`]) starts from there: the first secant is within about
/// 1e-7 of the solution, the second within the tolerance (1e-7 of the pump speed, the error
/// bounded by the step the solve would take next).
///
/// Most cells need no solve: in `u = 1 / SR = w_e / w_t` a cell `[u_a, u_b]` holds the
/// quadratic through `psi` at its ends and its middle,
/// `q(s) = psi_a + d s + c s (s - 1)`, `u = u_a + s (u_b - u_a)`, `d = psi_b - psi_a`,
/// `c = 2 (psi_a + psi_b) - 4 psi(u_m)`; where it meets `psi` at the quarter points
/// `s = 1/4, 3/4` to half the tolerance in `u` (`|psi - q| / |dpsi/du| <= 1e-7 u_b / 2`),
/// `q(s) = T_t / w_t^2` is solved for `s` (no converter evaluation: with `E = T_t / w_t^2 -
/// psi_a`, `b = d - c > 0`, `s = 2 E / (b + sqrt(b^2 + 4 c E))`, the root of `c s^2 + b s = E`
/// without cancellation; two Newton steps from the linear guess gave the same root to 2e-12
/// in `s` on the presets' cells, whose `|c| / d` is at most 0.047) and the converter is
/// evaluated once, at the solution.
#[derive(Debug, Clone)]
pub struct ConverterSteady {
    converter: TorqueConverter,
    /// Largest coast speed ratio the converter's braking is sought up to: the coast table's
    /// last breakpoint (its peak braking; beyond it the clamped capacity factor brakes less),
    /// else 2.
    sr_coast_max: f64,
    /// Grid of speed ratios, rising, and `psi` on it (falling), when `psi` falls strictly.
    grid: Option<(Vec<f64>, Vec<f64>)>,
    /// `curve[j]`: the quadratic's `c` of the cell `[SR_j-1, SR_j]` where it meets `psi` to
    /// the tolerance, else NaN.
    curve: Vec<f64>,
    /// The pump torque's `chi(SR) = T_b(1 / SR, 1)` on the same grid (`T_b(w_e, w_t) = w_t^2
    /// chi(w_t / w_e)`), its strictly falling stretch: first guesses of balances on the pump.
    chi: Vec<f64>,
    /// `cell_hints[j]`: the converter tables' segments inside the cell `[SR_j-1, SR_j]` (no
    /// cell straddles a breakpoint), the hints a lookup there starts from.
    cell_hints: Vec<ConverterHints>,
    /// The searches of the `psi` and `chi` grids.
    psi_index: Falling,
    chi_index: Falling,
}

/// Points of the `psi` grid (uniform in SR; the tables' breakpoints come on top).
const PSI_POINTS: usize = 1024;
/// Smallest speed ratio of the `psi` grid.
const PSI_MIN_SR: f64 = 0.02;
/// A steady converter point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ConverterPoint {
    /// Pump (engine) speed, rad/s.
    pub pump_speed_rad_s: f64,
    /// Pump torque `T_b`, N m.
    pub pump_nm: f64,
    /// Turbine torque `T_t`, N m.
    pub turbine_nm: f64,
    /// Speed ratio `w_t / w_e`.
    pub speed_ratio: f64,
}

impl ConverterSteady {
    /// The steady-state solver of `converter`.
    pub fn new(converter: TorqueConverter) -> Self {
        let sr_coast_max = match &converter.params.overrun {
            OverrunRule::CoastTable { speed_ratio, .. } => {
                speed_ratio.last().copied().unwrap_or(2.0)
            }
            _ => 2.0,
        };
        let mut h = ConverterHints::default();
        // Where psi has kinks: the tables' breakpoints (at SR for the drive tables, at 1 / SR
        // for the mirrored coupling), the taper's start and SR = 1.
        let p = &converter.params;
        let mut kinks: Vec<f64> = p.capacity_factor_rpm_per_sqrt_nm.x().to_vec();
        kinks.extend_from_slice(p.torque_ratio.x());
        let recip: Vec<f64> = kinks
            .iter()
            .filter(|&&x| x > 0.0)
            .map(|&x| 1.0 / x)
            .collect();
        kinks.extend(recip);
        kinks.push(1.0);
        if let OverrunRule::CoastTable { speed_ratio, .. } = &p.overrun {
            kinks.extend_from_slice(speed_ratio);
        }
        let mut sr: Vec<f64> = (0..PSI_POINTS)
            .map(|i| {
                PSI_MIN_SR + (sr_coast_max - PSI_MIN_SR) * (i as f64 / (PSI_POINTS - 1) as f64)
            })
            .chain(
                kinks
                    .into_iter()
                    .filter(|&x| x > PSI_MIN_SR && x < sr_coast_max),
            )
            .collect();
        sr.sort_by(f64::total_cmp);
        sr.dedup_by(|b, a| *b - *a < 1e-9 * *a);
        let at_unit = |x: f64, h: &mut ConverterHints| converter.torques(1.0 / x, 1.0, h);
        let mut psi: Vec<f64> = sr.iter().map(|&x| at_unit(x, &mut h).turbine_nm).collect();
        let mut chi: Vec<f64> = sr.iter().map(|&x| at_unit(x, &mut h).pump_nm).collect();
        let chi_falling = 1 + chi
            .windows(2)
            .take_while(|w| w[1] < w[0] && w[1].is_finite())
            .count();
        chi.truncate(if chi[0].is_finite() { chi_falling } else { 0 });
        // The strictly falling stretch from the smallest ratio on (past the coast table's
        // peak braking the turbine torque rises again).
        let falling = 1 + psi
            .windows(2)
            .take_while(|w| w[1] < w[0] && w[1].is_finite())
            .count();
        let grid = falling >= 8 && psi[0].is_finite();
        psi.truncate(falling);
        if !grid {
            chi.clear();
        }
        chi.truncate(chi.len().min(falling));
        sr.truncate(falling);
        let mut curve = vec![f64::NAN; psi.len()];
        if grid {
            let mut psi_at = |u: f64| converter.torques(u, 1.0, &mut h).turbine_nm;
            for j in 1..psi.len() {
                let (u_a, u_b) = (1.0 / sr[j], 1.0 / sr[j - 1]);
                let du = u_b - u_a;
                let (p_a, p_b) = (psi[j], psi[j - 1]);
                let d = p_b - p_a;
                let c = 2.0 * (p_a + p_b) - 4.0 * psi_at(u_a + 0.5 * du);
                let q = |s: f64| p_a + d * s + c * s * (s - 1.0);
                let miss = (psi_at(u_a + 0.25 * du) - q(0.25))
                    .abs()
                    .max((psi_at(u_a + 0.75 * du) - q(0.75)).abs());
                if miss / (d / du) <= 0.5 * ROOT_TOLERANCE * u_b && c.abs() < 0.5 * d {
                    curve[j] = c;
                }
            }
        }
        let cell_hints = (0..sr.len())
            .map(|j| {
                let mut h = ConverterHints::default();
                if j > 0 {
                    converter.torques(2.0 / (sr[j - 1] + sr[j]), 1.0, &mut h);
                }
                h
            })
            .collect();
        ConverterSteady {
            converter,
            sr_coast_max,
            psi_index: Falling::new(&psi),
            chi_index: Falling::new(&chi),
            grid: grid.then_some((sr, psi)),
            curve,
            chi,
            cell_hints,
        }
    }

    /// The torques at pump speed `w_e` and turbine speed `w_t`.
    #[inline]
    pub fn at(&self, w_e: f64, w_t: f64, h: &mut ConverterHints) -> ConverterPoint {
        let t = self.converter.torques(w_e, w_t, h);
        ConverterPoint {
            pump_speed_rad_s: w_e,
            pump_nm: t.pump_nm,
            turbine_nm: t.turbine_nm,
            speed_ratio: t.speed_ratio,
        }
    }

    /// The bracket of the pump speed at turbine speed `w_t` within the engine's range
    /// `[w_min, w_max]`: from the coast limit `w_t / SR_c` up to `w_max`.
    fn bracket(&self, w_t: f64, w_min: f64, w_max: f64) -> (f64, f64) {
        let lo = (w_t / self.sr_coast_max).max(w_min).min(w_max);
        (lo, w_max.max(lo))
    }

    /// The pump speed in the bracket where `residual(point)` (rising with the pump speed)
    /// crosses zero, saturated at the bracket's ends.
    #[inline]
    pub fn solve(
        &self,
        w_t: f64,
        w_min: f64,
        w_max: f64,
        h: &mut ConverterHints,
        residual: impl FnMut(&ConverterPoint) -> f64,
    ) -> ConverterPoint {
        self.solve_from(w_t, w_min, w_max, None, h, residual)
    }

    /// The bracketed secant on the pump speed between `a` and `b` (speed and residual each, of
    /// opposite signs), continuing from `latest` (two points evaluated inside, the later one's
    /// converter point with them); the point at the solution is the last one evaluated.
    #[inline(always)]
    fn secant(
        &self,
        w_t: f64,
        a: (f64, f64),
        b: (f64, f64),
        latest: Option<([(f64, f64); 2], ConverterPoint)>,
        h: &mut ConverterHints,
        mut residual: impl FnMut(&ConverterPoint) -> f64,
    ) -> ConverterPoint {
        let mut last = match latest {
            Some((_, p)) => p,
            None => ConverterPoint {
                pump_speed_rad_s: f64::NAN,
                pump_nm: 0.0,
                turbine_nm: 0.0,
                speed_ratio: 0.0,
            },
        };
        let tol = ROOT_TOLERANCE * a.0.max(b.0);
        let w = crate::solver::bracketed_secant_from(
            |w| {
                last = self.at(w, w_t, h);
                residual(&last)
            },
            a,
            b,
            latest.map(|l| l.0),
            tol,
            ROOT_ITERATIONS,
        );
        if last.pump_speed_rad_s == w {
            last
        } else {
            self.at(w, w_t, h)
        }
    }

    /// [`solve`](Self::solve) with a point `known = (w_e, residual, T_b)` inside the bracket
    /// whose residual is `<= 0` (the solution lies above it), for a residual `T_b - E(w_e)`
    /// with a slowly varying `E`. Tried first: the pump speed where `T_b = E(known)` on the
    /// `chi` grid ([`pump_guess`](Self::pump_guess)), then a Newton step from there with the
    /// grid's `dT_b/dw_e`; the secant goes on from these two. Without a bracket from them,
    /// `w_t` (SR = 1) is tried as the upper end, then the bracket's end.
    #[inline(always)]
    fn solve_from(
        &self,
        w_t: f64,
        w_min: f64,
        w_max: f64,
        known: Option<(f64, f64, f64)>,
        h: &mut ConverterHints,
        mut residual: impl FnMut(&ConverterPoint) -> f64,
    ) -> ConverterPoint {
        let (lo, hi) = self.bracket(w_t, w_min, w_max);
        let mut lower = match known {
            Some((w, f, _)) if w >= lo && w <= hi && f <= 0.0 => (w, f),
            _ => {
                let p_lo = self.at(lo, w_t, h);
                let f_lo = residual(&p_lo);
                if f_lo >= 0.0 || hi <= lo {
                    return p_lo;
                }
                (lo, f_lo)
            }
        };
        let mut upper: Option<(f64, f64)> = None;
        let mut latest = None;
        let guess = known.and_then(|(_, f, pump)| self.pump_guess(w_t, pump - f));
        // Below SR = 1 only: where the idle controller acts, E varies too fast for the guess.
        let below = hi.min(w_t);
        if let Some((g, slope, j)) = guess.filter(|&(g, k, _)| g > lower.0 && g < below && k > 0.0)
        {
            *h = self.cell_hints[j];
            let p = self.at(g, w_t, h);
            let f = residual(&p);
            if f >= 0.0 {
                upper = Some((g, f));
            } else {
                lower = (g, f);
            }
            let x = g - f / slope;
            if x > lower.0 && x < upper.map_or(hi, |u| u.0) {
                let px = self.at(x, w_t, h);
                let fx = residual(&px);
                if fx >= 0.0 {
                    upper = Some((x, fx));
                } else {
                    lower = (x, fx);
                }
                latest = Some(([(g, f), (x, fx)], px));
            }
        }
        if upper.is_none() && known.is_some() && w_t > lower.0 && w_t < hi {
            // SR = 1: a closed-throttle engine rarely drives the pump faster.
            let p = self.at(w_t, w_t, h);
            let f = residual(&p);
            if f >= 0.0 {
                upper = Some((w_t, f));
            } else {
                lower = (w_t, f);
                latest = None;
            }
        }
        let upper = match upper {
            Some(u) => u,
            None => {
                let p_hi = self.at(hi, w_t, h);
                let f_hi = residual(&p_hi);
                if f_hi <= 0.0 {
                    return p_hi;
                }
                (hi, f_hi)
            }
        };
        self.secant(w_t, lower, upper, latest, h, residual)
    }

    /// A first guess of the pump speed at which the pump torque is `pump_nm` at `w_t`, from the
    /// `chi` grid alone (linear in the cell, no evaluation), and `dT_b/dw_e` there:
    /// `T_b = w_t^2 chi(SR)`, `dT_b/dw_e = -w_t^2 chi'(SR) SR / w_e`; and the cell.
    fn pump_guess(&self, w_t: f64, pump_nm: f64) -> Option<(f64, f64, usize)> {
        let (sr, _) = self.grid.as_ref()?;
        let chi = &self.chi;
        if w_t <= 0.0 {
            return None;
        }
        let target = pump_nm / (w_t * w_t);
        let j = self.chi_index.partition(chi, target);
        if j == 0 || j >= chi.len() {
            return None;
        }
        let slope = (chi[j] - chi[j - 1]) / (sr[j] - sr[j - 1]);
        let s = sr[j - 1] + (target - chi[j - 1]) / slope;
        let w = w_t / s;
        Some((w, -w_t * w_t * slope * s / w, j))
    }

    /// The pump speed at which the turbine torque is `turbine_nm` at `w_t` (the turbine torque
    /// rises with the pump speed at a given turbine speed, on drive and on coast).
    #[inline(always)]
    pub fn for_turbine_torque(
        &self,
        w_t: f64,
        turbine_nm: f64,
        w_min: f64,
        w_max: f64,
        h: &mut ConverterHints,
    ) -> ConverterPoint {
        if let (Some((sr, psi)), true) = (&self.grid, w_t > 0.0) {
            let target = turbine_nm / (w_t * w_t);
            // psi falls: the first grid point at or below the target ends the cell.
            let j = self.psi_index.partition(psi, target);
            if j > 0 && j < psi.len() {
                let (w_hi, w_lo) = (w_t / sr[j - 1], w_t / sr[j]);
                if w_lo >= w_min && w_hi <= w_max {
                    *h = self.cell_hints[j];
                    let w2 = w_t * w_t;
                    let f_lo = w2 * psi[j] - turbine_nm;
                    let f_hi = w2 * psi[j - 1] - turbine_nm;
                    if f_lo >= 0.0 {
                        return self.at(w_lo, w_t, h);
                    }
                    let c = self.curve[j];
                    if !c.is_nan() {
                        // q(s) = target on the cell's quadratic (struct docs).
                        // c s^2 + (d - c) s = E, E = target - psi_a, in the form without
                        // cancellation (d - c > d / 2 > 0, the root in [0, 1]).
                        let (e, d) = (target - psi[j], psi[j - 1] - psi[j]);
                        let b = d - c;
                        let s = 2.0 * e / (b + (b * b + 4.0 * c * e).max(0.0).sqrt());
                        return self.at(w_lo + s.clamp(0.0, 1.0) * (w_hi - w_lo), w_t, h);
                    }
                    return self.secant(w_t, (w_lo, f_lo), (w_hi, f_hi), None, h, |p| {
                        p.turbine_nm - turbine_nm
                    });
                }
            }
        }
        self.solve(w_t, w_min, w_max, h, |p| p.turbine_nm - turbine_nm)
    }
}

/// The state of a quasi-static run between steps.
#[derive(Debug, Clone)]
pub struct QuasiState {
    /// Gear (1-based).
    pub gear: usize,
    /// The lock-up schedule's state.
    pub lockup: Lockup,
    /// Fuel burnt so far, g.
    pub fuel_g: f64,
    hints: PointHints,
    up_hint: usize,
    down_hint: usize,
    /// The last cold idle speed at standstill and the idle residual's slope there, rad/s and
    /// N m s/rad (the warm start of the next one).
    idle: Option<(f64, f64)>,
}

/// What one operating point leaves for the next: the tables' segment hints.
#[derive(Debug, Clone, Copy, Default)]
struct PointHints {
    converter: ConverterHints,
    /// Torque map at the driver's throttle.
    map: Hint2d,
    /// Torque map at closed throttle.
    closed: Hint2d,
    /// Its closed-throttle row.
    closed_row: usize,
    fuel: Hint2d,
}

/// One step's operating point.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct QuasiPoint {
    /// Engine speed, rad/s.
    pub engine_speed_rad_s: f64,
    /// Engine torque, N m.
    pub engine_torque_nm: f64,
    /// Engine torque the step demands, N m (above the engine's when `missed`).
    pub engine_demand_nm: f64,
    /// Driver's throttle (before the idle controller), %.
    pub throttle_pct: f64,
    /// Brake torque at the wheels, N m.
    pub brake_nm: f64,
    /// Fuel rate, g/s.
    pub fuel_rate_gps: f64,
    /// Pump torque, N m (the lock-up clutch's when locked).
    pub pump_nm: f64,
    /// Turbine torque, N m.
    pub turbine_nm: f64,
    /// Turbine speed, rad/s.
    pub turbine_speed_rad_s: f64,
    /// Speed ratio (1 when locked).
    pub speed_ratio: f64,
    /// Lock-up clutch applied.
    pub locked: bool,
    /// Beyond full throttle (or beyond the converter at the engine's speed limit): the car
    /// cannot follow.
    pub missed: bool,
    /// Turbine torque the step demands beyond the converter's, N m (0 but where the converter,
    /// held at the engine's speed limit, cannot give it).
    pub turbine_shortfall_nm: f64,
    /// Accessory torque, N m.
    pub accessory_nm: f64,
    /// Transmission pump torque on the crankshaft, N m.
    pub pump_loss_nm: f64,
    /// Spin and mesh loss at the turbine shaft, N m.
    pub turbine_loss_nm: f64,
    /// Wheel torque demanded (drive minus brake), N m.
    pub wheel_nm: f64,
    /// Road-load power, W.
    pub road_w: f64,
    /// Inertia power (vehicle, gearbox, engine), W.
    pub inertia_w: f64,
}

/// The car reduced to steady operating points (see the module docs).
#[derive(Debug, Clone)]
pub struct QuasiCar {
    config: VehicleConfig,
    engine: Engine,
    converter: ConverterSteady,
    vehicle: Vehicle,
    overall_ratio: Vec<f64>,
    /// `J_v + J_out(g)` at the wheels, kg m^2.
    j_wheel_side: Vec<f64>,
    j_in: f64,
    losses: Option<LossParams>,
    lockup: Option<LockupParams>,
    limit_speed_rpm: f64,
    /// Idle speed of the warm engine at standstill, rad/s.
    warm_idle_rad_s: f64,
    /// The warm engine's idle point at standstill.
    warm_idle: QuasiPoint,
    /// The torque map's closed-throttle row, when the map has one (throttle 0 %).
    closed_row: Option<Spaced1d>,
    /// The torque map, for the idle controller's throttle ([`closed_torque`](Self::closed_torque)).
    torque_map: Spaced2d,
    /// The fuel map, when the engine has a fuel model.
    fuel_map: Option<Spaced2d>,
    /// Engine speeds where neither the idle controller nor the rev limiter acts, rad/s.
    plain_closed_rad_s: (f64, f64),
    /// The torque map read backwards along the throttle ([`throttle_for`]).
    torque_inverse: RowInverse,
    /// Per gear: below this speed no throttle reaches the upshift line, above the second no
    /// throttle reaches the downshift line ([`line_bounds`]).
    line_bounds: Vec<(f64, f64)>,
}

/// Per gear the lowest upshift speed and the highest downshift speed over throttles 0..100 %
/// (the lines are linear between breakpoints, so their extremes lie at the breakpoints inside
/// or at the ends), widened by 1e-9 (far above the lookup's round-off): a speed outside
/// them needs no lookup of that line.
fn line_bounds(map: &crate::control::shift::ShiftParams, gears: usize) -> Vec<(f64, f64)> {
    let extreme = |line: Line, thr: &[f64], g: usize, pick: fn(f64, f64) -> f64| {
        let mut h = 0;
        thr.iter()
            .copied()
            .filter(|u| (0.0..=100.0).contains(u))
            .chain([0.0, 100.0])
            .map(|u| map.speed_mps(line, g, u, &mut h))
            .reduce(pick)
    };
    let widen = |x: f64| 1e-9 * x.abs().max(1.0);
    (1..=gears)
        .map(|g| {
            let up = extreme(Line::Up, &map.upshift_throttle_pct, g, f64::min)
                .map_or(f64::NEG_INFINITY, |x| x - widen(x));
            let down = extreme(Line::Down, &map.downshift_throttle_pct, g, f64::max)
                .map_or(f64::INFINITY, |x| x + widen(x));
            (up, down)
        })
        .collect()
}

/// The engine speeds between which the closed-throttle torque is the map's alone: above the
/// idle controller's target (it adds no throttle there), below the rev limiter's band.
fn plain_closed(engine: &Engine) -> (f64, f64) {
    let p = &engine.params;
    let lo = p
        .idle
        .as_ref()
        .map_or(0.0, |i| rpm_to_rad_s(i.target_speed_rpm));
    let hi = p.rev_limiter.as_ref().map_or(f64::INFINITY, |r| {
        rpm_to_rad_s(r.cut_speed_rpm - r.band_rpm)
    });
    (lo, hi)
}

/// The throttle at which the engine delivers `torque_nm` at `w` ([`Engine::operate_at`]
/// undone: the rev limiter's blend `s`, then the cold friction `cold_nm`; `closed` is the map's
/// closed-throttle torque there), read off the torque map backwards ([`RowInverse`], as
/// [`crate::simulation::invert_throttle`] does): the throttle, and whether it lies strictly
/// inside the map's rows (the map gives back `torque_nm` there).
#[inline(always)]
fn throttle_for(
    inverse: &RowInverse,
    w: f64,
    torque_nm: f64,
    cold_nm: f64,
    s: f64,
    closed: f64,
    col_hint: &mut usize,
) -> (f64, bool) {
    let mut map_torque = torque_nm + cold_nm;
    if s >= 1.0 {
        return (0.0, false);
    }
    if s > 0.0 {
        map_torque = (map_torque - s * closed) / (1.0 - s);
    }
    match inverse.solve(rad_s_to_rpm(w), map_torque, col_hint) {
        RowHit::Below => (inverse.first_row().max(0.0), false),
        RowHit::Above => (inverse.last_row().min(100.0), false),
        RowHit::Inside(u) => (u, true),
    }
}

impl QuasiCar {
    /// Validates the car and derives the constants.
    pub fn new(config: &VehicleConfig) -> Result<Self, ParamError> {
        config.validate()?;
        let engine = Engine::new(config.engine.clone()).map_err(|e| e.within("engine"))?;
        let converter = ConverterSteady::new(
            TorqueConverter::new(config.converter.clone()).map_err(|e| e.within("converter"))?,
        );
        let vehicle = Vehicle::new(config.vehicle.clone()).map_err(|e| e.within("vehicle"))?;
        let g = &config.gearbox;
        let n = g.gear_count();
        let j_v = vehicle.inertia;
        let mut car = QuasiCar {
            overall_ratio: (1..=n).map(|i| g.overall_ratio(i)).collect(),
            j_wheel_side: (1..=n)
                .map(|i| j_v + config.output_inertia_kgm2(i))
                .collect(),
            j_in: config.turbine_inertia_kgm2(),
            losses: config.losses.clone(),
            lockup: config.lockup.clone(),
            limit_speed_rpm: overspeed_limit_rpm(&config.engine),
            warm_idle_rad_s: 0.0,
            warm_idle: QuasiPoint::default(),
            closed_row: engine.closed_row().map(Spaced1d::new),
            torque_map: Spaced2d::new(&engine.params.torque_map_nm),
            fuel_map: engine
                .params
                .fuel
                .as_ref()
                .map(|f| Spaced2d::new(&f.rate_map_gps)),
            plain_closed_rad_s: plain_closed(&engine),
            torque_inverse: RowInverse::new(&engine.params.torque_map_nm),
            line_bounds: line_bounds(&config.shift, n),
            engine,
            converter,
            vehicle,
            config: config.clone(),
        };
        car.warm_idle_rad_s = car.idle_speed(None, &mut ConverterHints::default());
        car.warm_idle = car.idle_at(
            car.warm_idle_rad_s,
            None,
            &mut ConverterHints::default(),
            &mut Hint2d::default(),
        );
        Ok(car)
    }

    /// The configuration it was built from.
    pub fn config(&self) -> &VehicleConfig {
        &self.config
    }

    /// The engine.
    pub fn engine(&self) -> &Engine {
        &self.engine
    }

    /// The vehicle (road load, inertia).
    pub fn vehicle(&self) -> &Vehicle {
        &self.vehicle
    }

    /// The converter's steady-state solver.
    pub fn converter(&self) -> &ConverterSteady {
        &self.converter
    }

    /// Number of forward gears.
    pub fn gears(&self) -> usize {
        self.overall_ratio.len()
    }

    /// `i_S(g)`.
    pub fn overall_ratio(&self, gear: usize) -> f64 {
        self.overall_ratio[gear - 1]
    }

    /// The overspeed limit `n_lim`, rpm ([`overspeed_limit_rpm`]).
    pub fn limit_speed_rpm(&self) -> f64 {
        self.limit_speed_rpm
    }

    /// The mass the wheel force accelerates in gear `g` (vehicle, gearbox and engine as if
    /// locked), kg.
    pub fn effective_mass_kg(&self, gear: usize) -> f64 {
        let r = self.vehicle.params.wheel_radius_m;
        let is = self.overall_ratio[gear - 1];
        (self.j_wheel_side[gear - 1] + (self.j_in + self.engine.inertia) * is * is) / (r * r)
    }

    /// The temperature after `fuel_g` of fuel (None: no thermal model, warm).
    fn temperature(&self, fuel_g: f64) -> Option<f64> {
        let p = &self.config.engine;
        p.thermal.as_ref().map(|th| match &p.fuel {
            Some(f) => th.warmed(th.initial_temp_c, fuel_g, f.lower_heating_value_mj_per_kg),
            None => th.initial_temp_c,
        })
    }

    /// The cold engine's friction factor at `temp_c`, `k = f_c c(theta)` (the extra friction is
    /// `k |T_e(0, w)|`, [`crate::powertrain::thermal`]); 0 when warm or without a thermal model.
    #[inline(always)]
    fn cold_factor(&self, temp_c: Option<f64>) -> f64 {
        self.cold_terms(temp_c)
            .map_or(0.0, |(friction, _)| friction)
    }

    /// [`ThermalParams::cold_terms`](crate::powertrain::thermal::ThermalParams::cold_terms) at
    /// `temp_c` (`None` or no thermal model: warm).
    #[inline(always)]
    fn cold_terms(&self, temp_c: Option<f64>) -> Option<(f64, f64)> {
        match (&self.config.engine.thermal, temp_c) {
            (Some(t), Some(temp)) => t.cold_terms(temp),
            _ => None,
        }
    }

    /// Whether the engine is cold at `temp_c` (extra friction and enrichment).
    #[inline]
    fn is_cold(&self, temp_c: Option<f64>) -> bool {
        match (&self.config.engine.thermal, temp_c) {
            (Some(t), Some(temp)) => t.coldness(temp) > 0.0,
            _ => false,
        }
    }

    /// The closed-throttle brake torque at `w` ([`Engine::torque_at`] at throttle 0 and
    /// `temp_c`, whose cold friction factor is `cold`, [`cold_factor`](Self::cold_factor)):
    /// where neither the idle controller nor the rev limiter acts, the map's closed-throttle
    /// row alone less the cold friction `cold |T|` (the same arithmetic, one lookup in one
    /// dimension). Below the idle controller's target (and below the rev limiter) the map at
    /// the controller's throttle `u_i(w)` less `cold |T(0, w)|`, `T(0, w)` from the row (again
    /// the same arithmetic). With it the map's own `T(0, w)` when that was looked up.
    #[inline(always)]
    fn closed_torque(
        &self,
        w: f64,
        temp_c: Option<f64>,
        cold: f64,
        row_hint: &mut usize,
        hint: &mut Hint2d,
    ) -> (f64, Option<f64>) {
        match &self.closed_row {
            Some(t) if w <= self.plain_closed_rad_s.1 => {
                let n = rad_s_to_rpm(w);
                let m = t.eval_hint(n, row_hint);
                let mut torque = m;
                if w < self.plain_closed_rad_s.0 {
                    let u = self.engine.effective_throttle(0.0, w);
                    if u != 0.0 {
                        torque = self.torque_map.eval_hint(u, n, hint);
                    }
                }
                let c = if cold > 0.0 {
                    torque - cold * m.abs()
                } else {
                    torque
                };
                (c, Some(m))
            }
            _ => (self.engine.torque_at(0.0, w, temp_c, hint), None),
        }
    }

    /// `(T_acc, T_pump)` at `w_e`.
    #[inline]
    fn engine_losses(&self, w_e: f64) -> (f64, f64) {
        match &self.losses {
            Some(l) => l.engine_side_nm(w_e),
            None => (0.0, 0.0),
        }
    }

    /// The idle speed's bracket: from the engine's lowest speed to the idle controller's
    /// target, or `None` without an idle controller.
    fn idle_bracket(&self) -> Option<(f64, f64)> {
        let e = &self.engine;
        let target = rpm_to_rad_s(e.params.idle.as_ref()?.target_speed_rpm).clamp(e.w_min, e.w_max);
        Some((e.w_min, target))
    }

    /// The idle balance at standstill at `w`: the stalled converter's pump torque less what
    /// the engine at zero driver throttle (its idle controller acting) has left after the
    /// losses; rises with the speed.
    #[inline]
    fn idle_residual(
        &self,
        p: &ConverterPoint,
        temp_c: Option<f64>,
        rh: &mut usize,
        mh: &mut Hint2d,
    ) -> f64 {
        let w = p.pump_speed_rad_s;
        let (acc, pump) = self.engine_losses(w);
        let closed = self
            .closed_torque(w, temp_c, self.cold_factor(temp_c), rh, mh)
            .0;
        p.pump_nm - (closed - acc - pump)
    }

    /// Idle speed at standstill at temperature `temp_c`: the engine at zero driver throttle
    /// (its idle controller acting) balances the stalled converter and the losses.
    fn idle_speed(&self, temp_c: Option<f64>, h: &mut ConverterHints) -> f64 {
        let e = &self.engine;
        let Some((lo, target)) = self.idle_bracket() else {
            return rpm_to_rad_s(e.params.initial_speed_rpm).clamp(e.w_min, e.w_max);
        };
        let (mut rh, mut mh) = (0, Hint2d::default());
        let p = self.converter.solve(0.0, lo, target, h, |p| {
            self.idle_residual(p, temp_c, &mut rh, &mut mh)
        });
        p.pump_speed_rad_s
    }

    /// [`idle_point`](Self::idle_point) in a run: a cold engine's idle speed warm-started
    /// ([`crate::solver::warm_secant`]) from the previous standstill's, whose temperature
    /// differs only by the fuel burnt since.
    fn idle_point_run(&self, temp_c: Option<f64>, s: &mut QuasiState) -> QuasiPoint {
        let (h, mh, rh) = (
            &mut s.hints.converter,
            &mut s.hints.map,
            &mut s.hints.closed_row,
        );
        let warm = !self.is_cold(temp_c);
        let (Some(bracket), Some((w0, k)), false) = (self.idle_bracket(), s.idle, warm) else {
            let p = self.idle_point(temp_c, h, mh);
            if !warm {
                // The slope for the next warm start, from the converter and the map near `w`.
                let w = p.engine_speed_rad_s;
                let dw = 1e-4 * w;
                let mut f = |w: f64| {
                    let c = self.converter.at(w, 0.0, h);
                    self.idle_residual(&c, temp_c, rh, mh)
                };
                s.idle = Some((w, (f(w + dw) - f(w - dw)) / (2.0 * dw)));
            }
            return p;
        };
        let tol = ROOT_TOLERANCE * bracket.1;
        let root = crate::solver::warm_secant(
            |w| {
                let c = self.converter.at(w, 0.0, h);
                self.idle_residual(&c, temp_c, rh, mh)
            },
            w0,
            k,
            bracket,
            tol,
            WARM_STEPS,
            ROOT_ITERATIONS,
        );
        let w = match root {
            Some((w, k)) => {
                s.idle = Some((w, k));
                w
            }
            None => {
                s.idle = None;
                self.idle_speed(temp_c, h)
            }
        };
        self.idle_at(w, temp_c, h, mh)
    }

    /// A fresh state in the car's initial gear, clutch open.
    pub fn initial_state(&self) -> QuasiState {
        QuasiState {
            gear: self.config.shift.initial_gear,
            lockup: Lockup::default(),
            fuel_g: 0.0,
            hints: PointHints::default(),
            up_hint: 0,
            down_hint: 0,
            idle: None,
        }
    }

    /// The operating point in `gear` at mean speed `v`, acceleration `a`, grade `grade_pct`,
    /// with the lock-up clutch `locked` and the engine at `temp_c` (`None`: warm; module docs).
    #[allow(clippy::too_many_arguments)]
    pub fn point(
        &self,
        gear: usize,
        v: f64,
        a: f64,
        grade_pct: f64,
        locked: bool,
        temp_c: Option<f64>,
        h: &mut ConverterHints,
        mh: &mut Hint2d,
    ) -> QuasiPoint {
        let mut ph = PointHints {
            converter: *h,
            map: *mh,
            ..PointHints::default()
        };
        let p = self.point_hinted(gear, v, a, grade_pct, locked, temp_c, &mut ph);
        (*h, *mh) = (ph.converter, ph.map);
        p
    }

    /// [`point`](Self::point) with all the hints a run carries from step to step.
    #[allow(clippy::too_many_arguments)]
    fn point_hinted(
        &self,
        gear: usize,
        v: f64,
        a: f64,
        grade_pct: f64,
        locked: bool,
        temp_c: Option<f64>,
        hs: &mut PointHints,
    ) -> QuasiPoint {
        let h = &mut hs.converter;
        let e = &self.engine;
        let temp = temp_c;
        let r = self.vehicle.params.wheel_radius_m;
        let i_s = self.overall_ratio[gear - 1];
        let moving = v > 0.0;
        let rf = self.vehicle.road_forces(v, grade_pct);
        let f_road = rf.drag_n + rf.grade_n + if moving { rf.rolling_n } else { 0.0 };
        let j_w = self.j_wheel_side[gear - 1];
        let t_w = j_w * a / r + f_road * r;
        let w_t = v.max(0.0) / r * i_s;
        let dw_t = a * i_s / r;
        let x = t_w / i_s + self.j_in * dw_t;
        let (t_t, spin) = match &self.losses {
            Some(l) => {
                let s = (w_t / crate::powertrain::losses::FADE_SPEED_RAD_S).clamp(-1.0, 1.0);
                let krpm = w_t * crate::units::RPM_PER_RAD_S / 1000.0;
                let sp = s * (l.spin_torque_nm + l.spin_torque_per_krpm_nm * krpm);
                let y = x + sp;
                let t = if y >= 0.0 {
                    y / (1.0 - s * (1.0 - l.gear_efficiency))
                } else {
                    y / (1.0 + s * (1.0 - l.gear_efficiency))
                };
                (t, t - x)
            }
            None => (x, 0.0),
        };
        let dw_e = dw_t;
        let mut pt = QuasiPoint {
            turbine_speed_rad_s: w_t,
            turbine_loss_nm: spin,
            wheel_nm: t_w,
            road_w: f_road * v.max(0.0),
            locked,
            ..QuasiPoint::default()
        };
        // The engine's net demand at w_e given the pump (or clutch) torque.
        let demand = |w_e: f64, pump_nm: f64| {
            let (acc, pl) = self.engine_losses(w_e);
            (pump_nm + acc + pl + e.inertia * dw_e, acc, pl)
        };
        // The clutch holds the engine at the turbine's speed only inside the engine's range:
        // above its limit it slips, and the converter (held at the limit, in overrun) is the
        // coupling, so no loss `T_b (w_e - w_t)` with `w_e < w_t` comes out negative.
        let (mut w_e, mut conv) = if locked && w_t >= e.w_min && w_t <= e.w_max {
            (
                w_t,
                ConverterPoint {
                    pump_speed_rad_s: w_t,
                    pump_nm: t_t,
                    turbine_nm: t_t,
                    speed_ratio: 1.0,
                },
            )
        } else {
            pt.locked = false;
            let c = self
                .converter
                .for_turbine_torque(w_t, t_t, e.w_min, e.w_max, h);
            (c.pump_speed_rad_s, c)
        };
        let (mut t_e, mut acc, mut pl) = demand(w_e, conv.pump_nm);
        // The cold engine's friction factor and enrichment, once for the point.
        let (cold, enrich) = self.cold_terms(temp).unwrap_or((0.0, 1.0));
        let (closed, map_closed) =
            self.closed_torque(w_e, temp, cold, &mut hs.closed_row, &mut hs.closed);
        if t_e <= closed {
            // Closed throttle; the brakes take the rest. With the converter open the engine
            // runs where it balances the pump.
            if !pt.locked {
                let known = Some((w_e, t_e - closed, conv.pump_nm));
                let (ch, cr) = (&mut hs.closed, &mut hs.closed_row);
                let c = self
                    .converter
                    .solve_from(w_t, e.w_min, e.w_max, known, h, |p| {
                        let (t, _, _) = demand(p.pump_speed_rad_s, p.pump_nm);
                        t - self.closed_torque(p.pump_speed_rad_s, temp, cold, cr, ch).0
                    });
                w_e = c.pump_speed_rad_s;
                conv = c;
                (t_e, acc, pl) = demand(w_e, conv.pump_nm);
            }
            let m0 = self
                .closed_row
                .as_ref()
                .map(|t| t.eval_hint(rad_s_to_rpm(w_e), &mut hs.closed_row));
            let (_, te, fuel) = e.operate_closed(0.0, w_e, temp, m0, &mut hs.closed, &mut hs.fuel);
            if pt.locked {
                // Whatever the engine gives beyond the demand goes into the brakes.
                pt.brake_nm = ((te - t_e) * i_s).max(0.0);
            }
            pt.engine_torque_nm = te;
            pt.engine_demand_nm = te;
            if !pt.locked && w_e >= e.w_max && t_e < te - 1e-6 * te.abs().max(1.0) {
                // The turbine above the engine's limit drives the pump harder than the
                // closed-throttle engine there can take: the engine would be pushed past its
                // limit, the trace is missed, and what it cannot take is the shortfall's
                // (negative) engine part.
                pt.missed = true;
                pt.engine_demand_nm = t_e;
            }
            pt.fuel_rate_gps = fuel;
            pt.throttle_pct = 0.0;
            // The engine's torque balance: the pump (or clutch) takes what the engine gives.
            if pt.locked {
                conv.pump_nm = te - acc - pl - e.inertia * dw_e;
                conv.turbine_nm = conv.pump_nm;
            }
        } else {
            let map_closed = match map_closed {
                Some(m) => m,
                None => match &self.closed_row {
                    Some(t) => t.eval_hint(rad_s_to_rpm(w_e), &mut hs.closed_row),
                    None => e.torque(0.0, w_e, &mut hs.closed),
                },
            };
            let (u, te, fuel) = self.driven(w_e, t_e, temp, (cold, enrich), map_closed, hs);
            pt.missed = te < t_e - 1e-6 * t_e.abs().max(1.0);
            pt.throttle_pct = u;
            pt.engine_torque_nm = if pt.missed { te } else { t_e };
            pt.engine_demand_nm = t_e;
            pt.fuel_rate_gps = fuel;
        }
        if !pt.locked {
            // The turbine torque beyond the demand goes into the brakes (closed throttle, or a
            // converter at the end of its coast range that cannot brake the car enough).
            pt.brake_nm = ((conv.turbine_nm - t_t) * i_s).max(0.0);
            // A converter held at the engine's speed limit may give less than the demand: the
            // rest is the trace's shortfall too.
            let lack = t_t - conv.turbine_nm;
            if w_e >= e.w_max && lack > 0.0 {
                pt.missed = true;
                pt.turbine_shortfall_nm = lack;
            }
        }
        pt.engine_speed_rad_s = w_e;
        pt.inertia_w =
            j_w * a * v.max(0.0) / (r * r) + self.j_in * dw_t * w_t + e.inertia * dw_e * w_e;
        pt.pump_nm = conv.pump_nm;
        pt.turbine_nm = conv.turbine_nm;
        pt.speed_ratio = conv.speed_ratio;
        pt.accessory_nm = acc;
        pt.pump_loss_nm = pl;
        pt
    }

    /// The engine driven at `w_e` to deliver `t_e` at `temp` (cold friction factor `cold`, the
    /// map's closed-throttle torque there `map_closed`; `(cold, enrich)`: the friction factor and
    /// the enrichment, [`cold_terms`](Self::cold_terms)): `(throttle, torque, fuel rate)`.
    /// Where the throttle lies strictly inside the map and the idle controller adds nothing,
    /// the map gives back the demanded torque (to round-off) and only the fuel map is read;
    /// else [`Engine::operate_closed`] at that throttle.
    fn driven(
        &self,
        w_e: f64,
        t_e: f64,
        temp: Option<f64>,
        (cold, enrich): (f64, f64),
        map_closed: f64,
        hs: &mut PointHints,
    ) -> (f64, f64, f64) {
        let e = &self.engine;
        let cold_nm = cold * map_closed.abs();
        let s = e.rev_limit_share(w_e);
        let (u, inside) = throttle_for(
            &self.torque_inverse,
            w_e,
            t_e,
            cold_nm,
            s,
            map_closed,
            &mut hs.map.col,
        );
        if inside && u > 0.0 && u < 100.0 && e.effective_throttle(u, w_e) == u {
            // T_e(u, w_e) = (T_e + dT_f - s T_0) / (1 - s): after the blend and the
            // friction, the demand.
            let factor = enrich * if s > 0.0 { 1.0 - s } else { 1.0 };
            let fuel = e.fuel_rate_gps(u, w_e, t_e + cold_nm, factor, |m, n, t| {
                match &self.fuel_map {
                    Some(f) => f.eval_hint(n, t, &mut hs.fuel),
                    None => m.eval_hint(n, t, &mut hs.fuel),
                }
            });
            return (u, t_e, fuel);
        }
        let u = u.min(100.0);
        let (_, te, fuel) =
            e.operate_closed(u, w_e, temp, Some(map_closed), &mut hs.map, &mut hs.fuel);
        (u, te, fuel)
    }

    /// Idle at standstill with the engine at `temp_c` (`None`: warm).
    pub fn idle_point(
        &self,
        temp_c: Option<f64>,
        h: &mut ConverterHints,
        mh: &mut Hint2d,
    ) -> QuasiPoint {
        if !self.is_cold(temp_c) {
            return self.warm_idle;
        }
        let w = self.idle_speed(temp_c, h);
        self.idle_at(w, temp_c, h, mh)
    }

    /// The idle point at standstill at engine speed `w` and temperature `temp`.
    fn idle_at(
        &self,
        w: f64,
        temp: Option<f64>,
        h: &mut ConverterHints,
        mh: &mut Hint2d,
    ) -> QuasiPoint {
        let (_, te, fuel) = self.engine.operate_at(0.0, w, temp, mh);
        let (acc, pl) = self.engine_losses(w);
        let c = self.converter.at(w, 0.0, h);
        QuasiPoint {
            engine_speed_rad_s: w,
            engine_torque_nm: te,
            engine_demand_nm: te,
            fuel_rate_gps: fuel,
            pump_nm: c.pump_nm,
            turbine_nm: c.turbine_nm,
            accessory_nm: acc,
            pump_loss_nm: pl,
            brake_nm: c.turbine_nm.max(0.0) * self.overall_ratio[0],
            ..QuasiPoint::default()
        }
    }

    /// The gear the shift map and the overspeed protection give after `gear` at speed `v`
    /// with the point `p` in `gear`, or `None` to stay.
    #[inline(always)]
    fn next_gear(&self, s: &mut QuasiState, gear: usize, v: f64, p: &QuasiPoint) -> Option<usize> {
        let map = &self.config.shift;
        let n = self.gears();
        let rpm = rad_s_to_rpm(p.engine_speed_rad_s);
        if gear < n && rpm >= self.limit_speed_rpm {
            return Some(gear + 1);
        }
        let u = p.throttle_pct;
        let (up_min, down_max) = self.line_bounds[gear - 1];
        if gear < n && v >= up_min && v > map.speed_mps(Line::Up, gear, u, &mut s.up_hint) {
            return Some(gear + 1);
        }
        if gear > 1 && v <= down_max && v < map.speed_mps(Line::Down, gear, u, &mut s.down_hint) {
            let lower = rpm.max(rad_s_to_rpm(p.turbine_speed_rad_s)) * self.overall_ratio[gear - 2]
                / self.overall_ratio[gear - 1];
            if lower < self.limit_speed_rpm {
                return Some(gear - 1);
            }
        }
        None
    }

    /// One step of `h_s` seconds at `t_s` from speed `v0` to `v1` on `grade_pct`: chooses the
    /// gear and the lock-up state, returns the point and the gear change, if any.
    #[inline(always)]
    pub fn step(
        &self,
        s: &mut QuasiState,
        t_s: f64,
        h_s: f64,
        v0: f64,
        v1: f64,
        grade_pct: f64,
    ) -> (QuasiPoint, Option<(usize, usize)>) {
        let v = 0.5 * (v0 + v1);
        let a = (v1 - v0) / h_s;
        let standstill = v0 <= 0.0 && v1 <= 0.0;
        let locked = s.lockup.applied;
        let eval = |s: &mut QuasiState, g: usize, locked: bool| {
            let temp = self.temperature(s.fuel_g);
            if standstill {
                self.idle_point_run(temp, s)
            } else {
                self.point_hinted(g, v, a, grade_pct, locked, temp, &mut s.hints)
            }
        };
        let from = s.gear;
        let mut used_lock = locked;
        let mut p = eval(s, s.gear, locked);
        let mut dir = 0i32;
        for _ in 0..self.gears() {
            match self.next_gear(s, s.gear, v, &p) {
                Some(g) if dir == 0 || (g as i32 - s.gear as i32) == dir => {
                    dir = g as i32 - s.gear as i32;
                    s.gear = g;
                    used_lock = false;
                    p = eval(s, g, false);
                }
                _ => break,
            }
        }
        let shifted = (s.gear != from).then_some((from, s.gear));
        if shifted.is_some() {
            s.lockup.shifted(t_s);
        }
        if let Some(lp) = &self.lockup {
            s.lockup
                .tick_with(lp, t_s, s.gear, v, || (p.throttle_pct, p.brake_nm));
            if s.lockup.applied != used_lock {
                p = eval(s, s.gear, s.lockup.applied);
            }
        }
        s.fuel_g += p.fuel_rate_gps * h_s;
        (p, shifted)
    }
}

/// One steady operating point at a given driver throttle (the design tools' view).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OperatingPoint {
    /// Engine speed, rpm.
    pub engine_speed_rpm: f64,
    /// Engine torque, N m.
    pub engine_torque_nm: f64,
    /// Converter speed ratio (1 when locked or coupled).
    pub speed_ratio: f64,
    /// Tractive force at the wheels, N.
    pub wheel_force_n: f64,
    /// Fuel rate, g/s.
    pub fuel_rate_gps: f64,
    /// The lock-up clutch is applied.
    pub locked: bool,
}

/// Halvings of the design tools' searches along a speed or a throttle (1e-14 of the range).
const SEARCH_BISECTIONS: usize = 48;

/// The forward view of the same car, for the design tools: steady points at a given driver
/// throttle, warm engine, level road unless a grade is given.
///
/// ```text
/// w_t = v i_S(g) / r_w
/// converter open:  T_e(u, w_e) - T_acc - T_pump = T_b(w_e, w_t)   solved for w_e on
///                                                                [max(w_t, w_min), w_max]
///                  F = (T_t - T_loss) i_S / r_w                  (ConverterSteady::solve)
/// lock-up applied: w_e = w_t,  F = (T_e - T_acc - T_pump - T_loss) i_S / r_w
/// ```
///
/// `T_loss` is the turbine-side spin and mesh loss at the torque the gear set carries. When the
/// engine cannot drive the converter at `w_e = w_t` (overrun) the point is a fluid coupling,
/// `w_e = w_t` (only the sign of the force matters there). The lock-up clutch counts as applied
/// when the schedule would apply it at that gear, speed and throttle.
impl QuasiCar {
    /// Vehicle speed at which the turbine in `gear` turns at `n_rpm`, m/s.
    pub fn speed_at_turbine_rpm(&self, gear: usize, n_rpm: f64) -> f64 {
        rpm_to_rad_s(n_rpm) * self.vehicle.params.wheel_radius_m / self.overall_ratio[gear - 1]
    }

    /// Road load at `speed_mps` on `grade_pct`, N (positive resists forward motion).
    pub fn road_force_n(&self, speed_mps: f64, grade_pct: f64) -> f64 {
        let f = self.vehicle.road_forces(speed_mps, grade_pct);
        f.drag_n + f.grade_n + f.rolling_n
    }

    /// Whether the car's lock-up schedule applies the clutch at this gear, speed and throttle.
    pub fn lockup_applied(&self, gear: usize, speed_mps: f64, throttle_pct: f64) -> bool {
        self.lockup.as_ref().is_some_and(|l| {
            gear >= l.min_gear
                && speed_mps >= l.engage_speed_mps[gear - 1]
                && throttle_pct <= l.max_throttle_pct
        })
    }

    /// The steady point in `gear` at `speed_mps` and `throttle_pct`, the lock-up clutch as
    /// the schedule has it.
    pub fn point_scheduled(
        &self,
        gear: usize,
        speed_mps: f64,
        throttle_pct: f64,
    ) -> OperatingPoint {
        let locked = self.lockup_applied(gear, speed_mps, throttle_pct);
        self.throttle_point(gear, speed_mps, throttle_pct, locked)
    }

    /// The steady point in `gear` at `speed_mps` and `throttle_pct`, the lock-up clutch
    /// applied or not as `locked` says.
    pub fn throttle_point(
        &self,
        gear: usize,
        speed_mps: f64,
        throttle_pct: f64,
        locked: bool,
    ) -> OperatingPoint {
        let i_s = self.overall_ratio[gear - 1];
        let r = self.vehicle.params.wheel_radius_m;
        let w_t = speed_mps.max(0.0) / r * i_s;
        let e = &self.engine;
        let operate = |w: f64| e.operate(throttle_pct, w, &mut Hint2d::default());
        // The engine's torque net of the crankshaft losses.
        let net = |w: f64, t: f64| {
            let (acc, pump) = self.engine_losses(w);
            t - acc - pump
        };
        let wheel = |t_in: f64| {
            let loss = match &self.losses {
                Some(l) => l.turbine_side_nm(w_t, t_in),
                None => 0.0,
            };
            (t_in - loss) * i_s / r
        };
        let coupled = |w_e: f64, locked: bool| {
            let (_, t, fuel) = operate(w_e);
            OperatingPoint {
                engine_speed_rpm: rad_s_to_rpm(w_e),
                engine_torque_nm: t,
                speed_ratio: 1.0,
                wheel_force_n: wheel(net(w_e, t)),
                fuel_rate_gps: fuel,
                locked,
            }
        };
        if locked {
            return coupled(w_t.clamp(e.w_min, e.w_max), true);
        }
        let lo = w_t.max(e.w_min);
        if lo >= e.w_max {
            return coupled(e.w_max, false);
        }
        let mut h = ConverterHints::default();
        let c = self.converter.solve(w_t, lo, e.w_max, &mut h, |p| {
            let w = p.pump_speed_rad_s;
            p.pump_nm - net(w, operate(w).1)
        });
        if c.pump_speed_rad_s <= lo && w_t >= e.w_min {
            let at_lo = self.converter.at(lo, w_t, &mut h);
            if at_lo.pump_nm - net(lo, operate(lo).1) >= 0.0 {
                // Overrun: the engine cannot drive the converter; taken as a coupling.
                return coupled(w_t, false);
            }
        }
        let (_, t, fuel) = operate(c.pump_speed_rad_s);
        OperatingPoint {
            engine_speed_rpm: rad_s_to_rpm(c.pump_speed_rad_s),
            engine_torque_nm: t,
            speed_ratio: c.speed_ratio,
            wheel_force_n: wheel(c.turbine_nm),
            fuel_rate_gps: fuel,
            locked: false,
        }
    }

    /// `v_lim(g, u, n)`: the lowest speed at which the steady engine speed in `gear` at
    /// `throttle_pct` reaches `n_rpm` (0 when it is there at rest), m/s.
    pub fn speed_at_engine_speed(&self, gear: usize, throttle_pct: f64, n_rpm: f64) -> f64 {
        let above = |v: f64| self.point_scheduled(gear, v, throttle_pct).engine_speed_rpm >= n_rpm;
        if above(0.0) {
            return 0.0;
        }
        // At this speed the turbine alone turns at n, and the engine never turns slower.
        let hi = self.speed_at_turbine_rpm(gear, n_rpm);
        if !above(hi) {
            return hi;
        }
        let m = crate::solver::bisect(
            |v| if above(v) { 1.0 } else { -1.0 },
            0.0,
            hi,
            SEARCH_BISECTIONS,
        );
        // The upper end of the last interval (above).
        m + hi * 2f64.powi(-(SEARCH_BISECTIONS as i32) - 1)
    }

    /// The throttle in `gear` at `speed_mps` that gives the wheel force `force_n`, or `None`
    /// when full throttle does not reach it.
    pub fn throttle_for_force(
        &self,
        gear: usize,
        speed_mps: f64,
        force_n: f64,
        locked: bool,
    ) -> Option<f64> {
        let f = |u: f64| {
            self.throttle_point(gear, speed_mps, u, locked)
                .wheel_force_n
        };
        if f(100.0) < force_n {
            return None;
        }
        if f(0.0) >= force_n {
            return Some(0.0);
        }
        let u = crate::solver::bisect(|u| f(u) - force_n, 0.0, 100.0, 30);
        // The upper end of the last interval (at least the force).
        Some(u + 100.0 * 2f64.powi(-31))
    }
}

#[cfg(test)]
mod tests;
