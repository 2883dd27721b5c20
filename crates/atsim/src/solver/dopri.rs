//! Adaptive Dormand-Prince 5(4) ([`super::SolverConfig::AdaptiveDormandPrince`]), and the
//! Dormand-Prince pair both explicit methods share: its tableau ([`DORMAND_PRINCE`]), its
//! stages and Hairer's continuous extension.
//!
//! The embedded fourth-order solution estimates the local error
//! `e = h sum_j (b_j - bhat_j) k_j`; a step is accepted when
//! `sqrt(mean((e_i / (atol + rtol max(|y0_i|, |y1_i|)))^2)) <= 1`, and the next step is
//! chosen by Hairer's PI controller, `h / fac` with `fac = err^0.17 err_prev^(-0.04) / 0.9`
//! clamped to [0.2, 10] (a rejected step: `fac = err^0.17 / 0.9` clamped to [1, 5]).
//! First-same-as-last: the seventh stage of an accepted step is the first of the next unless an
//! event invalidated it.
//!
//! Dense output is Hairer's fourth-order extension of the pair: with `th = (t - t0) / h`,
//! `y(t) = y0 + th (r2 + (1 - th) (r3 + th (r4 + (1 - th) r5)))`, `r2 = y1 - y0`,
//! `r3 = h f0 - r2`, `r4 = r2 - h f1 - r3`, `r5 = h sum_j d_j k_j` ([`DENSE`]).

use super::state::{Control, State};
use super::{Method, OdeSystem, SolverError, StepEnd};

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

impl<const N: usize> State<N> {
    /// The limited stage state `i` of a Dormand-Prince step of `h` (feedback states only).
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
    pub(super) fn dp_stages<S: OdeSystem<N>>(
        &mut self,
        sys: &mut S,
        h: f64,
        y1: &mut [f64; N],
        seventh: bool,
    ) {
        self.ensure_f0(sys);
        let mut ys = self.y;
        for i in 1..6 {
            self.stage_state(sys, i, h, &mut ys);
            // Written in place (the right-hand side may leave unused states' zeros alone).
            let t_i = self.t + DORMAND_PRINCE.c[i] * h;
            self.k[i] = [0.0; N];
            sys.rhs(t_i, &ys, &mut self.k[i]);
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
            self.k[6] = [0.0; N];
            sys.rhs(self.t + h, y1, &mut self.k[6]);
            self.stats.rhs_evals += 1;
        }
    }

    /// Component `n` of Hairer's Dormand-Prince extension at `t` (the end derivative must be
    /// valid).
    #[inline(always)]
    pub(super) fn dp_dense(&self, t: f64, n: usize) -> f64 {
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

    /// [`State::dp_dense`] of the states `states` into `out`.
    #[inline(always)]
    pub(super) fn dp_dense_of(
        &self,
        t: f64,
        states: impl Iterator<Item = usize>,
        out: &mut [f64; N],
    ) {
        for n in states {
            out[n] = self.dp_dense(t, n);
        }
    }

    /// The scaled RMS error of the embedded fourth-order solution for the stages of a step
    /// `h_try` to `y1`.
    #[inline]
    fn dp_error<S: OdeSystem<N>>(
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
}

/// Adaptive Dormand-Prince 5(4) with error control.
#[derive(Debug, Clone)]
pub(super) struct Dopri {
    pub(super) control: Control,
}

impl<const N: usize> Method<N> for Dopri {
    /// One accepted step of the adaptive Dormand-Prince pair, not beyond `t_limit`.
    fn step<S: OdeSystem<N>>(
        &mut self,
        s: &mut State<N>,
        sys: &mut S,
        t_limit: f64,
    ) -> Result<StepEnd, SolverError> {
        let Control {
            rtol,
            atol,
            max_step_s,
            min_step_s,
            ..
        } = self.control;
        let remaining = t_limit - s.t;
        let mut h = self.control.h.min(max_step_s);
        loop {
            let landing = h >= remaining * (1.0 - 1e-9) || remaining - h < 0.01 * min_step_s;
            let h_try = if landing { remaining } else { h };
            let mut y1 = [0.0; N];
            s.dp_stages(sys, h_try, &mut y1, true);
            let err = s.dp_error(sys, h_try, rtol, atol, &y1);
            // Hairer's PI step-size control (dopri5: beta = 0.04, safety 0.9).
            let fac11 = if err.is_finite() {
                err.powf(0.17)
            } else {
                f64::INFINITY
            };
            if err <= 1.0 {
                let fac = (fac11 / self.control.err_old.powf(0.04) / 0.9).clamp(0.2, 10.0);
                s.k1_valid = false;
                s.fsal = true;
                s.k7_valid = true;
                let next = (h.max(h_try) / fac).min(max_step_s);
                return self
                    .control
                    .accept(s, sys, err, next, h_try, landing, t_limit, y1);
            }
            s.stats.rejected += 1;
            let fac = (fac11 / 0.9).clamp(1.0, 5.0);
            h = h_try / fac;
            if h < min_step_s {
                return Err(SolverError::StepSizeUnderflow { t_s: s.t, h_s: h });
            }
        }
    }
}
