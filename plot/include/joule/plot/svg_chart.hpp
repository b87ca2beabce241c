// SPDX-License-Identifier: Apache-2.0
#pragma once
// SVG charts: one or more panels stacked over a shared x axis, each with its own y axis. Every axis
// has "nice" ticks with their values (signed), a grid and a label with its unit; each panel has a
// legend. Series are drawn in order, the last on top; a series drawn wider and dashed underneath
// another stays visible where the two coincide.

#include <string>
#include <vector>

namespace joule::plot {

struct Series {
  std::string label;      // in the legend
  std::vector<double> x;  // the same length as y; a point whose x or y is not finite breaks the line
  std::vector<double> y;
  std::string colour;  // an SVG colour; empty: the palette's, by the series' place in its panel
  double width = 1.5;  // px
  std::string dash;    // an SVG stroke-dasharray ("6 3"); empty: solid
};

struct Panel {
  std::string y_label;  // with its unit: "velocity (rad/s)"
  std::vector<Series> series;
};

struct Chart {
  std::string title;
  std::string x_label;  // with its unit: "time (s)"
  std::vector<Panel> panels;
  std::string caption;  // a line under the chart; may be empty
};

// The SVG document. Labels are escaped; an empty panel, or one whose values are all equal, still
// gets axes. Throws std::invalid_argument for a series whose x and y differ in length.
std::string svg(const Chart& chart);

// A tick step of 1, 2 or 5 times a power of ten giving about `target` intervals over `span`.
double tick_step(double span, int target = 6);

// Dash patterns and widths that keep n series visible when some coincide: the first widest and
// solid, each next narrower with its own dash.
void make_distinguishable(std::vector<Series>& series);

}  // namespace joule::plot
