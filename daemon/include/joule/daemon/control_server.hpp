// SPDX-License-Identifier: Apache-2.0
#pragma once
// The control socket: a Unix stream socket speaking JSON lines, several clients at once, driven
// by the daemon's poll loop. A line longer than kMaxLine gets an error reply and is discarded to
// its end; the connection lives on. A client that does not read its replies (a stalled `watch`)
// is disconnected once kMaxPendingOutput is queued for it, so it cannot grow the daemon.

#include <poll.h>

#include <cstdint>
#include <map>
#include <string>
#include <string_view>
#include <vector>

#include "joule/daemon/line_framer.hpp"

namespace joule::daemon {

using ClientId = std::uint64_t;

class ControlHandler {
 public:
  virtual ~ControlHandler() = default;
  virtual void on_line(ClientId client, std::string_view line) = 0;
  virtual void on_oversized(ClientId client) = 0;
  virtual void on_close(ClientId) {}
};

class ControlServer {
 public:
  static constexpr std::size_t kMaxLine = 64 * 1024;
  static constexpr std::size_t kMaxPendingOutput = 4 * 1024 * 1024;
  static constexpr std::size_t kMaxClients = 64;

  // Binds `path` (its directory is created; a stale socket replaced, a live one refused), sets
  // the mode, and the group when it is not empty. Throws std::runtime_error saying what to do.
  ControlServer(std::string path, unsigned mode, const std::string& group);
  ~ControlServer();
  ControlServer(const ControlServer&) = delete;
  ControlServer& operator=(const ControlServer&) = delete;

  void add_pollfds(std::vector<pollfd>& fds) const;
  // Accepts, reads and writes what the poll result allows; lines go to the handler.
  void handle(const std::vector<pollfd>& fds, ControlHandler& handler);
  // Queues one line (newline added); false when the client is gone.
  bool send(ClientId client, const std::string& line);
  bool connected(ClientId client) const { return clients_.count(client) != 0; }
  std::size_t client_count() const { return clients_.size(); }
  const std::string& path() const noexcept { return path_; }

 private:
  struct Client {
    int fd = -1;
    LineFramer framer;
    std::string out;
  };
  void accept_clients();
  void read_client(ClientId id, Client& c, ControlHandler& handler);
  void flush(Client& c);
  void drop(ClientId id, ControlHandler& handler);

  std::string path_;
  int listen_fd_ = -1;
  ClientId next_id_ = 1;
  std::map<ClientId, Client> clients_;
  std::vector<ClientId> closing_;
};

}  // namespace joule::daemon
