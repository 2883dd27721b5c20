//! Where the time and the energy of FTP-75 bag 2 go, for every car of an EPA Test Car List
//! built by `atsim::spec` (branch fleetC's table in `docs/validation.md`).
//!
//! Each car is driven warm through UDDS (bag 2 is its part from 505 s on, hot-stabilised) with
//! the dynamic model (samples every 0.1 s) or the quasi-static one (`--quasi`, every 1 s step).
//! Every sample of bag 2 is counted as one of: idle (at a stop), drive (throttle open), overrun
//! in cut-off (throttle closed, no fuel) or overrun fuelled (throttle closed, fuel: the engine
//! below the re-entry speed). Printed: the fleet means of those time shares, and for the car
//! whose row matches `MODEL` (default CX-30) how the energy of its closed-throttle
//! decelerations is spent: brakes `T_brake v / r_w`, the engine's own drag `-T_e w_e`
//! (friction, pumping, accessories), converter slip `T_b w_e - T_t w_t + T_lu (w_e - w_t)`, and
//! the rest (road load, transmission losses), all integrated over the samples.
//!
//! ```text
//! cargo run --release -p atsim --example decel_audit -- FILE.csv [--quasi] [--cutoff RPM] [MODEL]
//! ```
//!
//! `--cutoff RPM` sets every car's fuel cut-off re-entry speed (`cutoff_min_speed_rpm`; the
//! spec's rule is 1000 rpm).

use atsim::fleet::read_test_car_list;
use atsim::quasi::{simulate_cycle_quasi_static, QuasiCar};
use atsim::scenario::cycle::Cycle;
use atsim::simulation::{simulate_cycle, Model, Recorder, RunOptions, Sample};
use atsim::units::rpm_to_rad_s;

type Error = Box<dyn std::error::Error>;

const USAGE: &str = "usage: decel_audit FILE.csv [--quasi] [--cutoff RPM] [MODEL]";

const BAG2_START_S: f64 = 505.0;

/// Bag-2 time shares and the energy split of the closed-throttle decelerations.
#[derive(Default)]
struct Audit {
    r_w: f64,
    last_t: Option<f64>,
    idle_s: f64,
    drive_s: f64,
    cut_s: f64,
    fuelled_s: f64,
    kinetic_j: f64,
    brake_j: f64,
    engine_j: f64,
    slip_j: f64,
    locked_s: f64,
    fuel_g: f64,
    /// Fuelled overrun by engine speed (100 rpm bins from 500) and by gear, s.
    fuelled_rpm_s: [f64; 12],
    fuelled_gear_s: [f64; 11],
    fuelled_open_s: f64,
}

impl Recorder for Audit {
    fn sample(&mut self, s: &Sample) {
        let dt = match self.last_t {
            Some(t0) => s.time_s - t0,
            None => 0.0,
        };
        self.last_t = Some(s.time_s);
        if s.time_s <= BAG2_START_S || dt <= 0.0 {
            return;
        }
        self.fuel_g += s.fuel_rate_gps * dt;
        let v = s.vehicle_speed_mps;
        if v < 0.05 {
            self.idle_s += dt;
            return;
        }
        if s.throttle_pct > 0.0 {
            self.drive_s += dt;
            return;
        }
        if s.fuel_rate_gps > 0.0 {
            self.fuelled_s += dt;
            let b = ((s.engine_speed_rpm - 500.0) / 100.0).clamp(0.0, 11.0) as usize;
            self.fuelled_rpm_s[b] += dt;
            self.fuelled_gear_s[s.gear.min(10)] += dt;
            if !s.lockup_locked {
                self.fuelled_open_s += dt;
            }
        } else {
            self.cut_s += dt;
        }
        if s.acceleration_mps2 < 0.0 {
            let w_e = rpm_to_rad_s(s.engine_speed_rpm);
            let w_t = rpm_to_rad_s(s.turbine_speed_rpm);
            self.kinetic_j += -s.acceleration_mps2 * v * dt; // per kg; scaled by the mass below
            self.brake_j += s.brake_nm * v / self.r_w * dt;
            self.engine_j += (-s.engine_torque_nm * w_e).max(0.0) * dt;
            self.slip_j += (s.impeller_torque_nm * w_e - s.turbine_torque_nm * w_t
                + s.lockup_torque_nm * (w_e - w_t))
                * dt;
            if s.lockup_locked {
                self.locked_s += dt;
            }
        }
    }
}

fn main() -> Result<(), Error> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let path = args.first().ok_or(USAGE)?;
    let (mut quasi, mut cutoff, mut pick) = (false, None, "CX-30".to_string());
    let mut rest = args.iter().skip(1);
    while let Some(a) = rest.next() {
        match a.as_str() {
            "--quasi" => quasi = true,
            "--cutoff" => {
                let v: f64 = rest.next().ok_or(USAGE)?.parse()?;
                cutoff = Some(v);
            }
            _ => pick = a.clone(),
        }
    }
    let (cars, _) = read_test_car_list(&std::fs::read_to_string(path)?)?;
    let udds = Cycle::builtin("udds").ok_or("no cycle udds")?;
    let (mut n, mut idle, mut drive, mut cut, mut fuelled) = (0.0, 0.0, 0.0, 0.0, 0.0);
    let mut shown = false;
    for car in &cars {
        let mut c = atsim::spec::build(&car.spec)?.config;
        if let Some(t) = c.engine.thermal.as_mut() {
            t.initial_temp_c = t.warm_temp_c;
        }
        if let (Some(f), Some(n)) = (c.engine.fuel.as_mut(), cutoff) {
            f.cutoff_min_speed_rpm = n;
        }
        let mut a = Audit {
            r_w: c.vehicle.wheel_radius_m,
            ..Audit::default()
        };
        let mass = c.vehicle.mass_kg;
        if quasi {
            simulate_cycle_quasi_static(&QuasiCar::new(&c)?, &udds, None, &mut a)?;
        } else {
            let opts = RunOptions {
                sample_period_s: 0.1,
                duration_s: None,
            };
            simulate_cycle(&Model::new(c)?, &udds, &opts, &mut a)?;
        }
        let total = a.idle_s + a.drive_s + a.cut_s + a.fuelled_s;
        n += 1.0;
        idle += a.idle_s / total;
        drive += a.drive_s / total;
        cut += a.cut_s / total;
        fuelled += a.fuelled_s / total;
        if !shown && car.model.contains(&pick) {
            shown = true;
            let ke = a.kinetic_j * mass;
            let pct = |x: f64| 100.0 * x / ke;
            println!(
                "{} {} ({}), bag 2: idle {:.0} s, drive {:.0} s, overrun cut-off {:.0} s, overrun fuelled {:.0} s; fuel {:.1} g",
                car.make, car.model, car.test_vehicle_id, a.idle_s, a.drive_s, a.cut_s, a.fuelled_s, a.fuel_g
            );
            println!(
                "  closed-throttle decelerations: kinetic energy given up {:.0} kJ: brakes {:.1} %, engine drag {:.1} %, converter slip {:.1} %, road load and the rest {:.1} %; locked {:.0} s",
                ke / 1e3,
                pct(a.brake_j),
                pct(a.engine_j),
                pct(a.slip_j),
                100.0 - pct(a.brake_j) - pct(a.engine_j) - pct(a.slip_j),
                a.locked_s
            );
            println!(
                "  fuelled overrun by engine speed (s, 100 rpm bins from 500): {:.0?}; by gear: {:.0?}; converter open {:.0} s",
                a.fuelled_rpm_s, a.fuelled_gear_s, a.fuelled_open_s
            );
        }
    }
    println!(
        "fleet mean of {n} cars, share of bag 2 time: idle {:.1} %, drive {:.1} %, overrun cut-off {:.1} %, overrun fuelled {:.1} %",
        100.0 * idle / n,
        100.0 * drive / n,
        100.0 * cut / n,
        100.0 * fuelled / n
    );
    Ok(())
}
