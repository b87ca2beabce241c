// SPDX-License-Identifier: Apache-2.0
// joule-vdrive's homing (mode 6): every method finds the home CiA 402 defines for it, from random
// switch positions, index phases and starting points (seeded), latched exactly; the homing
// errors; and the drive itself: 0x6064 reads -0x607C at the home, the statusword shows bits 10,
// 12 and 13 as the standard's table says, and CSP continues in the new coordinates.
#include "joule/vdrive/homing.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <random>

#include "joule/canopen/candump_log.hpp"
#include "joule/canopen/loopback_bus.hpp"
#include "joule/drives/cia402.hpp"
#include "joule/vdrive/virtual_drive.hpp"
#include "seed.hpp"

namespace joule::vdrive {
namespace {

constexpr double kTwoPi = 2.0 * std::numbers::pi;

// The first index pulse above / below p.
double index_above(double phase, double p) { return phase + (std::floor((p - phase) / kTwoPi) + 1.0) * kTwoPi; }
double index_below(double phase, double p) { return phase + std::ceil((p - phase) / kTwoPi - 1.0) * kTwoPi; }

// Where each method's home is, by the standard's description (not by the drive's stages).
double expected_home(int method, const HomingSwitches& s, double start) {
  switch (method) {
    case 1: return index_above(s.index_phase_rad, *s.negative_limit_rad);
    case 2: return index_below(s.index_phase_rad, *s.positive_limit_rad);
    case 3: return index_below(s.index_phase_rad, *s.home_switch_rad);
    case 4: return index_above(s.index_phase_rad, *s.home_switch_rad);
    case 17: return *s.negative_limit_rad;
    case 18: return *s.positive_limit_rad;
    case 19:
    case 20: return *s.home_switch_rad;
    case 33: return index_below(s.index_phase_rad, start);
    case 34: return index_above(s.index_phase_rad, start);
    default: return start;  // 35, 37
  }
}

// A motor that follows the velocity demand with a lag, as the servo's velocity loop does.
struct Axis {
  double position = 0.0, velocity = 0.0;
  void step(double demand, double dt) {
    velocity += (demand - velocity) * std::min(1.0, dt / 2e-3);
    position += velocity * dt;
  }
};

TEST(Homing, every_method_finds_the_home_the_standard_defines_from_random_machines) {
  const std::uint64_t seed = testing::test_seed("Homing.every_method");
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  const int methods[] = {1, 2, 3, 4, 17, 18, 19, 20, 33, 34, 35, 37};
  int runs = 0;
  for (int trial = 0; trial < 40; ++trial) {
    HomingSwitches s;
    s.negative_limit_rad = -30.0 + 10.0 * u(rng);
    s.positive_limit_rad = 20.0 + 10.0 * u(rng);
    s.home_switch_rad = -5.0 + 10.0 * u(rng);
    s.index_phase_rad = kTwoPi * u(rng);
    // Anywhere between the limits, on either side of the home switch, a turn away from the limits
    // (33 and 34 take the next index pulse: one beyond a limit switch would be a homing error).
    const double start = *s.negative_limit_rad + 7.0 + (*s.positive_limit_rad - *s.negative_limit_rad - 14.0) * u(rng);
    for (int method : methods) {
      SCOPED_TRACE("seed " + std::to_string(seed) + " trial " + std::to_string(trial) + " method " +
                   std::to_string(method) + " start " + std::to_string(start));
      Homing h(s);
      Axis axis{start, 0.0};
      Homing::Parameters p;
      p.method = method;
      p.speed_search_rad_s = 5.0 + 20.0 * u(rng);
      p.speed_zero_rad_s = 0.5 + 2.0 * u(rng);
      p.acceleration_rad_s2 = 200.0 + 800.0 * u(rng);
      h.start(p, axis.position, axis.velocity);
      const double dt = 1.0 / 16000.0;
      int steps = 0;
      while (h.status() != Homing::Status::kAttained && h.status() != Homing::Status::kError && steps < 16000 * 60) {
        axis.step(h.step(axis.position, dt), dt);
        ++steps;
      }
      ASSERT_EQ(h.status(), Homing::Status::kAttained);
      ASSERT_TRUE(h.home_rad().has_value());
      EXPECT_NEAR(*h.home_rad(), expected_home(method, s, start), 1e-9);
      EXPECT_EQ(h.statusword_bits(true), drives::statusword::kHomingAttained | drives::statusword::kTargetReached);
      // It stopped near the home: within the distance the zero speed needs to stop, and the lag.
      EXPECT_LT(std::abs(axis.position - *h.home_rad()), 0.5);
      ++runs;
    }
  }
  EXPECT_EQ(runs, 40 * 12);
}

TEST(Homing, a_limit_switch_it_did_not_look_for_is_a_homing_error_and_a_missing_switch_never_ends) {
  HomingSwitches s;
  s.negative_limit_rad = -5.0;
  s.positive_limit_rad = 5.0;
  s.home_switch_rad = 8.0;  // beyond the positive limit: method 3 runs into it
  Homing h(s);
  Homing::Parameters p;
  p.method = 3;
  h.start(p, 0.0, 0.0);
  Axis axis;
  const double dt = 1e-4;
  for (int k = 0; k < 200000 && h.status() != Homing::Status::kError; ++k) axis.step(h.step(axis.position, dt), dt);
  ASSERT_EQ(h.status(), Homing::Status::kError);
  EXPECT_EQ(h.statusword_bits(true), drives::statusword::kHomingError | drives::statusword::kTargetReached);
  EXPECT_FALSE(h.home_rad().has_value());
  EXPECT_GE(axis.position, 5.0);  // it stopped in the limit switch, with the homing deceleration

  HomingSwitches none;  // no negative limit switch: method 17 searches until the master gives up
  Homing lost(none);
  p.method = 17;
  lost.start(p, 0.0, 0.0);
  Axis a2;
  for (int k = 0; k < 100000; ++k) a2.step(lost.step(a2.position, dt), dt);
  EXPECT_EQ(lost.status(), Homing::Status::kRunning);
  EXPECT_EQ(lost.statusword_bits(false), 0);  // homing in progress
  lost.interrupt();                           // bit 4 falls: it stops without a home
  for (int k = 0; k < 100000 && lost.active(); ++k) a2.step(lost.step(a2.position, dt), dt);
  EXPECT_FALSE(lost.active());
  EXPECT_EQ(lost.statusword_bits(true), drives::statusword::kTargetReached);  // interrupted

  Homing bad(s);
  p.method = 5;  // not one the drive has
  bad.start(p, 0.0, 0.0);
  EXPECT_EQ(bad.status(), Homing::Status::kErrorMoving);
}

class VdriveHoming : public ::testing::Test {
 protected:
  static VirtualDriveConfig config() {
    VirtualDriveConfig c;
    c.switches.home_switch_rad = 2.0;
    c.switches.negative_limit_rad = -6.0;
    c.switches.positive_limit_rad = 20.0;
    c.switches.index_phase_rad = 0.7;
    return c;
  }
  VdriveHoming() : drive(*drive_bus, config()) {}
  canopen::LoopbackNetwork net;
  std::unique_ptr<canopen::LoopbackBus> drive_bus = net.connect("drive");
  std::unique_ptr<canopen::LoopbackBus> master = net.connect("master");
  VirtualDrive drive;
  VirtualDrive::TimePoint t{};

  void frame(const char* f) { drive.on_frame(canopen::parse_frame(f), t); }
  std::int64_t read(std::uint16_t index, std::uint8_t sub) {
    std::vector<std::uint8_t> v;
    EXPECT_FALSE(drive.dictionary().read(index, sub, v));
    std::int64_t x = 0;
    for (std::size_t i = 0; i < v.size(); ++i) x |= std::int64_t{v[i]} << (8 * i);
    if (v.size() == 4) x = static_cast<std::int32_t>(x);
    return x;
  }
  void enable() {
    drive.boot(t);
    frame("000#0102");
    for (const char* cw : {"602#2B40600006000000", "602#2B40600007000000", "602#2B4060000F000000"}) {
      frame(cw);
      frame("080#");
    }
    ASSERT_EQ(drive.state(), drives::State::kOperationEnabled);
  }
};

TEST_F(VdriveHoming, method_3_sets_the_origin_at_the_index_below_the_home_switch_and_csp_goes_on_from_there) {
  enable();
  const double inc_per_rad = 4096.0 / kTwoPi;
  frame("602#2F60600006000000");  // mode 6
  frame("602#2F98600003000000");  // method 3
  frame("602#237C600000040000");  // home offset 1024 increments (a quarter turn)
  frame("080#");
  EXPECT_EQ(read(0x6041, 0) & 0x3400, 0x0400);  // homing not started (bit 10)
  EXPECT_EQ(read(0x60FD, 0), 0);                // at 0: no switch active
  frame("602#2B4060001F000000");                // bit 4: start
  for (int k = 0; k < 5 && (read(0x6041, 0) & 0x3400) != 0; ++k) frame("080#");
  EXPECT_EQ(read(0x6041, 0) & 0x3400, 0);  // in progress
  for (int k = 0; k < 20000 && (read(0x6041, 0) & 0x3400) != 0x1400; ++k) frame("080#");
  ASSERT_EQ(read(0x6041, 0) & 0x3400, 0x1400);  // attained and at rest
  // The home: the first index pulse below the switch edge at 2.0 rad, 0.7 rad; the zero a
  // quarter turn above it, so that the home reads -1024.
  const double home = 0.7;
  const auto reported = static_cast<double>(read(0x6064, 0));
  EXPECT_NEAR(reported, std::floor((drive.motor().position_rad() - home - kTwoPi / 4) * inc_per_rad), 1.0);
  // CSP from the new coordinates: a target of 0 is the zero, a quarter turn above the home.
  frame("602#2F60600008000000");
  frame("602#237A600000000000");
  frame("602#2B4060000F000000");
  for (int k = 0; k < 2000; ++k) frame("080#");
  EXPECT_NEAR(drive.motor().position_rad(), home + kTwoPi / 4, 2e-3);
  EXPECT_NEAR(static_cast<double>(read(0x6064, 0)), 0.0, 2.0);
}

TEST_F(VdriveHoming, halt_interrupts_and_a_homing_error_shows_bit_13) {
  enable();
  frame("602#2F60600006000000");
  frame("602#2F98600012000000");  // method 18: the positive limit switch at 20 rad
  frame("080#");
  frame("602#2B4060001F000000");
  for (int k = 0; k < 50; ++k) frame("080#");
  EXPECT_EQ(read(0x6041, 0) & 0x3400, 0);  // in progress, moving
  EXPECT_GT(drive.motor().velocity_rad_s(), 0.5);
  frame("602#2B4060001F010000");  // halt
  for (int k = 0; k < 2000; ++k) frame("080#");
  EXPECT_EQ(read(0x6041, 0) & 0x3400, 0x0400);  // interrupted, at rest
  EXPECT_NEAR(drive.motor().velocity_rad_s(), 0.0, 0.05);
  EXPECT_EQ(read(0x6064, 0) != 0, true);  // no origin was set: it still counts from power-on
  frame("602#2F98600001000000");          // method 1: the negative limit at -6 rad, found going down
  frame("602#2B4060000F000000");
  frame("080#");
  frame("602#2B4060001F000000");
  for (int k = 0; k < 40000 && (read(0x6041, 0) & 0x3400) != 0x1400; ++k) frame("080#");
  EXPECT_EQ(read(0x6041, 0) & 0x3400, 0x1400);
  EXPECT_EQ(read(0x60FD, 0), 0);  // it came back off the limit switch
}

}  // namespace
}  // namespace joule::vdrive
