// SPDX-License-Identifier: Apache-2.0
#pragma once
// The drive's own homing (CiA 402 homing mode 6), as a servo drive runs it at its servo rate:
// the search and zero moves of the method (0x6098) at the speeds of 0x6099:1-2 with the
// acceleration of 0x609A, the switches and the encoder's index pulse latched exactly where they
// change (as a drive's capture input latches them), then a stop. The machine's switches sit at
// fixed motor positions (rad, the motor's own coordinate, 0 where it was at power-on):
//   negative limit switch: active at and below negative_limit_rad   (0x60FD bit 0)
//   positive limit switch: active at and above positive_limit_rad   (0x60FD bit 1)
//   home switch:           active at and above home_switch_rad      (0x60FD bit 2, a "positive"
//                          home switch in CiA 402's words: a step, active on the positive side)
//   index pulse:           once per motor revolution, at index_phase_rad + k·2π
// A switch the machine does not have is never active; a method that needs it runs on until the
// master gives up (its timeout), or until it meets a limit switch it did not look for, which is
// a homing error (statusword bit 13), as on a real drive.
//
// Methods: 1, 2 (limit switch and index), 3, 4 (home switch and index), 17, 18 (limit switch),
// 19, 20 (home switch), 33, 34 (index), 35 and 37 (the present position).

#include <array>
#include <cstdint>
#include <optional>

namespace joule::vdrive {

struct HomingSwitches {
  std::optional<double> negative_limit_rad;
  std::optional<double> positive_limit_rad;
  std::optional<double> home_switch_rad;
  double index_phase_rad = 0.0;
};

// 0x60FD bits.
namespace digital_input {
inline constexpr std::uint32_t kNegativeLimitSwitch = 1U << 0;
inline constexpr std::uint32_t kPositiveLimitSwitch = 1U << 1;
inline constexpr std::uint32_t kHomeSwitch = 1U << 2;
}  // namespace digital_input

std::uint32_t digital_inputs(const HomingSwitches& s, double position_rad) noexcept;
bool homing_method_supported(int method) noexcept;

class Homing {
 public:
  enum class Status : std::uint8_t {
    kIdle,         // not started, or interrupted (bit 4 fell, halt)
    kRunning,      // searching
    kStopping,     // home found and latched; decelerating to rest
    kAttained,     // home found, at rest
    kErrorMoving,  // a homing error; decelerating
    kError,        // a homing error, at rest
  };
  struct Parameters {
    int method = 37;
    double speed_search_rad_s = 1.0;  // 0x6099:1, motor side
    double speed_zero_rad_s = 0.1;    // 0x6099:2
    double acceleration_rad_s2 = 10.0;
  };

  explicit Homing(const HomingSwitches& switches) noexcept : switches_(switches) {}

  // Bit 4 rose: start from `position_rad` with the velocity the motor has. An unsupported
  // method is an error at once.
  void start(const Parameters& p, double position_rad, double velocity_rad_s) noexcept;
  // Bit 4 fell or halt: stop (with the homing acceleration), without a home.
  void interrupt() noexcept;
  // One servo step: the motor moved to `position_rad`; the velocity demand for the next step.
  double step(double position_rad, double dt_s) noexcept;
  // Forget the home (a reset of the node).
  void reset() noexcept;

  Status status() const noexcept { return status_; }
  bool active() const noexcept {
    return status_ == Status::kRunning || status_ == Status::kStopping || status_ == Status::kErrorMoving ||
           (status_ == Status::kIdle && demand_ != 0.0);
  }
  // The latched home position (motor rad) of the last homing that found one.
  std::optional<double> home_rad() const noexcept { return home_; }
  // How many homes were latched so far: a new one moves the drive's origin.
  std::uint32_t homes() const noexcept { return homes_; }
  // Statusword bits 10 (target reached), 12 (homing attained) and 13 (homing error) in mode 6.
  std::uint16_t statusword_bits(bool at_rest) const noexcept;

 private:
  // What a stage of a method looks for while it moves.
  enum class Seek : std::uint8_t {
    kNegativeLimitOn,
    kNegativeLimitOff,
    kPositiveLimitOn,
    kPositiveLimitOff,
    kHomeOn,
    kHomeOff,
    kIndex
  };
  struct Stage {
    Seek seek;
    double direction;  // +1, -1
    bool zero_speed;   // 0x6099:2 (else :1)
    bool latch;        // the event found is the home
  };
  static constexpr std::size_t kMaxStages = 3;
  void plan(int method, double position_rad) noexcept;
  void add(Seek seek, double direction, bool zero_speed, bool latch) noexcept;
  // Where, between the last position and `now`, the stage's event happened (none: nothing yet).
  std::optional<double> found(const Stage& s, double before, double now) const noexcept;
  void fail() noexcept;

  HomingSwitches switches_;
  Parameters p_{};
  Status status_ = Status::kIdle;
  std::array<Stage, kMaxStages> stages_{};
  std::size_t count_ = 0, stage_ = 0;
  double last_position_ = 0.0;
  double demand_ = 0.0;  // the velocity demand, ramped with the homing acceleration
  std::optional<double> home_;
  std::uint32_t homes_ = 0;
};

}  // namespace joule::vdrive
