// SPDX-License-Identifier: Apache-2.0
#pragma once
// Homing (CiA 402 homing mode 6), the worker's side: the drive's own homing between two mode
// switches. Per axis: wait until it is enabled, holding and its brake released; write 0x6060 = 6
// (the homing parameters went in at setup); the cycle gives the drive the edge of bit 4 and
// watches the statusword (cycle.cpp); then 0x6060 back to the streaming mode, the RPDO's target
// already at the drive's new position, and the cycle streams from there. Every step is bounded:
// the wait, the homing (homing.timeout_ms, in the cycle), the SDO timeouts, a full queue.
// A request is answered when all its axes have ended. Worker thread only.

#include <chrono>
#include <functional>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "joule/config/config.hpp"
#include "joule/daemon/brakes.hpp"
#include "joule/daemon/control_server.hpp"
#include "joule/daemon/ports.hpp"

namespace joule::daemon {

class HomingCoordinator {
 public:
  using Clock = std::chrono::steady_clock;
  using Json = nlohmann::json;
  using Reply = std::function<void(ClientId client, const Json& id, const Json& body)>;
  static constexpr auto kReadyWait = std::chrono::seconds{15};  // enabled, brake released

  HomingCoordinator(const config::Config& config, CommandSink& cycle, SdoWriter& sdo, Logger& log,
                    const BrakeSequencer& brakes, Reply reply);

  // A client's request (no client: homing on start-up). Throws std::invalid_argument for an
  // axis without homing, std::runtime_error for one that cannot home now (why).
  void request(AxisMask axes, std::optional<ClientId> client, const Json& id, const Status& status,
               Clock::time_point now);
  void start(AxisMask axes, std::optional<ClientId> client, const Json& id, Clock::time_point now);
  // Once a pass of the worker loop; `stopping`: jouled stops, nothing new starts.
  void update(const Status& status, Clock::time_point now, bool stopping);
  // The cycle's kHomingFinished / kHomingRefused.
  void on_event(const Event& e, Clock::time_point now);
  // A mode write ended.
  void written(const SdoCompletion& done, Clock::time_point now);
  // The client went away: its homing goes on, unanswered.
  void forget(ClientId client);
  bool homing(std::size_t axis) const { return jobs_.count(axis) != 0; }

 private:
  struct Job {
    // kStart: in homing mode, for the cycle's next kHome; kDone: back, for its next kHomeDone
    // (one command per pass for every axis that got there: the cycle's queue is short).
    // kClosing: kHomeDone is in the cycle's queue; the answer waits until its status shows the
    // axis out of homing, so that a status right after it agrees.
    enum class Step : std::uint8_t { kWaiting, kToHoming, kStart, kHoming, kBack, kDone, kClosing };
    Step step = Step::kWaiting;
    Clock::time_point since{};
    Clock::time_point started{};
    bool ok = false;
    bool mode_back = false;  // the streaming mode was restored
    std::string error;       // why it failed
    double position_rad = 0.0;
  };
  struct Request {
    std::optional<ClientId> client;
    Json id;
    AxisMask axes = 0;
    Json results = Json::array();
  };
  bool write_mode(std::size_t axis, drives::Mode mode);  // false (logged): the node's SDO queue is full
  void wait_until_ready(std::size_t axis, Job& job, const AxisStatus& a, Clock::time_point now, bool stopping);
  void send_commands(Clock::time_point now, std::vector<std::size_t>& finished);
  void finish(std::size_t axis, Clock::time_point now);

  const config::Config& config_;
  CommandSink& cycle_;
  SdoWriter& sdo_;
  Logger& log_;
  const BrakeSequencer& brakes_;
  Reply reply_;
  std::map<std::size_t, Job> jobs_;
  std::vector<Request> requests_;
};

}  // namespace joule::daemon
