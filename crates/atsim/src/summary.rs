//! The summary of one run: the content of `summary.json`, built in one place for the CLI and the
//! Python package, and its flat table of figures for sweeps.
//!
//! Every field is a figure the run produced ([`RunResult`]) plus what was run (car, manoeuvre,
//! sample period) and how long it took; [`RunSummary::figures`] flattens the numbers into
//! `(name, value)` pairs with dotted names (`energy.residual_rel`, `fuel.l_per_100km`), the
//! columns of a sweep table. The wall time is left out of the figures, so that two runs of the
//! same case give identical rows.

use serde::Serialize;

use crate::analysis::{EnergyAudit, AUDIT_TERMS};
use crate::simulation::{FuelSummary, RunResult, TraceMetrics};

/// `summary.json`: what was run and what it gave.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunSummary {
    /// Preset (or vehicle file's) name.
    pub preset: String,
    /// Manoeuvre, scenario file or cycle.
    pub maneuver: String,
    /// The model that ran it: `dynamic` or `quasi-static` (drive cycles, `--model`).
    pub model: &'static str,
    /// Simulated time, s.
    pub duration_s: f64,
    /// A sink stopped the run at `duration_s`, before the end of its inputs (only written when
    /// true).
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub stopped: bool,
    /// Output sample period, s.
    pub sample_period_s: f64,
    /// Speed at the end, m/s.
    pub final_speed_mps: f64,
    /// Speed at the end, km/h.
    pub final_speed_kmh: f64,
    /// Highest speed, m/s.
    pub max_speed_mps: f64,
    /// Highest engine speed, rpm.
    pub max_engine_speed_rpm: f64,
    /// Distance driven, m.
    pub distance_m: f64,
    /// Number of gear changes.
    pub shift_count: usize,
    /// Gear at the end.
    pub final_gear: usize,
    /// Accepted integrator steps.
    pub integrator_steps: u64,
    /// Rejected integrator steps.
    pub rejected_steps: u64,
    /// Right-hand-side evaluations.
    pub rhs_evaluations: u64,
    /// Wall-clock time of the run, s.
    pub wall_time_s: f64,
    /// The energy audit.
    pub energy: EnergyAudit,
    /// How closely a drive cycle was followed (cycle runs only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub trace: Option<TraceMetrics>,
    /// Fuel used (cars with a fuel map).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub fuel: Option<FuelSummary>,
    /// Warnings about the run (also printed on stdout), e.g. limiter work.
    pub warnings: Vec<String>,
    /// The files written (empty when nothing was written).
    pub outputs: Vec<String>,
}

/// The names of [`RunSummary::figures`] that are counts: whole numbers (exact as floats), which
/// the Python package returns as ints.
pub const COUNT_FIGURES: [&str; 5] = [
    "shift_count",
    "final_gear",
    "integrator_steps",
    "rejected_steps",
    "rhs_evaluations",
];

impl RunSummary {
    /// The summary of run `r` of car `preset` through `maneuver`, sampled every
    /// `sample_period_s`, that took `wall_time_s`.
    pub fn new(
        preset: &str,
        maneuver: &str,
        sample_period_s: f64,
        r: &RunResult,
        wall_time_s: f64,
    ) -> Self {
        RunSummary {
            preset: preset.to_string(),
            maneuver: maneuver.to_string(),
            model: crate::quasi::CycleModel::Dynamic.name(),
            duration_s: r.duration_s,
            stopped: r.stopped,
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
            warnings: r.energy.warnings(),
            outputs: vec![],
        }
    }

    /// The numbers of the summary as `(name, value)` pairs, in `summary.json` order, without the
    /// wall time: the scalars by name, then `energy.*`, then `trace.*` (cycle runs; not the list
    /// of excursions) and `fuel.*` (without the per-phase list), each when present. Counts (the
    /// names in [`COUNT_FIGURES`]) are given as floats, exact. The `energy.*` figures are the rows of
    /// [`crate::analysis::AUDIT_TERMS`], every one of them.
    pub fn figures(&self) -> Vec<(String, f64)> {
        let mut out: Vec<(String, f64)> = vec![
            ("duration_s".into(), self.duration_s),
            ("sample_period_s".into(), self.sample_period_s),
            ("final_speed_mps".into(), self.final_speed_mps),
            ("final_speed_kmh".into(), self.final_speed_kmh),
            ("max_speed_mps".into(), self.max_speed_mps),
            ("max_engine_speed_rpm".into(), self.max_engine_speed_rpm),
            ("distance_m".into(), self.distance_m),
            ("shift_count".into(), self.shift_count as f64),
            ("final_gear".into(), self.final_gear as f64),
            ("integrator_steps".into(), self.integrator_steps as f64),
            ("rejected_steps".into(), self.rejected_steps as f64),
            ("rhs_evaluations".into(), self.rhs_evaluations as f64),
        ];
        for t in AUDIT_TERMS {
            out.push((format!("energy.{}", t.key), (t.get)(&self.energy)));
        }
        if let Some(t) = &self.trace {
            for (k, v) in [
                ("speed_rmse_kmh", t.speed_rmse_kmh),
                ("max_deviation_kmh", t.max_deviation_kmh),
                ("max_deviation_time_s", t.max_deviation_time_s),
                ("distance_error_m", t.distance_error_m),
                ("distance_error_rel", t.distance_error_rel),
                ("time_outside_band_s", t.time_outside_band_s),
                (
                    "time_outside_band_full_throttle_s",
                    t.time_outside_band_full_throttle_s,
                ),
            ] {
                out.push((format!("trace.{k}"), v));
            }
        }
        if let Some(f) = &self.fuel {
            for (k, v) in [
                ("fuel_g", Some(f.fuel_g)),
                ("fuel_l", Some(f.fuel_l)),
                ("distance_m", Some(f.distance_m)),
                ("l_per_100km", Some(f.l_per_100km)),
                ("mpg_us", Some(f.mpg_us)),
                ("co2_g_per_km", Some(f.co2_g_per_km)),
                ("fuel_energy_j", Some(f.fuel_energy_j)),
                ("engine_efficiency", Some(f.engine_efficiency)),
                ("ftp75_weighted_l_per_100km", f.ftp75_weighted_l_per_100km),
                ("ftp75_weighted_mpg_us", f.ftp75_weighted_mpg_us),
            ] {
                // Fuel per distance over no distance is NaN: left out, as in summary.json.
                if let Some(v) = v.filter(|v| v.is_finite()) {
                    out.push((format!("fuel.{k}"), v));
                }
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::preset;
    use crate::scenario::{cycle::Cycle, maneuver};
    use crate::simulation::{simulate, simulate_cycle, Model, NullRecorder, RunOptions};

    #[test]
    fn summary_copies_the_run_and_figures_follow_it() {
        let m = Model::new(preset::seed()).unwrap();
        let opts = RunOptions {
            duration_s: Some(5.0),
            ..RunOptions::default()
        };
        let r = simulate(&m, &maneuver("passing").unwrap(), &opts, &mut NullRecorder).unwrap();
        let s = RunSummary::new("seed", "passing", 0.01, &r, 0.5);
        assert_eq!(s.duration_s, r.duration_s);
        assert_eq!(s.final_speed_kmh, r.final_speed_mps * 3.6);
        assert_eq!(s.shift_count, r.shift_count);
        let f = s.figures();
        let get = |n: &str| f.iter().find(|(k, _)| k == n).map(|(_, v)| *v);
        assert_eq!(get("shift_count"), Some(r.shift_count as f64));
        assert_eq!(get("energy.residual_rel"), Some(r.energy.residual_rel));
        assert_eq!(get("wall_time_s"), None);
        assert_eq!(get("trace.speed_rmse_kmh"), None);
        let names: Vec<&str> = f.iter().map(|(k, _)| k.as_str()).collect();
        let mut unique = names.clone();
        unique.sort();
        unique.dedup();
        assert_eq!(unique.len(), names.len(), "figure names are unique");
        let json = serde_json::to_value(&s).unwrap();
        assert!(
            json.get("stopped").is_none(),
            "written only when a sink stopped the run"
        );
        let stopped = RunSummary::new(
            "seed",
            "passing",
            0.01,
            &RunResult { stopped: true, ..r },
            0.5,
        );
        assert_eq!(serde_json::to_value(&stopped).unwrap()["stopped"], true);
    }

    #[test]
    fn cycle_runs_have_trace_and_fuel_figures() {
        let m = Model::new(preset::compact()).unwrap();
        let opts = RunOptions {
            duration_s: Some(60.0),
            ..RunOptions::default()
        };
        let c = Cycle::builtin("udds").unwrap();
        let r = simulate_cycle(&m, &c, &opts, &mut NullRecorder).unwrap();
        let s = RunSummary::new("compact", "udds", 0.01, &r, 0.0);
        let f = s.figures();
        let get = |n: &str| f.iter().find(|(k, _)| k == n).map(|(_, v)| *v);
        let fuel = r.fuel.as_ref().unwrap();
        assert_eq!(get("fuel.fuel_g"), Some(fuel.fuel_g));
        assert_eq!(
            get("trace.speed_rmse_kmh"),
            Some(r.trace.as_ref().unwrap().speed_rmse_kmh)
        );
        let json = serde_json::to_value(&s).unwrap();
        assert_eq!(json["fuel"]["fuel_g"], serde_json::json!(fuel.fuel_g));
        assert!(json.get("outputs").is_some());
    }
}
