// SPDX-License-Identifier: Apache-2.0
#pragma once
// One axis of the real-time cycle: it owns the axis's state and steps it once a cycle. In: the
// drive's frames (the cycle routes them by node), the commands for this axis and the cycle's
// instant. Out: the RPDO with this cycle's setpoint, events, and its faults. Its parts: the move
// and the stop ramp (profiles/stop_ramp.hpp), homing (axis_homing.cpp), the feedback and safety
// checks, and the energy account of its current feedback. It knows nothing of the bus, the
// queues or the other axes: its events and its faults go to an AxisPort (the cycle, whose
// policy across axes stops the others). Like the cycle it allocates nothing, never waits and
// never throws once built.

#include <algorithm>
#include <array>
#include <chrono>
#include <climits>
#include <cstddef>
#include <cstdint>
#include <limits>

#include "joule/canopen/frame.hpp"
#include "joule/daemon/cycle_messages.hpp"
#include "joule/daemon/energy_meter.hpp"
#include "joule/drives/cyclic_drive.hpp"
#include "joule/profiles/from_state.hpp"
#include "joule/profiles/profile.hpp"

namespace joule::daemon {

// Where an axis's outcomes go.
class AxisPort {
 public:
  virtual void emit(const Event& event) noexcept = 0;
  // The axis faulted (its own reaction is under way): the machine's policy for the other axes.
  virtual void axis_faulted(std::size_t index, Reason reason) noexcept = 0;

 protected:
  ~AxisPort() = default;
};

// What may start on an axis: kReplace is a move that may also take over a moving or settling axis.
enum class Activity : std::uint8_t { kMove, kHoming, kReplace };

// What one step of an axis is given by the cycle.
struct AxisTick {
  std::chrono::steady_clock::time_point now{};
  std::uint64_t cycle = 0;
  std::uint64_t syncs = 0;  // SYNCs so far: sent (user space) or heard back (kernel)
  bool shutting_down = false;
};

class AxisController {
 public:
  using TimePoint = std::chrono::steady_clock::time_point;

  // Throws std::invalid_argument for units the drive layer cannot use.
  AxisController(std::size_t index, const AxisSetup& setup, std::chrono::nanoseconds period, AxisPort& port);

  // --- from the bus
  // A frame of this axis's drive (true), taken and its sample's energy integrated; `syncs` as
  // in AxisTick.
  bool on_frame(const canopen::Frame& frame, TimePoint now, std::uint64_t syncs) noexcept;
  void on_emcy(std::uint16_t error_code, std::uint8_t error_register) noexcept;
  void on_boot() noexcept;
  void on_heartbeat_lost() noexcept;
  void on_heartbeat_recovered() noexcept;
  void on_sync() noexcept { drive_.on_sync(); }                  // jouled's SYNC: the drive may answer it
  void on_foreign_sync() noexcept { drive_.on_foreign_sync(); }  // it answers another's too
  void on_started() noexcept { drive_.started(); }               // jouled started the node (NMT)

  // --- commands
  // The one readiness check: why `what` cannot start on this axis now (kNone: it can).
  Reason not_ready(Activity what, bool shutting_down) const noexcept;
  // A move (checked with not_ready first) of `profile` from the reference.
  void start_move(std::uint32_t move_id, const profiles::Profile& profile) noexcept;
  // A retarget (checked with not_ready(kReplace) first): the least-copper plan (kOptimal) or the
  // s-curve (kSCurve) to `target_rad` (absolute, at rest) in `duration_s` from the reference state
  // this cycle would have without it, so that position, velocity and acceleration are continuous
  // where it takes over.
  // kInfeasible when the limits do not allow it from that state.
  Reason plan_replace(profiles::Kind kind, double target_rad, double duration_s, const profiles::Limits& limits,
                      profiles::Profile& out, double& start_rad) const noexcept;
  // The plan of plan_replace() takes over this cycle: a running move's record ends kReplaced.
  void replace_move(std::uint32_t move_id, const profiles::Profile& profile, double start_rad) noexcept;
  // A velocity command (checked with not_ready(kReplace) first): the least-copper, jerk-limited
  // change to `velocity_rad_s` from the reference state of this cycle, at the axis's jog pace,
  // then that velocity until the next command. A jog already running goes on under its own
  // record; a move is replaced; an axis at rest starts a jog under `move_id` (kJogStarted). No
  // command for `timeout_cycles`: it ramps to rest and the record ends kVelocityTimeout. It
  // brakes in time to rest inside its position limits. kInfeasible: no change within the limits.
  Reason command_velocity(std::uint32_t move_id, double velocity_rad_s, std::uint64_t timeout_cycles) noexcept;
  bool jogging() const noexcept { return s_.jogging; }
  // Homing: refused with kHomingRefused when not ready; else the drive homes itself.
  void start_homing(bool shutting_down) noexcept;
  // The worker switched the mode back after a homing (ok: the homing gave a reference).
  void home_done(bool ok) noexcept;
  // Enable (or fault reset): refused with kEnableFailed while a quick stop brakes or two nodes answer.
  void enable(TimePoint now) noexcept;
  // Disable once at rest; a move or homing in progress ramps down with `reason` first.
  void disable(Reason reason) noexcept;
  void confirm_position() noexcept { s_.position_unverified = false; }
  // Ramp down to rest (a homing ends the drive's own), the move's record with `result` and `reason`.
  void stop(MoveResult result, Reason reason) noexcept;
  // This axis faults: its reaction (quick stop, ramp or the move's end), then the port's policy.
  void fault(Reason reason, std::uint16_t code) noexcept;
  // The move or homing ends now (the bus went down): its record, no ramp.
  void end_move(MoveResult result, Reason reason) noexcept { finish_move(result, reason); }

  // --- the step: this cycle's RPDO (what making it found is returned: a setpoint out of range
  // faults the move, and the cycle counts it).
  drives::CycleResult step(const AxisTick& tick, canopen::Frame& rpdo) noexcept;

  // --- what it shows
  canopen::NodeId node() const noexcept { return s_.setup.node; }
  Phase phase() const noexcept { return s_.phase; }
  std::uint32_t move_id() const noexcept { return s_.move_id; }
  // The electrical energy measured since the last take (this cycle's feedback intervals) and its
  // bound, for the supply the axis shares (Machine's SupplyMeter); taking it resets it.
  struct SupplyShare {
    double electrical_j = 0.0, uncertainty_j = 0.0;
  };
  SupplyShare take_supply_share() noexcept {
    const SupplyShare out = s_.supply;
    s_.supply = {};
    return out;
  }
  // Enabled and heard: shutdown waits for it to leave Operation Enabled.
  bool enabled_and_heard() const noexcept;
  void publish(AxisStatus& out) const noexcept;
  bool profile_position() const noexcept { return s_.setup.mode == drives::StreamMode::kPp; }
  TraceSample trace(std::uint64_t cycle) const noexcept;
  const drives::CyclicDrive& drive() const noexcept { return drive_; }

 private:
  // Homing (Phase::kHoming): one cycle with bit 4 low, then high until the drive reports its
  // end; after a timeout or a stop, low again until it rests; then done, until home_done().
  enum class HomingStep : std::uint8_t { kEdge, kRunning, kEnding, kDone };
  // EMCYs of this cycle, coalesced per code: one event each, with its count.
  struct EmcyTally {
    std::uint16_t code = 0;
    std::uint8_t error_register = 0;
    std::uint32_t count = 0;
  };
  // The reference positions of the last cycles, for the following error of a sample that may be
  // late: a drive starved or batched answers SYNCs many periods after they went out.
  class RefHistory {
   public:
    static constexpr std::size_t kSize = 64;
    void push(double rad) noexcept {
      head_ = (head_ + 1) % kSize;
      v_[head_] = rad;
    }
    void fill(double rad) noexcept { v_.fill(rad); }
    // How far `rad` lies outside the span of the references from `from` to `to` cycles ago.
    double distance(double rad, std::size_t from, std::size_t to) const noexcept {
      to = std::min(to, kSize - 1);
      double lo = at(from), hi = lo;
      for (std::size_t k = from + 1; k <= to; ++k) {
        lo = std::min(lo, at(k));
        hi = std::max(hi, at(k));
      }
      return rad < lo ? lo - rad : (rad > hi ? rad - hi : 0.0);
    }

   private:
    double at(std::size_t ago) const noexcept { return v_[(head_ + kSize - ago % kSize) % kSize]; }
    std::array<double, kSize> v_{};
    std::size_t head_ = 0;
  };
  // The axis's state, in the groups its parts use.
  struct State {
    AxisSetup setup;
    Phase phase = Phase::kHolding;
    // the drive's condition
    bool lost = false;
    bool needs_setup = false;
    bool faulted = false;
    bool disable_after_stop = false;
    drives::EnableStatus last_enable = drives::EnableStatus::kIdle;
    std::uint16_t last_error_code = 0;
    bool was_controllable = false;
    bool boot_report = false;  // compare the first sample after a boot-up with the last before
    bool position_unverified = false;
    bool homed = true;
    // the samples
    std::uint64_t seen_tpdos = 0;  // the sample the last cycle saw
    std::uint64_t cycles_since_sample = 0;
    unsigned current_over = 0;
    std::uint64_t rejected_seen = 0;  // feedback.rejected already reported
    std::uint64_t jumps_seen = 0;     // feedback.position_jumps already reported
    std::uint64_t enabled_jumps_seen = 0, garbage_seen = 0, second_source_seen = 0, losses_seen = 0;
    bool two_sources = false;    // latched until a fault reset: nothing follows either source
    double last_good_rad = 0.0;  // the last accepted position, for a jump's report
    std::array<EmcyTally, 4> emcy{};
    std::size_t emcy_codes = 0;
    // the quick stop
    bool catching = false;  // ramping a motor that turned when it was enabled (no move)
    drives::Reaction last_reaction = drives::Reaction::kNone;
    unsigned rest_samples = 0;  // trusted samples at rest during a quick stop
    std::uint64_t quick_stop_cycles = 0;
    // the reference (rad, rad/s, rad/s²): what the axis should do this cycle
    double ref_position = 0.0, ref_velocity = 0.0, ref_acceleration = 0.0;
    RefHistory ref_history{};             // reference positions of the last cycles, for following error
    std::array<double, 4> acc_history{};  // reference accelerations of the last cycles, for the energy bound
    double setpoint = 0.0;                // what the last RPDO carried (rad, or rad/s in CSV)
    // the move
    std::uint32_t move_id = 0;
    profiles::Profile profile{};
    double start_rad = 0.0;
    std::uint64_t move_cycle = 0;  // cycles since the move started
    std::uint64_t settle_cycles = 0;
    unsigned rest_cycles = 0;  // consecutive samples at rest within the tolerance
    // PP: the target the drive's generator was given (the move's end, or where a stop rests),
    // and the acknowledgements counted when it went out (the drive has taken it once they rise).
    double pp_target_rad = 0.0;
    std::uint64_t pp_acks_before = 0;
    std::uint32_t ack_timeout_cycles = 10;
    MoveResult pending_result = MoveResult::kStopped;
    Reason pending_reason = Reason::kNone;
    MoveMeasurement m{};
    double stop_acceleration = 0.0;
    double stop_jerk =
        std::numeric_limits<double>::infinity();  // the stop ramp's jerk (infinite: none); PP: the drive's own
    std::uint64_t profile_cycle = 0;              // the move_cycle the profile started at (a jog replans mid-record)
    // a jog
    bool jogging = false, jog_timed_out = false;
    double jog_velocity = 0.0;
    std::uint64_t jog_cycles_left = 0;
    std::uint64_t jog_command_cycle = 0;  // the move_cycle of the last velocity command
    // homing
    HomingStep homing_step = HomingStep::kDone;
    std::uint64_t homing_edge_tpdos = 0;  // the samples when bit 4 first went out high
    bool homing_progress = false;         // the drive has shown it is homing
    std::uint64_t homing_ending_cycles = 0;
    // the energy account
    std::uint64_t last_tpdos = 0;   // the sample the energy integral took last
    std::uint64_t sample_sync = 0;  // the SYNC the energy integral's last sample answered
    // What the drive owes for good (answers lost, not late): the fewest SYNCs it owed at a sample
    // over the last window of kOwedWindow samples.
    unsigned owed_floor = 0, owed_low = UINT_MAX, owed_samples = 0;
    EnergyMeter meter{};
    EnergySums total{};  // since the daemon started
    // What the intervals of negative mechanical and electrical energy returned (a lowered load,
    // braking), so that the energy delivered and the energy returned are both non-decreasing.
    double mechanical_returned_j = 0.0, electrical_returned_j = 0.0;
    SupplyShare supply{};  // since the last take_supply_share()
  };
  static constexpr unsigned kOwedWindow = 16;  // samples over which a drive's lost answers show

  void emit(Event& e) noexcept;  // with this axis's index
  void flush_emcy() noexcept;
  void check_feedback() noexcept;
  void report_position_jump() noexcept;
  void run_quick_stop() noexcept;
  void integrate_energy(std::uint64_t syncs) noexcept;
  // The drive's state machine: faults, leaving Operation Enabled, coming back under control.
  bool track_state() noexcept;
  void report_enable() noexcept;
  void advance_reference() noexcept;
  void check_limits() noexcept;
  void check_settled() noexcept;
  void hand_to_drive(double target_rad) noexcept;
  void run_profile_position() noexcept;
  double csv_setpoint() const noexcept;
  void catch_motion() noexcept;
  void finish_move(MoveResult result, Reason reason) noexcept;
  void begin_move(std::uint32_t move_id, const profiles::Profile& profile, double start_rad) noexcept;
  // The reference this cycle would have without a new command (position, and velocity and acceleration).
  double upcoming_reference(profiles::MotionState& state) const noexcept;
  void run_jog() noexcept;
  double jog_pace() const noexcept;
  void run_homing(bool shutting_down) noexcept;
  void end_homing(MoveResult result, Reason reason) noexcept;
  double dt() const noexcept { return period_s_; }

  std::size_t index_;
  double period_s_;
  AxisPort& port_;
  drives::CyclicDrive drive_;
  State s_;
};

}  // namespace joule::daemon
