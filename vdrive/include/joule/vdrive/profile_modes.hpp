// SPDX-License-Identifier: Apache-2.0
#pragma once
// The drive's own profile generators, as parts beside Homing: profile position (CiA 402 mode 1)
// and profile velocity (mode 3), stepped once a SYNC period in the motor's units (rad, rad/s,
// rad/s²). The drive's servo follows what they give.

#include <array>
#include <cstddef>
#include <cstdint>

namespace joule::vdrive {

// Profile position: a new set-point on the rising edge of controlword bit 4 (absolute, or
// relative to where the generator is with bit 6), acknowledged in statusword bit 12 while bit 4
// stays high; taken at once with bit 5 (change set immediately), else after the one it runs. The
// generator plans, as drives do, the exact trapezoid in time from its own state (position and
// velocity) at the profile velocity (0x6081), acceleration (0x6083) and deceleration (0x6084;
// 0: the acceleration): up to the velocity, a cruise, down to rest at the target; from a state
// that cannot stop short of the target, down to rest first and back. Halt (bit 8) brakes to
// rest at the deceleration; released, the generator goes on to its target.
// With a jerk (0x6086 = 3, jerk-limited ramp, at 0x60A4:01 for every ramp) each ramp is the
// jerk-limited one: the acceleration rises at the jerk to 0x6083 (or as far as the velocity
// allows), holds, and falls back; the same to rest at 0x6084. From a moving state this generator
// brakes to rest at the deceleration and jerk first, then runs the S-curve to the target (real
// drives blend; jouled hands a PP drive moves from rest, and its stops end where such a brake does).
class ProfilePosition {
 public:
  struct Parameters {
    double velocity_rad_s = 0.0;       // 0x6081
    double acceleration_rad_s2 = 0.0;  // 0x6083
    double deceleration_rad_s2 = 0.0;  // 0x6084 (0: 0x6083)
    double jerk_rad_s3 = 0.0;          // 0x60A4:01 where 0x6086 = 3; 0: the linear ramp
  };
  // Outside profile position, or not enabled: the generator sits where the motor is.
  void follow(double motor_position_rad) noexcept;
  // One period of `period_s`: `target_rad` is 0x607A in rad, `origin_rad` where the drive's
  // position 0 is in the motor's coordinate. The position the servo is to follow.
  double step(std::uint16_t controlword, double target_rad, double origin_rad, const Parameters& p,
              double period_s) noexcept;
  bool setpoint_acknowledged() const noexcept { return acknowledged_; }
  bool at_target() const noexcept { return position_ == target_ && velocity_ == 0.0; }
  double velocity_rad_s() const noexcept { return velocity_; }
  double acceleration_rad_s2() const noexcept { return acceleration_; }

 private:
  // Constant-jerk pieces from (position_, velocity_) at the plan's start: the acceleration starts
  // each at `acceleration` (a trapezoid's steps) and changes at `jerk`.
  struct Piece {
    double duration_s = 0.0, acceleration = 0.0, jerk = 0.0;
  };
  struct State {
    double x = 0.0, v = 0.0, a = 0.0;
  };
  void plan(const Parameters& p, bool halt) noexcept;
  void plan_linear(const Parameters& p, bool halt) noexcept;
  void plan_jerk_limited(const Parameters& p, bool halt) noexcept;
  // Appends a piece, and carries `s` (the state at the plan's end so far) through it.
  void add(State& s, double duration_s, double acceleration, double jerk) noexcept;
  bool prev_bit4_ = false;
  bool acknowledged_ = false;
  bool buffered_ = false;  // a set-point without bit 5, taken when the one it runs ends
  bool halted_ = false;
  double buffered_target_ = 0.0;
  double target_ = 0.0, position_ = 0.0, velocity_ = 0.0, acceleration_ = 0.0;
  Parameters last_{};
  std::array<Piece, 16> pieces_{};
  std::size_t piece_count_ = 0;
  double p0_ = 0.0, v0_ = 0.0, t_ = 0.0;  // the plan's start state, and the time since
};

// Profile velocity: a ramp to the target velocity (0x60FF) at the profile acceleration (0x6083).
class ProfileVelocity {
 public:
  void reset() noexcept { velocity_ = 0.0; }
  double step(double target_rad_s, double acceleration_rad_s2, double period_s) noexcept;

 private:
  double velocity_ = 0.0;
};

}  // namespace joule::vdrive
