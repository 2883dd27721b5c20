//! The machine from crankshaft to final drive: engine, torque converter, gearbox, driveline, tyre.

pub mod clutch;
pub mod driveline;
pub mod engine;
pub mod gearbox;
pub mod losses;
pub mod shift_clutch;
pub mod thermal;
pub mod torque_converter;
pub mod tyre;
