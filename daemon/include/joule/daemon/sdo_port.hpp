// SPDX-License-Identifier: Apache-2.0
#pragma once
// A component's SDO writer on the worker's SDO job queues (sdo_jobs.hpp), under a client id of
// its own: each write is queued like a client's request, and its end comes back as a typed
// SdoCompletion to the component's callback. Worker thread only.

#include <cstdint>
#include <functional>
#include <map>

#include <nlohmann/json.hpp>

#include "joule/daemon/ports.hpp"
#include "joule/daemon/sdo_jobs.hpp"

namespace joule::daemon {

class SdoPort final : public SdoWriter {
 public:
  using QueueOf = std::function<SdoJobQueue&(std::size_t axis)>;
  using NodeOf = std::function<canopen::NodeId(std::size_t axis)>;
  using Deliver = std::function<void(const SdoCompletion& done)>;

  SdoPort(ClientId client, QueueOf queue_of, NodeOf node_of)
      : client_(client), queue_of_(std::move(queue_of)), node_of_(std::move(node_of)) {}
  void deliver_to(Deliver deliver) { deliver_ = std::move(deliver); }
  ClientId client() const noexcept { return client_; }

  bool write(const SdoWrite& write) override;
  // One of this port's jobs ended: `id` as it was queued, `body` the queue's answer.
  void completed(const nlohmann::json& id, const nlohmann::json& body);
  std::size_t pending() const noexcept { return pending_.size(); }

 private:
  ClientId client_;
  QueueOf queue_of_;
  NodeOf node_of_;
  Deliver deliver_;
  std::uint64_t next_ = 0;
  std::map<std::uint64_t, SdoWrite> pending_;
};

}  // namespace joule::daemon
