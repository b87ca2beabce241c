// SPDX-License-Identifier: Apache-2.0
#pragma once
// What jouled writes down: its journal (JouledLog), moves.jsonl (MoveLog), the traces
// (TraceWriter), the metrics textfile every metrics.period (Metrics), and the cycle's news as
// journal entries, metric counts and watcher events (EventReporter). Opened before the bus is
// touched, so that a path jouled cannot write stops the start with its name; reopened on SIGHUP
// (logrotate moved the files); closed last, with the final counts. Worker thread only.

#include <chrono>
#include <functional>
#include <span>
#include <vector>

#include "joule/config/config.hpp"
#include "joule/daemon/event_reporter.hpp"
#include "joule/daemon/jouled_log.hpp"
#include "joule/daemon/metrics.hpp"
#include "joule/daemon/move_log.hpp"
#include "joule/daemon/trace_writer.hpp"

namespace joule::daemon {

class Records {
 public:
  using Clock = std::chrono::steady_clock;

  // `broadcast`: the news for the watching clients.
  Records(const config::Config& config, EventReporter::Broadcast broadcast);
  Records(const Records&) = delete;
  Records& operator=(const Records&) = delete;

  JouledLog& log() noexcept { return log_; }
  MoveLog& moves() noexcept { return moves_; }
  Metrics& metrics() noexcept { return metrics_; }

  // log.directory (made if missing), moves.jsonl and the traces opened, the metrics textfile's
  // directory checked for writing. Throws std::runtime_error naming the path and what to do.
  void open();
  void reopen();  // SIGHUP
  // The cycle's news (event_reporter.hpp); false: not news (the daemon routes it).
  bool report(const Event& e) { return reporter_.report(e); }
  // One bounded pass of the traces (trace_writer.hpp).
  void drain_traces(const std::function<bool(TraceSample&)>& next,
                    const std::function<void(const TraceSample&)>& sample,
                    std::span<canopen::Bus* const> trace_sockets) {
    traces_.drain(next, sample, trace_sockets);
  }
  // The metrics textfile (metrics.textfile set), at most once a metrics.period unless `now`.
  // A failed write is logged (rate limited); the old file stays.
  void write_metrics(const Status& status, const std::vector<const Status*>& buses, Clock::time_point t, bool now);
  // moves.jsonl and the traces closed (what could not be written stays counted as dropped).
  void close();

 private:
  const config::Config& config_;
  JouledLog log_;
  MoveLog moves_;
  TraceWriter traces_;
  Metrics metrics_;
  EventReporter reporter_;
  Clock::time_point next_metrics_{};
};

}  // namespace joule::daemon
