//! Output writers: `signals.csv`, `shifts.csv`, `summary.json`, written into a temporary folder
//! that is moved into place only when every file is complete.

use std::fs;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use atsim::simulation::{Flow, MemoryRecorder, RunResult, Sample, ShiftEvent, Sink, SinkError};

use crate::decimal;
use crate::reference::Reference;

pub use atsim::simulation::SIGNAL_COLUMNS;
use atsim::simulation::{SAMPLE_COLUMNS, SAMPLE_COLUMN_COUNT};

/// The values of one sample in [`SIGNAL_COLUMNS`] order.
pub fn sample_values(s: &Sample) -> [f64; SAMPLE_COLUMN_COUNT] {
    let mut v = [0.0; SAMPLE_COLUMN_COUNT];
    for (x, c) in v.iter_mut().zip(SAMPLE_COLUMNS) {
        *x = (c.get)(s);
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

/// Refuses result text that shows a NaN or an infinite number (`NaN`, `inf`, `-inf` as words;
/// the `inf` of an STL interval such as `[5,inf]` is not a number).
pub fn refuse_non_finite(text: &str) -> Result<()> {
    let b = text.as_bytes();
    let is_word = |c: Option<u8>| c.is_some_and(|c| c.is_ascii_alphanumeric() || c == b'_');
    for word in ["NaN", "inf"] {
        for (i, _) in text.match_indices(word) {
            let before = i.checked_sub(1).map(|j| b[j]);
            let after = b.get(i + word.len()).copied();
            if is_word(before) || is_word(after) {
                continue;
            }
            if word == "inf" && before == Some(b',') && after == Some(b']') {
                continue;
            }
            let line = text[..i].lines().count().max(1);
            let shown = text.lines().nth(line - 1).unwrap_or("").trim();
            anyhow::bail!(
                "a result is not a finite number ({word} in '{}'): the input is outside what the model computes; nothing was printed",
                atsim::error::shorten(shown.to_string())
            );
        }
    }
    Ok(())
}

/// `summary.json` (built by the library, shared with the Python package).
pub use atsim::summary::RunSummary as Summary;

/// Default output sample period of `run`, s.
pub const SAMPLE_PERIOD_S: f64 = 0.01;
/// Default output sample period of `run --cycle`, s (a 1369 s UDDS gives 13 691 rows).
pub const CYCLE_SAMPLE_PERIOD_S: f64 = 0.1;

/// The second stdout line of a drive-cycle run: fuel (when the car has a fuel model) and how
/// well the driver followed the trace. `None` for runs without a trace.
pub fn cycle_line(r: &RunResult) -> Option<String> {
    let t = r.trace.as_ref()?;
    let mut parts = Vec::new();
    if let Some(f) = &r.fuel {
        let per_km = |l: f64, m: f64| {
            if l.is_finite() && m.is_finite() {
                format!("{l:.2} L/100 km ({m:.1} mpg US)")
            } else {
                "no L/100 km (no distance driven)".to_string()
            }
        };
        let mut p = format!(
            "fuel {}, {:.1} g",
            per_km(f.l_per_100km, f.mpg_us),
            f.fuel_g
        );
        if let (Some(l), Some(m)) = (f.ftp75_weighted_l_per_100km, f.ftp75_weighted_mpg_us) {
            p += &format!(", FTP-75 weighted {}", per_km(l, m));
        }
        parts.push(p);
    }
    parts.push(format!(
        "trace RMSE {:.2} km/h, {:.1} s outside the EPA band ({:.1} s of it at full throttle)",
        t.speed_rmse_kmh, t.time_outside_band_s, t.time_outside_band_full_throttle_s
    ));
    Some(format!("{}\n", parts.join("; ")))
}

/// Name of the extra `signals` column of drive-cycle runs: the cycle's target speed.
pub const TARGET_SPEED_COLUMN: &str = "target_speed_mps";

/// Writes one `signals.csv` row: the time tidied, integers as integers, every other value in
/// Rust's shortest round-trip form, and with a drive cycle's `reference` its target speed
/// (`hint`: its trace's segment). The row is laid out in `row` (the bytes `{}` writes, see
/// [`crate::decimal`]) and written in one piece.
fn write_row<W: Write>(
    w: &mut W,
    row: &mut Vec<u8>,
    s: &Sample,
    reference: Option<(&Reference, &mut usize)>,
) -> std::io::Result<()> {
    row.clear();
    let v = sample_values(s);
    for (i, (x, c)) in v.iter().zip(SAMPLE_COLUMNS).enumerate() {
        if i > 0 {
            row.push(b',');
        }
        if i == 0 {
            decimal::push_f64(row, tidy_time(*x));
        } else if c.integer {
            decimal::push_i64(row, *x as i64);
        } else {
            decimal::push_f64(row, *x);
        }
    }
    if let Some((r, hint)) = reference {
        row.push(b',');
        decimal::push_f64(row, r.target_mps_from(s.time_s, hint));
    }
    row.push(b'\n');
    w.write_all(row)
}

/// Writes the `signals.csv` header (from the one signal table).
fn write_header<W: Write>(w: &mut W, reference: Option<&Reference>) -> std::io::Result<()> {
    write!(w, "{}", SIGNAL_COLUMNS.join(","))?;
    if reference.is_some() {
        write!(w, ",{TARGET_SPEED_COLUMN}")?;
    }
    w.write_all(b"\n")
}

/// Estimated bytes of one `signals.csv` row: every column at its widest usual form (about 20
/// characters with the comma; a full-precision `f64` takes up to 24).
pub const CSV_BYTES_PER_ROW: usize = SAMPLE_COLUMN_COUNT * 20 + 21;

/// Largest `signals.csv` a run may write, bytes (estimated with [`CSV_BYTES_PER_ROW`]).
pub const MAX_CSV_BYTES: f64 = 8.0 * (1u64 << 30) as f64;

/// Refuses a run whose `signals.csv` would exceed [`MAX_CSV_BYTES`]: one line naming
/// `--sample-period`, the row count and the estimated size.
pub fn check_csv_size(duration_s: f64, sample_period_s: f64) -> Result<()> {
    let rows = duration_s / sample_period_s + 1.0;
    let bytes = rows * CSV_BYTES_PER_ROW as f64;
    if bytes > MAX_CSV_BYTES {
        anyhow::bail!(
            "--sample-period = {sample_period_s} over {duration_s} s: {rows:.3e} rows, about {:.1} GB of signals.csv, more than the limit of {:.1} GB",
            bytes / 1e9,
            MAX_CSV_BYTES / 1e9
        );
    }
    Ok(())
}

/// A number as a line of text shows a user's value: as Rust prints it up to 1e15, beyond that and
/// below 1e-6 in exponent notation (`1e-300`, not 302 characters).
pub fn num(x: f64) -> String {
    let a = x.abs();
    if a != 0.0 && a.is_finite() && !(1e-6..1e15).contains(&a) {
        format!("{x:e}")
    } else {
        format!("{x}")
    }
}

/// The `--format csv` file name of the signals being streamed until the run is complete.
const SIGNALS_PARTIAL: &str = "signals.csv.partial";

/// The tables of `atsim run` as a [`Sink`]: `signals.csv` is written as the samples arrive
/// (64 KiB buffered, into `signals.csv.partial` inside the staging folder, renamed by
/// [`RunTables::finish`] only when the run is complete), the shift records are kept (a few per
/// shift) and the samples are kept in memory only when `keep_samples` (the figures, the
/// report's interactive plots and Parquet need them all).
///
/// A write error ends the run with one line naming the file (`cannot write
/// out/signals.csv: ...`); the staging folder, partial file included, is then deleted when it is
/// dropped, so no half-written `signals.csv` is ever left.
pub struct RunTables<'a, W: Write> {
    csv: Option<BufWriter<W>>,
    /// The final path shown in errors.
    shown: String,
    reference: Option<&'a Reference>,
    keep_samples: bool,
    rec: MemoryRecorder,
    /// The row being laid out (reused: no allocation a row).
    row: Vec<u8>,
    /// The reference trace's segment at the last row.
    hint: usize,
}

impl<'a> RunTables<'a, fs::File> {
    /// The tables of a run into `staging` in `format`; `dest` (the run's `--out`) names the
    /// files in errors.
    pub fn create(
        staging: &Staging,
        dest: &Path,
        format: Format,
        reference: Option<&'a Reference>,
        keep_samples: bool,
    ) -> Result<Self> {
        let shown = dest.join("signals.csv").display().to_string();
        match format {
            Format::Csv => {
                let path = staging.working(SIGNALS_PARTIAL);
                let f =
                    fs::File::create(&path).with_context(|| format!("cannot create {shown}"))?;
                Ok(Self::new(Some(f), shown, reference, keep_samples)?)
            }
            Format::Parquet => Ok(Self::new(None, shown, reference, true)?),
        }
    }

    /// Completes the tables: flushes and renames `signals.csv` into place (or writes the
    /// Parquet files), writes `shifts.*`, records their names in `summary.outputs` and returns
    /// what was kept (the shifts, and the samples when they were kept).
    pub fn finish(self, staging: &Staging, summary: &mut Summary) -> Result<MemoryRecorder> {
        let ext = match self.csv {
            Some(w) => {
                let shown = self.shown;
                w.into_inner()
                    .map_err(|e| e.into_error())
                    .with_context(|| format!("cannot write {shown}"))?;
                fs::rename(
                    staging.working(SIGNALS_PARTIAL),
                    staging.path(OutFile::SignalsCsv),
                )
                .with_context(|| format!("cannot write {shown}"))?;
                write_shifts(&staging.path(OutFile::ShiftsCsv), &self.rec)?;
                "csv"
            }
            None => {
                write_parquet(staging, &self.rec, self.reference)?;
                "parquet"
            }
        };
        summary.outputs.push(format!("signals.{ext}"));
        summary.outputs.push(format!("shifts.{ext}"));
        Ok(self.rec)
    }
}

impl<'a, W: Write> RunTables<'a, W> {
    /// Tables streaming `signals.csv` into `csv` (none: nothing streamed), errors naming `shown`.
    fn new(
        csv: Option<W>,
        shown: String,
        reference: Option<&'a Reference>,
        keep_samples: bool,
    ) -> Result<Self> {
        let mut csv = csv.map(|w| BufWriter::with_capacity(1 << 16, w));
        if let Some(w) = &mut csv {
            write_header(w, reference).with_context(|| format!("cannot write {shown}"))?;
        }
        Ok(RunTables {
            csv,
            shown,
            reference,
            keep_samples,
            rec: MemoryRecorder::default(),
            row: Vec::with_capacity(1024),
            hint: 0,
        })
    }
}

impl<W: Write> Sink for RunTables<'_, W> {
    fn begin(&mut self, samples: usize) {
        if self.keep_samples {
            Sink::begin(&mut self.rec, samples);
        }
    }

    fn sample(&mut self, s: &Sample) -> std::result::Result<Flow, SinkError> {
        if let Some(w) = &mut self.csv {
            let reference = self.reference.map(|r| (r, &mut self.hint));
            write_row(w, &mut self.row, s, reference)
                .map_err(|e| SinkError(format!("cannot write {}: {e}", self.shown)))?;
        }
        if self.keep_samples {
            self.rec.samples.push(*s);
        }
        Ok(Flow::Continue)
    }

    fn shift(&mut self, e: &ShiftEvent) -> std::result::Result<(), SinkError> {
        self.rec.shifts.push(*e);
        Ok(())
    }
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
///
/// The commit is crash-safe and safe against concurrent runs on one `DEST`:
///
/// - each run fills its own `.DEST.partial-PID-N` beside `DEST`;
/// - the commit holds an exclusive lock on the sibling `.DEST.lock` (an OS file lock, released
///   when the process ends, however it ends; the file is deleted when the commit is done), moves the old `DEST` to `.DEST.old-PID-N`, moves
///   the new folder to `DEST` and deletes the backup;
/// - under the same lock it first repairs what a crash left: a missing `DEST` with a backup
///   beside it gets the newest backup back, any other backup is deleted (a backup exists only
///   during a commit, which holds the lock), and partial folders of processes that are no
///   longer running are deleted.
///
/// Concurrent runs therefore commit one after the other, each replacing `DEST` whole. A `DEST`
/// that holds anything atsim does not write is refused (when the staging starts, and again
/// under the lock), never replaced.
pub struct Staging {
    tmp: PathBuf,
    dest: PathBuf,
    committed: bool,
}

/// Counter that keeps the staging names of one process apart.
static STAGING_SERIAL: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);

/// The folder `dest` is in, and its file name.
fn split_dest(dest: &Path) -> (PathBuf, String) {
    let parent = match dest.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let name = dest
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "out".into());
    (parent, name)
}

/// Whether the process `pid` is running (Linux: `/proc/PID`). Where that cannot be told, every
/// process counts as running, so that nothing of another run is deleted.
pub fn process_alive(pid: u32) -> bool {
    if pid == std::process::id() {
        return true;
    }
    let proc_root = Path::new("/proc");
    if !proc_root.join("self").exists() {
        return true;
    }
    proc_root.join(pid.to_string()).exists()
}

/// The PID in a `PREFIX-PID-N` or `PREFIX-PID` name.
fn pid_of(rest: &str) -> Option<u32> {
    rest.split('-').next()?.parse().ok()
}

/// Declares [`OutFile`], the one registration of the files atsim writes into an output folder:
/// the writers name a file only through it ([`Staging::path`]) and the output folder's guard
/// knows a file by it ([`OutFile::ALL`]), so no writer can write a file the guard refuses.
macro_rules! output_files {
    ($($variant:ident = $name:literal,)*) => {
        /// A file atsim writes into an output folder, besides the figures of a run
        /// ([`crate::plots::FIGURE_NAMES`] as PNG or SVG, written by
        /// [`crate::plots::write_figures`] into [`Staging::dir`]).
        #[derive(Debug, Clone, Copy, PartialEq, Eq)]
        pub enum OutFile {
            $(#[doc = concat!("`", $name, "`")] $variant,)*
        }

        impl OutFile {
            /// Every file, in the order of the registration.
            pub const ALL: &'static [OutFile] = &[$(OutFile::$variant,)*];

            /// The file's name.
            pub const fn name(self) -> &'static str {
                match self {
                    $(OutFile::$variant => $name,)*
                }
            }
        }
    };
}

output_files! {
    SignalsCsv = "signals.csv",
    SignalsParquet = "signals.parquet",
    ShiftsCsv = "shifts.csv",
    ShiftsParquet = "shifts.parquet",
    Summary = "summary.json",
    Report = "report.html",
    Gears = "gears.csv",
    Plan = "plan.json",
    Comparison = "comparison.csv",
    ShiftMap = "shift_map.toml",
    Fleet = "fleet.csv",
    Skipped = "skipped.csv",
    FleetFigure = "fleet.png",
    Falsification = "falsification.json",
    Counterexample = "counterexample.toml",
    Best = "best.toml",
    Trials = "trials.csv",
    Campaign = "campaign.json",
}

impl OutFile {
    /// The file called `name`, if atsim writes one.
    pub fn named(name: &str) -> Option<OutFile> {
        OutFile::ALL.iter().copied().find(|f| f.name() == name)
    }
}

/// The folder `falsify --trials` writes its counterexamples into, the one folder atsim writes
/// into an output folder ([`Staging::counterexamples`]).
const COUNTEREXAMPLES: &str = "counterexamples";

fn is_output_file(name: &str) -> bool {
    OutFile::named(name).is_some()
        || name.rsplit_once('.').is_some_and(|(stem, ext)| {
            matches!(ext, "png" | "svg") && crate::plots::FIGURE_NAMES.contains(&stem)
        })
}

/// Refuses an output path that the commit would refuse, before any work is done: a path that
/// exists and is not a folder, or a folder that holds anything atsim does not write. Commands
/// whose staging starts only when the work is done (`fleet`, `falsify`, `optimize-gears`,
/// `compare-schedules`, `shiftmap`) call it first, so a bad `--out` costs no simulation.
pub fn check_out(dest: &Path) -> Result<()> {
    if dest.exists() && !dest.is_dir() {
        anyhow::bail!("output path {} exists and is not a folder", dest.display());
    }
    // A folder inside a file (`--out afile/sub`) cannot be created either.
    if let Some(file) = dest
        .ancestors()
        .skip(1)
        .find(|a| !a.as_os_str().is_empty() && a.exists() && !a.is_dir())
    {
        anyhow::bail!(
            "output path {}: {} exists and is not a folder",
            dest.display(),
            file.display()
        );
    }
    check_replaceable(dest)
}

/// Refuses to replace a folder that holds anything atsim does not write (a folder of the user's
/// own files given as `--out` would otherwise be deleted whole).
fn check_replaceable(dest: &Path) -> Result<()> {
    if !dest.is_dir() {
        return Ok(());
    }
    let entries =
        fs::read_dir(dest).with_context(|| format!("cannot read folder {}", dest.display()))?;
    for e in entries {
        let e = e.with_context(|| format!("cannot read folder {}", dest.display()))?;
        let name = e.file_name().to_string_lossy().into_owned();
        let ours = match e.file_type() {
            Ok(t) if t.is_dir() => name == COUNTEREXAMPLES,
            Ok(t) if t.is_file() => is_output_file(&name),
            _ => false,
        };
        if !ours {
            anyhow::bail!(
                "output folder {} holds '{}', which atsim does not write; it replaces an output folder whole, so give a new or empty folder (or delete this one first)",
                dest.display(),
                atsim::error::shorten(name)
            );
        }
    }
    Ok(())
}

impl Staging {
    /// Creates a fresh temporary folder beside `dest`; refuses a `dest` that holds files atsim
    /// does not write.
    pub fn new(dest: &Path) -> Result<Self> {
        check_out(dest)?;
        let (parent, name) = split_dest(dest);
        fs::create_dir_all(&parent)
            .with_context(|| format!("cannot create folder {}", parent.display()))?;
        let serial = STAGING_SERIAL.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let tmp = parent.join(format!(".{name}.partial-{}-{serial}", std::process::id()));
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
    pub fn path(&self, file: OutFile) -> PathBuf {
        self.tmp.join(file.name())
    }

    /// Path of the file called `name` inside the temporary folder: a file of [`OutFile`] or a
    /// figure of [`crate::plots::FIGURE_NAMES`] (an error for any other name, which the output
    /// guard would refuse on the next run).
    pub fn path_of(&self, name: &str) -> Result<PathBuf> {
        if !is_output_file(name) {
            anyhow::bail!("internal: '{name}' is not a file atsim registers as its output");
        }
        Ok(self.tmp.join(name))
    }

    /// The temporary folder itself, where [`crate::plots::write_figures`] writes the figures.
    pub fn dir(&self) -> &Path {
        &self.tmp
    }

    /// Path of the `counterexamples` folder inside the temporary folder.
    pub fn counterexamples(&self) -> PathBuf {
        self.tmp.join(COUNTEREXAMPLES)
    }

    /// Path of a working file inside the temporary folder that is renamed to its final name
    /// before the commit.
    fn working(&self, name: &str) -> PathBuf {
        self.tmp.join(name)
    }

    /// Replaces `dest` with the completed folder (see the type's documentation).
    pub fn commit(mut self) -> Result<()> {
        let (parent, name) = split_dest(&self.dest);
        let lock_path = parent.join(format!(".{name}.lock"));
        let lock = CommitLock::acquire(&lock_path)?;
        recover(&parent, &name, &self.dest)?;
        if self.dest.exists() {
            if !self.dest.is_dir() {
                anyhow::bail!(
                    "output path {} exists and is not a folder",
                    self.dest.display()
                );
            }
            check_replaceable(&self.dest)?;
            let serial = STAGING_SERIAL.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
            let old = parent.join(format!(".{name}.old-{}-{serial}", std::process::id()));
            fs::rename(&self.dest, &old)
                .with_context(|| format!("cannot move the old {} aside", self.dest.display()))?;
            if let Err(e) = fs::rename(&self.tmp, &self.dest) {
                // Put the old folder back; the new one is deleted by `drop`.
                let _ = fs::rename(&old, &self.dest);
                return Err(e)
                    .with_context(|| format!("cannot move results to {}", self.dest.display()));
            }
            fs::remove_dir_all(&old).ok();
        } else {
            fs::rename(&self.tmp, &self.dest)
                .with_context(|| format!("cannot move results to {}", self.dest.display()))?;
        }
        self.committed = true;
        drop(lock);
        Ok(())
    }
}

/// An exclusive lock on a lock file that exists only while it is held.
///
/// Whoever holds the lock deletes the file before unlocking it; a waiter that then gets the lock
/// on the deleted file sees that the path no longer names its file and tries again.
struct CommitLock {
    /// Holds the lock until it is dropped.
    _file: fs::File,
    path: PathBuf,
}

impl CommitLock {
    fn acquire(path: &Path) -> Result<Self> {
        loop {
            let file = fs::OpenOptions::new()
                .create(true)
                .truncate(false)
                .write(true)
                .open(path)
                .with_context(|| format!("cannot open the lock file {}", path.display()))?;
            file.lock()
                .with_context(|| format!("cannot lock {}", path.display()))?;
            if same_file(&file, path) {
                return Ok(CommitLock {
                    _file: file,
                    path: path.to_path_buf(),
                });
            }
        }
    }
}

impl Drop for CommitLock {
    /// Deletes the lock file while the lock is still held (the lock goes with `file` after this).
    fn drop(&mut self) {
        if cfg!(unix) {
            fs::remove_file(&self.path).ok();
        }
    }
}

/// Whether `path` still names the open `file`.
#[cfg(unix)]
fn same_file(file: &fs::File, path: &Path) -> bool {
    use std::os::unix::fs::MetadataExt as _;
    match (file.metadata(), fs::metadata(path)) {
        (Ok(a), Ok(b)) => a.dev() == b.dev() && a.ino() == b.ino(),
        _ => false,
    }
}

/// Elsewhere the lock file is kept (never deleted), so the open file is always the named one.
#[cfg(not(unix))]
fn same_file(_file: &fs::File, _path: &Path) -> bool {
    true
}

/// Repairs what an interrupted commit into `parent/name` left (call with the lock held): restores
/// a missing `dest` from the newest backup, deletes other backups and the partial folders of
/// processes that have ended.
fn recover(parent: &Path, name: &str, dest: &Path) -> Result<()> {
    let backup_prefix = format!(".{name}.old-");
    let partial_prefix = format!(".{name}.partial-");
    let mut backups: Vec<(std::time::SystemTime, PathBuf)> = Vec::new();
    let entries = match fs::read_dir(parent) {
        Ok(e) => e,
        Err(_) => return Ok(()),
    };
    for entry in entries.flatten() {
        let file_name = entry.file_name().to_string_lossy().into_owned();
        let path = entry.path();
        if let Some(rest) = file_name.strip_prefix(&backup_prefix) {
            if pid_of(rest).is_some() || rest.is_empty() {
                let modified = entry
                    .metadata()
                    .and_then(|m| m.modified())
                    .unwrap_or(std::time::UNIX_EPOCH);
                backups.push((modified, path));
            }
        } else if let Some(rest) = file_name.strip_prefix(&partial_prefix) {
            if pid_of(rest).is_some_and(|pid| !process_alive(pid)) {
                fs::remove_dir_all(&path).ok();
            }
        }
    }
    // The former fixed backup name `.DEST.old` too.
    let legacy = parent.join(format!(".{name}.old"));
    if legacy.is_dir() {
        let modified = fs::metadata(&legacy)
            .and_then(|m| m.modified())
            .unwrap_or(std::time::UNIX_EPOCH);
        backups.push((modified, legacy));
    }
    backups.sort();
    if !dest.exists() {
        if let Some((_, newest)) = backups.pop() {
            fs::rename(&newest, dest).with_context(|| {
                format!(
                    "cannot restore {} from the backup {}",
                    dest.display(),
                    newest.display()
                )
            })?;
            crate::note!(
                "note: restored {} from the backup {} that an interrupted run left",
                dest.display(),
                newest.display()
            );
        }
    }
    for (_, b) in backups {
        fs::remove_dir_all(&b).ok();
    }
    Ok(())
}

impl Drop for Staging {
    fn drop(&mut self) {
        if !self.committed {
            fs::remove_dir_all(&self.tmp).ok();
        }
    }
}

/// Writes `summary.json` (listing itself among the outputs).
pub fn write_summary(staging: &Staging, summary: &mut Summary) -> Result<()> {
    summary.outputs.push(OutFile::Summary.name().into());
    crate::finite::check("summary.json", summary)?;
    let json = serde_json::to_string_pretty(summary)?;
    fs::write(staging.path(OutFile::Summary), json + "\n").context("cannot write summary.json")?;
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
fn write_parquet(
    staging: &Staging,
    rec: &MemoryRecorder,
    reference: Option<&Reference>,
) -> Result<()> {
    use parquet_out::Column;
    let mut cols: Vec<Column> = Vec::with_capacity(SIGNAL_COLUMNS.len());
    for (i, name) in SIGNAL_COLUMNS.iter().enumerate() {
        if *name == "gear" {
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
    if let Some(r) = reference {
        cols.push(Column::F64(
            TARGET_SPEED_COLUMN,
            rec.samples.iter().map(|s| r.target_mps(s.time_s)).collect(),
        ));
    }
    parquet_out::write(&staging.path(OutFile::SignalsParquet), "signals", &cols)?;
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
    parquet_out::write(&staging.path(OutFile::ShiftsParquet), "shifts", &shifts)
}

#[cfg(not(feature = "parquet"))]
fn write_parquet(
    _staging: &Staging,
    _rec: &MemoryRecorder,
    _reference: Option<&Reference>,
) -> Result<()> {
    anyhow::bail!("--format parquet: this atsim was built without the `parquet` feature")
}

#[cfg(test)]
mod tests {
    use super::*;
    use atsim::simulation::{simulate, simulate_cycle, Model, RunOptions};

    /// `signals.csv` as `atsim run` wrote it before it streamed: from the recorded samples,
    /// after the run (kept verbatim as the reference of the streamed writer).
    fn write_signals_after_the_run(rec: &MemoryRecorder, reference: Option<&Reference>) -> Vec<u8> {
        let mut w = Vec::new();
        write!(w, "{}", SIGNAL_COLUMNS.join(",")).unwrap();
        if reference.is_some() {
            write!(w, ",{TARGET_SPEED_COLUMN}").unwrap();
        }
        w.write_all(b"\n").unwrap();
        for s in &rec.samples {
            let v = sample_values(s);
            for (i, (x, c)) in v.iter().zip(SAMPLE_COLUMNS).enumerate() {
                if i > 0 {
                    w.write_all(b",").unwrap();
                }
                if i == 0 {
                    write!(w, "{}", tidy_time(*x)).unwrap();
                } else if c.integer {
                    write!(w, "{}", *x as i64).unwrap();
                } else {
                    write!(w, "{x}").unwrap();
                }
            }
            if let Some(r) = reference {
                write!(w, ",{}", r.target_mps(s.time_s)).unwrap();
            }
            w.write_all(b"\n").unwrap();
        }
        w
    }

    /// Streams a run into memory and returns the CSV bytes and what was kept.
    fn streamed(
        run: impl FnOnce(&mut RunTables<'_, &mut Vec<u8>>),
        reference: Option<&Reference>,
        keep_samples: bool,
    ) -> (Vec<u8>, MemoryRecorder) {
        let mut bytes = Vec::new();
        let rec;
        {
            let mut t = RunTables::new(
                Some(&mut bytes),
                "x/signals.csv".into(),
                reference,
                keep_samples,
            )
            .unwrap();
            run(&mut t);
            t.csv.take().unwrap().flush().unwrap();
            rec = t.rec;
        }
        (bytes, rec)
    }

    #[test]
    fn the_streamed_csv_is_byte_identical_to_the_writer_after_the_run() {
        // The default example (seed, passing) and a drive cycle with its target column.
        let model = Model::new(atsim::preset::seed()).unwrap();
        let sc = atsim::scenario::maneuver("passing").unwrap();
        let opts = RunOptions::default();
        let mut all = MemoryRecorder::default();
        let r0 = simulate(&model, &sc, &opts, &mut all).unwrap();
        let (bytes, kept) = streamed(
            |t| {
                let r = simulate(&model, &sc, &opts, t).unwrap();
                assert_eq!(r.final_speed_mps, r0.final_speed_mps);
            },
            None,
            false,
        );
        assert!(kept.samples.is_empty(), "--plots none keeps no samples");
        assert_eq!(kept.shifts, all.shifts);
        assert_eq!(all.samples.len(), 3001);
        assert!(bytes == write_signals_after_the_run(&all, None));

        let model = Model::new(atsim::preset::compact()).unwrap();
        let cycle = atsim::scenario::cycle::Cycle::builtin("udds").unwrap();
        let reference = Reference::new(&cycle);
        let opts = RunOptions {
            sample_period_s: CYCLE_SAMPLE_PERIOD_S,
            duration_s: Some(300.0),
        };
        let mut all = MemoryRecorder::default();
        simulate_cycle(&model, &cycle, &opts, &mut all).unwrap();
        let (bytes, kept) = streamed(
            |t| {
                simulate_cycle(&model, &cycle, &opts, t).unwrap();
            },
            Some(&reference),
            true,
        );
        assert_eq!(kept.samples, all.samples);
        assert_eq!(kept.shifts, all.shifts);
        assert!(!all.shifts.is_empty());
        let want = write_signals_after_the_run(&all, Some(&reference));
        assert!(bytes == want, "{} vs {} bytes", bytes.len(), want.len());
        assert!(String::from_utf8(bytes)
            .unwrap()
            .lines()
            .next()
            .unwrap()
            .ends_with(",target_speed_mps"));
    }

    /// A writer that fails once `limit` bytes have been written (a disk that fills up).
    struct FullDisk {
        file: fs::File,
        written: usize,
        limit: usize,
    }

    impl Write for FullDisk {
        fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
            if self.written + b.len() > self.limit {
                return Err(std::io::Error::from_raw_os_error(28));
            }
            self.written += b.len();
            self.file.write(b)
        }
        fn flush(&mut self) -> std::io::Result<()> {
            self.file.flush()
        }
    }

    #[test]
    fn a_write_error_ends_the_run_and_leaves_no_signals_file() {
        let d = std::env::temp_dir().join(format!("atsim-stream-{}", std::process::id()));
        fs::create_dir_all(&d).unwrap();
        let dest = d.join("out");
        let staging = Staging::new(&dest).unwrap();
        let file = fs::File::create(staging.working(SIGNALS_PARTIAL)).unwrap();
        // The header and part of the run fit; the buffer's second flush fails.
        let disk = FullDisk {
            file,
            written: 0,
            limit: 100_000,
        };
        let shown = dest.join("signals.csv").display().to_string();
        let t = RunTables::new(Some(disk), shown.clone(), None, false).unwrap();
        let model = Model::new(atsim::preset::seed()).unwrap();
        let sc = atsim::scenario::maneuver("passing").unwrap();
        let mut samples = 0usize;
        let mut counted = atsim::simulation::StopWhen::new(t, |_| {
            samples += 1;
            false
        });
        let e = simulate(&model, &sc, &RunOptions::default(), &mut counted).unwrap_err();
        let t = counted.inner;
        assert!(
            samples > 100 && samples < 3001,
            "stopped after {samples} samples"
        );
        let msg = e.to_string();
        assert!(msg.starts_with(&format!("cannot write {shown}: ")), "{msg}");
        assert!(msg.contains("os error 28") && !msg.contains('\n'), "{msg}");
        assert!(
            staging.working(SIGNALS_PARTIAL).exists(),
            "the partial file is in staging"
        );
        assert!(!staging.path(OutFile::SignalsCsv).exists());
        drop(t);
        drop(staging);
        assert!(!dest.exists(), "no output folder");
        let left: Vec<_> = fs::read_dir(&d)
            .unwrap()
            .flatten()
            .map(|e| e.file_name())
            .collect();
        assert!(left.is_empty(), "left behind: {left:?}");
        fs::remove_dir_all(&d).ok();
    }

    #[test]
    fn the_guard_knows_every_registered_file_and_no_other() {
        let names: Vec<&str> = OutFile::ALL.iter().map(|f| f.name()).collect();
        for (i, n) in names.iter().enumerate() {
            assert!(is_output_file(n), "{n}");
            assert_eq!(OutFile::named(n), Some(OutFile::ALL[i]));
            assert!(!names[i + 1..].contains(n), "{n} registered twice");
        }
        for n in crate::plots::FIGURE_NAMES {
            assert!(is_output_file(&format!("{n}.png")) && is_output_file(&format!("{n}.svg")));
        }
        let d = std::env::temp_dir().join(format!("atsim-registry-{}", std::process::id()));
        let staging = Staging::new(&d.join("out")).unwrap();
        assert!(staging.path_of("shift_map.png").is_ok());
        assert!(staging.path_of("notes.txt").is_err());
        assert!(!is_output_file(SIGNALS_PARTIAL));
        drop(staging);
        fs::remove_dir_all(&d).ok();
    }

    #[test]
    fn a_signals_file_too_big_is_refused_with_its_estimate() {
        assert!(check_csv_size(1369.0, 0.1).is_ok());
        let e = check_csv_size(30.0, 1e-6).unwrap_err().to_string();
        assert_eq!(
            e,
            "--sample-period = 0.000001 over 30 s: 3.000e7 rows, about 16.2 GB of signals.csv, more than the limit of 8.6 GB"
        );
    }

    #[test]
    fn non_finite_results_are_refused() {
        use super::refuse_non_finite as r;
        assert!(r("fuel 6.80 L/100 km, always[5,inf] rpm < 9000, information\n").is_ok());
        assert!(r("fuel NaN L/100 km\n").is_err());
        assert!(r("speed: inf km/h").is_err());
        assert!(r("x = -inf\n").is_err());
        assert!(r("{\"robustness\": \"inf\"}").is_err());
    }
}
