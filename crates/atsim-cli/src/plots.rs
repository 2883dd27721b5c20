//! Figures of a run: the paper's Figures 11-17 (one file per signal), a stacked overview, the
//! shift map with the run's trajectory (Fig. 9), the engine map with the operating points (Fig. 4)
//! and the converter characteristics (Figs. 5-6).
//!
//! Rendering is pure Rust ([`plotters`]) with an embedded font (DejaVu Sans, Bitstream Vera
//! licence, `assets/DejaVuSans-LICENSE.txt`), so the same run gives the same bytes on every
//! machine. PNG files are encoded here from the RGB buffer with fixed encoder settings; SVG files
//! carry their text as `<text>` elements in the generic `sans-serif` family.
//!
//! Every figure tolerates any recorder: no samples, no shifts, NaN or infinite values (those
//! points are left out and lines are broken there).

use std::fs;
use std::path::Path;
use std::sync::Once;

use anyhow::{anyhow, Context, Result};
use atsim::control::shift::ShiftParams;
use atsim::simulation::{MemoryRecorder, Sample, ShiftEvent};
use atsim::VehicleConfig;
use plotters::coord::ranged1d::{AsRangedCoord, ValueFormatter};
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use crate::reference::Reference;

/// Image format of the figures.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PlotFormat {
    /// Portable Network Graphics (RGB, 8 bit).
    Png,
    /// Scalable Vector Graphics.
    Svg,
}

impl PlotFormat {
    /// File extension without the dot.
    pub fn extension(self) -> &'static str {
        match self {
            PlotFormat::Png => "png",
            PlotFormat::Svg => "svg",
        }
    }
}

/// The `--plots` option: a format or none.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum PlotsArg {
    /// PNG figures (default).
    #[default]
    Png,
    /// SVG figures.
    Svg,
    /// No figures.
    None,
}

impl PlotsArg {
    /// The format to write, `None` for no figures.
    pub fn format(self) -> Option<PlotFormat> {
        match self {
            PlotsArg::Png => Some(PlotFormat::Png),
            PlotsArg::Svg => Some(PlotFormat::Svg),
            PlotsArg::None => None,
        }
    }
}

/// Names of the figures [`write_figures`] writes, in order, without extension.
pub const FIGURE_NAMES: &[&str] = &[
    "throttle",
    "engine_speed",
    "engine_torque",
    "gear",
    "vehicle_speed",
    "traction_torque",
    "acceleration",
    "brake",
    "fuel_rate",
    "overview",
    "shift_map",
    "engine_map",
    "converter",
    "shift_detail",
];

/// Size of a single plot, px.
pub const SINGLE_SIZE: (u32, u32) = (1200, 700);
/// Size of the overview, px.
pub const OVERVIEW_SIZE: (u32, u32) = (1200, 1800);
/// Size of the shift detail, px.
pub const DETAIL_SIZE: (u32, u32) = (1200, 1100);

const FONT: &str = "sans-serif";
static FONT_BYTES: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");
static FONT_INIT: Once = Once::new();

pub(crate) fn ensure_font() {
    FONT_INIT.call_once(|| {
        // The embedded file is a valid TrueType font; should it ever fail to parse, text is
        // simply not drawn rather than the run failing.
        let _ = plotters::style::register_font(FONT, FontStyle::Normal, FONT_BYTES);
    });
}

/// What a run adds to its figures besides its samples.
#[derive(Debug, Clone, Copy, Default)]
pub struct FigureOptions<'a> {
    /// The drive cycle (target speed and EPA band in the vehicle-speed plots).
    pub reference: Option<&'a Reference>,
    /// The gear change the `shift_detail` figure shows (1-based; default the longest).
    pub shift_detail: Option<usize>,
}

/// Checks `run --shift-detail N` against the run's gear changes.
pub fn check_shift_detail(n: usize, rec: &MemoryRecorder) -> Result<()> {
    let count = rec.shifts.len();
    if count == 0 {
        anyhow::bail!("--shift-detail = {n}: the run made no gear change");
    }
    if n == 0 || n > count {
        anyhow::bail!("--shift-detail = {n}: the run made {count} gear changes, choose 1..{count}");
    }
    Ok(())
}

/// Whether a run of `config` draws the figure `name`: every one but `fuel_rate` for a car
/// without a fuel model (it would be a flat line at zero).
pub fn draws(name: &str, config: &VehicleConfig) -> bool {
    name != "fuel_rate" || config.engine.fuel.is_some()
}

/// Writes every figure of the run that [`draws`] into `dir` and returns the file names written,
/// in the order of [`FIGURE_NAMES`].
pub fn write_figures(
    dir: &Path,
    rec: &MemoryRecorder,
    config: &VehicleConfig,
    format: PlotFormat,
    opts: &FigureOptions,
) -> Result<Vec<String>> {
    ensure_font();
    let mut ctx = Ctx::new(rec, config, format);
    ctx.set_options(opts);
    let mut names = Vec::with_capacity(FIGURE_NAMES.len());
    for (i, name) in FIGURE_NAMES.iter().enumerate() {
        if !draws(name, config) {
            continue;
        }
        let fig = Figure::ALL[i];
        let file = format!("{name}.{}", format.extension());
        let bytes = render(&ctx, fig, format).with_context(|| format!("cannot draw {file}"))?;
        let path = dir.join(&file);
        fs::write(&path, bytes).with_context(|| format!("cannot write {}", path.display()))?;
        names.push(file);
    }
    Ok(names)
}

/// Draws the shift map of `config` alone (no trajectory), the `shift_map` figure of a run.
pub fn shift_map_figure(config: &VehicleConfig, format: PlotFormat) -> Result<Vec<u8>> {
    ensure_font();
    let rec = MemoryRecorder::default();
    let ctx = Ctx::new(&rec, config, format);
    render(&ctx, Figure::ShiftMap, format).context("cannot draw the shift map")
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Figure {
    Signal(usize),
    Overview,
    ShiftMap,
    EngineMap,
    Converter,
    ShiftDetail,
}

impl Figure {
    const ALL: [Figure; 14] = [
        Figure::Signal(0),
        Figure::Signal(1),
        Figure::Signal(2),
        Figure::Signal(3),
        Figure::Signal(4),
        Figure::Signal(5),
        Figure::Signal(6),
        Figure::Signal(7),
        Figure::Signal(8),
        Figure::Overview,
        Figure::ShiftMap,
        Figure::EngineMap,
        Figure::Converter,
        Figure::ShiftDetail,
    ];

    fn size(self) -> (u32, u32) {
        match self {
            Figure::Overview => OVERVIEW_SIZE,
            Figure::ShiftDetail => DETAIL_SIZE,
            _ => SINGLE_SIZE,
        }
    }
}

/// Renders one figure to the bytes of its file.
fn render(ctx: &Ctx, fig: Figure, format: PlotFormat) -> Result<Vec<u8>> {
    let (w, h) = fig.size();
    match format {
        PlotFormat::Png => {
            let mut buf = vec![0u8; (w * h * 3) as usize];
            {
                let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
                draw(&root, ctx, fig).map_err(|e| anyhow!("{e}"))?;
                root.present().map_err(|e| anyhow!("{e}"))?;
            }
            encode_png(&buf, w, h)
        }
        PlotFormat::Svg => {
            let mut s = String::new();
            {
                let root = SVGBackend::with_string(&mut s, (w, h)).into_drawing_area();
                draw(&root, ctx, fig).map_err(|e| anyhow!("{e}"))?;
                root.present().map_err(|e| anyhow!("{e}"))?;
            }
            Ok(s.into_bytes())
        }
    }
}

/// Encodes an RGB buffer as PNG with fixed settings (deterministic bytes).
pub(crate) fn encode_png(rgb: &[u8], w: u32, h: u32) -> Result<Vec<u8>> {
    let mut out = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut out, w, h);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        enc.set_compression(png::Compression::Default);
        enc.set_filter(png::FilterType::Paeth);
        enc.set_adaptive_filter(png::AdaptiveFilterType::NonAdaptive);
        let mut wr = enc.write_header()?;
        wr.write_image_data(rgb)?;
        wr.finish()?;
    }
    Ok(out)
}

type DrawResult<DB> = Result<(), DrawingAreaErrorKind<<DB as DrawingBackend>::ErrorType>>;

fn draw<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    ctx: &Ctx,
    fig: Figure,
) -> DrawResult<DB> {
    root.fill(&WHITE)?;
    match fig {
        Figure::Signal(i) if SIGNALS[i].title == "Brake" && !braked(ctx.rec) => {
            no_braking(root, ctx)
        }
        Figure::Signal(i) => {
            let sig = &SIGNALS[i];
            let title = format!("{} — {}", sig.title, ctx.name);
            let opts = PanelOpts {
                caption: Some(title),
                x_labels: true,
                shift_labels: true,
                y_area: 100,
                x_area: 70,
                margin_top: 4,
                y_labels: 10,
            };
            time_panel(root, ctx, sig, &opts)
        }
        Figure::Overview => overview(root, ctx),
        Figure::ShiftMap => shift_map(root, ctx),
        Figure::EngineMap => engine_map(root, ctx),
        Figure::Converter => converter(root, ctx),
        Figure::ShiftDetail => shift_detail(root, ctx),
    }
}

// ---------------------------------------------------------------------------------------------
// Data

/// What the figures need, extracted once.
struct Ctx<'a> {
    rec: &'a MemoryRecorder,
    config: &'a VehicleConfig,
    name: String,
    t_end: f64,
    /// Draw thick lines segment by segment (bitmaps; see [`draw_trace`]).
    segments: bool,
    /// Per sample of a cycle run: (time s, target km/h, band low km/h, band high km/h).
    reference_kmh: Vec<(f64, f64, f64, f64)>,
    /// `--shift-detail`.
    shift_detail: Option<usize>,
}

impl<'a> Ctx<'a> {
    fn new(rec: &'a MemoryRecorder, config: &'a VehicleConfig, format: PlotFormat) -> Self {
        let t_end = rec
            .samples
            .iter()
            .map(|s| s.time_s)
            .chain(rec.shifts.iter().map(|e| e.time_s))
            .filter(|t| t.is_finite())
            .fold(0.0_f64, f64::max);
        let t_end = if t_end > 0.0 { t_end } else { 1.0 };
        let name = if config.name.trim().is_empty() {
            "run".to_string()
        } else {
            config.name.clone()
        };
        Ctx {
            rec,
            config,
            name,
            t_end,
            segments: format == PlotFormat::Png,
            reference_kmh: Vec::new(),
            shift_detail: None,
        }
    }

    fn set_options(&mut self, opts: &FigureOptions) {
        self.shift_detail = opts.shift_detail;
        if let Some(r) = opts.reference {
            self.reference_kmh = self
                .rec
                .samples
                .iter()
                .filter(|s| s.time_s.is_finite())
                .map(|s| {
                    let (lo, hi) = r.band_mps(s.time_s);
                    (
                        s.time_s,
                        r.target_mps(s.time_s) * 3.6,
                        lo.max(0.0) * 3.6,
                        hi * 3.6,
                    )
                })
                .collect();
        }
    }

    fn gear_count(&self) -> usize {
        self.config.gearbox.ratios.len().max(1)
    }
}

/// A time signal.
struct Signal {
    title: &'static str,
    y_desc: &'static str,
    get: fn(&Sample) -> f64,
    color: RGBColor,
    /// Fixed y range, else from the data.
    fixed: Option<(f64, f64)>,
    /// Include zero in the range.
    zero: bool,
    gear: bool,
    /// Draw the cycle's target speed and EPA band (km/h) with it.
    target: bool,
}

const SIGNALS: [Signal; 9] = [
    Signal {
        title: "Throttle",
        y_desc: "throttle [%]",
        get: |s| s.throttle_pct,
        color: TAB10[0],
        fixed: Some((-3.0, 105.0)),
        zero: true,
        gear: false,
        target: false,
    },
    Signal {
        title: "Engine speed",
        y_desc: "engine speed [rpm]",
        get: |s| s.engine_speed_rpm,
        color: TAB10[3],
        fixed: None,
        zero: true,
        gear: false,
        target: false,
    },
    Signal {
        title: "Engine torque",
        y_desc: "engine torque [N m]",
        get: |s| s.engine_torque_nm,
        color: TAB10[1],
        fixed: None,
        zero: true,
        gear: false,
        target: false,
    },
    Signal {
        title: "Gear",
        y_desc: "gear",
        get: |s| s.gear as f64,
        color: TAB10[4],
        fixed: None,
        zero: false,
        gear: true,
        target: false,
    },
    Signal {
        title: "Vehicle speed",
        y_desc: "vehicle speed [km/h]",
        get: |s| s.vehicle_speed_kmh,
        color: TAB10[2],
        fixed: None,
        zero: true,
        gear: false,
        target: true,
    },
    Signal {
        title: "Traction torque",
        y_desc: "traction torque [N m]",
        get: |s| s.traction_torque_nm,
        color: TAB10[5],
        fixed: None,
        zero: true,
        gear: false,
        target: false,
    },
    Signal {
        title: "Acceleration",
        y_desc: "acceleration [m/s²]",
        get: |s| s.acceleration_mps2,
        color: RGBColor(0, 139, 160),
        fixed: None,
        zero: true,
        gear: false,
        target: false,
    },
    Signal {
        title: "Brake",
        y_desc: "brake torque [N m]",
        get: |s| s.brake_nm,
        color: TAB10[6],
        fixed: None,
        zero: true,
        gear: false,
        target: false,
    },
    Signal {
        title: "Fuel rate",
        y_desc: "fuel rate [g/s]",
        get: |s| s.fuel_rate_gps,
        color: TAB10[8],
        fixed: None,
        zero: true,
        gear: false,
        target: false,
    },
];

/// Matplotlib's "tab10" palette.
const TAB10: [RGBColor; 10] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
];

const GRID: RGBColor = RGBColor(225, 225, 225);
const SHIFT_LINE: RGBColor = RGBColor(120, 120, 120);
const TEXT: RGBColor = RGBColor(30, 30, 30);

/// Largest number of points of the shift map's trajectory.
const MAX_LINE_POINTS: usize = 4000;

/// Splits `(x, y)` points into runs of finite points (lines break at NaN or infinity).
fn finite_runs(points: impl Iterator<Item = (f64, f64)>) -> Vec<Vec<(f64, f64)>> {
    let mut runs = Vec::new();
    let mut cur: Vec<(f64, f64)> = Vec::new();
    for (x, y) in points {
        if x.is_finite() && y.is_finite() {
            cur.push((x, y));
        } else if !cur.is_empty() {
            runs.push(std::mem::take(&mut cur));
        }
    }
    if !cur.is_empty() {
        runs.push(cur);
    }
    runs
}

/// Decimates a line for a plot `columns` pixels wide spanning `x0..x1`: of every run of
/// consecutive points that fall into one pixel column it keeps the first, the lowest, the
/// highest and the last, in their original order. What the eye can resolve is unchanged (each
/// column still spans exactly its minimum to its maximum and joins its neighbours where the data
/// does), and a line has at most four points per column.
pub fn decimate_columns(
    points: &[(f64, f64)],
    x0: f64,
    x1: f64,
    columns: usize,
) -> Vec<(f64, f64)> {
    let span = x1 - x0;
    if columns == 0 || !(span.is_finite() && span > 0.0) || points.len() <= 4 {
        return points.to_vec();
    }
    let col = |x: f64| -> usize {
        let c = ((x - x0) / span * columns as f64).floor();
        if c.is_finite() {
            c.clamp(0.0, (columns - 1) as f64) as usize
        } else {
            0
        }
    };
    let mut out = Vec::with_capacity(points.len().min(4 * columns + 4));
    let mut i = 0;
    while i < points.len() {
        let c = col(points[i].0);
        let mut j = i + 1;
        while j < points.len() && col(points[j].0) == c {
            j += 1;
        }
        let run = &points[i..j];
        let (mut lo, mut hi) = (0, 0);
        for (k, p) in run.iter().enumerate() {
            if p.1 < run[lo].1 {
                lo = k;
            }
            if p.1 > run[hi].1 {
                hi = k;
            }
        }
        let mut keep = [0, lo.min(hi), lo.max(hi), run.len() - 1];
        keep.sort_unstable();
        let mut last = usize::MAX;
        for k in keep {
            if k != last {
                out.push(run[k]);
                last = k;
            }
        }
        i = j;
    }
    out
}

/// Draws a time line into `chart`, decimated per pixel column ([`decimate_columns`]).
///
/// Bitmaps get each segment as its own path: plotters turns a thick path into one outline
/// polygon with mitred joins, and for a line that reverses direction at nearly every pixel (any
/// signal with more samples than columns, decimated or not) that polygon folds over itself and
/// fills spikes far outside the data. A two-point path is a plain rectangle and stays within
/// half the stroke width of its points. SVG gets one polyline.
fn draw_trace<DB, X, Y>(
    chart: &mut ChartContext<'_, DB, Cartesian2d<X, Y>>,
    ctx: &Ctx,
    points: &[(f64, f64)],
    x_range: (f64, f64),
    style: ShapeStyle,
) -> DrawResult<DB>
where
    DB: DrawingBackend,
    X: Ranged<ValueType = f64>,
    Y: Ranged<ValueType = f64>,
{
    let columns = chart.plotting_area().dim_in_pixel().0 as usize;
    let d = decimate_columns(points, x_range.0, x_range.1, columns);
    if ctx.segments && style.stroke_width > 1 {
        chart.draw_series(
            d.windows(2)
                .map(|w| PathElement::new(vec![w[0], w[1]], style)),
        )?;
    } else {
        chart.draw_series(LineSeries::new(d, style))?;
    }
    Ok(())
}

/// Every `k`-th point so that at most `max` remain.
fn thin<T: Copy>(v: &[T], max: usize) -> Vec<T> {
    if v.len() <= max || max == 0 {
        return v.to_vec();
    }
    let step = v.len().div_ceil(max);
    v.iter().step_by(step).copied().collect()
}

/// A padded `[lo, hi]` range over the finite values, never empty or degenerate.
fn value_range(values: impl Iterator<Item = f64>, zero: bool, pad: f64) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() || !hi.is_finite() {
        return (0.0, 1.0);
    }
    if zero {
        lo = lo.min(0.0);
        hi = hi.max(0.0);
    }
    let span = hi - lo;
    if !(span.is_finite() && span > 1e-12 * (lo.abs() + hi.abs()).max(1e-300)) {
        let d = (lo.abs() * 0.1).max(1.0);
        return (lo - d, hi + d);
    }
    let (lo2, hi2) = (lo - pad * span, hi + pad * span);
    if lo2.is_finite() && hi2.is_finite() {
        (lo2, hi2)
    } else {
        (lo, hi)
    }
}

fn shift_label(e: &ShiftEvent) -> String {
    format!("{}→{}", e.from_gear, e.to_gear)
}

/// Draws a centred title at the top of `area` and returns the area below it.
fn titled<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    text: &str,
) -> Result<DrawingArea<DB, Shift>, DrawingAreaErrorKind<DB::ErrorType>> {
    let (w, _) = area.dim_in_pixel();
    let (top, rest) = area.split_vertically(TITLE_H);
    top.draw(&Text::new(
        text.to_string(),
        (w as i32 / 2, 14),
        font(30).pos(Pos::new(HPos::Center, VPos::Top)),
    ))?;
    Ok(rest)
}

/// Height of a figure title band, px.
const TITLE_H: u32 = 56;

/// Tick label: as few decimals as the value needs.
fn tick(v: &f64) -> String {
    let v = *v;
    if !v.is_finite() {
        return String::new();
    }
    if v == 0.0 || (v.abs() >= 1e-3 && v.abs() < 1e7) {
        let s = format!("{v:.4}");
        let s = s.trim_end_matches('0').trim_end_matches('.');
        if s == "-0" {
            "0".into()
        } else {
            s.to_string()
        }
    } else {
        format!("{v:.2e}")
    }
}

pub(crate) fn font(size: u32) -> TextStyle<'static> {
    TextStyle::from((FONT, size).into_font()).color(&TEXT)
}

// ---------------------------------------------------------------------------------------------
// Time plots

struct PanelOpts {
    caption: Option<String>,
    x_labels: bool,
    shift_labels: bool,
    y_area: u32,
    x_area: u32,
    margin_top: u32,
    y_labels: usize,
}

fn time_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    ctx: &Ctx,
    sig: &Signal,
    opts: &PanelOpts,
) -> DrawResult<DB> {
    if sig.gear {
        let n = ctx.gear_count();
        time_panel_in(area, ctx, sig, opts, 0.5..n as f64 + 0.5)
    } else {
        let (lo, hi) = match sig.fixed {
            Some(r) => r,
            None => {
                let reference = ctx
                    .reference_kmh
                    .iter()
                    .filter(|_| sig.target)
                    .flat_map(|r| [r.1, r.3]);
                value_range(
                    ctx.rec.samples.iter().map(sig.get).chain(reference),
                    sig.zero,
                    0.06,
                )
            }
        };
        time_panel_in(area, ctx, sig, opts, lo..hi)
    }
}

fn time_panel_in<DB, YC>(
    area: &DrawingArea<DB, Shift>,
    ctx: &Ctx,
    sig: &Signal,
    opts: &PanelOpts,
    yc: YC,
) -> DrawResult<DB>
where
    DB: DrawingBackend,
    YC: AsRangedCoord<Value = f64>,
    YC::CoordDescType: ValueFormatter<f64>,
{
    let area = match &opts.caption {
        Some(c) => titled(area, c)?,
        None => area.clone(),
    };
    let mut chart = ChartBuilder::on(&area)
        .margin_top(
            opts.margin_top
                + if opts.shift_labels {
                    4 + LABEL_ROW_H as u32 * LABEL_ROWS as u32
                } else {
                    0
                },
        )
        .margin_right(30)
        .margin_left(10)
        .margin_bottom(if opts.x_labels { 10 } else { 0 })
        .x_label_area_size(opts.x_area)
        .y_label_area_size(opts.y_area)
        .build_cartesian_2d(0.0..ctx.t_end, yc)?;
    let mut mesh = chart.configure_mesh();
    mesh.light_line_style(GRID)
        .bold_line_style(GRID)
        .y_desc(sig.y_desc)
        .label_style(font(17))
        .axis_desc_style(font(20))
        .y_max_light_lines(1)
        .x_max_light_lines(1)
        .y_labels(opts.y_labels)
        .x_labels(12)
        .x_label_formatter(&tick)
        .y_label_formatter(&tick);
    if sig.gear {
        // Range width n with at most n + 1 labels: plotters picks the integer step.
        mesh.y_labels(ctx.gear_count() + 1)
            .y_max_light_lines(0)
            .y_label_formatter(&|v: &f64| format!("{}", v.round() as i64));
    }
    if opts.x_labels {
        mesh.x_desc("time [s]");
    } else {
        mesh.x_label_formatter(&|_| String::new());
    }
    mesh.draw()?;

    let (y_lo, y_hi) = {
        let r = chart.y_range();
        (r.start, r.end)
    };
    // Zero line.
    if !sig.gear && y_lo < 0.0 && y_hi > 0.0 {
        chart.draw_series(LineSeries::new(
            [(0.0, 0.0), (ctx.t_end, 0.0)],
            RGBColor(160, 160, 160).stroke_width(1),
        ))?;
    }
    shift_lines(&mut chart, &area, ctx, y_lo, y_hi, opts.shift_labels)?;

    let pts = ctx.rec.samples.iter().map(|s| (s.time_s, (sig.get)(s)));
    let runs = if sig.gear {
        // Steps: hold each gear until the sample that shows the next one.
        let mut stepped = Vec::with_capacity(ctx.rec.samples.len() * 2);
        let mut prev: Option<(f64, f64)> = None;
        for (t, g) in pts {
            if let Some((_, pg)) = prev {
                if pg != g {
                    stepped.push((t, pg));
                }
            }
            stepped.push((t, g));
            prev = Some((t, g));
        }
        finite_runs(stepped.into_iter())
    } else {
        finite_runs(pts)
    };
    let reference = sig.target && !ctx.reference_kmh.is_empty();
    if reference {
        draw_band(&mut chart, ctx)?;
    }
    for run in runs {
        draw_trace(
            &mut chart,
            ctx,
            &run,
            (0.0, ctx.t_end),
            sig.color.stroke_width(2),
        )?;
    }
    if reference {
        let target: Vec<(f64, f64)> = ctx.reference_kmh.iter().map(|r| (r.0, r.1)).collect();
        for run in finite_runs(target.into_iter()) {
            draw_trace(
                &mut chart,
                ctx,
                &run,
                (0.0, ctx.t_end),
                TARGET.stroke_width(1),
            )?;
        }
        if opts.caption.is_some() {
            let items = [
                ("vehicle speed", Swatch::Line(sig.color, false)),
                ("cycle target", Swatch::Line(TARGET, false)),
                ("EPA band (±2 mph, ±1 s)", Swatch::Line(BAND, false)),
            ];
            let (px, _) = chart.plotting_area().get_base_pixel();
            let (pw, _) = chart.plotting_area().dim_in_pixel();
            let (ax, ay) = area.get_base_pixel();
            let (lx, ly) = (
                px - ax + pw as i32 - 250,
                chart.backend_coord(&(0.0, y_hi)).1 - ay + 8,
            );
            area.draw(&Rectangle::new(
                [(lx - 6, ly - 4), (lx + 240, ly + 26 * items.len() as i32)],
                WHITE.mix(0.85).filled(),
            ))?;
            for (k, (label, sw)) in items.iter().enumerate() {
                let y = ly + 26 * k as i32;
                if let Swatch::Line(c, _) = sw {
                    let w = if *c == BAND { 10 } else { 3 };
                    area.draw(&PathElement::new(
                        [(lx, y + 9), (lx + 36, y + 9)],
                        c.stroke_width(w),
                    ))?;
                }
                area.draw(&Text::new(label.to_string(), (lx + 46, y), font(17)))?;
            }
        }
    }
    Ok(())
}

/// Colour of the cycle's target speed.
const TARGET: RGBColor = RGBColor(20, 20, 20);
/// Colour of the EPA tolerance band.
const BAND: RGBColor = RGBColor(196, 228, 196);

/// The EPA band of a cycle run as one filled polygon: per pixel column the band's highest upper
/// and lowest lower edge ([`decimate_columns`]), upper edge forward, lower edge back.
fn draw_band<DB, X, Y>(
    chart: &mut ChartContext<'_, DB, Cartesian2d<X, Y>>,
    ctx: &Ctx,
) -> DrawResult<DB>
where
    DB: DrawingBackend,
    X: Ranged<ValueType = f64>,
    Y: Ranged<ValueType = f64>,
{
    let columns = chart.plotting_area().dim_in_pixel().0 as usize;
    let edge = |f: fn(&(f64, f64, f64, f64)) -> f64| -> Vec<Vec<(f64, f64)>> {
        finite_runs(ctx.reference_kmh.iter().map(|r| (r.0, f(r))))
    };
    let (hi, lo) = (edge(|r| r.3), edge(|r| r.2));
    if hi.len() != 1 || lo.len() != 1 {
        return Ok(());
    }
    let up = decimate_columns(&hi[0], 0.0, ctx.t_end, columns);
    let down = decimate_columns(&lo[0], 0.0, ctx.t_end, columns);
    let poly: Vec<(f64, f64)> = up.into_iter().chain(down.into_iter().rev()).collect();
    chart.draw_series(std::iter::once(Polygon::new(poly, BAND.filled())))?;
    Ok(())
}

/// Rows of shift labels above a time plot.
const LABEL_ROWS: usize = 2;
/// Height of a row of shift labels, px.
const LABEL_ROW_H: i32 = 20;

/// Vertical dashed lines at the shift instants, optionally labelled ("1→2") above the plot.
/// A quick sequence shares one label ("4→3→2"); labels that fit in neither of two staggered rows
/// are left out.
fn shift_lines<DB, X, Y>(
    chart: &mut ChartContext<'_, DB, Cartesian2d<X, Y>>,
    area: &DrawingArea<DB, Shift>,
    ctx: &Ctx,
    y_lo: f64,
    y_hi: f64,
    labels: bool,
) -> DrawResult<DB>
where
    DB: DrawingBackend,
    X: Ranged<ValueType = f64>,
    Y: Ranged<ValueType = f64>,
{
    let style = SHIFT_LINE.stroke_width(1);
    let shifts: Vec<&ShiftEvent> = ctx
        .rec
        .shifts
        .iter()
        .filter(|e| e.time_s.is_finite())
        .collect();
    for e in &shifts {
        chart.draw_series(DashedLineSeries::new(
            [(e.time_s, y_lo), (e.time_s, y_hi)],
            6,
            5,
            style,
        ))?;
    }
    if !labels || shifts.is_empty() {
        return Ok(());
    }
    let label_font = font(16).pos(Pos::new(HPos::Center, VPos::Bottom));
    let (bx, by) = area.get_base_pixel();
    let (aw, _) = area.dim_in_pixel();
    let top = chart.backend_coord(&(0.0, y_hi)).1 - by;
    let width = |text: &str| -> i32 {
        area.estimate_text_size(text, &label_font)
            .map(|(w, _)| w as i32)
            .unwrap_or(10 * text.chars().count() as i32)
    };
    let text_of = |group: &[&ShiftEvent]| -> String {
        let mut t = format!("{}", group[0].from_gear);
        for (i, e) in group.iter().enumerate() {
            if i > 0 && group[i - 1].to_gear != e.from_gear {
                t.push_str(&format!(" {}", e.from_gear));
            }
            t.push_str(&format!("→{}", e.to_gear));
        }
        t
    };
    // Grouping left to right: a shift that continues the group before it (its from-gear is the
    // group's last to-gear) joins it when their own labels would touch, up to three shifts
    // ("4→3→2→1"); labels that still collide are thinned below.
    let mut groups: Vec<(Vec<&ShiftEvent>, i32, i32)> = Vec::new(); // (shifts, px_first, px_last)
    for e in shifts {
        let px = chart.backend_coord(&(e.time_s, y_hi)).0 - bx;
        let own = width(&text_of(&[e]));
        if let Some((g, _, p1)) = groups.last_mut() {
            let chained = g.last().is_some_and(|l| l.to_gear == e.from_gear);
            if chained && g.len() < 3 && px - *p1 < own + 8 {
                g.push(e);
                *p1 = px;
                continue;
            }
        }
        groups.push((vec![e], px, px));
    }
    // Two staggered rows; a label that fits in neither is dropped (its dashed line stays), so
    // a dense run shows as many labels as fit and none overlap.
    let mut row_right = [i32::MIN; LABEL_ROWS];
    for (g, p0, p1) in &groups {
        let text = text_of(g);
        let w = width(&text);
        let cx = ((p0 + p1) / 2).clamp(w / 2 + 2, (aw as i32 - w / 2 - 2).max(w / 2 + 2));
        if let Some(row) = (0..LABEL_ROWS).find(|&r| cx - w / 2 >= row_right[r] + 16) {
            row_right[row] = cx + w / 2;
            let y = top - 4 - LABEL_ROW_H * row as i32;
            area.draw(&Text::new(text, (cx, y), label_font.clone()))?;
        }
    }
    Ok(())
}

/// Whether the run braked at all (some sample with a brake torque).
fn braked(rec: &MemoryRecorder) -> bool {
    rec.samples.iter().any(|s| s.brake_nm != 0.0)
}

/// The brake figure of a run that never braked: its title and a sentence saying so (a flat line
/// at zero on a made-up -1..1 axis said nothing).
fn no_braking<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, ctx: &Ctx) -> DrawResult<DB> {
    let body = titled(root, &format!("Brake — {}", ctx.name))?;
    let (w, h) = body.dim_in_pixel();
    let t0 = ctx.rec.samples.first().map_or(0.0, |s| s.time_s);
    body.draw(&Text::new(
        format!(
            "No braking in this run: the brake torque is 0 N m from {} to {} s",
            tick(&t0),
            tick(&ctx.t_end)
        ),
        (w as i32 / 2, h as i32 / 2),
        font(24).pos(Pos::new(HPos::Center, VPos::Center)),
    ))
}

/// Whether the overview shows `sig`: always, except the brake of a run that never braked and the
/// fuel rate of a car without a fuel model (flat zero panels).
fn in_overview(ctx: &Ctx, sig: &Signal) -> bool {
    match sig.title {
        "Brake" => braked(ctx.rec),
        "Fuel rate" => ctx.config.engine.fuel.is_some(),
        _ => true,
    }
}

fn overview<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, ctx: &Ctx) -> DrawResult<DB> {
    let title_h = TITLE_H;
    let body = titled(root, &format!("Run overview — {}", ctx.name))?;
    let shown: Vec<&Signal> = SIGNALS.iter().filter(|s| in_overview(ctx, s)).collect();
    let n = shown.len() as u32;
    let x_area = 70;
    let panel_h = (OVERVIEW_SIZE.1 - title_h - x_area) / n;
    let breaks: Vec<u32> = (1..n).map(|i| i * panel_h).collect();
    let panels = body.split_by_breakpoints::<u32, u32, _, _>([] as [u32; 0], breaks);
    for (i, (panel, sig)) in panels.iter().zip(shown.iter()).enumerate() {
        let last = i + 1 == shown.len();
        let opts = PanelOpts {
            caption: None,
            x_labels: last,
            shift_labels: i == 0 || sig.gear,
            y_area: 100,
            x_area: if last { x_area } else { 6 },
            margin_top: 8,
            y_labels: 6,
        };
        time_panel(panel, ctx, sig, &opts)?;
    }
    Ok(())
}

// ---------------------------------------------------------------------------------------------
// Shift detail

/// A panel of the shift detail: its axis label and two lines (label, value, colour).
type DetailPanel = (
    &'static str,
    [(&'static str, fn(&Sample) -> f64, RGBColor); 2],
);

/// The shift the detail figure shows and its number (1-based): the one `--shift-detail` chose,
/// else the longest (the most to see), the first of equals.
fn detail_shift(ctx: &Ctx) -> Option<(usize, ShiftEvent)> {
    let ok = |e: &ShiftEvent| e.time_s.is_finite() && e.duration_s.is_finite();
    if let Some(n) = ctx.shift_detail {
        return n
            .checked_sub(1)
            .and_then(|i| ctx.rec.shifts.get(i))
            .filter(|e| ok(e))
            .map(|e| (n, *e));
    }
    ctx.rec
        .shifts
        .iter()
        .enumerate()
        .filter(|(_, e)| ok(e))
        .fold(
            None,
            |best: Option<(usize, ShiftEvent)>, (i, e)| match best {
                Some(b) if b.1.duration_s >= e.duration_s => Some(b),
                _ => Some((i + 1, *e)),
            },
        )
}

/// One shift up close: engine and turbine speed, the two clutches' torques and the vehicle's
/// acceleration, from 0.3 s before the command to 0.7 s after the end.
fn shift_detail<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, ctx: &Ctx) -> DrawResult<DB> {
    let Some((number, e)) = detail_shift(ctx) else {
        let body = titled(root, &format!("Shift detail — {}", ctx.name))?;
        body.draw(&Text::new(
            "The run made no gear change.".to_string(),
            (60, 60),
            font(22),
        ))?;
        return Ok(());
    };
    let title = format!(
        "Shift {number} of {}, {}→{} at {} s — {}: {:.2} s, {:.1} kJ, peak jerk {:.0} m/s³",
        ctx.rec.shifts.len(),
        e.from_gear,
        e.to_gear,
        tick(&e.time_s),
        ctx.name,
        e.duration_s,
        e.clutch_energy_j / 1e3,
        e.peak_jerk_mps3,
    );
    let body = titled(root, &title)?;
    let (t0, t1) = (e.time_s - 0.3, e.time_s + e.duration_s + 0.7);
    let window: Vec<&Sample> = ctx
        .rec
        .samples
        .iter()
        .filter(|s| s.time_s >= t0 && s.time_s <= t1)
        .collect();
    let panels: [DetailPanel; 3] = [
        (
            "speed [rpm]",
            [
                ("engine", |s| s.engine_speed_rpm, TAB10[3]),
                ("turbine", |s| s.turbine_speed_rpm, TAB10[0]),
            ],
        ),
        (
            "clutch torque [N m]",
            [
                ("off-going (gear)", |s| s.gear_clutch_nm, TAB10[1]),
                ("on-coming", |s| s.oncoming_clutch_nm, TAB10[2]),
            ],
        ),
        (
            "acceleration [m/s²]",
            [
                ("vehicle", |s| s.acceleration_mps2, RGBColor(0, 139, 160)),
                ("vehicle", |s| s.acceleration_mps2, RGBColor(0, 139, 160)),
            ],
        ),
    ];
    let x_area = 70;
    let (plot, side) = body.split_horizontally(DETAIL_SIZE.0 - 240);
    let panel_h = (DETAIL_SIZE.1 - TITLE_H - x_area) / 3;
    let areas = plot.split_by_breakpoints::<u32, u32, _, _>([] as [u32; 0], [panel_h, 2 * panel_h]);
    for (i, (area, (desc, lines))) in areas.iter().zip(panels.iter()).enumerate() {
        let last = i == 2;
        let (lo, hi) = value_range(
            window
                .iter()
                .flat_map(|s| lines.iter().map(move |l| (l.1)(s))),
            true,
            0.08,
        );
        let mut chart = ChartBuilder::on(area)
            .margin_top(10)
            .margin_right(20)
            .margin_left(10)
            .x_label_area_size(if last { x_area } else { 6 })
            .y_label_area_size(100)
            .build_cartesian_2d(t0..t1, lo..hi)?;
        let mut mesh = chart.configure_mesh();
        mesh.light_line_style(GRID)
            .bold_line_style(GRID)
            .y_desc(*desc)
            .label_style(font(17))
            .axis_desc_style(font(20))
            .y_max_light_lines(1)
            .x_max_light_lines(1)
            .y_labels(6)
            .x_labels(10)
            .x_label_formatter(&tick)
            .y_label_formatter(&tick);
        if last {
            mesh.x_desc("time [s]");
        } else {
            mesh.x_label_formatter(&|_| String::new());
        }
        mesh.draw()?;
        // The command and the end of the shift.
        for t in [e.time_s, e.time_s + e.duration_s] {
            chart.draw_series(LineSeries::new(
                [(t, lo), (t, hi)],
                SHIFT_LINE.stroke_width(1),
            ))?;
        }
        if lo < 0.0 && hi > 0.0 {
            chart.draw_series(LineSeries::new(
                [(t0, 0.0), (t1, 0.0)],
                RGBColor(160, 160, 160).stroke_width(1),
            ))?;
        }
        for (_, get, color) in lines.iter().take(if last { 1 } else { 2 }) {
            for run in finite_runs(window.iter().map(|s| (s.time_s, get(s)))) {
                draw_trace(&mut chart, ctx, &run, (t0, t1), color.stroke_width(2))?;
            }
        }
    }
    let items: Vec<(String, Swatch)> = panels
        .iter()
        .take(2)
        .flat_map(|(_, lines)| lines.iter())
        .map(|(label, _, c)| (label.to_string(), Swatch::Line(*c, false)))
        .chain([("command, end".to_string(), Swatch::Line(SHIFT_LINE, false))])
        .collect();
    legend(&side, "lines", &items, 20)
}

// ---------------------------------------------------------------------------------------------
// Legend

#[derive(Clone)]
enum Swatch {
    Line(RGBColor, bool),
    Marker(RGBColor, bool),
    Square(RGBColor),
}

/// A legend drawn into its own area (never over the data).
fn legend<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    title: &str,
    items: &[(String, Swatch)],
    top: i32,
) -> DrawResult<DB> {
    let x0 = 10;
    let mut y = top;
    area.draw(&Text::new(title.to_string(), (x0, y), font(18)))?;
    y += 30;
    for (label, sw) in items {
        let cy = y + 9;
        match sw {
            Swatch::Line(c, dashed) => {
                if *dashed {
                    for k in 0..3 {
                        area.draw(&PathElement::new(
                            [(x0 + k * 14, cy), (x0 + k * 14 + 8, cy)],
                            c.stroke_width(3),
                        ))?;
                    }
                } else {
                    area.draw(&PathElement::new(
                        [(x0, cy), (x0 + 36, cy)],
                        c.stroke_width(3),
                    ))?;
                }
            }
            Swatch::Marker(c, up) => {
                area.draw(&marker((x0 + 18, cy), *c, *up))?;
            }
            Swatch::Square(c) => {
                area.draw(&Rectangle::new(
                    [(x0 + 10, cy - 8), (x0 + 26, cy + 8)],
                    c.filled(),
                ))?;
            }
        }
        area.draw(&Text::new(label.clone(), (x0 + 46, y), font(17)))?;
        y += 26;
    }
    Ok(())
}

/// A shift-point marker: a filled triangle, apex up for an upshift, down for a downshift.
fn marker(c: (i32, i32), color: RGBColor, up: bool) -> Polygon<(i32, i32)> {
    let (x, y) = c;
    let pts = if up {
        vec![(x, y - 8), (x - 7, y + 5), (x + 7, y + 5)]
    } else {
        vec![(x, y + 8), (x - 7, y - 5), (x + 7, y - 5)]
    };
    Polygon::new(pts, color.filled())
}

// ---------------------------------------------------------------------------------------------
// Shift map

/// `(gear g, upshift line g → g+1, downshift line g+1 → g)`.
type ShiftPair = (usize, Vec<(f64, f64)>, Vec<(f64, f64)>);

/// Upshift (`g → g+1`) and downshift (`g+1 → g`) lines in (km/h, throttle %), per gear pair.
fn shift_lines_kmh(ctx: &Ctx) -> Vec<ShiftPair> {
    let sp = &ctx.config.shift;
    let n = ctx.gear_count();
    let col = |rows: &Vec<Vec<f64>>, thr: &Vec<f64>, c: usize, keep: &dyn Fn(f64) -> bool| {
        rows.iter()
            .zip(thr.iter())
            .filter_map(|(r, &t)| r.get(c).map(|&v| (v, t)))
            .filter(|&(v, t)| v.is_finite() && t.is_finite() && keep(v))
            .map(|(v, t)| (v * 3.6, t))
            .collect::<Vec<_>>()
    };
    (1..n)
        .map(|g| {
            let up = col(
                &sp.upshift_speed_mps,
                &sp.upshift_throttle_pct,
                g - 1,
                &|v| !ShiftParams::is_never(v),
            );
            let down = col(
                &sp.downshift_speed_mps,
                &sp.downshift_throttle_pct,
                g,
                &|v| v > 0.0,
            );
            (g, up, down)
        })
        .collect()
}

fn shift_map<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, ctx: &Ctx) -> DrawResult<DB> {
    // A designed map is drawn alone (no samples): its title says so.
    let title = if ctx.rec.samples.is_empty() {
        format!("Shift map — {}", ctx.name)
    } else {
        format!("Shift map and operating trajectory — {}", ctx.name)
    };
    let body = titled(root, &title)?;
    let (plot, side) = body.split_horizontally(SINGLE_SIZE.0 - 200);
    let lines = shift_lines_kmh(ctx);
    let speeds = lines
        .iter()
        .flat_map(|(_, u, d)| u.iter().chain(d.iter()).map(|p| p.0))
        .chain(ctx.rec.samples.iter().map(|s| s.vehicle_speed_kmh))
        .chain(ctx.rec.shifts.iter().map(|e| e.vehicle_speed_mps * 3.6));
    let (_, x_hi) = value_range(speeds, true, 0.04);
    let mut chart = ChartBuilder::on(&plot)
        .margin(10)
        .margin_right(20)
        .x_label_area_size(70)
        .y_label_area_size(90)
        .build_cartesian_2d(0.0..x_hi, -4.0..105.0)?;
    chart
        .configure_mesh()
        .light_line_style(GRID)
        .bold_line_style(GRID)
        .x_max_light_lines(1)
        .y_max_light_lines(1)
        .x_desc("vehicle speed [km/h]")
        .y_desc("throttle [%]")
        .label_style(font(17))
        .axis_desc_style(font(20))
        .x_label_formatter(&tick)
        .y_label_formatter(&tick)
        .draw()?;

    let mut items: Vec<(String, Swatch)> = Vec::new();
    for (g, up, _) in &lines {
        let c = TAB10[(g - 1) % 10];
        if up.len() >= 2 {
            chart.draw_series(LineSeries::new(up.clone(), c.stroke_width(3)))?;
        } else if let Some(&p) = up.first() {
            chart.draw_series(std::iter::once(Circle::new(p, 4, c.filled())))?;
        }
        if !up.is_empty() {
            items.push((format!("{}→{} upshift", g, g + 1), Swatch::Line(c, false)));
        }
    }
    for (g, _, down) in &lines {
        let c = TAB10[(g - 1) % 10];
        if down.len() >= 2 {
            chart.draw_series(DashedLineSeries::new(
                down.clone(),
                10,
                7,
                c.stroke_width(3),
            ))?;
        } else if let Some(&p) = down.first() {
            chart.draw_series(std::iter::once(Circle::new(p, 4, c.filled())))?;
        }
        if !down.is_empty() {
            items.push((format!("{}→{} downshift", g + 1, g), Swatch::Line(c, true)));
        }
    }

    // Trajectory (speed, throttle).
    let traj = finite_runs(
        ctx.rec
            .samples
            .iter()
            .map(|s| (s.vehicle_speed_kmh, s.throttle_pct)),
    );
    let traj_color = RGBColor(40, 40, 40);
    let has_traj = !traj.is_empty();
    for run in traj {
        chart.draw_series(LineSeries::new(
            thin(&run, MAX_LINE_POINTS),
            traj_color.stroke_width(1),
        ))?;
    }
    if has_traj {
        items.push(("trajectory".into(), Swatch::Line(traj_color, false)));
    }
    let (mut n_up, mut n_down) = (0, 0);
    for e in ctx.rec.shifts.iter() {
        let p = (e.vehicle_speed_mps * 3.6, e.throttle_pct);
        if !(p.0.is_finite() && p.1.is_finite()) {
            continue;
        }
        let up = e.to_gear > e.from_gear;
        if up {
            n_up += 1;
        } else {
            n_down += 1;
        }
        let c = if up {
            RGBColor(0, 0, 0)
        } else {
            RGBColor(200, 0, 0)
        };
        chart.draw_series(std::iter::once(EmptyElement::at(p) + marker((0, 0), c, up)))?;
        let text = shift_label(e);
        let style = font(15).pos(Pos::new(HPos::Left, VPos::Bottom));
        let (tw, th) = plot
            .estimate_text_size(&text, &style)
            .map(|(w, h)| (w as i32, h as i32))
            .unwrap_or((30, 15));
        chart.draw_series(std::iter::once(
            EmptyElement::at(p)
                + Rectangle::new(
                    [(5, -8 - th - 2), (9 + tw + 2, -6)],
                    WHITE.mix(0.8).filled(),
                )
                + Text::new(text, (7, -7), style),
        ))?;
    }
    if n_up > 0 {
        items.push((
            "upshift point".into(),
            Swatch::Marker(RGBColor(0, 0, 0), true),
        ));
    }
    if n_down > 0 {
        items.push((
            "downshift point".into(),
            Swatch::Marker(RGBColor(200, 0, 0), false),
        ));
    }
    legend(&side, "legend", &items, 20)
}

// ---------------------------------------------------------------------------------------------
// Engine map

/// A blue-to-red ramp, `u` in 0..1.
fn ramp(u: f64) -> RGBColor {
    let u = if u.is_finite() {
        u.clamp(0.0, 1.0)
    } else {
        0.0
    };
    // Through a few anchor colours (blue, teal, green-yellow, orange, red).
    const A: [(f64, f64, f64); 5] = [
        (49.0, 54.0, 149.0),
        (44.0, 160.0, 190.0),
        (120.0, 190.0, 60.0),
        (245.0, 150.0, 40.0),
        (200.0, 20.0, 30.0),
    ];
    let x = u * (A.len() - 1) as f64;
    let i = (x.floor() as usize).min(A.len() - 2);
    let f = x - i as f64;
    let mix = |a: f64, b: f64| (a + f * (b - a)).round() as u8;
    RGBColor(
        mix(A[i].0, A[i + 1].0),
        mix(A[i].1, A[i + 1].1),
        mix(A[i].2, A[i + 1].2),
    )
}

/// Values on a grid: `(xs, ys, z[i][j])` at `(xs[i], ys[j])`.
type Grid = (Vec<f64>, Vec<f64>, Vec<Vec<f64>>);

/// BSFC levels drawn when they lie in the map, g/kWh.
const BSFC_LEVELS: &[f64] = &[
    230.0, 240.0, 250.0, 260.0, 270.0, 280.0, 300.0, 325.0, 350.0, 400.0, 450.0, 500.0, 600.0,
    800.0,
];
/// Most BSFC contour levels in one figure.
const MAX_BSFC_LEVELS: usize = 9;

/// Brake-specific fuel consumption on a grid over the fuel map's speed range and positive
/// torques up to full load: `(speeds, torques, bsfc[i][j])` with
///
/// ```text
/// BSFC(n, T) = m_f'(n, T) 3.6e6 / (T w),  w = 2 pi n / 60      g/kWh
/// ```
///
/// NaN above the full-load (100 % throttle) torque and outside the fuel map.
fn bsfc_grid(config: &VehicleConfig) -> Option<Grid> {
    let fuel = config.engine.fuel.as_ref()?;
    let m = &fuel.rate_map_gps;
    let torque = &config.engine.torque_map_nm;
    let (n_lo, n_hi) = (*m.rows().first()?, *m.rows().last()?);
    let t_hi = *m.cols().last()?;
    let full_throttle = *torque.rows().last()?;
    let wot = |n: f64| torque.eval(full_throttle, n);
    let peak = (0..=100)
        .map(|k| wot(n_lo + (n_hi - n_lo) * k as f64 / 100.0))
        .fold(0.0_f64, f64::max)
        .min(t_hi);
    if !(peak > 0.0 && n_hi > n_lo) {
        return None;
    }
    let (nx, ny) = (120, 80);
    let speeds: Vec<f64> = (0..=nx)
        .map(|i| n_lo + (n_hi - n_lo) * i as f64 / nx as f64)
        .collect();
    let torques: Vec<f64> = (0..=ny)
        .map(|j| peak * (0.03 + 0.97 * j as f64 / ny as f64))
        .collect();
    let z = speeds
        .iter()
        .map(|&n| {
            let limit = wot(n);
            torques
                .iter()
                .map(|&t| {
                    if t > limit * 1.0001 {
                        return f64::NAN;
                    }
                    let w = n * std::f64::consts::PI / 30.0;
                    let b = m.eval(n, t) * 3.6e6 / (t * w);
                    if b.is_finite() && b > 0.0 {
                        b
                    } else {
                        f64::NAN
                    }
                })
                .collect()
        })
        .collect();
    Some((speeds, torques, z))
}

/// Marching squares: the segments of the `level` contour of `z` over the grid `xs` x `ys`
/// (cells with a NaN corner are skipped; saddles are split by the cell mean).
fn contour_segments(xs: &[f64], ys: &[f64], z: &[Vec<f64>], level: f64) -> Vec<[(f64, f64); 2]> {
    let mut out = Vec::new();
    for i in 0..xs.len().saturating_sub(1) {
        for j in 0..ys.len().saturating_sub(1) {
            // Corners counter-clockwise from (i, j).
            let c = [
                (xs[i], ys[j], z[i][j]),
                (xs[i + 1], ys[j], z[i + 1][j]),
                (xs[i + 1], ys[j + 1], z[i + 1][j + 1]),
                (xs[i], ys[j + 1], z[i][j + 1]),
            ];
            if c.iter().any(|p| !p.2.is_finite()) {
                continue;
            }
            let cross = |a: (f64, f64, f64), b: (f64, f64, f64)| -> Option<(f64, f64)> {
                if (a.2 < level) == (b.2 < level) {
                    return None;
                }
                let u = (level - a.2) / (b.2 - a.2);
                Some((a.0 + u * (b.0 - a.0), a.1 + u * (b.1 - a.1)))
            };
            let e: Vec<(f64, f64)> = (0..4).filter_map(|k| cross(c[k], c[(k + 1) % 4])).collect();
            match e.len() {
                2 => out.push([e[0], e[1]]),
                4 => {
                    let mean = c.iter().map(|p| p.2).sum::<f64>() / 4.0;
                    // Edges 0..3 cross in order; pair them by which side the centre is on.
                    if (mean < level) == (c[0].2 < level) {
                        out.push([e[0], e[3]]);
                        out.push([e[1], e[2]]);
                    } else {
                        out.push([e[0], e[1]]);
                        out.push([e[2], e[3]]);
                    }
                }
                _ => {}
            }
        }
    }
    out
}

/// The engine map: full-load torque, BSFC contours from the car's fuel map (labelled in g/kWh)
/// and the run's operating points as a density (time spent per cell, log-scaled shade).
fn engine_map<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, ctx: &Ctx) -> DrawResult<DB> {
    let bsfc = bsfc_grid(ctx.config);
    let title = if bsfc.is_some() {
        format!(
            "Engine map: BSFC [g/kWh] and operating points — {}",
            ctx.name
        )
    } else {
        format!("Engine torque map and operating points — {}", ctx.name)
    };
    let body = titled(root, &title)?;
    let (plot, side) = body.split_horizontally(SINGLE_SIZE.0 - 220);
    let map = &ctx.config.engine.torque_map_nm;
    let rows = map.rows();
    let cols = map.cols();
    let op: Vec<(f64, f64)> = ctx
        .rec
        .samples
        .iter()
        .map(|s| (s.engine_speed_rpm, s.engine_torque_nm))
        .filter(|p| p.0.is_finite() && p.1.is_finite())
        .collect();
    let (x_lo, x_hi) = value_range(
        cols.iter().copied().chain(op.iter().map(|p| p.0)),
        false,
        0.03,
    );
    let x_lo = x_lo.max(0.0);
    let map_vals = (0..rows.len()).flat_map(|i| (0..cols.len()).map(move |j| map.at(i, j)));
    let (y_lo, y_hi) = value_range(map_vals.chain(op.iter().map(|p| p.1)), true, 0.05);
    let mut chart = ChartBuilder::on(&plot)
        .margin(10)
        .margin_right(20)
        .x_label_area_size(70)
        .y_label_area_size(100)
        .build_cartesian_2d(x_lo..x_hi, y_lo..y_hi)?;
    chart
        .configure_mesh()
        .light_line_style(GRID)
        .bold_line_style(GRID)
        .x_max_light_lines(1)
        .y_max_light_lines(1)
        .x_desc("engine speed [rpm]")
        .y_desc("engine torque [N m]")
        .label_style(font(17))
        .axis_desc_style(font(20))
        .x_label_formatter(&tick)
        .y_label_formatter(&tick)
        .draw()?;

    // Operating points: time per cell of a 90 x 60 grid, shaded by log(1 + count).
    let mut items = Vec::new();
    let (nx, ny) = (90usize, 60usize);
    let mut counts = vec![0u32; nx * ny];
    for &(n, t) in &op {
        let i = ((n - x_lo) / (x_hi - x_lo) * nx as f64).floor();
        let j = ((t - y_lo) / (y_hi - y_lo) * ny as f64).floor();
        if (0.0..nx as f64).contains(&i) && (0.0..ny as f64).contains(&j) {
            counts[i as usize * ny + j as usize] += 1;
        }
    }
    let top = counts.iter().copied().max().unwrap_or(0);
    if top > 0 {
        let scale = (1.0 + top as f64).ln();
        let (dx, dy) = ((x_hi - x_lo) / nx as f64, (y_hi - y_lo) / ny as f64);
        chart.draw_series(
            counts
                .iter()
                .enumerate()
                .filter(|(_, &c)| c > 0)
                .map(|(k, &c)| {
                    let (i, j) = ((k / ny) as f64, (k % ny) as f64);
                    let u = (1.0 + c as f64).ln() / scale;
                    let shade = density_color(u);
                    Rectangle::new(
                        [
                            (x_lo + i * dx, y_lo + j * dy),
                            (x_lo + (i + 1.0) * dx, y_lo + (j + 1.0) * dy),
                        ],
                        shade.filled(),
                    )
                }),
        )?;
        items.push((
            "run: brief stay".to_string(),
            Swatch::Square(density_color(0.15)),
        ));
        items.push((
            "run: long stay".to_string(),
            Swatch::Square(density_color(1.0)),
        ));
    }
    if y_lo < 0.0 && y_hi > 0.0 {
        chart.draw_series(LineSeries::new(
            [(x_lo, 0.0), (x_hi, 0.0)],
            RGBColor(160, 160, 160).stroke_width(1),
        ))?;
    }

    // BSFC contours with their labels.
    if let Some((xs, ys, z)) = &bsfc {
        let best = z
            .iter()
            .flatten()
            .copied()
            .filter(|v| v.is_finite())
            .fold(f64::INFINITY, f64::min);
        let levels: Vec<f64> = BSFC_LEVELS
            .iter()
            .copied()
            .filter(|&l| l > best)
            .take(MAX_BSFC_LEVELS)
            .collect();
        let color = RGBColor(70, 70, 70);
        let label_font = font(14).pos(Pos::new(HPos::Center, VPos::Center));
        for &level in &levels {
            let segs = contour_segments(xs, ys, z, level);
            if segs.is_empty() {
                continue;
            }
            chart.draw_series(
                segs.iter()
                    .map(|s| PathElement::new(vec![s[0], s[1]], color.stroke_width(1))),
            )?;
            // The label: on the segment nearest the middle of this contour's speed range, in its
            // lower half of torques (clear of the full-load line).
            let mid = |s: &[(f64, f64); 2]| ((s[0].0 + s[1].0) / 2.0, (s[0].1 + s[1].1) / 2.0);
            let (t_min, t_max) = segs
                .iter()
                .map(|s| mid(s).1)
                .fold((f64::INFINITY, f64::NEG_INFINITY), |a, t| {
                    (a.0.min(t), a.1.max(t))
                });
            let target_t = t_min + 0.35 * (t_max - t_min);
            let n_mid = segs.iter().map(|s| mid(s).0).sum::<f64>() / segs.len() as f64;
            let p = segs
                .iter()
                .map(mid)
                .min_by(|a, b| {
                    let d = |p: &(f64, f64)| {
                        ((p.0 - n_mid) / (x_hi - x_lo)).abs()
                            + ((p.1 - target_t) / (y_hi - y_lo)).abs()
                    };
                    d(a).total_cmp(&d(b))
                })
                .unwrap_or((n_mid, target_t));
            let text = fmt_num(level);
            let (tw, th) = plot
                .estimate_text_size(&text, &label_font)
                .map(|(w, h)| (w as i32, h as i32))
                .unwrap_or((24, 14));
            chart.draw_series(std::iter::once(
                EmptyElement::at(p)
                    + Rectangle::new(
                        [(-tw / 2 - 3, -th / 2 - 2), (tw / 2 + 3, th / 2 + 2)],
                        WHITE.mix(0.85).filled(),
                    )
                    + Text::new(text, (0, 0), label_font.clone()),
            ))?;
        }
        if !levels.is_empty() {
            items.push(("BSFC [g/kWh]".to_string(), Swatch::Line(color, false)));
        }
    }

    // Torque lines per throttle (thin where the BSFC contours are drawn).
    let width = if bsfc.is_some() { 1 } else { 2 };
    let nr = rows.len();
    let mut lines = Vec::new();
    for (i, &thr) in rows.iter().enumerate() {
        let full = i + 1 == nr;
        let c = ramp(if nr > 1 {
            i as f64 / (nr - 1) as f64
        } else {
            1.0
        });
        let pts = (0..cols.len()).map(|j| (cols[j], map.at(i, j)));
        for run in finite_runs(pts) {
            let w = if full { 3 } else { width };
            chart.draw_series(LineSeries::new(run.clone(), c.stroke_width(w)))?;
            if bsfc.is_none() {
                chart.draw_series(run.into_iter().map(|p| Circle::new(p, 3, c.filled())))?;
            }
        }
        lines.push((
            format!("{} % throttle", fmt_num(thr)),
            Swatch::Line(c, false),
        ));
    }
    // Highest throttle first, as the lines lie in the plot.
    lines.reverse();
    items.extend(lines);
    legend(&side, "engine map", &items, 20)
}

/// Shade of the operating-point density, `u` in 0..1 (light to dark purple).
fn density_color(u: f64) -> RGBColor {
    let u = if u.is_finite() {
        u.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let mix = |a: f64, b: f64| (a + u * (b - a)).round() as u8;
    RGBColor(mix(222.0, 63.0), mix(214.0, 0.0), mix(240.0, 125.0))
}

/// A short number: integers without decimals, else up to 3 significant decimals.
fn fmt_num(v: f64) -> String {
    if v.is_finite() && (v - v.round()).abs() < 1e-9 && v.abs() < 1e15 {
        format!("{}", v.round() as i64)
    } else {
        let s = format!("{v:.3}");
        let s = s.trim_end_matches('0').trim_end_matches('.');
        s.to_string()
    }
}

// ---------------------------------------------------------------------------------------------
// Converter

fn converter<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, ctx: &Ctx) -> DrawResult<DB> {
    let body = titled(
        root,
        &format!("Torque converter characteristics — {}", ctx.name),
    )?;
    let (left, right) = body.split_horizontally(SINGLE_SIZE.0 / 2);
    let conv = &ctx.config.converter;
    let k = &conv.capacity_factor_rpm_per_sqrt_nm;
    let tr = &conv.torque_ratio;
    converter_panel(
        &left,
        "Capacity factor K (Fig. 5)",
        "K [rpm/√(N m)]",
        k.x(),
        k.y(),
        TAB10[0],
        false,
    )?;
    converter_panel(
        &right,
        "Torque ratio (Fig. 6)",
        "torque ratio T_t / T_b [-]",
        tr.x(),
        tr.y(),
        TAB10[3],
        true,
    )
}

fn converter_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    caption: &str,
    y_desc: &str,
    x: &[f64],
    y: &[f64],
    color: RGBColor,
    one_line: bool,
) -> DrawResult<DB> {
    let pts: Vec<(f64, f64)> = x.iter().copied().zip(y.iter().copied()).collect();
    let (x_lo, x_hi) = value_range(pts.iter().map(|p| p.0), true, 0.02);
    let (y_lo, y_hi) = value_range(
        pts.iter().map(|p| p.1).chain(one_line.then_some(1.0)),
        true,
        0.06,
    );
    let mut chart = ChartBuilder::on(area)
        .caption(caption, font(22))
        .margin(10)
        .margin_right(25)
        .x_label_area_size(70)
        .y_label_area_size(90)
        .build_cartesian_2d(x_lo..x_hi, y_lo..y_hi)?;
    chart
        .configure_mesh()
        .light_line_style(GRID)
        .bold_line_style(GRID)
        .x_max_light_lines(1)
        .y_max_light_lines(1)
        .x_desc("speed ratio SR = n_t / n_p [-]")
        .y_desc(y_desc)
        .label_style(font(17))
        .axis_desc_style(font(20))
        .x_label_formatter(&tick)
        .y_label_formatter(&tick)
        .draw()?;
    if one_line && y_lo < 1.0 && y_hi > 1.0 {
        chart.draw_series(DashedLineSeries::new(
            [(x_lo, 1.0), (x_hi, 1.0)],
            6,
            5,
            RGBColor(150, 150, 150).stroke_width(1),
        ))?;
    }
    for run in finite_runs(pts.into_iter()) {
        chart.draw_series(LineSeries::new(run.clone(), color.stroke_width(2)))?;
        chart.draw_series(run.into_iter().map(|p| Circle::new(p, 3, color.filled())))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use atsim::simulation::{simulate, Model, RunOptions};

    pub(crate) fn short_run() -> (MemoryRecorder, VehicleConfig) {
        let config = atsim::preset::seed();
        let model = Model::new(config.clone()).unwrap();
        let sc = atsim::scenario::maneuver("passing").unwrap();
        let mut rec = MemoryRecorder::default();
        simulate(
            &model,
            &sc,
            &RunOptions {
                duration_s: Some(5.0),
                ..Default::default()
            },
            &mut rec,
        )
        .unwrap();
        (rec, config)
    }

    fn png_size(b: &[u8]) -> (u32, u32) {
        assert_eq!(&b[..8], b"\x89PNG\r\n\x1a\n");
        let w = u32::from_be_bytes(b[16..20].try_into().unwrap());
        let h = u32::from_be_bytes(b[20..24].try_into().unwrap());
        (w, h)
    }

    fn tmpdir(tag: &str) -> std::path::PathBuf {
        let d = std::env::temp_dir().join(format!("atsim-plots-{tag}-{}", std::process::id()));
        let _ = fs::remove_dir_all(&d);
        fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn png_figures_are_written_large_and_deterministic() {
        let (rec, config) = short_run();
        assert!(!rec.shifts.is_empty());
        let a = tmpdir("a");
        let b = tmpdir("b");
        let names = write_figures(
            &a,
            &rec,
            &config,
            PlotFormat::Png,
            &FigureOptions::default(),
        )
        .unwrap();
        let names_b = write_figures(
            &b,
            &rec,
            &config,
            PlotFormat::Png,
            &FigureOptions::default(),
        )
        .unwrap();
        assert_eq!(names, names_b);
        // seed has no fuel model: no fuel_rate figure.
        let expected: Vec<String> = FIGURE_NAMES
            .iter()
            .filter(|n| **n != "fuel_rate")
            .map(|n| format!("{n}.png"))
            .collect();
        assert_eq!(names, expected);
        for n in &names {
            let x = fs::read(a.join(n)).unwrap();
            let y = fs::read(b.join(n)).unwrap();
            assert_eq!(x, y, "{n} differs between two renders");
            let (w, h) = png_size(&x);
            assert!(w >= 1000 && h >= 600, "{n}: {w}x{h}");
        }
        assert_eq!(
            png_size(&fs::read(a.join("overview.png")).unwrap()),
            (1200, 1800)
        );
        fs::remove_dir_all(&a).ok();
        fs::remove_dir_all(&b).ok();
    }

    #[test]
    fn the_brake_figure_of_a_run_that_never_brakes_says_so() {
        // It was a flat line at zero on a -1..1 axis.
        let (mut rec, config) = short_run();
        assert!(rec.samples.iter().all(|s| s.brake_nm == 0.0));
        let brake = FIGURE_NAMES.iter().position(|n| *n == "brake").unwrap();
        let svg = |rec: &MemoryRecorder| {
            let ctx = Ctx::new(rec, &config, PlotFormat::Svg);
            String::from_utf8(render(&ctx, Figure::ALL[brake], PlotFormat::Svg).unwrap()).unwrap()
        };
        let s = svg(&rec);
        assert!(s.contains("Brake — seed"), "{s}");
        assert!(
            s.contains("No braking in this run: the brake torque is 0 N m from 0 to 5 s"),
            "{s}"
        );
        assert!(!s.contains("brake torque [N m]"), "{s}");
        let n = rec.samples.len();
        rec.samples[n / 2].brake_nm = 800.0;
        let s = svg(&rec);
        assert!(
            s.contains("brake torque [N m]") && !s.contains("No braking"),
            "{s}"
        );
    }

    #[test]
    fn svg_figures_are_well_formed() {
        let (rec, config) = short_run();
        let d = tmpdir("svg");
        let names = write_figures(
            &d,
            &rec,
            &config,
            PlotFormat::Svg,
            &FigureOptions::default(),
        )
        .unwrap();
        assert_eq!(names.len(), FIGURE_NAMES.len() - 1, "no fuel_rate for seed");
        for (n, title) in names.iter().zip([
            "Throttle",
            "Engine speed",
            "Engine torque",
            "Gear",
            "Vehicle speed",
            "Traction torque",
            "Acceleration",
            "Brake",
            "Run overview",
            "Shift map",
            "Engine torque map",
            "Torque converter",
        ]) {
            assert!(n.ends_with(".svg"));
            let s = fs::read_to_string(d.join(n)).unwrap();
            assert!(s.starts_with("<svg"), "{n}");
            assert!(s.trim_end().ends_with("</svg>"), "{n}");
            assert!(s.contains(title), "{n} lacks its title {title}");
        }
        let gear = fs::read_to_string(d.join("gear.svg")).unwrap();
        assert!(gear.contains("1→2"), "gear plot labels its shifts");
        fs::remove_dir_all(&d).ok();
    }

    #[test]
    fn degenerate_recorders_do_not_panic() {
        let config = atsim::preset::seed();
        let d = tmpdir("degenerate");
        // Empty.
        let empty = MemoryRecorder::default();
        for f in [PlotFormat::Png, PlotFormat::Svg] {
            assert_eq!(
                write_figures(&d, &empty, &config, f, &FigureOptions::default())
                    .unwrap()
                    .len(),
                FIGURE_NAMES.len() - 1
            );
        }
        // One sample, NaN and infinite values, a shift at NaN time, a constant signal.
        let mut rec = MemoryRecorder::default();
        for k in 0..50 {
            let t = k as f64 * 0.1;
            let mut s = Sample {
                time_s: t,
                gear: 1 + (k / 20),
                throttle_pct: 50.0,
                engine_speed_rpm: if k == 10 { f64::NAN } else { 1000.0 + t },
                engine_torque_nm: if k == 11 { f64::INFINITY } else { 100.0 },
                vehicle_speed_kmh: f64::NAN,
                ..Default::default()
            };
            if k == 30 {
                s.time_s = f64::NAN;
            }
            rec.samples.push(s);
        }
        rec.shifts.push(ShiftEvent {
            time_s: f64::NAN,
            from_gear: 1,
            to_gear: 2,
            vehicle_speed_mps: f64::NAN,
            throttle_pct: 50.0,
            ..Default::default()
        });
        rec.shifts.push(ShiftEvent {
            time_s: 2.0,
            from_gear: 1,
            to_gear: 2,
            vehicle_speed_mps: 10.0,
            throttle_pct: 50.0,
            ..Default::default()
        });
        for f in [PlotFormat::Png, PlotFormat::Svg] {
            assert_eq!(
                write_figures(&d, &rec, &config, f, &FigureOptions::default())
                    .unwrap()
                    .len(),
                FIGURE_NAMES.len() - 1
            );
        }
        let one = MemoryRecorder {
            samples: vec![Sample::default()],
            shifts: vec![],
        };
        assert_eq!(
            write_figures(
                &d,
                &one,
                &config,
                PlotFormat::Png,
                &FigureOptions::default()
            )
            .unwrap()
            .len(),
            FIGURE_NAMES.len() - 1
        );
        fs::remove_dir_all(&d).ok();
    }

    #[test]
    fn close_shifts_share_one_label() {
        let config = atsim::preset::seed();
        let mut rec = MemoryRecorder::default();
        for k in 0..=2000 {
            let t = k as f64 * 0.01;
            let gear = if t < 10.0 { 4 } else { 1 };
            rec.samples.push(Sample {
                time_s: t,
                gear,
                ..Default::default()
            });
        }
        for (i, t) in [10.0, 10.08, 10.16].into_iter().enumerate() {
            rec.shifts.push(ShiftEvent {
                time_s: t,
                from_gear: 4 - i,
                to_gear: 3 - i,
                vehicle_speed_mps: 5.0,
                throttle_pct: 1.0,
                ..Default::default()
            });
        }
        let d = tmpdir("close");
        write_figures(
            &d,
            &rec,
            &config,
            PlotFormat::Svg,
            &FigureOptions::default(),
        )
        .unwrap();
        let gear = fs::read_to_string(d.join("gear.svg")).unwrap();
        assert!(gear.contains("4→3→2→1"), "one label for the sequence");
        fs::remove_dir_all(&d).ok();
    }

    #[test]
    fn helpers() {
        assert_eq!(value_range([].into_iter(), false, 0.1), (0.0, 1.0));
        let (lo, hi) = value_range([5.0, 5.0].into_iter(), false, 0.1);
        assert!(lo < 5.0 && hi > 5.0);
        let (lo, hi) = value_range([f64::NAN, 1.0, 3.0].into_iter(), true, 0.0);
        assert_eq!((lo, hi), (0.0, 3.0));
        assert_eq!(
            finite_runs([(0.0, 1.0), (1.0, f64::NAN), (2.0, 2.0)].into_iter()).len(),
            2
        );
        let pts: Vec<(f64, f64)> = (0..10_000).map(|i| (i as f64, (i % 7) as f64)).collect();
        let d = decimate_columns(&pts, 0.0, 10_000.0, 100);
        assert!(d.len() <= 400, "{}", d.len());
        assert_eq!(d.first(), pts.first());
        assert_eq!(d.last(), pts.last());
        assert_eq!(fmt_num(20.0), "20");
        assert_eq!(fmt_num(12.5), "12.5");
        assert_eq!(PlotsArg::None.format(), None);
        assert_eq!(PlotsArg::default().format(), Some(PlotFormat::Png));
    }

    /// Rows of an RGB PNG that hold at least one pixel of `color`.
    fn rows_with(png_bytes: &[u8], color: RGBColor) -> Vec<usize> {
        let mut reader = png::Decoder::new(std::io::Cursor::new(png_bytes))
            .read_info()
            .unwrap();
        let mut buf = vec![0; reader.output_buffer_size()];
        let info = reader.next_frame(&mut buf).unwrap();
        assert_eq!(info.color_type, png::ColorType::Rgb);
        let w = info.width as usize;
        (0..info.height as usize)
            .filter(|&r| {
                buf[r * w * 3..(r + 1) * w * 3]
                    .chunks(3)
                    .any(|p| p == [color.0, color.1, color.2])
            })
            .collect()
    }

    /// A 1369 s run at 0.01 s whose throttle is `f(k)`.
    fn throttle_run(f: impl Fn(usize) -> f64) -> MemoryRecorder {
        let mut rec = MemoryRecorder::default();
        for k in 0..=136_900 {
            rec.samples.push(Sample {
                time_s: k as f64 * 0.01,
                gear: 1,
                throttle_pct: f(k),
                ..Default::default()
            });
        }
        rec
    }

    #[test]
    fn png_lines_stay_within_the_data_band() {
        ensure_font();
        let config = atsim::preset::seed();
        let color = SIGNALS[0].color;
        // The throttle figure's y range is fixed (-3..105 %) over a plot of about 560 px.
        let px_per_pct = 560.0 / 108.0;
        // Flat: one line two pixels thick.
        let flat = throttle_run(|_| 50.0);
        let ctx = Ctx::new(&flat, &config, PlotFormat::Png);
        let png = render(&ctx, Figure::Signal(0), PlotFormat::Png).unwrap();
        let rows = rows_with(&png, color);
        assert!(!rows.is_empty());
        assert!(rows.len() <= 3, "flat signal drawn over rows {rows:?}");
        // Alternating 40/60 % every sample: every column reaches both, nothing beyond them.
        let zigzag = throttle_run(|k| if k % 2 == 0 { 40.0 } else { 60.0 });
        let ctx = Ctx::new(&zigzag, &config, PlotFormat::Png);
        let png = render(&ctx, Figure::Signal(0), PlotFormat::Png).unwrap();
        let rows = rows_with(&png, color);
        let span = (rows[rows.len() - 1] - rows[0]) as f64;
        assert!(
            span <= 20.0 * px_per_pct + 6.0,
            "40..60 % drawn over {span} rows ({}..{})",
            rows[0],
            rows[rows.len() - 1]
        );
        assert!(
            span >= 0.8 * 20.0 * 500.0 / 108.0,
            "extremes lost: {span} rows"
        );
        // Contiguous: no stray pixels apart from the band.
        assert_eq!(rows.len(), rows[rows.len() - 1] - rows[0] + 1);
        // In the overview the throttle stays inside its own (first) panel.
        let png = render(&ctx, Figure::Overview, PlotFormat::Png).unwrap();
        let shown = SIGNALS.iter().filter(|s| in_overview(&ctx, s)).count() as u32;
        let panel_h = (OVERVIEW_SIZE.1 - TITLE_H - 70) / shown;
        let rows = rows_with(&png, color);
        assert!(!rows.is_empty());
        assert!(
            rows[rows.len() - 1] < (TITLE_H + panel_h) as usize,
            "throttle drawn down to row {} (its panel ends at {})",
            rows[rows.len() - 1],
            TITLE_H + panel_h
        );
    }

    /// Property: for random lines and widths, every pixel column keeps its minimum and maximum,
    /// the output is a subsequence of the input with its first and last point, and at most four
    /// points per column remain.
    #[test]
    fn decimation_keeps_every_columns_extremes() {
        let mut state = 0x9e37_79b9_7f4a_7c15_u64;
        let mut rnd = move || {
            state = state.wrapping_add(0x9e37_79b9_7f4a_7c15);
            let mut z = state;
            z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
            ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
        };
        for case in 0..300 {
            let n = 1 + (rnd() * 5000.0) as usize;
            let columns = 1 + (rnd() * 700.0) as usize;
            let mut x = 0.0;
            let pts: Vec<(f64, f64)> = (0..n)
                .map(|_| {
                    x += rnd() * if case % 3 == 0 { 5.0 } else { 0.1 };
                    (x, (rnd() - 0.5) * 1e3)
                })
                .collect();
            let (x0, x1) = (0.0, x.max(1e-9));
            let d = decimate_columns(&pts, x0, x1, columns);
            assert_eq!(d.first(), pts.first(), "case {case}");
            assert_eq!(d.last(), pts.last(), "case {case}");
            // A subsequence of the input.
            let mut it = pts.iter();
            for p in &d {
                assert!(it.any(|q| q == p), "case {case}: {p:?} not in order");
            }
            let col = |x: f64| {
                ((x - x0) / (x1 - x0) * columns as f64)
                    .floor()
                    .clamp(0.0, (columns - 1) as f64) as usize
            };
            for c in 0..columns {
                let ys = |v: &[(f64, f64)]| -> Vec<f64> {
                    v.iter().filter(|p| col(p.0) == c).map(|p| p.1).collect()
                };
                let (orig, kept) = (ys(&pts), ys(&d));
                assert_eq!(orig.is_empty(), kept.is_empty(), "case {case} column {c}");
                if orig.is_empty() {
                    continue;
                }
                let min = |v: &[f64]| v.iter().copied().fold(f64::INFINITY, f64::min);
                let max = |v: &[f64]| v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                assert_eq!(
                    min(&orig),
                    min(&kept),
                    "case {case} column {c}: minimum lost"
                );
                assert_eq!(
                    max(&orig),
                    max(&kept),
                    "case {case} column {c}: maximum lost"
                );
                if n > 4 {
                    assert!(
                        kept.len() <= 4,
                        "case {case} column {c}: {} points",
                        kept.len()
                    );
                }
            }
        }
    }

    #[test]
    fn contours_of_a_paraboloid_are_circles() {
        let g: Vec<f64> = (0..=60).map(|i| -1.5 + 3.0 * i as f64 / 60.0).collect();
        let z: Vec<Vec<f64>> = g
            .iter()
            .map(|&x| g.iter().map(|&y| x * x + y * y).collect())
            .collect();
        let segs = contour_segments(&g, &g, &z, 1.0);
        assert!(segs.len() > 50);
        for s in &segs {
            for p in s {
                let r = (p.0 * p.0 + p.1 * p.1).sqrt();
                assert!((r - 1.0).abs() < 0.01, "{p:?} at radius {r}");
            }
        }
        // NaN cells are left out.
        let mut holed = z.clone();
        for row in holed.iter_mut().take(30) {
            row.fill(f64::NAN);
        }
        let half = contour_segments(&g, &g, &holed, 1.0);
        assert!(half.len() < segs.len() && half.iter().all(|s| s[0].0 >= 0.0 && s[1].0 >= 0.0));
    }

    #[test]
    fn bsfc_of_the_compact_car() {
        let (n, t, z) = bsfc_grid(&atsim::preset::compact()).unwrap();
        let (mut best, mut at) = (f64::INFINITY, (0.0, 0.0));
        for (i, row) in z.iter().enumerate() {
            for (j, &b) in row.iter().enumerate() {
                if b < best {
                    best = b;
                    at = (n[i], t[j]);
                }
            }
        }
        // ADVISOR FC_SI95 (Saturn 1.9 L): best about 250 g/kWh at mid speed and high load.
        assert!((230.0..275.0).contains(&best), "best BSFC {best} at {at:?}");
        assert!((1500.0..4500.0).contains(&at.0) && at.1 > 60.0, "{at:?}");
        // Nothing above full load; no fuel map, no contours.
        assert!(bsfc_grid(&atsim::preset::seed()).is_none());
    }

    /// Writes every figure of the full passing run to /tmp/atsim-plots for viewing.
    #[test]
    #[ignore]
    fn preview() {
        let config = atsim::preset::seed();
        let model = Model::new(config.clone()).unwrap();
        let sc = atsim::scenario::maneuver(
            &std::env::var("ATSIM_MANEUVER").unwrap_or_else(|_| "passing".into()),
        )
        .unwrap();
        let mut rec = MemoryRecorder::default();
        simulate(&model, &sc, &RunOptions::default(), &mut rec).unwrap();
        let d = std::path::PathBuf::from("/tmp/atsim-plots");
        fs::create_dir_all(&d).unwrap();
        write_figures(
            &d,
            &rec,
            &config,
            PlotFormat::Png,
            &FigureOptions::default(),
        )
        .unwrap();
        write_figures(
            &d,
            &rec,
            &config,
            PlotFormat::Svg,
            &FigureOptions::default(),
        )
        .unwrap();
    }
}
