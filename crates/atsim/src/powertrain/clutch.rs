//! A friction clutch with stick and slip as hybrid modes.
//!
//! ```text
//! slipping:  T_c = C sgn(w_1 - w_2)           (at zero slip: C times the direction it broke free in)
//!            P_loss = T_c (w_1 - w_2) >= 0
//! stuck:     w_1 = w_2; the two sides move as one inertia and T_c is whatever keeps them
//!            together (from the equations of both sides)
//! stuck -> slipping   when |T_c| would exceed the capacity C
//! slipping -> stuck   when the slip crosses zero and |T_c| <= C there
//! ```
//!
//! The mode changes are state events: a [`FrictionClutch`] element holds the mode and names its
//! two root functions, the slip `w_1 - w_2` while slipping ([`RootKind::Crossing`]) and the
//! margin `C - |T_c|` while stuck ([`RootKind::Negative`]). The integrator locates their zeros
//! inside a step (bisection on its continuous extension, [`crate::solver::StepEnd::Root`]), cuts
//! the step there, and the element changes its mode ([`FrictionClutch::stick`],
//! [`FrictionClutch::hold_or_slip`], [`FrictionClutch::break_away`]) instead of smoothing the
//! friction law into a stiff curve. While slipping, the direction of its torque is held over a
//! step ([`FrictionClutch::orient`] at the step's start), so that no stage sees the friction
//! law's jump.

use crate::solver::RootKind;

/// The clutch's mode.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ClutchMode {
    /// Slipping (or open); `direction` is the sign of the torque at zero slip.
    Slipping {
        /// +1 or -1 (0 when open).
        direction: f64,
    },
    /// Stuck: both sides turn together.
    Stuck,
}

/// The two root functions of a friction clutch.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ClutchRoot {
    /// The slip crosses zero (slipping): the clutch may stick.
    Sync,
    /// The torque exceeds the capacity (stuck): the clutch breaks away.
    Break,
}

/// A friction clutch element: its stick-slip mode, the torque it transmits while slipping, its
/// root functions and its mode changes at their events. The capacity `C` and the torque the
/// stuck clutch carries come from the plant's equations (they depend on the bodies it joins).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrictionClutch {
    /// The mode.
    pub mode: ClutchMode,
}

impl FrictionClutch {
    /// An open clutch (slipping, no direction yet).
    pub const OPEN: FrictionClutch = FrictionClutch {
        mode: ClutchMode::Slipping { direction: 0.0 },
    };
    /// A stuck clutch.
    pub const STUCK: FrictionClutch = FrictionClutch {
        mode: ClutchMode::Stuck,
    };

    /// A slipping clutch whose torque acts in `direction` (+1 or -1) at zero slip.
    #[inline]
    pub fn slipping(direction: f64) -> FrictionClutch {
        FrictionClutch {
            mode: ClutchMode::Slipping { direction },
        }
    }

    /// Both sides turn together.
    #[inline(always)]
    pub fn is_stuck(&self) -> bool {
        matches!(self.mode, ClutchMode::Stuck)
    }

    /// The torque of the slipping clutch at capacity `capacity` in its held direction,
    /// `C sgn`, and 0 when stuck (its torque then follows from the joined bodies).
    #[inline(always)]
    pub fn slip_torque(&self, capacity: f64) -> f64 {
        match self.mode {
            ClutchMode::Slipping { direction } => slipping_torque(capacity, 0.0, direction),
            ClutchMode::Stuck => 0.0,
        }
    }

    /// Holds a slipping clutch's direction to the sign of its slip at the start of a step;
    /// true when it changed.
    #[inline]
    pub fn orient(&mut self, slip: f64) -> bool {
        match self.mode {
            ClutchMode::Slipping { direction } if slip != 0.0 && slip.signum() != direction => {
                self.mode = ClutchMode::Slipping {
                    direction: slip.signum(),
                };
                true
            }
            _ => false,
        }
    }

    /// How `root` is watched in the present mode: the slip's zero crossing while slipping, the
    /// margin of capacity while stuck.
    #[inline]
    pub fn watch(&self, root: ClutchRoot) -> Option<RootKind> {
        match (root, self.is_stuck()) {
            (ClutchRoot::Sync, false) => Some(RootKind::Crossing),
            (ClutchRoot::Break, true) => Some(RootKind::Negative),
            _ => None,
        }
    }

    /// The break root: the margin `C - |T_c|` of capacity `capacity` over the torque `torque`
    /// the stuck clutch carries (negative: it cannot hold).
    #[inline]
    pub fn margin(capacity: f64, torque: f64) -> f64 {
        capacity - torque.abs()
    }

    /// At the slip's zero: the clutch sticks (the plant then finds the torque that keeps its
    /// sides together and calls [`FrictionClutch::hold_or_slip`]).
    #[inline]
    pub fn stick(&mut self) {
        self.mode = ClutchMode::Stuck;
    }

    /// After [`FrictionClutch::stick`]: stays stuck when the capacity `capacity` holds the
    /// torque `need` that keeps the sides together, else slips in its direction; true when
    /// stuck.
    #[inline]
    pub fn hold_or_slip(&mut self, need: f64, capacity: f64) -> bool {
        if need.abs() > capacity {
            self.break_away(need);
            false
        } else {
            true
        }
    }

    /// At the break root's zero (or when released): the clutch slips in the direction of the
    /// torque `need` it carried.
    #[inline]
    pub fn break_away(&mut self, need: f64) {
        self.mode = ClutchMode::Slipping {
            direction: need.signum(),
        };
    }
}

/// Torque of a slipping clutch with capacity `capacity` at slip `slip`.
#[inline]
pub fn slipping_torque(capacity: f64, slip: f64, direction: f64) -> f64 {
    if slip > 0.0 {
        capacity
    } else if slip < 0.0 {
        -capacity
    } else {
        capacity * direction
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_element_sticks_slips_and_breaks_away() {
        let mut c = FrictionClutch::OPEN;
        assert_eq!(c.watch(ClutchRoot::Sync), Some(RootKind::Crossing));
        assert_eq!(c.watch(ClutchRoot::Break), None);
        // The direction follows the slip at a step's start, once.
        assert!(c.orient(-2.0));
        assert!(!c.orient(-1.0));
        assert!(!c.orient(0.0));
        assert_eq!(c.slip_torque(80.0), -80.0);
        // At sync: it holds what it can carry ...
        c.stick();
        assert!(c.hold_or_slip(79.0, 80.0));
        assert!(c.is_stuck());
        assert_eq!(c.slip_torque(80.0), 0.0);
        assert_eq!(c.watch(ClutchRoot::Sync), None);
        assert_eq!(c.watch(ClutchRoot::Break), Some(RootKind::Negative));
        assert_eq!(FrictionClutch::margin(80.0, -90.0), -10.0);
        // ... and slips on in the torque's direction when it cannot.
        c.stick();
        assert!(!c.hold_or_slip(-81.0, 80.0));
        assert_eq!(c, FrictionClutch::slipping(-1.0));
        // Breaking away from stuck.
        let mut s = FrictionClutch::STUCK;
        s.break_away(120.0);
        assert_eq!(s.slip_torque(100.0), 100.0);
        assert!(!s.orient(5.0));
    }

    #[test]
    fn slipping_torque_opposes_the_slip() {
        assert_eq!(slipping_torque(100.0, 3.0, 0.0), 100.0);
        assert_eq!(slipping_torque(100.0, -3.0, 0.0), -100.0);
        assert_eq!(slipping_torque(100.0, 0.0, -1.0), -100.0);
        assert_eq!(slipping_torque(100.0, 0.0, 0.0), 0.0);
        // Dissipation is never negative.
        for s in [-2.0, -1e-9, 0.0, 1e-9, 2.0] {
            assert!(slipping_torque(50.0, s, 1.0) * s >= 0.0);
        }
    }
}
