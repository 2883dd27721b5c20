//! Our own small Runge-Kutta and Rosenbrock integrators with event landing.
//!
//! Each method is its own type in its own file, behind a small trait `Method` (one step, and
//! what an event, a cut step or a restart does to the method's own bookkeeping; the continuous
//! extension belongs to the tableau); [`Stepper`] holds the shared state (`state.rs`: time,
//! state, the last step and its stages, the work counters) and one of the methods, and
//! dispatches statically (an enum matched once per call). A new method is a file and one arm of
//! [`SolverConfig`] that builds it ([`Stepper::new`]).
//!
//! Two explicit methods share one Butcher tableau, Dormand and Prince's 5(4) pair
//! ([`DORMAND_PRINCE`]):
//!
//! - [`SolverConfig::FixedDormandPrince`] (`ode5.rs`): fixed step `h`, the fifth-order weights,
//!   no error control: Simulink's `ode5`. Six stages per step; the grid is `t = k h`.
//! - [`SolverConfig::AdaptiveDormandPrince`] (`dopri.rs`): the embedded fourth-order solution
//!   estimates the local error `e = h sum_j (b_j - bhat_j) k_j`; a step is accepted when
//!   `sqrt(mean((e_i / (atol + rtol max(|y0_i|, |y1_i|)))^2)) <= 1`, and the next step is
//!   chosen by Hairer's PI controller (`h err^(-0.17) err_prev^(0.04)`, safety 0.9).
//!   First-same-as-last: the seventh stage of an accepted step is the first of the next unless
//!   an event invalidated it.
//!
//! One linearly implicit method is for the stiff compliant drivelines:
//!
//! - [`SolverConfig::Rosenbrock`] (`rosenbrock.rs`, its LU in `linalg.rs`): the Rosenbrock-W
//!   method ROS34PW2 of Rang and Angermann ([`ROS34PW2`]), order 3 with an embedded order-2
//!   error estimate, L-stable and stiffly accurate. Each step solves four linear systems with
//!   `W = I - gamma h T`, in Hairer and Wanner's transformed stages
//!   `u_i = sum_{j<=i} gamma_ij k_j`: `(I / (gamma h) - T) u_i = f(t + c_i h, y + sum_j a'_ij
//!   u_j) + sum_j (c'_ij / h) u_j + h d_i df/dt`, `y1 = y + sum_i m_i u_i`. `T` is a
//!   forward-difference Jacobian of the first `m = `[`OdeSystem::feedback`] states (the
//!   quadratures are integrated explicitly by the method's own weights), kept across steps
//!   until an event, a rejection with an old `T` or a step that cannot grow; error control as
//!   for the adaptive Dormand-Prince with a PI controller for the order-2 estimate
//!   (`h err^(-0.7/3) err_prev^(0.4/3)`, safety 0.9). Dense output is the cubic Hermite
//!   interpolant of the step's end states and derivatives.
//!
//! [`Stepper::step`] advances by one accepted step but never past the limit it is given, and says
//! whether it landed on it ([`StepEnd`]): the caller lands exactly on input breakpoints by
//! passing them as limits. It then locates the first zero of the system's root functions in the
//! step (`roots.rs`, [`StepEnd::Root`]). [`Stepper::dense`] evaluates the method's continuous
//! extension inside the last step, for output samples and controller ticks between steps;
//! [`Stepper::truncate`] cuts the step at a located event or a deciding tick and keeps the
//! extension for the times before it.
//!
//! A system may limit its states (a limited integrator): [`OdeSystem::limit`] is applied to every
//! stage state and to the state after every step.
//!
//! The scalar root finders of the design tools and the quasi-static model ([`bisect`],
//! [`bracketed_secant`], [`warm_secant`]) are in `scalar.rs`.

// Index loops over states and stages read like the formulas they implement.
#![allow(clippy::needless_range_loop)]

mod dopri;
mod linalg;
mod ode5;
mod roots;
mod rosenbrock;
mod scalar;
mod state;

use serde::{Deserialize, Serialize};

use crate::error::{within, ParamError};

pub use dopri::{Tableau, DORMAND_PRINCE};
pub use roots::{crosses, RootKind};
pub use rosenbrock::{RosenbrockTableau, ROS34PW2};
pub use scalar::{bisect, bracketed_secant, bracketed_secant_from, warm_secant};

use dopri::Dopri;
use ode5::Ode5;
use rosenbrock::Rosenbrock;
use state::{Control, State};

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
    /// The solver starts on the roots of a new step (default: nothing): until the next call a
    /// system may keep work its roots share at one point (an evaluation of its outputs that
    /// several roots read), as nothing discrete changes in between.
    fn begin_roots(&mut self) {}
}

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

/// An integration method: one accepted step from the shared [`State`], and what an event or a
/// restart does to its own bookkeeping. The continuous extension belongs to the tableau, not to
/// the method's type: both Dormand-Prince methods use Hairer's (`dopri.rs`), the Rosenbrock
/// method its Hermite interpolant (`rosenbrock.rs`), and [`Stepper::dense`] chooses between
/// the two with one branch.
trait Method<const N: usize> {
    /// Takes one accepted step, not beyond `t_limit`.
    fn step<S: OdeSystem<N>>(
        &mut self,
        s: &mut State<N>,
        sys: &mut S,
        t_limit: f64,
    ) -> Result<StepEnd, SolverError>;
    /// The system changed discretely: forget what depends on its mode.
    fn invalidate(&mut self) {}
    /// The last step was cut short ([`Stepper::truncate`]).
    fn truncated(&mut self) {}
    /// Restarts the step size (see [`Stepper::restart`]); true when the method did (the
    /// stepper then forgets its cached derivatives).
    fn restart(&mut self) -> bool {
        false
    }
    /// `(Jacobians formed, factorisations)`, for an implicit method.
    fn work(&self) -> (u64, u64) {
        (0, 0)
    }
}

/// The method a [`Stepper`] runs, one variant per [`SolverConfig`] arm. A tag of its own
/// (`repr(u8)`): in a niche of the Rosenbrock variant's fields the match on every step and every
/// dense-output call decoded it with six instructions more (measured on `sldemo`).
#[derive(Debug, Clone)]
#[repr(u8)]
enum Methods<const N: usize> {
    Ode5(Ode5),
    Dopri(Dopri),
    Rosenbrock(Rosenbrock<N>),
}

/// Calls `$m.$call` on the method, whichever it is (static dispatch).
macro_rules! on_method {
    ($method:expr, $m:ident => $call:expr) => {
        match $method {
            Methods::Ode5($m) => $call,
            Methods::Dopri($m) => $call,
            Methods::Rosenbrock($m) => $call,
        }
    };
}

/// Integrates an [`OdeSystem`] step by step.
// `repr(C)`, the shared state first: a pointer to it is the stepper's own, so a call on the
// state alone (the end derivative's evaluation) needs no pointer of its own kept across it.
#[derive(Debug, Clone)]
#[repr(C)]
pub struct Stepper<const N: usize> {
    /// Time, state, the last step and the counters.
    s: State<N>,
    method: Methods<N>,
}

impl<const N: usize> Stepper<N> {
    /// A stepper at `(t0, y0)`; the fixed-step grid starts at `t0`.
    ///
    /// The stepper itself needs only positive, finite settings ([`SolverConfig::validate_numbers`]);
    /// a car's solver table is held to the sane bounds of [`SolverConfig::validate`].
    pub fn new(cfg: SolverConfig, t0: f64, y0: [f64; N]) -> Result<Self, ParamError> {
        cfg.validate_numbers()?;
        let method = match cfg {
            SolverConfig::FixedDormandPrince { step_s } => Methods::Ode5(Ode5::new(step_s, t0)),
            SolverConfig::AdaptiveDormandPrince {
                rtol,
                atol,
                initial_step_s,
                max_step_s,
                min_step_s,
            } => Methods::Dopri(Dopri {
                control: Control::new(rtol, atol, initial_step_s, max_step_s, min_step_s),
            }),
            SolverConfig::Rosenbrock {
                rtol,
                atol,
                initial_step_s,
                max_step_s,
                min_step_s,
            } => Methods::Rosenbrock(Rosenbrock::new(Control::new(
                rtol,
                atol,
                initial_step_s,
                max_step_s,
                min_step_s,
            ))),
        };
        Ok(Stepper {
            s: State::new(t0, y0),
            method,
        })
    }

    /// Current time.
    pub fn t(&self) -> f64 {
        self.s.t
    }

    /// Current state.
    pub fn y(&self) -> &[f64; N] {
        &self.s.y
    }

    /// Work counters.
    pub fn stats(&self) -> SolverStats {
        self.s.stats
    }

    /// Rosenbrock work: `(Jacobians formed, factorisations of W)` (both 0 for the other
    /// methods).
    pub fn rosenbrock_work(&self) -> (u64, u64) {
        on_method!(&self.method, m => Method::<N>::work(m))
    }

    /// Time and state at the start of the last step.
    pub fn previous(&self) -> (f64, &[f64; N]) {
        (self.s.t_prev, &self.s.y_prev)
    }

    /// Cuts the last step short at `t` (inside it), e.g. at a located state event: the state
    /// becomes the continuous extension's value there and cached derivatives are forgotten.
    /// The continuous extension stays that of the whole step, so [`Stepper::dense`] still
    /// serves times before `t`.
    pub fn truncate<S: OdeSystem<N>>(&mut self, sys: &mut S, t: f64) {
        if t >= self.s.t || self.s.h_prev == 0.0 {
            return;
        }
        let y = self.dense(sys, t);
        on_method!(&mut self.method, m => Method::<N>::truncated(m));
        self.s.keep_end_state();
        self.s.y = y;
        self.s.t = t;
        self.invalidate();
    }

    /// Replaces the state after a discrete change (and forgets cached derivatives).
    pub fn set_state(&mut self, y: [f64; N]) {
        self.s.keep_end_state();
        self.s.y = y;
        self.invalidate();
    }

    /// Forgets cached derivatives: call when the system changed discretely (an event). The
    /// last step's continuous extension is kept for times before the present.
    pub fn invalidate(&mut self) {
        self.s.invalidate();
        on_method!(&mut self.method, m => Method::<N>::invalidate(m));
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
        if on_method!(&mut self.method, m => Method::<N>::restart(m)) {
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
        let s = &mut self.s;
        if s.at_end && !s.k7_valid && t == s.t && s.h_prev != 0.0 {
            let r = f(&s.y, &mut s.k[6]);
            s.k7_valid = true;
            s.k7_supplied = true;
            r
        } else {
            let mut dy = [0.0; N];
            f(&s.y, &mut dy)
        }
    }

    /// Takes one step, not beyond `t_limit` (which must be ahead of the current time), and
    /// locates the first zero of the system's root functions inside it
    /// ([`StepEnd::Root`]: the step is then cut there).
    pub fn step<S: OdeSystem<N>>(
        &mut self,
        sys: &mut S,
        t_limit: f64,
    ) -> Result<StepEnd, SolverError> {
        let s = &mut self.s;
        let end = on_method!(&mut self.method, m => m.step(s, sys, t_limit))?;
        if sys.root_count() == 0 {
            return Ok(end);
        }
        Ok(match self.first_root(sys) {
            Some((t_s, index)) => StepEnd::Root { t_s, index },
            None => end,
        })
    }

    /// The state at `t` inside the last step (`t_prev <= t <= t`), by the continuous extension.
    pub fn dense<S: OdeSystem<N>>(&mut self, sys: &mut S, t: f64) -> [f64; N] {
        self.dense_of(sys, t, 0..N, 0.0)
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

    /// [`Stepper::dense_states`] of a list of states known where it is called (a controller
    /// tick's): a copy of its own, so that the output samples' stays inlined where they are
    /// taken (one shared copy out of line took 1.5 x the samples' instructions).
    pub fn dense_listed<S: OdeSystem<N>, const K: usize>(
        &mut self,
        sys: &mut S,
        t: f64,
        states: [usize; K],
    ) -> [f64; N] {
        self.dense_of(sys, t, states.into_iter(), f64::NAN)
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
        if self.s.h_prev == 0.0 || t >= self.s.t {
            return self.s.y;
        }
        self.s.ensure_end_derivative(sys);
        let mut out = [fill; N];
        let s = &self.s;
        match &self.method {
            Methods::Rosenbrock(_) => Rosenbrock::dense(s, t, states, &mut out),
            Methods::Ode5(_) | Methods::Dopri(_) => s.dp_dense_of(t, states, &mut out),
        }
        sys.limit(&mut out);
        out
    }

    /// One component of [`Stepper::dense`], without [`OdeSystem::limit`] (for a state the limit
    /// does not touch): cheaper when only it is needed.
    pub fn dense_one<S: OdeSystem<N>>(&mut self, sys: &mut S, t: f64, n: usize) -> f64 {
        if self.s.h_prev == 0.0 || t >= self.s.t {
            return self.s.y[n];
        }
        self.s.ensure_end_derivative(sys);
        let s = &self.s;
        match &self.method {
            Methods::Rosenbrock(_) => Rosenbrock::dense_one(s, t, n),
            Methods::Ode5(_) | Methods::Dopri(_) => s.dp_dense(t, n),
        }
    }
}

#[cfg(test)]
mod tests;
