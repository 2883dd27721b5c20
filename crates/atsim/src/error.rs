//! Errors of the library: each names the parameter, the value and the rule it broke.

use std::fmt;

/// A parameter or input that failed validation.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub struct ParamError {
    /// Key path of the parameter, e.g. `engine.inertia_kgm2` or `throttle_pct.points[2]`.
    pub field: String,
    /// The offending value, as text.
    pub value: String,
    /// The rule it broke.
    pub rule: String,
}

impl fmt::Display for ParamError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} = {}: {}", self.field, self.value, self.rule)
    }
}

impl ParamError {
    /// A new error for `field` holding `value` that broke `rule`.
    pub fn new(
        field: impl Into<String>,
        value: impl fmt::Display,
        rule: impl Into<String>,
    ) -> Self {
        ParamError {
            field: field.into(),
            value: shorten(value.to_string()),
            rule: rule.into(),
        }
    }

    /// The same error with `prefix.` put in front of the field path.
    pub fn within(mut self, prefix: &str) -> Self {
        self.field = if self.field.is_empty() {
            prefix.to_string()
        } else if self.field.starts_with('[') {
            format!("{prefix}{}", self.field)
        } else {
            format!("{prefix}.{}", self.field)
        };
        self
    }
}

/// The longest value an error echoes in full, characters.
pub const MAX_ECHO_CHARS: usize = 40;

/// Checks a time axis `name[i]`: each time a finite number, after the one before (the rule of
/// a trace's `time_s` and of a benchmark input's `times`).
pub fn time_axis(name: &str, times: &[f64]) -> Result<(), ParamError> {
    for (i, &t) in times.iter().enumerate() {
        if !t.is_finite() {
            return Err(ParamError::new(
                format!("{name}[{i}]"),
                t,
                "must be a finite number",
            ));
        }
        if i > 0 && t <= times[i - 1] {
            return Err(ParamError::new(
                format!("{name}[{i}]"),
                t,
                format!(
                    "times must be strictly increasing, but {t} does not come after {}",
                    times[i - 1]
                ),
            ));
        }
    }
    Ok(())
}

/// `value` as an error echoes it: in full up to [`MAX_ECHO_CHARS`], a long number in
/// exponent notation (`1e308`, not 309 digits), anything else cut to its first characters with
/// the length said (`xxxx... (100000 characters)`).
pub fn shorten(value: String) -> String {
    shorten_to(value, MAX_ECHO_CHARS)
}

/// [`shorten`] with another limit `max` (at least 16 characters), for texts such as formulas.
pub fn shorten_to(value: String, max: usize) -> String {
    let max = max.max(16);
    let n = value.chars().count();
    if n <= max {
        return value;
    }
    if let Ok(x) = value.trim().parse::<f64>() {
        return format!("{x:e}");
    }
    let head: String = value.chars().take(max - 8).collect();
    format!("{head}... ({n} characters)")
}

/// Checks that `v` is finite and strictly positive.
pub fn positive(field: &str, v: f64) -> Result<(), ParamError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(ParamError::new(
            field,
            v,
            "must be a finite number greater than 0",
        ))
    }
}

/// Shortest controller period (shift chart, driver), s: a finer one is a hang, not a result.
pub const MIN_CONTROL_PERIOD_S: f64 = 1e-3;
/// Longest controller period, s.
pub const MAX_CONTROL_PERIOD_S: f64 = 10.0;

/// Checks that `v` is finite and lies within `lo..=hi` (`what` says why, e.g. "a sane step").
pub fn within(field: &str, v: f64, lo: f64, hi: f64, what: &str) -> Result<(), ParamError> {
    if v.is_finite() && (lo..=hi).contains(&v) {
        Ok(())
    } else {
        Err(ParamError::new(
            field,
            v,
            format!("must lie within {lo:?}..={hi:?} ({what})"),
        ))
    }
}

/// Checks that `v` is finite and not negative.
pub fn non_negative(field: &str, v: f64) -> Result<(), ParamError> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(ParamError::new(field, v, "must be a finite number >= 0"))
    }
}

/// Checks that `v` is finite.
pub fn finite(field: &str, v: f64) -> Result<(), ParamError> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(ParamError::new(field, v, "must be a finite number"))
    }
}

/// Converts a table error into a parameter error at `field`.
pub fn table(field: &str, e: crate::table::TableError) -> ParamError {
    ParamError::new(field, "(table)", e.to_string())
}

/// Why a parameter or scenario file could not be read.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FileError {
    /// Malformed TOML, a key that does not belong, or a table that breaks its rules.
    #[error("{source_name}:{line}:{column}: {message}")]
    Syntax {
        /// File name.
        source_name: String,
        /// 1-based line.
        line: usize,
        /// 1-based column.
        column: usize,
        /// What is wrong.
        message: String,
    },
    /// A value broke a rule.
    #[error("{source_name}{}: {error}", at_position(*.position))]
    Invalid {
        /// File name.
        source_name: String,
        /// 1-based line and column of the field's key in the file, when the file has it on a
        /// line (not for a value from the file's base or given by an API).
        position: Option<(usize, usize)>,
        /// The rule broken.
        error: ParamError,
    },
}

/// `:line:column` of a position, or nothing.
fn at_position(position: Option<(usize, usize)>) -> String {
    position.map_or_else(String::new, |(l, c)| format!(":{l}:{c}"))
}

/// 1-based line and column of byte offset `pos` in `text`, as an editor shows them: a UTF-8
/// byte-order mark at the start is no column.
pub fn line_column(text: &str, pos: usize) -> (usize, usize) {
    let pos = pos.min(text.len());
    let before = &text.as_bytes()[..pos];
    let line = before.iter().filter(|&&b| b == b'\n').count() + 1;
    let bom = "\u{feff}".as_bytes();
    let first = if before.starts_with(bom) {
        bom.len()
    } else {
        0
    };
    let col_start = before
        .iter()
        .rposition(|&b| b == b'\n')
        .map_or(first, |i| i + 1);
    let column = String::from_utf8_lossy(&before[col_start..])
        .chars()
        .count()
        + 1;
    (line, column)
}

/// `[a.b]` -> `a.b`, without quotes or blanks; `None` for a line that is no table header.
fn header_path(line: &str) -> Option<String> {
    let t = line.trim_start_matches('\u{feff}').trim();
    let inner = t
        .strip_prefix("[[")
        .and_then(|r| r.strip_suffix("]]"))
        .or_else(|| {
            t.strip_prefix('[')
                .and_then(|r| r.split_once(']').map(|(h, _)| h))
        })?;
    Some(inner.replace(['"', '\'', ' '], ""))
}

/// The key of a `key = value` line, without quotes or blanks.
fn line_key(line: &str) -> Option<String> {
    let t = line.trim_start_matches('\u{feff}').trim_start();
    if t.starts_with('#') || t.starts_with('[') {
        return None;
    }
    let (k, _) = t.split_once('=')?;
    Some(k.replace(['"', '\'', ' '], ""))
}

/// The key path (`vehicle.mass_kg`) of the line holding byte `pos` of `doc`.
pub(crate) fn key_path_at(doc: &str, pos: usize) -> Option<String> {
    let pos = pos.min(doc.len());
    let start = doc[..pos].rfind('\n').map_or(0, |i| i + 1);
    let line = doc[start..].lines().next().unwrap_or("");
    if let Some(h) = header_path(line) {
        return Some(h);
    }
    let key = line_key(line)?;
    let section = doc[..start].lines().rev().find_map(header_path);
    Some(match section {
        Some(s) if !s.is_empty() => format!("{s}.{key}"),
        _ => key,
    })
}

/// 1-based line and column of the key path `path` in the TOML text `text`.
pub(crate) fn key_position(text: &str, path: &str) -> Option<(usize, usize)> {
    let mut section = String::new();
    for (i, line) in text.lines().enumerate() {
        let col = line.len() - line.trim_start().len() + 1;
        if let Some(h) = header_path(line) {
            if h == path {
                return Some((i + 1, col));
            }
            section = h;
        } else if let Some(k) = line_key(line) {
            let full = if section.is_empty() {
                k
            } else {
                format!("{section}.{k}")
            };
            if full == path {
                return Some((i + 1, col));
            }
        }
    }
    None
}

/// The key path a table's own check names at the start of `message` when it lies inside
/// `path` (`path.speed_rpm[1] = 500: ...`, `path.values has 2 values: ...`), without its index.
pub(crate) fn inner_key(message: &str, path: &str) -> Option<String> {
    let rest = message.strip_prefix(path)?;
    if !rest.starts_with(['.', '[']) {
        return None;
    }
    let end = rest
        .find(|c: char| !(c.is_alphanumeric() || c == '_' || c == '.'))
        .unwrap_or(rest.len());
    Some(format!("{path}{}", &rest[..end]))
}

/// `error` with its value as `text` (the TOML file it was read from) writes it, when the file
/// has the field's key on a line and the text there is the same number: `solver.rtol = 1e-15`,
/// not the value's `0.000000000000001`. An element `key[i]` is read from a one-line array.
pub fn as_written(text: &str, mut error: ParamError) -> ParamError {
    if let Some(w) = written_value(text, &error.field) {
        let same = matches!(
            (w.replace('_', "").parse::<f64>(), error.value.parse::<f64>()),
            (Ok(a), Ok(b)) if a == b
        );
        if same {
            error.value = shorten(w);
        }
    }
    error
}

/// The text of the value of `field` (`a.b` or `a.b[i]`) in the TOML text `text`, if one line
/// holds it.
fn written_value(text: &str, field: &str) -> Option<String> {
    let (key, index) = match field.split_once('[') {
        Some((k, rest)) => (k, Some(rest.strip_suffix(']')?.parse::<usize>().ok()?)),
        None => (field, None),
    };
    let (line, _) = key_position(text, key)?;
    let (_, value) = text.lines().nth(line - 1)?.split_once('=')?;
    let value = value.split('#').next()?.trim();
    let w = match index {
        None => value,
        Some(i) => value
            .strip_prefix('[')?
            .strip_suffix(']')?
            .split(',')
            .nth(i)?
            .trim(),
    };
    Some(w.to_string())
}

/// A message `field = value: rule` (a table's own check) with the value as `text` writes it
/// ([`as_written`]); any other message as it is.
pub fn message_as_written(text: &str, message: String) -> String {
    let Some((field, rest)) = message.split_once(" = ") else {
        return message;
    };
    let Some((value, rule)) = rest.split_once(": ") else {
        return message;
    };
    if field.contains(' ') {
        return message;
    }
    let mut rule = rule.to_string();
    // A breakpoint's rule names the one before (`(the one before is 500)`): as written, too.
    let before = field
        .rsplit_once('[')
        .and_then(|(key, i)| Some((key, i.strip_suffix(']')?.parse::<usize>().ok()?)))
        .filter(|&(_, i)| i > 0)
        .and_then(|(key, i)| {
            let marker = "(the one before is ";
            let at = rule.find(marker)? + marker.len();
            let end = at + rule[at..].find(')')?;
            let b = as_written(
                text,
                ParamError::new(format!("{key}[{}]", i - 1), &rule[at..end], ""),
            );
            Some((at, end, b.value))
        });
    if let Some((at, end, w)) = before {
        rule.replace_range(at..end, &w);
    }
    let e = ParamError {
        field: field.to_string(),
        value: value.to_string(),
        rule,
    };
    as_written(text, e).to_string()
}

/// A value's error in the TOML file `text` called `source_name`, its value as written
/// ([`as_written`]).
pub fn invalid_in(source_name: &str, text: &str, error: ParamError) -> FileError {
    FileError::Invalid {
        source_name: source_name.to_string(),
        position: field_position(text, &error.field),
        error: as_written(text, error),
    }
}

/// Where `text` (a TOML file) writes the field `field` of a rule's error: the line of its key
/// or its table's header (`gearbox.ratios[2]` is on the line of `gearbox.ratios`), else of the
/// key whose value holds it (`shift.upshift_speed_mps.values` in `upshift_speed_mps = { ... }`);
/// `None` when the file does not write it (the value came from a base).
pub fn field_position(text: &str, field: &str) -> Option<(usize, usize)> {
    let mut path = field.split('[').next().unwrap_or(field);
    if let Some(p) = key_position(text, path) {
        return Some(p);
    }
    while let Some((parent, _)) = path.rsplit_once('.') {
        path = parent;
        // An enclosing table's header is not where the value is written.
        if let Some((line, column)) = key_position(text, path) {
            let at = text.lines().nth(line - 1).unwrap_or("");
            if !at.trim_start().starts_with('[') {
                return Some((line, column));
            }
        }
    }
    None
}

/// Turns a TOML deserialisation error into a one-line error with line and column.
pub fn syntax_error(source_name: &str, text: &str, e: &toml::de::Error) -> FileError {
    // A table's own check names the key inside it: that key's line, not the table's header.
    let inner = e.span().and_then(|s| {
        let path = key_path_at(text, s.start)?;
        key_position(text, &inner_key(e.message(), &path)?)
    });
    let (line, column) = inner
        .or_else(|| e.span().map(|s| line_column(text, s.start)))
        .unwrap_or((1, 1));
    FileError::Syntax {
        source_name: source_name.to_string(),
        line,
        column,
        message: message_as_written(
            text,
            readable_message(e.message(), e.span().and_then(|s| text.get(s))),
        ),
    }
}

/// A TOML deserialisation message as an error shows it: on one line, a number that serde spells
/// out in full (`floating point `1000...0``, 301 digits where the file says `1e300`) as the file
/// wrote it (`written`, the text at the error's position, when that is the same number) or else
/// in exponent notation, and Rust's unsigned integer types in words ("expected a whole number
/// >= 0", not "expected usize").
pub fn readable_message(message: &str, written: Option<&str>) -> String {
    let one_line = message.trim().replace('\n', " ");
    let mut out = String::with_capacity(one_line.len());
    let mut parts = one_line.split('`');
    if let Some(first) = parts.next() {
        out.push_str(first);
    }
    // Odd parts are inside backticks.
    for (i, part) in parts.enumerate() {
        out.push('`');
        if i % 2 == 0 && part.chars().count() > MAX_ECHO_CHARS {
            out.push_str(&readable_number(part, written));
        } else {
            out.push_str(part);
        }
    }
    for ty in ["usize", "u64", "u32", "u16", "u8"] {
        out = replace_word(
            &out,
            &format!("expected {ty}"),
            "expected a whole number >= 0",
        );
    }
    out
}

/// A long quoted value: `written` when it is the same number, else [`shorten`]'s form.
fn readable_number(quoted: &str, written: Option<&str>) -> String {
    let as_written = written.map(str::trim).filter(|w| {
        w.chars().count() <= MAX_ECHO_CHARS
            && matches!(
                (w.replace('_', "").parse::<f64>(), quoted.parse::<f64>()),
                (Ok(a), Ok(b)) if a == b
            )
    });
    match as_written {
        Some(w) => w.to_string(),
        None => shorten(quoted.to_string()),
    }
}

/// `text` with each `word` that no letter, digit or `_` follows replaced by `by`.
fn replace_word(text: &str, word: &str, by: &str) -> String {
    let mut out = String::with_capacity(text.len());
    let mut rest = text;
    while let Some(at) = rest.find(word) {
        let after = &rest[at + word.len()..];
        let whole = !after
            .chars()
            .next()
            .is_some_and(|c| c.is_alphanumeric() || c == '_');
        out.push_str(&rest[..at]);
        out.push_str(if whole { by } else { word });
        rest = after;
    }
    out.push_str(rest);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn long_values_are_shortened() {
        assert_eq!(shorten("0.5".into()), "0.5");
        let big = format!("{}", 1e308_f64);
        assert!(big.len() > 300);
        assert_eq!(ParamError::new("x", 1e308, "rule").value, "1e308");
        let e = ParamError::new("name", "y".repeat(100_000), "rule");
        assert_eq!(
            e.value,
            format!("{}... (100000 characters)", "y".repeat(32))
        );
        assert!(e.to_string().len() < 100);
    }

    #[test]
    fn a_byte_order_mark_is_no_column() {
        // Before: (1, 12) with the mark, (1, 11) without.
        let text = "mass_kg = = 3\n";
        assert_eq!(line_column(text, 10), (1, 11));
        let marked = format!("\u{feff}{text}");
        assert_eq!(line_column(&marked, 10 + 3), (1, 11));
        assert_eq!(line_column(&marked, 0), (1, 1));
        assert_eq!(line_column(&format!("{marked}x = 1\n"), 3 + 14), (2, 1));
    }

    #[test]
    fn value_errors_echo_the_number_as_written() {
        // Before: "solver.rtol = 0.000000000000001: ...".
        let text = "[solver]\nrtol = 1e-15 # tight\n[gearbox]\nratios = [3.0, 1_0e-1, 2.0]\n";
        let e = as_written(text, ParamError::new("solver.rtol", 1e-15, "rule"));
        assert_eq!(e.to_string(), "solver.rtol = 1e-15: rule");
        let e = as_written(text, ParamError::new("gearbox.ratios[1]", 1.0, "rule"));
        assert_eq!(e.value, "1_0e-1");
        // Another number, a key the file lacks, a value that is no number: as the value is.
        let e = as_written(text, ParamError::new("solver.rtol", 2e-15, "rule"));
        assert_eq!(e.value, "0.000000000000002");
        let e = as_written(text, ParamError::new("solver.atol", 1e-15, "rule"));
        assert_eq!(e.value, "0.000000000000001");
        let e = as_written(text, ParamError::new("gearbox.ratios", "3 ratios", "rule"));
        assert_eq!(e.value, "3 ratios");
        let m = message_as_written(text, "gearbox.ratios[2] = 2: must fall".into());
        assert_eq!(m, "gearbox.ratios[2] = 2.0: must fall");
        let m = message_as_written(
            text,
            "gearbox.ratios[2] = 2: must fall (the one before is 1)".into(),
        );
        assert_eq!(
            m,
            "gearbox.ratios[2] = 2.0: must fall (the one before is 1_0e-1)"
        );
        let m = message_as_written(text, "unknown field `x` = 1: y".into());
        assert_eq!(m, "unknown field `x` = 1: y");
    }

    #[test]
    fn a_byte_order_mark_hides_no_key() {
        let text = "\u{feff}[solver]\nrtol = 1e-15\n";
        assert_eq!(key_position(text, "solver.rtol"), Some((2, 1)));
        assert_eq!(key_position("\u{feff}rtol = 1\n", "rtol"), Some((1, 1)));
        let e = as_written(text, ParamError::new("solver.rtol", 1e-15, "rule"));
        assert_eq!(e.value, "1e-15");
    }

    #[test]
    fn toml_messages_echo_numbers_as_written() {
        for (text, want) in [
            ("n = 1e300\n", "n = 1e300"),
            ("n = 1.5e300\n", "n = 1.5e300"),
            ("n = -1_0e299\n", "n = -1_0e299"),
        ] {
            #[derive(Debug, serde::Deserialize)]
            #[allow(dead_code)]
            struct T {
                n: usize,
            }
            let e = toml::from_str::<T>(text).unwrap_err();
            let m = syntax_error("f.toml", text, &e).to_string();
            let written = &want[4..];
            assert!(
                m.contains(&format!("`{written}`")) && m.contains("a whole number >= 0"),
                "{m}"
            );
            assert!(m.len() < 100, "{m}");
        }
        // Without the file's text: exponent notation.
        let m = readable_message(&format!("floating point `{}`, expected u32", 1e300), None);
        assert_eq!(m, "floating point `1e300`, expected a whole number >= 0");
        assert_eq!(
            readable_message("expected usize_x or u8", None),
            "expected usize_x or u8"
        );
    }
}
