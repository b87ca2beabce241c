// SPDX-License-Identifier: Apache-2.0
#include "joule/plot/svg_chart.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <limits>
#include <sstream>
#include <stdexcept>

namespace joule::plot {
namespace {

constexpr std::array kPalette{"#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#111111", "#8c564b", "#e377c2"};
constexpr double kWidth = 960, kLeft = 90, kRight = 250, kTop = 56, kPanelHeight = 250, kGap = 64, kBottom = 56;

std::string num(double v) {
  char b[32];
  std::snprintf(b, sizeof b, "%.4g", v);
  return b;
}

std::string px(double v) {
  char b[32];
  std::snprintf(b, sizeof b, "%.1f", v);
  return b;
}

std::string escape(const std::string& s) {
  std::string out;
  for (char c : s) {
    switch (c) {
      case '&': out += "&amp;"; break;
      case '<': out += "&lt;"; break;
      case '>': out += "&gt;"; break;
      case '"': out += "&quot;"; break;
      case '\'': out += "&apos;"; break;
      default: out += c;
    }
  }
  return out;
}

struct Range {
  double lo = std::numeric_limits<double>::infinity(), hi = -std::numeric_limits<double>::infinity();
  void add(double v) {
    if (!std::isfinite(v)) return;
    lo = std::min(lo, v);
    hi = std::max(hi, v);
  }
  // Finite, not empty, on tick boundaries.
  Range nice(bool include_zero) const {
    Range r = *this;
    if (!(r.lo <= r.hi)) r = {0.0, 1.0};
    if (include_zero) r = {std::min(r.lo, 0.0), std::max(r.hi, 0.0)};
    if (r.hi - r.lo <= 1e-12 * std::max(1.0, std::abs(r.hi))) {
      const double pad = r.hi == 0.0 ? 1.0 : std::abs(r.hi) * 0.1;
      r = {r.lo - pad, r.hi + pad};
    }
    const double step = tick_step(r.hi - r.lo);
    return {std::floor(r.lo / step + 1e-9) * step, std::ceil(r.hi / step - 1e-9) * step};
  }
};

struct Frame {
  double top;
  Range x, y;
  double sx(double v) const { return kLeft + (kWidth - kLeft - kRight) * (v - x.lo) / (x.hi - x.lo); }
  double sy(double v) const { return top + kPanelHeight * (y.hi - v) / (y.hi - y.lo); }
};

void ticks(std::ostringstream& o, const Frame& f, const std::string& x_label, const std::string& y_label) {
  const double right = kWidth - kRight, bottom = f.top + kPanelHeight;
  const double ys = tick_step(f.y.hi - f.y.lo), xs = tick_step(f.x.hi - f.x.lo);
  for (int k = 0; k <= 1000; ++k) {
    const double v = f.y.lo + ys * k;
    if (v > f.y.hi + ys * 1e-6) break;
    const double y = f.sy(v), shown = std::abs(v) < ys * 1e-6 ? 0.0 : v;
    o << "<line x1='" << kLeft << "' x2='" << right << "' y1='" << px(y) << "' y2='" << px(y) << "' stroke='"
      << (shown == 0.0 ? "#888" : "#e2e2e2") << "'/>"
      << "<line x1='" << kLeft - 5 << "' x2='" << kLeft << "' y1='" << px(y) << "' y2='" << px(y)
      << "' stroke='#444'/><text class='tick' x='" << kLeft - 8 << "' y='" << px(y + 4) << "' text-anchor='end'>"
      << num(shown) << "</text>\n";
  }
  for (int k = 0; k <= 1000; ++k) {
    const double v = f.x.lo + xs * k;
    if (v > f.x.hi + xs * 1e-6) break;
    const double x = f.sx(v), shown = std::abs(v) < xs * 1e-6 ? 0.0 : v;
    o << "<line x1='" << px(x) << "' x2='" << px(x) << "' y1='" << f.top << "' y2='" << bottom
      << "' stroke='#e2e2e2'/><line x1='" << px(x) << "' x2='" << px(x) << "' y1='" << bottom << "' y2='" << bottom + 5
      << "' stroke='#444'/><text class='tick' x='" << px(x) << "' y='" << bottom + 18 << "' text-anchor='middle'>"
      << num(shown) << "</text>\n";
  }
  o << "<rect x='" << kLeft << "' y='" << f.top << "' width='" << right - kLeft << "' height='" << kPanelHeight
    << "' fill='none' stroke='#444'/>\n";
  o << "<text x='" << (kLeft + right) / 2 << "' y='" << bottom + 38 << "' text-anchor='middle'>" << escape(x_label)
    << "</text>\n";
  o << "<text transform='translate(24," << f.top + kPanelHeight / 2 << ") rotate(-90)' text-anchor='middle'>"
    << escape(y_label) << "</text>\n";
}

}  // namespace

double tick_step(double span, int target) {
  if (!(span > 0.0) || !std::isfinite(span)) return 1.0;
  const double raw = span / std::max(1, target);
  const double mag = std::pow(10.0, std::floor(std::log10(raw)));
  for (double m : {1.0, 2.0, 5.0}) {
    if (raw <= m * mag * (1.0 + 1e-9)) return m * mag;
  }
  return 10.0 * mag;
}

void make_distinguishable(std::vector<Series>& series) {
  constexpr std::array<const char*, 6> kDashes{"", "9 4", "3 3", "12 3 3 3", "6 6", "1 3"};
  const std::size_t n = series.size();
  for (std::size_t i = 0; i < n; ++i) {
    series[i].width = 1.6 + 1.4 * static_cast<double>(n - 1 - i);
    series[i].dash = kDashes[i % kDashes.size()];
  }
}

std::string svg(const Chart& chart) {
  Range x;
  for (const Panel& p : chart.panels) {
    for (const Series& s : p.series) {
      if (s.x.size() != s.y.size())
        throw std::invalid_argument("plot: series '" + s.label + "' has " + std::to_string(s.x.size()) +
                                    " x values and " + std::to_string(s.y.size()) + " y values");
      for (double v : s.x) x.add(v);
    }
  }
  const Range xr = x.lo <= x.hi && x.hi > x.lo ? Range{x.lo, x.hi} : x.nice(true);
  const double height = kTop + static_cast<double>(chart.panels.size()) * (kPanelHeight + kGap) - kGap + kBottom + 20;
  std::ostringstream o;
  o << "<svg xmlns='http://www.w3.org/2000/svg' width='" << kWidth << "' height='" << height
    << "' font-family='sans-serif' font-size='12'>\n<style>.tick{font-size:11px;fill:#333}</style>\n"
    << "<rect width='100%' height='100%' fill='white'/>\n<text x='" << kLeft << "' y='30' font-size='15'>"
    << escape(chart.title) << "</text>\n";
  for (std::size_t pi = 0; pi < chart.panels.size(); ++pi) {
    const Panel& p = chart.panels[pi];
    Range y;
    for (const Series& s : p.series) {
      for (double v : s.y) y.add(v);
    }
    const Frame f{kTop + static_cast<double>(pi) * (kPanelHeight + kGap), xr, y.nice(true)};
    ticks(o, f, chart.x_label, p.y_label);
    for (std::size_t si = 0; si < p.series.size(); ++si) {
      const Series& s = p.series[si];
      const std::string c = s.colour.empty() ? kPalette[si % kPalette.size()] : s.colour;
      std::string points;
      auto flush = [&] {
        if (points.empty()) return;
        o << "<polyline fill='none' stroke='" << c << "' stroke-width='" << s.width << "' stroke-linejoin='round'"
          << (s.dash.empty() ? "" : " stroke-dasharray='" + s.dash + "'") << " points='" << points << "'/>\n";
        points.clear();
      };
      for (std::size_t k = 0; k < s.x.size(); ++k) {
        if (!std::isfinite(s.x[k]) || !std::isfinite(s.y[k])) {
          flush();
          continue;
        }
        points += px(f.sx(s.x[k])) + ',' + px(f.sy(s.y[k])) + ' ';
      }
      flush();
      // The legend: a sample of the line as drawn, and the label.
      const double ly = f.top + 14 + 20.0 * static_cast<double>(si), lx = kWidth - kRight + 14;
      o << "<line x1='" << lx << "' x2='" << lx + 30 << "' y1='" << ly - 4 << "' y2='" << ly - 4 << "' stroke='" << c
        << "' stroke-width='" << std::max(2.0, s.width) << "'"
        << (s.dash.empty() ? "" : " stroke-dasharray='" + s.dash + "'") << "/><text x='" << lx + 36 << "' y='" << ly
        << "'>" << escape(s.label) << "</text>\n";
    }
  }
  if (!chart.caption.empty())
    o << "<text x='" << kLeft << "' y='" << height - 12 << "' font-size='11'>" << escape(chart.caption) << "</text>\n";
  o << "</svg>\n";
  return o.str();
}

}  // namespace joule::plot
