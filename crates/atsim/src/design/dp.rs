//! Least-fuel gear sequence over a drive cycle by dynamic programming: a lower bound for the fuel
//! of any shift schedule on that cycle, under stated drivability limits.
//!
//! # The representation (quasi-static, backward)
//!
//! The cycle is resampled (linearly) onto a uniform grid `t_k = t_0 + k h` (`h = step_s`,
//! default 1 s; the last step ends at the cycle's end). Step `k` is the interval
//! `[t_k, t_k+1]`, driven in one gear. Its speed, acceleration and grade are
//!
//! ```text
//! v_k = (v(t_k) + v(t_k+1)) / 2         mean speed of the step
//! a_k = (v(t_k+1) - v(t_k)) / dt_k      forward difference over the step
//!                                       (= central difference at the step's midpoint)
//! ```
//!
//! so that `sum v_k dt_k` is the trace's (trapezoidal) distance and the kinetic energy changes
//! exactly as the trace's. Each cell `(k, g)` is the operating point of the one quasi-static
//! car, [`QuasiCar::point`] (see [`crate::quasi`] for its equations: road load, inertias, the
//! converter's steady state, the losses, closed throttle and brakes, idle at standstill), with
//! the engine warm:
//!
//! - **Lock-up** when the car's lock-up schedule could hold the clutch: `g >= min_gear`,
//!   `v_k > engage_speed_mps[g-1]`, the throttle needed stays at or below `max_throttle_pct` and
//!   the car is not braking.
//! - **Converter** otherwise, its steady state solved by the quasi-static model's one solver;
//!   when braking, the closed-throttle engine where it balances the pump.
//! - **Standstill** (`v = 0` at both ends of the step): the engine idles against the stalled
//!   converter; every gear is allowed and costs the same.
//!
//! Fuel of step `k` in gear `g`: `m_f'(k, g) dt_k`.
//!
//! # Limits
//!
//! A cell `(k, g)` is infeasible when the engine speed is below `min_engine_speed_rpm` (not in 1st
//! gear, which may always slip the converter at low speed, nor at standstill), above
//! `max_engine_speed_rpm` (default: the controller's overspeed limit,
//! [`crate::control::shift::overspeed_limit_rpm`]), or when `T_e > (1 - reserve_pct/100) T_wot(n_e)`. Its violation is the
//! relative excess summed over the three rules. Where no gear is feasible the gear with the
//! least violation ("most reserve") is allowed; every step driven in a gear that is not
//! feasible counts as `infeasible_s`. A `min_engine_speed_rpm` at or above the highest speed is
//! refused (every gear above 1st would be infeasible), as is a `shift_penalty_g` above
//! [`MAX_SHIFT_PENALTY_G`].
//!
//! # The dynamic programme
//!
//! State `(g, d)`: gear and steps spent in it since the last shift, capped at
//! `D = ceil(min_dwell_s / h)`. The initial gear is free and counts as established (`d = D`).
//!
//! ```text
//! J_k+1(g, min(d+1, D)) <- J_k(g, d) + c(k+1, g)                     stay
//! J_k+1(g', 1)          <- J_k(g, D) + c(k+1, g') + shift_penalty_g  shift, g' != g
//!                                                 (|g' - g| = 1 with single_steps)
//! c(k, g) = m_f'(k, g) dt_k  (+ 1e6 g (1 + violation) if the cell is infeasible and not the fallback)
//! ```
//!
//! The optimum minimises `fuel + shift_penalty_g * shifts` (the objective) exactly over all gear
//! sequences on the grid that keep every gear at least `D` steps; with `shift_penalty_g = 0`
//! (the default) its fuel is at most the fuel of any such sequence evaluated on the same
//! representation ([`evaluate_gears`], [`schedule_gears`] for a shift map). The costs are
//! precomputed per cell; the stage loop works in two preallocated cost buffers and one
//! back-pointer table and allocates nothing.
//!
//! # What the bound leaves out
//!
//! It is a bound for *this* representation: no shift transients (torque phase, inertia phase,
//! engine-speed jumps), no lock-up ramps or the delay after a shift, no converter dynamics, a
//! perfect driver, and the engine's inertia taken as if locked. A forward simulation of the
//! optimal gear trace ([`crate::simulation::simulate_cycle_with_gears`]), with the engine
//! started warm as the cells are ([`super::warm_engine`]), shows how much of it is reachable. A
//! cold start is not in it (it would cost the same in every gear sequence to first order).

use serde::{Deserialize, Serialize};

use crate::config::VehicleConfig;
use crate::control::shift::{Line, ShiftParams};
use crate::error::{non_negative, positive, ParamError};
use crate::powertrain::torque_converter::ConverterHints;
use crate::quasi::{QuasiCar, QuasiPoint};
use crate::scenario::cycle::Cycle;
use crate::scenario::{Interpolation, Signal};
use crate::table::Hint2d;
use crate::units::rad_s_to_rpm;

/// Cost added for a step in an infeasible cell, g (times `1 + violation`).
pub const INFEASIBLE_COST_G: f64 = 1e6;

/// Options of the dynamic programme.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DpOptions {
    /// Grid step `h`, s.
    pub step_s: f64,
    /// Least time in a gear before the next shift, s (rounded up to whole steps).
    pub min_dwell_s: f64,
    /// Torque reserve kept below full load, % of the full-load torque.
    pub reserve_pct: f64,
    /// Lowest engine speed when moving in gears above 1st, rpm.
    pub min_engine_speed_rpm: f64,
    /// Highest engine speed, rpm (none: the controller's overspeed limit `n_lim`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_engine_speed_rpm: Option<f64>,
    /// Fuel-equivalent cost of one shift, g.
    pub shift_penalty_g: f64,
    /// Allow only shifts by one gear per step.
    pub single_steps: bool,
}

/// The largest `shift_penalty_g`, g: 10 kg of fuel per shift (any penalty above the fuel of a
/// whole cycle already gives the plan with the fewest shifts).
pub const MAX_SHIFT_PENALTY_G: f64 = 1e4;

impl Default for DpOptions {
    fn default() -> Self {
        DpOptions {
            step_s: 1.0,
            min_dwell_s: 3.0,
            reserve_pct: 10.0,
            min_engine_speed_rpm: 1000.0,
            max_engine_speed_rpm: None,
            shift_penalty_g: 0.0,
            single_steps: false,
        }
    }
}

/// Finest grid step, s.
pub const MIN_STEP_S: f64 = 1e-3;
/// Coarsest grid step, s.
pub const MAX_STEP_S: f64 = 60.0;

impl DpOptions {
    /// Checks every rule; errors name the field.
    pub fn validate(&self) -> Result<(), ParamError> {
        positive("step_s", self.step_s)?;
        crate::error::within(
            "step_s",
            self.step_s,
            MIN_STEP_S,
            MAX_STEP_S,
            "a grid step in s: the cycles' own 1 s, finer for detail",
        )?;
        non_negative("min_dwell_s", self.min_dwell_s)?;
        if self.min_dwell_s / self.step_s > 1e6 {
            return Err(ParamError::new(
                "min_dwell_s",
                self.min_dwell_s,
                "must be at most 1e6 grid steps",
            ));
        }
        non_negative("reserve_pct", self.reserve_pct)?;
        if self.reserve_pct >= 100.0 {
            return Err(ParamError::new(
                "reserve_pct",
                self.reserve_pct,
                "must lie within 0..100 % (exclusive of 100)",
            ));
        }
        non_negative("min_engine_speed_rpm", self.min_engine_speed_rpm)?;
        if let Some(m) = self.max_engine_speed_rpm {
            positive("max_engine_speed_rpm", m)?;
            if m <= self.min_engine_speed_rpm {
                return Err(ParamError::new(
                    "max_engine_speed_rpm",
                    m,
                    format!(
                        "must be greater than min_engine_speed_rpm ({})",
                        self.min_engine_speed_rpm
                    ),
                ));
            }
        }
        non_negative("shift_penalty_g", self.shift_penalty_g)?;
        if self.shift_penalty_g > MAX_SHIFT_PENALTY_G {
            return Err(ParamError::new(
                "shift_penalty_g",
                self.shift_penalty_g,
                format!(
                    "must be at most {MAX_SHIFT_PENALTY_G} g (10 kg of fuel per shift; any larger penalty gives the plan with the fewest shifts)"
                ),
            ));
        }
        Ok(())
    }

    /// `D`: the minimum dwell in whole steps (at least 1).
    pub fn dwell_steps(&self) -> usize {
        ((self.min_dwell_s / self.step_s - 1e-9).ceil().max(1.0)) as usize
    }
}

/// The engine's operating point in one gear during one step.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Cell {
    /// Engine speed, rpm.
    pub engine_speed_rpm: f64,
    /// Engine torque demanded (closed-throttle torque when braking), N m.
    pub engine_torque_nm: f64,
    /// Driver's throttle (the torque map inverted), %.
    pub throttle_pct: f64,
    /// Fuel rate, g/s.
    pub fuel_rate_gps: f64,
    /// Lock-up clutch engaged.
    pub locked: bool,
    /// Within every limit.
    pub feasible: bool,
    /// Not feasible, but the gear with the least violation at a step where no gear is feasible.
    pub fallback: bool,
    /// Relative excess over the limits (0 when feasible).
    pub violation: f64,
}

/// The cycle on the DP's grid with every gear's operating point: what the optimiser and the
/// evaluators work on.
#[derive(Debug, Clone)]
pub struct Problem {
    /// Grid points, s (one more than steps).
    grid_s: Vec<f64>,
    /// Step durations, s.
    dt_s: Vec<f64>,
    /// Mean speed per step, m/s.
    speed_mps: Vec<f64>,
    /// Forward-difference acceleration per step, m/s^2.
    accel_mps2: Vec<f64>,
    gears: usize,
    /// Row-major `[k * gears + (g - 1)]`.
    cells: Vec<Cell>,
    options: DpOptions,
    max_engine_speed_rpm: f64,
    density_kg_per_l: f64,
}

/// The DP's limits on a cell of the one quasi-static car.
struct Limits {
    min_rpm: f64,
    max_rpm: f64,
    reserve: f64,
}

/// The operating point in gear `g` at mean speed `v`, acceleration `a`, grade `grade_pct`
/// (module docs): the lock-up clutch where the schedule could hold it and the car is driving,
/// else the converter.
#[allow(clippy::too_many_arguments)]
fn cell(
    car: &QuasiCar,
    lim: &Limits,
    v: f64,
    a: f64,
    grade_pct: f64,
    g: usize,
    h: &mut ConverterHints,
    mh: &mut Hint2d,
) -> Cell {
    if let Some(l) = &car.config().lockup {
        if g >= l.min_gear && v > l.engage_speed_mps[g - 1] {
            let p = car.point(g, v, a, grade_pct, true, None, h, mh);
            if p.locked && p.brake_nm <= 0.0 && p.throttle_pct <= l.max_throttle_pct {
                return finish(car, lim, g, &p);
            }
        }
    }
    let p = car.point(g, v, a, grade_pct, false, None, h, mh);
    finish(car, lim, g, &p)
}

/// The cell of point `p` in gear `g` with its feasibility.
fn finish(car: &QuasiCar, lim: &Limits, g: usize, p: &QuasiPoint) -> Cell {
    let n = rad_s_to_rpm(p.engine_speed_rad_s);
    let wot = car
        .engine()
        .torque(100.0, p.engine_speed_rad_s, &mut Hint2d::default());
    let t_e = p.engine_demand_nm;
    let mut violation = 0.0;
    if g > 1 && n < lim.min_rpm {
        violation += (lim.min_rpm - n) / lim.min_rpm.max(1.0);
    }
    if n > lim.max_rpm {
        violation += (n - lim.max_rpm) / lim.max_rpm;
    }
    let avail = (1.0 - lim.reserve) * wot;
    if t_e > avail {
        violation += (t_e - avail) / wot.abs().max(1.0);
    }
    Cell {
        engine_speed_rpm: n,
        engine_torque_nm: t_e,
        throttle_pct: p.throttle_pct,
        fuel_rate_gps: p.fuel_rate_gps,
        locked: p.locked,
        feasible: violation == 0.0,
        fallback: false,
        violation,
    }
}

/// Linear interpolation of `samples` (times `t`, strictly increasing) at `x`, moving `i`.
fn interp(t: &[f64], y: &[f64], x: f64, i: &mut usize) -> f64 {
    let last = t.len() - 1;
    if x <= t[0] {
        return y[0];
    }
    if x >= t[last] {
        return y[last];
    }
    while *i + 1 < last && t[*i + 1] <= x {
        *i += 1;
    }
    let (t0, t1) = (t[*i], t[*i + 1]);
    y[*i] + (x - t0) / (t1 - t0) * (y[*i + 1] - y[*i])
}

impl Problem {
    /// Builds the representation of `cycle` for the car `config` (which needs a fuel model).
    pub fn new(
        config: &VehicleConfig,
        cycle: &Cycle,
        options: &DpOptions,
    ) -> Result<Self, ParamError> {
        options.validate()?;
        config.validate()?;
        let fuel = config.engine.fuel.as_ref().ok_or_else(|| {
            ParamError::new(
                "engine.fuel",
                "(none)",
                "the gear optimiser needs a car with a fuel model",
            )
        })?;
        let n_t = cycle.time_s.len();
        if n_t < 2 || cycle.speed_mps.len() != n_t {
            return Err(ParamError::new(
                "cycle.time_s",
                format!("{n_t} samples"),
                "a cycle needs at least 2 samples and one speed per time",
            ));
        }
        let car = QuasiCar::new(config)?;
        let max_rpm = options
            .max_engine_speed_rpm
            .unwrap_or_else(|| car.limit_speed_rpm());
        if options.min_engine_speed_rpm >= max_rpm {
            return Err(ParamError::new(
                "min_engine_speed_rpm",
                options.min_engine_speed_rpm,
                format!(
                    "must be below the highest engine speed, {max_rpm:.0} rpm (max_engine_speed_rpm, else the controller's overspeed limit): no gear above 1st could be used"
                ),
            ));
        }
        let lim = Limits {
            min_rpm: options.min_engine_speed_rpm,
            max_rpm,
            reserve: options.reserve_pct / 100.0,
        };
        let (mut ch, mut mh) = (ConverterHints::default(), Hint2d::default());

        // The grid.
        let (t0, t_end) = (cycle.time_s[0], cycle.time_s[n_t - 1]);
        let h = options.step_s;
        let mut grid_s = Vec::new();
        let mut k = 0usize;
        loop {
            let t = t0 + k as f64 * h;
            if t >= t_end - 1e-9 * h {
                break;
            }
            grid_s.push(t);
            k += 1;
        }
        grid_s.push(t_end);
        let (mut iv, mut ig) = (0, 0);
        let v: Vec<f64> = grid_s
            .iter()
            .map(|&t| interp(&cycle.time_s, &cycle.speed_mps, t, &mut iv).max(0.0))
            .collect();
        let grade: Vec<f64> = match &cycle.grade_pct {
            Some(g) if g.len() == n_t => grid_s
                .iter()
                .map(|&t| interp(&cycle.time_s, g, t, &mut ig))
                .collect(),
            _ => vec![0.0; grid_s.len()],
        };

        let steps = grid_s.len() - 1;
        let gears = config.gearbox.gear_count();
        let idle = {
            let p = car.idle_point(None, &mut ch, &mut mh);
            Cell {
                engine_speed_rpm: rad_s_to_rpm(p.engine_speed_rad_s),
                engine_torque_nm: p.engine_torque_nm,
                throttle_pct: 0.0,
                fuel_rate_gps: p.fuel_rate_gps,
                locked: false,
                feasible: true,
                fallback: false,
                violation: 0.0,
            }
        };
        let mut dt_s = Vec::with_capacity(steps);
        let mut speed_mps = Vec::with_capacity(steps);
        let mut accel_mps2 = Vec::with_capacity(steps);
        let mut cells = Vec::with_capacity(steps * gears);
        for k in 0..steps {
            let dt = grid_s[k + 1] - grid_s[k];
            let vm = 0.5 * (v[k] + v[k + 1]);
            let a = (v[k + 1] - v[k]) / dt;
            let gm = 0.5 * (grade[k] + grade[k + 1]);
            dt_s.push(dt);
            speed_mps.push(vm);
            accel_mps2.push(a);
            let first = cells.len();
            for g in 1..=gears {
                if v[k] <= 0.0 && v[k + 1] <= 0.0 {
                    cells.push(idle);
                } else {
                    cells.push(cell(&car, &lim, vm, a, gm, g, &mut ch, &mut mh));
                }
            }
            let row = &mut cells[first..];
            if !row.iter().any(|c| c.feasible) {
                let best = row
                    .iter()
                    .enumerate()
                    .min_by(|a, b| a.1.violation.total_cmp(&b.1.violation))
                    .map(|(i, _)| i)
                    .unwrap_or(0);
                row[best].fallback = true;
            }
        }
        Ok(Problem {
            grid_s,
            dt_s,
            speed_mps,
            accel_mps2,
            gears,
            cells,
            options: options.clone(),
            max_engine_speed_rpm: max_rpm,
            density_kg_per_l: fuel.density_kg_per_l,
        })
    }

    /// Number of steps.
    pub fn steps(&self) -> usize {
        self.dt_s.len()
    }

    /// Number of forward gears.
    pub fn gear_count(&self) -> usize {
        self.gears
    }

    /// Start time of each step, s.
    pub fn time_s(&self) -> &[f64] {
        &self.grid_s[..self.steps()]
    }

    /// Duration of each step, s.
    pub fn dt_s(&self) -> &[f64] {
        &self.dt_s
    }

    /// Mean speed of each step, m/s.
    pub fn speed_mps(&self) -> &[f64] {
        &self.speed_mps
    }

    /// Acceleration of each step, m/s^2.
    pub fn accel_mps2(&self) -> &[f64] {
        &self.accel_mps2
    }

    /// The options it was built with.
    pub fn options(&self) -> &DpOptions {
        &self.options
    }

    /// The engine-speed ceiling in use, rpm.
    pub fn max_engine_speed_rpm(&self) -> f64 {
        self.max_engine_speed_rpm
    }

    /// Distance of the trace on the grid, m.
    pub fn distance_m(&self) -> f64 {
        self.speed_mps
            .iter()
            .zip(&self.dt_s)
            .map(|(v, dt)| v * dt)
            .sum()
    }

    /// Operating point of step `k` in gear `g` (1-based).
    pub fn cell(&self, k: usize, g: usize) -> &Cell {
        &self.cells[k * self.gears + g - 1]
    }

    /// Cost of step `k` in gear `g` as the optimiser sees it, g.
    fn cost(&self, k: usize, g: usize) -> f64 {
        let c = self.cell(k, g);
        let fuel = c.fuel_rate_gps * self.dt_s[k];
        if c.feasible || c.fallback {
            fuel
        } else {
            fuel + INFEASIBLE_COST_G * (1.0 + c.violation)
        }
    }
}

/// The dynamic programme on a cost table: the gear sequence (1-based) minimising
/// `sum_k cost(k, g_k) + shift_penalty * shifts` with every gear kept at least `dwell_steps`
/// steps before the next shift (the first gear counts as established), and its objective.
/// With `single_steps` a shift changes the gear by one. See the module docs.
pub fn solve_costs(
    steps: usize,
    gears: usize,
    dwell_steps: usize,
    single_steps: bool,
    shift_penalty: f64,
    cost: impl Fn(usize, usize) -> f64,
) -> (Vec<usize>, f64) {
    if steps == 0 || gears == 0 {
        return (vec![], 0.0);
    }
    let d_cap = dwell_steps.max(1);
    let states = gears * d_cap;
    let state = |g: usize, d: usize| (g - 1) * d_cap + (d - 1);
    let mut now = vec![f64::INFINITY; states];
    let mut next = vec![f64::INFINITY; states];
    let mut back = vec![0u32; steps * states];
    for g in 1..=gears {
        now[state(g, d_cap)] = cost(0, g);
    }
    for k in 1..steps {
        next.fill(f64::INFINITY);
        let row = &mut back[k * states..(k + 1) * states];
        for g in 1..=gears {
            for d in 1..=d_cap {
                let s = state(g, d);
                let j = now[s];
                if !j.is_finite() {
                    continue;
                }
                let stay = state(g, (d + 1).min(d_cap));
                let c = j + cost(k, g);
                if c < next[stay] {
                    next[stay] = c;
                    row[stay] = s as u32;
                }
                if d < d_cap {
                    continue;
                }
                for g2 in 1..=gears {
                    if g2 == g || (single_steps && g2.abs_diff(g) != 1) {
                        continue;
                    }
                    let s2 = state(g2, 1);
                    let c = j + shift_penalty + cost(k, g2);
                    if c < next[s2] {
                        next[s2] = c;
                        row[s2] = s as u32;
                    }
                }
            }
        }
        std::mem::swap(&mut now, &mut next);
    }
    let (mut s, best) = now
        .iter()
        .enumerate()
        .min_by(|a, b| a.1.total_cmp(b.1))
        .map(|(i, &j)| (i, j))
        .unwrap_or((0, f64::INFINITY));
    let mut path = vec![0; steps];
    for k in (0..steps).rev() {
        path[k] = s / d_cap + 1;
        if k > 0 {
            s = back[k * states + s] as usize;
        }
    }
    (path, best)
}

/// A gear sequence on the grid with what it costs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GearPlan {
    /// Gear of each step (1 = first).
    pub gear_per_step: Vec<usize>,
    /// Start time of each step, s.
    pub time_s: Vec<f64>,
    /// Engine speed per step, rpm.
    pub engine_speed_rpm: Vec<f64>,
    /// Engine torque per step, N m.
    pub engine_torque_nm: Vec<f64>,
    /// Fuel rate per step, g/s.
    pub fuel_rate_gps: Vec<f64>,
    /// Fuel burnt, g.
    pub fuel_g: f64,
    /// Fuel burnt, L.
    pub fuel_l: f64,
    /// Distance, m.
    pub distance_m: f64,
    /// Consumption, L/100 km.
    pub l_per_100km: f64,
    /// Duration, s.
    pub duration_s: f64,
    /// Gear changes.
    pub shifts: usize,
    /// Fuel-equivalent cost per shift used in the objective, g.
    pub shift_penalty_g: f64,
    /// `fuel_g + shift_penalty_g * shifts`, g.
    pub objective_g: f64,
    /// Time driven in a gear outside the limits (including unavoidable fallbacks), s.
    pub infeasible_s: f64,
    /// Time with the lock-up clutch engaged, s.
    pub locked_s: f64,
    /// Shifts that came before the previous gear had been held `min_dwell_s`.
    pub dwell_violations: usize,
    /// The options of the representation.
    pub options: DpOptions,
}

impl GearPlan {
    /// The gears as a `previous`-interpolated signal with a point at each change, for
    /// [`crate::simulation::simulate_cycle_with_gears`].
    pub fn gear_signal(&self) -> Signal {
        let mut pts: Vec<[f64; 2]> = Vec::new();
        for (&t, &g) in self.time_s.iter().zip(&self.gear_per_step) {
            if pts.last().is_none_or(|p| p[1] != g as f64) {
                pts.push([t, g as f64]);
            }
        }
        Signal::new(Interpolation::Previous, pts)
    }

    /// Evaluates `gears` (one 1-based gear per step) on `problem`.
    pub fn evaluate(problem: &Problem, gears: &[usize]) -> Result<GearPlan, ParamError> {
        let n = problem.steps();
        if gears.len() != n {
            return Err(ParamError::new(
                "gears",
                format!("{} values", gears.len()),
                format!("needs one gear per step ({n})"),
            ));
        }
        if let Some((i, g)) = gears
            .iter()
            .enumerate()
            .find(|(_, &g)| g < 1 || g > problem.gears)
        {
            return Err(ParamError::new(
                format!("gears[{i}]"),
                g,
                format!("the gearbox has gears 1..={}", problem.gears),
            ));
        }
        let d_cap = problem.options.dwell_steps();
        let (mut fuel, mut infeasible, mut locked) = (0.0, 0.0, 0.0);
        let (mut shifts, mut violations, mut held) = (0, 0, d_cap);
        let mut rpm = Vec::with_capacity(n);
        let mut torque = Vec::with_capacity(n);
        let mut rate = Vec::with_capacity(n);
        for (k, &g) in gears.iter().enumerate() {
            let c = problem.cell(k, g);
            let dt = problem.dt_s[k];
            fuel += c.fuel_rate_gps * dt;
            if !c.feasible {
                infeasible += dt;
            }
            if c.locked {
                locked += dt;
            }
            if k > 0 && g != gears[k - 1] {
                shifts += 1;
                if held < d_cap {
                    violations += 1;
                }
                held = 1;
            } else if k > 0 {
                held += 1;
            }
            rpm.push(c.engine_speed_rpm);
            torque.push(c.engine_torque_nm);
            rate.push(c.fuel_rate_gps);
        }
        let distance = problem.distance_m();
        let fuel_l = fuel / 1000.0 / problem.density_kg_per_l;
        let penalty = problem.options.shift_penalty_g;
        Ok(GearPlan {
            gear_per_step: gears.to_vec(),
            time_s: problem.time_s().to_vec(),
            engine_speed_rpm: rpm,
            engine_torque_nm: torque,
            fuel_rate_gps: rate,
            fuel_g: fuel,
            fuel_l,
            distance_m: distance,
            l_per_100km: if distance > 0.0 {
                fuel_l / (distance / 1e5)
            } else {
                0.0
            },
            duration_s: problem.dt_s.iter().sum(),
            shifts,
            shift_penalty_g: penalty,
            objective_g: fuel + penalty * shifts as f64,
            infeasible_s: infeasible,
            locked_s: locked,
            dwell_violations: violations,
            options: problem.options.clone(),
        })
    }
}

/// The least-fuel gear sequence on `problem` (see the module docs).
pub fn optimize(problem: &Problem) -> GearPlan {
    let o = &problem.options;
    let (gears, _) = solve_costs(
        problem.steps(),
        problem.gears,
        o.dwell_steps(),
        o.single_steps,
        o.shift_penalty_g,
        |k, g| problem.cost(k, g),
    );
    // The path has one valid gear per step by construction.
    GearPlan::evaluate(problem, &gears).unwrap_or_else(|e| unreachable!("DP path: {e}"))
}

/// Fuel of any gear sequence (one 1-based gear per step) on `problem`, g.
pub fn evaluate_gears(problem: &Problem, gears: &[usize]) -> Result<f64, ParamError> {
    GearPlan::evaluate(problem, gears).map(|p| p.fuel_g)
}

/// The gears a shift map selects on `problem`'s grid: at the start of each step the chart
/// compares the step's mean speed with the up- and downshift lines at the quasi-static
/// throttle of the current gear in that step, and moves at most one gear per decision (one
/// decision per step, no confirmation delay); it starts in `shift.initial_gear`.
pub fn schedule_gears(problem: &Problem, shift: &ShiftParams) -> Vec<usize> {
    let n = problem.steps();
    let gears = problem.gears;
    let mut g = shift.initial_gear.clamp(1, gears);
    let mut out = Vec::with_capacity(n);
    let (mut hu, mut hd) = (0, 0);
    for k in 0..n {
        let u = problem.cell(k, g).throttle_pct;
        let v = problem.speed_mps[k];
        let up = shift.speed_mps(Line::Up, g, u, &mut hu);
        let down = shift.speed_mps(Line::Down, g, u, &mut hd);
        if v > up && g < gears {
            g += 1;
        } else if v < down && g > 1 {
            g -= 1;
        }
        out.push(g);
    }
    out
}

#[cfg(test)]
mod tests;
