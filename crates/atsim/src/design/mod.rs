//! Design tools built on the models: shift-schedule design and optimisation.
//!
//! - [`dp`]: the least-fuel gear sequence over a drive cycle by dynamic programming on a
//!   quasi-static (backward) representation of the car, a lower bound for any shift schedule on
//!   that cycle.

pub mod dp;
