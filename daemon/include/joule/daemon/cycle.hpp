// SPDX-License-Identifier: Apache-2.0
#pragma once
// jouled's real-time cycle of one bus, one SYNC period per step(): take the drives' TPDOs,
// heartbeats and EMCYs and route them to their axes; step every axis (axis_controller.hpp: its
// move, stop ramp or hold, homing, the CiA 402 state machine, the energy integral, the checks);
// send the RPDOs, then SYNC and the master's heartbeat, as one batch. The cycle keeps the bus
// level (its state, SYNC and NMT ownership), the queues, the dispatch of commands, the fault
// policy across axes and the status it publishes.
// The worker thread talks to it only through lock-free queues and a triple-buffered status, so
// step() allocates nothing, never waits and never throws. It knows nothing of threads or clocks:
// the real-time thread (rt_thread.hpp) calls it, and so do the tests, with a virtual drive on a
// loopback bus, SYNC by SYNC.

#include <array>
#include <atomic>
#include <chrono>
#include <cstdint>
#include <optional>
#include <string_view>
#include <vector>

#include "joule/canopen/bus.hpp"
#include "joule/canopen/master.hpp"
#include "joule/config/config.hpp"
#include "joule/daemon/axis_controller.hpp"
#include "joule/daemon/bus_supervisor.hpp"
#include "joule/daemon/cycle_messages.hpp"
#include "joule/daemon/spsc_queue.hpp"

namespace joule::daemon {

class Cycle final : private canopen::MasterListener, private AxisPort {
 public:
  using TimePoint = std::chrono::steady_clock::time_point;

  // Setup: throws std::invalid_argument for a setup it cannot run (no axes, too many, bad units).
  Cycle(canopen::Bus& bus, const CycleSetup& setup, bool trace = false);

  // --- the real-time side
  // `tick` is the cycle's instant on the real-time grid (origin + k·period), which a move's
  // start_at is compared with; `now` when the cycle has no grid of its own.
  void step(TimePoint now, TimePoint tick) noexcept;
  void step(TimePoint now) noexcept { step(now, now); }
  // How often a fault stopped this bus's axes (a drive fault, a lost node, a limit, the bus
  // down or bus-off, another master; not what follows from the bus being down, such as its
  // nodes' heartbeats lost): Machine stops the other buses when it grows.
  std::uint64_t faults() const noexcept { return faults_; }
  // Another bus faulted: every moving or homing axis ramps down (Reason::kOtherBus).
  void stop_for_other_bus() noexcept;
  // The RT thread reports how late this cycle woke and how long step() took, whether it missed
  // the SYNC its RPDOs were for, and how many periods before it had no cycle.
  void record_timing(std::chrono::nanoseconds latency, std::chrono::nanoseconds work, bool late = false,
                     std::uint64_t skipped = 0) noexcept;
  // Kernel SYNC: jouled's own SYNCs heard on the cycle's socket (another master's are not
  // counted), and when the last came; the RT thread steers the kernel timer with them.
  struct OwnSync {
    std::uint64_t count = 0;
    canopen::Timestamp at{};
  };
  OwnSync own_sync() const noexcept { return {bus_.own_syncs(), bus_.last_own_sync()}; }
  void record_steering(std::int64_t phase_ns, std::int64_t worst_phase_ns, std::int64_t interval_us,
                       std::int64_t latency_estimate_ns) noexcept;
  bool kernel_sync() const noexcept { return kernel_sync_; }
  // Read by the worker and the RT thread, set by the cycle.
  bool shutdown_complete() const noexcept { return shutdown_complete_.load(std::memory_order_acquire); }

  // --- the worker side
  [[nodiscard]] bool submit(const Command& command) noexcept;
  bool can_submit() const noexcept { return !commands_.full(); }  // the next submit succeeds
  bool next_event(Event& out) noexcept { return events_.pop(out); }
  bool next_trace(TraceSample& out) noexcept { return trace_.pop(out); }
  // Worker: trace these axes every cycle as well (an identification run), whatever the config says.
  void sample_axes(AxisMask axes) noexcept { sample_axes_.store(axes, std::memory_order_release); }
  const Status& status() noexcept { return status_.read(); }
  // The worker sends an NMT command: the cycle hears it too, and must not take it for another
  // master's. Called before the send.
  void expect_own_nmt() noexcept { own_nmt_.fetch_add(1, std::memory_order_release); }
  // Before the cycle runs: the worker saw every node boot, so each is supervised from `now`.
  void assume_booted(TimePoint now) noexcept;

  std::chrono::nanoseconds period() const noexcept { return period_; }
  std::size_t axis_count() const noexcept { return axes_.size(); }
  // Real-time side, after step(): an axis's electrical energy since the last take (the supply it
  // shares), whether it moves (or homes), and the move it runs.
  AxisController::SupplyShare take_supply_share(std::size_t axis) noexcept { return axes_[axis].take_supply_share(); }
  bool axis_busy(std::size_t axis) const noexcept { return axes_[axis].phase() != Phase::kHolding; }
  std::uint32_t axis_move_id(std::size_t axis) const noexcept { return axes_[axis].move_id(); }

 private:
  void OnEmcy(const canopen::Emergency& emcy) noexcept override;
  void OnFrame(const canopen::ReceivedFrame& frame) noexcept override;
  void OnBoot(canopen::NodeId node) noexcept override;
  void OnHeartbeatLost(canopen::NodeId node) noexcept override;
  void OnHeartbeatRecovered(canopen::NodeId node) noexcept override;

  AxisController* axis_of(canopen::NodeId node) noexcept;
  void execute(const Command& command, TimePoint now) noexcept;
  void start_move(const Command& command) noexcept;
  // Emits kMoveRefused and is true when the move cannot start now: an axis is busy (moving, or in
  // the move that waits for its start; `to_wait`: any move waiting), not ready or not homed, or
  // the command names axes the cycle lacks.
  bool refuse_move(const Command& command, bool to_wait) noexcept;
  // A retarget: every axis planned from its state this cycle, then all taken over, or none.
  void replace_move(const Command& command) noexcept;
  void command_velocity(const Command& command, std::size_t axis) noexcept;
  // Refuses a move that waits for its start_at (a stop, a fault): kMoveRefused with `reason`.
  void cancel_pending(Reason reason, AxisMask axes) noexcept;
  // Every axis steps: its RPDO queued, its trace sample taken.
  void run_axes(TimePoint now) noexcept;
  void check_shutdown() noexcept;
  // AxisPort. Outcomes (a move's end, a fault, a refusal) are never dropped: they have the
  // queue's last quarter to themselves and a backlog behind it; reports (EMCY, rejected
  // feedback) go when there is room.
  void emit(const Event& event) noexcept override;
  // The fault policy across axes: the others ramp down, and Machine hears of it (faults()).
  void axis_faulted(std::size_t index, Reason reason) noexcept override;
  void flush_backlog() noexcept;
  // The bus supervisor's verdict on this cycle's sends, acted on.
  void update_bus_state() noexcept;
  void publish() noexcept;
  double dt() const noexcept;

  std::chrono::nanoseconds period_;
  canopen::Master master_;
  std::vector<AxisController> axes_;
  bool trace_enabled_;
  std::atomic<AxisMask> sample_axes_{0};
  SpscQueue<Command, 8> commands_;
  std::array<profiles::Profile, kMaxAxes> replans_{};  // a retarget's plans, before they take over
  std::array<double, kMaxAxes> replan_starts_{};
  Command pending_{};  // a move waiting for its start_at
  bool has_pending_ = false;
  TimePoint tick_{};
  std::uint64_t faults_ = 0;
  SpscQueue<Event, 256> events_;
  static constexpr std::size_t kReportRoom = 192;  // reports only below this many queued events
  std::array<Event, 64> backlog_{};                // outcomes waiting for room, in order
  std::size_t backlog_count_ = 0;
  std::uint32_t other_master_count_ = 0;  // foreign SYNC/NMT frames this cycle, one event for them
  Event other_master_{};
  SpscQueue<TraceSample, 8192> trace_;
  TripleBuffer<Status> status_;
  CycleStats stats_{};
  std::uint64_t cycle_ = 0;
  bool shutting_down_ = false;
  std::atomic<bool> shutdown_complete_{false};
  std::uint64_t shutdown_cycles_ = 0;
  TimePoint now_{};
  std::atomic<unsigned> own_nmt_{0};
  BusSupervisor bus_;  // every send of the cycle goes through it, as one batch at the end of step()
  bool kernel_sync_ = false;
};

}  // namespace joule::daemon
