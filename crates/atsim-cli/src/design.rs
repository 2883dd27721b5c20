//! `atsim shiftmap` (design a shift map) and `atsim performance` (performance figures).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{anyhow, bail, Context, Result};
use atsim::control::shift::ShiftParams;
use atsim::design::performance::{performance, PerformanceReport};
use atsim::design::shiftmap::{design_shift_map, upshift_speed_mps, DesignOptions, Strategy};
use atsim::simulation::Model;
use clap::Args;

use crate::emit;
use crate::plots::{shift_map_figure, PlotFormat};
use crate::select::{parse_shift_map, read_shift_map, CarSelection};

#[derive(Args)]
pub struct ShiftmapArgs {
    #[command(flatten)]
    car: CarSelection,
    /// Design goal: performance, economy or balanced.
    #[arg(long)]
    strategy: String,
    /// Output folder: `DIR/shift_map.toml` (a TOML file with a `[shift]` table) and the figure,
    /// replaced whole when complete. The old form `--out FILE.toml` writes that file.
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// Also draw the map: `png` or `svg` (`DIR/shift_map.png`; beside `FILE.toml` in the old
    /// form), `none` (default), or with `--out FILE.toml` a path ending in .png or .svg (`--plot
    /// FILE` is the old name).
    #[arg(long = "plots", alias = "plot", value_name = "png|svg|none|FILE")]
    plots: Option<PathBuf>,
    /// Print one JSON object instead of a table.
    #[arg(long)]
    json: bool,
}

#[derive(Args)]
pub struct PerformanceArgs {
    #[command(flatten)]
    car: CarSelection,
    /// Shift map file that replaces the car's (as `atsim shiftmap` writes).
    #[arg(long, value_name = "FILE")]
    shift_map: Option<PathBuf>,
    /// Print JSON instead of a table.
    #[arg(long)]
    json: bool,
}

/// A temporary name beside `path` (same folder, so that the rename is atomic).
fn partial(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    path.with_file_name(format!(".{name}.partial-{}", std::process::id()))
}

/// Where a command that writes one result file puts it: `--out DIR` (the convention) gives
/// `DIR/NAME` in a folder committed like `run`'s; the old form `--out FILE.EXT` (a path ending
/// in the file's extension that is not a folder) that file.
pub enum OutTarget {
    /// A folder, committed whole.
    Folder(PathBuf),
    /// A single file, renamed into place.
    File(PathBuf),
}

impl OutTarget {
    /// Resolves `out` for a result file with extension `ext`.
    pub fn new(out: &Path, ext: &str) -> OutTarget {
        if !out.is_dir() && out.extension().and_then(|e| e.to_str()) == Some(ext) {
            OutTarget::File(out.to_path_buf())
        } else {
            OutTarget::Folder(out.to_path_buf())
        }
    }

    /// Refuses a folder that the commit would refuse (see [`crate::output::check_out`]), before
    /// any work is done.
    pub fn check(&self) -> Result<()> {
        match self {
            OutTarget::Folder(d) => crate::output::check_out(d),
            OutTarget::File(_) => Ok(()),
        }
    }

    /// The path of result file `name` (in the folder, or the file itself).
    pub fn file(&self, file: crate::output::OutFile) -> PathBuf {
        match self {
            OutTarget::Folder(d) => d.join(file.name()),
            OutTarget::File(f) => f.clone(),
        }
    }

    /// Writes `files` (names within the folder, or in the old form paths) all or nothing.
    pub fn write(&self, files: &[(PathBuf, Vec<u8>)]) -> Result<()> {
        match self {
            OutTarget::Folder(d) => {
                let staging = crate::output::Staging::new(d)?;
                for (name, bytes) in files {
                    let rel = name.file_name().map(PathBuf::from).unwrap_or_default();
                    let p = staging.path_of(&rel.to_string_lossy())?;
                    std::fs::write(&p, bytes)
                        .with_context(|| format!("cannot write {}", p.display()))?;
                }
                staging.commit()
            }
            OutTarget::File(_) => {
                let refs: Vec<(&Path, Vec<u8>)> = files
                    .iter()
                    .map(|(p, b)| (p.as_path(), b.clone()))
                    .collect();
                write_all_or_nothing(&refs)
            }
        }
    }
}

/// Deletes the `.NAME.partial-PID` files beside `path` that processes no longer running left
/// (a design killed while writing).
fn remove_stale_partials(path: &Path) {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let prefix = format!(".{name}.partial-");
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let Ok(entries) = std::fs::read_dir(&dir) else {
        return;
    };
    for e in entries.flatten() {
        let file_name = e.file_name().to_string_lossy().into_owned();
        if let Some(pid) = file_name
            .strip_prefix(&prefix)
            .and_then(|rest| rest.parse::<u32>().ok())
        {
            if !crate::output::process_alive(pid) {
                let _ = std::fs::remove_file(e.path());
            }
        }
    }
}

/// Writes every `(path, bytes)` to a temporary file first and renames them into place only when
/// all are written; on failure nothing is left behind.
pub fn write_all_or_nothing(files: &[(&Path, Vec<u8>)]) -> Result<()> {
    let mut done: Vec<PathBuf> = Vec::new();
    let cleanup = |done: &[PathBuf]| {
        for p in done {
            let _ = std::fs::remove_file(p);
        }
    };
    for (path, _) in files {
        remove_stale_partials(path);
    }
    for (path, bytes) in files {
        let tmp = partial(path);
        if let Err(e) = std::fs::write(&tmp, bytes) {
            let _ = std::fs::remove_file(&tmp);
            cleanup(&done);
            return Err(e).with_context(|| format!("cannot write '{}'", path.display()));
        }
        done.push(tmp);
    }
    for ((path, _), tmp) in files.iter().zip(&done) {
        if let Err(e) = std::fs::rename(tmp, path) {
            cleanup(&done);
            return Err(e).with_context(|| format!("cannot write '{}'", path.display()));
        }
    }
    Ok(())
}

fn list(v: &[f64]) -> String {
    let items: Vec<String> = v.iter().map(|x| format!("{x:?}")).collect();
    format!("[{}]", items.join(", "))
}

fn matrix(out: &mut String, key: &str, rows: &[Vec<f64>]) {
    let _ = writeln!(out, "{key} = [");
    for r in rows {
        let _ = writeln!(out, "    {},", list(r));
    }
    let _ = writeln!(out, "]");
}

/// The shift-map file: a comment header saying how it was made, then `[shift]`.
fn shift_toml(shift: &ShiftParams, car: &str, strategy: Strategy, o: &DesignOptions) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "# atsim shift map: strategy `{strategy}` designed by `atsim shiftmap` for `{car}` from its own engine\n\
         # full-load and fuel maps, converter (steady state, lock-up as scheduled), gear ratios and road load.\n\
         # Options: economy power reserve {} %, performance power reserve {} %, lowest turbine speed after an upshift\n\
         # {} rpm (economy) / {} rpm (performance), economy full-load upshift at {} % of the limit, balanced weight {},\n\
         # hysteresis max({} m/s, {} % of the upshift speed) at the same wheel force. Rules: `cargo doc`, atsim::design::shiftmap.\n\
         # Use: `atsim run --preset {car} --shift-map THIS_FILE ...`, or paste the [shift] table below into a vehicle\n\
         # file (`atsim preset show {car}`) in place of its [shift] table. Speeds in m/s; rows = throttle breakpoints,\n\
         # columns = current gear (1e6 mph = never).",
        100.0 * o.economy_power_reserve,
        100.0 * o.performance_power_reserve,
        o.economy_min_engine_speed_rpm,
        o.performance_min_engine_speed_rpm,
        100.0 * o.economy_full_load_speed_fraction,
        o.balanced_weight,
        o.hysteresis_min_mps,
        100.0 * o.hysteresis_fraction,
    );
    let _ = writeln!(s, "[shift]");
    let _ = writeln!(
        s,
        "upshift_throttle_pct = {}",
        list(&shift.upshift_throttle_pct)
    );
    matrix(&mut s, "upshift_speed_mps", &shift.upshift_speed_mps);
    let _ = writeln!(
        s,
        "downshift_throttle_pct = {}",
        list(&shift.downshift_throttle_pct)
    );
    matrix(&mut s, "downshift_speed_mps", &shift.downshift_speed_mps);
    let _ = writeln!(s, "sample_period_s = {:?}", shift.sample_period_s);
    let _ = writeln!(s, "confirm_ticks = {}", shift.confirm_ticks);
    if shift.reversal_delay_s > 0.0 {
        let _ = writeln!(s, "reversal_delay_s = {:?}", shift.reversal_delay_s);
    }
    let _ = writeln!(s, "initial_gear = {}", shift.initial_gear);
    s
}

/// Where the figure goes and its format: `--plots png|svg` beside the map, `none`, or (old
/// form only) a file.
fn plot_target(plots: Option<&Path>, out: &OutTarget) -> Result<Option<(PathBuf, PlotFormat)>> {
    let Some(p) = plots else {
        return Ok(None);
    };
    let map = out.file(crate::output::OutFile::ShiftMap);
    match p.to_str() {
        Some("none") => return Ok(None),
        Some("png") => return Ok(Some((map.with_extension("png"), PlotFormat::Png))),
        Some("svg") => return Ok(Some((map.with_extension("svg"), PlotFormat::Svg))),
        _ => {}
    }
    if matches!(out, OutTarget::Folder(_)) {
        bail!(
            "--plots = '{}': with --out DIR it must be png, svg or none (a figure file name goes with the old form --out FILE.toml)",
            atsim::error::shorten(p.display().to_string())
        );
    }
    match p.extension().and_then(|e| e.to_str()) {
        Some("png") => Ok(Some((p.to_path_buf(), PlotFormat::Png))),
        Some("svg") => Ok(Some((p.to_path_buf(), PlotFormat::Svg))),
        _ => bail!(
            "--plots = '{}': must be png, svg, none or a file name ending in .png or .svg",
            atsim::error::shorten(p.display().to_string())
        ),
    }
}

pub fn run_shiftmap(a: &ShiftmapArgs) -> Result<()> {
    let strategy = Strategy::from_name(&a.strategy).ok_or_else(|| {
        anyhow!(
            "--strategy = '{}': must be one of performance, economy, balanced",
            a.strategy
        )
    })?;
    let target = OutTarget::new(&a.out, "toml");
    target.check()?;
    let map_path = target.file(crate::output::OutFile::ShiftMap);
    let plot = plot_target(a.plots.as_deref(), &target)?;
    let (config, name) = a.car.load()?;
    let opts = DesignOptions::default();
    // The file must read back as it will be used.
    let shift = design_shift_map(&config, strategy, &opts).map_err(|e| anyhow!("{name}: {e}"))?;
    let text = shift_toml(&shift, &name, strategy, &opts);
    let gears = config.gearbox.gear_count();
    let back = parse_shift_map(&text, &map_path.display().to_string(), gears)?;
    if back != shift {
        bail!("the shift map does not read back as designed");
    }
    let mut files: Vec<(PathBuf, Vec<u8>)> = vec![(map_path.clone(), text.into_bytes())];
    if let Some((path, format)) = &plot {
        let mut c = config.clone();
        c.name = format!("{name}, {strategy} schedule");
        c.shift = shift.clone();
        files.push((path.clone(), shift_map_figure(&c, *format)?));
    }
    target.write(&files)?;
    if a.json {
        let upshifts: Vec<serde_json::Value> = (1..gears)
            .map(|g| {
                serde_json::json!({
                    "from_gear": g,
                    "to_gear": g + 1,
                    "at_0_pct_kmh": 3.6 * upshift_speed_mps(&shift, g, 0.0),
                    "at_50_pct_kmh": 3.6 * upshift_speed_mps(&shift, g, 50.0),
                    "at_100_pct_kmh": 3.6 * upshift_speed_mps(&shift, g, 100.0),
                })
            })
            .collect();
        let j = serde_json::json!({
            "preset": name,
            "strategy": strategy.to_string(),
            "shift_map_file": map_path.display().to_string(),
            "figure": plot.as_ref().map(|(p, _)| p.display().to_string()),
            "upshift_speeds": upshifts,
        });
        crate::finite::check("the shift map", &j)?;
        return emit(&format!("{}\n", serde_json::to_string_pretty(&j)?));
    }
    let mut out = format!(
        "{name}: {strategy} shift map written to {}",
        map_path.display()
    );
    if let Some((p, _)) = &plot {
        let _ = write!(out, " (figure {})", p.display());
    }
    out.push('\n');
    if gears == 1 {
        // A one-gear car's map has no shift lines: say so rather than print an empty table.
        let _ = writeln!(out, "one gear: the map never shifts (no shift lines)");
        return emit(&out);
    }
    let _ = writeln!(out, "upshift speed, km/h   at 0 %   50 %   100 % throttle");
    for g in 1..gears {
        let _ = writeln!(
            out,
            "  {g} -> {}           {:7.1} {:6.1} {:7.1}",
            g + 1,
            3.6 * upshift_speed_mps(&shift, g, 0.0),
            3.6 * upshift_speed_mps(&shift, g, 50.0),
            3.6 * upshift_speed_mps(&shift, g, 100.0),
        );
    }
    emit(&out)
}

fn fmt(v: Option<f64>, digits: usize, unit: &str) -> String {
    match v {
        Some(x) => format!("{x:.digits$} {unit}"),
        None => "not reached".into(),
    }
}

fn table(name: &str, r: &PerformanceReport) -> String {
    let mut s = format!("{name}\n");
    let _ = writeln!(
        s,
        "  0-100 km/h          {}",
        fmt(r.zero_to_100_kmh_s, 2, "s")
    );
    let _ = writeln!(
        s,
        "  0-400 m             {} (at {})",
        fmt(r.zero_to_400_m_s, 2, "s"),
        fmt(r.speed_at_400_m_kmh, 1, "km/h")
    );
    // A gear is printed only with its figure: no placeholder ("in gear -").
    let kickdown = match (r.kickdown_gear_before, r.kickdown_gear_after) {
        (Some(b), Some(a)) if a == b => format!(" (in gear {b}, no kickdown)"),
        (Some(b), Some(a)) => format!(" (kickdown {b} -> {a})"),
        _ => String::new(),
    };
    let _ = writeln!(
        s,
        "  80-120 km/h         {}{kickdown}",
        fmt(r.kickdown_80_to_120_kmh_s, 2, "s"),
    );
    let in_gear = |v: Option<f64>, g: Option<usize>, none: &str| match (v, g) {
        (Some(_), Some(g)) => format!("{} in gear {g}", fmt(v, 1, "km/h")),
        _ => none.to_string(),
    };
    let unsettled = r
        .notes
        .iter()
        .any(|n| n.starts_with("top_speed_kmh: not settled"));
    let _ = writeln!(
        s,
        "  top speed           {} (road load = full load: {})",
        in_gear(
            r.top_speed_kmh,
            r.top_speed_gear,
            if unsettled {
                "not settled"
            } else {
                "not reached"
            }
        ),
        in_gear(
            r.top_speed_road_load_kmh,
            r.top_speed_road_load_gear,
            "no gear overcomes the road load"
        ),
    );
    // No quasi-static start grade because the stall force exceeds the car's weight: no grade
    // stops it ("not reached" said the opposite).
    let stall_beyond_weight = r
        .notes
        .iter()
        .any(|n| n.starts_with("max_start_grade_quasi_static_pct: the stall force ("));
    let stall = match r.max_start_grade_quasi_static_pct {
        None if stall_beyond_weight => "no limit, more than the weight".to_string(),
        v => fmt(v, 1, "%"),
    };
    let _ = writeln!(
        s,
        "  start grade         {} (stall force: {stall}; tyre grip, mu {:.2} on {:.0} % of the weight: {})",
        fmt(r.max_start_grade_pct, 1, "%"),
        r.adhesion_mu,
        100.0 * r.adhesion_load_share,
        fmt(r.max_start_grade_adhesion_pct, 1, "%")
    );
    for n in &r.notes {
        let _ = writeln!(s, "  note: {n}");
    }
    s
}

pub fn run_performance(a: &PerformanceArgs) -> Result<()> {
    let (mut config, name) = a.car.load()?;
    if let Some(path) = &a.shift_map {
        config.shift = read_shift_map(path, config.gearbox.gear_count())?;
    }
    // The longest run of `performance` is the 300 s top-speed run.
    crate::select::check_work(&config, 300.0, 0.01, "the sample period", 0)?;
    let model = Model::new(config).map_err(|e| anyhow!("preset '{name}': {e}"))?;
    let r = performance(&model)?;
    crate::finite::check("performance", &r)?;
    if a.json {
        let mut j = serde_json::to_value(&r)?;
        if let Some(o) = j.as_object_mut() {
            o.insert("preset".into(), name.clone().into());
            o.insert(
                "shift_map".into(),
                a.shift_map.as_ref().map(|p| p.display().to_string()).into(),
            );
        }
        emit(&format!("{}\n", serde_json::to_string_pretty(&j)?))
    } else {
        let title = match &a.shift_map {
            Some(p) => format!("{name} with shift map {}", p.display()),
            None => format!("{name} with its own shift map"),
        };
        emit(&table(&title, &r))
    }
}
