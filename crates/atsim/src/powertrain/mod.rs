//! The machine from crankshaft to final drive: engine, torque converter, gearbox, driveline.

pub mod clutch;
pub mod driveline;
pub mod engine;
pub mod gearbox;
pub mod losses;
pub mod shift_clutch;
pub mod thermal;
pub mod torque_converter;
