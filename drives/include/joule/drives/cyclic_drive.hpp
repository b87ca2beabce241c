#pragma once
// The master side of one CiA 402 drive in cyclic synchronous position (CSP) or velocity (CSV)
// mode, SYNC by SYNC: it decodes the drive's TPDOs into SI feedback, runs the enabler, and
// builds the RPDO with the controlword and this cycle's target. Allocation-free and noexcept:
// the real-time cycle calls it directly. The PDO layout is the one drive setup configured.

#include <chrono>
#include <cstdint>

#include "joule/canopen/cia301.hpp"
#include "joule/canopen/frame.hpp"
#include "joule/drives/enabler.hpp"
#include "joule/drives/setup.hpp"
#include "joule/drives/units.hpp"

namespace joule::drives {

struct Feedback {
  std::uint16_t statusword = 0;
  State state = State::kNotReadyToSwitchOn;
  std::int32_t position_increments = 0;
  std::int32_t velocity_units = 0;
  std::int16_t current_per_mille = 0;  // 0x6078, or 0x6077 (torque) when the drive has no current object
  double position_rad = 0.0;
  double velocity_rad_s = 0.0;
  double current_a = 0.0;              // from 0x6078; NaN when only torque is streamed
  double torque_nm = 0.0;              // from 0x6077 when streamed
  double current_mean_a = 0.0;         // the current's mean over the last SYNC period, where streamed
  std::uint64_t tpdos = 0;             // received since start
  std::uint64_t mean_tpdos = 0;        // second TPDOs that carried the mean current
  std::chrono::steady_clock::time_point stamp{};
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

  CyclicDrive(canopen::NodeId node, StreamMode mode, const DriveUnits& units, bool current_actual, unsigned pdo = 1,
              const EnablerConfig& enabler = {}) noexcept;

  // The drive's TPDOs; true when the frame was one of them.
  bool on_frame(const canopen::Frame& frame, TimePoint now) noexcept;

  void enable(TimePoint now) noexcept {
    want_enabled_ = true;
    enabler_.start(now);
  }
  void disable() noexcept {
    want_enabled_ = false;
    quick_stop_ = false;
  }
  void quick_stop() noexcept { quick_stop_ = true; }
  // The second TPDO carries the mean current after the velocity (setup maps it).
  void stream_current_mean(bool on) noexcept { current_mean_ = on; }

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
  bool current_actual_;
  unsigned pdo_;
  Enabler enabler_;
  Feedback feedback_{};
  bool want_enabled_ = false;
  bool quick_stop_ = false;
  bool current_mean_ = false;
  std::int32_t last_target_ = 0;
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
