// SPDX-License-Identifier: Apache-2.0
#include "joule/daemon/identification.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <stdexcept>

#include "joule/daemon/logs.hpp"
#include "joule/daemon/move_log.hpp"
#include "joule/daemon/planner.hpp"
#include "joule/profiles/kind.hpp"

namespace joule::daemon {
namespace {

std::string g(double v) { return profiles::format_number(v); }

}  // namespace

void Identification::check(const protocol::Identify& r, const AxisStatus& s) const {
  if (job_) throw std::runtime_error("axis '" + config_.axes[job_->axis].name + "' is being identified: one at a time");
  const config::AxisConfig& a = config_.axes[r.axis];
  if (s.state != drives::State::kOperationEnabled || s.enable != drives::EnableStatus::kEnabled) {
    throw std::runtime_error("axis '" + a.name + "' is not enabled (" + std::string(drives::to_string(s.state)) +
                             "): enable it first");
  }
  if (s.phase != Phase::kHolding) throw std::runtime_error("axis '" + a.name + "' is moving: stop it first");
  // The excitation is moves like a client's: the same gates.
  if (std::string why = ports_.brakes.refusal(r.axis); !why.empty()) throw std::runtime_error(why);
  if (!s.homed) throw std::runtime_error("axis '" + a.name + "' is not homed: joulectl home " + a.name + " first");
  if (!(a.motor.model.torque_constant_nm_a > 0)) {
    throw std::runtime_error("axis '" + a.name + "': motor.torque_constant is needed to turn current into torque");
  }
}

void Identification::request(const protocol::Identify& r, ClientId client, const Json& id) {
  const AxisStatus& s = ports_.status.status().axes[r.axis];
  check(r, s);
  const config::AxisConfig& a = config_.axes[r.axis];
  const double start = s.position_rad;
  // Out and back on the side the position limits allow.
  double target = start + r.travel_rad;
  if (target > a.limits.position_max_rad) target = start - r.travel_rad;
  if (target < a.limits.position_min_rad || target > a.limits.position_max_rad) {
    throw std::runtime_error("axis '" + a.name + "': a travel of " + g(r.travel_rad) + " rad from " + g(start) +
                             " rad leaves the position limits [" + g(a.limits.position_min_rad) + ", " +
                             g(a.limits.position_max_rad) + "]: give a smaller --travel");
  }
  const profiles::Limits limits = planning_limits(a, {});
  const double period_s = std::chrono::duration<double>(config_.buses[a.bus].sync_period).count();
  const double fastest = std::max(
      profiles::minimum_duration(profiles::Kind::kSCurve, r.travel_rad, limits).duration_s * 1.02, 60 * period_s);
  Job job;
  job.axis = r.axis;
  job.client = client;
  job.id = id;
  job.apply = r.apply;
  double total = 0;
  for (double f : {1.0, 1.6, 2.5, 4.0}) {
    job.steps.emplace_back(target, f * fastest);
    job.steps.emplace_back(start, f * fastest);
    total += 2 * (f * fastest + 0.2);
  }
  const profiles::Motor motor = axis_motor(a);
  job.gear_ratio = motor.gear_ratio;
  job.torque_constant_nm_a = motor.torque_constant_nm_a;
  job_ = std::move(job);
  ports_.samples.sample_axes(AxisMask{1} << r.axis);
  ports_.log.log(Priority::kNotice, "axis '" + a.name + "': identifying: 8 moves of " + g(std::abs(target - start)) +
                                        " rad from " + g(start) + " rad, about " + g(total) + " s");
  try {
    next();
  } catch (...) {
    ports_.samples.sample_axes(0);
    job_.reset();
    throw;
  }
  ports_.reply(client, id, {{"ok", true}, {"accepted", true}, {"axis", a.name}, {"duration_s", total}, {"moves", 8}});
}

void Identification::next() {
  Job& j = *job_;
  if (j.next >= j.steps.size()) {
    finish();
    return;
  }
  const auto [target, duration] = j.steps[j.next++];
  MoveRequest m;
  m.targets.push_back({config_.axes[j.axis].name, target});
  m.duration_s = duration;
  // A PP drive's generator runs trapezoids only.
  m.kind = config_.axes[j.axis].mode == drives::StreamMode::kPp ? profiles::Kind::kTrapezoid : profiles::Kind::kSCurve;
  PlannedMove plan = plan_move(config_, ports_.status.status(), m);  // throws MoveRefused, with why
  const std::uint32_t move = ports_.moves.next_id();
  if (!ports_.moves.submit(plan, move, std::chrono::steady_clock::now()))
    throw std::runtime_error("the cycle's command queue is full");
  ports_.moves.track(move, std::move(plan), std::nullopt, Json());
  j.move = move;
}

void Identification::on_sample(const TraceSample& t) {
  if (!job_) return;
  Job& j = *job_;
  if (t.axis != j.axis || t.feedback == 0) return;
  if (j.samples.empty()) j.first_feedback = t.feedback;
  if (t.feedback < j.first_feedback) return;
  const std::uint64_t index = t.feedback - j.first_feedback;
  if (index >= kMaxSamples) return;
  if (index >= j.samples.size()) j.samples.resize(index + 1, profiles::IdentifySample{0.0, 0.0, false});
  profiles::IdentifySample& s = j.samples[index];
  s.position_rad = t.position_rad * j.gear_ratio;
  s.torque_nm = t.current_a * j.torque_constant_nm_a;
  s.torque_mean_nm = t.current_mean_a * j.torque_constant_nm_a;  // NaN when the drive does not stream it
  s.valid = std::isfinite(t.position_rad) && std::isfinite(t.current_a) &&
            (config_.axes[j.axis].current_mean_index == 0 || std::isfinite(t.current_mean_a));
}

void Identification::on_move_ended(std::uint32_t move, const std::vector<MoveRecord>& records,
                                   const std::string& refused) {
  if (!job_ || job_->move != move) return;
  if (records.empty()) {
    abort(refused);
    return;
  }
  for (const MoveRecord& r : records) {
    if (r.result != MoveRecord::Result::kCompleted) {
      abort("an excitation move ended early (" + std::string(to_string(r.result)) +
            (r.reason.empty() ? "" : ": " + r.reason) + ")");
      return;
    }
  }
  try {
    next();
  } catch (const std::exception& e) {
    abort(std::string("the next excitation move was refused: ") + e.what());
  }
}

void Identification::forget(ClientId client) {
  if (!job_ || job_->client != client) return;
  job_->client.reset();
  abort("the client that asked for it went away");
}

void Identification::abort(const std::string& why) {
  if (!job_) return;
  ports_.samples.sample_axes(0);
  const std::string name = config_.axes[job_->axis].name;
  if (ports_.moves.tracking(job_->move)) {
    Command c;
    c.type = Command::Type::kStop;
    c.axes = AxisMask{1} << job_->axis;
    if (!ports_.cycle.submit(c))
      ports_.log.log(Priority::kError, "axis '" + name +
                                           "': cannot stop the identification move: the cycle's command queue is "
                                           "full; it ends by itself");
  }
  ports_.log.log(Priority::kWarning, "axis '" + name + "': identification abandoned: " + why);
  if (job_->client)
    ports_.reply(*job_->client, job_->id, protocol::error_body("identification of '" + name + "' abandoned: " + why));
  job_.reset();
}

Identification::Json Identification::report(const Job& j, const profiles::MotorFit& f, bool& applied) {
  config::AxisConfig& a = config_.axes[j.axis];
  Json body = {{"axis", a.name},
               {"inertia_kg_m2", f.inertia_kg_m2},
               {"inertia_kg_m2_stderr", f.inertia_stderr},
               {"viscous_nm_s_rad", f.viscous_nm_s_rad},
               {"viscous_nm_s_rad_stderr", f.viscous_stderr},
               {"coulomb_nm", f.coulomb_nm},
               {"coulomb_nm_stderr", f.coulomb_stderr},
               {"load_nm", f.load_nm},
               {"load_nm_stderr", f.load_stderr},
               {"r2", f.r2},
               {"condition", f.condition},
               {"samples", f.samples},
               {"samples_used", f.used},
               {"max_speed_rad_s", f.max_speed_rad_s},
               {"max_acceleration_rad_s2", f.max_acceleration_rad_s2},
               {"rms_residual_nm", f.rms_residual_nm}};
  const profiles::Motor& m = a.motor.model;
  std::string yaml = "motor: {inertia: " + g(f.inertia_kg_m2) + ", resistance: " + g(m.resistance_ohm) +
                     ", torque_constant: " + g(m.torque_constant_nm_a) +
                     ", viscous: " + g(std::max(0.0, f.viscous_nm_s_rad)) +
                     ", constant_torque: " + g(std::max(0.0, f.coulomb_nm));
  if (a.motor.rated_current_a > 0) yaml += ", rated_current: " + g(a.motor.rated_current_a);
  if (m.standby_power_w > 0) yaml += ", standby_power: " + g(m.standby_power_w);
  yaml += "}\n# identified " + utc_timestamp() + " by jouled from " + std::to_string(f.used) + " samples, R² " +
          g(f.r2) + "; constant load " + g(f.load_nm) + " N·m (not part of the energy model)\n";
  body["motor_yaml"] = yaml;
  // The raw samples beside the plot, for a fit of one's own.
  if (auto p = write_identify_samples(config_.log.directory, a.name, j.samples); !p.empty()) body["samples_csv"] = p;
  const std::string title = "identify " + a.name + ": J " + g(f.inertia_kg_m2) + " kg·m², b " + g(f.viscous_nm_s_rad) +
                            " N·m·s/rad, τc " + g(f.coulomb_nm) + " N·m, τL " + g(f.load_nm) + " N·m, R² " + g(f.r2);
  if (auto p = write_identify_plot(config_.log.directory, a.name, f, title); !p.empty()) body["svg"] = p;
  bool ok = true;
  applied = false;
  // Below zero within three standard errors: zero, and the answer says that 0 is what is used.
  std::string zeroed;
  if (f.problem.empty() && f.viscous_nm_s_rad < 0)
    zeroed = "viscous friction " + g(f.viscous_nm_s_rad) + " ± " + g(f.viscous_stderr) + " N·m·s/rad";
  if (f.problem.empty() && f.coulomb_nm < 0)
    zeroed +=
        (zeroed.empty() ? "" : ", ") + ("Coulomb friction " + g(f.coulomb_nm) + " ± " + g(f.coulomb_stderr) + " N·m");
  if (!zeroed.empty()) body["note"] = zeroed + ": zero within three standard errors; 0 is used";
  if (!f.problem.empty()) {
    body["problem"] = f.problem;
    if (j.apply) {
      ok = false;
      body["error"] = "not applied: " + f.problem;
    }
  } else if (j.apply) {
    profiles::Motor next = m;
    next.inertia_kg_m2 = f.inertia_kg_m2;
    next.viscous_nm_s_rad = std::max(0.0, f.viscous_nm_s_rad);
    next.constant_torque_nm = std::max(0.0, f.coulomb_nm);
    if (const std::string bad = next.validate(); !bad.empty()) {
      ok = false;
      body["error"] = "not applied: " + bad;
    } else {
      a.motor.model = next;
      applied = true;
    }
  }
  body["ok"] = ok;
  body["applied"] = applied;
  return body;
}

void Identification::finish() {
  Job j = std::move(*job_);
  job_.reset();
  ports_.samples.sample_axes(0);
  const config::AxisConfig& a = config_.axes[j.axis];
  profiles::IdentifyOptions o;
  o.period_s = std::chrono::duration<double>(config_.buses[a.bus].sync_period).count();
  o.current_lead_s = std::clamp(a.current_delay_s, 0.0, o.period_s);
  if (std::isfinite(a.limits.motion.velocity) && a.limits.motion.velocity < 1e9) {
    o.speed_rad_s = a.limits.motion.velocity * axis_motor(a).gear_ratio;
  }
  const profiles::MotorFit f = profiles::identify_motor(j.samples, o);
  bool applied = false;
  const Json body = report(j, f, applied);
  ports_.log.log(f.problem.empty() ? Priority::kNotice : Priority::kWarning,
                 "axis '" + a.name + "': identified J " + g(f.inertia_kg_m2) + " ± " + g(f.inertia_stderr) +
                     " kg·m², b " + g(f.viscous_nm_s_rad) + " ± " + g(f.viscous_stderr) + ", τc " + g(f.coulomb_nm) +
                     " ± " + g(f.coulomb_stderr) + " N·m, τL " + g(f.load_nm) + " ± " + g(f.load_stderr) + " N·m, R² " +
                     g(f.r2) + (f.problem.empty() ? "" : "; " + f.problem) +
                     (applied ? "; the planner now uses it" : ""));
  if (j.client) ports_.reply(*j.client, j.id, body);
}

}  // namespace joule::daemon
