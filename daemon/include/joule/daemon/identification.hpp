// SPDX-License-Identifier: Apache-2.0
#pragma once
// `identify`: an excitation within the travel the client allows (s-curve moves out and back at
// four speeds, each followed by its settling hold), the drive's samples of that axis collected
// by their index (a lost sample leaves a hole, never a shifted series), then the fit
// (profiles/identify.hpp), its samples and plot written by the log module (logs.hpp), and the
// answer; with `apply`, the axis's motor model replaced for the planner. One at a time; a stop,
// a fault, a refusal, a client that goes away or jouled's stop ends it. Worker thread only.

#include <functional>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include <nlohmann/json.hpp>

#include "joule/config/config.hpp"
#include "joule/daemon/brakes.hpp"
#include "joule/daemon/control_protocol.hpp"
#include "joule/daemon/move_tracker.hpp"
#include "joule/daemon/ports.hpp"
#include "joule/profiles/identify.hpp"

namespace joule::daemon {

class Identification {
 public:
  using Json = nlohmann::json;
  using Reply = std::function<void(ClientId client, const Json& id, const Json& body)>;
  static constexpr std::size_t kMaxSamples = 1'000'000;  // about half an hour at 2 ms
  struct Ports {
    CommandSink& cycle;
    StatusView& status;
    SampleControl& samples;
    MoveTracker& moves;
    const BrakeSequencer& brakes;
    Logger& log;
    Reply reply;
  };

  // `config`: the axes; `apply` replaces an axis's motor model in it.
  Identification(config::Config& config, Ports ports) : config_(config), ports_(std::move(ports)) {}

  // Starts one and answers its acceptance; throws std::runtime_error (why) when it cannot.
  void request(const protocol::Identify& r, ClientId client, const Json& id);
  // A sample the cycle queued.
  void on_sample(const TraceSample& t);
  // One of the tracker's moves ended (records empty: it was refused).
  void on_move_ended(std::uint32_t move, const std::vector<MoveRecord>& records, const std::string& refused);
  // Ends it (if one runs): its move is stopped, its client told why.
  void abort(const std::string& why);
  void forget(ClientId client);
  bool active() const noexcept { return job_.has_value(); }

 private:
  struct Job {
    std::size_t axis = 0;
    std::optional<ClientId> client;
    Json id;
    bool apply = false;
    std::vector<std::pair<double, double>> steps;  // target (rad, axis side), duration (s)
    std::size_t next = 0;
    std::uint32_t move = 0;  // the move on its way
    std::vector<profiles::IdentifySample> samples;
    std::uint64_t first_feedback = 0;
    double gear_ratio = 1.0, torque_constant_nm_a = 0.0;  // the axis's, to the motor side
  };
  void check(const protocol::Identify& r, const AxisStatus& s) const;
  void next();
  void finish();
  // The fit's figures, its files and, with `apply`, the new model.
  Json report(const Job& j, const profiles::MotorFit& f, bool& applied);

  config::Config& config_;
  Ports ports_;
  std::optional<Job> job_;
};

}  // namespace joule::daemon
