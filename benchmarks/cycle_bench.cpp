// SPDX-License-Identifier: Apache-2.0
// The per-SYNC work on the master side and in the virtual drive: ns per call.
// Run: build/benchmarks/cycle_bench
#include <benchmark/benchmark.h>

#include "joule/canopen/candump_log.hpp"
#include "joule/canopen/loopback_bus.hpp"
#include "joule/canopen/sdo_client.hpp"
#include "joule/drives/cyclic_drive.hpp"
#include "joule/vdrive/servo_loop.hpp"

namespace {

using namespace joule;

void BM_CyclicDriveCycle(benchmark::State& state) {
  drives::DriveUnits units;
  drives::CyclicDrive drive(2, drives::StreamMode::kCsp, units, drives::CurrentFeedback::kCurrent);
  const auto t = std::chrono::steady_clock::time_point{};
  const canopen::Frame tpdo1 = canopen::parse_frame("182#3706E8030000FA00");
  const canopen::Frame tpdo2 = canopen::parse_frame("282#00100000");
  drive.enable(t);
  canopen::Frame out;
  double setpoint = 0.0;
  for (auto _ : state) {
    drive.on_frame(tpdo1, t);
    drive.on_frame(tpdo2, t);
    benchmark::DoNotOptimize(drive.make_rpdo(setpoint += 1e-6, t, out));
    benchmark::DoNotOptimize(out);
  }
  state.SetLabel("two TPDOs decoded, one RPDO built");
}
BENCHMARK(BM_CyclicDriveCycle);

void BM_MotorStep(benchmark::State& state) {
  vdrive::MotorParameters p;
  p.viscous_nm_s_rad = 1e-4;
  p.coulomb_nm = 0.005;
  vdrive::MotorModel m(p);
  double i = 1.0;
  for (auto _ : state) {
    m.step(i, 1.25e-4);
    i = -i;
    benchmark::DoNotOptimize(m.velocity_rad_s());
  }
}
BENCHMARK(BM_MotorStep);

void BM_ServoLoopSync(benchmark::State& state) {
  vdrive::ServoLoop loop(vdrive::MotorParameters{});
  loop.hold();
  double target = 0.0;
  for (auto _ : state) {
    loop.set_position_target(target += 1e-3, 1e-3);
    for (int s = 0; s < 8; ++s) loop.step(1.25e-4);
    benchmark::DoNotOptimize(loop.following_error_rad());
  }
  state.SetLabel("one SYNC period: 8 substeps");
}
BENCHMARK(BM_ServoLoopSync);

void BM_SdoExpeditedOnLoopback(benchmark::State& state) {
  canopen::LoopbackNetwork net;
  auto master = net.connect();
  auto wire = net.connect();
  canopen::SdoClient client(*master, 2);
  const canopen::Frame answer = canopen::parse_frame("582#4300100092010200");
  canopen::ReceivedFrame r;
  std::error_code ec;
  const auto t = std::chrono::steady_clock::time_point{};
  for (auto _ : state) {
    client.start_upload(0x1000, 0, t);
    wire->receive(r, ec);
    client.on_frame(answer, t);
  }
  state.SetLabel("request on the loopback bus, answer decoded");
}
BENCHMARK(BM_SdoExpeditedOnLoopback);

}  // namespace

BENCHMARK_MAIN();
