//! `atsim vehicle from-spec`: a complete vehicle file from a car's public specs.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::{Args, Subcommand};

use crate::design::write_all_or_nothing;
use crate::emit;

#[derive(Subcommand)]
pub enum VehicleCommand {
    /// Build a complete vehicle file from a spec file (test mass, road load, engine ratings, gears, axle and N/V ratio).
    FromSpec(FromSpecArgs),
}

#[derive(Args)]
pub struct FromSpecArgs {
    /// Spec file (TOML; see the README's "Real cars").
    spec: PathBuf,
    /// Vehicle file to write.
    #[arg(long, value_name = "CAR.toml")]
    out: PathBuf,
}

pub fn run(cmd: &VehicleCommand) -> Result<()> {
    match cmd {
        VehicleCommand::FromSpec(a) => from_spec(a),
    }
}

fn from_spec(a: &FromSpecArgs) -> Result<()> {
    let name = a.spec.display().to_string();
    let text = crate::fleet::read_bounded(&a.spec, 1 << 20)
        .with_context(|| format!("cannot read spec file '{name}'"))?;
    let spec = atsim::spec::from_toml_str(&text, &name)?;
    let built = atsim::spec::build(&spec).map_err(|error| atsim::error::FileError::Invalid {
        source_name: name.clone(),
        error,
    })?;
    let mut notes = vec![(
        String::new(),
        format!(
            "atsim vehicle file built by `atsim vehicle from-spec {name}` (library atsim::spec): every value not in the spec\ncomes from the generic rules stated in the comments. Units are in the key names."
        ),
    )];
    notes.extend(built.notes.iter().cloned());
    let refs: Vec<(&str, &str)> = notes
        .iter()
        .map(|(a, b)| (a.as_str(), b.as_str()))
        .collect();
    let toml = built.config.to_toml(&refs);
    write_all_or_nothing(&[(a.out.as_path(), toml.into_bytes())])?;
    let c = &built.config;
    emit(&format!(
        "{}: {} gears, final drive {}, tyre radius {:.4} m, {:.0} kg; wrote {}\n",
        c.name,
        c.gearbox.ratios.len(),
        c.gearbox.final_drive_ratio,
        c.vehicle.wheel_radius_m,
        c.vehicle.mass_kg,
        a.out.display()
    ))
}
