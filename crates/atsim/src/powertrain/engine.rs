//! Engine: a quasi-static torque map and the crank-side inertia.
//!
//! ```text
//! T_e = f(throttle_pct, n_e)          n_e = w_e * 30/pi   (torque map, Fig. 4 of the paper)
//! J_e dw_e/dt = T_e - T_b             (1)  T_b: pump (impeller) torque
//! ```
//!
//! `J_e` lumps the engine and the converter pump. The engine speed is a *limited integrator*:
//! `n_e` is held in `[speed_min_rpm, speed_max_rpm]` (the benchmark clamps to 600..6000 rpm). At a
//! limit the derivative is zero while it points outwards, and the state is clamped at every
//! integrator stage and after every step, as Simulink's limited integrator does. The work the limit
//! takes out of the balance `J_e w_e dw_e/dt = (T_e - T_b) w_e` is accounted in the energy audit
//! as `limiter_j`.
//!
//! With a thermal model ([`thermal`](crate::powertrain::thermal)) a cold engine's brake torque is
//! the map's less its extra friction `dT_f`, and its fuel the map's at the warm torque times the
//! enrichment ([`Engine::operate_at`]).

use serde::{Deserialize, Serialize};

use crate::error::{non_negative, positive, ParamError};
use crate::powertrain::thermal::ThermalParams;
use crate::table::{Hint2d, Table1d, Table2d};
use crate::units::{rpm_to_rad_s, RPM_PER_RAD_S};

/// Engine parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EngineParams {
    /// Engine plus converter pump inertia `J_e`.
    pub inertia_kgm2: f64,
    /// Torque map: rows throttle in %, columns engine speed in rpm, values N m. In files:
    /// `throttle_pct`, `speed_rpm`, `torque_nm` (one row per throttle), `extrapolation`.
    #[serde(with = "torque_map_serde")]
    pub torque_map_nm: Table2d,
    /// Lower limit of the engine-speed integrator.
    pub speed_min_rpm: f64,
    /// Upper limit of the engine-speed integrator.
    pub speed_max_rpm: f64,
    /// Engine speed at t = 0.
    pub initial_speed_rpm: f64,
    /// Idle-speed controller (none: the speed limit alone keeps the engine turning).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub idle: Option<IdleControl>,
    /// Rev limiter (fuel cut at high speed).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rev_limiter: Option<RevLimiter>,
    /// Fuel consumption.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fuel: Option<FuelParams>,
    /// Thermal state for cold starts (none: always warm; see
    /// [`thermal`](crate::powertrain::thermal)).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub thermal: Option<ThermalParams>,
}

/// Idle-speed controller: a proportional throttle added below the target speed,
/// `throttle = max(driver, clamp(gain (n_idle - n_e), 0, max))`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct IdleControl {
    /// Idle speed `n_idle`.
    pub target_speed_rpm: f64,
    /// Throttle per rpm below the target, %/rpm.
    pub gain_pct_per_rpm: f64,
    /// Most throttle the controller may open, %.
    pub max_throttle_pct: f64,
}

/// Rev limiter: above `cut_speed_rpm - band_rpm` the fuel is cut progressively; at
/// `cut_speed_rpm` the engine delivers only its closed-throttle (friction) torque. The cut
/// starts above the engine's `speed_min_rpm` (`cut_speed_rpm - band_rpm > speed_min_rpm`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RevLimiter {
    /// Speed of full cut.
    pub cut_speed_rpm: f64,
    /// Width of the blend below it.
    pub band_rpm: f64,
}

/// Fuel consumption: a fuel-rate map over speed and torque, idle fuel, overrun cut-off.
///
/// ```text
/// m_f' = 0                                        overrun: throttle closed, n_e > cutoff_min_speed_rpm
/// m_f' = max(idle_rate_gps, map(n_e, max(T_e, 0))) otherwise (times the rev limiter's fuel factor)
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FuelParams {
    /// Fuel rate, g/s: rows engine speed (`speed_rpm`), columns brake torque (`torque_nm`),
    /// values `rate_gps`.
    #[serde(with = "fuel_map_serde")]
    pub rate_map_gps: Table2d,
    /// Fuel rate at idle and at zero or negative torque while fuelled, g/s.
    pub idle_rate_gps: f64,
    /// Cut the fuel on overrun (closed throttle above `cutoff_min_speed_rpm`).
    pub overrun_cutoff: bool,
    /// Lowest engine speed at which the overrun cut-off acts, rpm.
    pub cutoff_min_speed_rpm: f64,
    /// Fuel density, kg/L.
    pub density_kg_per_l: f64,
    /// Lower heating value, MJ/kg.
    pub lower_heating_value_mj_per_kg: f64,
    /// CO2 emitted per kg of fuel burnt, kg/kg.
    pub co2_kg_per_kg: f64,
}

impl EngineParams {
    /// Checks every rule; errors name the field.
    pub fn validate(&self) -> Result<(), ParamError> {
        positive("inertia_kgm2", self.inertia_kgm2)?;
        crate::error::within(
            "inertia_kgm2",
            self.inertia_kgm2,
            1e-3,
            20.0,
            "an engine with its converter pump, kg m^2: a car's 0.1..0.3",
        )?;
        positive("speed_min_rpm", self.speed_min_rpm)?;
        positive("speed_max_rpm", self.speed_max_rpm)?;
        if self.speed_max_rpm <= self.speed_min_rpm {
            return Err(ParamError::new(
                "speed_max_rpm",
                self.speed_max_rpm,
                format!(
                    "must be greater than speed_min_rpm ({})",
                    self.speed_min_rpm
                ),
            ));
        }
        if !(self.speed_min_rpm..=self.speed_max_rpm).contains(&self.initial_speed_rpm) {
            return Err(ParamError::new(
                "initial_speed_rpm",
                self.initial_speed_rpm,
                format!(
                    "must lie within [speed_min_rpm, speed_max_rpm] = [{}, {}]",
                    self.speed_min_rpm, self.speed_max_rpm
                ),
            ));
        }
        // The maps' shapes are valid by construction (their constructors and deserialisers
        // check them); their values are checked here.
        torque_map(&self.torque_map_nm)?;
        if let Some(i) = &self.idle {
            positive("idle.target_speed_rpm", i.target_speed_rpm)?;
            non_negative("idle.gain_pct_per_rpm", i.gain_pct_per_rpm)?;
            non_negative("idle.max_throttle_pct", i.max_throttle_pct)?;
            if i.max_throttle_pct > 100.0 {
                return Err(ParamError::new(
                    "idle.max_throttle_pct",
                    i.max_throttle_pct,
                    "must lie within 0..100 %",
                ));
            }
        }
        if let Some(r) = &self.rev_limiter {
            positive("rev_limiter.cut_speed_rpm", r.cut_speed_rpm)?;
            positive("rev_limiter.band_rpm", r.band_rpm)?;
            if r.cut_speed_rpm <= self.speed_min_rpm {
                return Err(ParamError::new(
                    "rev_limiter.cut_speed_rpm",
                    r.cut_speed_rpm,
                    format!(
                        "must be greater than speed_min_rpm ({})",
                        self.speed_min_rpm
                    ),
                ));
            }
            if r.cut_speed_rpm - r.band_rpm <= self.speed_min_rpm {
                return Err(ParamError::new(
                    "rev_limiter.band_rpm",
                    r.band_rpm,
                    format!(
                        "must be less than cut_speed_rpm - speed_min_rpm ({} - {}): the limiter must start cutting above the lowest engine speed",
                        r.cut_speed_rpm, self.speed_min_rpm
                    ),
                ));
            }
        }
        if self.fuel.is_none() && self.thermal.is_some() {
            return Err(ParamError::new(
                "thermal",
                "given",
                "needs a fuel model (the engine warms with the heat of its fuel)",
            ));
        }
        if let Some(f) = &self.fuel {
            non_negative("fuel.idle_rate_gps", f.idle_rate_gps)?;
            crate::error::within(
                "fuel.idle_rate_gps",
                f.idle_rate_gps,
                0.0,
                10.0,
                "a car's engine idles on 0.1..0.5 g/s",
            )?;
            non_negative("fuel.cutoff_min_speed_rpm", f.cutoff_min_speed_rpm)?;
            positive("fuel.density_kg_per_l", f.density_kg_per_l)?;
            positive(
                "fuel.lower_heating_value_mj_per_kg",
                f.lower_heating_value_mj_per_kg,
            )?;
            non_negative("fuel.co2_kg_per_kg", f.co2_kg_per_kg)?;
            crate::error::within(
                "fuel.density_kg_per_l",
                f.density_kg_per_l,
                0.3,
                1.5,
                "a liquid fuel's density in kg/L: gasoline 0.74, diesel 0.84",
            )?;
            crate::error::within(
                "fuel.lower_heating_value_mj_per_kg",
                f.lower_heating_value_mj_per_kg,
                10.0,
                150.0,
                "in MJ/kg: gasoline 42.6, methanol 20, hydrogen 120",
            )?;
            crate::error::within(
                "fuel.co2_kg_per_kg",
                f.co2_kg_per_kg,
                0.0,
                5.0,
                "kg of CO2 per kg of fuel: gasoline 3.1",
            )?;
            if let Some(t) = &self.thermal {
                t.validate().map_err(|e| e.within("thermal"))?;
            }
            let m = &f.rate_map_gps;
            for i in 0..m.rows().len() {
                for j in 0..m.cols().len() {
                    if m.at(i, j) < 0.0 {
                        return Err(ParamError::new(
                            format!("fuel.rate_map_gps.rate_gps[{i}][{j}]"),
                            m.at(i, j),
                            "fuel rates must be >= 0",
                        ));
                    }
                    crate::error::within(
                        &format!("fuel.rate_map_gps.rate_gps[{i}][{j}]"),
                        m.at(i, j),
                        0.0,
                        MAX_FUEL_RATE_GPS,
                        "g/s: a car's engine burns up to 10, a 1100 kW engine about 80",
                    )?;
                }
            }
        }
        Ok(())
    }
}

/// The largest torque a torque map may give (and, negated, the strongest closed-throttle drag),
/// N m: a car's engine gives up to about 600, the largest truck engines 3500; beyond this the
/// integrator fails or crawls instead of giving an answer.
pub const MAX_MAP_TORQUE_NM: f64 = 10_000.0;

/// The largest fuel rate a fuel map may give, g/s.
pub const MAX_FUEL_RATE_GPS: f64 = 1000.0;

/// The torque map's values: within +-[`MAX_MAP_TORQUE_NM`], and at every speed the full-throttle
/// torque (last row) at least the closed-throttle torque (first row), so that the pedal opens
/// the engine rather than closing it.
fn torque_map(m: &Table2d) -> Result<(), ParamError> {
    let last = m.rows().len() - 1;
    for j in 0..m.cols().len() {
        for i in 0..=last {
            crate::error::within(
                &format!("torque_map_nm.torque_nm[{i}][{j}]"),
                m.at(i, j),
                -MAX_MAP_TORQUE_NM,
                MAX_MAP_TORQUE_NM,
                "N m: a car's engine gives up to about 600, a truck's 3500",
            )?;
        }
        if m.at(last, j) < m.at(0, j) {
            return Err(ParamError::new(
                format!("torque_map_nm.torque_nm[{last}][{j}]"),
                m.at(last, j),
                format!(
                    "the torque at the highest throttle ({} %) must be at least the torque at the lowest ({} %: {} N m) at each speed ({} rpm)",
                    m.rows()[last],
                    m.rows()[0],
                    m.at(0, j),
                    m.cols()[j]
                ),
            ));
        }
    }
    Ok(())
}

/// The engine with its derived constants, ready for the inner loop.
#[derive(Debug, Clone)]
pub struct Engine {
    /// The parameters it was built from.
    pub params: EngineParams,
    /// `J_e` in kg m^2.
    pub inertia: f64,
    /// Speed limits in rad/s.
    pub w_min: f64,
    /// Upper speed limit in rad/s.
    pub w_max: f64,
    /// The torque map's row at throttle 0 as a table of its own (the same breakpoints, values
    /// and extrapolation), when the map's first row is at 0 %: the map's closed-throttle
    /// torque `T(0, w)` is then a lookup in it (the same arithmetic, one axis searched).
    closed_row: Option<Table1d>,
}

impl Engine {
    /// Validates and builds.
    pub fn new(params: EngineParams) -> Result<Self, ParamError> {
        params.validate()?;
        let m = &params.torque_map_nm;
        let closed_row = (m.rows()[0] == 0.0)
            .then(|| {
                let z = (0..m.cols().len()).map(|j| m.at(0, j)).collect();
                Table1d::new(m.cols().to_vec(), z, m.extrapolation()).ok()
            })
            .flatten();
        Ok(Engine {
            closed_row,
            inertia: params.inertia_kgm2,
            w_min: rpm_to_rad_s(params.speed_min_rpm),
            w_max: rpm_to_rad_s(params.speed_max_rpm),
            params,
        })
    }

    /// Engine torque in N m at `throttle_pct` and engine speed `w` in rad/s.
    #[inline]
    pub fn torque(&self, throttle_pct: f64, w: f64, hint: &mut Hint2d) -> f64 {
        self.params
            .torque_map_nm
            .eval_hint(throttle_pct, w * RPM_PER_RAD_S, hint)
    }

    /// The torque map's row at throttle 0 as a table of its own, when the map's first row is at
    /// 0 % (a lookup in it is the same arithmetic as the map's at throttle 0).
    pub fn closed_row(&self) -> Option<&Table1d> {
        self.closed_row.as_ref()
    }

    /// The map's closed-throttle torque `T(0, w)`, N m: [`Engine::torque`] at throttle 0, bit
    /// for bit, by a lookup in the closed row when there is one (one axis searched; `hint`'s
    /// column is kept, its row is not needed).
    #[inline]
    pub fn closed_torque(&self, w: f64, hint: &mut Hint2d) -> f64 {
        match &self.closed_row {
            Some(row) => row.eval_hint(w * RPM_PER_RAD_S, &mut hint.col),
            None => self.torque(0.0, w, hint),
        }
    }

    /// [`Engine::closed_torque`] with the segments of `hint` (a lookup at the same speed) tried
    /// first and `hint` left as it is.
    #[inline]
    pub fn closed_map_torque(&self, w: f64, hint: &Hint2d) -> f64 {
        let mut h = *hint;
        self.closed_torque(w, &mut h)
    }

    /// Throttle after the idle controller, %.
    #[inline]
    pub fn effective_throttle(&self, throttle_pct: f64, w: f64) -> f64 {
        match &self.params.idle {
            Some(i) => {
                let add = (i.gain_pct_per_rpm * (i.target_speed_rpm - w * RPM_PER_RAD_S))
                    .clamp(0.0, i.max_throttle_pct);
                throttle_pct.max(add)
            }
            None => throttle_pct,
        }
    }

    /// Engine torque and fuel rate at the driver's `throttle_pct` (before the idle controller)
    /// and speed `w`: `(throttle used, torque N m, fuel g/s)`.
    #[inline]
    pub fn operate(&self, throttle_pct: f64, w: f64, hint: &mut Hint2d) -> (f64, f64, f64) {
        self.operate_at(throttle_pct, w, None, hint)
    }

    /// As [`operate`](Self::operate) at engine temperature `temp_c` (`None` or no thermal
    /// model: warm): a cold engine delivers its extra friction less and burns more
    /// (see [`thermal`](crate::powertrain::thermal)).
    #[inline]
    pub fn operate_at(
        &self,
        throttle_pct: f64,
        w: f64,
        temp_c: Option<f64>,
        hint: &mut Hint2d,
    ) -> (f64, f64, f64) {
        self.operate_hinted(throttle_pct, w, temp_c, hint, &mut Hint2d::default())
    }

    /// [`operate_at`](Self::operate_at) with a segment hint `fuel_hint` for the fuel map too.
    #[inline]
    pub fn operate_hinted(
        &self,
        throttle_pct: f64,
        w: f64,
        temp_c: Option<f64>,
        hint: &mut Hint2d,
        fuel_hint: &mut Hint2d,
    ) -> (f64, f64, f64) {
        self.operate_closed(throttle_pct, w, temp_c, None, hint, fuel_hint)
    }

    /// [`operate_hinted`](Self::operate_hinted) with the map's closed-throttle torque at `w`,
    /// `T(0, w)`, when the caller has it (`closed_nm`, the same value the map gives: it is then
    /// not looked up again for the cold friction or the rev limiter).
    #[inline(always)]
    pub fn operate_closed(
        &self,
        throttle_pct: f64,
        w: f64,
        temp_c: Option<f64>,
        closed_nm: Option<f64>,
        hint: &mut Hint2d,
        fuel_hint: &mut Hint2d,
    ) -> (f64, f64, f64) {
        let (thr, torque, cold_nm, enrich, fuel_factor) =
            self.parts(throttle_pct, w, temp_c, closed_nm, hint);
        let fuel = self.fuel_rate_gps(thr, w, torque, enrich * fuel_factor, |m, n, t| {
            m.eval_hint(n, t, fuel_hint)
        });
        (thr, torque - cold_nm, fuel)
    }

    /// The fuel rate of [`operate_closed`](Self::operate_closed), g/s, at the throttle `thr`
    /// after the idle controller, speed `w`, the warm torque after the rev limiter `torque_nm`
    /// and the product `factor` of the cold enrichment and the rev limiter's fuel factor
    /// (`FuelParams`' rule; 0 without a fuel model). `lookup(map, n, T)` reads the fuel map
    /// (`map.eval_hint(n, T, hint)` or the same values another way).
    #[inline(always)]
    pub fn fuel_rate_gps(
        &self,
        thr: f64,
        w: f64,
        torque_nm: f64,
        factor: f64,
        lookup: impl FnOnce(&Table2d, f64, f64) -> f64,
    ) -> f64 {
        let n = w * RPM_PER_RAD_S;
        match &self.params.fuel {
            None => 0.0,
            Some(f) => {
                if f.overrun_cutoff && thr <= 0.0 && n > f.cutoff_min_speed_rpm {
                    0.0
                } else {
                    let mapped = lookup(&f.rate_map_gps, n, torque_nm.max(0.0));
                    factor * mapped.max(f.idle_rate_gps)
                }
            }
        }
    }

    /// The rev limiter's share of fuel cut at `w`, 0..1: `clamp((n - (n_cut - band)) / band, 0,
    /// 1)` (0 without a limiter). The torque is blended towards closed throttle by it.
    #[inline]
    pub fn rev_limit_share(&self, w: f64) -> f64 {
        match &self.params.rev_limiter {
            Some(r) => {
                let n = w * RPM_PER_RAD_S;
                ((n - (r.cut_speed_rpm - r.band_rpm)) / r.band_rpm).clamp(0.0, 1.0)
            }
            None => 0.0,
        }
    }

    /// The brake torque of [`operate_at`](Self::operate_at) alone (no fuel lookup), N m.
    #[inline]
    pub fn torque_at(
        &self,
        throttle_pct: f64,
        w: f64,
        temp_c: Option<f64>,
        hint: &mut Hint2d,
    ) -> f64 {
        let (_, torque, cold_nm, _, _) = self.parts(throttle_pct, w, temp_c, None, hint);
        torque - cold_nm
    }

    /// `(throttle after the idle controller, torque after the rev limiter, cold friction,
    /// enrichment factor, rev-limiter fuel factor)`; `closed_nm` is the map's `T(0, w)` when the
    /// caller has it.
    #[inline(always)]
    fn parts(
        &self,
        throttle_pct: f64,
        w: f64,
        temp_c: Option<f64>,
        closed_nm: Option<f64>,
        hint: &mut Hint2d,
    ) -> (f64, f64, f64, f64, f64) {
        let thr = self.effective_throttle(throttle_pct, w);
        let mut torque = self.torque(thr, w, hint);
        // The closed-throttle torque, when needed: the lookup just made if it was at throttle 0.
        let closed = |hint: &Hint2d| {
            if thr == 0.0 {
                torque
            } else if let Some(c) = closed_nm {
                c
            } else {
                self.closed_map_torque(w, hint)
            }
        };
        let cold = match (&self.params.thermal, temp_c) {
            (Some(t), Some(temp)) => t.cold_terms(temp),
            _ => None,
        };
        let (cold_nm, enrich) = match cold {
            Some((friction, enrich)) => (friction * closed(hint).abs(), enrich),
            None => (0.0, 1.0),
        };
        let mut fuel_factor = 1.0;
        if self.params.rev_limiter.is_some() {
            let s = self.rev_limit_share(w);
            if s > 0.0 {
                let closed = closed(hint);
                torque = (1.0 - s) * torque + s * closed;
                fuel_factor = 1.0 - s;
            }
        }
        (thr, torque, cold_nm, enrich, fuel_factor)
    }

    /// Limited-integrator derivative: zero at a limit while pointing outwards.
    #[inline]
    pub fn limited_derivative(&self, w: f64, dw: f64) -> f64 {
        let lsat = w <= self.w_min;
        let usat = w >= self.w_max;
        if (!lsat && !usat) || (lsat && dw > 0.0) || (usat && dw < 0.0) {
            dw
        } else {
            0.0
        }
    }

    /// The speed clamped into the limits.
    #[inline]
    pub fn clamp(&self, w: f64) -> f64 {
        if w >= self.w_max {
            self.w_max
        } else if w <= self.w_min {
            self.w_min
        } else {
            w
        }
    }
}

/// A serde adapter module `$m` for a [`Table2d`] written in files as
/// `{ $rows = [..], $cols = [..], $vals = [[..]], extrapolation }` (unit-suffixed names); errors
/// name the key path `$path`.
macro_rules! table2d_serde {
    ($(#[$doc:meta])* $m:ident, $rows:ident, $cols:ident, $vals:ident, $path:literal) => {
        $(#[$doc])*
        mod $m {
            use serde::{Deserialize, Deserializer, Serialize, Serializer};

            use crate::table::{named, Extrapolation, Table2d};

            #[derive(Serialize, Deserialize)]
            #[serde(deny_unknown_fields)]
            struct Spec {
                $rows: Vec<f64>,
                $cols: Vec<f64>,
                $vals: Vec<Vec<f64>>,
                #[serde(default)]
                extrapolation: Extrapolation,
            }

            pub fn serialize<S: Serializer>(t: &Table2d, s: S) -> Result<S::Ok, S::Error> {
                Spec {
                    $rows: t.rows().to_vec(),
                    $cols: t.cols().to_vec(),
                    $vals: (0..t.rows().len())
                        .map(|i| (0..t.cols().len()).map(|j| t.at(i, j)).collect())
                        .collect(),
                    extrapolation: t.extrapolation(),
                }
                .serialize(s)
            }

            pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Table2d, D::Error> {
                let s = Spec::deserialize(d)?;
                named::table2d(
                    stringify!($rows),
                    s.$rows,
                    stringify!($cols),
                    s.$cols,
                    stringify!($vals),
                    s.$vals,
                    s.extrapolation,
                )
                .map_err(|e| serde::de::Error::custom(format!(concat!($path, ".{}"), e)))
            }
        }
    };
}

table2d_serde!(
    /// The engine map in files.
    torque_map_serde,
    throttle_pct,
    speed_rpm,
    torque_nm,
    "engine.torque_map_nm"
);
table2d_serde!(
    /// The fuel map in files.
    fuel_map_serde,
    speed_rpm,
    torque_nm,
    rate_gps,
    "engine.fuel.rate_map_gps"
);
