//! A sampled trace from outside the simulator (a measurement, another tool's output, a
//! `signals.csv`): a time axis and named signals, validated, served as a [`SignalSource`] to
//! the STL monitor ([`crate::analysis::stl`]).
//!
//! Rules: at least one sample; times finite and strictly increasing; every signal as long as
//! the time axis and every sample finite. [`Trace::with_benchmark_signals`] adds the ARCH-COMP
//! names `speed_mph = vehicle_speed_mps / 0.44704` and `rpm = engine_speed_rpm` when the trace
//! has the `signals.csv` columns and not those names, the same values
//! [`crate::falsify::sample_value`] gives for a run, so the built-in requirements read a
//! `signals.csv` as they read the run itself.
//!
//! The CSV form ([`Trace::from_csv_str`]): a header line of names, the first column the time
//! in seconds (any name), the others one signal each; numbers only, `,`-separated (a field in
//! double quotes, as spreadsheets write names, is read without them); a UTF-8 byte-order mark
//! at the start is skipped (as the cycle and fleet readers skip it).

use crate::analysis::stl::SignalSource;
use crate::csv_text::unquoted;
use crate::error::{FileError, ParamError};
use crate::simulation::DERIVED_SIGNALS;

/// A time axis and named signals on it.
#[derive(Debug, Clone, PartialEq)]
pub struct Trace {
    time: Vec<f64>,
    names: Vec<String>,
    data: Vec<Vec<f64>>,
}

impl Trace {
    /// A trace of `signals` (name, samples) sampled at `time_s`.
    ///
    /// # Errors
    ///
    /// An empty time axis, a time that is not finite or does not come after the previous one,
    /// a signal of another length, a repeated name or a sample that is not finite; the field is
    /// `time_s[i]`, `NAME` or `NAME[i]`.
    pub fn new(time_s: Vec<f64>, signals: Vec<(String, Vec<f64>)>) -> Result<Trace, ParamError> {
        if time_s.is_empty() {
            return Err(ParamError::new("time_s", "[]", "needs at least one sample"));
        }
        crate::error::time_axis("time_s", &time_s)?;
        let mut names = Vec::with_capacity(signals.len());
        let mut data = Vec::with_capacity(signals.len());
        for (name, v) in signals {
            if names.contains(&name) {
                return Err(ParamError::new(name, "(repeated)", "each signal once"));
            }
            if v.len() != time_s.len() {
                return Err(ParamError::new(
                    name,
                    format!("{} samples", v.len()),
                    format!("must have one sample per time ({})", time_s.len()),
                ));
            }
            if let Some(i) = v.iter().position(|x| !x.is_finite()) {
                return Err(ParamError::new(
                    format!("{name}[{i}]"),
                    v[i],
                    "must be a finite number",
                ));
            }
            names.push(name);
            data.push(v);
        }
        Ok(Trace {
            time: time_s,
            names,
            data,
        })
    }

    /// Reads a CSV trace: header, then the time in the first column and one signal per other
    /// column.
    ///
    /// # Errors
    ///
    /// [`FileError::Syntax`] with line and column for a missing header, a row of another width
    /// or a field that is not a number; [`FileError::Invalid`] for the rules of [`Trace::new`].
    pub fn from_csv_str(text: &str, source_name: &str) -> Result<Trace, FileError> {
        let syntax = |line: usize, column: usize, message: String| FileError::Syntax {
            source_name: source_name.to_string(),
            line,
            column,
            message,
        };
        let text = text.strip_prefix('\u{feff}').unwrap_or(text);
        let mut lines = text
            .lines()
            .enumerate()
            .filter(|(_, l)| !l.trim().is_empty());
        let Some((_, header)) = lines.next() else {
            return Err(syntax(1, 1, "empty file: expected a header line".into()));
        };
        let header: Vec<String> = header.split(',').map(unquoted).collect();
        if header.len() < 2 || header.iter().any(String::is_empty) {
            return Err(syntax(
                1,
                1,
                "the header needs a time column and at least one named signal, ','-separated"
                    .into(),
            ));
        }
        let mut columns: Vec<Vec<f64>> = vec![Vec::new(); header.len()];
        for (i, line) in lines {
            let fields: Vec<&str> = line.split(',').collect();
            if fields.len() != header.len() {
                return Err(syntax(
                    i + 1,
                    1,
                    format!(
                        "{} fields, but the header has {}",
                        fields.len(),
                        header.len()
                    ),
                ));
            }
            let mut column = 1;
            for (j, f) in fields.iter().enumerate() {
                let v: f64 = unquoted(f).parse().map_err(|_| {
                    syntax(
                        i + 1,
                        column,
                        format!("{} = '{}': not a number", header[j], f.trim()),
                    )
                })?;
                columns[j].push(v);
                column += f.chars().count() + 1;
            }
        }
        let time = columns.remove(0);
        let signals = header.into_iter().skip(1).zip(columns).collect();
        Trace::new(time, signals).map_err(|error| FileError::Invalid {
            source_name: source_name.to_string(),
            position: None,
            error,
        })
    }

    /// The trace with the derived signals of [`DERIVED_SIGNALS`] (`speed_mph` from
    /// `vehicle_speed_mps`, `rpm` from `engine_speed_rpm`) added where it has the source
    /// column and not the name.
    pub fn with_benchmark_signals(mut self) -> Trace {
        for d in DERIVED_SIGNALS {
            let Some((from, f)) = d.derived_from else {
                continue;
            };
            let name = d.name;
            if self.signal(name).is_none() {
                if let Some(src) = self.signal(from) {
                    let v: Vec<f64> = src.iter().map(|&x| f(x)).collect();
                    self.names.push(name.to_string());
                    self.data.push(v);
                }
            }
        }
        self
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.time.len()
    }

    /// Whether the trace has no samples (never, once built).
    pub fn is_empty(&self) -> bool {
        self.time.is_empty()
    }
}

impl SignalSource for Trace {
    fn time_s(&self) -> &[f64] {
        &self.time
    }

    fn signal(&self, name: &str) -> Option<&[f64]> {
        self.names
            .iter()
            .position(|n| n == name)
            .map(|i| self.data[i].as_slice())
    }

    fn signal_names(&self) -> Vec<String> {
        self.names.clone()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::analysis::stl::Formula;
    use crate::falsify::TraceRecorder;
    use crate::preset;
    use crate::scenario::maneuver;
    use crate::simulation::{simulate, MemoryRecorder, Model, RunOptions, SAMPLE_COLUMNS};

    #[test]
    fn a_run_as_an_outside_trace_checks_the_same() {
        let m = Model::new(preset::sldemo()).unwrap();
        let mut rec = MemoryRecorder::default();
        simulate(
            &m,
            &maneuver("passing").unwrap(),
            &RunOptions::default(),
            &mut rec,
        )
        .unwrap();
        let time: Vec<f64> = rec.samples.iter().map(|s| s.time_s).collect();
        let signals = SAMPLE_COLUMNS[1..]
            .iter()
            .map(|c| (c.name.to_string(), rec.samples.iter().map(c.get).collect()))
            .collect();
        let trace = Trace::new(time, signals).unwrap().with_benchmark_signals();
        for name in ["AT1", "AT2", "AT6abc", "AT53"] {
            let f = Formula::builtin(name).unwrap();
            let direct = TraceRecorder::from_samples(&f.signals(), &rec.samples).unwrap();
            assert_eq!(
                f.robustness(&trace).unwrap(),
                f.robustness(&direct).unwrap(),
                "{name}"
            );
        }
    }

    #[test]
    fn csv_reads_and_errors_name_line_and_field() {
        let t = Trace::from_csv_str("t,speed_mph\n0,1\n0.5,2\n1,4\n", "x.csv").unwrap();
        assert_eq!(t.time_s(), &[0.0, 0.5, 1.0]);
        assert_eq!(t.signal("speed_mph").unwrap(), &[1.0, 2.0, 4.0]);
        let f = Formula::parse("always (speed_mph < 5)").unwrap();
        assert_eq!(f.robustness(&t).unwrap().value, 1.0);
        let e = Trace::from_csv_str("t,a\n0,1\n1,x\n", "x.csv").unwrap_err();
        assert_eq!(e.to_string(), "x.csv:3:3: a = 'x': not a number");
        let e = Trace::from_csv_str("t,a\n0,1\n0,2\n", "x.csv").unwrap_err();
        assert_eq!(
            e.to_string(),
            "x.csv: time_s[1] = 0: times must be strictly increasing, but 0 does not come after 0"
        );
        let e = Trace::from_csv_str("t,a\n0,1,2\n", "x.csv").unwrap_err();
        assert!(e.to_string().starts_with("x.csv:2:1: 3 fields"), "{e}");
        assert!(Trace::from_csv_str("", "x.csv").is_err());
        assert!(Trace::from_csv_str("t\n0\n", "x.csv").is_err());
    }

    #[test]
    fn a_byte_order_mark_is_no_part_of_the_first_name() {
        let t = Trace::from_csv_str("\u{feff}a,b\n0,1\n1,2\n", "x.csv").unwrap();
        assert_eq!(t.signal_names(), vec!["b".to_string()]);
        let e = Trace::from_csv_str("\u{feff}t,a\n0,1\nx,2\n", "x.csv").unwrap_err();
        assert_eq!(e.to_string(), "x.csv:3:1: t = 'x': not a number");
    }

    #[test]
    fn quoted_names_and_numbers_read_as_a_spreadsheet_writes_them() {
        // Before: the name kept its quotes ("unknown signal `a` (valid signals: \"a\")").
        let t = Trace::from_csv_str("\"t\",\"a\"\n0,\"1\"\n1, \"2.5\" \n", "x.csv").unwrap();
        assert_eq!(t.signal("a").unwrap(), &[1.0, 2.5]);
        let e = Trace::from_csv_str("t;a\n0;1\n", "x.csv").unwrap_err();
        assert!(e.to_string().ends_with("','-separated"), "{e}");
    }

    #[test]
    fn new_refuses_bad_traces() {
        let e = Trace::new(vec![0.0, 1.0], vec![("a".into(), vec![1.0])]).unwrap_err();
        assert_eq!(e.field, "a");
        let e = Trace::new(vec![0.0, 1.0], vec![("a".into(), vec![1.0, f64::NAN])]).unwrap_err();
        assert_eq!(e.field, "a[1]");
        let e = Trace::new(vec![], vec![]).unwrap_err();
        assert_eq!(e.field, "time_s");
        let e = Trace::new(
            vec![0.0],
            vec![("a".into(), vec![1.0]), ("a".into(), vec![2.0])],
        )
        .unwrap_err();
        assert_eq!(e.field, "a");
    }
}
