// SPDX-License-Identifier: Apache-2.0
#include "joule/daemon/sdo_port.hpp"

#include <cstdlib>
#include <string>

namespace joule::daemon {

bool SdoPort::write(const SdoWrite& w) {
  protocol::SdoRequest r;
  r.node = node_of_(w.axis);
  r.upload = false;
  r.index = w.index;
  r.sub = w.sub;
  r.type = w.type;
  try {
    r.data = canopen::encode_value(w.type, std::to_string(w.value));
    const std::uint64_t key = next_++;
    queue_of_(w.axis).push(client_, nlohmann::json(key), std::move(r));
    pending_.emplace(key, w);
  } catch (const std::exception&) {  // the node's queue is full (or a value its type cannot hold)
    return false;
  }
  return true;
}

void SdoPort::completed(const nlohmann::json& id, const nlohmann::json& body) {
  if (!id.is_number_unsigned()) return;
  const auto it = pending_.find(id.get<std::uint64_t>());
  if (it == pending_.end()) return;
  SdoCompletion done;
  done.write = it->second;
  pending_.erase(it);
  done.ok = body.value("ok", false);
  if (!done.ok) done.error = body.value("error", std::string("no reason given"));
  if (!done.ok && body.value("by_server", false)) {
    const std::string code = body.value("abort_code", std::string());
    done.abort_code = static_cast<std::uint32_t>(std::strtoul(code.c_str(), nullptr, 16));
  }
  if (deliver_) deliver_(done);
}

}  // namespace joule::daemon
