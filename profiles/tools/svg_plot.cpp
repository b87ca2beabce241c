// SPDX-License-Identifier: Apache-2.0
#include "svg_plot.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <sstream>

namespace joule::profiles::tools {
namespace {

constexpr std::array kColours{"#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#111111", "#8c564b"};
constexpr double kWidth = 900, kPanelHeight = 260, kLeft = 80, kRight = 260, kTop = 50, kGap = 60;

std::string num(double v) {
  char b[32];
  std::snprintf(b, sizeof b, "%.4g", v);
  return b;
}

// A "nice" tick step for a span.
double tick_step(double span) {
  const double raw = span / 5.0;
  const double mag = std::pow(10.0, std::floor(std::log10(raw)));
  for (double m : {1.0, 2.0, 5.0, 10.0}) {
    if (raw <= m * mag) return m * mag;
  }
  return 10.0 * mag;
}

struct Panel {
  double y0;  // top of the panel in pixels
  double lo, hi;
  double t_end;
  double x(double t) const { return kLeft + (kWidth - kLeft - kRight) * t / t_end; }
  double y(double v) const { return y0 + kPanelHeight * (hi - v) / (hi - lo); }
};

void axes(std::ostringstream& o, const Panel& p, const std::string& label) {
  const double right = kWidth - kRight;
  o << "<rect x='" << kLeft << "' y='" << p.y0 << "' width='" << right - kLeft << "' height='" << kPanelHeight
    << "' fill='none' stroke='#444'/>\n";
  const double ys = tick_step(p.hi - p.lo);
  for (double v = std::ceil(p.lo / ys) * ys; v <= p.hi + 1e-12; v += ys) {
    o << "<line x1='" << kLeft << "' x2='" << right << "' y1='" << p.y(v) << "' y2='" << p.y(v)
      << "' stroke='#ddd'/><text x='" << kLeft - 6 << "' y='" << p.y(v) + 4 << "' text-anchor='end'>"
      << num(std::abs(v) < ys * 1e-9 ? 0.0 : v) << "</text>\n";
  }
  const double ts = tick_step(p.t_end);
  for (double t = 0.0; t <= p.t_end + 1e-12; t += ts) {
    o << "<line x1='" << p.x(t) << "' x2='" << p.x(t) << "' y1='" << p.y0 << "' y2='" << p.y0 + kPanelHeight
      << "' stroke='#eee'/><text x='" << p.x(t) << "' y='" << p.y0 + kPanelHeight + 16 << "' text-anchor='middle'>"
      << num(t) << "</text>\n";
  }
  o << "<text x='" << (kLeft + right) / 2 << "' y='" << p.y0 + kPanelHeight + 34
    << "' text-anchor='middle'>time (s)</text>\n";
  o << "<text transform='translate(22," << p.y0 + kPanelHeight / 2 << ") rotate(-90)' text-anchor='middle'>" << label
    << "</text>\n";
}

}  // namespace

std::string plot_svg(const std::vector<Curve>& curves, const std::string& title) {
  double t_end = 0.0, v_lo = 0.0, v_hi = 0.0, a_lo = 0.0, a_hi = 0.0;
  constexpr int kSamples = 600;
  for (const Curve& c : curves) {
    t_end = std::max(t_end, c.profile->duration());
    v_hi = std::max(v_hi, c.profile->peak_velocity());
    a_hi = std::max(a_hi, c.profile->peak_acceleration());
    if (c.profile->theta() < 0.0) v_lo = std::min(v_lo, -c.profile->peak_velocity());
  }
  a_lo = -a_hi;
  if (v_hi == v_lo) v_hi = v_lo + 1.0;
  if (a_hi == a_lo) a_hi = a_lo + 1.0;
  const Panel pv{kTop, v_lo, v_hi * 1.05, t_end};
  const Panel pa{kTop + kPanelHeight + kGap, a_lo * 1.05, a_hi * 1.05, t_end};
  std::ostringstream o;
  const double height = kTop + 2 * kPanelHeight + kGap + 50;
  o << "<svg xmlns='http://www.w3.org/2000/svg' width='" << kWidth << "' height='" << height
    << "' font-family='sans-serif' font-size='12'>\n<rect width='100%' height='100%' fill='white'/>\n";
  o << "<text x='" << kLeft << "' y='28' font-size='16'>" << title << "</text>\n";
  axes(o, pv, "velocity (rad/s)");
  axes(o, pa, "acceleration (rad/s²)");
  for (std::size_t i = 0; i < curves.size(); ++i) {
    const Profile& p = *curves[i].profile;
    const char* colour = kColours[i % kColours.size()];
    for (int panel = 0; panel < 2; ++panel) {
      const Panel& pn = panel == 0 ? pv : pa;
      o << "<polyline fill='none' stroke='" << colour << "' stroke-width='1.6' points='";
      for (int k = 0; k <= kSamples; ++k) {
        const double t = p.duration() * k / kSamples;
        const State s = p.at(std::min(t, p.duration() * (1.0 - 1e-12)));
        o << pn.x(t) << ',' << pn.y(panel == 0 ? s.velocity : s.acceleration) << ' ';
      }
      o << "'/>\n";
    }
    const double ly = kTop + 12 + 20.0 * static_cast<double>(i);
    o << "<line x1='" << kWidth - kRight + 14 << "' x2='" << kWidth - kRight + 38 << "' y1='" << ly - 4 << "' y2='"
      << ly - 4 << "' stroke='" << colour << "' stroke-width='3'/><text x='" << kWidth - kRight + 44 << "' y='" << ly
      << "'>" << curves[i].label << "</text>\n";
  }
  o << "</svg>\n";
  return o.str();
}

}  // namespace joule::profiles::tools
