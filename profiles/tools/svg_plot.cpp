// SPDX-License-Identifier: Apache-2.0
#include "svg_plot.hpp"

#include <algorithm>

#include "joule/plot/svg_chart.hpp"

namespace joule::profiles::tools {

std::string plot_svg(const std::vector<Curve>& curves, const std::string& title) {
  constexpr int kSamples = 600;
  plot::Chart chart{title, "time (s)", {{"velocity (rad/s)", {}}, {"acceleration (rad/s²)", {}}}, ""};
  for (const Curve& c : curves) {
    const Profile& p = *c.profile;
    plot::Series v{c.label, {}, {}, "", 1.5, ""}, a = v;
    for (int k = 0; k <= kSamples; ++k) {
      const double t = p.duration() * k / kSamples;
      const State s = p.at(std::min(t, p.duration() * (1.0 - 1e-12)));
      v.x.push_back(t);
      v.y.push_back(s.velocity);
      a.x.push_back(t);
      a.y.push_back(s.acceleration);
    }
    chart.panels[0].series.push_back(std::move(v));
    chart.panels[1].series.push_back(std::move(a));
  }
  for (plot::Panel& p : chart.panels) plot::make_distinguishable(p.series);
  return plot::svg(chart);
}

}  // namespace joule::profiles::tools
