#pragma once
// The master side of one CiA 402 drive in cyclic synchronous position (CSP) or velocity (CSV)
// mode, SYNC by SYNC: it decodes the drive's TPDOs into SI feedback, runs the enabler, and
// builds the RPDO with the controlword and this cycle's target. Allocation-free and noexcept:
// the real-time cycle calls it directly. The PDO layout is the one drive setup configured.

#include <chrono>
#include <cstdint>
#include <string_view>

#include "joule/canopen/cia301.hpp"
#include "joule/canopen/frame.hpp"
#include "joule/drives/enabler.hpp"
#include "joule/drives/setup.hpp"
#include "joule/drives/units.hpp"

namespace joule::drives {

// Why a TPDO was not used.
enum class FeedbackFault : std::uint8_t {
  kNone,
  kLength,        // shorter or longer than the configured mapping
  kStatusword,    // a pattern CiA 402 does not define
  kTransition,    // a state change the CiA 402 state machine does not have
  kPositionJump,  // further than the velocity bound allows since the last sample
};
std::string_view to_string(FeedbackFault fault) noexcept;

// Whether CiA 402's state machine can go from `from` to `to` between two samples: along the
// enabling chain (a drive may take several steps in one period), back towards Switch On
// Disabled, into quick stop from Operation Enabled, and from anywhere into fault handling.
bool plausible_transition(State from, State to) noexcept;

struct Feedback {
  std::uint16_t statusword = 0;
  State state = State::kNotReadyToSwitchOn;
  std::int32_t position_increments = 0;
  std::int32_t velocity_units = 0;
  std::int16_t current_per_mille = 0;  // 0x6078, or 0x6077 (torque) when the drive has no current object
  double position_rad = 0.0;
  double velocity_rad_s = 0.0;
  double current_a = 0.0;         // from 0x6078; NaN when only torque is streamed
  double torque_nm = 0.0;         // from 0x6077 when streamed
  double current_mean_a = 0.0;    // the current's mean over the last SYNC period, where streamed
  std::uint64_t tpdos = 0;        // accepted since start
  std::uint64_t fresh_tpdos = 0;  // accepted since the last reset (a boot-up)
  std::uint64_t mean_tpdos = 0;   // second TPDOs that carried the mean current
  std::chrono::steady_clock::time_point stamp{};
  // Feedback that failed its checks: counted, never used (the last good values stay).
  std::uint64_t rejected = 0;
  FeedbackFault last_fault = FeedbackFault::kNone;
  std::uint64_t position_jumps = 0;  // a new position origin accepted (see CyclicDrive)
};

enum class CycleResult : std::uint8_t {
  kOk,
  kNoFeedback,          // no TPDO yet: the target follows nothing, the drive is held disabled
  kSetpointOutOfRange,  // the setpoint does not fit the drive's integer; the last target is kept
  kNotEnabled,          // the drive is not in Operation Enabled: the target holds the actual position
};

class CyclicDrive {
 public:
  using TimePoint = std::chrono::steady_clock::time_point;

  CyclicDrive(canopen::NodeId node, StreamMode mode, const DriveUnits& units, CurrentFeedback current, unsigned pdo = 1,
              const EnablerConfig& enabler = {}) noexcept;

  // The drive's TPDOs; true when the frame was one of them.
  bool on_frame(const canopen::Frame& frame, TimePoint now) noexcept;

  void enable(TimePoint now) noexcept {
    want_enabled_ = true;
    capture_hold_ = true;
    enabler_.start(now);
  }
  void disable() noexcept {
    want_enabled_ = false;
    quick_stop_ = false;
  }
  void quick_stop() noexcept { quick_stop_ = true; }
  // Homing mode (the worker switched 0x6060 to 6): the controlword carries bit 4 "homing operation
  // start" while `start`, the target follows the actual position (the drive ignores it; it is
  // where CSP resumes), and a jump of the position is the drive's new origin, taken at once.
  // Leaving it, the hold is captured from the next checked sample.
  void set_homing(bool homing, bool start) noexcept {
    if (homing_ && !homing) capture_hold_ = true;
    homing_ = homing;
    homing_start_ = homing && start;
  }
  bool homing() const noexcept { return homing_; }
  // The second TPDO carries the mean current after the velocity (setup maps it).
  void stream_current_mean(bool on) noexcept { current_mean_ = on; }
  // The largest position change per SYNC period a real sample can show (from the velocity
  // limit); 0 turns the check off.
  void set_max_step(double increments_per_period) noexcept { max_step_ = increments_per_period; }
  // The node booted again: forget its statusword, position and enabler; enabling waits for a
  // fresh TPDO.
  void reset() noexcept;
  // The CSP target while the drive does not follow the setpoint: its position from the last
  // checked sample while it does not follow (so that enabling does not make it jump), the last
  // target sent once it did. Never a sample that failed its checks.
  std::int32_t hold_increments() const noexcept { return hold_; }
  bool hold_captured() const noexcept { return !capture_hold_ && have_position_; }

  // The RPDO for this cycle. `setpoint` is rad (CSP) or rad/s (CSV). While the drive is not
  // enabled a CSP target is the actual position (no jump on enable) and a CSV target is zero.
  CycleResult make_rpdo(double setpoint, TimePoint now, canopen::Frame& out) noexcept;

  const Feedback& feedback() const noexcept { return feedback_; }
  const Enabler& enabler() const noexcept { return enabler_; }
  Enabler& enabler() noexcept { return enabler_; }
  canopen::NodeId node() const noexcept { return node_; }
  StreamMode mode() const noexcept { return mode_; }

 private:
  canopen::NodeId node_;
  StreamMode mode_;
  DriveUnits units_;
  CurrentFeedback current_;
  unsigned pdo_;
  EnablerConfig enabler_config_;
  Enabler enabler_;
  Feedback feedback_{};
  bool want_enabled_ = false;
  bool quick_stop_ = false;
  bool current_mean_ = false;
  bool homing_ = false, homing_start_ = false;
  std::int32_t last_target_ = 0;
  double max_step_ = 0.0;
  bool have_position_ = false;
  bool capture_hold_ = true;
  bool streaming_ = false;  // the last RPDO carried the setpoint
  std::int32_t hold_ = 0;
  unsigned cycles_since_sample_ = 0;  // make_rpdo calls since the last accepted TPDO
  // Rejected jumps that agree with each other: three in a row are a new origin (a drive that
  // rehomed or rebooted unseen), accepted and counted.
  unsigned agreeing_jumps_ = 0;
  std::int32_t jump_position_ = 0;
};

// Profile position (pp) new-setpoint handshake (CiA 402, 12.2): raise bit 4 with the target in
// 0x607A, hold it until the drive acknowledges (statusword bit 12), then lower it and wait for the
// acknowledgement to clear. Profile velocity (pv) takes 0x60FF without a handshake.
class NewSetpointHandshake {
 public:
  void request() noexcept { phase_ = Phase::kRaised; }
  // The mode-specific controlword bits for this cycle, given the drive's statusword.
  std::uint16_t step(std::uint16_t statusword) noexcept;
  bool busy() const noexcept { return phase_ != Phase::kIdle; }

 private:
  enum class Phase { kIdle, kRaised, kLowered };
  Phase phase_ = Phase::kIdle;
};

}  // namespace joule::drives
