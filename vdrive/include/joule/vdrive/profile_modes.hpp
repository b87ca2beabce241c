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
class ProfilePosition {
 public:
  struct Parameters {
    double velocity_rad_s = 0.0;       // 0x6081
    double acceleration_rad_s2 = 0.0;  // 0x6083
    double deceleration_rad_s2 = 0.0;  // 0x6084 (0: 0x6083)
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

 private:
  // Constant-acceleration pieces from (position_, velocity_) at the plan's start.
  struct Piece {
    double duration_s = 0.0, acceleration = 0.0;
  };
  void plan(const Parameters& p, bool halt) noexcept;
  bool prev_bit4_ = false;
  bool acknowledged_ = false;
  bool buffered_ = false;  // a set-point without bit 5, taken when the one it runs ends
  bool halted_ = false;
  double buffered_target_ = 0.0;
  double target_ = 0.0, position_ = 0.0, velocity_ = 0.0;
  Parameters last_{};
  std::array<Piece, 4> pieces_{};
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
