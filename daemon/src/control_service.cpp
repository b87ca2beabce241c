// SPDX-License-Identifier: Apache-2.0
#include "joule/daemon/control_service.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>

#include "joule/canopen/hex.hpp"
#include "joule/canopen/nmt.hpp"

namespace joule::daemon {
namespace {

const char* enable_name(drives::EnableStatus s) {
  switch (s) {
    case drives::EnableStatus::kIdle: return "idle";
    case drives::EnableStatus::kInProgress: return "enabling";
    case drives::EnableStatus::kEnabled: return "enabled";
    case drives::EnableStatus::kFailed: return "failed";
  }
  return "?";
}

}  // namespace

ControlService::ControlService(const config::Config& config, Ports ports)
    : config_(config),
      ports_(std::move(ports)),
      watchers_([this](ClientId c, const std::string& line) { ports_.send(c, line); }),
      waiters_(config, [this](ClientId c, const Json& id, const Json& body) { reply(c, id, body); }) {
  for (const auto& a : config_.axes) axis_names_.push_back(a.name);
}

void ControlService::reply(ClientId client, const Json& id, const Json& body) {
  ports_.send(client, protocol::reply_line(id, body));
}

void ControlService::on_oversized(ClientId client) {
  reply(client, nullptr, protocol::oversized_body(ControlServer::kMaxLine));
}

void ControlService::on_close(ClientId client) {
  watchers_.unwatch(client);
  ports_.moves.forget(client);
  waiters_.forget(client);
  ports_.homing.forget(client);      // the homing goes on; nobody is answered
  ports_.buses.drop_client(client);  // one already on the bus finishes; the others are dropped
  ports_.identification.forget(client);
}

void ControlService::on_line(ClientId client, std::string_view line) {
  protocol::Parsed parsed = protocol::parse_request(line, axis_names_);
  if (!parsed.request && !parsed.error_reply) return;  // a blank line
  if (ports_.stopping() && !parsed.cmd.empty() && !protocol::allowed_while_stopping(parsed.cmd)) {
    reply(client, parsed.request ? parsed.request->id : Json(), protocol::error_body("jouled is stopping"));
    return;
  }
  if (!parsed.request) {
    reply(client, nullptr, *parsed.error_reply);
    return;
  }
  const protocol::Request& request = *parsed.request;
  bool deferred = false;
  Json body;
  try {
    body = std::visit([&](const auto& r) { return handle(client, request.id, r, deferred); }, request.body);
  } catch (const MoveRefused& e) {
    body = protocol::refused_body(e);
  } catch (const std::exception& e) {
    body = protocol::error_body(e.what());
  }
  if (!deferred) reply(client, request.id, body);
}

ControlService::Json ControlService::handle(ClientId, const Json&, const protocol::StatusRequest&, bool&) {
  return status_json();
}

ControlService::Json ControlService::handle(ClientId client, const Json& id, const protocol::AxesCommand& r,
                                            bool& deferred) {
  Command c;
  c.type = r.type;
  c.axes = r.axes;
  // A move whose trapezoid is still on its way to a PP drive does not start after a stop.
  if (r.type == Command::Type::kStop || r.type == Command::Type::kDisable)
    ports_.moves.cancel_loading(c.axes,
                                "stopped before it started (a stop or disable came while its trapezoid was "
                                "being written to the drive)");
  if (r.type == Command::Type::kDisable) {
    // An axis with a brake comes to rest and is held until the brake has engaged.
    const AxisMask braked = ports_.brakes.braked(c.axes);
    ports_.brakes.stop_then_disable(braked, ports_.status.status());
    c.axes &= ~braked;
  }
  if (c.axes != 0 && !ports_.cycle.submit(c)) throw std::runtime_error("the cycle's command queue is full; try again");
  c.axes = r.axes;
  if (!r.wait) return {{"ok", true}};
  waiters_.add(r.type == Command::Type::kDisable ? AxisWaiters::Until::kDisabled
               : r.type == Command::Type::kStop  ? AxisWaiters::Until::kHolding
                                                 : AxisWaiters::Until::kEnabled,
               client, id, c.axes, Clock::now() + kEnableWait);
  deferred = true;
  return {};
}

ControlService::Json ControlService::handle(ClientId, const Json&, const protocol::ConfirmPosition& r, bool&) {
  Command c;
  c.type = Command::Type::kConfirmPosition;
  c.axes = r.axes;
  if (!ports_.cycle.submit(c)) throw std::runtime_error("the cycle's command queue is full; try again");
  for (std::size_t i = 0; i < config_.axes.size(); ++i) {
    if (c.axes & (AxisMask{1} << i))
      ports_.log.log(Priority::kNotice, "axis '" + config_.axes[i].name + "': position confirmed by a client");
  }
  return {{"ok", true}};
}

ControlService::Json ControlService::handle(ClientId client, const Json& id, const protocol::MoveCommand& r,
                                            bool& deferred) {
  PlannedMove plan = plan_move(config_, ports_.status.status(), r.move);
  for (const PlannedAxis& p : plan.axes) {
    if (std::string why = ports_.brakes.refusal(p.index); !why.empty()) throw std::runtime_error(why);
    if (std::string why = ports_.moves.loading(p.index); !why.empty()) throw std::runtime_error(why);
  }
  const std::uint32_t move_id = ports_.moves.next_id();
  if (!ports_.moves.submit(plan, move_id, Clock::now()))
    throw std::runtime_error("the cycle's command queue is full; try again");
  const Json axes = protocol::planned_axes(plan);
  const Json accepted = {{"ok", true},
                         {"move", move_id},
                         {"duration_s", plan.duration_s},
                         {"deadline_bound", plan.deadline_bound},
                         {"axes", axes}};
  std::optional<ClientId> waiting;
  if (r.wait) {
    waiting = client;
    deferred = true;
    // The plan goes out with the final answer too, so the waiting client sees both.
    reply(client, id,
          {{"ok", true}, {"accepted", true}, {"move", move_id}, {"duration_s", plan.duration_s}, {"axes", axes}});
  }
  ports_.moves.track(move_id, std::move(plan), waiting, id);
  return accepted;
}

ControlService::Json ControlService::handle(ClientId, const Json&, const protocol::EnergyQuery& r, bool&) {
  const Status& s = ports_.status.status();
  Json totals = Json::array();
  for (std::size_t i = 0; i < config_.axes.size(); ++i) {
    totals.push_back(
        {{"axis", config_.axes[i].name}, {"copper_j", s.axes[i].copper_j}, {"electrical_j", s.axes[i].electrical_j}});
  }
  Json out = {{"ok", true}, {"moves", ports_.move_log.last(r.last)}, {"since_start", totals}};
  if (!config_.dc_buses.empty() && ports_.dc_buses) {
    out["dc_buses"] = ports_.dc_buses();
    out["dc_bus_records"] = ports_.dc_bus_records(r.last);
  }
  return out;
}

ControlService::Json ControlService::handle(ClientId, const Json&, const protocol::NmtRequest& r, bool&) {
  // "all" without a bus: every node on every bus.
  if (r.node == 0 && r.bus.empty()) {
    for (std::size_t b = 0; b < config_.buses.size(); ++b) {
      if (auto ec = ports_.buses.send_nmt(b, r.command, 0))
        throw std::runtime_error(config_.buses[b].interface + ": " + ec.message());
    }
    return {{"ok", true}};
  }
  const std::size_t b = bus_for(r.bus, r.node == 0 ? std::nullopt : std::optional<unsigned>(r.node));
  if (auto ec = ports_.buses.send_nmt(b, r.command, r.node)) throw std::runtime_error(ec.message());
  return {{"ok", true}};
}

ControlService::Json ControlService::handle(ClientId client, const Json& id, const protocol::SdoRequest& r,
                                            bool& deferred) {
  const std::size_t b = bus_for(r.bus, r.node);
  if (!ports_.buses.has_node(b, r.node))
    throw std::invalid_argument("node " + std::to_string(r.node) + " is not an axis of this configuration" +
                                (config_.buses.size() > 1 ? " on bus '" + config_.buses[b].name + "'" : ""));
  ports_.buses.queue_sdo(b, client, id, r);
  deferred = true;
  return {};
}

ControlService::Json ControlService::handle(ClientId client, const Json& id, const protocol::Watch& r, bool&) {
  watchers_.watch(client, id, r.period);
  return {{"ok", true}, {"watching", true}, {"period_ms", r.period.count()}};
}

ControlService::Json ControlService::handle(ClientId client, const Json& id, const protocol::Home& r, bool& deferred) {
  ports_.homing.request(r.axes, client, id, ports_.status.status(), Clock::now());
  deferred = true;
  return {};
}

ControlService::Json ControlService::handle(ClientId, const Json&, const protocol::VelocityCommand& r, bool&) {
  const Status& status = ports_.status.status();
  Command c;
  c.type = Command::Type::kVelocity;
  std::chrono::milliseconds timeout{60000};
  Json axes = Json::array();
  for (const auto& [i, v] : r.velocities) {
    if ((c.axes & (AxisMask{1} << i)) != 0) throw MoveRefused("axis '" + config_.axes[i].name + "' is named twice");
    check_velocity(config_, status, i, v);
    if (std::string why = ports_.brakes.refusal(i); !why.empty()) throw std::runtime_error(why);
    c.axes |= AxisMask{1} << i;
    c.velocity_rad_s[i] = v;
    timeout = std::min(timeout, config_.axes[i].velocity_commands.timeout);
    axes.push_back({{"axis", config_.axes[i].name},
                    {"velocity_rad_s", v},
                    {"jogging", status.axes[i].jogging},
                    {"move", status.axes[i].jogging ? Json(status.axes[i].move_id) : Json()}});
  }
  c.timeout = r.timeout.value_or(timeout);
  // A jog's record is opened when the cycle starts it (kJogStarted), under this id.
  c.move_id = ports_.moves.next_id();
  if (!ports_.cycle.submit(c)) throw std::runtime_error("the cycle's command queue is full; try again");
  return {{"ok", true}, {"move", c.move_id}, {"timeout_ms", c.timeout.count()}, {"axes", axes}};
}

ControlService::Json ControlService::handle(ClientId client, const Json& id, const protocol::Identify& r,
                                            bool& deferred) {
  ports_.identification.request(r, client, id);
  deferred = true;
  return {};
}

ControlService::Json ControlService::handle(ClientId client, const Json&, const protocol::Unwatch&, bool&) {
  watchers_.unwatch(client);
  return {{"ok", true}, {"watching", false}};
}

void ControlService::update(Clock::time_point now) {
  waiters_.update(ports_.status.status(), now);
  if (!watchers_.status_due(now)) return;
  Json s = status_json();
  s.erase("ok");
  s["event"] = "status";
  watchers_.broadcast(s);
}

ControlService::Json ControlService::status_json() {
  const Status& s = ports_.status.status();
  Json axes = Json::array();
  for (std::size_t i = 0; i < config_.axes.size(); ++i) {
    const AxisStatus& a = s.axes[i];
    const config::AxisConfig& c = config_.axes[i];
    axes.push_back({{"axis", c.name},
                    {"bus", config_.buses[c.bus].name},
                    {"node_id", c.node},
                    {"mode", std::string(drives::to_string(c.mode))},
                    {"state", std::string(drives::to_string(a.state))},
                    {"statusword", canopen::hex16(a.statusword)},
                    {"enable", enable_name(a.enable)},
                    {"nmt", a.nmt_heard ? std::string(canopen::to_string(static_cast<canopen::NmtState>(a.nmt_state)))
                                        : "unknown"},
                    {"lost", a.lost},
                    {"position_unverified", a.position_unverified},
                    {"homed", a.homed},
                    {"phase", a.jogging ? std::string("jogging") : std::string(to_string(a.phase))},
                    {"move", a.move_id},
                    {"position_rad", a.position_rad},
                    {"velocity_rad_s", a.velocity_rad_s},
                    {"current_a", std::isfinite(a.current_a) ? Json(a.current_a) : Json()},
                    {"reference_rad", a.reference_rad},
                    {"last_error_code", canopen::hex16(a.last_error_code)},
                    {"copper_j", a.copper_j},
                    {"electrical_j", a.electrical_j}});
    if (ports_.brakes.has_brake(i)) axes.back()["brake"] = BrakeSequencer::to_string(ports_.brakes.phase(i));
  }
  Json buses = Json::array();
  for (std::size_t b = 0; b < config_.buses.size(); ++b) buses.push_back(bus_json(b, ports_.bus_status(b)));
  // The top level: the whole machine (the worst bus state, every bus's counters), with the first
  // bus's interface, period and SYNC (one bus: its own); `buses` has each.
  Json all = bus_json(0, s);
  all["ok"] = true;
  all["bus"] = std::string(to_string(s.bus));
  all["interface"] = config_.buses.front().interface;
  all["sync"] = buses[0]["sync"];
  all["realtime"] = ports_.realtime();
  all["stopping"] = ports_.stopping();
  all["moves_log"] = {{"held_lines", ports_.move_log.held()}, {"dropped_lines", ports_.move_log.dropped()}};
  all["stop_all_on_fault"] = config_.stop_all_on_fault;
  all["buses"] = buses;
  all["axes"] = axes;
  if (!config_.dc_buses.empty() && ports_.dc_buses) all["dc_buses"] = ports_.dc_buses();
  all.erase("name");
  return all;
}

// One bus (or, from status_json, the machine's merged status): its state, SYNC and counters.
ControlService::Json ControlService::bus_json(std::size_t bus, const Status& s) const {
  const config::BusConfig& bc = config_.buses[bus];
  // Percentiles of the wake-up latency, each the upper edge of its bin (1 µs wide to 200 µs).
  const LatencyHistogram& h = s.stats.latency;
  auto us = [](std::int64_t ns) { return static_cast<double>(ns) / 1000.0; };
  Json bins = Json::array();  // [upper edge µs, count] of the bins that are not empty
  for (std::size_t b = 0; b < h.counts.size(); ++b) {
    if (h.counts[b] != 0)
      bins.push_back({b + 1 < h.counts.size() ? us(LatencyHistogram::upper_ns(b)) : -1.0, h.counts[b]});
  }
  const Json latency = {{"p50_us", us(h.quantile_ns(0.5))},
                        {"p99_us", us(h.quantile_ns(0.99))},
                        {"p999_us", us(h.quantile_ns(0.999))},
                        {"max_us", us(s.stats.worst_latency_ns)},
                        {"samples", h.total},
                        {"histogram", bins}};
  Json sync = {{"source", std::string(to_string(s.sync_source))}, {"counter", bc.sync_counter}};
  if (s.sync_source == SyncSource::kKernel) {
    sync["heard"] = s.stats.own_syncs;
    sync["interval_us"] = s.stats.sync_interval_us;
    sync["phase_us"] = us(s.stats.sync_phase_ns);
    sync["worst_phase_us"] = us(s.stats.sync_worst_phase_ns);
    sync["timer_latency_us"] = us(s.stats.sync_latency_estimate_ns);
    sync["cycle_offset_us"] = us(config::cycle_phase(config_, bus).count());
  }
  return {{"name", bc.name},
          {"interface", bc.interface},
          {"bus", std::string(to_string(s.bus))},
          {"period_ms", std::chrono::duration<double, std::milli>(bc.sync_period).count()},
          {"cycle", s.cycle},
          {"bus_load", bc.load},
          {"sync", sync},
          {"stats",
           {{"cycles", s.stats.cycles},
            {"overruns", s.stats.overruns},
            {"worst_latency_us", static_cast<double>(s.stats.worst_latency_ns) / 1000.0},
            {"last_latency_us", static_cast<double>(s.stats.last_latency_ns) / 1000.0},
            {"worst_work_us", static_cast<double>(s.stats.worst_work_ns) / 1000.0},
            {"latency", latency},
            {"late_cycles", s.stats.late_cycles},
            {"skipped_periods", s.stats.skipped_periods},
            {"event_queue_full", s.stats.event_queue_full},
            {"trace_dropped", s.stats.trace_dropped},
            {"send_errors", s.stats.send_errors},
            {"tx_failed", s.bus_stats.tx_failed},
            {"rx_dropped", s.bus_stats.rx_dropped},
            {"bus_off", s.bus_stats.bus_off},
            {"error_passive", s.bus_stats.error_passive}}}};
}

std::size_t ControlService::bus_for(const std::string& name, std::optional<unsigned> node) const {
  std::string known;
  for (const auto& b : config_.buses) known += (known.empty() ? "" : ", ") + b.name;
  if (!name.empty()) {
    for (std::size_t b = 0; b < config_.buses.size(); ++b) {
      if (config_.buses[b].name == name) return b;
    }
    throw std::runtime_error("no bus '" + name + "' (buses: " + known + ")");
  }
  if (config_.buses.size() == 1) return 0;
  std::optional<std::size_t> found;
  for (const auto& a : config_.axes) {
    if (!node || a.node != *node) continue;
    if (found && *found != a.bus)
      throw std::runtime_error("node " + std::to_string(*node) + " is on more than one bus: name the bus (" + known +
                               ")");
    found = a.bus;
  }
  if (!found) throw std::runtime_error("several buses: name the bus (" + known + ")");
  return *found;
}

}  // namespace joule::daemon
