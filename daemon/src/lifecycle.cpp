// SPDX-License-Identifier: Apache-2.0
#include "joule/daemon/lifecycle.hpp"

#include <signal.h>
#include <sys/signalfd.h>
#include <unistd.h>

namespace joule::daemon {

Lifecycle::~Lifecycle() {
  if (fd_ >= 0) ::close(fd_);
}

void Lifecycle::take_signals() {
  sigset_t mask;
  sigemptyset(&mask);
  sigaddset(&mask, SIGTERM);
  sigaddset(&mask, SIGINT);
  sigaddset(&mask, SIGHUP);
  pthread_sigmask(SIG_BLOCK, &mask, nullptr);
  if (fd_ < 0) fd_ = ::signalfd(-1, &mask, SFD_NONBLOCK | SFD_CLOEXEC);
  ::signal(SIGPIPE, SIG_IGN);
}

Lifecycle::Received Lifecycle::read_signals() noexcept {
  Received r;
  signalfd_siginfo si{};
  for (int i = 0; i < 64 && ::read(fd_, &si, sizeof si) == static_cast<ssize_t>(sizeof si); ++i) {
    if (si.ssi_signo == SIGHUP) {
      r.hang_up = true;
    } else if (!stopping_) {
      stopping_ = true;
      r.stop = true;
    }
  }
  return r;
}

}  // namespace joule::daemon
