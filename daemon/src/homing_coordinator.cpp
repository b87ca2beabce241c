// SPDX-License-Identifier: Apache-2.0
#include "joule/daemon/homing_coordinator.hpp"

#include <cmath>
#include <stdexcept>

#include "joule/canopen/hex.hpp"
#include "joule/drives/cia402.hpp"
#include "joule/profiles/kind.hpp"

namespace joule::daemon {

namespace {
constexpr AxisMask bit(std::size_t axis) { return AxisMask{1} << axis; }
}  // namespace

HomingCoordinator::HomingCoordinator(const config::Config& config, CommandSink& cycle, SdoWriter& sdo, Logger& log,
                                     const BrakeSequencer& brakes, Reply reply)
    : config_(config), cycle_(cycle), sdo_(sdo), log_(log), brakes_(brakes), reply_(std::move(reply)) {}

void HomingCoordinator::request(AxisMask axes, std::optional<ClientId> client, const Json& id, const Status& status,
                                Clock::time_point now) {
  for (std::size_t i = 0; i < config_.axes.size(); ++i) {
    if ((axes & bit(i)) == 0) continue;
    const config::AxisConfig& a = config_.axes[i];
    if (!a.homing)
      throw std::invalid_argument("axis '" + a.name + "' has no homing: give it homing: {method, ...} in the config");
    if (homing(i)) throw std::runtime_error("axis '" + a.name + "' is homing already");
    const AxisStatus& s = status.axes[i];
    if (s.lost)
      throw std::runtime_error("axis '" + a.name + "' is lost: no heartbeat from node " + std::to_string(a.node));
    if (s.phase != Phase::kHolding)
      throw std::runtime_error("axis '" + a.name + "' is " + std::string(to_string(s.phase)) + "; home it at rest");
    if (s.state != drives::State::kOperationEnabled)
      throw std::runtime_error("axis '" + a.name + "' is not enabled (state " +
                               std::string(drives::to_string(s.state)) + "): enable it first");
  }
  start(axes, client, id, now);
}

void HomingCoordinator::start(AxisMask axes, std::optional<ClientId> client, const Json& id, Clock::time_point now) {
  for (std::size_t i = 0; i < config_.axes.size(); ++i) {
    if ((axes & bit(i)) == 0) continue;
    Job job;
    job.since = job.started = now;
    jobs_.emplace(i, job);
    log_.log(
        Priority::kInfo,
        "axis '" + config_.axes[i].name + "': homing with method " + std::to_string(config_.axes[i].homing->method), i);
  }
  requests_.push_back({client, id, axes, Json::array()});
}

void HomingCoordinator::forget(ClientId client) {
  for (Request& r : requests_) {
    if (r.client == client) r.client.reset();
  }
}

bool HomingCoordinator::write_mode(std::size_t axis, drives::Mode mode) {
  SdoWrite w;
  w.axis = axis;
  w.index = drives::od::kModesOfOperation;
  w.sub = 0;
  w.type = canopen::DataType::kInteger8;
  w.value = static_cast<std::int8_t>(mode);
  if (sdo_.write(w)) return true;
  log_.log(
      Priority::kError,
      "axis '" + config_.axes[axis].name + "': cannot queue the mode switch (0x6060): the node's SDO queue is full",
      axis);
  return false;
}

void HomingCoordinator::wait_until_ready(std::size_t axis, Job& job, const AxisStatus& a, Clock::time_point now,
                                         bool stopping) {
  const std::string brake = brakes_.refusal(axis);
  const bool ready = a.state == drives::State::kOperationEnabled && a.enable == drives::EnableStatus::kEnabled &&
                     a.phase == Phase::kHolding && !a.lost && !a.needs_setup && brake.empty();
  if (ready && !stopping) {
    if (write_mode(axis, drives::Mode::kHoming)) {
      job.step = Job::Step::kToHoming;
      job.since = now;
    } else {
      job.error = "cannot queue the switch to homing mode";
    }
  } else if (stopping) {
    job.error = "jouled is stopping";
  } else if (now - job.since > kReadyWait) {
    job.error = "not ready to home within " + std::to_string(kReadyWait.count()) + " s (state " +
                std::string(drives::to_string(a.state)) + ", phase " + std::string(to_string(a.phase)) +
                (brake.empty() ? "" : ", " + brake) + ")";
  }
}

// The cycle's commands: one for the axes that are in homing mode, one for those back, one pair
// of kHomeDone (the switch back worked, or not). A full queue: again at the next pass, until
// the drive has waited kReadyWait, then the homing fails (it is still in homing mode: back).
void HomingCoordinator::send_commands(Clock::time_point now, std::vector<std::size_t>& finished) {
  Command start, done_ok, done_failed;
  start.type = Command::Type::kHome;
  done_ok.type = done_failed.type = Command::Type::kHomeDone;
  done_failed.ok = false;
  for (const auto& [axis, job] : jobs_) {
    if (job.step == Job::Step::kStart) start.axes |= bit(axis);
    if (job.step == Job::Step::kDone) (job.mode_back ? done_ok : done_failed).axes |= bit(axis);
  }
  for (Command* c : {&start, &done_ok, &done_failed}) {
    if (c->axes == 0) continue;
    const bool sent = cycle_.submit(*c);
    for (auto& [axis, job] : jobs_) {
      if ((c->axes & bit(axis)) == 0) continue;
      if (sent) {
        job.step = c == &start ? Job::Step::kHoming : Job::Step::kClosing;
        job.since = now;
      } else if (now - job.since > kReadyWait) {
        job.error = "the cycle's command queue stayed full";
        if (c == &start && write_mode(axis, drives::to_mode(config_.axes[axis].mode))) {
          job.step = Job::Step::kBack;
        } else {
          finished.push_back(axis);  // the cycle ends a finished homing at shutdown
        }
      }
    }
  }
}

void HomingCoordinator::update(const Status& s, Clock::time_point now, bool stopping) {
  if (jobs_.empty()) return;
  for (auto& [axis, job] : jobs_) {
    if (job.step == Job::Step::kWaiting) wait_until_ready(axis, job, s.axes[axis], now, stopping);
  }
  std::vector<std::size_t> finished;
  send_commands(now, finished);
  // Jobs that failed before the drive left its mode end here, and those the cycle has closed.
  for (const auto& [axis, job] : jobs_) {
    if (job.step == Job::Step::kWaiting && !job.error.empty()) finished.push_back(axis);
    if (job.step == Job::Step::kClosing &&
        (s.axes[axis].phase != Phase::kHoming || now - job.since > std::chrono::seconds{1}))
      finished.push_back(axis);
  }
  for (std::size_t axis : finished) finish(axis, now);
}

void HomingCoordinator::written(const SdoCompletion& done, Clock::time_point now) {
  const std::size_t axis = done.write.axis;
  const auto it = jobs_.find(axis);
  if (it == jobs_.end()) return;
  Job& job = it->second;
  if (job.step == Job::Step::kToHoming) {
    if (!done.ok) {
      job.error = "the drive refused homing mode (0x6060 = 6): " + done.error;
      // Whatever it did, back to streaming.
      job.step = write_mode(axis, drives::to_mode(config_.axes[axis].mode)) ? Job::Step::kBack : Job::Step::kDone;
      return;
    }
    job.step = Job::Step::kStart;
    job.since = now;
  } else if (job.step == Job::Step::kBack) {
    job.mode_back = done.ok;
    if (!done.ok) {
      job.ok = false;
      job.error += std::string(job.error.empty() ? "" : "; ") + "the drive did not go back to " +
                   std::string(drives::to_string(config_.axes[axis].mode)) + " (0x6060): " + done.error +
                   ": it cannot follow setpoints; restart it (NMT reset) or jouled";
    }
    job.step = Job::Step::kDone;
    job.since = now;
  }
}

void HomingCoordinator::on_event(const Event& e, Clock::time_point) {
  const auto it = jobs_.find(e.axis);
  if (it == jobs_.end() || it->second.step != Job::Step::kHoming) return;
  Job& job = it->second;
  if (e.type == Event::Type::kHomingRefused) {
    job.error = "the cycle refused: " + std::string(to_string(e.reason));
  } else {
    job.ok = e.result == MoveResult::kCompleted;
    job.position_rad = e.measurement.final_position_rad;
    if (!job.ok) {
      job.error = std::string(to_string(e.reason)) + " (statusword " + canopen::hex16(e.statusword) + ": " +
                  std::string(drives::to_string(drives::decode_homing(e.statusword))) + ")";
    }
  }
  if (write_mode(e.axis, drives::to_mode(config_.axes[e.axis].mode))) {
    job.step = Job::Step::kBack;
  } else {
    job.ok = false;
    job.error += "; cannot queue the switch back to the streaming mode";
    job.step = Job::Step::kDone;  // the cycle gets kHomeDone, not ok: the axis stays unhomed
  }
}

void HomingCoordinator::finish(std::size_t axis, Clock::time_point now) {
  const auto it = jobs_.find(axis);
  if (it == jobs_.end()) return;
  const Job job = it->second;
  jobs_.erase(it);
  const config::AxisConfig& a = config_.axes[axis];
  const double elapsed = std::chrono::duration<double>(now - job.started).count();
  if (job.ok) {
    log_.log(Priority::kNotice,
             "axis '" + a.name + "': homed (method " + std::to_string(a.homing->method) + ") in " +
                 profiles::format_number(std::round(elapsed * 100) / 100) + " s, at " +
                 profiles::format_number(job.position_rad) + " rad",
             axis);
  } else {
    log_.log(Priority::kError, "axis '" + a.name + "': homing failed: " + job.error, axis);
  }
  Json result = {{"axis", a.name}, {"homed", job.ok}, {"elapsed_s", elapsed}};
  if (job.ok) result["position_rad"] = job.position_rad;
  if (!job.ok) result["error"] = job.error;
  for (auto r = requests_.begin(); r != requests_.end();) {
    if ((r->axes & bit(axis)) == 0) {
      ++r;
      continue;
    }
    r->results.push_back(result);
    r->axes &= ~bit(axis);
    if (r->axes != 0) {
      ++r;
      continue;
    }
    bool all = true;
    for (const Json& x : r->results) all = all && x.value("homed", false);
    if (r->client) {
      Json body = {{"ok", all}, {"axes", r->results}};
      if (!all) body["error"] = "not every axis was homed";
      reply_(*r->client, r->id, body);
    }
    r = requests_.erase(r);
  }
}

}  // namespace joule::daemon
