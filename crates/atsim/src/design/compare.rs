//! Shift schedules side by side: the car's own shift map, the three designed maps
//! ([`super::shiftmap`]: performance, economy, balanced) and the least-fuel gear sequence of the
//! dynamic programme ([`super::dp`]), over one or more drive cycles.
//!
//! For every schedule and cycle:
//!
//! - **Simulated** ([`Simulated`]): a forward simulation ([`crate::simulation::simulate_cycle`]) of the car, its engine
//!   started warm as the DP's cells are ([`super::warm_engine`]), with that shift map, or, for the DP, with the DP's gear trace prescribed
//!   ([`simulate_cycle_with_gears`]): fuel, L/100 km, shifts per km and the time with the
//!   lock-up clutch locked, counted from the samples' [`Sample::lockup_locked`] (every sample
//!   counts until the next one, sampled every [`CompareOptions::sample_period_s`]).
//! - **On the DP's representation** ([`Representation`]): the quasi-static representation of
//!   [`super::dp::Problem`], the DP's own plan for the DP row, and the map's gears there
//!   ([`schedule_gears`], evaluated as [`super::dp::evaluate_gears`] does) for the maps; `over_bound_pct` is the margin over
//!   the DP bound on the same representation, which is never negative (the DP is exact there).
//! - `simulated_vs_representation_pct`: how far the forward simulation lands from the
//!   representation's figure (for the DP row: how much of the bound is reachable).
//!
//! Per schedule, the 0-100 km/h and 80-120 km/h kickdown times of
//! [`super::performance::performance`] on the car with that shift map (`None` for the DP, which
//! is no shift map).
//!
//! The simulations are independent and run in parallel (rayon).
//!
//! A car that cannot move off, `F_w(1st, v = 0, u = 100 %) <= F_road(v = 0, level)` (the
//! quasi-static wheel force at full throttle at rest against the road load there), is refused as
//! such ([`CompareError::CannotMove`]): every designed line would sit at 0 m/s.

use rayon::prelude::*;
use serde::Serialize;

use crate::config::VehicleConfig;
use crate::control::shift::ShiftParams;
use crate::design::dp::{optimize, schedule_gears, DpOptions, GearPlan, Problem};
use crate::design::performance::performance;
use crate::design::shiftmap::{design_shift_map, DesignError, DesignOptions, Strategy};
use crate::error::{positive, ParamError};
use crate::scenario::cycle::Cycle;
use crate::simulation::{simulate_cycle_with_gears, Model, Recorder, RunOptions, Sample, SimError};

/// Name of the row with the car's own shift map.
pub const PRESET_SCHEDULE: &str = "preset";
/// Name of the row with the DP's gear sequence.
pub const DP_SCHEDULE: &str = "dp";

/// Options of the comparison.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CompareOptions {
    /// Options of the shift-map design.
    pub design: DesignOptions,
    /// Options of the dynamic programme (its representation and limits).
    pub dp: DpOptions,
    /// Sample period of the forward simulations (lock-up time resolution), s.
    pub sample_period_s: f64,
}

impl Default for CompareOptions {
    fn default() -> Self {
        CompareOptions {
            design: DesignOptions::default(),
            dp: DpOptions::default(),
            sample_period_s: 0.1,
        }
    }
}

impl CompareOptions {
    /// Checks every rule; errors name the field.
    pub fn validate(&self) -> Result<(), ParamError> {
        self.design.validate().map_err(|e| e.within("design"))?;
        self.dp.validate().map_err(|e| e.within("dp"))?;
        positive("sample_period_s", self.sample_period_s)
    }
}

/// Why the comparison failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CompareError {
    /// The car, a cycle or an option broke a rule (including: the car has no fuel model).
    #[error(transparent)]
    Invalid(#[from] ParamError),
    /// Full throttle in 1st at rest does not overcome the road load there: the car cannot move
    /// off, so there is no shift map to design or compare.
    #[error("the car cannot move off: at full throttle in 1st its wheel force at rest is {force_n:.0} N, no more than the road load of {road_n:.0} N there, so there are no shift maps to compare")]
    CannotMove {
        /// Wheel force at full throttle in 1st at rest (quasi-static), N.
        force_n: f64,
        /// Road load at rest on the level, N.
        road_n: f64,
    },
    /// A shift map could not be designed.
    #[error("{strategy} shift map: {error}")]
    Design {
        /// The strategy.
        strategy: Strategy,
        /// What went wrong.
        error: DesignError,
    },
    /// A simulation failed.
    #[error("{schedule} schedule, {what}: {error}")]
    Simulation {
        /// The schedule's name.
        schedule: String,
        /// The cycle's name or `performance`.
        what: String,
        /// What went wrong.
        error: SimError,
    },
}

/// A forward simulation of a schedule on a cycle.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Simulated {
    /// Fuel, g.
    pub fuel_g: f64,
    /// Consumption, L/100 km.
    pub l_per_100km: f64,
    /// Gear changes.
    pub shifts: usize,
    /// Gear changes per km driven, 1/km.
    pub shifts_per_km: f64,
    /// Time with the lock-up clutch locked, s.
    pub lockup_s: f64,
    /// The same, % of the simulated time.
    pub lockup_pct: f64,
    /// Distance driven, m.
    pub distance_m: f64,
    /// Simulated time, s.
    pub duration_s: f64,
    /// Time outside EPA's speed band around the trace, s (`TraceMetrics::time_outside_band_s`;
    /// above 0 the car did not keep up, so these figures are of another, shorter drive than the
    /// representation's, which follows the trace).
    pub time_outside_band_s: f64,
}

/// A schedule on the DP's quasi-static representation of a cycle.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Representation {
    /// Fuel, g.
    pub fuel_g: f64,
    /// Consumption, L/100 km.
    pub l_per_100km: f64,
    /// Gear changes.
    pub shifts: usize,
    /// Gear changes per km, 1/km.
    pub shifts_per_km: f64,
    /// Time with the lock-up clutch engaged, s.
    pub lockup_s: f64,
    /// Time in a gear outside the DP's limits, s.
    pub infeasible_s: f64,
    /// Fuel over the DP bound on this representation, % (0 for the DP itself).
    pub over_bound_pct: f64,
}

/// One schedule on one cycle.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CycleResult {
    /// The cycle's name.
    pub cycle: String,
    /// Forward simulation.
    pub simulated: Simulated,
    /// On the DP's representation.
    pub representation: Representation,
    /// Simulated fuel over the representation's, %.
    pub simulated_vs_representation_pct: f64,
}

/// One schedule over every cycle.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ScheduleResult {
    /// `preset`, `performance`, `economy`, `balanced` or `dp`.
    pub schedule: String,
    /// 0-100 km/h at full throttle, s (`None` for the DP or when not reached).
    pub zero_to_100_kmh_s: Option<f64>,
    /// 80-120 km/h kickdown, s (`None` for the DP or when not reached).
    pub kickdown_80_to_120_kmh_s: Option<f64>,
    /// Per cycle, in the order given.
    pub cycles: Vec<CycleResult>,
}

/// The comparison.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Comparison {
    /// The car's name.
    pub car: String,
    /// The cycles, in the order given.
    pub cycles: Vec<String>,
    /// The options.
    pub options: CompareOptions,
    /// The rows: the car's map, performance, economy, balanced, then the DP.
    pub schedules: Vec<ScheduleResult>,
}

impl Comparison {
    /// The row called `name`.
    pub fn schedule(&self, name: &str) -> Option<&ScheduleResult> {
        self.schedules.iter().find(|s| s.schedule == name)
    }
}

/// Counts the time with the lock-up clutch locked: each sample holds until the next.
#[derive(Debug, Default, Clone, Copy)]
pub struct LockupCounter {
    last: Option<(f64, bool)>,
    /// Time locked so far, s.
    pub locked_s: f64,
}

impl Recorder for LockupCounter {
    fn sample(&mut self, s: &Sample) {
        if let Some((t, true)) = self.last {
            self.locked_s += s.time_s - t;
        }
        self.last = Some((s.time_s, s.lockup_locked));
    }
}

fn per_km(count: usize, distance_m: f64) -> f64 {
    if distance_m > 0.0 {
        count as f64 / (distance_m / 1000.0)
    } else {
        0.0
    }
}

fn pct_over(x: f64, reference: f64) -> f64 {
    if reference > 0.0 {
        100.0 * (x / reference - 1.0)
    } else {
        0.0
    }
}

fn representation(plan: &GearPlan, bound_g: f64) -> Representation {
    Representation {
        fuel_g: plan.fuel_g,
        l_per_100km: plan.l_per_100km,
        shifts: plan.shifts,
        shifts_per_km: per_km(plan.shifts, plan.distance_m),
        lockup_s: plan.locked_s,
        infeasible_s: plan.infeasible_s,
        over_bound_pct: pct_over(plan.fuel_g, bound_g),
    }
}

/// One unit of parallel work.
enum Job {
    /// Performance figures of map `i`.
    Performance(usize),
    /// Map `i` (or the DP when `i == maps`) on cycle `c`.
    Cycle(usize, usize),
}

enum Done {
    Performance(Option<f64>, Option<f64>),
    Cycle(Simulated),
}

fn forward(
    model: &Model,
    cycle: &Cycle,
    gears: Option<&GearPlan>,
    opts: &RunOptions,
) -> Result<Simulated, SimError> {
    let mut rec = LockupCounter::default();
    let signal = gears.map(GearPlan::gear_signal);
    let r = simulate_cycle_with_gears(model, cycle, signal.as_ref(), opts, &mut rec)?;
    let fuel = r.fuel.as_ref();
    Ok(Simulated {
        fuel_g: fuel.map_or(0.0, |f| f.fuel_g),
        l_per_100km: fuel.map_or(0.0, |f| f.l_per_100km),
        shifts: r.shift_count,
        shifts_per_km: per_km(r.shift_count, r.distance_m),
        lockup_s: rec.locked_s,
        lockup_pct: if r.duration_s > 0.0 {
            100.0 * rec.locked_s / r.duration_s
        } else {
            0.0
        },
        distance_m: r.distance_m,
        duration_s: r.duration_s,
        time_outside_band_s: r.trace.as_ref().map_or(0.0, |t| t.time_outside_band_s),
    })
}

/// Compares the car's own shift map, the performance, economy and balanced maps designed for
/// it and the DP bound on every cycle (module docs). `config` needs a fuel model.
pub fn compare_schedules(
    config: &VehicleConfig,
    cycles: &[Cycle],
    options: &CompareOptions,
) -> Result<Comparison, CompareError> {
    options.validate()?;
    config.validate()?;
    if config.engine.fuel.is_none() {
        return Err(ParamError::new(
            "engine.fuel",
            "(none)",
            "comparing shift schedules needs a car with a fuel model",
        )
        .into());
    }
    if cycles.is_empty() {
        return Err(ParamError::new("cycles", "(none)", "needs at least one cycle").into());
    }

    // A car that cannot move off has no upshift speeds (every designed line sits at 0 m/s).
    let qs = crate::quasi::QuasiCar::new(config)?;
    let force_n = qs.point_scheduled(1, 0.0, 100.0).wheel_force_n;
    let road_n = qs.road_force_n(0.0, 0.0);
    if force_n <= road_n {
        return Err(CompareError::CannotMove { force_n, road_n });
    }

    // The schedules.
    let mut names = vec![PRESET_SCHEDULE.to_string()];
    names.extend(Strategy::ALL.iter().map(|s| s.name().to_string()));
    let designed: Vec<ShiftParams> = Strategy::ALL
        .par_iter()
        .map(|&strategy| {
            design_shift_map(config, strategy, &options.design)
                .map_err(|error| CompareError::Design { strategy, error })
        })
        .collect::<Result<_, _>>()?;
    let mut maps: Vec<ShiftParams> = vec![config.shift.clone()];
    maps.extend(designed);
    let models = maps
        .iter()
        .map(|shift| {
            // Warm, as the designs and the DP (module docs of `design`).
            let mut c = super::warm_engine(config);
            c.shift = shift.clone();
            Model::new(c)
        })
        .collect::<Result<Vec<_>, _>>()?;

    // The DP per cycle.
    let dp: Vec<(Problem, GearPlan)> = cycles
        .par_iter()
        .map(|cycle| {
            let problem = Problem::new(config, cycle, &options.dp)
                .map_err(|e| e.within(&format!("cycle {}", cycle.name)))?;
            let plan = optimize(&problem);
            Ok((problem, plan))
        })
        .collect::<Result<_, ParamError>>()?;

    // The simulations, longest first.
    let n_maps = maps.len();
    let mut jobs: Vec<Job> = (0..n_maps).map(Job::Performance).collect();
    for c in 0..cycles.len() {
        jobs.extend((0..=n_maps).map(|i| Job::Cycle(i, c)));
    }
    let run_opts = RunOptions {
        sample_period_s: options.sample_period_s,
        duration_s: None,
    };
    let done: Vec<Done> = jobs
        .par_iter()
        .map(|job| match *job {
            Job::Performance(i) => performance(&models[i])
                .map(|r| Done::Performance(r.zero_to_100_kmh_s, r.kickdown_80_to_120_kmh_s))
                .map_err(|error| CompareError::Simulation {
                    schedule: names[i].clone(),
                    what: "performance".into(),
                    error,
                }),
            Job::Cycle(i, c) => {
                let (model, gears, schedule) = if i < n_maps {
                    (&models[i], None, names[i].as_str())
                } else {
                    (&models[0], Some(&dp[c].1), DP_SCHEDULE)
                };
                forward(model, &cycles[c], gears, &run_opts)
                    .map(Done::Cycle)
                    .map_err(|error| CompareError::Simulation {
                        schedule: schedule.into(),
                        what: format!("cycle {}", cycles[c].name),
                        error,
                    })
            }
        })
        .collect::<Result<_, _>>()?;

    // Assemble.
    let mut rows: Vec<ScheduleResult> = names
        .iter()
        .map(String::as_str)
        .chain([DP_SCHEDULE])
        .map(|name| ScheduleResult {
            schedule: name.to_string(),
            zero_to_100_kmh_s: None,
            kickdown_80_to_120_kmh_s: None,
            cycles: Vec::with_capacity(cycles.len()),
        })
        .collect();
    for (job, out) in jobs.iter().zip(done) {
        match (job, out) {
            (Job::Performance(i), Done::Performance(a, k)) => {
                rows[*i].zero_to_100_kmh_s = a;
                rows[*i].kickdown_80_to_120_kmh_s = k;
            }
            (Job::Cycle(i, c), Done::Cycle(simulated)) => {
                let (problem, plan) = &dp[*c];
                let bound = plan.fuel_g;
                let rep = if *i < n_maps {
                    // Its fuel is `evaluate_gears(problem, &gears)`.
                    let gears = schedule_gears(problem, &maps[*i]);
                    representation(&GearPlan::evaluate(problem, &gears)?, bound)
                } else {
                    representation(plan, bound)
                };
                rows[*i].cycles.push(CycleResult {
                    cycle: cycles[*c].name.clone(),
                    simulated_vs_representation_pct: pct_over(simulated.fuel_g, rep.fuel_g),
                    simulated,
                    representation: rep,
                });
            }
            _ => unreachable!("each job gives its own kind of result"),
        }
    }
    Ok(Comparison {
        car: config.name.clone(),
        cycles: cycles.iter().map(|c| c.name.clone()).collect(),
        options: options.clone(),
        schedules: rows,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::preset;

    fn fuel_rep(c: &Comparison, name: &str) -> f64 {
        c.schedule(name).unwrap().cycles[0].representation.fuel_g
    }

    #[test]
    fn compact_on_udds_bound_below_maps_economy_saves_fuel_performance_is_quicker() {
        let car = preset::by_name("compact").unwrap();
        let udds = Cycle::builtin("udds").unwrap();
        let c = compare_schedules(&car, &[udds], &CompareOptions::default()).unwrap();
        let names: Vec<&str> = c.schedules.iter().map(|s| s.schedule.as_str()).collect();
        assert_eq!(
            names,
            ["preset", "performance", "economy", "balanced", "dp"]
        );
        let bound = fuel_rep(&c, DP_SCHEDULE);
        assert!(bound > 0.0);
        for m in ["preset", "performance", "economy", "balanced"] {
            let r = &c.schedule(m).unwrap().cycles[0].representation;
            assert!(bound <= r.fuel_g, "{m}: bound {bound} > {}", r.fuel_g);
            assert!(r.over_bound_pct >= 0.0, "{m}");
        }
        let sim = |name: &str| c.schedule(name).unwrap().cycles[0].simulated.clone();
        let (eco, perf) = (sim("economy"), sim("performance"));
        assert!(
            eco.fuel_g < perf.fuel_g,
            "{} vs {}",
            eco.fuel_g,
            perf.fuel_g
        );
        let t = |name: &str| c.schedule(name).unwrap().zero_to_100_kmh_s.unwrap();
        assert!(t("performance") < t("economy"));
        assert!(c.schedule(DP_SCHEDULE).unwrap().zero_to_100_kmh_s.is_none());
        // Lock-up time is counted and within the cycle; the DP row's forward run is near it.
        for s in &c.schedules {
            let x = &s.cycles[0].simulated;
            assert!(
                x.lockup_s > 0.0 && x.lockup_s <= x.duration_s,
                "{}",
                s.schedule
            );
            assert!((x.lockup_pct - 100.0 * x.lockup_s / x.duration_s).abs() < 1e-9);
            assert!(x.shifts_per_km > 0.0);
        }
        let dp = &c.schedule(DP_SCHEDULE).unwrap().cycles[0];
        assert!(dp.simulated_vs_representation_pct.abs() < 5.0);
    }

    #[test]
    fn a_car_without_fuel_model_is_refused_by_field() {
        let car = preset::by_name("seed").unwrap();
        let cycle = Cycle::builtin("ece15").unwrap();
        let e = compare_schedules(&car, &[cycle], &CompareOptions::default()).unwrap_err();
        match e {
            CompareError::Invalid(p) => assert_eq!(p.field, "engine.fuel"),
            other => panic!("{other}"),
        }
    }

    #[test]
    fn a_car_that_cannot_move_off_is_refused_as_such() {
        // A converter so loose that full throttle at rest pulls 115 N against 122 N of rolling
        // resistance: the designed maps were refused for their downshift line at 0 m/s.
        let base = preset::by_name("compact").unwrap();
        let loose = "[converter.capacity_factor_rpm_per_sqrt_nm]\nspeed_ratio = [0.0, 0.5, 0.95]\nvalues = [5000.0, 5000.0, 5000.0]\n";
        let car = VehicleConfig::from_toml_str_with_base(loose, "loose", &base).unwrap();
        let cycle = Cycle::builtin("udds").unwrap();
        let e = compare_schedules(&car, &[cycle], &CompareOptions::default()).unwrap_err();
        match e {
            CompareError::CannotMove { force_n, road_n } => {
                assert!(force_n > 100.0 && force_n < road_n, "{force_n} {road_n}")
            }
            other => panic!("{other}"),
        }
    }

    #[test]
    fn the_lockup_counter_holds_each_sample_until_the_next() {
        let mut s = Sample::default();
        let mut rec = LockupCounter::default();
        for (t, locked) in [
            (0.0, false),
            (1.0, true),
            (1.5, true),
            (3.0, false),
            (4.0, true),
        ] {
            s.time_s = t;
            s.lockup_locked = locked;
            rec.sample(&s);
        }
        assert!((rec.locked_s - 2.0).abs() < 1e-12);
    }
}
