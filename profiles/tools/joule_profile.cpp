// SPDX-License-Identifier: Apache-2.0
// joule-profile: the acc/dec profiles, their energy and their energy-optimal timing, from the
// command line. Human-readable by default, --json for machines (the field names are stable).

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <optional>
#include <string>
#include <vector>

#include "joule/cli/cli.hpp"
#include "joule/profiles/energy.hpp"
#include "joule/profiles/from_state.hpp"
#include "joule/profiles/kind.hpp"
#include "joule/profiles/paper_table.hpp"
#include "joule/profiles/plan.hpp"
#include "svg_plot.hpp"

namespace jp = joule::profiles;
using nlohmann::json;

namespace {

struct Options {
  std::string profile = "optimal";
  std::optional<double> x1, x2, r2;
  double theta = 1.0;
  double duration = 1.0;
  std::optional<double> vmax, amax, jmax;
  std::optional<double> inertia, resistance, torque_constant;
  double viscous = 0.0, constant_torque = 0.0, gear_ratio = 1.0, standby_power = 0.0;
  std::string objective = "copper";
  double regen_efficiency = 1.0, motoring_efficiency = 1.0;
  std::optional<double> deadline;
  std::string timing = "optimal";
  double dt = 0.001;
  std::string svg;
  bool json = false;
  double v0 = 0.0, a0 = 0.0, v1 = 0.0;  // from-state
};

class UsageError : public std::invalid_argument {
 public:
  using std::invalid_argument::invalid_argument;
};

std::string known_kinds() {
  std::string s;
  for (jp::Kind k : jp::kAllKinds) s += (s.empty() ? "" : ", ") + std::string(jp::to_string(k));
  return s;
}

std::vector<jp::Kind> kinds_of(const std::string& name, bool allow_all) {
  if (allow_all && name == "all") return {jp::kAllKinds.begin(), jp::kAllKinds.end()};
  const auto k = jp::parse_kind(name);
  if (!k) {
    throw UsageError("unknown profile kind '" + name + "': expected one of " + known_kinds() +
                     (allow_all ? ", all" : ""));
  }
  return {*k};
}

jp::Limits limits_of(const Options& o) {
  jp::Limits l;
  if (o.vmax) l.velocity = *o.vmax;
  if (o.amax) l.acceleration = *o.amax;
  if (o.jmax) l.jerk = *o.jmax;
  return l;
}

std::optional<jp::Motor> motor_of(const Options& o, bool required) {
  const bool any = o.inertia || o.resistance || o.torque_constant;
  if (!any && !required) return std::nullopt;
  if (!o.inertia || !o.resistance || !o.torque_constant) {
    throw UsageError("a motor needs --inertia (kg m^2), --resistance (ohm) and --torque-constant (N m/A)");
  }
  jp::Motor m{*o.inertia,        *o.resistance, *o.torque_constant, o.viscous,
              o.constant_torque, o.gear_ratio,  o.standby_power};
  if (o.objective == "battery")
    m.objective = jp::Objective::kBattery;
  else if (o.objective != "copper")
    throw UsageError("unknown objective '" + o.objective + "': expected copper or battery");
  m.regen_efficiency = o.regen_efficiency;
  m.motoring_efficiency = o.motoring_efficiency;
  if (std::string e = m.validate(); !e.empty()) throw UsageError(e);
  return m;
}

// With --objective battery every plan is shown twice: for the copper (the paper's objective) and
// for the battery, each with the battery energy at the given efficiencies.
std::vector<std::optional<jp::Motor>> objectives_of(const std::optional<jp::Motor>& motor) {
  if (!motor || motor->objective != jp::Objective::kBattery) return {motor};
  jp::Motor copper = *motor;
  copper.objective = jp::Objective::kCopper;
  return {copper, motor};
}

jp::TimingMode mode_of(const Options& o) {
  if (o.timing == "optimal") return jp::TimingMode::kOptimal;
  if (o.timing == "paper") return jp::TimingMode::kPaper;
  throw UsageError("unknown timing '" + o.timing + "': expected optimal or paper");
}

bool explicit_timing(const Options& o) { return o.x1 || o.x2 || o.r2; }

jp::Timing timing_of(const Options& o, jp::Kind kind) {
  jp::Timing t{o.x1.value_or(0.0), o.x2.value_or(0.0), o.r2.value_or(1.0)};
  if (kind == jp::Kind::kQuadraticSpline) t.x2 = t.x1;
  const bool needs_x1 = kind != jp::Kind::kParabolic && kind != jp::Kind::kOptimal;
  const bool needs_x2 = kind == jp::Kind::kSCurve || kind == jp::Kind::kAsCurve;
  if (needs_x1 && !o.x1) throw UsageError(std::string(jp::to_string(kind)) + " needs --x1");
  if (needs_x2 && !o.x2) throw UsageError(std::string(jp::to_string(kind)) + " needs --x2");
  return t;
}

jp::Plan plan_of(const Options& o, jp::Kind kind, double duration) {
  if (explicit_timing(o) && kind != jp::Kind::kOptimal) {
    return jp::plan_move(kind, timing_of(o, kind), o.theta, duration, limits_of(o));
  }
  return jp::plan_move(kind, o.theta, duration, limits_of(o), motor_of(o, false), mode_of(o));
}

// M by midpoint quadrature of the sampled acceleration: independent of the closed forms.
double numeric_m(const jp::Profile& p) {
  if (p.theta() == 0.0) return std::nan("");
  constexpr int kSamples = 200000;
  const double T = p.duration(), dt = T / kSamples;
  double sum = 0.0;
  for (int i = 0; i < kSamples; ++i) {
    const double a = p.at((i + 0.5) * dt).acceleration;
    sum += a * a * dt;
  }
  return sum * T * T * T / (p.theta() * p.theta());
}

json number_or_null(double v) { return std::isfinite(v) ? json(v) : json(nullptr); }

json describe(const jp::Plan& plan, const std::optional<jp::Motor>& motor) {
  const jp::Profile& p = plan.profile;
  json j{{"profile", jp::to_string(p.kind())},
         {"x1", p.timing().x1},
         {"x2", p.timing().x2},
         {"r2", p.timing().r2},
         {"m", p.m()},
         {"m_numeric", number_or_null(numeric_m(p))},
         {"theta", p.theta()},
         {"duration", p.duration()},
         {"peak_velocity", p.peak_velocity()},
         {"peak_acceleration", p.peak_acceleration()},
         {"peak_jerk", number_or_null(p.peak_jerk())},
         {"percent_above_parabola", (p.m() / 12.0 - 1.0) * 100.0},
         {"energy_j", nullptr}};
  if (p.kind() == jp::Kind::kQuadraticSpline) j["x2"] = p.timing().x1;
  if (plan.notes) j["note"] = plan.note();
  if (motor) {
    const jp::Energy e = jp::energy(p, *motor);
    j["energy_j"] = e.copper_j;
    j["copper_j"] = e.copper_j;
    j["paper_copper_j"] = jp::paper_copper_j(p, *motor);
    j["mechanical_j"] = e.mechanical_j;
    j["electrical_j"] = e.electrical_j;
    j["electrical_noregen_j"] = e.electrical_noregen_j;
    j["standby_j"] = e.standby_j;
    j["total_j"] = e.total_j();
    j["objective"] = motor->objective == jp::Objective::kBattery ? "battery" : "copper";
    j["battery_j"] = e.battery_j;
    j["objective_total_j"] = jp::objective_j(e, *motor);
  }
  return j;
}

json error_json(const std::exception& e, const std::string& kind = {}) {
  json j{{"error", e.what()}};
  if (!kind.empty()) j["profile"] = kind;
  if (const auto* inf = dynamic_cast<const jp::InfeasibleMove*>(&e)) {
    j["binding_limit"] = inf->binding_limit();
    j["minimum_duration"] = number_or_null(inf->minimum_duration_s());
  }
  return j;
}

// printf-style formatting of one number; the formats are the literals below, so GCC's format
// check is silenced for this one helper only.
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wformat-nonliteral"
std::string fmt(const char* f, double v) {
  char b[64];
  std::snprintf(b, sizeof b, f, v);
  return b;
}
#pragma GCC diagnostic pop

std::string cell(const json& j, const char* key, const char* f) {
  if (!j.contains(key) || j[key].is_null()) return "-";
  return fmt(f, j[key].get<double>());
}

void print_results(const std::vector<json>& rows) {
  bool energy = false, battery = false;
  for (const json& r : rows) energy = energy || (r.contains("energy_j") && !r["energy_j"].is_null());
  for (const json& r : rows) battery = battery || r.value("objective", "") == "battery";
  std::printf("%-17s %9s %9s %9s %11s %8s %10s %10s %10s", "profile", "x1", "x2", "r2", "M", "+%", "peak v", "peak a",
              "peak jerk");
  if (energy) std::printf(" %11s %11s %11s", "copper J", "elec J", "noregen J");
  if (battery) std::printf(" %11s  %s", "battery J", "planned for");
  std::printf("\n");
  for (const json& r : rows) {
    if (r.contains("error")) {
      std::printf("%-17s error: %s\n", r.value("profile", "").c_str(), r["error"].get<std::string>().c_str());
      continue;
    }
    std::printf("%-17s %9s %9s %9s %11s %8s %10s %10s %10s", r["profile"].get<std::string>().c_str(),
                cell(r, "x1", "%.5f").c_str(), cell(r, "x2", "%.5f").c_str(), cell(r, "r2", "%.5f").c_str(),
                cell(r, "m", "%.6f").c_str(), cell(r, "percent_above_parabola", "%.2f").c_str(),
                cell(r, "peak_velocity", "%.4g").c_str(), cell(r, "peak_acceleration", "%.4g").c_str(),
                r["peak_jerk"].is_null() ? "unbounded" : cell(r, "peak_jerk", "%.4g").c_str());
    if (energy) {
      std::printf(" %11s %11s %11s", cell(r, "copper_j", "%.6g").c_str(), cell(r, "electrical_j", "%.6g").c_str(),
                  cell(r, "electrical_noregen_j", "%.6g").c_str());
    }
    if (battery) std::printf(" %11s  %s", cell(r, "battery_j", "%.6g").c_str(), r.value("objective", "").c_str());
    std::printf("\n");
  }
  for (const json& r : rows) {
    if (r.contains("note"))
      std::printf("  %s: %s\n", r["profile"].get<std::string>().c_str(), r["note"].get<std::string>().c_str());
  }
}

int emit(const Options& o, const std::vector<json>& rows, bool single) {
  if (o.json) {
    std::cout << (single && rows.size() == 1 ? rows.front() : json(rows)).dump(2) << '\n';
  } else {
    print_results(rows);
  }
  for (const json& r : rows) {
    if (r.contains("error")) return 2;
  }
  return 0;
}

int cmd_table(const Options& o) {
  json rows = json::array();
  for (const jp::PaperTableRow& row : jp::paper_table2()) {
    const double m = jp::closed_form_m(row.kind, row.timing);
    const double pct = (m / 12.0 - 1.0) * 100.0;
    const bool m_ok = jp::matches_published(row.m, m);
    // A percentage computed from the published (rounded) M is not an error of its own.
    const bool pct_ok = jp::matches_published(row.percent, pct) ||
                        (m_ok && jp::matches_published(row.percent, (row.m.value / 12.0 - 1.0) * 100.0));
    rows.push_back({{"row", row.row},
                    {"profile", jp::to_string(row.kind)},
                    {"x1", row.timing.x1},
                    {"x2", row.kind == jp::Kind::kQuadraticSpline ? row.timing.x1 : row.timing.x2},
                    {"r2", row.timing.r2},
                    {"m", m},
                    {"percent", pct},
                    {"published_m", row.m.value},
                    {"published_percent", row.percent.value},
                    {"m_correct_as_published", m_ok},
                    {"percent_correct_as_published", pct_ok}});
  }
  // The energy-optimal timings found here, for comparison (x1 at the paper's 0.01 floor).
  json optimal = json::array();
  for (jp::Kind k : {jp::Kind::kParabolic, jp::Kind::kTrapezoid, jp::Kind::kQuadraticSpline, jp::Kind::kSCurve,
                     jp::Kind::kAsCurve}) {
    const jp::Plan p = jp::plan_move(k, 1.0, 1.0);
    optimal.push_back({{"profile", jp::to_string(k)},
                       {"x1", p.profile.timing().x1},
                       {"x2", k == jp::Kind::kQuadraticSpline ? p.profile.timing().x1 : p.profile.timing().x2},
                       {"r2", p.profile.timing().r2},
                       {"m", p.profile.m()},
                       {"percent", (p.profile.m() / 12.0 - 1.0) * 100.0}});
  }
  if (o.json) {
    std::cout << json{{"table2", rows}, {"energy_optimal", optimal}, {"parabola_m", 12.0}}.dump(2) << '\n';
    return 0;
  }
  std::printf("Table 2 of the paper, recomputed (M = (T^3/theta^2) * integral of acceleration^2; parabola M = 12)\n\n");
  std::printf("%-16s %-17s %-24s %10s %9s %12s %11s\n", "row", "profile", "timing (x1, x2, R2)", "M", "+%",
              "published M", "published %");
  int wrong = 0;
  for (const json& r : rows) {
    std::string timing = fmt("%.4g", r["x1"].get<double>());
    if (r["profile"] == "s-curve" || r["profile"] == "as-curve") timing += ", " + fmt("%.4g", r["x2"].get<double>());
    if (r["profile"] == "as-curve") timing += ", " + fmt("%.4g", r["r2"].get<double>());
    const bool m_ok = r["m_correct_as_published"], p_ok = r["percent_correct_as_published"];
    wrong += !m_ok || !p_ok;
    std::printf("%-16s %-17s %-24s %10.4f %9.2f %12s %11s%s\n", r["row"].get<std::string>().c_str(),
                r["profile"].get<std::string>().c_str(), timing.c_str(), r["m"].get<double>(),
                r["percent"].get<double>(), fmt("%g", r["published_m"].get<double>()).c_str(),
                fmt("%g", r["published_percent"].get<double>()).c_str(),
                m_ok && p_ok ? "" : "   <- WRONG in the paper");
  }
  std::printf(
      "\n%d published value(s) wrong. Energy-optimal timing (this project; S/AS x1 at the paper's 0.01 floor):\n\n",
      wrong);
  std::printf("%-17s %9s %9s %9s %11s %8s\n", "profile", "x1", "x2", "r2", "M", "+%");
  for (const json& r : optimal) {
    std::printf("%-17s %9.5f %9.5f %9.5f %11.6f %8.2f\n", r["profile"].get<std::string>().c_str(),
                r["x1"].get<double>(), r["x2"].get<double>(), r["r2"].get<double>(), r["m"].get<double>(),
                r["percent"].get<double>());
  }
  return 0;
}

int cmd_energy(const Options& o) {
  const jp::Kind kind = kinds_of(o.profile, false).front();
  const auto motor = motor_of(o, false);
  try {
    return emit(o, {describe(plan_of(o, kind, o.duration), motor)}, true);
  } catch (const std::invalid_argument& e) {
    return emit(o, {error_json(e, o.profile)}, true);
  }
}

int cmd_optimize(const Options& o) {
  const auto kinds = kinds_of(o.profile, true);
  const auto motor = motor_of(o, false);
  mode_of(o);
  std::vector<json> rows;
  const auto objectives = objectives_of(motor);
  for (jp::Kind k : kinds) {
    for (const auto& m : objectives) {
      try {
        rows.push_back(describe(jp::plan_move(k, o.theta, o.duration, limits_of(o), m, mode_of(o)), m));
      } catch (const std::invalid_argument& e) {
        rows.push_back(error_json(e, std::string(jp::to_string(k))));
      }
    }
  }
  return emit(o, rows, kinds.size() == 1 && objectives.size() == 1);
}

int cmd_duration(const Options& o) {
  const auto kinds = kinds_of(o.profile, true);
  const jp::Motor motor = *motor_of(o, true);
  std::vector<json> rows;
  const auto objectives = objectives_of(motor);
  for (jp::Kind k : kinds) {
    for (const auto& m : objectives) {
      try {
        const jp::DurationPlan d = jp::optimize_duration(k, o.theta, limits_of(o), *m, o.deadline, mode_of(o));
        json j = describe(d.plan, m);
        j["deadline_bound"] = d.deadline_bound;
        rows.push_back(j);
      } catch (const std::invalid_argument& e) {
        rows.push_back(error_json(e, std::string(jp::to_string(k))));
      }
    }
  }
  if (!o.json) {
    for (const json& r : rows) {
      if (!r.contains("error")) {
        std::printf("%-17s energy-optimal duration %.6g s%s, total %.6g J (%s)\n",
                    r["profile"].get<std::string>().c_str(), r["duration"].get<double>(),
                    r["deadline_bound"].get<bool>() ? " (set by the deadline)" : "",
                    r["objective_total_j"].get<double>(),
                    r.value("objective", "") == "battery" ? "battery + standby" : "electrical + standby");
      }
    }
  }
  return emit(o, rows, kinds.size() == 1 && objectives.size() == 1);
}

int cmd_sample(const Options& o) {
  const jp::Kind kind = kinds_of(o.profile, false).front();
  if (!(o.dt > 0.0) || !std::isfinite(o.dt)) throw UsageError("--dt = " + fmt("%g", o.dt) + " is outside 0 < dt");
  try {
    const jp::Plan plan = plan_of(o, kind, o.duration);
    const double T = plan.profile.duration();
    if (T / o.dt > 1e8) throw UsageError("--dt is too small: more than 1e8 samples");
    std::printf("t,position,velocity,acceleration,jerk\n");
    const auto n = static_cast<long>(std::ceil(T / o.dt - 1e-9));
    for (long i = 0; i <= n; ++i) {
      const double t = std::min(static_cast<double>(i) * o.dt, T);
      const jp::State s = plan.profile.at(t);
      std::printf("%.9g,%.12g,%.12g,%.12g,%.12g\n", t, s.position, s.velocity, s.acceleration, s.jerk);
    }
    return 0;
  } catch (const UsageError&) {
    throw;
  } catch (const std::invalid_argument& e) {
    return emit(o, {error_json(e, o.profile)}, true);
  }
}

int cmd_plot(const Options& o) {
  if (o.svg.empty()) throw UsageError("plot needs --svg FILE");
  const auto kinds = kinds_of(o.profile, true);
  const auto motor = motor_of(o, false);
  std::vector<jp::Plan> plans;
  std::vector<json> rows;
  for (jp::Kind k : kinds) {
    try {
      plans.push_back(kinds.size() == 1 ? plan_of(o, k, o.duration)
                                        : jp::plan_move(k, o.theta, o.duration, limits_of(o), motor, mode_of(o)));
      rows.push_back(describe(plans.back(), motor));
    } catch (const std::invalid_argument& e) {
      rows.push_back(error_json(e, std::string(jp::to_string(k))));
    }
  }
  std::vector<jp::tools::Curve> curves;
  for (const jp::Plan& p : plans) {
    std::string label = std::string(jp::to_string(p.profile.kind())) + "  M " + fmt("%.3f", p.profile.m());
    if (motor) label += "  " + fmt("%.4g", jp::energy(p.profile, *motor).copper_j) + " J";
    curves.push_back({&p.profile, label});
  }
  std::ofstream out(o.svg);
  if (!out) throw UsageError("cannot write " + o.svg);
  out << jp::tools::plot_svg(curves, "theta " + fmt("%g", o.theta) + " rad in " + fmt("%g", o.duration) + " s" +
                                         (motor ? ", copper loss in the legend" : ""));
  if (!out.flush()) throw UsageError("cannot write " + o.svg);
  if (!o.json) std::printf("wrote %s (%zu curves)\n", o.svg.c_str(), curves.size());
  return emit(o, rows, kinds.size() == 1);
}

// The least-∫α² move from a moving state (from_state.hpp): its segments, or why not and the
// durations that work.
int cmd_from_state(const Options& o) {
  const jp::Limits lim = limits_of(o);
  const jp::MotionState start{o.v0, o.a0};
  const jp::Target target{o.theta, o.v1};
  const jp::FromStatePlan p = jp::plan_from_state(start, target, o.duration, lim);
  if (p.result == jp::FromStateResult::kBadInput) {
    throw UsageError(
        "from-state: a value is not finite, --duration is not above 0, a limit is not above 0, or "
        "|--v1| is above --vmax");
  }
  if (p.result != jp::FromStateResult::kOk) {
    const double first = jp::shortest_from_state(start, target, lim);
    const double next = jp::shortest_from_state(start, target, lim, o.duration);
    std::string why = "from-state: no move within the limits reaches " + fmt("%g", o.theta) + " rad at " +
                      fmt("%g", o.v1) + " rad/s in " + fmt("%g", o.duration) +
                      " s; the shortest feasible duration is " + fmt("%.6g", first) + " s";
    if (next > o.duration && next != first && std::isfinite(next))
      why += ", and the next above this one " + fmt("%.6g", next) + " s";
    if (o.json) {
      std::cout << json{{"error", why}, {"minimum_duration", first}, {"next_duration", next}}.dump() << '\n';
      return 2;
    }
    throw UsageError(why);
  }
  json segs = json::array();
  for (const jp::Segment& s : p.profile.segments()) {
    segs.push_back({{"start_s", s.start_s},
                    {"duration_s", s.duration_s},
                    {"position", s.position},
                    {"velocity", s.velocity},
                    {"acceleration", s.acceleration},
                    {"jerk", s.jerk}});
  }
  const double peak_j = p.profile.peak_jerk();
  const json out = {{"duration", p.profile.duration()},
                    {"integral_acceleration_squared", p.profile.integral_acceleration_squared()},
                    {"brake_s", p.brake_s},
                    {"velocity_binds", p.velocity_binds},
                    {"peak_velocity", p.profile.peak_velocity()},
                    {"peak_acceleration", p.profile.peak_acceleration()},
                    {"peak_jerk", std::isfinite(peak_j) ? json(peak_j) : json(nullptr)},
                    {"segments", segs}};
  if (o.json) {
    std::cout << out.dump() << '\n';
    return 0;
  }
  std::printf(
      "from v0 %g rad/s, a0 %g rad/s^2 to %g rad at %g rad/s in %g s: integral of alpha^2 %.6g rad^2/s^3%s%s\n", o.v0,
      o.a0, o.theta, o.v1, o.duration, p.profile.integral_acceleration_squared(),
      p.velocity_binds ? ", cruising at the velocity limit" : "",
      p.brake_s > 0.0 ? (", braking inside the limits first for " + fmt("%.4g", p.brake_s) + " s").c_str() : "");
  std::printf("%10s %10s %12s %12s %12s %12s\n", "start_s", "duration_s", "position", "velocity", "acceleration",
              "jerk");
  for (const jp::Segment& s : p.profile.segments()) {
    std::printf("%10.5f %10.5f %12.6f %12.6f %12.6f %12.6g\n", s.start_s, s.duration_s, s.position, s.velocity,
                s.acceleration, s.jerk);
  }
  return 0;
}

void add_move(CLI::App* c, Options& o, bool timing_params) {
  c->add_option("--profile", o.profile, "profile kind: " + known_kinds());
  c->add_option("--theta", o.theta, "move distance in rad (any sign)");
  c->add_option("--duration", o.duration, "move duration in s");
  if (timing_params) {
    c->add_option("--x1", o.x1, "first time parameter, fraction of T");
    c->add_option("--x2", o.x2, "second time parameter (s-curve, as-curve)");
    c->add_option("--r2", o.r2, "deceleration / acceleration segment ratio (as-curve)");
  }
  c->add_option("--vmax", o.vmax, "velocity limit, rad/s");
  c->add_option("--amax", o.amax, "acceleration limit, rad/s^2");
  c->add_option("--jmax", o.jmax, "jerk limit, rad/s^3");
  c->add_option("--timing", o.timing, "optimal (default) or paper");
  c->add_option("--inertia", o.inertia, "J at the motor shaft, kg m^2");
  c->add_option("--resistance", o.resistance, "r, ohm (copper loss = r i^2)");
  c->add_option("--torque-constant", o.torque_constant, "K_M, N m/A");
  c->add_option("--viscous", o.viscous, "b, N m s/rad");
  c->add_option("--constant-torque", o.constant_torque, "tau0 (Coulomb + load), N m");
  c->add_option("--gear-ratio", o.gear_ratio, "motor rad per axis rad");
  c->add_option("--standby-power", o.standby_power, "P0, W");
  c->add_option("--objective", o.objective,
                "copper (default, the paper's) or battery: the energy drawn from the supply (then each plan is "
                "shown for both)");
  c->add_option("--regen-efficiency", o.regen_efficiency,
                "share of braking power the supply gets back, 0..1 (0: a brake resistor)");
  c->add_option("--motoring-efficiency", o.motoring_efficiency, "drive and supply efficiency when motoring, (0, 1]");
  c->add_flag("--json", o.json, "machine-readable output");
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{
      "joule-profile: energy-optimal acc/dec profiles (parabolic, trapezoid, quadratic-spline, s-curve, "
      "as-curve, optimal)"};
  app.require_subcommand(1);
  Options o;
  auto* table = app.add_subcommand("table", "the paper's Table 2 recomputed beside the published values");
  table->add_flag("--json", o.json, "machine-readable output");
  auto* energy = app.add_subcommand(
      "energy",
      "M, its numeric check and, with a motor, the energy of one profile (at the energy-optimal timing unless "
      "--x1/--x2/--r2 are given)");
  add_move(energy, o, true);
  auto* optimize = app.add_subcommand("optimize", "energy-optimal timing of one kind or all");
  add_move(optimize, o, false);
  auto* duration = app.add_subcommand("duration", "energy-optimal duration with fixed losses");
  add_move(duration, o, false);
  duration->add_option("--deadline", o.deadline, "longest allowed duration, s");
  auto* sample = app.add_subcommand("sample", "CSV t,position,velocity,acceleration,jerk");
  add_move(sample, o, true);
  sample->add_option("--dt", o.dt, "sample period, s");
  auto* plot = app.add_subcommand("plot", "SVG of velocity and acceleration");
  add_move(plot, o, true);
  plot->add_option("--svg", o.svg, "output file")->required();
  auto* from_state = app.add_subcommand(
      "from-state", "the least-energy move from a moving state (--v0, --a0) to --theta at --v1 in --duration");
  from_state->add_option("--v0", o.v0, "start velocity, rad/s");
  from_state->add_option("--a0", o.a0, "start acceleration, rad/s^2");
  from_state->add_option("--theta", o.theta, "target position from the start, rad");
  from_state->add_option("--v1", o.v1, "end velocity, rad/s (the end acceleration is 0)");
  from_state->add_option("--duration", o.duration, "move duration in s");
  from_state->add_option("--vmax", o.vmax, "velocity limit, rad/s");
  from_state->add_option("--amax", o.amax, "acceleration limit, rad/s^2");
  from_state->add_option("--jmax", o.jmax, "jerk limit, rad/s^3");
  from_state->add_flag("--json", o.json, "machine-readable output");
  joule::cli::add_version(app, "joule-profile");
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    if (o.json && e.get_exit_code() != 0) {
      std::cout << json{{"error", joule::cli::usage_message(app, e, argc, argv)}}.dump() << '\n';
      return joule::cli::kUsageError;
    }
    if (e.get_exit_code() == 0) return app.exit(e);  // --help, --version
    std::fprintf(stderr, "joule-profile: %s; see joule-profile --help\n",
                 joule::cli::usage_message(app, e, argc, argv).c_str());
    return joule::cli::kUsageError;
  }
  try {
    if (app.got_subcommand(table)) return cmd_table(o);
    if (app.got_subcommand(energy)) return cmd_energy(o);
    if (app.got_subcommand(optimize)) return cmd_optimize(o);
    if (app.got_subcommand(duration)) return cmd_duration(o);
    if (app.got_subcommand(sample)) return cmd_sample(o);
    if (app.got_subcommand(plot)) return cmd_plot(o);
    if (app.got_subcommand(from_state)) return cmd_from_state(o);
  } catch (const std::exception& e) {
    if (o.json) {
      std::cout << error_json(e).dump() << '\n';
    } else {
      std::fprintf(stderr, "joule-profile: %s\n", e.what());
    }
    return 2;
  }
  return 2;
}
