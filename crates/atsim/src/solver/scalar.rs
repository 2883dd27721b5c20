//! Scalar root finders for the steady states of the design tools and the quasi-static model
//! (not the integrator): bisection, a safeguarded secant on a bracket, and a warm-started
//! Newton-secant.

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
