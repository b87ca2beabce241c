// SPDX-License-Identifier: Apache-2.0
#pragma once
// jouled's metrics in the Prometheus text exposition format, for node-exporter's textfile
// collector (the service keeps no network socket): the counters the worker keeps from the move
// records and events, and the cycle's status, rendered on demand and written atomically (a
// temporary file in the same directory, renamed over the old one). Worker thread only.
//
// Families (units in the names, counters ending in _total):
//   joule_energy_joules_total{axis,kind}        copper, mechanical, electrical, electrical_noregen:
//                                               the energy delivered (mechanical and electrical
//                                               without what was returned)
//   joule_energy_returned_joules_total{axis,kind}  mechanical, electrical: what came back (a
//                                               lowered load, braking); net = delivered − returned
//   joule_moves_total{axis,profile,result}
//   joule_move_energy_error_ratio{kind}         histogram of (measured − predicted) / predicted,
//                                               copper and electrical, over completed moves
//   joule_cycle_latency_seconds                 histogram of the cycle's wake-up latency
//   joule_cycle_overruns_total, joule_cycles_total
//   joule_bus_frames_total{bus,direction}, joule_bus_errors_total{bus,kind}, joule_bus_up{bus}
//   joule_drive_state{axis,state}               1 for the CiA 402 state the drive is in, else 0
//   joule_heartbeat_lost_total{axis}

#include <array>
#include <cstdint>
#include <map>
#include <string>
#include <system_error>
#include <tuple>
#include <vector>

#include "joule/daemon/cycle.hpp"
#include "joule/daemon/supply_meter.hpp"

namespace joule::daemon {

class Metrics {
 public:
  // The buckets' upper bounds of the energy error histogram (+Inf added).
  static constexpr std::array<double, 13> kErrorBuckets{-0.2,  -0.1, -0.05, -0.02, -0.01, -0.005, 0.0,
                                                        0.005, 0.01, 0.02,  0.05,  0.1,   0.2};
  // The cycle latency's, in seconds: edges of LatencyHistogram's bins.
  static constexpr std::array<double, 11> kLatencyBuckets{10e-6, 20e-6, 50e-6, 100e-6, 200e-6, 500e-6,
                                                          1e-3,  2e-3,  5e-3,  10e-3,  20e-3};

  Metrics(std::vector<std::string> axis_names, std::string bus_name);
  // Several buses: the interfaces, in the configuration's order.
  Metrics(std::vector<std::string> axis_names, std::vector<std::string> bus_names);

  // A finished move's record for one axis (the moves.jsonl object).
  void count_move(const std::string& axis, const std::string& profile, const std::string& result,
                  double predicted_copper_j, double measured_copper_j, double predicted_electrical_j,
                  double measured_electrical_j);
  void count_heartbeat_lost(std::size_t axis);
  // The shared supplies (config dc_buses), by name, and their totals as of now.
  void set_supplies(std::vector<std::string> names) { supplies_ = std::move(names); }
  void supply_totals(const SupplyStatus& s) { supply_totals_ = s; }

  // The whole exposition.
  // `status` is the machine's (every axis); `buses` each bus's own, in order (empty: one bus,
  // `status`'s).
  std::string render(const Status& status, const std::vector<const Status*>& buses = {}) const;

  // render() written to `path` through a temporary file and a rename; the error when it could not
  // be (the old file stays as it was).
  std::error_code write(const std::string& path, const Status& status,
                        const std::vector<const Status*>& buses = {}) const;

 private:
  std::vector<std::string> supplies_;
  SupplyStatus supply_totals_{};
  struct Histogram {
    std::array<std::uint64_t, kErrorBuckets.size()> counts{};  // non-cumulative, per bucket
    std::uint64_t count = 0;
    double sum = 0.0;
    void add(double v);
  };
  std::vector<std::string> axes_;
  std::vector<std::string> buses_;
  std::map<std::tuple<std::string, std::string, std::string>, std::uint64_t> moves_;
  std::vector<std::uint64_t> heartbeat_lost_;
  Histogram copper_error_, electrical_error_;
};

// A label value as the text format wants it: backslash, double quote and newline escaped.
std::string prometheus_label(const std::string& value);

}  // namespace joule::daemon
