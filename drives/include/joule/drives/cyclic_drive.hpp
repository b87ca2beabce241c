// SPDX-License-Identifier: Apache-2.0
#pragma once
// The master side of one CiA 402 drive in cyclic synchronous position (CSP) or velocity (CSV)
// mode, SYNC by SYNC: it decodes the drive's TPDOs into SI feedback, runs the enabler, and
// builds the RPDO with the controlword and this cycle's target. Allocation-free and noexcept:
// the real-time cycle calls it directly. The PDO layout is the one drive setup configured.

#include <algorithm>
#include <chrono>
#include <cstdint>
#include <string_view>

#include "joule/canopen/cia301.hpp"
#include "joule/canopen/frame.hpp"
#include "joule/drives/enabler.hpp"
#include "joule/drives/feedback_trust.hpp"
#include "joule/drives/setup.hpp"
#include "joule/drives/units.hpp"

namespace joule::drives {

// Why a TPDO was not used.
enum class FeedbackFault : std::uint8_t {
  kNone,
  kLength,            // shorter or longer than the configured mapping
  kStatusword,        // a pattern CiA 402 does not define
  kPositionJump,      // further than the axis can move in the time since the last trusted sample
  kUnconfirmedState,  // a state from one frame that the next samples contradicted: garbage
  kExtraTpdo,         // more TPDOs than SYNCs: a second node sends on this COB-ID
  kPoweredAfterBoot,  // Operation Enabled after a boot-up before jouled enabled it: a second node
  kUnpaired,          // a second TPDO without the first of its SYNC
  kVelocity,          // a velocity above what the axis can do
  kBeforeStart,       // a TPDO after a boot-up before jouled started the node: a second node
};
std::string_view to_string(FeedbackFault fault) noexcept;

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
  std::uint64_t tpdos = 0;        // trusted since start
  std::uint64_t fresh_tpdos = 0;  // trusted since the last reset (a boot-up)
  std::uint64_t mean_tpdos = 0;   // second TPDOs that carried the mean current
  std::chrono::steady_clock::time_point stamp{};
  // Feedback that failed its checks: counted, never used (the last trusted values stay).
  std::uint64_t rejected = 0;
  std::uint64_t pending = 0;  // samples not yet confirmed (a new state, or trust being established)
  FeedbackFault last_fault = FeedbackFault::kNone;
  std::uint64_t position_jumps = 0;  // a new origin taken (power stage off or homing: see FeedbackTrust)
  std::uint64_t enabled_jumps = 0;   // a jump of a drive that applies torque: a fault
  std::uint64_t garbage_states = 0;  // single-frame states the next samples contradicted
  std::uint64_t second_source = 0;   // evidence of two nodes on the COB-ID (extra TPDOs, alternation, boot)
  std::uint64_t losses = 0;          // feedback lost while jouled drove the drive
};

enum class CycleResult : std::uint8_t {
  kOk,
  kNoFeedback,          // no trusted TPDO yet: the target follows nothing, the drive is held disabled
  kSetpointOutOfRange,  // the setpoint does not fit the drive's integer; the last target is kept
  kNotEnabled,          // the drive is not in Operation Enabled: the target holds the last trusted position
};

// jouled's own reaction to a fault of the master's side (CiA 402): Quick Stop, so that the
// drive brakes on its own encoder at 0x6085, until it rests; then Disable Operation.
enum class Reaction : std::uint8_t { kNone, kQuickStop, kRested };

// Profile position (pp) new-setpoint handshake (CiA 402, 12.2): raise bit 4 with the target in
// 0x607A, hold it until the drive acknowledges (statusword bit 12), then lower it and wait for the
// acknowledgement to clear. A request while bit 4 is high, or the last acknowledgement still is,
// gets its own edge once that has cleared (the drive takes a set-point on the edge only). Profile velocity (pv) takes
// 0x60FF without a handshake.
class NewSetpointHandshake {
 public:
  void request() noexcept;
  // The drive left Operation Enabled (or jouled stopped driving it): nothing pending.
  void cancel() noexcept {
    phase_ = Phase::kIdle;
    again_ = false;
  }
  // The mode-specific controlword bits for this cycle, given the drive's statusword.
  std::uint16_t step(std::uint16_t statusword) noexcept;
  bool busy() const noexcept { return phase_ != Phase::kIdle; }
  // Raised (or about to be) and not yet acknowledged; for how many cycles it has been raised.
  bool waiting() const noexcept { return phase_ == Phase::kRaised || again_; }
  std::uint32_t raised_cycles() const noexcept { return raised_cycles_; }
  std::uint64_t acknowledged() const noexcept { return acknowledged_; }  // set-points acknowledged so far

 private:
  enum class Phase { kIdle, kRaised, kLowered };
  Phase phase_ = Phase::kIdle;
  bool again_ = false;
  std::uint32_t raised_cycles_ = 0;
  std::uint64_t acknowledged_ = 0;
};

class CyclicDrive {
 public:
  using TimePoint = std::chrono::steady_clock::time_point;

  CyclicDrive(canopen::NodeId node, StreamMode mode, const DriveUnits& units, CurrentFeedback current,
              const PdoLayout& layout = {}, const EnablerConfig& enabler = {}) noexcept;

  // The drive's TPDOs; true when the frame was one of them.
  bool on_frame(const canopen::Frame& frame, TimePoint now) noexcept;
  // A SYNC went out (or was heard): the drive may answer it with one TPDO each, and the
  // feedback is a period older.
  void on_sync() noexcept;
  // Another master's SYNC: the drive answers it too (its TPDO is not a second source).
  void on_foreign_sync() noexcept { sync_credit_ = std::min(sync_credit_ + 1, max_credit()); }
  // SYNCs the drive has not answered yet: answers it still owes (late, or never to come).
  unsigned unanswered_syncs() const noexcept { return sync_credit_; }

  void enable(TimePoint now) noexcept {
    want_enabled_ = true;
    halt_ = false;
    capture_hold_ = true;
    reaction_ = Reaction::kNone;
    enable_sent_ = true;  // an enable of jouled's: the drive may be powered from now on
    enabler_.start(now);
  }
  // Towards Switch On Disabled; a quick stop in progress finishes first (no coasting).
  void disable() noexcept { want_enabled_ = false; }
  // Quick Stop now (the drive brakes on its own ramp), or Disable Voltage for a drive without it.
  void quick_stop() noexcept {
    if (reaction_ == Reaction::kNone) reaction_ = Reaction::kQuickStop;
  }
  // The master saw the drive rest after its quick stop: Disable Operation from now on.
  void quick_stop_rested() noexcept {
    if (reaction_ == Reaction::kQuickStop) reaction_ = Reaction::kRested;
  }
  Reaction reaction() const noexcept { return reaction_; }
  // false: the drive has no quick stop (0x605A/0x6085 missing): a fault disables its voltage.
  void set_quick_stop_supported(bool supported) noexcept { quick_stop_supported_ = supported; }
  // Homing mode (the worker switched 0x6060 to 6): the controlword carries bit 4 "homing operation
  // start" while `start`, the target follows the last trusted position (the drive ignores it; it is
  // where CSP resumes), and agreeing jumps of the position are the drive's new origin.
  // Leaving it, the hold is captured from the next trusted sample.
  void set_homing(bool homing, bool start) noexcept {
    if (homing_ && !homing) capture_hold_ = true;
    homing_ = homing;
    homing_start_ = homing && start;
    trust_.set_homing(homing);
  }
  bool homing() const noexcept { return homing_; }
  // The second TPDO carries the mean current after the velocity (setup maps it).
  void stream_current_mean(bool on) noexcept { current_mean_ = on; }
  // The SYNC period: without a velocity TPDO the velocity is the position's change over it.
  void set_period_s(double period_s) noexcept { period_s_ = period_s; }
  // The largest position change per SYNC period a real sample can show (from the velocity
  // limit); 0 turns the check off. `max_velocity_units`: the same for the velocity feedback.
  void set_max_step(double increments_per_period) noexcept { trust_.set_max_step(increments_per_period); }
  void set_max_velocity(double drive_units) noexcept { max_velocity_units_ = drive_units; }
  // SYNC periods without a trusted sample after which the feedback of a drive jouled drives is
  // lost (0: never).
  void set_feedback_timeout(unsigned periods) noexcept { timeout_periods_ = periods; }
  // A motor that two agreeing sample steps show turning faster than this (increments per
  // period; 0: not checked) is enabled into its motion, not stopped dead on the hold: the
  // target moves on with it (CSP) or is its velocity (CSV) until the master streams, and the
  // master ramps it down from there (coast_step()). `period_s` converts it for CSV.
  void set_turning_step(double increments_per_period, double period_s) noexcept {
    turning_step_ = increments_per_period;
    period_s_ = period_s;
  }
  const PdoLayout& layout() const noexcept { return layout_; }
  // The step the motor turned at when it was enabled, until the master streams (0: at rest).
  double coast_step() const noexcept { return coast_step_; }
  // The node booted again: forget its statusword, position and enabler; enabling waits for
  // fresh TPDOs that confirm each other. A booted node sends no PDO until it is started: one
  // that comes before started() is another node's.
  void reset() noexcept;
  void started() noexcept { awaiting_start_ = false; }
  // The CSP target while the drive does not follow the setpoint: its position from the last
  // trusted sample while it does not follow (so that enabling does not make it jump), the last
  // target sent once it did. Never a sample that was not trusted.
  std::int32_t hold_increments() const noexcept { return hold_; }
  bool hold_captured() const noexcept { return !capture_hold_ && have_position_; }
  // The feedback is trusted and not lost: what the master may act on.
  bool trusted() const noexcept { return trust_.established() && !lost_; }
  unsigned feedback_age_periods() const noexcept { return trust_.age_periods(); }
  unsigned lost_age_periods() const noexcept { return lost_age_; }  // the age at the last loss
  // No sign of a second node on the COB-ID for long enough to trust one source again.
  bool single_source() const noexcept { return quiet_ >= kQuietPeriods; }
  const FeedbackTrust& trust() const noexcept { return trust_; }
  // The velocity two agreeing, consecutive trusted samples show (increments per period; 0 when
  // they do not agree or are not consecutive).
  double agreed_step() const noexcept;

  // The RPDO for this cycle. `setpoint` is rad (CSP) or rad/s (CSV). While the drive is not
  // enabled a CSP target is the last trusted position (no jump on enable) and a CSV target is zero.
  // `follow`: the master has the axis under control this cycle; when it has not, the drive
  // holds whatever this layer would allow.
  CycleResult make_rpdo(double setpoint, bool follow, TimePoint now, canopen::Frame& out) noexcept;
  CycleResult make_rpdo(double setpoint, TimePoint now, canopen::Frame& out) noexcept {
    return make_rpdo(setpoint, true, now, out);
  }

  // Profile position: the target of the RPDOs from this cycle on is a new set-point (bit 4's edge).
  void new_setpoint() noexcept {
    if (mode_ == StreamMode::kPp) setpoint_.request();
  }
  const NewSetpointHandshake& setpoint_handshake() const noexcept { return setpoint_; }
  // Profile position: Halt (bit 8): the drive brakes at its deceleration and rests; it stays set
  // until the next new set-point (which takes it off in the same RPDO) or an enable.
  void halt() noexcept { halt_ = mode_ == StreamMode::kPp; }
  bool halted() const noexcept { return halt_; }

  const Feedback& feedback() const noexcept { return feedback_; }
  const Enabler& enabler() const noexcept { return enabler_; }
  Enabler& enabler() noexcept { return enabler_; }
  canopen::NodeId node() const noexcept { return node_; }
  StreamMode mode() const noexcept { return mode_; }

 private:
  bool reject(FeedbackFault why) noexcept;
  void apply(const canopen::Frame& f, std::uint16_t sw, State state, std::int32_t position, TimePoint now) noexcept;
  std::uint16_t controlword(TimePoint now) noexcept;
  std::uint16_t state_command(TimePoint now) noexcept;  // the controlword before the mode's bits

  canopen::NodeId node_;
  StreamMode mode_;
  DriveUnits units_;
  CurrentFeedback current_;
  PdoLayout layout_;
  EnablerConfig enabler_config_;
  Enabler enabler_;
  FeedbackTrust trust_{};
  Feedback feedback_{};
  NewSetpointHandshake setpoint_{};
  bool halt_ = false;
  bool want_enabled_ = false;
  Reaction reaction_ = Reaction::kNone;
  bool quick_stop_supported_ = true;
  bool current_mean_ = false;
  bool homing_ = false, homing_start_ = false;
  std::int32_t last_target_ = 0;
  bool have_position_ = false;
  bool capture_hold_ = true;
  bool streaming_ = false;  // the last RPDO carried the setpoint
  std::int32_t hold_ = 0;
  double max_velocity_units_ = 0.0;
  double turning_step_ = 0.0;
  double period_s_ = 0.0;
  double coast_step_ = 0.0;
  unsigned timeout_periods_ = 0;
  bool lost_ = false;
  unsigned lost_age_ = 0;
  // One TPDO a SYNC: a TPDO beyond the SYNCs that asked for it is a second source. A drive
  // may answer SYNCs late, all at once (a starved emulator, a USB adapter's batches), as late
  // as its feedback timeout allows and at least 16 periods; the credit covers that.
  static constexpr unsigned kMinSyncCredit = 16;
  unsigned max_credit() const noexcept { return std::max(kMinSyncCredit, timeout_periods_); }
  unsigned sync_credit_ = 0;
  // Extra TPDOs add to a score that every SYNC lowers by one: a node that answers every SYNC
  // beside the drive (or a burst) reaches the threshold within a few periods; one stray frame
  // (a host that delayed a SYNC's answer past its credit) is dropped and forgotten.
  static constexpr unsigned kExtraScore = 8, kExtraThreshold = 3 * kExtraScore;
  unsigned extra_score_ = 0;
  enum class Pair : std::uint8_t { kNone, kTrusted, kUntrusted };
  Pair pair_ = Pair::kNone;  // the first TPDO of this SYNC, for its second
  // After a boot-up the drive is not powered until jouled enables it.
  bool enable_sent_ = true;
  bool awaiting_start_ = false;
  // Periods since the last sign of a second source: until there have been this many, no sample
  // is trusted (which of the two is the drive is unknowable while both answer).
  static constexpr unsigned kQuietPeriods = 25;
  unsigned quiet_ = kQuietPeriods;
  void second_source() noexcept;
};

}  // namespace joule::drives
