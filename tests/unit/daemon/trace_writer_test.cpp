// SPDX-License-Identifier: Apache-2.0
// The traces: the cycle's samples as CSV rows (each also handed on, traced or not) and a bus's
// frames as candump -L lines with the bus's interface, in passes bounded however much is waiting.
#include "joule/daemon/trace_writer.hpp"

#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "joule/canopen/loopback_bus.hpp"

namespace joule::daemon {
namespace {

std::vector<std::string> lines_of(const std::string& path) {
  std::ifstream in(path);
  std::vector<std::string> out;
  for (std::string l; std::getline(in, l);) out.push_back(l);
  return out;
}

TEST(TraceWriter, samples_and_frames_are_written_in_bounded_passes) {
  config::Config c;
  c.log.directory = ::testing::TempDir() + "trace_writer_" + std::to_string(::getpid());
  std::filesystem::create_directories(c.log.directory);
  c.log.trace_csv = true;
  c.log.trace_candump = true;
  c.buses.resize(1);
  c.buses[0].interface = "can7";
  c.axes.resize(1);
  c.axes[0].name = "lift";
  TraceWriter w(c);
  w.open();
  canopen::LoopbackNetwork net;
  auto sender = net.connect("drive");
  auto trace = net.connect("trace");
  const std::size_t frames = TraceWriter::kFramesPerPass + 10;
  for (std::size_t k = 0; k < frames; ++k)
    (void)sender->send(canopen::Frame::data(0x182, std::array<std::uint8_t, 1>{7}));
  std::uint64_t left = TraceWriter::kSamplesPerPass + 5;
  std::size_t handed = 0;
  auto next = [&](TraceSample& t) {
    if (left == 0) return false;
    t = TraceSample{};
    t.cycle = left--;
    return true;
  };
  std::array<canopen::Bus*, 1> sockets{trace.get()};
  w.drain(
      next, [&](const TraceSample&) { ++handed; }, sockets);
  EXPECT_EQ(handed, TraceWriter::kSamplesPerPass) << "one pass is bounded";
  EXPECT_EQ(left, 5U);
  w.drain(
      next, [&](const TraceSample&) { ++handed; }, sockets);
  EXPECT_EQ(handed, TraceWriter::kSamplesPerPass + 5);
  w.close();
  const auto csv = lines_of(c.log.directory + "/trace.csv");
  ASSERT_EQ(csv.size(), 1 + TraceWriter::kSamplesPerPass + 5) << "the header and every sample";
  EXPECT_NE(csv[1].find("lift"), std::string::npos) << csv[1];
  const auto bus = lines_of(c.log.directory + "/bus.log");
  ASSERT_EQ(bus.size(), frames);
  EXPECT_NE(bus[0].find(" can7 182#07"), std::string::npos) << bus[0];
  std::filesystem::remove_all(c.log.directory);
}

}  // namespace
}  // namespace joule::daemon
