#!/usr/bin/env python3
# SPDX-License-Identifier: Apache-2.0
"""The paper's Table 2 measured on the emulated drive, through jouled's control socket.

The same move (12 rad in 0.3 s, back and forth) with every profile at its energy-optimal
timing and at the paper's "larger energy" timings. For each: M in theory, the percent above the
parabola (measured and in theory), and what jouled measured from the drive's feedback (copper
loss with its bound, electrical energy with and without regeneration) beside the error of each
against the emulator's true integrals (0x2000:1, 3, 4, read over SDO before and after the move).
An SVG of velocity and current against time for each profile goes to the path given."""
import json, socket, sys, os

SOCK, TRACE, SVG = sys.argv[1], sys.argv[2], sys.argv[3]
THETA, T = 12.0, 0.3

s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
s.connect(SOCK)
f = s.makefile("rwb")
ident = 0

def call(req):
    global ident
    ident += 1
    req["id"] = ident
    f.write((json.dumps(req) + "\n").encode())
    f.flush()
    while True:
        a = json.loads(f.readline())
        if a.get("id") == ident and not a.get("accepted"):
            return a

def truth():
    """The emulator's copper, electrical and electrical-without-regeneration integrals."""
    return [float(call({"cmd": "sdo-read", "node": 2, "index": "0x2000", "sub": sub, "type": "f64"})["value"])
            for sub in (1, 3, 4)]

def trace_rows():
    try:
        with open(TRACE) as t:
            return t.read().splitlines()[1:]
    except FileNotFoundError:
        return []

rows = [("parabolic", "optimal", None, None), ("trapezoid", "optimal", None, None),
        ("quadratic-spline", "optimal", None, None), ("s-curve", "optimal", None, None),
        ("as-curve", "optimal", None, None),
        ("optimal", "jerk 2e5", None, {"jerk": 2e5}), ("s-curve", "jerk 2e5", None, {"jerk": 2e5}),
        ("trapezoid", "larger A", {"x1": 1 / 7}, None), ("quadratic-spline", "larger A", {"x1": 1 / 7}, None),
        ("s-curve", "larger A", {"x1": 1 / 7, "x2": 2 / 7}, None), ("as-curve", "larger A", {"x1": 0.1, "x2": 0.2, "r2": 1.5}, None),
        ("trapezoid", "larger B", {"x1": 1 / 9}, None), ("quadratic-spline", "larger B", {"x1": 1 / 9}, None),
        ("s-curve", "larger B", {"x1": 1 / 9, "x2": 2 / 9}, None), ("as-curve", "larger B", {"x1": 0.01, "x2": 0.02, "r2": 15}, None)]

results, curves = [], {}
target = 0.0
for kind, label, timing, limits in rows:
    target = THETA if target == 0.0 else 0.0
    req = {"cmd": "move", "targets": {"demo": target}, "duration": T, "profile": kind, "wait": True}
    if timing:
        req["timing"] = timing
    if limits:
        req["limits"] = limits
    before_rows = len(trace_rows())
    before = truth()
    a = call(req)
    true_j = [after - b for after, b in zip(truth(), before)]
    if not a.get("ok"):
        print(f"  {kind:17s} {label:9s} refused or failed: {a.get('error', a)}")
        continue
    r = a["records"][0]
    results.append((kind, label, r, true_j))
    if label == "optimal" or (kind == "optimal" and label.startswith("jerk")):
        samples = [line.split(",") for line in trace_rows()[before_rows:]]
        curves[f"{kind} ({label})"] = samples

def err(measured, true):
    return f"{(measured / true - 1) * 100:+6.2f}%" if true != 0 else "   n/a"

parabola = next(r for k, l, r, _ in results if k == "parabolic")["measured_copper_j"]
print(f"{'profile':17s} {'timing':9s} {'M theory':>8s} {'+% theory':>9s} {'+% meas':>8s} {'copper J':>17s} {'err':>7s} "
      f"{'electrical J':>12s} {'err':>7s} {'no regen J':>10s} {'err':>7s}  result")
worst = [0.0, 0.0, 0.0]
for kind, label, r, true_j in results:
    m = r["m"]
    meas = [r["measured_copper_j"], r["measured_electrical_j"], r["measured_electrical_noregen_j"]]
    if r["result"] == "completed":
        worst = [max(w, abs(x / t - 1)) if t else w for w, x, t in zip(worst, meas, true_j)]
    copper = f"{meas[0]:.5f}±{r.get('measured_copper_j_uncertainty', 0):.1g}"
    print(f"{kind:17s} {label:9s} {m:8.4f} {(m / 12 - 1) * 100:+8.1f}% {(meas[0] / parabola - 1) * 100:+7.1f}% {copper:>17s} "
          f"{err(meas[0], true_j[0])} {meas[1]:12.5f} {err(meas[1], true_j[1])} {meas[2]:10.5f} {err(meas[2], true_j[2])}  {r['result']}")
print(f"worst error against the truth: copper {worst[0] * 100:.2f} %, electrical {worst[1] * 100:.2f} %, "
      f"without regeneration {worst[2] * 100:.2f} %")

# The SVG: velocity and current against time, one line per profile at its optimal timing.
W, H, PAD = 900, 300, 50
colors = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2"]
def panel(y0, col, label, unit):
    series = []
    for name, samples in curves.items():
        pts = [(i * 0.002, abs(float(x[col]))) for i, x in enumerate(samples) if len(x) > col and x[col] not in ("nan", "")]
        series.append((name, pts))
    tmax = max((p[-1][0] for _, p in series if p), default=1) or 1
    vmax = max((y for _, p in series for _, y in p), default=1) or 1
    out = [f'<text x="{PAD}" y="{y0 - 8}" font-size="14">{label} ({unit}), |value| against time (s)</text>',
           f'<rect x="{PAD}" y="{y0}" width="{W - 2 * PAD}" height="{H - 2 * PAD}" fill="none" stroke="#999"/>']
    for k, (name, pts) in enumerate(series):
        d = " ".join(f"{PAD + t / tmax * (W - 2 * PAD):.1f},{y0 + (H - 2 * PAD) * (1 - y / vmax):.1f}" for t, y in pts)
        out.append(f'<polyline fill="none" stroke="{colors[k % len(colors)]}" stroke-width="1.5" points="{d}"/>')
        out.append(f'<text x="{W - PAD + 5}" y="{y0 + 15 + 15 * k}" font-size="11" fill="{colors[k % len(colors)]}">{name}</text>')
    out.append(f'<text x="{PAD - 5}" y="{y0 + 10}" font-size="10" text-anchor="end">{vmax:.3g}</text>')
    out.append(f'<text x="{W - PAD}" y="{y0 + H - 2 * PAD + 14}" font-size="10" text-anchor="end">{tmax:.3g}</text>')
    return out
body = panel(PAD, 5, "velocity measured", "rad/s") + panel(H + PAD, 6, "current measured", "A")
with open(SVG, "w") as out:
    out.write(f'<svg xmlns="http://www.w3.org/2000/svg" width="{W + 200}" height="{2 * H + PAD}">\n' + "\n".join(body) + "\n</svg>\n")
print(f"\nvelocity and current of every profile, as the drive reported them: {SVG}")
