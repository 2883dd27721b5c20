//! Engine maps for any gasoline car from the four measured EPA ALPHA engines, normalised.
//!
//! Normalisation: brake mean effective pressure against the speed fraction, and the fuel as
//! fuel-energy mean effective pressure (the fuel's chemical energy per cycle per displacement),
//!
//! ```text
//! s    = n / n_rated                                      speed fraction
//! BMEP = 4 pi T / V_d                                     brake mean effective pressure, Pa (4-stroke)
//! FuMEP = 120 m_f' LHV / (n V_d)                          fuel mean effective pressure, Pa (n in rpm, m_f' kg/s)
//! ```
//!
//! Per source engine and measured speed, FuMEP is fitted as a Willans line with curvature,
//! `FuMEP = a + b BMEP + c BMEP^2` (least squares over that speed's points; continued linearly with
//! the end slope above the highest tested BMEP); `a`, `b`, `c` are interpolated linearly in `s`
//! between the measured speeds and held beyond them. The generic engine is the mean of the four:
//!
//! ```text
//! FuMEP_gen(s, BMEP) = (1/4) sum_k FuMEP_k(s, BMEP)
//! m_f'(n, T) = f_tech FuMEP_gen(n / n_rated, 4 pi T / V_d) n V_d / (120 LHV)   fuel map of the car (f_tech: spec::Rules)
//! ```
//!
//! The full-load curve is the
//! mean normalised shape `BMEP_max(s) / max BMEP_max` of the highest tested torques (the three
//! naturally aspirated engines for NA cars, the EcoBoost for turbocharged ones), held beyond the
//! measured speeds up to `s = 1` and falling as `1/s^2` (power as `1/s`) above it; it is scaled so
//! that its peak power is the rated power.
//!
//! Why the speed fraction and not the mean piston speed: the stroke is not public for most cars
//! (not in EPA's Test Car List), and the rated speed fixes where an engine's breathing falls off;
//! fuel MEP at a given BMEP depends only weakly on either. Measured: the mean piston speed
//! `c_m = 2 L n / 60` as the axis instead, with the stroke estimated from the displacement and
//! cylinder count by the sources' mean bore/stroke ratio (0.97; `L = (4 V_d / (z pi 0.97^2))^(1/3)`),
//! is worse on the sources (fuel-weighted MAE 5.2 / 4.6 / 6.8 / 7.8 % against 5.4 / 2.7 / 7.5 /
//! 7.4 %) and on the training fleet (quasi-static, bias removed: city MAE 5.60 % either way,
//! highway 3.66 % against 3.47 %), and leaves the error's correlation with the N/V ratio as it was
//! (r = +0.25 against +0.26), so it is not used (`docs/validation.md`). The error this normalisation leaves on
//! the four source engines themselves is [`source_errors`] (fuel-weighted mean absolute and mean
//! signed error of the generic map against each engine's measured points; quoted in
//! `docs/validation.md`).

use std::sync::OnceLock;

/// Gasoline lower heating value used for the generated maps, MJ/kg (EPA Tier 2 certification
/// gasoline, about 42.9 MJ/kg).
pub const LHV_MJ_PER_KG: f64 = 42.9;

/// A measured source engine.
#[derive(Debug, Clone, Copy)]
pub struct SourceEngine {
    /// Name.
    pub name: &'static str,
    /// Displacement, L.
    pub displacement_l: f64,
    /// Rated-power speed, rpm (manufacturer rating).
    pub rated_speed_rpm: f64,
    /// Lower heating value of its test fuel, MJ/kg (implied by the source's efficiency column).
    pub lhv_mj_per_kg: f64,
    /// Turbocharged.
    pub turbo: bool,
    /// The measured points, `speed_rpm,torque_Nm,fuel_gps,...`.
    csv: &'static str,
}

/// The four EPA ALPHA engines (`data/engines/epa_alpha/`, public domain).
pub const SOURCES: [SourceEngine; 4] = [
    SourceEngine {
        name: "2014 Mazda 2.0 L SKYACTIV-G",
        displacement_l: 1.998,
        rated_speed_rpm: 6000.0,
        lhv_mj_per_kg: 41.84,
        turbo: false,
        csv: include_str!("../../../../data/engines/epa_alpha/epa_2014_mazda_skyactivg_2L0_LEVIII_fuelmapdata.csv"),
    },
    SourceEngine {
        name: "2013 GM 2.5 L Ecotec LCV",
        displacement_l: 2.457,
        rated_speed_rpm: 6300.0,
        lhv_mj_per_kg: 41.05,
        turbo: false,
        csv: include_str!("../../../../data/engines/epa_alpha/epa_2013_chevrolet_ecotec_2L5_LCV_E10_fuelmapdata.csv"),
    },
    SourceEngine {
        name: "2015 Ford 2.7 L EcoBoost V6",
        displacement_l: 2.694,
        rated_speed_rpm: 5750.0,
        lhv_mj_per_kg: 42.91,
        turbo: true,
        csv: include_str!("../../../../data/engines/epa_alpha/epa_2015_ford_ecoboost_2L7_V6_tier2_fuelmapdata.csv"),
    },
    SourceEngine {
        name: "2014 GM 4.3 L EcoTec3 LV3 V6",
        displacement_l: 4.3,
        rated_speed_rpm: 5300.0,
        lhv_mj_per_kg: 42.89,
        turbo: false,
        csv: include_str!("../../../../data/engines/epa_alpha/epa_2014_chevrolet_ecotec3_4L3_V6_LV3_tier2_fuelmapdata.csv"),
    },
];

/// One measured point, normalised: `(s, BMEP bar, FuMEP bar)`.
type Point = (f64, f64, f64);

/// One measured speed of a fitted engine.
#[derive(Debug, Clone, Copy)]
struct Row {
    s: f64,
    /// `a, b, c` of `FuMEP = a + b BMEP + c BMEP^2`, bar.
    coef: [f64; 3],
    /// Highest tested BMEP at this speed, bar.
    bmep_max: f64,
}

/// A source engine fitted row by row.
#[derive(Debug, Clone)]
struct Fitted {
    rows: Vec<Row>,
    points: Vec<Point>,
    /// Weights of the points (fuel rate, g/s).
    weights: Vec<f64>,
}

/// `(s, BMEP, FuMEP)` points of a source engine, in bar, and their fuel rates.
fn points(e: &SourceEngine) -> (Vec<Point>, Vec<f64>) {
    let vd = e.displacement_l * 1e-3;
    let mut pts = Vec::new();
    let mut w = Vec::new();
    for line in e.csv.lines().skip(1) {
        let f: Vec<f64> = line
            .split(',')
            .take(3)
            .filter_map(|x| x.trim().parse().ok())
            .collect();
        if let [n, t, gps] = f[..] {
            if n > 0.0 && gps > 0.0 {
                let bmep = 4.0 * std::f64::consts::PI * t / vd / 1e5;
                let fumep = 120.0 * gps * 1e-3 * e.lhv_mj_per_kg * 1e6 / (n * vd) / 1e5;
                pts.push((n / e.rated_speed_rpm, bmep, fumep));
                w.push(gps);
            }
        }
    }
    (pts, w)
}

/// Least-squares `y = a + b x + c x^2` (linear below four points).
fn fit_quadratic(xy: &[(f64, f64)]) -> [f64; 3] {
    let n = xy.len() as f64;
    let (mut sx, mut sx2, mut sx3, mut sx4, mut sy, mut sxy, mut sx2y) =
        (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
    for &(x, y) in xy {
        sx += x;
        sx2 += x * x;
        sx3 += x * x * x;
        sx4 += x * x * x * x;
        sy += y;
        sxy += x * y;
        sx2y += x * x * y;
    }
    let linear = || {
        let d = n * sx2 - sx * sx;
        if d.abs() < 1e-12 {
            [sy / n.max(1.0), 0.0, 0.0]
        } else {
            let b = (n * sxy - sx * sy) / d;
            [(sy - b * sx) / n, b, 0.0]
        }
    };
    if xy.len() < 4 {
        return linear();
    }
    let m = [[n, sx, sx2], [sx, sx2, sx3], [sx2, sx3, sx4]];
    let r = [sy, sxy, sx2y];
    let det = |m: &[[f64; 3]; 3]| {
        m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
            - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
            + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
    };
    let d = det(&m);
    if d.abs() < 1e-9 {
        return linear();
    }
    let mut out = [0.0; 3];
    for (k, o) in out.iter_mut().enumerate() {
        let mut mk = m;
        for i in 0..3 {
            mk[i][k] = r[i];
        }
        *o = det(&mk) / d;
    }
    out
}

fn fit(e: &SourceEngine) -> Fitted {
    let (pts, weights) = points(e);
    let mut speeds: Vec<f64> = pts.iter().map(|p| p.0).collect();
    speeds.sort_by(f64::total_cmp);
    speeds.dedup_by(|a, b| (*a - *b).abs() < 1e-9);
    let rows = speeds
        .iter()
        .map(|&s| {
            let xy: Vec<(f64, f64)> = pts
                .iter()
                .filter(|p| (p.0 - s).abs() < 1e-9)
                .map(|p| (p.1, p.2))
                .collect();
            let bmep_max = xy.iter().map(|p| p.0).fold(f64::NEG_INFINITY, f64::max);
            Row {
                s,
                coef: fit_quadratic(&xy),
                bmep_max,
            }
        })
        .collect();
    Fitted {
        rows,
        points: pts,
        weights,
    }
}

fn fitted() -> &'static [Fitted] {
    static F: OnceLock<Vec<Fitted>> = OnceLock::new();
    F.get_or_init(|| SOURCES.iter().map(fit).collect())
}

/// Linear interpolation of `f(row)` over the rows' `s`, held beyond them.
fn interp(rows: &[Row], s: f64, f: impl Fn(&Row) -> f64) -> f64 {
    let last = rows.len() - 1;
    if s <= rows[0].s {
        return f(&rows[0]);
    }
    if s >= rows[last].s {
        return f(&rows[last]);
    }
    let i = rows
        .partition_point(|r| r.s <= s)
        .saturating_sub(1)
        .min(last - 1);
    let l = (s - rows[i].s) / (rows[i + 1].s - rows[i].s);
    f(&rows[i]) + l * (f(&rows[i + 1]) - f(&rows[i]))
}

/// FuMEP of one fitted engine at `(s, bmep)`, bar.
fn fumep_of(e: &Fitted, s: f64, bmep: f64) -> f64 {
    let row_val = |r: &Row| {
        let [a, b, c] = r.coef;
        let x = bmep.min(r.bmep_max);
        let y = a + b * x + c * x * x;
        if bmep > r.bmep_max {
            y + (b + 2.0 * c * r.bmep_max) * (bmep - r.bmep_max)
        } else {
            y
        }
    };
    interp(&e.rows, s, row_val)
}

/// The generic FuMEP at speed fraction `s` and `bmep_bar`, bar (mean of the four engines).
pub fn generic_fumep_bar(s: f64, bmep_bar: f64) -> f64 {
    let f = fitted();
    f.iter().map(|e| fumep_of(e, s, bmep_bar)).sum::<f64>() / f.len() as f64
}

/// The normalised full-load shape `BMEP_max(s) / max BMEP_max` (NA or turbo set; module docs).
pub fn full_load_shape(s: f64, turbo: bool) -> f64 {
    let f = fitted();
    let set: Vec<&Fitted> = SOURCES
        .iter()
        .zip(f)
        .filter(|(src, _)| src.turbo == turbo)
        .map(|(_, e)| e)
        .collect();
    let shape = |s: f64| {
        set.iter()
            .map(|e| {
                let peak = e.rows.iter().map(|r| r.bmep_max).fold(0.0, f64::max);
                interp(&e.rows, s, |r| r.bmep_max) / peak
            })
            .sum::<f64>()
            / set.len() as f64
    };
    if s <= 1.0 {
        shape(s)
    } else {
        shape(1.0) / (s * s)
    }
}

/// Error of the generic map on each source engine's own points: `(name, fuel-weighted mean
/// absolute error %, fuel-weighted mean signed error %, points)`; also of each engine's own fit
/// (the second pair) to show what the fit form leaves.
pub fn source_errors() -> Vec<(&'static str, f64, f64, f64, f64, usize)> {
    SOURCES
        .iter()
        .zip(fitted())
        .map(|(src, e)| {
            let (mut wa, mut ws, mut oa, mut os, mut wsum) = (0.0, 0.0, 0.0, 0.0, 0.0);
            for (p, w) in e.points.iter().zip(&e.weights) {
                let g = generic_fumep_bar(p.0, p.1);
                let own = fumep_of(e, p.0, p.1);
                let rel = (g - p.2) / p.2;
                let rel_own = (own - p.2) / p.2;
                wa += w * rel.abs();
                ws += w * rel;
                oa += w * rel_own.abs();
                os += w * rel_own;
                wsum += w;
            }
            (
                src.name,
                100.0 * wa / wsum,
                100.0 * ws / wsum,
                100.0 * oa / wsum,
                100.0 * os / wsum,
                e.points.len(),
            )
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_source_parses_and_fits() {
        for (src, e) in SOURCES.iter().zip(fitted()) {
            assert!(e.points.len() > 200, "{}: {}", src.name, e.points.len());
            assert!(e.rows.len() >= 14, "{}", src.name);
        }
    }

    #[test]
    fn generic_map_is_plausible() {
        // Fuel rises with load; peak brake efficiency BMEP / FuMEP in 0.33..0.38.
        let mut best: f64 = 0.0;
        for s in [0.15, 0.3, 0.5, 0.7, 0.9] {
            let mut prev = generic_fumep_bar(s, 0.0);
            assert!(prev > 0.0);
            for k in 1..=12 {
                let b = k as f64;
                let f = generic_fumep_bar(s, b);
                assert!(f > prev, "s {s} bmep {b}");
                best = best.max(b / f);
                prev = f;
            }
        }
        assert!((0.33..0.39).contains(&best), "{best}");
        // The shapes peak at 1 and fall beyond rated speed.
        for turbo in [false, true] {
            let peak = (1..=110)
                .map(|k| full_load_shape(k as f64 / 100.0, turbo))
                .fold(0.0, f64::max);
            assert!((peak - 1.0).abs() < 0.02, "{peak}");
            assert!(full_load_shape(1.1, turbo) < full_load_shape(1.0, turbo));
        }
    }

    #[test]
    fn normalisation_error_on_the_sources_is_bounded() {
        for (name, mae, bias, own_mae, _, _) in source_errors() {
            println!(
                "{name}: generic MAE {mae:.2} % bias {bias:+.2} %, own fit MAE {own_mae:.2} %"
            );
            assert!(own_mae < 4.0, "{name}: own fit {own_mae}");
            assert!(mae < 10.0, "{name}: generic {mae}");
        }
    }
}
