// SPDX-License-Identifier: Apache-2.0
#include "joule/daemon/control_server.hpp"

#include <fcntl.h>
#include <grp.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/un.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <stdexcept>

#include "joule/daemon/logs.hpp"

namespace joule::daemon {
namespace {

sockaddr_un address(const std::string& path) {
  sockaddr_un a{};
  a.sun_family = AF_UNIX;
  if (path.empty() || path.size() >= sizeof a.sun_path) {
    throw std::runtime_error("control.socket '" + path + "' must have 1.." + std::to_string(sizeof a.sun_path - 1) +
                             " characters");
  }
  std::memcpy(a.sun_path, path.c_str(), path.size() + 1);
  return a;
}

std::string errno_text() { return std::strerror(errno); }

}  // namespace

ControlServer::ControlServer(std::string path, unsigned mode, const std::string& group) : path_(std::move(path)) {
  const sockaddr_un a = address(path_);
  if (const auto slash = path_.find_last_of('/'); slash != std::string::npos && slash > 0)
    make_directories(path_.substr(0, slash));
  struct stat st {};
  if (::lstat(path_.c_str(), &st) == 0) {
    if (!S_ISSOCK(st.st_mode)) throw std::runtime_error("control.socket '" + path_ + "' exists and is not a socket");
    const int probe = ::socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0);
    const bool live = probe >= 0 && ::connect(probe, reinterpret_cast<const sockaddr*>(&a), sizeof a) == 0;
    if (probe >= 0) ::close(probe);
    if (live) throw std::runtime_error("another jouled is listening on '" + path_ + "': stop it first");
    ::unlink(path_.c_str());
  }
  listen_fd_ = ::socket(AF_UNIX, SOCK_STREAM | SOCK_NONBLOCK | SOCK_CLOEXEC, 0);
  if (listen_fd_ < 0) throw std::runtime_error("cannot create the control socket: " + errno_text());
  if (::bind(listen_fd_, reinterpret_cast<const sockaddr*>(&a), sizeof a) != 0) {
    const std::string e = errno_text();
    ::close(listen_fd_);
    throw std::runtime_error("cannot bind the control socket '" + path_ + "': " + e);
  }
  if (::chmod(path_.c_str(), static_cast<mode_t>(mode)) != 0)
    throw std::runtime_error("cannot chmod '" + path_ + "': " + errno_text());
  if (!group.empty()) {
    const struct group* g = ::getgrnam(group.c_str());
    if (g == nullptr) {
      throw std::runtime_error(
          "control.group '" + group +
          "' does not exist: create it (systemd-sysusers installs 'joule') or change control.group");
    }
    if (::chown(path_.c_str(), static_cast<uid_t>(-1), g->gr_gid) != 0) {
      throw std::runtime_error("cannot give '" + path_ + "' to group '" + group + "': " + errno_text());
    }
  }
  if (::listen(listen_fd_, 16) != 0) throw std::runtime_error("cannot listen on '" + path_ + "': " + errno_text());
}

ControlServer::~ControlServer() {
  for (auto& [id, c] : clients_) ::close(c.fd);
  if (listen_fd_ >= 0) {
    ::close(listen_fd_);
    ::unlink(path_.c_str());
  }
}

void ControlServer::add_pollfds(std::vector<pollfd>& fds) const {
  fds.push_back({listen_fd_, POLLIN, 0});
  for (const auto& [id, c] : clients_)
    fds.push_back({c.fd, static_cast<short>(POLLIN | (c.out.empty() ? 0 : POLLOUT)), 0});
}

void ControlServer::accept_clients() {
  for (;;) {
    const int fd = ::accept4(listen_fd_, nullptr, nullptr, SOCK_NONBLOCK | SOCK_CLOEXEC);
    if (fd < 0) return;
    if (clients_.size() >= kMaxClients) {
      static const char kFull[] = "{\"ok\":false,\"error\":\"too many control clients\"}\n";
      (void)!::write(fd, kFull, sizeof kFull - 1);
      ::close(fd);
      continue;
    }
    clients_.emplace(next_id_++, Client{fd, LineFramer(kMaxLine), {}});
  }
}

void ControlServer::read_client(ClientId id, Client& c, ControlHandler& handler) {
  char buffer[16384];
  for (;;) {
    const ssize_t n = ::read(c.fd, buffer, sizeof buffer);
    if (n == 0 || (n < 0 && errno != EAGAIN && errno != EWOULDBLOCK && errno != EINTR)) {
      closing_.push_back(id);
      return;
    }
    if (n < 0) {
      if (errno == EINTR) continue;
      return;
    }
    const bool alive = c.framer.feed(
        std::string_view(buffer, static_cast<std::size_t>(n)),
        [&](std::string_view line) {
          handler.on_line(id, line);
          return clients_.count(id) != 0;
        },
        [&] {
          handler.on_oversized(id);
          return clients_.count(id) != 0;
        });
    if (!alive) return;
  }
}

void ControlServer::flush(Client& c) {
  while (!c.out.empty()) {
    const ssize_t n = ::send(c.fd, c.out.data(), c.out.size(), MSG_NOSIGNAL | MSG_DONTWAIT);
    if (n <= 0) return;
    c.out.erase(0, static_cast<std::size_t>(n));
  }
}

bool ControlServer::send(ClientId id, const std::string& line) {
  const auto it = clients_.find(id);
  if (it == clients_.end()) return false;
  Client& c = it->second;
  c.out += line;
  c.out += '\n';
  flush(c);
  if (c.out.size() > kMaxPendingOutput) {
    closing_.push_back(id);
    return false;
  }
  return true;
}

void ControlServer::drop(ClientId id, ControlHandler& handler) {
  const auto it = clients_.find(id);
  if (it == clients_.end()) return;
  ::close(it->second.fd);
  clients_.erase(it);
  handler.on_close(id);
}

void ControlServer::handle(const std::vector<pollfd>& fds, ControlHandler& handler) {
  for (const pollfd& p : fds) {
    if (p.revents == 0) continue;
    if (p.fd == listen_fd_) {
      accept_clients();
      continue;
    }
    for (auto& [id, c] : clients_) {
      if (c.fd != p.fd) continue;
      if (p.revents & POLLOUT) flush(c);
      if (p.revents & (POLLIN | POLLHUP | POLLERR)) read_client(id, c, handler);
      break;
    }
  }
  std::vector<ClientId> closing;
  closing.swap(closing_);
  for (ClientId id : closing) drop(id, handler);
}

}  // namespace joule::daemon
