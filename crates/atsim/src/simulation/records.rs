//! What a run produces: the output sample and its columns, the shift records, the recorders,
//! and the trackers of extremes, shift jerk and trace following.

use super::*;
use crate::units::MPS_PER_MPH;

/// One output sample, SI plus the customary rpm and km/h.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Sample {
    /// Time, s.
    pub time_s: f64,
    /// Throttle, %.
    pub throttle_pct: f64,
    /// Brake torque demand at the wheels, N m.
    pub brake_nm: f64,
    /// Road grade, %.
    pub grade_pct: f64,
    /// Gear engaged (1-based).
    pub gear: usize,
    /// Engine speed, rpm.
    pub engine_speed_rpm: f64,
    /// Engine torque, N m.
    pub engine_torque_nm: f64,
    /// Pump (impeller) torque, N m.
    pub impeller_torque_nm: f64,
    /// Turbine speed, rpm.
    pub turbine_speed_rpm: f64,
    /// Turbine torque, N m.
    pub turbine_torque_nm: f64,
    /// Converter speed ratio.
    pub speed_ratio: f64,
    /// Torque delivered to the wheels by the driveline, N m.
    pub traction_torque_nm: f64,
    /// Vehicle speed, m/s.
    pub vehicle_speed_mps: f64,
    /// Vehicle speed, km/h.
    pub vehicle_speed_kmh: f64,
    /// Vehicle acceleration, m/s^2.
    pub acceleration_mps2: f64,
    /// Slip ratio of the driven wheels (0 without a tyre model).
    pub wheel_slip: f64,
    /// Distance travelled, m.
    pub distance_m: f64,
    /// Driveline twist, rad.
    pub driveline_twist_rad: f64,
    /// Friction torque of rolling resistance and brake acting at the wheels, N m.
    pub friction_torque_nm: f64,
    /// Fuel rate, g/s.
    pub fuel_rate_gps: f64,
    /// Fuel burnt since the start, g.
    pub fuel_g: f64,
    /// Torque carried by the lock-up clutch, N m.
    pub lockup_torque_nm: f64,
    /// The lock-up clutch is stuck (converter bridged).
    pub lockup_locked: bool,
    /// Torque of the clutch of the engaged gear (the off-going one in a shift), at the turbine
    /// shaft, N m.
    pub gear_clutch_nm: f64,
    /// Torque of the on-coming clutch during a clutch-to-clutch shift (0 otherwise), N m.
    pub oncoming_clutch_nm: f64,
    /// 0 in gear, 1 while the off-going clutch still holds (torque phase), 2 while both slip
    /// (inertia phase).
    pub shift_phase: u8,
}

/// Reads one signal of a sample.
pub type SampleGetter = fn(&Sample) -> f64;

/// One signal of a run: what the `signals.csv` column, the STL signal name, the Python
/// `signals` / `to_pandas()` column and the documentation are made from ([`SIGNALS`]).
#[derive(Debug, Clone, Copy)]
pub struct SignalInfo {
    /// The name: the `signals.csv` column and the name requirements use.
    pub name: &'static str,
    /// Its unit (`1` for a pure number).
    pub unit: &'static str,
    /// What it is, in a few words.
    pub description: &'static str,
    /// How to read it from a sample.
    pub get: SampleGetter,
    /// A whole number (a count, a flag or a phase), kept as an integer where types matter.
    pub integer: bool,
    /// A `signals.csv` column (false: a name requirements may use, derived from a column).
    pub column: bool,
    /// For a derived signal: the column it is computed from and how, so that a trace from
    /// outside (a `signals.csv`, a measurement) gets it too.
    pub derived_from: Option<(&'static str, ColumnMap)>,
}

/// How a derived signal is computed from its column's value.
pub type ColumnMap = fn(f64) -> f64;

/// Every signal of a run, in one table: first the `signals.csv` columns in file order, then
/// the names derived from them that requirements may use (the ARCH-COMP benchmark's
/// `speed_mph` and `rpm`). The column list, the STL signal names, the Python columns and
/// the README's table come from here; adding a signal is one entry (and its [`Sample`] field).
pub const SIGNALS: &[SignalInfo] = &[
    SignalInfo {
        name: "time_s",
        unit: "s",
        description: "time",
        get: |s| s.time_s,
        integer: false,
        column: true,
        derived_from: None,
    },
    SignalInfo {
        name: "throttle_pct",
        unit: "%",
        description: "throttle (input)",
        get: |s| s.throttle_pct,
        integer: false,
        column: true,
        derived_from: None,
    },
    SignalInfo {
        name: "brake_nm",
        unit: "N m",
        description: "brake torque demand at the wheels (input)",
        get: |s| s.brake_nm,
        integer: false,
        column: true,
        derived_from: None,
    },
    SignalInfo {
        name: "grade_pct",
        unit: "%",
        description: "road grade (input)",
        get: |s| s.grade_pct,
        integer: false,
        column: true,
        derived_from: None,
    },
    SignalInfo {
        name: "gear",
        unit: "1",
        description: "gear engaged (1 = first); changes when a shift is complete",
        get: |s| s.gear as f64,
        integer: true,
        column: true,
        derived_from: None,
    },
    SignalInfo {
        name: "engine_speed_rpm",
        unit: "rpm",
        description: "engine speed",
        get: |s| s.engine_speed_rpm,
        integer: false,
        column: true,
        derived_from: None,
    },
    SignalInfo {
        name: "engine_torque_nm",
        unit: "N m",
        description: "engine torque",
        get: |s| s.engine_torque_nm,
        integer: false,
        column: true,
        derived_from: None,
    },
    SignalInfo {
        name: "impeller_torque_nm",
        unit: "N m",
        description: "pump torque, the converter's load on the engine (negative when the wheels drive the engine)",
        get: |s| s.impeller_torque_nm,
        integer: false,
        column: true,
        derived_from: None,
    },
    SignalInfo {
        name: "turbine_speed_rpm",
        unit: "rpm",
        description: "converter turbine speed",
        get: |s| s.turbine_speed_rpm,
        integer: false,
        column: true,
        derived_from: None,
    },
    SignalInfo {
        name: "turbine_torque_nm",
        unit: "N m",
        description: "converter turbine torque",
        get: |s| s.turbine_torque_nm,
        integer: false,
        column: true,
        derived_from: None,
    },
    SignalInfo {
        name: "speed_ratio",
        unit: "1",
        description: "converter speed ratio, turbine / pump speed",
        get: |s| s.speed_ratio,
        integer: false,
        column: true,
        derived_from: None,
    },
    SignalInfo {
        name: "traction_torque_nm",
        unit: "N m",
        description: "torque the driveline delivers to the wheels (the paper's T_x)",
        get: |s| s.traction_torque_nm,
        integer: false,
        column: true,
        derived_from: None,
    },
    SignalInfo {
        name: "vehicle_speed_mps",
        unit: "m/s",
        description: "vehicle speed",
        get: |s| s.vehicle_speed_mps,
        integer: false,
        column: true,
        derived_from: None,
    },
    SignalInfo {
        name: "vehicle_speed_kmh",
        unit: "km/h",
        description: "vehicle speed",
        get: |s| s.vehicle_speed_kmh,
        integer: false,
        column: true,
        derived_from: None,
    },
    SignalInfo {
        name: "acceleration_mps2",
        unit: "m/s^2",
        description: "vehicle acceleration",
        get: |s| s.acceleration_mps2,
        integer: false,
        column: true,
        derived_from: None,
    },
    SignalInfo {
        name: "distance_m",
        unit: "m",
        description: "distance travelled",
        get: |s| s.distance_m,
        integer: false,
        column: true,
        derived_from: None,
    },
    SignalInfo {
        name: "driveline_twist_rad",
        unit: "rad",
        description: "twist of the compliant driveline",
        get: |s| s.driveline_twist_rad,
        integer: false,
        column: true,
        derived_from: None,
    },
    SignalInfo {
        name: "friction_torque_nm",
        unit: "N m",
        description: "rolling resistance plus brake acting at the wheels",
        get: |s| s.friction_torque_nm,
        integer: false,
        column: true,
        derived_from: None,
    },
    SignalInfo {
        name: "fuel_rate_gps",
        unit: "g/s",
        description: "fuel rate (0 without a fuel model)",
        get: |s| s.fuel_rate_gps,
        integer: false,
        column: true,
        derived_from: None,
    },
    SignalInfo {
        name: "fuel_g",
        unit: "g",
        description: "fuel burnt so far (0 without a fuel model)",
        get: |s| s.fuel_g,
        integer: false,
        column: true,
        derived_from: None,
    },
    SignalInfo {
        name: "lockup_torque_nm",
        unit: "N m",
        description: "torque of the lock-up clutch",
        get: |s| s.lockup_torque_nm,
        integer: false,
        column: true,
        derived_from: None,
    },
    SignalInfo {
        name: "lockup_locked",
        unit: "1",
        description: "1 while the lock-up clutch is stuck, else 0",
        get: |s| f64::from(u8::from(s.lockup_locked)),
        integer: true,
        column: true,
        derived_from: None,
    },
    SignalInfo {
        name: "gear_clutch_nm",
        unit: "N m",
        description: "torque at the turbine shaft of the engaged gear's clutch (the off-going one during a shift)",
        get: |s| s.gear_clutch_nm,
        integer: false,
        column: true,
        derived_from: None,
    },
    SignalInfo {
        name: "oncoming_clutch_nm",
        unit: "N m",
        description: "torque at the turbine shaft of the on-coming clutch (0 outside shifts)",
        get: |s| s.oncoming_clutch_nm,
        integer: false,
        column: true,
        derived_from: None,
    },
    SignalInfo {
        name: "shift_phase",
        unit: "1",
        description: "0 in gear, 1 torque phase, 2 inertia phase",
        get: |s| f64::from(s.shift_phase),
        integer: true,
        column: true,
        derived_from: None,
    },
    SignalInfo {
        name: "wheel_slip",
        unit: "1",
        description: "longitudinal slip ratio of the driven wheels (0 without a tyre model)",
        get: |s| s.wheel_slip,
        integer: false,
        column: true,
        derived_from: None,
    },
    SignalInfo {
        name: "speed_mph",
        unit: "mph",
        description: "vehicle speed in mph (the ARCH-COMP benchmark's `speed`)",
        get: |s| s.vehicle_speed_mps / MPS_PER_MPH,
        integer: false,
        column: false,
        derived_from: Some(("vehicle_speed_mps", |v| v / MPS_PER_MPH)),
    },
    SignalInfo {
        name: "rpm",
        unit: "rpm",
        description: "engine speed (the ARCH-COMP benchmark's `rpm`)",
        get: |s| s.engine_speed_rpm,
        integer: false,
        column: false,
        derived_from: Some(("engine_speed_rpm", |v| v)),
    },
];

/// Number of `signals.csv` columns: the leading [`SIGNALS`] with `column` set (checked at
/// compile time to come first).
pub const SAMPLE_COLUMN_COUNT: usize = {
    let mut n = 0;
    while n < SIGNALS.len() && SIGNALS[n].column {
        n += 1;
    }
    let mut i = n;
    while i < SIGNALS.len() {
        assert!(!SIGNALS[i].column, "the columns come first in SIGNALS");
        assert!(
            SIGNALS[i].derived_from.is_some(),
            "a signal that is no column is derived"
        );
        i += 1;
    }
    n
};

/// The `signals.csv` columns, in file order (the first [`SAMPLE_COLUMN_COUNT`] [`SIGNALS`]).
pub const SAMPLE_COLUMNS: &[SignalInfo] = SIGNALS.split_at(SAMPLE_COLUMN_COUNT).0;

/// The signals derived from columns (the rest of [`SIGNALS`]).
pub const DERIVED_SIGNALS: &[SignalInfo] = SIGNALS.split_at(SAMPLE_COLUMN_COUNT).1;

const COLUMN_NAMES: [&str; SAMPLE_COLUMN_COUNT] = {
    let mut a = [""; SAMPLE_COLUMN_COUNT];
    let mut i = 0;
    while i < SAMPLE_COLUMN_COUNT {
        a[i] = SIGNALS[i].name;
        i += 1;
    }
    a
};

/// The names of [`SAMPLE_COLUMNS`]: the `signals.csv` header.
pub const SIGNAL_COLUMNS: &[&str] = &COLUMN_NAMES;

/// The signal named `name` (a column or a derived signal).
pub fn signal_info(name: &str) -> Option<&'static SignalInfo> {
    SIGNALS.iter().find(|c| c.name == name)
}

/// A gear change.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ShiftEvent {
    /// Time it was commanded, s.
    pub time_s: f64,
    /// How long it took until the on-coming clutch stuck, s (0 for an instant ratio change).
    pub duration_s: f64,
    /// Energy dissipated in the shift clutches, J (for an instant change: the kinetic energy
    /// the ratio step took away).
    pub clutch_energy_j: f64,
    /// Largest vehicle jerk `|da/dt|` from the sampled acceleration, from the command to 0.5 s
    /// after the end, m/s^3.
    pub peak_jerk_mps3: f64,
    /// Gear before.
    pub from_gear: usize,
    /// Gear after.
    pub to_gear: usize,
    /// Vehicle speed at the shift, m/s.
    pub vehicle_speed_mps: f64,
    /// Throttle at the shift, %.
    pub throttle_pct: f64,
}

/// What a [`Sink`] tells the run after a sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Flow {
    /// Go on.
    Continue,
    /// End the run at this sample: it is the last one, the run's summary is taken there.
    Stop,
}

/// Why a [`Sink`] ended a run: its one-line message (e.g. an output that cannot be written).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct SinkError(pub String);

/// Receives what a run produces, as it is produced, and decides whether the run goes on
/// (the shape of ripgrep's `Sink`): a sample's answer is [`Flow::Continue`], [`Flow::Stop`]
/// (the run ends at that sample's time with a summary of the run up to there, e.g. when a
/// requirement's verdict is decided or a bound is crossed) or an error (the run ends with
/// [`SimError::Sink`]). Shift records arrive when complete (up to
/// half a second after the shift ends, or at the end of the run).
///
/// Every [`Recorder`] is a sink that always continues.
pub trait Sink {
    /// Called once before the first sample with the number of samples that will follow if
    /// the run is not stopped.
    fn begin(&mut self, _samples: usize) {}
    /// One output sample.
    ///
    /// # Errors
    ///
    /// Whatever the sink cannot do (its message ends the run).
    fn sample(&mut self, s: &Sample) -> Result<Flow, SinkError>;
    /// One gear change.
    ///
    /// # Errors
    ///
    /// Whatever the sink cannot do (its message ends the run).
    fn shift(&mut self, _e: &ShiftEvent) -> Result<(), SinkError> {
        Ok(())
    }
}

/// A [`Sink`] that keeps what it receives and never stops a run.
pub trait Recorder {
    /// Called once before the first sample with the number of samples that will follow.
    fn begin(&mut self, _samples: usize) {}
    /// One output sample.
    fn sample(&mut self, s: &Sample);
    /// One gear change.
    fn shift(&mut self, _e: &ShiftEvent) {}
}

impl<R: Recorder + ?Sized> Sink for R {
    fn begin(&mut self, samples: usize) {
        Recorder::begin(self, samples);
    }
    #[inline]
    fn sample(&mut self, s: &Sample) -> Result<Flow, SinkError> {
        Recorder::sample(self, s);
        Ok(Flow::Continue)
    }
    fn shift(&mut self, e: &ShiftEvent) -> Result<(), SinkError> {
        Recorder::shift(self, e);
        Ok(())
    }
}

/// A sink passed on to `inner` that stops the run at the first sample for which `stop` is
/// true (that sample included), e.g. `StopWhen::new(rec, |s| s.vehicle_speed_kmh > 100.0)`.
#[derive(Debug, Clone)]
pub struct StopWhen<S, F> {
    /// The sink that receives the samples.
    pub inner: S,
    stop: F,
}

impl<S: Sink, F: FnMut(&Sample) -> bool> StopWhen<S, F> {
    /// `inner`, stopped by `stop`.
    pub fn new(inner: S, stop: F) -> Self {
        StopWhen { inner, stop }
    }
}

impl<S: Sink, F: FnMut(&Sample) -> bool> Sink for StopWhen<S, F> {
    fn begin(&mut self, samples: usize) {
        self.inner.begin(samples);
    }
    fn sample(&mut self, s: &Sample) -> Result<Flow, SinkError> {
        let flow = self.inner.sample(s)?;
        Ok(if (self.stop)(s) { Flow::Stop } else { flow })
    }
    fn shift(&mut self, e: &ShiftEvent) -> Result<(), SinkError> {
        self.inner.shift(e)
    }
}

/// How a sink ended the run.
#[derive(Debug, Clone, PartialEq)]
pub(super) enum Halt {
    /// [`Flow::Stop`] at the sample of this time.
    Stop(f64),
    /// The sink failed.
    Error(SinkError),
}

/// Discards everything (benchmarks).
#[derive(Debug, Default, Clone, Copy)]
pub struct NullRecorder;

impl Recorder for NullRecorder {
    fn sample(&mut self, _s: &Sample) {}
}

/// Keeps everything in memory, column by column, allocated once at the start.
#[derive(Debug, Default, Clone)]
pub struct MemoryRecorder {
    /// The samples.
    pub samples: Vec<Sample>,
    /// The gear changes.
    pub shifts: Vec<ShiftEvent>,
}

impl Recorder for MemoryRecorder {
    fn begin(&mut self, samples: usize) {
        self.samples.clear();
        self.samples.reserve_exact(samples);
        self.shifts.clear();
    }
    fn sample(&mut self, s: &Sample) {
        self.samples.push(*s);
    }
    fn shift(&mut self, e: &ShiftEvent) {
        self.shifts.push(*e);
    }
}

/// Largest number of shift records open at once (in progress or in their jerk window).
pub(super) const OPEN_RECORDS: usize = 4;

/// How long after a shift its jerk is still watched, s.
pub(super) const JERK_WINDOW_S: f64 = 0.5;

/// A shift being recorded: its event, and when it ended (NaN while in progress).
#[derive(Debug, Clone, Copy)]
pub(super) struct ShiftRecord {
    pub(super) event: ShiftEvent,
    pub(super) end_s: f64,
}

/// Running extremes over the samples, and the shift records with their jerk; passes samples
/// and records to the sink and keeps how it ended the run.
pub(super) struct Tracker<'r, R: Sink + ?Sized> {
    pub(super) rec: &'r mut R,
    /// Set once the sink stopped the run or failed; nothing more is sent then.
    pub(super) halt: Option<Halt>,
    pub(super) max_speed: f64,
    pub(super) max_rpm: f64,
    pub(super) count: usize,
    /// Previous sample's (time, acceleration).
    pub(super) last: Option<(f64, f64)>,
    /// Open shift records (ring by id).
    pub(super) open: [Option<(usize, ShiftRecord)>; OPEN_RECORDS],
    pub(super) next_id: usize,
}

impl<R: Sink + ?Sized> Tracker<'_, R> {
    /// Whether the sink ended the run.
    #[inline]
    pub(super) fn halted(&self) -> bool {
        self.halt.is_some()
    }

    /// Sends a shift record; a failure ends the run.
    fn send_shift(&mut self, e: &ShiftEvent) {
        if matches!(self.halt, Some(Halt::Error(_))) {
            return;
        }
        if let Err(err) = self.rec.shift(e) {
            self.halt.get_or_insert(Halt::Error(err));
        }
    }

    /// Notes how the sink ended the run at the sample of time `t` (off the per-sample path).
    #[cold]
    #[inline(never)]
    fn halt_at(&mut self, t: f64, flow: Result<Flow, SinkError>) {
        self.halt.get_or_insert(match flow {
            Err(e) => Halt::Error(e),
            Ok(_) => Halt::Stop(t),
        });
    }

    /// Records and sends sample `s`; false when the sink ends the run with it (the run then
    /// sends no further sample).
    #[inline]
    pub(super) fn push(&mut self, s: &Sample) -> bool {
        self.max_speed = self.max_speed.max(s.vehicle_speed_mps);
        self.max_rpm = self.max_rpm.max(s.engine_speed_rpm);
        self.count += 1;
        if let Some((t0, a0)) = self.last {
            let dt = s.time_s - t0;
            // The jerk only for an open record (most samples have none).
            if dt > 0.0 && self.open.iter().any(Option::is_some) {
                let jerk = ((s.acceleration_mps2 - a0) / dt).abs();
                for (_, r) in self.open.iter_mut().flatten() {
                    if s.time_s > r.event.time_s
                        && (r.end_s.is_nan() || s.time_s <= r.end_s + JERK_WINDOW_S)
                        && jerk > r.event.peak_jerk_mps3
                    {
                        r.event.peak_jerk_mps3 = jerk;
                    }
                }
            }
        }
        self.last = Some((s.time_s, s.acceleration_mps2));
        let flow = self.rec.sample(s);
        let go_on = matches!(flow, Ok(Flow::Continue));
        if !go_on {
            self.halt_at(s.time_s, flow);
        }
        self.flush(s.time_s);
        go_on
    }

    /// Opens a record; returns its id.
    pub(super) fn open(&mut self, event: ShiftEvent) -> usize {
        let id = self.next_id;
        self.next_id += 1;
        let slot = id % OPEN_RECORDS;
        if let Some((_, r)) = self.open[slot].take() {
            self.send_shift(&r.event);
        }
        self.open[slot] = Some((
            id,
            ShiftRecord {
                event,
                end_s: f64::NAN,
            },
        ));
        id
    }

    /// Ends record `id` at `t` with the clutch energy.
    pub(super) fn close(&mut self, id: usize, t: f64, energy_j: f64) {
        if let Some((i, r)) = self.open[id % OPEN_RECORDS].as_mut() {
            if *i == id {
                r.end_s = t;
                r.event.duration_s = t - r.event.time_s;
                r.event.clutch_energy_j = energy_j;
            }
        }
    }

    /// Sends the records whose jerk window has passed at `t`, oldest first.
    pub(super) fn flush(&mut self, t: f64) {
        if self.open.iter().all(Option::is_none) {
            return;
        }
        loop {
            let oldest = self
                .open
                .iter()
                .flatten()
                .filter(|(_, r)| t > r.end_s + JERK_WINDOW_S)
                .map(|(i, _)| *i)
                .min();
            let Some(id) = oldest else { break };
            if let Some((_, r)) = self.open[id % OPEN_RECORDS].take() {
                self.send_shift(&r.event);
            }
        }
    }

    /// Sends every open record (the end of the run); one still in progress lasts until `t`.
    pub(super) fn finish(&mut self, t: f64) {
        let mut recs: Vec<(usize, ShiftRecord)> =
            self.open.iter_mut().filter_map(Option::take).collect();
        recs.sort_by_key(|(i, _)| *i);
        for (_, mut r) in recs {
            if r.end_s.is_nan() {
                r.event.duration_s = t - r.event.time_s;
            }
            self.send_shift(&r.event);
        }
    }
}

/// Collects the trace-following metrics while passing samples on.
pub(super) struct TraceRecorder<'a, R: Sink + ?Sized> {
    pub(super) inner: &'a mut R,
    pub(super) speed: &'a Signal,
    pub(super) hint: usize,
    /// Hints of the band's window `(t - 1, t, t + 1)` and its first point after `t - 1`.
    pub(super) band_hints: [usize; 3],
    pub(super) band_start: usize,
    pub(super) sq_sum: f64,
    pub(super) n: usize,
    pub(super) max_dev: f64,
    pub(super) max_dev_t: f64,
    pub(super) last_t: f64,
    /// Samples outside the band: (time, full throttle).
    pub(super) outside: Vec<(f64, bool)>,
    pub(super) sample_period: f64,
    /// Phase boundaries still to mark, s.
    pub(super) boundaries: Vec<f64>,
    /// (time, fuel g, distance m) at the phase boundaries.
    pub(super) marks: Vec<(f64, f64, f64)>,
}

impl<R: Sink + ?Sized> TraceRecorder<'_, R> {
    /// The EPA band at `t`: the trace's extremes over `[t - 1, t + 1]`, widened by 2 mph
    /// (samples come in time order: the window's hints only move forward).
    pub(super) fn band(&mut self, t: f64) -> (f64, f64) {
        let mut lo = f64::INFINITY;
        let mut hi = f64::NEG_INFINITY;
        for (tt, h) in [t - 1.0, t, t + 1.0].into_iter().zip(&mut self.band_hints) {
            let v = self.speed.eval(tt, false, h);
            lo = lo.min(v);
            hi = hi.max(v);
        }
        let pts = &self.speed.points;
        if self.band_start > 0 && pts[self.band_start - 1][0] > t - 1.0 {
            self.band_start = 0;
        }
        while self.band_start < pts.len() && pts[self.band_start][0] <= t - 1.0 {
            self.band_start += 1;
        }
        for p in pts[self.band_start..].iter().take_while(|p| p[0] < t + 1.0) {
            lo = lo.min(p[1]);
            hi = hi.max(p[1]);
        }
        let tol = 2.0 * crate::units::MPS_PER_MPH;
        (lo - tol, hi + tol)
    }

    pub(super) fn outside_intervals(&self) -> Vec<[f64; 3]> {
        let mut out: Vec<[f64; 3]> = Vec::new();
        let mut full = 0usize;
        let mut count = 0usize;
        for &(t, f) in &self.outside {
            match out.last_mut() {
                Some(last) if t - last[1] <= 1.5 * self.sample_period => {
                    last[1] = t;
                }
                _ => {
                    if let Some(last) = out.last_mut() {
                        last[2] = full as f64 / count.max(1) as f64;
                    }
                    full = 0;
                    count = 0;
                    out.push([t, t, 0.0]);
                }
            }
            count += 1;
            full += usize::from(f);
        }
        if let Some(last) = out.last_mut() {
            last[2] = full as f64 / count.max(1) as f64;
            // An interval of n samples lasts n sample periods.
        }
        for o in &mut out {
            o[1] += self.sample_period;
        }
        out
    }
}

impl<R: Sink + ?Sized> Sink for TraceRecorder<'_, R> {
    fn begin(&mut self, samples: usize) {
        self.inner.begin(samples);
    }
    fn sample(&mut self, s: &Sample) -> Result<Flow, SinkError> {
        let target = self.speed.eval(s.time_s, false, &mut self.hint);
        let dev = s.vehicle_speed_mps - target;
        self.sq_sum += dev * dev;
        self.n += 1;
        if dev.abs() > self.max_dev {
            self.max_dev = dev.abs();
            self.max_dev_t = s.time_s;
        }
        let (lo, hi) = self.band(s.time_s);
        if s.vehicle_speed_mps < lo || s.vehicle_speed_mps > hi {
            self.outside.push((s.time_s, s.throttle_pct >= 99.9));
        }
        self.last_t = s.time_s;
        while let Some(&b) = self.boundaries.get(self.marks.len()) {
            if s.time_s >= b - 1e-9 {
                self.marks.push((b, s.fuel_g, s.distance_m));
            } else {
                break;
            }
        }
        self.inner.sample(s)
    }
    fn shift(&mut self, e: &ShiftEvent) -> Result<(), SinkError> {
        self.inner.shift(e)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::analysis::stl::Formula;
    use crate::analysis::trace::Trace;
    use crate::falsify::{check_signals, sample_value, TraceRecorder};
    use crate::preset;
    use crate::scenario::maneuver;
    use crate::simulation::{simulate, MemoryRecorder, Model, NullRecorder, RunOptions};

    #[test]
    fn every_signal_has_a_unit_and_a_unique_name() {
        let mut names: Vec<&str> = SIGNALS.iter().map(|c| c.name).collect();
        names.sort_unstable();
        names.dedup();
        assert_eq!(names.len(), SIGNALS.len(), "signal names are unique");
        for c in SIGNALS {
            assert!(!c.unit.trim().is_empty(), "{} has a unit", c.name);
            assert!(!c.description.trim().is_empty(), "{} is described", c.name);
            if let Some((from, _)) = c.derived_from {
                assert!(SIGNAL_COLUMNS.contains(&from), "{} from a column", c.name);
            }
        }
        assert_eq!(SIGNAL_COLUMNS.len(), SAMPLE_COLUMN_COUNT);
        assert_eq!(SIGNAL_COLUMNS[0], "time_s");
        assert!(SIGNAL_COLUMNS.contains(&"wheel_slip"));
        assert_eq!(
            DERIVED_SIGNALS.iter().map(|c| c.name).collect::<Vec<_>>(),
            ["speed_mph", "rpm"]
        );
    }

    /// Every name of the table is an STL signal of `check` and `falsify`, reads the sample's
    /// value, and a trace from outside (the columns of a run) derives the same values.
    #[test]
    fn every_stl_name_resolves_on_a_run_and_on_its_trace() {
        // seed has a tyre model, so wheel_slip moves.
        let m = Model::new(preset::seed()).unwrap();
        let opts = RunOptions {
            duration_s: Some(3.0),
            ..RunOptions::default()
        };
        let mut rec = MemoryRecorder::default();
        simulate(&m, &maneuver("passing").unwrap(), &opts, &mut rec).unwrap();
        let time: Vec<f64> = rec.samples.iter().map(|s| s.time_s).collect();
        let columns = SAMPLE_COLUMNS[1..]
            .iter()
            .map(|c| (c.name.to_string(), rec.samples.iter().map(c.get).collect()))
            .collect();
        let trace = Trace::new(time, columns).unwrap().with_benchmark_signals();
        assert!(rec.samples.iter().any(|s| s.wheel_slip != 0.0));
        for c in SIGNALS {
            let f = Formula::parse(&format!("always ({} < 1e12)", c.name)).unwrap();
            check_signals(&f).unwrap_or_else(|e| panic!("{}: {e}", c.name));
            let direct = TraceRecorder::from_samples(&f.signals(), &rec.samples).unwrap();
            let r = f.robustness(&direct).unwrap();
            assert!(r.value.is_finite(), "{}", c.name);
            if c.name != "time_s" {
                // (A trace's first column is its time axis, not a signal.)
                assert_eq!(f.robustness(&trace).unwrap(), r, "{}", c.name);
            }
            let s = &rec.samples[rec.samples.len() / 2];
            assert_eq!(sample_value(s, c.name), Some((c.get)(s)), "{}", c.name);
        }
    }

    /// A sink that stops the run when the speed first exceeds a bound ends it at that sample:
    /// the samples are those of the full run up to there, and the summary is that of a run of
    /// that length (the benchmark's fixed steps land on the sample grid: exactly; the adaptive
    /// seed: to its energy audit's own accuracy).
    #[test]
    fn an_early_stop_ends_the_run_at_the_sample_with_a_clean_summary() {
        for (preset, bound_kmh) in [(preset::sldemo(), 60.0), (preset::seed(), 40.0)] {
            let fixed = preset.name == "sldemo";
            let m = Model::new(preset).unwrap();
            let sc = maneuver("passing").unwrap();
            let opts = RunOptions::default();
            let mut full = MemoryRecorder::default();
            let r_full = simulate(&m, &sc, &opts, &mut full).unwrap();
            assert!(!r_full.stopped);
            let k = full
                .samples
                .iter()
                .position(|s| s.vehicle_speed_kmh > bound_kmh)
                .unwrap();
            let t_stop = full.samples[k].time_s;
            assert!(t_stop > 1.0 && t_stop < r_full.duration_s - 1.0, "{t_stop}");

            let mut sink = StopWhen::new(MemoryRecorder::default(), |s: &Sample| {
                s.vehicle_speed_kmh > bound_kmh
            });
            let r = simulate(&m, &sc, &opts, &mut sink).unwrap();
            let rec = sink.inner;
            assert!(r.stopped);
            assert_eq!(r.duration_s, t_stop);
            assert_eq!(r.samples, k + 1);
            assert_eq!(rec.samples[..], full.samples[..=k]);
            let last = rec.samples[k];
            assert_eq!(r.distance_m, last.distance_m);
            assert_eq!(r.final_gear, last.gear);
            assert_eq!(r.max_speed_mps, last.vehicle_speed_mps);
            let started: Vec<f64> = full
                .shifts
                .iter()
                .map(|e| e.time_s)
                .filter(|&t| t <= t_stop)
                .collect();
            assert_eq!(r.shift_count, started.len());
            assert_eq!(rec.shifts.len(), started.len(), "open records are sent");

            // The same as a run of that length.
            let short = RunOptions {
                duration_s: Some(t_stop),
                ..opts
            };
            let r_short = simulate(&m, &sc, &short, &mut NullRecorder).unwrap();
            assert!(!r_short.stopped);
            assert_eq!(r.shift_count, r_short.shift_count);
            assert_eq!(r.final_gear, r_short.final_gear);
            if fixed {
                assert_eq!(r.energy, r_short.energy);
                assert_eq!(r.final_speed_mps, r_short.final_speed_mps);
            } else {
                let rel = (r.distance_m - r_short.distance_m).abs() / r_short.distance_m;
                assert!(
                    rel < 1e-4,
                    "distance {} vs {}",
                    r.distance_m,
                    r_short.distance_m
                );
                assert!(
                    r.energy.residual_rel < 10.0 * r_short.energy.residual_rel.max(1e-6),
                    "audit closes: {} vs {}",
                    r.energy.residual_rel,
                    r_short.energy.residual_rel
                );
            }
        }
    }

    /// A sink's error ends the run with its message.
    #[test]
    fn a_sink_error_ends_the_run() {
        struct Fails(usize);
        impl Sink for Fails {
            fn sample(&mut self, s: &Sample) -> Result<Flow, SinkError> {
                self.0 += 1;
                if s.time_s >= 2.0 {
                    return Err(SinkError("signals.csv: disk full".into()));
                }
                Ok(Flow::Continue)
            }
        }
        let m = Model::new(preset::sldemo()).unwrap();
        let mut sink = Fails(0);
        let e = simulate(
            &m,
            &maneuver("passing").unwrap(),
            &RunOptions::default(),
            &mut sink,
        )
        .unwrap_err();
        assert!(matches!(e, crate::simulation::SimError::Sink(_)));
        assert_eq!(e.to_string(), "signals.csv: disk full");
        assert_eq!(sink.0, 201, "no sample after the failing one");
    }

    /// The README's table of `signals.csv` columns lists every column with its unit.
    #[test]
    fn the_readme_lists_every_column() {
        let readme = include_str!("../../../../README.md");
        let outputs = &readme[readme.find("## Outputs").unwrap()..];
        let table = &outputs[..outputs.find("\n\n`gear` changes").unwrap()];
        for c in SAMPLE_COLUMNS {
            assert!(
                table.contains(&format!("`{}`", c.name)),
                "README Outputs lists `{}`",
                c.name
            );
        }
    }
}
