# SPDX-License-Identifier: Apache-2.0
"""SVG charts a person can read, as jouled's and joule-profile's are (joule::plot): panels stacked
over a shared x axis, each with ticks, a grid, signed values, labels with units and a legend.

    from joule import plot
    svg = plot.chart("lift, move 3", "time (s)",
                     [("velocity (rad/s)", [("measured", ts, vs), ("planned", ts, ps)])])

A series is (label, xs, ys) or a dict with label, x, y and optional colour, width, dash. Points that
are not finite break the line. Series are drawn in order, the last on top."""
import math
from xml.sax.saxutils import escape

PALETTE = ["#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#111111", "#8c564b", "#e377c2"]
_W, _LEFT, _RIGHT, _TOP, _PANEL, _GAP, _BOTTOM = 960, 90, 250, 56, 250, 64, 56


def tick_step(span, target=6):
    """1, 2 or 5 times a power of ten, giving about `target` intervals over `span`."""
    if not (span > 0) or not math.isfinite(span):
        return 1.0
    raw = span / max(1, target)
    mag = 10.0 ** math.floor(math.log10(raw))
    for m in (1.0, 2.0, 5.0):
        if raw <= m * mag * (1 + 1e-9):
            return m * mag
    return 10.0 * mag


def _ticks(lo, hi):
    """The ticks from lo to hi (both on the step): (value, value as shown, -0 and rounding as 0)."""
    step = tick_step(hi - lo)
    for k in range(1001):
        v = lo + step * k
        if v > hi + step * 1e-6:
            return
        yield v, 0.0 if abs(v) < step * 1e-6 else v


def _nice(lo, hi, include_zero=True):
    if not lo <= hi:
        lo, hi = 0.0, 1.0
    if include_zero:
        lo, hi = min(lo, 0.0), max(hi, 0.0)
    if hi - lo <= 1e-12 * max(1.0, abs(hi)):
        pad = 1.0 if hi == 0 else abs(hi) * 0.1
        lo, hi = lo - pad, hi + pad
    step = tick_step(hi - lo)
    return math.floor(lo / step + 1e-9) * step, math.ceil(hi / step - 1e-9) * step


def _series(s):
    if isinstance(s, dict):
        out = dict(s)
    else:
        label, x, y = s
        out = {"label": label, "x": x, "y": y}
    out["x"], out["y"] = list(out["x"]), list(out["y"])
    if len(out["x"]) != len(out["y"]):
        raise ValueError(f"series '{out['label']}' has {len(out['x'])} x values and {len(out['y'])} y values")
    return out


def _finite(v):
    return isinstance(v, (int, float)) and math.isfinite(v)


def chart(title, x_label, panels, caption=""):
    """The SVG document: `panels` is [(y_label, [series, ...]), ...]."""
    panels = [(label, [_series(s) for s in series]) for label, series in panels]
    xs = [v for _, series in panels for s in series for v in s["x"] if _finite(v)]
    x0, x1 = (min(xs), max(xs)) if xs and max(xs) > min(xs) else _nice(min(xs, default=0), max(xs, default=1))
    height = _TOP + len(panels) * (_PANEL + _GAP) - _GAP + _BOTTOM + 20
    right = _W - _RIGHT
    out = [f"<svg xmlns='http://www.w3.org/2000/svg' width='{_W}' height='{height}' font-family='sans-serif' "
           "font-size='12'>", "<style>.tick{font-size:11px;fill:#333}</style>",
           "<rect width='100%' height='100%' fill='white'/>",
           f"<text x='{_LEFT}' y='30' font-size='15'>{escape(title)}</text>"]
    for pi, (y_label, series) in enumerate(panels):
        top = _TOP + pi * (_PANEL + _GAP)
        bottom = top + _PANEL
        ys = [v for s in series for v in s["y"] if _finite(v)]
        y0, y1 = _nice(min(ys, default=0.0), max(ys, default=1.0))
        sx = lambda v: _LEFT + (right - _LEFT) * (v - x0) / (x1 - x0)
        sy = lambda v: top + _PANEL * (y1 - v) / (y1 - y0)
        for v, shown in _ticks(y0, y1):
            out.append(f"<line x1='{_LEFT}' x2='{right}' y1='{sy(v):.1f}' y2='{sy(v):.1f}' "
                       f"stroke='{'#888' if shown == 0 else '#e2e2e2'}'/><line x1='{_LEFT - 5}' x2='{_LEFT}' "
                       f"y1='{sy(v):.1f}' y2='{sy(v):.1f}' stroke='#444'/><text class='tick' x='{_LEFT - 8}' "
                       f"y='{sy(v) + 4:.1f}' text-anchor='end'>{shown:.4g}</text>")
        for v, shown in _ticks(x0, x1):
            out.append(f"<line x1='{sx(v):.1f}' x2='{sx(v):.1f}' y1='{top}' y2='{bottom}' stroke='#e2e2e2'/>"
                       f"<line x1='{sx(v):.1f}' x2='{sx(v):.1f}' y1='{bottom}' y2='{bottom + 5}' stroke='#444'/>"
                       f"<text class='tick' x='{sx(v):.1f}' y='{bottom + 18}' text-anchor='middle'>{shown:.4g}</text>")
        out.append(f"<rect x='{_LEFT}' y='{top}' width='{right - _LEFT}' height='{_PANEL}' fill='none' stroke='#444'/>")
        out.append(f"<text x='{(_LEFT + right) / 2}' y='{bottom + 38}' text-anchor='middle'>{escape(x_label)}</text>")
        out.append(f"<text transform='translate(24,{top + _PANEL / 2}) rotate(-90)' text-anchor='middle'>"
                   f"{escape(y_label)}</text>")
        for si, s in enumerate(series):
            colour = s.get("colour") or PALETTE[si % len(PALETTE)]
            width = s.get("width", 1.5)
            dash = f" stroke-dasharray='{s['dash']}'" if s.get("dash") else ""
            points = []
            for x, y in list(zip(s["x"], s["y"])) + [(math.nan, math.nan)]:
                if _finite(x) and _finite(y):
                    points.append(f"{sx(x):.1f},{sy(y):.1f}")
                elif points:
                    out.append(f"<polyline fill='none' stroke='{colour}' stroke-width='{width}' "
                               f"stroke-linejoin='round'{dash} points='{' '.join(points)}'/>")
                    points = []
            ly, lx = top + 14 + 20 * si, right + 14
            out.append(f"<line x1='{lx}' x2='{lx + 30}' y1='{ly - 4}' y2='{ly - 4}' stroke='{colour}' "
                       f"stroke-width='{max(2.0, width)}'{dash}/><text x='{lx + 36}' y='{ly}'>{escape(s['label'])}</text>")
    if caption:
        out.append(f"<text x='{_LEFT}' y='{height - 12}' font-size='11'>{escape(caption)}</text>")
    out.append("</svg>")
    return "\n".join(out) + "\n"


def distinguishable(series):
    """The series with widths and dashes that keep each visible where some coincide: the first
    widest and solid, each next narrower with its own dash."""
    dashes = ["", "9 4", "3 3", "12 3 3 3", "6 6", "1 3"]
    out = []
    n = len(series)
    for i, s in enumerate(series):
        s = _series(s)
        s["width"] = 1.6 + 1.4 * (n - 1 - i)
        s["dash"] = dashes[i % len(dashes)]
        out.append(s)
    return out
