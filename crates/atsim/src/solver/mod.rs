//! Our own small Runge-Kutta and Rosenbrock integrators with event landing.
//!
//! Two explicit methods share one Butcher tableau, Dormand and Prince's 5(4) pair
//! ([`DORMAND_PRINCE`]):
//!
//! - [`SolverConfig::FixedDormandPrince`]: fixed step `h`, the fifth-order weights, no error
//!   control: Simulink's `ode5`. Six stages per step; the grid is `t = k h`.
//! - [`SolverConfig::AdaptiveDormandPrince`]: the embedded fourth-order solution estimates the
//!   local error `e = h sum_j (b_j - bhat_j) k_j`; a step is accepted when
//!   `sqrt(mean((e_i / (atol + rtol max(|y0_i|, |y1_i|)))^2)) <= 1`, and the next step is
//!   chosen by Hairer's PI controller (`h err^(-0.17) err_prev^(0.04)`, safety 0.9). First-same-as-last: the seventh stage of an accepted
//!   step is the first of the next unless an event invalidated it.
//!
//! One linearly implicit method is for the stiff compliant drivelines:
//!
//! - [`SolverConfig::Rosenbrock`]: the Rosenbrock-W method ROS34PW2 of Rang and Angermann
//!   ([`ROS34PW2`]), order 3 with an embedded order-2 error estimate, L-stable and stiffly
//!   accurate. Each step solves four linear systems with `W = I - gamma h J`. `J` is a
//!   forward-difference Jacobian over the first [`OdeSystem::FEEDBACK`] states only (the
//!   quadratures' columns are zero, so only the leading `FEEDBACK` x `FEEDBACK` block of `W` is
//!   factorised and the quadratures' rows are explicit), together with a forward-difference
//!   `df/dt`. Being a W-method, it keeps its order with an old Jacobian, but not its stability:
//!   `J` is formed after [`Stepper::invalidate`] (events, controller decisions), after a
//!   rejection with an old `J` and after an accepted step that cannot grow, and reused
//!   otherwise; `W` is refactorised every attempt. Error control as for the adaptive
//!   Dormand-Prince (same scaled RMS norm) with a PI controller for the order-2 estimate (`h
//!   err^(-0.7/3) err_prev^(0.4/3)`, safety 0.9). Dense output is the cubic Hermite
//!   interpolant of the step's end states and derivatives (third order, like the method).
//!   Four right-hand sides per step (the end derivative is the next step's first stage) plus
//!   `FEEDBACK + 1` per Jacobian.
//!
//! [`Stepper::step`] advances by one accepted step but never past the limit it is given, and says
//! whether it landed on it ([`StepEnd`]): the caller lands exactly on input breakpoints by
//! passing them as limits. [`Stepper::dense`] evaluates Hairer's fourth-order continuous
//! extension inside the last step, for output samples and controller ticks between steps;
//! [`Stepper::truncate`] cuts the step at a located event or a deciding tick and keeps the
//! extension for the times before it.
//!
//! A system may limit its states (a limited integrator): [`OdeSystem::limit`] is applied to every
//! stage state and to the state after every step.

// Index loops over states and stages read like the formulas they implement.
#![allow(clippy::needless_range_loop)]

use serde::{Deserialize, Serialize};

use crate::error::{within, ParamError};

/// A system of ordinary differential equations `dy/dt = f(t, y)` with `N` states.
pub trait OdeSystem<const N: usize> {
    /// The right-hand side reads only the first `FEEDBACK` states; the others are quadratures
    /// (integrals of outputs, such as energies), whose stage values need not be formed.
    const FEEDBACK: usize = N;
    /// The feedback states this instance uses, `<= FEEDBACK` (default all): states
    /// `feedback()..FEEDBACK` are then unused (their derivatives are zero) and treated as
    /// quadratures.
    fn feedback(&self) -> usize {
        Self::FEEDBACK
    }
    /// How many states the RMS error norm averages over (default all; a system with states
    /// that stay zero may leave them out, so that adding an unused state changes no step).
    fn norm_states(&self) -> usize {
        N
    }
    /// The stages of one fixed step of `h` from `(t, y)`, specialised by the system (default:
    /// not specialised, `false`, and the generic stages run). A system that returns `true` has
    /// done the generic arithmetic bit for bit on the states it integrates (the others must
    /// have zero derivatives and keep their values): `k[0] = f(t, y)` unless `k0_valid`,
    /// `k[1..6]` at the limited stage states, and `y1` (holding `y` on entry) set to the
    /// propagated state before [`OdeSystem::limit`].
    fn fixed_stages(
        &mut self,
        _t: f64,
        _h: f64,
        _y: &[f64; N],
        _k: &mut [[f64; N]; 7],
        _k0_valid: bool,
        _y1: &mut [f64; N],
    ) -> bool {
        false
    }
    /// Writes `f(t, y)` into `dy`.
    fn rhs(&mut self, t: f64, y: &[f64; N], dy: &mut [f64; N]);
    /// Projects a state into its admissible set (default: nothing).
    fn limit(&self, _y: &mut [f64; N]) {}
    /// Called when a step is accepted, with the propagated state before and after
    /// [`OdeSystem::limit`] (for accounting what the limit took away).
    fn on_accept(&mut self, _raw: &[f64; N], _limited: &[f64; N]) {}
}

/// An explicit Runge-Kutta tableau with an embedded error estimate.
#[derive(Debug, Clone, Copy)]
pub struct Tableau<const S: usize> {
    /// Nodes `c_i`.
    pub c: [f64; S],
    /// Coefficients `a_ij` (lower triangular).
    pub a: [[f64; S]; S],
    /// Weights of the propagated solution.
    pub b: [f64; S],
    /// Weights of the embedded solution.
    pub b_hat: [f64; S],
    /// Order of the propagated solution.
    pub order: u32,
}

/// Dormand-Prince 5(4), J. R. Dormand and P. J. Prince, J. Comp. Appl. Math. 6 (1980).
pub const DORMAND_PRINCE: Tableau<7> = Tableau {
    c: [0.0, 1.0 / 5.0, 3.0 / 10.0, 4.0 / 5.0, 8.0 / 9.0, 1.0, 1.0],
    a: [
        [0.0; 7],
        [1.0 / 5.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        [3.0 / 40.0, 9.0 / 40.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        [44.0 / 45.0, -56.0 / 15.0, 32.0 / 9.0, 0.0, 0.0, 0.0, 0.0],
        [
            19372.0 / 6561.0,
            -25360.0 / 2187.0,
            64448.0 / 6561.0,
            -212.0 / 729.0,
            0.0,
            0.0,
            0.0,
        ],
        [
            9017.0 / 3168.0,
            -355.0 / 33.0,
            46732.0 / 5247.0,
            49.0 / 176.0,
            -5103.0 / 18656.0,
            0.0,
            0.0,
        ],
        [
            35.0 / 384.0,
            0.0,
            500.0 / 1113.0,
            125.0 / 192.0,
            -2187.0 / 6784.0,
            11.0 / 84.0,
            0.0,
        ],
    ],
    b: [
        35.0 / 384.0,
        0.0,
        500.0 / 1113.0,
        125.0 / 192.0,
        -2187.0 / 6784.0,
        11.0 / 84.0,
        0.0,
    ],
    b_hat: [
        5179.0 / 57600.0,
        0.0,
        7571.0 / 16695.0,
        393.0 / 640.0,
        -92097.0 / 339200.0,
        187.0 / 2100.0,
        1.0 / 40.0,
    ],
    order: 5,
};

/// Hairer's dense-output coefficients for Dormand-Prince 5(4) (stage 2 has none).
const DENSE: [f64; 7] = [
    -12715105075.0 / 11282082432.0,
    0.0,
    87487479700.0 / 32700410799.0,
    -10690763975.0 / 1880347072.0,
    701980252875.0 / 199316789632.0,
    -1453857185.0 / 822651844.0,
    69997945.0 / 29380423.0,
];

/// A Rosenbrock (W-) method in Hairer and Wanner's form: with `W = I - gamma h J`,
/// `W k_i = h f(t + c_i h, y + sum_j a_ij k_j) + h J sum_j g_ij k_j + h^2 d_i df/dt`, and
/// `y1 = y + sum_i b_i k_i`.
#[derive(Debug, Clone, Copy)]
pub struct RosenbrockTableau<const S: usize> {
    /// Diagonal coefficient `gamma`.
    pub gamma: f64,
    /// Coefficients `a_ij` of the stage states (strictly lower triangular).
    pub a: [[f64; S]; S],
    /// Off-diagonal coefficients `gamma_ij` of the Jacobian coupling (strictly lower triangular).
    pub g: [[f64; S]; S],
    /// Nodes `c_i = sum_j a_ij`.
    pub c: [f64; S],
    /// Time-derivative coefficients `d_i = gamma + sum_j gamma_ij`.
    pub d: [f64; S],
    /// Weights of the propagated solution.
    pub b: [f64; S],
    /// Weights of the embedded solution.
    pub b_hat: [f64; S],
    /// Order of the propagated solution.
    pub order: u32,
}

const R_G: f64 = 4.358_665_215_084_59e-1;
const R_A21: f64 = 8.717_330_430_169_18e-1;
const R_A31: f64 = 8.445_706_001_536_942e-1;
const R_A32: f64 = -1.129_906_423_639_798e-1;
const R_G21: f64 = -8.717_330_430_169_18e-1;
const R_G31: f64 = -9.033_805_701_304_408e-1;
const R_G32: f64 = 5.418_067_238_809_532_6e-2;
const R_G41: f64 = 2.421_238_070_609_534_6e-1;
const R_G42: f64 = -1.223_250_583_904_514_7;
const R_G43: f64 = 5.452_602_553_351_021e-1;

/// ROS34PW2, J. Rang and L. Angermann, "New Rosenbrock W-methods of order 3 for partial
/// differential algebraic equations of index 1", BIT Numer. Math. 45 (2005) 761-787 (the
/// coefficients as published there, 17 digits): four stages, order 3 with an embedded order-2
/// solution, L-stable, stiffly accurate (`b_i = a_4i + gamma_4i`, `c_4 = 1`, `d_4 = 0`),
/// constructed as a W-method (tolerant of an approximate Jacobian; our tests check the order
/// with the exact finite-difference Jacobian only).
pub const ROS34PW2: RosenbrockTableau<4> = RosenbrockTableau {
    gamma: R_G,
    a: [
        [0.0; 4],
        [R_A21, 0.0, 0.0, 0.0],
        [R_A31, R_A32, 0.0, 0.0],
        [0.0, 0.0, 1.0, 0.0],
    ],
    g: [
        [0.0; 4],
        [R_G21, 0.0, 0.0, 0.0],
        [R_G31, R_G32, 0.0, 0.0],
        [R_G41, R_G42, R_G43, 0.0],
    ],
    c: [0.0, R_A21, R_A31 + R_A32, 1.0],
    d: [R_G, R_G + R_G21, R_G + R_G31 + R_G32, 0.0],
    b: [R_G41, R_G42, 1.0 + R_G43, R_G],
    b_hat: [
        3.781_090_314_581_937e-1,
        -9.604_229_221_242_318e-2,
        0.5,
        2.179_332_607_542_295e-1,
    ],
    order: 3,
};

/// Integration method and its settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields, tag = "method")]
pub enum SolverConfig {
    /// Fixed-step Dormand-Prince fifth order (Simulink's ode5).
    FixedDormandPrince {
        /// Step, s.
        step_s: f64,
    },
    /// Adaptive Dormand-Prince 5(4) with error control.
    AdaptiveDormandPrince {
        /// Relative tolerance.
        rtol: f64,
        /// Absolute tolerance.
        atol: f64,
        /// First step tried, s.
        initial_step_s: f64,
        /// Largest step, s.
        max_step_s: f64,
        /// Smallest step before giving up, s.
        min_step_s: f64,
    },
    /// Adaptive linearly implicit Rosenbrock-W method ROS34PW2, order 3(2), L-stable.
    Rosenbrock {
        /// Relative tolerance.
        rtol: f64,
        /// Absolute tolerance.
        atol: f64,
        /// First step tried, s.
        initial_step_s: f64,
        /// Largest step, s.
        max_step_s: f64,
        /// Smallest step before giving up, s.
        min_step_s: f64,
    },
}

/// Loosest tolerance a solver accepts: beyond it the error control controls nothing
/// (`rtol = 1000` gave -24 361 km/h).
pub const MAX_TOLERANCE: f64 = 0.1;
/// Smallest fixed step and smallest `max_step_s`, s: a finer step is a hang, not a result.
pub const MIN_STEP_S: f64 = 1e-5;
/// Largest fixed step, s.
pub const MAX_FIXED_STEP_S: f64 = 1.0;
/// Largest adaptive step, s.
pub const MAX_STEP_S: f64 = 100.0;

impl SolverConfig {
    /// Checks every rule: tolerances within (0, [`MAX_TOLERANCE`]] (relative at least 1e-12),
    /// a fixed step within [`MIN_STEP_S`]..=[`MAX_FIXED_STEP_S`], adaptive steps at most
    /// [`MAX_STEP_S`] and `min_step_s <= max_step_s`.
    pub fn validate(&self) -> Result<(), ParamError> {
        match *self {
            SolverConfig::FixedDormandPrince { step_s } => {
                within("step_s", step_s, MIN_STEP_S, MAX_FIXED_STEP_S, "s")
            }
            SolverConfig::AdaptiveDormandPrince {
                rtol,
                atol,
                initial_step_s,
                max_step_s,
                min_step_s,
            }
            | SolverConfig::Rosenbrock {
                rtol,
                atol,
                initial_step_s,
                max_step_s,
                min_step_s,
            } => {
                within("rtol", rtol, 1e-12, MAX_TOLERANCE, "a relative tolerance")?;
                within("atol", atol, 1e-15, MAX_TOLERANCE, "an absolute tolerance")?;
                within("max_step_s", max_step_s, MIN_STEP_S, MAX_STEP_S, "s")?;
                within("initial_step_s", initial_step_s, 1e-15, MAX_STEP_S, "s")?;
                within("min_step_s", min_step_s, 1e-15, MAX_STEP_S, "s")?;
                if min_step_s > max_step_s {
                    return Err(ParamError::new(
                        "min_step_s",
                        min_step_s,
                        format!("must not exceed max_step_s ({max_step_s})"),
                    ));
                }
                Ok(())
            }
        }
    }

    /// Checks only that every setting is a finite number greater than 0 and
    /// `min_step_s <= max_step_s`: what the stepper needs to run at all.
    pub fn validate_numbers(&self) -> Result<(), ParamError> {
        let p = crate::error::positive;
        match *self {
            SolverConfig::FixedDormandPrince { step_s } => p("step_s", step_s),
            SolverConfig::AdaptiveDormandPrince {
                rtol,
                atol,
                initial_step_s,
                max_step_s,
                min_step_s,
            }
            | SolverConfig::Rosenbrock {
                rtol,
                atol,
                initial_step_s,
                max_step_s,
                min_step_s,
            } => {
                p("rtol", rtol)?;
                p("atol", atol)?;
                p("initial_step_s", initial_step_s)?;
                p("max_step_s", max_step_s)?;
                p("min_step_s", min_step_s)?;
                if min_step_s > max_step_s {
                    return Err(ParamError::new(
                        "min_step_s",
                        min_step_s,
                        format!("must not exceed max_step_s ({max_step_s})"),
                    ));
                }
                Ok(())
            }
        }
    }

    /// The method chooses its steps (error control): such a method should land on every
    /// breakpoint of its inputs, kinks included.
    pub fn is_adaptive(&self) -> bool {
        !matches!(self, SolverConfig::FixedDormandPrince { .. })
    }
}

/// Why a call to [`Stepper::step`] returned.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StepEnd {
    /// One step taken; the limit is still ahead.
    Advanced,
    /// The step landed exactly on the limit.
    ReachedLimit,
}

/// The integration failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SolverError {
    /// The adaptive step fell below `min_step_s`.
    #[error("step size {h_s:e} s fell below the minimum at t = {t_s} s (the problem is too stiff or discontinuous for the tolerances)")]
    StepSizeUnderflow {
        /// Time, s.
        t_s: f64,
        /// Step tried, s.
        h_s: f64,
    },
    /// A state became NaN or infinite.
    #[error("state {index} became {value} at t = {t_s} s")]
    NonFinite {
        /// Time, s.
        t_s: f64,
        /// State index.
        index: usize,
        /// The value.
        value: f64,
    },
}

/// Counters of the work done.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SolverStats {
    /// Accepted steps.
    pub steps: u64,
    /// Rejected step attempts.
    pub rejected: u64,
    /// Right-hand-side evaluations.
    pub rhs_evals: u64,
}

/// Integrates an [`OdeSystem`] step by step.
#[derive(Debug, Clone)]
pub struct Stepper<const N: usize> {
    cfg: SolverConfig,
    t: f64,
    y: [f64; N],
    k: [[f64; N]; 7],
    /// `k[0] == f(t, y)` is valid.
    k1_valid: bool,
    /// `k[6] == f(t, y)` is valid and becomes `k[0]` at the next step (first same as last).
    fsal: bool,
    /// `k[6] == f(t_prev + h_prev, y)` is valid (for dense output).
    k7_valid: bool,
    /// `k[6]` was given by the caller ([`Stepper::supply_end_derivative`]) and is counted as
    /// a right-hand-side evaluation where the stepper would have evaluated it.
    k7_supplied: bool,
    t_prev: f64,
    h_prev: f64,
    y_prev: [f64; N],
    /// State at the end of the last step (`t_prev + h_prev`): the continuous extension's end,
    /// kept when the step is cut short or the state is changed afterwards.
    y_end: [f64; N],
    /// `(t, y)` is still the last step's end, untouched.
    at_end: bool,
    /// Propagated state of the last attempt before the limit was applied.
    y_raw: [f64; N],
    h: f64,
    /// Error of the last accepted step (PI controller).
    err_old: f64,
    grid_origin: f64,
    grid_k: u64,
    /// The last fixed step ended on the grid.
    last_on_grid: bool,
    /// Rosenbrock: finite-difference Jacobian by columns, `jac[j][n] = df_n/dy_j`, for the
    /// feedback states `j < FEEDBACK` (the quadratures' columns are zero).
    jac: [[f64; N]; N],
    /// Rosenbrock: finite-difference `df/dt` at the Jacobian's point.
    dfdt: [f64; N],
    /// `jac` and `dfdt` may be used (a W-method tolerates their age).
    jac_valid: bool,
    /// `jac` was formed at the current `(t, y)` (recomputing it after a rejection is useless).
    jac_fresh: bool,
    stats: SolverStats,
}

/// LU factorisation with partial pivoting of the leading `m` x `m` block of `a` (row-major),
/// in place (the diagonal holds the reciprocals of `U`'s); false when it is singular.
fn lu_factor<const N: usize>(a: &mut [[f64; N]; N], piv: &mut [usize; N], m: usize) -> bool {
    for k in 0..m {
        let mut p = k;
        for r in k + 1..m {
            if a[r][k].abs() > a[p][k].abs() {
                p = r;
            }
        }
        piv[k] = p;
        if a[p][k] == 0.0 || !a[p][k].is_finite() {
            return false;
        }
        if p != k {
            a.swap(p, k);
        }
        let inv = 1.0 / a[k][k];
        // The diagonal keeps the pivot's reciprocal: the solves multiply.
        a[k][k] = inv;
        for r in k + 1..m {
            let l = a[r][k] * inv;
            a[r][k] = l;
            if l != 0.0 {
                for c in k + 1..m {
                    a[r][c] -= l * a[k][c];
                }
            }
        }
    }
    true
}

/// Solves with the factors of [`lu_factor`]: `x` holds the right-hand side in its first `m`
/// entries and receives the solution there.
fn lu_solve<const N: usize>(a: &[[f64; N]; N], piv: &[usize; N], m: usize, x: &mut [f64; N]) {
    // The factorisation swapped whole rows (multipliers included): permute first.
    for k in 0..m {
        x.swap(k, piv[k]);
    }
    for k in 0..m {
        for r in k + 1..m {
            x[r] -= a[r][k] * x[k];
        }
    }
    for k in (0..m).rev() {
        let mut acc = x[k];
        for c in k + 1..m {
            acc -= a[k][c] * x[c];
        }
        x[k] = acc * a[k][k];
    }
}

impl<const N: usize> Stepper<N> {
    /// A stepper at `(t0, y0)`; the fixed-step grid starts at `t0`.
    ///
    /// The stepper itself needs only positive, finite settings ([`SolverConfig::validate_numbers`]);
    /// a car's solver table is held to the sane bounds of [`SolverConfig::validate`].
    pub fn new(cfg: SolverConfig, t0: f64, y0: [f64; N]) -> Result<Self, ParamError> {
        cfg.validate_numbers()?;
        let h = match cfg {
            SolverConfig::FixedDormandPrince { step_s } => step_s,
            SolverConfig::AdaptiveDormandPrince {
                initial_step_s,
                max_step_s,
                ..
            }
            | SolverConfig::Rosenbrock {
                initial_step_s,
                max_step_s,
                ..
            } => initial_step_s.min(max_step_s),
        };
        Ok(Stepper {
            cfg,
            t: t0,
            y: y0,
            k: [[0.0; N]; 7],
            k1_valid: false,
            fsal: false,
            k7_valid: false,
            k7_supplied: false,
            t_prev: t0,
            h_prev: 0.0,
            y_prev: y0,
            y_end: y0,
            at_end: false,
            y_raw: y0,
            h,
            err_old: 1e-4,
            grid_origin: t0,
            grid_k: 0,
            last_on_grid: false,
            jac: [[0.0; N]; N],
            dfdt: [0.0; N],
            jac_valid: false,
            jac_fresh: false,
            stats: SolverStats::default(),
        })
    }

    /// Current time.
    pub fn t(&self) -> f64 {
        self.t
    }

    /// Current state.
    pub fn y(&self) -> &[f64; N] {
        &self.y
    }

    /// Work counters.
    pub fn stats(&self) -> SolverStats {
        self.stats
    }

    /// Time and state at the start of the last step.
    pub fn previous(&self) -> (f64, &[f64; N]) {
        (self.t_prev, &self.y_prev)
    }

    /// Cuts the last step short at `t` (inside it), e.g. at a located state event: the state
    /// becomes the continuous extension's value there and cached derivatives are forgotten.
    /// The continuous extension stays that of the whole step, so [`Stepper::dense`] still
    /// serves times before `t`.
    pub fn truncate<S: OdeSystem<N>>(&mut self, sys: &mut S, t: f64) {
        if t >= self.t || self.h_prev == 0.0 {
            return;
        }
        let y = self.dense(sys, t);
        if self.last_on_grid && self.grid_k > 0 {
            self.grid_k -= 1;
        }
        self.last_on_grid = false;
        self.y = y;
        self.t = t;
        self.invalidate();
    }

    /// Replaces the state after a discrete change (and forgets cached derivatives).
    pub fn set_state(&mut self, y: [f64; N]) {
        self.y = y;
        self.invalidate();
    }

    /// Forgets cached derivatives: call when the system changed discretely (an event). The
    /// last step's continuous extension is kept for times before the present.
    pub fn invalidate(&mut self) {
        self.k1_valid = false;
        self.fsal = false;
        self.at_end = false;
        self.jac_valid = false;
        self.jac_fresh = false;
    }

    /// Gives the derivative `dy = f(t, y)` at the last step's end, computed by the caller (an
    /// output sample there): the continuous extension and the next step use it instead of
    /// evaluating it again. Ignored unless `(t, y)` is still that end, untouched, and the
    /// derivative is not known yet. Counted as an evaluation where one would have been made, so
    /// the statistics do not change.
    pub fn supply_end_derivative(&mut self, t: f64, dy: &[f64; N]) {
        if self.at_end && !self.k7_valid && t == self.t && self.h_prev != 0.0 {
            self.k[6] = *dy;
            self.k7_valid = true;
            self.k7_supplied = true;
        }
    }

    fn stage_state<S: OdeSystem<N>>(&self, sys: &S, i: usize, h: f64, out: &mut [f64; N]) {
        let a = &DORMAND_PRINCE.a[i];
        for n in 0..sys.feedback().min(N) {
            let mut acc = 0.0;
            for (j, aij) in a.iter().enumerate().take(i) {
                acc += aij * self.k[j][n];
            }
            out[n] = self.y[n] + h * acc;
        }
        sys.limit(out);
    }

    /// Computes stages 2..=6 (and 7 when `seventh`) for step `h`; the propagated state goes to
    /// `y1`.
    fn stages<S: OdeSystem<N>>(&mut self, sys: &mut S, h: f64, y1: &mut [f64; N], seventh: bool) {
        if self.fsal {
            self.k[0] = self.k[6];
            self.fsal = false;
            self.k1_valid = true;
        }
        if !self.k1_valid {
            let mut k0 = [0.0; N];
            sys.rhs(self.t, &self.y, &mut k0);
            self.k[0] = k0;
            self.stats.rhs_evals += 1;
            self.k1_valid = true;
        }
        let mut ys = self.y;
        for i in 1..6 {
            self.stage_state(sys, i, h, &mut ys);
            let mut ki = [0.0; N];
            sys.rhs(self.t + DORMAND_PRINCE.c[i] * h, &ys, &mut ki);
            self.k[i] = ki;
        }
        self.stats.rhs_evals += 5;
        let b = &DORMAND_PRINCE.b;
        for n in 0..N {
            y1[n] = self.y[n]
                + h * (b[0] * self.k[0][n]
                    + b[2] * self.k[2][n]
                    + b[3] * self.k[3][n]
                    + b[4] * self.k[4][n]
                    + b[5] * self.k[5][n]);
        }
        self.y_raw = *y1;
        sys.limit(y1);
        if seventh {
            let mut k6 = [0.0; N];
            sys.rhs(self.t + h, y1, &mut k6);
            self.k[6] = k6;
            self.stats.rhs_evals += 1;
        }
    }

    fn accept<S: OdeSystem<N>>(
        &mut self,
        sys: &mut S,
        t_new: f64,
        h: f64,
        y1: [f64; N],
    ) -> Result<(), SolverError> {
        // A value is NaN or infinite when its exponent bits are all set: the largest exponent
        // field (a vectorisable reduction) says whether any is, before the search for which.
        const EXPONENT: u64 = 0x7ff0_0000_0000_0000;
        let widest = y1.iter().fold(0, |m, v| m.max(v.to_bits() & EXPONENT));
        if widest == EXPONENT {
            if let Some(index) = y1.iter().position(|v| !v.is_finite()) {
                return Err(SolverError::NonFinite {
                    t_s: t_new,
                    index,
                    value: y1[index],
                });
            }
        }
        sys.on_accept(&self.y_raw, &y1);
        self.y_prev = self.y;
        self.t_prev = self.t;
        self.h_prev = h;
        self.y = y1;
        self.y_end = y1;
        self.at_end = true;
        self.t = t_new;
        self.stats.steps += 1;
        Ok(())
    }

    /// Accepts an adaptive step of `h_try` with error `err`: remembers the error for the PI
    /// controller and the next step `next_h` (what the controller wants, even when a landing
    /// shortened this one), and says whether the step landed on `t_limit`.
    #[allow(clippy::too_many_arguments)]
    fn accept_adaptive<S: OdeSystem<N>>(
        &mut self,
        sys: &mut S,
        err: f64,
        next_h: f64,
        h_try: f64,
        landing: bool,
        t_limit: f64,
        y1: [f64; N],
    ) -> Result<StepEnd, SolverError> {
        self.err_old = err.max(1e-4);
        self.h = next_h;
        let t_new = if landing { t_limit } else { self.t + h_try };
        self.accept(sys, t_new, h_try, y1)?;
        Ok(if landing {
            StepEnd::ReachedLimit
        } else {
            StepEnd::Advanced
        })
    }

    /// Takes one step, not beyond `t_limit` (which must be ahead of the current time).
    pub fn step<S: OdeSystem<N>>(
        &mut self,
        sys: &mut S,
        t_limit: f64,
    ) -> Result<StepEnd, SolverError> {
        match self.cfg {
            SolverConfig::FixedDormandPrince { step_s } => {
                let tol = 1e-7 * step_s;
                let next_grid = self.grid_origin + (self.grid_k + 1) as f64 * step_s;
                let (t_new, on_grid) = if t_limit < next_grid - tol {
                    (t_limit, false)
                } else if t_limit <= next_grid + tol {
                    (t_limit, true)
                } else {
                    (next_grid, true)
                };
                let h = t_new - self.t;
                let mut y1 = self.y;
                if self.k7_supplied && self.at_end {
                    // The caller's derivative at the step's start (see `supply_end_derivative`).
                    self.k7_supplied = false;
                    self.fsal = true;
                    self.stats.rhs_evals += 1;
                }
                if self.fsal {
                    self.k[0] = self.k[6];
                    self.fsal = false;
                    self.k1_valid = true;
                }
                if sys.fixed_stages(self.t, h, &self.y, &mut self.k, self.k1_valid, &mut y1) {
                    self.stats.rhs_evals += if self.k1_valid { 5 } else { 6 };
                    self.y_raw = y1;
                    sys.limit(&mut y1);
                } else {
                    self.stages(sys, h, &mut y1, false);
                }
                self.accept(sys, t_new, h, y1)?;
                self.k1_valid = false;
                self.fsal = false;
                self.k7_valid = false;
                self.k7_supplied = false;
                if on_grid {
                    self.grid_k += 1;
                }
                self.last_on_grid = on_grid;
                Ok(if t_new == t_limit {
                    StepEnd::ReachedLimit
                } else {
                    StepEnd::Advanced
                })
            }
            SolverConfig::AdaptiveDormandPrince {
                rtol,
                atol,
                max_step_s,
                min_step_s,
                ..
            } => {
                let remaining = t_limit - self.t;
                let mut h = self.h.min(max_step_s);
                loop {
                    let landing =
                        h >= remaining * (1.0 - 1e-9) || remaining - h < 0.01 * min_step_s;
                    let h_try = if landing { remaining } else { h };
                    let mut y1 = [0.0; N];
                    self.stages(sys, h_try, &mut y1, true);
                    let d = &DORMAND_PRINCE;
                    let mut sum = 0.0;
                    for n in 0..N {
                        let mut e = 0.0;
                        for j in 0..7 {
                            e += (d.b[j] - d.b_hat[j]) * self.k[j][n];
                        }
                        let sc = atol + rtol * self.y[n].abs().max(y1[n].abs());
                        let r = h_try * e / sc;
                        sum += r * r;
                    }
                    let err = (sum / sys.norm_states() as f64).sqrt();
                    // Hairer's PI step-size control (dopri5: beta = 0.04, safety 0.9).
                    let fac11 = if err.is_finite() {
                        err.powf(0.17)
                    } else {
                        f64::INFINITY
                    };
                    if err <= 1.0 {
                        let fac = (fac11 / self.err_old.powf(0.04) / 0.9).clamp(0.2, 10.0);
                        self.k1_valid = false;
                        self.fsal = true;
                        self.k7_valid = true;
                        let next = (h.max(h_try) / fac).min(max_step_s);
                        return self.accept_adaptive(sys, err, next, h_try, landing, t_limit, y1);
                    }
                    self.stats.rejected += 1;
                    let fac = (fac11 / 0.9).clamp(1.0, 5.0);
                    h = h_try / fac;
                    if h < min_step_s {
                        return Err(SolverError::StepSizeUnderflow {
                            t_s: self.t,
                            h_s: h,
                        });
                    }
                }
            }
            SolverConfig::Rosenbrock {
                rtol,
                atol,
                max_step_s,
                min_step_s,
                ..
            } => self.step_rosenbrock(sys, t_limit, rtol, atol, max_step_s, min_step_s),
        }
    }

    /// Makes `k[0] = f(t, y)` valid (from the cached end-of-step derivative when there is one).
    fn ensure_f0<S: OdeSystem<N>>(&mut self, sys: &mut S) {
        if self.fsal {
            self.k[0] = self.k[6];
            self.fsal = false;
            self.k1_valid = true;
        }
        if !self.k1_valid {
            let mut k0 = [0.0; N];
            sys.rhs(self.t, &self.y, &mut k0);
            self.k[0] = k0;
            self.stats.rhs_evals += 1;
            self.k1_valid = true;
        }
    }

    /// Forms the Jacobian's feedback columns and `df/dt` by forward differences at `(t, y)`
    /// (`k[0]` must hold `f(t, y)`); perturbed states are limited like stage states, so this is
    /// the Jacobian of the limited system. `dt_max` keeps the time difference inside the segment.
    fn jacobian<S: OdeSystem<N>>(&mut self, sys: &mut S, dt_max: f64) {
        let f0 = self.k[0];
        let mut f = [0.0; N];
        for j in 0..sys.feedback().min(N) {
            // Hairer and Wanner's RODAS increment.
            let delta = (f64::EPSILON * self.y[j].abs().max(1e-5)).sqrt();
            let mut yp = self.y;
            yp[j] += delta;
            sys.limit(&mut yp);
            sys.rhs(self.t, &yp, &mut f);
            for n in 0..N {
                self.jac[j][n] = (f[n] - f0[n]) / delta;
            }
        }
        let mut dt = f64::EPSILON.sqrt() * self.t.abs().max(1.0);
        if dt_max > 0.0 {
            dt = dt.min(dt_max);
        }
        sys.rhs(self.t + dt, &self.y, &mut f);
        for n in 0..N {
            self.dfdt[n] = (f[n] - f0[n]) / dt;
        }
        self.stats.rhs_evals += sys.feedback().min(N) as u64 + 1;
        self.jac_valid = true;
        self.jac_fresh = true;
    }

    /// One attempt of ROS34PW2 with step `h` from `(t, y)`: the stages go to `k[1..=4]`, the
    /// propagated (limited) state to `y1`; returns the scaled RMS error, infinite when the
    /// iteration matrix is singular.
    fn rosenbrock_attempt<S: OdeSystem<N>>(
        &mut self,
        sys: &mut S,
        h: f64,
        rtol: f64,
        atol: f64,
        y1: &mut [f64; N],
    ) -> f64 {
        let m = sys.feedback().min(N);
        let r = &ROS34PW2;
        let gh = r.gamma * h;
        // W = I - gamma h J: its feedback block is factorised; the quadratures' rows are then
        // explicit (their columns of J are zero).
        let mut w = [[0.0; N]; N];
        for row in 0..m {
            for col in 0..m {
                w[row][col] = -gh * self.jac[col][row];
            }
            w[row][row] += 1.0;
        }
        let mut piv = [0usize; N];
        if !lu_factor(&mut w, &mut piv, m) {
            return f64::INFINITY;
        }
        let mut ys = self.y;
        let mut fi = [0.0; N];
        for i in 0..4 {
            if i == 0 {
                fi = self.k[0];
            } else {
                for n in 0..m {
                    let mut acc = 0.0;
                    for j in 0..i {
                        acc += r.a[i][j] * self.k[1 + j][n];
                    }
                    ys[n] = self.y[n] + acc;
                }
                sys.limit(&mut ys);
                sys.rhs(self.t + r.c[i] * h, &ys, &mut fi);
                self.stats.rhs_evals += 1;
            }
            // g = sum_j gamma_ij k_j over the feedback states (J's other columns are zero).
            let mut g = [0.0; N];
            for j in 0..i {
                for n in 0..m {
                    g[n] += r.g[i][j] * self.k[1 + j][n];
                }
            }
            let hd = h * h * r.d[i];
            let mut x = [0.0; N];
            for n in 0..N {
                let mut jg = 0.0;
                for c in 0..m {
                    jg += self.jac[c][n] * g[c];
                }
                x[n] = h * (fi[n] + jg) + hd * self.dfdt[n];
            }
            lu_solve(&w, &piv, m, &mut x);
            for n in m..N {
                let mut jk = 0.0;
                for c in 0..m {
                    jk += self.jac[c][n] * x[c];
                }
                x[n] += gh * jk;
            }
            self.k[1 + i] = x;
        }
        let mut sum = 0.0;
        for n in 0..N {
            let mut acc = 0.0;
            let mut e = 0.0;
            for i in 0..4 {
                acc += r.b[i] * self.k[1 + i][n];
                e += (r.b[i] - r.b_hat[i]) * self.k[1 + i][n];
            }
            y1[n] = self.y[n] + acc;
            let sc = atol + rtol * self.y[n].abs().max(y1[n].abs());
            let q = e / sc;
            sum += q * q;
        }
        self.y_raw = *y1;
        sys.limit(y1);
        let err = (sum / sys.norm_states() as f64).sqrt();
        if err.is_finite() {
            err
        } else {
            f64::INFINITY
        }
    }

    fn step_rosenbrock<S: OdeSystem<N>>(
        &mut self,
        sys: &mut S,
        t_limit: f64,
        rtol: f64,
        atol: f64,
        max_step_s: f64,
        min_step_s: f64,
    ) -> Result<StepEnd, SolverError> {
        let remaining = t_limit - self.t;
        let mut h = self.h.min(max_step_s);
        self.ensure_f0(sys);
        loop {
            let landing = h >= remaining * (1.0 - 1e-9) || remaining - h < 0.01 * min_step_s;
            let h_try = if landing { remaining } else { h };
            if !self.jac_valid {
                self.jacobian(sys, 0.5 * remaining);
            }
            let mut y1 = [0.0; N];
            let err = self.rosenbrock_attempt(sys, h_try, rtol, atol, &mut y1);
            // Error estimate of order 2: exponent 1/3; PI control (0.7/3, 0.4/3), safety 0.9.
            if err <= 1.0 {
                let fac = (err.max(1e-10).powf(0.7 / 3.0) / self.err_old.powf(0.4 / 3.0) / 0.9)
                    .clamp(1.0 / 6.0, 5.0);
                self.k1_valid = false;
                self.fsal = false;
                self.k7_valid = false;
                self.jac_fresh = false;
                let next = (h.max(h_try) / fac).min(max_step_s);
                if next < 1.2 * h_try && next < max_step_s {
                    // The step cannot grow: an old Jacobian may be what holds it back (a
                    // W-method keeps its order with any J, not its stability), so form it anew.
                    self.jac_valid = false;
                }
                return self.accept_adaptive(sys, err, next, h_try, landing, t_limit, y1);
            }
            self.stats.rejected += 1;
            if !self.jac_fresh {
                self.jac_valid = false;
            }
            let fac = if err.is_finite() {
                (err.powf(1.0 / 3.0) / 0.9).clamp(1.0, 5.0)
            } else {
                5.0
            };
            h = h_try / fac;
            if h < min_step_s {
                return Err(SolverError::StepSizeUnderflow {
                    t_s: self.t,
                    h_s: h,
                });
            }
        }
    }

    /// Makes `k[6]` the derivative at the last step's end (fixed-step mode computes it only
    /// when an output needs it; `k[0..6]` still belong to the last step).
    fn ensure_end_derivative<S: OdeSystem<N>>(&mut self, sys: &mut S) {
        if self.k7_supplied {
            self.k7_supplied = false;
            self.stats.rhs_evals += 1;
            self.fsal = self.at_end;
        }
        if !self.k7_valid {
            let mut k6 = [0.0; N];
            sys.rhs(self.t_prev + self.h_prev, &self.y_end, &mut k6);
            self.stats.rhs_evals += 1;
            self.k[6] = k6;
            self.k7_valid = true;
            // The next step starts from it only if nothing changed since.
            self.fsal = self.at_end;
        }
    }

    /// The state at `t` inside the last step (`t_prev <= t <= t`), by the continuous extension.
    pub fn dense<S: OdeSystem<N>>(&mut self, sys: &mut S, t: f64) -> [f64; N] {
        if self.h_prev == 0.0 || t >= self.t {
            return self.y;
        }
        let h = self.h_prev;
        if let SolverConfig::Rosenbrock { .. } = self.cfg {
            return self.dense_hermite(sys, t);
        }
        self.ensure_end_derivative(sys);
        let th = ((t - self.t_prev) / h).clamp(0.0, 1.0);
        let th1 = 1.0 - th;
        let mut out = [0.0; N];
        for n in 0..N {
            let y0 = self.y_prev[n];
            let r2 = self.y_end[n] - y0;
            let r3 = h * self.k[0][n] - r2;
            let r4 = r2 - h * self.k[6][n] - r3;
            let mut acc = 0.0;
            for (j, dj) in DENSE.iter().enumerate() {
                acc += dj * self.k[j][n];
            }
            let r5 = h * acc;
            out[n] = y0 + th * (r2 + th1 * (r3 + th * (r4 + th1 * r5)));
        }
        sys.limit(&mut out);
        out
    }

    /// Rosenbrock dense output: the cubic Hermite interpolant of `(y0, f0)` and `(y1, f1)`
    /// (third order, like the method); `f1 = f(t, y)` is evaluated on first use and serves as
    /// the next step's first stage.
    fn dense_hermite<S: OdeSystem<N>>(&mut self, sys: &mut S, t: f64) -> [f64; N] {
        self.ensure_end_derivative(sys);
        let mut out = [0.0; N];
        for n in 0..N {
            out[n] = self.hermite(t, n);
        }
        sys.limit(&mut out);
        out
    }

    /// Component `n` of the Rosenbrock interpolant at `t` (the end derivative must be valid).
    #[inline]
    fn hermite(&self, t: f64, n: usize) -> f64 {
        let h = self.h_prev;
        let th = ((t - self.t_prev) / h).clamp(0.0, 1.0);
        let y0 = self.y_prev[n];
        let dy = self.y_end[n] - y0;
        y0 + th * dy
            + th * (th - 1.0)
                * ((1.0 - 2.0 * th) * dy + (th - 1.0) * h * self.k[0][n] + th * h * self.k[6][n])
    }

    /// One component of [`Stepper::dense`], without [`OdeSystem::limit`] (for a state the limit
    /// does not touch): cheaper when only it is needed.
    pub fn dense_one<S: OdeSystem<N>>(&mut self, sys: &mut S, t: f64, n: usize) -> f64 {
        if self.h_prev == 0.0 || t >= self.t {
            return self.y[n];
        }
        self.ensure_end_derivative(sys);
        if let SolverConfig::Rosenbrock { .. } = self.cfg {
            return self.hermite(t, n);
        }
        let h = self.h_prev;
        let th = ((t - self.t_prev) / h).clamp(0.0, 1.0);
        let th1 = 1.0 - th;
        let y0 = self.y_prev[n];
        let r2 = self.y_end[n] - y0;
        let r3 = h * self.k[0][n] - r2;
        let r4 = r2 - h * self.k[6][n] - r3;
        let mut acc = 0.0;
        for (j, dj) in DENSE.iter().enumerate() {
            acc += dj * self.k[j][n];
        }
        y0 + th * (r2 + th1 * (r3 + th * (r4 + h * th1 * acc)))
    }
}

/// Bisection for a sign change of `f` in `[a, b]`: `iterations` halvings that keep `a` on the
/// side where `f > 0` is what it is at `a`; returns the midpoint of the last interval. (The
/// steady-state solvers of the design tools: converter balance, idle speed.)
pub fn bisect(mut f: impl FnMut(f64) -> f64, a: f64, b: f64, iterations: usize) -> f64 {
    let (mut a, mut b) = (a, b);
    let positive_at_a = f(a) > 0.0;
    for _ in 0..iterations {
        let mid = 0.5 * (a + b);
        if (f(mid) > 0.0) == positive_at_a {
            a = mid;
        } else {
            b = mid;
        }
    }
    0.5 * (a + b)
}

/// A root of `f` in the bracket `[a, b]` with `f(a) < 0 < f(b)` (or the other way round), by
/// the Illinois variant of regula falsi: each step takes the secant's root, and halves the
/// weight of an end kept twice in a row, so that it converges superlinearly and never leaves
/// the bracket. Stops when an estimate moves less than `tol` from the previous one, the
/// bracket is narrower than `tol`, or after `iterations` steps; returns the last estimate.
/// (The quasi-static model's steady states: converter, idle.)
pub fn illinois(
    mut f: impl FnMut(f64) -> f64,
    (mut a, mut fa): (f64, f64),
    (mut b, mut fb): (f64, f64),
    tol: f64,
    iterations: usize,
) -> f64 {
    let mut side = 0i8;
    let mut x = f64::NAN;
    for _ in 0..iterations {
        let prev = x;
        x = if fb != fa {
            (a * fb - b * fa) / (fb - fa)
        } else {
            0.5 * (a + b)
        };
        if !(x > a.min(b) && x < a.max(b)) {
            x = 0.5 * (a + b);
        }
        let fx = f(x);
        if fx == 0.0 || (b - a).abs() < tol || (x - prev).abs() < tol {
            return x;
        }
        if (fx > 0.0) == (fb > 0.0) {
            b = x;
            fb = fx;
            if side == -1 {
                fa *= 0.5;
            }
            side = -1;
        } else {
            a = x;
            fa = fx;
            if side == 1 {
                fb *= 0.5;
            }
            side = 1;
        }
        if (b - a).abs() < tol {
            return x;
        }
    }
    x
}

#[cfg(test)]
mod tests;
