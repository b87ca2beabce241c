// SPDX-License-Identifier: Apache-2.0
#include "joule/canopen/kernel_sync.hpp"

#include <linux/can.h>
#include <linux/can/bcm.h>
#include <net/if.h>
#include <sys/ioctl.h>
#include <sys/socket.h>
#include <unistd.h>

#include <array>
#include <cerrno>
#include <cstring>

#include "joule/canopen/cia301.hpp"

namespace joule::canopen {
namespace {

constexpr std::size_t kMaxFrames = 240;  // the largest SYNC counter overflow (CiA 301)

// The message: a bcm_msg_head followed by its frames (the head ends in a flexible array member).
struct TxSetup {
  alignas(bcm_msg_head) std::array<unsigned char, sizeof(bcm_msg_head) + kMaxFrames * sizeof(can_frame)> bytes{};
  bcm_msg_head& head() noexcept { return *reinterpret_cast<bcm_msg_head*>(bytes.data()); }
  can_frame& frame(std::size_t i) noexcept {
    return *reinterpret_cast<can_frame*>(bytes.data() + sizeof(bcm_msg_head) + i * sizeof(can_frame));
  }
};

}  // namespace

KernelSync::KernelSync(const std::string& interface) {
  if (interface.empty() || interface.size() >= IFNAMSIZ) {
    throw std::system_error(EINVAL, std::system_category(), "CAN interface name '" + interface + "' is invalid");
  }
  fd_ = ::socket(PF_CAN, SOCK_DGRAM | SOCK_CLOEXEC, CAN_BCM);
  if (fd_ < 0) {
    const int err = errno;
    throw std::system_error(err, std::system_category(),
                            err == EPROTONOSUPPORT || err == EAFNOSUPPORT
                                ? "this kernel has no CAN_BCM for a kernel-timed SYNC (modprobe can-bcm)"
                                : "cannot open a CAN_BCM socket");
  }
  ifreq ifr{};
  std::memcpy(ifr.ifr_name, interface.c_str(), interface.size() + 1);
  if (::ioctl(fd_, SIOCGIFINDEX, &ifr) < 0) {
    const int err = errno;
    ::close(fd_);
    throw std::system_error(err, std::system_category(), "CAN interface '" + interface + "' does not exist");
  }
  sockaddr_can addr{};
  addr.can_family = AF_CAN;
  addr.can_ifindex = ifr.ifr_ifindex;
  if (::connect(fd_, reinterpret_cast<const sockaddr*>(&addr), sizeof addr) < 0) {
    const int err = errno;
    ::close(fd_);
    throw std::system_error(err, std::system_category(), "cannot connect a CAN_BCM socket to '" + interface + "'");
  }
}

KernelSync::~KernelSync() {
  // Closing the socket deletes its jobs: the SYNC stops with jouled.
  if (fd_ >= 0) ::close(fd_);
}

std::error_code KernelSync::setup(std::uint32_t flags) noexcept {
  TxSetup m;
  bcm_msg_head& head = m.head();
  head.opcode = TX_SETUP;
  head.flags = flags;
  head.can_id = cob::kSync;
  head.count = 0;
  head.ival2.tv_sec = static_cast<long>(interval_.count() / 1'000'000);
  head.ival2.tv_usec = static_cast<long>(interval_.count() % 1'000'000);
  const bool counter = overflow_ >= 2 && overflow_ <= kMaxFrames;
  head.nframes = counter ? overflow_ : 1;
  for (std::uint32_t i = 0; i < head.nframes; ++i) {
    can_frame& f = m.frame(i);
    f.can_id = cob::kSync;
    f.len = counter ? 1 : 0;
    f.data[0] = counter ? static_cast<std::uint8_t>(i + 1) : 0;
  }
  const std::size_t size = sizeof(bcm_msg_head) + head.nframes * sizeof(can_frame);
  const ssize_t n = ::write(fd_, m.bytes.data(), size);
  if (n < 0) return {errno, std::system_category()};
  if (static_cast<std::size_t>(n) != size) return std::make_error_code(std::errc::io_error);
  return {};
}

std::error_code KernelSync::start(std::chrono::microseconds interval, std::uint8_t counter_overflow) noexcept {
  if (interval <= std::chrono::microseconds::zero()) return std::make_error_code(std::errc::invalid_argument);
  interval_ = interval;
  overflow_ = counter_overflow;
  const std::error_code ec = setup(SETTIMER | STARTTIMER | TX_RESET_MULTI_IDX);
  running_ = !ec;
  return ec;
}

std::error_code KernelSync::set_interval(std::chrono::microseconds interval) noexcept {
  if (!running_) return std::make_error_code(std::errc::operation_not_permitted);
  if (interval <= std::chrono::microseconds::zero()) return std::make_error_code(std::errc::invalid_argument);
  if (interval == interval_) return {};
  const auto before = interval_;
  interval_ = interval;
  const std::error_code ec = setup(SETTIMER);
  if (ec) interval_ = before;
  return ec;
}

std::error_code KernelSync::stop() noexcept {
  if (!running_) return {};
  bcm_msg_head head{};
  head.opcode = TX_DELETE;
  head.can_id = cob::kSync;
  running_ = false;
  if (::write(fd_, &head, sizeof head) < 0) return {errno, std::system_category()};
  return {};
}

}  // namespace joule::canopen
