//! What every method shares: the time and state, the last step (its start, its end and the
//! stages its continuous extension reads), the cached derivatives and their validity, the
//! accepting of a step, and the adaptive methods' step-size bookkeeping ([`Control`]).
//!
//! The stage buffer `k` is the methods' common workspace: Dormand-Prince keeps its seven stages
//! there (`k[6]`, the derivative at the step's end, is the next step's first: first same as
//! last); the Rosenbrock method keeps `f(t, y)` in `k[0]`, its four transformed stages in
//! `k[1..=4]` and the end derivative for its interpolant in `k[6]`.

use super::{OdeSystem, SolverError, SolverStats, StepEnd};

/// The shared state of a [`super::Stepper`].
#[derive(Debug, Clone)]
pub(super) struct State<const N: usize> {
    pub(super) t: f64,
    pub(super) y: [f64; N],
    pub(super) k: [[f64; N]; 7],
    /// `k[0] == f(t, y)` is valid.
    pub(super) k1_valid: bool,
    /// `k[6] == f(t, y)` is valid and becomes `k[0]` at the next step (first same as last).
    pub(super) fsal: bool,
    /// `k[6] == f(t_prev + h_prev, y)` is valid (for dense output).
    pub(super) k7_valid: bool,
    /// `k[6]` was given by the caller ([`super::Stepper::with_end_derivative`]) and is counted
    /// as a right-hand-side evaluation where the stepper would have evaluated it.
    pub(super) k7_supplied: bool,
    pub(super) t_prev: f64,
    pub(super) h_prev: f64,
    pub(super) y_prev: [f64; N],
    /// State at the end of the last step (`t_prev + h_prev`): the continuous extension's end,
    /// kept when the step is cut short or the state is changed afterwards (see
    /// [`State::end_state`]).
    pub(super) y_end: [f64; N],
    /// `y` still holds the last step's end and `y_end` is not written yet (it is when `y`
    /// changes).
    pub(super) end_in_y: bool,
    /// `(t, y)` is still the last step's end, untouched.
    pub(super) at_end: bool,
    /// Propagated state of the last attempt before the limit was applied.
    pub(super) y_raw: [f64; N],
    pub(super) stats: SolverStats,
}

impl<const N: usize> State<N> {
    /// At `(t0, y0)`, before any step.
    pub(super) fn new(t0: f64, y0: [f64; N]) -> Self {
        State {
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
            stats: SolverStats::default(),
        }
    }

    /// Writes the last step's end into `y_end` before `y` changes.
    #[inline]
    pub(super) fn keep_end_state(&mut self) {
        if self.end_in_y {
            self.y_end = self.y;
            self.end_in_y = false;
        }
    }

    /// The state at the end of the last step.
    #[inline(always)]
    pub(super) fn end_state(&self) -> &[f64; N] {
        if self.end_in_y {
            &self.y
        } else {
            &self.y_end
        }
    }

    /// Forgets the cached derivatives (the methods forget their own, see
    /// [`super::Method::invalidate`]).
    #[inline(always)]
    pub(super) fn invalidate(&mut self) {
        self.k1_valid = false;
        self.fsal = false;
        self.at_end = false;
    }

    /// The first non-finite value of `y1`, as the error of a step ending at `t_new`.
    #[inline(always)]
    pub(super) fn check_finite(y1: &[f64; N], t_new: f64) -> Result<(), SolverError> {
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

    /// [`State::accept`] of a step whose start is already in `y_prev` and whose new state is
    /// already in `y`, limited and accounted ([`OdeSystem::on_accept`]); a non-finite one puts
    /// the start back.
    pub(super) fn accept_in_place(&mut self, t_new: f64, h: f64) -> Result<(), SolverError> {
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

    /// Accepts a step of `h` to `(t_new, y1)` (limited; the propagated state before the limit
    /// is in `y_raw`).
    pub(super) fn accept<S: OdeSystem<N>>(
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

    /// Makes `k[0] = f(t, y)` valid (from the cached end-of-step derivative when there is one).
    #[inline(always)]
    pub(super) fn ensure_f0<S: OdeSystem<N>>(&mut self, sys: &mut S) {
        if self.fsal {
            self.k[0] = self.k[6];
            self.fsal = false;
            self.k1_valid = true;
        }
        if !self.k1_valid {
            self.k[0] = [0.0; N];
            sys.rhs(self.t, &self.y, &mut self.k[0]);
            self.stats.rhs_evals += 1;
            self.k1_valid = true;
        }
    }

    /// Makes `k[6]` the derivative at the last step's end (fixed-step mode computes it only
    /// when an output needs it; `k[0..6]` still belong to the last step).
    ///
    /// The evaluation is a function of its own, called at most once a step: inlined, it made
    /// every dense-output call save and restore its registers (ten instructions a call on
    /// `compact`, where the end derivative is nearly always valid already).
    #[inline(always)]
    pub(super) fn ensure_end_derivative<S: OdeSystem<N>>(&mut self, sys: &mut S) {
        if self.k7_supplied {
            self.k7_supplied = false;
            self.stats.rhs_evals += 1;
            self.fsal = self.at_end;
        }
        if !self.k7_valid {
            self.end_derivative(sys);
        }
    }

    /// Evaluates `k[6]`, the derivative at the last step's end.
    #[inline(never)]
    fn end_derivative<S: OdeSystem<N>>(&mut self, sys: &mut S) {
        // (`end_state` with the fields borrowed apart, so that `k[6]` is written in place.)
        let y_end = if self.end_in_y { &self.y } else { &self.y_end };
        self.k[6] = [0.0; N];
        sys.rhs(self.t_prev + self.h_prev, y_end, &mut self.k[6]);
        self.stats.rhs_evals += 1;
        self.k7_valid = true;
        // The next step starts from it only if nothing changed since.
        self.fsal = self.at_end;
    }
}

/// An adaptive method's settings and step-size bookkeeping.
#[derive(Debug, Clone)]
pub(super) struct Control {
    pub(super) rtol: f64,
    pub(super) atol: f64,
    pub(super) initial_step_s: f64,
    pub(super) max_step_s: f64,
    pub(super) min_step_s: f64,
    /// The next step to try.
    pub(super) h: f64,
    /// Error of the last accepted step (PI controller).
    pub(super) err_old: f64,
}

impl Control {
    /// Settings as [`super::SolverConfig`] holds them; the first step is `initial_step_s` (at
    /// most `max_step_s`).
    pub(super) fn new(
        rtol: f64,
        atol: f64,
        initial_step_s: f64,
        max_step_s: f64,
        min_step_s: f64,
    ) -> Self {
        Control {
            rtol,
            atol,
            initial_step_s,
            max_step_s,
            min_step_s,
            h: initial_step_s.min(max_step_s),
            err_old: 1e-4,
        }
    }

    /// Accepts a step of `h_try` with error `err`: remembers the error for the PI controller
    /// and the next step `next_h` (what the controller wants, even when a landing shortened
    /// this one), and says whether the step landed on `t_limit`.
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    pub(super) fn accept<S: OdeSystem<N>, const N: usize>(
        &mut self,
        s: &mut State<N>,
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
        let t_new = if landing { t_limit } else { s.t + h_try };
        s.accept(sys, t_new, h_try, y1)?;
        Ok(if landing {
            StepEnd::ReachedLimit
        } else {
            StepEnd::Advanced
        })
    }
}
