// SPDX-License-Identifier: Apache-2.0
#pragma once
// A node that booted again (a reset, a power cycle) is configured again, on a thread of its own
// with its own socket (its ~25 SDO transfers would stall the control socket and the watchdog),
// then started (NMT) and enabled. A failure (another master, a drive still starting) is retried
// with a growing pause (0.5 s doubling to 30 s), each attempt logged; a boot-up during a setup
// makes it run once more. Clients' SDO jobs for that node wait while it runs (busy()).
// Worker thread only; the setup's thread touches only its job.

#include <atomic>
#include <chrono>
#include <functional>
#include <map>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "joule/canopen/bus.hpp"
#include "joule/config/config.hpp"
#include "joule/daemon/ports.hpp"
#include "joule/drives/units.hpp"

namespace joule::daemon {

// What setting up a drive found (its units, which current it streams) and what to log about it.
struct Configured {
  drives::DriveUnits units{};
  drives::CurrentFeedback current_feedback = drives::CurrentFeedback::kCurrent;
  bool quick_stop = true;  // the drive has 0x605A/0x6085
  std::vector<std::pair<Priority, std::string>> notes;
};

class Reconfigurer {
 public:
  using Clock = std::chrono::steady_clock;
  // A setup on its way; `done` is set last, by whoever runs it.
  struct Job {
    std::atomic<bool> done{false};
    Configured result;
    std::string error;
  };
  struct Ports {
    CommandSink& cycle;
    Logger& log;
    // Starts the setup of an axis (production: on a thread with a socket of its own).
    std::function<void(std::size_t axis, std::shared_ptr<Job> job)> start_setup;
    // What the setup found, taken over by the daemon; then the node's NMT start.
    std::function<void(std::size_t axis, const Configured& configured)> apply;
    std::function<void(std::size_t axis)> start_node;
  };
  static constexpr std::chrono::milliseconds kFirstDelay{500}, kLongestDelay{30000};

  Reconfigurer(const config::Config& config, Ports ports) : config_(config), ports_(std::move(ports)) {}
  // The cycle's kBooted.
  void booted(std::size_t axis, Clock::time_point now);
  // Once a pass: starts what is due, takes what finished.
  void update(Clock::time_point now);
  // A setup of this node runs (its SDO server is taken).
  bool busy(std::size_t bus, canopen::NodeId node) const;
  // A setup still runs on its thread.
  bool running() const;
  bool pending(std::size_t axis) const { return axes_.count(axis) != 0; }

 private:
  struct Axis {
    Clock::time_point next;
    std::chrono::milliseconds delay = kFirstDelay;
    unsigned attempts = 0;
    std::shared_ptr<Job> job;  // while one runs
    bool again = false;        // it booted again meanwhile: configure it once more
    bool enable_only = false;  // configured and started: its enable waits for room in the queue
  };
  bool enable(std::size_t axis);
  // True when the axis is done with (configured and enabled).
  bool finished(std::size_t axis, Axis& r, Clock::time_point now);

  const config::Config& config_;
  Ports ports_;
  std::map<std::size_t, Axis> axes_;  // axes that booted again, until configured
};

}  // namespace joule::daemon
