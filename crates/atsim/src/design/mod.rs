//! Design tools built on the models: shift-schedule design and optimisation.
//!
//! - [`shiftmap`]: up- and downshift tables designed from the car's own maps (performance,
//!   economy, balanced), on a quasi-static (steady-state) model of the powertrain.
//! - [`performance`]: acceleration, kickdown, top speed and gradeability by simulation.

pub mod performance;
pub mod shiftmap;
