//! The cycle-ordering table of `docs/validation.md`: L/100 km of the Mazda CX-30 2.5 L 6AT of an
//! EPA Test Car List (built from its row by `atsim::spec`) and of the `compact` preset on six
//! cycles, each from the 25 C cold start and warm (`initial_temp_c = warm_temp_c`).
//!
//! ```text
//! cargo run --release -p atsim --example cycle_ordering -- FILE.csv
//! ```

use atsim::config::VehicleConfig;
use atsim::fleet::read_test_car_list;
use atsim::scenario::cycle::Cycle;
use atsim::simulation::{simulate_cycle, Model, NullRecorder, RunOptions};

type Error = Box<dyn std::error::Error>;

fn l100(c: &VehicleConfig, cycle: &str) -> Result<f64, Error> {
    let m = Model::new(c.clone())?;
    let opts = RunOptions {
        sample_period_s: 1.0,
        duration_s: None,
    };
    let cy = Cycle::builtin(cycle).ok_or_else(|| format!("no built-in cycle {cycle}"))?;
    let r = simulate_cycle(&m, &cy, &opts, &mut NullRecorder)?;
    Ok(r.fuel.ok_or("the car has no fuel model")?.l_per_100km)
}

fn warm(c: &VehicleConfig) -> VehicleConfig {
    let mut w = c.clone();
    if let Some(t) = w.engine.thermal.as_mut() {
        t.initial_temp_c = t.warm_temp_c;
    }
    w
}

fn main() -> Result<(), Error> {
    let path = std::env::args()
        .nth(1)
        .ok_or("usage: cycle_ordering FILE.csv")?;
    let text = std::fs::read_to_string(&path)?;
    let (cars, _) = read_test_car_list(&text)?;
    let cx30 = cars
        .iter()
        .find(|c| c.model.contains("CX-30"))
        .ok_or("no CX-30 in the file")?;
    let cx30 = atsim::spec::build(&cx30.spec)?.config;
    let compact = atsim::preset::compact();
    println!("| cycle | CX-30 cold | CX-30 warm | compact cold | compact warm |");
    println!("|---|---|---|---|---|");
    for cycle in ["udds", "ftp75", "hwfet", "us06", "nedc", "wltc_class3b"] {
        println!(
            "| {cycle} | {:.2} | {:.2} | {:.2} | {:.2} |",
            l100(&cx30, cycle)?,
            l100(&warm(&cx30), cycle)?,
            l100(&compact, cycle)?,
            l100(&warm(&compact), cycle)?
        );
    }
    Ok(())
}
