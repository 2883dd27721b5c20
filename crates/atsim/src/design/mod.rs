//! Design tools built on the models: shift-schedule design and optimisation.
//!
//! - [`shiftmap`]: up- and downshift tables designed from the car's own maps (performance,
//!   economy, balanced), on a quasi-static (steady-state) model of the powertrain.
//! - [`performance`]: acceleration, kickdown, top speed and gradeability by simulation.
//! - [`dp`]: the least-fuel gear sequence over a drive cycle by dynamic programming on a
//!   quasi-static (backward) representation of the car, a lower bound for any shift schedule on
//!   that cycle.
//! - [`compare`]: the preset's shift map, the three designed maps and the DP bound side by side
//!   over drive cycles (fuel, shifts, lock-up, performance).

pub mod compare;
pub mod dp;
pub mod performance;
pub mod shiftmap;
