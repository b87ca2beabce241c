// Homing (CiA 402 homing mode 6), the worker's side: the drive's own homing between two mode
// switches. Per axis: wait until it is enabled, holding and its brake released; write 0x6060 = 6
// (the homing parameters went in at setup); the cycle gives the drive the edge of bit 4 and
// watches the statusword (cycle.cpp); then 0x6060 back to the streaming mode, the RPDO's target
// already at the drive's new position, and the cycle streams from there. The mode writes go
// through the SDO job queue like a client's. Every step is bounded: the wait, the homing
// (homing.timeout_ms, in the cycle), the SDO timeouts.
#include <algorithm>
#include <string>

#include "joule/canopen/data_type.hpp"
#include "joule/canopen/hex.hpp"
#include "joule/daemon/daemon.hpp"
#include "joule/profiles/kind.hpp"

namespace joule::daemon {

namespace {
constexpr auto kReadyWait = std::chrono::seconds{15};  // enabled, brake released
}  // namespace

Daemon::Json Daemon::handle(ClientId client, const Json& id, const protocol::Home& r, bool& deferred) {
  for (std::size_t i = 0; i < config_.axes.size(); ++i) {
    if ((r.axes & (AxisMask{1} << i)) == 0) continue;
    const config::AxisConfig& a = config_.axes[i];
    if (!a.homing)
      throw std::invalid_argument("axis '" + a.name + "' has no homing: give it homing: {method, ...} in the config");
    if (homing_.count(i) != 0) throw std::runtime_error("axis '" + a.name + "' is homing already");
    const AxisStatus& s = machine_->status().axes[i];
    if (s.lost)
      throw std::runtime_error("axis '" + a.name + "' is lost: no heartbeat from node " + std::to_string(a.node));
    if (s.phase != Phase::kHolding)
      throw std::runtime_error("axis '" + a.name + "' is " + std::string(to_string(s.phase)) + "; home it at rest");
    if (s.state != drives::State::kOperationEnabled)
      throw std::runtime_error("axis '" + a.name + "' is not enabled (state " +
                               std::string(drives::to_string(s.state)) + "): enable it first");
  }
  start_homing(r.axes, client, id);
  deferred = true;
  return {};
}

void Daemon::start_homing(AxisMask axes, std::optional<ClientId> client, const Json& id) {
  const auto now = Clock::now();
  for (std::size_t i = 0; i < config_.axes.size(); ++i) {
    if ((axes & (AxisMask{1} << i)) == 0) continue;
    HomingJob job;
    job.since = job.started = now;
    homing_.emplace(i, job);
    log_.log(
        Priority::kInfo,
        "axis '" + config_.axes[i].name + "': homing with method " + std::to_string(config_.axes[i].homing->method),
        log_.axis_fields(i));
  }
  homing_requests_.push_back({client, id, axes, Json::array()});
}

bool Daemon::write_mode(std::size_t axis, drives::Mode mode) {
  protocol::SdoRequest r;
  r.node = static_cast<canopen::NodeId>(config_.axes[axis].node);
  r.upload = false;
  r.index = drives::od::kModesOfOperation;
  r.sub = 0;
  r.type = canopen::DataType::kInteger8;
  r.data = {static_cast<std::uint8_t>(static_cast<std::int8_t>(mode))};
  try {
    sdo_jobs(axis).push(kHomingClient, Json{{"axis", axis}}, std::move(r));
  } catch (const std::exception& e) {  // the node's SDO queue is full
    log_.log(Priority::kError,
             "axis '" + config_.axes[axis].name + "': cannot queue the mode switch (0x6060): " + e.what(),
             log_.axis_fields(axis));
    return false;
  }
  return true;
}

void Daemon::update_homing() {
  if (homing_.empty()) return;
  const Status& s = machine_->status();
  const auto now = Clock::now();
  for (auto& [axis, job] : homing_) {
    if (job.step != HomingJob::Step::kWaiting) continue;
    const AxisStatus& a = s.axes[axis];
    const bool ready = a.state == drives::State::kOperationEnabled && a.enable == drives::EnableStatus::kEnabled &&
                       a.phase == Phase::kHolding && !a.lost && !a.needs_setup && brakes_->refusal(axis).empty();
    if (ready && !stopping_) {
      if (write_mode(axis, drives::Mode::kHoming)) {
        job.step = HomingJob::Step::kToHoming;
        job.since = now;
      } else {
        job.error = "cannot queue the switch to homing mode";
      }
    } else if (stopping_) {
      job.error = "jouled is stopping";
    } else if (now - job.since > kReadyWait) {
      job.error = "not ready to home within " + std::to_string(kReadyWait.count()) + " s (state " +
                  std::string(drives::to_string(a.state)) + ", phase " + std::string(to_string(a.phase)) +
                  (brakes_->refusal(axis).empty() ? "" : ", " + brakes_->refusal(axis)) + ")";
    }
  }
  // The cycle's commands: one for the axes that are in homing mode, one for those back, one pair
  // of kHomeDone (the switch back worked, or not). A full queue: again at the next pass, until
  // the drive has waited kReadyWait, then the homing fails (it is still in homing mode: back).
  Command start, done_ok, done_failed;
  start.type = Command::Type::kHome;
  done_ok.type = done_failed.type = Command::Type::kHomeDone;
  done_failed.ok = false;
  for (const auto& [axis, job] : homing_) {
    const AxisMask bit = AxisMask{1} << axis;
    if (job.step == HomingJob::Step::kStart) start.axes |= bit;
    if (job.step == HomingJob::Step::kDone) (job.mode_back ? done_ok : done_failed).axes |= bit;
  }
  std::vector<std::size_t> finished;
  for (Command* c : {&start, &done_ok, &done_failed}) {
    if (c->axes == 0) continue;
    const bool sent = machine_->submit(*c);
    for (auto& [axis, job] : homing_) {
      if ((c->axes & (AxisMask{1} << axis)) == 0) continue;
      if (sent) {
        job.step = c == &start ? HomingJob::Step::kHoming : HomingJob::Step::kClosing;
        job.since = now;
      } else if (now - job.since > kReadyWait) {
        job.error = "the cycle's command queue stayed full";
        if (c == &start && write_mode(axis, drives::to_mode(config_.axes[axis].mode))) {
          job.step = HomingJob::Step::kBack;
        } else {
          finished.push_back(axis);  // the cycle ends a finished homing at shutdown
        }
      }
    }
  }
  // Jobs that failed before the drive left its mode end here, and those the cycle has closed.
  for (const auto& [axis, job] : homing_) {
    if (job.step == HomingJob::Step::kWaiting && !job.error.empty()) finished.push_back(axis);
    if (job.step == HomingJob::Step::kClosing &&
        (s.axes[axis].phase != Phase::kHoming || now - job.since > std::chrono::seconds{1}))
      finished.push_back(axis);
  }
  for (std::size_t axis : finished) finish_homing(axis);
}

void Daemon::homing_written(const Json& id, const Json& body) {
  const auto axis = id.value("axis", std::size_t{0});
  const auto it = homing_.find(axis);
  if (it == homing_.end()) return;
  HomingJob& job = it->second;
  const bool ok = body.value("ok", false);
  const std::string why = body.value("error", std::string("?"));
  if (job.step == HomingJob::Step::kToHoming) {
    if (!ok) {
      job.error = "the drive refused homing mode (0x6060 = 6): " + why;
      // Whatever it did, back to streaming.
      job.step =
          write_mode(axis, drives::to_mode(config_.axes[axis].mode)) ? HomingJob::Step::kBack : HomingJob::Step::kDone;
      return;
    }
    job.step = HomingJob::Step::kStart;
    job.since = Clock::now();
  } else if (job.step == HomingJob::Step::kBack) {
    job.mode_back = ok;
    if (!ok) {
      job.ok = false;
      job.error += std::string(job.error.empty() ? "" : "; ") + "the drive did not go back to " +
                   std::string(drives::to_string(config_.axes[axis].mode)) + " (0x6060): " + why +
                   ": it cannot follow setpoints; restart it (NMT reset) or jouled";
    }
    job.step = HomingJob::Step::kDone;
    job.since = Clock::now();
  }
}

void Daemon::homing_event(const Event& e) {
  const auto it = homing_.find(e.axis);
  if (it == homing_.end() || it->second.step != HomingJob::Step::kHoming) return;
  HomingJob& job = it->second;
  if (e.type == Event::Type::kHomingRefused) {
    job.error = "the cycle refused: " + std::string(to_string(e.reason));
  } else {
    job.ok = e.result == MoveResult::kCompleted;
    job.position_rad = e.measurement.final_position_rad;
    if (!job.ok) {
      job.error = std::string(to_string(e.reason)) + " (statusword " + canopen::hex16(e.error_code) + ": " +
                  std::string(drives::to_string(drives::decode_homing(e.error_code))) + ")";
    }
  }
  if (write_mode(e.axis, drives::to_mode(config_.axes[e.axis].mode))) {
    job.step = HomingJob::Step::kBack;
  } else {
    job.ok = false;
    job.error += "; cannot queue the switch back to the streaming mode";
    job.step = HomingJob::Step::kDone;  // the cycle gets kHomeDone, not ok: the axis stays unhomed
  }
}

void Daemon::finish_homing(std::size_t axis) {
  const auto it = homing_.find(axis);
  if (it == homing_.end()) return;
  const HomingJob job = it->second;
  homing_.erase(it);
  const config::AxisConfig& a = config_.axes[axis];
  const double elapsed = std::chrono::duration<double>(Clock::now() - job.started).count();
  if (job.ok) {
    log_.log(Priority::kNotice,
             "axis '" + a.name + "': homed (method " + std::to_string(a.homing->method) + ") in " +
                 profiles::format_number(std::round(elapsed * 100) / 100) + " s, at " +
                 profiles::format_number(job.position_rad) + " rad",
             log_.axis_fields(axis));
  } else {
    log_.log(Priority::kError, "axis '" + a.name + "': homing failed: " + job.error, log_.axis_fields(axis));
  }
  Json result = {{"axis", a.name}, {"homed", job.ok}, {"elapsed_s", elapsed}};
  if (job.ok) result["position_rad"] = job.position_rad;
  if (!job.ok) result["error"] = job.error;
  for (auto r = homing_requests_.begin(); r != homing_requests_.end();) {
    if ((r->axes & (AxisMask{1} << axis)) == 0) {
      ++r;
      continue;
    }
    r->results.push_back(result);
    r->axes &= ~(AxisMask{1} << axis);
    if (r->axes != 0) {
      ++r;
      continue;
    }
    bool all = true;
    for (const Json& x : r->results) all = all && x.value("homed", false);
    if (r->client) {
      Json body = {{"ok", all}, {"axes", r->results}};
      if (!all) body["error"] = "not every axis was homed";
      reply(*r->client, r->id, body);
    }
    r = homing_requests_.erase(r);
  }
}

}  // namespace joule::daemon
