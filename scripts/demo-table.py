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

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "python"))
from joule import plot  # noqa: E402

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

# The SVG: velocity and current against time (signed: the moves go back and forth), one line per
# profile at its optimal timing, time from the move's first traced cycle.
bus = call({"cmd": "status"}).get("buses", [{}])[0]
period_s = float(bus.get("period_ms", 2.0)) / 1000.0
def series(col):
    out = []
    for name, samples in curves.items():
        rows = [x for x in samples if len(x) > col]
        if not rows:
            continue
        c0 = int(rows[0][0])
        out.append((name, [(int(x[0]) - c0) * period_s for x in rows],
                    [float(x[col]) if x[col] not in ("", "nan") else float("nan") for x in rows]))
    return plot.distinguishable(out)
with open(SVG, "w") as out:
    out.write(plot.chart(f"{THETA:g} rad in {T:g} s, every profile at its energy-optimal timing, as the drive reported it",
                         "time from the move's start (s)",
                         [("velocity measured (rad/s)", series(5)), ("current measured (A)", series(6))],
                         f"joule-vdrive through jouled; SYNC {period_s * 1000:g} ms; trace {TRACE}"))
print(f"\nvelocity and current of every profile, as the drive reported them: {SVG}")
