// SPDX-License-Identifier: Apache-2.0
// Two buses as one machine: each bus a loopback network with its own joule-vdrive drives and its
// own cycle, stepped through Machine in the order the real-time thread does (bus 0, then bus 1,
// in one wake-up). A move over both buses starts in the same period on both however its command
// falls between their steps; a fault on one bus ramps the other's axes down (stop_all_on_fault).
#include "joule/daemon/machine.hpp"

#include <gtest/gtest.h>

#include <linux/can/error.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <map>
#include <random>

#include "cycle_harness.hpp"
#include "joule/canopen/sdo_client.hpp"
#include "joule/profiles/plan.hpp"
#include "seed.hpp"

namespace joule::daemon {
namespace {

using namespace std::chrono_literals;

// The harness's bus with its drives, set up and enabled; its cycle goes to the machine.
struct Rig : testing::CycleTest {
  void TestBody() override {}
  using CycleTest::cycle;
  using CycleTest::drain_drives;
  using CycleTest::master_bus;
  using CycleTest::net;
  using CycleTest::nodes;
  using CycleTest::start;
  using CycleTest::t;
};

class MachineTest : public ::testing::Test {
 protected:
  std::unique_ptr<Rig> base_ = std::make_unique<Rig>(), arm_ = std::make_unique<Rig>();
  Rig& base = *base_;
  Rig& arm = *arm_;  // bus 0: axes 0 and 1 (nodes 2, 3); bus 1: axis 2 (node 2 on its own network)
  std::unique_ptr<Machine> machine;
  std::vector<Event> events;
  std::size_t ticks = 0;
  std::array<long, 3> started{-1, -1, -1};  // the tick each axis was first seen moving
  // Called between the two buses' steps in a tick (a command that lands there).
  std::function<void()> between;

  void make(bool stop_all = true) {
    base.start({drives::StreamMode::kCsp, drives::StreamMode::kCsv});
    arm.start({drives::StreamMode::kCsp});
    arm.t = base.t = std::max(base.t, arm.t);
    std::vector<std::unique_ptr<Cycle>> cycles;
    cycles.push_back(std::move(base.cycle));
    cycles.push_back(std::move(arm.cycle));
    machine =
        std::make_unique<Machine>(std::move(cycles), std::vector<std::vector<std::size_t>>{{0, 1}, {2}}, stop_all);
  }
  void fault_on_bus_1(bool stop_all);
  void tick() {
    const auto t = base.t;
    machine->step(0, t, t);
    base.drain_drives();
    if (between) between();
    machine->step(1, t, t);
    arm.drain_drives();
    base.t = arm.t = t + std::chrono::milliseconds{2};
    Event e;
    while (machine->next_event(e)) {
      events.push_back(e);
      event_ticks.push_back(static_cast<long>(ticks));
    }
    const Status& s = machine->status();
    for (std::size_t i = 0; i < 3; ++i) {
      if (started[i] < 0 && s.axes[i].phase != Phase::kHolding) started[i] = static_cast<long>(ticks);
    }
    ++ticks;
  }
  template <typename F>
  bool run_until(F done, int limit) {
    for (int n = 0; n < limit; ++n) {
      if (done()) return true;
      tick();
    }
    return done();
  }
  std::vector<long> event_ticks;  // the tick each event came out of
  long completed_tick(const Event& e) const { return event_ticks[static_cast<std::size_t>(&e - events.data())]; }
  const Event* finished(std::uint32_t move, std::uint8_t axis) const {
    for (const Event& e : events) {
      if (e.type == Event::Type::kMoveFinished && e.move_id == move && e.axis == axis) return &e;
    }
    return nullptr;
  }
  Command move_all(std::uint32_t id, Cycle::TimePoint start_at) const {
    Command c;
    c.type = Command::Type::kMove;
    c.move_id = id;
    c.axes = 0b111;
    c.start_at = start_at;
    for (std::size_t i = 0; i < 3; ++i)
      c.profiles[i] = profiles::plan_move(profiles::Kind::kSCurve, i == 1 ? -2.0 : 2.0, 0.5).profile;
    return c;
  }
};

TEST_F(MachineTest, axes_events_and_status_come_back_in_the_configurations_order) {
  make();
  const Status& s = machine->status();
  EXPECT_EQ(s.axis_count, 3);
  for (std::size_t i = 0; i < 3; ++i) EXPECT_EQ(s.axes[i].state, drives::State::kOperationEnabled) << i;
  EXPECT_EQ(machine->bus_of(2), 1U);
  EXPECT_EQ(machine->bus_axes(0), 0b011U);
  // A stop of axis 2 reaches bus 1's only axis; its refusal names axis 2 and bus 1.
  Command disable;
  disable.type = Command::Type::kDisable;
  disable.axes = 0b100;
  ASSERT_TRUE(machine->submit(disable));
  ASSERT_TRUE(run_until([&] { return machine->status().axes[2].state != drives::State::kOperationEnabled; }, 500));
  EXPECT_EQ(machine->status().axes[0].state, drives::State::kOperationEnabled);
  Command m = move_all(7, {});
  ASSERT_TRUE(machine->submit(m));
  ASSERT_TRUE(run_until([&] { return !events.empty() && events.back().type == Event::Type::kMoveRefused; }, 5));
  EXPECT_EQ(events.back().axis, 2);
  EXPECT_EQ(events.back().bus, 1);
  EXPECT_EQ(events.back().reason, Reason::kNotEnabled);
  // Bus 0 took its part: the daemon stops it (Daemon::handle_event); here it is stopped by hand.
  Command stop;
  stop.type = Command::Type::kStop;
  stop.axes = 0b011;
  ASSERT_TRUE(machine->submit(stop));
  ASSERT_TRUE(run_until([&] { return finished(7, 0) && finished(7, 1); }, 2000));
  EXPECT_EQ(finished(7, 0)->bus, 0);
  EXPECT_EQ(finished(7, 1)->reason, Reason::kStopCommand);
}

// A bus's status is Machine's copy as of the last status(): one held across the next status()
// and the cycles' further steps is never a slot the cycle publishes into (jouled's metrics took
// the buses' statuses before the merged one, and ThreadSanitizer caught the cycle writing the
// slot they pointed to).
TEST_F(MachineTest, a_buses_status_is_a_copy_that_the_cycle_never_writes_into) {
  make();
  tick();
  const Status& held = machine->bus_status(0);  // taken before the merged status, as metrics did
  const std::uint64_t as_merged = machine->status().cycle;
  EXPECT_EQ(&machine->bus_status(0), &held);
  EXPECT_EQ(held.cycle, as_merged);
  for (int i = 0; i < 6; ++i) {
    const auto t = base.t;
    machine->step(0, t, t);  // publishes round the triple buffer's slots
    base.drain_drives();
    base.t = arm.t = t + std::chrono::milliseconds{2};
  }
  EXPECT_EQ(held.cycle, as_merged) << "the held status changed without a status()";
  EXPECT_EQ(machine->status().cycle, std::min(as_merged + 6, machine->bus_status(1).cycle));
  EXPECT_EQ(held.cycle, as_merged + 6);
}

// A supply over both buses (axis 0 on bus 0, axis 2 on bus 1): with ideal efficiencies the sum
// of its periods is the sum of its axes' measured electrical energy, and the move over both is
// one busy period, its window, with the move's id; with a brake resistor nothing comes back.
TEST_F(MachineTest, a_supply_over_two_buses_sums_its_axes_energy_and_records_the_busy_period) {
  make();
  machine->set_supplies({{{0, 2}, 1.0, 1.0, false}, {{1}, 1.0, 1.0, true}});
  EXPECT_THROW(machine->set_supplies({{{7}, 1.0, 1.0, false}}), std::invalid_argument);
  machine->set_supplies({{{0, 2}, 1.0, 1.0, false}, {{1}, 1.0, 1.0, true}});
  const Status before = machine->status();
  ASSERT_TRUE(machine->submit(move_all(5, {})));
  std::vector<SupplyWindow> windows;
  ASSERT_TRUE(run_until(
      [&] {
        SupplyWindow w;
        while (machine->next_supply_window(w)) windows.push_back(w);
        return windows.size() >= 2;
      },
      2000));
  for (int i = 0; i < 20; ++i) tick();  // at rest: the held-back periods in
  const Status& after = machine->status();
  const SupplyStatus& st = machine->supply_status();
  ASSERT_EQ(st.count, 2);
  const double axes_j = after.axes[0].electrical_j - before.axes[0].electrical_j + after.axes[2].electrical_j -
                        before.axes[2].electrical_j;
  EXPECT_GT(axes_j, 0.0);
  EXPECT_NEAR(st.totals[0].battery_j, axes_j, 1e-3 * axes_j);
  EXPECT_GT(st.totals[0].returned_j, 0.0) << "the moves brake";
  EXPECT_EQ(st.totals[1].returned_j, 0.0);
  EXPECT_GT(st.totals[1].burnt_j, 0.0) << "a brake resistor burns what comes back";
  for (const SupplyWindow& w : windows) {
    ASSERT_EQ(w.move_count, 1) << int(w.supply);
    EXPECT_EQ(w.moves[0], 5U);
    EXPECT_GT(w.duration_s, 0.4);
    EXPECT_LE(w.sums.battery_j, st.totals[w.supply].battery_j + 1e-12);
  }
}

// The command lands at a random point: before the tick, or between bus 0's step and bus 1's.
// With a start instant both buses start in the same tick, wherever it landed; without one, a
// command between the steps starts bus 1 a period before bus 0 (the case the instant is for).
TEST_F(MachineTest, a_move_over_two_buses_starts_in_the_same_period_on_both) {
  make();
  std::mt19937_64 rng(joule::testing::test_seed("MachineTest.a_move_over_two_buses_starts_in_the_same_period_on_both"));
  std::uint32_t id = 100;
  for (int round = 0; round < 40; ++round) {
    const bool with_instant = round % 4 != 3;
    const bool lands_between = round % 2 == 1;
    run_until([] { return false; }, static_cast<int>(std::uniform_int_distribution<>(1, 7)(rng)));
    started = {-1, -1, -1};
    const Command c = move_all(++id, with_instant ? base.t + 6ms : Cycle::TimePoint{});
    if (lands_between) {
      between = [&] {
        EXPECT_TRUE(machine->submit(c));
        between = nullptr;
      };
    } else {
      ASSERT_TRUE(machine->submit(c));
    }
    ASSERT_TRUE(run_until([&] { return finished(id, 0) && finished(id, 1) && finished(id, 2); }, 1000));
    for (std::uint8_t i = 0; i < 3; ++i) EXPECT_EQ(finished(id, i)->result, MoveResult::kCompleted) << round;
    EXPECT_EQ(started[0], started[1]) << round;
    if (with_instant || !lands_between) {
      EXPECT_EQ(started[0], started[2]) << "round " << round << (with_instant ? " with" : " without") << " an instant";
    } else {
      EXPECT_EQ(started[2] + 1, started[0]) << "round " << round << ": bus 1 took it one step before bus 0";
    }
    between = nullptr;
  }
}

// Node 2 on bus 1 raises 0x2310 in the middle of a move over both buses (0x2100:3, joule-vdrive's
// fault injection, over SDO as a client would).
void MachineTest::fault_on_bus_1(bool stop_all) {
  make(stop_all);
  ASSERT_TRUE(machine->submit(move_all(1, base.t + 6ms)));
  run_until([] { return false; }, 100);
  canopen::SdoClient sdo(*arm.master_bus, 2);
  const std::vector<std::uint8_t> code{0x10, 0x23};
  ASSERT_FALSE(sdo.start_download(0x2100, 3, code, arm.t));
  ASSERT_TRUE(run_until([&] { return finished(1, 0) && finished(1, 1) && finished(1, 2); }, 2000));
  EXPECT_EQ(finished(1, 2)->reason, Reason::kDriveFault);
  EXPECT_EQ(finished(1, 2)->bus, 1);
  for (std::uint8_t i = 0; i < 2; ++i) {
    if (stop_all) {
      EXPECT_EQ(finished(1, i)->result, MoveResult::kStopped) << int(i);
      EXPECT_EQ(finished(1, i)->reason, Reason::kOtherBus) << int(i);
      EXPECT_LT(std::abs(finished(1, i)->measurement.final_position_rad), 2.0 - 0.1);  // stopped short
    } else {
      EXPECT_EQ(finished(1, i)->result, MoveResult::kCompleted) << int(i);
    }
  }
}

TEST_F(MachineTest, a_fault_on_one_bus_ramps_the_other_bus_down) { fault_on_bus_1(true); }

TEST_F(MachineTest, without_stop_all_on_fault_the_other_bus_moves_on) { fault_on_bus_1(false); }

// The case: can1 (bus 1) goes bus-off in a move over both buses. Its axis ends as a fault
// naming the bus, bus 0's axes ramp down; once bus 1's frames flow again it is up, its move
// refusals end, and a move over both runs again.
TEST_F(MachineTest, a_bus_off_on_one_bus_ends_its_moves_and_ramps_the_other_bus) {
  make();
  ASSERT_TRUE(machine->submit(move_all(1, base.t + 6ms)));
  run_until([] { return false; }, 100);
  const std::array<std::uint8_t, 8> none{};
  arm.net.inject(canopen::Frame::error(CAN_ERR_BUSOFF, none));
  ASSERT_TRUE(run_until([&] { return finished(1, 0) && finished(1, 1) && finished(1, 2); }, 2000));
  EXPECT_EQ(finished(1, 2)->result, MoveResult::kFault);
  EXPECT_EQ(finished(1, 2)->reason, Reason::kBusDown);
  for (std::uint8_t i = 0; i < 2; ++i) EXPECT_EQ(finished(1, i)->reason, Reason::kOtherBus) << int(i);
  std::size_t changes = 0;
  for (const Event& e : events) {
    if (e.type != Event::Type::kBusChanged) continue;
    EXPECT_EQ(e.bus, 1);
    ++changes;
  }
  EXPECT_GE(changes, 1U);
  EXPECT_EQ(machine->status().axes[0].bus, BusState::kUp);
  // The drive's next frames show the controller is back: up, and both buses move together again.
  ASSERT_TRUE(run_until([&] { return machine->status().axes[2].bus == BusState::kUp; }, 100));
  EXPECT_EQ(machine->status().bus, BusState::kUp);
  ASSERT_TRUE(machine->submit(move_all(2, base.t + 6ms)));
  ASSERT_TRUE(run_until([&] { return finished(2, 0) && finished(2, 1) && finished(2, 2); }, 2000));
  for (std::uint8_t i = 0; i < 3; ++i) EXPECT_EQ(finished(2, i)->result, MoveResult::kCompleted) << int(i);
}

// Seeded random runs: moves over random axes of both buses, stops, drive faults on either bus and
// fault resets at random ticks. Every axis of every move ends exactly once (finished, or refused
// with its bus); a move over both buses starts in the same tick on every axis; a move that was
// running when another bus faulted does not complete when stop_all_on_fault is set; no
// measurement is NaN.
TEST_F(MachineTest, random_moves_stops_and_faults_on_either_bus_keep_the_machine_consistent) {
  std::mt19937_64 rng(joule::testing::test_seed("MachineTest.random_moves_stops_and_faults"));
  const bool stop_all = std::uniform_int_distribution<>(0, 1)(rng) == 1;
  std::printf("stop_all_on_fault %s\n", stop_all ? "true" : "false");
  make(stop_all);
  auto pick = [&](int lo, int hi) { return std::uniform_int_distribution<>(lo, hi)(rng); };
  std::map<std::uint32_t, AxisMask> moves;  // id: its axes
  std::map<std::pair<std::uint32_t, std::size_t>, long> start_tick;
  std::vector<std::pair<long, std::uint8_t>> faults;  // tick, bus
  std::uint32_t id = 1000;
  std::size_t seen_events = 0;
  auto observe = [&] {
    const Status& st = machine->status();
    for (std::size_t i = 0; i < 3; ++i) {
      if (st.axes[i].move_id != 0) start_tick.emplace(std::pair{st.axes[i].move_id, i}, static_cast<long>(ticks));
    }
    for (; seen_events < events.size(); ++seen_events) {
      if (events[seen_events].type == Event::Type::kDriveFault)
        faults.emplace_back(static_cast<long>(ticks), events[seen_events].bus);
    }
  };
  auto step_for = [&](int n) {
    for (int k = 0; k < n; ++k) {
      tick();
      observe();
    }
  };
  for (int round = 0; round < 60; ++round) {
    const int action = pick(0, 9);
    if (action <= 4) {
      Command c;
      c.type = Command::Type::kMove;
      c.move_id = ++id;
      c.axes = static_cast<AxisMask>(pick(1, 7));
      for (std::size_t i = 0; i < 3; ++i) {
        const double d = (pick(0, 1) ? 1 : -1) * std::uniform_real_distribution<>(0.3, 3.0)(rng);
        c.profiles[i] =
            profiles::plan_move(profiles::Kind::kSCurve, d, std::uniform_real_distribution<>(0.1, 0.6)(rng)).profile;
      }
      if ((c.axes & 0b011) != 0 && (c.axes & 0b100) != 0) c.start_at = base.t + 6ms;  // as jouled does
      if (machine->submit(c)) moves[c.move_id] = c.axes;
    } else if (action == 5) {
      Command c;
      c.type = Command::Type::kStop;
      c.axes = static_cast<AxisMask>(pick(1, 7));
      (void)machine->submit(c);
    } else if (action == 6) {
      Rig& rig = pick(0, 1) == 0 ? base : arm;
      const auto node = static_cast<canopen::NodeId>(&rig == &base ? pick(2, 3) : 2);
      canopen::SdoClient sdo(*rig.master_bus, node);
      const std::vector<std::uint8_t> code{0x10, 0x23};
      (void)sdo.start_download(0x2100, 3, code, rig.t);
    } else if (action == 7) {
      Command c;
      c.type = Command::Type::kFaultReset;
      c.axes = 0b111;
      (void)machine->submit(c);
    }
    step_for(pick(1, 120));
  }
  Command stop;
  stop.type = Command::Type::kStop;
  stop.axes = 0b111;
  ASSERT_TRUE(machine->submit(stop));
  step_for(1500);

  std::map<std::pair<std::uint32_t, std::size_t>, int> ends;
  for (const Event& e : events) {
    if (e.type == Event::Type::kMoveFinished) {
      ++ends[{e.move_id, e.axis}];
      const MoveMeasurement& m = e.measurement;
      for (double v : {m.copper_j, m.electrical_j, m.mechanical_j, m.final_position_rad, m.elapsed_s})
        EXPECT_TRUE(std::isfinite(v)) << "move " << e.move_id << " axis " << int(e.axis);
      if (!stop_all || e.result != MoveResult::kCompleted) continue;
      const auto s0 = start_tick.find({e.move_id, e.axis});
      ASSERT_NE(s0, start_tick.end());
      for (const auto& [at, bus] : faults) {
        // A fault on another bus after this axis started and well before it completed.
        if (bus != machine->bus_of(e.axis) && at > s0->second + 1 && at + 2 < completed_tick(e)) {
          ADD_FAILURE() << "move " << e.move_id << " axis " << int(e.axis) << " completed through a fault on bus "
                        << int(bus) << " at tick " << at;
        }
      }
    } else if (e.type == Event::Type::kMoveRefused) {
      for (std::size_t i = 0; i < 3; ++i) {
        if (machine->bus_of(i) == e.bus) ++ends[{e.move_id, i}];
      }
    }
  }
  std::size_t both = 0;
  for (const auto& [move, axes] : moves) {
    long tick_of_start = -1;
    bool over_both = (axes & 0b011) != 0 && (axes & 0b100) != 0;
    for (std::size_t i = 0; i < 3; ++i) {
      if ((axes & (1U << i)) == 0) continue;
      EXPECT_EQ(ends[(std::pair<std::uint32_t, std::size_t>(move, i))], 1) << "move " << move << " axis " << i;
      const auto s = start_tick.find({move, i});
      if (s == start_tick.end()) continue;
      if (tick_of_start >= 0) {
        EXPECT_EQ(s->second, tick_of_start) << "move " << move << " axis " << i;
      }
      tick_of_start = s->second;
    }
    both += over_both && tick_of_start >= 0;
  }
  std::printf("%zu moves (%zu started over both buses), %zu drive faults\n", moves.size(), both, faults.size());
}

TEST_F(MachineTest, a_command_is_sent_to_every_bus_it_names_or_to_none) {
  make();
  Command c;
  c.type = Command::Type::kConfirmPosition;
  c.axes = 0b001;
  int sent = 0;
  while (machine->submit(c)) ++sent;  // bus 0's queue fills, nobody steps it
  EXPECT_EQ(sent, 8);
  c.axes = 0b101;  // bus 0 full: bus 1 gets nothing either
  EXPECT_FALSE(machine->submit(c));
  c.axes = 0b100;
  EXPECT_TRUE(machine->submit(c));
}

}  // namespace
}  // namespace joule::daemon
