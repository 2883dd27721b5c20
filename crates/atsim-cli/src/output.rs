//! Output writers: `signals.csv`, `shifts.csv`, `summary.json`, written into a temporary folder
//! that is moved into place only when every file is complete.

use std::fs;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use atsim::simulation::{MemoryRecorder, RunResult, Sample};
use serde::Serialize;

pub use atsim::simulation::SIGNAL_COLUMNS;
use atsim::simulation::{SAMPLE_COLUMNS, SAMPLE_COLUMN_COUNT};

/// The values of one sample in [`SIGNAL_COLUMNS`] order.
pub fn sample_values(s: &Sample) -> [f64; SAMPLE_COLUMN_COUNT] {
    let mut v = [0.0; SAMPLE_COLUMN_COUNT];
    for (x, (_, get)) in v.iter_mut().zip(SAMPLE_COLUMNS) {
        *x = get(s);
    }
    v
}

/// A time on the k * period grids, printed without the last-bit noise of `k * period`.
pub fn tidy_time(t: f64) -> f64 {
    let r = (t * 1e9).round() / 1e9;
    if (r - t).abs() <= 1e-12 * t.abs().max(1.0) {
        r
    } else {
        t
    }
}

/// `summary.json`.
#[derive(Debug, Serialize)]
pub struct Summary<'a> {
    pub preset: &'a str,
    pub maneuver: &'a str,
    pub duration_s: f64,
    pub sample_period_s: f64,
    pub final_speed_mps: f64,
    pub final_speed_kmh: f64,
    pub max_speed_mps: f64,
    pub max_engine_speed_rpm: f64,
    pub distance_m: f64,
    pub shift_count: usize,
    pub final_gear: usize,
    pub integrator_steps: u64,
    pub rejected_steps: u64,
    pub rhs_evaluations: u64,
    pub wall_time_s: f64,
    pub energy: atsim::analysis::EnergyAudit,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub trace: Option<atsim::simulation::TraceMetrics>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub fuel: Option<atsim::simulation::FuelSummary>,
    /// Warnings about the run (also printed on stdout), e.g. limiter work.
    pub warnings: Vec<String>,
    pub outputs: Vec<String>,
}

impl<'a> Summary<'a> {
    pub fn new(
        preset: &'a str,
        maneuver: &'a str,
        sample_period_s: f64,
        r: &RunResult,
        wall_time_s: f64,
    ) -> Self {
        Summary {
            preset,
            maneuver,
            duration_s: r.duration_s,
            sample_period_s,
            final_speed_mps: r.final_speed_mps,
            final_speed_kmh: r.final_speed_mps * 3.6,
            max_speed_mps: r.max_speed_mps,
            max_engine_speed_rpm: r.max_engine_speed_rpm,
            distance_m: r.distance_m,
            shift_count: r.shift_count,
            final_gear: r.final_gear,
            integrator_steps: r.solver.steps,
            rejected_steps: r.solver.rejected,
            rhs_evaluations: r.solver.rhs_evals,
            wall_time_s,
            energy: r.energy,
            trace: r.trace.clone(),
            fuel: r.fuel.clone(),
            warnings: r.energy.limiter_warning().into_iter().collect(),
            outputs: vec![],
        }
    }
}

fn write_signals(path: &Path, rec: &MemoryRecorder) -> Result<()> {
    let f = fs::File::create(path).with_context(|| format!("cannot create {}", path.display()))?;
    let mut w = BufWriter::with_capacity(1 << 16, f);
    writeln!(w, "{}", SIGNAL_COLUMNS.join(","))?;
    for s in &rec.samples {
        let v = sample_values(s);
        for (i, x) in v.iter().enumerate() {
            if i > 0 {
                w.write_all(b",")?;
            }
            if i == 0 {
                write!(w, "{}", tidy_time(*x))?;
            } else if i == 4 {
                write!(w, "{}", s.gear)?;
            } else {
                write!(w, "{x}")?;
            }
        }
        w.write_all(b"\n")?;
    }
    w.flush()?;
    Ok(())
}

fn write_shifts(path: &Path, rec: &MemoryRecorder) -> Result<()> {
    let f = fs::File::create(path).with_context(|| format!("cannot create {}", path.display()))?;
    let mut w = BufWriter::new(f);
    writeln!(
        w,
        "time_s,from_gear,to_gear,vehicle_speed_mps,throttle_pct,duration_s,clutch_energy_j,peak_jerk_mps3"
    )?;
    for e in &rec.shifts {
        writeln!(
            w,
            "{},{},{},{},{},{},{},{}",
            tidy_time(e.time_s),
            e.from_gear,
            e.to_gear,
            e.vehicle_speed_mps,
            e.throttle_pct,
            tidy_time(e.duration_s),
            e.clutch_energy_j,
            e.peak_jerk_mps3
        )?;
    }
    w.flush()?;
    Ok(())
}

/// A folder being filled; [`Staging::commit`] moves it to its final place.
pub struct Staging {
    tmp: PathBuf,
    dest: PathBuf,
    committed: bool,
}

impl Staging {
    /// Creates a fresh temporary folder beside `dest`.
    pub fn new(dest: &Path) -> Result<Self> {
        let parent = match dest.parent() {
            Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
            _ => PathBuf::from("."),
        };
        fs::create_dir_all(&parent)
            .with_context(|| format!("cannot create folder {}", parent.display()))?;
        let name = dest
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_else(|| "out".into());
        let tmp = parent.join(format!(".{name}.partial-{}", std::process::id()));
        if tmp.exists() {
            fs::remove_dir_all(&tmp).ok();
        }
        fs::create_dir(&tmp).with_context(|| format!("cannot create folder {}", tmp.display()))?;
        Ok(Staging {
            tmp,
            dest: dest.to_path_buf(),
            committed: false,
        })
    }

    /// Path of `file` inside the temporary folder.
    pub fn path(&self, file: &str) -> PathBuf {
        self.tmp.join(file)
    }

    /// Replaces `dest` with the completed folder.
    pub fn commit(mut self) -> Result<()> {
        if self.dest.exists() {
            if !self.dest.is_dir() {
                anyhow::bail!(
                    "output path {} exists and is not a folder",
                    self.dest.display()
                );
            }
            let old = self.tmp.with_extension("old");
            fs::rename(&self.dest, &old)
                .with_context(|| format!("cannot move the old {} aside", self.dest.display()))?;
            fs::rename(&self.tmp, &self.dest)
                .with_context(|| format!("cannot move results to {}", self.dest.display()))?;
            fs::remove_dir_all(&old).ok();
        } else {
            fs::rename(&self.tmp, &self.dest)
                .with_context(|| format!("cannot move results to {}", self.dest.display()))?;
        }
        self.committed = true;
        Ok(())
    }
}

impl Drop for Staging {
    fn drop(&mut self) {
        if !self.committed {
            fs::remove_dir_all(&self.tmp).ok();
        }
    }
}

/// Writes the tables of a run (`signals`, `shifts` in `format`) into `staging` and records
/// their names in the summary's `outputs`.
pub fn write_tables(
    staging: &Staging,
    rec: &MemoryRecorder,
    format: Format,
    summary: &mut Summary,
) -> Result<()> {
    let ext = match format {
        Format::Csv => {
            write_signals(&staging.path("signals.csv"), rec)?;
            write_shifts(&staging.path("shifts.csv"), rec)?;
            "csv"
        }
        Format::Parquet => {
            write_parquet(staging, rec)?;
            "parquet"
        }
    };
    summary.outputs.push(format!("signals.{ext}"));
    summary.outputs.push(format!("shifts.{ext}"));
    Ok(())
}

/// Writes `summary.json` (listing itself among the outputs).
pub fn write_summary(staging: &Staging, summary: &mut Summary) -> Result<()> {
    summary.outputs.push("summary.json".into());
    let json = serde_json::to_string_pretty(summary)?;
    fs::write(staging.path("summary.json"), json + "\n").context("cannot write summary.json")?;
    Ok(())
}

/// File format of the tabular outputs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Format {
    /// Comma-separated text with a header.
    Csv,
    /// Apache Parquet, same columns (DOUBLE; INT32 for gears), one row group.
    Parquet,
}

#[cfg(feature = "parquet")]
mod parquet_out {
    use std::fs::File;
    use std::path::Path;
    use std::sync::Arc;

    use anyhow::{Context, Result};
    use parquet::data_type::{DoubleType, Int32Type};
    use parquet::file::properties::WriterProperties;
    use parquet::file::writer::SerializedFileWriter;
    use parquet::schema::parser::parse_message_type;

    /// A column: name and values.
    pub enum Column {
        F64(&'static str, Vec<f64>),
        I32(&'static str, Vec<i32>),
    }

    /// Writes `columns` (all the same length) as one row group.
    pub fn write(path: &Path, message: &str, columns: &[Column]) -> Result<()> {
        let fields: Vec<String> = columns
            .iter()
            .map(|c| match c {
                Column::F64(n, _) => format!("REQUIRED DOUBLE {n};"),
                Column::I32(n, _) => format!("REQUIRED INT32 {n};"),
            })
            .collect();
        let schema = Arc::new(parse_message_type(&format!(
            "message {message} {{ {} }}",
            fields.join(" ")
        ))?);
        let props = Arc::new(WriterProperties::builder().build());
        let file =
            File::create(path).with_context(|| format!("cannot create {}", path.display()))?;
        let mut writer = SerializedFileWriter::new(file, schema, props)?;
        let mut rg = writer.next_row_group()?;
        let mut i = 0;
        while let Some(mut col) = rg.next_column()? {
            match &columns[i] {
                Column::F64(_, v) => {
                    col.typed::<DoubleType>().write_batch(v, None, None)?;
                }
                Column::I32(_, v) => {
                    col.typed::<Int32Type>().write_batch(v, None, None)?;
                }
            }
            col.close()?;
            i += 1;
        }
        rg.close()?;
        writer.close()?;
        Ok(())
    }
}

#[cfg(feature = "parquet")]
fn write_parquet(staging: &Staging, rec: &MemoryRecorder) -> Result<()> {
    use parquet_out::Column;
    let mut cols: Vec<Column> = Vec::with_capacity(SIGNAL_COLUMNS.len());
    for (i, name) in SIGNAL_COLUMNS.iter().enumerate() {
        if i == 4 {
            cols.push(Column::I32(
                name,
                rec.samples.iter().map(|s| s.gear as i32).collect(),
            ));
        } else {
            cols.push(Column::F64(
                name,
                rec.samples
                    .iter()
                    .map(|s| {
                        let v = sample_values(s)[i];
                        if i == 0 {
                            tidy_time(v)
                        } else {
                            v
                        }
                    })
                    .collect(),
            ));
        }
    }
    parquet_out::write(&staging.path("signals.parquet"), "signals", &cols)?;
    let shifts = vec![
        Column::F64(
            "time_s",
            rec.shifts.iter().map(|e| tidy_time(e.time_s)).collect(),
        ),
        Column::I32(
            "from_gear",
            rec.shifts.iter().map(|e| e.from_gear as i32).collect(),
        ),
        Column::I32(
            "to_gear",
            rec.shifts.iter().map(|e| e.to_gear as i32).collect(),
        ),
        Column::F64(
            "vehicle_speed_mps",
            rec.shifts.iter().map(|e| e.vehicle_speed_mps).collect(),
        ),
        Column::F64(
            "throttle_pct",
            rec.shifts.iter().map(|e| e.throttle_pct).collect(),
        ),
        Column::F64(
            "duration_s",
            rec.shifts.iter().map(|e| tidy_time(e.duration_s)).collect(),
        ),
        Column::F64(
            "clutch_energy_j",
            rec.shifts.iter().map(|e| e.clutch_energy_j).collect(),
        ),
        Column::F64(
            "peak_jerk_mps3",
            rec.shifts.iter().map(|e| e.peak_jerk_mps3).collect(),
        ),
    ];
    parquet_out::write(&staging.path("shifts.parquet"), "shifts", &shifts)
}

#[cfg(not(feature = "parquet"))]
fn write_parquet(_staging: &Staging, _rec: &MemoryRecorder) -> Result<()> {
    anyhow::bail!("--format parquet: this atsim was built without the `parquet` feature")
}
