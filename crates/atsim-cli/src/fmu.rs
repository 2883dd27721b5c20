//! `atsim fmu`: the car as an FMI 3.0 (or 2.0) co-simulation FMU (a zip:
//! `modelDescription.xml`, `binaries/<platform>/atsim.<so|dylib|dll>`,
//! `resources/vehicle.toml`).
//!
//! The binary is the `atsim-fmu` crate's shared library, built by the same `cargo build` as
//! this program: it is looked up beside the running `atsim` (or given with `--library`).

use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use atsim::preset;
use atsim_fmu::description::{
    model_description, model_description_fmi2, MODEL_IDENTIFIER, PLATFORM, PLATFORM_FMI2,
    VEHICLE_RESOURCE,
};
use clap::Args;

use crate::select::CarSelection;

#[derive(Args)]
pub struct FmuArgs {
    #[command(flatten)]
    car: CarSelection,
    /// The FMU file to write (by convention `NAME.fmu`).
    #[arg(long, value_name = "FILE")]
    out: PathBuf,
    /// FMI version of the FMU: 3 (default) or 2 (for importers without FMI 3.0).
    #[arg(long, value_name = "2|3", default_value_t = 3, value_parser = clap::value_parser!(u8).range(2..=3))]
    fmi_version: u8,
    /// The compiled `atsim-fmu` library (default: the one beside this `atsim` binary, which
    /// `cargo build` puts there).
    #[arg(long, value_name = "FILE")]
    library: Option<PathBuf>,
}

/// The shared library's file name on this platform.
fn library_name() -> &'static str {
    if cfg!(target_os = "windows") {
        "atsim_fmu.dll"
    } else if cfg!(target_os = "macos") {
        "libatsim_fmu.dylib"
    } else {
        "libatsim_fmu.so"
    }
}

/// The library given, or the one cargo built with the running binary: `atsim` depends on
/// `atsim-fmu`, so every build of it also writes the cdylib to `target/<profile>/deps/`; a
/// workspace build (`cargo build --release`) also puts it beside the binary.
fn find_library(given: Option<&Path>) -> Result<PathBuf> {
    if let Some(p) = given {
        if !p.is_file() {
            bail!("--library {}: no such file", p.display());
        }
        return Ok(p.to_path_buf());
    }
    let exe = std::env::current_exe().context("cannot locate the running atsim binary")?;
    let dir = exe.parent().unwrap_or(Path::new("."));
    let candidates = [
        dir.join("deps").join(library_name()),
        dir.join(library_name()),
    ];
    match candidates.iter().find(|p| p.is_file()) {
        Some(p) => Ok(p.clone()),
        None => bail!(
            "the FMU library {} is not beside {} nor in its deps/ folder (build with cargo \
             from the workspace: `cargo build --release`), or give it with --library FILE",
            library_name(),
            exe.display()
        ),
    }
}

pub fn run(a: &FmuArgs) -> Result<()> {
    let (platform, ext) = match (a.fmi_version, PLATFORM, PLATFORM_FMI2) {
        (3, Some(p), _) => p,
        (2, Some((_, ext)), Some(p2)) => (p2, ext),
        _ => bail!(
            "--fmi-version {}: this platform has no FMI {}.0 platform name (FMI 3.0: x86_64 or \
             aarch64 Linux or macOS, x86_64 Windows; FMI 2.0: their x86_64 ones)",
            a.fmi_version,
            a.fmi_version
        ),
    };
    // Refused before the work: a folder (it said 'cannot write DIR: Is a directory'), the
    // vehicle file read (written over with a zip), a name without `.fmu`.
    let stem = a
        .car
        .vehicle
        .as_deref()
        .and_then(Path::file_stem)
        .map_or_else(
            || a.car.preset.clone(),
            |s| s.to_string_lossy().into_owned(),
        );
    crate::vehicle::check_out_file_of(
        &a.out,
        a.car.vehicle.as_deref(),
        "the FMU",
        &format!("{stem}.fmu"),
    )?;
    if a.out.extension().is_none_or(|e| e != "fmu") {
        bail!(
            "--out = {}: an FMU's file name ends in .fmu (FMI 3.0 and 2.0 both require it; e.g. --out {stem}.fmu)",
            atsim::error::shorten(a.out.display().to_string())
        );
    }
    let (config, name) = a.car.load()?;
    let (source, notes) = match &a.car.vehicle {
        Some(p) => (format!("the vehicle file {}", p.display()), &[][..]),
        None => (format!("atsim's preset '{name}'"), preset::notes(&name)),
    };
    let vehicle_toml = config.to_toml(notes);
    let xml = match a.fmi_version {
        2 => model_description_fmi2(&config, &vehicle_toml, &source),
        _ => model_description(&config, &vehicle_toml, &source),
    };
    let lib_path = find_library(a.library.as_deref())?;
    let lib = fs::read(&lib_path).with_context(|| format!("cannot read {}", lib_path.display()))?;

    // Written beside the target, then renamed: no half-written FMU is left behind.
    let dir = a
        .out
        .parent()
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    if !dir.is_dir() {
        bail!(
            "--out {}: the folder {} does not exist",
            a.out.display(),
            dir.display()
        );
    }
    let tmp = dir.join(format!(
        ".{}.partial-{}",
        a.out
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default(),
        std::process::id()
    ));
    let write = || -> Result<()> {
        let f =
            fs::File::create(&tmp).with_context(|| format!("cannot create {}", tmp.display()))?;
        let mut z = zip::ZipWriter::new(f);
        let opts = zip::write::SimpleFileOptions::default()
            .compression_method(zip::CompressionMethod::Deflated);
        z.start_file("modelDescription.xml", opts)?;
        z.write_all(xml.as_bytes())?;
        z.start_file(
            format!("binaries/{platform}/{MODEL_IDENTIFIER}.{ext}"),
            opts,
        )?;
        z.write_all(&lib)?;
        z.start_file(format!("resources/{VEHICLE_RESOURCE}"), opts)?;
        z.write_all(vehicle_toml.as_bytes())?;
        z.finish()?.sync_all()?;
        Ok(())
    };
    if let Err(e) = write() {
        let _ = fs::remove_file(&tmp);
        return Err(e.context(format!("cannot write {}", a.out.display())));
    }
    if let Err(e) = fs::rename(&tmp, &a.out) {
        let _ = fs::remove_file(&tmp);
        return Err(anyhow::Error::new(e).context(format!("cannot write {}", a.out.display())));
    }
    crate::note!(
        "wrote {} (FMI {}.0 co-simulation, {platform}, vehicle '{}')",
        a.out.display(),
        a.fmi_version,
        config.name
    );
    Ok(())
}
