// SPDX-License-Identifier: Apache-2.0
#include "joule/daemon/move_tracker.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>

#include "joule/canopen/hex.hpp"
#include "joule/canopen/sdo_abort.hpp"
#include "joule/drives/cia402.hpp"

namespace joule::daemon {

namespace {
MoveRecord::Result result_of(MoveResult r) noexcept {
  switch (r) {
    case MoveResult::kCompleted: return MoveRecord::Result::kCompleted;
    case MoveResult::kStopped: return MoveRecord::Result::kStopped;
    case MoveResult::kFault: return MoveRecord::Result::kFault;
    case MoveResult::kReplaced: return MoveRecord::Result::kReplaced;
  }
  return MoveRecord::Result::kFault;
}
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
}  // namespace

std::string_view to_string(MoveRecord::Result result) noexcept {
  switch (result) {
    case MoveRecord::Result::kCompleted: return "completed";
    case MoveRecord::Result::kStopped: return "stopped";
    case MoveRecord::Result::kFault: return "fault";
    case MoveRecord::Result::kRefused: return "refused";
    case MoveRecord::Result::kReplaced: return "replaced";
  }
  return "?";
}

nlohmann::json to_json(const MoveRecord& r) {
  if (r.result == MoveRecord::Result::kRefused)
    return {{"axis", r.planned.name}, {"result", "refused"}, {"reason", r.reason}};
  return MoveLog::record(r.finished, r.planned, r.reason, r.started_at, r.finished_at);
}

bool MoveTracker::submit(const PlannedMove& plan, std::uint32_t move, std::chrono::steady_clock::time_point now) {
  Command c = move_command(plan, move);
  Loading load;
  for (const PlannedAxis& p : plan.axes) {
    if (!p.drive_profile) continue;
    const PlannedAxis::DriveProfile& d = *p.drive_profile;
    if (d.target) {  // the drive's PDOs cannot carry the target
      if (!ports_.sdo.write({p.index, drives::od::kTargetPosition, 0, canopen::DataType::kInteger32, *d.target, move}))
        return false;
      ++load.pending;
    }
    for (const auto& [index, value] : {std::pair{drives::od::kProfileVelocity, d.velocity},
                                       {drives::od::kProfileAcceleration, d.acceleration},
                                       {drives::od::kProfileDeceleration, d.deceleration}}) {
      if (!ports_.sdo.write({p.index, index, 0, canopen::DataType::kUnsigned32, value, move})) return false;
      ++load.pending;
    }
    // The ramp: jerk-limited at the profile jerk (one jerk to every 0x60A4 sub-index the drive
    // has), or linear again after one (a drive without 0x6086 only has that one: see written).
    const std::uint8_t subs = config_.axes[p.index].profile_jerk_subs;
    if (subs > 0) {
      const std::int16_t type =
          d.jerk > 0 ? drives::motion_profile_type::kJerkLimitedRamp : drives::motion_profile_type::kLinearRamp;
      if (!ports_.sdo.write({p.index, drives::od::kMotionProfileType, 0, canopen::DataType::kInteger16, type, move}))
        return false;
      ++load.pending;
    }
    for (std::uint8_t sub = 1; d.jerk > 0 && sub <= subs; ++sub) {
      if (!ports_.sdo.write({p.index, drives::od::kProfileJerk, sub, canopen::DataType::kUnsigned32, d.jerk, move}))
        return false;
      ++load.pending;
    }
    load.axes |= AxisMask{1} << p.index;
  }
  if (load.pending == 0) return send(c, plan, now);
  load.command = c;
  loading_.emplace(move, std::move(load));
  return true;
}

// Over several buses: every bus's cycle starts it at the same instant of the real-time grid,
// far enough ahead for each to have it by then (it takes its commands once per period).
bool MoveTracker::send(Command& c, const PlannedMove& plan, std::chrono::steady_clock::time_point now) {
  std::chrono::nanoseconds longest{0};
  AxisMask buses = 0;
  for (const PlannedAxis& p : plan.axes) {
    const std::size_t bus = config_.axes[p.index].bus;
    buses |= AxisMask{1} << bus;
    longest = std::max<std::chrono::nanoseconds>(longest, config_.buses[bus].sync_period);
  }
  if ((buses & (buses - 1)) != 0) c.start_at = now + 3 * longest + std::chrono::milliseconds{2};
  return ports_.cycle.submit(c);
}

void MoveTracker::written(const SdoCompletion& done, std::chrono::steady_clock::time_point now) {
  const auto it = loading_.find(done.write.tag);
  if (it == loading_.end()) return;
  Loading& load = it->second;
  // A trapezoid's 0x6086 = 0 to a drive without 0x6086: its generator has the linear ramp only.
  const bool linear_without_type =
      done.write.index == drives::od::kMotionProfileType &&
      done.write.value == drives::motion_profile_type::kLinearRamp &&
      done.abort_code == static_cast<std::uint32_t>(canopen::SdoAbort::kObjectDoesNotExist);
  if (!done.ok && !linear_without_type && load.error.empty()) {
    load.error = "axis '" + config_.axes[done.write.axis].name + "': writing its profile to the drive (" +
                 canopen::object_address(done.write.index, done.write.sub) + ") failed: " + done.error;
  }
  if (--load.pending > 0) return;
  const std::uint32_t move = it->first;
  Loading finished = std::move(load);
  loading_.erase(it);
  if (!finished.error.empty()) return refuse(move, finished.error);
  const auto f = moves_.find(move);
  if (f == moves_.end()) return;  // not tracked (submit's caller gave up on it)
  if (!send(finished.command, f->second.plan, now)) refuse(move, "the cycle's command queue is full; try again");
}

std::string MoveTracker::loading(std::size_t axis) const {
  for (const auto& [move, load] : loading_) {
    if ((load.axes & (AxisMask{1} << axis)) != 0)
      return "axis '" + config_.axes[axis].name + "' is busy: move " + std::to_string(move) +
             "'s profile is being written to its drive";
  }
  return {};
}

void MoveTracker::cancel_loading(AxisMask axes, const std::string& why) {
  for (auto& [move, load] : loading_) {
    if ((load.command.axes & axes) != 0 && load.error.empty()) load.error = why;
  }
}

// Ended before any cycle had it: every axis's record says why.
void MoveTracker::refuse(std::uint32_t move, const std::string& why) {
  const auto it = moves_.find(move);
  if (it == moves_.end()) return;
  InFlight& f = it->second;
  for (std::size_t k = 0; k < f.plan.axes.size(); ++k) {
    MoveRecord r;
    r.axis = f.plan.axes[k].index;
    r.move = move;
    r.result = MoveRecord::Result::kRefused;
    r.reason = why;
    r.planned = f.plan.axes[k];
    f.records[k] = std::move(r);
  }
  f.refused = why;
  finish(it);
}

void MoveTracker::track(std::uint32_t move, PlannedMove plan, std::optional<ClientId> waiting, Json request_id) {
  if (tracked_) tracked_(move, plan);
  InFlight f{std::move(plan), waiting, std::move(request_id), {}, utc_timestamp(), {}};
  f.records.resize(f.plan.axes.size());
  moves_.emplace(move, std::move(f));
}

void MoveTracker::track_jog(std::uint32_t move, std::size_t axis, const Status& status) {
  PlannedAxis p;
  p.index = axis;
  p.name = config_.axes[axis].name;
  p.node = static_cast<canopen::NodeId>(config_.axes[axis].node);
  p.timing = "velocity";
  p.start_rad = status.axes[axis].reference_rad;
  p.target_rad = kNaN;  // wherever the commands take it
  p.predicted = {kNaN, kNaN, kNaN, kNaN, 0.0, kNaN};
  const profiles::Motor& motor = config_.axes[axis].motor.model;
  p.objective = motor.objective;
  p.regen_efficiency = motor.regen_efficiency;
  p.motoring_efficiency = motor.motoring_efficiency;
  auto it = moves_.find(move);
  if (it == moves_.end()) {
    PlannedMove plan;
    plan.axes.push_back(std::move(p));
    track(move, std::move(plan), std::nullopt, nullptr);
    return;
  }
  it->second.plan.axes.push_back(std::move(p));
  it->second.records.resize(it->second.plan.axes.size());
}

void MoveTracker::forget(ClientId client) {
  for (auto& [id, f] : moves_) {
    if (f.client == client) f.client.reset();
  }
}

void MoveTracker::abandon(const std::string& why) {
  for (auto& [id, f] : moves_) {
    if (f.client) ports_.reply(*f.client, f.request_id, {{"ok", false}, {"error", why}});
    f.client.reset();
  }
}

std::string MoveTracker::reason(const Event& e, const Status& status) const {
  if (e.reason == Reason::kBusDown) {
    return config_.buses[config_.axes[e.axis].bus].interface +
           (status.axes[e.axis].bus == BusState::kBusOff ? " is bus-off" : " is down");
  }
  return e.reason == Reason::kNone ? std::string() : std::string(to_string(e.reason));
}

void MoveTracker::on_finished(const Event& e, const Status& status) {
  const auto it = moves_.find(e.move_id);
  if (it == moves_.end()) return;
  InFlight& f = it->second;
  for (std::size_t k = 0; k < f.plan.axes.size(); ++k) {
    if (f.plan.axes[k].index != e.axis || f.records[k]) continue;
    MoveRecord r;
    r.axis = e.axis;
    r.move = e.move_id;
    r.result = result_of(e.result);
    r.reason = reason(e, status);
    r.planned = f.plan.axes[k];
    r.finished = e;
    r.started_at = f.started_at;
    r.finished_at = utc_timestamp();
    f.records[k] = std::move(r);
  }
  for (const auto& r : f.records) {
    if (!r) return;
  }
  finish(it);
}

void MoveTracker::on_refused(const Event& e) {
  const auto it = moves_.find(e.move_id);
  if (it == moves_.end()) return;
  InFlight& f = it->second;
  const std::string why =
      "move refused by the cycle: axis '" + config_.axes[e.axis].name + "': " + std::string(to_string(e.reason));
  // Over several buses, the others may have started it: they ramp down, and the move ends
  // (refused) with their records.
  const std::size_t bus = config_.axes[e.axis].bus;
  AxisMask started = 0;
  for (std::size_t k = 0; k < f.plan.axes.size(); ++k) {
    const std::size_t i = f.plan.axes[k].index;
    if (config_.axes[i].bus == bus) {
      MoveRecord r;
      r.axis = i;
      r.move = e.move_id;
      r.result = MoveRecord::Result::kRefused;
      r.reason = why;
      r.planned = f.plan.axes[k];
      f.records[k] = std::move(r);
    } else if (!f.records[k]) {
      started |= AxisMask{1} << i;
    }
  }
  if (f.refused.empty()) f.refused = why;
  if (started != 0) {
    Command stop;
    stop.type = Command::Type::kStop;
    stop.axes = started;
    if (!ports_.cycle.submit(stop))
      ports_.log.log(Priority::kError, "move " + std::to_string(e.move_id) +
                                           ": cannot stop its other axes: the cycle's command queue is full");
    return;
  }
  finish(it);  // every record is in: what ran is logged, the answer says why
}

void MoveTracker::log_record(const MoveRecord& r) {
  const MoveMeasurement& m = r.finished.measurement;
  const double measured_copper = m.energy_measured ? m.copper_j : kNaN;
  const double measured_electrical = m.energy_measured ? m.electrical_j : kNaN;
  const std::string result(to_string(r.result));
  ports_.metrics.count_move(r.planned.name, std::string(profiles::to_string(r.planned.plan.profile.kind())), result,
                            r.planned.predicted.copper_j, measured_copper, r.planned.predicted.electrical_j,
                            measured_electrical);
  char b[300];
  if (!m.energy_measured) {
    std::snprintf(b, sizeof b,
                  "move %u %s: %s, %.4g J copper predicted, energy not measured (the drive streams neither current "
                  "(0x6078) nor torque (0x6077) actual value), %.3g s",
                  r.move, r.planned.name.c_str(), result.c_str(), r.planned.predicted.copper_j, m.elapsed_s);
  } else {
    std::snprintf(b, sizeof b,
                  "move %u %s: %s, copper %.4g J measured, %.4g J predicted, electrical %.4g J measured, %.3g s",
                  r.move, r.planned.name.c_str(), result.c_str(), m.copper_j, r.planned.predicted.copper_j,
                  m.electrical_j, m.elapsed_s);
  }
  const std::string warning = energy_warning(m, r.planned.predicted.copper_j);
  std::string line = b;
  if (!warning.empty()) line += "; " + warning;
  LogFields fields;
  fields.message_id = message_id::kMoveEnded;
  fields.axis = r.planned.name;
  fields.node = static_cast<int>(config_.axes[r.axis].node);
  fields.move = r.move;
  fields.result = result;
  fields.energy_j = measured_electrical;
  fields.has_energy = std::isfinite(measured_electrical);
  ports_.log.log(r.result == MoveRecord::Result::kCompleted && warning.empty() ? Priority::kInfo : Priority::kWarning,
                 line, fields);
}

void MoveTracker::finish(std::map<std::uint32_t, InFlight>::iterator it) {
  const std::uint32_t move = it->first;
  InFlight f = std::move(it->second);
  moves_.erase(it);
  // What ran is logged; the axes of a bus that refused the move have no record but the answer's.
  std::vector<MoveRecord> ran;
  Json records = Json::array(), refused = Json::array();
  for (auto& r : f.records) {
    if (r->result == MoveRecord::Result::kRefused) {
      refused.push_back(to_json(*r));
    } else {
      records.push_back(to_json(*r));
      ran.push_back(std::move(*r));
    }
  }
  if (ran.empty()) {  // refused before any axis ran: nothing to log, the answer says why
    if (f.client) ports_.reply(*f.client, f.request_id, {{"ok", false}, {"error", f.refused}});
    if (ended_) ended_(move, ran, f.refused);
    return;
  }
  const std::error_code log_error = ports_.moves.append(std::vector<Json>(records.begin(), records.end()));
  for (const MoveRecord& r : ran) log_record(r);
  Json event = {{"event", "move"}, {"move", move}, {"records", records}};
  std::string log_problem;
  if (log_error) {
    log_problem = "cannot write " + ports_.moves.path() + ": " + log_error.message() + "; " +
                  std::to_string(ports_.moves.held()) +
                  " lines held in memory and written when it can take them (joulectl energy has the records)";
    ports_.log.limited(Priority::kError, "moves.jsonl", log_problem, with_id(message_id::kLogError));
    event["log_error"] = log_problem;
  }
  ports_.broadcast(event);
  if (f.client) {
    bool completed = refused.empty();
    for (const MoveRecord& r : ran) completed = completed && r.result == MoveRecord::Result::kCompleted;
    Json answer = {{"ok", completed}, {"move", move}, {"records", records}};
    if (!refused.empty()) {
      answer["error"] = f.refused;
      answer["refused"] = refused;
    }
    if (!log_problem.empty()) answer["log_error"] = log_problem;
    ports_.reply(*f.client, f.request_id, answer);
  }
  if (ended_) ended_(move, ran, f.refused);
}

}  // namespace joule::daemon
