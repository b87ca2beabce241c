// SPDX-License-Identifier: Apache-2.0
#include "joule/daemon/brakes.hpp"

#include <algorithm>
#include <stdexcept>

#include "joule/drives/cia402.hpp"

namespace joule::daemon {

namespace {
bool enabled(const AxisStatus& a) {
  return a.state == drives::State::kOperationEnabled && a.enable == drives::EnableStatus::kEnabled;
}
constexpr AxisMask bit(std::size_t axis) { return AxisMask{1} << axis; }
}  // namespace

BrakeSequencer::BrakeSequencer(const config::Config& config, CommandSink& cycle, SdoWriter& sdo, Logger& log)
    : config_(config), cycle_(cycle), sdo_(sdo), log_(log), brakes_(config.axes.size()) {}

std::string_view BrakeSequencer::to_string(Phase phase) noexcept {
  switch (phase) {
    case Phase::kEngaged: return "engaged";
    case Phase::kReleasing: return "releasing";
    case Phase::kReleased: return "released";
    case Phase::kStopping: return "stopping";
    case Phase::kEngaging: return "engaging";
  }
  return "?";
}

bool BrakeSequencer::has_brake(std::size_t axis) const noexcept {
  return axis < config_.axes.size() && config_.axes[axis].brake.control != config::BrakeConfig::Control::kNone;
}

AxisMask BrakeSequencer::braked(AxisMask axes) const noexcept {
  AxisMask out = 0;
  for (std::size_t i = 0; i < config_.axes.size(); ++i) {
    if ((axes & bit(i)) != 0 && has_brake(i)) out |= bit(i);
  }
  return out;
}

std::string BrakeSequencer::refusal(std::size_t axis) const {
  if (!has_brake(axis) || brakes_[axis].phase == Phase::kReleased) return {};
  const auto& b = config_.axes[axis].brake;
  return "axis '" + name(axis) + "': its brake is " +
         (brakes_[axis].phase == Phase::kReleasing ? "being released" : "engaged") + " (jouled releases it " +
         std::to_string(b.release_delay.count()) + " ms after Operation Enabled, and engages it to disable)";
}

bool BrakeSequencer::write(std::size_t axis, bool engage) {
  const config::AxisConfig& a = config_.axes[axis];
  if (a.brake.control != config::BrakeConfig::Control::kJouled) return false;
  SdoWrite w;
  w.axis = axis;
  w.index = drives::od::kDigitalOutputs;
  w.sub = 1;
  w.type = canopen::DataType::kUnsigned32;
  w.value = engage ? drives::od::kSetBrake : 0U;
  w.tag = engage ? kEngageTag : kReleaseTag;
  // A full queue: the brake is not switched by jouled this time; the drive's own brake output
  // still closes without power, and the next disable or enable writes it again.
  if (!sdo_.write(w)) {
    log_.log(Priority::kError, "axis '" + a.name + "': cannot queue the brake command", axis);
    return false;
  }
  return true;
}

void BrakeSequencer::written(const SdoCompletion& done, Clock::time_point now) {
  const std::size_t axis = done.write.axis;
  if (axis >= config_.axes.size()) return;
  Brake& b = brakes_[axis];
  const bool engage = done.write.tag == kEngageTag;
  const Phase waiting_in = engage ? Phase::kEngaging : Phase::kReleasing;
  const bool awaited = b.awaiting && b.phase == waiting_in;
  if (awaited) b.awaiting = false;
  if (done.ok) {
    if (awaited)
      b.until = now + (engage ? config_.axes[axis].brake.engage_delay : config_.axes[axis].brake.release_delay);
    return;
  }
  std::string what = "axis '" + name(axis) + "': the brake (0x60FE:01) could not be " +
                     (engage ? "engaged" : "released") + ": " + done.error;
  if (awaited && engage) {
    // Not known to be closed: the axis stays powered and holding rather than dropped.
    b.phase = Phase::kReleased;
    what += "; the axis stays enabled, holding its position (not disabled)";
  } else if (awaited) {
    b.phase = Phase::kEngaged;  // moves stay refused; the next enable tries again
    b.disabling = true;
    what += "; moves stay refused";
  }
  log_.log(Priority::kCritical, what, axis);
}

void BrakeSequencer::stop_then_disable(AxisMask axes, const Status& status) {
  Command stop;
  stop.type = Command::Type::kStop;
  std::vector<std::size_t> stopping;
  for (std::size_t i = 0; i < config_.axes.size(); ++i) {
    if ((axes & bit(i)) == 0 || !has_brake(i)) continue;
    if (brakes_[i].phase == Phase::kEngaged && !enabled(status.axes[i])) continue;  // already
    stopping.push_back(i);
    stop.axes |= bit(i);
  }
  if (stop.axes == 0) return;
  if (!cycle_.submit(stop)) throw std::runtime_error("the cycle's command queue is full; try again");
  for (std::size_t i : stopping) brakes_[i].phase = Phase::kStopping;
}

BrakeSequencer::Clock::time_point BrakeSequencer::begin_shutdown(const Status& status, Clock::time_point now) {
  shutdown_ = true;
  shutdown_pending_ = true;
  std::chrono::milliseconds longest{0};
  for (std::size_t i = 0; i < config_.axes.size(); ++i) {
    if (has_brake(i)) longest = std::max(longest, config_.axes[i].brake.engage_delay);
  }
  deadline_ = now + longest + std::chrono::seconds{5};  // the stop ramp and the brake
  try {
    stop_then_disable(braked(~AxisMask{0}), status);
  } catch (const std::exception& e) {
    log_.log(Priority::kError, std::string("stopping: ") + e.what());
  }
  update(status, now);
  return deadline_;
}

bool BrakeSequencer::busy() const noexcept {
  return std::any_of(brakes_.begin(), brakes_.end(),
                     [](const Brake& b) { return b.phase == Phase::kStopping || b.phase == Phase::kEngaging; });
}

void BrakeSequencer::update(const Status& s, Clock::time_point now) {
  Command disable;
  disable.type = Command::Type::kDisable;
  for (std::size_t i = 0; i < brakes_.size(); ++i) {
    if (!has_brake(i)) continue;
    Brake& b = brakes_[i];
    const AxisStatus& a = s.axes[i];
    const config::BrakeConfig& c = config_.axes[i].brake;
    switch (b.phase) {
      case Phase::kEngaged:
        if (!enabled(a)) b.disabling = false;
        if (enabled(a) && !b.disabling && !shutdown_ && !a.needs_setup) {
          b.awaiting = write(i, false);
          b.phase = Phase::kReleasing;
          b.until = now + c.release_delay;
        }
        break;
      case Phase::kReleasing:
      case Phase::kReleased:
        if (!enabled(a)) {  // a fault, a lost drive: the drive's brake closes without power
          write(i, true);
          b.phase = Phase::kEngaged;
          b.awaiting = false;
        } else if (b.phase == Phase::kReleasing && !b.awaiting && now >= b.until) {
          b.phase = Phase::kReleased;
          log_.log(Priority::kInfo, "axis '" + name(i) + "': brake released", i);
        }
        break;
      case Phase::kStopping:
        if (!enabled(a)) {
          b.phase = Phase::kEngaged;
        } else if (a.phase == daemon::Phase::kHolding) {
          b.awaiting = write(i, true);
          b.phase = Phase::kEngaging;
          b.until = now + c.engage_delay;
        }
        break;
      case Phase::kEngaging:
        if ((!b.awaiting && now >= b.until) || !enabled(a)) {
          b.phase = Phase::kEngaged;
          if (!shutdown_) disable.axes |= bit(i);  // at the stop the shutdown disables them
          log_.log(Priority::kInfo, "axis '" + name(i) + "': brake engaged, disabling", i);
        }
        break;
    }
  }
  if (disable.axes != 0) {
    const bool sent = cycle_.submit(disable);
    if (!sent)
      log_.log(Priority::kError, "the cycle's command queue is full: the braked axes are disabled at the next pass");
    for (std::size_t i = 0; i < brakes_.size(); ++i) {
      if ((disable.axes & bit(i)) == 0) continue;
      if (sent) {
        brakes_[i].disabling = true;
      } else {
        brakes_[i].phase = Phase::kEngaging;
      }
    }
  }
  // jouled's stop waits for the brakes before it disables everything; a full queue takes the
  // shutdown on a later pass: it is never lost.
  if (shutdown_pending_ && (!busy() || now > deadline_)) {
    Command c;
    c.type = Command::Type::kShutdown;
    if (cycle_.submit(c)) shutdown_pending_ = false;
  }
}

}  // namespace joule::daemon
