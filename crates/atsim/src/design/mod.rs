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
//!
//! Every design tool works on the warm engine: the shift-map design and the DP on the
//! quasi-static car's warm operating points, and their forward simulations (the performance
//! figures, the forward runs of `optimize-gears` and `compare-schedules`) on the car with its
//! thermal state started warm ([`warm_engine`]), so that they compare like with like and give
//! the figures of a warmed-up car, as performance tests are driven. A cold start is a matter of
//! the drive cycle (`atsim run`, [`crate::fleet::drive_epa_tests`]).

pub mod compare;
pub mod dp;
pub mod performance;
pub mod shiftmap;

use crate::config::VehicleConfig;

/// `config` with its engine started warm: `[engine.thermal] initial_temp_c = warm_temp_c` (the
/// same car without a thermal model).
pub fn warm_engine(config: &VehicleConfig) -> VehicleConfig {
    let mut c = config.clone();
    if let Some(t) = c.engine.thermal.as_mut() {
        t.initial_temp_c = t.initial_temp_c.max(t.warm_temp_c);
    }
    c
}
