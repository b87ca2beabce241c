// SPDX-License-Identifier: Apache-2.0
// The daemon's buses as the control requests reach them (control_service.hpp's BusPort), and the
// SDO job queues run on each bus's worker master, their answers routed to whoever asked.
#include "joule/daemon/daemon.hpp"

namespace joule::daemon {

bool Daemon::has_node(std::size_t bus, canopen::NodeId node) const { return plant_.buses[bus].worker->has_node(node); }

void Daemon::queue_sdo(std::size_t bus, ClientId client, const Json& id, const protocol::SdoRequest& request) {
  sdo_.queue(bus, client, id, request);
  run_sdo_jobs();
}

void Daemon::drop_client(ClientId client) { sdo_.drop_client(client); }

void Daemon::run_sdo_jobs() {
  sdo_.run(
      Clock::now(), [this](std::size_t bus, canopen::NodeId node) { return reconfigurer_->busy(bus, node); },
      [this](ClientId client, const Json& id, const Json& body) { reply(client, id, body); });
}

}  // namespace joule::daemon
