//! # atsim
//!
//! A simulator of automatic-transmission car powertrains: engine torque map, hydraulic torque
//! converter, planetary gearbox with final drive, torsionally compliant driveline, the vehicle
//! body with aerodynamic, rolling, grade and brake loads, and a shift controller that up- and
//! downshifts from a throttle-vs-speed map.
//!
//! The modules mirror the machine: [`powertrain`] (engine, converter, gearbox, driveline),
//! [`vehicle`], [`control`], and around them [`solver`] (our own integrators), [`table`]
//! (lookups), [`scenario`] (inputs), [`preset`] (built-in cars), [`simulation`] (the loop) and
//! [`analysis`] (the energy audit); [`design`] holds design tools (the dynamic-programming
//! least-fuel gear sequence).
//!
//! ```
//! use atsim::{preset, scenario, simulation::{simulate, Model, NullRecorder, RunOptions}};
//! let model = Model::new(preset::sldemo()).unwrap();
//! let passing = scenario::maneuver("passing").unwrap();
//! let run = simulate(&model, &passing, &RunOptions::default(), &mut NullRecorder).unwrap();
//! assert!(run.max_speed_mps > 40.0);
//! ```

#![warn(missing_docs)]

pub mod analysis;
pub mod config;
pub mod control;
pub mod csv_text;
pub mod design;
pub mod error;
pub mod falsify;
pub mod fleet;
pub mod optim;
pub mod powertrain;
pub mod preset;
pub mod quasi;
pub mod scenario;
pub mod simulation;
pub mod solver;
pub mod spec;
pub mod summary;
pub mod table;
pub mod units;
pub mod vehicle;

pub use config::VehicleConfig;
pub use error::ParamError;
