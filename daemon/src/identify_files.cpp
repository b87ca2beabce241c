// SPDX-License-Identifier: Apache-2.0
// identify's files: the samples as CSV and the torque plot as SVG (logs.hpp).
#include <algorithm>
#include <cstdio>
#include <fstream>

#include "joule/daemon/logs.hpp"
#include "joule/profiles/kind.hpp"

namespace joule::daemon {
namespace {

std::string g(double v) { return profiles::format_number(v); }

std::string exact(double v) {
  char b[32];
  std::snprintf(b, sizeof b, "%.12g", v);
  return b;
}

// Measured (grey) and fitted (blue) torque against the sample, at most 2000 points each.
std::string torque_svg(const profiles::MotorFit& f, const std::string& title) {
  const std::size_t n = f.measured_nm.size();
  double lo = 0, hi = 0;
  for (std::size_t i = 0; i < n; ++i) {
    lo = std::min({lo, f.measured_nm[i], f.fitted_nm[i]});
    hi = std::max({hi, f.measured_nm[i], f.fitted_nm[i]});
  }
  if (hi <= lo) hi = lo + 1e-9;
  const double w = 900, h = 360, pad = 40;
  const std::size_t step = std::max<std::size_t>(1, n / 2000);
  auto line = [&](const std::vector<double>& v, const char* colour) {
    std::string pts;
    for (std::size_t i = 0; i < n; i += step) {
      const double x =
          pad + (w - 2 * pad) * static_cast<double>(i) / static_cast<double>(std::max<std::size_t>(1, n - 1));
      const double y = h - pad - (h - 2 * pad) * (v[i] - lo) / (hi - lo);
      pts += g(x) + "," + g(y) + " ";
    }
    return "<polyline fill=\"none\" stroke=\"" + std::string(colour) + "\" stroke-width=\"1\" points=\"" + pts +
           "\"/>\n";
  };
  std::string svg = "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"" + g(w) + "\" height=\"" + g(h) + "\">\n";
  svg += "<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n";
  svg += "<text x=\"" + g(pad) + "\" y=\"20\" font-family=\"sans-serif\" font-size=\"13\">" + title + "</text>\n";
  svg += "<text x=\"" + g(pad) + "\" y=\"" + g(h - 10) +
         "\" font-family=\"sans-serif\" font-size=\"11\">torque at the motor, N·m (grey: K·i measured, blue: fitted), "
         "against the samples used; " +
         g(lo) + " .. " + g(hi) + " N·m</text>\n";
  svg += line(f.measured_nm, "#999999");
  svg += line(f.fitted_nm, "#1f5fbf");
  svg += "</svg>\n";
  return svg;
}

}  // namespace

std::string write_identify_samples(const std::string& directory, const std::string& axis,
                                   const std::vector<profiles::IdentifySample>& samples) {
  const std::string path = directory + "/identify-" + axis + ".csv";
  std::ofstream out(path);
  out << "sample,valid,position_rad,torque_nm,torque_mean_nm\n";
  for (std::size_t k = 0; k < samples.size(); ++k) {
    const profiles::IdentifySample& x = samples[k];
    out << k << ',' << (x.valid ? 1 : 0) << ',' << exact(x.position_rad) << ',' << exact(x.torque_nm) << ','
        << exact(x.torque_mean_nm) << '\n';
  }
  out.flush();
  return out ? path : std::string();
}

std::string write_identify_plot(const std::string& directory, const std::string& axis, const profiles::MotorFit& fit,
                                const std::string& title) {
  const std::string path = directory + "/identify-" + axis + ".svg";
  std::ofstream out(path);
  out << torque_svg(fit, title);
  out.flush();
  return out ? path : std::string();
}

}  // namespace joule::daemon
