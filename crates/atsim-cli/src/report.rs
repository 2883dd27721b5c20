//! `report.html`: one self-contained page per run — the summary (tables of named values with
//! units), the shift table, the energy audit as a table and a bar chart, interactive time plots
//! ([`crate::interactive`]), every figure and the full parameter set (TOML).
//!
//! Nothing is fetched: the style sheet is inline, figures are embedded as `data:` URIs (PNG and
//! SVG alike, base64), the bar chart is inline SVG, the plotting library and the samples are
//! inline scripts. It opens from the file alone in any browser, offline.

use std::fmt::Write as _;
use std::fs;
use std::path::Path;

use anyhow::{Context, Result};
use atsim::simulation::MemoryRecorder;
use atsim::VehicleConfig;
use serde_json::Value;

use crate::reference::Reference;

/// Writes the report of a run to `path`.
///
/// `summary_json` is the run's `summary.json` value; `reference` the drive cycle of a cycle run;
/// `figures` are file names inside `figures_dir` (as [`crate::plots::write_figures`] returns
/// them), embedded in that order.
pub fn write_report(
    path: &Path,
    summary_json: &Value,
    rec: &MemoryRecorder,
    config: &VehicleConfig,
    reference: Option<&Reference>,
    figures_dir: &Path,
    figures: &[String],
) -> Result<()> {
    let html = render_report(summary_json, rec, config, reference, figures_dir, figures)?;
    fs::write(path, html).with_context(|| format!("cannot write {}", path.display()))
}

/// The report's HTML text.
pub fn render_report(
    summary_json: &Value,
    rec: &MemoryRecorder,
    config: &VehicleConfig,
    reference: Option<&Reference>,
    figures_dir: &Path,
    figures: &[String],
) -> Result<String> {
    let mut h = String::with_capacity(1 << 20);
    let str_field = |k: &str| summary_json.get(k).and_then(Value::as_str);
    let preset = str_field("preset").unwrap_or(&config.name);
    let title = match str_field("maneuver") {
        Some(m) => format!("atsim run: {preset} / {m}"),
        None => format!("atsim run: {preset}"),
    };
    let _ = write!(
        h,
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n\
         <meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n\
         <title>{t}</title>\n<style>\n{CSS}</style>\n</head>\n<body>\n<main>\n<h1>{t}</h1>\n\
         <p class=\"lead\">{d}</p>\n\
         <nav><a href=\"#summary\">Summary</a> · <a href=\"#shifts\">Shifts</a> · \
         <a href=\"#energy\">Energy audit</a> · <a href=\"#interactive\">Time plots</a> · \
         <a href=\"#figures\">Figures</a> · \
         <a href=\"#parameters\">Parameters</a></nav>\n",
        t = esc(&title),
        d = esc(&config.description),
    );

    summary_section(&mut h, summary_json);
    shift_section(&mut h, rec);
    energy_section(&mut h, summary_json.get("energy"));
    crate::interactive::section(&mut h, rec, reference);
    figure_section(&mut h, figures_dir, figures)?;
    parameter_section(&mut h, config);

    let _ = write!(
        h,
        "<footer>Written by atsim {}. This page is self-contained: it loads nothing. \
         Interactive plots: uPlot 1.6.32 by Leon Sorokin, MIT licence (inlined with its \
         notice).</footer>\n\
         </main>\n</body>\n</html>\n",
        esc(env!("CARGO_PKG_VERSION"))
    );
    Ok(h)
}

const CSS: &str = "\
:root { color-scheme: light; }
body { margin: 0; background: #f4f5f7; color: #1e1e1e;
  font: 15px/1.45 system-ui, -apple-system, 'Segoe UI', Roboto, 'DejaVu Sans', sans-serif; }
main { max-width: 1260px; margin: 0 auto; padding: 16px 24px 40px; background: #fff; }
h1 { font-size: 26px; margin: 8px 0 4px; }
h2 { font-size: 20px; margin: 32px 0 10px; padding-bottom: 4px; border-bottom: 2px solid #dde1e6; }
.lead { color: #555; margin: 0 0 8px; }
nav { margin: 8px 0 0; font-size: 14px; }
a { color: #1f5fa8; }
table { border-collapse: collapse; margin: 6px 0; font-size: 14px; }
th, td { border: 1px solid #d6d9dd; padding: 4px 10px; text-align: left; overflow-wrap: anywhere; }
h3 { font-size: 17px; margin: 20px 0 6px; }
h4 { font-size: 15px; margin: 14px 0 4px; }
table.summary td:first-child { min-width: 180px; max-width: 360px; }
table.summary td:nth-child(2) { max-width: 520px; }
table.summary td:nth-child(3) { color: #555; white-space: nowrap; }
table.summary td:nth-child(4) code { color: #777; font-size: 12px; white-space: nowrap; }
.scroll { max-height: 340px; overflow: auto; display: inline-block; border: 1px solid #e2e4e8; }
.scroll.tall { max-height: 560px; }
.scroll table { margin: 0; }
th { background: #eef1f4; font-weight: 600; }
tr:nth-child(even) td { background: #fafbfc; }
td.num { text-align: right; font-variant-numeric: tabular-nums;
  font-family: 'DejaVu Sans Mono', Menlo, Consolas, monospace; }
code { font-family: 'DejaVu Sans Mono', Menlo, Consolas, monospace; font-size: 13px; }
figure { margin: 18px 0; }
figure img { display: block; max-width: 100%; height: auto; border: 1px solid #e2e4e8; }
figcaption { color: #555; font-size: 13px; margin-top: 4px; }
pre { background: #f6f8fa; border: 1px solid #e2e4e8; padding: 12px; overflow: auto;
  font-size: 12.5px; line-height: 1.4; max-height: 720px; }
svg.bars { max-width: 100%; height: auto; }
.note { color: #666; font-style: italic; }
footer { margin-top: 36px; color: #777; font-size: 12px; }
";

/// HTML-escapes text for element content and attribute values.
pub fn esc(s: &str) -> String {
    let mut o = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => o.push_str("&amp;"),
            '<' => o.push_str("&lt;"),
            '>' => o.push_str("&gt;"),
            '"' => o.push_str("&quot;"),
            '\'' => o.push_str("&#39;"),
            c => o.push(c),
        }
    }
    o
}

/// A number for people: up to 6 significant digits, scientific outside 1e-3..1e7.
fn num(v: f64) -> String {
    if !v.is_finite() {
        return format!("{v}");
    }
    if v == 0.0 {
        return "0".into();
    }
    let a = v.abs();
    if (1e-3..1e7).contains(&a) {
        let decimals = (5 - a.log10().floor() as i32).clamp(0, 8) as usize;
        let s = format!("{v:.decimals$}");
        let s = if s.contains('.') {
            s.trim_end_matches('0').trim_end_matches('.').to_string()
        } else {
            s
        };
        if s == "-0" {
            "0".into()
        } else {
            s
        }
    } else {
        format!("{v:.4e}")
    }
}

fn json_value(v: &Value) -> (String, bool) {
    match v {
        Value::Null => ("—".into(), false),
        Value::Bool(b) => (if *b { "yes" } else { "no" }.to_string(), false),
        Value::Number(n) => {
            if n.is_f64() {
                (num(n.as_f64().unwrap_or(f64::NAN)), true)
            } else {
                (n.to_string(), true)
            }
        }
        Value::String(s) => (esc(s), false),
        Value::Array(a) if a.is_empty() => ("none".into(), false),
        Value::Array(a) => (
            a.iter()
                .map(|x| json_value(x).0)
                .collect::<Vec<_>>()
                .join(", "),
            false,
        ),
        Value::Object(_) => (esc(&v.to_string()), false),
    }
}

/// Unit suffixes of the project's unit-suffixed names, longest first, and the unit shown.
const UNIT_SUFFIXES: &[(&str, &str)] = &[
    ("l_per_100km", "L/100 km"),
    ("g_per_km", "g/km"),
    ("mpg_us", "mpg (US)"),
    ("mps2", "m/s²"),
    ("mps3", "m/s³"),
    ("mps", "m/s"),
    ("kmh", "km/h"),
    ("rpm", "rpm"),
    ("gps", "g/s"),
    ("nm", "N m"),
    ("pct", "%"),
    ("kj", "kJ"),
    ("j", "J"),
    ("g", "g"),
    ("l", "L"),
    ("km", "km"),
    ("m", "m"),
    ("s", "s"),
];

/// Human labels of the summary's keys (`summary.json`, its `trace` and `fuel` objects).
const LABELS: &[(&str, &str)] = &[
    ("name", "phase"),
    ("preset", "car"),
    ("maneuver", "manoeuvre or drive cycle"),
    ("duration_s", "simulated time"),
    ("sample_period_s", "sample period"),
    ("final_speed_mps", "final speed"),
    ("final_speed_kmh", "final speed"),
    ("max_speed_mps", "highest speed"),
    ("max_engine_speed_rpm", "highest engine speed"),
    ("distance_m", "distance"),
    ("shift_count", "gear changes"),
    ("final_gear", "final gear"),
    ("integrator_steps", "integrator steps"),
    ("rejected_steps", "rejected steps"),
    ("rhs_evaluations", "right-hand-side evaluations"),
    ("wall_time_s", "wall-clock time"),
    ("outputs", "files written"),
    ("trace", "Following the drive cycle"),
    ("speed_rmse_kmh", "speed error, root mean square"),
    ("max_deviation_kmh", "largest speed deviation"),
    ("max_deviation_time_s", "time of the largest deviation"),
    (
        "distance_error_m",
        "distance driven − distance of the trace",
    ),
    ("distance_error_rel", "distance error, relative"),
    (
        "time_outside_band_s",
        "time outside the EPA band (±2 mph, ±1 s)",
    ),
    (
        "time_outside_band_full_throttle_s",
        "of which with the throttle wide open",
    ),
    ("outside_band", "intervals outside the EPA band"),
    ("fuel", "Fuel"),
    ("fuel_g", "fuel mass"),
    ("fuel_l", "fuel volume"),
    ("l_per_100km", "consumption"),
    ("mpg_us", "fuel economy"),
    ("co2_g_per_km", "CO₂"),
    ("fuel_energy_j", "fuel energy (lower heating value)"),
    (
        "engine_efficiency",
        "mean engine efficiency (engine work / fuel energy)",
    ),
    ("phases", "per phase"),
    (
        "ftp75_weighted_l_per_100km",
        "FTP-75 bag-weighted consumption",
    ),
    ("ftp75_weighted_mpg_us", "FTP-75 bag-weighted fuel economy"),
];

/// The entries of `map` in the order of [`LABELS`] (the order of `summary.json`'s fields),
/// unknown keys after them in their own order.
fn ordered(map: &serde_json::Map<String, Value>) -> Vec<(&String, &Value)> {
    let mut v: Vec<(&String, &Value)> = map.iter().collect();
    v.sort_by_key(|(k, _)| {
        LABELS
            .iter()
            .position(|(l, _)| l == k)
            .unwrap_or(LABELS.len())
    });
    v
}

/// The unit of a unit-suffixed key (`""` for none).
fn unit_of(key: &str) -> &'static str {
    UNIT_SUFFIXES
        .iter()
        .find(|(suffix, _)| {
            key == *suffix
                || (key.len() > suffix.len()
                    && key.ends_with(suffix)
                    && key.as_bytes()[key.len() - suffix.len() - 1] == b'_')
        })
        .map(|(_, unit)| *unit)
        .unwrap_or("")
}

/// The human label of `key`: from [`LABELS`], else the key without its unit, in words.
fn label_of(key: &str) -> String {
    if let Some((_, l)) = LABELS.iter().find(|(k, _)| *k == key) {
        return (*l).to_string();
    }
    let unit = UNIT_SUFFIXES
        .iter()
        .find(|(suffix, _)| key.ends_with(&format!("_{suffix}")))
        .map(|(suffix, _)| suffix.len() + 1)
        .unwrap_or(0);
    key[..key.len() - unit].replace('_', " ")
}

fn summary_section(h: &mut String, summary: &Value) {
    h.push_str("<section id=\"summary\">\n<h2>Summary</h2>\n");
    match summary.as_object() {
        Some(map) if !map.is_empty() => {
            value_table(h, map, "summary", 0);
            for (k, v) in ordered(map) {
                if k == "energy" {
                    continue;
                }
                if let Some(sub) = v.as_object() {
                    let _ = writeln!(
                        h,
                        "<h3 id=\"summary-{0}\">{1}</h3>",
                        esc(k),
                        esc(&label_of(k))
                    );
                    value_table(h, sub, "summary sub", 1);
                }
            }
        }
        _ => h.push_str("<p class=\"note\">No summary available.</p>\n"),
    }
    h.push_str("</section>\n");
}

/// Rows per table above which a table scrolls in a box of its own.
const SCROLL_ROWS: usize = 12;

/// A table of the scalar entries of `map` (quantity, value, unit, key); arrays of objects and
/// of number tuples follow as tables of their own, nested objects (below the top level) as
/// sub-tables. `energy` is left out (the energy audit shows it).
fn value_table(h: &mut String, map: &serde_json::Map<String, Value>, class: &str, depth: usize) {
    let _ = writeln!(
        h,
        "<table class=\"{class}\">\n<tr><th>quantity</th><th>value</th><th>unit</th><th>key</th></tr>"
    );
    for (k, v) in ordered(map) {
        if k == "energy" || v.is_object() || is_table_array(v) {
            continue;
        }
        let (text, numeric) = json_value(v);
        let _ = writeln!(
            h,
            "<tr><td>{}</td><td{}>{}</td><td>{}</td><td><code>{}</code></td></tr>",
            esc(&label_of(k)),
            if numeric { " class=\"num\"" } else { "" },
            text,
            esc(unit_of(k)),
            esc(k),
        );
    }
    h.push_str("</table>\n");
    for (k, v) in ordered(map) {
        match v {
            Value::Object(sub) if depth > 0 && depth < 4 => {
                let _ = writeln!(h, "<h4>{}</h4>", esc(&label_of(k)));
                value_table(h, sub, class, depth + 1);
            }
            Value::Array(a) if is_table_array(v) => array_table(h, k, a),
            _ => {}
        }
    }
}

/// An array shown as a table: non-empty, every element an object or an array.
fn is_table_array(v: &Value) -> bool {
    match v {
        Value::Array(a) => {
            !a.is_empty() && (a.iter().all(Value::is_object) || a.iter().all(Value::is_array))
        }
        _ => false,
    }
}

/// An array of objects (one row each, a column per key) or of tuples (the EPA-band intervals
/// `[start_s, end_s, full-throttle fraction]`, else numbered columns).
fn array_table(h: &mut String, key: &str, a: &[Value]) {
    let _ = writeln!(h, "<h4>{} ({})</h4>", esc(&label_of(key)), a.len());
    let scroll = a.len() > SCROLL_ROWS;
    if scroll {
        h.push_str("<div class=\"scroll\">");
    }
    let _ = write!(h, "<table class=\"array\" data-key=\"{}\">\n<tr>", esc(key));
    if a.iter().all(Value::is_object) {
        let mut cols: Vec<&str> = Vec::new();
        for o in a.iter().filter_map(Value::as_object) {
            for (k, _) in ordered(o) {
                if !cols.contains(&k.as_str()) {
                    cols.push(k);
                }
            }
        }
        for c in &cols {
            let unit = unit_of(c);
            let _ = if unit.is_empty() {
                write!(h, "<th>{}</th>", esc(&label_of(c)))
            } else {
                write!(h, "<th>{} [{}]</th>", esc(&label_of(c)), esc(unit))
            };
        }
        h.push_str("</tr>\n");
        for o in a.iter().filter_map(Value::as_object) {
            h.push_str("<tr>");
            for c in &cols {
                let (text, numeric) = o.get(*c).map(json_value).unwrap_or(("—".into(), false));
                let _ = write!(
                    h,
                    "<td{}>{text}</td>",
                    if numeric { " class=\"num\"" } else { "" }
                );
            }
            h.push_str("</tr>\n");
        }
    } else if key == "outside_band" {
        h.push_str(
            "<th>start [s]</th><th>end [s]</th><th>duration [s]</th>\
             <th>at full throttle [%]</th></tr>\n",
        );
        for row in a.iter().filter_map(Value::as_array) {
            let x = |i: usize| row.get(i).and_then(Value::as_f64).unwrap_or(f64::NAN);
            let _ = writeln!(
                h,
                "<tr><td class=\"num\">{}</td><td class=\"num\">{}</td><td class=\"num\">{}</td>\
                 <td class=\"num\">{}</td></tr>",
                num(tidy(x(0))),
                num(tidy(x(1))),
                num(tidy(x(1) - x(0))),
                num(100.0 * x(2)),
            );
        }
    } else {
        let width = a
            .iter()
            .filter_map(Value::as_array)
            .map(Vec::len)
            .max()
            .unwrap_or(0);
        for i in 0..width {
            let _ = write!(h, "<th>{}</th>", i + 1);
        }
        h.push_str("</tr>\n");
        for row in a.iter().filter_map(Value::as_array) {
            h.push_str("<tr>");
            for x in row {
                let (text, numeric) = json_value(x);
                let _ = write!(
                    h,
                    "<td{}>{text}</td>",
                    if numeric { " class=\"num\"" } else { "" }
                );
            }
            h.push_str("</tr>\n");
        }
    }
    h.push_str("</table>\n");
    if scroll {
        h.push_str("</div>\n");
    }
}

fn shift_section(h: &mut String, rec: &MemoryRecorder) {
    let _ = writeln!(
        h,
        "<section id=\"shifts\">\n<h2>Shifts ({})</h2>",
        rec.shifts.len()
    );
    if rec.shifts.is_empty() {
        h.push_str("<p class=\"note\">The run made no gear change.</p>\n</section>\n");
        return;
    }
    let scroll = rec.shifts.len() > SHIFT_SCROLL_ROWS;
    if scroll {
        h.push_str("<div class=\"scroll tall\">");
    }
    h.push_str(
        "<table class=\"shifts\">\n<tr><th>#</th><th>time [s]</th><th>shift</th>\
         <th>vehicle speed [km/h]</th><th>vehicle speed [m/s]</th><th>throttle [%]</th>\
         <th>duration [s]</th><th>clutch energy [J]</th><th>peak jerk [m/s³]</th></tr>\n",
    );
    for (i, e) in rec.shifts.iter().enumerate() {
        let kind = if e.to_gear > e.from_gear {
            "up"
        } else {
            "down"
        };
        let _ = writeln!(
            h,
            "<tr><td class=\"num\">{}</td><td class=\"num\">{}</td><td>{} → {} ({kind})</td>\
             <td class=\"num\">{}</td><td class=\"num\">{}</td><td class=\"num\">{}</td>\
             <td class=\"num\">{}</td><td class=\"num\">{}</td><td class=\"num\">{}</td></tr>",
            i + 1,
            num(tidy(e.time_s)),
            e.from_gear,
            e.to_gear,
            num(e.vehicle_speed_mps * 3.6),
            num(e.vehicle_speed_mps),
            num(e.throttle_pct),
            num(tidy(e.duration_s)),
            num(e.clutch_energy_j),
            num(e.peak_jerk_mps3),
        );
    }
    h.push_str("</table>\n");
    if scroll {
        h.push_str("</div>\n");
    }
    h.push_str("</section>\n");
}

/// Shift-table rows above which the table scrolls in a box of its own.
const SHIFT_SCROLL_ROWS: usize = 20;

/// A time on a k * period grid without its last-bit noise.
fn tidy(t: f64) -> f64 {
    let r = (t * 1e9).round() / 1e9;
    if (r - t).abs() <= 1e-12 * t.abs().max(1.0) {
        r
    } else {
        t
    }
}

/// The audit's rows of the energy table: key, label, role (0 source, 1 sink/store, 2
/// residual), from the library's table (without the fuel level, which a paragraph gives, and
/// the relative residual, a row of its own).
fn energy_terms() -> impl Iterator<Item = (&'static str, &'static str, u8)> {
    use atsim::analysis::{AuditRole, AUDIT_TERMS};
    AUDIT_TERMS.iter().filter_map(|t| {
        let role = match t.role {
            AuditRole::Source => 0,
            AuditRole::Stored | AuditRole::Loss => 1,
            AuditRole::Residual => 2,
            AuditRole::Fuel | AuditRole::Ratio => return None,
        };
        Some((t.key, t.label, role))
    })
}

fn energy_section(h: &mut String, energy: Option<&Value>) {
    h.push_str("<section id=\"energy\">\n<h2>Energy audit</h2>\n");
    let Some(map) = energy.and_then(Value::as_object) else {
        h.push_str("<p class=\"note\">No energy audit available.</p>\n</section>\n");
        return;
    };
    let get = |k: &str| map.get(k).and_then(Value::as_f64);
    let engine = get("engine_work_j").filter(|v| v.is_finite() && *v != 0.0);
    let mut rows: Vec<(String, String, Option<f64>, u8)> = energy_terms()
        .filter(|(k, _, _)| map.contains_key(*k))
        .map(|(k, label, role)| (k.to_string(), label.to_string(), get(k), role))
        .collect();
    // Any further numeric key, after the known ones.
    for (k, v) in map {
        let fuel_level = k == "fuel_energy_j" || k == "engine_loss_j";
        if k != "residual_rel" && !fuel_level && !energy_terms().any(|(t, _, _)| t == k) {
            rows.push((k.clone(), k.clone(), v.as_f64(), 1));
        }
    }
    if let (Some(fuel), Some(e)) = (get("fuel_energy_j").filter(|f| *f > 0.0), engine) {
        let _ = writeln!(
            h,
            "<p>Fuel: {} kJ of chemical energy (lower heating value); {} kJ of it became engine \
             work ({} %), {} kJ engine heat.</p>",
            num(fuel / 1e3),
            num(e / 1e3),
            num(100.0 * e / fuel),
            num((fuel - e) / 1e3)
        );
    }
    let balance = if map.contains_key("trace_shortfall_j") {
        "<p>Engine work + trace shortfall (the work the trace demanded beyond full throttle) = \
         change of stored energy + every loss + residual. "
    } else {
        "<p>Engine work = change of stored energy + every loss + residual. "
    };
    h.push_str(balance);
    h.push_str(
        "Shares are of the engine work.</p>\n<table class=\"energy\">\n\
         <tr><th>term</th><th>key</th><th>energy [kJ]</th><th>share [%]</th></tr>\n",
    );
    for (k, label, v, _) in &rows {
        let kj = v.map(|x| num(x / 1e3)).unwrap_or_else(|| "—".into());
        let share = match (v, engine) {
            (Some(x), Some(e)) => num(100.0 * x / e),
            _ => "—".into(),
        };
        let _ = writeln!(
            h,
            "<tr><td>{}</td><td><code>{}</code></td><td class=\"num\">{kj}</td>\
             <td class=\"num\">{share}</td></tr>",
            esc(label),
            esc(k)
        );
    }
    if let Some(r) = map.get("residual_rel") {
        let _ = writeln!(
            h,
            "<tr><td>relative residual |residual| / engine work</td><td><code>residual_rel</code></td>\
             <td class=\"num\" colspan=\"2\">{}</td></tr>",
            json_value(r).0
        );
    }
    h.push_str("</table>\n");
    energy_bars(h, &rows);
    h.push_str("</section>\n");
}

/// A horizontal bar chart of the energy terms, kJ, as inline SVG.
fn energy_bars(h: &mut String, rows: &[(String, String, Option<f64>, u8)]) {
    let bars: Vec<(&str, f64, u8)> = rows
        .iter()
        .filter_map(|(_, label, v, role)| {
            v.filter(|x| x.is_finite())
                .map(|x| (label.as_str(), x / 1e3, *role))
        })
        .collect();
    if bars.is_empty() {
        return;
    }
    let (label_w, bar_w, value_w, row_h, top) = (260.0, 620.0, 140.0, 30.0, 14.0);
    let width = label_w + bar_w + value_w;
    let height = top * 2.0 + row_h * bars.len() as f64 + 22.0;
    let pos = bars.iter().map(|b| b.1).fold(0.0_f64, f64::max);
    let neg = bars.iter().map(|b| -b.1).fold(0.0_f64, f64::max);
    let span = if pos + neg > 0.0 { pos + neg } else { 1.0 };
    let x0 = label_w + bar_w * neg / span;
    let scale = bar_w / span;
    let _ = writeln!(
        h,
        "<svg class=\"bars\" role=\"img\" aria-label=\"energy audit bar chart\" \
         width=\"{width}\" height=\"{height}\" viewBox=\"0 0 {width} {height}\" \
         font-family=\"system-ui, 'DejaVu Sans', sans-serif\" font-size=\"13\">"
    );
    for (i, (label, v, role)) in bars.iter().enumerate() {
        let y = top + row_h * i as f64;
        let color = match role {
            0 => "#1f77b4",
            2 => "#7f7f7f",
            _ => "#ff7f0e",
        };
        let (bx, bw) = if *v >= 0.0 {
            (x0, v * scale)
        } else {
            (x0 + v * scale, -v * scale)
        };
        // A visible sliver for tiny non-zero values.
        let bw = if *v != 0.0 { bw.max(1.0) } else { 0.0 };
        let _ = writeln!(
            h,
            "<text x=\"{}\" y=\"{}\" text-anchor=\"end\">{}</text>\
             <rect x=\"{bx:.2}\" y=\"{}\" width=\"{bw:.2}\" height=\"{}\" fill=\"{color}\"/>\
             <text x=\"{}\" y=\"{}\">{} kJ</text>",
            label_w - 10.0,
            y + row_h * 0.62,
            esc(label),
            y + 4.0,
            row_h - 8.0,
            x0 + v.max(0.0) * scale + 6.0,
            y + row_h * 0.62,
            num(*v),
        );
    }
    let y_end = top + row_h * bars.len() as f64;
    let _ = writeln!(
        h,
        "<line x1=\"{x0:.2}\" y1=\"{}\" x2=\"{x0:.2}\" y2=\"{}\" stroke=\"#333\" stroke-width=\"1\"/>\
         <text x=\"{x0:.2}\" y=\"{}\" text-anchor=\"middle\" fill=\"#555\">0 kJ</text>\n</svg>",
        top - 4.0,
        y_end,
        y_end + 16.0
    );
}

/// Width and height of a PNG (from its header) or an SVG (its `width`/`height` attributes).
fn image_size(bytes: &[u8], svg: bool) -> Option<(u32, u32)> {
    if !svg {
        if bytes.len() >= 24 && bytes.starts_with(b"\x89PNG\r\n\x1a\n") {
            let w = u32::from_be_bytes(bytes[16..20].try_into().ok()?);
            let hh = u32::from_be_bytes(bytes[20..24].try_into().ok()?);
            return Some((w, hh));
        }
        return None;
    }
    let text = std::str::from_utf8(bytes.get(..bytes.len().min(512))?).ok()?;
    let tag_end = text.find('>')?;
    let tag = &text[..tag_end];
    let attr = |name: &str| -> Option<u32> {
        let i = tag.find(&format!(" {name}=\""))? + name.len() + 3;
        let rest = &tag[i..];
        rest[..rest.find('"')?].trim().parse().ok()
    };
    Some((attr("width")?, attr("height")?))
}

fn figure_section(h: &mut String, dir: &Path, figures: &[String]) -> Result<()> {
    h.push_str("<section id=\"figures\">\n<h2>Figures</h2>\n");
    if figures.is_empty() {
        h.push_str("<p class=\"note\">No figures were written for this run.</p>\n");
    } else {
        h.push_str("<p>");
        for (i, f) in figures.iter().enumerate() {
            if i > 0 {
                h.push_str(" · ");
            }
            let _ = write!(h, "<a href=\"#fig-{0}\">{0}</a>", esc(stem(f)));
        }
        h.push_str("</p>\n");
    }
    for f in figures {
        let path = dir.join(f);
        let bytes =
            fs::read(&path).with_context(|| format!("cannot read figure {}", path.display()))?;
        let lower = f.to_ascii_lowercase();
        let (mime, svg) = if lower.ends_with(".png") {
            ("image/png", false)
        } else if lower.ends_with(".svg") {
            ("image/svg+xml", true)
        } else {
            anyhow::bail!("figure {f}: only .png and .svg can be embedded");
        };
        let size = image_size(&bytes, svg)
            .map(|(w, hh)| format!(" width=\"{w}\" height=\"{hh}\""))
            .unwrap_or_default();
        let _ = writeln!(
            h,
            "<figure id=\"fig-{s}\"><img alt=\"{s}\"{size} src=\"data:{mime};base64,{b}\">\
             <figcaption>{f}</figcaption></figure>",
            s = esc(stem(f)),
            b = base64(&bytes),
            f = esc(f),
        );
    }
    h.push_str("</section>\n");
    Ok(())
}

fn stem(f: &str) -> &str {
    f.rsplit_once('.').map(|(s, _)| s).unwrap_or(f)
}

fn parameter_section(h: &mut String, config: &VehicleConfig) {
    h.push_str("<section id=\"parameters\">\n<h2>Parameters</h2>\n");
    let (text, what) = match toml::to_string_pretty(config) {
        Ok(t) => (t, "TOML"),
        Err(_) => match serde_json::to_string_pretty(config) {
            Ok(j) => (j, "JSON"),
            Err(e2) => (format!("cannot serialise the parameters: {e2}"), "error"),
        },
    };
    let _ = writeln!(
        h,
        "<p>The full parameter set of this run ({what}, the vehicle-file format):</p>\n\
         <pre class=\"params\">{}</pre>",
        esc(&text)
    );
    h.push_str("</section>\n");
}

/// Standard base64 (RFC 4648) with padding.
pub fn base64(data: &[u8]) -> String {
    const T: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut o = String::with_capacity(data.len().div_ceil(3) * 4);
    for c in data.chunks(3) {
        let b = [c[0], *c.get(1).unwrap_or(&0), *c.get(2).unwrap_or(&0)];
        let n = (u32::from(b[0]) << 16) | (u32::from(b[1]) << 8) | u32::from(b[2]);
        o.push(T[(n >> 18) as usize & 63] as char);
        o.push(T[(n >> 12) as usize & 63] as char);
        o.push(if c.len() > 1 {
            T[(n >> 6) as usize & 63] as char
        } else {
            '='
        });
        o.push(if c.len() > 2 {
            T[n as usize & 63] as char
        } else {
            '='
        });
    }
    o
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plots::{write_figures, PlotFormat};
    use atsim::simulation::{simulate, Model, RunOptions};

    fn run() -> (MemoryRecorder, VehicleConfig, Value) {
        let config = atsim::preset::seed();
        let model = Model::new(config.clone()).unwrap();
        let sc = atsim::scenario::maneuver("passing").unwrap();
        let mut rec = MemoryRecorder::default();
        let r = simulate(
            &model,
            &sc,
            &RunOptions {
                duration_s: Some(5.0),
                ..Default::default()
            },
            &mut rec,
        )
        .unwrap();
        let summary = serde_json::json!({
            "preset": "seed",
            "maneuver": "passing",
            "duration_s": r.duration_s,
            "final_speed_kmh": r.final_speed_mps * 3.6,
            "shift_count": r.shift_count,
            "outputs": ["signals.csv", "shifts.csv"],
            "energy": r.energy,
        });
        (rec, config, summary)
    }

    fn tmpdir(tag: &str) -> std::path::PathBuf {
        let d = std::env::temp_dir().join(format!("atsim-report-{tag}-{}", std::process::id()));
        let _ = fs::remove_dir_all(&d);
        fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn base64_matches_rfc4648() {
        assert_eq!(base64(b""), "");
        assert_eq!(base64(b"f"), "Zg==");
        assert_eq!(base64(b"fo"), "Zm8=");
        assert_eq!(base64(b"foo"), "Zm9v");
        assert_eq!(base64(b"foobar"), "Zm9vYmFy");
        assert_eq!(base64(&[0xff, 0xfe, 0xfd]), "//79");
    }

    #[test]
    fn escaping_and_numbers() {
        assert_eq!(
            esc("<a href=\"x\">&'"),
            "&lt;a href=&quot;x&quot;&gt;&amp;&#39;"
        );
        assert_eq!(num(163.61234567), "163.612");
        assert_eq!(num(2.0), "2");
        assert_eq!(num(0.0), "0");
        assert_eq!(num(5.9e-10), "5.9000e-10");
        assert_eq!(num(f64::NAN), "NaN");
    }

    #[test]
    fn report_embeds_everything_and_fetches_nothing() {
        let (rec, mut config, summary) = run();
        assert!(!rec.shifts.is_empty());
        // Markup in a parameter must come out escaped.
        config.description = "<script>alert(1)</script> & \"quotes\"".into();
        for format in [PlotFormat::Png, PlotFormat::Svg] {
            let d = tmpdir(format.extension());
            let figs = write_figures(&d, &rec, &config, format, &Default::default()).unwrap();
            let path = d.join("report.html");
            write_report(&path, &summary, &rec, &config, None, &d, &figs).unwrap();
            let html = fs::read_to_string(&path).unwrap();
            assert!(html.starts_with("<!DOCTYPE html>"));
            assert!(html.trim_end().ends_with("</html>"));
            let mime = match format {
                PlotFormat::Png => "data:image/png;base64,",
                PlotFormat::Svg => "data:image/svg+xml;base64,",
            };
            assert_eq!(html.matches(mime).count(), figs.len());
            for f in &figs {
                let b = base64(&fs::read(d.join(f)).unwrap());
                assert!(html.contains(&b), "{f} is not embedded");
            }
            // Shift table rows.
            for e in &rec.shifts {
                assert!(html.contains(&format!("<td>{} → {} (", e.from_gear, e.to_gear)));
            }
            assert_eq!(
                html.matches("<tr><td class=\"num\">").count(),
                rec.shifts.len()
            );
            // Energy keys (but the trace's shortfall, a quasi-static term not written when 0,
            // and so absent from this dynamic run's summary).
            for (k, _, _) in energy_terms().filter(|t| t.0 != "trace_shortfall_j") {
                assert!(html.contains(&format!("<code>{k}</code>")), "{k}");
            }
            assert!(!html.contains("trace shortfall"));
            assert!(html.contains("<code>residual_rel</code>"));
            assert!(html.contains("<svg class=\"bars\""));
            // Parameters, escaped.
            assert!(html.contains("final_drive_ratio = 3.07"));
            assert!(html.contains("&lt;script&gt;alert(1)&lt;/script&gt; &amp; "));
            // Only the interactive plots' three scripts (data, library, set-up).
            assert_eq!(html.matches("<script").count(), 3);
            // Seven panels: the seed car has no fuel model and this run does not brake.
            assert!(html.contains("<div id=\"uplots\" data-panels=\"7\">"));
            // Nothing fetched.
            assert!(!html.contains("http://") && !html.contains("https://"));
            assert!(!html.contains(" src=\"http") && !html.contains("url("));
            fs::remove_dir_all(&d).ok();
        }
    }

    #[test]
    fn report_of_an_empty_run() {
        let d = tmpdir("empty");
        let config = atsim::preset::seed();
        let rec = MemoryRecorder::default();
        let path = d.join("report.html");
        write_report(&path, &Value::Null, &rec, &config, None, &d, &[]).unwrap();
        let html = fs::read_to_string(&path).unwrap();
        assert!(html.contains("made no gear change"));
        assert!(html.contains("No energy audit available"));
        assert!(html.contains("No figures were written"));
        // A NaN (null in JSON) energy term and an unknown figure type.
        let summary = serde_json::json!({"energy": {"engine_work_j": null, "kinetic_j": 1.0}});
        let html = render_report(&summary, &rec, &config, None, &d, &[]).unwrap();
        assert!(html.contains("<code>kinetic_j</code>"));
        fs::write(d.join("x.gif"), b"GIF89a").unwrap();
        assert!(render_report(&summary, &rec, &config, None, &d, &["x.gif".into()]).is_err());
        assert!(render_report(&summary, &rec, &config, None, &d, &["missing.png".into()]).is_err());
        fs::remove_dir_all(&d).ok();
    }

    #[test]
    fn cycle_summary_is_tables_of_named_values_with_units() {
        let config = atsim::preset::compact();
        let rec = MemoryRecorder::default();
        let band: Vec<[f64; 3]> = (0..30)
            .map(|i| [i as f64 * 10.0, i as f64 * 10.0 + 1.5, 0.5])
            .collect();
        let summary = serde_json::json!({
            "preset": "compact", "maneuver": "ftp75", "duration_s": 1874.0,
            "outputs": ["signals.csv", "shifts.csv", "summary.json"],
            "trace": {"speed_rmse_kmh": 0.2, "time_outside_band_s": 45.0, "outside_band": band},
            "fuel": {"fuel_g": 881.5, "l_per_100km": 6.62, "mpg_us": 35.5, "engine_efficiency": 0.189,
                     "phases": [{"name": "bag1", "fuel_g": 270.7, "distance_m": 5781.4, "l_per_100km": 6.25},
                                {"name": "bag2", "fuel_g": 340.1, "distance_m": 6216.4, "l_per_100km": 7.30}],
                     "ftp75_weighted_l_per_100km": 6.80},
            "energy": {"engine_work_j": 1.0},
        });
        let html = render_report(&summary, &rec, &config, None, Path::new("."), &[]).unwrap();
        let sec = &html[html.find("id=\"summary\"").unwrap()..html.find("id=\"shifts\"").unwrap()];
        // No raw JSON, no wide cells.
        assert!(
            !sec.contains("{&quot;") && !sec.contains("[[") && !sec.contains("{\""),
            "{sec}"
        );
        for cell in sec.split("<td").skip(1) {
            let text = &cell[cell.find('>').unwrap() + 1..cell.find("</td>").unwrap()];
            assert!(text.len() < 120, "wide cell: {text}");
        }
        // Human labels and units.
        for want in [
            "<td>consumption</td><td class=\"num\">6.62</td><td>L/100 km</td>",
            "<td>fuel economy</td><td class=\"num\">35.5</td><td>mpg (US)</td>",
            "<td>fuel mass</td><td class=\"num\">881.5</td><td>g</td>",
            "<td>speed error, root mean square</td><td class=\"num\">0.2</td><td>km/h</td>",
            "<td>time outside the EPA band (±2 mph, ±1 s)</td><td class=\"num\">45</td><td>s</td>",
            "<h3 id=\"summary-fuel\">Fuel</h3>",
            "<h3 id=\"summary-trace\">Following the drive cycle</h3>",
            "<th>phase</th><th>distance [m]</th><th>fuel mass [g]</th><th>consumption [L/100 km]</th>",
            "<td>bag2</td><td class=\"num\">6216.4</td><td class=\"num\">340.1</td>",
            "<h4>intervals outside the EPA band (30)</h4>",
            "<td class=\"num\">290</td><td class=\"num\">291.5</td><td class=\"num\">1.5</td><td class=\"num\">50</td>",
        ] {
            assert!(sec.contains(want), "missing {want}");
        }
        // 30 intervals scroll in a box of their own; energy stays out of the summary.
        assert!(
            sec.contains("<div class=\"scroll\"><table class=\"array\" data-key=\"outside_band\">")
        );
        assert!(!sec.contains("engine_work_j"));
        assert_eq!(unit_of("co2_g_per_km"), "g/km");
        assert_eq!(unit_of("max_speed_mps"), "m/s");
        assert_eq!(unit_of("shift_count"), "");
        assert_eq!(label_of("peak_jerk_mps3"), "peak jerk");
    }

    /// Writes a full passing run's report to /tmp/atsim-plots/report.html for viewing.
    #[test]
    #[ignore]
    fn preview_report() {
        let config = atsim::preset::seed();
        let model = Model::new(config.clone()).unwrap();
        let sc = atsim::scenario::maneuver("passing").unwrap();
        let mut rec = MemoryRecorder::default();
        let r = simulate(&model, &sc, &RunOptions::default(), &mut rec).unwrap();
        let summary = serde_json::json!({
            "preset": "seed", "maneuver": "passing", "duration_s": r.duration_s,
            "final_speed_kmh": r.final_speed_mps * 3.6, "shift_count": r.shift_count,
            "energy": r.energy,
        });
        let d = std::path::PathBuf::from("/tmp/atsim-plots/report");
        fs::create_dir_all(&d).unwrap();
        let format = match std::env::var("ATSIM_PLOTS").as_deref() {
            Ok("svg") => PlotFormat::Svg,
            _ => PlotFormat::Png,
        };
        let figs = write_figures(&d, &rec, &config, format, &Default::default()).unwrap();
        write_report(
            &d.join("report.html"),
            &summary,
            &rec,
            &config,
            None,
            &d,
            &figs,
        )
        .unwrap();
    }
}
