//! Shift-map design from the car's own engine, fuel and converter maps, gear ratios and road
//! load.
//!
//! # The car ([`QuasiCar`])
//!
//! Every line is built on the steady operating points of the one quasi-static car,
//! [`QuasiCar::point_scheduled`]: at vehicle speed `v` in gear `g` with the driver's throttle
//! `u` (before the idle controller; idle controller, rev limiter and overrun fuel cut-off as in
//! the simulation), the converter's steady state (its own `K(SR)` and `TR(SR)`, solved by the
//! model's one converter solver) or the lock-up clutch as the car's lock-up schedule would have
//! it, the crankshaft and transmission losses, the wheel force `F_g(v, u)` and the fuel rate.
//! The row's throttle decides the lock-up for both gears compared. Road load on the level.
//!
//! The engine-speed limit of the design is the controller's overspeed limit `n_lim`
//! ([`crate::control::shift::overspeed_limit_rpm`]: where the rev limiter starts cutting, else
//! 98 % of the top speed), so that no designed line asks for a speed the controller's
//! protection would refuse. `v_lim(g, u, n)` is the lowest speed at which the steady engine
//! speed in gear `g` at throttle `u` reaches `n`.
//!
//! # Upshift lines
//!
//! At each throttle breakpoint `u` (0, 10, ..., 100 %) the upshift `g -> g+1` is placed at the
//! lowest speed `v_up` in `[v_min, v_top]` from which on, up to `v_top`, the strategy's rule
//! holds at every speed (scanned from `v_top` downwards in steps of `speed_step_mps`, then
//! refined by bisection). When the rule fails at `v_top` itself, `v_up = v_top`; when
//! `v_min >= v_top`, `v_up = v_top`.
//!
//! ```text
//! v_min = n_min (pi/30) r_w / i_S(g+1)        turbine speed n_min after the upshift
//! v_top = v_lim(g, u, n_top) - a (N + 1) T_c  N = confirm_ticks, T_c = sample_period_s:
//!                                            lead for the controller's confirmation delay,
//!                                            a = max(0, F_g(v, u) - F_road(v)) / m_eff(g),
//!                                            m_eff = m + (J_5 + J_g(g)) / r_w^2 + J_e (i_S/r_w)^2
//! F_dem = F_g(v, u)                           the power demanded at that throttle is the power
//!                                            gear g delivers there: P_dem = F_dem v
//! ```
//!
//! - **Performance**: `n_min = performance_min_engine_speed_rpm`, `n_top = n_lim`; the rule is
//!   `F_g+1(v, 100) >= min((1 + R_p) F_dem, F_g(v, 100))` (`R_p = performance_power_reserve`):
//!   the next gear at full throttle must offer the demanded power with the reserve, but never
//!   more than the current gear offers at full throttle. At 100 % this is exactly "upshift where
//!   the full-throttle tractive force of gear g+1 overtakes that of gear g", at the rev limit
//!   when it never does.
//! - **Economy**: `n_min = economy_min_engine_speed_rpm`, `n_top = economy_full_load_speed_fraction
//!   n_lim` (an economy schedule never revs the engine to the limit); the rule is
//!   `F_g+1(v, 100) >= (1 + R_e) F_dem` (`R_e = economy_power_reserve`) **and** the fuel rate of
//!   gear g+1 at the throttle `u'` that gives the same wheel force (bisection) is not above that
//!   of gear g at `u`. A car without a fuel model has only the reserve rule.
//! - **Balanced**: `v_up = w v_up,perf + (1 - w) v_up,eco`, `w = balanced_weight`.
//! - Points with `F_dem <= 0` (coasting) satisfy every rule: the upshift comes at `v_min`.
//!
//! The lines are then made monotone in throttle with a bounded step, from the top down,
//! `v_up(u_k) = max(min(v_up(u_k), v_up(u_k+1)), v_up(u_k+1) - s)`, `s = max_step_fraction
//! v_up(100 %)`: a higher throttle never upshifts earlier, two adjacent breakpoints (10 %
//! apart) differ by at most `s` (a line's rule holds at every speed from its `v_up` up to
//! `v_top`, so raising a part-throttle point keeps it), and the full-throttle line, which keeps
//! the engine below the limit, is never raised. The top gear
//! never upshifts (1e6 mph, the benchmark's "never").
//!
//! # Downshift lines
//!
//! ```text
//! v_down(g+1 -> g, u) = max(0, min(v_up(g -> g+1, u) - max(h_min, h_frac v_up), v_lim(g, u, n_lim)))
//! ```
//!
//! (`h_min = hysteresis_min_mps`, `h_frac = hysteresis_fraction`): a hysteresis below the
//! upshift line it pairs with, and never a downshift that would put gear g's engine past the
//! limit. Each line is then made monotone from the top down, `v_down(u_k) = min(v_down(u_k),
//! v_down(u_k+1))`, and its step bounded from the bottom up, `v_down(u_k+1) =
//! min(v_down(u_k+1), v_down(u_k) + s)` with the `s` of its upshift line (lowering a downshift
//! speed only widens the hysteresis). First gear never downshifts (0). The finished map must pass
//! [`ShiftParams::validate`] (no hunting); if it does not, the design fails with
//! [`DesignError::Refused`] and no map is returned. Controller period, confirmation ticks and
//! initial gear are the car's own.

use crate::config::VehicleConfig;
use crate::control::shift::{line_speed_mps, Line, ShiftParams};
use crate::error::{non_negative, positive, ParamError};
use crate::quasi::QuasiCar;
use crate::units::MPS_PER_MPH;

/// Throttle breakpoints of designed maps, %.
pub const THROTTLE_BREAKPOINTS_PCT: [f64; 11] = [
    0.0, 10.0, 20.0, 30.0, 40.0, 50.0, 60.0, 70.0, 80.0, 90.0, 100.0,
];

/// "Never upshift" for the top gear: 1e6 mph in m/s, as the benchmark writes it.
pub const NEVER_UPSHIFT_MPS: f64 = 1e6 * MPS_PER_MPH;

/// What a designed schedule optimises.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Strategy {
    /// Late upshifts: the most tractive force.
    Performance,
    /// Early upshifts: the least fuel with a power reserve.
    Economy,
    /// A weighted mean of the two.
    Balanced,
}

impl Strategy {
    /// Every strategy, in the order of the command line's help.
    pub const ALL: [Strategy; 3] = [Strategy::Performance, Strategy::Economy, Strategy::Balanced];

    /// The name on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Strategy::Performance => "performance",
            Strategy::Economy => "economy",
            Strategy::Balanced => "balanced",
        }
    }

    /// The strategy called `name`, or `None`.
    pub fn from_name(name: &str) -> Option<Strategy> {
        Strategy::ALL.into_iter().find(|s| s.name() == name)
    }
}

impl std::fmt::Display for Strategy {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Settings of the design (see the module docs for where each enters).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct DesignOptions {
    /// Economy: power reserve `R_e` the next gear must offer over the demand (0.2 = 20 %).
    pub economy_power_reserve: f64,
    /// Performance: power reserve `R_p` at part throttle (1.0 = the next gear must offer twice
    /// the demanded power).
    pub performance_power_reserve: f64,
    /// Economy: lowest turbine (locked engine) speed after an upshift, rpm.
    pub economy_min_engine_speed_rpm: f64,
    /// Performance: lowest turbine (locked engine) speed after an upshift, rpm.
    pub performance_min_engine_speed_rpm: f64,
    /// Economy: highest engine speed before an upshift as a fraction of the limit `n_lim`.
    pub economy_full_load_speed_fraction: f64,
    /// Balanced: weight of the performance line (0 = economy, 1 = performance).
    pub balanced_weight: f64,
    /// Smallest hysteresis between an upshift line and its downshift line, m/s.
    pub hysteresis_min_mps: f64,
    /// Hysteresis as a fraction of the upshift speed.
    pub hysteresis_fraction: f64,
    /// Speed step of the scan for the upshift point, m/s.
    pub speed_step_mps: f64,
    /// Largest step of a line between adjacent throttle breakpoints (10 % apart), as a
    /// fraction of that line's full-throttle speed.
    pub max_step_fraction: f64,
}

impl Default for DesignOptions {
    fn default() -> Self {
        DesignOptions {
            economy_power_reserve: 0.2,
            performance_power_reserve: 1.0,
            economy_min_engine_speed_rpm: 1300.0,
            performance_min_engine_speed_rpm: 2000.0,
            economy_full_load_speed_fraction: 0.85,
            balanced_weight: 0.5,
            hysteresis_min_mps: 2.0,
            hysteresis_fraction: 0.2,
            speed_step_mps: 0.25,
            max_step_fraction: 0.15,
        }
    }
}

fn fraction(field: &str, v: f64, max: f64) -> Result<(), ParamError> {
    non_negative(field, v)?;
    if v > max {
        return Err(ParamError::new(
            field,
            v,
            format!("must lie within 0..{max}"),
        ));
    }
    Ok(())
}

impl DesignOptions {
    /// Checks every rule; errors name the field.
    pub fn validate(&self) -> Result<(), ParamError> {
        non_negative("economy_power_reserve", self.economy_power_reserve)?;
        non_negative("performance_power_reserve", self.performance_power_reserve)?;
        positive(
            "economy_min_engine_speed_rpm",
            self.economy_min_engine_speed_rpm,
        )?;
        positive(
            "performance_min_engine_speed_rpm",
            self.performance_min_engine_speed_rpm,
        )?;
        positive(
            "economy_full_load_speed_fraction",
            self.economy_full_load_speed_fraction,
        )?;
        fraction(
            "economy_full_load_speed_fraction",
            self.economy_full_load_speed_fraction,
            1.0,
        )?;
        fraction("balanced_weight", self.balanced_weight, 1.0)?;
        positive("hysteresis_min_mps", self.hysteresis_min_mps)?;
        fraction("hysteresis_fraction", self.hysteresis_fraction, 0.9)?;
        positive("speed_step_mps", self.speed_step_mps)?;
        positive("max_step_fraction", self.max_step_fraction)?;
        fraction("max_step_fraction", self.max_step_fraction, 1.0)?;
        Ok(())
    }
}

/// Why no map was designed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DesignError {
    /// A design option broke its rule.
    #[error("design option {0}")]
    Options(ParamError),
    /// The car itself is invalid.
    #[error("{0}")]
    Vehicle(ParamError),
    /// The designed map fails the shift map's own rules (it would hunt); it is not returned.
    #[error("the designed map is refused: shift.{0}")]
    Refused(ParamError),
}

/// The upshift speed `g -> g+1` of `shift` at `throttle_pct` (the map's one lookup,
/// [`ShiftParams::speed_mps`]), m/s.
pub fn upshift_speed_mps(shift: &ShiftParams, gear: usize, throttle_pct: f64) -> f64 {
    shift.speed_mps(Line::Up, gear, throttle_pct, &mut 0)
}

/// The downshift speed `g -> g-1` of `shift` at `throttle_pct` (the map's one lookup), m/s.
pub fn downshift_speed_mps(shift: &ShiftParams, gear: usize, throttle_pct: f64) -> f64 {
    shift.speed_mps(Line::Down, gear, throttle_pct, &mut 0)
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Rule {
    Performance,
    Economy,
}

/// The upshift speed `g -> g+1` at throttle `u` under `rule` (module docs), m/s.
fn upshift_point(
    qs: &QuasiCar,
    opts: &DesignOptions,
    delay_s: f64,
    rule: Rule,
    g: usize,
    u: f64,
) -> f64 {
    let (n_min, n_top, reserve) = match rule {
        Rule::Performance => (
            opts.performance_min_engine_speed_rpm,
            qs.limit_speed_rpm(),
            opts.performance_power_reserve,
        ),
        Rule::Economy => (
            opts.economy_min_engine_speed_rpm,
            opts.economy_full_load_speed_fraction * qs.limit_speed_rpm(),
            opts.economy_power_reserve,
        ),
    };
    let v_min = qs.speed_at_turbine_rpm(g + 1, n_min);
    let v_lim = qs.speed_at_engine_speed(g, u, n_top);
    let p = qs.point_scheduled(g, v_lim, u);
    let a = ((p.wheel_force_n - qs.road_force_n(v_lim, 0.0)) / qs.effective_mass_kg(g)).max(0.0);
    let v_top = (v_lim - a * delay_s).max(0.0);
    if v_min >= v_top {
        return v_top;
    }
    let holds = |v: f64| -> bool {
        let dem = qs.point_scheduled(g, v, u);
        if dem.wheel_force_n <= 0.0 {
            return true;
        }
        let next_wot = qs.point_scheduled(g + 1, v, 100.0).wheel_force_n;
        match rule {
            Rule::Performance => {
                let this_wot = qs.point_scheduled(g, v, 100.0).wheel_force_n;
                next_wot >= ((1.0 + reserve) * dem.wheel_force_n).min(this_wot)
            }
            Rule::Economy => {
                if next_wot < (1.0 + reserve) * dem.wheel_force_n {
                    return false;
                }
                let locked = qs.lockup_applied(g + 1, v, u);
                match qs.throttle_for_force(g + 1, v, dem.wheel_force_n, locked) {
                    Some(u2) => {
                        qs.throttle_point(g + 1, v, u2, locked).fuel_rate_gps <= dem.fuel_rate_gps
                    }
                    None => false,
                }
            }
        }
    };
    if !holds(v_top) {
        return v_top;
    }
    // Scan down from v_top while the rule holds; then bisect the last step.
    let mut hi = v_top;
    let lo = loop {
        let v = hi - opts.speed_step_mps;
        if v <= v_min {
            if holds(v_min) {
                return v_min;
            }
            break v_min;
        }
        if holds(v) {
            hi = v;
        } else {
            break v;
        }
    };
    // The upper end of the last interval of 12 halvings (where the rule holds).
    let m = crate::solver::bisect(|v| if holds(v) { 1.0 } else { -1.0 }, lo, hi, 12);
    m + (hi - lo) * 2f64.powi(-13)
}

/// Upshift lines `[g-1][row]` for gears `1..n-1` under `rule`.
fn upshift_lines(qs: &QuasiCar, opts: &DesignOptions, delay_s: f64, rule: Rule) -> Vec<Vec<f64>> {
    (1..qs.gears())
        .map(|g| {
            THROTTLE_BREAKPOINTS_PCT
                .iter()
                .map(|&u| upshift_point(qs, opts, delay_s, rule, g, u))
                .collect()
        })
        .collect()
}

/// Designs up- and downshift tables for `config` with `strategy` (see the module docs).
pub fn design_shift_map(
    config: &VehicleConfig,
    strategy: Strategy,
    opts: &DesignOptions,
) -> Result<ShiftParams, DesignError> {
    opts.validate().map_err(DesignError::Options)?;
    let qs = QuasiCar::new(config).map_err(DesignError::Vehicle)?;
    let n = qs.gears();
    let delay_s = f64::from(config.shift.confirm_ticks + 1) * config.shift.sample_period_s;
    let mut up = match strategy {
        Strategy::Performance => upshift_lines(&qs, opts, delay_s, Rule::Performance),
        Strategy::Economy => upshift_lines(&qs, opts, delay_s, Rule::Economy),
        Strategy::Balanced => {
            let p = upshift_lines(&qs, opts, delay_s, Rule::Performance);
            let e = upshift_lines(&qs, opts, delay_s, Rule::Economy);
            let w = opts.balanced_weight;
            p.iter()
                .zip(&e)
                .map(|(p, e)| {
                    p.iter()
                        .zip(e)
                        .map(|(p, e)| w * p + (1.0 - w) * e)
                        .collect()
                })
                .collect()
        }
    };
    // Monotone in throttle, with a bounded step, from the top down.
    for line in &mut up {
        let step = opts.max_step_fraction * line[line.len() - 1];
        for k in (0..line.len() - 1).rev() {
            line[k] = line[k].min(line[k + 1]).max(line[k + 1] - step);
        }
    }
    let rows = THROTTLE_BREAKPOINTS_PCT.len();
    let mut up_table = vec![vec![NEVER_UPSHIFT_MPS; n]; rows];
    let mut down_table = vec![vec![0.0; n]; rows];
    let below = |v_up: f64| v_up - opts.hysteresis_min_mps.max(opts.hysteresis_fraction * v_up);
    for (gi, line) in up.iter().enumerate() {
        let g = gi + 1;
        let last = line.len() - 1;
        for (k, &v_up) in line.iter().enumerate() {
            let u = THROTTLE_BREAKPOINTS_PCT[k];
            up_table[k][g - 1] = v_up;
            let mut v = below(v_up);
            if k < last {
                // Same wheel force: the throttle u_eq in gear g that gives what gear g+1 gives
                // at u; the downshift sits below the upshift line at u_eq (fixed point in v).
                let mut prev = v;
                for _ in 0..16 {
                    let f = qs.point_scheduled(g + 1, v.max(0.0), u).wheel_force_n;
                    let locked = qs.lockup_applied(g, v.max(0.0), u);
                    let u_eq = if f <= 0.0 {
                        0.0
                    } else {
                        qs.throttle_for_force(g, v.max(0.0), f, locked)
                            .unwrap_or(u)
                            .min(u)
                    };
                    let next = below(line_speed_mps(&THROTTLE_BREAKPOINTS_PCT, line, u_eq));
                    prev = v;
                    v = next;
                    if (v - prev).abs() < 1e-3 {
                        break;
                    }
                }
                v = v.min(prev).min(below(v_up));
            }
            let overspeed = qs.speed_at_engine_speed(g, u, qs.limit_speed_rpm());
            down_table[k][g] = v.min(overspeed).max(0.0);
        }
        for k in (0..last).rev() {
            down_table[k][g] = down_table[k][g].min(down_table[k + 1][g]);
        }
        // A bounded step, from the bottom up: lowering a downshift speed only widens the
        // hysteresis.
        let step = opts.max_step_fraction * line[last];
        for k in 1..=last {
            down_table[k][g] = down_table[k][g].min(down_table[k - 1][g] + step);
        }
    }
    let shift = ShiftParams {
        upshift_throttle_pct: THROTTLE_BREAKPOINTS_PCT.to_vec(),
        upshift_speed_mps: up_table,
        downshift_throttle_pct: THROTTLE_BREAKPOINTS_PCT.to_vec(),
        downshift_speed_mps: down_table,
        sample_period_s: config.shift.sample_period_s,
        confirm_ticks: config.shift.confirm_ticks,
        reversal_delay_s: config.shift.reversal_delay_s,
        initial_gear: config.shift.initial_gear,
    };
    shift.validate(n).map_err(DesignError::Refused)?;
    Ok(shift)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::preset;
    use crate::scenario::cycle::Cycle;
    use crate::simulation::{simulate_cycle, MemoryRecorder, Model, RunOptions};

    fn design(s: Strategy) -> ShiftParams {
        design_shift_map(&preset::compact(), s, &DesignOptions::default()).unwrap()
    }

    #[test]
    fn every_strategy_gives_a_valid_monotone_map_for_every_preset() {
        for name in ["compact", "seed", "sldemo"] {
            let c = preset::by_name(name).unwrap();
            let n = c.gearbox.gear_count();
            for s in Strategy::ALL {
                let m = design_shift_map(&c, s, &DesignOptions::default()).unwrap();
                m.validate(n).unwrap();
                assert_eq!(m.sample_period_s, c.shift.sample_period_s);
                assert_eq!(m.confirm_ticks, c.shift.confirm_ticks);
                assert_eq!(m.initial_gear, c.shift.initial_gear);
                assert_eq!(m.upshift_throttle_pct, THROTTLE_BREAKPOINTS_PCT.to_vec());
                for k in 0..m.upshift_speed_mps.len() {
                    assert_eq!(m.upshift_speed_mps[k][n - 1], NEVER_UPSHIFT_MPS);
                    assert_eq!(m.downshift_speed_mps[k][0], 0.0);
                    for g in 1..n {
                        let (up, down) =
                            (m.upshift_speed_mps[k][g - 1], m.downshift_speed_mps[k][g]);
                        assert!(
                            up > 0.0 && down >= 0.0 && down < up,
                            "{name} {s} row {k} gear {g}"
                        );
                        if k > 0 {
                            // Higher throttle, later shifts.
                            assert!(
                                up >= m.upshift_speed_mps[k - 1][g - 1],
                                "{name} {s} {k} {g}"
                            );
                            assert!(
                                down >= m.downshift_speed_mps[k - 1][g],
                                "{name} {s} {k} {g}"
                            );
                        }
                    }
                }
            }
        }
    }

    /// No line jumps between adjacent throttle breakpoints: every step of every up- and
    /// downshift line is at most `max_step_fraction` (15 %) of the upshift line's
    /// full-throttle speed, for every strategy on every preset (compact's economy 3 -> 4 once
    /// jumped from 94 km/h at 70 % to 151 km/h at 80 %).
    #[test]
    fn no_line_steps_more_than_the_bound_between_breakpoints() {
        let o = DesignOptions::default();
        for name in ["compact", "seed", "sldemo"] {
            let c = preset::by_name(name).unwrap();
            let n = c.gearbox.gear_count();
            for s in Strategy::ALL {
                let m = design_shift_map(&c, s, &o).unwrap();
                let rows = m.upshift_speed_mps.len();
                for g in 1..n {
                    let bound = o.max_step_fraction * m.upshift_speed_mps[rows - 1][g - 1] + 1e-9;
                    for k in 1..rows {
                        let up = m.upshift_speed_mps[k][g - 1] - m.upshift_speed_mps[k - 1][g - 1];
                        let down = m.downshift_speed_mps[k][g] - m.downshift_speed_mps[k - 1][g];
                        assert!(
                            up.abs() <= bound && down.abs() <= bound,
                            "{name} {s} gear {g} rows {}..{k}: steps up {up:.2}, down {down:.2} m/s > {bound:.2}",
                            k - 1
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn economy_upshifts_earlier_than_balanced_earlier_than_performance() {
        let (p, b, e) = (
            design(Strategy::Performance),
            design(Strategy::Balanced),
            design(Strategy::Economy),
        );
        for k in 0..THROTTLE_BREAKPOINTS_PCT.len() {
            for g in 0..3 {
                let (vp, vb, ve) = (
                    p.upshift_speed_mps[k][g],
                    b.upshift_speed_mps[k][g],
                    e.upshift_speed_mps[k][g],
                );
                assert!(
                    ve < vp,
                    "row {k} gear {}: economy {ve} vs performance {vp}",
                    g + 1
                );
                assert!(
                    ve <= vb && vb <= vp,
                    "row {k} gear {}: {ve} {vb} {vp}",
                    g + 1
                );
            }
        }
    }

    #[test]
    fn the_lines_follow_their_rules() {
        let c = preset::compact();
        let qs = QuasiCar::new(&c).unwrap();
        let o = DesignOptions::default();
        let n_lim = qs.limit_speed_rpm();
        assert_eq!(n_lim, 6050.0);
        let p = design(Strategy::Performance);
        let e = design(Strategy::Economy);
        for g in 1..4 {
            // Full throttle, performance: the next gear never overtakes this one's force on
            // the compact (ratio steps 1.9 / 1.6 / 1.4 against a flat torque curve), so the
            // upshift comes at the limit, less the confirmation lead (< 3 %).
            let v = upshift_speed_mps(&p, g, 100.0);
            let this = qs.point_scheduled(g, v, 100.0);
            let next = qs.point_scheduled(g + 1, v, 100.0);
            assert!(next.wheel_force_n < this.wheel_force_n, "gear {g}");
            assert!(
                this.engine_speed_rpm <= n_lim && this.engine_speed_rpm > 0.97 * n_lim,
                "gear {g}: {this:?}"
            );
            // Economy full-load line at 85 % of the limit (less the lead).
            let v = upshift_speed_mps(&e, g, 100.0);
            let rpm = qs.point_scheduled(g, v, 100.0).engine_speed_rpm;
            assert!(rpm <= 0.85 * n_lim && rpm > 0.82 * n_lim, "gear {g}: {rpm}");
            // Light throttle: the minimum speed after the upshift decides.
            for (m, n_min) in [
                (&p, o.performance_min_engine_speed_rpm),
                (&e, o.economy_min_engine_speed_rpm),
            ] {
                let v = upshift_speed_mps(m, g, 0.0);
                assert!(
                    (v - qs.speed_at_turbine_rpm(g + 1, n_min)).abs() < 1e-9,
                    "gear {g}"
                );
            }
            // Economy at 30 %: at the upshift the next gear has the reserve and burns less for
            // the same wheel force; just below it, one of the two fails.
            let u = 30.0;
            let v = upshift_speed_mps(&e, g, u);
            let check = |v: f64| {
                let dem = qs.point_scheduled(g, v, u);
                let wot = qs.point_scheduled(g + 1, v, 100.0).wheel_force_n;
                let locked = qs.lockup_applied(g + 1, v, u);
                let u2 = qs.throttle_for_force(g + 1, v, dem.wheel_force_n, locked);
                let fuel = u2.map(|u2| qs.throttle_point(g + 1, v, u2, locked).fuel_rate_gps);
                (
                    wot >= 1.2 * dem.wheel_force_n,
                    fuel.is_some_and(|f| f <= dem.fuel_rate_gps),
                )
            };
            assert_eq!(check(v), (true, true), "gear {g} at {v} m/s");
            let v_min = qs.speed_at_turbine_rpm(g + 1, o.economy_min_engine_speed_rpm);
            if v > v_min + 0.01 {
                assert_ne!(check(v - 0.01), (true, true), "gear {g}: not the earliest");
            }
        }
    }

    #[test]
    fn downshifts_keep_a_hysteresis_at_the_same_wheel_force() {
        let c = preset::compact();
        let qs = QuasiCar::new(&c).unwrap();
        let o = DesignOptions::default();
        let e = design(Strategy::Economy);
        for g in 1..4 {
            for u in [20.0, 40.0, 60.0] {
                // Downshift g+1 -> g at throttle u: gear g would need u_eq for the same force,
                // and its upshift line there lies at least the hysteresis above.
                let v = downshift_speed_mps(&e, g + 1, u);
                let f = qs.point_scheduled(g + 1, v, u).wheel_force_n;
                let u_eq = if f <= 0.0 {
                    0.0
                } else {
                    qs.throttle_for_force(g, v, f, qs.lockup_applied(g, v, u))
                        .unwrap()
                };
                let up = upshift_speed_mps(&e, g, u_eq.min(u));
                assert!(
                    up - v >= o.hysteresis_min_mps.max(o.hysteresis_fraction * up) - 0.05,
                    "gear {g} at {u} %: down {v}, up {up} at {u_eq} %"
                );
            }
        }
    }

    #[test]
    fn bad_options_name_the_field() {
        let c = preset::compact();
        for (o, field) in [
            (
                DesignOptions {
                    economy_power_reserve: -0.1,
                    ..Default::default()
                },
                "economy_power_reserve",
            ),
            (
                DesignOptions {
                    economy_min_engine_speed_rpm: f64::NAN,
                    ..Default::default()
                },
                "economy_min_engine_speed_rpm",
            ),
            (
                DesignOptions {
                    balanced_weight: 1.5,
                    ..Default::default()
                },
                "balanced_weight",
            ),
            (
                DesignOptions {
                    hysteresis_min_mps: 0.0,
                    ..Default::default()
                },
                "hysteresis_min_mps",
            ),
        ] {
            match design_shift_map(&c, Strategy::Economy, &o) {
                Err(DesignError::Options(e)) => assert_eq!(e.field, field, "{e}"),
                r => panic!("{field}: {r:?}"),
            }
        }
        let mut bad = c.clone();
        bad.gearbox.ratios[1] = 0.0;
        match design_shift_map(&bad, Strategy::Economy, &DesignOptions::default()) {
            Err(DesignError::Vehicle(e)) => assert_eq!(e.field, "gearbox.ratios[1]"),
            r => panic!("{r:?}"),
        }
        assert_eq!(Strategy::from_name("economy"), Some(Strategy::Economy));
        assert_eq!(Strategy::from_name("eco"), None);
    }

    /// Up/down reversals (a shift undone within 2 s) over UDDS, and the fuel.
    fn udds(shift: ShiftParams) -> (usize, usize, f64) {
        let mut c = crate::design::warm_engine(&preset::compact());
        c.shift = shift;
        let model = Model::new(c).unwrap();
        let mut rec = MemoryRecorder::default();
        let cycle = Cycle::builtin("udds").unwrap();
        let r = simulate_cycle(&model, &cycle, &RunOptions::default(), &mut rec).unwrap();
        assert_eq!(r.trace.as_ref().unwrap().time_outside_band_s, 0.0);
        let reversals = rec
            .shifts
            .windows(2)
            .filter(|w| w[1].time_s - w[0].time_s < 2.0 && w[1].to_gear == w[0].from_gear)
            .count();
        (reversals, r.shift_count, r.fuel.unwrap().fuel_g)
    }

    #[test]
    fn designed_maps_do_not_hunt_on_udds_and_economy_saves_fuel() {
        // Measured on the warm car (as the maps are designed): reversals within 2 s 0 / 4 / 3 of
        // 40 / 90 / 54 shifts for performance / economy / balanced without losses (preset map: 0
        // of 80); with compact's losses economy undoes 6 of 96 (9 of 100 from the cold start).
        let (rp, np, fp) = udds(design(Strategy::Performance));
        let (re, ne, fe) = udds(design(Strategy::Economy));
        let (rb, nb, fb) = udds(design(Strategy::Balanced));
        for (name, r, n) in [
            ("performance", rp, np),
            ("economy", re, ne),
            ("balanced", rb, nb),
        ] {
            eprintln!("{name}: {r} reversals within 2 s of {n} shifts");
            assert!(r <= 8, "{name}: {r} reversals within 2 s of {n} shifts");
            assert!(n < 130, "{name}: {n} shifts");
        }
        assert!(fe < 0.95 * fp, "economy {fe} g vs performance {fp} g");
        assert!(fe < fb && fb < fp, "{fe} {fb} {fp}");
    }
}
