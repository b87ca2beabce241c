// SPDX-License-Identifier: Apache-2.0
#include "joule/vdrive/servo_loop.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>

namespace joule::vdrive {

ServoTuning tuned_for_encoder(ServoTuning base, const MotorParameters& motor, double increments_per_revolution,
                              double rated_current_a) noexcept {
  base.feed_forward_filter_hz = 0.0;
  if (!(increments_per_revolution > 0.0) || !(rated_current_a > 0.0) || !(motor.inertia_kg_m2 > 0.0)) return base;
  // The staircase's quantisation noise (q/sqrt(12)) through the filter's curvature (w^2) is the
  // acceleration feed-forward's noise; as current, J/K of it, held to a thousandth of rated.
  const double q = 2.0 * std::numbers::pi / increments_per_revolution;
  const double budget_a = 1e-3 * rated_current_a;
  const double w = std::sqrt(budget_a * motor.torque_constant_nm_a * std::sqrt(12.0) / (motor.inertia_kg_m2 * q));
  // The filter lags the demand by 2/w: never slower than a third of the position loop's bandwidth
  // (10 Hz by default, 32 ms), where a heavy motor on a coarse encoder would ask for less.
  const double floor = 2.0 * std::numbers::pi * base.position_bandwidth_hz / 3.0;
  if (w < 2.0 * std::numbers::pi * base.velocity_bandwidth_hz)
    base.feed_forward_filter_hz = std::max(w, floor) / (2.0 * std::numbers::pi);
  return base;
}

ServoLoop::ServoLoop(const MotorParameters& motor, const ServoTuning& t) noexcept
    : motor_(motor),
      kp_position_(2.0 * std::numbers::pi * t.position_bandwidth_hz),
      kp_velocity_(motor.inertia_kg_m2 * 2.0 * std::numbers::pi * t.velocity_bandwidth_hz / motor.torque_constant_nm_a),
      ki_velocity_(kp_velocity_ * 2.0 * std::numbers::pi * t.velocity_bandwidth_hz / 4.0),
      tau_current_(t.current_time_constant_s),
      feed_forward_(t.feed_forward),
      filter_rad_s_(2.0 * std::numbers::pi * std::max(0.0, t.feed_forward_filter_hz)) {}

void ServoLoop::set_position_target(double target_rad, double period_s, bool whole_increments) noexcept {
  if (!enabled_) hold();
  mode_ = Mode::kPosition;
  const bool filter = whole_increments && filter_rad_s_ > 0.0;
  if (filter && !filter_on_) {  // from the demand as it stands: no step
    filtered_position_ = demand_position_;
    filtered_velocity_ = demand_velocity_;
  }
  filter_on_ = filter;
  period_s_ = std::max(period_s, 1e-6);
  knots_ = {knots_[1], knots_[2], knots_[3], target_rad};
  segment_time_s_ = 0.0;
}

void ServoLoop::set_velocity_target(double target_rad_s, double period_s) noexcept {
  if (!enabled_) hold();
  mode_ = Mode::kVelocity;
  velocity_from_ = demand_velocity_;
  velocity_to_ = target_rad_s;
  velocity_ramp_s_ = std::max(period_s, 0.0);
  segment_time_s_ = 0.0;
  if (velocity_ramp_s_ == 0.0) demand_velocity_ = target_rad_s;
}

void ServoLoop::hold() noexcept {
  enabled_ = true;
  mode_ = Mode::kPosition;
  demand_position_ = motor_.position_rad();
  demand_velocity_ = 0.0;
  demand_acceleration_ = 0.0;
  velocity_from_ = velocity_to_ = 0.0;
  knots_.fill(demand_position_);
  segment_time_s_ = period_s_;
  integral_ = 0.0;
  filtered_position_ = demand_position_;
  filtered_velocity_ = 0.0;
}

void ServoLoop::step(double dt) noexcept {
  if (!enabled_) {
    current_ += (0.0 - current_) * std::min(1.0, dt / tau_current_);
    motor_.step(current_, dt);
    return;
  }
  double velocity_command = 0.0, accel = 0.0;
  if (mode_ == Mode::kPosition) {
    // Catmull-Rom segment from knot 1 to knot 2; past its end the demand rests at knot 2.
    // The demand rests at knot 2 only once it has run past the segment's end with no new target:
    // at the end itself the next SYNC starts the next segment with the same tangent.
    const double T = period_s_, next = segment_time_s_ + dt;
    const bool past_end = next > T * (1.0 + 1e-9);
    segment_time_s_ = std::min(next, T);
    const double u = segment_time_s_ / T;
    const double p1 = knots_[1], p2 = knots_[2];
    const double m1 = (knots_[2] - knots_[0]) / 2.0, m2 = (knots_[3] - knots_[1]) / 2.0;  // per segment
    const double u2 = u * u, u3 = u2 * u;
    demand_position_ = (2 * u3 - 3 * u2 + 1) * p1 + (u3 - 2 * u2 + u) * m1 + (-2 * u3 + 3 * u2) * p2 + (u3 - u2) * m2;
    const bool resting = past_end && knots_[3] == knots_[2];
    demand_velocity_ =
        resting
            ? 0.0
            : ((6 * u2 - 6 * u) * p1 + (3 * u2 - 4 * u + 1) * m1 + (-6 * u2 + 6 * u) * p2 + (3 * u2 - 2 * u) * m2) / T;
    demand_acceleration_ =
        resting ? 0.0 : ((12 * u - 6) * p1 + (6 * u - 4) * m1 + (-12 * u + 6) * p2 + (6 * u - 2) * m2) / (T * T);
    double position = demand_position_, velocity = demand_velocity_;
    accel = demand_acceleration_;
    if (filter_on_) {
      // The feed-forward filter, integrated exactly enough at the servo rate (w·dt < 0.01).
      const double w = filter_rad_s_;
      accel = w * w * (demand_position_ - filtered_position_) - 2.0 * w * filtered_velocity_;
      filtered_velocity_ += accel * dt;
      filtered_position_ += filtered_velocity_ * dt;
      position = filtered_position_;
      velocity = filtered_velocity_;
    }
    velocity_command = (feed_forward_ ? velocity : 0.0) + kp_position_ * (position - motor_.position_rad());
  } else {
    if (velocity_ramp_s_ > 0.0 && segment_time_s_ < velocity_ramp_s_) {
      segment_time_s_ = std::min(segment_time_s_ + dt, velocity_ramp_s_);
      accel = (velocity_to_ - velocity_from_) / velocity_ramp_s_;
      demand_velocity_ = velocity_from_ + accel * segment_time_s_;
    } else {
      demand_velocity_ = velocity_to_;
    }
    velocity_command = demand_velocity_;
    demand_position_ = motor_.position_rad();
    filter_on_ = false;
    filtered_position_ = demand_position_;  // a switch back to position starts from here
    filtered_velocity_ = demand_velocity_;
  }
  const double J = motor_.parameters().inertia_kg_m2, K = motor_.parameters().torque_constant_nm_a;
  const double accel_ff = feed_forward_ ? accel : 0.0;
  const double error = velocity_command - motor_.velocity_rad_s();
  const double limit = motor_.parameters().current_limit_a;
  double command = kp_velocity_ * error + integral_ + J * accel_ff / K;
  if (std::abs(command) < limit)
    integral_ += ki_velocity_ * error * dt;  // no wind-up at the limit
  else
    saturated_s_ += dt;
  command = std::clamp(command, -limit, limit);
  current_ += (command - current_) * std::min(1.0, dt / tau_current_);
  motor_.step(current_, dt);
}

}  // namespace joule::vdrive
