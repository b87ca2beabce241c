// SPDX-License-Identifier: Apache-2.0
#include "joule/daemon/sdo_jobs.hpp"

#include <stdexcept>
#include <string>

namespace joule::daemon {

void SdoJobQueue::push(ClientId client, Json id, protocol::SdoRequest request) {
  std::deque<Job>& q = jobs_[request.node];
  if (q.size() >= kMaxPerNode) {
    throw std::runtime_error("node " + std::to_string(request.node) + " has " + std::to_string(kMaxPerNode) +
                             " SDO requests waiting already; try again when they are answered");
  }
  q.push_back(Job{client, std::move(id), std::move(request), false});
}

void SdoJobQueue::drop_client(ClientId client) {
  for (auto& [node, jobs] : jobs_) {
    std::erase_if(jobs, [&](const Job& j) { return j.client == client && !j.started; });
  }
}

std::size_t SdoJobQueue::pending() const noexcept {
  std::size_t n = 0;
  for (const auto& [node, jobs] : jobs_) n += jobs.size();
  return n;
}

void SdoJobQueue::run(canopen::Master& master, const Busy& busy, std::chrono::steady_clock::time_point now,
                      const Reply& reply) {
  for (auto& [node, jobs] : jobs_) {
    if (busy && busy(node)) continue;
    canopen::SdoClient* c = master.sdo(node);
    if (c == nullptr) {
      for (const Job& j : jobs) {
        reply(j.client, j.id,
              protocol::error_body("node " + std::to_string(node) + " is not an axis of this configuration"));
      }
      jobs.clear();
      continue;
    }
    // Bounded: each pass either ends a job or starts one, and a started job makes the client busy.
    for (std::size_t guard = 0; guard < 2 * kMaxPerNode + 2 && !jobs.empty() && !c->busy(); ++guard) {
      Job& j = jobs.front();
      const protocol::SdoRequest& r = j.request;
      if (j.started) {
        if (const std::error_code ec = c->result()) {
          reply(j.client, j.id, protocol::sdo_abort_body(ec, c->aborted_by_server()));
        } else if (r.upload) {
          reply(j.client, j.id, protocol::sdo_upload_body(r.type, c->data()));
        } else {
          reply(j.client, j.id, {{"ok", true}});
        }
        jobs.pop_front();
        continue;
      }
      const std::error_code ec =
          r.upload ? c->start_upload(r.index, r.sub, now) : c->start_download(r.index, r.sub, r.data, now);
      if (ec) {
        reply(j.client, j.id, protocol::error_body(ec.message()));
        jobs.pop_front();
        continue;
      }
      j.started = true;
    }
  }
}

}  // namespace joule::daemon
