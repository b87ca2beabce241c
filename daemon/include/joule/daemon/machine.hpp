// SPDX-License-Identifier: Apache-2.0
#pragma once
// Every bus's cycle as one machine. The worker addresses axes by their index in the
// configuration: a command over axes on several buses reaches each bus's cycle (all or none), and
// the events, traces and status come back in the same indices. The real-time thread steps each
// bus's cycle through it; a fault on one bus (Cycle::faults) stops the other buses' axes with a
// ramp in the same thread, at once, when stop_all_on_fault is set.

#include <array>
#include <chrono>
#include <cstddef>
#include <memory>
#include <vector>

#include "joule/daemon/cycle.hpp"
#include "joule/daemon/ports.hpp"
#include "joule/daemon/supply_meter.hpp"

namespace joule::daemon {

class Machine final : public CommandSink, public StatusView, public SampleControl {
 public:
  using TimePoint = Cycle::TimePoint;

  // cycles[b] runs bus b; axes[b][j] is the configuration's index of its axis j. Throws
  // std::invalid_argument for an index used twice or out of range, or a count that differs from
  // the cycle's.
  Machine(std::vector<std::unique_ptr<Cycle>> cycles, const std::vector<std::vector<std::size_t>>& axes,
          bool stop_all_on_fault);

  std::size_t bus_count() const noexcept { return buses_.size(); }
  std::size_t axis_count() const noexcept { return axis_count_; }
  std::size_t bus_of(std::size_t axis) const noexcept { return bus_of_[axis]; }
  // The axes of bus `bus` as a mask over the configuration's indices.
  AxisMask bus_axes(std::size_t bus) const noexcept { return buses_[bus].mask; }
  Cycle& cycle(std::size_t bus) noexcept { return *buses_[bus].cycle; }

  // --- the real-time side
  // Steps bus `bus`'s cycle; when it faulted, the other buses' axes ramp down.
  void step(std::size_t bus, TimePoint now, TimePoint tick) noexcept;
  bool shutdown_complete() const noexcept;

  // --- the worker side
  // Every bus the command names gets its part; false (nothing sent) when a queue is full.
  [[nodiscard]] bool submit(const Command& command) noexcept override;
  bool next_event(Event& out) noexcept;  // round robin over the buses; axis in configuration order
  bool next_trace(TraceSample& out) noexcept;
  void sample_axes(AxisMask axes) noexcept override;
  // Every axis in configuration order; the bus figures are the worst over the buses (bus state),
  // their sums (counters) or their minimum (cycles: every bus must make progress).
  const Status& status() noexcept override;
  // A bus's own, as of the last status(): Machine's copy, so that it stays whole while the cycle
  // publishes (a reference into the cycle's triple buffer would be handed back to the writer by
  // the next status()).
  const Status& bus_status(std::size_t bus) const noexcept { return *buses_[bus].last; }
  void assume_booted(TimePoint now) noexcept;

  // --- shared supplies (config dc_buses), set up before the real-time thread runs: each its
  // axes (configuration indices) and efficiencies. Metered each period of its first axis's bus.
  struct SupplySetup {
    std::vector<std::size_t> axes;
    double regen_efficiency = 1.0, motoring_efficiency = 1.0;
    bool brake_resistor = false;
  };
  void set_supplies(const std::vector<SupplySetup>& supplies);  // throws std::invalid_argument
  // Worker: the supplies' totals as of now (a copy), and their busy periods as they end.
  const SupplyStatus& supply_status() noexcept;
  bool next_supply_window(SupplyWindow& out) noexcept { return windows_.pop(out); }

 private:
  struct Bus {
    std::unique_ptr<Cycle> cycle;
    std::vector<std::size_t> axes;  // configuration index per local axis
    AxisMask mask = 0;
    std::uint64_t faults_seen = 0;
    std::unique_ptr<Status> last;  // a copy of the cycle's, as of the last status()
  };
  AxisMask local_mask(const Bus& b, AxisMask global) const noexcept;
  // The next of the buses' queued items, each bus in turn from `turn`; its axis in configuration
  // order, `bus` the one it came from.
  template <typename T, typename Pop>
  bool take(std::size_t& turn, T& out, std::size_t& bus, Pop pop) noexcept {
    for (std::size_t n = 0; n < buses_.size(); ++n) {
      bus = turn;
      turn = (turn + 1) % buses_.size();
      const Bus& b = buses_[bus];
      if (!pop(*b.cycle, out)) continue;
      if (out.axis < b.axes.size()) out.axis = static_cast<std::uint8_t>(b.axes[out.axis]);
      return true;
    }
    return false;
  }

  void meter_supplies(std::size_t bus) noexcept;
  // A member's energies held back so that they line up with the anchor's: each axis's feedback
  // is a period of its own bus late, so a faster bus's are delayed by the difference.
  struct Delay {
    std::array<AxisController::SupplyShare, 16> ring{};
    std::size_t length = 0, head = 0;
  };
  struct Supply {
    SupplyMeter meter;
    std::vector<std::pair<std::size_t, std::size_t>> members;  // (bus, local axis)
    std::vector<Delay> delays;                                 // per member
    std::size_t anchor = 0;                                    // the bus whose period settles it
  };
  std::vector<Supply> supplies_;
  TripleBuffer<SupplyStatus> supply_status_;
  SupplyStatus supply_copy_{};
  SpscQueue<SupplyWindow, 64> windows_;
  std::uint64_t windows_dropped_ = 0;

  std::vector<Bus> buses_;
  std::array<std::size_t, kMaxAxes> bus_of_{};  // per axis in configuration order
  std::size_t axis_count_ = 0;
  bool stop_all_on_fault_;
  std::size_t next_event_bus_ = 0;
  std::size_t next_trace_bus_ = 0;
  Status merged_{};
};

}  // namespace joule::daemon
