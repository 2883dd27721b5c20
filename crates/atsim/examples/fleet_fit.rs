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

fn param_index(name: &str) -> usize {
    PARAMS.iter().position(|p| p.0 == name).unwrap_or_else(|| {
        let names: Vec<&str> = PARAMS.iter().map(|p| p.0).collect();
        eprintln!(
            "{name}: not a fitted constant (one of {})",
            names.join(", ")
        );
        std::process::exit(2);
    })
}

/// Splits the flags off the positional arguments.
fn parse_options(args: &[String]) -> (Vec<String>, Options) {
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
    let value = |it: &mut std::slice::Iter<String>, flag: &str| -> String {
        it.next().cloned().unwrap_or_else(|| {
            eprintln!("{flag}: needs a value");
            std::process::exit(2);
        })
    };
    let number = |v: &str, flag: &str| -> f64 {
        match v.parse::<f64>() {
            Ok(x) if x.is_finite() && x >= 0.0 => x,
            _ => {
                eprintln!("{flag} = {v}: not a number >= 0");
                std::process::exit(2);
            }
        }
    };
    while let Some(a) = it.next() {
        match a.as_str() {
            "--bound" => o.bound = Some((number(&value(&mut it, a), a), 0.0)),
            "--weight" => weight = Some(number(&value(&mut it, a), a)),
            "--bound-rows" => {
                bound_rows_given = true;
                match value(&mut it, a).as_str() {
                    "even" => o.bound_all_rows = false,
                    "all" => o.bound_all_rows = true,
                    v => {
                        eprintln!("--bound-rows = {v}: must be even or all");
                        std::process::exit(2);
                    }
                }
            }
            "--hold" => o.hold.extend(value(&mut it, a).split(',').map(param_index)),
            "--hold-product" => {
                let v = value(&mut it, a);
                let Some((x, y)) = v.split_once('*') else {
                    eprintln!("--hold-product = {v}: must be A*B");
                    std::process::exit(2);
                };
                let (x, y) = (param_index(x.trim()), param_index(y.trim()));
                if x == y {
                    eprintln!("--hold-product = {v}: needs two different constants");
                    std::process::exit(2);
                }
                o.product = Some((x, y));
            }
            _ => pos.push(a.clone()),
        }
    }
    match o.bound.as_mut() {
        Some(b) => b.1 = weight.unwrap_or(1.0),
        None => {
            // Options of the bound without the bound would be silently ignored.
            if let Some(w) = weight {
                eprintln!("--weight = {w}: weights the bound's penalty; give --bound PCT too");
                std::process::exit(2);
            }
            if bound_rows_given {
                eprintln!("--bound-rows: says which rows the bound sees; give --bound PCT too");
                std::process::exit(2);
            }
        }
    }
    (pos, o)
}

/// `sum max(0, |e| - bound)^2` over the cars' city and highway errors.
fn excess(e: &[(f64, f64)], bound: f64) -> f64 {
    let sq = |v: f64| (v.abs() - bound).max(0.0).powi(2);
    e.iter().map(|p| sq(p.0) + sq(p.1)).sum()
}

fn main() {
    let (args, opts) = parse_options(&std::env::args().collect::<Vec<_>>());
    let Some(path) = args.get(1) else {
        eprintln!("usage: fleet_fit FILE.csv [GENERATIONS [X0,X0,... [SIGMA0]]] [--bound PCT] [--weight W] [--bound-rows even|all] [--hold NAME,...] [--hold-product A*B]");
        std::process::exit(2);
    };
    // Every argument is checked before the first (dynamic, slow) drive of the fleet.
    let number = |i: usize, name: &str, default: f64| -> f64 {
        args.get(i).map_or(default, |a| {
            a.parse().unwrap_or_else(|_| {
                eprintln!("{name} = {a}: not a number");
                std::process::exit(2);
            })
        })
    };
    let generations = number(2, "GENERATIONS", 12.0) as usize;
    let sigma0 = number(4, "SIGMA0", 0.15);
    let base = Rules::default();
    let x0 = match args.get(3) {
        Some(list) => {
            let x: Vec<f64> = list
                .split(',')
                .filter_map(|v| v.trim().parse().ok())
                .collect();
            if x.len() != PARAMS.len() {
                eprintln!("X0 = {list}: needs {} numbers", PARAMS.len());
                std::process::exit(2);
            }
            x
        }
        None => x_of(&base),
    };
    // The searched constants: all but the held ones and the derived one of a held product.
    let free: Vec<usize> = (0..PARAMS.len())
        .filter(|i| !opts.hold.contains(i) && opts.product.is_none_or(|p| p.1 != *i))
        .collect();
    if free.is_empty() {
        eprintln!("--hold: every constant held, nothing to fit");
        std::process::exit(2);
    }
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
