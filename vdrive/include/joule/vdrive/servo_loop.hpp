// SPDX-License-Identifier: Apache-2.0
#pragma once
// The virtual drive's own control cascade, as a real servo drive runs it at its internal rate:
// position loop (P, with velocity feed-forward) → velocity loop (PI, with torque feed-forward)
// → current (a first-order lag for the current loop), on the exact motor model. CSP targets
// arrive once per SYNC; the drive interpolates them with cubic Hermite (Catmull-Rom) segments over
// the interpolation period (0x60C2), one period behind, so that demanded velocity is continuous
// and the velocity and torque feed-forwards are exact rather than steps at every SYNC. CSV targets
// drive the velocity loop directly. Gains follow from the motor and a bandwidth.
//
// Tuned for its encoder, as a drive's auto-tuning is: CSP targets come in whole increments, so on a
// coarse encoder the interpolated demand is a staircase whose feed-forwards (the slope and the
// curvature of the Catmull-Rom segments) jump by an increment per period at every SYNC. The drive
// passes the demand through a feed-forward filter (critically damped, second order) whose
// bandwidth keeps the acceleration feed-forward's share of that staircase below a current budget
// (a thousandth of the rated current): about 13 Hz at 4096 increments per turn on the example
// motor, none at 2^20, where the staircase is finer than the loops can follow.

#include <array>
#include <cstdint>
#include <numbers>

#include "joule/vdrive/motor_model.hpp"

namespace joule::vdrive {

struct ServoTuning {
  double velocity_bandwidth_hz = 150.0;   // velocity loop crossover
  double position_bandwidth_hz = 30.0;    // position loop, well inside the velocity loop
  double current_time_constant_s = 2e-4;  // current loop lag
  bool feed_forward = true;
  // The CSP demand's feed-forward filter (0: none, the demand as interpolated).
  double feed_forward_filter_hz = 0.0;
};

// The tuning `base` with its feed-forward filter set for an encoder of `increments_per_revolution`
// on `motor` with `rated_current_a` (see above); no filter where the budget allows one faster than
// the velocity loop.
ServoTuning tuned_for_encoder(ServoTuning base, const MotorParameters& motor, double increments_per_revolution,
                              double rated_current_a) noexcept;

class ServoLoop {
 public:
  ServoLoop(const MotorParameters& motor, const ServoTuning& tuning = {}) noexcept;

  // A new CSP target (rad) to be reached one interpolation period from now; `whole_increments`:
  // a target from the bus, on the encoder's grid, which the feed-forward filter smooths (the
  // drive's own profile generators are finer and are followed as they are).
  void set_position_target(double target_rad, double period_s, bool whole_increments = true) noexcept;
  // A new CSV target (rad/s). With a period the demand ramps to it linearly over that period,
  // with acceleration feed-forward, as drives interpolate CSV; without, it steps.
  void set_velocity_target(double target_rad_s, double period_s = 0.0) noexcept;
  // Holds the present position (used when the drive is enabled, or on quick stop).
  void hold() noexcept;
  // Power stage off: no current, the motor coasts.
  void release() noexcept { enabled_ = false; }
  bool enabled() const noexcept { return enabled_; }

  // One internal step of `dt_s`.
  void step(double dt_s) noexcept;

  // The demand the position loop follows (after the feed-forward filter) less the position.
  double following_error_rad() const noexcept {
    return (filter_on_ ? filtered_position_ : demand_position_) - motor_.position_rad();
  }
  double feed_forward_filter_hz() const noexcept { return filter_rad_s_ / (2.0 * std::numbers::pi); }
  double demand_position_rad() const noexcept { return demand_position_; }
  double demand_velocity_rad_s() const noexcept { return demand_velocity_; }
  // Time the current command spent at the current limit since start: the drive saturated.
  double saturated_s() const noexcept { return saturated_s_; }
  const MotorModel& motor() const noexcept { return motor_; }
  MotorModel& motor() noexcept { return motor_; }

 private:
  enum class Mode { kPosition, kVelocity };
  MotorModel motor_;
  double kp_position_, kp_velocity_, ki_velocity_, tau_current_;
  bool feed_forward_;
  Mode mode_ = Mode::kPosition;
  bool enabled_ = false;
  double demand_position_ = 0.0;  // interpolated position demand
  double demand_velocity_ = 0.0;  // its rate (feed-forward), or the CSV target
  double demand_acceleration_ = 0.0;
  std::array<double, 4> knots_{};                   // the last four targets, oldest first; the segment is 1 -> 2
  double velocity_from_ = 0.0, velocity_to_ = 0.0;  // the CSV ramp of this period
  double velocity_ramp_s_ = 0.0;
  double period_s_ = 1e-3;
  double segment_time_s_ = 0.0;  // time into the current segment
  double integral_ = 0.0;
  double saturated_s_ = 0.0;
  double current_ = 0.0;
  double filter_rad_s_ = 0.0;                                 // the feed-forward filter's bandwidth (0: none)
  bool filter_on_ = false;                                    // filtering the present targets
  double filtered_position_ = 0.0, filtered_velocity_ = 0.0;  // its state
};

}  // namespace joule::vdrive
