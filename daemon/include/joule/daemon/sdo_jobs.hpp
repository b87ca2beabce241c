// SPDX-License-Identifier: Apache-2.0
#pragma once
// Clients' SDO transfers (sdo-read, sdo-write), queued per node and run one at a time per node on
// the worker's master: a node's SDO server answers one transfer at a time. A job is answered when
// it ends (an abort with its code); a client that disconnects loses the jobs not yet on the bus.
// Worker thread only.

#include <chrono>
#include <cstddef>
#include <deque>
#include <functional>
#include <map>

#include <nlohmann/json.hpp>

#include "joule/canopen/master.hpp"
#include "joule/daemon/control_protocol.hpp"
#include "joule/daemon/control_server.hpp"

namespace joule::daemon {

class SdoJobQueue {
 public:
  using Json = nlohmann::json;
  using Reply = std::function<void(ClientId client, const Json& id, const Json& body)>;
  using Busy = std::function<bool(canopen::NodeId node)>;
  static constexpr std::size_t kMaxPerNode = 64;

  // Throws std::runtime_error when the node already has kMaxPerNode jobs waiting.
  void push(ClientId client, Json id, protocol::SdoRequest request);
  // The jobs of a client that went away, except one already on the bus (it finishes, unanswered).
  void drop_client(ClientId client);
  // Finishes the transfers that ended, answering their clients, and starts the next ones. A node
  // for which `busy` says so (jouled reconfigures it) is left alone until it is not.
  void run(canopen::Master& master, const Busy& busy, std::chrono::steady_clock::time_point now, const Reply& reply);
  std::size_t pending() const noexcept;

 private:
  struct Job {
    ClientId client;
    Json id;
    protocol::SdoRequest request;
    bool started = false;  // on the bus
  };
  std::map<canopen::NodeId, std::deque<Job>> jobs_;
};

}  // namespace joule::daemon
