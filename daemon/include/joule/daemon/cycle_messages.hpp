// SPDX-License-Identifier: Apache-2.0
#pragma once
// What the worker and the real-time cycle exchange: the axes' setup, the commands the worker
// sends (a lock-free queue), the events and trace samples that come back (queues) and the status
// the cycle publishes (triple-buffered). Plain data: nothing here runs.

#include <array>
#include <chrono>
#include <cstdint>
#include <limits>
#include <optional>
#include <string_view>

#include "joule/config/config.hpp"
#include "joule/daemon/energy_meter.hpp"
#include "joule/drives/cyclic_drive.hpp"
#include "joule/profiles/energy.hpp"
#include "joule/profiles/profile.hpp"

namespace joule::daemon {

inline constexpr std::size_t kMaxAxes = config::kMaxAxes;
using AxisMask = std::uint32_t;
static_assert(kMaxAxes <= 32);

// The cycle's view of an axis: filled from its configuration by axis_setup() (daemon.hpp), its
// defaults the configuration's own.
struct AxisSetup {
  canopen::NodeId node = 1;
  drives::StreamMode mode = drives::StreamMode::kCsp;
  drives::PdoLayout layout{};  // the PDOs the cycle's objects travel in
  drives::DriveUnits units{};
  drives::CurrentFeedback current_feedback = drives::CurrentFeedback::kCurrent;  // 0x6078, 0x6077 or none
  profiles::Motor motor{};        // r, K_M and gear for the energy integral
  double current_delay_s = 0.0;   // how long before the SYNC the drive samples its current
  bool current_mean = false;      // the second TPDO carries the current's period mean
  bool absolute_encoder = false;  // its position survives a reboot (else it must be confirmed)
  bool needs_homing = false;      // moves wait for a homing (after start-up and every reboot)
  std::chrono::milliseconds homing_timeout{30000};
  profiles::Limits motion{};  // v/a/j: the stop ramp keeps within them
  double position_min_rad = -1e300, position_max_rad = 1e300;
  double current_limit_a = 1e300;
  double position_tolerance_rad = config::AxisConfig{}.position_tolerance_rad;  // a move is complete within this
  double following_error_rad = config::AxisLimits{}.following_error_rad;        // reference minus actual: fault above
  std::chrono::milliseconds settle_timeout = config::AxisConfig{}.settle_timeout;
  std::chrono::milliseconds heartbeat_timeout = config::AxisConfig{}.heartbeat_timeout;
  // No trusted sample for this long while jouled drives the drive: its feedback is lost (0: ten
  // periods).
  std::chrono::milliseconds feedback_timeout{0};
  // The drive's quick stop (0x605A/0x6085 written at setup): a master-side fault of an enabled
  // axis whose feedback cannot be trusted commands it; without it, Disable Voltage.
  bool quick_stop = true;
  double quick_stop_deceleration_rad_s2 = 0.0;  // 0: unknown (the rest is then judged by the samples alone)
  double jog_acceleration_rad_s2 = 0.0;         // a velocity command's pace (0: half the acceleration limit)
  drives::EnablerConfig enabler{};
};

struct CycleSetup {
  std::chrono::nanoseconds period{std::chrono::milliseconds{10}};
  std::vector<AxisSetup> axes;
  // The master's own heartbeat (0x700 + node, state operational), which the drives consume.
  canopen::NodeId master_node = 0;  // 0: none
  std::chrono::milliseconds master_heartbeat{100};
  // true: the kernel produces the SYNC (canopen::KernelSync) and the cycle runs between SYNCs;
  // false: the cycle sends it, after its RPDOs.
  bool kernel_sync = false;
  std::uint8_t sync_counter = 0;  // SYNC counter overflow 2..240 (0x1019); 0: no counter
};

// kReplaced: a retarget (`replace`) took over the axis; the record holds what the move cost so far.
enum class MoveResult : std::uint8_t { kCompleted, kStopped, kFault, kReplaced };
std::string_view to_string(MoveResult result) noexcept;

// Why a move ended other than by completing, or why the cycle refused one.
enum class Reason : std::uint8_t {
  kNone,
  kStopCommand,
  kShutdown,
  kDisabled,
  kDriveFault,  // the drive went to Fault (its EMCY code is in the record)
  kHeartbeatLost,
  kFollowingError,
  kPositionLimit,
  kCurrentLimit,
  kOtherAxis,        // another axis of the machine faulted or was lost
  kNotEnabled,       // refused: an axis is not in Operation Enabled
  kBusy,             // refused: an axis is moving
  kLost,             // refused: an axis's heartbeat is lost
  kSetpointRange,    // a setpoint did not fit the drive's integer
  kFeedback,         // the drive's feedback failed its checks (the record's feedback_faults)
  kBusDown,          // the CAN interface is down or bus-off: nothing can be sent
  kOtherMaster,      // a SYNC or NMT command that jouled did not send
  kNotHomed,         // refused: the axis must be homed first
  kHomingError,      // the drive reported a homing error (statusword bit 13)
  kHomingTimeout,    // the homing took longer than homing.timeout_ms
  kOtherBus,         // a fault on another bus stopped the machine (stop_all_on_fault)
  kFeedbackLost,     // no trusted sample for feedback_timeout_ms while jouled drove the drive
  kTwoSources,       // two nodes answer on the drive's COB-ID
  kPositionJump,     // the position of a drive that applies torque jumped
  kReplaced,         // a retarget took the axis over
  kInfeasible,       // refused: a retarget cannot reach its target in time from the state it meets
  kVelocityTimeout,  // no velocity command came within the timeout: the axis ramped to rest
  kNotAcknowledged,  // PP: the drive did not acknowledge a new set-point (statusword bit 12)
};
// The faults after which the feedback cannot be trusted to steer a ramp: the drive brakes
// itself (Quick Stop) instead of jouled's stop ramp.
bool needs_quick_stop(Reason reason) noexcept;

// The bus as the cycle sees it: up, or why it is not.
enum class BusState : std::uint8_t { kUp, kDown, kBusOff };
std::string_view to_string(BusState state) noexcept;
std::string_view to_string(Reason reason) noexcept;

// What the worker asks of the cycle. A move carries every axis's profile, planned by the worker
// (profiles are values: fixed-size segments), and starts them all in the same cycle.
struct Command {
  // kHome: the worker has switched the axes' drives to homing mode; kHomeDone: back to the
  // streaming mode (ok: the switch succeeded).
  enum class Type : std::uint8_t {
    kMove,
    kStop,
    kEnable,
    kDisable,
    kFaultReset,
    kShutdown,
    kConfirmPosition,
    kHome,
    kHomeDone,
    kVelocity,  // velocity_rad_s per axis of `axes`, with the watchdog `timeout`
  };
  Type type = Type::kStop;
  std::uint32_t move_id = 0;
  AxisMask axes = 0;
  bool ok = true;  // kHomeDone: false when the mode could not be switched back (the axis stays unhomed)
  // kMove: the first cycle whose tick (its instant on the real-time grid) is at or after this
  // starts it; the epoch: the next cycle. A move over several buses gives each bus's cycle the
  // same instant, so that they start in the same period on a shared grid.
  std::chrono::steady_clock::time_point start_at{};
  std::array<profiles::Profile, kMaxAxes> profiles{};
  // kMove with replace: the axes that move are replanned by the cycle from their reference state
  // of the cycle it takes effect in (position, velocity and acceleration continuous), to these
  // targets in `duration_s` under these limits; every axis in the same cycle, or none (the move
  // is then refused with kInfeasible). Axes at rest start their planned profile as any move.
  bool replace = false;
  double duration_s = 0.0;
  std::array<double, kMaxAxes> target_rad{};
  std::array<profiles::Limits, kMaxAxes> limits{};
  // kVelocity: each axis changes to its velocity from its reference state (a jog: one record from
  // its start, under move_id, until it rests); no new command within `timeout`: it ramps to rest.
  std::array<double, kMaxAxes> velocity_rad_s{};
  std::chrono::milliseconds timeout{500};
};

// The energies, their error bounds and the feedback intervals integrated come from EnergySums
// (energy_meter.hpp); the rest is the move's.
struct MoveMeasurement : EnergySums {
  bool energy_measured = true;        // false: the drive streams neither current nor torque
  std::uint32_t feedback_faults = 0;  // TPDOs rejected during the move (its energy is then flagged)
  double peak_current_a = 0.0;
  double max_following_error_rad = 0.0;
  double start_position_rad = 0.0;
  double final_position_rad = 0.0;
  double elapsed_s = 0.0;  // from the first setpoint to the end, settling included
  bool settled = false;    // ended within the position tolerance
  // PP: from the SYNC the set-point went out with to the first sample that showed it reached
  // (statusword bit 10), to within a period; NaN where it did not (or not in PP).
  double drive_duration_s = std::numeric_limits<double>::quiet_NaN();
};

struct Event {
  enum class Type : std::uint8_t {
    kMoveFinished,   // axis, move_id, result, reason, measurement
    kMoveRefused,    // move_id, reason, axis (the first that refused)
    kEnabled,        // axis
    kEnableFailed,   // axis, failure
    kDriveFault,     // axis, error_code (0x603F or EMCY)
    kEmcy,           // axis, error_code, error_register
    kHeartbeatLost,  // axis
    kHeartbeatRecovered,
    kBooted,            // axis: the node sent a boot-up and must be configured again
    kFeedbackRejected,  // axis, feedback_fault (the last), count = how many so far
    kLeftEnabled,       // axis, statusword: a holding axis left Operation Enabled
    kPositionJump,      // axis: a new position origin (measurement.start/final_position_rad)
    kBusChanged,        // bus_state: the new one
    kOtherMaster,       // cob_id of the foreign SYNC or NMT, error_register = its first byte, count
    kHomingFinished,    // axis, result (completed: homed), reason, statusword, measurement.final_position_rad
    kHomingRefused,     // axis, reason
    kShutdownComplete,
    kEnabledJump,      // axis: the position of a powered drive jumped (measurement.start/final_position_rad): a fault
    kFeedbackLost,     // axis, count = the last sample's age in SYNC periods
    kTwoSources,       // axis, cob_id: the one two nodes answer on
    kGarbageState,     // axis, state = what one frame said, count = how many so far
    kQuickStop,        // axis, reason: jouled commanded Quick Stop
    kQuickStopRested,  // axis: the drive rests after its quick stop (Disable Operation from now on)
    kJogStarted,       // axis, move_id: a velocity command started a jog (its record ends with kMoveFinished)
  };
  Type type = Type::kMoveFinished;
  std::uint8_t bus = 0;  // the bus whose cycle sent it (set by Machine; a Cycle knows only its own)
  std::uint8_t axis = 0;
  std::uint32_t move_id = 0;
  MoveResult result = MoveResult::kCompleted;
  Reason reason = Reason::kNone;
  std::uint16_t error_code = 0;  // an EMCY's or 0x603F's error code (kDriveFault, kEmcy, kMoveFinished)
  std::uint8_t error_register = 0;
  std::uint16_t statusword = 0;
  std::uint16_t cob_id = 0;
  BusState bus_state = BusState::kUp;
  drives::FeedbackFault feedback_fault = drives::FeedbackFault::kNone;
  std::uint32_t count = 0;  // kEmcy: how many of this code since the last event; kFeedbackRejected: so far
  drives::State state = drives::State::kNotReadyToSwitchOn;
  drives::EnableFailure failure{};
  MoveMeasurement measurement{};
};

enum class Phase : std::uint8_t { kHolding, kMoving, kSettling, kStopping, kHoming };
std::string_view to_string(Phase phase) noexcept;

struct AxisStatus {
  drives::State state = drives::State::kNotReadyToSwitchOn;
  std::uint16_t statusword = 0;
  drives::EnableStatus enable = drives::EnableStatus::kIdle;
  std::uint8_t nmt_state = 0;  // the last NMT state heard (0: boot-up or nothing yet)
  bool nmt_heard = false;
  bool lost = false;              // heartbeat lost
  bool needs_setup = false;       // it booted again: the worker reconfigures it before it moves
  bool feedback_trusted = false;  // its samples agree (see drives/feedback_trust.hpp) and are not lost
  drives::Reaction quick_stop = drives::Reaction::kNone;  // jouled's quick stop: braking, or rested
  bool two_sources = false;                               // two nodes answer on its COB-ID (until a fault reset)
  bool position_unverified = false;  // an incremental encoder rebooted: moves wait for a confirmation
  bool homed = true;                 // false: it needs homing and has not been homed since its boot
  BusState bus = BusState::kUp;      // its bus's state
  Phase phase = Phase::kHolding;
  bool jogging = false;       // moving under velocity commands
  std::uint32_t move_id = 0;  // while moving, settling or stopping
  double position_rad = 0.0;
  double velocity_rad_s = 0.0;
  double current_a = 0.0;
  double reference_rad = 0.0;  // what the cycle commands (CSP target, or the CSV reference)
  double reference_velocity_rad_s = 0.0, reference_acceleration_rad_s2 = 0.0;  // and its derivatives
  std::uint16_t last_error_code = 0;
  std::uint64_t tpdos = 0;
  double copper_j = 0.0;  // since the daemon started
  double electrical_j = 0.0;
  double mechanical_j = 0.0;  // net: delivered less returned
  double electrical_noregen_j = 0.0;
  double mechanical_returned_j = 0.0;
  double electrical_returned_j = 0.0;
};

// The cycle's wake-up latency against its absolute deadline: 1 µs bins to 200 µs, 10 µs bins to
// 2 ms, 100 µs bins to 20 ms, then one bin for everything later.
struct LatencyHistogram {
  static constexpr std::size_t kBins = 200 + 180 + 180 + 1;
  std::array<std::uint32_t, kBins> counts{};
  std::uint64_t total = 0;
  std::int64_t sum_ns = 0;  // of the latencies (a negative one, an early wake-up, as 0)

  static std::size_t bin(std::int64_t ns) noexcept;
  static std::int64_t upper_ns(std::size_t bin) noexcept;  // the bin's upper edge (max for the last)
  void add(std::int64_t ns) noexcept;
  // The upper edge of the bin that holds the q-quantile (0 when empty).
  std::int64_t quantile_ns(double q) const noexcept;
};

enum class SyncSource : std::uint8_t { kUserSpace, kKernel };
std::string_view to_string(SyncSource source) noexcept;

struct CycleStats {
  std::uint64_t cycles = 0;
  std::uint64_t overruns = 0;         // cycles that started a whole period or more late
  std::uint64_t late_cycles = 0;      // kernel SYNC: RPDOs sent after the SYNC they were for
  std::uint64_t skipped_periods = 0;  // periods with no cycle at all (the thread was that late)
  std::int64_t worst_latency_ns = 0;
  std::int64_t last_latency_ns = 0;
  std::int64_t worst_work_ns = 0;  // time spent inside step()
  LatencyHistogram latency{};
  // Kernel SYNC: the steering of the kernel timer (sync_steering.hpp).
  std::uint64_t own_syncs = 0;     // jouled's SYNCs heard back
  std::int64_t sync_phase_ns = 0;  // the last SYNC against its slot on the grid
  std::int64_t sync_worst_phase_ns = 0;
  std::int64_t sync_interval_us = 0;  // the kernel timer's interval now
  std::int64_t sync_latency_estimate_ns = 0;
  std::uint64_t command_queue_full = 0;
  std::uint64_t event_queue_full = 0;  // events not queued: only reports (EMCY, rejected feedback), never an outcome
  std::uint64_t trace_dropped = 0;
  std::uint64_t send_errors = 0;
  std::uint64_t setpoint_range_errors = 0;
};

struct Status {
  std::uint64_t cycle = 0;
  std::uint8_t axis_count = 0;
  bool shutting_down = false;
  BusState bus = BusState::kUp;
  SyncSource sync_source = SyncSource::kUserSpace;
  canopen::BusStats bus_stats{};  // the cycle's socket, copied by the cycle (never read across threads)
  std::array<AxisStatus, kMaxAxes> axes{};
  CycleStats stats{};
};

// One row of the optional per-cycle trace.
struct TraceSample {
  std::uint64_t cycle = 0;
  std::uint8_t axis = 0;
  double reference_rad = 0.0;
  double setpoint = 0.0;  // rad (CSP) or rad/s (CSV) as sent
  double position_rad = 0.0;
  double velocity_rad_s = 0.0;
  double current_a = 0.0;
  std::uint16_t statusword = 0;
  std::uint64_t feedback = 0;   // the drive's samples accepted so far (one per SYNC): their index
  double current_mean_a = 0.0;  // the current's mean over the period this sample ends; NaN when not streamed
};

}  // namespace joule::daemon
