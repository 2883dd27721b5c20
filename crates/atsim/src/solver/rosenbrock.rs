//! The linearly implicit method for the stiff compliant drivelines
//! ([`super::SolverConfig::Rosenbrock`]): the Rosenbrock-W method ROS34PW2 of Rang and
//! Angermann ([`ROS34PW2`]), order 3 with an embedded order-2 error estimate, L-stable and
//! stiffly accurate.
//!
//! Each step solves four linear systems with `W = I - gamma h T`, in Hairer and Wanner's
//! transformed stages `u_i = sum_{j<=i} gamma_ij k_j` ([`RosenbrockU`]):
//! `(I / (gamma h) - T) u_i = f(t + c_i h, y + sum_j a'_ij u_j) +
//! sum_j (c'_ij / h) u_j + h d_i df/dt`, `y1 = y + sum_i m_i u_i` (the same method, without
//! the products of `T` with the stages). `T` is a forward-difference Jacobian of the first
//! `m = `[`OdeSystem::feedback`] states with respect to themselves, together with a
//! forward-difference `df/dt` of those states; its rows and columns for the quadratures are
//! zero, so only the leading `m x m` block of `W` is factorised ([`super::linalg`]) and the
//! quadratures are integrated explicitly by the method's own weights,
//! `q1 = q0 + h sum_i b_i f_q(t + c_i h, Y_i)` (a W-method keeps its order 3 with any `T`;
//! the test `rosenbrock_keeps_its_order_with_an_approximate_jacobian` checks it).
//!
//! `T` and the factors of `W` are kept across steps ([`RosState`]): `T` is formed anew after
//! [`super::Stepper::invalidate`] (events, controller decisions), after a rejection with an old
//! `T`, and after an accepted step that cannot grow once `T` has served four steps (a W-method
//! keeps its order with an old `T`, not its stability); `W` is factorised again only when
//! `gamma h` changes or `T` was formed. Error control as for the adaptive Dormand-Prince (same
//! scaled RMS norm over all states) with a PI controller for the order-2 estimate
//! (`h err^(-0.7/3) err_prev^(0.4/3)`, safety 0.9). After [`super::Stepper::restart`] the next
//! step is `initial_step_s` (or less) and the growth is capped at [`ROS_RESTART_GROWTH`] per step
//! for [`ROS_RESTART_STEPS`] steps.
//!
//! Dense output is the cubic Hermite interpolant of the step's end states and derivatives
//! (third order, like the method): with `th = (t - t0) / h` and `dy = y1 - y0`,
//! `y(t) = y0 + th dy + th (th - 1) ((1 - 2 th) dy + (th - 1) h f0 + th h f1)`. Four
//! right-hand sides per step (the end derivative is the next step's first stage) plus at most
//! `m + 1` per Jacobian: a column is zero without an evaluation when the right-hand side does
//! not read its state ([`OdeSystem::reads`]) or the limit takes its perturbation back (a stuck
//! clutch's speed), and so is `df/dt` when the system is steady at `t`
//! ([`OdeSystem::steady_at`]).

use super::linalg::{lu_factor, lu_solve};
use super::state::{Control, State};
use super::{Method, OdeSystem, SolverError, StepEnd};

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

/// Accepted steps a Rosenbrock Jacobian serves at least before a step that cannot grow forms it
/// anew (events and rejections form it anew at once).
const ROS_JACOBIAN_AGE: u32 = 4;

/// Largest growth of a Rosenbrock step per accepted step during the [`ROS_RESTART_STEPS`]
/// steps after a [`super::Stepper::restart`].
const ROS_RESTART_GROWTH: f64 = 2.0;
/// Accepted steps whose growth is capped after a [`super::Stepper::restart`].
const ROS_RESTART_STEPS: u32 = 8;

/// The Rosenbrock-W method's linear algebra and its bookkeeping: the Jacobian of the feedback
/// block, the factorised iteration matrix, and when to form them anew.
#[derive(Debug, Clone)]
pub(super) struct RosState<const N: usize> {
    /// Finite-difference Jacobian by columns, `jac[j][n] = df_n/dy_j`, for `j, n < m` (the
    /// feedback block; the W-method's matrix has zero rows and columns for the quadratures).
    pub(super) jac: [[f64; N]; N],
    /// Finite-difference `df/dt` at the Jacobian's point (feedback rows).
    pub(super) dfdt: [f64; N],
    /// `jac` and `dfdt` may be used (a W-method keeps its order with any matrix).
    pub(super) jac_valid: bool,
    /// `jac` was formed at the current `(t, y)`: forming it again would change nothing.
    jac_fresh: bool,
    /// Accepted steps since `jac` was formed.
    jac_age: u32,
    /// LU factors of the feedback block of `W = I - gamma h J` and the pivots.
    lu: [[f64; N]; N],
    piv: [usize; N],
    /// `gamma h` the factors are for (0: none).
    pub(super) lu_gh: f64,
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

/// A test's check of the columns [`Rosenbrock::jacobian`] skips (unread states, perturbations
/// the limit takes back): each column evaluated, bit for bit the Jacobian formed, at the
/// Jacobian's point and at random states near it (enabled per thread).
#[cfg(test)]
pub(super) mod check {
    use super::{OdeSystem, Rosenbrock, State};
    use std::cell::Cell;

    thread_local! {
        /// Jacobians checked (`None`: off).
        pub(in crate::solver) static CHECKED: Cell<Option<u64>> = const { Cell::new(None) };
        static SEED: Cell<u64> = const { Cell::new(0x9e37_79b9_7f4a_7c15) };
    }

    fn uniform() -> f64 {
        SEED.with(|s| {
            let x = s
                .get()
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1_442_695_040_888_963_407);
            s.set(x);
            (x >> 11) as f64 / (1u64 << 53) as f64
        })
    }

    /// Every column differenced at `(t, y)` with `f0 = f(t, y)`, none skipped, against `jac`.
    fn compare<const N: usize, S: OdeSystem<N>>(
        sys: &mut S,
        t: f64,
        y: &[f64; N],
        f0: &[f64; N],
        jac: &[[f64; N]; N],
    ) {
        let m = sys.feedback().min(N);
        for j in 0..m {
            let delta = (f64::EPSILON * y[j].abs().max(1e-5)).sqrt();
            let mut yp = *y;
            yp[j] += delta;
            sys.limit(&mut yp);
            let mut f = [0.0; N];
            sys.rhs(t, &yp, &mut f);
            for n in 0..m {
                let d = (f[n] - f0[n]) / delta;
                assert_eq!(
                    jac[j][n].to_bits(),
                    d.to_bits(),
                    "column {j} row {n} at t = {t}: formed {} against {d}",
                    jac[j][n]
                );
            }
        }
    }

    pub(super) fn skipped_columns<const N: usize, S: OdeSystem<N>>(
        r: &Rosenbrock<N>,
        s: &State<N>,
        sys: &mut S,
        dt_max: f64,
    ) {
        let Some(n) = CHECKED.with(|c| c.take()) else {
            return;
        };
        compare(sys, s.t, &s.y, &s.k[0], &r.ros.jac);
        // Random states near `y` in the same mode: each feedback state moved by up to 1 %.
        let m = sys.feedback().min(N);
        for _ in 0..3 {
            let (mut r2, mut s2) = (r.clone(), s.clone());
            for v in s2.y.iter_mut().take(m) {
                *v += (uniform() - 0.5) * 0.02 * v.abs().max(1e-3);
            }
            sys.limit(&mut s2.y);
            let y = s2.y;
            sys.rhs(s.t, &y, &mut s2.k[0]);
            r2.jacobian(&mut s2, sys, dt_max);
            compare(sys, s.t, &s2.y, &s2.k[0], &r2.ros.jac);
        }
        CHECKED.with(|c| c.set(Some(n + 1)));
    }
}

/// The adaptive Rosenbrock-W method ROS34PW2.
#[derive(Debug, Clone)]
pub(super) struct Rosenbrock<const N: usize> {
    pub(super) control: Control,
    /// The Jacobian, the iteration matrix and their bookkeeping.
    pub(super) ros: RosState<N>,
    /// Accepted steps left whose growth is capped at [`ROS_RESTART_GROWTH`] after a
    /// [`super::Stepper::restart`].
    restart_steps: u32,
}

impl<const N: usize> Rosenbrock<N> {
    /// With the settings `control`, no Jacobian yet.
    pub(super) fn new(control: Control) -> Self {
        Rosenbrock {
            control,
            ros: RosState::new(),
            restart_steps: 0,
        }
    }

    /// Forms the Jacobian's feedback columns and `df/dt` by forward differences at `(t, y)`
    /// (`k[0]` must hold `f(t, y)`); perturbed states are limited like stage states, so this is
    /// the Jacobian of the limited system. `dt_max` keeps the time difference inside the segment.
    /// A column whose difference is zero without evaluating it is not evaluated: a state the
    /// right-hand side does not read ([`OdeSystem::reads`]), a perturbation the limit takes
    /// back (a stuck clutch's speed: the limited state is `y` itself, so `f` is `f(t, y)`), and
    /// `df/dt` of a system steady at `t` ([`OdeSystem::steady_at`]).
    fn jacobian<S: OdeSystem<N>>(&mut self, s: &mut State<N>, sys: &mut S, dt_max: f64) {
        let m = sys.feedback().min(N);
        let f0 = s.k[0];
        let mut f = [0.0; N];
        // `f0 = f(t, y)` is `f` of every state the limit maps to `y` only when `y` is limited.
        let mut y_lim = s.y;
        sys.limit(&mut y_lim);
        let limited = y_lim == s.y;
        let mut evals = 0;
        for j in 0..m {
            // Hairer and Wanner's RODAS increment.
            let delta = (f64::EPSILON * s.y[j].abs().max(1e-5)).sqrt();
            let mut yp = s.y;
            yp[j] += delta;
            sys.limit(&mut yp);
            if !sys.reads(j) || (limited && yp == s.y) {
                self.ros.jac[j] = [0.0; N];
                continue;
            }
            sys.rhs(s.t, &yp, &mut f);
            evals += 1;
            for n in 0..m {
                self.ros.jac[j][n] = (f[n] - f0[n]) / delta;
            }
        }
        let mut dt = f64::EPSILON.sqrt() * s.t.abs().max(1.0);
        if dt_max > 0.0 {
            dt = dt.min(dt_max);
        }
        if sys.steady_at(s.t, dt) {
            self.ros.dfdt = [0.0; N];
        } else {
            sys.rhs(s.t + dt, &s.y, &mut f);
            evals += 1;
            for n in 0..m {
                self.ros.dfdt[n] = (f[n] - f0[n]) / dt;
            }
        }
        s.stats.rhs_evals += evals;
        let ros = &mut self.ros;
        ros.jacobians += 1;
        ros.jac_valid = true;
        ros.jac_fresh = true;
        ros.jac_age = 0;
        ros.lu_gh = 0.0;
        #[cfg(test)]
        check::skipped_columns(self, s, sys, dt_max);
    }

    /// One attempt of ROS34PW2 with step `h` from `(t, y)`: the transformed stages
    /// ([`RosenbrockU`]) go to `k[1..=4]` (for the quadratures `k_i = h f_i` itself), the
    /// propagated (limited) state to `y1`; returns the scaled RMS error, infinite when the
    /// iteration matrix is singular. `W` is factorised only when `gamma h` differs from that of
    /// the factors held.
    fn attempt<S: OdeSystem<N>>(
        &mut self,
        s: &mut State<N>,
        sys: &mut S,
        h: f64,
        y1: &mut [f64; N],
    ) -> f64 {
        let m = sys.feedback().min(N);
        // The system's whole feedback block is a constant of its type: the loops over it unroll.
        let full = S::FEEDBACK.min(N);
        if m == full {
            self.stages(s, sys, h, y1, full)
        } else {
            self.stages(s, sys, h, y1, m)
        }
    }

    /// [`Rosenbrock::attempt`] over the feedback block `0..m`.
    #[inline(always)]
    fn stages<S: OdeSystem<N>>(
        &mut self,
        s: &mut State<N>,
        sys: &mut S,
        h: f64,
        y1: &mut [f64; N],
        m: usize,
    ) -> f64 {
        let (rtol, atol) = (self.control.rtol, self.control.atol);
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
        let mut ys = s.y;
        for i in 0..4 {
            // f(t + c_i h, y + sum_j a'_ij u_j) into the stage's slot, then its right-hand side.
            let (done, rest) = s.k.split_at_mut(1 + i);
            let x = &mut rest[0];
            if i == 0 {
                *x = done[0];
            } else {
                for n in 0..m {
                    let mut acc = 0.0;
                    for j in 0..i {
                        acc += r.a[i][j] * done[1 + j][n];
                    }
                    ys[n] = s.y[n] + acc;
                }
                sys.limit(&mut ys);
                *x = [0.0; N];
                sys.rhs(s.t + r.nodes[i] * h, &ys, x);
                s.stats.rhs_evals += 1;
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
        let y0 = &s.y;
        let mut add = |n: usize, w: &[f64; 4], we: &[f64; 4], k: &[[f64; N]; 7]| {
            let mut acc = 0.0;
            let mut e = 0.0;
            for i in 0..4 {
                acc += w[i] * k[1 + i][n];
                e += we[i] * k[1 + i][n];
            }
            y1[n] = y0[n] + acc;
            let sc = atol + rtol * y0[n].abs().max(y1[n].abs());
            let q = e / sc;
            sum += q * q;
        };
        for n in 0..m {
            add(n, &r.m, &r.e, &s.k);
        }
        for n in m..N {
            add(n, &ROS34PW2.b, &ROS34PW2_ERR, &s.k);
        }
        s.y_raw = *y1;
        sys.limit(y1);
        let err = (sum / sys.norm_states() as f64).sqrt();
        if err.is_finite() {
            err
        } else {
            f64::INFINITY
        }
    }

    /// The interpolant at `t` of the states `states` into `out` (the end derivative `k[6]` must
    /// be valid).
    #[inline(always)]
    pub(super) fn dense(
        s: &State<N>,
        t: f64,
        states: impl Iterator<Item = usize>,
        out: &mut [f64; N],
    ) {
        let c = Self::hermite_weights(s, t);
        for n in states {
            out[n] = Self::hermite_with(s, &c, n);
        }
    }

    /// Component `n` of [`Rosenbrock::dense`].
    #[inline]
    pub(super) fn dense_one(s: &State<N>, t: f64, n: usize) -> f64 {
        Self::hermite_with(s, &Self::hermite_weights(s, t), n)
    }

    /// The Hermite interpolant's weights at `t`: `(th, th (th - 1), 1 - 2 th, (th - 1) h, th h)`
    /// with `th = (t - t0) / h`.
    #[inline(always)]
    fn hermite_weights(s: &State<N>, t: f64) -> [f64; 5] {
        let h = s.h_prev;
        let th = ((t - s.t_prev) / h).clamp(0.0, 1.0);
        [th, th * (th - 1.0), 1.0 - 2.0 * th, (th - 1.0) * h, th * h]
    }

    /// Component `n` of the interpolant with the weights `c` of
    /// [`Rosenbrock::hermite_weights`]: `y0 + th dy + th (th - 1) ((1 - 2 th) dy +
    /// (th - 1) h f0 + th h f1)`, `dy = y1 - y0`.
    #[inline(always)]
    fn hermite_with(s: &State<N>, c: &[f64; 5], n: usize) -> f64 {
        let y0 = s.y_prev[n];
        let dy = s.end_state()[n] - y0;
        y0 + c[0] * dy + c[1] * (c[2] * dy + c[3] * s.k[0][n] + c[4] * s.k[6][n])
    }
}

impl<const N: usize> Method<N> for Rosenbrock<N> {
    fn step<S: OdeSystem<N>>(
        &mut self,
        s: &mut State<N>,
        sys: &mut S,
        t_limit: f64,
    ) -> Result<StepEnd, SolverError> {
        let Control {
            max_step_s,
            min_step_s,
            ..
        } = self.control;
        let remaining = t_limit - s.t;
        let mut h = self.control.h.min(max_step_s);
        s.ensure_f0(sys);
        loop {
            let landing = h >= remaining * (1.0 - 1e-9) || remaining - h < 0.01 * min_step_s;
            let h_try = if landing { remaining } else { h };
            if !self.ros.jac_valid {
                self.jacobian(s, sys, 0.5 * remaining);
            }
            let mut y1 = [0.0; N];
            let err = self.attempt(s, sys, h_try, &mut y1);
            // Error estimate of order 2: exponent 1/3; PI control (0.7/3, 0.4/3), safety 0.9.
            if err <= 1.0 {
                let fac =
                    (err.max(1e-10).powf(0.7 / 3.0) / self.control.err_old.powf(0.4 / 3.0) / 0.9)
                        .clamp(1.0 / 6.0, 5.0);
                s.k1_valid = false;
                s.fsal = false;
                s.k7_valid = false;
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
                return self
                    .control
                    .accept(s, sys, err, next, h_try, landing, t_limit, y1);
            }
            s.stats.rejected += 1;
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
                return Err(SolverError::StepSizeUnderflow { t_s: s.t, h_s: h });
            }
        }
    }

    fn invalidate(&mut self) {
        self.ros.event();
    }

    fn restart(&mut self) -> bool {
        let c = &mut self.control;
        c.h = c.h.min(c.initial_step_s.min(c.max_step_s));
        self.restart_steps = ROS_RESTART_STEPS;
        true
    }

    fn work(&self) -> (u64, u64) {
        (self.ros.jacobians, self.ros.factorisations)
    }
}
