#include "joule/daemon/daemon.hpp"

// The control socket's requests, carried out: the protocol (control_protocol.hpp) has checked
// them; what needs the daemon's state (is the node an axis, is jouled stopping, the cycle's
// command queue) is checked here.

#include <algorithm>
#include <cmath>
#include <stdexcept>

#include "joule/canopen/hex.hpp"
#include "joule/canopen/nmt.hpp"

namespace joule::daemon {
namespace {

constexpr auto kEnableWait = std::chrono::seconds{10};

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

void Daemon::reply(ClientId client, const Json& id, const Json& body) {
  control_->send(client, protocol::reply_line(id, body));
}

void Daemon::broadcast(const Json& event) {
  for (const auto& [client, w] : watchers_) control_->send(client, protocol::reply_line(w.first, event));
}

void Daemon::on_oversized(ClientId client) {
  reply(client, nullptr, protocol::oversized_body(ControlServer::kMaxLine));
}

void Daemon::on_close(ClientId client) {
  watchers_.erase(client);
  for (auto& [id, f] : in_flight_) {
    if (f.client == client) f.client.reset();
  }
  std::erase_if(waiters_, [&](const Waiter& w) { return w.client == client; });
  for (HomingRequest& r : homing_requests_) {
    if (r.client == client) r.client.reset();  // the homing goes on; nobody is answered
  }
  sdo_jobs_.drop_client(client);  // a job already on the bus finishes; the others are dropped
  if (identify_ && identify_->client == client) {
    identify_->client.reset();
    identify_abort("the client that asked for it went away");
  }
}

void Daemon::on_line(ClientId client, std::string_view line) {
  protocol::Parsed parsed = protocol::parse_request(line, axis_names_);
  if (!parsed.request && !parsed.error_reply) return;  // a blank line
  if (stopping_ && !parsed.cmd.empty() && !protocol::allowed_while_stopping(parsed.cmd)) {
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

Daemon::Json Daemon::handle(ClientId, const Json&, const protocol::StatusRequest&, bool&) { return status_json(); }

Daemon::Json Daemon::handle(ClientId client, const Json& id, const protocol::AxesCommand& r, bool& deferred) {
  Command c;
  c.type = r.type;
  c.axes = r.axes;
  if (r.type == Command::Type::kDisable) {
    // An axis with a brake comes to rest and is held until the brake has engaged.
    AxisMask braked = 0;
    for (std::size_t i = 0; i < config_.axes.size(); ++i) {
      if ((c.axes & (AxisMask{1} << i)) != 0 && has_brake(i)) braked |= AxisMask{1} << i;
    }
    engage_then_disable(braked);
    c.axes &= ~braked;
  }
  if (c.axes != 0 && !cycle_->submit(c)) throw std::runtime_error("the cycle's command queue is full; try again");
  c.axes = r.axes;
  if (!r.wait) return {{"ok", true}};
  Waiter w{r.type == Command::Type::kDisable ? Waiter::Kind::kDisabled
           : r.type == Command::Type::kStop  ? Waiter::Kind::kHolding
                                             : Waiter::Kind::kEnabled,
           client, id, c.axes, Clock::now() + kEnableWait};
  waiters_.push_back(w);
  deferred = true;
  return {};
}

Daemon::Json Daemon::handle(ClientId, const Json&, const protocol::ConfirmPosition& r, bool&) {
  Command c;
  c.type = Command::Type::kConfirmPosition;
  c.axes = r.axes;
  if (!cycle_->submit(c)) throw std::runtime_error("the cycle's command queue is full; try again");
  for (std::size_t i = 0; i < config_.axes.size(); ++i) {
    if (c.axes & (AxisMask{1} << i)) log(5, "axis '" + config_.axes[i].name + "': position confirmed by a client");
  }
  return {{"ok", true}};
}

Daemon::Json Daemon::handle(ClientId client, const Json& id, const protocol::MoveCommand& r, bool& deferred) {
  PlannedMove plan = plan_move(config_, cycle_->status(), r.move);
  for (const PlannedAxis& p : plan.axes) {
    if (std::string why = brake_refusal(p.index); !why.empty()) throw std::runtime_error(why);
  }
  const std::uint32_t move_id = next_move_id_++;
  const Command c = move_command(plan, move_id);
  if (!cycle_->submit(c)) throw std::runtime_error("the cycle's command queue is full; try again");
  const Json axes = protocol::planned_axes(plan);
  InFlight f{std::move(plan), std::nullopt, id, {}, utc_timestamp()};
  f.records.resize(f.plan.axes.size());
  Json accepted = {{"ok", true},
                   {"move", move_id},
                   {"duration_s", f.plan.duration_s},
                   {"deadline_bound", f.plan.deadline_bound},
                   {"axes", axes}};
  if (r.wait) {
    f.client = client;
    deferred = true;
    // The plan goes out with the final answer too, so the waiting client sees both.
    reply(client, id,
          {{"ok", true}, {"accepted", true}, {"move", move_id}, {"duration_s", f.plan.duration_s}, {"axes", axes}});
  }
  in_flight_.emplace(move_id, std::move(f));
  return accepted;
}

Daemon::Json Daemon::handle(ClientId, const Json&, const protocol::EnergyQuery& r, bool&) {
  const Status& s = cycle_->status();
  Json totals = Json::array();
  for (std::size_t i = 0; i < config_.axes.size(); ++i) {
    totals.push_back(
        {{"axis", config_.axes[i].name}, {"copper_j", s.axes[i].copper_j}, {"electrical_j", s.axes[i].electrical_j}});
  }
  return {{"ok", true}, {"moves", moves_.last(r.last)}, {"since_start", totals}};
}

Daemon::Json Daemon::handle(ClientId, const Json&, const protocol::NmtRequest& r, bool&) {
  if (auto ec = send_nmt(r.command, r.node)) throw std::runtime_error(ec.message());
  return {{"ok", true}};
}

Daemon::Json Daemon::handle(ClientId client, const Json& id, const protocol::SdoRequest& r, bool& deferred) {
  if (!worker_->has_node(r.node))
    throw std::invalid_argument("node " + std::to_string(r.node) + " is not an axis of this configuration");
  sdo_jobs_.push(client, id, r);
  deferred = true;
  run_sdo_jobs();
  return {};
}

Daemon::Json Daemon::handle(ClientId client, const Json& id, const protocol::Watch& r, bool&) {
  watchers_[client] = {id, r.period};
  return {{"ok", true}, {"watching", true}, {"period_ms", r.period.count()}};
}

Daemon::Json Daemon::handle(ClientId client, const Json&, const protocol::Unwatch&, bool&) {
  watchers_.erase(client);
  return {{"ok", true}, {"watching", false}};
}

void Daemon::run_sdo_jobs() {
  sdo_jobs_.run(
      *worker_, [this](canopen::NodeId node) { return reconfiguring(node); }, Clock::now(),
      [this](ClientId client, const Json& id, const Json& body) {
        if (client == kBrakeClient) {
          brake_written(id, body);
        } else if (client == kHomingClient) {
          homing_written(id, body);
        } else {
          reply(client, id, body);
        }
      });
}

void Daemon::check_waiters() {
  if (waiters_.empty()) return;
  const Status& s = cycle_->status();
  const auto now = Clock::now();
  std::erase_if(waiters_, [&](const Waiter& w) {
    bool done = true;
    std::string failure;
    for (std::size_t i = 0; i < config_.axes.size(); ++i) {
      if ((w.axes & (AxisMask{1} << i)) == 0) continue;
      const AxisStatus& a = s.axes[i];
      switch (w.kind) {
        case Waiter::Kind::kEnabled:
          if (a.enable == drives::EnableStatus::kFailed)
            failure = "axis '" + config_.axes[i].name + "' cannot be enabled (state " +
                      std::string(drives::to_string(a.state)) + ", error code " + canopen::hex16(a.last_error_code) +
                      ")";
          done = done && a.state == drives::State::kOperationEnabled && a.enable == drives::EnableStatus::kEnabled;
          break;
        case Waiter::Kind::kDisabled: done = done && a.state != drives::State::kOperationEnabled; break;
        case Waiter::Kind::kHolding: done = done && a.phase == Phase::kHolding; break;
      }
    }
    if (!failure.empty()) {
      reply(w.client, w.id, {{"ok", false}, {"error", failure}});
      return true;
    }
    if (done) {
      reply(w.client, w.id, {{"ok", true}});
      return true;
    }
    if (now > w.deadline) {
      reply(w.client, w.id, {{"ok", false}, {"error", "timed out waiting for the axes"}});
      return true;
    }
    return false;
  });
}

void Daemon::send_watch_updates() {
  const auto now = Clock::now();
  if (watchers_.empty() || now < next_watch_) return;
  std::chrono::milliseconds shortest{60000};
  for (const auto& [c, w] : watchers_) shortest = std::min(shortest, w.second);
  next_watch_ = now + shortest;
  Json s = status_json();
  s.erase("ok");
  s["event"] = "status";
  broadcast(s);
}

Daemon::Json Daemon::status_json() {
  const Status& s = cycle_->status();
  Json axes = Json::array();
  for (std::size_t i = 0; i < config_.axes.size(); ++i) {
    const AxisStatus& a = s.axes[i];
    const config::AxisConfig& c = config_.axes[i];
    axes.push_back({{"axis", c.name},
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
                    {"phase", std::string(to_string(a.phase))},
                    {"move", a.move_id},
                    {"position_rad", a.position_rad},
                    {"velocity_rad_s", a.velocity_rad_s},
                    {"current_a", std::isfinite(a.current_a) ? Json(a.current_a) : Json()},
                    {"reference_rad", a.reference_rad},
                    {"last_error_code", canopen::hex16(a.last_error_code)},
                    {"copper_j", a.copper_j},
                    {"electrical_j", a.electrical_j}});
    if (has_brake(i)) {
      static constexpr const char* kBrake[] = {"engaged", "releasing", "released", "stopping", "engaging"};
      axes.back()["brake"] = kBrake[static_cast<int>(brakes_[i].phase)];
    }
  }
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
  Json sync = {{"source", std::string(to_string(s.sync_source))}, {"counter", config_.bus.sync_counter}};
  if (s.sync_source == SyncSource::kKernel) {
    sync["heard"] = s.stats.own_syncs;
    sync["interval_us"] = s.stats.sync_interval_us;
    sync["phase_us"] = us(s.stats.sync_phase_ns);
    sync["worst_phase_us"] = us(s.stats.sync_worst_phase_ns);
    sync["timer_latency_us"] = us(s.stats.sync_latency_estimate_ns);
    sync["cycle_offset_us"] = us(config::cycle_phase(config_).count());
  }
  return {{"ok", true},
          {"interface", config_.bus.interface},
          {"bus", std::string(to_string(s.bus))},
          {"period_ms", std::chrono::duration<double, std::milli>(cycle_->period()).count()},
          {"realtime", rt_ && rt_->realtime()},
          {"stopping", stopping_},
          {"cycle", s.cycle},
          {"bus_load", config_.bus_load},
          {"sync", sync},
          {"moves_log", {{"held_lines", moves_.held()}, {"dropped_lines", moves_.dropped()}}},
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
            {"error_passive", s.bus_stats.error_passive}}},
          {"axes", axes}};
}

}  // namespace joule::daemon
