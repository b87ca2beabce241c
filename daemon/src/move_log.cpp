// SPDX-License-Identifier: Apache-2.0
#include "joule/daemon/move_log.hpp"

#include <cmath>
#include <cstdio>
#include <ctime>
#include <filesystem>
#include <fstream>

#include "joule/canopen/emcy.hpp"
#include "joule/canopen/hex.hpp"
#include "joule/daemon/control_protocol.hpp"

namespace joule::daemon {

std::string utc_timestamp() {
  timespec ts{};
  clock_gettime(CLOCK_REALTIME, &ts);
  tm t{};
  gmtime_r(&ts.tv_sec, &t);
  char b[64];
  std::snprintf(b, sizeof b, "%04d-%02d-%02dT%02d:%02d:%02d.%03ldZ", t.tm_year + 1900, t.tm_mon + 1, t.tm_mday,
                t.tm_hour, t.tm_min, t.tm_sec, ts.tv_nsec / 1000000);
  return b;
}

void MoveLog::open() {
  file_.open();
  std::error_code ec;
  if (!std::filesystem::is_regular_file(file_.path(), ec)) return;
  std::ifstream old(file_.path());
  std::string line;
  while (std::getline(old, line)) {
    Json j = Json::parse(line, nullptr, false);
    if (j.is_discarded() || !j.is_object() || j.contains("record")) continue;  // a supply's, not a move's
    history_.push_back(std::move(j));
    if (history_.size() > kHistory) history_.pop_front();
  }
}

std::string energy_doubt(const MoveMeasurement& m) {
  if (!m.energy_measured) return "nothing measured";
  if (m.feedback_faults > 0)
    return std::to_string(m.feedback_faults) + " feedback samples were rejected during the move";
  if (!(m.copper_uncertainty_j <= 0.5 * std::abs(m.copper_j))) {
    char b[160];
    std::snprintf(b, sizeof b, "the uncertainty (± %.3g J) is comparable to the value (%.3g J)", m.copper_uncertainty_j,
                  m.copper_j);
    return b;
  }
  return {};
}

std::string energy_warning(const MoveMeasurement& m, double predicted_copper_j) {
  if (!m.energy_measured || !(m.copper_j > 1e-9) || !(predicted_copper_j >= 0)) return {};
  if (!(m.copper_j - m.copper_uncertainty_j > 3.0 * predicted_copper_j)) return {};
  char b[300];
  std::snprintf(b, sizeof b,
                "the measured copper (%.3g J) is %.3g times the prediction (%.3g J): the servo's tuning, friction or a "
                "load the model lacks (joulectl identify), or the motor parameters (motor:) are likely off",
                m.copper_j, predicted_copper_j > 0 ? m.copper_j / predicted_copper_j : 0.0, predicted_copper_j);
  return b;
}

MoveLog::Json MoveLog::record(const Event& e, const PlannedAxis& p, const std::string& reason,
                              const std::string& started_at, const std::string& finished_at) {
  const MoveMeasurement& m = e.measurement;
  Json r = protocol::planned_axis(p);  // what was planned, then what happened
  const Json happened = {{"move", e.move_id},
                         {"node_id", p.node},
                         {"duration_s", p.plan.profile.duration()},
                         {"measured_copper_j", m.copper_j},
                         {"measured_mechanical_j", m.mechanical_j},
                         {"measured_electrical_j", m.electrical_j},
                         {"measured_electrical_noregen_j", m.electrical_noregen_j},
                         {"measured_copper_j_uncertainty", m.copper_uncertainty_j},
                         {"measured_mechanical_j_uncertainty", m.mechanical_uncertainty_j},
                         {"measured_electrical_j_uncertainty", m.electrical_uncertainty_j},
                         {"measured_electrical_noregen_j_uncertainty", m.electrical_noregen_uncertainty_j},
                         {"feedback_samples", m.intervals},
                         {"feedback_periods", m.periods},
                         {"feedback_faults", m.feedback_faults},
                         {"measured_energy_reliable", energy_doubt(m).empty()},
                         {"peak_current_a", m.peak_current_a},
                         {"max_following_error_rad", m.max_following_error_rad},
                         {"final_position_rad", m.final_position_rad},
                         {"settled", m.settled},
                         {"elapsed_s", m.elapsed_s},
                         {"result", std::string(to_string(e.result))},
                         {"started_at", started_at},
                         {"finished_at", finished_at}};
  for (const auto& [k, v] : happened.items()) r[k] = v;
  // The supply's energy at the axis's efficiencies, from the measured electrical energy split by
  // the sign of the power: motoring (no regeneration) over η_m, braking (what came back) at η_r.
  const double braking_j = m.electrical_j - m.electrical_noregen_j;
  r["measured_battery_j"] = m.electrical_noregen_j / p.motoring_efficiency + p.regen_efficiency * braking_j;
  r["measured_battery_j_uncertainty"] =
      m.electrical_noregen_uncertainty_j / p.motoring_efficiency +
      p.regen_efficiency * (m.electrical_uncertainty_j + m.electrical_noregen_uncertainty_j);
  if (const std::string doubt = energy_doubt(m); !doubt.empty() && m.energy_measured)
    r["measured_energy_doubt"] = doubt;
  if (const std::string w = energy_warning(m, p.predicted.copper_j); !w.empty()) r["energy_warning"] = w;
  if (!m.energy_measured) {  // a drive that streams neither current nor torque: nothing measured
    for (const char* k :
         {"measured_copper_j", "measured_mechanical_j", "measured_electrical_j", "measured_electrical_noregen_j",
          "measured_battery_j", "measured_copper_j_uncertainty", "measured_mechanical_j_uncertainty",
          "measured_electrical_j_uncertainty", "measured_electrical_noregen_j_uncertainty",
          "measured_battery_j_uncertainty", "peak_current_a"})
      r[k] = nullptr;
    r["measured_energy_reliable"] = false;
    r["measured_energy_unavailable"] = "the drive streams neither current (0x6078) nor torque (0x6077) actual value";
  }
  if (p.drive_profile) {  // mode pp: the duration the drive's own generator took, against the plan
    r["drive_duration_s"] = std::isfinite(m.drive_duration_s) ? Json(m.drive_duration_s) : Json(nullptr);
  }
  if (!reason.empty()) r["reason"] = reason;
  if (e.error_code != 0) {
    r["emcy_code"] = canopen::hex16(e.error_code);
    r["emcy"] = canopen::error_code_name(e.error_code);
  }
  return r;
}

std::error_code MoveLog::append(const std::vector<Json>& records) {
  std::error_code first;
  for (const Json& r : records) {
    const std::error_code ec = file_.write(r.dump(-1, ' ', false, Json::error_handler_t::replace));
    if (ec && !first) first = ec;
    history_.push_back(r);
    if (history_.size() > kHistory) history_.pop_front();
  }
  const std::error_code synced = file_.sync();
  return synced ? synced : first;
}

std::error_code MoveLog::append_supply(const Json& record) {
  const std::error_code ec = file_.write(record.dump(-1, ' ', false, Json::error_handler_t::replace));
  const std::error_code synced = file_.sync();
  return ec ? ec : synced;
}

MoveLog::Json MoveLog::last(std::size_t n) const {
  Json out = Json::array();
  const std::size_t from = history_.size() > n ? history_.size() - n : 0;
  for (std::size_t i = from; i < history_.size(); ++i) out.push_back(history_[i]);
  return out;
}

}  // namespace joule::daemon
