//! `atsim._native`: the Python bindings of the atsim library (pyo3 + numpy), wrapped by the
//! pure-Python package `atsim` (`python/atsim/`).
//!
//! Thin over the library: every rule, number and message is the library's. This module turns
//! Python values into library inputs (vehicle overrides and scenario dicts into TOML values,
//! arrays into vectors), runs the library with the GIL released and turns the results into
//! numpy arrays and dicts.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{mpsc, Arc, OnceLock};
use std::time::{Duration, Instant};

use atsim::analysis::stl::{Formula, BUILTIN_NAMES};
use atsim::analysis::trace::Trace;
use atsim::falsify::{
    benchmark_scenario, campaign, falsify, Campaign, InputSpace, Instance, ParallelMap, Problem,
    SearchSettings, Trial, SAMPLE_PERIOD_S,
};
use atsim::scenario::cycle::{Cycle, BUILTIN};
use atsim::scenario::{maneuver, Interpolation, Scenario, MANEUVERS};
use atsim::simulation::{
    simulate, simulate_cycle, Flow, MemoryRecorder, Model, RunOptions, Sample, ShiftEvent, Sink,
    SinkError, SAMPLE_COLUMNS,
};
use atsim::summary::{RunSummary, COUNT_FIGURES};
use atsim::units::{MPS_PER_MPH, NM_PER_LBF_FT};
use atsim::{preset, VehicleConfig};
use numpy::{IntoPyArray, PyArray1, PyReadonlyArray1};
use pyo3::create_exception;
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyInt, PyList, PyString, PyTuple};
use rayon::prelude::*;

create_exception!(
    atsim,
    AtsimError,
    PyValueError,
    "Base class of every atsim error (a ValueError); the message is the CLI's one-line error."
);
create_exception!(
    atsim,
    ParameterError,
    AtsimError,
    "A vehicle parameter, override, preset name or option broke a rule (names the key path, the value and the rule)."
);
create_exception!(
    atsim,
    ScenarioError,
    AtsimError,
    "A manoeuvre, scenario, cycle or input signal broke a rule."
);
create_exception!(
    atsim,
    SimulationError,
    AtsimError,
    "A run failed (the integrator could not continue)."
);
create_exception!(
    atsim,
    RequirementError,
    AtsimError,
    "An STL requirement could not be parsed or evaluated on the trace."
);

fn param_err(e: impl std::fmt::Display) -> PyErr {
    ParameterError::new_err(e.to_string())
}
fn scenario_err(e: impl std::fmt::Display) -> PyErr {
    ScenarioError::new_err(e.to_string())
}
fn requirement_err(e: impl std::fmt::Display) -> PyErr {
    RequirementError::new_err(e.to_string())
}

fn names<'a>(it: impl Iterator<Item = &'a str>) -> String {
    it.collect::<Vec<_>>().join(", ")
}

/// `flag = v: must be a finite number greater than 0`, as the CLI says it.
fn check_positive(flag: &str, v: f64) -> PyResult<()> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(param_err(format!(
            "{flag} = {v}: must be a finite number greater than 0"
        )))
    }
}

/// A Python value as a TOML value: bool, int, float, str, sequences (lists, tuples, numpy
/// arrays) and dicts with string keys.
fn to_toml(v: &Bound<'_, PyAny>, what: &str) -> PyResult<toml::Value> {
    if v.is_instance_of::<PyBool>() {
        return Ok(toml::Value::Boolean(v.extract()?));
    }
    if v.is_instance_of::<PyInt>() {
        return match v.extract::<i64>() {
            Ok(i) => Ok(toml::Value::Integer(i)),
            Err(_) => Err(param_err(format!("{what} = {v}: integer out of range"))),
        };
    }
    if v.is_instance_of::<PyFloat>() {
        return Ok(toml::Value::Float(v.extract()?));
    }
    if v.is_instance_of::<PyString>() {
        return Ok(toml::Value::String(v.extract()?));
    }
    if let Ok(d) = v.cast::<PyDict>() {
        let mut t = toml::Table::new();
        for (k, x) in d.iter() {
            let k: String = k.extract().map_err(|_| {
                param_err(format!(
                    "{what}: keys must be strings, not {}",
                    k.repr().map_or_else(|_| "?".into(), |r| r.to_string())
                ))
            })?;
            let inner = format!("{what}.{k}");
            t.insert(k, to_toml(&x, &inner)?);
        }
        return Ok(toml::Value::Table(t));
    }
    // numpy scalars and arrays.
    if v.hasattr("tolist")? {
        let l = v.call_method0("tolist")?;
        if !l.is(v) {
            return to_toml(&l, what);
        }
    }
    if v.is_instance_of::<PyList>() || v.is_instance_of::<PyTuple>() {
        let mut a = Vec::new();
        for (i, x) in v.try_iter()?.enumerate() {
            a.push(to_toml(&x?, &format!("{what}[{i}]"))?);
        }
        return Ok(toml::Value::Array(a));
    }
    let type_name = v.get_type().name()?.to_string();
    Err(param_err(format!(
        "{what} = {}: a {type_name} cannot be a vehicle or scenario value (numbers, strings, booleans, lists and dicts only)",
        v.repr()?
    )))
}

/// A car: a validated vehicle configuration and its model.
#[pyclass(module = "atsim._native", frozen, name = "Vehicle")]
#[derive(Clone)]
struct PyVehicle {
    model: Arc<Model>,
    /// The preset it is, unmodified (its `to_toml` carries the preset's notes).
    preset: Option<&'static str>,
}

impl PyVehicle {
    fn new(config: VehicleConfig, preset: Option<&'static str>) -> PyResult<Self> {
        let name = config.name.clone();
        let model = Model::new(config).map_err(|e| param_err(format!("preset '{name}': {e}")))?;
        Ok(PyVehicle {
            model: Arc::new(model),
            preset,
        })
    }

    fn config(&self) -> &VehicleConfig {
        self.model.config()
    }
}

/// The largest input file read (as the CLI's limit).
const MAX_INPUT_BYTES: u64 = 128 << 20;

/// The text of the file `path` (`what`: "vehicle", "scenario"): a FIFO, a device or a folder is
/// refused before it is opened (reading one could block for ever), and so is a file over
/// [`MAX_INPUT_BYTES`]; `err` makes the error of the right class.
fn read_file(path: &Path, what: &str, err: fn(String) -> PyErr) -> PyResult<String> {
    read_file_text(path, what).map_err(err)
}

/// [`read_file`] with the reason as text.
fn read_file_text(path: &Path, what: &str) -> Result<String, String> {
    let shown = path.display();
    let meta =
        std::fs::metadata(path).map_err(|e| format!("cannot read {what} file '{shown}': {e}"))?;
    if !meta.is_file() {
        return Err(format!(
            "cannot read {what} file '{shown}': not a regular file (a folder, FIFO or device)"
        ));
    }
    if meta.len() > MAX_INPUT_BYTES {
        return Err(format!(
            "{what} file '{shown}': {} bytes, more than the limit of {MAX_INPUT_BYTES} bytes",
            meta.len()
        ));
    }
    std::fs::read_to_string(path).map_err(|e| format!("cannot read {what} file '{shown}': {e}"))
}

/// Reads `path_or_text`: a path (`str` naming an existing file, or `os.PathLike`) or TOML text;
/// returns the text, its name in errors and the file's path (`None` for text).
fn path_or_text(
    v: &Bound<'_, PyAny>,
    what: &str,
    err: fn(String) -> PyErr,
) -> PyResult<(String, String, Option<PathBuf>)> {
    let os = v.py().import("os")?;
    let is_pathlike = v.is_instance(&os.getattr("PathLike")?)?;
    let s: String = if is_pathlike {
        os.call_method1("fspath", (v,))?.extract()?
    } else {
        v.extract().map_err(|_| {
            err(format!(
                "{what}: expected a path or TOML text, got {}",
                v.repr().map_or_else(|_| "?".into(), |r| r.to_string())
            ))
        })?
    };
    let looks_like_text = s.contains('\n') || s.contains('=') || s.contains('[');
    if is_pathlike || !looks_like_text {
        let text = read_file(Path::new(&s), what, err)?;
        return Ok((text, s.clone(), Some(PathBuf::from(s))));
    }
    Ok((s, format!("<{what} string>"), None))
}

/// The files a vehicle file's bases name, read as every input is ([`read_file`]).
struct Files;

impl atsim::config::BaseFiles for Files {
    fn identity(&self, path: &Path) -> PathBuf {
        std::fs::canonicalize(path).unwrap_or_else(|_| path.to_path_buf())
    }

    fn read(&mut self, path: &Path) -> Result<String, String> {
        read_file_text(path, "vehicle")
    }
}

#[pymethods]
impl PyVehicle {
    /// The built-in car `name` (`seed`, `sldemo`, `compact`; see `atsim.presets()`).
    #[staticmethod]
    fn preset(name: &Bound<'_, PyAny>) -> PyResult<Self> {
        let name: String = name.extract().map_err(|_| {
            let shown = name.repr().map_or_else(|_| "?".into(), |r| r.to_string());
            let kind = name
                .get_type()
                .name()
                .map_or_else(|_| "?".into(), |n| n.to_string());
            PyTypeError::new_err(format!(
                "name = {shown}: must be a preset name, a str (got {kind})"
            ))
        })?;
        let name = name.as_str();
        let info = preset::PRESETS.iter().find(|p| p.name == name);
        match (info, preset::by_name(name)) {
            (Some(info), Some(c)) => PyVehicle::new(c, Some(info.name)),
            _ => Err(param_err(format!(
                "unknown preset '{name}'; valid presets: {}",
                names(preset::PRESETS.iter().map(|p| p.name))
            ))),
        }
    }

    /// A vehicle file (TOML, as `atsim preset show` prints): a path or the text itself, read
    /// and validated as `atsim run --vehicle` reads it (`base = "compact"` or
    /// `base = "other.toml"`, relative to the file, extends a preset or another file).
    #[staticmethod]
    fn from_toml(path_or_text: &Bound<'_, PyAny>) -> PyResult<Self> {
        let (text, source, path) = self::path_or_text(path_or_text, "vehicle", param_err)?;
        let c = atsim::config::resolve_vehicle(&text, &source, path.as_deref(), &mut Files)
            .map_err(|e| param_err(e.to_string()))?;
        PyVehicle::new(c, None)
    }

    /// The car as a vehicle file (TOML); it reads back bit for bit.
    fn to_toml(&self) -> String {
        self.config()
            .to_toml(self.preset.map_or(&[][..], preset::notes))
    }

    /// A copy with parameters replaced: `{"vehicle.mass_kg": 1450, "gearbox.ratios[1]": 2.1}`,
    /// the vehicle file's key paths, validated exactly as the file is.
    fn with_params(&self, params: &Bound<'_, PyDict>) -> PyResult<Self> {
        let mut overrides = Vec::with_capacity(params.len());
        for (k, v) in params.iter() {
            let k: String = k.extract().map_err(|_| {
                param_err(format!(
                    "with_params: keys must be key-path strings, not {}",
                    k.repr().map_or_else(|_| "?".into(), |r| r.to_string())
                ))
            })?;
            let value = to_toml(&v, &k)?;
            overrides.push((k, value));
        }
        let c = self
            .config()
            .with_overrides(&overrides)
            .map_err(param_err)?;
        PyVehicle::new(c, None)
    }

    /// The car's name.
    #[getter]
    fn name(&self) -> String {
        self.config().name.clone()
    }

    /// Every parameter as nested dicts (the vehicle file's tables).
    fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        pythonize::pythonize(py, self.config()).map_err(|e| AtsimError::new_err(e.to_string()))
    }

    fn __eq__(&self, other: &Bound<'_, PyAny>) -> bool {
        other
            .cast::<PyVehicle>()
            .is_ok_and(|o| o.get().config() == self.config())
    }

    fn __repr__(&self) -> String {
        format!("Vehicle('{}')", self.config().name)
    }

    fn __reduce__<'py>(slf: &Bound<'py, Self>) -> PyResult<(Bound<'py, PyAny>, (String,))> {
        let f = slf.get_type().getattr("from_toml")?;
        Ok((f, (slf.get().to_toml(),)))
    }
}

/// What one run drives: a scenario (manoeuvre, file, text, dict) or a cycle.
#[derive(Clone)]
enum Drive {
    Scenario(Scenario),
    Cycle(Cycle),
}

/// One prepared run: car, inputs, options, names.
#[pyclass(module = "atsim._native", frozen, name = "Job")]
#[derive(Clone)]
struct Job {
    model: Arc<Model>,
    drive: Drive,
    opts: RunOptions,
    preset_name: String,
    maneuver_name: String,
}

fn read_cycle_spec(v: &Bound<'_, PyAny>) -> PyResult<Cycle> {
    if let Ok(spec) = v.extract::<String>() {
        if let Some(c) = Cycle::builtin(&spec) {
            return Ok(c);
        }
        let p = Path::new(&spec);
        if !p.exists() && !spec.ends_with(".csv") {
            return Err(scenario_err(format!(
                "unknown cycle '{spec}'; valid cycles: {} (or a CSV file time_s,speed_mps[,grade_pct])",
                names(BUILTIN.iter().map(|c| c.name))
            )));
        }
        let text = read_file(p, "cycle", scenario_err)?;
        return Cycle::from_csv_str(&text, &spec).map_err(scenario_err);
    }
    // A (time_s, speed_mps) pair of arrays: read as the CSV text of those numbers, so every
    // rule of a cycle file applies.
    let pair = v.cast::<PyTuple>().ok().filter(|t| t.len() == 2);
    let Some(pair) = pair else {
        return Err(scenario_err(
            "cycle: expected a name, a CSV path or a (time_s, speed_mps) pair of arrays",
        ));
    };
    let t: Vec<f64> = float_vec(&pair.get_item(0)?, "cycle time_s")?;
    let s: Vec<f64> = float_vec(&pair.get_item(1)?, "cycle speed_mps")?;
    if t.len() != s.len() {
        return Err(scenario_err(format!(
            "cycle: time_s has {} samples but speed_mps has {}",
            t.len(),
            s.len()
        )));
    }
    let mut csv = String::from("time_s,speed_mps\n");
    for (a, b) in t.iter().zip(&s) {
        csv.push_str(&format!("{a},{b}\n"));
    }
    Cycle::from_csv_str(&csv, "cycle").map_err(|e| scenario_err(array_cycle_error(e)))
}

/// A cycle file's error for the CSV text made of a pair of arrays, said of the arrays: the
/// sample on line `n` (after the header) is index `n - 2`, so `cycle:4:1: time_s = 2: ...`
/// becomes `cycle: time_s[2] = 2: ...`.
fn array_cycle_error(e: atsim::error::FileError) -> String {
    match e {
        atsim::error::FileError::Syntax { line, message, .. } => {
            let i = line.saturating_sub(2);
            match message.split_once(" = ") {
                Some((field, rest)) if !field.contains(' ') => {
                    format!("cycle: {field}[{i}] = {rest}")
                }
                _ => format!("cycle: index {i} of the arrays: {message}"),
            }
        }
        e => e.to_string(),
    }
}

fn float_vec(v: &Bound<'_, PyAny>, what: &str) -> PyResult<Vec<f64>> {
    let np = v.py().import("numpy")?;
    let a = np
        .call_method1("asarray", (v, "float64"))
        .map_err(|e| scenario_err(format!("{what}: not an array of numbers ({e})")))?;
    let ndim: usize = a.getattr("ndim")?.extract()?;
    if ndim != 1 {
        let shape = a.getattr("shape")?.repr()?.to_string();
        return Err(scenario_err(format!(
            "{what}: must be one-dimensional, has shape {shape}"
        )));
    }
    let a: PyReadonlyArray1<'_, f64> = a.extract()?;
    Ok(a.as_array().to_vec())
}

fn read_scenario_spec(v: &Bound<'_, PyAny>) -> PyResult<(Scenario, String)> {
    if let Ok(d) = v.cast::<PyDict>() {
        let value = to_toml(d.as_any(), "scenario")?;
        let text = toml::to_string(&value).map_err(scenario_err)?;
        // The text is made here: a line in it means nothing to the caller.
        let s = Scenario::from_toml_str(&text, "scenario").map_err(|e| match e {
            atsim::error::FileError::Invalid {
                source_name, error, ..
            } => scenario_err(atsim::error::FileError::Invalid {
                source_name,
                position: None,
                error,
            }),
            e => scenario_err(e),
        })?;
        return Ok((s, "scenario".into()));
    }
    let (text, source, _) = path_or_text(v, "scenario", scenario_err)?;
    let s = Scenario::from_toml_str(&text, &source).map_err(scenario_err)?;
    Ok((s, source))
}

/// Prepares one run as `atsim run` selects it (default: manoeuvre `passing`).
#[pyfunction]
#[pyo3(signature = (vehicle, maneuver=None, scenario=None, cycle=None, duration=None, sample_period=0.01))]
fn prepare(
    vehicle: &Bound<'_, PyAny>,
    maneuver: Option<String>,
    scenario: Option<&Bound<'_, PyAny>>,
    cycle: Option<&Bound<'_, PyAny>>,
    duration: Option<f64>,
    sample_period: f64,
) -> PyResult<Job> {
    let v = match vehicle.cast::<PyVehicle>() {
        Ok(v) => v.get().clone(),
        Err(_) => match vehicle.extract::<String>() {
            Ok(_) => PyVehicle::preset(vehicle)?,
            Err(_) => {
                return Err(param_err(format!(
                    "vehicle: expected an atsim.Vehicle or a preset name, got {}",
                    vehicle.repr()?
                )))
            }
        },
    };
    check_positive("sample_period", sample_period)?;
    if let Some(d) = duration {
        check_positive("duration", d)?;
    }
    let given = [maneuver.is_some(), scenario.is_some(), cycle.is_some()];
    if given.iter().filter(|g| **g).count() > 1 {
        return Err(param_err(
            "give at most one of maneuver, scenario and cycle",
        ));
    }
    let (drive, maneuver_name) = if let Some(c) = cycle {
        let c = read_cycle_spec(c)?;
        let name = c.name.clone();
        (Drive::Cycle(c), name)
    } else if let Some(s) = scenario {
        let (mut s, name) = read_scenario_spec(s)?;
        if let Some(d) = duration {
            s.duration_s = d;
        }
        (Drive::Scenario(s), name)
    } else {
        let name = maneuver.unwrap_or_else(|| "passing".into());
        let mut s = self::maneuver(&name).ok_or_else(|| {
            scenario_err(format!(
                "unknown maneuver '{name}'; valid maneuvers: {}",
                names(MANEUVERS.iter().map(|m| m.name))
            ))
        })?;
        if let Some(d) = duration {
            s.duration_s = d;
        }
        (Drive::Scenario(s), name)
    };
    let opts = RunOptions {
        sample_period_s: sample_period,
        duration_s: match drive {
            Drive::Cycle(_) => duration,
            Drive::Scenario(_) => None,
        },
    };
    Ok(Job {
        preset_name: v
            .preset
            .map_or_else(|| v.config().name.clone(), str::to_string),
        model: v.model,
        drive,
        opts,
        maneuver_name,
    })
}

#[pymethods]
impl Job {
    fn __repr__(&self) -> String {
        format!("Job('{}', '{}')", self.preset_name, self.maneuver_name)
    }
}

/// A finished run: its samples, shifts and summary.
#[pyclass(module = "atsim._native", frozen, name = "RunData")]
struct RunData {
    rec: MemoryRecorder,
    summary: RunSummary,
}

/// Samples between two looks at whether a run is to stop ([`Stoppable`]).
const STOP_CHECK_SAMPLES: u32 = 64;

/// The error of a run, a car or a batch that an interrupt stopped.
const INTERRUPTED: &str = "interrupted";

/// A sink that keeps a run's samples in `rec` and ends the run once `stop()` is true (asked every
/// [`STOP_CHECK_SAMPLES`] samples): the user's interrupt or a cancelled batch.
struct Stoppable<'a, F> {
    rec: &'a mut MemoryRecorder,
    samples: u32,
    stop: F,
}

impl<F: FnMut() -> bool> Sink for Stoppable<'_, F> {
    fn begin(&mut self, samples: usize) {
        Sink::begin(self.rec, samples);
    }

    fn sample(&mut self, s: &Sample) -> Result<Flow, SinkError> {
        self.samples = self.samples.wrapping_add(1);
        if self.samples.is_multiple_of(STOP_CHECK_SAMPLES) && (self.stop)() {
            return Err(SinkError(INTERRUPTED.into()));
        }
        Sink::sample(self.rec, s)
    }

    fn shift(&mut self, e: &ShiftEvent) -> Result<(), SinkError> {
        Sink::shift(self.rec, e)
    }
}

/// Whether this is Python's main thread (the one its signal handlers run on); false when that
/// cannot be told.
fn on_main_thread(py: Python<'_>) -> bool {
    (|| -> PyResult<bool> {
        let threading = py.import("threading")?;
        let main = threading.call_method0("main_thread")?;
        let current = threading.call_method0("current_thread")?;
        Ok(main.is(&current))
    })()
    .unwrap_or(false)
}

/// The user's interrupt (Ctrl-C) if one arrived since the last look: Python's pending signal
/// handlers run, with the GIL for a moment (on Python's main thread; elsewhere none arrives).
fn pending_interrupt() -> Option<PyErr> {
    Python::attach(|py| py.check_signals()).err()
}

/// How often a thread waiting for Rust work looks for the user's interrupt (Ctrl-C).
const SIGNAL_POLL: Duration = Duration::from_millis(50);

/// Runs `work` on a helper thread while this one, Python's main thread, the GIL released,
/// looks for the user's interrupt every [`SIGNAL_POLL`] ([`pending_interrupt`]; called from
/// another thread, where Python delivers no signal, `work` runs on that thread): on an
/// interrupt, `cancel` is set, the work is waited for (it stops at its next look at `cancel`:
/// between runs, at a run's sample, between a search's simulations) and the interrupt
/// (`KeyboardInterrupt`) is raised. So Ctrl-C stops a long batch, fleet or falsification in a
/// notebook or a shell.
fn interruptible<T: Send>(
    py: Python<'_>,
    work: impl FnOnce(&AtomicBool) -> T + Send,
) -> PyResult<T> {
    if !on_main_thread(py) {
        // No signal reaches this thread: the work runs here.
        let never = AtomicBool::new(false);
        return Ok(py.detach(|| work(&never)));
    }
    let cancel = AtomicBool::new(false);
    let mut interrupt = None;
    let out = py.detach(|| {
        std::thread::scope(|scope| {
            let (tx, rx) = mpsc::channel();
            let cancel = &cancel;
            let worker = scope.spawn(move || {
                // The receiver waits until this is sent (or the sender dropped by a panic).
                let _ = tx.send(work(cancel));
            });
            loop {
                match rx.recv_timeout(SIGNAL_POLL) {
                    Ok(out) => return out,
                    // The work panicked: its panic goes on here.
                    Err(mpsc::RecvTimeoutError::Disconnected) => match worker.join() {
                        Err(panic) => std::panic::resume_unwind(panic),
                        Ok(()) => unreachable!("the work ended without sending its result"),
                    },
                    Err(mpsc::RecvTimeoutError::Timeout) if interrupt.is_none() => {
                        if let Some(e) = pending_interrupt() {
                            cancel.store(true, Ordering::Relaxed);
                            interrupt = Some(e);
                        }
                    }
                    Err(mpsc::RecvTimeoutError::Timeout) => {}
                }
            }
        })
    });
    match interrupt {
        Some(e) => Err(e),
        None => Ok(out),
    }
}

impl Job {
    /// The run, ended early (an error) once `stop()` is true.
    fn run_until(&self, stop: impl FnMut() -> bool) -> Result<RunData, String> {
        let mut rec = MemoryRecorder::default();
        let mut sink = Stoppable {
            rec: &mut rec,
            samples: 0,
            stop,
        };
        let start = Instant::now();
        let r = match &self.drive {
            Drive::Scenario(s) => simulate(&self.model, s, &self.opts, &mut sink),
            Drive::Cycle(c) => simulate_cycle(&self.model, c, &self.opts, &mut sink),
        }
        .map_err(|e| e.to_string())?;
        let wall = start.elapsed().as_secs_f64();
        let summary = RunSummary::new(
            &self.preset_name,
            &self.maneuver_name,
            self.opts.sample_period_s,
            &r,
            wall,
        );
        Ok(RunData { rec, summary })
    }

    /// The run, ended early once `cancel` is set.
    fn run(&self, cancel: &AtomicBool) -> Result<RunData, String> {
        if cancel.load(Ordering::Relaxed) {
            return Err(INTERRUPTED.into());
        }
        self.run_until(|| cancel.load(Ordering::Relaxed))
    }
}

fn run_error(e: String) -> PyErr {
    if e.starts_with("integration failed") {
        SimulationError::new_err(e)
    } else {
        ScenarioError::new_err(e)
    }
}

#[pymethods]
impl RunData {
    /// The `signals.csv` columns as numpy arrays, from the library's signal table (its whole
    /// numbers, `gear`, `lockup_locked` and `shift_phase`, as integers).
    fn signals<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        let s = &self.rec.samples;
        for c in SAMPLE_COLUMNS {
            if c.integer {
                let v: Vec<i64> = s.iter().map(|x| (c.get)(x) as i64).collect();
                d.set_item(c.name, v.into_pyarray(py))?;
            } else {
                let v: Vec<f64> = s.iter().map(c.get).collect();
                d.set_item(c.name, v.into_pyarray(py))?;
            }
        }
        Ok(d)
    }

    /// The `shifts.csv` columns as numpy arrays.
    fn shifts<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        let e = &self.rec.shifts;
        let f = |g: fn(&atsim::simulation::ShiftEvent) -> f64| {
            e.iter().map(g).collect::<Vec<_>>().into_pyarray(py)
        };
        d.set_item("time_s", f(|x| x.time_s))?;
        d.set_item(
            "from_gear",
            e.iter()
                .map(|x| x.from_gear as i64)
                .collect::<Vec<_>>()
                .into_pyarray(py),
        )?;
        d.set_item(
            "to_gear",
            e.iter()
                .map(|x| x.to_gear as i64)
                .collect::<Vec<_>>()
                .into_pyarray(py),
        )?;
        d.set_item("vehicle_speed_mps", f(|x| x.vehicle_speed_mps))?;
        d.set_item("throttle_pct", f(|x| x.throttle_pct))?;
        d.set_item("duration_s", f(|x| x.duration_s))?;
        d.set_item("clutch_energy_j", f(|x| x.clutch_energy_j))?;
        d.set_item("peak_jerk_mps3", f(|x| x.peak_jerk_mps3))?;
        Ok(d)
    }

    /// The `summary.json` content (without the `outputs` list: nothing was written).
    fn summary<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let d = pythonize::pythonize(py, &self.summary)
            .map_err(|e| AtsimError::new_err(e.to_string()))?;
        if let Ok(d) = d.cast::<PyDict>() {
            d.del_item("outputs")?;
        }
        Ok(d)
    }

    /// The summary's figures, flat: `{"shift_count": 5, "energy.residual_rel": ..., ...}`; the
    /// counts (`COUNT_FIGURES`) are ints, the rest floats.
    fn figures<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        figures_dict(py, self.summary.figures())
    }
}

/// `figures` as a dict: the counts of [`atsim::summary::COUNT_FIGURES`] as ints (exact: they
/// are whole numbers), the rest as floats.
fn figures_dict(py: Python<'_>, figures: Vec<(String, f64)>) -> PyResult<Bound<'_, PyDict>> {
    let d = PyDict::new(py);
    for (k, v) in figures {
        if COUNT_FIGURES.contains(&k.as_str()) {
            d.set_item(k, v as i64)?;
        } else {
            d.set_item(k, v)?;
        }
    }
    Ok(d)
}

/// The most threads a pool may have.
const MAX_THREADS: i64 = 1024;

/// A rayon pool of `threads` threads (all cores when `None`); `name` is the argument's.
fn pool(name: &str, threads: Option<i64>) -> PyResult<rayon::ThreadPool> {
    let n = match threads {
        None => 0,
        Some(n) if (1..=MAX_THREADS).contains(&n) => n as usize,
        Some(n) => {
            return Err(param_err(format!(
                "{name} = {n}: must be at least 1 and at most {MAX_THREADS}"
            )))
        }
    };
    rayon::ThreadPoolBuilder::new()
        .num_threads(n)
        .build()
        .map_err(|e| param_err(format!("{name} = {n}: cannot start the threads ({e})")))
}

/// Runs one prepared job (GIL released).
#[pyfunction]
fn run_job(py: Python<'_>, job: &Bound<'_, Job>) -> PyResult<RunData> {
    let job = job.get().clone();
    // The run is on this thread: on Python's main thread it looks for the user's interrupt
    // itself (with the GIL for a moment every few samples); on another thread, where Python
    // delivers no signal, it does not (it would only wait for the GIL).
    let main = on_main_thread(py);
    let mut interrupt = None;
    let r = py.detach(|| {
        job.run_until(|| {
            // (The run ends at the first true: `interrupt` is then not looked at again.)
            if main {
                interrupt = pending_interrupt();
            }
            interrupt.is_some()
        })
    });
    match interrupt {
        Some(e) => Err(e),
        None => r.map_err(run_error),
    }
}

/// Runs prepared jobs in parallel in Rust (GIL released); each entry is a `RunData` or the
/// exception of that job.
#[pyfunction]
#[pyo3(signature = (jobs, threads=None))]
fn run_jobs(
    py: Python<'_>,
    jobs: Vec<Bound<'_, Job>>,
    threads: Option<i64>,
) -> PyResult<Vec<Py<PyAny>>> {
    let jobs: Vec<Job> = jobs.iter().map(|j| j.get().clone()).collect();
    let pool = pool("threads", threads)?;
    let results: Vec<Result<RunData, String>> = interruptible(py, |cancel| {
        pool.install(|| jobs.par_iter().map(|j| j.run(cancel)).collect())
    })?;
    results
        .into_iter()
        .map(|r| match r {
            Ok(d) => Ok(Bound::new(py, d)?.into_any().unbind()),
            Err(e) => Ok(run_error(e).into_value(py).into_any()),
        })
        .collect()
}

/// One (variant, case) cell of a sweep: its figures or its error.
type Cell = Result<Vec<(String, f64)>, String>;

/// A sweep row as Python sees it: `(figures, None)` or `(None, error)`.
type Row<'py> = (Option<Bound<'py, PyDict>>, Option<String>);

/// `(name, description)` pairs.
type Catalogue = Vec<(&'static str, &'static str)>;

/// Runs a chunk of a sweep: for each `(variant overrides, case index)` pair, the car `base`
/// with the overrides through case `cases[i]`; one row each, a failure as its message.
#[pyfunction]
#[pyo3(signature = (base, pairs, cases, threads=None))]
fn sweep_chunk<'py>(
    py: Python<'py>,
    base: &Bound<'py, PyVehicle>,
    pairs: Vec<(Bound<'py, PyDict>, usize)>,
    cases: Vec<Bound<'py, PyDict>>,
    threads: Option<i64>,
) -> PyResult<Vec<Row<'py>>> {
    let base = base.get();
    // Prepare under the GIL (conversion of Python values), run without it.
    let mut prepared: Vec<Result<Job, String>> = Vec::with_capacity(pairs.len());
    for (overrides, case) in &pairs {
        let job = (|| -> PyResult<Job> {
            let v = if overrides.is_empty() {
                base.clone()
            } else {
                base.with_params(overrides)?
            };
            let v = Bound::new(py, v)?;
            let c = cases
                .get(*case)
                .ok_or_else(|| param_err(format!("case index {case} out of range")))?;
            let get = |k: &str| c.get_item(k);
            prepare(
                v.as_any(),
                get("maneuver")?.map(|m| m.extract()).transpose()?,
                get("scenario")?.as_ref(),
                get("cycle")?.as_ref(),
                get("duration")?.map(|m| m.extract()).transpose()?,
                get("sample_period")?.map_or(Ok(0.01), |m| m.extract())?,
            )
        })();
        prepared.push(job.map_err(|e| e.value(py).to_string()));
    }
    let pool = pool("threads", threads)?;
    let cells: Vec<Cell> = interruptible(py, |cancel| {
        pool.install(|| {
            prepared
                .par_iter()
                .map(|j| match j {
                    Ok(j) => j.run(cancel).map(|d| d.summary.figures()),
                    Err(e) => Err(e.clone()),
                })
                .collect()
        })
    })?;
    cells
        .into_iter()
        .map(|c| match c {
            Ok(figs) => Ok((Some(figures_dict(py, figs)?), None)),
            Err(e) => Ok((None, Some(e))),
        })
        .collect()
}

/// The cycle model named `model` (`dynamic` or `quasi-static`).
fn cycle_model(model: &str) -> PyResult<atsim::quasi::CycleModel> {
    match model {
        "dynamic" => Ok(atsim::quasi::CycleModel::Dynamic),
        "quasi-static" => Ok(atsim::quasi::CycleModel::QuasiStatic),
        _ => Err(param_err(format!(
            "model = '{model}': must be dynamic or quasi-static"
        ))),
    }
}

/// The cars of an EPA Test Car List (`name` labels the error of a file without a required
/// column).
fn fleet_cars(
    text: &str,
    name: &str,
) -> PyResult<(Vec<atsim::fleet::FleetCar>, Vec<atsim::fleet::Skipped>)> {
    atsim::fleet::read_test_car_list(text).map_err(|e| param_err(format!("{name}: {e}")))
}

/// The number of cars of a Test Car List that are modelled (the others are skipped).
#[pyfunction]
fn fleet_count(text: &str, name: &str) -> PyResult<usize> {
    Ok(fleet_cars(text, name)?.0.len())
}

/// One prediction: (city, highway, bag 1, bag 2, bag 3) mpg and the time outside EPA's speed
/// band (all of it, at full throttle; s), or the error.
type FleetCell = (Option<FleetFigures>, Option<String>);

/// The figures of a [`FleetCell`].
type FleetFigures = (f64, f64, f64, f64, f64, f64, f64);

/// Predicts the cars `indices` (of the modelled cars) of a Test Car List with `model`, on
/// `threads` Rust threads with the GIL released.
#[pyfunction]
#[pyo3(signature = (text, indices, model, threads=None))]
fn fleet_chunk(
    py: Python<'_>,
    text: &str,
    indices: Vec<usize>,
    model: &str,
    threads: Option<i64>,
) -> PyResult<Vec<FleetCell>> {
    let model = cycle_model(model)?;
    let (cars, _) = fleet_cars(text, "Test Car List")?;
    if let Some(i) = indices.iter().find(|&&i| i >= cars.len()) {
        return Err(param_err(format!(
            "car index {i}: the file has {} modelled cars",
            cars.len()
        )));
    }
    let pool = pool("threads", threads)?;
    let rules = atsim::spec::Rules::default();
    let out = interruptible(py, |cancel| {
        pool.install(|| {
            indices
                .par_iter()
                .map(|&i| {
                    if cancel.load(Ordering::Relaxed) {
                        return Err(INTERRUPTED.to_string());
                    }
                    atsim::fleet::predict_traced(&cars[i].spec, &rules, model)
                })
                .collect::<Vec<_>>()
        })
    })?;
    Ok(out
        .into_iter()
        .map(|r| match r {
            Ok(d) => (
                Some((
                    d.predicted.city_mpg,
                    d.predicted.highway_mpg,
                    d.predicted.bag_mpg[0],
                    d.predicted.bag_mpg[1],
                    d.predicted.bag_mpg[2],
                    d.time_outside_band_s,
                    d.time_outside_band_full_throttle_s,
                )),
                None,
            ),
            Err(e) => (None, Some(e)),
        })
        .collect())
}

/// The `fleet.csv` rows, the `skipped.csv` rows, the figures of `summary.json` and the band
/// warning.
type FleetTables<'py> = (
    Vec<Bound<'py, PyDict>>,
    Vec<Bound<'py, PyDict>>,
    Bound<'py, PyAny>,
    Option<String>,
);

/// The fleet's tables from the predictions of every modelled car (in file order; each a
/// `(city, highway, bag1, bag2, bag3, time outside band, of it at full throttle)` tuple or an
/// error message): the rows of `fleet.csv`, those of `skipped.csv` (the cars skipped reading the
/// file, then the failed ones), the figures of `summary.json` (`atsim::fleet::summarize` and
/// `cars_outside_band`) and, when cars left EPA's speed band, the warning the CLI prints
/// (`atsim::fleet::band_warning`; `model` as for `fleet_chunk`).
#[pyfunction]
fn fleet_report<'py>(
    py: Python<'py>,
    text: &str,
    name: &str,
    results: Vec<FleetCell>,
    model: &str,
) -> PyResult<FleetTables<'py>> {
    use atsim::fleet::{
        band_warning, cars_outside_band, error_pct, summarize, EpaDrive, Frontend, Predicted,
        Skipped,
    };
    let (cars, mut skipped) = fleet_cars(text, name)?;
    if results.len() != cars.len() {
        return Err(param_err(format!(
            "results: {} predictions for {} cars",
            results.len(),
            cars.len()
        )));
    }
    let mut pairs = Vec::with_capacity(cars.len());
    for (car, r) in cars.iter().zip(results) {
        match r {
            (Some((c, h, b1, b2, b3, band, wot)), _) => pairs.push((
                car,
                EpaDrive {
                    predicted: Predicted {
                        city_mpg: c,
                        highway_mpg: h,
                        bag_mpg: [b1, b2, b3],
                    },
                    time_outside_band_s: band,
                    time_outside_band_full_throttle_s: wot,
                },
            )),
            (None, e) => skipped.push(Skipped {
                test_vehicle_id: car.test_vehicle_id.clone(),
                configuration: car.configuration.clone(),
                make: car.make.clone(),
                model: car.model.clone(),
                reason: format!(
                    "simulation failed: {}",
                    e.unwrap_or_else(|| "no result".into())
                ),
            }),
        }
    }
    let mut rows = Vec::with_capacity(pairs.len());
    for (c, drive) in &pairs {
        let (m, p) = (&c.measured, &drive.predicted);
        let d = PyDict::new(py);
        d.set_item("test_vehicle_id", &c.test_vehicle_id)?;
        d.set_item("configuration", &c.configuration)?;
        d.set_item("make", &c.make)?;
        d.set_item("model", &c.model)?;
        d.set_item("family", &c.family)?;
        d.set_item("vehicle_type", &c.vehicle_type)?;
        d.set_item("displacement_l", c.spec.displacement_l)?;
        d.set_item("rated_hp", c.spec.rated_power_hp)?;
        d.set_item("gears", c.spec.gears)?;
        d.set_item("etw_lb", c.spec.test_weight_lb)?;
        d.set_item("city_mpg", p.city_mpg)?;
        d.set_item("highway_mpg", p.highway_mpg)?;
        d.set_item("city_mpg_measured", m.city_mpg)?;
        d.set_item("highway_mpg_measured", m.highway_mpg)?;
        d.set_item("city_error_pct", error_pct(p.city_mpg, m.city_mpg))?;
        d.set_item("highway_error_pct", error_pct(p.highway_mpg, m.highway_mpg))?;
        for k in 0..3 {
            d.set_item(format!("bag{}_mpg", k + 1), p.bag_mpg[k])?;
        }
        for k in 0..3 {
            d.set_item(format!("bag{}_mpg_measured", k + 1), m.bag_mpg[k])?;
        }
        d.set_item("time_outside_band_s", drive.time_outside_band_s)?;
        d.set_item(
            "time_outside_band_full_throttle_s",
            drive.time_outside_band_full_throttle_s,
        )?;
        d.set_item("measured_note", &m.note)?;
        rows.push(d);
    }
    let mut sk = Vec::with_capacity(skipped.len());
    for s in &skipped {
        let d = PyDict::new(py);
        d.set_item("test_vehicle_id", &s.test_vehicle_id)?;
        d.set_item("configuration", &s.configuration)?;
        d.set_item("make", &s.make)?;
        d.set_item("model", &s.model)?;
        d.set_item("reason", &s.reason)?;
        sk.push(d);
    }
    let predicted: Vec<(&atsim::fleet::FleetCar, Predicted)> =
        pairs.iter().map(|(c, d)| (*c, d.predicted)).collect();
    let summary = pythonize::pythonize(py, &summarize(&predicted))
        .map_err(|e| AtsimError::new_err(e.to_string()))?;
    let outside = cars_outside_band(pairs.iter().map(|(c, d)| (*c, d)));
    let warning = (!outside.is_empty()).then(|| {
        band_warning(
            &outside,
            pairs.len(),
            model == "quasi-static",
            Frontend::Python,
        )
    });
    if let Ok(d) = summary.cast::<PyDict>() {
        let outside =
            pythonize::pythonize(py, &outside).map_err(|e| AtsimError::new_err(e.to_string()))?;
        d.set_item("cars_outside_band", outside)?;
    }
    Ok((rows, sk, summary, warning))
}

/// A trace from a dict of arrays (`time_s` plus named signals).
fn trace_from(time: Vec<f64>, signals: Vec<(String, Vec<f64>)>) -> PyResult<Trace> {
    Trace::new(time, signals)
        .map(Trace::with_benchmark_signals)
        .map_err(|e| requirement_err(format!("trace: {e}")))
}

/// The requirements: built-in names (or `all`) then formulas, named as `atsim check` names them.
fn requirements(builtin: &[String], specs: &[String]) -> PyResult<Vec<(String, Formula)>> {
    let mut out = Vec::new();
    for n in builtin {
        if n.trim().eq_ignore_ascii_case("all") {
            for b in BUILTIN_NAMES {
                out.push((b.to_string(), Formula::builtin(b).map_err(requirement_err)?));
            }
            continue;
        }
        let f = Formula::builtin(n.trim())
            .map_err(|e| requirement_err(format!("requirements: {e}")))?;
        let canonical = BUILTIN_NAMES
            .iter()
            .find(|b| b.eq_ignore_ascii_case(n.trim()))
            .map_or(n.trim().to_string(), |b| b.to_string());
        out.push((canonical, f));
    }
    for (i, text) in specs.iter().enumerate() {
        let f = Formula::parse(text).map_err(|e| requirement_err(format!("spec '{text}': {e}")))?;
        let name = if specs.len() > 1 {
            format!("spec{}", i + 1)
        } else {
            "spec".into()
        };
        out.push((name, f));
    }
    if out.is_empty() {
        return Err(requirement_err(
            "nothing to check: give requirements=[NAMES] or spec=FORMULA",
        ));
    }
    Ok(out)
}

/// How an error names the requirement `name` (`spec`, `requirement AT1`).
fn requirement_label(name: &str) -> String {
    if name.starts_with("spec") {
        "spec".to_string()
    } else {
        format!("requirement {name}")
    }
}

/// Refuses a verdict that rests on an empty window (`atsim check`'s rule and message,
/// `atsim::analysis::stl::empty_window`): `hint` follows "shorten its windows".
fn within_window(
    name: &str,
    f: &Formula,
    robustness: f64,
    what: &str,
    duration_s: f64,
    hint: &str,
) -> PyResult<()> {
    let label = requirement_label(name);
    match atsim::analysis::stl::empty_window(&label, f, robustness, what, duration_s, hint) {
        Some(m) => Err(requirement_err(m)),
        None => Ok(()),
    }
}

/// `atsim falsify`'s rule ([`Problem::empty_window`]): a formula that looks past the inputs'
/// horizon has the same infinite verdict for every input, so it is refused.
fn refuse_empty_window(
    model: &Model,
    formula: &Formula,
    space: &InputSpace,
    name: &str,
) -> PyResult<()> {
    let problem = Problem::new(model, formula, space.clone()).map_err(param_err)?;
    match problem
        .empty_window(&requirement_label(name))
        .map_err(param_err)?
    {
        Some(m) => Err(requirement_err(m)),
        None => Ok(()),
    }
}

/// Evaluates requirements on a trace; one dict per requirement. `what` names the trace in the
/// error for an empty window (`the trace`, or `the run` for a `Run`'s signals).
#[pyfunction]
#[pyo3(signature = (time, signals, requirements, specs, what = "the trace"))]
fn check_trace<'py>(
    py: Python<'py>,
    time: Vec<f64>,
    signals: Vec<(String, Vec<f64>)>,
    requirements: Vec<String>,
    specs: Vec<String>,
    what: &str,
) -> PyResult<Vec<Bound<'py, PyDict>>> {
    let reqs = self::requirements(&requirements, &specs)?;
    use atsim::analysis::stl::SignalSource as _;
    let trace = trace_from(time, signals)?;
    let t = trace.time_s();
    let duration = t[t.len() - 1] - t[0];
    let hint = if what == "the run" {
        " or lengthen the run (duration=)"
    } else {
        ""
    };
    let mut out = Vec::with_capacity(reqs.len());
    for (name, f) in &reqs {
        let rob = f
            .robustness(&trace)
            .map_err(|e| requirement_err(format!("{name}: {e}")))?;
        within_window(name, f, rob.value, what, duration, hint)?;
        let d = PyDict::new(py);
        d.set_item("name", name)?;
        d.set_item("formula", f.to_string())?;
        // `+ 0.0`: a negated zero margin (`not x > 1` at `x = 1`) is 0, not -0.
        d.set_item("robustness", rob.value + 0.0)?;
        d.set_item("holds", rob.holds)?;
        d.set_item(
            "decisive_time_s",
            rob.decisive_time_s
                .is_finite()
                .then_some(rob.decisive_time_s),
        )?;
        out.push(d);
    }
    Ok(out)
}

/// The `sldemo` model, built once.
fn sldemo() -> &'static Model {
    static M: OnceLock<Model> = OnceLock::new();
    // The preset is valid (its own tests say so).
    M.get_or_init(|| Model::new(preset::sldemo()).expect("the sldemo preset is valid"))
}

type BenchmarkArrays<'py> = (
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<f64>>,
);

/// The samples of an input of `benchmark_model`: a float64 numpy array read in place, anything
/// else through `numpy.asarray` (`ScenarioError` when it is not numbers).
fn input_vec(v: &Bound<'_, PyAny>, what: &str) -> PyResult<Vec<f64>> {
    match v.extract::<PyReadonlyArray1<'_, f64>>() {
        Ok(a) => {
            let a = a.as_array();
            Ok(a.as_slice().map_or_else(|| a.to_vec(), <[f64]>::to_vec))
        }
        Err(_) => float_vec(v, what),
    }
}

/// The ARCH-COMP AT benchmark (`sldemo`) as a function of sampled inputs.
#[pyfunction]
#[pyo3(signature = (times, throttle, brake, interpolation="previous"))]
fn benchmark_model<'py>(
    py: Python<'py>,
    times: &Bound<'py, PyAny>,
    throttle: &Bound<'py, PyAny>,
    brake: &Bound<'py, PyAny>,
    interpolation: &str,
) -> PyResult<BenchmarkArrays<'py>> {
    let interp = match interpolation {
        "previous" => Interpolation::Previous,
        "linear" => Interpolation::Linear,
        other => {
            return Err(param_err(format!(
                "interpolation = '{other}': must be \"previous\" or \"linear\""
            )))
        }
    };
    let t = input_vec(times, "times")?;
    let u = input_vec(throttle, "throttle")?;
    let b = input_vec(brake, "brake")?;
    let scenario = benchmark_scenario(&t, &u, &b, interp).map_err(scenario_err)?;
    let start = t[0];
    let model = sldemo();
    let rec = py
        .detach(|| -> Result<BenchmarkRecorder, String> {
            let mut rec = BenchmarkRecorder::default();
            let opts = RunOptions {
                sample_period_s: SAMPLE_PERIOD_S,
                duration_s: None,
            };
            simulate(model, &scenario, &opts, &mut rec).map_err(|e| e.to_string())?;
            Ok(rec)
        })
        .map_err(run_error)?;
    // The samples from times[0] on (the run starts at 0 s, the inputs held before times[0]).
    let tol = 1e-9 * SAMPLE_PERIOD_S;
    let [time, speed_mph, rpm, gear] = rec.into_columns();
    let first = time.partition_point(|&x| x < start - tol);
    // The vectors become the arrays' buffers (no copy); a later start drops the head.
    let arr = |mut v: Vec<f64>| {
        if first > 0 {
            v.drain(..first);
        }
        v.into_pyarray(py)
    };
    Ok((arr(time), arr(speed_mph), arr(rpm), arr(gear)))
}

/// Keeps the benchmark's outputs: `time_s`, `speed_mph`, `rpm`, `gear` (the values
/// `atsim::falsify::sample_value` gives for those names), one row per sample in a vector
/// reserved once for the run's samples.
#[derive(Default)]
struct BenchmarkRecorder {
    rows: Vec<[f64; 4]>,
}

impl BenchmarkRecorder {
    /// The recorded columns.
    fn into_columns(self) -> [Vec<f64>; 4] {
        std::array::from_fn(|i| self.rows.iter().map(|r| r[i]).collect())
    }
}

impl atsim::simulation::Recorder for BenchmarkRecorder {
    fn begin(&mut self, samples: usize) {
        self.rows.clear();
        self.rows.reserve_exact(samples);
    }

    #[inline]
    fn sample(&mut self, s: &atsim::simulation::Sample) {
        self.rows.push([
            s.time_s,
            s.vehicle_speed_mps / MPS_PER_MPH,
            s.engine_speed_rpm,
            s.gear as f64,
        ]);
    }
}

/// Evaluates batches on the current rayon pool.
struct Rayon;

impl ParallelMap for Rayon {
    fn map<T: Send, F: Fn(usize) -> T + Sync>(&self, n: usize, f: F) -> Vec<T> {
        (0..n).into_par_iter().map(&f).collect()
    }
}

/// The requirement of a falsification: a built-in name or a formula over atsim's signals.
fn falsify_formula(requirement: Option<&str>, spec: Option<&str>) -> PyResult<(String, Formula)> {
    match (requirement, spec) {
        (Some(_), Some(_)) => Err(param_err("give requirement or spec, not both")),
        (None, None) => Err(param_err("give requirement=NAME or spec=FORMULA")),
        (Some(n), None) => {
            let f = Formula::builtin(n.trim())
                .map_err(|e| requirement_err(format!("requirement: {e}")))?;
            Ok((n.trim().to_string(), f))
        }
        (None, Some(text)) => {
            let f =
                Formula::parse(text).map_err(|e| requirement_err(format!("spec '{text}': {e}")))?;
            atsim::falsify::check_signals(&f)
                .map_err(|e| requirement_err(format!("spec '{text}': {e}")))?;
            Ok(("spec".into(), f))
        }
    }
}

/// The search settings of `atsim falsify`'s options.
#[allow(clippy::too_many_arguments)]
fn settings(
    budget: usize,
    seed: u64,
    initial_samples: Option<usize>,
    sigma0: Option<f64>,
    population: Option<usize>,
    bound_margin: Option<f64>,
    corners: bool,
    all_points: bool,
) -> SearchSettings {
    let mut s = SearchSettings::new(budget, seed);
    if let Some(k) = initial_samples {
        s.initial_samples = k;
    }
    s.sigma0 = sigma0.or(s.sigma0);
    s.population = population.or(s.population);
    if let Some(m) = bound_margin {
        s.bound_margin = m;
    }
    s.corners = corners;
    s.trim = !all_points;
    s
}

fn input_dict<'py>(py: Python<'py>, space: &InputSpace, u: &[f64]) -> PyResult<Bound<'py, PyDict>> {
    let (throttle, brake) = space.values(u);
    let d = PyDict::new(py);
    d.set_item(
        "interpolation",
        match space.instance {
            Instance::One => "linear",
            Instance::Two => "previous",
        },
    )?;
    d.set_item("times_s", space.times_s.clone())?;
    d.set_item("throttle_pct", throttle)?;
    d.set_item(
        "brake_lbf_ft",
        brake.iter().map(|b| b / NM_PER_LBF_FT).collect::<Vec<_>>(),
    )?;
    d.set_item("brake_nm", brake)?;
    Ok(d)
}

/// One falsification search, or a campaign of `trials` searches (seeds `seed + i`), on
/// `threads` threads.
#[pyfunction]
#[pyo3(signature = (vehicle, requirement, spec, instance, budget, seed, trials, threads, initial_samples, sigma0, population, bound_margin, corners=true, all_points=false))]
#[allow(clippy::too_many_arguments)]
fn falsify_local<'py>(
    py: Python<'py>,
    vehicle: &Bound<'py, PyVehicle>,
    requirement: Option<String>,
    spec: Option<String>,
    instance: u32,
    budget: usize,
    seed: u64,
    trials: Option<usize>,
    threads: Option<i64>,
    initial_samples: Option<usize>,
    sigma0: Option<f64>,
    population: Option<usize>,
    bound_margin: Option<f64>,
    corners: bool,
    all_points: bool,
) -> PyResult<Bound<'py, PyAny>> {
    let (name, formula) = falsify_formula(requirement.as_deref(), spec.as_deref())?;
    let instance = Instance::from_number(instance).map_err(param_err)?;
    let space = InputSpace::arch(instance);
    let model = vehicle.get().model.clone();
    let s = settings(
        budget,
        seed,
        initial_samples,
        sigma0,
        population,
        bound_margin,
        corners,
        all_points,
    );
    let pool = pool("jobs", threads)?;
    py.detach(|| refuse_empty_window(&model, &formula, &space, &name))?;
    let result = interruptible(
        py,
        |cancel| -> Result<Result<atsim::falsify::Falsification, Campaign>, String> {
            let problem = Problem::new(&model, &formula, space.clone())
                .map_err(|e| e.to_string())?
                .cancelled_by(cancel);
            pool.install(|| match trials {
                None => falsify(&problem, &s, &Rayon).map(Ok),
                Some(t) => campaign(&problem, &s, t, &Rayon).map(Err),
            })
            .map_err(|e| e.to_string())
        },
    )?;
    let out = match result.map_err(param_err)? {
        Ok(f) => {
            let d = pythonize::pythonize(py, &f).map_err(|e| AtsimError::new_err(e.to_string()))?;
            d.set_item("input", input_dict(py, &space, &f.best_point)?)?;
            d
        }
        Err(c) => pythonize::pythonize(py, &c).map_err(|e| AtsimError::new_err(e.to_string()))?,
    };
    out.set_item("requirement", name)?;
    out.set_item("formula", formula.to_string())?;
    out.set_item("instance", instance.number())?;
    Ok(out)
}

/// One trial of a campaign (run anywhere): the `Trial` as a dict.
#[pyfunction]
#[pyo3(signature = (vehicle, requirement, spec, instance, budget, seed, trial, initial_samples, sigma0, population, bound_margin, corners=true, all_points=false))]
#[allow(clippy::too_many_arguments)]
fn falsify_trial<'py>(
    py: Python<'py>,
    vehicle: &Bound<'py, PyVehicle>,
    requirement: Option<String>,
    spec: Option<String>,
    instance: u32,
    budget: usize,
    seed: u64,
    trial: usize,
    initial_samples: Option<usize>,
    sigma0: Option<f64>,
    population: Option<usize>,
    bound_margin: Option<f64>,
    corners: bool,
    all_points: bool,
) -> PyResult<Bound<'py, PyAny>> {
    let (name, formula) = falsify_formula(requirement.as_deref(), spec.as_deref())?;
    let instance = Instance::from_number(instance).map_err(param_err)?;
    let space = InputSpace::arch(instance);
    let model = vehicle.get().model.clone();
    py.detach(|| refuse_empty_window(&model, &formula, &space, &name))?;
    let s = settings(
        budget,
        seed.wrapping_add(trial as u64),
        initial_samples,
        sigma0,
        population,
        bound_margin,
        corners,
        all_points,
    );
    let r = interruptible(py, |cancel| {
        let problem = Problem::new(&model, &formula, space)?.cancelled_by(cancel);
        falsify(&problem, &s, &atsim::falsify::Serial)
    })?
    .map_err(param_err)?;
    pythonize::pythonize(py, &Trial { trial, result: r })
        .map_err(|e| AtsimError::new_err(e.to_string()))
}

/// The campaign statistics of trials run anywhere (dicts from `falsify_trial`).
#[pyfunction]
fn campaign_from_trials<'py>(
    py: Python<'py>,
    trials: Vec<Bound<'py, PyAny>>,
    wall_time_s: f64,
) -> PyResult<Bound<'py, PyAny>> {
    let mut per_trial: Vec<Trial> = Vec::with_capacity(trials.len());
    for t in &trials {
        per_trial.push(pythonize::depythonize(t).map_err(|e| AtsimError::new_err(e.to_string()))?);
    }
    per_trial.sort_by_key(|t| t.trial);
    let c = Campaign::from_trials(per_trial, wall_time_s);
    pythonize::pythonize(py, &c).map_err(|e| AtsimError::new_err(e.to_string()))
}

/// Presets, manoeuvres and cycles: `[(name, description)]` each.
#[pyfunction]
fn catalogue() -> (Catalogue, Catalogue, Catalogue) {
    (
        preset::PRESETS
            .iter()
            .map(|p| (p.name, p.description))
            .collect(),
        MANEUVERS.iter().map(|m| (m.name, m.description)).collect(),
        BUILTIN.iter().map(|c| (c.name, c.description)).collect(),
    )
}

/// The library's signal table: `(name, unit, description, is a signals.csv column)` each.
#[pyfunction]
fn signal_table() -> Vec<(&'static str, &'static str, &'static str, bool)> {
    atsim::simulation::SIGNALS
        .iter()
        .map(|c| (c.name, c.unit, c.description, c.column))
        .collect()
}

/// The built-in requirement names.
#[pyfunction]
fn requirement_names() -> Vec<&'static str> {
    BUILTIN_NAMES.to_vec()
}

#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("AtsimError", py.get_type::<AtsimError>())?;
    m.add("ParameterError", py.get_type::<ParameterError>())?;
    m.add("ScenarioError", py.get_type::<ScenarioError>())?;
    m.add("SimulationError", py.get_type::<SimulationError>())?;
    m.add("RequirementError", py.get_type::<RequirementError>())?;
    m.add("COUNT_FIGURES", COUNT_FIGURES.to_vec())?;
    m.add_class::<PyVehicle>()?;
    m.add_class::<Job>()?;
    m.add_class::<RunData>()?;
    m.add_function(wrap_pyfunction!(prepare, m)?)?;
    m.add_function(wrap_pyfunction!(run_job, m)?)?;
    m.add_function(wrap_pyfunction!(run_jobs, m)?)?;
    m.add_function(wrap_pyfunction!(sweep_chunk, m)?)?;
    m.add_function(wrap_pyfunction!(fleet_count, m)?)?;
    m.add_function(wrap_pyfunction!(fleet_chunk, m)?)?;
    m.add_function(wrap_pyfunction!(fleet_report, m)?)?;
    m.add_function(wrap_pyfunction!(check_trace, m)?)?;
    m.add_function(wrap_pyfunction!(benchmark_model, m)?)?;
    m.add_function(wrap_pyfunction!(falsify_local, m)?)?;
    m.add_function(wrap_pyfunction!(falsify_trial, m)?)?;
    m.add_function(wrap_pyfunction!(campaign_from_trials, m)?)?;
    m.add_function(wrap_pyfunction!(catalogue, m)?)?;
    m.add_function(wrap_pyfunction!(requirement_names, m)?)?;
    m.add_function(wrap_pyfunction!(signal_table, m)?)?;
    Ok(())
}
