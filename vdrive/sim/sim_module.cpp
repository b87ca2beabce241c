// SPDX-License-Identifier: Apache-2.0
// joule-sim.so: joule-vdrive's drives as a simulation module for jouled (bus.interface: sim).
// One thread serves every drive on its loopback endpoint, as joule-vdrive's main loop does on a
// SocketCAN interface: frames as they come, heartbeats and timers every 200 µs.

#include <pthread.h>
#include <sched.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "joule/canopen/simulation_plugin.hpp"
#include "joule/vdrive/config.hpp"
#include "joule/vdrive/virtual_drive.hpp"

namespace {

class Drives final : public joule::canopen::SimulatedNodes {
 public:
  Drives(joule::canopen::LoopbackNetwork& network, std::vector<joule::vdrive::DriveEntry> entries)
      : bus_(network.connect("joule-sim")) {
    for (auto& e : entries) {
      e.config.heartbeat_ms = static_cast<std::uint16_t>(std::min(e.heartbeat_ms, 0xFFFFU));
      drives_.push_back(std::make_unique<joule::vdrive::VirtualDrive>(*bus_, e.config));
      nodes_ += (nodes_.empty() ? "" : ", ") + std::to_string(e.config.node);
    }
    const auto now = std::chrono::steady_clock::now();
    for (auto& d : drives_) d->boot(now);
    thread_ = std::thread([this] { run(); });
    // The drives are hardware: at the lowest real-time priority they never wait behind the
    // daemon's other threads (nor hold the bus's locks while doing so), and never preempt its
    // cycle. Without the privilege they run at normal priority.
    sched_param p{};
    p.sched_priority = 1;
    (void)pthread_setschedparam(thread_.native_handle(), SCHED_FIFO, &p);
  }
  ~Drives() override {
    stop_.store(true);
    thread_.join();
  }
  std::string describe() const override {
    return std::to_string(drives_.size()) + " simulated joule-vdrive drive(s), node " + nodes_;
  }

 private:
  void run() {
    joule::canopen::ReceivedFrame r;
    std::error_code ec;
    while (!stop_.load(std::memory_order_relaxed)) {
      bus_->wait(std::chrono::microseconds{200}, ec);
      for (int i = 0; i < 1000 && bus_->receive(r, ec); ++i) {
        const auto now = std::chrono::steady_clock::now();
        for (auto& d : drives_) d->on_frame(r.frame, now);
      }
      const auto now = std::chrono::steady_clock::now();
      for (auto& d : drives_) d->poll(now);
    }
  }

  std::unique_ptr<joule::canopen::LoopbackBus> bus_;
  std::vector<std::unique_ptr<joule::vdrive::VirtualDrive>> drives_;
  std::string nodes_;
  std::atomic<bool> stop_{false};
  std::thread thread_;
};

}  // namespace

extern "C" __attribute__((visibility("default"))) joule::canopen::SimulatedNodes* joule_create_simulation(
    joule::canopen::LoopbackNetwork& network, const std::string& description, std::string& error) {
  try {
    return new Drives(network, joule::vdrive::parse_config(description, "jouled's simulated drives"));
  } catch (const std::exception& e) {
    error = e.what();
    return nullptr;
  }
}
