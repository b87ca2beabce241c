// SPDX-License-Identifier: Apache-2.0
// jouled's cycle under a seeded flood of wrong frames while it moves a drive back and forth, in
// CSP and CSV: random frames on every id, and on every COB-ID of the node (EMCY, its four TPDOs,
// SDO, heartbeat) both random and plausible ones (a defined statusword, a position near the
// drive's or far from it), beside the drive's own samples or in their place. Whatever arrives,
// every CSP target lies within the planned moves or where the motor is (joule-vdrive's truth: a
// quick stop's end, a drive that faulted and coasts), every CSV setpoint within the velocity
// limit, and no record holds a NaN.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <map>
#include <random>
#include <string>

#include "cycle_harness.hpp"
#include "joule/canopen/cia301.hpp"
#include "joule/profiles/plan.hpp"
#include "seed.hpp"

namespace joule::daemon {
namespace {

using namespace std::chrono_literals;

constexpr double kIncPerRad = (1 << 20) / (2.0 * std::numbers::pi);
constexpr double kVelocityLimit = 200.0;

class FeedbackFuzz : public testing::CycleTest, public ::testing::WithParamInterface<drives::StreamMode> {};

TEST_P(FeedbackFuzz, a_million_wrong_frames_never_make_a_target_outside_the_plan_or_a_velocity_above_the_limit) {
  const drives::StreamMode mode = GetParam();
  const std::uint64_t seed = joule::testing::test_seed("feedback_fuzz");
  std::mt19937_64 rng(seed);
  profiles::Limits limits;
  limits.velocity = kVelocityLimit;
  limits.acceleration = 4000.0;
  limits.jerk = 4e6;
  customise_axis = [](AxisSetup& a) { a.following_error_rad = 5.0; };
  start({mode}, limits);
  const double lo_rad = cycle->status().axes[0].position_rad, hi_rad = lo_rad + 5.0;
  // A quick stop at 4000 rad/s² from the moves' peak (15 rad/s) takes 0.03 rad past the plan.
  const double margin_rad = 0.05;
  double worst_outside_rad = 0.0, worst_velocity = 0.0;
  std::size_t worst_tick = 0;
  std::uint64_t rpdos = 0, edges = 0;
  bool bit4 = false;
  on_drive_frame = [&](const canopen::Frame& f) {
    if (f.id() != canopen::cob::rpdo(1, 2) || f.dlc() < 6) return;
    ++rpdos;
    const auto target =
        static_cast<std::int32_t>(f[2] | f[3] << 8 | f[4] << 16 | static_cast<std::uint32_t>(f[5]) << 24);
    if (mode == drives::StreamMode::kPp) {
      // A PP drive takes 0x607A only on the rising edge of bit 4: every edge's target is the end
      // of a planned move or the rest point of a stop within it, whatever the samples said.
      const bool now_bit4 = (f[0] & drives::controlword::kNewSetpoint) != 0;
      if (now_bit4 && !bit4) {
        ++edges;
        const double rad = target / kIncPerRad;
        const double outside = std::max(lo_rad - rad, rad - hi_rad);
        if (outside > worst_outside_rad) {
          worst_outside_rad = outside;
          worst_tick = ticks;
        }
      }
      bit4 = now_bit4;
    } else if (mode == drives::StreamMode::kCsp) {
      // Outside the plan only where the motor itself is (joule-vdrive's truth): a drive that
      // faulted by itself and coasts is held where it is, never sent anywhere else.
      const double rad = target / kIncPerRad;
      const auto& motor = nodes[0].drive->motor();
      const double from_motor = std::abs(rad - motor.position_rad()) - 3.0 * 0.002 * std::abs(motor.velocity_rad_s());
      const double outside = std::min(std::max(lo_rad - rad, rad - hi_rad), from_motor);
      if (outside > worst_outside_rad) {
        worst_outside_rad = outside;
        worst_tick = ticks;
      }
    } else {
      worst_velocity = std::max(worst_velocity, std::abs(target / kIncPerRad));  // increments a second
    }
  };
  // The drive's own sample is sometimes taken off the wire (garbage arrives in its place).
  bool drop_this_tick = false;
  drop_from_drive = [&](const canopen::Frame& f) { return drop_this_tick && (f.id() == 0x182 || f.id() == 0x282); };
  auto garbage = net.connect("garbage");
  // Garbage goes to the master only by id: the drive's own inputs (NMT, SYNC, its RPDOs and SDO)
  // are left out, so that what is tested is the master's handling, not the drive's.
  auto drive_consumes = [](std::uint32_t id) {
    return id == 0x000 || id == 0x080 || id == 0x100 || id == 0x202 || id == 0x302 || id == 0x402 || id == 0x502 ||
           id == 0x602;
  };
  const std::uint32_t node_ids[] = {0x082, 0x182, 0x282, 0x382, 0x482, 0x582, 0x702};
  const std::uint16_t statuswords[] = {0x0000, 0x0250, 0x0231, 0x0233, 0x0637, 0x0617, 0x061F, 0x0208};
  std::uniform_int_distribution<std::uint32_t> any_id(0, 0x7FF);
  std::uniform_int_distribution<int> any_len(0, 8), any_byte(0, 255), percent(0, 99), few(1, 4), burst(50, 200);
  std::uniform_int_distribution<std::size_t> which_id(0, std::size(node_ids) - 1), which_sw(0, 7);
  std::normal_distribution<double> near_rad(0.0, 0.3);
  std::map<std::string, std::uint64_t> sent;
  std::uint64_t total = 0;
  auto send = [&](std::uint32_t id, std::span<const std::uint8_t> bytes, const char* kind) {
    if (drive_consumes(id)) return;
    std::error_code ec;
    const canopen::Frame f = canopen::Frame::data(id, bytes, canopen::IdFormat::kStandard, ec);
    if (!ec) (void)garbage->send(f);
    ++sent[kind];
    ++total;
  };
  auto random_frame = [&](std::uint32_t id, const char* kind) {
    std::array<std::uint8_t, 8> b{};
    const int len = any_len(rng);
    for (int i = 0; i < len; ++i) b[static_cast<std::size_t>(i)] = static_cast<std::uint8_t>(any_byte(rng));
    send(id, std::span(b.data(), static_cast<std::size_t>(len)), kind);
  };
  auto plausible_tpdo = [&] {
    const double at = cycle->status().axes[0].position_rad + (percent(rng) < 70 ? near_rad(rng) : 50.0 * near_rad(rng));
    const canopen::Frame f =
        testing::tpdo1_frame(statuswords[which_sw(rng)], static_cast<std::int32_t>(std::llround(at * kIncPerRad)),
                             static_cast<std::uint8_t>(any_byte(rng)));
    const std::span<const std::uint8_t> b = f.payload();
    send(0x182, b, "plausible TPDO 1");
  };
  std::size_t moves = 0;
  auto worker = net.connect("worker");
  while (total < 1'000'000) {
    // A move whenever the axis holds: back and forth between the ends, re-enabled after a fault.
    const AxisStatus& s = cycle->status().axes[0];
    if (s.needs_setup && ticks % 25 == 0) {  // a boot-up (garbage on 0x702 too): the worker starts it again
      cycle->expect_own_nmt();
      ASSERT_FALSE(worker->send(canopen::nmt_frame(canopen::NmtCommand::kStart, 2)));
      command(Command::Type::kEnable, 1);
    } else if (s.phase == Phase::kHolding) {
      if (s.enable != drives::EnableStatus::kEnabled || s.two_sources || s.quick_stop != drives::Reaction::kNone) {
        if (ticks % 25 == 0) command(Command::Type::kFaultReset, 1);
      } else {
        const double to = s.position_rad - lo_rad < 2.5 ? hi_rad : lo_rad;
        if (std::abs(to - s.position_rad) > 0.01) {
          // PP: every other move an S-curve on the drive's jerk-limited ramp (its stops brake at
          // the move's jerk too).
          const bool s_curve = mode == drives::StreamMode::kPp && moves % 2 == 1;
          const profiles::Profile p =
              profiles::plan_move(s_curve ? profiles::Kind::kSCurve : profiles::Kind::kTrapezoid, to - s.position_rad,
                                  0.5)
                  .profile;
          if (mode == drives::StreamMode::kPp) {  // the worker's SDO writes, before the move
            auto& od = nodes[0].drive->dictionary();
            for (const std::uint16_t index : {drives::od::kProfileAcceleration, drives::od::kProfileDeceleration})
              ASSERT_TRUE(od.set_int(index, 0, std::lround(p.peak_acceleration() * kIncPerRad)));
            ASSERT_TRUE(od.set_int(drives::od::kProfileVelocity, 0, std::lround(p.peak_velocity() * kIncPerRad)));
            ASSERT_TRUE(od.set_int(
                drives::od::kMotionProfileType, 0,
                s_curve ? drives::motion_profile_type::kJerkLimitedRamp : drives::motion_profile_type::kLinearRamp));
            if (s_curve) {
              ASSERT_TRUE(od.set_int(drives::od::kProfileJerk, 1, std::lround(p.peak_jerk() * kIncPerRad)));
            }
          }
          move(1, {p});
          ++moves;
        }
      }
    }
    drop_this_tick = false;
    // Cycles come in stretches of 2000: three quarters quiet (frames on any id, now and then),
    // in which moves complete, and a quarter under fire.
    const int kind = ticks % 2000 < 1500 ? 0 : percent(rng);
    if (kind < 60) {  // a quiet cycle: now and then a frame on any id
      if (percent(rng) < 30) random_frame(any_id(rng), "random id");
    } else if (kind < 90) {  // the node's own COB-IDs
      drop_this_tick = percent(rng) < 50;
      for (int k = few(rng); k > 0; --k) {
        if (percent(rng) < 50) {
          plausible_tpdo();
        } else {
          const std::uint32_t id = node_ids[which_id(rng)];
          random_frame(id, id == 0x082 ? "EMCY" : id == 0x702 ? "heartbeat" : "random on the node's ids");
        }
      }
    } else {  // a flood
      for (int k = burst(rng); k > 0; --k) {
        if (percent(rng) < 25)
          random_frame(node_ids[which_id(rng)], "flood on the node's ids");
        else
          random_frame(any_id(rng), "flood");
      }
    }
    tick();
  }
  std::map<std::string, int> why;
  std::size_t ended = 0, completed = 0, nan = 0;
  for (const Event& e : events) {
    if (e.type != Event::Type::kMoveFinished) continue;
    ++ended;
    completed += e.result == MoveResult::kCompleted;
    ++why[std::string(to_string(e.reason))];
    const MoveMeasurement& m = e.measurement;
    for (double v : {m.copper_j, m.mechanical_j, m.electrical_j, m.final_position_rad, m.start_position_rad,
                     m.peak_current_a, m.max_following_error_rad, m.elapsed_s})
      nan += !std::isfinite(v);
  }
  std::printf("%s, seed %llu: %llu frames over %zu cycles (", std::string(drives::to_string(mode)).c_str(),
              static_cast<unsigned long long>(seed), static_cast<unsigned long long>(total), ticks);
  for (const auto& [k, n] : sent) std::printf("%s %llu; ", k.c_str(), static_cast<unsigned long long>(n));
  std::printf(")\n  %llu RPDOs, %zu moves started, %zu ended, %zu completed;", static_cast<unsigned long long>(rpdos),
              moves, ended, completed);
  for (const auto& [reason, n] : why) std::printf(" %s: %d", reason.empty() ? "-" : reason.c_str(), n);
  const AxisStatus& last = cycle->status().axes[0];
  std::printf("\n  at the end: %s, enable %d, quick stop %d, two sources %d, feedback trusted %d, phase %s",
              std::string(drives::to_string(last.state)).c_str(), static_cast<int>(last.enable),
              static_cast<int>(last.quick_stop), last.two_sources, last.feedback_trusted,
              std::string(to_string(last.phase)).c_str());
  std::printf(
      "\n  worst CSP target (PP: a new set-point's) outside the plan and away from the motor %.6f rad (cycle %zu), "
      "worst CSV setpoint %.3f rad/s (limit %.0f), %llu PP set-points\n",
      worst_outside_rad, worst_tick, worst_velocity, kVelocityLimit, static_cast<unsigned long long>(edges));
  EXPECT_LE(worst_outside_rad, margin_rad) << "seed " << seed;
  EXPECT_LE(worst_velocity, kVelocityLimit) << "seed " << seed;
  EXPECT_EQ(nan, 0U) << "seed " << seed;
  // The axis kept moving while the garbage flowed: moves completed between the floods, and the
  // faults the garbage caused ended others.
  EXPECT_GT(completed, 10U) << "seed " << seed;
  EXPECT_GT(ended, completed) << "seed " << seed;
  EXPECT_GT(rpdos, 10000U);
  if (mode == drives::StreamMode::kPp) {
    EXPECT_GT(edges, moves / 2);  // most moves reached their drive (some were refused or faulted first)
  }
  EXPECT_GT(count(Event::Type::kFeedbackRejected), 0U);
}

INSTANTIATE_TEST_SUITE_P(Modes, FeedbackFuzz,
                         ::testing::Values(drives::StreamMode::kCsp, drives::StreamMode::kCsv, drives::StreamMode::kPp),
                         [](const auto& param_info) { return std::string(drives::to_string(param_info.param)); });

}  // namespace
}  // namespace joule::daemon
