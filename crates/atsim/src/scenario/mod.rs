//! Scenarios: the driver's inputs over time (throttle, brake, grade) and the run's duration.
//!
//! Each input is a [`Signal`]: points `(t_i, v_i)` with strictly increasing times within
//! `0..=MAX_DURATION_S` (24 h) and either linear interpolation between them or `previous` (hold
//! each value until the next point). Before the first point the first value holds, after the last
//! the last value. At a jump of a `previous` signal the integrator lands on the jump and sees the
//! old value up to it and the new one after it.
//!
//! Built-in manoeuvres are those of the benchmark (throttle %, brake at the wheels in N m; the
//! benchmark's 325 lbf ft is 440.64 N m):
//!
//! | name | throttle | brake | duration |
//! |---|---|---|---|
//! | `passing` | 60 % falling to 40 % at 14.9 s, 100 % at 15 s, then falling toward 0 % at 100 s | 0 | 30 s |
//! | `gradual-acceleration` | 13.4 % rising to 24 % at 50 s | 0 | 50 s |
//! | `hard-braking` | 50 %, 1 % from 5.1 s | 440.6 N m from 10 s | 50 s |
//! | `coasting` | 80 %, 1 % from 4.8 s | 0 | 50 s |
//! | `full-throttle` | 100 % | 0 | 30 s |
//!
//! A scenario file (TOML) gives any other input:
//!
//! ```toml
//! duration_s = 30
//! [throttle_pct]            # 0..100
//! interpolation = "linear"  # or "previous"
//! points = [[0, 60], [14.9, 40], [15, 100], [100, 0]]
//! [brake_nm]                # optional, 0..1e5 N m
//! interpolation = "previous"
//! points = [[0, 0]]
//! [grade_pct]               # optional, + uphill
//! points = [[0, 0]]
//! [gear]                    # optional: prescribed gear, bypasses the shift map
//! interpolation = "previous"
//! points = [[0, 1], [3, 2], [8, 3]]
//! ```

pub mod cycle;

use serde::{Deserialize, Serialize};

use crate::error::{syntax_error, ParamError};
use crate::units::NM_PER_LBF_FT;

/// Longest scenario or drive cycle, s (24 h): beyond it a run is a hang, not a test.
pub const MAX_DURATION_S: f64 = 86_400.0;

/// How a signal goes from one point to the next.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Interpolation {
    /// Straight line between points.
    #[default]
    Linear,
    /// Hold each value until the next point.
    Previous,
}

/// A piecewise input signal.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Signal {
    /// Interpolation between points.
    #[serde(default)]
    pub interpolation: Interpolation,
    /// `[time_s, value]` points, times strictly increasing.
    #[serde(deserialize_with = "pairs")]
    pub points: Vec<[f64; 2]>,
}

/// `points` as pairs: a point of another length is an error (serde's `[f64; 2]` would drop a
/// third number without a word).
fn pairs<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Vec<[f64; 2]>, D::Error> {
    let points: Vec<Vec<f64>> = Vec::deserialize(d)?;
    points
        .into_iter()
        .enumerate()
        .map(|(i, p)| match p[..] {
            [t, v] => Ok([t, v]),
            _ => Err(serde::de::Error::custom(format!(
                "points[{i}] has {} numbers: each point is [time_s, value]",
                p.len()
            ))),
        })
        .collect()
}

impl Signal {
    /// A constant signal.
    pub fn constant(v: f64) -> Self {
        Signal {
            interpolation: Interpolation::Previous,
            points: vec![[0.0, v]],
        }
    }

    /// A signal through `points` with `interpolation`.
    pub fn new(interpolation: Interpolation, points: Vec<[f64; 2]>) -> Self {
        Signal {
            interpolation,
            points,
        }
    }

    /// Checks the points: at least one, times within `0..=MAX_DURATION_S` and strictly
    /// increasing, finite values in `range`.
    pub fn validate(
        &self,
        name: &str,
        range: (f64, f64),
        range_rule: &str,
    ) -> Result<(), ParamError> {
        if self.points.is_empty() {
            return Err(ParamError::new(
                format!("{name}.points"),
                "[]",
                "needs at least one [time_s, value] point",
            ));
        }
        for (i, p) in self.points.iter().enumerate() {
            let field = format!("{name}.points[{i}]");
            if !(0.0..=MAX_DURATION_S).contains(&p[0]) {
                return Err(ParamError::new(
                    field,
                    p[0],
                    format!(
                        "time must be a finite number within 0..={MAX_DURATION_S} s (a run lasts at most {} h)",
                        MAX_DURATION_S / 3600.0
                    ),
                ));
            }
            if !p[1].is_finite() {
                return Err(ParamError::new(
                    field,
                    p[1],
                    "value must be a finite number",
                ));
            }
            if i > 0 && p[0] <= self.points[i - 1][0] {
                return Err(ParamError::new(
                    field,
                    format!("[{}, {}]", p[0], p[1]),
                    format!(
                        "times must be strictly increasing, but {} does not come after {}",
                        p[0],
                        self.points[i - 1][0]
                    ),
                ));
            }
            if p[1] < range.0 || p[1] > range.1 {
                return Err(ParamError::new(field, p[1], range_rule));
            }
        }
        Ok(())
    }

    /// Value at `t`; `left` asks for the left limit (the value just before `t`).
    #[inline]
    pub fn eval(&self, t: f64, left: bool, hint: &mut usize) -> f64 {
        let p = &self.points;
        let n = p.len();
        if n == 1 || t < p[0][0] || (left && t <= p[0][0]) {
            return p[0][1];
        }
        // Segment i with p[i].t <= t < p[i+1].t (or <= for the left limit).
        let after = |i: usize| if left { t <= p[i][0] } else { t < p[i][0] };
        let mut i = (*hint).min(n - 1);
        let starts = if left { p[i][0] < t } else { p[i][0] <= t };
        if !(starts && (i + 1 == n || after(i + 1))) {
            i = if left {
                p.partition_point(|q| q[0] < t).saturating_sub(1)
            } else {
                p.partition_point(|q| q[0] <= t).saturating_sub(1)
            };
            *hint = i;
        }
        if i + 1 >= n {
            return p[n - 1][1];
        }
        match self.interpolation {
            Interpolation::Previous => p[i][1],
            Interpolation::Linear => {
                let lambda = (t - p[i][0]) / (p[i + 1][0] - p[i][0]);
                p[i][1] + lambda * (p[i + 1][1] - p[i][1])
            }
        }
    }

    /// The least value on `[t0, t1]` (`t0 <= t1`): the least of [`Signal::eval`] at the ends
    /// (right limits) and of the points between. (Linear interpolation's rounding may put a
    /// value between two points an ulp below both: a caller compares with a margin.)
    pub fn min_over(&self, t0: f64, t1: f64, hint: &mut usize) -> f64 {
        let p = &self.points;
        let a = self.eval(t0, false, hint);
        if t1 <= t0 {
            return a;
        }
        // The first point after t0: the one after t0's segment (`eval` found it).
        let first = if t0 < p[0][0] {
            0
        } else {
            (*hint).min(p.len() - 1) + 1
        };
        let mut low = a.min(self.eval(t1, false, hint));
        for q in p[first..].iter().take_while(|q| q[0] < t1) {
            low = low.min(q[1]);
        }
        low
    }

    /// Times of the points after the first one.
    pub fn breakpoints(&self) -> impl Iterator<Item = f64> + '_ {
        self.points.iter().skip(1).map(|p| p[0])
    }

    /// Whether the signal jumps at its breakpoints.
    pub fn jumps(&self) -> bool {
        self.interpolation == Interpolation::Previous && self.points.len() > 1
    }
}

/// The inputs of one run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Run length, s.
    pub duration_s: f64,
    /// Throttle, %.
    pub throttle_pct: Signal,
    /// Brake torque at the wheels, N m.
    #[serde(default = "zero_signal")]
    pub brake_nm: Signal,
    /// Road grade, %, + uphill.
    #[serde(default = "zero_signal")]
    pub grade_pct: Signal,
    /// Prescribed gear (1-based, held between points): when given, the shift map is bypassed
    /// and the gear follows this signal, changing at the shift controller's ticks.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gear: Option<Signal>,
}

fn zero_signal() -> Signal {
    Signal::constant(0.0)
}

/// Why a scenario file could not be read.
pub type ScenarioError = crate::error::FileError;

impl Scenario {
    /// Checks the prescribed gears (if any) against a gearbox of `gears` gears: a point beyond
    /// it is refused as `gear.points[i]`.
    pub fn check_gears(&self, gears: usize) -> Result<(), ParamError> {
        let Some(g) = &self.gear else {
            return Ok(());
        };
        match g
            .points
            .iter()
            .enumerate()
            .find(|(_, p)| p[1] as usize > gears)
        {
            Some((i, p)) => Err(ParamError::new(
                format!("gear.points[{i}]"),
                p[1],
                format!("the gearbox has gears 1..={gears}"),
            )),
            None => Ok(()),
        }
    }

    /// Parses and validates a scenario file's text.
    pub fn from_toml_str(text: &str, source_name: &str) -> Result<Scenario, ScenarioError> {
        let s: Scenario = toml::from_str(text).map_err(|e| syntax_error(source_name, text, &e))?;
        s.validate()
            .map_err(|error| crate::error::invalid_in(source_name, text, error))?;
        Ok(s)
    }

    /// The scenario as TOML text (reads back to the same scenario).
    pub fn to_toml_string(&self) -> String {
        // Serialising plain numbers and arrays cannot fail.
        toml::to_string(self).unwrap_or_default()
    }

    /// Checks every rule.
    pub fn validate(&self) -> Result<(), ParamError> {
        if !(self.duration_s.is_finite() && self.duration_s > 0.0) {
            return Err(ParamError::new(
                "duration_s",
                self.duration_s,
                "must be a finite number greater than 0",
            ));
        }
        if self.duration_s > MAX_DURATION_S {
            return Err(ParamError::new(
                "duration_s",
                self.duration_s,
                format!("must be at most {MAX_DURATION_S} s (24 h)"),
            ));
        }
        self.throttle_pct.validate(
            "throttle_pct",
            (0.0, 100.0),
            "throttle must lie within 0..100 %",
        )?;
        self.brake_nm.validate(
            "brake_nm",
            (0.0, 1e5),
            "brake torque must be >= 0 N m and at most 1e5 N m (a car's wheel brakes)",
        )?;
        self.grade_pct.validate(
            "grade_pct",
            (-100.0, 100.0),
            "grade must lie within -100..100 %",
        )?;
        if let Some(g) = &self.gear {
            g.validate("gear", (1.0, 64.0), "gear must lie within 1..64")?;
            for (i, p) in g.points.iter().enumerate() {
                if p[1].fract() != 0.0 {
                    return Err(ParamError::new(
                        format!("gear.points[{i}]"),
                        p[1],
                        "gear must be a whole number",
                    ));
                }
            }
            if g.interpolation != Interpolation::Previous {
                return Err(ParamError::new(
                    "gear.interpolation",
                    "linear",
                    "a gear signal holds its values: use interpolation = \"previous\"",
                ));
            }
        }
        Ok(())
    }

    /// Breakpoints of all inputs within `(0, duration)`, sorted, with whether each is a jump.
    pub fn breakpoints(&self) -> Vec<(f64, bool)> {
        let mut v: Vec<(f64, bool)> = [&self.throttle_pct, &self.brake_nm, &self.grade_pct]
            .iter()
            .flat_map(|s| s.breakpoints().map(move |t| (t, s.jumps())))
            .filter(|&(t, _)| t > 0.0 && t < self.duration_s)
            .collect();
        v.sort_by(|a, b| a.0.total_cmp(&b.0));
        v.dedup_by(|b, a| {
            if a.0 == b.0 {
                a.1 |= b.1;
                true
            } else {
                false
            }
        });
        v
    }
}

/// A built-in manoeuvre.
#[derive(Debug, Clone, Copy)]
pub struct Maneuver {
    /// Name on the command line.
    pub name: &'static str,
    /// One line for `atsim list`.
    pub description: &'static str,
}

/// The built-in manoeuvres.
pub const MANEUVERS: &[Maneuver] = &[
    Maneuver {
        name: "passing",
        description: "60 % throttle easing to 40 % by 14.9 s, then wide open (kickdown) at 15 s; 30 s (the paper's and the benchmark's manoeuvre)",
    },
    Maneuver {
        name: "gradual-acceleration",
        description: "throttle rising slowly from 13.4 % to 24 % over 50 s",
    },
    Maneuver {
        name: "hard-braking",
        description: "50 % throttle, released to 1 % at 5.1 s, 440.6 N m (325 lbf ft) brake from 10 s; 50 s",
    },
    Maneuver {
        name: "coasting",
        description: "80 % throttle, released to 1 % at 4.8 s, coasting to 50 s",
    },
    Maneuver {
        name: "full-throttle",
        description: "100 % throttle from rest, no brake, 30 s",
    },
];

/// The built-in manoeuvre `name`, or `None`.
pub fn maneuver(name: &str) -> Option<Scenario> {
    use Interpolation::{Linear, Previous};
    let brake_325 = 325.0 * NM_PER_LBF_FT;
    let s = match name {
        "passing" => Scenario {
            duration_s: 30.0,
            throttle_pct: Signal::new(
                Linear,
                vec![[0.0, 60.0], [14.9, 40.0], [15.0, 100.0], [100.0, 0.0]],
            ),
            brake_nm: Signal::constant(0.0),
            grade_pct: Signal::constant(0.0),
            gear: None,
        },
        "gradual-acceleration" => Scenario {
            duration_s: 50.0,
            throttle_pct: Signal::new(Linear, vec![[0.0, 13.4], [50.0, 24.0]]),
            brake_nm: Signal::constant(0.0),
            grade_pct: Signal::constant(0.0),
            gear: None,
        },
        "hard-braking" => Scenario {
            duration_s: 50.0,
            throttle_pct: Signal::new(Previous, vec![[0.0, 50.0], [5.1, 1.0]]),
            brake_nm: Signal::new(Previous, vec![[0.0, 0.0], [10.0, brake_325]]),
            grade_pct: Signal::constant(0.0),
            gear: None,
        },
        "coasting" => Scenario {
            duration_s: 50.0,
            throttle_pct: Signal::new(Previous, vec![[0.0, 80.0], [4.8, 1.0]]),
            brake_nm: Signal::constant(0.0),
            grade_pct: Signal::constant(0.0),
            gear: None,
        },
        "full-throttle" => Scenario {
            duration_s: 30.0,
            throttle_pct: Signal::constant(100.0),
            brake_nm: Signal::constant(0.0),
            grade_pct: Signal::constant(0.0),
            gear: None,
        },
        _ => return None,
    };
    Some(s)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `min_over` is the least of `eval` at fine steps over the interval and at the points in
    /// it (a linear signal's least value lies at a point or an end), with any starting hint.
    #[test]
    fn min_over_is_the_least_value_on_the_interval() {
        let pts = vec![[1.0, 3.0], [2.0, 0.5], [3.0, 2.0], [4.0, 4.0]];
        for interp in [Interpolation::Linear, Interpolation::Previous] {
            let s = Signal::new(interp, pts.clone());
            for (t0, t1) in [
                (0.0, 0.5),
                (0.0, 1.5),
                (1.2, 1.8),
                (1.5, 2.0),
                (1.5, 2.5),
                (2.0, 2.0),
                (2.5, 3.5),
                (0.5, 5.0),
                (3.5, 6.0),
                (4.0, 4.5),
            ] {
                let mut fine = f64::INFINITY;
                for i in 0..=1000 {
                    let t = t0 + (t1 - t0) * i as f64 / 1000.0;
                    fine = fine.min(s.eval(t, false, &mut 0));
                }
                for q in pts.iter().filter(|q| q[0] >= t0 && q[0] <= t1) {
                    fine = fine.min(s.eval(q[0], false, &mut 0));
                }
                for hint in [0, 2, 9] {
                    let mut h = hint;
                    let low = s.min_over(t0, t1, &mut h);
                    assert!(
                        (low - fine).abs() < 1e-12,
                        "{interp:?} [{t0}, {t1}] hint {hint}: {low} against {fine}"
                    );
                }
            }
        }
        assert_eq!(Signal::constant(7.0).min_over(0.0, 9.0, &mut 0), 7.0);
    }

    #[test]
    fn passing_throttle_profile() {
        let s = maneuver("passing").unwrap();
        let mut h = 0;
        let th = |t: f64, h: &mut usize| s.throttle_pct.eval(t, false, h);
        assert_eq!(th(0.0, &mut h), 60.0);
        assert!((th(7.45, &mut h) - 50.0).abs() < 1e-12);
        assert!((th(14.95, &mut h) - 70.0).abs() < 1e-9);
        assert_eq!(th(15.0, &mut h), 100.0);
        assert!((th(30.0, &mut h) - (100.0 - 100.0 * 15.0 / 85.0)).abs() < 1e-9);
        assert_eq!(th(200.0, &mut h), 0.0);
    }

    #[test]
    fn previous_holds_and_left_limit_sees_the_old_value() {
        let s = Signal::new(Interpolation::Previous, vec![[0.0, 1.0], [2.0, 5.0]]);
        let mut h = 0;
        assert_eq!(s.eval(1.999, false, &mut h), 1.0);
        assert_eq!(s.eval(2.0, false, &mut h), 5.0);
        assert_eq!(s.eval(2.0, true, &mut h), 1.0);
        assert_eq!(s.eval(-1.0, false, &mut h), 1.0);
        assert_eq!(s.eval(9.0, true, &mut h), 5.0);
    }

    #[test]
    fn file_round_trip() {
        for m in MANEUVERS {
            let s = maneuver(m.name).unwrap();
            s.validate().unwrap();
            let back = Scenario::from_toml_str(&s.to_toml_string(), "x").unwrap();
            assert_eq!(back, s);
        }
    }

    fn err(text: &str) -> String {
        Scenario::from_toml_str(text, "s.toml")
            .unwrap_err()
            .to_string()
    }

    #[test]
    fn bad_files_get_one_line_errors() {
        let cases = [
            ("duration_s = 30\n[throttle_pct]\npoints = [[0, 60], [0, 40]]\n", "throttle_pct.points[1]"),
            ("duration_s = 30\n[throttle_pct]\npoints = [[0, 160]]\n", "0..100"),
            ("duration_s = 30\n[throttle_pct]\npoints = [[0, 10]]\n[brake_nm]\npoints = [[0, -5]]\n", "brake_nm.points[0]"),
            ("duration_s = 30\n[throttle_pct]\npoints = [[0, 10]]\n[brake_nm]\npoints = [[0, 0], [5, 1e300]]\n", "brake_nm.points[1]"),
            ("duration_s = 30\n[throttle_pct]\npoints = [[0, nan]]\n", "finite"),
            ("duration_s = inf\n[throttle_pct]\npoints = [[0, 1]]\n", "duration_s"),
            ("duration_s = 0\n[throttle_pct]\npoints = [[0, 1]]\n", "greater than 0"),
            ("duration_s = 30\n[throttle_pct]\npoints = [[0, 1]]\ncolour = 3\n", "s.toml:4:1"),
            ("duration_s = 30\n[throttle_pct\n", "s.toml:2:"),
            ("duration_s = 30\n", "throttle_pct"),
            ("duration_s = 30\n[throttle_pct]\npoints = []\n", "at least one"),
        ];
        for (text, want) in cases {
            let e = err(text);
            assert!(e.contains(want), "{e:?} should contain {want:?}");
            assert!(!e.contains('\n'), "{e:?} is not one line");
        }
    }

    #[test]
    fn point_times_must_lie_within_a_day() {
        // Before: a point at t = 1e300 (or -1e300) was accepted; a run lasts at most
        // MAX_DURATION_S, so no time beyond it means anything.
        for (points, field, value) in [
            ("[[0, 1], [1e300, 2]]", "throttle_pct.points[1]", "1e300"),
            ("[[-1e300, 1], [5, 2]]", "throttle_pct.points[0]", "-1e300"),
            ("[[-1, 1]]", "throttle_pct.points[0]", "-1"),
            (
                "[[0, 1], [86400.5, 2]]",
                "throttle_pct.points[1]",
                "86400.5",
            ),
        ] {
            let e = err(&format!(
                "duration_s = 30\n[throttle_pct]\npoints = {points}\n"
            ));
            assert_eq!(
                e,
                format!(
                    "s.toml:3:1: {field} = {value}: time must be a finite number within 0..=86400 s (a run lasts at most 24 h)"
                )
            );
        }
        let e = err("duration_s = 30\n[throttle_pct]\npoints = [[0, 1]]\n[grade_pct]\npoints = [[inf, 1]]\n");
        assert!(
            e.starts_with("s.toml:5:1: grade_pct.points[0] = inf: time must"),
            "{e}"
        );
        // The day's last second is a time, as a point beyond the run's end is (`passing`).
        Scenario::from_toml_str(
            "duration_s = 30\n[throttle_pct]\npoints = [[0, 1], [100, 0], [86400, 0]]\n",
            "s.toml",
        )
        .unwrap();
    }

    #[test]
    fn breakpoints_are_sorted_and_marked() {
        let s = maneuver("hard-braking").unwrap();
        assert_eq!(s.breakpoints(), vec![(5.1, true), (10.0, true)]);
        let p = maneuver("passing").unwrap();
        assert_eq!(p.breakpoints(), vec![(14.9, false), (15.0, false)]);
    }
}
