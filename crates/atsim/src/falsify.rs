//! Requirement falsification: searching the inputs of a run for one that violates an STL
//! requirement (negative robustness, see [`crate::analysis::stl`]).
//!
//! This module implements the ARCH-COMP falsification set-up for the automatic-transmission
//! benchmark (preset `sldemo`):
//!
//! * **Input spaces** ([`InputSpace`]): a point `u` of the unit box `[0, 1]^n` becomes a
//!   [`Scenario`] with throttle in `[0, 100] %` and brake in `[0, 325] lbf ft` (stored in N m at
//!   the wheels, `325 * 1.3558179483314004` N m) over a 30 s horizon.
//!   - [`Instance::Two`] (ARCH instance 2, piecewise-constant inputs with at least 5 s between
//!     changes): each input holds one value on each of the six segments starting at
//!     `0, 5, 10, 15, 20, 25` s (`Interpolation::Previous`), so `n = 12`: `u[0..6]` throttle,
//!     `u[6..12]` brake.
//!   - [`Instance::One`] (ARCH instance 1, any piecewise-continuous inputs; our choice):
//!     piecewise-linear inputs through control points every 2 s, `t = 0, 2, ..., 30`
//!     (`Interpolation::Linear`), so 16 values per input and `n = 32`.
//!
//!   Components are clamped into `[0, 1]` (NaN reads as 0) before scaling, so every point maps
//!   to a valid scenario.
//! * **Signals** ([`signals`], [`sample_value`], [`TraceRecorder`]): the formula's signal names
//!   are the `signals.csv` columns plus the benchmark's `speed_mph = vehicle_speed_mps / 0.44704`,
//!   `rpm = engine_speed_rpm` (and `gear`, a `signals.csv` column, as a number). A
//!   [`TraceRecorder`] is a [`Recorder`] that keeps only `time_s` and the columns a formula
//!   reads, and is itself the [`SignalSource`] the formula is evaluated on.
//! * **Objective** ([`Problem`]): simulate the scenario of `u` on the shared [`Model`] at the
//!   0.01 s sample grid and return the robustness at time 0. The simulation lasts at most
//!   `min(30 s, ceil(horizon) + 1 s)` where `horizon` is the formula's look-ahead
//!   ([`Formula::horizon_s`]): the samples up to the horizon are bit-identical to those of the
//!   full 30 s run (the loop is causal and lands on the same steps, and a sink's stop cuts the
//!   step back only after its sample), so the robustness is the same as `atsim check`
//!   computes on the full run. Each run is monitored online through the
//!   [`Sink`](crate::simulation::Sink) by the formula's [`Monitor`] (formulas without
//!   `until`), which stops it
//!   (a) at the first sample after which the value at time 0 is final, one sample past the
//!   horizon ([`Problem::robustness`], exact), and (b) for the search ([`Problem::value`]) as
//!   soon as the samples decide that the value is negative: the value is then the monitor's
//!   upper bound, below 0, and [`falsify`] re-runs the one counterexample it reports with
//!   [`Problem::robustness`], so its robustness is exact (a counterexample whose run was not
//!   cut short, e.g. one whose premise needs the whole run, already has its exact value and
//!   is not re-run).
//! * **Search** ([`falsify`]), one procedure for every requirement and instance:
//!   1. *Free parameters*: only the control points that can change the requirement's value
//!      vary ([`InputSpace::active_points`] of the formula's horizon: 11 of 16 per input for
//!      `AT1` on instance 1, 6 for `AT2`); later points hold the last free value. `n` is twice
//!      the number of free points.
//!   2. *Initial design* (one batch): the four corner inputs, each input constant at a bound
//!      (throttle 100 % or 0 %, each with brake 0 or 325 lbf ft, in that order), then
//!      [`SearchSettings::initial_samples`] `= 50` points of a Latin hypercube of the search
//!      box (every coordinate's range cut into 50 strata, one point in each).
//!   3. *CMA-ES* ([`crate::optim::Cmaes`], Hansen's default weights and learning rates,
//!      population `4 + floor(3 ln n)`, IPOP restarts, seeded) from the centre of the search
//!      box `[-m, 1 + m]^n`, `m =` [`SearchSettings::bound_margin`] `= 0.2`, whose points are
//!      clipped onto the unit box before they become inputs: a coordinate beyond a bound *is*
//!      the extreme input (full throttle, no brake), which falsifying inputs often are, instead
//!      of a limit the mirrored bound handling only approaches. Its initial step is
//!      `sigma0 = `[`INITIAL_RADIUS`]` / sqrt(n) = 0.38 / sqrt(n)` search-box widths (0.110 for
//!      `n = 12`, 0.067 for `n = 32`), so that the first generation spreads as far from the
//!      centre (`sigma0 sqrt(n)`) whatever the dimension.
//!
//!   The run stops when the robustness is negative or the budget of simulations is used. The
//!   defaults (corners, trimming, the initial radius, `m = 0.2`, the hypercube's size; CMA-ES's
//!   own default is `sigma0 = 0.3`, `m = 0`) were chosen by 50-trial campaigns with seeds
//!   1..50 over all ten built-in requirements on both instances, the same values for every
//!   requirement, and checked with seeds 1001..1050. Each batch (the initial design, then each
//!   CMA-ES generation) is evaluated through a caller-supplied [`ParallelMap`], so the
//!   candidates of a generation run in parallel; the outcome does not depend on the map
//!   (candidates are scanned in order and the run stops at the first negative one). The
//!   simulations counted are those up to and including the first counterexample, as ARCH-COMP
//!   counts them.
//! * **Campaigns** ([`campaign`]): the ARCH protocol, `T` independent trials where trial `i`
//!   uses seed `S + i`, with the success rate and the mean and median number of simulations
//!   over the successful trials.

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use serde::Serialize;

use crate::analysis::stl::{Formula, Monitor, Robustness, SignalSource, StlError};
use crate::error::ParamError;
use crate::optim::cmaes::MAX_POPULATION;
use crate::optim::{minimize, Cmaes, CmaesConfig, OptimError, Rng, StopReason};
use crate::scenario::{Interpolation, Scenario, Signal};
use crate::simulation::{
    signal_info, simulate, Flow, Model, Recorder, RunOptions, Sample, SimError, SinkError,
    DERIVED_SIGNALS, SIGNALS,
};
use crate::units::NM_PER_LBF_FT;

pub use crate::simulation::SIGNAL_COLUMNS;

/// The benchmark's names that requirements may use besides the [`SIGNAL_COLUMNS`]:
/// `speed_mph` (vehicle speed in mph) and `rpm` (engine speed), the
/// [`DERIVED_SIGNALS`] of the signal table.
pub const BENCHMARK_SIGNALS: &[&str] = &{
    let mut a = [""; DERIVED_SIGNALS.len()];
    let mut i = 0;
    while i < a.len() {
        a[i] = DERIVED_SIGNALS[i].name;
        i += 1;
    }
    a
};

/// Every signal name a requirement may use: the [`SIGNALS`] table, the [`SIGNAL_COLUMNS`]
/// followed by the [`BENCHMARK_SIGNALS`].
pub fn signals() -> impl Iterator<Item = &'static str> {
    SIGNALS.iter().map(|c| c.name)
}

/// Reads one signal of a sample.
type Getter = fn(&Sample) -> f64;

/// The getter of signal `name` (one of [`signals`]).
fn getter(name: &str) -> Option<Getter> {
    signal_info(name).map(|c| c.get)
}

/// The value of signal `name` (one of [`signals`]) in sample `s`, or `None` for an unknown name.
pub fn sample_value(s: &Sample, name: &str) -> Option<f64> {
    getter(name).map(|g| g(s))
}

fn unknown_signal(name: &str) -> StlError {
    let mut valid: Vec<String> = signals().map(ToString::to_string).collect();
    valid.sort();
    StlError::UnknownSignal {
        name: name.to_string(),
        valid,
    }
}

/// Checks that every signal `formula` reads is one of [`signals`].
///
/// # Errors
///
/// [`StlError::UnknownSignal`] for the first unknown name, listing the valid ones.
pub fn check_signals(formula: &Formula) -> Result<(), StlError> {
    match formula.signals().iter().find(|n| getter(n).is_none()) {
        Some(n) => Err(unknown_signal(n)),
        None => Ok(()),
    }
}

/// A [`Recorder`] that keeps `time_s` and a chosen set of signals, and serves them as a
/// [`SignalSource`].
#[derive(Debug, Clone)]
pub struct TraceRecorder {
    time: Vec<f64>,
    names: Vec<&'static str>,
    getters: Vec<Getter>,
    data: Vec<Vec<f64>>,
}

impl TraceRecorder {
    /// A recorder of the signals `names` (each one of [`signals`]; duplicates are kept once).
    ///
    /// # Errors
    ///
    /// [`StlError::UnknownSignal`] listing the valid names.
    pub fn new<S: AsRef<str>>(names: &[S]) -> Result<Self, StlError> {
        let mut r = TraceRecorder {
            time: Vec::new(),
            names: Vec::new(),
            getters: Vec::new(),
            data: Vec::new(),
        };
        for n in names {
            let n = n.as_ref();
            let Some(stat) = signals().find(|s| *s == n) else {
                return Err(unknown_signal(n));
            };
            if !r.names.contains(&stat) {
                r.names.push(stat);
                r.getters
                    .push(getter(stat).ok_or_else(|| unknown_signal(n))?);
                r.data.push(Vec::new());
            }
        }
        Ok(r)
    }

    /// A recorder of the signals `formulas` read.
    ///
    /// # Errors
    ///
    /// [`StlError::UnknownSignal`] listing the valid names.
    pub fn for_formulas<'a>(
        formulas: impl IntoIterator<Item = &'a Formula>,
    ) -> Result<Self, StlError> {
        let mut names: Vec<String> = Vec::new();
        for f in formulas {
            names.extend(f.signals());
        }
        TraceRecorder::new(&names)
    }

    /// A recorder filled from samples recorded elsewhere (e.g. by a
    /// [`crate::simulation::MemoryRecorder`]).
    ///
    /// # Errors
    ///
    /// [`StlError::UnknownSignal`] listing the valid names.
    pub fn from_samples<S: AsRef<str>>(names: &[S], samples: &[Sample]) -> Result<Self, StlError> {
        let mut r = TraceRecorder::new(names)?;
        r.begin(samples.len());
        samples.iter().for_each(|s| r.sample(s));
        Ok(r)
    }

    /// Number of samples recorded.
    pub fn len(&self) -> usize {
        self.time.len()
    }

    /// Whether no sample was recorded.
    pub fn is_empty(&self) -> bool {
        self.time.is_empty()
    }
}

impl Recorder for TraceRecorder {
    fn begin(&mut self, samples: usize) {
        self.time.clear();
        self.time.reserve_exact(samples);
        for d in &mut self.data {
            d.clear();
            d.reserve_exact(samples);
        }
    }

    #[inline]
    fn sample(&mut self, s: &Sample) {
        self.time.push(s.time_s);
        for (d, g) in self.data.iter_mut().zip(&self.getters) {
            d.push(g(s));
        }
    }
}

impl SignalSource for TraceRecorder {
    fn time_s(&self) -> &[f64] {
        &self.time
    }

    fn signal(&self, name: &str) -> Option<&[f64]> {
        self.names
            .iter()
            .position(|n| *n == name)
            .map(|i| self.data[i].as_slice())
    }

    fn signal_names(&self) -> Vec<String> {
        self.names.iter().map(ToString::to_string).collect()
    }
}

/// The ARCH-COMP input instance.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum Instance {
    /// Instance 1: piecewise-linear inputs, control points every 2 s.
    #[serde(rename = "1")]
    One,
    /// Instance 2: piecewise-constant inputs, a value every 5 s.
    #[serde(rename = "2")]
    Two,
}

impl Instance {
    /// The instance numbered `n` (1 or 2).
    ///
    /// # Errors
    ///
    /// A [`ParamError`] for any other number.
    pub fn from_number(n: u32) -> Result<Instance, ParamError> {
        match n {
            1 => Ok(Instance::One),
            2 => Ok(Instance::Two),
            _ => Err(ParamError::new(
                "instance",
                n,
                "must be 1 (piecewise-linear inputs, points every 2 s) or 2 (piecewise-constant inputs, 5 s apart)",
            )),
        }
    }

    /// Its ARCH number.
    pub fn number(self) -> u32 {
        match self {
            Instance::One => 1,
            Instance::Two => 2,
        }
    }
}

/// The benchmark's largest brake torque, 325 lbf ft, in N m.
pub const BRAKE_MAX_NM: f64 = 325.0 * NM_PER_LBF_FT;

/// Maps points of the unit box to scenarios (see the module docs).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct InputSpace {
    /// The instance.
    pub instance: Instance,
    /// Scenario duration, s.
    pub horizon_s: f64,
    /// Times of the control points (the same for throttle and brake), s.
    pub times_s: Vec<f64>,
    /// Largest throttle, %.
    pub throttle_max_pct: f64,
    /// Largest brake torque at the wheels, N m.
    pub brake_max_nm: f64,
}

impl InputSpace {
    /// The ARCH-COMP AT input space of `instance`: 30 s, throttle 0..100 %, brake 0..325 lbf ft.
    pub fn arch(instance: Instance) -> InputSpace {
        let (period, interior_only) = match instance {
            Instance::One => (2.0, false),
            Instance::Two => (5.0, true),
        };
        let horizon = 30.0_f64;
        let count = (horizon / period).round() as usize + usize::from(!interior_only);
        InputSpace {
            instance,
            horizon_s: horizon,
            times_s: (0..count).map(|k| k as f64 * period).collect(),
            throttle_max_pct: 100.0,
            brake_max_nm: BRAKE_MAX_NM,
        }
    }

    /// Number of control points per input.
    pub fn points(&self) -> usize {
        self.times_s.len()
    }

    /// Dimension of the search box (throttle values, then brake values).
    pub fn dim(&self) -> usize {
        2 * self.points()
    }

    /// Number of leading control points (per input) that can change the inputs on
    /// `[0, horizon_s]`: with linear interpolation point `k` acts on `(t[k-1], t[k+1])`, so it
    /// counts when `k = 0` or `t[k-1] < horizon_s`; held (previous) values act on
    /// `[t[k], t[k+1])`, so point `k` counts when `t[k] <= horizon_s`. At least 1; all of them
    /// for an infinite horizon.
    pub fn active_points(&self, horizon_s: f64) -> usize {
        let t = &self.times_s;
        let acts = |k: usize| match self.interpolation() {
            Interpolation::Linear => k == 0 || t[k - 1] < horizon_s,
            _ => t[k] <= horizon_s,
        };
        (0..t.len()).take_while(|&k| acts(k)).count().max(1)
    }

    /// The point of the unit box whose first `active` control points per input are those of
    /// `z` (`active` throttle values, then `active` brake values) and whose later control
    /// points hold the last active value. Components are clipped onto `[0, 1]` (NaN reads as
    /// 0).
    pub fn expand(&self, z: &[f64], active: usize) -> Vec<f64> {
        let k = self.points();
        let a = active.clamp(1, k);
        let unit = |i: usize| {
            let v = z.get(i).copied().unwrap_or(0.0);
            if v.is_nan() {
                0.0
            } else {
                v.clamp(0.0, 1.0)
            }
        };
        (0..2 * k)
            .map(|i| {
                let (input, point) = (i / k, (i % k).min(a - 1));
                unit(input * a + point)
            })
            .collect()
    }

    fn interpolation(&self) -> Interpolation {
        match self.instance {
            Instance::One => Interpolation::Linear,
            Instance::Two => Interpolation::Previous,
        }
    }

    /// Throttle (%) and brake (N m) values of the point `u` (missing components read as 0).
    pub fn values(&self, u: &[f64]) -> (Vec<f64>, Vec<f64>) {
        let k = self.points();
        let unit = |i: usize| {
            let v = u.get(i).copied().unwrap_or(0.0);
            if v.is_nan() {
                0.0
            } else {
                v.clamp(0.0, 1.0)
            }
        };
        let throttle = (0..k).map(|i| unit(i) * self.throttle_max_pct).collect();
        let brake = (0..k).map(|i| unit(k + i) * self.brake_max_nm).collect();
        (throttle, brake)
    }

    /// The scenario of the point `u` of the unit box.
    pub fn scenario(&self, u: &[f64]) -> Scenario {
        let (throttle, brake) = self.values(u);
        let signal = |v: Vec<f64>| {
            Signal::new(
                self.interpolation(),
                self.times_s.iter().zip(v).map(|(&t, x)| [t, x]).collect(),
            )
        };
        Scenario {
            duration_s: self.horizon_s,
            throttle_pct: signal(throttle),
            brake_nm: signal(brake),
            grade_pct: Signal::constant(0.0),
            gear: None,
        }
    }
}

/// The benchmark's inputs as a plain function of sampled signals: throttle `throttle_pct` (%)
/// and brake `brake_lbf_ft` (lbf ft, the benchmark's unit; stored in N m) at `times_s`, each
/// value held until the next sample (`Interpolation::Previous`) or joined by straight lines
/// (`Interpolation::Linear`), over `0..times_s[last]` (before the first sample the first value
/// holds). Validated as a scenario file is (`throttle_pct.points[i]`, `brake_nm.points[i]`).
///
/// # Errors
///
/// Inputs of different lengths, no sample, a last time that is not > 0, or any rule of
/// [`Scenario::validate`].
pub fn benchmark_scenario(
    times_s: &[f64],
    throttle_pct: &[f64],
    brake_lbf_ft: &[f64],
    interpolation: Interpolation,
) -> Result<Scenario, ParamError> {
    for (name, v) in [("throttle", throttle_pct), ("brake", brake_lbf_ft)] {
        if v.len() != times_s.len() {
            return Err(ParamError::new(
                name,
                format!("{} samples", v.len()),
                format!("must have one sample per time ({})", times_s.len()),
            ));
        }
    }
    let Some(&end) = times_s.last() else {
        return Err(ParamError::new("times", "[]", "needs at least one sample"));
    };
    crate::error::time_axis("times", times_s)?;
    if end <= 0.0 {
        return Err(ParamError::new(
            format!("times[{}]", times_s.len() - 1),
            end,
            "the last time must be after 0 s (the run starts at 0 s)",
        ));
    }
    let signal = |v: &[f64], scale: f64| {
        Signal::new(
            interpolation,
            times_s
                .iter()
                .zip(v)
                .map(|(&t, &x)| [t, x * scale])
                .collect(),
        )
    };
    let s = Scenario {
        duration_s: end,
        throttle_pct: signal(throttle_pct, 1.0),
        brake_nm: signal(brake_lbf_ft, NM_PER_LBF_FT),
        grade_pct: Signal::constant(0.0),
        gear: None,
    };
    s.validate()?;
    Ok(s)
}

/// Why a falsification could not run.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FalsifyError {
    /// A setting broke a rule.
    #[error(transparent)]
    Invalid(#[from] ParamError),
    /// The requirement could not be evaluated.
    #[error(transparent)]
    Stl(#[from] StlError),
    /// A simulation failed.
    #[error(transparent)]
    Sim(#[from] SimError),
    /// The optimiser rejected its configuration.
    #[error("optimiser: {0}")]
    Optim(OptimError),
    /// The caller's cancel flag ([`Problem::cancelled_by`]) was set: the search stopped.
    #[error("cancelled")]
    Cancelled,
}

// By hand rather than `#[from]`: the message contains the optimiser's, so no separate source.
impl From<OptimError> for FalsifyError {
    fn from(e: OptimError) -> Self {
        FalsifyError::Optim(e)
    }
}

/// Sample period of the runs the requirements are evaluated on, s (the benchmark's step).
pub const SAMPLE_PERIOD_S: f64 = 0.01;

/// A requirement on a model over an input space: the objective of the search.
#[derive(Debug, Clone)]
pub struct Problem<'a> {
    model: &'a Model,
    formula: &'a Formula,
    space: InputSpace,
    sim_duration_s: f64,
    active_points: usize,
    /// The online monitor of the formula (`None` for a formula with `until`), cloned per run.
    monitor: Option<Monitor>,
    /// Set by the caller to stop a search ([`Problem::cancelled_by`]).
    cancel: Option<&'a AtomicBool>,
}

impl<'a> Problem<'a> {
    /// The problem of violating `formula` on `model` with inputs from `space`.
    ///
    /// # Errors
    ///
    /// [`StlError::UnknownSignal`] if the formula reads a signal that runs do not record.
    pub fn new(
        model: &'a Model,
        formula: &'a Formula,
        space: InputSpace,
    ) -> Result<Self, FalsifyError> {
        check_signals(formula)?;
        let h = formula.horizon_s();
        let sim_duration_s = if h.is_finite() {
            (h.ceil() + 1.0).min(space.horizon_s)
        } else {
            space.horizon_s
        };
        let active_points = space.active_points(h);
        let tol = Monitor::grid_tolerance(0.0, sim_duration_s, SAMPLE_PERIOD_S);
        Ok(Problem {
            model,
            formula,
            space,
            sim_duration_s,
            active_points,
            monitor: Monitor::new(formula, tol),
            cancel: None,
        })
    }

    /// This problem, its searches stopped by `flag`: once it is set (from any thread, e.g. a
    /// handler of the user's interrupt), [`falsify`] and [`campaign`] run no further
    /// simulation and return [`FalsifyError::Cancelled`] (within the runs already started).
    pub fn cancelled_by(mut self, flag: &'a AtomicBool) -> Self {
        self.cancel = Some(flag);
        self
    }

    /// Whether the caller's cancel flag is set.
    fn cancelled(&self) -> bool {
        self.cancel.is_some_and(|c| c.load(Ordering::Relaxed))
    }

    /// The input space.
    pub fn space(&self) -> &InputSpace {
        &self.space
    }

    /// The requirement.
    pub fn formula(&self) -> &Formula {
        self.formula
    }

    /// How long each search run is simulated, s (see the module docs).
    pub fn sim_duration_s(&self) -> f64 {
        self.sim_duration_s
    }

    /// Control points per input that can change the requirement's value
    /// ([`InputSpace::active_points`] of the formula's horizon): the search varies only these.
    pub fn active_points(&self) -> usize {
        self.active_points
    }

    /// Robustness of the requirement on the run of the point `u`: exact, the value `atsim
    /// check` computes on the full run. The run stops at the first sample after which the
    /// value at time 0 is final (one sample past the formula's horizon).
    ///
    /// # Errors
    ///
    /// A failed simulation or evaluation.
    pub fn robustness(&self, u: &[f64]) -> Result<Robustness, FalsifyError> {
        let mut rec = TraceRecorder::for_formulas([self.formula])?;
        self.monitored(u, &mut rec, false)?;
        Ok(self.formula.robustness(&rec)?)
    }

    /// The refusal of a formula that looks past the inputs' horizon, `None` when it does not
    /// ([`crate::analysis::stl::empty_window`], `label` naming the formula): its verdict rests on
    /// an empty window for every input alike, judged from the run of the input box's centre.
    /// `atsim falsify` and the Python package refuse such a formula before the search.
    ///
    /// # Errors
    ///
    /// A failed simulation or evaluation of that run.
    pub fn empty_window(&self, label: &str) -> Result<Option<String>, FalsifyError> {
        let centre = vec![0.5; self.space.dim()];
        let rob = self.robustness(&centre)?;
        Ok(crate::analysis::stl::empty_window(
            label,
            self.formula,
            rob.value,
            "every falsification input",
            self.space.horizon_s,
            "",
        ))
    }

    /// The robustness value of `u` as the search needs it, NaN when the run or the evaluation
    /// fails (the optimiser ranks NaN worst): exact when it is not negative; when it is, the
    /// run stopped at the sample that decided the violation and the value is an upper bound
    /// below 0 (the search ends there and re-runs that input with [`Problem::robustness`]).
    pub fn value(&self, u: &[f64]) -> f64 {
        self.value_and_duration(u).0
    }

    /// [`Problem::value`], how long the run was simulated, s, and whether the value is exact
    /// (the run was not cut short at a decided violation, so it equals
    /// [`Problem::robustness`]).
    fn value_and_duration(&self, u: &[f64]) -> (f64, f64, bool) {
        let run = match self.monitor {
            Some(_) => self.monitored(u, &mut crate::simulation::NullRecorder, true),
            None => {
                let Ok(mut rec) = TraceRecorder::for_formulas([self.formula]) else {
                    return (f64::NAN, 0.0, false);
                };
                self.monitored(u, &mut rec, true).map(|(_, d)| {
                    let v = self.formula.robustness(&rec).map_or(f64::NAN, |r| r.value);
                    (Verdict::Exact(v), d)
                })
            }
        };
        match run {
            Ok((Verdict::Exact(v), d)) => (v, d, true),
            Ok((Verdict::Bound(v), d)) => (v, d, false),
            _ => (f64::NAN, 0.0, false),
        }
    }

    /// Runs `u` into `rec` under the online monitor: stopped once the value at time 0 is
    /// final, and with `on_violation` once the samples decide it is negative. The verdict and
    /// the simulated time, s.
    fn monitored<R: Recorder>(
        &self,
        u: &[f64],
        rec: &mut R,
        on_violation: bool,
    ) -> Result<(Verdict, f64), FalsifyError> {
        let scenario = self.space.scenario(u);
        let opts = RunOptions {
            sample_period_s: SAMPLE_PERIOD_S,
            duration_s: Some(self.sim_duration_s),
        };
        match &self.monitor {
            Some(m) => {
                let mut sink = Monitored::new(rec, m.clone(), on_violation);
                let r = simulate(self.model, &scenario, &opts, &mut sink)?;
                let v = match sink.monitor.value() {
                    Some(v) => Verdict::Exact(v),
                    None if sink.monitor.violated() => Verdict::Bound(sink.monitor.bounds().1),
                    // Undecided after a non-finite sample: the offline evaluation says why.
                    None => Verdict::Exact(f64::NAN),
                };
                Ok((v, r.duration_s))
            }
            None => {
                let r = simulate(self.model, &scenario, &opts, rec)?;
                Ok((Verdict::Unmonitored, r.duration_s))
            }
        }
    }
}

/// What a monitored run found.
enum Verdict {
    /// The value at time 0, final (NaN when undecided after a non-finite sample).
    Exact(f64),
    /// An upper bound below 0: the run stopped at the sample that decided the violation.
    Bound(f64),
    /// The formula has no online monitor: evaluate the recorded trace.
    Unmonitored,
}

/// A sink that records into `rec` and feeds the formula's [`Monitor`], stopping the run when
/// its answer is known (see [`Problem::value`]).
struct Monitored<'r, R> {
    rec: &'r mut R,
    monitor: Monitor,
    getters: Vec<Getter>,
    values: Vec<f64>,
    on_violation: bool,
    /// Samples recorded since the monitor's operators were last updated.
    since_update: usize,
}

/// How many samples the online monitor takes between updates of its operators (and checks of
/// the answer): 0.25 s of a 0.01 s grid. A run therefore stops up to 0.24 s after its answer
/// is known, with the same samples and values; updating at every sample costs more than
/// that on runs that never stop early.
const MONITOR_BATCH: usize = 25;

impl<'r, R: Recorder> Monitored<'r, R> {
    fn new(rec: &'r mut R, monitor: Monitor, on_violation: bool) -> Self {
        // `check_signals` has resolved every name.
        let getters: Vec<Getter> = monitor
            .signals()
            .iter()
            .map(|n| getter(n).unwrap_or(|_| f64::NAN))
            .collect();
        let values = vec![0.0; getters.len()];
        Monitored {
            rec,
            monitor,
            getters,
            values,
            on_violation,
            since_update: 0,
        }
    }
}

impl<R: Recorder> crate::simulation::Sink for Monitored<'_, R> {
    fn begin(&mut self, samples: usize) {
        Recorder::begin(self.rec, samples);
        self.monitor.begin(samples);
        self.since_update = 0;
    }

    fn sample(&mut self, s: &Sample) -> Result<Flow, SinkError> {
        Recorder::sample(self.rec, s);
        for (v, g) in self.values.iter_mut().zip(&self.getters) {
            *v = g(s);
        }
        self.since_update += 1;
        if !self.monitor.record(s.time_s, &self.values) && self.since_update < MONITOR_BATCH {
            return Ok(Flow::Continue);
        }
        self.since_update = 0;
        self.monitor.update();
        let done = self.monitor.value().is_some() || (self.on_violation && self.monitor.violated());
        Ok(if done { Flow::Stop } else { Flow::Continue })
    }
}

/// Maps a function over `0..n`, possibly in parallel; results in index order.
pub trait ParallelMap: Sync {
    /// `(0..n).map(f).collect()`, in any evaluation order.
    fn map<T: Send, F: Fn(usize) -> T + Sync>(&self, n: usize, f: F) -> Vec<T>;
}

/// A [`ParallelMap`] that runs everything on the calling thread.
#[derive(Debug, Clone, Copy, Default)]
pub struct Serial;

impl ParallelMap for Serial {
    fn map<T: Send, F: Fn(usize) -> T + Sync>(&self, n: usize, f: F) -> Vec<T> {
        (0..n).map(f).collect()
    }
}

/// How to search.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SearchSettings {
    /// Largest number of simulations.
    pub budget: usize,
    /// Seed of the random numbers (initial sample and CMA-ES).
    pub seed: u64,
    /// Number of Latin-hypercube points evaluated after the corners, before CMA-ES starts (the
    /// initial design is cut to the budget).
    pub initial_samples: usize,
    /// CMA-ES initial step size, as a fraction of the search box's width (which includes the
    /// margins); `None`: [`INITIAL_RADIUS`]` / sqrt(n)` for a search of dimension `n`.
    pub sigma0: Option<f64>,
    /// CMA-ES population size; `None`: Hansen's default `4 + floor(3 ln n)`.
    pub population: Option<usize>,
    /// How far the search box extends beyond the unit box on each side, as a fraction of its
    /// width; points outside are clipped onto the bounds, so extreme inputs (full throttle, no
    /// brake) have a positive probability instead of being approached only in the limit.
    pub bound_margin: f64,
    /// Evaluate the corner inputs first (each input constant at its lower or upper bound).
    pub corners: bool,
    /// Vary only the control points that can change the requirement's value
    /// ([`Problem::active_points`]); later points hold the last varied value.
    pub trim: bool,
}

/// Default initial step of the search as a radius: `sigma0 = INITIAL_RADIUS / sqrt(n)`, so that
/// the first generation's points lie about `INITIAL_RADIUS` search-box widths from the start
/// whatever the dimension (step 0.110 on instance 2's 12 parameters, 0.067 on instance 1's 32).
pub const INITIAL_RADIUS: f64 = 0.38;

impl SearchSettings {
    /// The initial step size of a search of dimension `n`.
    pub fn sigma0_for(&self, n: usize) -> f64 {
        self.sigma0
            .unwrap_or_else(|| INITIAL_RADIUS / (n.max(1) as f64).sqrt())
    }

    /// The dimension a search of `problem` varies: twice its active points with
    /// [`SearchSettings::trim`], else the whole input space's.
    pub fn dimension(&self, problem: &Problem<'_>) -> usize {
        2 * if self.trim {
            problem.active_points
        } else {
            problem.space.points()
        }
    }

    /// The defaults used by `atsim falsify` with `budget` and `seed`.
    pub fn new(budget: usize, seed: u64) -> Self {
        SearchSettings {
            budget,
            seed,
            initial_samples: 50,
            sigma0: None,
            population: None,
            bound_margin: 0.2,
            corners: true,
            trim: true,
        }
    }

    fn validate(&self) -> Result<(), ParamError> {
        if self.budget == 0 {
            return Err(ParamError::new(
                "budget",
                0,
                "must be at least 1 simulation",
            ));
        }
        if let Some(x) = self.sigma0 {
            if !(x.is_finite() && x > 0.0) {
                return Err(ParamError::new(
                    "sigma0",
                    x,
                    "must be a finite number greater than 0",
                ));
            }
        }
        if !(self.bound_margin.is_finite() && (0.0..=10.0).contains(&self.bound_margin)) {
            return Err(ParamError::new(
                "bound_margin",
                self.bound_margin,
                "must lie within 0..10",
            ));
        }
        // Checked before the search (the optimiser refused it only after the initial samples,
        // as "optimiser: population size must be in 2..=1048576, got 0").
        if let Some(p) = self.population {
            if !(2..=MAX_POPULATION).contains(&p) {
                return Err(ParamError::new(
                    "population",
                    p,
                    format!("must lie within 2..={MAX_POPULATION}"),
                ));
            }
        }
        Ok(())
    }
}

/// Outcome of one falsification run.
#[derive(Debug, Clone, PartialEq, Serialize, serde::Deserialize)]
pub struct Falsification {
    /// Whether an input with negative robustness was found.
    pub falsified: bool,
    /// Robustness of the counterexample, or the lowest robustness found.
    pub robustness: f64,
    /// Simulations counted: up to and including the counterexample, or the whole budget used.
    pub simulations: usize,
    /// Simulations actually run (a parallel generation also runs the candidates after the
    /// counterexample).
    pub simulations_run: usize,
    /// The counterexample's (or best) point in the unit box.
    pub best_point: Vec<f64>,
    /// CMA-ES generations evaluated.
    pub generations: usize,
    /// CMA-ES IPOP restarts.
    pub restarts: usize,
    /// Seed of the run.
    pub seed: u64,
    /// Wall time, s.
    pub wall_time_s: f64,
    /// Simulated time of all the runs, s (runs stop once their answer is known).
    #[serde(default)]
    pub simulated_s: f64,
}

/// Searches for a point of `problem`'s input space with negative robustness.
///
/// # Errors
///
/// [`FalsifyError::Invalid`] for a budget of 0 or a bad step size; optimiser configuration
/// errors.
pub fn falsify<M: ParallelMap>(
    problem: &Problem<'_>,
    settings: &SearchSettings,
    map: &M,
) -> Result<Falsification, FalsifyError> {
    settings.validate()?;
    let start = Instant::now();
    let space = &problem.space;
    let active = if settings.trim {
        problem.active_points
    } else {
        space.points()
    };
    let n = 2 * active;
    let budget = settings.budget;
    let m = settings.bound_margin;
    let expand = |z: &[f64]| space.expand(z, active);
    let simulated_s = std::cell::Cell::new(0.0);
    // The inputs whose value came out negative and exact (their run was not cut short).
    let exact_negatives = std::cell::RefCell::new(Vec::<(Vec<f64>, f64)>::new());
    let eval = |xs: &[Vec<f64>]| {
        // Cancelled: no run (NaN ranks worst), the search ends at the next check.
        let runs = map.map(xs.len(), |i| {
            if problem.cancelled() {
                (f64::NAN, 0.0, false)
            } else {
                problem.value_and_duration(&expand(&xs[i]))
            }
        });
        simulated_s.set(simulated_s.get() + runs.iter().map(|r| r.1).sum::<f64>());
        for (i, r) in runs.iter().enumerate() {
            if r.2 && r.0 < 0.0 {
                exact_negatives.borrow_mut().push((expand(&xs[i]), r.0));
            }
        }
        runs.into_iter().map(|r| r.0).collect::<Vec<f64>>()
    };
    // A counterexample's run that stopped where its violation was decided gives only a bound:
    // its exact robustness comes from re-running it (to its horizon), as `atsim check`
    // computes it. A run that was not cut short already has it.
    let finish = |falsified: bool,
                  robustness: f64,
                  simulations: usize,
                  simulations_run: usize,
                  best_point: Vec<f64>,
                  generations: usize,
                  restarts: usize|
     -> Result<Falsification, FalsifyError> {
        let known = exact_negatives
            .borrow()
            .iter()
            .find(|(u, _)| *u == best_point)
            .map(|&(_, v)| v);
        let (falsified, robustness) = if let (true, Some(v)) = (falsified, known) {
            (true, v)
        } else if falsified {
            let mut rec = TraceRecorder::for_formulas([problem.formula])?;
            let (_, d) = problem.monitored(&best_point, &mut rec, false)?;
            simulated_s.set(simulated_s.get() + d);
            let exact = problem.formula.robustness(&rec)?.value;
            (exact < 0.0, exact)
        } else {
            (false, robustness)
        };
        Ok(Falsification {
            falsified,
            robustness,
            simulations,
            simulations_run,
            best_point,
            generations,
            restarts,
            seed: settings.seed,
            wall_time_s: start.elapsed().as_secs_f64(),
            simulated_s: simulated_s.get(),
        })
    };

    // Initial design: the corners, then a Latin hypercube of the search box.
    let mut xs = if settings.corners {
        corner_points(active)
    } else {
        Vec::new()
    };
    let mut rng = Rng::new(settings.seed ^ 0x9e37_79b9_7f4a_7c15);
    // No more points than the budget runs (a huge count would only fill memory).
    xs.extend(latin_hypercube(
        settings.initial_samples.min(budget),
        n,
        -m,
        1.0 + m,
        &mut rng,
    ));
    xs.truncate(budget);
    let k = xs.len();
    let vals = eval(&xs);
    if problem.cancelled() {
        return Err(FalsifyError::Cancelled);
    }
    let mut best: Option<(usize, f64)> = None;
    for (i, &v) in vals.iter().enumerate() {
        if v.is_finite() && best.is_none_or(|(_, b)| v < b) {
            best = Some((i, v));
        }
        if v.is_finite() && v < 0.0 {
            return finish(true, v, i + 1, k, expand(&xs[i]), 0, 0);
        }
    }
    if k == budget {
        let (bx, bf) = best.map_or((vec![0.5; space.dim()], f64::INFINITY), |(i, v)| {
            (expand(&xs[i]), v)
        });
        return finish(false, bf, k, k, bx, 0, 0);
    }

    let mut opt = Cmaes::new(CmaesConfig {
        sigma0: settings.sigma0_for(n),
        population: settings.population,
        seed: settings.seed,
        restarts: true,
        ..CmaesConfig::new(vec![-m; n], vec![1.0 + m; n])
    })?;
    let r = minimize(&mut opt, budget - k, 0.0, eval, |_, _| {});
    if problem.cancelled() {
        return Err(FalsifyError::Cancelled);
    }
    let falsified = r.reason == StopReason::TargetReached;
    let (bx, bf) = match best {
        Some((i, v)) if v < r.best_f => (expand(&xs[i]), v),
        _ => (expand(&r.best_x), r.best_f),
    };
    finish(
        falsified,
        bf,
        k + r.evaluations,
        k + r.evaluated,
        bx,
        r.generations,
        opt.restarts(),
    )
}

/// The corner inputs of a search space with `active` points per input: throttle at its upper
/// then its lower bound, each with brake at its lower then its upper bound
/// (`(1, 0), (1, 1), (0, 0), (0, 1)`), each input constant.
fn corner_points(active: usize) -> Vec<Vec<f64>> {
    [(1.0, 0.0), (1.0, 1.0), (0.0, 0.0), (0.0, 1.0)]
        .iter()
        .map(|&(t, b)| {
            std::iter::repeat_n(t, active)
                .chain(std::iter::repeat_n(b, active))
                .collect()
        })
        .collect()
}

/// `count` points of a Latin hypercube in `[lo, hi]^n`: each coordinate's range is cut into
/// `count` equal strata, each stratum holds exactly one point (at a uniform position within
/// it), and the strata are paired across coordinates by independent random permutations.
fn latin_hypercube(count: usize, n: usize, lo: f64, hi: f64, rng: &mut Rng) -> Vec<Vec<f64>> {
    let mut xs = vec![vec![0.0; n]; count];
    let mut perm: Vec<usize> = (0..count).collect();
    for j in 0..n {
        for i in (1..count).rev() {
            perm.swap(i, rng.below(i + 1));
        }
        for (x, &p) in xs.iter_mut().zip(&perm) {
            x[j] = lo + (hi - lo) * (p as f64 + rng.uniform()) / count as f64;
        }
    }
    xs
}

/// One trial of a campaign.
#[derive(Debug, Clone, PartialEq, Serialize, serde::Deserialize)]
pub struct Trial {
    /// 0-based trial number.
    pub trial: usize,
    /// Its outcome (its seed is `S + trial`).
    #[serde(flatten)]
    pub result: Falsification,
}

/// The ARCH protocol's statistics over the trials of a campaign.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Campaign {
    /// Number of trials.
    pub trials: usize,
    /// Trials that found a counterexample.
    pub successes: usize,
    /// `successes / trials`.
    pub success_rate: f64,
    /// Mean simulations over the successful trials (`None` without any).
    pub mean_simulations: Option<f64>,
    /// Median simulations over the successful trials (`None` without any).
    pub median_simulations: Option<f64>,
    /// Mean of the best robustness of the failed trials (`None` without any).
    pub mean_robustness_failures: Option<f64>,
    /// Simulations run over all trials.
    pub simulations_run: usize,
    /// Wall time of the whole campaign, s.
    pub wall_time_s: f64,
    /// Every trial.
    pub per_trial: Vec<Trial>,
}

/// Median of a non-empty slice (the mean of the middle two for an even length).
fn median(v: &mut [f64]) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    Some(if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    })
}

fn mean(v: &[f64]) -> Option<f64> {
    (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
}

/// Runs `trials` independent falsifications, trial `i` with seed `settings.seed + i`, the
/// trials themselves through `map` too.
///
/// # Errors
///
/// As [`falsify`], and [`FalsifyError::Invalid`] for `trials = 0`.
pub fn campaign<M: ParallelMap>(
    problem: &Problem<'_>,
    settings: &SearchSettings,
    trials: usize,
    map: &M,
) -> Result<Campaign, FalsifyError> {
    if trials == 0 {
        return Err(ParamError::new("trials", 0, "must be at least 1").into());
    }
    settings.validate()?;
    let start = Instant::now();
    let results = map.map(trials, |i| {
        let s = SearchSettings {
            seed: settings.seed.wrapping_add(i as u64),
            ..settings.clone()
        };
        falsify(problem, &s, map)
    });
    let mut per_trial = Vec::with_capacity(trials);
    for (trial, r) in results.into_iter().enumerate() {
        per_trial.push(Trial { trial, result: r? });
    }
    Ok(Campaign::from_trials(
        per_trial,
        start.elapsed().as_secs_f64(),
    ))
}

impl Campaign {
    /// The statistics of `per_trial` (run anywhere, e.g. spread over a cluster's workers),
    /// which took `wall_time_s` in all.
    pub fn from_trials(per_trial: Vec<Trial>, wall_time_s: f64) -> Campaign {
        let trials = per_trial.len();
        let wins: Vec<f64> = per_trial
            .iter()
            .filter(|t| t.result.falsified)
            .map(|t| t.result.simulations as f64)
            .collect();
        let fails: Vec<f64> = per_trial
            .iter()
            .filter(|t| !t.result.falsified)
            .map(|t| t.result.robustness)
            .collect();
        let successes = wins.len();
        Campaign {
            trials,
            successes,
            success_rate: if trials == 0 {
                0.0
            } else {
                successes as f64 / trials as f64
            },
            mean_simulations: mean(&wins),
            median_simulations: median(&mut wins.clone()),
            mean_robustness_failures: mean(&fails),
            simulations_run: per_trial.iter().map(|t| t.result.simulations_run).sum(),
            wall_time_s,
            per_trial,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::analysis::stl::BUILTIN_NAMES;
    use crate::preset;
    use crate::simulation::MemoryRecorder;

    fn model() -> Model {
        Model::new(preset::sldemo()).unwrap()
    }

    #[test]
    fn settings_are_checked_before_the_search() {
        let mut s = SearchSettings::new(10, 1);
        s.population = Some(1);
        assert_eq!(
            s.validate().unwrap_err().to_string(),
            "population = 1: must lie within 2..=1048576"
        );
        s.population = Some(2);
        s.validate().unwrap();
    }

    #[test]
    fn instance_two_is_piecewise_constant_with_5_s_spacing_within_bounds() {
        let space = InputSpace::arch(Instance::Two);
        assert_eq!(space.dim(), 12);
        let mut rng = Rng::new(7);
        for _ in 0..200 {
            let u: Vec<f64> = (0..12).map(|_| 3.0 * rng.uniform() - 1.0).collect();
            let s = space.scenario(&u);
            s.validate().unwrap();
            assert_eq!(s.duration_s, 30.0);
            for sig in [&s.throttle_pct, &s.brake_nm] {
                assert_eq!(sig.interpolation, Interpolation::Previous);
                assert_eq!(sig.points[0][0], 0.0);
                for w in sig.points.windows(2) {
                    assert!(w[1][0] - w[0][0] >= 5.0, "{w:?}");
                }
                assert!(sig.points.last().unwrap()[0] < 30.0);
            }
            assert!(s
                .throttle_pct
                .points
                .iter()
                .all(|p| (0.0..=100.0).contains(&p[1])));
            assert!(s
                .brake_nm
                .points
                .iter()
                .all(|p| (0.0..=BRAKE_MAX_NM).contains(&p[1])));
        }
        let s = space.scenario(&[1.0; 12]);
        assert_eq!(s.throttle_pct.points[3], [15.0, 100.0]);
        assert_eq!(s.brake_nm.points[5], [25.0, 325.0 * NM_PER_LBF_FT]);
        // NaN and missing components read as 0.
        let s = space.scenario(&[f64::NAN]);
        assert!(s.throttle_pct.points.iter().all(|p| p[1] == 0.0));
    }

    #[test]
    fn instance_one_is_piecewise_linear_every_2_s() {
        let space = InputSpace::arch(Instance::One);
        assert_eq!(space.points(), 16);
        assert_eq!(space.dim(), 32);
        let s = space.scenario(&vec![0.5; 32]);
        s.validate().unwrap();
        assert_eq!(s.throttle_pct.interpolation, Interpolation::Linear);
        assert_eq!(s.throttle_pct.points.last(), Some(&[30.0, 50.0]));
        assert!(s
            .throttle_pct
            .points
            .windows(2)
            .all(|w| w[1][0] - w[0][0] == 2.0));
        assert!(Instance::from_number(3).is_err());
        assert_eq!(Instance::from_number(1).map(Instance::number), Ok(1));
    }

    #[test]
    fn active_points_follow_the_horizon() {
        let one = InputSpace::arch(Instance::One);
        let two = InputSpace::arch(Instance::Two);
        // Linear: the point at 22 s acts on (20, 24), beyond a 20 s horizon.
        assert_eq!(one.active_points(20.0), 11);
        assert_eq!(one.active_points(10.0), 6);
        assert_eq!(one.active_points(10.5), 7);
        assert_eq!(one.active_points(0.0), 1);
        assert_eq!(one.active_points(f64::INFINITY), 16);
        // Held values: the segment starting at 20 s holds at 20 s itself.
        assert_eq!(two.active_points(20.0), 5);
        assert_eq!(two.active_points(19.9), 4);
        assert_eq!(two.active_points(32.6), 6);
        let m = model();
        for (name, one_pts, two_pts) in [("AT1", 11, 5), ("AT2", 6, 3), ("AT6b", 16, 6)] {
            let f = Formula::builtin(name).unwrap();
            assert_eq!(
                Problem::new(&m, &f, one.clone()).unwrap().active_points(),
                one_pts
            );
            assert_eq!(
                Problem::new(&m, &f, two.clone()).unwrap().active_points(),
                two_pts
            );
        }
        // Expanding: later points hold the last active value; components are clipped.
        let u = two.expand(&[0.2, 1.5, -1.0, 0.7], 2);
        assert_eq!(
            u,
            vec![0.2, 1.0, 1.0, 1.0, 1.0, 1.0, 0.0, 0.7, 0.7, 0.7, 0.7, 0.7]
        );
        assert_eq!(two.expand(&u, 6), u);
    }

    /// The trimmed search's robustness is that of the full input with the later points at any
    /// value: they do not change the requirement.
    #[test]
    fn points_after_the_horizon_do_not_change_the_robustness() {
        let m = model();
        let space = InputSpace::arch(Instance::One);
        let mut rng = Rng::new(11);
        for name in ["AT1", "AT2"] {
            let f = Formula::builtin(name).unwrap();
            let p = Problem::new(&m, &f, space.clone()).unwrap();
            let a = p.active_points();
            let z: Vec<f64> = (0..2 * a).map(|_| rng.uniform()).collect();
            let held = space.expand(&z, a);
            let mut other = held.clone();
            for i in 0..16 {
                if i >= a {
                    other[i] = rng.uniform();
                    other[16 + i] = rng.uniform();
                }
            }
            assert_ne!(held, other);
            assert_eq!(p.value(&held), p.value(&other), "{name}");
        }
    }

    #[test]
    fn latin_hypercube_fills_every_stratum_once() {
        let mut rng = Rng::new(5);
        let xs = latin_hypercube(10, 3, -0.2, 1.2, &mut rng);
        assert_eq!(xs.len(), 10);
        for j in 0..3 {
            let mut strata: Vec<usize> = xs
                .iter()
                .map(|x| ((x[j] + 0.2) / 1.4 * 10.0).floor() as usize)
                .collect();
            strata.sort_unstable();
            assert_eq!(strata, (0..10).collect::<Vec<_>>());
        }
        assert!(latin_hypercube(0, 3, 0.0, 1.0, &mut rng).is_empty());
    }

    #[test]
    fn default_step_keeps_the_initial_radius() {
        let s = SearchSettings::new(10, 1);
        assert!((s.sigma0_for(12) - 0.38 / 12f64.sqrt()).abs() < 1e-12);
        assert!((s.sigma0_for(32) * 32f64.sqrt() - INITIAL_RADIUS).abs() < 1e-12);
        let fixed = SearchSettings {
            sigma0: Some(0.3),
            ..s
        };
        assert_eq!(fixed.sigma0_for(32), 0.3);
    }

    #[test]
    fn the_corner_input_falsifies_at1_on_instance_one_at_once() {
        let m = model();
        let f = Formula::builtin("AT1").unwrap();
        let p = Problem::new(&m, &f, InputSpace::arch(Instance::One)).unwrap();
        let r = falsify(&p, &SearchSettings::new(300, 1), &Serial).unwrap();
        assert!(r.falsified && r.simulations == 1, "{r:?}");
        assert_eq!(r.best_point.len(), 32);
        assert!(r.best_point[..16].iter().all(|&u| u == 1.0));
        assert!(r.best_point[16..].iter().all(|&u| u == 0.0));
        // Without the corners the plain search does not find it within a short budget.
        let plain = SearchSettings {
            corners: false,
            initial_samples: 0,
            ..SearchSettings::new(60, 1)
        };
        assert!(!falsify(&p, &plain, &Serial).unwrap().falsified);
    }

    #[test]
    fn signal_names_and_values() {
        let s = Sample {
            time_s: 1.5,
            gear: 3,
            vehicle_speed_mps: 44.704,
            engine_speed_rpm: 2500.0,
            ..Sample::default()
        };
        assert_eq!(sample_value(&s, "speed_mph"), Some(100.0));
        assert_eq!(sample_value(&s, "rpm"), Some(2500.0));
        assert_eq!(sample_value(&s, "gear"), Some(3.0));
        assert_eq!(sample_value(&s, "time_s"), Some(1.5));
        assert_eq!(sample_value(&s, "nope"), None);
        assert!(signals()
            .take(SIGNAL_COLUMNS.len())
            .eq(SIGNAL_COLUMNS.iter().copied()));
        for n in signals() {
            assert!(sample_value(&s, n).is_some(), "{n}");
        }
        let e = TraceRecorder::new(&["speed", "rpm"])
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("unknown signal `speed`") && e.contains("speed_mph"),
            "{e}"
        );
    }

    /// The search's truncated, column-selective recording gives the robustness of the full run
    /// recorded in memory, for every built-in requirement on a few inputs.
    #[test]
    fn recorder_robustness_equals_full_run_robustness() {
        let m = model();
        let space = InputSpace::arch(Instance::Two);
        let mut rng = Rng::new(3);
        let points: Vec<Vec<f64>> = (0..3)
            .map(|_| (0..12).map(|_| rng.uniform()).collect())
            .chain([vec![1.0; 6].into_iter().chain(vec![0.0; 6]).collect()])
            .collect();
        for u in &points {
            let mut full = MemoryRecorder::default();
            simulate(&m, &space.scenario(u), &RunOptions::default(), &mut full).unwrap();
            let all =
                TraceRecorder::from_samples(&signals().collect::<Vec<_>>(), &full.samples).unwrap();
            for name in BUILTIN_NAMES {
                let f = Formula::builtin(name).unwrap();
                let p = Problem::new(&m, &f, space.clone()).unwrap();
                let fast = p.robustness(u).unwrap();
                let slow = f.robustness(&all).unwrap();
                assert_eq!(fast, slow, "{name} at {u:?}");
            }
        }
    }

    #[test]
    fn full_throttle_corner_falsifies_at1_and_at2() {
        let m = model();
        let space = InputSpace::arch(Instance::Two);
        let corner: Vec<f64> = [1.0; 6].into_iter().chain([0.0; 6]).collect();
        for name in ["AT1", "AT2"] {
            let f = Formula::builtin(name).unwrap();
            let p = Problem::new(&m, &f, space.clone()).unwrap();
            let r = p.robustness(&corner).unwrap();
            assert!(r.value < 0.0 && !r.holds, "{name}: {r:?}");
        }
    }

    #[test]
    fn bad_settings_are_errors() {
        let m = model();
        let f = Formula::builtin("AT1").unwrap();
        let p = Problem::new(&m, &f, InputSpace::arch(Instance::Two)).unwrap();
        let e = falsify(&p, &SearchSettings::new(0, 1), &Serial).unwrap_err();
        assert!(e.to_string().contains("budget"), "{e}");
        let e = campaign(&p, &SearchSettings::new(10, 1), 0, &Serial).unwrap_err();
        assert!(e.to_string().contains("trials"), "{e}");
        let g = Formula::parse("always x < 1").unwrap();
        assert!(Problem::new(&m, &g, InputSpace::arch(Instance::Two)).is_err());
    }

    #[test]
    fn falsify_is_deterministic_and_respects_the_budget() {
        let m = model();
        let f = Formula::parse("always[0,10] speed_mph < 60").unwrap();
        let p = Problem::new(&m, &f, InputSpace::arch(Instance::Two)).unwrap();
        assert_eq!(p.sim_duration_s(), 11.0);
        let s = SearchSettings::new(40, 5);
        let a = falsify(&p, &s, &Serial).unwrap();
        let b = falsify(&p, &s, &Serial).unwrap();
        assert_eq!(a.falsified, b.falsified);
        assert_eq!(a.simulations, b.simulations);
        assert_eq!(a.best_point, b.best_point);
        assert!(a.simulations <= 40 && a.simulations_run <= 40);
        if a.falsified {
            assert!(a.robustness < 0.0);
            assert_eq!(p.robustness(&a.best_point).unwrap().value, a.robustness);
            // The search's value stopped at the violation: an upper bound below 0.
            let v = p.value(&a.best_point);
            assert!(v < 0.0 && v >= a.robustness, "{v} {}", a.robustness);
        }
    }

    #[test]
    fn a_set_cancel_flag_stops_the_search_and_a_campaign() {
        let m = model();
        let f = Formula::parse("always[0,30] speed_mph < 200").unwrap();
        let flag = AtomicBool::new(false);
        let p = Problem::new(&m, &f, InputSpace::arch(Instance::One))
            .unwrap()
            .cancelled_by(&flag);
        // Not set: the search runs as without a flag.
        let s = SearchSettings::new(12, 3);
        let plain = Problem::new(&m, &f, InputSpace::arch(Instance::One)).unwrap();
        let a = falsify(&p, &s, &Serial).unwrap();
        assert_eq!(
            a.best_point,
            falsify(&plain, &s, &Serial).unwrap().best_point
        );
        assert_eq!(a.simulations_run, 12);
        // Set: no further run, the error names it, however large the budget.
        flag.store(true, Ordering::Relaxed);
        let start = Instant::now();
        let big = SearchSettings::new(1_000_000, 3);
        assert_eq!(
            falsify(&p, &big, &Serial).unwrap_err(),
            FalsifyError::Cancelled
        );
        assert_eq!(
            campaign(&p, &big, 4, &Serial).unwrap_err().to_string(),
            "cancelled"
        );
        assert!(start.elapsed().as_secs_f64() < 30.0);
    }

    /// The problem as it was before the online monitor: every run to `ceil(horizon) + 1 s`,
    /// robustness by the offline evaluation.
    fn offline<'a>(p: &Problem<'a>) -> Problem<'a> {
        Problem {
            monitor: None,
            ..p.clone()
        }
    }

    #[test]
    fn monitored_values_are_exact_or_a_decided_violation() {
        let m = model();
        let mut rng = Rng::new(7);
        for name in ["AT1", "AT2", "AT51", "AT53", "AT6a", "AT6abc"] {
            let f = Formula::builtin(name).unwrap();
            let p = Problem::new(&m, &f, InputSpace::arch(Instance::Two)).unwrap();
            let q = offline(&p);
            for k in 0..6 {
                let u: Vec<f64> = (0..p.space().dim())
                    .map(|i| {
                        if k == 0 {
                            f64::from(i < 6)
                        } else {
                            rng.uniform()
                        }
                    })
                    .collect();
                let exact = q.value(&u);
                assert_eq!(p.robustness(&u).unwrap().value, exact, "{name} {k}");
                let v = p.value(&u);
                if exact >= 0.0 {
                    assert_eq!(v.to_bits(), exact.to_bits(), "{name} {k}");
                } else {
                    assert!(v < 0.0 && v >= exact, "{name} {k}: {v} vs {exact}");
                }
            }
        }
    }

    #[test]
    fn early_stops_find_the_same_counterexample_with_the_same_robustness() {
        // The README's falsification set-up (sldemo, instance 2, seed 1) on requirements found
        // at once (AT1), by the initial design or by CMA-ES.
        let m = model();
        // AT6a's violation needs its premise over all 30 s: no run stops before the end.
        for (name, shorter) in [("AT1", true), ("AT53", true), ("AT6a", false)] {
            let f = Formula::builtin(name).unwrap();
            let p = Problem::new(&m, &f, InputSpace::arch(Instance::Two)).unwrap();
            let s = SearchSettings::new(300, 1);
            let now = falsify(&p, &s, &Serial).unwrap();
            let before = falsify(&offline(&p), &s, &Serial).unwrap();
            assert!(now.falsified, "{name}");
            assert_eq!(now.falsified, before.falsified, "{name}");
            assert_eq!(now.simulations, before.simulations, "{name}");
            assert_eq!(now.best_point, before.best_point, "{name}");
            assert_eq!(
                now.robustness.to_bits(),
                before.robustness.to_bits(),
                "{name}"
            );
            let (a, b) = (now.simulated_s, before.simulated_s);
            assert!(if shorter { a < b } else { a <= b }, "{name}: {a} vs {b}");
        }
    }
}

#[cfg(test)]
mod benchmark_scenario_tests {
    use super::*;

    #[test]
    fn sampled_inputs_give_the_input_space_scenario() {
        let space = InputSpace::arch(Instance::Two);
        let u: Vec<f64> = (0..space.dim()).map(|i| (i as f64 * 0.37) % 1.0).collect();
        let (throttle, brake_nm) = space.values(&u);
        let brake_lbf_ft: Vec<f64> = brake_nm.iter().map(|b| b / NM_PER_LBF_FT).collect();
        let mut times = space.times_s.clone();
        let mut throttle2 = throttle.clone();
        let mut brake2 = brake_lbf_ft.clone();
        // The benchmark's end time as a last sample, holding the last values.
        times.push(space.horizon_s);
        throttle2.push(*throttle.last().unwrap());
        brake2.push(*brake_lbf_ft.last().unwrap());
        let s = benchmark_scenario(&times, &throttle2, &brake2, Interpolation::Previous).unwrap();
        let want = space.scenario(&u);
        assert_eq!(s.duration_s, want.duration_s);
        assert_eq!(s.throttle_pct.points[..6], want.throttle_pct.points[..]);
        for (a, b) in s.brake_nm.points.iter().zip(&want.brake_nm.points) {
            assert_eq!(a[0], b[0]);
            assert!((a[1] - b[1]).abs() <= 1e-12 * b[1].abs().max(1.0));
        }
    }

    #[test]
    fn bad_samples_are_named() {
        let e = benchmark_scenario(&[0.0, 1.0], &[0.0], &[0.0, 0.0], Interpolation::Linear)
            .unwrap_err();
        assert_eq!(e.field, "throttle");
        let e = benchmark_scenario(
            &[0.0, 1.0],
            &[0.0, 120.0],
            &[0.0, 0.0],
            Interpolation::Linear,
        )
        .unwrap_err();
        assert_eq!(e.field, "throttle_pct.points[1]");
        let e = benchmark_scenario(&[], &[], &[], Interpolation::Linear).unwrap_err();
        assert_eq!(e.field, "times");
        let e = benchmark_scenario(
            &[0.0, 1.0, 1.0],
            &[0.0, 1.0, 2.0],
            &[0.0, 0.0, 0.0],
            Interpolation::Linear,
        )
        .unwrap_err();
        assert_eq!(
            e.to_string(),
            "times[2] = 1: times must be strictly increasing, but 1 does not come after 1"
        );
        // The times are the caller's `times`, not a scenario's fields.
        let e = benchmark_scenario(&[1.0, 0.0], &[0.0; 2], &[0.0; 2], Interpolation::Linear)
            .unwrap_err();
        assert_eq!(
            e.to_string(),
            "times[1] = 0: times must be strictly increasing, but 0 does not come after 1"
        );
        let e = benchmark_scenario(&[0.0], &[0.0], &[0.0], Interpolation::Linear).unwrap_err();
        assert_eq!(
            e.to_string(),
            "times[0] = 0: the last time must be after 0 s (the run starts at 0 s)"
        );
        let e = benchmark_scenario(
            &[0.0, f64::NAN],
            &[0.0; 2],
            &[0.0; 2],
            Interpolation::Linear,
        )
        .unwrap_err();
        assert_eq!(e.to_string(), "times[1] = NaN: must be a finite number");
    }

    #[test]
    fn campaign_statistics_from_trials() {
        let t = |trial: usize, falsified: bool, sims: usize, rob: f64| Trial {
            trial,
            result: Falsification {
                falsified,
                robustness: rob,
                simulations: sims,
                simulations_run: sims + 1,
                best_point: vec![],
                generations: 0,
                restarts: 0,
                seed: trial as u64,
                wall_time_s: 0.0,
                simulated_s: 0.0,
            },
        };
        let c = Campaign::from_trials(
            vec![
                t(0, true, 10, -1.0),
                t(1, false, 30, 2.0),
                t(2, true, 20, -0.5),
            ],
            1.5,
        );
        assert_eq!(c.trials, 3);
        assert_eq!(c.successes, 2);
        assert_eq!(c.mean_simulations, Some(15.0));
        assert_eq!(c.median_simulations, Some(15.0));
        assert_eq!(c.mean_robustness_failures, Some(2.0));
        assert_eq!(c.simulations_run, 63);
        assert_eq!(c.wall_time_s, 1.5);
    }
}
