// SPDX-License-Identifier: Apache-2.0
#pragma once
// The records of the shared supplies (config dc_buses): each busy period Machine's SupplyMeter
// measured (supply_meter.hpp), beside what the plans of its moves predicted for that supply, as
// a line of moves.jsonl ("record": "dc_bus"), a log line and a watcher event; and the supplies'
// totals for `energy`, `status` and the metrics. Worker thread only.

#include <cstdint>
#include <deque>
#include <functional>
#include <map>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "joule/config/config.hpp"
#include "joule/daemon/move_log.hpp"
#include "joule/daemon/planner.hpp"
#include "joule/daemon/ports.hpp"
#include "joule/daemon/supply_meter.hpp"

namespace joule::daemon {

class SupplyLog {
 public:
  using Json = nlohmann::json;
  static constexpr std::size_t kHistory = 100;
  static constexpr std::size_t kPlansKept = 256;

  SupplyLog(const config::Config& config, MoveLog& moves, Logger& log, std::function<void(const Json&)> broadcast)
      : config_(config), moves_(moves), log_(log), broadcast_(std::move(broadcast)) {}

  // A move was submitted: what its plan predicts for each supply its axes share.
  void planned(std::uint32_t move, const PlannedMove& plan);
  // A busy period ended: its record, beside its moves' predictions.
  void on_window(const SupplyWindow& w);
  // Every supply's totals since jouled started (the `energy` and `status` answers).
  Json totals_json(const SupplyStatus& s) const;
  Json last(std::size_t n) const;

  static Json sums_json(const SupplySums& s, const std::string& prefix);

 private:
  const config::Config& config_;
  MoveLog& moves_;
  Logger& log_;
  std::function<void(const Json&)> broadcast_;
  std::map<std::uint32_t, std::vector<PlannedSupply>> plans_;
  std::deque<Json> history_;
};

}  // namespace joule::daemon
