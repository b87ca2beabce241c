// SPDX-License-Identifier: Apache-2.0
#pragma once
// The record of every finished move and axis: built from the plan and the cycle's measurement,
// appended to moves.jsonl (one JSON object per line, synced when the move's lines are written)
// and kept in memory (the last kHistory, for `energy`). A file that cannot take them (a full
// disk) loses nothing while memory holds: the lines wait in the LogFile and the error is returned
// for the daemon to tell the client and the journal. Worker thread only.

#include <deque>
#include <string>
#include <system_error>
#include <vector>

#include <nlohmann/json.hpp>

#include "joule/daemon/cycle.hpp"
#include "joule/daemon/logs.hpp"
#include "joule/daemon/planner.hpp"

namespace joule::daemon {

// Now, in UTC, as 2026-12-17T02:03:04.567Z.
std::string utc_timestamp();

// Why a move's measured energy is not to be relied on (rejected feedback during it, an
// uncertainty more than half the value), or empty.
std::string energy_doubt(const MoveMeasurement& m);
// A warning when the measured copper is far above the prediction (more than 3 times, beyond its
// uncertainty), naming the likely causes; else empty.
std::string energy_warning(const MoveMeasurement& m, double predicted_copper_j);

class MoveLog {
 public:
  using Json = nlohmann::json;
  static constexpr std::size_t kHistory = 1000;

  MoveLog() = default;
  explicit MoveLog(std::string path) : file_(std::move(path)) {}
  // Opens the file for appending and reads the last kHistory records back from it (a regular
  // file only: a device or a pipe is written, never read). Throws naming the file.
  void open();
  void reopen() { file_.reopen(); }
  void close() { file_.close(); }

  // One axis's record. `reason`: why the move did not complete, empty when it did.
  static Json record(const Event& finished, const PlannedAxis& axis, const std::string& reason,
                     const std::string& started_at, const std::string& finished_at);
  // Appends the records of one move (each a line and in the history) and syncs the file; the
  // error of the write or the sync, the lines kept to be written later.
  std::error_code append(const std::vector<Json>& records);
  // A shared supply's record ("record": "dc_bus", supply_log.hpp): a line of the file, not in the
  // moves' history.
  std::error_code append_supply(const Json& record);
  // The last `n` records, oldest first.
  Json last(std::size_t n) const;

  const std::string& path() const noexcept { return file_.path(); }
  std::size_t held() const noexcept { return file_.held(); }
  std::uint64_t dropped() const noexcept { return file_.dropped(); }

 private:
  LogFile file_;
  std::deque<Json> history_;
};

}  // namespace joule::daemon
