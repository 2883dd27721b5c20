//! CSV text, as the readers of user files and EPA's files split it (no I/O: the callers read
//! the files). Two forms:
//!
//! - [`split_csv`]: whole records per RFC 4180 (quoted fields, `""` for a quote inside quotes, a
//!   comma or a line break inside quotes, CRLF or LF, a leading byte-order mark dropped), for
//!   files with text fields (EPA's Test Car List).
//! - [`unquoted`]: one field of a numeric file (a drive cycle, a trace to check), whose names and
//!   numbers a spreadsheet may write in quotes (`"time_s","speed_mps"`, `"1.5"`); such files
//!   have no comma inside a field, so their lines split at every comma and each field is
//!   unquoted.

/// Splits CSV text into records (RFC 4180: quoted fields, `""` inside quotes, CRLF or LF; a
/// leading byte-order mark is dropped). A record that cannot be split (an unterminated quote) is
/// an `Err` naming its line; the rest of the file is still read.
pub fn split_csv(text: &str) -> Vec<(usize, Result<Vec<String>, String>)> {
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let mut out = Vec::new();
    let mut fields = Vec::new();
    let mut field = String::new();
    let mut quoted = false;
    let mut was_quoted = false;
    let mut line = 1;
    let mut start_line = 1;
    let mut chars = text.chars().peekable();
    let mut bad: Option<String> = None;
    while let Some(c) = chars.next() {
        if quoted {
            match c {
                '"' if chars.peek() == Some(&'"') => {
                    chars.next();
                    field.push('"');
                }
                '"' => quoted = false,
                '\n' => {
                    line += 1;
                    field.push(c);
                }
                _ => field.push(c),
            }
            continue;
        }
        match c {
            '"' if field.is_empty() && !was_quoted => {
                quoted = true;
                was_quoted = true;
            }
            '"' => {
                bad.get_or_insert_with(|| "a quote inside an unquoted field".into());
                field.push(c);
            }
            ',' => {
                fields.push(std::mem::take(&mut field));
                was_quoted = false;
            }
            '\r' if chars.peek() == Some(&'\n') => {}
            '\n' => {
                fields.push(std::mem::take(&mut field));
                was_quoted = false;
                let rec = std::mem::take(&mut fields);
                if !(rec.len() == 1 && rec[0].is_empty()) {
                    out.push((start_line, bad.take().map_or(Ok(rec), Err)));
                }
                bad = None;
                line += 1;
                start_line = line;
            }
            _ => {
                if was_quoted {
                    bad.get_or_insert_with(|| "text after a closing quote".into());
                }
                field.push(c);
            }
        }
    }
    if quoted {
        out.push((start_line, Err("a quoted field is not closed".into())));
    } else if !field.is_empty() || !fields.is_empty() {
        fields.push(field);
        out.push((start_line, bad.map_or(Ok(fields), Err)));
    }
    out
}

/// A field of a numeric CSV line without its surrounding blanks and double quotes (`"x"` is
/// `x`, `""` inside quotes is one quote); any other field as it is, trimmed.
pub fn unquoted(field: &str) -> String {
    let t = field.trim();
    match t.strip_prefix('"').and_then(|x| x.strip_suffix('"')) {
        Some(inner) => inner.replace("\"\"", "\""),
        None => t.to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_field_loses_its_quotes_and_blanks_only() {
        assert_eq!(unquoted(" \"time_s\" "), "time_s");
        assert_eq!(unquoted("\"a \"\"b\"\"\""), "a \"b\"");
        assert_eq!(unquoted("1.5"), "1.5");
        assert_eq!(unquoted("\"open"), "\"open");
    }
}
