// joulectl: commands jouled (coming with the daemon) and, with --iface, talks to the bus
// directly for commissioning and debugging: nmt, sdo read/write, scan, watch.

#include <CLI/CLI.hpp>

#include <cstdio>
#include <memory>

#include "direct.hpp"
#include "joule/canopen/socketcan_bus.hpp"

namespace {

std::uint16_t parse_u16(const std::string& s, const char* what) {
  std::size_t end = 0;
  unsigned long v = 0;
  try {
    v = std::stoul(s, &end, 0);
  } catch (const std::logic_error&) {
    end = 0;
  }
  if (end != s.size() || v > 0xFFFF) throw std::invalid_argument(std::string(what) + " '" + s + "' is not 0..0xFFFF");
  return static_cast<std::uint16_t>(v);
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"joulectl: command joule drives. Direct mode (--iface) talks CANopen on the bus itself."};
  app.require_subcommand(1);
  joule::joulectl::DirectOptions o;
  unsigned timeout_ms = 1000;
  bool block = false, no_block = false;
  app.add_option("--iface,-i", o.iface, "CAN interface for direct mode (can0, vcan0)")->required();
  app.add_option("--timeout", timeout_ms, "SDO timeout in ms");
  app.add_option("--retries", o.sdo.retries, "re-sends of an unanswered SDO request");
  app.add_flag("--block", block, "force SDO block transfer");
  app.add_flag("--no-block", no_block, "never use SDO block transfer");

  auto* nmt = app.add_subcommand("nmt", "NMT command: start|stop|preop|reset|reset-comm NODE|all");
  std::string nmt_cmd, nmt_node;
  nmt->add_option("command", nmt_cmd)->required();
  nmt->add_option("node", nmt_node)->required();

  auto* sdo = app.add_subcommand("sdo", "SDO read/write");
  sdo->require_subcommand(1);
  unsigned node = 0;
  std::string index_s, sub_s, type, value;
  auto* read = sdo->add_subcommand("read", "sdo read NODE INDEX SUB [TYPE] [FILE]");
  read->add_option("node", node)->required();
  read->add_option("index", index_s)->required();
  read->add_option("sub", sub_s)->required();
  read->add_option("type", type, "u8 u16 u32 u64 i8 i16 i32 i64 f32 f64 string domain");
  read->add_option("file", value, "for domain: where to write the bytes (default stdout)");
  auto* write = sdo->add_subcommand("write", "sdo write NODE INDEX SUB TYPE VALUE (domain: VALUE is a file)");
  write->add_option("node", node)->required();
  write->add_option("index", index_s)->required();
  write->add_option("sub", sub_s)->required();
  write->add_option("type", type)->required();
  write->add_option("value", value)->required();

  auto* scan = app.add_subcommand("scan", "nodes present, with 0x1000 and 0x1018");
  unsigned scan_ms = 200;
  scan->add_option("--wait", scan_ms, "how long each node may take to answer, ms");

  auto* watch = app.add_subcommand("watch", "a decoded live trace in CANopen terms");
  std::optional<std::uint64_t> count;
  std::optional<double> seconds;
  watch->add_option("--count,-n", count, "stop after this many frames");
  watch->add_option("--seconds", seconds, "stop after this long");

  CLI11_PARSE(app, argc, argv);
  o.sdo.timeout = std::chrono::milliseconds{timeout_ms};
  if (block && no_block) {
    std::fprintf(stderr, "joulectl: --block and --no-block exclude each other\n");
    return 2;
  }
  o.mode = block ? joule::canopen::SdoMode::kBlock : no_block ? joule::canopen::SdoMode::kSegmented : joule::canopen::SdoMode::kAuto;

  try {
    joule::canopen::SocketCanBus bus(o.iface);
    if (nmt->parsed()) return joule::joulectl::nmt(bus, nmt_cmd, nmt_node);
    if (read->parsed() || write->parsed()) {
      const std::uint16_t index = parse_u16(index_s, "index");
      const std::uint16_t sub = parse_u16(sub_s, "sub-index");
      if (sub > 0xFF) throw std::invalid_argument("sub-index '" + sub_s + "' is not 0..0xFF");
      if (read->parsed()) return joule::joulectl::sdo_read(bus, o, node, index, static_cast<std::uint8_t>(sub), type, value);
      return joule::joulectl::sdo_write(bus, o, node, index, static_cast<std::uint8_t>(sub), type, value);
    }
    if (scan->parsed()) return joule::joulectl::scan(bus, o, std::chrono::milliseconds{scan_ms});
    if (watch->parsed()) return joule::joulectl::watch(bus, count, seconds);
  } catch (const std::invalid_argument& e) {
    std::fprintf(stderr, "joulectl: %s\n", e.what());
    return 2;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "joulectl: %s\n", e.what());
    return 1;
  }
  return 2;
}
