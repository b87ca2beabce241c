// SPDX-License-Identifier: Apache-2.0
#include "joule/canopen/socketcan_bus.hpp"

#include <linux/can.h>
#include <linux/can/error.h>
#include <linux/can/raw.h>
#include <net/if.h>
#include <net/if_arp.h>
#include <poll.h>
#include <sys/ioctl.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <cerrno>
#include <cstring>

#include "poll_wait.hpp"

namespace joule::canopen {
namespace {

[[noreturn]] void fail(int err, const std::string& message) {
  throw std::system_error(err, std::system_category(), message);
}

can_frame to_kernel(const Frame& frame) noexcept {
  can_frame out{};
  out.can_id = frame.id();
  switch (frame.kind()) {
    case FrameKind::kError: out.can_id |= CAN_ERR_FLAG; break;
    case FrameKind::kRemote: out.can_id |= CAN_RTR_FLAG; break;
    case FrameKind::kData: break;
  }
  if (frame.extended() && !frame.is_error()) out.can_id |= CAN_EFF_FLAG;
  out.len = frame.dlc();
  for (std::size_t i = 0; i < frame.payload().size(); ++i) out.data[i] = frame.payload()[i];
  return out;
}

Frame from_kernel(const can_frame& in) noexcept {
  std::error_code ec;
  const std::uint8_t dlc = in.len > kMaxDlc ? kMaxDlc : in.len;
  if ((in.can_id & CAN_ERR_FLAG) != 0) {
    return Frame::error(in.can_id & CAN_ERR_MASK, std::span<const std::uint8_t, 8>(in.data, 8), ec);
  }
  const IdFormat format = (in.can_id & CAN_EFF_FLAG) != 0 ? IdFormat::kExtended : IdFormat::kStandard;
  const std::uint32_t id = in.can_id & ((in.can_id & CAN_EFF_FLAG) != 0 ? CAN_EFF_MASK : CAN_SFF_MASK);
  if ((in.can_id & CAN_RTR_FLAG) != 0) return Frame::remote(id, dlc, format, ec);
  return Frame::data(id, std::span<const std::uint8_t>(in.data, dlc), format, ec);
}

int set_option(int fd, int level, int name, const void* value, socklen_t size) noexcept {
  return setsockopt(fd, level, name, value, size) == 0 ? 0 : errno;
}

}  // namespace

SocketCanBus::SocketCanBus(const std::string& interface, const SocketCanOptions& options)
    : interface_(interface), options_(options) {
  if (interface.empty() || interface.size() >= IFNAMSIZ) {
    fail(EINVAL, "CAN interface name '" + interface + "' is invalid: it must have 1 to " +
                     std::to_string(IFNAMSIZ - 1) + " characters");
  }
  fd_ = ::socket(PF_CAN, SOCK_RAW | SOCK_NONBLOCK | SOCK_CLOEXEC, CAN_RAW);
  if (fd_ < 0) {
    const int err = errno;
    if (err == EAFNOSUPPORT) {
      fail(err, "cannot open CAN interface '" + interface +
                    "': this kernel has no SocketCAN support (try: modprobe can-raw)");
    }
    fail(err, "cannot open a CAN socket for '" + interface + "'");
  }
  try {
    ifreq ifr{};
    std::memcpy(ifr.ifr_name, interface.c_str(), interface.size() + 1);
    if (::ioctl(fd_, SIOCGIFINDEX, &ifr) < 0) {
      fail(errno, "CAN interface '" + interface +
                      "' does not exist (list them with 'ip link show type can' or 'type vcan'; "
                      "a virtual one: ip link add dev " +
                      interface + " type vcan && ip link set up " + interface + ")");
    }
    const int index = ifr.ifr_ifindex;
    if (::ioctl(fd_, SIOCGIFHWADDR, &ifr) == 0 && ifr.ifr_hwaddr.sa_family != ARPHRD_CAN) {
      fail(ENODEV, "interface '" + interface + "' is not a CAN interface");
    }
    if (::ioctl(fd_, SIOCGIFFLAGS, &ifr) == 0 && (ifr.ifr_flags & IFF_UP) == 0) {
      fail(ENETDOWN, "CAN interface '" + interface + "' is down (bring it up: ip link set " + interface +
                         " up type can bitrate 500000, or for vcan: ip link set up " + interface + ")");
    }

    const int on = 1;
    if (int err = set_option(fd_, SOL_SOCKET, SO_TIMESTAMPNS, &on, sizeof on); err != 0) {
      fail(err, "cannot enable receive timestamps on '" + interface + "'");
    }
    if (int err = set_option(fd_, SOL_SOCKET, SO_RXQ_OVFL, &on, sizeof on); err != 0) {
      fail(err, "cannot enable drop counting on '" + interface + "'");
    }
    const int own = options.receive_own ? 1 : 0;
    if (int err = set_option(fd_, SOL_CAN_RAW, CAN_RAW_RECV_OWN_MSGS, &own, sizeof own); err != 0) {
      fail(err, "cannot set CAN_RAW_RECV_OWN_MSGS on '" + interface + "'");
    }
    if (std::error_code ec = set_error_frames(options.error_frames)) {
      fail(ec.value(), "cannot enable error frames on '" + interface + "'");
    }
    if (options.receive_buffer_bytes > 0) {
      const int size = options.receive_buffer_bytes;
      // SO_RCVBUFFORCE passes rmem_max but needs CAP_NET_ADMIN; fall back to the capped one.
      if (set_option(fd_, SOL_SOCKET, SO_RCVBUFFORCE, &size, sizeof size) != 0) {
        if (int err = set_option(fd_, SOL_SOCKET, SO_RCVBUF, &size, sizeof size); err != 0) {
          fail(err, "cannot set the receive buffer of '" + interface + "'");
        }
      }
    }

    sockaddr_can addr{};
    addr.can_family = AF_CAN;
    addr.can_ifindex = index;
    if (::bind(fd_, reinterpret_cast<const sockaddr*>(&addr), sizeof addr) < 0) {
      fail(errno, "cannot bind to CAN interface '" + interface + "'");
    }
  } catch (...) {
    ::close(fd_);
    throw;
  }
}

SocketCanBus::~SocketCanBus() {
  if (fd_ >= 0) ::close(fd_);
}

std::error_code SocketCanBus::send(const Frame& frame) noexcept {
  const can_frame raw = to_kernel(frame);
  return send_with_retry(
      [&]() noexcept {
        const ssize_t n = ::write(fd_, &raw, sizeof raw);
        if (n == static_cast<ssize_t>(sizeof raw)) return 0;
        return n < 0 ? errno : EIO;
      },
      sleep_for_backoff, options_.tx_retry, stats_);
}

namespace {

// One message's control buffer: the receive timestamp and the drop counter.
using Control = std::array<char, CMSG_SPACE(sizeof(timespec)) + CMSG_SPACE(sizeof(std::uint32_t))>;
constexpr std::size_t kBatch = 64;  // frames per sendmmsg / recvmmsg

bool read_error(std::error_code& ec) noexcept {
  const int err = errno;
  if (err == EAGAIN || err == EWOULDBLOCK || err == EINTR) {
    ec.clear();
  } else {
    ec.assign(err, std::system_category());
  }
  return false;
}

}  // namespace

void SocketCanBus::decode(const void* raw_frame, const void* message, ReceivedFrame& out) noexcept {
  const auto& raw = *static_cast<const can_frame*>(raw_frame);
  const auto& msg = *static_cast<const msghdr*>(message);
  out.timestamp = Timestamp{};
  out.local = (msg.msg_flags & MSG_DONTROUTE) != 0;
  for (cmsghdr* c = CMSG_FIRSTHDR(&msg); c != nullptr; c = CMSG_NXTHDR(const_cast<msghdr*>(&msg), c)) {
    if (c->cmsg_level != SOL_SOCKET) continue;
    if (c->cmsg_type == SO_TIMESTAMPNS) {
      timespec ts{};
      std::memcpy(&ts, CMSG_DATA(c), sizeof ts);
      out.timestamp = Timestamp{std::chrono::seconds{ts.tv_sec} + std::chrono::nanoseconds{ts.tv_nsec}};
    } else if (c->cmsg_type == SO_RXQ_OVFL) {
      std::uint32_t dropped = 0;
      std::memcpy(&dropped, CMSG_DATA(c), sizeof dropped);
      // The kernel's counter is cumulative per socket and wraps at 2^32.
      stats_.rx_dropped += static_cast<std::uint32_t>(dropped - last_drop_count_);
      last_drop_count_ = dropped;
    }
  }
  out.frame = from_kernel(raw);
  ++stats_.rx_frames;
  if (out.frame.is_error()) count_error_frame(stats_, out.frame);
}

bool SocketCanBus::receive(ReceivedFrame& out, std::error_code& ec) noexcept {
  can_frame raw{};
  iovec iov{&raw, sizeof raw};
  alignas(cmsghdr) Control control{};
  msghdr msg{};
  msg.msg_iov = &iov;
  msg.msg_iovlen = 1;
  msg.msg_control = control.data();
  msg.msg_controllen = control.size();

  const ssize_t n = ::recvmsg(fd_, &msg, MSG_DONTWAIT);
  if (n < 0) return read_error(ec);
  if (n != static_cast<ssize_t>(sizeof raw)) {
    ec = std::make_error_code(std::errc::message_size);
    return false;
  }
  ec.clear();
  decode(&raw, &msg, out);
  return true;
}

std::size_t SocketCanBus::receive_batch(std::span<ReceivedFrame> out, std::error_code& ec) noexcept {
  std::array<can_frame, kBatch> raw{};
  std::array<iovec, kBatch> iov{};
  alignas(cmsghdr) std::array<Control, kBatch> control{};
  std::array<mmsghdr, kBatch> msgs{};
  const std::size_t want = std::min(out.size(), kBatch);
  for (std::size_t i = 0; i < want; ++i) {
    iov[i] = {&raw[i], sizeof raw[i]};
    msgs[i].msg_hdr.msg_iov = &iov[i];
    msgs[i].msg_hdr.msg_iovlen = 1;
    msgs[i].msg_hdr.msg_control = control[i].data();
    msgs[i].msg_hdr.msg_controllen = control[i].size();
  }
  const int n = ::recvmmsg(fd_, msgs.data(), static_cast<unsigned>(want), MSG_DONTWAIT, nullptr);
  if (n < 0) return read_error(ec);
  ec.clear();
  std::size_t taken = 0;
  for (int i = 0; i < n; ++i) {
    if (msgs[static_cast<std::size_t>(i)].msg_len != sizeof(can_frame)) {
      ec = std::make_error_code(std::errc::message_size);
      continue;
    }
    decode(&raw[static_cast<std::size_t>(i)], &msgs[static_cast<std::size_t>(i)].msg_hdr, out[taken++]);
  }
  return taken;
}

std::size_t SocketCanBus::send_batch(std::span<const Frame> frames, std::error_code& ec) noexcept {
  ec.clear();
  std::size_t sent = 0;
  while (sent < frames.size()) {
    std::array<can_frame, kBatch> raw{};
    std::array<iovec, kBatch> iov{};
    std::array<mmsghdr, kBatch> msgs{};
    const std::size_t n = std::min(frames.size() - sent, kBatch);
    for (std::size_t i = 0; i < n; ++i) {
      raw[i] = to_kernel(frames[sent + i]);
      iov[i] = {&raw[i], sizeof raw[i]};
      msgs[i].msg_hdr.msg_iov = &iov[i];
      msgs[i].msg_hdr.msg_iovlen = 1;
    }
    const int k = ::sendmmsg(fd_, msgs.data(), static_cast<unsigned>(n), MSG_DONTWAIT);
    const std::size_t went = k > 0 ? static_cast<std::size_t>(k) : 0;
    stats_.tx_frames += went;
    sent += went;
    if (went == n) continue;
    // The queue filled or the interface failed at frame `sent`: that one through the retry
    // policy (none on the cycle's socket), then on with the batch.
    if (const std::error_code e = send(frames[sent])) {
      ec = e;
      stats_.tx_failed += frames.size() - sent - 1;  // send() counted its own
      return sent;
    }
    ++sent;
  }
  return sent;
}

bool SocketCanBus::wait(std::chrono::nanoseconds timeout, std::error_code& ec) noexcept {
  const short revents = detail::poll_readable(fd_, timeout, ec);
  if ((revents & (POLLERR | POLLNVAL)) != 0 && (revents & POLLIN) == 0) {
    ec = std::make_error_code(std::errc::network_down);
    return false;
  }
  return (revents & POLLIN) != 0;
}

std::error_code SocketCanBus::set_filters(std::span<const Filter> filters) noexcept {
  std::array<can_filter, CAN_RAW_FILTER_MAX> raw{};
  if (filters.size() > raw.size()) return std::make_error_code(std::errc::invalid_argument);
  for (std::size_t i = 0; i < filters.size(); ++i) {
    raw[i].can_id = filters[i].id | (filters[i].invert ? CAN_INV_FILTER : 0U);
    raw[i].can_mask = filters[i].mask;
  }
  const auto size = static_cast<socklen_t>(filters.size() * sizeof(can_filter));
  if (int err = set_option(fd_, SOL_CAN_RAW, CAN_RAW_FILTER, filters.empty() ? nullptr : raw.data(), size); err != 0) {
    return {err, std::system_category()};
  }
  return {};
}

std::error_code SocketCanBus::set_error_frames(bool enabled) noexcept {
  const can_err_mask_t mask = enabled ? CAN_ERR_MASK : 0U;
  if (int err = set_option(fd_, SOL_CAN_RAW, CAN_RAW_ERR_FILTER, &mask, sizeof mask); err != 0) {
    return {err, std::system_category()};
  }
  options_.error_frames = enabled;
  return {};
}

}  // namespace joule::canopen
