#include "joule/daemon/daemon.hpp"

// `identify`: an excitation within the travel the client allows (s-curve moves out and back at
// four speeds, each followed by its settling hold), the drive's samples of that axis collected
// by their index (a lost sample leaves a hole, never a shifted series), then the fit
// (profiles/identify.hpp), a plot of measured against fitted torque, and the answer. One at a
// time; a stop, a fault, a client that goes away or SIGTERM ends it.

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <stdexcept>

namespace joule::daemon {
namespace {

constexpr std::size_t kMaxSamples = 1'000'000;  // about half an hour at 2 ms

std::string g(double v) {
  char b[32];
  std::snprintf(b, sizeof b, "%.6g", v);
  return b;
}

std::string exact(double v) {
  char b[32];
  std::snprintf(b, sizeof b, "%.12g", v);
  return b;
}

// Measured (grey) and fitted (blue) torque against the sample, at most 2000 points each.
std::string torque_svg(const profiles::MotorFit& f, const std::string& title) {
  const std::size_t n = f.measured_nm.size();
  double lo = 0, hi = 0;
  for (std::size_t i = 0; i < n; ++i) {
    lo = std::min({lo, f.measured_nm[i], f.fitted_nm[i]});
    hi = std::max({hi, f.measured_nm[i], f.fitted_nm[i]});
  }
  if (hi <= lo) hi = lo + 1e-9;
  const double w = 900, h = 360, pad = 40;
  const std::size_t step = std::max<std::size_t>(1, n / 2000);
  auto line = [&](const std::vector<double>& v, const char* colour) {
    std::string pts;
    for (std::size_t i = 0; i < n; i += step) {
      const double x =
          pad + (w - 2 * pad) * static_cast<double>(i) / static_cast<double>(std::max<std::size_t>(1, n - 1));
      const double y = h - pad - (h - 2 * pad) * (v[i] - lo) / (hi - lo);
      pts += g(x) + "," + g(y) + " ";
    }
    return "<polyline fill=\"none\" stroke=\"" + std::string(colour) + "\" stroke-width=\"1\" points=\"" + pts +
           "\"/>\n";
  };
  std::string svg = "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"" + g(w) + "\" height=\"" + g(h) + "\">\n";
  svg += "<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n";
  svg += "<text x=\"" + g(pad) + "\" y=\"20\" font-family=\"sans-serif\" font-size=\"13\">" + title + "</text>\n";
  svg += "<text x=\"" + g(pad) + "\" y=\"" + g(h - 10) +
         "\" font-family=\"sans-serif\" font-size=\"11\">torque at the motor, N·m (grey: K·i measured, blue: fitted), "
         "against the samples used; " +
         g(lo) + " .. " + g(hi) + " N·m</text>\n";
  svg += line(f.measured_nm, "#999999");
  svg += line(f.fitted_nm, "#1f5fbf");
  svg += "</svg>\n";
  return svg;
}

}  // namespace

Daemon::Json Daemon::handle(ClientId client, const Json& id, const protocol::Identify& r, bool& deferred) {
  if (identify_) {
    throw std::runtime_error("axis '" + config_.axes[identify_->axis].name + "' is being identified: one at a time");
  }
  const config::AxisConfig& a = config_.axes[r.axis];
  const AxisStatus& s = machine_->status().axes[r.axis];
  if (s.state != drives::State::kOperationEnabled || s.enable != drives::EnableStatus::kEnabled) {
    throw std::runtime_error("axis '" + a.name + "' is not enabled (" + std::string(drives::to_string(s.state)) +
                             "): enable it first");
  }
  if (s.phase != Phase::kHolding) throw std::runtime_error("axis '" + a.name + "' is moving: stop it first");
  // The excitation is moves like a client's: the same gates.
  if (std::string why = brakes_->refusal(r.axis); !why.empty()) throw std::runtime_error(why);
  if (!s.homed) throw std::runtime_error("axis '" + a.name + "' is not homed: joulectl home " + a.name + " first");
  if (!(a.motor.model.torque_constant_nm_a > 0)) {
    throw std::runtime_error("axis '" + a.name + "': motor.torque_constant is needed to turn current into torque");
  }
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
  const double period_s = std::chrono::duration<double>(bus_config(r.axis).sync_period).count();
  const double fastest = std::max(
      profiles::minimum_duration(profiles::Kind::kSCurve, r.travel_rad, limits).duration_s * 1.02, 60 * period_s);
  IdentifyJob job;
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
  identify_ = std::move(job);
  machine_->sample_axes(AxisMask{1} << r.axis);
  log_.log(Priority::kNotice, "axis '" + a.name + "': identifying: 8 moves of " + g(std::abs(target - start)) +
                                  " rad from " + g(start) + " rad, about " + g(total) + " s");
  try {
    identify_next();
  } catch (...) {
    machine_->sample_axes(0);
    identify_.reset();
    throw;
  }
  deferred = true;
  reply(client, id, {{"ok", true}, {"accepted", true}, {"axis", a.name}, {"duration_s", total}, {"moves", 8}});
  return {};
}

void Daemon::identify_next() {
  IdentifyJob& j = *identify_;
  if (j.next >= j.steps.size()) {
    identify_finish();
    return;
  }
  const auto [target, duration] = j.steps[j.next++];
  MoveRequest m;
  m.targets.push_back({config_.axes[j.axis].name, target});
  m.duration_s = duration;
  m.kind = profiles::Kind::kSCurve;
  PlannedMove plan = plan_move(config_, machine_->status(), m);  // throws MoveRefused, with why
  const std::uint32_t move_id = tracker_->next_id();
  if (!tracker_->submit(plan, move_id, Clock::now())) throw std::runtime_error("the cycle's command queue is full");
  tracker_->track(move_id, std::move(plan), std::nullopt, Json());
  j.move = move_id;
}

void Daemon::identify_sample(const TraceSample& t) {
  IdentifyJob& j = *identify_;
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

void Daemon::identify_move_ended(const std::vector<MoveRecord>& records) {
  bool completed = !records.empty();
  std::string why;
  for (const MoveRecord& r : records) {
    if (r.result != MoveRecord::Result::kCompleted) {
      completed = false;
      why = std::string(to_string(r.result)) + (r.reason.empty() ? "" : ": " + r.reason);
    }
  }
  if (!completed) {
    identify_abort("an excitation move ended early (" + why + ")");
    return;
  }
  try {
    identify_next();
  } catch (const std::exception& e) {
    identify_abort(std::string("the next excitation move was refused: ") + e.what());
  }
}

void Daemon::identify_abort(const std::string& why) {
  if (!identify_) return;
  machine_->sample_axes(0);
  const std::string name = config_.axes[identify_->axis].name;
  if (tracker_->tracking(identify_->move)) {
    Command c;
    c.type = Command::Type::kStop;
    c.axes = AxisMask{1} << identify_->axis;
    if (!machine_->submit(c))
      log_.log(Priority::kError,
               "axis '" + config_.axes[identify_->axis].name +
                   "': cannot stop the identification move: the cycle's command queue is full; it ends by itself");
  }
  log_.log(Priority::kWarning, "axis '" + name + "': identification abandoned: " + why);
  if (identify_->client)
    reply(*identify_->client, identify_->id,
          protocol::error_body("identification of '" + name + "' abandoned: " + why));
  identify_.reset();
}

void Daemon::identify_finish() {
  IdentifyJob j = std::move(*identify_);
  identify_.reset();
  machine_->sample_axes(0);
  config::AxisConfig& a = config_.axes[j.axis];
  profiles::IdentifyOptions o;
  o.period_s = std::chrono::duration<double>(bus_config(j.axis).sync_period).count();
  o.current_lead_s = std::clamp(a.current_delay_s, 0.0, o.period_s);
  if (std::isfinite(a.limits.motion.velocity) && a.limits.motion.velocity < 1e9) {
    o.speed_rad_s = a.limits.motion.velocity * axis_motor(a).gear_ratio;
  }
  const profiles::MotorFit f = profiles::identify_motor(j.samples, o);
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
  const std::string csv_path = config_.log.directory + "/identify-" + a.name + ".csv";
  {
    std::ofstream out(csv_path);
    out << "sample,valid,position_rad,torque_nm,torque_mean_nm\n";
    for (std::size_t k = 0; k < j.samples.size(); ++k) {
      const profiles::IdentifySample& x = j.samples[k];
      out << k << ',' << (x.valid ? 1 : 0) << ',' << exact(x.position_rad) << ',' << exact(x.torque_nm) << ','
          << exact(x.torque_mean_nm) << '\n';
    }
    if (out) body["samples_csv"] = csv_path;
  }
  const std::string svg_path = config_.log.directory + "/identify-" + a.name + ".svg";
  {
    std::ofstream out(svg_path);
    out << torque_svg(f, "identify " + a.name + ": J " + g(f.inertia_kg_m2) + " kg·m², b " + g(f.viscous_nm_s_rad) +
                             " N·m·s/rad, τc " + g(f.coulomb_nm) + " N·m, τL " + g(f.load_nm) + " N·m, R² " + g(f.r2));
    if (out) body["svg"] = svg_path;
  }
  bool ok = true;
  bool applied = false;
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
  log_.log(f.problem.empty() ? Priority::kNotice : Priority::kWarning,
           "axis '" + a.name + "': identified J " + g(f.inertia_kg_m2) + " ± " + g(f.inertia_stderr) + " kg·m², b " +
               g(f.viscous_nm_s_rad) + " ± " + g(f.viscous_stderr) + ", τc " + g(f.coulomb_nm) + " ± " +
               g(f.coulomb_stderr) + " N·m, τL " + g(f.load_nm) + " ± " + g(f.load_stderr) + " N·m, R² " + g(f.r2) +
               (f.problem.empty() ? "" : "; " + f.problem) + (applied ? "; the planner now uses it" : ""));
  if (j.client) reply(*j.client, j.id, body);
}

}  // namespace joule::daemon
