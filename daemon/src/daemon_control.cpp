// The daemon's buses as the control requests reach them (control_service.hpp's BusPort), and the
// SDO job queues run on each bus's worker master, their answers routed to whoever asked.
#include "joule/daemon/daemon.hpp"

namespace joule::daemon {

bool Daemon::has_node(std::size_t bus, canopen::NodeId node) const { return plant_.buses[bus].worker->has_node(node); }

void Daemon::queue_sdo(std::size_t bus, ClientId client, const Json& id, const protocol::SdoRequest& request) {
  plant_.buses[bus].sdo_jobs.push(client, id, request);
  run_sdo_jobs();
}

void Daemon::drop_client(ClientId client) {
  for (BusLink& b : plant_.buses) b.sdo_jobs.drop_client(client);
}

void Daemon::run_sdo_jobs() {
  for (std::size_t b = 0; b < config_.buses.size(); ++b) {
    plant_.buses[b].sdo_jobs.run(
        *plant_.buses[b].worker, [this, b](canopen::NodeId node) { return reconfigurer_->busy(b, node); }, Clock::now(),
        [this](ClientId client, const Json& id, const Json& body) {
          if (client == kBrakeClient) {
            brake_sdo_->completed(id, body);
          } else if (client == kHomingClient) {
            homing_sdo_->completed(id, body);
          } else {
            control_service_->reply(client, id, body);
          }
        });
  }
}

}  // namespace joule::daemon
