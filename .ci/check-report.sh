#!/usr/bin/env bash
# Loads an atsim report.html in headless Chromium and fails on a broken or empty page.
#
# usage: .ci/check-report.sh REPORT.html [SCREENSHOT.png]
#
# This check loads a copy of the report with a small probe appended that, on the page's load
# event (after the report's own scripts ran), records on <html> how many images there are, which
# of them failed to decode (not complete or naturalWidth 0), how many tables and how much text
# the page shows, and how many interactive uPlot panels were drawn (their canvas elements);
# Chromium's --dump-dom prints the resulting DOM and the probe's attributes are checked here.
# A report with interactive plots (<div id="uplots" data-panels="N">) fails unless all N panels
# rendered a canvas, the report's set-up script recorded no error, a drag across the first panel
# zooms every panel to the same time span and a double-click zooms them out again. With a second argument it
# also saves a full-width screenshot (for a person to look at).
#
# Exit status: 0 page fine, 1 page broken or empty, 2 usage, 127 no Chromium found.
set -euo pipefail

if [[ $# -lt 1 || $# -gt 2 ]]; then
  echo "usage: $0 REPORT.html [SCREENSHOT.png]" >&2
  exit 2
fi
report=$1
shot=${2:-}
if [[ ! -s $report ]]; then
  echo "check-report: $report is missing or empty" >&2
  exit 1
fi

browser=
for b in chromium chromium-browser google-chrome; do
  if command -v "$b" >/dev/null 2>&1; then
    browser=$(command -v "$b")
    break
  fi
done
if [[ -z $browser ]]; then
  echo "check-report: no chromium found (Debian package 'chromium')" >&2
  exit 127
fi

work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
page=$work/report.html
# Content after </html> is parsed into <body>, so appending the probe is enough.
cat "$report" >"$page"
cat >>"$page" <<'EOF'
<script>
window.addEventListener('load', function () {
  var r = document.documentElement;
  var imgs = Array.prototype.slice.call(document.images);
  var bad = imgs.filter(function (i) { return !(i.complete && i.naturalWidth > 0); })
                .map(function (i) { return i.alt || i.src.slice(0, 40); });
  r.setAttribute('data-probe-images', String(imgs.length));
  r.setAttribute('data-probe-broken', bad.join(' '));
  r.setAttribute('data-probe-tables', String(document.querySelectorAll('table').length));
  r.setAttribute('data-probe-text', String((document.body.innerText || '').trim().length));
  var box = document.getElementById('uplots');
  r.setAttribute('data-probe-panels', box ? box.getAttribute('data-panels') : 'none');
  r.setAttribute('data-probe-uplots', String(document.querySelectorAll('#uplots .uplot').length));
  r.setAttribute('data-probe-canvases', String(document.querySelectorAll('#uplots .uplot canvas').length));
  // Linked zoom, as a person does it: drag across the first panel (from 100 px to 300 px),
  // then every panel must show the same zoomed span; a double-click must zoom all out again.
  var P = window.atsimPlots || [];
  if (P.length > 1) {
    var over = document.querySelector('#uplots .u-over'), rect = over.getBoundingClientRect();
    var ev = function (type, x, target) {
      (target || over).dispatchEvent(new MouseEvent(type, { clientX: rect.left + x, clientY: rect.top + 20,
        movementX: 5, movementY: 0, bubbles: true, view: window, button: 0, buttons: 1 }));
    };
    var span = function (u) { return [u.scales.x.min, u.scales.x.max]; };
    var same = function (a, b) { return Math.abs(a[0] - b[0]) < 1e-6 && Math.abs(a[1] - b[1]) < 1e-6; };
    var full = span(P[0]), zoomed = null, linked = false;
    // uPlot handles the mouse asynchronously: one step every 50 ms.
    var steps = [
      function () { ev('mouseenter', 100); ev('mousemove', 100); },
      function () { ev('mousedown', 100); },
      function () { ev('mousemove', 200); },
      function () { ev('mousemove', 300); },
      function () { ev('mouseup', 300, document); },
      function () {
        zoomed = span(P[0]);
        linked = P.every(function (u) { return same(span(u), zoomed); });
        ev('dblclick', 150);
      },
      function () {
        var narrower = zoomed[1] - zoomed[0] < 0.9 * (full[1] - full[0]);
        var reset = P.every(function (u) { return same(span(u), full); });
        r.setAttribute('data-probe-zoom', narrower && reset ? 'yes' : 'no');
        r.setAttribute('data-probe-linked', linked ? 'yes' : 'no');
      }
    ];
    var k = 0;
    (function next() { steps[k++](); if (k < steps.length) { setTimeout(next, 50); } })();
  }
  r.setAttribute('data-probe-done', 'yes');
});
</script>
EOF

flags=(--headless --no-sandbox --disable-gpu --disable-quic --no-first-run
  --disable-background-networking --disable-component-update --disable-sync
  --disable-extensions --disable-default-apps --mute-audio --hide-scrollbars
  --user-data-dir="$work/profile" --virtual-time-budget=15000)

if ! timeout 180 "$browser" "${flags[@]}" --dump-dom "file://$page" >"$work/dom.html" 2>"$work/stderr.log"; then
  echo "check-report: chromium failed to load the page:" >&2
  tail -n 20 "$work/stderr.log" >&2
  exit 1
fi

attr() { { grep -o "data-probe-$1=\"[^\"]*\"" "$work/dom.html" || true; } | head -n 1 | sed 's/^[^"]*"//; s/"$//'; }
fail=0
problem() { echo "check-report: $*" >&2; fail=1; }

[[ $(attr done) == yes ]] || problem "the page did not finish loading (no load event)"
images=$(attr images)
broken=$(attr broken)
tables=$(attr tables)
text=$(attr text)
expected_images=$({ grep -o '<img ' "$report" || true; } | wc -l)
[[ -z $broken ]] || problem "images that did not decode: $broken"
[[ ${images:-0} -eq $expected_images ]] || problem "$images images rendered, the file has $expected_images"
[[ ${tables:-0} -ge 1 ]] || problem "no table rendered"
[[ ${text:-0} -ge 200 ]] || problem "the page shows almost no text (${text:-0} characters)"
grep -q 'id="summary"' "$work/dom.html" || problem "no summary section"
grep -q '<table class="summary"' "$work/dom.html" || problem "no summary table"
panels=$(attr panels)
uplots=$(attr uplots)
canvases=$(attr canvases)
if [[ -n $panels && $panels != none ]]; then
  js_error=$({ grep -o 'data-interactive-error="[^"]*"' "$work/dom.html" || true; } | head -n 1)
  [[ -z $js_error ]] || problem "interactive plots failed: $js_error"
  [[ ${uplots:-0} -eq $panels ]] || problem "${uplots:-0} of $panels interactive plots rendered"
  [[ ${canvases:-0} -ge $panels ]] || problem "${canvases:-0} canvases for $panels interactive plots"
  grep -q "data-interactive=\"$panels\"" "$work/dom.html" || problem "the interactive set-up did not finish"
  if [[ $panels -gt 1 ]]; then
    [[ $(attr zoom) == yes ]] || problem "dragging across an interactive plot does not zoom it, or a double-click does not zoom out"
    [[ $(attr linked) == yes ]] || problem "zooming one interactive plot does not zoom the others"
  fi
fi

if [[ -n $shot ]]; then
  if ! timeout 180 "$browser" "${flags[@]}" --window-size=1280,4000 --screenshot="$shot" \
      "file://$page" >/dev/null 2>>"$work/stderr.log" || [[ ! -s $shot ]]; then
    problem "screenshot failed"
  fi
fi

if [[ $fail -ne 0 ]]; then
  exit 1
fi
echo "check-report: $report OK ($images images, $tables tables, ${uplots:-0} interactive plots, $text characters of text)"
