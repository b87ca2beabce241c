// SPDX-License-Identifier: Apache-2.0
#include "joule/daemon/supply_log.hpp"

#include <cmath>
#include <cstdio>

#include "joule/daemon/journal.hpp"

namespace joule::daemon {

void SupplyLog::planned(std::uint32_t move, const PlannedMove& plan) {
  if (plan.supplies.empty()) return;
  plans_[move] = plan.supplies;
  while (plans_.size() > kPlansKept) plans_.erase(plans_.begin());
}

SupplyLog::Json SupplyLog::sums_json(const SupplySums& s, const std::string& prefix) {
  return {{prefix + "battery_j", s.battery_j},
          {prefix + "battery_j_uncertainty", s.uncertainty_j},
          {prefix + "drawn_j", s.drawn_j},
          {prefix + "returned_j", s.returned_j},
          {prefix + "burnt_j", s.burnt_j}};
}

void SupplyLog::on_window(const SupplyWindow& w) {
  if (w.supply >= config_.dc_buses.size()) return;
  const config::DcBusConfig& bus = config_.dc_buses[w.supply];
  Json axes = Json::array();
  for (const std::size_t i : bus.axes) axes.push_back(config_.axes[i].name);
  Json moves = Json::array();
  // The prediction: the sum over the window's moves of what each predicted for this supply
  // (null when a move has none, a jog, or it was not planned here).
  double predicted = 0.0, together = 0.0, separate = 0.0;
  bool known = w.move_count > 0 && !w.more_moves, staggered = false;
  for (std::size_t k = 0; k < w.move_count; ++k) {
    moves.push_back(w.moves[k]);
    const auto it = plans_.find(w.moves[k]);
    const PlannedSupply* p = nullptr;
    if (it != plans_.end()) {
      for (const PlannedSupply& s : it->second) {
        if (s.dc_bus == w.supply) p = &s;
      }
    }
    if (p == nullptr) {
      known = false;
      continue;
    }
    predicted += p->predicted.battery_j;
    together += p->together_battery_j;
    separate += p->predicted.axes_battery_j;
    staggered = staggered || p->staggered;
  }
  // Moves planned apart that overlapped: their plans knew nothing of each other, so the supply's
  // prediction is not theirs summed (given apart); only one move's is the supply's.
  const bool one_plan = known && w.move_count == 1;
  Json r = {{"record", "dc_bus"},
            {"dc_bus", bus.name},
            {"axes", axes},
            {"moves", moves},
            {"brake_resistor", bus.brake_resistor},
            {"regen_efficiency", bus.regen_efficiency},
            {"motoring_efficiency", bus.motoring_efficiency},
            {"duration_s", w.duration_s},
            {"finished_at", utc_timestamp()},
            {"predicted_battery_j", one_plan ? Json(predicted) : Json(nullptr)},
            {"predicted_separate_supplies_battery_j", known ? Json(separate) : Json(nullptr)},
            {"staggered", staggered}};
  if (staggered) r["predicted_together_battery_j"] = one_plan ? Json(together) : Json(nullptr);
  if (known && w.move_count > 1) r["predicted_moves_apart_battery_j"] = predicted;
  r.update(sums_json(w.sums, "measured_"));
  const std::error_code ec = moves_.append_supply(r);
  history_.push_back(r);
  if (history_.size() > kHistory) history_.pop_front();
  char line[320];
  std::snprintf(line, sizeof line, "dc bus %s: moves", bus.name.c_str());
  std::string text = line;
  for (std::size_t k = 0; k < w.move_count; ++k) text += (k == 0 ? " " : ", ") + std::to_string(w.moves[k]);
  std::snprintf(line, sizeof line, ": supply %.6g J measured (drawn %.6g J, returned %.6g J, burnt %.6g J)",
                w.sums.battery_j, w.sums.drawn_j, w.sums.returned_j, w.sums.burnt_j);
  text += line;
  if (one_plan) {
    std::snprintf(line, sizeof line, ", %.6g J predicted%s", predicted, staggered ? " (staggered starts)" : "");
    text += line;
  }
  if (ec) text += "; moves.jsonl: " + ec.message();
  LogFields fields;
  fields.message_id = message_id::kMoveEnded;
  fields.energy_j = w.sums.battery_j;
  fields.has_energy = std::isfinite(w.sums.battery_j);
  log_.log(Priority::kInfo, text, fields);
  broadcast_(Json{{"event", "dc_bus"}, {"record", r}});
}

SupplyLog::Json SupplyLog::totals_json(const SupplyStatus& s) const {
  Json out = Json::array();
  for (std::size_t d = 0; d < config_.dc_buses.size() && d < s.count; ++d) {
    const config::DcBusConfig& bus = config_.dc_buses[d];
    Json axes = Json::array();
    for (const std::size_t i : bus.axes) axes.push_back(config_.axes[i].name);
    Json j = {{"name", bus.name},
              {"axes", axes},
              {"brake_resistor", bus.brake_resistor},
              {"stagger", bus.stagger},
              {"busy", s.busy[d]}};
    j.update(sums_json(s.totals[d], ""));
    out.push_back(j);
  }
  return out;
}

SupplyLog::Json SupplyLog::last(std::size_t n) const {
  Json out = Json::array();
  const std::size_t from = history_.size() > n ? history_.size() - n : 0;
  for (std::size_t i = from; i < history_.size(); ++i) out.push_back(history_[i]);
  return out;
}

}  // namespace joule::daemon
