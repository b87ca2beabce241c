// SPDX-License-Identifier: Apache-2.0
#include "direct.hpp"

#include <chrono>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <memory>
#include <stdexcept>
#include <thread>
#include <vector>

#include "joule/canopen/candump_log.hpp"
#include "joule/canopen/data_type.hpp"
#include "joule/canopen/little_endian.hpp"
#include "joule/canopen/nmt.hpp"
#include "joule/canopen/trace.hpp"

namespace joule::joulectl {

using namespace joule::canopen;

namespace {

int report(const std::error_code& ec, unsigned node, std::uint16_t index, std::uint8_t sub) {
  if (!ec) return 0;
  std::fprintf(stderr, "joulectl: node %u 0x%04X:%02X: %s\n", node, index, sub, ec.message().c_str());
  return 1;
}

NodeId node_id(unsigned node) {
  if (!valid_node_id(node)) throw std::invalid_argument("node " + std::to_string(node) + " is outside 1..127");
  return static_cast<NodeId>(node);
}

}  // namespace

int nmt(Bus& bus, const std::string& command, const std::string& node) {
  NmtCommand c;
  if (command == "start")
    c = NmtCommand::kStart;
  else if (command == "stop")
    c = NmtCommand::kStop;
  else if (command == "preop")
    c = NmtCommand::kEnterPreOperational;
  else if (command == "reset")
    c = NmtCommand::kResetNode;
  else if (command == "reset-comm")
    c = NmtCommand::kResetCommunication;
  else
    throw std::invalid_argument("unknown NMT command '" + command +
                                "': expected start, stop, preop, reset, reset-comm");
  unsigned n = 0;
  if (node != "all") {
    try {
      n = node_id(static_cast<unsigned>(std::stoul(node, nullptr, 0)));
    } catch (const std::logic_error&) {
      throw std::invalid_argument("node '" + node + "' is not 1..127 or all");
    }
  }
  NmtMaster master(bus);
  if (std::error_code ec = master.command(c, static_cast<NodeId>(n))) {
    std::fprintf(stderr, "joulectl: cannot send NMT %s: %s\n", command.c_str(), ec.message().c_str());
    return 1;
  }
  return 0;
}

int sdo_read(Bus& bus, const DirectOptions& o, unsigned node, std::uint16_t index, std::uint8_t sub,
             const std::string& type, const std::string& file) {
  std::optional<DataType> t;
  if (!type.empty()) {
    t = parse_type_name(type);
    if (!t)
      throw std::invalid_argument("unknown type '" + type +
                                  "': expected u8 u16 u32 u64 i8 i16 i32 i64 f32 f64 string domain");
  }
  std::vector<std::uint8_t> data;
  // A domain is large data: block transfer unless told otherwise (the size is unknown before).
  const SdoMode mode = o.mode == SdoMode::kAuto && t == DataType::kDomain ? SdoMode::kBlock : o.mode;
  if (int rc = report(sdo_upload(bus, node_id(node), index, sub, data, o.sdo, mode), node, index, sub)) return rc;
  if (t == DataType::kDomain) {
    if (file.empty() || file == "-") {
      std::cout.write(reinterpret_cast<const char*>(data.data()), static_cast<std::streamsize>(data.size()));
    } else {
      std::ofstream out(file, std::ios::binary);
      out.write(reinterpret_cast<const char*>(data.data()), static_cast<std::streamsize>(data.size()));
      if (!out.flush()) throw std::runtime_error("cannot write " + file);
      std::fprintf(stderr, "wrote %zu bytes to %s\n", data.size(), file.c_str());
    }
    return 0;
  }
  if (!t) {
    // Without a type: the bytes, and the unsigned value where the length is that of one.
    const std::size_t n = data.size();
    const std::string hex = format_value(DataType::kDomain, data);
    if (n == 1 || n == 2 || n == 4 || n == 8) {
      const DataType u = n == 1   ? DataType::kUnsigned8
                         : n == 2 ? DataType::kUnsigned16
                         : n == 4 ? DataType::kUnsigned32
                                  : DataType::kUnsigned64;
      std::printf("%s\n", format_value(u, data).c_str());
    } else {
      std::printf("%s\n", hex.c_str());
    }
    return 0;
  }
  try {
    std::printf("%s\n", format_value(*t, data).c_str());
  } catch (const std::invalid_argument& e) {
    std::fprintf(stderr, "joulectl: node %u 0x%04X:%02X: %s (bytes: %s)\n", node, index, sub, e.what(),
                 format_value(DataType::kDomain, data).c_str());
    return 1;
  }
  return 0;
}

int sdo_write(Bus& bus, const DirectOptions& o, unsigned node, std::uint16_t index, std::uint8_t sub,
              const std::string& type, const std::string& value) {
  const auto t = parse_type_name(type);
  if (!t)
    throw std::invalid_argument("unknown type '" + type +
                                "': expected u8 u16 u32 u64 i8 i16 i32 i64 f32 f64 string domain");
  std::vector<std::uint8_t> data;
  if (*t == DataType::kDomain) {
    std::ifstream in(value, std::ios::binary);
    if (!in) throw std::invalid_argument("cannot read the domain file '" + value + "'");
    char chunk[4096];
    while (in.read(chunk, sizeof chunk) || in.gcount() > 0) {
      data.insert(data.end(), chunk, chunk + in.gcount());
    }
  } else {
    data = encode_value(*t, value);
  }
  return report(sdo_download(bus, node_id(node), index, sub, data, o.sdo, o.mode), node, index, sub);
}

int scan(Bus& bus, const DirectOptions& o, std::chrono::milliseconds timeout) {
  // Every node is asked for 0x1000 at once: one SDO client per node, all on the one bus.
  SdoConfig quick = o.sdo;
  quick.timeout = timeout;
  quick.retries = 0;
  std::vector<std::unique_ptr<SdoClient>> clients;
  for (unsigned n = 1; n <= kMaxNodeId; ++n)
    clients.push_back(std::make_unique<SdoClient>(bus, static_cast<NodeId>(n), quick));
  auto pump = [&] {
    ReceivedFrame r;
    std::error_code ec;
    for (;;) {
      bool busy = false;
      auto deadline = std::chrono::steady_clock::now() + timeout;
      for (auto& c : clients) {
        if (c->busy()) busy = true, deadline = std::min(deadline, c->deadline());
      }
      if (!busy) return;
      bus.wait(std::max(deadline - std::chrono::steady_clock::now(), std::chrono::steady_clock::duration::zero()), ec);
      while (bus.receive(r, ec)) {
        const auto now = std::chrono::steady_clock::now();
        for (auto& c : clients) {
          if (c->on_frame(r.frame, now)) break;
        }
      }
      for (auto& c : clients) c->poll(std::chrono::steady_clock::now());
    }
  };
  for (auto& c : clients) {
    // A real controller's TX queue is short (txqueuelen 10): wait for room rather than give up.
    std::error_code ec;
    for (int attempt = 0; attempt < 200; ++attempt) {
      ec = c->start_upload(0x1000, 0, std::chrono::steady_clock::now(), SdoMode::kSegmented);
      if (ec != std::errc::no_buffer_space) break;
      std::this_thread::sleep_for(std::chrono::milliseconds{1});
    }
    if (ec) {
      std::fprintf(stderr, "joulectl: cannot send on %s: %s\n", std::string(bus.name()).c_str(), ec.message().c_str());
      return 1;
    }
  }
  pump();
  std::vector<std::pair<NodeId, std::uint32_t>> found;
  for (auto& c : clients) {
    if (!c->result() && c->data().size() == 4) {
      const auto& d = c->data();
      found.emplace_back(c->server(), load_le32(d));
    }
  }
  if (found.empty()) {
    std::printf("no node answered on %s\n", std::string(bus.name()).c_str());
    return 1;
  }
  std::printf("%-5s %-12s %-8s %-11s %-11s %-11s %-11s\n", "node", "0x1000", "profile", "vendor", "product", "revision",
              "serial");
  for (const auto& [node, type] : found) {
    std::printf("%-5u 0x%08X   %-8u", node, type, type & 0xFFFF);
    for (std::uint8_t sub = 1; sub <= 4; ++sub) {
      std::vector<std::uint8_t> v;
      SdoConfig c = o.sdo;
      if (!sdo_upload(bus, node, 0x1018, sub, v, c, SdoMode::kSegmented) && v.size() == 4) {
        std::printf(" 0x%08X ", load_le32(v));
      } else {
        std::printf(" %-11s", "-");
      }
    }
    std::printf("\n");
  }
  return 0;
}

int watch(Bus& bus, std::optional<std::uint64_t> count, std::optional<double> seconds) {
  const auto start = std::chrono::steady_clock::now();
  const auto end = seconds ? start + std::chrono::duration_cast<std::chrono::steady_clock::duration>(
                                         std::chrono::duration<double>(*seconds))
                           : std::chrono::steady_clock::time_point::max();
  std::uint64_t seen = 0;
  ReceivedFrame r;
  std::error_code ec;
  while ((!count || seen < *count) && std::chrono::steady_clock::now() < end) {
    const auto left = std::min<std::chrono::steady_clock::duration>(end - std::chrono::steady_clock::now(),
                                                                    std::chrono::milliseconds{200});
    bus.wait(left, ec);
    if (ec) {
      std::fprintf(stderr, "joulectl: %s: %s\n", std::string(bus.name()).c_str(), ec.message().c_str());
      return 1;
    }
    while ((!count || seen < *count) && bus.receive(r, ec)) {
      ++seen;
      const LogEntry e{r.timestamp, std::string(bus.name()), r.frame};
      std::printf("%-44s %s\n", format_log_line(e).c_str(), describe_frame(r.frame).c_str());
      std::fflush(stdout);
    }
  }
  return 0;
}

}  // namespace joule::joulectl
