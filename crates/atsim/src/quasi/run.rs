//! The quasi-static cycle run: one [`QuasiCar::step`] per interval of the cycle's points, one
//! sample per point to the sink, and the run's books (energy audit, distance, shifts, the time
//! the car could not follow the trace, the phases' fuel) closed at the end.
//!
//! Per interval `[t_k, t_k+1]` of length `h`, at the interval's mean speed `v_m`:
//! `W_e += T_e w_e h`, `E_conv += (T_p w_e - T_t w_t) h`, `E_road += P_road h`,
//! `E_brake += T_b / r v_m h`, `E_acc += T_acc w_e h`, `E_trans += (T_pl w_e + T_tl w_t) h`,
//! `E_kin += P_inertia h`, `s += v_m h`, and on a step full throttle misses
//! `W_ts += ((T_demand - T_e) w_e + T_t,short w_t) h` (the trace's shortfall); the residual `W_e + W_ts - sum(E)`
//! closes the audit ([`EnergyAudit::close`]).

use super::{QuasiCar, QuasiPoint};
use crate::analysis::EnergyAudit;
use crate::scenario::cycle::Cycle;
use crate::simulation::{
    Flow, FuelSummary, PhaseFuel, RunResult, Sample, ShiftEvent, SimError, Sink, TraceMetrics,
};
use crate::solver::SolverStats;
use crate::units::rad_s_to_rpm;

/// Runs `cycle` on `car` with the quasi-static model (module docs): one step per interval of
/// the cycle's points, one sample per point to `rec`. `duration_s` shortens the cycle.
pub fn simulate_cycle_quasi_static<R: Sink + ?Sized>(
    car: &QuasiCar,
    cycle: &Cycle,
    duration_s: Option<f64>,
    rec: &mut R,
) -> Result<RunResult, SimError> {
    let t = &cycle.time_s;
    let v = &cycle.speed_mps;
    let t_end = match duration_s {
        Some(d) => {
            crate::error::positive("duration_s", d)?;
            (t[0] + d).min(t[t.len() - 1])
        }
        None => t[t.len() - 1],
    };
    let n = t.partition_point(|&x| x < t_end).min(t.len() - 1);
    let grade = |k: usize| cycle.grade_pct.as_ref().map_or(0.0, |g| g[k]);
    let mut s = car.initial_state();
    let mut books = Books::default();
    // The last sample, apart from the books: the sink sees it, and a reference into the
    // books would make them escape (every field stored and reloaded around each call).
    let mut last = Sample::default();
    rec.begin(n + 1);
    // Where the sink stopped the run, if it did.
    let mut stop_s: Option<f64> = None;
    for k in 0..n {
        let (t0, t1) = (t[k], t[k + 1].min(t_end));
        let h = t1 - t0;
        if h <= 0.0 {
            continue;
        }
        // The step's end speed, interpolated when the duration cuts it.
        let v1 = v[k] + (v[k + 1] - v[k]) * h / (t[k + 1] - t[k]);
        let gr = 0.5 * (grade(k) + grade(k + 1));
        books.mark_phases(cycle, t0, s.fuel_g);
        let (p, shifted) = car.step(&mut s, t0, h, v[k], v1, gr);
        let vm = 0.5 * (v[k] + v1);
        if let Some((from, to)) = shifted {
            books.shifts += 1;
            rec.shift(&ShiftEvent {
                time_s: t0,
                from_gear: from,
                to_gear: to,
                vehicle_speed_mps: vm,
                throttle_pct: p.throttle_pct,
                ..ShiftEvent::default()
            })?;
        }
        books.account(car, &p, t0, t1, vm);
        books.max_v = books.max_v.max(v1).max(v[k]);
        let at = (t0, h, gr, s.gear);
        write_sample(&mut last, &p, at, (v[k], v1, vm), books.distance, s.fuel_g);
        if matches!(rec.sample(&last)?, Flow::Stop) {
            stop_s = Some(t0);
            break;
        }
    }
    books.mark_phases(cycle, t_end, s.fuel_g);
    let v_end = v[n.min(v.len() - 1)];
    last.time_s = t_end;
    last.vehicle_speed_mps = v_end;
    last.vehicle_speed_kmh = v_end * 3.6;
    last.distance_m = books.distance;
    last.fuel_g = s.fuel_g;
    if stop_s.is_none() {
        rec.sample(&last)?;
    }
    let trace_distance = (duration_s.is_none()).then(|| cycle.stats().distance_m);
    let (energy, fuel, trace) = books.close(car, cycle, s.fuel_g, trace_distance);
    Ok(RunResult {
        duration_s: stop_s.unwrap_or(t_end) - t[0].min(0.0),
        stopped: stop_s.is_some(),
        final_speed_mps: v_end,
        max_speed_mps: books.max_v,
        max_engine_speed_rpm: books.max_rpm,
        distance_m: books.distance,
        shift_count: books.shifts,
        final_gear: s.gear,
        samples: n + 1,
        solver: SolverStats {
            steps: n as u64,
            rejected: 0,
            rhs_evals: 0,
        },
        energy,
        trace: Some(trace),
        fuel,
    })
}

/// Writes the sample of the interval that starts at `t0` (length `h`, grade `gr`, the speeds
/// at its ends and its mean `(v0, v1, vm)`) at the point `p` into `l`, in place: every field
/// a quasi-static sample has (the others stay at their defaults). `distance_m` and `fuel_g`
/// are the totals at the interval's end (after [`Books::account`]); the sample has those at
/// `t0`.
#[inline(always)]
fn write_sample(
    l: &mut Sample,
    p: &QuasiPoint,
    (t0, h, gr, gear): (f64, f64, f64, usize),
    (v0, v1, vm): (f64, f64, f64),
    distance_m: f64,
    fuel_g: f64,
) {
    l.time_s = t0;
    l.throttle_pct = p.throttle_pct;
    l.brake_nm = p.brake_nm;
    l.grade_pct = gr;
    l.gear = gear;
    l.engine_speed_rpm = rad_s_to_rpm(p.engine_speed_rad_s);
    l.engine_torque_nm = p.engine_torque_nm;
    l.impeller_torque_nm = p.pump_nm;
    l.turbine_speed_rpm = rad_s_to_rpm(p.turbine_speed_rad_s);
    l.turbine_torque_nm = p.turbine_nm;
    l.speed_ratio = p.speed_ratio;
    l.traction_torque_nm = p.wheel_nm + p.brake_nm;
    l.vehicle_speed_mps = v0;
    l.vehicle_speed_kmh = v0 * 3.6;
    l.acceleration_mps2 = (v1 - v0) / h;
    l.distance_m = distance_m - vm * h;
    l.fuel_rate_gps = p.fuel_rate_gps;
    l.fuel_g = fuel_g - p.fuel_rate_gps * h;
    l.lockup_torque_nm = if p.locked { p.pump_nm } else { 0.0 };
    l.lockup_locked = p.locked;
}

/// What a quasi-static run accumulates besides the car's state.
#[derive(Default)]
struct Books {
    audit: EnergyAudit,
    shifts: usize,
    distance: f64,
    max_v: f64,
    max_rpm: f64,
    /// Time the car could not follow the trace, s, and its intervals `[t0, t1, 1]`.
    missed_s: f64,
    outside: Vec<[f64; 3]>,
    /// `(time, fuel g, distance m)` at the cycle's phase boundaries.
    phase_marks: Vec<(f64, f64, f64)>,
}

impl Books {
    /// Marks the fuel and distance at `t` if a phase of the cycle starts or ends there.
    #[inline(always)]
    fn mark_phases(&mut self, cycle: &Cycle, t: f64, fuel_g: f64) {
        for ph in &cycle.phases {
            if (ph.start_s - t).abs() < 1e-6 || (ph.end_s - t).abs() < 1e-6 {
                self.phase_marks.push((t, fuel_g, self.distance));
            }
        }
    }

    /// Books the interval `[t0, t1]` at the point `p` and the mean speed `vm` (module docs).
    #[inline(always)]
    fn account(&mut self, car: &QuasiCar, p: &QuasiPoint, t0: f64, t1: f64, vm: f64) {
        let h = t1 - t0;
        let w_e = p.engine_speed_rad_s;
        if p.missed {
            self.missed_s += h;
            self.audit.trace_shortfall_j += ((p.engine_demand_nm - p.engine_torque_nm) * w_e
                + p.turbine_shortfall_nm * p.turbine_speed_rad_s)
                * h;
            match self.outside.last_mut() {
                Some(o) if (o[1] - t0).abs() < 1e-9 => o[1] = t1,
                _ => self.outside.push([t0, t1, 1.0]),
            }
        }
        let r = car.vehicle.params.wheel_radius_m;
        let a = &mut self.audit;
        a.engine_work_j += p.engine_torque_nm * w_e * h;
        a.converter_loss_j += (p.pump_nm * w_e - p.turbine_nm * p.turbine_speed_rad_s) * h;
        a.road_load_j += p.road_w * h;
        a.brake_j += p.brake_nm / r * vm * h;
        a.accessory_j += p.accessory_nm * w_e * h;
        a.transmission_j += (p.pump_loss_nm * w_e + p.turbine_loss_nm * p.turbine_speed_rad_s) * h;
        a.kinetic_j += p.inertia_w * h;
        self.distance += vm * h;
        self.max_rpm = self.max_rpm.max(rad_s_to_rpm(w_e));
    }

    /// Closes the audit ([`EnergyAudit::close`]), the fuel summary with the phases' fuel, and
    /// the trace metrics. `trace_distance_m` is the whole trace's distance when the whole cycle
    /// ran (the distance error is against it).
    fn close(
        &mut self,
        car: &QuasiCar,
        cycle: &Cycle,
        fuel_g: f64,
        trace_distance_m: Option<f64>,
    ) -> (EnergyAudit, Option<FuelSummary>, TraceMetrics) {
        let fuel_params = car.config.engine.fuel.as_ref();
        let mut audit = self.audit;
        if let Some(f) = fuel_params {
            audit.fuel_energy_j = fuel_g / 1000.0 * f.lower_heating_value_mj_per_kg * 1e6;
        }
        let audit = audit.close();
        let fuel = fuel_params.map(|f| {
            let mut fs = FuelSummary::new(f, fuel_g, self.distance, audit.engine_work_j);
            let marks = &self.phase_marks;
            let mark = |t: f64| marks.iter().find(|m| (m.0 - t).abs() < 1e-6).copied();
            for ph in &cycle.phases {
                if let (Some(a), Some(b)) = (mark(ph.start_s), mark(ph.end_s)) {
                    fs.phases
                        .push(PhaseFuel::new(f, ph.name.to_string(), b.1 - a.1, b.2 - a.2));
                }
            }
            fs.weigh_ftp75(f);
            fs
        });
        let trace = TraceMetrics {
            speed_rmse_kmh: 0.0,
            max_deviation_kmh: 0.0,
            max_deviation_time_s: 0.0,
            distance_error_m: trace_distance_m.map_or(0.0, |d| self.distance - d),
            distance_error_rel: 0.0,
            time_outside_band_s: self.missed_s,
            time_outside_band_full_throttle_s: self.missed_s,
            outside_band: std::mem::take(&mut self.outside),
        };
        (audit, fuel, trace)
    }
}
