//! Performance figures of a car with its own shift map, by simulation.
//!
//! Every figure comes from [`simulate`] / [`simulate_cycle`] on the model as given (its shift
//! map, lock-up schedule, rev limiter), on a level road unless stated, sampled every 0.01 s;
//! times and speeds at a threshold are interpolated linearly between the two samples around it.
//!
//! - **0-100 km/h** and **0-400 m** (with the speed at 400 m): full throttle from rest for
//!   [`WOT_RUN_S`] seconds.
//! - **80-120 km/h kickdown**: the car's drive-cycle driver follows a trace rising from rest to
//!   80 km/h in 30 s and holding it to [`KICKDOWN_AT_S`] (60 s). Its throttle and brake
//!   commands (piecewise constant on its ticks) are replayed open loop as a scenario, which then
//!   jumps to full throttle at 60 s: the time from then to 120 km/h. The speed at the kickdown
//!   and the gears before and right after it are reported too.
//! - **Top speed** (`top_speed_kmh`): the same full-throttle run; the highest speed of its last
//!   [`TOP_SPEED_WINDOW_S`] seconds, reported only if the speed changed by less than
//!   [`TOP_SPEED_SETTLED_KMH`] over that window (otherwise `None`, still accelerating). Also the
//!   quasi-static figure `top_speed_road_load_kmh`: the highest speed at which some gear's
//!   steady full-throttle wheel force (converter solved as in [`super::shiftmap`]) still meets
//!   the road load with the engine at or below `n_lim`, over all gears; this ignores the shift
//!   map, so it is what the best gear could do.
//! - **Steepest start grade**: bisection (to 0.05 %) on the grade for the steepest one on which
//!   the car, at full throttle from rest, covers at least [`GRADE_MIN_DISTANCE_M`] forward
//!   within [`GRADE_TIME_S`]. The model has no tyre-adhesion limit, so this is what the
//!   powertrain can pull; scenarios allow grades up to 100 %. Also the quasi-static figure
//!   `max_start_grade_quasi_static_pct`: the grade where the stall force at full throttle in the
//!   initial gear equals `m g (sin b + f cos b)` (bisection), which has no upper limit; and
//!   the tyre-adhesion figure `max_start_grade_adhesion_pct`, the grade where the driven wheels'
//!   grip `mu s m g cos b` (the tyre model's peak `mu` and static share `s` when the car has
//!   one, with the grade's load transfer, `mu m g (s cos b - (h_cg/L) sin b)` for a front-driven
//!   car; else [`ADHESION_COEFFICIENT`] on [`DRIVEN_AXLE_SHARE`] of the weight, no transfer,
//!   `tan b = mu s - f`) equals the same resistance. The
//!   steepest grade the car really starts on is the smaller of the powertrain and adhesion
//!   figures.
//!
//! A figure that is not reached is `None`, and `notes` says why.

use serde::Serialize;

use crate::quasi::QuasiCar;
use crate::scenario::cycle::Cycle;
use crate::scenario::{Interpolation, Scenario, Signal};
use crate::simulation::{
    simulate, simulate_cycle, MemoryRecorder, Model, NullRecorder, RunOptions, Sample, SimError,
};

/// Tyre-road adhesion coefficient of the start-grade grip estimate (dry asphalt: 0.8-1.0).
pub const ADHESION_COEFFICIENT: f64 = 0.8;
/// Share of the weight on the driven axle for that estimate (a front-drive compact at rest).
pub const DRIVEN_AXLE_SHARE: f64 = 0.6;

/// Length of the full-throttle run, s.
pub const WOT_RUN_S: f64 = 300.0;
/// Window over which the top speed must have settled, s.
pub const TOP_SPEED_WINDOW_S: f64 = 20.0;
/// Largest speed change over the window for a settled top speed, km/h.
pub const TOP_SPEED_SETTLED_KMH: f64 = 0.5;
/// Time of the kickdown after the steady 80 km/h cruise, s.
pub const KICKDOWN_AT_S: f64 = 60.0;
/// Time given to the kickdown to reach 120 km/h, s.
pub const KICKDOWN_RUN_S: f64 = 60.0;
/// Time a grade start is given, s.
pub const GRADE_TIME_S: f64 = 10.0;
/// Distance a grade start must cover forward in that time, m.
pub const GRADE_MIN_DISTANCE_M: f64 = 5.0;

const SAMPLE_S: f64 = 0.01;

/// The figures (see the module docs); `None` when not reached, with the reason in `notes`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PerformanceReport {
    /// 0-100 km/h at full throttle from rest, s.
    pub zero_to_100_kmh_s: Option<f64>,
    /// 0-400 m at full throttle from rest, s.
    pub zero_to_400_m_s: Option<f64>,
    /// Speed at 400 m, km/h.
    pub speed_at_400_m_kmh: Option<f64>,
    /// 80-120 km/h after a kickdown from a steady 80 km/h cruise, s.
    pub kickdown_80_to_120_kmh_s: Option<f64>,
    /// Speed at the kickdown, km/h.
    pub kickdown_start_speed_kmh: Option<f64>,
    /// Gear during the cruise, just before the kickdown.
    pub kickdown_gear_before: Option<usize>,
    /// Lowest gear within 2 s after the kickdown.
    pub kickdown_gear_after: Option<usize>,
    /// Settled top speed of the full-throttle run with the car's shift map, km/h.
    pub top_speed_kmh: Option<f64>,
    /// Gear at that top speed.
    pub top_speed_gear: Option<usize>,
    /// Quasi-static top speed over all gears (road load meets full load), km/h.
    pub top_speed_road_load_kmh: Option<f64>,
    /// The gear that gives it.
    pub top_speed_road_load_gear: Option<usize>,
    /// Steepest grade the car starts on from rest (simulated), %.
    pub max_start_grade_pct: Option<f64>,
    /// Steepest grade on which the steady full-throttle wheel force at rest in the initial
    /// gear (converter at stall) still meets the grade and rolling resistance, %.
    pub max_start_grade_quasi_static_pct: Option<f64>,
    /// Steepest grade on which the driven wheels' grip still meets the grade and rolling
    /// resistance (module docs), %.
    pub max_start_grade_adhesion_pct: Option<f64>,
    /// Friction coefficient of that estimate: the tyre model's peak, else
    /// [`ADHESION_COEFFICIENT`].
    pub adhesion_mu: f64,
    /// Share of the weight on the driven axle in it: the tyre model's, else
    /// [`DRIVEN_AXLE_SHARE`].
    pub adhesion_load_share: f64,
    /// Why a figure is missing, and remarks.
    pub notes: Vec<String>,
}

/// Time at which `f` (rising) first reaches `level`, interpolated between samples.
fn crossing(samples: &[Sample], f: impl Fn(&Sample) -> f64, level: f64) -> Option<(f64, usize)> {
    let i = samples.iter().position(|s| f(s) >= level)?;
    if i == 0 {
        return Some((samples[0].time_s, 0));
    }
    let (a, b) = (&samples[i - 1], &samples[i]);
    let (fa, fb) = (f(a), f(b));
    let lambda = if fb > fa {
        (level - fa) / (fb - fa)
    } else {
        1.0
    };
    Some((a.time_s + lambda * (b.time_s - a.time_s), i))
}

fn constant_throttle(duration_s: f64, throttle_pct: f64, grade_pct: f64) -> Scenario {
    Scenario {
        duration_s,
        throttle_pct: Signal::new(Interpolation::Previous, vec![[0.0, throttle_pct]]),
        brake_nm: Signal::constant(0.0),
        grade_pct: Signal::constant(grade_pct),
        gear: None,
    }
}

/// The performance figures of `model` with its own shift map (module docs), with the engine
/// warm ([`super::warm_engine`]: a car with a cold start is run from its warm temperature).
pub fn performance(model: &Model) -> Result<PerformanceReport, SimError> {
    let warm;
    let model = match &model.config().engine.thermal {
        Some(t) if t.initial_temp_c < t.warm_temp_c => {
            warm = Model::new(super::warm_engine(model.config()))?;
            &warm
        }
        _ => model,
    };
    let mut notes = Vec::new();
    let opts = RunOptions {
        sample_period_s: SAMPLE_S,
        duration_s: None,
    };

    // Full throttle from rest.
    let mut rec = MemoryRecorder::default();
    simulate(
        model,
        &constant_throttle(WOT_RUN_S, 100.0, 0.0),
        &opts,
        &mut rec,
    )?;
    let s = &rec.samples;
    let max_kmh = s.iter().map(|s| s.vehicle_speed_kmh).fold(0.0, f64::max);
    let zero_to_100 = crossing(s, |s| s.vehicle_speed_kmh, 100.0).map(|(t, _)| t);
    if zero_to_100.is_none() {
        notes.push(format!(
            "zero_to_100_kmh_s: 100 km/h not reached in {WOT_RUN_S} s at full throttle (highest {max_kmh:.1} km/h)"
        ));
    }
    let (zero_to_400, speed_400) = match crossing(s, |s| s.distance_m, 400.0) {
        Some((t, i)) => {
            let (a, b) = (&s[i.saturating_sub(1)], &s[i]);
            let lambda = if b.time_s > a.time_s {
                (t - a.time_s) / (b.time_s - a.time_s)
            } else {
                1.0
            };
            let v = a.vehicle_speed_kmh + lambda * (b.vehicle_speed_kmh - a.vehicle_speed_kmh);
            (Some(t), Some(v))
        }
        None => {
            notes.push(format!(
                "zero_to_400_m_s: 400 m not covered in {WOT_RUN_S} s at full throttle"
            ));
            (None, None)
        }
    };
    let t_end = s.last().map_or(0.0, |l| l.time_s);
    let window: Vec<&Sample> = s
        .iter()
        .filter(|x| x.time_s >= t_end - TOP_SPEED_WINDOW_S)
        .collect();
    let (top, top_gear) = match (window.first(), window.last()) {
        (Some(a), Some(b)) => {
            let hi = window
                .iter()
                .map(|x| x.vehicle_speed_kmh)
                .fold(f64::MIN, f64::max);
            let lo = window
                .iter()
                .map(|x| x.vehicle_speed_kmh)
                .fold(f64::MAX, f64::min);
            if hi - lo < TOP_SPEED_SETTLED_KMH {
                (Some(hi), Some(b.gear))
            } else {
                notes.push(format!(
                    "top_speed_kmh: not settled after {WOT_RUN_S} s at full throttle ({:.1} -> {:.1} km/h over the last {TOP_SPEED_WINDOW_S} s)",
                    a.vehicle_speed_kmh, b.vehicle_speed_kmh
                ));
                (None, None)
            }
        }
        _ => (None, None),
    };

    // Quasi-static top speed over all gears.
    let qs = QuasiCar::new(model.config())?;
    let mut best: Option<(f64, usize)> = None;
    for g in 1..=qs.gears() {
        let v_lim = qs.speed_at_engine_speed(g, 100.0, qs.limit_speed_rpm());
        let surplus =
            |v: f64| qs.point_scheduled(g, v, 100.0).wheel_force_n - qs.road_force_n(v, 0.0);
        let v = if surplus(v_lim) >= 0.0 {
            Some(v_lim)
        } else {
            // Highest speed below the limit with a surplus: scan down, then bisect.
            let step = 0.25;
            let mut hi = v_lim;
            let mut found = None;
            while hi > 0.0 {
                let lo = (hi - step).max(0.0);
                if surplus(lo) >= 0.0 {
                    let m = crate::solver::bisect(surplus, lo, hi, 40);
                    // The lower end of the last interval (a surplus there).
                    found = Some(m - (hi - lo) * 2f64.powi(-41));
                    break;
                }
                hi = lo;
            }
            found
        };
        if let Some(v) = v {
            if best.is_none_or(|(b, _)| v > b) {
                best = Some((v, g));
            }
        }
    }
    if let Some((v, g)) = best {
        let v_lim = qs.speed_at_engine_speed(g, 100.0, qs.limit_speed_rpm());
        if v >= v_lim {
            notes.push(format!(
                "top_speed_road_load_kmh: engine-speed limited in gear {g} ({:.0} rpm), not drag limited",
                qs.limit_speed_rpm()
            ));
        }
    } else {
        notes.push("top_speed_road_load_kmh: no gear overcomes the road load".into());
    }

    // Kickdown 80 -> 120 km/h.
    let cruise = 80.0 / 3.6;
    let cycle = Cycle {
        name: "cruise-80".into(),
        time_s: vec![0.0, 30.0, KICKDOWN_AT_S + 1.0],
        speed_mps: vec![0.0, cruise, cruise],
        grade_pct: None,
        phases: vec![],
    };
    let tick = model.config().driver.sample_period_s;
    let mut drive = MemoryRecorder::default();
    simulate_cycle(
        model,
        &cycle,
        &RunOptions {
            sample_period_s: tick,
            duration_s: Some(KICKDOWN_AT_S),
        },
        &mut drive,
    )?;
    let mut thr: Vec<[f64; 2]> = drive
        .samples
        .iter()
        .filter(|x| x.time_s < KICKDOWN_AT_S)
        .map(|x| [x.time_s, x.throttle_pct])
        .collect();
    let mut brake: Vec<[f64; 2]> = drive
        .samples
        .iter()
        .filter(|x| x.time_s < KICKDOWN_AT_S)
        .map(|x| [x.time_s, x.brake_nm])
        .collect();
    thr.push([KICKDOWN_AT_S, 100.0]);
    brake.push([KICKDOWN_AT_S, 0.0]);
    let kick = Scenario {
        duration_s: KICKDOWN_AT_S + KICKDOWN_RUN_S,
        throttle_pct: Signal::new(Interpolation::Previous, thr),
        brake_nm: Signal::new(Interpolation::Previous, brake),
        grade_pct: Signal::constant(0.0),
        gear: None,
    };
    let mut rec = MemoryRecorder::default();
    simulate(model, &kick, &opts, &mut rec)?;
    let before = rec
        .samples
        .iter()
        .rev()
        .find(|x| x.time_s < KICKDOWN_AT_S)
        .copied();
    let after: Vec<Sample> = rec
        .samples
        .iter()
        .filter(|x| x.time_s >= KICKDOWN_AT_S)
        .copied()
        .collect();
    let start_kmh = before.map(|b| b.vehicle_speed_kmh);
    let mut kickdown =
        crossing(&after, |x| x.vehicle_speed_kmh, 120.0).map(|(t, _)| t - KICKDOWN_AT_S);
    match start_kmh {
        Some(v) if (v - 80.0).abs() <= 2.0 => {}
        Some(v) => {
            notes.push(format!(
                "kickdown_80_to_120_kmh_s: the cruise did not settle at 80 km/h ({v:.1} km/h at {KICKDOWN_AT_S} s)"
            ));
            kickdown = None;
        }
        None => kickdown = None,
    }
    if kickdown.is_none() && start_kmh.is_some_and(|v| (v - 80.0).abs() <= 2.0) {
        let hi = after
            .iter()
            .map(|x| x.vehicle_speed_kmh)
            .fold(0.0, f64::max);
        notes.push(format!(
            "kickdown_80_to_120_kmh_s: 120 km/h not reached within {KICKDOWN_RUN_S} s of the kickdown (highest {hi:.1} km/h)"
        ));
    }
    let gear_after = after
        .iter()
        .filter(|x| x.time_s <= KICKDOWN_AT_S + 2.0)
        .map(|x| x.gear)
        .min();

    // Steepest start grade.
    let moves = |grade: f64| -> Result<bool, SimError> {
        let r = simulate(
            model,
            &constant_throttle(GRADE_TIME_S, 100.0, grade),
            &RunOptions {
                sample_period_s: 0.1,
                duration_s: None,
            },
            &mut NullRecorder,
        )?;
        Ok(r.distance_m >= GRADE_MIN_DISTANCE_M)
    };
    let max_grade = if !moves(0.0)? {
        notes.push(format!(
            "max_start_grade_pct: the car does not cover {GRADE_MIN_DISTANCE_M} m in {GRADE_TIME_S} s even on the level"
        ));
        None
    } else if moves(100.0)? {
        // Not a figure: the search reached the steepest grade a scenario allows.
        notes.push(
            "max_start_grade_pct: not reached: the car starts on every grade up to 100 %, the steepest a scenario allows".into(),
        );
        None
    } else {
        let (mut lo, mut hi) = (0.0, 100.0);
        while hi - lo > 0.05 {
            let m = 0.5 * (lo + hi);
            if moves(m)? {
                lo = m;
            } else {
                hi = m;
            }
        }
        Some(lo)
    };
    if max_grade.is_some() && model.config().tyre.is_none() {
        notes.push(
            "max_start_grade_pct: powertrain limit; without a [tyre] table the simulation has no tyre-adhesion limit (see max_start_grade_adhesion_pct)".into(),
        );
    }

    let g0 = model.config().shift.initial_gear;
    let stall = qs.point_scheduled(g0, 0.0, 100.0).wheel_force_n;
    let grade_qs = if stall <= qs.road_force_n(0.0, 0.0) {
        notes.push("max_start_grade_quasi_static_pct: the stall force does not overcome rolling resistance".into());
        None
    } else {
        let (lo, hi) = (0.0, 1e4);
        if stall > qs.road_force_n(0.0, hi) {
            // More than the weight: no grade stops the car, and the search's cap is no figure.
            notes.push(format!(
                "max_start_grade_quasi_static_pct: the stall force ({stall:.0} N) exceeds the resistance of every grade up to {hi} % (more than the car's weight), so there is no figure"
            ));
            None
        } else {
            Some(crate::solver::bisect(
                |g| stall - qs.road_force_n(0.0, g),
                lo,
                hi,
                60,
            ))
        }
    };

    // Grip of the driven wheels against grade and rolling resistance.
    let v = &model.config().vehicle;
    let (adhesion_mu, adhesion_load_share) = match &model.config().tyre {
        Some(t) => (t.peak().1, t.static_load_share),
        None => (ADHESION_COEFFICIENT, DRIVEN_AXLE_SHARE),
    };
    // With a tyre model, the grade's load transfer off a front axle (at rest, no acceleration).
    let transfer = model.config().tyre.as_ref().map_or(0.0, |t| t.transfer());
    let grip = |grade: f64| {
        let cos_b = 1.0 / (1.0 + (grade / 100.0).powi(2)).sqrt();
        let sin_b = grade / 100.0 * cos_b;
        adhesion_mu * (adhesion_load_share * cos_b - transfer * sin_b) * v.mass_kg * v.gravity_mps2
            - qs.road_force_n(0.0, grade)
    };
    let grade_adhesion = if grip(0.0) <= 0.0 {
        notes.push(
            "max_start_grade_adhesion_pct: the grip does not overcome rolling resistance".into(),
        );
        None
    } else {
        Some(crate::solver::bisect(grip, 0.0, 1e4, 60))
    };

    Ok(PerformanceReport {
        zero_to_100_kmh_s: zero_to_100,
        zero_to_400_m_s: zero_to_400,
        speed_at_400_m_kmh: speed_400,
        kickdown_80_to_120_kmh_s: kickdown,
        kickdown_start_speed_kmh: start_kmh,
        kickdown_gear_before: before.map(|b| b.gear),
        kickdown_gear_after: gear_after,
        top_speed_kmh: top,
        top_speed_gear: top_gear,
        top_speed_road_load_kmh: best.map(|(v, _)| v * 3.6),
        top_speed_road_load_gear: best.map(|(_, g)| g),
        max_start_grade_pct: max_grade,
        max_start_grade_quasi_static_pct: grade_qs,
        max_start_grade_adhesion_pct: grade_adhesion,
        adhesion_mu,
        adhesion_load_share,
        notes,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::design::shiftmap::{design_shift_map, DesignOptions, Strategy};
    use crate::preset;

    fn report(strategy: Option<Strategy>) -> PerformanceReport {
        let mut c = preset::compact();
        if let Some(s) = strategy {
            c.shift = design_shift_map(&c, s, &DesignOptions::default()).unwrap();
        }
        performance(&Model::new(c).unwrap()).unwrap()
    }

    #[test]
    fn compact_figures_are_plausible_and_consistent() {
        // Measured: 0-100 km/h 9.15 s, 400 m 16.8 s at 134.4 km/h, 80-120 km/h 7.47 s (4 -> 2),
        // top speed 213.0 km/h in 4th (8.85 s, 16.5 s, 7.22 s without the tyre model).
        let r = report(None);
        let t100 = r.zero_to_100_kmh_s.unwrap();
        // A 95 kW, 1247 kg compact with a 4-speed automatic: magazine tests ~10 s; the model
        // has no gear losses and instant shifts, so somewhat quicker.
        assert!((8.0..15.0).contains(&t100), "{r:?}");
        let t400 = r.zero_to_400_m_s.unwrap();
        assert!((15.0..20.0).contains(&t400), "{r:?}");
        assert!(t400 > t100);
        let v400 = r.speed_at_400_m_kmh.unwrap();
        assert!((110.0..150.0).contains(&v400), "{r:?}");
        let kd = r.kickdown_80_to_120_kmh_s.unwrap();
        assert!((4.0..12.0).contains(&kd), "{r:?}");
        assert!(
            (r.kickdown_start_speed_kmh.unwrap() - 80.0).abs() < 1.0,
            "{r:?}"
        );
        assert!(
            r.kickdown_gear_after.unwrap() < r.kickdown_gear_before.unwrap(),
            "{r:?}"
        );
        // The simulated top speed agrees with the road-load / full-load intersection.
        let top = r.top_speed_kmh.unwrap();
        let qs = r.top_speed_road_load_kmh.unwrap();
        assert!((170.0..230.0).contains(&top), "{r:?}");
        assert!((top - qs).abs() < 1.0, "{r:?}");
        assert_eq!(r.top_speed_gear, Some(4));
        // Gradeability: the stall force would pull far more than 100 %; the tyre's grip
        // limits the start: mu (0.6 cos b - 0.21 sin b) = sin b + f cos b, so
        // tan b = (0.6 - 0.010) / 1.21 = 0.488 with the peak mu; the simulated start spins the
        // wheels (mu(1) = 0.91 of the peak), so it stays a little below that.
        assert!(r.max_start_grade_quasi_static_pct.unwrap() > 100.0, "{r:?}");
        let a = r.max_start_grade_adhesion_pct.unwrap();
        assert!((a - 48.8).abs() < 0.2, "{a}");
        let sim = r.max_start_grade_pct.unwrap();
        assert!(sim <= a && sim > 0.85 * a, "{sim} vs grip {a}");
        // Without the tyre the powertrain pulls the scenario limit.
        let mut c = preset::compact();
        c.tyre = None;
        let r = performance(&Model::new(c).unwrap()).unwrap();
        assert_eq!(r.max_start_grade_pct, None, "{r:?}");
        // Grip: tan b = 0.8 * 0.6 - f (0.010) = 0.47.
        let a = r.max_start_grade_adhesion_pct.unwrap();
        assert!((a - 47.0).abs() < 0.5, "{a}");
        assert!(
            r.notes
                .iter()
                .any(|n| n.contains("not reached: the car starts on every grade up to 100 %")),
            "{r:?}"
        );
    }

    #[test]
    fn performance_schedule_accelerates_faster_than_economy() {
        let p = report(Some(Strategy::Performance));
        let e = report(Some(Strategy::Economy));
        let (tp, te) = (p.zero_to_100_kmh_s.unwrap(), e.zero_to_100_kmh_s.unwrap());
        assert!(tp < te, "0-100: performance {tp} s, economy {te} s");
        let (kp, ke) = (
            p.kickdown_80_to_120_kmh_s.unwrap(),
            e.kickdown_80_to_120_kmh_s.unwrap(),
        );
        assert!(kp < ke, "80-120: performance {kp} s, economy {ke} s");
    }

    #[test]
    fn unreached_figures_are_none_with_a_reason() {
        // A car too weak for 100 km/h: the engine map scaled down to a tenth (and no losses,
        // which would leave it almost nothing).
        let mut c = preset::compact();
        c.losses = None;
        c.engine.torque_map_nm = c.engine.torque_map_nm.map_values(|t| 0.1 * t);
        let r = performance(&Model::new(c).unwrap()).unwrap();
        assert_eq!(r.zero_to_100_kmh_s, None, "{r:?}");
        assert!(
            r.notes.iter().any(|n| n.starts_with("zero_to_100_kmh_s")),
            "{r:?}"
        );
        assert_eq!(r.kickdown_80_to_120_kmh_s, None, "{r:?}");
        assert!(
            r.notes
                .iter()
                .any(|n| n.starts_with("kickdown_80_to_120_kmh_s")),
            "{r:?}"
        );
        // Measured: 83.5 km/h after 300 s, still creeping up (0.6 km/h in the last 20 s), so
        // no settled top speed; the quasi-static one is 85.6 km/h in 2nd.
        assert_eq!(r.top_speed_kmh, None, "{r:?}");
        assert!(
            r.notes
                .iter()
                .any(|n| n.starts_with("top_speed_kmh: not settled")),
            "{r:?}"
        );
        assert!(r.top_speed_road_load_kmh.unwrap() < 100.0, "{r:?}");
        let g = r.max_start_grade_pct.unwrap();
        assert!(g > 0.0 && g < 100.0, "{r:?}");
    }
}
