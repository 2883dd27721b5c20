//! What a run produces: the output sample and its columns, the shift records, the recorders,
//! and the trackers of extremes, shift jerk and trace following.

use super::*;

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
    /// Slip ratio of the driven wheels (0 without a tyre model; not a `signals.csv` column).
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

/// Reads one column of a sample.
pub type SampleGetter = fn(&Sample) -> f64;

/// The columns of a sample, in the order of `signals.csv`: name and getter.
pub const SAMPLE_COLUMNS: &[(&str, SampleGetter)] = &[
    ("time_s", |s| s.time_s),
    ("throttle_pct", |s| s.throttle_pct),
    ("brake_nm", |s| s.brake_nm),
    ("grade_pct", |s| s.grade_pct),
    ("gear", |s| s.gear as f64),
    ("engine_speed_rpm", |s| s.engine_speed_rpm),
    ("engine_torque_nm", |s| s.engine_torque_nm),
    ("impeller_torque_nm", |s| s.impeller_torque_nm),
    ("turbine_speed_rpm", |s| s.turbine_speed_rpm),
    ("turbine_torque_nm", |s| s.turbine_torque_nm),
    ("speed_ratio", |s| s.speed_ratio),
    ("traction_torque_nm", |s| s.traction_torque_nm),
    ("vehicle_speed_mps", |s| s.vehicle_speed_mps),
    ("vehicle_speed_kmh", |s| s.vehicle_speed_kmh),
    ("acceleration_mps2", |s| s.acceleration_mps2),
    ("distance_m", |s| s.distance_m),
    ("driveline_twist_rad", |s| s.driveline_twist_rad),
    ("friction_torque_nm", |s| s.friction_torque_nm),
    ("fuel_rate_gps", |s| s.fuel_rate_gps),
    ("fuel_g", |s| s.fuel_g),
    ("lockup_torque_nm", |s| s.lockup_torque_nm),
    ("lockup_locked", |s| f64::from(u8::from(s.lockup_locked))),
    ("gear_clutch_nm", |s| s.gear_clutch_nm),
    ("oncoming_clutch_nm", |s| s.oncoming_clutch_nm),
    ("shift_phase", |s| f64::from(s.shift_phase)),
];

/// Number of [`SAMPLE_COLUMNS`].
pub const SAMPLE_COLUMN_COUNT: usize = SAMPLE_COLUMNS.len();

const _: () = assert!(SAMPLE_COLUMN_COUNT == SIGNAL_COLUMNS.len());

/// The names of [`SAMPLE_COLUMNS`].
pub const SIGNAL_COLUMNS: &[&str] = &[
    "time_s",
    "throttle_pct",
    "brake_nm",
    "grade_pct",
    "gear",
    "engine_speed_rpm",
    "engine_torque_nm",
    "impeller_torque_nm",
    "turbine_speed_rpm",
    "turbine_torque_nm",
    "speed_ratio",
    "traction_torque_nm",
    "vehicle_speed_mps",
    "vehicle_speed_kmh",
    "acceleration_mps2",
    "distance_m",
    "driveline_twist_rad",
    "friction_torque_nm",
    "fuel_rate_gps",
    "fuel_g",
    "lockup_torque_nm",
    "lockup_locked",
    "gear_clutch_nm",
    "oncoming_clutch_nm",
    "shift_phase",
];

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

/// Receives what a run produces.
pub trait Recorder {
    /// Called once before the first sample with the number of samples that will follow.
    fn begin(&mut self, _samples: usize) {}
    /// One output sample.
    fn sample(&mut self, s: &Sample);
    /// One gear change.
    fn shift(&mut self, _e: &ShiftEvent) {}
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

/// Running extremes over the samples, and the shift records with their jerk.
pub(super) struct Tracker<'r, R: Recorder + ?Sized> {
    pub(super) rec: &'r mut R,
    pub(super) max_speed: f64,
    pub(super) max_rpm: f64,
    pub(super) count: usize,
    /// Previous sample's (time, acceleration).
    pub(super) last: Option<(f64, f64)>,
    /// Open shift records (ring by id).
    pub(super) open: [Option<(usize, ShiftRecord)>; OPEN_RECORDS],
    pub(super) next_id: usize,
}

impl<R: Recorder + ?Sized> Tracker<'_, R> {
    pub(super) fn push(&mut self, s: &Sample) {
        self.max_speed = self.max_speed.max(s.vehicle_speed_mps);
        self.max_rpm = self.max_rpm.max(s.engine_speed_rpm);
        self.count += 1;
        if let Some((t0, a0)) = self.last {
            let dt = s.time_s - t0;
            if dt > 0.0 {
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
        self.rec.sample(s);
        self.flush(s.time_s);
    }

    /// Opens a record; returns its id.
    pub(super) fn open(&mut self, event: ShiftEvent) -> usize {
        let id = self.next_id;
        self.next_id += 1;
        let slot = id % OPEN_RECORDS;
        if let Some((_, r)) = self.open[slot].take() {
            self.rec.shift(&r.event);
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
                self.rec.shift(&r.event);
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
            self.rec.shift(&r.event);
        }
    }
}

/// Collects the trace-following metrics while passing samples on.
pub(super) struct TraceRecorder<'a, R: Recorder + ?Sized> {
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

impl<R: Recorder + ?Sized> TraceRecorder<'_, R> {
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

impl<R: Recorder + ?Sized> Recorder for TraceRecorder<'_, R> {
    fn begin(&mut self, samples: usize) {
        self.inner.begin(samples);
    }
    fn sample(&mut self, s: &Sample) {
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
        self.inner.sample(s);
    }
    fn shift(&mut self, e: &ShiftEvent) {
        self.inner.shift(e);
    }
}
