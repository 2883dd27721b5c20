//! `atsim vehicle from-spec`: a complete vehicle file from a car's public specs; `atsim vehicle
//! resolve`: the complete file of a vehicle file that extends another (`base = ...`); `atsim
//! vehicle epa`: a car's unadjusted city (FTP-75) and highway (HWFET) fuel economy, driven as EPA
//! drives them (`atsim::fleet::drive_epa_tests`, the same runs as `atsim fleet`).

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::{Args, Subcommand};

use crate::design::write_all_or_nothing;
use crate::emit;
use crate::select::{CarSelection, ModelArg};

#[derive(Subcommand)]
pub enum VehicleCommand {
    /// Build a complete vehicle file from a spec file (test mass, road load, engine ratings, gears, axle and N/V ratio).
    FromSpec(FromSpecArgs),
    /// Write the complete vehicle file of a file that extends a preset or another file (`base = ...`).
    Resolve(ResolveArgs),
    /// The car's unadjusted city (FTP-75 composite) and highway (HWFET) mpg, driven as EPA drives them.
    Epa(EpaArgs),
}

#[derive(Args)]
pub struct EpaArgs {
    #[command(flatten)]
    car: CarSelection,
    /// Model of the cycle runs: `dynamic` (the forward simulation with the driver) or
    /// `quasi-static` (backward from the trace).
    #[arg(long, value_enum, default_value = "dynamic")]
    model: ModelArg,
    /// Print the figures as JSON.
    #[arg(long)]
    json: bool,
}

#[derive(Args)]
pub struct ResolveArgs {
    /// Vehicle file (TOML; may have `base = "PRESET"` or `base = "OTHER.toml"`).
    vehicle: PathBuf,
    /// Complete vehicle file to write.
    #[arg(long, value_name = "FULL.toml")]
    out: PathBuf,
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
        VehicleCommand::Resolve(a) => resolve(a),
        VehicleCommand::Epa(a) => epa(a),
    }
}

fn epa(a: &EpaArgs) -> Result<()> {
    let (config, name) = a.car.load()?;
    if config.engine.fuel.is_none() {
        anyhow::bail!(
            "{name}: the car has no fuel model ([engine.fuel]); `vehicle epa` needs one (e.g. --preset compact)"
        );
    }
    let d = atsim::fleet::drive_epa_tests_traced(
        config,
        atsim::spec::SOAK_TIME_CONSTANT_S,
        a.model.model(),
    )
    .map_err(|e| anyhow::anyhow!("{name}: {e}"))?;
    let p = &d.predicted;
    let (outside, wot) = (d.time_outside_band_s, d.time_outside_band_full_throttle_s);
    if d.left_band() && a.model == ModelArg::QuasiStatic {
        // The backward model's speeds are the trace's: it leaves no band, it lacks the torque.
        crate::note!(
            "warning: {name} cannot drive the cycles: for {outside:.1} s of the three runs full throttle does not give the torque the trace demands; the quasi-static model follows the trace regardless, so its speeds are the cycles' and its fuel lacks that work: these figures are not comparable with EPA's (--model dynamic shows what the car does)"
        );
    } else if d.left_band() {
        crate::note!(
            "warning: {name} left EPA's speed tolerance band (+-2 mph, +-1 s) for {outside:.1} s of the three runs, {wot:.1} s of it at full throttle: the car does not keep up with the cycles (EPA accepts a deviation only at full throttle), so these figures are not comparable with EPA's"
        );
    }
    if a.json {
        let j = serde_json::json!({
            "vehicle": name,
            "model": match a.model { ModelArg::Dynamic => "dynamic", ModelArg::QuasiStatic => "quasi-static" },
            "city_mpg": p.city_mpg,
            "highway_mpg": p.highway_mpg,
            "bag1_mpg": p.bag_mpg[0],
            "bag2_mpg": p.bag_mpg[1],
            "bag3_mpg": p.bag_mpg[2],
            "time_outside_band_s": outside,
            "time_outside_band_full_throttle_s": wot,
        });
        return emit(&format!("{}\n", serde_json::to_string_pretty(&j)?));
    }
    emit(&format!(
        "{name}: city {:.1} mpg (FTP-75 composite; bags 1 / 2 / 3 {:.1} / {:.1} / {:.1} mpg), highway {:.1} mpg (HWFET); unadjusted, as EPA drives them\n",
        p.city_mpg, p.bag_mpg[0], p.bag_mpg[1], p.bag_mpg[2], p.highway_mpg
    ))
}

/// Refuses an `--out` that is a folder (these commands write one file, whose path `--out`
/// names; the error suggests `DIR/<example>`) or the file `input` they read, which writing
/// would replace (`from-spec car.toml --out car.toml` put the car file over the spec).
fn check_out_file(out: &std::path::Path, input: &std::path::Path, example: &str) -> Result<()> {
    check_out_file_of(out, Some(input), "the vehicle file", example)
}

/// [`check_out_file`] for a file that is `what` (`the FMU`), read from `input` if any.
pub(crate) fn check_out_file_of(
    out: &std::path::Path,
    input: Option<&std::path::Path>,
    what: &str,
    example: &str,
) -> Result<()> {
    let input = input.unwrap_or(std::path::Path::new(""));
    if let (Ok(o), Ok(i)) = (std::fs::canonicalize(out), std::fs::canonicalize(input)) {
        if o == i {
            anyhow::bail!(
                "--out = {}: is the file read ({}); must be another file (writing would replace it)",
                atsim::error::shorten(out.display().to_string()),
                atsim::error::shorten(input.display().to_string())
            );
        }
    }
    if out.is_dir() {
        let dir = atsim::error::shorten(out.display().to_string());
        let sep = if dir.ends_with('/') { "" } else { "/" };
        anyhow::bail!(
            "--out = {dir}: is a folder; must be {what} to write (e.g. --out {dir}{sep}{example})"
        );
    }
    Ok(())
}

/// The file name of `path` without its extension, or `car`.
fn stem(path: &std::path::Path) -> String {
    path.file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "car".to_string())
}

fn resolve(a: &ResolveArgs) -> Result<()> {
    check_out_file(
        &a.out,
        &a.vehicle,
        &format!("{}-full.toml", stem(&a.vehicle)),
    )?;
    let config = crate::select::read_vehicle(&a.vehicle)?;
    let header = format!(
        "atsim vehicle file written by `atsim vehicle resolve {}`: the complete car, every base file and preset\nmerged in (no base key). Units are in the key names.",
        a.vehicle.display()
    );
    let toml = config.to_toml(&[("", header.as_str())]);
    write_all_or_nothing(&[(a.out.as_path(), toml.into_bytes())])?;
    emit(&format!(
        "{}: complete file with {} gears, final drive {}, {:.0} kg; wrote {}\n",
        config.name,
        config.gearbox.ratios.len(),
        config.gearbox.final_drive_ratio,
        config.vehicle.mass_kg,
        a.out.display()
    ))
}

fn from_spec(a: &FromSpecArgs) -> Result<()> {
    check_out_file(&a.out, &a.spec, &format!("{}.toml", stem(&a.spec)))?;
    let name = a.spec.display().to_string();
    let text = crate::fleet::read_bounded(&a.spec, 1 << 20)
        .with_context(|| format!("cannot read spec file '{name}'"))?;
    let spec = atsim::spec::from_toml_str(&text, &name)?;
    let built =
        atsim::spec::build(&spec).map_err(|error| atsim::error::invalid_in(&name, &text, error))?;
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
