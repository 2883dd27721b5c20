//! Drive cycles: a speed trace to follow, `time_s,speed_mps` (optionally `grade_pct`).
//!
//! The standard cycles are compiled in from `data/cycles/` (their provenance and licences are in
//! `data/cycles/SOURCES.md`); any other comes from a CSV file with a header naming the columns
//! `time_s`, `speed_mps` and optionally `grade_pct`, times from 0 and strictly increasing,
//! speeds >= 0.
//! Between samples the trace is linear.

use crate::csv_text::unquoted;
use crate::error::{FileError, ParamError};

/// A named part of a cycle (WLTC phases, FTP-75 bags), `[start_s, end_s]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Phase {
    /// Name, e.g. `low` or `bag1`.
    pub name: &'static str,
    /// Start, s.
    pub start_s: f64,
    /// End, s.
    pub end_s: f64,
}

/// A cycle compiled into the library.
#[derive(Debug, Clone, Copy)]
pub struct BuiltinCycle {
    /// Name on the command line.
    pub name: &'static str,
    /// One line for `atsim cycles`.
    pub description: &'static str,
    /// The CSV text.
    pub csv: &'static str,
    /// Named phases, if the regulation defines them.
    pub phases: &'static [Phase],
}

const WLTC4: [Phase; 4] = [
    Phase {
        name: "low",
        start_s: 0.0,
        end_s: 589.0,
    },
    Phase {
        name: "medium",
        start_s: 589.0,
        end_s: 1022.0,
    },
    Phase {
        name: "high",
        start_s: 1022.0,
        end_s: 1477.0,
    },
    Phase {
        name: "extra_high",
        start_s: 1477.0,
        end_s: 1800.0,
    },
];

/// The built-in cycles: name, description, CSV text, phases.
pub const BUILTIN: &[BuiltinCycle] = &[
    BuiltinCycle {
        name: "udds",
        description: "EPA Urban Dynamometer Driving Schedule (FTP-72)",
        csv: include_str!("../../../../data/cycles/udds.csv"),
        phases: &[],
    },
    BuiltinCycle {
        name: "hwfet",
        description: "EPA Highway Fuel Economy Test",
        csv: include_str!("../../../../data/cycles/hwfet.csv"),
        phases: &[],
    },
    BuiltinCycle {
        name: "us06",
        description: "EPA US06 supplemental FTP (aggressive)",
        csv: include_str!("../../../../data/cycles/us06.csv"),
        phases: &[],
    },
    BuiltinCycle {
        name: "wltc_class3b",
        description: "WLTC class 3b (v_max >= 120 km/h), 4 phases",
        csv: include_str!("../../../../data/cycles/wltc_class3b.csv"),
        phases: &WLTC4,
    },
    BuiltinCycle {
        name: "wltc_class3_low",
        description: "WLTC class 3 low phase",
        csv: include_str!("../../../../data/cycles/wltc_class3_phase_low.csv"),
        phases: &[],
    },
    BuiltinCycle {
        name: "wltc_class3b_medium",
        description: "WLTC class 3b medium phase",
        csv: include_str!("../../../../data/cycles/wltc_class3b_phase_medium.csv"),
        phases: &[],
    },
    BuiltinCycle {
        name: "wltc_class3b_high",
        description: "WLTC class 3b high phase",
        csv: include_str!("../../../../data/cycles/wltc_class3b_phase_high.csv"),
        phases: &[],
    },
    BuiltinCycle {
        name: "wltc_class3_extra_high",
        description: "WLTC class 3 extra-high phase",
        csv: include_str!("../../../../data/cycles/wltc_class3_phase_extrahigh.csv"),
        phases: &[],
    },
    BuiltinCycle {
        name: "wltc_class3a",
        description: "WLTC class 3a, 4 phases",
        csv: include_str!("../../../../data/cycles/wltc_class3a.csv"),
        phases: &WLTC4,
    },
    BuiltinCycle {
        name: "sc03",
        description: "EPA SC03 (air-conditioning) supplemental FTP",
        csv: include_str!("../../../../data/cycles/sc03.csv"),
        phases: &[],
    },
    BuiltinCycle {
        name: "la92",
        description: "EPA LA92 unified cycle",
        csv: include_str!("../../../../data/cycles/la92.csv"),
        phases: &[],
    },
    BuiltinCycle {
        name: "nycc",
        description: "EPA New York City Cycle",
        csv: include_str!("../../../../data/cycles/nycc.csv"),
        phases: &[],
    },
    BuiltinCycle {
        name: "us06_highway",
        description: "US06, highway part",
        csv: include_str!("../../../../data/cycles/us06_highway_part.csv"),
        phases: &[],
    },
    BuiltinCycle {
        name: "im240",
        description: "EPA IM240 inspection cycle",
        csv: include_str!("../../../../data/cycles/im240.csv"),
        phases: &[],
    },
    BuiltinCycle {
        name: "jp_10_15",
        description: "Japanese 10-15 mode",
        csv: include_str!("../../../../data/cycles/jp_10_15_mode.csv"),
        phases: &[],
    },
    BuiltinCycle {
        name: "ftp75",
        description: "EPA FTP-75 (UDDS + bag 1 repeated, soak omitted), 3 bags",
        csv: include_str!("../../../../data/cycles/ftp75_no_soak.csv"),
        phases: &[
            Phase {
                name: "bag1",
                start_s: 0.0,
                end_s: 505.0,
            },
            Phase {
                name: "bag2",
                start_s: 505.0,
                end_s: 1369.0,
            },
            Phase {
                name: "bag3",
                start_s: 1369.0,
                end_s: 1874.0,
            },
        ],
    },
    BuiltinCycle {
        name: "nedc",
        description: "NEDC (4 x ECE-15 + EUDC)",
        csv: include_str!("../../../../data/cycles/nedc.csv"),
        phases: &[
            Phase {
                name: "ece15x4",
                start_s: 0.0,
                end_s: 780.0,
            },
            Phase {
                name: "eudc",
                start_s: 780.0,
                end_s: 1180.0,
            },
        ],
    },
    BuiltinCycle {
        name: "wltc_class1_low_medium",
        description: "WLTC class 1, low + medium phases only",
        csv: include_str!("../../../../data/cycles/wltc_class1_low_medium_only.csv"),
        phases: &[],
    },
    BuiltinCycle {
        name: "wltc_class2",
        description: "WLTC class 2, 4 phases",
        csv: include_str!("../../../../data/cycles/wltc_class2.csv"),
        phases: &WLTC4,
    },
    BuiltinCycle {
        name: "ece15",
        description: "ECE-15 urban elementary cycle",
        csv: include_str!("../../../../data/cycles/ece15_single.csv"),
        phases: &[],
    },
    BuiltinCycle {
        name: "eudc",
        description: "EUDC extra-urban cycle",
        csv: include_str!("../../../../data/cycles/eudc.csv"),
        phases: &[],
    },
    BuiltinCycle {
        name: "artemis_urban",
        description: "CADC/Artemis urban",
        csv: include_str!("../../../../data/cycles/artemis_urban.csv"),
        phases: &[],
    },
    BuiltinCycle {
        name: "artemis_rural",
        description: "CADC/Artemis rural road",
        csv: include_str!("../../../../data/cycles/artemis_rural_road.csv"),
        phases: &[],
    },
    BuiltinCycle {
        name: "artemis_motorway_150",
        description: "CADC/Artemis motorway (150 km/h)",
        csv: include_str!("../../../../data/cycles/artemis_motorway_150.csv"),
        phases: &[],
    },
    BuiltinCycle {
        name: "artemis_motorway_130",
        description: "CADC/Artemis motorway (130 km/h)",
        csv: include_str!("../../../../data/cycles/artemis_motorway_130.csv"),
        phases: &[],
    },
];

/// Highest cycle speed, m/s (360 km/h).
pub const MAX_SPEED_MPS: f64 = 100.0;
/// Largest acceleration or deceleration between two samples of a cycle, m/s^2 (about 1 g).
pub const MAX_ACCELERATION_MPS2: f64 = 10.0;
pub use super::MAX_DURATION_S;
/// Least distance a cycle covers, m.
pub const MIN_DISTANCE_M: f64 = 1.0;

/// The speed columns a cycle file may have: name, factor to m/s, unit.
const SPEED_COLUMNS: [(&str, f64, &str); 3] = [
    ("speed_mps", 1.0, "m/s"),
    ("speed_kmh", crate::units::MPS_PER_KMH, "km/h"),
    ("speed_mph", crate::units::MPS_PER_MPH, "mph"),
];

/// A speed trace.
#[derive(Debug, Clone, PartialEq)]
pub struct Cycle {
    /// Name (built-in name or file name).
    pub name: String,
    /// Sample times, s, strictly increasing.
    pub time_s: Vec<f64>,
    /// Target speed, m/s.
    pub speed_mps: Vec<f64>,
    /// Road grade, %, if given.
    pub grade_pct: Option<Vec<f64>>,
    /// Named phases.
    pub phases: Vec<Phase>,
}

/// Duration, distance and top speed of a cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CycleStats {
    /// Duration, s.
    pub duration_s: f64,
    /// Distance of the trace (trapezoidal), m.
    pub distance_m: f64,
    /// Highest speed, m/s.
    pub top_speed_mps: f64,
}

/// Other names of built-in cycles: `(alias, name)`. Names and aliases match case-insensitively
/// and ignoring `-`, `_` and spaces (`UDDS`, `FTP-75`, `wltc_Class3b`).
pub const ALIASES: &[(&str, &str)] = &[
    ("wltc", "wltc_class3b"),
    ("wltp", "wltc_class3b"),
    ("wltc3b", "wltc_class3b"),
    ("wltc3a", "wltc_class3a"),
    ("wltc2", "wltc_class2"),
    ("wltc1", "wltc_class1_low_medium"),
    ("ftp", "ftp75"),
    ("ftp72", "udds"),
    ("la4", "udds"),
    ("hfet", "hwfet"),
    ("highway", "hwfet"),
    ("ece", "ece15"),
    ("udc", "ece15"),
    ("jp1015", "jp_10_15"),
    ("1015", "jp_10_15"),
    ("us06hwy", "us06_highway"),
];

/// `name` lower-cased without `-`, `_` and spaces.
fn normalise(name: &str) -> String {
    name.chars()
        .filter(|c| !matches!(c, '-' | '_' | ' '))
        .flat_map(char::to_lowercase)
        .collect()
}

/// The built-in cycle `name` (or an alias, see [`ALIASES`]).
pub fn builtin(name: &str) -> Option<&'static BuiltinCycle> {
    let key = normalise(name);
    let target = ALIASES
        .iter()
        .find(|(a, _)| normalise(a) == key)
        .map_or(key, |(_, n)| normalise(n));
    BUILTIN.iter().find(|c| normalise(c.name) == target)
}

/// The aliases of the built-in cycle `name`.
pub fn aliases_of(name: &str) -> Vec<&'static str> {
    ALIASES
        .iter()
        .filter(|(_, n)| *n == name)
        .map(|(a, _)| *a)
        .collect()
}

impl Cycle {
    /// The built-in cycle `name`, parsed.
    pub fn builtin(name: &str) -> Option<Cycle> {
        let b = builtin(name)?;
        let mut c = Cycle::from_csv_str(b.csv, b.name).ok()?;
        c.phases = b.phases.to_vec();
        Some(c)
    }

    /// Parses and validates CSV text with a `time_s,speed_mps[,grade_pct]` header (the speed
    /// column may be `speed_kmh` or `speed_mph` instead; a UTF-8 byte-order mark is skipped).
    ///
    /// Besides the syntax, the trace must be one a car can drive: speeds within
    /// 0..=[`MAX_SPEED_MPS`], accelerations between samples within +-[`MAX_ACCELERATION_MPS2`],
    /// a duration of at most [`MAX_DURATION_S`], times from 0 (the first one 0) up, and at least [`MIN_DISTANCE_M`]
    /// covered (fuel per distance needs a distance). Errors name the line, the value and the rule.
    pub fn from_csv_str(text: &str, source_name: &str) -> Result<Cycle, FileError> {
        let invalid = |field: String, value: String, rule: &str| FileError::Invalid {
            source_name: source_name.to_string(),
            position: None,
            error: ParamError::new(field, value, rule),
        };
        let at_line = |line: usize, message: String| FileError::Syntax {
            source_name: source_name.to_string(),
            line,
            column: 1,
            message,
        };
        let text = text.strip_prefix('\u{feff}').unwrap_or(text);
        let mut lines = text
            .lines()
            .enumerate()
            .filter(|(_, l)| !l.trim().is_empty() && !l.trim_start().starts_with('#'));
        let (_, header) = lines.next().ok_or_else(|| {
            invalid(
                "header".into(),
                "(empty file)".into(),
                "needs a header line `time_s,speed_mps` (optionally `,grade_pct`)",
            )
        })?;
        // (A spreadsheet may quote the names and the numbers: `"time_s","speed_mps"`.)
        let cols: Vec<String> = header.split(',').map(unquoted).collect();
        let find = |n: &str| cols.iter().position(|c| *c == n);
        let speeds: Vec<(usize, &(&str, f64, &str))> = SPEED_COLUMNS
            .iter()
            .filter_map(|sc| find(sc.0).map(|i| (i, sc)))
            .collect();
        let (it, (iv, &(speed_name, to_mps, unit))) = match (find("time_s"), speeds.as_slice()) {
            (Some(a), [one]) => (a, *one),
            (_, [_, _, ..]) => {
                return Err(invalid(
                    "header".into(),
                    header.to_string(),
                    "give the speed once: one of speed_mps, speed_kmh, speed_mph",
                ))
            }
            _ => {
                return Err(invalid(
                    "header".into(),
                    header.to_string(),
                    "needs the columns time_s and speed_mps (or speed_kmh, speed_mph; optionally grade_pct)",
                ))
            }
        };
        if let Some(unknown) = cols.iter().find(|c| {
            !["time_s", "grade_pct"].contains(&c.as_str())
                && !SPEED_COLUMNS.iter().any(|(n, _, _)| n == c)
        }) {
            return Err(invalid(
                "header".into(),
                unknown.to_string(),
                "unknown column; the columns are time_s, one of speed_mps, speed_kmh, speed_mph, and optionally grade_pct",
            ));
        }
        for (i, c) in cols.iter().enumerate() {
            if cols[..i].contains(c) {
                return Err(invalid(
                    "header".into(),
                    c.to_string(),
                    "the column appears twice",
                ));
            }
        }
        let max_speed = MAX_SPEED_MPS / to_mps;
        let ig = find("grade_pct");
        let (mut t, mut v, mut g) = (vec![], vec![], vec![]);
        // The time before as the file writes it.
        let mut prev_time = String::new();
        for (lineno, line) in lines {
            let line_no = lineno + 1;
            let fields: Vec<String> = line.split(',').map(unquoted).collect();
            let at = |i: usize, name: &str| -> Result<f64, FileError> {
                let s = fields.get(i).map_or("", String::as_str);
                let x: f64 = s.parse().map_err(|_| {
                    at_line(
                        line_no,
                        format!(
                            "{name} = '{}': not a number",
                            crate::error::shorten(s.into())
                        ),
                    )
                })?;
                if !x.is_finite() {
                    return Err(at_line(
                        line_no,
                        format!("{name} = {x}: must be a finite number"),
                    ));
                }
                Ok(x)
            };
            if fields.len() != cols.len() {
                return Err(at_line(
                    line_no,
                    format!(
                        "{} fields, but the header has {} columns",
                        fields.len(),
                        cols.len()
                    ),
                ));
            }
            let ti = at(it, "time_s")?;
            let raw = at(iv, speed_name)?;
            let show = |x: f64| crate::error::shorten(x.to_string());
            if !(0.0..=MAX_DURATION_S).contains(&ti) {
                return Err(at_line(
                    line_no,
                    format!(
                        "time_s = {}: must lie within 0..={MAX_DURATION_S} s (a cycle of at most {} h)",
                        show(ti),
                        MAX_DURATION_S / 3600.0
                    ),
                ));
            }
            if t.is_empty() && ti != 0.0 {
                return Err(at_line(
                    line_no,
                    format!(
                        "time_s = {}: the first time must be 0 (a run starts at 0 s; add a row at 0 s or shift the times)",
                        crate::error::shorten(fields[it].clone())
                    ),
                ));
            }
            if let Some(&prev) = t.last() {
                if ti <= prev {
                    return Err(at_line(
                        line_no,
                        format!(
                            "time_s = {}: times must be strictly increasing (the one before is {})",
                            crate::error::shorten(fields[it].clone()),
                            crate::error::shorten(prev_time.clone())
                        ),
                    ));
                }
            }
            prev_time = fields[it].clone();
            if !(0.0..=max_speed).contains(&raw) {
                return Err(at_line(
                    line_no,
                    format!(
                        "{speed_name} = {}: must lie within 0..={max_speed:.0} {unit} (what a car drives)",
                        show(raw)
                    ),
                ));
            }
            let vi = raw * to_mps;
            if let (Some(&t0), Some(&v0)) = (t.last(), v.last()) {
                let a: f64 = (vi - v0) / (ti - t0);
                if a.abs() > MAX_ACCELERATION_MPS2 {
                    return Err(at_line(
                        line_no,
                        format!(
                            "{speed_name} = {}: {} m/s^2 from the sample before; accelerations must lie within +-{MAX_ACCELERATION_MPS2} m/s^2 (what a car does)",
                            show(raw),
                            show((a * 100.0).round() / 100.0)
                        ),
                    ));
                }
            }
            t.push(ti);
            v.push(vi);
            if let Some(ig) = ig {
                let gi = at(ig, "grade_pct")?;
                if !(-100.0..=100.0).contains(&gi) {
                    return Err(at_line(
                        line_no,
                        format!("grade_pct = {}: must lie within -100..100 %", show(gi)),
                    ));
                }
                g.push(gi);
            }
        }
        if t.len() < 2 {
            return Err(invalid(
                "time_s".into(),
                format!("{} samples", t.len()),
                "a cycle needs at least 2 samples",
            ));
        }
        let c = Cycle {
            name: source_name.to_string(),
            time_s: t,
            speed_mps: v,
            grade_pct: ig.map(|_| g),
            phases: vec![],
        };
        let d = c.stats().distance_m;
        if d < MIN_DISTANCE_M {
            return Err(invalid(
                speed_name.into(),
                format!("a distance of {} m", crate::error::shorten(d.to_string())),
                "a cycle must move the car at least 1 m (fuel per distance needs a distance)",
            ));
        }
        Ok(c)
    }

    /// Duration, distance and top speed.
    pub fn stats(&self) -> CycleStats {
        let t = &self.time_s;
        let v = &self.speed_mps;
        let distance = t
            .windows(2)
            .zip(v.windows(2))
            .map(|(tw, vw)| 0.5 * (vw[0] + vw[1]) * (tw[1] - tw[0]))
            .sum();
        CycleStats {
            duration_s: t[t.len() - 1] - t[0],
            distance_m: distance,
            top_speed_mps: v.iter().cloned().fold(0.0, f64::max),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_builtin_parses_and_matches_its_published_summary() {
        // (name, duration s, distance km, top speed km/h) from data/cycles/summary.json
        let expect = [
            ("udds", 1369.0, 11.9904, 91.25),
            ("hwfet", 765.0, 16.5068, 96.4),
            ("us06", 600.0, 12.8876, 129.23),
            ("wltc_class3b", 1800.0, 23.2663, 131.3),
            ("ftp75", 1874.0, 17.7697, 91.25),
            ("nedc", 1180.0, 11.0132, 120.0),
        ];
        for (name, d, km, vmax) in expect {
            let c = Cycle::builtin(name).unwrap();
            let s = c.stats();
            assert_eq!(s.duration_s, d, "{name}");
            assert!(
                (s.distance_m / 1000.0 - km).abs() < 0.01,
                "{name}: {}",
                s.distance_m
            );
            assert!((s.top_speed_mps * 3.6 - vmax).abs() < 0.1, "{name}");
        }
        for b in BUILTIN {
            let c = Cycle::builtin(b.name).unwrap();
            for p in &c.phases {
                assert!(p.end_s <= c.stats().duration_s && p.start_s < p.end_s);
            }
        }
        assert_eq!(BUILTIN.len(), 25);
    }

    #[test]
    fn names_match_case_insensitively_and_aliases_resolve() {
        for (given, name) in [
            ("UDDS", "udds"),
            ("wltc", "wltc_class3b"),
            ("WLTC_Class3b", "wltc_class3b"),
            ("FTP-75", "ftp75"),
            ("ftp", "ftp75"),
            ("Artemis-Urban", "artemis_urban"),
            ("jp-10-15", "jp_10_15"),
        ] {
            assert_eq!(builtin(given).map(|b| b.name), Some(name), "{given}");
        }
        assert!(builtin("nope").is_none());
        for (alias, name) in ALIASES {
            assert!(builtin(name).is_some(), "{alias} -> {name}");
        }
        // No two distinct built-ins collide once normalised.
        for a in BUILTIN {
            assert_eq!(builtin(a.name).map(|b| b.name), Some(a.name));
        }
    }

    #[test]
    fn bad_csv_is_refused_with_the_line() {
        let cases = [
            ("", "header"),
            ("t,v\n0,0\n", "time_s and speed_mps"),
            ("time_s,speed_mps,colour\n0,0,1\n", "colour"),
            ("time_s,speed_mps\n0,0\n0,1\n", ":3:"),
            ("time_s,speed_mps\n0,0\n1,-1\n", "speed_mps = -1"),
            ("time_s,speed_mps\n0,0\n1,x\n", "'x'"),
            ("time_s,speed_mps\n0,0\n1,NaN\n", "finite"),
            ("time_s,speed_mps\n0,0\n", "at least 2"),
            (
                "time_s,speed_mps,grade_pct\n0,0,1\n1,1,300\n",
                "grade_pct = 300",
            ),
            ("time_s,speed_mps\n0,0,5\n", "fields"),
            (
                "time_s,speed_mps,speed_mps\n0,0,0\n1,1,1\n",
                "appears twice",
            ),
            ("time_s,speed_mps,speed_kmh\n0,0,0\n1,1,1\n", "speed once"),
            (
                "time_s,speed_mps\n0,0\n1,1e4\n",
                "speed_mps = 10000: must lie within 0..=100 m/s",
            ),
            ("time_s,speed_mps\n0,0\n1,1e308\n", "speed_mps = 1e308"),
            ("time_s,speed_kmh\n0,0\n10,400\n", "0..=360 km/h"),
            ("time_s,speed_mps\n0,0\n1,20\n", "20 m/s^2"),
            ("time_s,speed_mps\n0,1e-300\n10,1e-300\n", "at least 1 m"),
            (
                "time_s,speed_mps\n0,0\n1e9,0\n",
                "time_s = 1000000000: must lie within 0..=86400 s",
            ),
            ("time_s,speed_mps\n-5,0\n10,1\n", "time_s = -5"),
            (
                "time_s,speed_mps\n# x\n5,0\n15,10\n",
                "c.csv:3:1: time_s = 5: the first time must be 0",
            ),
            (
                "time_s,speed_mps\n5e0,0\n15,10\n",
                "time_s = 5e0: the first",
            ),
            (
                "time_s,speed_mps\n0,0\n1e-15,0\n1e-16,0\n",
                "time_s = 1e-16: times must be strictly increasing (the one before is 1e-15)",
            ),
        ];
        for (text, want) in cases {
            let e = Cycle::from_csv_str(text, "c.csv").unwrap_err().to_string();
            assert!(e.contains(want), "{e:?} should contain {want:?}");
        }
        let c =
            Cycle::from_csv_str("time_s,speed_mps,grade_pct\n0,0,1\n10,5,2\n", "c.csv").unwrap();
        assert_eq!(c.grade_pct, Some(vec![1.0, 2.0]));
        assert_eq!(c.stats().distance_m, 25.0);
        // Units in the header, a byte-order mark, comments.
        let kmh =
            Cycle::from_csv_str("\u{feff}time_s,speed_kmh\n0,0\n# x\n10,36\n", "c.csv").unwrap();
        assert_eq!(kmh.speed_mps, vec![0.0, 10.0]);
        let mph = Cycle::from_csv_str("time_s,speed_mph\n0,0\n10,10\n", "c.csv").unwrap();
        assert!((mph.speed_mps[1] - 4.4704).abs() < 1e-12);
    }

    #[test]
    fn quoted_names_and_numbers_read_as_a_spreadsheet_writes_them() {
        // (Refused before: 'header = "time_s","speed_mps": needs the columns time_s and ...'.)
        let c = Cycle::from_csv_str(
            "\"time_s\",\"speed_kmh\",\"grade_pct\"\r\n0,0,\"1\"\r\n\"10\",\"36\",2\r\n",
            "c.csv",
        )
        .unwrap();
        assert_eq!(c.speed_mps, vec![0.0, 10.0]);
        assert_eq!(c.grade_pct, Some(vec![1.0, 2.0]));
        let e = Cycle::from_csv_str("\"time_s\",\"speed_mps\"\n0,0\n1,\"x\"\n", "c.csv")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("c.csv:3:1: speed_mps = 'x': not a number"),
            "{e}"
        );
    }
}
