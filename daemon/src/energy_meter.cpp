// SPDX-License-Identifier: Apache-2.0
#include "joule/daemon/energy_meter.hpp"

#include <algorithm>
#include <cmath>

namespace joule::daemon {
namespace {

// ∫ over τ in [0, 1] of max(0, r·i² + c·i) for i linear from a to b (c = K·ω̄), times h. The
// power is zero where i = 0 and where i = −c/r; between those points its sign is constant.
double positive_power_integral(double r, double c, double a, double b, double h) noexcept {
  double cuts[4] = {0.0, 0.0, 0.0, 1.0};
  int n = 1;
  if (a != b) {
    for (double zero : {0.0, r > 0.0 ? -c / r : 0.0}) {
      const double tau = (zero - a) / (b - a);
      if (tau > 0.0 && tau < 1.0) cuts[n++] = tau;
    }
  }
  if (n == 3 && cuts[1] > cuts[2]) std::swap(cuts[1], cuts[2]);
  cuts[n] = 1.0;
  double sum = 0.0;
  for (int k = 0; k < n; ++k) {
    const double t0 = cuts[k], t1 = cuts[k + 1], len = t1 - t0;
    const double p = a + (b - a) * t0, q = a + (b - a) * t1;
    const double e = len * (r * (p * p + p * q + q * q) / 3.0 + c * (p + q) / 2.0);
    sum += std::max(0.0, e);
  }
  return sum * h;
}

}  // namespace

void EnergySums::add(const EnergySums& o) noexcept {
  copper_j += o.copper_j;
  mechanical_j += o.mechanical_j;
  electrical_j += o.electrical_j;
  electrical_noregen_j += o.electrical_noregen_j;
  copper_uncertainty_j += o.copper_uncertainty_j;
  mechanical_uncertainty_j += o.mechanical_uncertainty_j;
  electrical_uncertainty_j += o.electrical_uncertainty_j;
  electrical_noregen_uncertainty_j += o.electrical_noregen_uncertainty_j;
  intervals += o.intervals;
  periods += o.periods;
}

EnergySums EnergyMeter::sample(std::int32_t position_increments, double current_a, double mean_current_a,
                               unsigned periods, double hidden_current_a) noexcept {
  EnergySums e;
  if (!std::isfinite(current_a)) return e;
  periods = std::max(1U, periods);
  if (!have_last_) {
    have_last_ = true;
    last_position_ = position_increments;
    last_raw_current_ = last_current_ = last_mean_ = current_a;
    last_step_rad_ = 0.0;
    return e;
  }
  // Position increments wrap at 32 bits; their difference does not (unsigned arithmetic).
  const auto steps = static_cast<std::int32_t>(static_cast<std::uint32_t>(position_increments) -
                                               static_cast<std::uint32_t>(last_position_));
  const double dtheta = steps * s_.radians_per_increment;
  // The SYNC count cannot tell an answer that never came (a gap of `periods`) from answers that
  // come a period later from now on (the first of them looks the same). While the axis moves the
  // encoder can: a gap's interval holds as many steps as periods, a late answer's one.
  if (periods > 1) {
    const double previous = std::abs(last_step_rad_);
    if (previous >= kStepsToJudge * s_.radians_per_increment) {
      const double ratio = std::abs(dtheta) / previous, k = std::round(ratio);
      if (k >= 1.0 && k < periods && std::abs(ratio - k) < 0.25) periods = static_cast<unsigned>(k);
    }
  }
  const double h = s_.period_s * periods;
  // A mean describes one period: after a gap the samples are all there is.
  const bool have_mean = std::isfinite(mean_current_a) && periods == 1;
  // The sample was taken current_delay_s before the SYNC: continue its slope to the SYNC. With a
  // mean that is the slope inside the period (the line from 2m − i to i), else the slope between
  // the samples.
  const double slope_h = have_mean ? 2.0 * (current_a - mean_current_a) : current_a - last_raw_current_;
  const double b = current_a + slope_h * std::min(1.0, s_.current_delay_s / h);
  const double r = s_.resistance_ohm, K = s_.torque_constant_nm_a;
  const double qi = 0.5 * s_.current_resolution_a, qp = s_.radians_per_increment;
  const double mean = have_mean ? mean_current_a : 0.5 * (last_current_ + b);
  const double start = have_mean ? 2.0 * mean - b : last_current_;
  const double spread = (b - mean) * (b - mean) / 3.0;  // the variance of the line from start to b
  e.copper_j = r * h * (mean * mean + spread);
  e.mechanical_j = K * mean * dtheta;
  e.electrical_j = e.copper_j + e.mechanical_j;
  e.electrical_noregen_j = positive_power_integral(r, K * dtheta / h, start, b, h);
  e.intervals = 1;
  e.periods = periods;

  // The bounds. Rounding moves each current by at most half a count; the encoder's floor moves
  // each position by less than one increment, and that error telescopes, so only the change of
  // the mean current between intervals weighs it. Moving the sample to the SYNC is known no
  // better than its own size. Without a mean the line may miss a step of up to
  // hidden_current_a. The product of the current's and
  // the velocity's changes over an interval is what K·m·Δθ leaves out of ∫ K·i·ω dt (a twelfth
  // of it for two lines).
  const double qb = 0.5 * s_.current_resolution_a + std::abs(b - current_a);
  const double qm = have_mean ? 0.5 * s_.mean_resolution_a : 0.5 * (qb + qi) + std::abs(hidden_current_a);
  // The current inside the period is taken to stay within the range of its start, end, mean
  // and the previous period's mean; its variance is then at most a quarter of that range squared
  // (Popoviciu), and at least zero.
  const double top = std::max({b, start, mean, last_mean_}), bottom = std::min({b, start, mean, last_mean_});
  const double shape = std::max(0.25 * (top - bottom) * (top - bottom) - spread, spread);
  e.copper_uncertainty_j = r * h * (2.0 * std::abs(mean) * qm + qm * qm + shape);
  const double domega_rad = std::abs(dtheta / periods - last_step_rad_) * periods;
  e.mechanical_uncertainty_j =
      K * (std::abs(dtheta) * qm + qp * std::abs(mean - last_mean_) + std::abs(b - start) * domega_rad / 12.0);
  e.electrical_uncertainty_j = e.copper_uncertainty_j + e.mechanical_uncertainty_j;
  e.electrical_noregen_uncertainty_j = e.electrical_uncertainty_j;

  last_mean_ = mean;
  last_position_ = position_increments;
  last_raw_current_ = current_a;
  last_current_ = b;
  last_step_rad_ = dtheta / periods;
  return e;
}

}  // namespace joule::daemon
