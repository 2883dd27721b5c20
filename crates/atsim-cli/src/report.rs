//! `report.html`: one self-contained page per run — the summary, the shift table, the energy
//! audit as a table and a bar chart, every figure and the full parameter set (TOML).
//!
//! Nothing is fetched: the style sheet is inline, figures are embedded as `data:` URIs (PNG and
//! SVG alike, base64), the bar chart is inline SVG, and the page has no script. It opens from the
//! file alone in any browser.

use std::fmt::Write as _;
use std::fs;
use std::path::Path;

use anyhow::{Context, Result};
use atsim::simulation::MemoryRecorder;
use atsim::VehicleConfig;
use serde_json::Value;

/// Writes the report of a run to `path`.
///
/// `summary_json` is the run's `summary.json` value; `figures` are file names inside
/// `figures_dir` (as [`crate::plots::write_figures`] returns them), embedded in that order.
pub fn write_report(
    path: &Path,
    summary_json: &Value,
    rec: &MemoryRecorder,
    config: &VehicleConfig,
    figures_dir: &Path,
    figures: &[String],
) -> Result<()> {
    let html = render_report(summary_json, rec, config, figures_dir, figures)?;
    fs::write(path, html).with_context(|| format!("cannot write {}", path.display()))
}

/// The report's HTML text.
pub fn render_report(
    summary_json: &Value,
    rec: &MemoryRecorder,
    config: &VehicleConfig,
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
         <a href=\"#energy\">Energy audit</a> · <a href=\"#figures\">Figures</a> · \
         <a href=\"#parameters\">Parameters</a></nav>\n",
        t = esc(&title),
        d = esc(&config.description),
    );

    summary_section(&mut h, summary_json);
    shift_section(&mut h, rec);
    energy_section(&mut h, summary_json.get("energy"));
    figure_section(&mut h, figures_dir, figures)?;
    parameter_section(&mut h, config);

    let _ = write!(
        h,
        "<footer>Written by atsim {}. This page is self-contained: it loads nothing.</footer>\n\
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
th, td { border: 1px solid #d6d9dd; padding: 4px 10px; text-align: left; }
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
        Value::Bool(b) => (b.to_string(), false),
        Value::Number(n) => {
            if n.is_f64() {
                (num(n.as_f64().unwrap_or(f64::NAN)), true)
            } else {
                (n.to_string(), true)
            }
        }
        Value::String(s) => (esc(s), false),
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

fn summary_section(h: &mut String, summary: &Value) {
    h.push_str("<section id=\"summary\">\n<h2>Summary</h2>\n");
    match summary.as_object() {
        Some(map) if !map.is_empty() => {
            h.push_str("<table class=\"summary\">\n<tr><th>quantity</th><th>value</th></tr>\n");
            for (k, v) in map {
                if k == "energy" && v.is_object() {
                    continue;
                }
                let (text, numeric) = json_value(v);
                let _ = writeln!(
                    h,
                    "<tr><td><code>{}</code></td><td{}>{}</td></tr>",
                    esc(k),
                    if numeric { " class=\"num\"" } else { "" },
                    text
                );
            }
            h.push_str("</table>\n");
        }
        _ => h.push_str("<p class=\"note\">No summary available.</p>\n"),
    }
    h.push_str("</section>\n");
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
    h.push_str("</table>\n</section>\n");
}

/// A time on a k * period grid without its last-bit noise.
fn tidy(t: f64) -> f64 {
    let r = (t * 1e9).round() / 1e9;
    if (r - t).abs() <= 1e-12 * t.abs().max(1.0) {
        r
    } else {
        t
    }
}

/// Energy terms in audit order: key, label, role (0 source, 1 sink/store, 2 residual).
const ENERGY_TERMS: &[(&str, &str, u8)] = &[
    ("engine_work_j", "engine work", 0),
    ("kinetic_j", "kinetic energy change", 1),
    ("spring_j", "driveline spring energy change", 1),
    ("converter_loss_j", "torque-converter loss", 1),
    ("driveline_damping_j", "driveline damping", 1),
    ("road_load_j", "road load (aero, rolling, grade)", 1),
    ("brake_j", "brakes", 1),
    ("clutch_j", "lock-up clutch", 1),
    ("shift_clutch_j", "shift clutches", 1),
    ("tyre_slip_j", "tyre slip", 1),
    ("shift_j", "ratio-change step", 1),
    ("limiter_j", "engine-speed limiter", 1),
    ("residual_j", "residual (not accounted for)", 2),
];

fn energy_section(h: &mut String, energy: Option<&Value>) {
    h.push_str("<section id=\"energy\">\n<h2>Energy audit</h2>\n");
    let Some(map) = energy.and_then(Value::as_object) else {
        h.push_str("<p class=\"note\">No energy audit available.</p>\n</section>\n");
        return;
    };
    let get = |k: &str| map.get(k).and_then(Value::as_f64);
    let engine = get("engine_work_j").filter(|v| v.is_finite() && *v != 0.0);
    let mut rows: Vec<(String, String, Option<f64>, u8)> = ENERGY_TERMS
        .iter()
        .filter(|(k, _, _)| map.contains_key(*k))
        .map(|(k, label, role)| (k.to_string(), label.to_string(), get(k), *role))
        .collect();
    // Any further numeric key, after the known ones.
    for (k, v) in map {
        let fuel_level = k == "fuel_energy_j" || k == "engine_loss_j";
        if k != "residual_rel" && !fuel_level && !ENERGY_TERMS.iter().any(|(t, _, _)| t == k) {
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
    h.push_str(
        "<p>Engine work = change of stored energy + every loss + residual. \
         Shares are of the engine work.</p>\n<table class=\"energy\">\n\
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
            let figs = write_figures(&d, &rec, &config, format).unwrap();
            let path = d.join("report.html");
            write_report(&path, &summary, &rec, &config, &d, &figs).unwrap();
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
            // Energy keys.
            for (k, _, _) in ENERGY_TERMS {
                assert!(html.contains(&format!("<code>{k}</code>")), "{k}");
            }
            assert!(html.contains("<code>residual_rel</code>"));
            assert!(html.contains("<svg class=\"bars\""));
            // Parameters, escaped.
            assert!(html.contains("final_drive_ratio = 3.07"));
            assert!(html.contains("&lt;script&gt;alert(1)&lt;/script&gt; &amp; "));
            assert!(!html.contains("<script"));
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
        write_report(&path, &Value::Null, &rec, &config, &d, &[]).unwrap();
        let html = fs::read_to_string(&path).unwrap();
        assert!(html.contains("made no gear change"));
        assert!(html.contains("No energy audit available"));
        assert!(html.contains("No figures were written"));
        // A NaN (null in JSON) energy term and an unknown figure type.
        let summary = serde_json::json!({"energy": {"engine_work_j": null, "kinetic_j": 1.0}});
        let html = render_report(&summary, &rec, &config, &d, &[]).unwrap();
        assert!(html.contains("<code>kinetic_j</code>"));
        fs::write(d.join("x.gif"), b"GIF89a").unwrap();
        assert!(render_report(&summary, &rec, &config, &d, &["x.gif".into()]).is_err());
        assert!(render_report(&summary, &rec, &config, &d, &["missing.png".into()]).is_err());
        fs::remove_dir_all(&d).ok();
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
        let figs = write_figures(&d, &rec, &config, format).unwrap();
        write_report(&d.join("report.html"), &summary, &rec, &config, &d, &figs).unwrap();
    }
}
