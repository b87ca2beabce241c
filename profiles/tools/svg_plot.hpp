// SPDX-License-Identifier: Apache-2.0
#pragma once
// joule-profile's plot: velocity and acceleration against time, one curve per profile (joule::plot).

#include <string>
#include <vector>

#include "joule/profiles/profile.hpp"

namespace joule::profiles::tools {

struct Curve {
  const Profile* profile;
  std::string label;  // shown in the legend, e.g. "trapezoid  M 13.5  0.42 J"
};

// Velocity (rad/s) above, acceleration (rad/s²) below, time in s on both; signed. Curves that
// coincide (the parabola and the optimum without limits) stay visible: each is drawn narrower and
// with its own dash over the one before.
std::string plot_svg(const std::vector<Curve>& curves, const std::string& title);

}  // namespace joule::profiles::tools
