# SPDX-License-Identifier: Apache-2.0
"""Every plot joule writes, rendered by an independent renderer (rsvg-convert) and read back as
pixels: joule-profile's profiles.svg, the demo's measured.svg (scripts/demo-table.py against jouled
on the simulated bus, with config/demo.yaml) and identify's torque plot from the same jouled.

For each: the renderer accepts it; every panel has ticks with values on both axes (at least four),
signed values where the data are negative, a grid, axis labels with units, a legend entry per
series; and every series is visible in the rendered plot area (enough pixels of its colour), so
none hides under another.
usage: test_plots.py JOULE_PROFILE JOULED SOURCE_DIR"""
import os
import re
import shutil
import signal
import struct
import subprocess
import sys
import tempfile
import time
import unittest
import xml.etree.ElementTree as ET
import zlib

JOULE_PROFILE, JOULED, SOURCE = sys.argv[1:4]
sys.path.insert(0, os.path.join(SOURCE, "python"))
import joule  # noqa: E402

SVG = "{http://www.w3.org/2000/svg}"
LEFT, RIGHT_EDGE = 90, 960 - 250  # joule::plot's plot area, in x


def png_rgba(path):
    """Width, height, bytes per pixel and the rows of an 8-bit RGB or RGBA PNG (what rsvg-convert
    writes)."""
    with open(path, "rb") as f:
        data = f.read()
    assert data[:8] == b"\x89PNG\r\n\x1a\n", "not a PNG"
    pos, idat, width = 8, b"", None
    while pos < len(data):
        n, kind = struct.unpack(">I4s", data[pos:pos + 8])
        body = data[pos + 8:pos + 8 + n]
        if kind == b"IHDR":
            width, height, depth, colour = struct.unpack(">IIBB", body[:10])
            assert depth == 8 and colour in (2, 6), f"PNG depth {depth} colour type {colour}, not 8-bit RGB(A)"
            bpp = 3 if colour == 2 else 4
        elif kind == b"IDAT":
            idat += body
        pos += 12 + n
    raw, stride, rows = zlib.decompress(idat), width * bpp, []
    prev = bytearray(stride)
    for y in range(height):
        f, line = raw[y * (stride + 1)], bytearray(raw[y * (stride + 1) + 1:(y + 1) * (stride + 1)])
        for i in range(stride):
            a = line[i - bpp] if i >= bpp else 0
            b, c = prev[i], prev[i - bpp] if i >= bpp else 0
            if f == 1:
                line[i] = (line[i] + a) & 255
            elif f == 2:
                line[i] = (line[i] + b) & 255
            elif f == 3:
                line[i] = (line[i] + (a + b) // 2) & 255
            elif f == 4:
                p = a + b - c
                pa, pb, pc = abs(p - a), abs(p - b), abs(p - c)
                line[i] = (line[i] + (a if pa <= pb and pa <= pc else b if pb <= pc else c)) & 255
        rows.append(line)
        prev = line
    return width, height, bpp, rows


def colour_pixels(rows, bpp, colour, x0, x1, tolerance=24):
    r, g, b = (int(colour[i:i + 2], 16) for i in (1, 3, 5))
    count = 0
    for line in rows:
        for x in range(x0, min(x1, len(line) // bpp)):
            p = line[bpp * x:bpp * x + 3]
            if abs(p[0] - r) <= tolerance and abs(p[1] - g) <= tolerance and abs(p[2] - b) <= tolerance:
                count += 1
    return count


class Plot:
    def __init__(self, case, path):
        self.case, self.path = case, path
        png = path + ".png"
        done = subprocess.run(["rsvg-convert", "-b", "white", "-o", png, path], capture_output=True, text=True)
        case.assertEqual(done.returncode, 0, f"rsvg-convert refused {path}: {done.stderr}")
        self.width, self.height, self.bpp, self.rows = png_rgba(png)
        self.root = ET.parse(path).getroot()
        self.texts = [(float(t.get("x", 0)), float(t.get("y", 0)), "".join(t.itertext()), t.get("class"))
                      for t in self.root.iter(SVG + "text") if t.get("x") is not None]
        self.panels = [r for r in self.root.iter(SVG + "rect") if r.get("fill") == "none"]

    def check(self, labels_per_panel, signed_panels=()):
        c = self.case
        c.assertEqual(len(self.panels), len(labels_per_panel), f"{self.path}: panels")
        rotated = ["".join(t.itertext()) for t in self.root.iter(SVG + "text") if "rotate" in (t.get("transform") or "")]
        for k, rect in enumerate(self.panels):
            top, h = float(rect.get("y")), float(rect.get("height"))
            ticks = [(x, y, v) for x, y, v, cls in self.texts if cls == "tick" and top - 2 <= y <= top + h + 24]
            y_ticks = [float(v) for x, y, v in ticks if x < LEFT and y <= top + h + 6]
            x_ticks = [float(v) for x, y, v in ticks if y > top + h + 6]
            c.assertGreaterEqual(len(y_ticks), 4, f"{self.path} panel {k}: y ticks {y_ticks}")
            c.assertGreaterEqual(len(x_ticks), 4, f"{self.path} panel {k}: x ticks {x_ticks}")
            c.assertEqual(sorted(y_ticks), y_ticks[::-1] if y_ticks[0] > y_ticks[-1] else y_ticks)
            if k in signed_panels:
                c.assertLess(min(y_ticks), 0, f"{self.path} panel {k}: no negative values on the axis")
            c.assertRegex(rotated[k], r"\(.+\)", f"{self.path} panel {k}: the y label has no unit")
        grid = [l for l in self.root.iter(SVG + "line") if l.get("stroke") == "#e2e2e2"]
        c.assertGreater(len(grid), 8, f"{self.path}: no grid")
        x_labels = [v for x, y, v, cls in self.texts if cls is None and re.search(r"\((s|N·m|rad|A)\)|sample", v)]
        c.assertTrue(x_labels, f"{self.path}: the x axis has no label with its unit")
        legend = [v for x, y, v, cls in self.texts if x > RIGHT_EDGE]
        for k, labels in enumerate(labels_per_panel):
            for label in labels:
                c.assertIn(label, legend, f"{self.path} panel {k}: no legend entry '{label}'")
        # Every series visible: its colour in the plot area of the rendered image.
        lines = [p for p in self.root.iter(SVG + "polyline")]
        colours = {p.get("stroke") for p in lines}
        for colour in colours:
            n = colour_pixels(self.rows, self.bpp, colour, LEFT + 2, RIGHT_EDGE - 2)
            c.assertGreater(n, 150, f"{self.path}: the series in {colour} is not visible ({n} pixels)")
        return colours


class Plots(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.dir = tempfile.mkdtemp(prefix="joule-plots-")

    @classmethod
    def tearDownClass(cls):
        shutil.rmtree(cls.dir, ignore_errors=True)

    def test_profiles_svg_every_kind_visible_signed(self):
        path = os.path.join(self.dir, "profiles.svg")
        subprocess.run([JOULE_PROFILE, "plot", "--profile", "all", "--theta", "-6.28", "--duration", "0.8",
                        "--svg", path], check=True, capture_output=True)
        kinds = ["parabolic", "trapezoid", "quadratic-spline", "s-curve", "as-curve", "optimal"]
        legend = [v for x, y, v, cls in Plot(self, path).texts if x > RIGHT_EDGE]
        labels = [[next(v for v in legend if v.startswith(k + " ")) for k in kinds]] * 2
        # The parabola and the optimum without limits coincide: both must still show.
        colours = Plot(self, path).check(labels, signed_panels=(0, 1))
        self.assertEqual(len(colours), 6)

    def test_measured_and_identify_svgs_from_jouled_on_the_simulated_bus(self):
        d = self.dir
        with open(os.path.join(SOURCE, "config", "demo.yaml")) as f:
            config = f.read()
        config = (config.replace("interface: vcan0", "interface: sim").replace("  sync: user", "  sync: auto")
                  .replace("eds: ../drives", "eds: " + os.path.join(SOURCE, "drives"))
                  .replace("/tmp/joule-demo", d).replace('group: root', 'group: ""')
                  .replace("\nlog:\n", "\nlog:\n  trace_csv: true\n"))
        with open(os.path.join(d, "demo.yaml"), "w") as f:
            f.write(config)
        with open(os.path.join(d, "jouled.out"), "w") as out:
            proc = subprocess.Popen([JOULED, "--config", os.path.join(d, "demo.yaml")], stdout=out,
                                    stderr=subprocess.STDOUT)
        sock = os.path.join(d, "jouled.sock")
        try:
            end = time.monotonic() + 30
            while True:
                if proc.poll() is not None:
                    with open(os.path.join(d, "jouled.out")) as out:
                        self.fail(f"jouled exited with {proc.returncode}: {out.read()}")
                try:
                    with joule.Client(sock, timeout=2) as j:
                        if j.axes()["demo"]["enable"] == "enabled":
                            break
                except joule.JouleError:
                    pass
                self.assertLess(time.monotonic(), end, "jouled did not enable the axis")
                time.sleep(0.1)
            measured = os.path.join(d, "measured.svg")
            table = subprocess.run([sys.executable, os.path.join(SOURCE, "scripts", "demo-table.py"), sock,
                                    os.path.join(d, "log", "trace.csv"), measured], capture_output=True, text=True,
                                   timeout=300)
            self.assertEqual(table.returncode, 0, table.stdout + table.stderr)
            kinds = ["parabolic (optimal)", "trapezoid (optimal)", "quadratic-spline (optimal)", "s-curve (optimal)",
                     "as-curve (optimal)", "optimal (jerk 2e5)"]
            Plot(self, measured).check([kinds, kinds], signed_panels=(0, 1))

            with joule.Client(sock, timeout=30) as j:
                fit = j.request("identify", extra_wait_s=120, axis="demo", travel_rad=6)
            self.assertIn("svg", fit)
            Plot(self, fit["svg"]).check(
                [["fitted: J, b, τc, τL", "measured: K·i (smoothed)"], ["measured − fitted"]],
                signed_panels=(0, 1))
        finally:
            proc.send_signal(signal.SIGTERM)
            proc.wait(30)


if __name__ == "__main__":
    unittest.main(argv=sys.argv[:1], verbosity=2)
