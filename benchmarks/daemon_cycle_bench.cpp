// SPDX-License-Identifier: Apache-2.0
// jouled's whole cycle for N axes in the middle of a move: TPDOs taken, each axis run (profile,
// state machine, energy, checks), RPDOs and SYNC sent. The bus is part of the figure: the
// in-process loopback (its locks and eventfd), or SocketCAN on vcan0 where there is one (the
// cycle's frames go out in one sendmmsg and come in by recvmmsg; the drives' side of the bus is
// another socket, fed and drained outside the timing).
//   build/benchmarks/daemon_cycle_bench
//   tests/harness/vcan-run build/benchmarks/daemon_cycle_bench --benchmark_filter=SocketCan
#include <benchmark/benchmark.h>

#include "joule/canopen/candump_log.hpp"
#include "joule/canopen/loopback_bus.hpp"
#include "joule/canopen/socketcan_bus.hpp"
#include "joule/daemon/cycle.hpp"
#include "joule/profiles/plan.hpp"

namespace {

using namespace joule;
std::error_code ec_;

void run_cycle(benchmark::State& state, canopen::Bus& bus, canopen::Bus& drive_side, const char* what) {
  const auto axes = static_cast<std::size_t>(state.range(0));
  canopen::Bus* master = &bus;
  canopen::Bus* drives = &drive_side;
  daemon::CycleSetup setup;
  setup.period = std::chrono::milliseconds{2};
  for (std::size_t i = 0; i < axes; ++i) {
    daemon::AxisSetup a;
    a.node = static_cast<canopen::NodeId>(2 + i);
    a.motor.resistance_ohm = 1.0;
    a.motor.torque_constant_nm_a = 0.1;
    a.following_error_rad = 1e9;
    setup.axes.push_back(a);
  }
  daemon::Cycle cycle(*master, setup);
  std::vector<canopen::Frame> tpdos;
  for (std::size_t i = 0; i < axes; ++i) {
    char t1[40], t2[40];
    std::snprintf(t1, sizeof t1, "%03X#3706E8030000FA00", static_cast<unsigned>(0x180 + 2 + i));  // Operation enabled
    std::snprintf(t2, sizeof t2, "%03X#00100000", static_cast<unsigned>(0x280 + 2 + i));
    tpdos.push_back(canopen::parse_frame(t1));
    tpdos.push_back(canopen::parse_frame(t2));
  }
  auto t = std::chrono::steady_clock::time_point{};
  auto feed = [&] {
    for (const auto& f : tpdos) (void)drives->send(f);
  };
  auto drain = [&] {
    canopen::ReceivedFrame r;
    std::error_code ec;
    while (drives->receive(r, ec)) {}
  };
  daemon::Command enable;
  enable.type = daemon::Command::Type::kEnable;
  enable.axes = static_cast<daemon::AxisMask>((1U << axes) - 1);
  if (!cycle.submit(enable)) state.SkipWithError("the command queue is full");
  cycle.step(t);  // the first SYNC: the drives answer from now on, one TPDO each a SYNC
  t += setup.period;
  for (int k = 0; k < 8; ++k, t += setup.period) {
    feed();
    cycle.step(t);
    drain();
  }
  daemon::Command move;
  move.type = daemon::Command::Type::kMove;
  move.move_id = 1;
  move.axes = enable.axes;
  for (std::size_t i = 0; i < axes; ++i)
    move.profiles[i] = profiles::plan_move(profiles::Kind::kOptimal, 1e6, 1e6).profile;
  if (!cycle.submit(move)) state.SkipWithError("the command queue is full");
  for (auto _ : state) {
    state.PauseTiming();
    feed();
    if (!master->wait(std::chrono::milliseconds{100}, ec_)) state.SkipWithError("no TPDO arrived");
    state.ResumeTiming();
    cycle.step(t);
    state.PauseTiming();
    drain();
    t += setup.period;
    state.ResumeTiming();
  }
  daemon::Event e;
  std::size_t finished = 0;
  while (cycle.next_event(e)) finished += e.type == daemon::Event::Type::kMoveFinished;
  if (finished != 0) state.SkipWithError("the move ended early");
  state.SetLabel(std::to_string(axes) + " moving axes, " + what);
}

void BM_CycleStep(benchmark::State& state) {
  canopen::LoopbackNetwork net;
  auto master = net.connect("master");
  auto drives = net.connect("drives");
  run_cycle(state, *master, *drives, "loopback bus included");
}
BENCHMARK(BM_CycleStep)->Arg(1)->Arg(4)->Arg(8)->Arg(16);

void BM_CycleStepSocketCan(benchmark::State& state) {
  std::unique_ptr<canopen::SocketCanBus> master, drives;
  try {
    canopen::SocketCanOptions rt;
    rt.tx_retry.max_retries = 0;
    master = std::make_unique<canopen::SocketCanBus>("vcan0", rt);
    drives = std::make_unique<canopen::SocketCanBus>("vcan0");
  } catch (const std::exception& e) {
    state.SkipWithError(e.what());
    return;
  }
  run_cycle(state, *master, *drives, "SocketCAN (vcan0) included");
}
BENCHMARK(BM_CycleStepSocketCan)->Arg(1)->Arg(8)->Arg(16);

}  // namespace

BENCHMARK_MAIN();
