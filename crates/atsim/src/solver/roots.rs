//! Events inside a step: after every accepted step the watched root functions
//! ([`OdeSystem::root_count`], [`OdeSystem::root_kind`]) are evaluated at its ends, and the
//! earliest zero is located on the continuous extension to the last bit (the Illinois method:
//! regula falsi whose end that stays twice running has its value halved, finished by
//! bisection); the step is then cut there ([`Stepper::truncate`]) and [`Stepper::step`]
//! returns [`StepEnd::Root`](super::StepEnd::Root).

use super::{OdeSystem, Stepper};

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

impl<const N: usize> Stepper<N> {
    /// The earliest zero of the watched root functions inside the last step, `(t, index)`
    /// (the lower index at equal times); the step is cut there.
    pub(super) fn first_root<S: OdeSystem<N>>(&mut self, sys: &mut S) -> Option<(f64, usize)> {
        let (t0, t1) = (self.s.t_prev, self.s.t);
        if t1 <= t0 {
            return None;
        }
        sys.begin_roots();
        let mut best: Option<(f64, usize)> = None;
        for i in 0..sys.root_count() {
            let t = match sys.root_kind(i, t1) {
                None => continue,
                Some(RootKind::Crossing) => {
                    let (g0, g1) = (sys.root(i, t0, &self.s.y_prev), sys.root(i, t1, &self.s.y));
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
                    if sys.root(i, t1, &self.s.y) < 0.0 {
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
}
