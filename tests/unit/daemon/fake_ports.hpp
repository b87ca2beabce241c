// SPDX-License-Identifier: Apache-2.0
#pragma once
// Fakes of the daemon's ports for its components' tests: a command sink that records what it was
// given (and can be full), an SDO writer whose writes are completed by the test (or refused), a
// logger that keeps its lines, and a status the test sets axis by axis.

#include <deque>
#include <string>
#include <utility>
#include <vector>

#include "joule/config/config.hpp"
#include "joule/daemon/ports.hpp"

namespace joule::daemon::testing {

// An axis that can be planned: 1e-4 kg·m², 1 Ω, 0.1 N·m/A, 50 rad/s, 500 rad/s², 50 000 rad/s³.
inline config::AxisConfig plannable_axis(std::string name, unsigned node) {
  config::AxisConfig a;
  a.name = std::move(name);
  a.node = node;
  a.motor.model.inertia_kg_m2 = 1e-4;
  a.motor.model.resistance_ohm = 1.0;
  a.motor.model.torque_constant_nm_a = 0.1;
  a.limits.motion.velocity = 50;
  a.limits.motion.acceleration = 500;
  a.limits.motion.jerk = 50000;
  return a;
}

class FakeCycle final : public CommandSink, public StatusView, public SampleControl {
 public:
  explicit FakeCycle(std::size_t axes) { status_.axis_count = static_cast<std::uint8_t>(axes); }
  bool submit(const Command& c) noexcept override {
    if (full) return false;
    commands.push_back(c);
    return true;
  }
  const Status& status() noexcept override { return status_; }
  void sample_axes(AxisMask axes) noexcept override { sampled = axes; }
  AxisMask sampled = 0;
  AxisStatus& axis(std::size_t i) { return status_.axes[i]; }
  // An axis enabled and at rest, as the cycle reports it.
  void enable(std::size_t i) {
    axis(i).state = drives::State::kOperationEnabled;
    axis(i).enable = drives::EnableStatus::kEnabled;
    axis(i).phase = Phase::kHolding;
  }
  void disable(std::size_t i) {
    axis(i).state = drives::State::kSwitchOnDisabled;
    axis(i).enable = drives::EnableStatus::kIdle;
  }
  // The commands of one type taken so far.
  std::vector<Command> of(Command::Type type) const {
    std::vector<Command> out;
    for (const Command& c : commands)
      if (c.type == type) out.push_back(c);
    return out;
  }
  bool full = false;
  std::vector<Command> commands;

 private:
  Status status_{};
};

class FakeSdo final : public SdoWriter {
 public:
  bool write(const SdoWrite& w) override {
    if (full) return false;
    queued.push_back(w);
    return true;
  }
  // The oldest queued write ends, as the drive answered it.
  SdoCompletion complete(bool ok, std::string error = {}, std::uint32_t abort_code = 0) {
    SdoCompletion c{queued.front(), ok, std::move(error), abort_code};
    queued.pop_front();
    return c;
  }
  bool full = false;
  std::deque<SdoWrite> queued;
};

class FakeLog final : public Logger {
 public:
  void log(Priority p, const std::string& m, std::size_t axis) override { lines.push_back({p, m, axis, {}}); }
  void log(Priority p, const std::string& m, const LogFields& f) override { lines.push_back({p, m, kNoAxis, f}); }
  void limited(Priority p, const std::string&, const std::string& m, const LogFields& f) override {
    lines.push_back({p, m, kNoAxis, f});
  }
  struct Line {
    Priority priority;
    std::string message;
    std::size_t axis;
    LogFields fields;
  };
  bool has(Priority p, const std::string& part) const {
    for (const Line& l : lines)
      if (l.priority == p && l.message.find(part) != std::string::npos) return true;
    return false;
  }
  std::vector<Line> lines;
};

}  // namespace joule::daemon::testing
