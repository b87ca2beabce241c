// Holding brakes (a vertical axis must never drop): the worker's sequences around Operation
// Enabled. After the drive is enabled, jouled releases the brake (0x60FE:01 bit 0 cleared, where
// jouled switches it) and moves the axis only after release_delay. A disable, or jouled's stop,
// first brings the axis to rest (the cycle's stop ramp, then it holds), engages the brake (bit 0
// set; a drive that switches its brake does so itself) and keeps the motor held for engage_delay
// before the drive is disabled. The brake writes go through the SDO job queue like a client's.
#include <algorithm>
#include <string>

#include "joule/canopen/data_type.hpp"
#include "joule/daemon/daemon.hpp"

namespace joule::daemon {

namespace {
bool enabled(const AxisStatus& a) {
  return a.state == drives::State::kOperationEnabled && a.enable == drives::EnableStatus::kEnabled;
}
}  // namespace

bool Daemon::has_brake(std::size_t axis) const {
  return config_.axes[axis].brake.control != config::BrakeConfig::Control::kNone;
}

std::string Daemon::brake_refusal(std::size_t axis) const {
  if (!has_brake(axis) || brakes_[axis].phase == BrakePhase::kReleased) return {};
  const auto& b = config_.axes[axis].brake;
  return "axis '" + config_.axes[axis].name + "': its brake is " +
         (brakes_[axis].phase == BrakePhase::kReleasing ? "being released" : "engaged") + " (jouled releases it " +
         std::to_string(b.release_delay.count()) + " ms after Operation Enabled, and engages it to disable)";
}

void Daemon::write_brake(std::size_t axis, bool engage) {
  const config::AxisConfig& a = config_.axes[axis];
  if (a.brake.control != config::BrakeConfig::Control::kJouled) return;
  protocol::SdoRequest r;
  r.node = static_cast<canopen::NodeId>(a.node);
  r.upload = false;
  r.index = drives::od::kDigitalOutputs;
  r.sub = 1;
  r.type = canopen::DataType::kUnsigned32;
  r.data = canopen::encode_value(r.type, std::to_string(engage ? drives::od::kSetBrake : 0U));
  try {
    sdo_jobs(axis).push(kBrakeClient, Json{{"axis", axis}, {"engage", engage}}, std::move(r));
  } catch (const std::exception& e) {
    log_.log(Priority::kError, "axis '" + a.name + "': cannot queue the brake command: " + e.what(),
             log_.axis_fields(axis));
  }
}

void Daemon::brake_written(const Json& id, const Json& body) {
  const auto axis = id.value("axis", std::size_t{0});
  if (axis >= config_.axes.size() || body.value("ok", false)) return;
  log_.log(Priority::kCritical,
           "axis '" + config_.axes[axis].name + "': the brake (0x60FE:01) could not be " +
               (id.value("engage", true) ? "engaged" : "released") + ": " + body.value("error", std::string("?")),
           log_.axis_fields(axis));
}

// Brings the brake axes in `axes` to rest, engages their brakes and then disables them (or, for
// jouled's stop, leaves the disabling to the shutdown that follows).
void Daemon::engage_then_disable(AxisMask axes) {
  Command stop;
  stop.type = Command::Type::kStop;
  for (std::size_t i = 0; i < config_.axes.size(); ++i) {
    if ((axes & (AxisMask{1} << i)) == 0 || !has_brake(i)) continue;
    BrakeState& b = brakes_[i];
    if (b.phase == BrakePhase::kEngaged && !enabled(machine_->status().axes[i])) continue;  // already
    b.phase = BrakePhase::kStopping;
    stop.axes |= AxisMask{1} << i;
  }
  if (stop.axes != 0 && !machine_->submit(stop))
    throw std::runtime_error("the cycle's command queue is full; try again");
}

bool Daemon::brakes_busy() const {
  return std::any_of(brakes_.begin(), brakes_.end(), [](const BrakeState& b) {
    return b.phase == BrakePhase::kStopping || b.phase == BrakePhase::kEngaging;
  });
}

void Daemon::update_brakes() {
  const Status& s = machine_->status();
  const auto now = Clock::now();
  Command disable;
  disable.type = Command::Type::kDisable;
  for (std::size_t i = 0; i < brakes_.size(); ++i) {
    if (!has_brake(i)) continue;
    BrakeState& b = brakes_[i];
    const AxisStatus& a = s.axes[i];
    const config::BrakeConfig& c = config_.axes[i].brake;
    switch (b.phase) {
      case BrakePhase::kEngaged:
        if (enabled(a) && !stopping_ && !a.needs_setup) {
          write_brake(i, false);
          b.phase = BrakePhase::kReleasing;
          b.until = now + c.release_delay;
        }
        break;
      case BrakePhase::kReleasing:
      case BrakePhase::kReleased:
        if (!enabled(a)) {  // a fault, a lost drive: the drive's brake closes without power
          write_brake(i, true);
          b.phase = BrakePhase::kEngaged;
        } else if (b.phase == BrakePhase::kReleasing && now >= b.until) {
          b.phase = BrakePhase::kReleased;
          log_.log(Priority::kInfo, "axis '" + config_.axes[i].name + "': brake released", log_.axis_fields(i));
        }
        break;
      case BrakePhase::kStopping:
        if (!enabled(a)) {
          b.phase = BrakePhase::kEngaged;
        } else if (a.phase == Phase::kHolding) {
          write_brake(i, true);
          b.phase = BrakePhase::kEngaging;
          b.until = now + c.engage_delay;
        }
        break;
      case BrakePhase::kEngaging:
        if (now >= b.until || !enabled(a)) {
          b.phase = BrakePhase::kEngaged;
          if (!stopping_) disable.axes |= AxisMask{1} << i;  // at the stop the shutdown disables them
          log_.log(Priority::kInfo, "axis '" + config_.axes[i].name + "': brake engaged, disabling",
                   log_.axis_fields(i));
        }
        break;
    }
  }
  if (disable.axes != 0 && !machine_->submit(disable)) {
    log_.log(Priority::kError, "the cycle's command queue is full: the braked axes are disabled at the next pass");
    for (std::size_t i = 0; i < brakes_.size(); ++i) {
      if (disable.axes & (AxisMask{1} << i)) brakes_[i].phase = BrakePhase::kEngaging;
    }
  }
  // jouled's stop waits for the brakes before it disables everything.
  if (stopping_ && shutdown_pending_ && (!brakes_busy() || now > brake_deadline_)) {
    Command c;
    c.type = Command::Type::kShutdown;
    // A full queue takes it on a later pass: the shutdown is never lost.
    if (machine_->submit(c)) shutdown_pending_ = false;
  }
}

}  // namespace joule::daemon
