//! The report's interactive time plots: [uPlot] (MIT, `assets/uPlot-LICENSE.txt`, provenance in
//! `assets/uPlot-SOURCE.md`) inlined into `report.html` with the run's samples as inline JSON,
//! so the page stays one self-contained file that works offline.
//!
//! One panel per signal (the overview's signals; the cycle's target speed and EPA band with the
//! vehicle speed), stacked, one shared time axis: drag across a panel to zoom every panel to
//! that time span, double-click to zoom out; the cursor and its value read-out are linked
//! across the panels.
//!
//! Long runs are decimated per panel by buckets ([`bucket_indices`]): the samples are cut into
//! consecutive buckets and of each bucket the first, the last and, for every series of the
//! panel, the sample with the lowest and the one with the highest value are kept, so that at
//! most [`MAX_POINTS`] points per series remain and every extreme survives.
//!
//! [uPlot]: https://github.com/leeoniya/uPlot

use std::fmt::Write as _;

use atsim::simulation::{MemoryRecorder, Sample};
use serde::Serialize;

use crate::reference::Reference;

/// Most points per series of an interactive panel.
pub const MAX_POINTS: usize = 5000;

const UPLOT_JS: &str = include_str!("../assets/uPlot.iife.min.js");
const UPLOT_CSS: &str = include_str!("../assets/uPlot.min.css");
const UPLOT_LICENSE: &str = include_str!("../assets/uPlot-LICENSE.txt");
/// The banner line of the minified file, replaced when inlined (the page holds no address).
const UPLOT_BANNER: &str = "/*! https://github.com/leeoniya/uPlot (v1.6.32) */";

/// Indices of the samples to keep of `series` (all of one length `n`): everything when
/// `n <= max_points`, else per bucket of consecutive samples its first and last index and the
/// indices of each series' lowest and highest finite value, in increasing order. Each series
/// then has at most `max_points` points (at least one bucket).
pub fn bucket_indices(n: usize, series: &[&[f64]], max_points: usize) -> Vec<usize> {
    if n <= max_points {
        return (0..n).collect();
    }
    let per_bucket = 2 + 2 * series.len();
    let buckets = (max_points / per_bucket).max(1);
    let size = n.div_ceil(buckets);
    let mut out = Vec::with_capacity(buckets * per_bucket);
    let mut keep = Vec::with_capacity(per_bucket);
    for start in (0..n).step_by(size) {
        let end = (start + size).min(n);
        keep.clear();
        keep.push(start);
        keep.push(end - 1);
        for s in series {
            let (mut lo, mut hi) = (None::<usize>, None::<usize>);
            for (i, &v) in s.iter().enumerate().take(end).skip(start) {
                if !v.is_finite() {
                    continue;
                }
                if lo.is_none_or(|l| v < s[l]) {
                    lo = Some(i);
                }
                if hi.is_none_or(|h| v > s[h]) {
                    hi = Some(i);
                }
            }
            keep.extend(lo);
            keep.extend(hi);
        }
        keep.sort_unstable();
        keep.dedup();
        out.extend_from_slice(&keep);
    }
    out
}

#[derive(Serialize)]
struct Series {
    label: String,
    color: &'static str,
    width: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    dash: Option<[f64; 2]>,
    y: Vec<Option<f64>>,
}

#[derive(Serialize)]
struct Panel {
    title: &'static str,
    y: &'static str,
    stepped: bool,
    /// Indices (1-based, uPlot's) of the upper and lower series of a filled band.
    #[serde(skip_serializing_if = "Option::is_none")]
    band: Option<[usize; 2]>,
    t: Vec<f64>,
    series: Vec<Series>,
}

/// A series to draw: label, colour, width, dashed, values per sample.
type Line = (&'static str, &'static str, f64, bool, Vec<f64>);

/// A number for the page: four decimals at most (samples are plotted, not tabulated).
fn short(v: f64) -> Option<f64> {
    if !v.is_finite() {
        return None;
    }
    let r = (v * 1e4).round() / 1e4;
    Some(if r == 0.0 { 0.0 } else { r })
}

fn panel(
    title: &'static str,
    y: &'static str,
    time: &[f64],
    lines: Vec<Line>,
    stepped: bool,
    band: Option<[usize; 2]>,
) -> Panel {
    let values: Vec<&[f64]> = lines.iter().map(|l| l.4.as_slice()).collect();
    let keep = bucket_indices(time.len(), &values, MAX_POINTS);
    Panel {
        title,
        y,
        stepped,
        band,
        t: keep.iter().filter_map(|&i| short(time[i])).collect(),
        series: lines
            .iter()
            .map(|(label, color, width, dashed, v)| Series {
                label: label.to_string(),
                color,
                width: *width,
                dash: dashed.then_some([6.0, 4.0]),
                y: keep
                    .iter()
                    .filter(|&&i| time[i].is_finite())
                    .map(|&i| short(v[i]))
                    .collect(),
            })
            .collect(),
    }
}

/// The panels of a run.
fn panels(rec: &MemoryRecorder, reference: Option<&Reference>) -> Vec<Panel> {
    let time: Vec<f64> = rec.samples.iter().map(|s| s.time_s).collect();
    let col = |f: fn(&Sample) -> f64| -> Vec<f64> { rec.samples.iter().map(f).collect() };
    let one = |title, y, label, color, f: fn(&Sample) -> f64| {
        panel(
            title,
            y,
            &time,
            vec![(label, color, 1.5, false, col(f))],
            false,
            None,
        )
    };
    let mut speed_lines: Vec<Line> = vec![(
        "vehicle",
        "#2ca02c",
        2.0,
        false,
        col(|s| s.vehicle_speed_kmh),
    )];
    let mut band = None;
    if let Some(r) = reference {
        let b: Vec<(f64, f64)> = time.iter().map(|&t| r.band_mps(t)).collect();
        speed_lines.push((
            "cycle target",
            "#141414",
            1.0,
            false,
            time.iter().map(|&t| r.target_mps(t) * 3.6).collect(),
        ));
        speed_lines.push((
            "EPA band high",
            "#9ccf9c",
            1.0,
            false,
            b.iter().map(|x| x.1 * 3.6).collect(),
        ));
        speed_lines.push((
            "EPA band low",
            "#9ccf9c",
            1.0,
            false,
            b.iter().map(|x| x.0.max(0.0) * 3.6).collect(),
        ));
        band = Some([3, 4]);
    }
    vec![
        one("Throttle", "throttle [%]", "throttle", "#1f77b4", |s| {
            s.throttle_pct
        }),
        panel(
            "Engine and turbine speed",
            "speed [rpm]",
            &time,
            vec![
                ("engine", "#d62728", 1.5, false, col(|s| s.engine_speed_rpm)),
                (
                    "turbine",
                    "#1f77b4",
                    1.0,
                    false,
                    col(|s| s.turbine_speed_rpm),
                ),
            ],
            false,
            None,
        ),
        one("Engine torque", "torque [N m]", "engine", "#ff7f0e", |s| {
            s.engine_torque_nm
        }),
        panel(
            "Gear",
            "gear",
            &time,
            vec![("gear", "#9467bd", 2.0, false, col(|s| s.gear as f64))],
            true,
            None,
        ),
        panel(
            "Vehicle speed",
            "speed [km/h]",
            &time,
            speed_lines,
            false,
            band,
        ),
        one(
            "Traction torque",
            "torque [N m]",
            "at the wheels",
            "#8c564b",
            |s| s.traction_torque_nm,
        ),
        one(
            "Acceleration",
            "acceleration [m/s²]",
            "vehicle",
            "#008ba0",
            |s| s.acceleration_mps2,
        ),
        one("Brake", "brake torque [N m]", "brake", "#e377c2", |s| {
            s.brake_nm
        }),
        one("Fuel rate", "fuel rate [g/s]", "fuel", "#bcbd22", |s| {
            s.fuel_rate_gps
        }),
    ]
    .into_iter()
    // Flat zero panels are left out: a run that never braked, a car without a fuel model.
    .filter(|p| {
        !matches!(p.title, "Brake" | "Fuel rate")
            || p.series[0].y.iter().any(|y| y.is_some_and(|v| v != 0.0))
    })
    .collect()
}

/// Writes the interactive section (`<section id="interactive">`) of a run into `h`.
pub fn section(h: &mut String, rec: &MemoryRecorder, reference: Option<&Reference>) {
    h.push_str("<section id=\"interactive\">\n<h2>Time plots (interactive)</h2>\n");
    if rec.samples.is_empty() {
        h.push_str("<p class=\"note\">No samples were kept for these plots: with <code>--plots none</code> they stream to <code>signals.csv</code> only.</p>\n</section>\n");
        return;
    }
    let panels = panels(rec, reference);
    let _ = writeln!(
        h,
        "<p>Drag across a plot to zoom every plot to that time span; double-click to zoom out. \
         The cursor and the values under each plot follow it in every plot. At most {MAX_POINTS} \
         points per line: per bucket of samples the first, the last, the lowest and the highest \
         are kept, so no extreme is lost.</p>\n\
         <noscript><p class=\"note\">The interactive plots need JavaScript; the figures below \
         show the same signals.</p></noscript>\n\
         <div id=\"uplots\" data-panels=\"{}\"></div>",
        panels.len()
    );
    let json = serde_json::to_string(&serde_json::json!({ "panels": panels }))
        .unwrap_or_else(|_| "{\"panels\":[]}".into())
        .replace('<', "\\u003c");
    let _ = writeln!(
        h,
        "<style>\n{UPLOT_CSS}\n{PANEL_CSS}</style>\n\
         <script type=\"application/json\" id=\"uplot-data\">{json}</script>\n\
         <script>\n/* uPlot v1.6.32, inlined.\n{}*/\n{}\n</script>\n<script>\n{INIT_JS}</script>",
        UPLOT_LICENSE.replace("*/", "* /"),
        UPLOT_JS.replacen(UPLOT_BANNER, "/*! uPlot v1.6.32 */", 1),
    );
    h.push_str("</section>\n");
}

const PANEL_CSS: &str = "\
#uplots .uplot { margin: 0 0 6px; }
#uplots .u-title { font-size: 14px; font-weight: 600; text-align: left; padding-left: 80px; }
#uplots .u-legend { font-size: 12.5px; }
";

/// Draws the panels from the inline JSON; records on `<html>` how many were drawn
/// (`data-interactive`) or why none could be (`data-interactive-error`). The uPlot instances are
/// `window.atsimPlots` (for the page's checks and the curious).
const INIT_JS: &str = r#"(function () {
  var root = document.documentElement;
  var box = document.getElementById('uplots');
  try {
    var data = JSON.parse(document.getElementById('uplot-data').textContent);
    var plots = [];
    var width = function () { return Math.max(360, Math.min(box.clientWidth || 1200, 1210)); };
    data.panels.forEach(function (p, k) {
      var el = document.createElement('div');
      box.appendChild(el);
      var series = [{ label: 'time [s]' }];
      p.series.forEach(function (s) {
        var o = { label: s.label, stroke: s.color, width: s.width, spanGaps: false };
        if (s.dash) { o.dash = s.dash; }
        if (p.stepped) { o.paths = uPlot.paths.stepped({ align: 1 }); }
        series.push(o);
      });
      var opts = {
        title: p.title,
        width: width(),
        height: 210,
        scales: { x: { time: false } },
        // One sync key: the cursor, the drag selection and so the zoom are shared.
        cursor: { sync: { key: 'atsim' }, drag: { x: true, y: false } },
        axes: [
          { label: k + 1 === data.panels.length ? 'time [s]' : '', size: k + 1 === data.panels.length ? 50 : 30 },
          { label: p.y, size: 70 }
        ],
        series: series
      };
      if (p.band) {
        opts.bands = [{ series: p.band, fill: 'rgba(44, 160, 44, 0.18)' }];
      }
      var columns = [p.t].concat(p.series.map(function (s) { return s.y; }));
      plots.push(new uPlot(opts, columns, el));
    });
    var timer = null;
    window.addEventListener('resize', function () {
      clearTimeout(timer);
      timer = setTimeout(function () {
        plots.forEach(function (u) { u.setSize({ width: width(), height: 210 }); });
      }, 100);
    });
    window.atsimPlots = plots;
    root.setAttribute('data-interactive', String(plots.length));
  } catch (e) {
    root.setAttribute('data-interactive-error', String(e));
    box.textContent = 'The interactive plots could not be drawn: ' + e;
  }
})();
"#;

#[cfg(test)]
mod tests {
    use super::*;

    /// Property: every bucket keeps each series' extremes; indices increase; at most
    /// `max_points` per series.
    #[test]
    fn buckets_keep_every_extreme() {
        let mut state = 12345_u64;
        let mut rnd = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        for case in 0..200 {
            let n = 1 + (rnd() * 40_000.0) as usize;
            let max = 10 + (rnd() * 6000.0) as usize;
            let k = 1 + (rnd() * 3.0) as usize;
            let series: Vec<Vec<f64>> = (0..k)
                .map(|_| {
                    (0..n)
                        .map(|_| {
                            if rnd() < 0.01 {
                                f64::NAN
                            } else {
                                rnd() * 100.0 - 50.0
                            }
                        })
                        .collect()
                })
                .collect();
            let refs: Vec<&[f64]> = series.iter().map(|s| s.as_slice()).collect();
            let keep = bucket_indices(n, &refs, max);
            assert!(keep.windows(2).all(|w| w[0] < w[1]), "case {case}");
            assert_eq!(keep[0], 0);
            assert_eq!(*keep.last().unwrap(), n - 1);
            if n <= max {
                assert_eq!(keep.len(), n);
                continue;
            }
            assert!(
                keep.len() <= max.max(2 + 2 * k),
                "case {case}: {} > {max}",
                keep.len()
            );
            let buckets = (max / (2 + 2 * k)).max(1);
            let size = n.div_ceil(buckets);
            for b in (0..n).step_by(size) {
                let e = (b + size).min(n);
                for s in &series {
                    let fin = |it: &mut dyn Iterator<Item = f64>| -> Vec<f64> {
                        it.filter(|v| v.is_finite()).collect()
                    };
                    let all = fin(&mut s[b..e].iter().copied());
                    let kept = fin(&mut keep.iter().filter(|&&i| i >= b && i < e).map(|&i| s[i]));
                    let mn = |v: &[f64]| v.iter().copied().fold(f64::INFINITY, f64::min);
                    let mx = |v: &[f64]| v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                    assert_eq!(mn(&all), mn(&kept), "case {case} bucket {b}");
                    assert_eq!(mx(&all), mx(&kept), "case {case} bucket {b}");
                }
            }
        }
    }

    #[test]
    fn section_inlines_uplot_and_the_data() {
        let mut rec = MemoryRecorder::default();
        for k in 0..20_000 {
            rec.samples.push(Sample {
                time_s: k as f64 * 0.1,
                gear: 1 + k % 3,
                vehicle_speed_kmh: (k % 100) as f64,
                engine_speed_rpm: if k == 7777 { 9999.0 } else { 1000.0 },
                brake_nm: (k % 7) as f64,
                fuel_rate_gps: 0.5,
                ..Default::default()
            });
        }
        let c = atsim::scenario::cycle::Cycle::builtin("udds").unwrap();
        let r = Reference::new(&c);
        let mut h = String::new();
        section(&mut h, &rec, Some(&r));
        assert!(h.contains("var uPlot="), "uPlot inlined");
        assert!(
            h.contains("Permission is hereby granted"),
            "licence inlined"
        );
        assert!(
            !h.contains("http://") && !h.contains("https://"),
            "no address"
        );
        assert!(h.contains("data-panels=\"9\""));
        let start = h.find("id=\"uplot-data\">").unwrap() + 16;
        let end = start + h[start..].find("</script>").unwrap();
        let v: serde_json::Value = serde_json::from_str(&h[start..end]).unwrap();
        let panels = v["panels"].as_array().unwrap();
        assert_eq!(panels.len(), 9);
        for p in panels {
            let n = p["t"].as_array().unwrap().len();
            assert!(n <= MAX_POINTS && n > 100, "{n} points");
            for s in p["series"].as_array().unwrap() {
                assert_eq!(s["y"].as_array().unwrap().len(), n);
            }
        }
        // The one-sample spike survives the decimation; the band is the target's.
        let speed = &panels[1]["series"][0]["y"];
        assert!(speed.as_array().unwrap().iter().any(|y| y == 9999.0));
        assert_eq!(panels[4]["band"], serde_json::json!([3, 4]));
        assert_eq!(panels[4]["series"].as_array().unwrap().len(), 4);
        // Never braked, no fuel: those two panels are left out.
        for x in &mut rec.samples {
            x.brake_nm = 0.0;
            x.fuel_rate_gps = 0.0;
        }
        let mut h = String::new();
        section(&mut h, &rec, None);
        assert!(h.contains("data-panels=\"7\"") && !h.contains("\"Brake\""));
        // No run, no plots.
        let mut h = String::new();
        section(&mut h, &MemoryRecorder::default(), None);
        assert!(h.contains("No samples were kept") && !h.contains("<script"));
    }
}
