// SPDX-License-Identifier: Apache-2.0
#pragma once
// The moves on their way: from the cycle's acceptance to every axis's end, each axis's end a
// typed MoveRecord (what was planned, what the cycle measured, why it ended). When the last is
// in, the move's records go to moves.jsonl, the metrics and the journal, the watchers and the
// waiting client; JSON is made only there. A move the cycle of one bus refused stops its other
// buses' axes and ends with their records. Worker thread only.

#include <chrono>
#include <cstdint>
#include <functional>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "joule/config/config.hpp"
#include "joule/daemon/control_server.hpp"
#include "joule/daemon/metrics.hpp"
#include "joule/daemon/move_log.hpp"
#include "joule/daemon/planner.hpp"
#include "joule/daemon/ports.hpp"

namespace joule::daemon {

struct MoveRecord {
  enum class Result : std::uint8_t { kCompleted, kStopped, kFault, kRefused, kReplaced };
  std::size_t axis = 0;  // configuration index
  std::uint32_t move = 0;
  Result result = Result::kCompleted;
  std::string reason;  // why it did not complete; empty when it did
  PlannedAxis planned;
  Event finished;  // the cycle's kMoveFinished: measurement, EMCY code (none when refused)
  std::string started_at, finished_at;
};
std::string_view to_string(MoveRecord::Result result) noexcept;
// The record as moves.jsonl, `energy` and the answers carry it.
nlohmann::json to_json(const MoveRecord& record);

class MoveTracker {
 public:
  using Json = nlohmann::json;
  using Reply = std::function<void(ClientId client, const Json& id, const Json& body)>;
  using Broadcast = std::function<void(const Json& event)>;
  // A tracked move ended: its records (none when it was refused before any axis ran), and
  // why it was refused (empty when it was not).
  using Ended =
      std::function<void(std::uint32_t move, const std::vector<MoveRecord>& records, const std::string& refused)>;
  struct Ports {
    CommandSink& cycle;
    SdoWriter& sdo;  // mode pp: each move's trapezoid goes to the drive before the move
    Logger& log;
    MoveLog& moves;
    Metrics& metrics;
    Reply reply;
    Broadcast broadcast;
  };

  MoveTracker(const config::Config& config, Ports ports) : config_(config), ports_(std::move(ports)) {}
  void on_ended(Ended ended) { ended_ = std::move(ended); }
  // Each move as it is tracked, with its plan (the shared supplies' predictions).
  void on_tracked(std::function<void(std::uint32_t move, const PlannedMove& plan)> f) { tracked_ = std::move(f); }

  // The id the next move gets.
  std::uint32_t next_id() noexcept { return next_id_++; }
  // A planned move to the cycles; over several buses with a start instant they share. False: a
  // queue is full (nothing was sent). A move with axes in mode pp first writes each one's
  // trapezoid (0x6081, 0x6083, 0x6084) by SDO and goes to the cycle once all are in (written()).
  [[nodiscard]] bool submit(const PlannedMove& plan, std::uint32_t move, std::chrono::steady_clock::time_point now);
  // A write of submit() ended: the move goes to the cycle when its last is in, or ends refused
  // when one failed.
  void written(const SdoCompletion& done, std::chrono::steady_clock::time_point now);
  // Why `axis` cannot take a new move while a move's trapezoid is being written to it (empty: it can).
  std::string loading(std::size_t axis) const;
  // A stop for `axes`: a move whose trapezoid is still being written to one of them does not start.
  void cancel_loading(AxisMask axes, const std::string& why);
  // A move the cycle took, and who waits for its end (nobody: the answer was the acceptance).
  void track(std::uint32_t move, PlannedMove plan, std::optional<ClientId> waiting, Json request_id);
  // A velocity command started a jog on this axis (kJogStarted): its record, under `move`, from here.
  void track_jog(std::uint32_t move, std::size_t axis, const Status& status);
  bool tracking(std::uint32_t move) const { return moves_.count(move) != 0; }
  // The cycle's kMoveFinished for one axis; `status` for the bus state it may name.
  void on_finished(const Event& e, const Status& status);
  // The cycle's kMoveRefused.
  void on_refused(const Event& e);
  // The client went away: its moves go on, unanswered.
  void forget(ClientId client);
  // jouled stops with moves on their way: their clients are told.
  void abandon(const std::string& why);

 private:
  struct InFlight {
    PlannedMove plan;
    std::optional<ClientId> client;
    Json request_id;
    std::vector<std::optional<MoveRecord>> records;  // per planned axis
    std::string started_at;
    std::string refused;  // a bus's cycle refused it (over several buses: the others were stopped)
  };
  // A move whose PP axes' trapezoids are being written: its command waits for the last.
  struct Loading {
    Command command;
    AxisMask axes = 0;  // the PP axes written to
    std::size_t pending = 0;
    std::string error;  // the first write that failed, or a stop
  };
  std::string reason(const Event& e, const Status& status) const;
  bool send(Command& c, const PlannedMove& plan, std::chrono::steady_clock::time_point now);
  void refuse(std::uint32_t move, const std::string& why);
  void finish(std::map<std::uint32_t, InFlight>::iterator it);
  void log_record(const MoveRecord& r);

  const config::Config& config_;
  Ports ports_;
  Ended ended_;
  std::function<void(std::uint32_t move, const PlannedMove& plan)> tracked_;
  std::map<std::uint32_t, InFlight> moves_;
  std::map<std::uint32_t, Loading> loading_;
  std::uint32_t next_id_ = 1;
};

}  // namespace joule::daemon
