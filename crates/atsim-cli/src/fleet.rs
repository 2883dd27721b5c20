//! `atsim fleet`: every car of an EPA Test Car List built from its specs and driven through
//! FTP-75 and HWFET, against EPA's measurements.

use std::fmt::Write as _;
use std::io::{IsTerminal, Read};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use anyhow::{bail, Context, Result};
use atsim::fleet::{
    band_warning, cars_outside_band, error_pct as err_pct, predict_traced, read_test_car_list,
    summarize, EpaDrive, FleetCar, Frontend, Predicted, Skipped,
};
use atsim::spec::Rules;
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use rayon::prelude::*;
use serde_json::json;

use crate::emit;
use crate::output::{OutFile, Staging};

#[derive(Args)]
pub struct FleetArgs {
    /// EPA Test Car List CSV (EPA's column names; BOM and quoted fields are fine).
    file: PathBuf,
    /// Output folder (replaced when the run completes).
    #[arg(long, value_name = "DIR", default_value = "fleet")]
    out: PathBuf,
    /// Cars simulated in parallel (default: the number of cores).
    #[arg(long, value_name = "N")]
    jobs: Option<usize>,
    /// Model of the cycle runs: `dynamic` or `quasi-static`.
    #[arg(long, value_enum, default_value = "dynamic")]
    model: crate::select::ModelArg,
}

/// Largest input file read, bytes.
const MAX_FILE_BYTES: u64 = 256 << 20;

/// Reads a text file of at most `limit` bytes.
pub fn read_bounded(path: &Path, limit: u64) -> Result<String> {
    let f = std::fs::File::open(path)?;
    let mut buf = Vec::new();
    f.take(limit + 1).read_to_end(&mut buf)?;
    if buf.len() as u64 > limit {
        bail!("larger than {limit} bytes");
    }
    String::from_utf8(buf).map_err(|e| anyhow::anyhow!("not UTF-8 text ({e})"))
}

/// One car's outcome.
struct Row<'a> {
    car: &'a FleetCar,
    /// The prediction and the runs' time outside EPA's speed band.
    d: EpaDrive,
}

fn csv_field(s: &str) -> String {
    if s.contains(',') || s.contains('"') || s.contains('\n') {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

fn opt(v: Option<f64>, digits: usize) -> String {
    v.map_or(String::new(), |x| format!("{x:.digits$}"))
}

pub fn run(a: &FleetArgs) -> Result<()> {
    crate::output::check_out(&a.out)?;
    let name = a.file.display().to_string();
    let jobs = match a.jobs {
        Some(0) => bail!("--jobs = 0: must be at least 1"),
        Some(n) if n > 256 => bail!("--jobs = {n}: at most 256"),
        Some(n) => n,
        None => std::thread::available_parallelism().map_or(1, |n| n.get()),
    };
    let text = read_bounded(&a.file, MAX_FILE_BYTES)
        .with_context(|| format!("cannot read Test Car List '{name}'"))?;
    let (cars, mut skipped) =
        read_test_car_list(&text).map_err(|e| anyhow::anyhow!("{name}: {e}"))?;
    let skipped_in_file = skipped.len();
    // No more workers than cars (`--jobs 100` on three cars runs three).
    let jobs = jobs.min(cars.len().max(1));
    let start = Instant::now();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(jobs)
        .build()
        .context("cannot start the worker threads")?;
    let bar = std::io::stderr().is_terminal().then(|| {
        let b = ProgressBar::new(cars.len() as u64);
        if let Ok(style) = ProgressStyle::with_template(
            "{elapsed_precise} [{bar:40}] {pos}/{len} cars, {eta} left",
        ) {
            b.set_style(style.progress_chars("=> "));
        }
        b
    });
    let done = AtomicUsize::new(0);
    let rules = Rules::default();
    let results: Vec<Result<EpaDrive, String>> = pool.install(|| {
        cars.par_iter()
            .map(|c| {
                let r = predict_traced(&c.spec, &rules, a.model.model());
                done.fetch_add(1, Ordering::Relaxed);
                if let Some(b) = &bar {
                    b.inc(1);
                }
                r
            })
            .collect()
    });
    if let Some(b) = &bar {
        b.finish_and_clear();
    }
    let wall = start.elapsed().as_secs_f64();
    let mut rows = Vec::new();
    for (car, r) in cars.iter().zip(results) {
        match r {
            Ok(d) => rows.push(Row { car, d }),
            Err(e) => skipped.push(Skipped {
                test_vehicle_id: car.test_vehicle_id.clone(),
                configuration: car.configuration.clone(),
                make: car.make.clone(),
                model: car.model.clone(),
                reason: format!("simulation failed: {e}"),
            }),
        }
    }

    let staging = Staging::new(&a.out)?;
    let mut csv = String::from("test_vehicle_id,configuration,make,model,family,vehicle_type,displacement_l,rated_hp,gears,etw_lb,city_mpg,highway_mpg,city_mpg_measured,highway_mpg_measured,city_error_pct,highway_error_pct,bag1_mpg,bag2_mpg,bag3_mpg,bag1_mpg_measured,bag2_mpg_measured,bag3_mpg_measured,time_outside_band_s,time_outside_band_full_throttle_s,measured_note\n");
    for r in &rows {
        let c = r.car;
        let m = &c.measured;
        let _ = writeln!(
            csv,
            "{},{},{},{},{},{},{},{},{},{},{:.3},{:.3},{},{},{},{},{:.3},{:.3},{:.3},{},{},{},{:.3},{:.3},{}",
            csv_field(&c.test_vehicle_id),
            csv_field(&c.configuration),
            csv_field(&c.make),
            csv_field(&c.model),
            csv_field(&c.family),
            csv_field(&c.vehicle_type),
            c.spec.displacement_l,
            c.spec.rated_power_hp.unwrap_or(f64::NAN),
            c.spec.gears,
            c.spec.test_weight_lb.unwrap_or(f64::NAN),
            r.d.predicted.city_mpg,
            r.d.predicted.highway_mpg,
            opt(m.city_mpg, 3),
            opt(m.highway_mpg, 3),
            opt(err_pct(r.d.predicted.city_mpg, m.city_mpg), 3),
            opt(err_pct(r.d.predicted.highway_mpg, m.highway_mpg), 3),
            r.d.predicted.bag_mpg[0],
            r.d.predicted.bag_mpg[1],
            r.d.predicted.bag_mpg[2],
            opt(m.bag_mpg[0], 3),
            opt(m.bag_mpg[1], 3),
            opt(m.bag_mpg[2], 3),
            r.d.time_outside_band_s,
            r.d.time_outside_band_full_throttle_s,
            csv_field(&m.note),
        );
    }
    std::fs::write(staging.path(OutFile::Fleet), csv).context("cannot write fleet.csv")?;
    let mut sk = String::from("test_vehicle_id,configuration,make,model,reason\n");
    for s in &skipped {
        let _ = writeln!(
            sk,
            "{},{},{},{},{}",
            csv_field(&s.test_vehicle_id),
            csv_field(&s.configuration),
            csv_field(&s.make),
            csv_field(&s.model),
            csv_field(&s.reason)
        );
    }
    std::fs::write(staging.path(OutFile::Skipped), sk).context("cannot write skipped.csv")?;

    let pairs: Vec<(&FleetCar, Predicted)> = rows.iter().map(|r| (r.car, r.d.predicted)).collect();
    let figures = summarize(&pairs);
    let (b1_model, b1_meas) = (
        figures.bag1_over_bag3.model_mean,
        figures.bag1_over_bag3.measured_mean,
    );
    let (b2_model, b2_meas) = (
        figures.bag2_over_bag3.model_mean,
        figures.bag2_over_bag3.measured_mean,
    );
    let outside = cars_outside_band(rows.iter().map(|r| (r.car, &r.d)));
    let mut summary = json!({
        "file": name,
        "cars_in_file": cars.len() + skipped_in_file,
        "cars_modelled": rows.len(),
        "cars_skipped": skipped.len(),
        "cars_without_reference": rows.iter().filter(|r| !r.car.measured.note.is_empty()).count(),
        "cars_outside_band": outside,
        "jobs": jobs,
        "model": a.model.model().name(),
        "wall_s": wall,
    });
    let points: Vec<(f64, f64, bool)> = rows
        .iter()
        .flat_map(|r| {
            [
                r.car
                    .measured
                    .city_mpg
                    .map(|m| (m, r.d.predicted.city_mpg, true)),
                r.car
                    .measured
                    .highway_mpg
                    .map(|m| (m, r.d.predicted.highway_mpg, false)),
            ]
        })
        .flatten()
        .collect();
    // No point, no figure: an empty plot (every car skipped, or none with a measured figure)
    // showed a grey square on a made-up axis.
    let mut outputs = vec![OutFile::Fleet, OutFile::Skipped, OutFile::Summary];
    if !points.is_empty() {
        outputs.push(OutFile::FleetFigure);
    }
    if let (Some(m), serde_json::Value::Object(f)) =
        (summary.as_object_mut(), serde_json::to_value(&figures)?)
    {
        m.extend(f);
        m.insert(
            "outputs".into(),
            json!(outputs.iter().map(|f| f.name()).collect::<Vec<_>>()),
        );
    }
    if !points.is_empty() {
        let png = fleet_figure(&points).context("cannot draw fleet.png")?;
        std::fs::write(staging.path(OutFile::FleetFigure), png)
            .context("cannot write fleet.png")?;
    }
    std::fs::write(
        staging.path(OutFile::Summary),
        serde_json::to_string_pretty(&summary)? + "\n",
    )
    .context("cannot write summary.json")?;
    staging.commit()?;
    if !outside.is_empty() {
        let quasi = a.model == crate::select::ModelArg::QuasiStatic;
        crate::note!(
            "warning: {}",
            band_warning(&outside, rows.len(), quasi, Frontend::Cli)
        );
    }
    // A figure the fleet has none of (no car with a measured figure: an empty file, or every
    // car skipped) is said so, never printed as NaN.
    let errors = |v: &serde_json::Value| match (
        v["mae_pct"].as_f64(),
        v["bias_pct"].as_f64(),
        v["max_abs_pct"].as_f64(),
    ) {
        (Some(mae), Some(bias), Some(worst)) => {
            format!("MAE {mae:.2} %, bias {bias:+.2} %, worst {worst:.1} %")
        }
        _ => "no car with a measured figure".to_string(),
    };
    let ratio = |model: Option<f64>, measured: Option<f64>| match (model, measured) {
        (Some(m), Some(x)) => format!("{m:.3} (measured {x:.3})"),
        (Some(m), None) => format!("{m:.3} (not measured)"),
        _ => "n/a (no car with bags)".to_string(),
    };
    emit(&format!(
        "{name}: {} cars modelled, {} skipped, {:.1} s on {jobs} thread{}\n\
         city (FTP-75 composite): {}\n\
         highway (HWFET):         {}\n\
         bag1/bag3 {}, bag2/bag3 {}\n\
         wrote {}/{{{}}}\n",
        rows.len(),
        skipped.len(),
        wall,
        if jobs == 1 { "" } else { "s" },
        errors(&summary["city"]),
        errors(&summary["highway"]),
        ratio(b1_model, b1_meas),
        ratio(b2_model, b2_meas),
        a.out.display(),
        outputs
            .iter()
            .map(|f| f.name())
            .collect::<Vec<_>>()
            .join(", ")
    ))
}

/// Predicted against measured mpg, city and highway, with the 1:1 line and the +-5 % band.
fn fleet_figure(points: &[(f64, f64, bool)]) -> Result<Vec<u8>> {
    use plotters::prelude::*;
    crate::plots::ensure_font();
    let (w, h) = (900u32, 900u32);
    let hi = points
        .iter()
        .fold(10.0_f64, |m, p| m.max(p.0).max(p.1))
        .min(200.0)
        * 1.05;
    let lo = points.iter().fold(hi, |m, p| m.min(p.0).min(p.1)).max(0.0) * 0.95;
    let mut buf = vec![0u8; (w * h * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        let e = |e: DrawingAreaErrorKind<_>| anyhow::anyhow!("{e}");
        root.fill(&WHITE).map_err(e)?;
        let mut chart = ChartBuilder::on(&root)
            .caption(
                "atsim fleet: predicted against EPA measured (unadjusted mpg)",
                crate::plots::font(22),
            )
            .margin(20)
            .x_label_area_size(50)
            .y_label_area_size(60)
            .build_cartesian_2d(lo..hi, lo..hi)
            .map_err(|e| anyhow::anyhow!("{e}"))?;
        chart
            .configure_mesh()
            .x_desc("measured, mpg")
            .y_desc("predicted, mpg")
            .label_style(crate::plots::font(16))
            .draw()
            .map_err(|e| anyhow::anyhow!("{e}"))?;
        let band = RGBColor(210, 210, 210);
        chart
            .draw_series(std::iter::once(Polygon::new(
                // The band y = 0.95 x .. 1.05 x, clipped to the square.
                vec![
                    (lo, lo),
                    (lo / 0.95, lo),
                    (hi, hi * 0.95),
                    (hi, hi),
                    (hi / 1.05, hi),
                    (lo, lo * 1.05),
                ],
                band.filled(),
            )))
            .map_err(|e| anyhow::anyhow!("{e}"))?
            .label("+-5 %")
            .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 20, y + 5)], band.filled()));
        chart
            .draw_series(LineSeries::new(
                vec![(lo, lo), (hi, hi)],
                BLACK.stroke_width(1),
            ))
            .map_err(|e| anyhow::anyhow!("{e}"))?
            .label("1:1")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK));
        let city = RGBColor(200, 60, 40);
        let hwy = RGBColor(40, 90, 200);
        chart
            .draw_series(
                points
                    .iter()
                    .filter(|p| p.2)
                    .map(|p| Circle::new((p.0, p.1), 3, city.filled())),
            )
            .map_err(|e| anyhow::anyhow!("{e}"))?
            .label("city (FTP-75 composite)")
            .legend(move |(x, y)| Circle::new((x + 10, y), 4, city.filled()));
        chart
            .draw_series(
                points
                    .iter()
                    .filter(|p| !p.2)
                    .map(|p| TriangleMarker::new((p.0, p.1), 4, hwy.filled())),
            )
            .map_err(|e| anyhow::anyhow!("{e}"))?
            .label("highway (HWFET)")
            .legend(move |(x, y)| TriangleMarker::new((x + 10, y), 4, hwy.filled()));
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperLeft)
            .label_font(crate::plots::font(16))
            .background_style(WHITE.mix(0.9))
            .border_style(BLACK)
            .draw()
            .map_err(|e| anyhow::anyhow!("{e}"))?;
        root.present().map_err(|e| anyhow::anyhow!("{e}"))?;
    }
    crate::plots::encode_png(&buf, w, h)
}
