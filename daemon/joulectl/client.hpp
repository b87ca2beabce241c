// SPDX-License-Identifier: Apache-2.0
#pragma once
// joulectl's daemon mode: one request to jouled's control socket (JSON lines), the answer as a
// table, or as the daemon's JSON with --json.

#include <optional>
#include <string>

#include <nlohmann/json.hpp>

namespace joule::joulectl {

struct ClientOptions {
  std::string socket = "/run/joule/jouled.sock";
  bool json = false;
  double timeout_s = 30.0;  // for an answer (a --wait move: its duration is added)
  std::string write_file;   // identify: where the motor: YAML fragment goes
  bool wide = false;        // every column of the tables; by default they fit in 100 columns
  bool redraw = false;      // watch: redraw the status in place (a terminal), else plain lines
};

// Sends `request` and prints the answer (or, with `stream`, every line until `count` lines or
// `seconds` pass). Exit status: 0 ok, 1 the daemon refused or the move did not complete, or
// jouled is not reachable.
int request(const ClientOptions& o, nlohmann::json request, bool stream = false,
            std::optional<unsigned long> count = {}, std::optional<double> seconds = {});

}  // namespace joule::joulectl
