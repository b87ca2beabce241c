// SPDX-License-Identifier: Apache-2.0
#pragma once
// A node on a LoopbackNetwork that answers expedited SDO from a small object map and records
// every request: the scripted peer of master-side unit tests (the full server is joule-vdrive's).

#include <atomic>
#include <chrono>
#include <map>
#include <mutex>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include "joule/canopen/candump_log.hpp"
#include "joule/canopen/loopback_bus.hpp"

namespace joule::testing {

class ScriptedSdoNode {
 public:
  using Key = std::pair<std::uint16_t, std::uint8_t>;

  ScriptedSdoNode(canopen::LoopbackNetwork& net, canopen::NodeId node, std::map<Key, std::vector<std::uint8_t>> objects)
      : bus_(net.connect("scripted node")), node_(node), objects_(std::move(objects)) {
    thread_ = std::thread([this] { run(); });
  }
  ~ScriptedSdoNode() {
    stop_ = true;
    thread_.join();
  }
  std::vector<std::string> requests() {
    std::lock_guard lock(mutex_);
    return requests_;
  }
  // Writes of this object are refused as a read-only object's (abort 0x06010002).
  void make_read_only(std::uint16_t index, std::uint8_t sub) {
    std::lock_guard lock(mutex_);
    read_only_.insert({index, sub});
  }
  std::vector<std::uint8_t> object(std::uint16_t index, std::uint8_t sub) {
    std::lock_guard lock(mutex_);
    return objects_[{index, sub}];
  }

 private:
  void run() {
    using namespace std::chrono_literals;
    canopen::ReceivedFrame r;
    std::error_code ec;
    while (!stop_) {
      if (!bus_->wait(5ms, ec) || !bus_->receive(r, ec)) continue;
      const canopen::Frame& f = r.frame;
      if (f.id() != 0x600U + node_ || f.dlc() != 8) continue;
      std::lock_guard lock(mutex_);
      requests_.push_back(canopen::format_frame(f));
      const Key key{static_cast<std::uint16_t>(f[1] | f[2] << 8), f[3]};
      std::array<std::uint8_t, 8> reply{0x80, f[1], f[2], f[3], 0x00, 0x00, 0x02, 0x06};  // does not exist
      const auto it = objects_.find(key);
      const std::uint8_t cs = f[0] >> 5;
      if (it != objects_.end() && cs == 2 && it->second.size() <= 4) {
        reply = {static_cast<std::uint8_t>(0x43 | ((4 - it->second.size()) << 2)), f[1], f[2], f[3], 0, 0, 0, 0};
        std::copy(it->second.begin(), it->second.end(), reply.begin() + 4);
      } else if (cs == 1 && read_only_.count(key) != 0) {
        reply = {0x80, f[1], f[2], f[3], 0x02, 0x00, 0x01, 0x06};
      } else if (cs == 1 && (f[0] & 0x02) != 0) {
        const std::size_t n = (f[0] & 0x01) != 0 ? 4 - ((f[0] >> 2) & 3) : 4;
        objects_[key].assign(f.payload().begin() + 4, f.payload().begin() + 4 + static_cast<std::ptrdiff_t>(n));
        reply = {0x60, f[1], f[2], f[3], 0, 0, 0, 0};
      }
      bus_->send(canopen::Frame::data(0x580U + node_, reply));
    }
  }

  std::unique_ptr<canopen::LoopbackBus> bus_;
  canopen::NodeId node_;
  std::mutex mutex_;
  std::map<Key, std::vector<std::uint8_t>> objects_;
  std::set<Key> read_only_;
  std::vector<std::string> requests_;
  std::atomic<bool> stop_{false};
  std::thread thread_;
};

}  // namespace joule::testing
