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
//!   accurate. Each step solves four linear systems with `W = I - gamma h T`, in Hairer and
//!   Wanner's transformed stages `u_i = sum_{j<=i} gamma_ij k_j` (`RosenbrockU`):
//!   `(I / (gamma h) - T) u_i = f(t + c_i h, y + sum_j a'_ij u_j) +
//!   sum_j (c'_ij / h) u_j + h d_i df/dt`, `y1 = y + sum_i m_i u_i` (the same method, without
//!   the products of `T` with the stages). `T` is a
//!   forward-difference Jacobian of the first `m = `[`OdeSystem::feedback`] states with respect
//!   to themselves, together with a forward-difference `df/dt` of those states; its rows and
//!   columns for the quadratures are zero, so only the leading `m x m` block of `W` is
//!   factorised and the quadratures are integrated explicitly by the method's own weights,
//!   `q1 = q0 + h sum_i b_i f_q(t + c_i h, Y_i)` (a W-method keeps its order 3 with any `T`;
//!   the test `rosenbrock_keeps_its_order_with_an_approximate_jacobian` checks it). `T` and
//!   the factors of `W` are kept across steps: `T` is formed anew after [`Stepper::invalidate`]
//!   (events, controller decisions), after a rejection with an old `T`, and after an accepted
//!   step that cannot grow once `T` has served four steps (a W-method keeps its order with an
//!   old `T`, not its stability); `W` is factorised again only when `gamma h` changes or `T`
//!   was formed. Error control as for the adaptive Dormand-Prince (same scaled RMS norm over
//!   all states) with a PI controller for the order-2 estimate (`h err^(-0.7/3)
//!   err_prev^(0.4/3)`, safety 0.9). Dense output is the cubic Hermite interpolant of the
//!   step's end states and derivatives (third order, like the method). Four right-hand sides
//!   per step (the end derivative is the next step's first stage) plus at most `m + 1` per
//!   Jacobian: a column is zero without an evaluation when the right-hand side does not read
//!   its state ([`OdeSystem::reads`]) or the limit takes its perturbation back (a stuck
//!   clutch's speed), and so is `df/dt` when the system is steady at `t`
//!   ([`OdeSystem::steady_at`]).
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
    /// propagated state with [`OdeSystem::limit`] applied and [`OdeSystem::on_accept`] called
    /// (the stepper then checks that it is finite).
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
    /// Whether the right-hand side reads feedback state `j` at present (default: yes). A
    /// state it does not read has a zero Jacobian column, which the Rosenbrock method then
    /// does not difference.
    fn reads(&self, _j: usize) -> bool {
        true
    }
    /// Whether `f(t + dt, y) == f(t, y)` exactly for every state `y` (default: not known,
    /// false): the Rosenbrock method's `df/dt` at `t` is then zero without a difference.
    fn steady_at(&mut self, _t: f64, _dt: f64) -> bool {
        false
    }
    /// Projects a state into its admissible set (default: nothing).
    fn limit(&self, _y: &mut [f64; N]) {}
    /// Called when a step is accepted, with the propagated state before and after
    /// [`OdeSystem::limit`] (for accounting what the limit took away).
    fn on_accept(&mut self, _raw: &[f64; N], _limited: &[f64; N]) {}
    /// Number of root functions `g_i(t, y)` whose zeros are events (default none). After
    /// every accepted step [`Stepper::step`] locates the first one in the step (see
    /// [`RootKind`]); at equal times the lower index wins.
    fn root_count(&self) -> usize {
        0
    }
    /// Whether and how root `index` is watched over the step that ends at `t_end` (default:
    /// not watched). The system's discrete mode decides it: a slipping clutch watches its slip,
    /// a stuck one its margin of capacity.
    fn root_kind(&self, _index: usize, _t_end: f64) -> Option<RootKind> {
        None
    }
    /// The value of root function `index` at `(t, y)`.
    fn root(&mut self, _index: usize, _t: f64, _y: &[f64; N]) -> f64 {
        0.0
    }
}

/// How the zero of a root function is found over a step from `(t0, y0)` to `(t1, y1)`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RootKind {
    /// A zero crossing (a slip): `g(t0, y0) != 0` and `g(t1, y1)` is zero or of the other
    /// sign. An exact zero at `t1` is the event's time; otherwise it is located on the
    /// continuous extension to the last bit (Illinois, finished by bisection).
    Crossing,
    /// A margin that must stay non-negative (a capacity less the torque it carries):
    /// `g(t1, y1) < 0`, located the same way from `t0`.
    Negative,
}

/// A zero crossing of `g` between two values (a sign change, or an exact zero at the end).
#[inline]
pub fn crosses(g0: f64, g1: f64) -> bool {
    g0 != 0.0 && (g1 == 0.0 || g0.signum() != g1.signum())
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

/// A Rosenbrock method in the transformed stages `u_i = sum_{j<=i} gamma_ij k_j`
/// (`gamma_ii = gamma`, so `u = Gamma k`; Hairer and Wanner, Solving Ordinary Differential
/// Equations II, IV.7): dividing the stage equations by `h`,
/// `(I / (gamma h) - J) u_i = f(t + c_i h, y + sum_j a'_ij u_j) +
/// sum_j (c'_ij / h) u_j + h d_i df/dt` and `y1 = y + sum_i m_i u_i`, with `a' = A Gamma^-1`,
/// `c' = diag(1 / gamma) - Gamma^-1`, `m = b Gamma^-1` (and `e = (b - b_hat) Gamma^-1` for the
/// error estimate): the same method with no product of `J` and a stage.
#[derive(Debug, Clone, Copy)]
struct RosenbrockU<const S: usize> {
    gamma: f64,
    /// `a'`, strictly lower triangular.
    a: [[f64; S]; S],
    /// `c'`, strictly lower triangular.
    c: [[f64; S]; S],
    /// Nodes.
    nodes: [f64; S],
    /// Time-derivative coefficients `d_i`.
    d: [f64; S],
    /// Weights of the propagated solution in `u`.
    m: [f64; S],
    /// Weights of the error estimate in `u`.
    e: [f64; S],
}

/// The transformed coefficients of a Rosenbrock tableau (see [`RosenbrockU`]).
const fn transformed<const S: usize>(r: &RosenbrockTableau<S>) -> RosenbrockU<S> {
    // Gamma^-1 by forward substitution: Gamma is lower triangular with `gamma` on its diagonal.
    let mut inv = [[0.0; S]; S];
    let mut i = 0;
    while i < S {
        inv[i][i] = 1.0 / r.gamma;
        let mut j = 0;
        while j < i {
            let mut acc = 0.0;
            let mut k = j;
            while k < i {
                acc += r.g[i][k] * inv[k][j];
                k += 1;
            }
            inv[i][j] = -acc / r.gamma;
            j += 1;
        }
        i += 1;
    }
    let mut a = [[0.0; S]; S];
    let mut c = [[0.0; S]; S];
    let mut m = [0.0; S];
    let mut e = [0.0; S];
    let mut i = 0;
    while i < S {
        let mut j = 0;
        while j <= i {
            let mut acc = 0.0;
            let mut k = j;
            while k < i {
                acc += r.a[i][k] * inv[k][j];
                k += 1;
            }
            a[i][j] = acc;
            if j < i {
                c[i][j] = -inv[i][j];
            }
            j += 1;
        }
        let mut k = i;
        while k < S {
            m[i] += r.b[k] * inv[k][i];
            e[i] += (r.b[k] - r.b_hat[k]) * inv[k][i];
            k += 1;
        }
        i += 1;
    }
    RosenbrockU {
        gamma: r.gamma,
        a,
        c,
        nodes: r.c,
        d: r.d,
        m,
        e,
    }
}

/// [`ROS34PW2`] in the transformed stages.
const ROS34PW2_U: RosenbrockU<4> = transformed(&ROS34PW2);

/// [`ROS34PW2`]'s error weights `b - b_hat` (of the untransformed stages: the quadratures').
const ROS34PW2_ERR: [f64; 4] = {
    let (b, bh) = (ROS34PW2.b, ROS34PW2.b_hat);
    [b[0] - bh[0], b[1] - bh[1], b[2] - bh[2], b[3] - bh[3]]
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
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum StepEnd {
    /// One step taken; the limit is still ahead.
    Advanced,
    /// The step landed exactly on the limit.
    ReachedLimit,
    /// A root function's zero inside the step (see [`OdeSystem::root_count`]): the step was
    /// cut there, and the system may change its mode before the next step.
    Root {
        /// Time of the zero, s (the step's end when the zero is exactly there).
        t_s: f64,
        /// The root function's index.
        index: usize,
    },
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
    /// `k[6]` was given by the caller ([`Stepper::with_end_derivative`]) and is counted as
    /// a right-hand-side evaluation where the stepper would have evaluated it.
    k7_supplied: bool,
    t_prev: f64,
    h_prev: f64,
    y_prev: [f64; N],
    /// State at the end of the last step (`t_prev + h_prev`): the continuous extension's end,
    /// kept when the step is cut short or the state is changed afterwards (see
    /// [`Stepper::end_state`]).
    y_end: [f64; N],
    /// `y` still holds the last step's end and `y_end` is not written yet (it is when `y`
    /// changes).
    end_in_y: bool,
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
    /// Rosenbrock: the Jacobian, the iteration matrix and their bookkeeping.
    ros: RosState<N>,
    /// Rosenbrock: accepted steps left whose growth is capped at [`ROS_RESTART_GROWTH`]
    /// after a [`Stepper::restart`].
    restart_steps: u32,
    stats: SolverStats,
}

/// Accepted steps a Rosenbrock Jacobian serves at least before a step that cannot grow forms it
/// anew (events and rejections form it anew at once).
const ROS_JACOBIAN_AGE: u32 = 4;

/// Largest growth of a Rosenbrock step per accepted step during the [`ROS_RESTART_STEPS`]
/// steps after a [`Stepper::restart`].
const ROS_RESTART_GROWTH: f64 = 2.0;
/// Accepted steps whose growth is capped after a [`Stepper::restart`].
const ROS_RESTART_STEPS: u32 = 8;

/// The Rosenbrock-W method's linear algebra and its bookkeeping: the Jacobian of the feedback
/// block, the factorised iteration matrix, and when to form them anew.
#[derive(Debug, Clone)]
struct RosState<const N: usize> {
    /// Finite-difference Jacobian by columns, `jac[j][n] = df_n/dy_j`, for `j, n < m` (the
    /// feedback block; the W-method's matrix has zero rows and columns for the quadratures).
    jac: [[f64; N]; N],
    /// Finite-difference `df/dt` at the Jacobian's point (feedback rows).
    dfdt: [f64; N],
    /// `jac` and `dfdt` may be used (a W-method keeps its order with any matrix).
    jac_valid: bool,
    /// `jac` was formed at the current `(t, y)`: forming it again would change nothing.
    jac_fresh: bool,
    /// Accepted steps since `jac` was formed.
    jac_age: u32,
    /// LU factors of the feedback block of `W = I - gamma h J` and the pivots.
    lu: [[f64; N]; N],
    piv: [usize; N],
    /// `gamma h` the factors are for (0: none).
    lu_gh: f64,
    /// Jacobians formed.
    jacobians: u64,
    /// Factorisations of `W` made.
    factorisations: u64,
}

impl<const N: usize> RosState<N> {
    fn new() -> Self {
        RosState {
            jac: [[0.0; N]; N],
            dfdt: [0.0; N],
            jac_valid: false,
            jac_fresh: false,
            jac_age: 0,
            lu: [[0.0; N]; N],
            piv: [0; N],
            lu_gh: 0.0,
            jacobians: 0,
            factorisations: 0,
        }
    }

    /// The system changed discretely.
    fn event(&mut self) {
        self.jac_fresh = false;
        self.jac_valid = false;
    }
}

/// LU factorisation with partial pivoting of the leading `m` x `m` block of `a` (row-major),
/// in place (the diagonal holds the reciprocals of `U`'s); false when it is singular. Only the
/// block's entries are touched: a row swap exchanges the first `m` entries.
#[inline(always)]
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
            for c in 0..m {
                let v = a[p][c];
                a[p][c] = a[k][c];
                a[k][c] = v;
            }
        }
        let inv = 1.0 / a[k][k];
        // The diagonal keeps the pivot's reciprocal: the solves multiply.
        a[k][k] = inv;
        // The pivot row apart from the rows it updates (no aliasing, no copy).
        let (upper, lower) = a.split_at_mut(k + 1);
        let pivot = &upper[k];
        for row in lower.iter_mut().take(m - k - 1) {
            let l = row[k] * inv;
            row[k] = l;
            if l != 0.0 {
                for c in k + 1..m {
                    row[c] -= l * pivot[c];
                }
            }
        }
    }
    true
}

/// Solves with the factors of [`lu_factor`]: `x` holds the right-hand side in its first `m`
/// entries and receives the solution there.
#[inline(always)]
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
            end_in_y: false,
            at_end: false,
            y_raw: y0,
            h,
            err_old: 1e-4,
            grid_origin: t0,
            grid_k: 0,
            last_on_grid: false,
            ros: RosState::new(),
            restart_steps: 0,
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

    /// Rosenbrock work: `(Jacobians formed, factorisations of W)` (both 0 for the other
    /// methods).
    pub fn rosenbrock_work(&self) -> (u64, u64) {
        (self.ros.jacobians, self.ros.factorisations)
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
        self.keep_end_state();
        self.y = y;
        self.t = t;
        self.invalidate();
    }

    /// Replaces the state after a discrete change (and forgets cached derivatives).
    pub fn set_state(&mut self, y: [f64; N]) {
        self.keep_end_state();
        self.y = y;
        self.invalidate();
    }

    /// Writes the last step's end into `y_end` before `y` changes.
    #[inline]
    fn keep_end_state(&mut self) {
        if self.end_in_y {
            self.y_end = self.y;
            self.end_in_y = false;
        }
    }

    /// The state at the end of the last step.
    #[inline(always)]
    fn end_state(&self) -> &[f64; N] {
        if self.end_in_y {
            &self.y
        } else {
            &self.y_end
        }
    }

    /// Forgets cached derivatives: call when the system changed discretely (an event). The
    /// last step's continuous extension is kept for times before the present.
    pub fn invalidate(&mut self) {
        self.k1_valid = false;
        self.fsal = false;
        self.at_end = false;
        self.ros.event();
    }

    /// Restarts the step size after a discontinuity that excites the system's fast modes (a
    /// shift's start or end, a clutch locking or breaking loose): the Rosenbrock method's next
    /// step is `initial_step_s` (or less) and its growth is capped at `ROS_RESTART_GROWTH` (2)
    /// per step for `ROS_RESTART_STEPS` (8) steps. An L-stable method steps over a fast transient
    /// with its error estimate blind to it, so its continuous extension (what the samples
    /// read) would miss the transient; started small, the error control resolves it where it
    /// is excited. The explicit methods cannot step over it (stability bounds their steps) and
    /// are left as they are.
    pub fn restart(&mut self) {
        if let SolverConfig::Rosenbrock {
            initial_step_s,
            max_step_s,
            ..
        } = self.cfg
        {
            self.h = self.h.min(initial_step_s.min(max_step_s));
            self.restart_steps = ROS_RESTART_STEPS;
            self.invalidate();
        }
    }

    /// Calls `f(y, dy)` with the present state `y` and a buffer for its derivative
    /// `dy = f(t, y)`, which the caller computes (an output sample at the last step's end): the
    /// continuous extension and the next step use it instead of evaluating it again. The
    /// buffer is the stepper's own when `t` is still the last step's end, untouched, and its
    /// derivative is not known yet, else a scratch one. Counted as an evaluation where one
    /// would have been made, so the statistics do not change.
    #[inline(always)]
    pub fn with_end_derivative<R>(
        &mut self,
        t: f64,
        f: impl FnOnce(&[f64; N], &mut [f64; N]) -> R,
    ) -> R {
        if self.at_end && !self.k7_valid && t == self.t && self.h_prev != 0.0 {
            let r = f(&self.y, &mut self.k[6]);
            self.k7_valid = true;
            self.k7_supplied = true;
            r
        } else {
            let mut dy = [0.0; N];
            f(&self.y, &mut dy)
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

    /// The first non-finite value of `y1`, as the error of a step ending at `t_new`.
    #[inline(always)]
    fn check_finite(y1: &[f64; N], t_new: f64) -> Result<(), SolverError> {
        // A value is NaN or infinite when its exponent bits are all set: adding one to the
        // exponent field then carries into the sign bit, so an OR of these sums (a
        // vectorisable reduction) says whether any is, before the search for which.
        const EXPONENT: u64 = 0x7ff0_0000_0000_0000;
        const EXPONENT_ONE: u64 = 1 << 52;
        let carries = y1
            .iter()
            .fold(0, |m, v| m | ((v.to_bits() & EXPONENT) + EXPONENT_ONE));
        if carries >> 63 != 0 {
            if let Some(index) = y1.iter().position(|v| !v.is_finite()) {
                return Err(SolverError::NonFinite {
                    t_s: t_new,
                    index,
                    value: y1[index],
                });
            }
        }
        Ok(())
    }

    /// [`Stepper::accept`] of a step whose start is already in `y_prev` and whose new state is
    /// already in `y`, limited and accounted ([`OdeSystem::on_accept`]); a non-finite one puts
    /// the start back.
    fn accept_in_place(&mut self, t_new: f64, h: f64) -> Result<(), SolverError> {
        if let Err(e) = Self::check_finite(&self.y, t_new) {
            self.y = self.y_prev;
            return Err(e);
        }
        self.t_prev = self.t;
        self.h_prev = h;
        self.end_in_y = true;
        self.at_end = true;
        self.t = t_new;
        self.stats.steps += 1;
        Ok(())
    }

    fn accept<S: OdeSystem<N>>(
        &mut self,
        sys: &mut S,
        t_new: f64,
        h: f64,
        y1: [f64; N],
    ) -> Result<(), SolverError> {
        Self::check_finite(&y1, t_new)?;
        sys.on_accept(&self.y_raw, &y1);
        self.y_prev = self.y;
        self.t_prev = self.t;
        self.h_prev = h;
        self.y = y1;
        self.end_in_y = true;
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

    /// Takes one step, not beyond `t_limit` (which must be ahead of the current time), and
    /// locates the first zero of the system's root functions inside it
    /// ([`StepEnd::Root`]: the step is then cut there).
    pub fn step<S: OdeSystem<N>>(
        &mut self,
        sys: &mut S,
        t_limit: f64,
    ) -> Result<StepEnd, SolverError> {
        let end = match self.cfg {
            SolverConfig::FixedDormandPrince { step_s } => self.step_fixed(sys, t_limit, step_s)?,
            SolverConfig::AdaptiveDormandPrince {
                rtol,
                atol,
                max_step_s,
                min_step_s,
                ..
            } => self.step_dopri(sys, t_limit, rtol, atol, max_step_s, min_step_s)?,
            SolverConfig::Rosenbrock {
                rtol,
                atol,
                max_step_s,
                min_step_s,
                ..
            } => self.step_rosenbrock(sys, t_limit, rtol, atol, max_step_s, min_step_s)?,
        };
        if sys.root_count() == 0 {
            return Ok(end);
        }
        Ok(match self.first_root(sys) {
            Some((t_s, index)) => StepEnd::Root { t_s, index },
            None => end,
        })
    }

    /// One fixed step of `ode5` on the grid `t = t0 + k step_s`, not beyond `t_limit`.
    fn step_fixed<S: OdeSystem<N>>(
        &mut self,
        sys: &mut S,
        t_limit: f64,
        step_s: f64,
    ) -> Result<StepEnd, SolverError> {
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
        if self.k7_supplied && self.at_end {
            // The caller's derivative at the step's start (see `with_end_derivative`).
            self.k7_supplied = false;
            self.fsal = true;
            self.stats.rhs_evals += 1;
        }
        if self.fsal {
            self.k[0] = self.k[6];
            self.fsal = false;
            self.k1_valid = true;
        }
        // The step's start moves to `y_prev` and the system writes the new state over `y` in
        // place (it holds the start on entry, as `fixed_stages` requires); the last step's end
        // is not needed any more.
        self.end_in_y = false;
        self.y_prev = self.y;
        if sys.fixed_stages(
            self.t,
            h,
            &self.y_prev,
            &mut self.k,
            self.k1_valid,
            &mut self.y,
        ) {
            self.stats.rhs_evals += if self.k1_valid { 5 } else { 6 };
            self.accept_in_place(t_new, h)?;
        } else {
            let mut y1 = self.y;
            self.stages(sys, h, &mut y1, false);
            self.y = y1;
            sys.on_accept(&self.y_raw, &self.y);
            self.accept_in_place(t_new, h)?;
        }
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

    /// One accepted step of the adaptive Dormand-Prince pair, not beyond `t_limit`.
    fn step_dopri<S: OdeSystem<N>>(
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
        loop {
            let landing = h >= remaining * (1.0 - 1e-9) || remaining - h < 0.01 * min_step_s;
            let h_try = if landing { remaining } else { h };
            let mut y1 = [0.0; N];
            self.stages(sys, h_try, &mut y1, true);
            let err = self.dopri_error(sys, h_try, rtol, atol, &y1);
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

    /// The scaled RMS error of the embedded fourth-order solution for the stages of a step
    /// `h_try` to `y1`.
    #[inline]
    fn dopri_error<S: OdeSystem<N>>(
        &self,
        sys: &S,
        h_try: f64,
        rtol: f64,
        atol: f64,
        y1: &[f64; N],
    ) -> f64 {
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
        (sum / sys.norm_states() as f64).sqrt()
    }

    /// The earliest zero of the watched root functions inside the last step, `(t, index)`
    /// (the lower index at equal times); the step is cut there.
    fn first_root<S: OdeSystem<N>>(&mut self, sys: &mut S) -> Option<(f64, usize)> {
        let (t0, t1) = (self.t_prev, self.t);
        if t1 <= t0 {
            return None;
        }
        let (y0, y1) = (self.y_prev, self.y);
        let mut best: Option<(f64, usize)> = None;
        for i in 0..sys.root_count() {
            let t = match sys.root_kind(i, t1) {
                None => continue,
                Some(RootKind::Crossing) => {
                    let (g0, g1) = (sys.root(i, t0, &y0), sys.root(i, t1, &y1));
                    if !crosses(g0, g1) {
                        continue;
                    }
                    if g1 == 0.0 {
                        t1
                    } else {
                        self.locate_root(sys, i, t0, t1)
                    }
                }
                Some(RootKind::Negative) => {
                    if sys.root(i, t1, &y1) < 0.0 {
                        self.locate_root(sys, i, t0, t1)
                    } else {
                        continue;
                    }
                }
            };
            if best.is_none_or(|(tb, _)| t < tb) {
                best = Some((t, i));
            }
        }
        let (t_star, index) = best?;
        if t_star < t1 {
            self.truncate(sys, t_star);
        }
        Some((t_star, index))
    }

    /// The first sign change of root `index` in `(t0, t1]` on the continuous extension, to
    /// the last bit: the Illinois method (regula falsi on the bracket's ends, the end that stays
    /// twice running has its value halved, so both ends close in superlinearly), with a
    /// bracket narrower than 64 ulp or a secant outside it finished by bisection. Returns the
    /// bracket's right end (where the root has changed sign), as bisection to adjacent floats
    /// would, in about 8-14 evaluations of the root where bisection takes about 50. At most 100
    /// evaluations.
    fn locate_root<S: OdeSystem<N>>(&mut self, sys: &mut S, index: usize, t0: f64, t1: f64) -> f64 {
        let (mut a, mut b) = (t0, t1);
        let ya = self.dense(sys, a);
        let mut ga = sys.root(index, a, &ya);
        let yb = self.dense(sys, b);
        let mut gb = sys.root(index, b, &yb);
        let a_side = ga > 0.0;
        // Which end moved last: +1 the left, -1 the right, 0 none yet.
        let mut last = 0i8;
        for _ in 0..100 {
            let mid = 0.5 * (a + b);
            if mid <= a || mid >= b {
                break;
            }
            let narrow = b - a <= 64.0 * f64::EPSILON * a.abs().max(b.abs());
            let secant = b - gb * (b - a) / (gb - ga);
            let x = if !narrow && secant > a && secant < b {
                secant
            } else {
                mid
            };
            let yx = self.dense(sys, x);
            let gx = sys.root(index, x, &yx);
            if (gx > 0.0) == a_side && gx != 0.0 {
                a = x;
                ga = gx;
                if last == 1 {
                    gb *= 0.5;
                }
                last = 1;
            } else {
                b = x;
                gb = gx;
                if last == -1 {
                    ga *= 0.5;
                }
                last = -1;
            }
        }
        b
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
    /// A column whose difference is zero without evaluating it is not evaluated: a state the
    /// right-hand side does not read ([`OdeSystem::reads`]), a perturbation the limit takes
    /// back (a stuck clutch's speed: the limited state is `y` itself, so `f` is `f(t, y)`), and
    /// `df/dt` of a system steady at `t` ([`OdeSystem::steady_at`]).
    fn jacobian<S: OdeSystem<N>>(&mut self, sys: &mut S, dt_max: f64) {
        let m = sys.feedback().min(N);
        let f0 = self.k[0];
        let mut f = [0.0; N];
        // `f0 = f(t, y)` is `f` of every state the limit maps to `y` only when `y` is limited.
        let mut y_lim = self.y;
        sys.limit(&mut y_lim);
        let limited = y_lim == self.y;
        let mut evals = 0;
        for j in 0..m {
            // Hairer and Wanner's RODAS increment.
            let delta = (f64::EPSILON * self.y[j].abs().max(1e-5)).sqrt();
            let mut yp = self.y;
            yp[j] += delta;
            sys.limit(&mut yp);
            if !sys.reads(j) || (limited && yp == self.y) {
                self.ros.jac[j] = [0.0; N];
                continue;
            }
            sys.rhs(self.t, &yp, &mut f);
            evals += 1;
            for n in 0..m {
                self.ros.jac[j][n] = (f[n] - f0[n]) / delta;
            }
        }
        let mut dt = f64::EPSILON.sqrt() * self.t.abs().max(1.0);
        if dt_max > 0.0 {
            dt = dt.min(dt_max);
        }
        if sys.steady_at(self.t, dt) {
            self.ros.dfdt = [0.0; N];
        } else {
            sys.rhs(self.t + dt, &self.y, &mut f);
            evals += 1;
            for n in 0..m {
                self.ros.dfdt[n] = (f[n] - f0[n]) / dt;
            }
        }
        self.stats.rhs_evals += evals;
        let ros = &mut self.ros;
        ros.jacobians += 1;
        ros.jac_valid = true;
        ros.jac_fresh = true;
        ros.jac_age = 0;
        ros.lu_gh = 0.0;
    }

    /// One attempt of ROS34PW2 with step `h` from `(t, y)`: the transformed stages
    /// ([`RosenbrockU`]) go to `k[1..=4]` (for the quadratures `k_i = h f_i` itself), the
    /// propagated (limited) state to `y1`; returns the scaled RMS error, infinite when the
    /// iteration matrix is singular. `W` is factorised only when `gamma h` differs from that of
    /// the factors held.
    fn rosenbrock_attempt<S: OdeSystem<N>>(
        &mut self,
        sys: &mut S,
        h: f64,
        rtol: f64,
        atol: f64,
        y1: &mut [f64; N],
    ) -> f64 {
        let m = sys.feedback().min(N);
        // The system's whole feedback block is a constant of its type: the loops over it unroll.
        let full = S::FEEDBACK.min(N);
        if m == full {
            self.rosenbrock_stages(sys, h, rtol, atol, y1, full)
        } else {
            self.rosenbrock_stages(sys, h, rtol, atol, y1, m)
        }
    }

    /// [`Stepper::rosenbrock_attempt`] over the feedback block `0..m`.
    #[inline(always)]
    fn rosenbrock_stages<S: OdeSystem<N>>(
        &mut self,
        sys: &mut S,
        h: f64,
        rtol: f64,
        atol: f64,
        y1: &mut [f64; N],
        m: usize,
    ) -> f64 {
        let r = &ROS34PW2_U;
        let gh = r.gamma * h;
        let ros = &mut self.ros;
        if ros.lu_gh != gh {
            // The iteration matrix `W / (gamma h) = I / (gamma h) - J` of the feedback block.
            let diag = 1.0 / gh;
            for row in 0..m {
                for col in 0..m {
                    ros.lu[row][col] = -ros.jac[col][row];
                }
                ros.lu[row][row] += diag;
            }
            ros.factorisations += 1;
            if !lu_factor(&mut ros.lu, &mut ros.piv, m) {
                ros.lu_gh = 0.0;
                return f64::INFINITY;
            }
            ros.lu_gh = gh;
        }
        let inv_h = 1.0 / h;
        let mut ys = self.y;
        for i in 0..4 {
            // f(t + c_i h, y + sum_j a'_ij u_j) into the stage's slot, then its right-hand side.
            let (done, rest) = self.k.split_at_mut(1 + i);
            let x = &mut rest[0];
            if i == 0 {
                *x = done[0];
            } else {
                for n in 0..m {
                    let mut acc = 0.0;
                    for j in 0..i {
                        acc += r.a[i][j] * done[1 + j][n];
                    }
                    ys[n] = self.y[n] + acc;
                }
                sys.limit(&mut ys);
                *x = [0.0; N];
                sys.rhs(self.t + r.nodes[i] * h, &ys, x);
                self.stats.rhs_evals += 1;
            }
            let hd = h * r.d[i];
            for n in 0..m {
                let mut acc = 0.0;
                for j in 0..i {
                    acc += r.c[i][j] * done[1 + j][n];
                }
                x[n] += acc * inv_h + hd * self.ros.dfdt[n];
            }
            // The quadratures' rows of the matrix are zero: explicit, `k_i = h f_i`.
            for xn in x.iter_mut().skip(m) {
                *xn *= h;
            }
            lu_solve(&self.ros.lu, &self.ros.piv, m, x);
        }
        // The propagated state and the scaled error: the feedback block from the transformed
        // stages, the quadratures from `k_i`.
        let mut sum = 0.0;
        let mut add = |n: usize, w: &[f64; 4], we: &[f64; 4], k: &[[f64; N]; 7]| {
            let mut acc = 0.0;
            let mut e = 0.0;
            for i in 0..4 {
                acc += w[i] * k[1 + i][n];
                e += we[i] * k[1 + i][n];
            }
            y1[n] = self.y[n] + acc;
            let sc = atol + rtol * self.y[n].abs().max(y1[n].abs());
            let q = e / sc;
            sum += q * q;
        };
        for n in 0..m {
            add(n, &r.m, &r.e, &self.k);
        }
        for n in m..N {
            add(n, &ROS34PW2.b, &ROS34PW2_ERR, &self.k);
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
            if !self.ros.jac_valid {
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
                let mut next = (h.max(h_try) / fac).min(max_step_s);
                if self.restart_steps > 0 {
                    self.restart_steps -= 1;
                    next = next.min(ROS_RESTART_GROWTH * h_try);
                }
                let ros = &mut self.ros;
                ros.jac_fresh = false;
                ros.jac_age += 1;
                if next < 1.2 * h_try && next < max_step_s && ros.jac_age >= ROS_JACOBIAN_AGE {
                    // The step cannot grow: an old Jacobian may be what holds it back (a
                    // W-method keeps its order with any J, not its stability), so form it
                    // anew once it has served a few steps.
                    ros.jac_valid = false;
                }
                return self.accept_adaptive(sys, err, next, h_try, landing, t_limit, y1);
            }
            self.stats.rejected += 1;
            if !self.ros.jac_fresh {
                self.ros.jac_valid = false;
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
            sys.rhs(self.t_prev + self.h_prev, self.end_state(), &mut k6);
            self.stats.rhs_evals += 1;
            self.k[6] = k6;
            self.k7_valid = true;
            // The next step starts from it only if nothing changed since.
            self.fsal = self.at_end;
        }
    }

    /// The state at `t` inside the last step (`t_prev <= t <= t`), by the continuous extension.
    pub fn dense<S: OdeSystem<N>>(&mut self, sys: &mut S, t: f64) -> [f64; N] {
        self.dense_of(sys, t, 0..N, 0.0)
    }

    /// Component `n` of Hairer's Dormand-Prince extension at `t` (the end derivative must be
    /// valid).
    #[inline(always)]
    fn dopri_dense(&self, t: f64, n: usize) -> f64 {
        let h = self.h_prev;
        let th = ((t - self.t_prev) / h).clamp(0.0, 1.0);
        let th1 = 1.0 - th;
        let y0 = self.y_prev[n];
        let r2 = self.end_state()[n] - y0;
        let r3 = h * self.k[0][n] - r2;
        let r4 = r2 - h * self.k[6][n] - r3;
        let mut acc = 0.0;
        for (j, dj) in DENSE.iter().enumerate() {
            acc += dj * self.k[j][n];
        }
        let r5 = h * acc;
        y0 + th * (r2 + th1 * (r3 + th * (r4 + th1 * r5)))
    }

    /// [`Stepper::dense`] of the states `states` only, the others NaN (not formed): cheaper
    /// when a few of many states are needed (each listed state is the value `dense` gives).
    /// [`OdeSystem::limit`] is applied, so `states` must hold every state it reads.
    pub fn dense_states<S: OdeSystem<N>>(
        &mut self,
        sys: &mut S,
        t: f64,
        states: &[usize],
    ) -> [f64; N] {
        self.dense_of(sys, t, states.iter().copied(), f64::NAN)
    }

    /// The continuous extension at `t` of the states `states`, the others `fill`, limited: the
    /// Rosenbrock method's cubic Hermite interpolant of `(y0, f0)` and `(y1, f1)`, whose end
    /// derivative is the next step's first stage, or Dormand-Prince's own extension.
    #[inline]
    fn dense_of<S: OdeSystem<N>>(
        &mut self,
        sys: &mut S,
        t: f64,
        states: impl Iterator<Item = usize>,
        fill: f64,
    ) -> [f64; N] {
        if self.h_prev == 0.0 || t >= self.t {
            return self.y;
        }
        self.ensure_end_derivative(sys);
        let mut out = [fill; N];
        if let SolverConfig::Rosenbrock { .. } = self.cfg {
            let c = self.hermite_weights(t);
            for n in states {
                out[n] = self.hermite_with(&c, n);
            }
        } else {
            for n in states {
                out[n] = self.dopri_dense(t, n);
            }
        }
        sys.limit(&mut out);
        out
    }

    /// Component `n` of the Rosenbrock interpolant at `t` (the end derivative must be valid).
    #[inline]
    fn hermite(&self, t: f64, n: usize) -> f64 {
        self.hermite_with(&self.hermite_weights(t), n)
    }

    /// The Hermite interpolant's weights at `t`: `(th, th (th - 1), 1 - 2 th, (th - 1) h, th h)`
    /// with `th = (t - t0) / h`.
    #[inline(always)]
    fn hermite_weights(&self, t: f64) -> [f64; 5] {
        let h = self.h_prev;
        let th = ((t - self.t_prev) / h).clamp(0.0, 1.0);
        [th, th * (th - 1.0), 1.0 - 2.0 * th, (th - 1.0) * h, th * h]
    }

    /// Component `n` of the Rosenbrock interpolant with the weights `c` of
    /// [`Stepper::hermite_weights`]: `y0 + th dy + th (th - 1) ((1 - 2 th) dy +
    /// (th - 1) h f0 + th h f1)`, `dy = y1 - y0`.
    #[inline(always)]
    fn hermite_with(&self, c: &[f64; 5], n: usize) -> f64 {
        let y0 = self.y_prev[n];
        let dy = self.end_state()[n] - y0;
        y0 + c[0] * dy + c[1] * (c[2] * dy + c[3] * self.k[0][n] + c[4] * self.k[6][n])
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
        self.dopri_dense(t, n)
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
/// the secant through the last two points evaluated (the bracket's ends at first), safeguarded:
/// a secant that would leave the bracket, which every evaluation narrows, is replaced by the
/// bracket's midpoint. It converges superlinearly where `f` is smooth (order 1.6) and never
/// leaves the bracket. Stops, before evaluating it, when the next estimate would move less than
/// `tol` from the last one or the bracket is narrower than `tol`, or after `iterations`
/// evaluations; returns the last estimate, which is the last point `f` was evaluated at (a
/// caller can keep what it computed there). (The quasi-static model's steady states:
/// converter, idle, the closed-throttle balance.)
pub fn bracketed_secant(
    f: impl FnMut(f64) -> f64,
    a: (f64, f64),
    b: (f64, f64),
    tol: f64,
    iterations: usize,
) -> f64 {
    bracketed_secant_from(f, a, b, None, tol, iterations)
}

/// The root of `f`, rising on `[lo, hi]`, warm-started from the previous point's solution `x0`
/// with the slope `k` there: Newton steps `x <- x - f(x) / k` (each overshooting by half the
/// tolerance, `k` then the secant's slope through the last two points) until two points
/// bracket the root, then [`bracketed_secant_from`] on that bracket (at most `iterations`
/// evaluations) with the same tolerance rule as a cold solve (it stops when the next estimate
/// moves less than `tol`, so a first Newton step within `tol / 2` of the root ends the solve
/// after two evaluations). Returns the root and the slope of the bracketing secant, or `None` (the
/// caller solves cold) when a step leaves `(lo, hi)`, the slope is not positive or
/// `warm_steps` steps find no bracket. (The quasi-static model's cold idle speed, from the
/// previous standstill.)
pub fn warm_secant(
    mut f: impl FnMut(f64) -> f64,
    x0: f64,
    k: f64,
    (lo, hi): (f64, f64),
    tol: f64,
    warm_steps: usize,
    iterations: usize,
) -> Option<(f64, f64)> {
    if !(x0 > lo && x0 < hi && k > 0.0) {
        return None;
    }
    let (mut a, mut k) = ((x0, f(x0)), k);
    if a.1 == 0.0 {
        return Some((x0, k));
    }
    for _ in 0..warm_steps {
        let dx = -a.1 / k;
        let x = a.0 + dx + 0.5 * tol * dx.signum();
        if !(x > lo && x < hi) {
            return None;
        }
        let b = (x, f(x));
        k = (b.1 - a.1) / (b.0 - a.0);
        if b.1 == 0.0 {
            return Some((x, k));
        }
        if (b.1 > 0.0) != (a.1 > 0.0) {
            let r = bracketed_secant_from(&mut f, a, b, Some([a, b]), tol, iterations);
            return (k > 0.0).then_some((r, k));
        }
        if k.is_nan() || k <= 0.0 {
            return None;
        }
        a = b;
    }
    None
}

/// [`bracketed_secant`] continuing from two points already evaluated inside the bracket,
/// `latest = [(x0, f(x0)), (x1, f(x1))]` (`x1` the later): it may return `x1` itself.
pub fn bracketed_secant_from(
    mut f: impl FnMut(f64) -> f64,
    (mut a, fa): (f64, f64),
    (mut b, mut fb): (f64, f64),
    latest: Option<[(f64, f64); 2]>,
    tol: f64,
    iterations: usize,
) -> f64 {
    let [(mut x0, mut f0), (mut x1, mut f1)] = latest.unwrap_or([(a, fa), (b, fb)]);
    let mut last = if latest.is_some() { x1 } else { f64::NAN };
    for _ in 0..iterations {
        let (lo, hi) = (a.min(b), a.max(b));
        let mut x = x1 - f1 * (x1 - x0) / (f1 - f0);
        if !(x > lo && x < hi) {
            x = 0.5 * (a + b);
        }
        if !last.is_nan() && ((x - last).abs() < tol || hi - lo < tol) {
            return last;
        }
        let fx = f(x);
        last = x;
        if fx == 0.0 {
            return x;
        }
        (x0, f0, x1, f1) = (x1, f1, x, fx);
        if (fx > 0.0) == (fb > 0.0) {
            (b, fb) = (x, fx);
        } else {
            a = x;
        }
    }
    last
}

#[cfg(test)]
mod tests;
