// SPDX-License-Identifier: Apache-2.0
#include "joule/daemon/records.hpp"

#include <stdexcept>

#include "joule/daemon/preflight.hpp"

namespace joule::daemon {
namespace {

std::vector<std::string> axis_names(const config::Config& config) {
  std::vector<std::string> names;
  for (const auto& a : config.axes) names.push_back(a.name);
  return names;
}

std::vector<std::string> interfaces(const config::Config& config) {
  std::vector<std::string> out;
  for (const auto& b : config.buses) out.push_back(b.interface);
  return out;
}

}  // namespace

Records::Records(const config::Config& config, EventReporter::Broadcast broadcast)
    : config_(config),
      log_(config),
      moves_(config.log.directory + "/moves.jsonl"),
      traces_(config),
      metrics_(axis_names(config), interfaces(config)),
      reporter_(config, log_, metrics_, std::move(broadcast)) {
  std::vector<std::string> supplies;
  for (const config::DcBusConfig& d : config.dc_buses) supplies.push_back(d.name);
  metrics_.set_supplies(std::move(supplies));
}

void Records::open() {
  make_directories(config_.log.directory);
  moves_.open();
  if (const std::string problem = metrics_directory_problem(config_); !problem.empty())
    throw std::runtime_error(problem);
  traces_.open();
}

void Records::reopen() {
  moves_.reopen();
  traces_.reopen();
  log_.log(Priority::kInfo, "SIGHUP: logs reopened");
}

void Records::write_metrics(const Status& status, const std::vector<const Status*>& buses, Clock::time_point t,
                            bool now) {
  if (config_.metrics.textfile.empty()) return;
  if (!now && t < next_metrics_) return;
  next_metrics_ = t + config_.metrics.period;
  if (const std::error_code ec = metrics_.write(config_.metrics.textfile, status, buses)) {
    log_.limited(Priority::kWarning, "metrics",
                 "cannot write the metrics to " + config_.metrics.textfile + ": " + ec.message() +
                     " (jouled needs write access to its directory: a temporary file is renamed over it)",
                 with_id(message_id::kLogError));
  }
}

void Records::close() {
  moves_.close();
  traces_.close();
}

}  // namespace joule::daemon
