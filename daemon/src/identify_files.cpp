// SPDX-License-Identifier: Apache-2.0
// identify's files: the samples as CSV and the torque plot as SVG (logs.hpp).
#include <algorithm>
#include <cstdio>
#include <fstream>

#include "joule/daemon/logs.hpp"
#include "joule/plot/svg_chart.hpp"
#include "joule/profiles/kind.hpp"

namespace joule::daemon {
namespace {

std::string g(double v) { return profiles::format_number(v); }

std::string exact(double v) {
  char b[32];
  std::snprintf(b, sizeof b, "%.12g", v);
  return b;
}

// The fitted torque (wide, blue) under the measured one (thin, dark) against the used samples, and
// the residual below: at most 2000 points each.
std::string torque_svg(const profiles::MotorFit& f, const std::string& title) {
  const std::size_t n = std::min(f.measured_nm.size(), f.fitted_nm.size());
  const std::size_t step = std::max<std::size_t>(1, n / 2000);
  plot::Series fitted{"fitted: J, b, τc, τL", {}, {}, "#6fa8ff", 3.5, ""};
  plot::Series measured{"measured: K·i (smoothed)", {}, {}, "#222222", 1.0, ""};
  plot::Series residual{"measured − fitted", {}, {}, "#d62728", 1.0, ""};
  for (std::size_t i = 0; i < n; i += step) {
    const auto k = static_cast<double>(i);
    fitted.x.push_back(k);
    fitted.y.push_back(f.fitted_nm[i]);
    measured.x.push_back(k);
    measured.y.push_back(f.measured_nm[i]);
    residual.x.push_back(k);
    residual.y.push_back(f.measured_nm[i] - f.fitted_nm[i]);
  }
  const plot::Chart chart{title,
                          "sample (the used ones, in order)",
                          {{"torque at the motor (N·m)", {fitted, measured}}, {"residual (N·m)", {residual}}},
                          "RMS torque " + g(f.rms_torque_nm) + " N·m, RMS residual " + g(f.rms_residual_nm) + " N·m, " +
                              std::to_string(f.used) + " of " + std::to_string(f.samples) + " samples"};
  return plot::svg(chart);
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
