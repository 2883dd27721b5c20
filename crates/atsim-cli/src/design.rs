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
    /// Shift-map file to write (TOML with a `[shift]` table).
    #[arg(long, value_name = "FILE.toml")]
    out: PathBuf,
    /// Also draw the map (.png or .svg).
    #[arg(long, value_name = "FILE.png")]
    plot: Option<PathBuf>,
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

/// Writes every `(path, bytes)` to a temporary file first and renames them into place only when
/// all are written; on failure nothing is left behind.
pub fn write_all_or_nothing(files: &[(&Path, Vec<u8>)]) -> Result<()> {
    let mut done: Vec<PathBuf> = Vec::new();
    let cleanup = |done: &[PathBuf]| {
        for p in done {
            let _ = std::fs::remove_file(p);
        }
    };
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

fn plot_format(path: &Path) -> Result<PlotFormat> {
    match path.extension().and_then(|e| e.to_str()) {
        Some("png") => Ok(PlotFormat::Png),
        Some("svg") => Ok(PlotFormat::Svg),
        _ => bail!("--plot = '{}': must end in .png or .svg", path.display()),
    }
}

pub fn run_shiftmap(a: &ShiftmapArgs) -> Result<()> {
    let strategy = Strategy::from_name(&a.strategy).ok_or_else(|| {
        anyhow!(
            "--strategy = '{}': must be one of performance, economy, balanced",
            a.strategy
        )
    })?;
    let plot = a
        .plot
        .as_deref()
        .map(|p| plot_format(p).map(|f| (p, f)))
        .transpose()?;
    let (config, name) = a.car.load()?;
    let opts = DesignOptions::default();
    // The file must read back as it will be used.
    let shift = design_shift_map(&config, strategy, &opts).map_err(|e| anyhow!("{name}: {e}"))?;
    let text = shift_toml(&shift, &name, strategy, &opts);
    let gears = config.gearbox.gear_count();
    let back = parse_shift_map(&text, &a.out.display().to_string(), gears)?;
    if back != shift {
        bail!("the shift map does not read back as designed");
    }
    let mut files: Vec<(&Path, Vec<u8>)> = vec![(a.out.as_path(), text.into_bytes())];
    if let Some((path, format)) = plot {
        let mut c = config.clone();
        c.name = format!("{name}, {strategy} schedule");
        c.shift = shift.clone();
        files.push((path, shift_map_figure(&c, format)?));
    }
    write_all_or_nothing(&files)?;
    let mut out = format!(
        "{name}: {strategy} shift map written to {}",
        a.out.display()
    );
    if let Some((p, _)) = plot {
        let _ = write!(out, " (figure {})", p.display());
    }
    out.push('\n');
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
    let gear = |g: Option<usize>| g.map_or("-".to_string(), |g| g.to_string());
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
    let _ = writeln!(
        s,
        "  80-120 km/h         {} (kickdown {} -> {})",
        fmt(r.kickdown_80_to_120_kmh_s, 2, "s"),
        gear(r.kickdown_gear_before),
        gear(r.kickdown_gear_after)
    );
    let _ = writeln!(
        s,
        "  top speed           {} in gear {} (road load = full load: {} in gear {})",
        fmt(r.top_speed_kmh, 1, "km/h"),
        gear(r.top_speed_gear),
        fmt(r.top_speed_road_load_kmh, 1, "km/h"),
        gear(r.top_speed_road_load_gear)
    );
    let _ = writeln!(
        s,
        "  start grade         {} (stall force: {}; tyre grip, mu {:.2} on {:.0} % of the weight: {})",
        fmt(r.max_start_grade_pct, 1, "%"),
        fmt(r.max_start_grade_quasi_static_pct, 1, "%"),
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
    let model = Model::new(config).map_err(|e| anyhow!("preset '{name}': {e}"))?;
    let r = performance(&model)?;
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
