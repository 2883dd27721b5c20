use super::linalg::{lu_factor, lu_solve};
use super::*;

/// y' = -y, y(0) = 1.
struct Decay;
impl OdeSystem<1> for Decay {
    fn rhs(&mut self, _t: f64, y: &[f64; 1], dy: &mut [f64; 1]) {
        dy[0] = -y[0];
    }
}

/// Harmonic oscillator x'' = -w^2 x with a time-dependent forcing-free exact solution.
struct Oscillator {
    w: f64,
}
impl OdeSystem<2> for Oscillator {
    fn rhs(&mut self, _t: f64, y: &[f64; 2], dy: &mut [f64; 2]) {
        dy[0] = y[1];
        dy[1] = -self.w * self.w * y[0];
    }
}

/// y' = 1 with the limit y <= 0.5.
struct Limited;
impl OdeSystem<1> for Limited {
    fn rhs(&mut self, _t: f64, y: &[f64; 1], dy: &mut [f64; 1]) {
        dy[0] = if y[0] >= 0.5 { 0.0 } else { 1.0 };
    }
    fn limit(&self, y: &mut [f64; 1]) {
        y[0] = y[0].min(0.5);
    }
}

fn run<S: OdeSystem<N>, const N: usize>(
    cfg: SolverConfig,
    sys: &mut S,
    y0: [f64; N],
    t_end: f64,
) -> Stepper<N> {
    let mut st = Stepper::new(cfg, 0.0, y0).unwrap();
    while st.step(sys, t_end).unwrap() != StepEnd::ReachedLimit {}
    st
}

fn adaptive(rtol: f64) -> SolverConfig {
    SolverConfig::AdaptiveDormandPrince {
        rtol,
        atol: rtol * 1e-2,
        initial_step_s: 1e-3,
        max_step_s: 1.0,
        min_step_s: 1e-12,
    }
}

#[test]
fn fixed_step_is_fifth_order() {
    let err = |h: f64| {
        let st = run(
            SolverConfig::FixedDormandPrince { step_s: h },
            &mut Decay,
            [1.0],
            1.0,
        );
        (st.y()[0] - (-1.0f64).exp()).abs()
    };
    let (e1, e2) = (err(0.1), err(0.05));
    let order = (e1 / e2).log2();
    assert!(e1 < 1e-7, "error {e1}");
    assert!((4.6..5.6).contains(&order), "observed order {order}");
}

#[test]
fn fixed_step_counts_steps_on_its_grid() {
    let st = run(
        SolverConfig::FixedDormandPrince { step_s: 0.01 },
        &mut Decay,
        [1.0],
        30.0,
    );
    assert_eq!(st.stats().steps, 3000);
    assert_eq!(st.stats().rhs_evals, 6 * 3000);
    assert_eq!(st.t(), 30.0);
}

#[test]
fn fixed_step_keeps_its_grid_around_off_grid_limits() {
    // Landing on 0.015 splits one step; the grid continues at 0.02, 0.03, ...
    let cfg = SolverConfig::FixedDormandPrince { step_s: 0.01 };
    let mut st = Stepper::new(cfg, 0.0, [1.0]).unwrap();
    let mut times = vec![];
    for limit in [0.015, 0.05] {
        loop {
            let end = st.step(&mut Decay, limit).unwrap();
            times.push(st.t());
            if end == StepEnd::ReachedLimit {
                break;
            }
        }
    }
    let expect = [0.01, 0.015, 0.02, 0.03, 0.04, 0.05];
    assert_eq!(times.len(), expect.len());
    for (a, b) in times.iter().zip(expect) {
        assert!((a - b).abs() < 1e-12, "{a} vs {b}");
    }
}

#[test]
fn adaptive_meets_its_tolerance_on_the_oscillator() {
    let w = 3.0;
    let mut sys = Oscillator { w };
    let st = run(adaptive(1e-10), &mut sys, [1.0, 0.0], 10.0);
    let exact = [(w * 10.0).cos(), -w * (w * 10.0).sin()];
    assert!((st.y()[0] - exact[0]).abs() < 1e-7, "{:?}", st.y());
    assert!((st.y()[1] - exact[1]).abs() < 3e-7, "{:?}", st.y());
    // Tighter tolerance, fewer errors: the controller works.
    let loose = run(adaptive(1e-5), &mut sys, [1.0, 0.0], 10.0);
    assert!(loose.stats().steps < st.stats().steps);
    assert!((loose.y()[0] - exact[0]).abs() > (st.y()[0] - exact[0]).abs());
}

#[test]
fn fixed_and_adaptive_agree() {
    let mut sys = Oscillator { w: 2.0 };
    let a = run(adaptive(1e-11), &mut sys, [0.3, 1.0], 5.0);
    let f = run(
        SolverConfig::FixedDormandPrince { step_s: 0.002 },
        &mut sys,
        [0.3, 1.0],
        5.0,
    );
    for n in 0..2 {
        assert!((a.y()[n] - f.y()[n]).abs() < 1e-9);
    }
}

#[test]
fn dense_output_is_fourth_order_accurate() {
    // Cubic Hermite alone would be off by ~1e-7 here; the continuous extension by ~1e-9.
    for cfg in [
        SolverConfig::FixedDormandPrince { step_s: 0.1 },
        SolverConfig::AdaptiveDormandPrince {
            rtol: 1e-3,
            atol: 1e-3,
            initial_step_s: 0.1,
            max_step_s: 0.1,
            min_step_s: 1e-9,
        },
    ] {
        let mut st = Stepper::new(cfg, 0.0, [1.0]).unwrap();
        st.step(&mut Decay, 1.0).unwrap();
        let h = st.t();
        for th in [0.25, 0.5, 0.75] {
            let y = st.dense(&mut Decay, th * h)[0];
            let e = (y - (-th * h).exp()).abs();
            assert!(e < 2e-8, "theta {th}: error {e}");
        }
    }
}

#[test]
fn lands_exactly_on_limits() {
    let mut st = Stepper::new(adaptive(1e-6), 0.0, [1.0]).unwrap();
    for &limit in &[0.04, 0.08, 0.123_456, 1.0] {
        while st.step(&mut Decay, limit).unwrap() != StepEnd::ReachedLimit {}
        assert_eq!(st.t(), limit);
    }
}

#[test]
fn limited_integrator_holds_the_limit() {
    for cfg in [
        SolverConfig::FixedDormandPrince { step_s: 0.03 },
        adaptive(1e-8),
    ] {
        let st = run(cfg, &mut Limited, [0.0], 2.0);
        assert_eq!(st.y()[0], 0.5);
    }
}

#[test]
fn refuses_bad_settings() {
    assert!(Stepper::new(SolverConfig::FixedDormandPrince { step_s: 0.0 }, 0.0, [0.0]).is_err());
    assert!(Stepper::new(
        SolverConfig::AdaptiveDormandPrince {
            rtol: 1e-6,
            atol: 1e-6,
            initial_step_s: 1e-3,
            max_step_s: 1e-4,
            min_step_s: 1e-3,
        },
        0.0,
        [0.0]
    )
    .is_err());
}

#[test]
fn reports_non_finite_states() {
    struct Blowup;
    impl OdeSystem<1> for Blowup {
        fn rhs(&mut self, _t: f64, y: &[f64; 1], dy: &mut [f64; 1]) {
            dy[0] = y[0] * y[0] * 1e300;
        }
    }
    let mut st =
        Stepper::new(SolverConfig::FixedDormandPrince { step_s: 0.1 }, 0.0, [1.0]).unwrap();
    assert!(matches!(
        st.step(&mut Blowup, 1.0),
        Err(SolverError::NonFinite { .. })
    ));
}

fn rosenbrock(rtol: f64, max_step_s: f64) -> SolverConfig {
    SolverConfig::Rosenbrock {
        rtol,
        atol: rtol,
        initial_step_s: 1e-3,
        max_step_s,
        min_step_s: 1e-12,
    }
}

/// y' = A y + (0, sin t) with a lightly damped oscillator (eigenvalues -0.5 +- 2i) and a
/// time-dependent forcing: checks the df/dt term too.
struct ForcedOscillator;
impl OdeSystem<2> for ForcedOscillator {
    fn rhs(&mut self, t: f64, y: &[f64; 2], dy: &mut [f64; 2]) {
        dy[0] = y[1];
        dy[1] = -4.25 * y[0] - y[1] + t.sin();
    }
}

/// Steps a fixed `h` with the Rosenbrock method (limits on the grid), to measure its order.
fn rosenbrock_fixed<S: OdeSystem<N>, const N: usize>(
    sys: &mut S,
    y0: [f64; N],
    h: f64,
    steps: usize,
) -> [f64; N] {
    // Loose tolerances: every step is accepted; limits every h fix the step.
    let cfg = SolverConfig::Rosenbrock {
        rtol: 1e3,
        atol: 1e3,
        initial_step_s: h,
        max_step_s: h,
        min_step_s: 1e-12,
    };
    let mut st = Stepper::new(cfg, 0.0, y0).unwrap();
    for k in 1..=steps {
        assert_eq!(st.step(sys, k as f64 * h).unwrap(), StepEnd::ReachedLimit);
    }
    *st.y()
}

#[test]
fn rosenbrock_is_third_order() {
    let reference = run(adaptive(1e-12), &mut ForcedOscillator, [1.0, 0.0], 2.0);
    let err = |n: usize| {
        let y = rosenbrock_fixed(&mut ForcedOscillator, [1.0, 0.0], 2.0 / n as f64, n);
        (y[0] - reference.y()[0]).hypot(y[1] - reference.y()[1])
    };
    let (e1, e2) = (err(40), err(80));
    let order = (e1 / e2).log2();
    assert!(
        (2.7..3.4).contains(&order),
        "observed order {order} ({e1:e}, {e2:e})"
    );
}

/// y' = -1000 (y - cos t): stiff, the solution follows cos t closely.
struct Stiff;
impl OdeSystem<1> for Stiff {
    fn rhs(&mut self, t: f64, y: &[f64; 1], dy: &mut [f64; 1]) {
        dy[0] = -1000.0 * (y[0] - t.cos());
    }
}

#[test]
fn rosenbrock_takes_long_steps_on_a_stiff_problem() {
    let t_end = 10.0f64;
    // Exact: the particular solution k (k cos t + sin t) / (k^2 + 1) and the decayed transient.
    let exact = {
        let (k, t) = (1000.0f64, t_end);
        let p = k * (k * t.cos() + t.sin()) / (k * k + 1.0);
        p + (0.0 - k * k / (k * k + 1.0)) * (-k * t).exp()
    };
    let dp = run(adaptive(1e-6), &mut Stiff, [0.0], t_end);
    let ros = run(rosenbrock(1e-6, 1.0), &mut Stiff, [0.0], t_end);
    let (e_dp, e_ros) = ((dp.y()[0] - exact).abs(), (ros.y()[0] - exact).abs());
    assert!(e_ros < 1e-5, "Rosenbrock error {e_ros:e}");
    assert!(e_dp < 1e-5, "DP5 error {e_dp:e}");
    assert!(
        ros.stats().steps * 10 < dp.stats().steps,
        "Rosenbrock {} steps, DP5 {}",
        ros.stats().steps,
        dp.stats().steps
    );
}

#[test]
fn rosenbrock_agrees_with_dormand_prince() {
    let w = 3.0;
    let mut sys = Oscillator { w };
    let ros = run(rosenbrock(1e-9, 1.0), &mut sys, [1.0, 0.0], 10.0);
    let dp = run(adaptive(1e-11), &mut sys, [1.0, 0.0], 10.0);
    for n in 0..2 {
        assert!(
            (ros.y()[n] - dp.y()[n]).abs() < 1e-6,
            "{:?} vs {:?}",
            ros.y(),
            dp.y()
        );
    }
    // Dense output: the cubic Hermite interpolant inside the last step.
    let mut st = Stepper::new(rosenbrock(1e-6, 0.1), 0.0, [1.0]).unwrap();
    st.step(&mut Decay, 1.0).unwrap();
    st.step(&mut Decay, 1.0).unwrap();
    let (t0, _) = st.previous();
    let t = 0.5 * (t0 + st.t());
    let e = (st.dense(&mut Decay, t)[0] - (-t).exp()).abs();
    assert!(e < 1e-7, "dense error {e:e}");
}

/// y' = -y with a quadrature q' = y^2 that the right-hand side does not read.
struct DecayWithEnergy;
impl OdeSystem<2> for DecayWithEnergy {
    const FEEDBACK: usize = 1;
    fn rhs(&mut self, _t: f64, y: &[f64; 2], dy: &mut [f64; 2]) {
        dy[0] = -y[0];
        dy[1] = y[0] * y[0];
    }
}

#[test]
fn rosenbrock_integrates_quadratures() {
    let st = run(rosenbrock(1e-9, 1.0), &mut DecayWithEnergy, [1.0, 0.0], 3.0);
    let exact = 0.5 * (1.0 - (-6.0f64).exp());
    assert!((st.y()[1] - exact).abs() < 1e-7, "{:?}", st.y());
    assert!((st.y()[0] - (-3.0f64).exp()).abs() < 1e-8);
}

#[test]
fn rosenbrock_holds_limits_and_lands() {
    let st = run(rosenbrock(1e-8, 1.0), &mut Limited, [0.0], 2.0);
    assert_eq!(st.y()[0], 0.5);
    let mut st = Stepper::new(rosenbrock(1e-6, 1.0), 0.0, [1.0]).unwrap();
    for &limit in &[0.04, 0.08, 0.123_456, 1.0] {
        while st.step(&mut Decay, limit).unwrap() != StepEnd::ReachedLimit {}
        assert_eq!(st.t(), limit);
    }
    assert!(Stepper::new(rosenbrock(0.0, 1.0), 0.0, [0.0]).is_err());
}

#[test]
fn lu_solves_with_row_exchanges() {
    // Pivoting exchanges rows at every stage of this matrix.
    let a0 = [
        [1e-3, 2.0, 0.5, 1.0],
        [0.2, 1e-3, 3.0, 0.1],
        [0.5, 0.1, 1e-3, 4.0],
        [5.0, 0.3, 0.2, 1e-3],
    ];
    let x_true = [1.0, -2.0, 0.5, 3.0];
    let mut b = [0.0; 4];
    for r in 0..4 {
        for c in 0..4 {
            b[r] += a0[r][c] * x_true[c];
        }
    }
    let mut a = a0;
    let mut piv = [0usize; 4];
    assert!(lu_factor(&mut a, &mut piv, 4));
    lu_solve(&a, &piv, 4, &mut b);
    for n in 0..4 {
        assert!((b[n] - x_true[n]).abs() < 1e-12, "{b:?}");
    }
}

/// A body falling from `h0` under gravity, `[height, velocity]`: root 0 is the height
/// (crossing), root 1 the margin `v + v_max` of a speed limit (negative past it), root 2 the
/// height again but never watched.
struct Falling {
    g: f64,
    v_max: f64,
}
impl OdeSystem<2> for Falling {
    fn rhs(&mut self, _t: f64, y: &[f64; 2], dy: &mut [f64; 2]) {
        dy[0] = y[1];
        dy[1] = -self.g;
    }
    fn root_count(&self) -> usize {
        3
    }
    fn root_kind(&self, index: usize, _t_end: f64) -> Option<RootKind> {
        match index {
            0 => Some(RootKind::Crossing),
            1 => Some(RootKind::Negative),
            _ => None,
        }
    }
    fn root(&mut self, index: usize, _t: f64, y: &[f64; 2]) -> f64 {
        match index {
            1 => y[1] + self.v_max,
            _ => y[0],
        }
    }
}

/// Steps until the limit or the first root: `(t, index)` of the root.
fn first_root<S: OdeSystem<N>, const N: usize>(
    st: &mut Stepper<N>,
    sys: &mut S,
    t_end: f64,
) -> Option<(f64, usize)> {
    loop {
        match st.step(sys, t_end).unwrap() {
            StepEnd::Root { t_s, index } => return Some((t_s, index)),
            StepEnd::ReachedLimit => return None,
            StepEnd::Advanced => {}
        }
    }
}

#[test]
fn a_falling_body_hits_the_ground_where_it_must() {
    // h(t) = h0 - g t^2 / 2: the ground at t = sqrt(2 h0 / g), the speed limit v_max at
    // t = v_max / g.
    let (h0, g): (f64, f64) = (20.0, 9.81);
    let t_ground = (2.0 * h0 / g).sqrt();
    for cfg in [
        adaptive(1e-8),
        SolverConfig::FixedDormandPrince { step_s: 0.05 },
        SolverConfig::Rosenbrock {
            rtol: 1e-8,
            atol: 1e-10,
            initial_step_s: 1e-3,
            max_step_s: 0.5,
            min_step_s: 1e-12,
        },
    ] {
        let mut sys = Falling { g, v_max: 1e9 };
        let mut st = Stepper::new(cfg.clone(), 0.0, [h0, 0.0]).unwrap();
        let (t, index) = first_root(&mut st, &mut sys, 10.0).expect("a root");
        assert_eq!(index, 0, "{cfg:?}");
        // The extensions are exact on a quadratic: the bisection's accuracy remains.
        assert!((t - t_ground).abs() < 1e-9, "{cfg:?}: {t} vs {t_ground}");
        // The step was cut there.
        assert_eq!(st.t(), t);
        assert!(st.y()[0].abs() < 1e-8, "{cfg:?}: {:?}", st.y());
        // The margin: the speed passes v_max = 5 m/s at t = 5 / g, before the ground.
        let mut sys = Falling { g, v_max: 5.0 };
        let mut st = Stepper::new(cfg.clone(), 0.0, [h0, 0.0]).unwrap();
        let (t, index) = first_root(&mut st, &mut sys, 10.0).expect("a root");
        assert_eq!(index, 1, "{cfg:?}");
        assert!((t - 5.0 / g).abs() < 1e-9, "{cfg:?}: {t}");
    }
}

#[test]
fn without_a_watched_root_the_steps_are_unchanged() {
    // Root 2 is never watched; without roots the same system takes the same steps.
    struct Plain(Falling);
    impl OdeSystem<2> for Plain {
        fn rhs(&mut self, t: f64, y: &[f64; 2], dy: &mut [f64; 2]) {
            self.0.rhs(t, y, dy)
        }
    }
    let a = run(
        adaptive(1e-6),
        &mut Plain(Falling { g: 1.0, v_max: 0.0 }),
        [-1.0, -1.0],
        3.0,
    );
    // The height stays negative and the speed above -v_max: no root crosses.
    let b = run(
        adaptive(1e-6),
        &mut Falling {
            g: 1.0,
            v_max: 10.0,
        },
        [-1.0, -1.0],
        3.0,
    );
    assert!(b.y()[1] + 10.0 > 0.0 && b.y()[0] < 0.0, "{:?}", b.y());
    assert_eq!(a.stats(), b.stats());
    assert_eq!(a.y(), b.y());
}

/// The oscillator with its position as a root.
struct Swinging(Oscillator);
impl OdeSystem<2> for Swinging {
    fn rhs(&mut self, t: f64, y: &[f64; 2], dy: &mut [f64; 2]) {
        self.0.rhs(t, y, dy)
    }
    fn root_count(&self) -> usize {
        1
    }
    fn root_kind(&self, _index: usize, _t_end: f64) -> Option<RootKind> {
        Some(RootKind::Crossing)
    }
    fn root(&mut self, _index: usize, _t: f64, y: &[f64; 2]) -> f64 {
        y[0]
    }
}

#[test]
fn an_oscillator_crosses_zero_at_every_half_period() {
    // x = cos(w t): zeros at t_k = (k + 1/2) pi / w, each found once.
    let w = 3.0;
    let t_end = 10.0;
    let mut sys = Swinging(Oscillator { w });
    let mut st = Stepper::new(adaptive(1e-10), 0.0, [1.0, 0.0]).unwrap();
    let mut zeros = Vec::new();
    while let Some((t, _)) = first_root(&mut st, &mut sys, t_end) {
        zeros.push(t);
    }
    let expected: Vec<f64> = (0..)
        .map(|k| (k as f64 + 0.5) * std::f64::consts::PI / w)
        .take_while(|&t| t < t_end)
        .collect();
    assert_eq!(zeros.len(), expected.len(), "{zeros:?}");
    for (t, e) in zeros.iter().zip(&expected) {
        assert!((t - e).abs() < 1e-7, "{t} vs {e}");
    }
    assert!((st.t() - t_end).abs() < 1e-12);
}

#[test]
fn the_earliest_root_wins_and_the_lower_index_at_a_tie() {
    // Two roots at the same time: index 0 wins; a later one loses to an earlier one.
    struct Two(f64, f64);
    impl OdeSystem<1> for Two {
        fn rhs(&mut self, _t: f64, _y: &[f64; 1], dy: &mut [f64; 1]) {
            dy[0] = 1.0;
        }
        fn root_count(&self) -> usize {
            2
        }
        fn root_kind(&self, _index: usize, _t_end: f64) -> Option<RootKind> {
            Some(RootKind::Crossing)
        }
        fn root(&mut self, index: usize, _t: f64, y: &[f64; 1]) -> f64 {
            y[0] - if index == 0 { self.0 } else { self.1 }
        }
    }
    let fixed = SolverConfig::FixedDormandPrince { step_s: 1.0 };
    for (a, b, want) in [(0.3, 0.3, 0), (0.6, 0.2, 1), (0.2, 0.6, 0)] {
        let mut st = Stepper::new(fixed.clone(), 0.0, [0.0]).unwrap();
        let (t, index) = first_root(&mut st, &mut Two(a, b), 1.0).expect("a root");
        assert_eq!(index, want);
        assert!((t - a.min(b)).abs() < 1e-12, "{t}");
    }
}

/// ROS34PW2 as a W-method: with a deliberately wrong matrix (a third of the Jacobian, no
/// `df/dt`) held over every step it is still third order.
#[test]
fn rosenbrock_keeps_its_order_with_an_approximate_jacobian() {
    let reference = run(adaptive(1e-12), &mut ForcedOscillator, [1.0, 0.0], 2.0);
    let err = |n: usize| {
        let h = 2.0 / n as f64;
        let cfg = SolverConfig::Rosenbrock {
            rtol: 1e3,
            atol: 1e3,
            initial_step_s: h,
            max_step_s: h,
            min_step_s: 1e-12,
        };
        let mut st = Stepper::new(cfg, 0.0, [1.0, 0.0]).unwrap();
        for k in 1..=n {
            if k > 1 {
                // The step was accepted at the largest step: the matrix is kept, and replaced here.
                let Methods::Rosenbrock(method) = &mut st.method else {
                    unreachable!("a Rosenbrock stepper")
                };
                let ros = &mut method.ros;
                assert!(ros.jac_valid);
                ros.jac = [[0.0, -4.25 / 3.0], [1.0 / 3.0, -1.0 / 3.0]];
                ros.dfdt = [0.0; 2];
                ros.lu_gh = 0.0;
            }
            assert_eq!(
                st.step(&mut ForcedOscillator, k as f64 * h).unwrap(),
                StepEnd::ReachedLimit
            );
        }
        assert_eq!(st.rosenbrock_work().0, 1, "the first step's Jacobian only");
        (st.y()[0] - reference.y()[0]).hypot(st.y()[1] - reference.y()[1])
    };
    let (e1, e2) = (err(40), err(80));
    let order = (e1 / e2).log2();
    assert!(
        (2.7..3.4).contains(&order),
        "observed order {order} ({e1:e}, {e2:e})"
    );
}

/// y' = -lambda y.
struct Decay2(f64);
impl OdeSystem<1> for Decay2 {
    fn rhs(&mut self, _t: f64, y: &[f64; 1], dy: &mut [f64; 1]) {
        dy[0] = -self.0 * y[0];
    }
}

#[test]
fn rosenbrock_is_l_stable() {
    // R(z) -> 0 as z -> -infinity: one step of h lambda = 1e8 removes the mode (an A-stable
    // method that is not L-stable, the trapezoidal rule, would give -1).
    let one_step = |lambda: f64| {
        let cfg = SolverConfig::Rosenbrock {
            rtol: 1e3,
            atol: 1e3,
            initial_step_s: 1.0,
            max_step_s: 1.0,
            min_step_s: 1e-12,
        };
        let mut st = Stepper::new(cfg, 0.0, [1.0]).unwrap();
        st.step(&mut Decay2(lambda), 1.0).unwrap();
        st.y()[0]
    };
    assert!(one_step(1e8).abs() < 1e-6, "{}", one_step(1e8));
    // and |R(z)| <= 1 all along the negative axis.
    for z in [0.1, 1.0, 3.0, 10.0, 100.0, 1e4] {
        let r = one_step(z);
        assert!(r.abs() <= 1.0, "R(-{z}) = {r}");
    }
}

/// The stiff problem y' = -1000 (y - cos t) at a fixed step far beyond the explicit limit:
/// accurate (the transient is gone; the error is that of the smooth solution) and converging.
#[test]
fn rosenbrock_converges_on_a_stiff_problem_at_long_steps() {
    // Started on the particular solution k (k cos t + sin t) / (k^2 + 1): no transient.
    let k = 1000.0f64;
    let exact = |t: f64| k * (k * t.cos() + t.sin()) / (k * k + 1.0);
    let y0 = exact(0.0);
    let err = |n: usize| {
        let y = rosenbrock_fixed(&mut Stiff, [y0], 2.0 / n as f64, n);
        (y[0] - exact(2.0)).abs()
    };
    let (e1, e2) = (err(20), err(40));
    // h lambda = 100 and 50: stiff; the error is small and falls with the step.
    assert!(e1 < 1e-5, "{e1:e}");
    assert!(e2 < e1 / 2.0, "{e1:e} -> {e2:e}");
}

/// Work of the adaptive Rosenbrock method on the stiff problem, pinned: steps, rejections,
/// right-hand sides, Jacobians and factorisations (a change here is a change of the method or
/// of its Jacobian and matrix reuse, to be explained).
#[test]
fn rosenbrock_work_on_the_stiff_problem_is_pinned() {
    let st = run(rosenbrock(1e-6, 1.0), &mut Stiff, [0.0], 10.0);
    let s = st.stats();
    let (jac, lu) = st.rosenbrock_work();
    assert_eq!(
        (s.steps, s.rejected, s.rhs_evals, jac, lu),
        (273, 4, 1238, 67, 277),
        "steps, rejected, RHS, Jacobians, factorisations"
    );
}

/// `compact` over UDDS, both ways: the Rosenbrock method at a tight tolerance against
/// Dormand-Prince at rtol 1e-6 (the preset's solver before, [`preset::compact_dormand_prince`]):
/// the same shifts, the fuel within 0.1 %, the audit closed; and the preset (Rosenbrock at rtol
/// 5e-4) against the same Dormand-Prince run, to the rules (fuel within 0.5 %, shifts
/// within 2, the trace RMSE no worse).
#[test]
fn rosenbrock_agrees_with_dormand_prince_on_compact_udds() {
    use crate::preset;
    use crate::scenario::cycle::Cycle;
    use crate::simulation::{simulate_cycle, MemoryRecorder, Model, RunOptions};
    let cycle = Cycle::builtin("udds").unwrap();
    let opts = RunOptions {
        sample_period_s: 1.0,
        ..Default::default()
    };
    let drive_rec = |cfg| {
        let model = Model::new(cfg).unwrap();
        let mut rec = MemoryRecorder::default();
        let r = simulate_cycle(&model, &cycle, &opts, &mut rec).unwrap();
        (r, rec)
    };
    let drive = |cfg| drive_rec(cfg).0;
    let (dp, dp_rec) = drive_rec(preset::compact_dormand_prince());
    let mut tight = preset::compact();
    tight.solver = SolverConfig::Rosenbrock {
        rtol: 1e-5,
        atol: 1e-5,
        initial_step_s: 1e-3,
        max_step_s: 0.5,
        min_step_s: 1e-9,
    };
    let ros = drive(tight);
    let fuel = |r: &crate::simulation::RunResult| r.fuel.as_ref().unwrap().fuel_g;
    let rel = fuel(&ros) / fuel(&dp) - 1.0;
    assert!(rel.abs() < 1e-3, "fuel {} vs {} g", fuel(&ros), fuel(&dp));
    assert_eq!(ros.shift_count, dp.shift_count);
    let rmse = |r: &crate::simulation::RunResult| r.trace.as_ref().unwrap().speed_rmse_kmh;
    assert!(
        (rmse(&ros) - rmse(&dp)).abs() < 2e-3,
        "{} vs {}",
        rmse(&ros),
        rmse(&dp)
    );
    // The audit closes to the quadratures' local error at this tolerance (3e-5).
    assert!(ros.energy.residual_rel < 1e-4, "{:?}", ros.energy);
    // Not bound by the driveline's fast mode: fewer steps than Dormand-Prince.
    assert!(
        ros.solver.steps < dp.solver.steps,
        "{:?} vs {:?}",
        ros.solver,
        dp.solver
    );
    // The preset. Measured: fuel 770.48 against 770.18 g (+0.04 %), 80 = 80 shifts, RMSE
    // 0.2558 against 0.2557 km/h, residual 1.0e-3 (the quadratures' error at rtol 5e-4),
    // 14 234 against 61 688 steps; with the driver's gain continuous through the coupling
    // point: 770.12 against 770.52 g (-0.05 %), 80 against 78 shifts (the knife-edge pair
    // below), RMSE 0.2561 against 0.2559 km/h, residual 1.1e-3, 14 209 against 61 487 steps.
    let (pre, pre_rec) = drive_rec(preset::compact());
    let rel = fuel(&pre) / fuel(&dp) - 1.0;
    assert!(rel.abs() < 5e-3, "fuel {} vs {} g", fuel(&pre), fuel(&dp));
    assert!(pre.shift_count.abs_diff(dp.shift_count) <= 2);
    assert!(
        rmse(&pre) <= rmse(&dp) + 1e-3,
        "{} vs {}",
        rmse(&pre),
        rmse(&dp)
    );
    assert!(pre.energy.residual_rel < 3e-3, "{:?}", pre.energy);
    assert!(
        3 * pre.solver.steps < dp.solver.steps,
        "{:?} vs {:?}",
        pre.solver,
        dp.solver
    );
    // Shift by shift, the rule: each shift of either run has one of the same gears in
    // the other within 3 shift ticks (0.12 s), except UDDS's knife-edge 2-3 / 3-2 pair at 1227 /
    // 1237 s, which the preset makes and Dormand-Prince does not (at 1e-5, 1e-6 and 1e-7; its
    // wheel speed at the deciding tick is 0.1-0.3 mm/s below the 2-3 line, the preset's 15 mm/s
    // above it; `shift_agreement::UDDS_KNIFE_EDGE`). At rtol 1e-3 this fails: a 3-4-3 pair
    // Dormand-Prince does not make, a 2-3 seven seconds early.
    use crate::simulation::shift_agreement::{unmatched, UDDS_KNIFE_EDGE};
    let off = unmatched(&pre_rec, &dp_rec, 3.0, &UDDS_KNIFE_EDGE);
    assert!(off.is_empty(), "shifts of one run only: {off:?}");
}

/// `seed` passing at 0.01 s samples: the Rosenbrock method's samples against the preset's
/// Dormand-Prince at rtol 1e-7. Before the step size was restarted at every discontinuity the
/// run knows (a shift's start and end, clutch events, input steps), the L-stable method stepped
/// over the tyre's and driveline's transient at a shift's start and its cubic Hermite samples
/// missed it (traction torque 12 against 1067 N m at 5.98 s, at rtol 1e-4; 86 of 3001 samples
/// more than 50 N m off). Measured now at rtol 3e-5: at most 29 N m, 3.7 rpm, 0.004 m/s^2.
#[test]
fn rosenbrock_samples_follow_dormand_prince_on_seed_passing() {
    use crate::preset;
    use crate::scenario::maneuver;
    use crate::simulation::{simulate, MemoryRecorder, Model, RunOptions};
    let scenario = maneuver("passing").unwrap();
    let opts = RunOptions {
        sample_period_s: 0.01,
        ..Default::default()
    };
    let drive = |solver: Option<SolverConfig>| {
        let mut cfg = preset::by_name("seed").unwrap();
        if let Some(s) = solver {
            cfg.solver = s;
        }
        let model = Model::new(cfg).unwrap();
        let mut rec = MemoryRecorder::default();
        let r = simulate(&model, &scenario, &opts, &mut rec).unwrap();
        (r, rec.samples)
    };
    let (dp, dp_s) = drive(Some(SolverConfig::AdaptiveDormandPrince {
        rtol: 1e-7,
        atol: 1e-7,
        initial_step_s: 1e-3,
        max_step_s: 0.02,
        min_step_s: 1e-9,
    }));
    // The preset itself: Rosenbrock at rtol 3e-5, `initial_step_s = 1e-2` (where every
    // restart starts), `max_step_s = 1` (measured: worst 25.8 N m, 3.2 rpm, 0.0037 m/s^2,
    // 0.12 N m at 5.98 s; 538 steps; 25.0 N m, 3.1 rpm, 0.0036 m/s^2 and 537 steps before the
    // stages moved to the transformed variables).
    assert!(matches!(
        preset::by_name("seed").unwrap().solver,
        SolverConfig::Rosenbrock { .. }
    ));
    let (ros, ros_s) = drive(None);
    assert_eq!(ros_s.len(), 3001);
    assert_eq!(ros_s.len(), dp_s.len());
    assert_eq!(ros.shift_count, dp.shift_count);
    let mut worst = [0.0f64; 3];
    for (a, b) in ros_s.iter().zip(&dp_s) {
        assert_eq!(a.time_s, b.time_s);
        let d = [
            (a.traction_torque_nm - b.traction_torque_nm).abs(),
            (a.engine_speed_rpm - b.engine_speed_rpm).abs(),
            (a.acceleration_mps2 - b.acceleration_mps2).abs(),
        ];
        for (w, e) in worst.iter_mut().zip(d) {
            *w = w.max(e);
        }
        // The shift's start at 5.96 s: the transient the Hermite samples used to miss.
        if (a.time_s - 5.98).abs() < 1e-9 {
            assert!(
                d[0] < 10.0,
                "at 5.98 s: {} vs {} N m",
                a.traction_torque_nm,
                b.traction_torque_nm
            );
        }
    }
    assert!(
        worst[0] < 50.0 && worst[1] < 10.0 && worst[2] < 0.02,
        "worst traction torque {} N m, engine speed {} rpm, acceleration {} m/s^2",
        worst[0],
        worst[1],
        worst[2]
    );
    // Not bound by the fast modes.
    assert!(ros.solver.steps * 10 < dp.solver.steps, "{:?}", ros.solver);
}

/// The warm start finds the root from a nearby start with a rough slope, to the tolerance,
/// and gives up (for the cold solve) when a step leaves the bracket.
#[test]
fn the_warm_start_converges_or_gives_up() {
    let f = |x: f64| x * x * x - 2.0;
    let root = 2f64.cbrt();
    for (x0, k) in [(1.2, 4.0), (1.3, 1.0), (1.26, 20.0), (1.0, 3.0)] {
        let (r, slope) = warm_secant(f, x0, k, (0.5, 3.0), 1e-9, 3, 40).unwrap();
        assert!((r - root).abs() < 1e-9, "{x0} {k}: {r}");
        // The bracketing secant's slope: near f'(root) = 4.76.
        assert!(slope > 3.0 && slope < 6.5, "{x0} {k}: {slope}");
    }
    // A step out of the bracket, a falling slope.
    assert!(warm_secant(f, 1.0, 0.01, (0.5, 3.0), 1e-9, 3, 40).is_none());
    assert!(warm_secant(f, 1.0, -1.0, (0.5, 3.0), 1e-9, 3, 40).is_none());
}

/// Four states: two coupled speeds, a third the limit ties to the first (a stuck clutch's), a
/// fourth the right-hand side does not read, and a quadrature; autonomous. `hooks` says so to
/// the stepper ([`OdeSystem::reads`], [`OdeSystem::steady_at`]).
struct Tied {
    hooks: bool,
}
impl OdeSystem<5> for Tied {
    const FEEDBACK: usize = 4;
    fn rhs(&mut self, _t: f64, y: &[f64; 5], dy: &mut [f64; 5]) {
        dy[0] = -50.0 * (y[0] - y[1]) - 0.1 * y[2];
        dy[1] = 50.0 * (y[0] - y[1]) - y[1];
        dy[2] = dy[0];
        dy[3] = 0.0;
        dy[4] = y[1] * y[1];
    }
    fn limit(&self, y: &mut [f64; 5]) {
        y[2] = y[0];
    }
    fn reads(&self, j: usize) -> bool {
        !self.hooks || j != 3
    }
    fn steady_at(&mut self, _t: f64, _dt: f64) -> bool {
        self.hooks
    }
}

/// The Jacobian's columns that are zero anyway (a state the right-hand side does not read, a
/// perturbation the limit takes back) and `df/dt` of a steady system cost no evaluation, and
/// the steps are bit for bit those with every column differenced.
#[test]
fn rosenbrock_differences_only_the_columns_that_can_be_nonzero() {
    let y0 = [1.0, 0.0, 1.0, 0.3, 0.0];
    let a = run(rosenbrock(1e-6, 1.0), &mut Tied { hooks: false }, y0, 2.0);
    let b = run(rosenbrock(1e-6, 1.0), &mut Tied { hooks: true }, y0, 2.0);
    assert_eq!(a.y(), b.y());
    assert_eq!(a.stats().steps, b.stats().steps);
    let (jac, _) = b.rosenbrock_work();
    assert_eq!(a.rosenbrock_work().0, jac);
    // Without the hooks the tied column is skipped all the same (the limit takes it back);
    // with them the unread column and df/dt are too: two columns per Jacobian, not four.
    assert_eq!(a.stats().rhs_evals - b.stats().rhs_evals, 2 * jac);
    // f(t, y) per step, three stages per attempt, two columns per Jacobian.
    let s = b.stats();
    assert_eq!(s.rhs_evals, 4 * s.steps + 3 * s.rejected + 2 * jac);
}

/// [`Stepper::dense_states`] gives, for the states it is asked for, exactly what
/// [`Stepper::dense`] gives (both methods), and NaN for the others.
#[test]
fn dense_states_are_those_of_dense() {
    for cfg in [adaptive(1e-8), rosenbrock(1e-6, 1.0)] {
        let mut sys = DecayWithEnergy;
        let mut st = Stepper::new(cfg, 0.0, [1.0, 0.0]).unwrap();
        st.step(&mut sys, 1.0).unwrap();
        let (t0, t1) = (st.previous().0, st.t());
        for th in [0.1, 0.5, 0.9] {
            let t = t0 + th * (t1 - t0);
            let all = st.dense(&mut sys, t);
            let one = st.dense_states(&mut sys, t, &[0]);
            assert_eq!(one[0], all[0]);
            assert!(one[1].is_nan());
        }
    }
}

/// The work of each method on one short run of the simulation, pinned: accepted steps,
/// rejections and right-hand sides (and the Rosenbrock method's Jacobians and factorisations).
/// A change here is a change of a method, its step control or the loop's stops, to be
/// explained (the refactor into one type per method kept every count).
#[test]
fn work_per_method_is_pinned() {
    use crate::preset;
    use crate::scenario::{cycle::Cycle, maneuver};
    use crate::simulation::{simulate, simulate_cycle, MemoryRecorder, Model, RunOptions};
    let work = |r: &crate::simulation::RunResult| {
        let s = r.solver;
        (s.steps, s.rejected, s.rhs_evals)
    };
    let passing = maneuver("passing").unwrap();
    let opts = RunOptions::default();
    let run = |name: &str| {
        let model = Model::new(preset::by_name(name).unwrap()).unwrap();
        simulate(&model, &passing, &opts, &mut MemoryRecorder::default()).unwrap()
    };
    // `sldemo`: fixed-step Dormand-Prince (ode5) at 0.01 s, six stages a step.
    let sldemo = run("sldemo");
    assert!(matches!(
        preset::sldemo().solver,
        SolverConfig::FixedDormandPrince { .. }
    ));
    assert_eq!(work(&sldemo), (3000, 0, 18000), "sldemo passing: ode5");
    // `seed`: the Rosenbrock method, restarted at every discontinuity.
    let seed = run("seed");
    assert!(matches!(
        preset::seed().solver,
        SolverConfig::Rosenbrock { .. }
    ));
    assert_eq!(work(&seed), (538, 29, 3299), "seed passing: Rosenbrock");
    // `compact` over UDDS's first 120 s: adaptive Dormand-Prince (the preset's solver until it
    // moved to the Rosenbrock method, [`preset::compact_dormand_prince`]) and the preset.
    // (4911, 753, 34020) -> (4909, 713, 33768) and (913, 92, 6087) -> (903, 86, 5928) when the
    // driver's feed-forward gain became continuous through the converter's coupling point
    // (40 and 6 fewer rejections); (4844, 672, 33132) and (923, 126, 6308) when the held car
    // stood exactly at rest (the stops' ring-down gone; the Rosenbrock run takes more
    // rejections in the launches after them); (923, 126, 6292) when the Jacobian stopped
    // differencing the driver's integral while it holds the car, the twist and the tyre's
    // slip with the fast modes reduced (unread: their columns are zero) and `df/dt` of the held
    // car when it is steady (16 right-hand sides fewer, nothing else moved).
    let cycle = Cycle::builtin("udds").unwrap();
    let opts = RunOptions {
        duration_s: Some(120.0),
        ..Default::default()
    };
    let udds = |config| {
        let model = Model::new(config).unwrap();
        simulate_cycle(&model, &cycle, &opts, &mut MemoryRecorder::default()).unwrap()
    };
    assert!(matches!(
        preset::compact_dormand_prince().solver,
        SolverConfig::AdaptiveDormandPrince { .. }
    ));
    assert_eq!(
        work(&udds(preset::compact_dormand_prince())),
        (4844, 672, 33132),
        "compact UDDS 0-120 s: Dormand-Prince 5(4)"
    );
    assert!(matches!(
        preset::compact().solver,
        SolverConfig::Rosenbrock { .. }
    ));
    assert_eq!(
        work(&udds(preset::compact())),
        (923, 126, 6292),
        "compact UDDS 0-120 s: Rosenbrock"
    );
}

/// The Jacobian columns the Rosenbrock method skips ([`OdeSystem::reads`], the limit taking a
/// perturbation back) are bit for bit what differencing them gives: checked at every Jacobian
/// of runs that visit each of the plant's modes (the driver following the trace, holding the
/// car and the car at rest; the lock-up clutch open, slipping and stuck; shifts; the fast modes
/// reduced; `seed` without a driver) and at three random states near each.
#[test]
fn skipped_jacobian_columns_are_bit_for_bit_the_differences() {
    use super::rosenbrock::check::CHECKED;
    use crate::preset;
    use crate::scenario::{cycle::Cycle, maneuver};
    use crate::simulation::{simulate, simulate_cycle, FastModes, Model, NullRecorder, RunOptions};
    let checked = |f: &dyn Fn()| {
        CHECKED.with(|c| c.set(Some(0)));
        f();
        CHECKED.with(|c| c.replace(None)).unwrap()
    };
    let opts = RunOptions::default();
    for (cycle, fast) in [
        ("udds", FastModes::Full),
        ("us06", FastModes::Full),
        ("udds", FastModes::Reduced),
    ] {
        let cycle = Cycle::builtin(cycle).unwrap();
        let model = Model::new(preset::compact()).unwrap().with_fast_modes(fast);
        let n = checked(&|| {
            simulate_cycle(&model, &cycle, &opts, &mut NullRecorder).unwrap();
        });
        assert!(n > 1000, "{n} Jacobians checked");
    }
    let passing = maneuver("passing").unwrap();
    let model = Model::new(preset::seed()).unwrap();
    let n = checked(&|| {
        simulate(&model, &passing, &opts, &mut NullRecorder).unwrap();
    });
    assert!(n > 50, "{n} Jacobians checked");
}
