//! `atsim compare-schedules`: the car's shift map, the designed performance, economy and
//! balanced maps and the DP bound side by side over drive cycles (`atsim::design::compare`);
//! this module only checks the input and formats the result.

use std::fmt::Write as _;
use std::path::PathBuf;
use std::time::Instant;

use anyhow::{anyhow, bail, Result};
use atsim::design::compare::{
    compare_schedules, CompareOptions, Comparison, Simulated, DP_SCHEDULE,
};
use atsim::scenario::cycle::Cycle;
use clap::Args;

use crate::emit;
use crate::select::{preset_by_name, read_cycle, read_vehicle};

#[derive(Args)]
pub struct CompareArgs {
    /// Preset (see `atsim list`); it needs a fuel model.
    #[arg(long, default_value = crate::select::DEFAULT_PRESET)]
    preset: String,
    /// Vehicle file (TOML, as `atsim preset show` prints) instead of a preset.
    #[arg(long, value_name = "FILE", conflicts_with = "preset")]
    vehicle: Option<PathBuf>,
    /// Drive cycles, comma-separated: names from `atsim cycles` or CSV files.
    #[arg(
        long = "cycle",
        alias = "cycles",
        value_name = "NAME,...",
        default_value = "udds,hwfet,wltc_class3b"
    )]
    cycles: String,
    /// Print JSON instead of a table.
    #[arg(long)]
    json: bool,
    /// Also write the table as CSV (one row per schedule and cycle) to `DIR/comparison.csv`,
    /// the folder replaced whole when complete (the old form `--out FILE.csv` writes that file).
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
}

/// The CSV columns, in order.
pub const CSV_HEADER: &str = "schedule,cycle,fuel_g,l_per_100km,shifts,shifts_per_km,lockup_s,lockup_pct,distance_m,duration_s,rep_fuel_g,rep_l_per_100km,rep_shifts,rep_shifts_per_km,rep_lockup_s,rep_infeasible_s,rep_over_bound_pct,sim_vs_rep_pct,zero_to_100_kmh_s,kickdown_80_to_120_kmh_s";

fn opt(v: Option<f64>) -> String {
    v.map_or(String::new(), |x| x.to_string())
}

fn csv(c: &Comparison) -> String {
    let mut s = format!("{CSV_HEADER}\n");
    for row in &c.schedules {
        for r in &row.cycles {
            let (m, p) = (&r.simulated, &r.representation);
            let _ = writeln!(
                s,
                "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
                row.schedule,
                r.cycle,
                m.fuel_g,
                m.l_per_100km,
                m.shifts,
                m.shifts_per_km,
                m.lockup_s,
                m.lockup_pct,
                m.distance_m,
                m.duration_s,
                p.fuel_g,
                p.l_per_100km,
                p.shifts,
                p.shifts_per_km,
                p.lockup_s,
                p.infeasible_s,
                p.over_bound_pct,
                r.simulated_vs_representation_pct,
                opt(row.zero_to_100_kmh_s),
                opt(row.kickdown_80_to_120_kmh_s),
            );
        }
    }
    s
}

/// `x` rounded to hundredths, a zero unsigned: `{:+.2}` then prints -0.004 as `+0.00`, not
/// `-0.00`.
fn hundredths(x: f64) -> f64 {
    (x * 100.0).round() / 100.0 + 0.0
}

fn secs(v: Option<f64>, is_dp: bool) -> String {
    match v {
        Some(x) => format!("{x:.2}"),
        None if is_dp => "–".into(),
        None => "n/r".into(),
    }
}

/// The warning for each cycle the car does not keep up with (a simulation outside EPA's speed
/// band): the simulated figures are of a shorter drive than the representation's.
fn band_warnings(c: &Comparison, cycles: &[Cycle]) -> Vec<String> {
    let mut out = Vec::new();
    for (k, (name, cy)) in c.cycles.iter().zip(cycles).enumerate() {
        let behind: Vec<(&str, &Simulated)> = c
            .schedules
            .iter()
            .map(|row| (row.schedule.as_str(), &row.cycles[k].simulated))
            .filter(|(_, m)| m.time_outside_band_s > 0.0)
            .collect();
        if behind.is_empty() {
            continue;
        }
        let names: Vec<&str> = behind.iter().map(|(n, _)| *n).collect();
        let worst = behind
            .iter()
            .map(|(_, m)| m.time_outside_band_s)
            .fold(0.0, f64::max);
        let shortest = behind
            .iter()
            .map(|(_, m)| m.distance_m)
            .fold(f64::INFINITY, f64::min);
        out.push(format!(
            "warning: on {name} the car does not keep up with the cycle: the simulations of {} leave EPA's speed band (+-2 mph, +-1 s) for up to {worst:.1} s and drive as little as {:.2} of its {:.2} km, so their figures (fuel g, L/100km, shifts/km, lock-up, sim/rep) are of a shorter drive than the representation's, which follows the trace",
            names.join(", "),
            shortest / 1000.0,
            cy.stats().distance_m / 1000.0
        ));
    }
    out
}

fn table(c: &Comparison, cycles: &[Cycle], wall_s: f64) -> String {
    let mut s = format!(
        "{}: shift schedules on {} (simulated = forward simulation; rep. = the DP's quasi-static representation; dp = the least-fuel gears, simulated with its gear trace) in {:.1} s\n",
        c.car,
        c.cycles.join(", "),
        wall_s
    );
    for (k, (name, cy)) in c.cycles.iter().zip(cycles).enumerate() {
        // The cycle's own figures (a car that does not keep up drives less).
        let st = cy.stats();
        let _ = writeln!(
            s,
            "{name} ({:.0} s, {:.2} km)",
            st.duration_s,
            st.distance_m / 1000.0
        );
        let _ = writeln!(
            s,
            "  {:<12} {:>8} {:>7} {:>9} {:>9} {:>9} {:>10} {:>10} {:>10} {:>11} {:>10} {:>8} {:>9}",
            "schedule",
            "fuel g",
            "L/100km",
            "shifts/km",
            "lock-up s",
            "lock-up %",
            "rep. g",
            "rep. L/100",
            "rep. sh/km",
            "over bound",
            "sim/rep",
            "0-100 s",
            "80-120 s"
        );
        for row in &c.schedules {
            let r = &row.cycles[k];
            let (m, p) = (&r.simulated, &r.representation);
            let dp = row.schedule == DP_SCHEDULE;
            let _ = writeln!(
                s,
                "  {:<12} {:>8.1} {:>7.2} {:>9.2} {:>9.1} {:>9.1} {:>10.1} {:>10.2} {:>10.2} {:>10.2}% {:>+9.2}% {:>8} {:>9}",
                row.schedule,
                m.fuel_g,
                m.l_per_100km,
                m.shifts_per_km,
                m.lockup_s,
                m.lockup_pct,
                p.fuel_g,
                p.l_per_100km,
                p.shifts_per_km,
                p.over_bound_pct,
                hundredths(r.simulated_vs_representation_pct),
                secs(row.zero_to_100_kmh_s, dp),
                secs(row.kickdown_80_to_120_kmh_s, dp),
            );
        }
    }
    s
}

pub fn run(a: &CompareArgs) -> Result<()> {
    let target = a
        .out
        .as_deref()
        .map(|p| crate::design::OutTarget::new(p, "csv"));
    if let Some(t) = &target {
        t.check()?;
    }
    let (config, name) = match &a.vehicle {
        Some(path) => {
            let c = read_vehicle(path)?;
            let name = c.name.clone();
            (c, name)
        }
        None => (preset_by_name(&a.preset)?, a.preset.clone()),
    };
    if config.engine.fuel.is_none() {
        bail!("'{name}' has no fuel model (engine.fuel): compare-schedules needs one (--preset compact has one)");
    }
    let mut cycles = Vec::new();
    let mut specs: Vec<&str> = Vec::new();
    for spec in a.cycles.split(',').map(str::trim) {
        if spec.is_empty() {
            bail!(
                "--cycle = '{}': an empty name in the comma-separated list",
                a.cycles
            );
        }
        if specs.contains(&spec) {
            bail!("--cycle = '{}': '{spec}' is given twice", a.cycles);
        }
        specs.push(spec);
        cycles.push(read_cycle(spec)?);
    }
    for c in &cycles {
        crate::select::check_work(&config, c.stats().duration_s, 0.1, "the sample period", 0)?;
    }
    let start = Instant::now();
    let mut c = compare_schedules(&config, &cycles, &CompareOptions::default())
        .map_err(|e| anyhow!("'{name}': {e}"))?;
    let wall = start.elapsed().as_secs_f64();
    crate::finite::check("the comparison", &c)?;
    c.car = name;
    c.cycles = specs.iter().map(|s| s.to_string()).collect();
    for row in &mut c.schedules {
        for (r, spec) in row.cycles.iter_mut().zip(&specs) {
            r.cycle = spec.to_string();
        }
    }
    if let Some(t) = &target {
        t.write(&[(
            t.file(crate::output::OutFile::Comparison),
            csv(&c).into_bytes(),
        )])?;
    }
    let mut text = if a.json {
        format!("{}\n", serde_json::to_string_pretty(&c)?)
    } else {
        table(&c, &cycles, wall)
    };
    if let (Some(t), false) = (&target, a.json) {
        let _ = writeln!(
            text,
            "wrote {}",
            t.file(crate::output::OutFile::Comparison).display()
        );
    }
    emit(&text)?;
    for w in band_warnings(&c, &cycles) {
        crate::note!("{w}");
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    #[test]
    fn a_margin_that_rounds_to_zero_prints_unsigned() {
        // Before: the performance map's sim/rep on UDDS printed "-0.00%".
        assert_eq!(format!("{:+.2}%", super::hundredths(-0.004)), "+0.00%");
        assert_eq!(format!("{:+.2}%", super::hundredths(-0.006)), "-0.01%");
        assert_eq!(format!("{:+.2}%", super::hundredths(1.537)), "+1.54%");
    }
}
