//! Joint fit of the generic constants of `atsim::spec::Rules` on the even rows of an EPA Test
//! Car List (the odd rows held out; a car's row is its position in the file, `FleetCar::index`,
//! skipped cars counted), by CMA-ES (`atsim::optim`). A developer tool: the constants
//! it finds are written into `Rules::default` by hand, with the figures in `docs/validation.md`.
//!
//! ```text
//! cargo run --release -p atsim --example fleet_fit -- FILE.csv [GENERATIONS [X0,X0,... [SIGMA0]]]
//! ```
//!
//! Each candidate is driven with the quasi-static model (fast); the dynamic model's per-car
//! difference from it, measured once with the default rules, is added to each car's error, so
//! the objective, `MAE_city + MAE_highway` over the even rows, stands for the dynamic model's.
//! The best candidate is then driven with the dynamic model on every car and its figures are
//! printed for all, even and odd rows (MAE, bias, worst car and the bias-free MAE). The search
//! starts from `Rules::default` or from the comma-separated values given, in the order of
//! `PARAMS`, with the initial step SIGMA0 (a fraction of each bound's range, 0.15 unless given;
//! smaller near an optimum). With 0 generations the start values are driven (to check rounded
//! values).

use atsim::fleet::{error_pct, predict_with, read_test_car_list, FleetCar, Predicted};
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

fn errors(cars: &[&FleetCar], rules: &Rules, model: CycleModel) -> Errors {
    cars.par_iter()
        .map(|c| match predict_with(&c.spec, rules, model) {
            Ok(Predicted {
                city_mpg,
                highway_mpg,
                ..
            }) => (
                error_pct(city_mpg, c.measured.city_mpg),
                error_pct(highway_mpg, c.measured.highway_mpg),
            ),
            Err(_) => (Some(100.0), Some(100.0)),
        })
        .collect()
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

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let Some(path) = args.get(1) else {
        eprintln!("usage: fleet_fit FILE.csv [GENERATIONS [X0,X0,... [SIGMA0]]]");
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
    let dyn0 = errors(&even, &base, CycleModel::Dynamic);
    let qs0 = errors(&even, &base, CycleModel::QuasiStatic);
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
    report("default rules, even rows, dynamic", &dyn0);
    let objective = |x: &[f64]| -> f64 {
        let e = errors(&even, &rules_of(x), CycleModel::QuasiStatic);
        let c = stats(
            e.iter()
                .zip(&offset)
                .filter_map(|(p, o)| p.0.map(|v| v + o.0)),
        );
        let h = stats(
            e.iter()
                .zip(&offset)
                .filter_map(|(p, o)| p.1.map(|v| v + o.1)),
        );
        c.0 + h.0
    };
    let (lower, upper): (Vec<f64>, Vec<f64>) = PARAMS.iter().map(|p| (p.1, p.2)).unzip();
    println!("start objective {:.3}", objective(&x0));
    let x0_copy = x0.clone();
    let mut cma = Cmaes::new(CmaesConfig {
        x0: Some(x0),
        sigma0,
        restarts: false,
        ..CmaesConfig::new(lower, upper)
    })
    .unwrap_or_else(|e| {
        eprintln!("{e}");
        std::process::exit(1);
    });
    for g in 0..generations {
        let xs = cma.ask();
        let f: Vec<f64> = xs.iter().map(|x| objective(x)).collect();
        if let Err(e) = cma.tell(&f) {
            eprintln!("{e}");
            std::process::exit(1);
        }
        if let Some((x, v)) = cma.best() {
            let shown: Vec<String> = x.iter().map(|v| format!("{v:.4}")).collect();
            println!("generation {g}: best {v:.3} at [{}]", shown.join(", "));
        }
    }
    let x = cma.best().map_or(x0_copy.as_slice(), |b| b.0);
    for (p, v) in PARAMS.iter().zip(x) {
        println!("{} = {v:.4}", p.0);
    }
    let e = errors(&all, &rules_of(x), CycleModel::Dynamic);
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
}
