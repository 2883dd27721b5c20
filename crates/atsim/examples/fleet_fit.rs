//! Joint fit of the generic constants of `atsim::spec::Rules` on the even rows of an EPA Test
//! Car List (the odd rows held out; a car's row is its position in the file, `FleetCar::index`,
//! skipped cars counted), by CMA-ES (`atsim::optim`). A developer tool: the constants
//! it finds are written into `Rules::default` by hand, with the figures in `docs/validation.md`.
//!
//! ```text
//! cargo run --release -p atsim --example fleet_fit -- FILE.csv [GENERATIONS [X0,X0,... [SIGMA0]]]
//!     [--bound PCT] [--weight W] [--bound-rows even|all] [--hold NAME,...] [--hold-product A*B]
//! ```
//!
//! Each candidate is driven with the quasi-static model (fast); the dynamic model's per-car
//! difference from it, measured once with the default rules, is added to each car's error, so
//! the objective stands for the dynamic model's:
//!
//! ```text
//! J = MAE_city + MAE_highway                                     (even rows)
//!   + W sum_cars [ max(0, |e_city| - PCT)^2 + max(0, |e_highway| - PCT)^2 ]   (--bound-rows)
//! ```
//!
//! The second term, on only with `--bound` (`W` 1 unless given), penalises any car beyond the
//! bound, so the fit cannot trade the worst car for the mean. It sees the even rows unless
//! `--bound-rows all`: the worst-car target is measured on the whole file, so a bound on every
//! row is a constraint on the held-out rows' tail too (they then are held out for the MAE only;
//! say which was used when quoting the odd rows; of the odd rows only those whose start error is
//! within `TAIL_MARGIN` of the bound are driven in the search). `--hold` keeps the named constants at their
//! start values; `--hold-product A*B` keeps the product of two constants at its start value and
//! derives B from A, within B's bounds (e.g. `technology_factor*turbo_fuel_factor`: the turbocharged engines' fuel
//! factor held while the NA engines' level is refitted). The best candidate is then driven with
//! the dynamic model on every car and its figures are printed for all, even and odd rows (MAE,
//! bias, worst car and the bias-free MAE, bags). The search starts from `Rules::default` or from
//! the comma-separated values given, in the order of `PARAMS`, with the initial step SIGMA0 (a
//! fraction of each bound's range, 0.15 unless given; smaller near an optimum). With 0
//! generations the start values are driven (to check rounded values).

use atsim::fleet::{error_pct, predict_with, read_test_car_list, summarize, FleetCar, Predicted};
use atsim::optim::{Cmaes, CmaesConfig};
use atsim::quasi::CycleModel;
use atsim::spec::Rules;
use rayon::prelude::*;

/// The fitted constants, their names and bounds.
const PARAMS: [(&str, f64, f64); 10] = [
    ("technology_factor", 0.85, 1.02),
    ("turbo_fuel_factor", 0.98, 1.12),
    ("accessory_power_w", 200.0, 1000.0),
    ("pump_torque_nm", 0.5, 3.0),
    ("pump_torque_per_krpm_nm", 0.0, 2.0),
    ("idle_fuel_gps_per_l", 0.03, 0.12),
    ("lockup_engage_rpm", 1300.0, 2200.0),
    ("lockup_engage_top_rpm", 800.0, 1300.0),
    ("shift_min_rpm", 1150.0, 1500.0),
    ("load_fuel_coefficient", 0.0, 0.15),
];

fn rules_of(x: &[f64]) -> Rules {
    let base = Rules::default();
    let mut losses = base.losses.clone();
    losses.accessory_power_w = x[2];
    losses.pump_torque_nm = x[3];
    losses.pump_torque_per_krpm_nm = x[4];
    Rules {
        technology_factor: x[0],
        turbo_fuel_factor: x[1],
        losses,
        idle_fuel_gps_per_l: x[5],
        lockup_engage_rpm: x[6],
        lockup_engage_top_rpm: x[7],
        shift_min_rpm: x[8],
        load_fuel_coefficient: x[9],
        ..base
    }
}

fn x_of(r: &Rules) -> Vec<f64> {
    vec![
        r.technology_factor,
        r.turbo_fuel_factor,
        r.losses.accessory_power_w,
        r.losses.pump_torque_nm,
        r.losses.pump_torque_per_krpm_nm,
        r.idle_fuel_gps_per_l,
        r.lockup_engage_rpm,
        r.lockup_engage_top_rpm,
        r.shift_min_rpm,
        r.load_fuel_coefficient,
    ]
}

/// Per car: (city error, highway error), `None` where not measured or the run failed.
type Errors = Vec<(Option<f64>, Option<f64>)>;

fn drive(cars: &[&FleetCar], rules: &Rules, model: CycleModel) -> Vec<Option<Predicted>> {
    cars.par_iter()
        .map(|c| predict_with(&c.spec, rules, model).ok())
        .collect()
}

fn errors_of(cars: &[&FleetCar], p: &[Option<Predicted>]) -> Errors {
    cars.iter()
        .zip(p)
        .map(|(c, p)| match p {
            Some(p) => (
                error_pct(p.city_mpg, c.measured.city_mpg),
                error_pct(p.highway_mpg, c.measured.highway_mpg),
            ),
            None => (Some(100.0), Some(100.0)),
        })
        .collect()
}

fn errors(cars: &[&FleetCar], rules: &Rules, model: CycleModel) -> Errors {
    errors_of(cars, &drive(cars, rules, model))
}

/// (MAE, bias, max |error|, bias-free MAE) of one test over the cars; the bias-free MAE is the
/// mean absolute error after the mean error is subtracted, what a refit of `f_tech` could at
/// most leave (compare rules that move the bias by it: the quasi-static model's bias is not the
/// dynamic one's).
fn stats(v: impl Iterator<Item = f64>) -> (f64, f64, f64, f64) {
    let v: Vec<f64> = v.collect();
    let n = v.len().max(1) as f64;
    let bias = v.iter().sum::<f64>() / n;
    (
        v.iter().map(|e| e.abs()).sum::<f64>() / n,
        bias,
        v.iter().fold(0.0, |m: f64, e| m.max(e.abs())),
        v.iter().map(|e| (e - bias).abs()).sum::<f64>() / n,
    )
}

fn report(label: &str, e: &Errors) {
    let c = stats(e.iter().filter_map(|p| p.0));
    let h = stats(e.iter().filter_map(|p| p.1));
    println!(
        "{label}: city MAE {:.2} bias {:+.2} max {:.1} bias-free {:.2} | highway MAE {:.2} bias {:+.2} max {:.1} bias-free {:.2}",
        c.0, c.1, c.2, c.3, h.0, h.1, h.2, h.3
    );
}

/// Bags of a dynamic run of every car: MAE against the measured bags, the bag ratios, and the
/// three worst cars.
fn report_bags(cars: &[&FleetCar], p: &[Option<Predicted>]) {
    let mut bag_mae = [(0.0, 0usize); 3];
    for (c, p) in cars.iter().zip(p) {
        for (k, m) in bag_mae.iter_mut().enumerate() {
            if let Some(e) = p
                .as_ref()
                .and_then(|p| error_pct(p.bag_mpg[k], c.measured.bag_mpg[k]))
            {
                m.0 += e.abs();
                m.1 += 1;
            }
        }
    }
    let rows: Vec<(&FleetCar, Predicted)> = cars
        .iter()
        .zip(p)
        .filter_map(|(c, p)| p.map(|p| (*c, p)))
        .collect();
    let s = summarize(&rows);
    let r = |b: atsim::fleet::BagRatio| {
        format!(
            "{:.3} (measured {:.3})",
            b.model_mean.unwrap_or(f64::NAN),
            b.measured_mean.unwrap_or(f64::NAN)
        )
    };
    println!(
        "bags MAE {:.2} / {:.2} / {:.2}; bag1/bag3 {}, bag2/bag3 {}",
        bag_mae[0].0 / bag_mae[0].1.max(1) as f64,
        bag_mae[1].0 / bag_mae[1].1.max(1) as f64,
        bag_mae[2].0 / bag_mae[2].1.max(1) as f64,
        r(s.bag1_over_bag3),
        r(s.bag2_over_bag3)
    );
    let e = errors_of(cars, p);
    let mut worst: Vec<(f64, usize)> = e
        .iter()
        .enumerate()
        .map(|(i, p)| (p.0.unwrap_or(0.0).abs().max(p.1.unwrap_or(0.0).abs()), i))
        .collect();
    worst.sort_by(|a, b| b.0.total_cmp(&a.0));
    for &(_, i) in worst.iter().take(3) {
        let c = cars[i];
        println!(
            "worst: row {i} {} {} ({} {}): city {:+.1} highway {:+.1}",
            c.make,
            c.model,
            c.test_vehicle_id,
            c.configuration,
            e[i].0.unwrap_or(f64::NAN),
            e[i].1.unwrap_or(f64::NAN)
        );
    }
}

/// How far under the bound a held-out row's start error (dynamic, default rules) may be and
/// still be driven in the search: a candidate moves a car by a few points at most, so a car
/// further under cannot reach the bound (checked by the final dynamic run on every car).
const TAIL_MARGIN: f64 = 6.0;

/// The objective's options (flags), and what is searched.
struct Options {
    /// The worst-car bound, %, and its weight.
    bound: Option<(f64, f64)>,
    /// The bound sees every row, not only the even ones.
    bound_all_rows: bool,
    /// Constants held at their start values (indices into `PARAMS`).
    hold: Vec<usize>,
    /// `(a, b)`: `x[a] x[b]` held at its start value, `x[b]` derived from `x[a]`.
    product: Option<(usize, usize)>,
}

fn param_index(name: &str) -> Result<usize, String> {
    PARAMS.iter().position(|p| p.0 == name).ok_or_else(|| {
        let names: Vec<&str> = PARAMS.iter().map(|p| p.0).collect();
        format!(
            "{name}: not a fitted constant (one of {})",
            names.join(", ")
        )
    })
}

const USAGE: &str = "usage: fleet_fit FILE.csv [GENERATIONS [X0,X0,... [SIGMA0]]] [--bound PCT] [--weight W] [--bound-rows even|all] [--hold NAME,...] [--hold-product A*B]";

/// Most generations: each drives the searched rows once per candidate (about a minute), so
/// more is a hang, not a fit.
const MAX_GENERATIONS: usize = 10_000;

/// Splits the flags off the positional arguments.
fn parse_options(args: &[String]) -> Result<(Vec<String>, Options), String> {
    let mut pos = Vec::new();
    let mut o = Options {
        bound: None,
        bound_all_rows: false,
        hold: Vec::new(),
        product: None,
    };
    let mut weight = None;
    let mut bound_rows_given = false;
    let mut it = args.iter();
    let value = |it: &mut std::slice::Iter<String>, flag: &str| -> Result<String, String> {
        it.next()
            .cloned()
            .ok_or_else(|| format!("{flag}: needs a value"))
    };
    // A bound beyond 100 % binds no car; a weight beyond 1e6 drowns the MAE (and squares of
    // errors times 1e300 overflow).
    let number = |v: &str, flag: &str| -> Result<f64, String> {
        let (max, rule) = match flag {
            "--bound" => (100.0, "a percentage error"),
            _ => (1e6, "the penalty's weight against the MAE"),
        };
        match v.parse::<f64>() {
            Ok(x) if (0.0..=max).contains(&x) => Ok(x),
            _ => Err(format!(
                "{flag} = {}: must be a number within 0..={max} ({rule})",
                atsim::error::shorten(v.to_string())
            )),
        }
    };
    while let Some(a) = it.next() {
        match a.as_str() {
            "--bound" => o.bound = Some((number(&value(&mut it, a)?, a)?, 0.0)),
            "--weight" => weight = Some(number(&value(&mut it, a)?, a)?),
            "--bound-rows" => {
                bound_rows_given = true;
                match value(&mut it, a)?.as_str() {
                    "even" => o.bound_all_rows = false,
                    "all" => o.bound_all_rows = true,
                    v => return Err(format!("--bound-rows = {v}: must be even or all")),
                }
            }
            "--hold" => {
                for name in value(&mut it, a)?.split(',') {
                    o.hold.push(param_index(name)?);
                }
            }
            "--hold-product" => {
                let v = value(&mut it, a)?;
                let Some((x, y)) = v.split_once('*') else {
                    return Err(format!("--hold-product = {v}: must be A*B"));
                };
                let (x, y) = (param_index(x.trim())?, param_index(y.trim())?);
                if x == y {
                    return Err(format!(
                        "--hold-product = {v}: needs two different constants"
                    ));
                }
                o.product = Some((x, y));
            }
            // An unknown flag was taken as a positional argument (`--sigma0 1e300` became
            // GENERATIONS and X0).
            f if f.starts_with("--") => {
                return Err(format!(
                    "{f}: not a flag (GENERATIONS, X0 and SIGMA0 are positional); {USAGE}"
                ))
            }
            _ => pos.push(a.clone()),
        }
    }
    match o.bound.as_mut() {
        Some(b) => b.1 = weight.unwrap_or(1.0),
        None => {
            // Options of the bound without the bound would be silently ignored.
            if let Some(w) = weight {
                return Err(format!(
                    "--weight = {w}: weights the bound's penalty; give --bound PCT too"
                ));
            }
            if bound_rows_given {
                return Err(
                    "--bound-rows: says which rows the bound sees; give --bound PCT too".into(),
                );
            }
        }
    }
    Ok((pos, o))
}

/// The searched constants: all but the held ones and the derived one of a held product.
fn free_constants(opts: &Options) -> Result<Vec<usize>, String> {
    let free: Vec<usize> = (0..PARAMS.len())
        .filter(|i| !opts.hold.contains(i) && opts.product.is_none_or(|p| p.1 != *i))
        .collect();
    if free.is_empty() {
        return Err("--hold: every constant held, nothing to fit".into());
    }
    Ok(free)
}

/// The positional arguments after FILE.csv: `(generations, x0, sigma0)`, each checked (the
/// start values of the `free` constants within their bounds, as the search needs, a held one
/// any finite number; SIGMA0 a fraction of each bound's range).
fn parse_search(args: &[String], free: &[usize]) -> Result<(usize, Vec<f64>, f64), String> {
    if args.len() > 5 {
        return Err(format!("{}: one argument too many; {USAGE}", args[5]));
    }
    let echo = |a: &str| atsim::error::shorten(a.trim().to_string());
    let generations = match args.get(2) {
        None => 12,
        Some(a) => match a.parse::<usize>() {
            Ok(g) if g <= MAX_GENERATIONS => g,
            _ => {
                return Err(format!(
                    "GENERATIONS = {}: must be a whole number within 0..={MAX_GENERATIONS}",
                    echo(a)
                ))
            }
        },
    };
    let x0 = match args.get(3) {
        Some(list) => {
            let texts: Vec<&str> = list.split(',').map(str::trim).collect();
            let x: Vec<f64> = texts
                .iter()
                .map(|v| v.parse::<f64>())
                .collect::<Result<_, _>>()
                .map_err(|_| format!("X0 = {}: not a list of numbers", echo(list)))?;
            if x.len() != PARAMS.len() {
                return Err(format!(
                    "X0 = {}: needs {} numbers",
                    echo(list),
                    PARAMS.len()
                ));
            }
            for (i, (&(name, lo, hi), &v)) in PARAMS.iter().zip(&x).enumerate() {
                let text = echo(texts[i]);
                if !v.is_finite() {
                    return Err(format!("X0: {name} = {text}: must be a finite number"));
                }
                if free.contains(&i) && !(lo..=hi).contains(&v) {
                    return Err(format!(
                        "X0: {name} = {text}: must lie within its bounds {lo}..={hi} (or be held)"
                    ));
                }
            }
            x
        }
        None => x_of(&Rules::default()),
    };
    let sigma0 = match args.get(4) {
        None => 0.15,
        Some(a) => match a.parse::<f64>() {
            Ok(v) if v > 0.0 && v <= 1.0 => v,
            _ => {
                return Err(format!(
                    "SIGMA0 = {}: must be a number within 0 (excluded)..=1, a fraction of each bound's range",
                    echo(a)
                ))
            }
        },
    };
    Ok((generations, x0, sigma0))
}

/// `sum max(0, |e| - bound)^2` over the cars' city and highway errors.
fn excess(e: &[(f64, f64)], bound: f64) -> f64 {
    let sq = |v: f64| (v.abs() - bound).max(0.0).powi(2);
    e.iter().map(|p| sq(p.0) + sq(p.1)).sum()
}

fn main() {
    let fail = |e: String| -> ! {
        eprintln!("{e}");
        std::process::exit(2);
    };
    let (args, opts) =
        parse_options(&std::env::args().collect::<Vec<_>>()).unwrap_or_else(|e| fail(e));
    let Some(path) = args.get(1) else {
        fail(USAGE.to_string());
    };
    // Every argument is checked before the first (dynamic, slow) drive of the fleet.
    let free = free_constants(&opts).unwrap_or_else(|e| fail(e));
    let (generations, x0, sigma0) = parse_search(&args, &free).unwrap_or_else(|e| fail(e));
    let base = Rules::default();
    let product = opts.product.map(|(a, b)| (a, b, x0[a] * x0[b]));
    let full = |z: &[f64]| -> Vec<f64> {
        let mut x = x0.clone();
        for (k, &i) in free.iter().enumerate() {
            x[i] = z[k];
        }
        if let Some((a, b, p)) = product {
            // Within B's bounds like every fitted constant (the product is then not held).
            x[b] = (p / x[a]).clamp(PARAMS[b].1, PARAMS[b].2);
        }
        x
    };
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| {
        eprintln!("cannot read {path}: {e}");
        std::process::exit(1);
    });
    let (cars, _) = read_test_car_list(&text).unwrap_or_else(|e| {
        eprintln!("{path}: {e}");
        std::process::exit(1);
    });
    // The file's partition: even positions (`FleetCar::index`) fitted, odd held out.
    let even: Vec<&FleetCar> = cars.iter().filter(|c| c.index % 2 == 0).collect();
    let all: Vec<&FleetCar> = cars.iter().collect();
    // The rows driven in the search: the even ones, or every one when the bound sees them all
    // (then the MAE is still over the even ones alone).
    let bound_all = opts.bound.is_some() && opts.bound_all_rows;
    let searched: Vec<&FleetCar> = if bound_all { all.clone() } else { even.clone() };
    // Whether searched row `k` is fitted: every one of `even`; of `all`, the even positions.
    let is_even = |k: usize| !bound_all || all[k].index.is_multiple_of(2);
    let dyn0 = errors(&searched, &base, CycleModel::Dynamic);
    let qs0 = errors(&searched, &base, CycleModel::QuasiStatic);
    let offset: Vec<(f64, f64)> = dyn0
        .iter()
        .zip(&qs0)
        .map(|(d, q)| {
            (
                d.0.zip(q.0).map_or(0.0, |(a, b)| a - b),
                d.1.zip(q.1).map_or(0.0, |(a, b)| a - b),
            )
        })
        .collect();
    report("default rules, searched rows, dynamic", &dyn0);
    // A row that is neither fitted (even) nor in the bound's tail (its start error within
    // `TAIL_MARGIN` of the bound) cannot enter the objective: it is not driven.
    let keep: Vec<usize> = (0..searched.len())
        .filter(|&k| {
            is_even(k)
                || opts.bound.is_some_and(|(b, _)| {
                    let d = dyn0[k];
                    d.0.unwrap_or(0.0).abs().max(d.1.unwrap_or(0.0).abs()) > b - TAIL_MARGIN
                })
        })
        .collect();
    let searched: Vec<&FleetCar> = keep.iter().map(|&k| searched[k]).collect();
    let offset: Vec<(f64, f64)> = keep.iter().map(|&k| offset[k]).collect();
    let fitted: Vec<bool> = keep.iter().map(|&k| is_even(k)).collect();
    println!(
        "searched rows: {} ({} fitted, {} in the bound's tail only)",
        searched.len(),
        fitted.iter().filter(|f| **f).count(),
        fitted.iter().filter(|f| !**f).count()
    );
    // (even city + highway MAE, the bound's penalty) of a candidate, pseudo-dynamic.
    let parts = |z: &[f64]| -> (f64, f64) {
        let e = errors(&searched, &rules_of(&full(z)), CycleModel::QuasiStatic);
        let shifted: Vec<(Option<f64>, Option<f64>)> = e
            .iter()
            .zip(&offset)
            .map(|(p, o)| (p.0.map(|v| v + o.0), p.1.map(|v| v + o.1)))
            .collect();
        let even = || shifted.iter().zip(&fitted).filter(|(_, f)| **f);
        let c = stats(even().filter_map(|(p, _)| p.0));
        let h = stats(even().filter_map(|(p, _)| p.1));
        let penalty = opts.bound.map_or(0.0, |(b, w)| {
            let seen: Vec<(f64, f64)> = shifted
                .iter()
                .map(|p| (p.0.unwrap_or(0.0), p.1.unwrap_or(0.0)))
                .collect();
            w * excess(&seen, b)
        });
        (c.0 + h.0, penalty)
    };
    let objective = |z: &[f64]| -> f64 {
        let (mae, penalty) = parts(z);
        mae + penalty
    };
    let z0: Vec<f64> = free.iter().map(|&i| x0[i]).collect();
    let lower: Vec<f64> = free.iter().map(|&i| PARAMS[i].1).collect();
    let upper: Vec<f64> = free.iter().map(|&i| PARAMS[i].2).collect();
    println!("start objective {:.3}", objective(&z0));
    let z0_copy = z0.clone();
    let mut cma = Cmaes::new(CmaesConfig {
        x0: Some(z0),
        sigma0,
        restarts: false,
        ..CmaesConfig::new(lower, upper)
    })
    .unwrap_or_else(|e| {
        eprintln!("{e}");
        std::process::exit(1);
    });
    for g in 0..generations {
        let zs = cma.ask();
        let f: Vec<f64> = zs.iter().map(|z| objective(z)).collect();
        if let Err(e) = cma.tell(&f) {
            eprintln!("{e}");
            std::process::exit(1);
        }
        if let Some((z, v)) = cma.best() {
            let shown: Vec<String> = full(z).iter().map(|v| format!("{v:.4}")).collect();
            println!("generation {g}: best {v:.3} at [{}]", shown.join(", "));
        }
    }
    let z = cma.best().map_or(z0_copy.as_slice(), |b| b.0);
    let (mae, penalty) = parts(z);
    println!("best: even city + highway MAE {mae:.3} + penalty {penalty:.3} (pseudo-dynamic)");
    let x = full(z);
    for (p, v) in PARAMS.iter().zip(&x) {
        println!("{} = {v:.4}", p.0);
    }
    let p = drive(&all, &rules_of(&x), CycleModel::Dynamic);
    let e = errors_of(&all, &p);
    report("best, all rows, dynamic", &e);
    let half = |parity: usize| -> Errors {
        e.iter()
            .zip(&all)
            .filter(|(_, c)| c.index % 2 == parity)
            .map(|(p, _)| *p)
            .collect()
    };
    report("best, even rows, dynamic", &half(0));
    report("best, odd rows, dynamic", &half(1));
    report_bags(&all, &p);
}

#[cfg(test)]
mod tests {
    //! `cargo test -p atsim --example fleet_fit`.
    use super::*;

    fn args(a: &[&str]) -> Vec<String> {
        std::iter::once("fleet_fit")
            .chain(a.iter().copied())
            .map(String::from)
            .collect()
    }

    fn x0_default() -> String {
        x_of(&Rules::default())
            .iter()
            .map(|v| v.to_string())
            .collect::<Vec<_>>()
            .join(",")
    }

    fn search(a: &[&str]) -> Result<(usize, Vec<f64>, f64), String> {
        let (pos, o) = parse_options(&args(a))?;
        parse_search(&pos, &free_constants(&o)?)
    }

    #[test]
    fn sigma0_and_generations_are_bounded_like_the_flags() {
        let x0 = x0_default();
        // Before: SIGMA0 = 1e300 was accepted (and 0 failed only after the dynamic drive of
        // the fleet); GENERATIONS = 1e300 was not a whole number, -5 ran 0 generations.
        for bad in ["1e300", "0", "-0.1", "inf", "NaN", "1.5"] {
            let e = search(&["f.csv", "3", &x0, bad]).unwrap_err();
            assert_eq!(
                e,
                format!("SIGMA0 = {bad}: must be a number within 0 (excluded)..=1, a fraction of each bound's range")
            );
        }
        assert_eq!(search(&["f.csv", "3", &x0, "0.05"]).unwrap().2, 0.05);
        assert_eq!(search(&["f.csv"]).unwrap().2, 0.15);
        for bad in ["1e300", "-5", "2.5", "10001"] {
            let e = search(&["f.csv", bad]).unwrap_err();
            assert_eq!(
                e,
                format!("GENERATIONS = {bad}: must be a whole number within 0..=10000")
            );
        }
        assert_eq!(search(&["f.csv", "0"]).unwrap().0, 0);
    }

    #[test]
    fn start_values_unknown_flags_and_extra_arguments_are_refused() {
        let x = x_of(&Rules::default());
        let list = |x: &[f64]| {
            x.iter()
                .enumerate()
                .map(|(i, v)| {
                    if i == 2 {
                        "1e300".into()
                    } else {
                        v.to_string()
                    }
                })
                .collect::<Vec<_>>()
                .join(",")
        };
        let e = search(&["f.csv", "3", &list(&x)]).unwrap_err();
        assert_eq!(
            e,
            "X0: accessory_power_w = 1e300: must lie within its bounds 200..=1000 (or be held)"
        );
        // A held constant may start anywhere finite.
        search(&["f.csv", "3", &list(&x), "--hold", "accessory_power_w"]).unwrap();
        let e = search(&["f.csv", "3", "1,2,x"]).unwrap_err();
        assert_eq!(e, "X0 = 1,2,x: not a list of numbers");
        let e = search(&["f.csv", "--sigma0", "1e300"]).unwrap_err();
        assert!(e.starts_with("--sigma0: not a flag (GENERATIONS, X0 and SIGMA0 are positional); usage: fleet_fit"), "{e}");
        let e = search(&["f.csv", "3", &x0_default(), "0.1", "7"]).unwrap_err();
        assert!(e.starts_with("7: one argument too many"), "{e}");
        let e = search(&["f.csv", "--bound", "1e300"]).unwrap_err();
        assert_eq!(
            e,
            "--bound = 1e300: must be a number within 0..=100 (a percentage error)"
        );
        let e = search(&["f.csv", "--bound", "8", "--weight", "-1"]).unwrap_err();
        assert_eq!(
            e,
            "--weight = -1: must be a number within 0..=1000000 (the penalty's weight against the MAE)"
        );
        search(&["f.csv", "--bound", "8", "--weight", "30"]).unwrap();
    }
}
