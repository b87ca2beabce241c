// SPDX-License-Identifier: Apache-2.0
#pragma once
// jouled's real-time cycle against joule-vdrive's drives on a loopback bus, stepped SYNC by SYNC in
// virtual time: drives configured over SDO as jouled does, then enabled.
#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <functional>
#include <memory>
#include <numbers>
#include <thread>
#include <vector>

#include "joule/canopen/loopback_bus.hpp"
#include "joule/canopen/nmt.hpp"
#include "joule/daemon/cycle.hpp"
#include "joule/drives/setup.hpp"
#include "joule/vdrive/virtual_drive.hpp"

namespace joule::daemon::testing {

using namespace std::chrono_literals;
using Clock = std::chrono::steady_clock;

// A drive's side of the bus, through which a test can take frames the drive sends off the wire
// (a sample that never arrives) before they reach the master.
class TapBus final : public canopen::Bus {
 public:
  TapBus(canopen::Bus& inner, std::function<bool(const canopen::Frame&)>& drop) : inner_(inner), drop_(drop) {}
  std::error_code send(const canopen::Frame& frame) noexcept override {
    if (drop_ && drop_(frame)) return {};
    return inner_.send(frame);
  }
  bool receive(canopen::ReceivedFrame& out, std::error_code& ec) noexcept override { return inner_.receive(out, ec); }
  bool wait(std::chrono::nanoseconds timeout, std::error_code& ec) noexcept override {
    return inner_.wait(timeout, ec);
  }
  std::error_code set_filters(std::span<const canopen::Filter> filters) noexcept override {
    return inner_.set_filters(filters);
  }
  std::error_code set_error_frames(bool enabled) noexcept override { return inner_.set_error_frames(enabled); }
  const canopen::BusStats& stats() const noexcept override { return inner_.stats(); }
  std::string_view name() const noexcept override { return inner_.name(); }
  int native_handle() const noexcept override { return inner_.native_handle(); }

 private:
  canopen::Bus& inner_;
  std::function<bool(const canopen::Frame&)>& drop_;
};

struct Node {
  std::unique_ptr<canopen::LoopbackBus> bus;
  std::unique_ptr<TapBus> tap;
  std::unique_ptr<vdrive::VirtualDrive> drive;
};

// TPDO 1 as jouled maps it (statusword, position in increments, current), on `id`.
inline canopen::Frame tpdo1_frame(std::uint16_t sw, std::int32_t position, std::uint8_t current = 0,
                                  std::uint32_t id = 0x182) {
  const auto p = static_cast<std::uint32_t>(position);
  const std::array<std::uint8_t, 8> b{static_cast<std::uint8_t>(sw),
                                      static_cast<std::uint8_t>(sw >> 8),
                                      static_cast<std::uint8_t>(p),
                                      static_cast<std::uint8_t>(p >> 8),
                                      static_cast<std::uint8_t>(p >> 16),
                                      static_cast<std::uint8_t>(p >> 24),
                                      current,
                                      0};
  return canopen::Frame::data(id, b);
}

class CycleTest : public ::testing::Test {
 protected:
  std::chrono::milliseconds kPeriod{2};
  // Called for each drive before it boots (motor, encoder), and for each axis before the cycle starts.
  std::function<void(vdrive::VirtualDriveConfig&)> customise_drive;
  std::function<void(AxisSetup&)> customise_axis;
  std::function<void(drives::DriveSetupConfig&)> customise_setup;  // the drive setup over SDO
  bool use_current_mean = false;                                   // stream joule-vdrive's period-mean current (0x2010)
  std::function<void(const canopen::Frame&)> on_drive_frame;       // every frame a drive receives
  std::function<bool(const canopen::Frame&)> drop_from_drive;      // true: a frame a drive sends never arrives
  std::function<bool(const canopen::Frame&)> drop_to_drive;        // true: a frame for the drives never arrives
  // true: the drives are starved (a loaded host): what the master sends waits in their queues.
  bool drives_starved = false;
  // Called each cycle after the master's step, before the drives take its frames (and sample).
  std::function<void()> before_drives;
  canopen::LoopbackNetwork net;
  std::unique_ptr<canopen::LoopbackBus> master_bus = net.connect("master");
  std::vector<Node> nodes;
  std::unique_ptr<Cycle> cycle;
  Clock::time_point t{};
  std::vector<Event> events;
  std::vector<std::size_t> event_ticks;  // the tick (counted from 0) each event came out of
  std::size_t ticks = 0;

  // Drives on nodes 2, 3, ... configured over SDO as jouled does, then started.
  void start(std::vector<drives::StreamMode> modes, profiles::Limits limits = {}) {
    CycleSetup setup;
    setup.period = kPeriod;
    setup.master_node = 127;  // jouled's heartbeat, every 100 ms
    for (std::size_t i = 0; i < modes.size(); ++i) {
      const auto id = static_cast<canopen::NodeId>(2 + i);
      vdrive::VirtualDriveConfig vc;
      vc.node = id;
      vc.increments_per_revolution = 1 << 20;  // a 20-bit encoder: 4096 increments make the CSP target jitter
      if (customise_drive) customise_drive(vc);
      nodes.push_back({net.connect("drive"), nullptr, nullptr});
      nodes.back().tap = std::make_unique<TapBus>(*nodes.back().bus, drop_from_drive);
      nodes.back().drive = std::make_unique<vdrive::VirtualDrive>(*nodes.back().tap, vc);
      nodes.back().drive->boot(t);
      drain_drives();
      // Setup is blocking SDO with the steady clock: serve the drive from a thread meanwhile.
      std::atomic<bool> done{false};
      std::thread server([&] {
        Node& n = nodes.back();
        while (!done) {
          std::error_code ec;
          canopen::ReceivedFrame r;
          if (n.bus->wait(5ms, ec)) {
            while (n.bus->receive(r, ec)) n.drive->on_frame(r.frame, t);
          }
          n.drive->poll(t);
        }
      });
      drives::DriveSetupConfig dc;
      dc.node = id;
      dc.mode = modes[i];
      dc.sync_period = kPeriod;
      dc.heartbeat = 100ms;
      if (use_current_mean) dc.current_mean_index = vdrive::kCurrentMeanObject;
      // The quick stop brakes as hard as the axis may accelerate (jouled's default), else 400 rad/s².
      const double quick_stop_rad_s2 = limits.has_acceleration() ? limits.acceleration : 400.0;
      dc.quick_stop_deceleration = static_cast<std::uint32_t>(
          std::round(quick_stop_rad_s2 * vc.increments_per_revolution / (2.0 * std::numbers::pi)));
      if (customise_setup) customise_setup(dc);
      const drives::DriveInfo info = drives::setup_drive(*master_bus, dc);
      done = true;
      server.join();
      AxisSetup a;
      a.node = id;
      a.mode = modes[i];
      a.units.rated_current_a = info.rated_current_ma / 1000.0;
      a.units.increments_per_revolution = vc.increments_per_revolution;
      a.current_feedback = info.current_feedback;
      a.current_mean = use_current_mean;
      a.motor.inertia_kg_m2 = vc.motor.inertia_kg_m2;
      a.motor.resistance_ohm = vc.motor.resistance_ohm;
      a.motor.torque_constant_nm_a = vc.motor.torque_constant_nm_a;
      a.motion = limits;
      a.quick_stop_deceleration_rad_s2 = quick_stop_rad_s2;
      if (customise_axis) customise_axis(a);
      setup.axes.push_back(a);
    }
    drain_master();
    cycle = std::make_unique<Cycle>(*master_bus, setup);
    for (auto& n : nodes) n.drive->on_frame(canopen::nmt_frame(canopen::NmtCommand::kStart, n.drive->node()), t);
    drain_master();
    command(Command::Type::kEnable, all());
    run_until([&] { return count(Event::Type::kEnabled) == nodes.size(); }, 2s);
  }

  AxisMask all() const { return static_cast<AxisMask>((1U << nodes.size()) - 1); }

  void drain_master() {
    canopen::ReceivedFrame r;
    std::error_code ec;
    while (master_bus->receive(r, ec)) {}
  }
  void drain_drives() {
    if (drives_starved) return;
    for (auto& n : nodes) {
      canopen::ReceivedFrame r;
      std::error_code ec;
      while (n.bus->receive(r, ec)) {
        if (on_drive_frame) on_drive_frame(r.frame);
        if (drop_to_drive && drop_to_drive(r.frame)) continue;
        n.drive->on_frame(r.frame, t);
      }
      n.drive->poll(t);
    }
  }

  void tick() {
    cycle->step(t);
    if (before_drives) before_drives();
    drain_drives();
    Event e;
    while (cycle->next_event(e)) {
      events.push_back(e);
      event_ticks.push_back(ticks);
    }
    t += kPeriod;
    ++ticks;
  }
  template <typename F>
  bool run_until(F done, std::chrono::milliseconds limit) {
    for (auto left = limit; left > 0ms; left -= kPeriod) {
      if (done()) return true;
      tick();
    }
    return done();
  }
  std::size_t count(Event::Type type) const {
    std::size_t n = 0;
    for (const Event& e : events) n += e.type == type;
    return n;
  }
  const Event* finished(std::uint32_t move, std::uint8_t axis) const {
    for (const Event& e : events) {
      if (e.type == Event::Type::kMoveFinished && e.move_id == move && e.axis == axis) return &e;
    }
    return nullptr;
  }
  void command(Command::Type type, AxisMask axes) {
    Command c;
    c.type = type;
    c.axes = axes;
    ASSERT_TRUE(cycle->submit(c));
  }
  std::uint32_t move(AxisMask axes, const std::vector<profiles::Profile>& p) {
    static std::uint32_t id = 0;
    Command c;
    c.type = Command::Type::kMove;
    c.move_id = ++id;
    c.axes = axes;
    for (std::size_t i = 0, k = 0; i < kMaxAxes; ++i) {
      if (axes & (1U << i)) c.profiles[i] = p[k++];
    }
    EXPECT_TRUE(cycle->submit(c));
    return c.move_id;
  }
};

}  // namespace joule::daemon::testing
