// SPDX-License-Identifier: Apache-2.0
#include "joule/daemon/sdo_router.hpp"

namespace joule::daemon {

SdoRouter::SdoRouter(const config::Config& config, MasterOf master_of)
    : config_(config),
      master_of_(std::move(master_of)),
      queues_(config.buses.size()),
      brakes_(port(kBrakeClient)),
      homing_(port(kHomingClient)),
      profiles_(port(kProfileClient)) {}

SdoPort SdoRouter::port(ClientId client) {
  return SdoPort(
      client, [this](std::size_t axis) -> SdoJobQueue& { return queues_[config_.axes[axis].bus]; },
      [this](std::size_t axis) { return static_cast<canopen::NodeId>(config_.axes[axis].node); });
}

void SdoRouter::queue(std::size_t bus, ClientId client, const nlohmann::json& id, const protocol::SdoRequest& request) {
  queues_.at(bus).push(client, id, request);
}

void SdoRouter::drop_client(ClientId client) {
  for (SdoJobQueue& q : queues_) q.drop_client(client);
}

void SdoRouter::run(Clock::time_point now, const Busy& busy, const Reply& reply) {
  for (std::size_t b = 0; b < queues_.size(); ++b) {
    queues_[b].run(
        master_of_(b), [&busy, b](canopen::NodeId node) { return busy(b, node); }, now,
        [this, &reply](ClientId client, const nlohmann::json& id, const nlohmann::json& body) {
          if (client == kBrakeClient) {
            brakes_.completed(id, body);
          } else if (client == kHomingClient) {
            homing_.completed(id, body);
          } else if (client == kProfileClient) {
            profiles_.completed(id, body);
          } else {
            reply(client, id, body);
          }
        });
  }
}

std::size_t SdoRouter::pending() const noexcept {
  std::size_t n = 0;
  for (const SdoJobQueue& q : queues_) n += q.pending();
  return n;
}

}  // namespace joule::daemon
