//! `atsim optimize-gears`: the least-fuel gear sequence over a drive cycle (dynamic programming
//! on the quasi-static representation of `atsim::design::dp`), the preset's shift map on the
//! same representation, and a forward simulation of the optimal gear trace.

use std::fs;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{anyhow, Context, Result};
use atsim::design::dp::{optimize, schedule_gears, DpOptions, GearPlan, Problem};
use atsim::simulation::{
    simulate_cycle, simulate_cycle_with_gears, Model, NullRecorder, RunOptions, RunResult,
};
use clap::Args;
use serde::Serialize;

use crate::emit;
use crate::output::{num, tidy_time, OutFile, Staging};
use crate::select::{preset_by_name, read_cycle, read_vehicle};

#[derive(Args)]
pub struct OptimizeArgs {
    /// Preset (see `atsim list`); it needs a fuel model.
    #[arg(long, default_value = crate::select::DEFAULT_PRESET)]
    preset: String,
    /// Vehicle file (TOML, as `atsim preset show` prints) instead of a preset.
    #[arg(long, value_name = "FILE", conflicts_with = "preset")]
    vehicle: Option<PathBuf>,
    /// Drive cycle: a name from `atsim cycles` or a CSV file (`time_s,speed_mps[,grade_pct]`).
    #[arg(long, value_name = "NAME|FILE")]
    cycle: String,
    /// Least time in a gear before the next shift, s.
    #[arg(
        long,
        value_name = "S",
        default_value_t = 3.0,
        allow_hyphen_values = true
    )]
    min_dwell: f64,
    /// Torque reserve below full load, %.
    #[arg(
        long,
        value_name = "PCT",
        default_value_t = 10.0,
        allow_hyphen_values = true
    )]
    reserve: f64,
    /// Lowest engine speed when moving above 1st gear, rpm.
    #[arg(
        long,
        value_name = "RPM",
        default_value_t = 1000.0,
        allow_hyphen_values = true
    )]
    min_engine_speed: f64,
    /// Fuel-equivalent cost of one shift, g.
    #[arg(
        long,
        value_name = "G",
        default_value_t = 0.0,
        allow_hyphen_values = true
    )]
    shift_penalty: f64,
    /// Allow only shifts by one gear.
    #[arg(long)]
    single_steps: bool,
    /// Grid step, s.
    #[arg(
        long,
        value_name = "S",
        default_value_t = 1.0,
        allow_hyphen_values = true
    )]
    step: f64,
    /// Write gears.csv and plan.json into this folder (replaced when complete).
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// Print one JSON object (plan.json's content) instead of a table.
    #[arg(long)]
    json: bool,
}

/// The flag that sets a `DpOptions` field.
fn flag(field: &str) -> &str {
    match field {
        "step_s" => "--step",
        "min_dwell_s" => "--min-dwell",
        "reserve_pct" => "--reserve",
        "min_engine_speed_rpm" => "--min-engine-speed",
        "shift_penalty_g" => "--shift-penalty",
        other => other,
    }
}

#[derive(Serialize)]
struct Schedule {
    fuel_g: f64,
    l_per_100km: f64,
    shifts: usize,
    infeasible_s: f64,
    dwell_violations: usize,
    gap_to_bound_pct: f64,
}

#[derive(Serialize)]
struct Forward {
    fuel_g: f64,
    l_per_100km: f64,
    shifts: usize,
    speed_rmse_kmh: f64,
    gap_to_bound_pct: f64,
}

#[derive(Serialize)]
struct Report<'a> {
    preset: &'a str,
    cycle: &'a str,
    dp_wall_time_s: f64,
    /// The least-fuel plan (the bound).
    dp: &'a GearPlan,
    /// The preset's shift map evaluated on the same representation.
    shift_map: Schedule,
    /// Forward simulation (driver, converter, lock-up) with the DP's gears.
    forward_dp_gears: Forward,
    /// Forward simulation with the shift map.
    forward_shift_map: Forward,
    outputs: Vec<&'static str>,
}

fn gap(x: f64, bound: f64) -> f64 {
    100.0 * (x / bound - 1.0)
}

fn forward(r: &RunResult, bound: f64, what: &str) -> Result<Forward> {
    let f = r
        .fuel
        .as_ref()
        .ok_or_else(|| anyhow!("the forward simulation has no fuel result"))?;
    if !f.l_per_100km.is_finite() {
        // Fuel per distance over no distance: a car the converter cannot move off.
        let trace = r
            .trace
            .as_ref()
            .map_or(f64::NAN, |t| r.distance_m - t.distance_error_m);
        anyhow::bail!(
            "the forward simulation with {what} drove {:.0} m of the cycle's {:.0} m: the car does not follow the cycle, so there is nothing to compare the bound with",
            r.distance_m,
            trace
        );
    }
    Ok(Forward {
        fuel_g: f.fuel_g,
        l_per_100km: f.l_per_100km,
        shifts: r.shift_count,
        speed_rmse_kmh: r.trace.as_ref().map_or(0.0, |t| t.speed_rmse_kmh),
        gap_to_bound_pct: gap(f.fuel_g, bound),
    })
}

fn write_gears(path: &Path, plan: &GearPlan) -> Result<()> {
    let f = fs::File::create(path).with_context(|| format!("cannot create {}", path.display()))?;
    let mut w = BufWriter::new(f);
    writeln!(
        w,
        "time_s,gear,engine_speed_rpm,engine_torque_nm,fuel_rate_gps"
    )?;
    for k in 0..plan.gear_per_step.len() {
        writeln!(
            w,
            "{},{},{},{},{}",
            tidy_time(plan.time_s[k]),
            plan.gear_per_step[k],
            plan.engine_speed_rpm[k],
            plan.engine_torque_nm[k],
            plan.fuel_rate_gps[k]
        )?;
    }
    w.flush()?;
    Ok(())
}

/// Most memory the DP may take, bytes.
const MAX_DP_BYTES: f64 = 2.0 * (1u64 << 30) as f64;

/// Refuses a DP grid that would not fit in memory: per grid step and gear a cell and one back
/// pointer per dwell state (see `atsim::design::dp`).
fn check_dp_size(
    config: &atsim::VehicleConfig,
    cycle: &atsim::scenario::cycle::Cycle,
    o: &DpOptions,
) -> Result<()> {
    let duration = cycle.stats().duration_s;
    let steps = (duration / o.step_s).ceil() + 1.0;
    let gears = config.gearbox.gear_count() as f64;
    let per_state =
        4.0 * o.dwell_steps() as f64 + std::mem::size_of::<atsim::design::dp::Cell>() as f64;
    let bytes = steps * gears * per_state;
    if bytes > MAX_DP_BYTES {
        anyhow::bail!(
            "--step = {} (--min-dwell {}) over {duration} s: {steps:.0} grid steps x {} dwell states x {gears} gears, about {:.1} GB, more than the limit of {:.1} GB",
            o.step_s,
            o.min_dwell_s,
            o.dwell_steps(),
            bytes / 1e9,
            MAX_DP_BYTES / 1e9
        );
    }
    Ok(())
}

pub fn run(a: &OptimizeArgs) -> Result<()> {
    if let Some(dir) = &a.out {
        crate::output::check_out(dir)?;
    }
    let (config, preset_name) = match &a.vehicle {
        Some(path) => {
            let c = read_vehicle(path)?;
            let name = c.name.clone();
            (c, name)
        }
        None => (preset_by_name(&a.preset)?, a.preset.clone()),
    };
    let cycle = read_cycle(&a.cycle)?;
    let options = DpOptions {
        step_s: a.step,
        min_dwell_s: a.min_dwell,
        reserve_pct: a.reserve,
        min_engine_speed_rpm: a.min_engine_speed,
        shift_penalty_g: a.shift_penalty,
        single_steps: a.single_steps,
        ..DpOptions::default()
    };
    if let Err(e) = options.validate() {
        anyhow::bail!("{} = {}: {}", flag(&e.field), e.value, e.rule);
    }
    if config.engine.fuel.is_none() {
        anyhow::bail!("'{preset_name}' has no fuel model (engine.fuel): optimize-gears needs one (--preset compact has one)");
    }
    let duration = cycle.stats().duration_s;
    if a.step > duration / 2.0 {
        anyhow::bail!(
            "--step = {}: must be at most half the cycle's duration ({duration} s), else the grid has fewer than 3 points",
            a.step
        );
    }
    check_dp_size(&config, &cycle, &options)?;
    crate::select::check_work(
        &config,
        cycle.stats().duration_s,
        1.0,
        "the forward runs' sample period",
        0,
    )?;
    let start = Instant::now();
    let problem = Problem::new(&config, &cycle, &options).map_err(|e| {
        if flag(&e.field) != e.field {
            anyhow!("{} = {}: {}", flag(&e.field), e.value, e.rule)
        } else {
            anyhow!("'{preset_name}': {e}")
        }
    })?;
    let plan = optimize(&problem);
    let dp_wall = start.elapsed().as_secs_f64();
    let map_gears = schedule_gears(&problem, &config.shift);
    let map = GearPlan::evaluate(&problem, &map_gears)?;

    // The forward runs start warm, as the DP's cells are (atsim::design::warm_engine).
    let model = Model::new(atsim::design::warm_engine(&config))
        .map_err(|e| anyhow!("preset '{preset_name}': {e}"))?;
    let opts = RunOptions {
        sample_period_s: 1.0,
        duration_s: None,
    };
    let fwd_dp = simulate_cycle_with_gears(
        &model,
        &cycle,
        Some(&plan.gear_signal()),
        &opts,
        &mut NullRecorder,
    )?;
    let fwd_map = simulate_cycle(&model, &cycle, &opts, &mut NullRecorder)?;
    let bound = plan.fuel_g;
    let report = Report {
        preset: &preset_name,
        cycle: &a.cycle,
        dp_wall_time_s: dp_wall,
        dp: &plan,
        shift_map: Schedule {
            fuel_g: map.fuel_g,
            l_per_100km: map.l_per_100km,
            shifts: map.shifts,
            infeasible_s: map.infeasible_s,
            dwell_violations: map.dwell_violations,
            gap_to_bound_pct: gap(map.fuel_g, bound),
        },
        forward_dp_gears: forward(&fwd_dp, bound, "the DP's gears")?,
        forward_shift_map: forward(&fwd_map, bound, "the shift map")?,
        outputs: vec![OutFile::Gears.name(), OutFile::Plan.name()],
    };

    crate::finite::check("the plan", &report)?;
    if let Some(dir) = &a.out {
        let staging = Staging::new(dir)?;
        write_gears(&staging.path(OutFile::Gears), &plan)?;
        let json = serde_json::to_string_pretty(&report)?;
        fs::write(staging.path(OutFile::Plan), json + "\n").context("cannot write plan.json")?;
        staging.commit()?;
    }

    if a.json {
        return emit(&format!("{}\n", serde_json::to_string_pretty(&report)?));
    }
    let o = &options;
    let r = &report;
    let mut text = format!(
        "{preset_name} / {}: least-fuel gears by DP in {:.1} ms ({} steps of {} s; min dwell {} s, reserve {} %, min engine speed {} rpm above 1st, max {} rpm, shift penalty {} g{})\n",
        a.cycle,
        dp_wall * 1e3,
        problem.steps(),
        num(o.step_s),
        num(o.min_dwell_s),
        num(o.reserve_pct),
        num(o.min_engine_speed_rpm),
        num(problem.max_engine_speed_rpm()),
        num(o.shift_penalty_g),
        if o.single_steps { ", single steps" } else { "" }
    );
    text += &format!(
        "  DP bound:                         {:8.1} g  {:5.2} L/100 km  {:4} shifts  infeasible {} s  locked up {} s\n",
        plan.fuel_g, plan.l_per_100km, plan.shifts, plan.infeasible_s, plan.locked_s
    );
    text += &format!(
        "  shift map, same representation:   {:8.1} g  {:5.2} L/100 km  {:4} shifts  infeasible {} s  ({:+.2} % over the bound)\n",
        r.shift_map.fuel_g, r.shift_map.l_per_100km, r.shift_map.shifts, r.shift_map.infeasible_s, r.shift_map.gap_to_bound_pct
    );
    for (name, f) in [
        ("forward simulation, DP gears:     ", &r.forward_dp_gears),
        ("forward simulation, shift map:    ", &r.forward_shift_map),
    ] {
        text += &format!(
            "  {name}{:8.1} g  {:5.2} L/100 km  {:4} shifts  ({:+.2} % vs the bound, trace RMSE {:.2} km/h)\n",
            f.fuel_g, f.l_per_100km, f.shifts, f.gap_to_bound_pct, f.speed_rmse_kmh
        );
    }
    if let Some(dir) = &a.out {
        text += &format!("wrote {}/{{gears.csv, plan.json}}\n", dir.display());
    }
    emit(&text)
}
