// jouled's cycle under a flood of random frames (every id, length and payload, seeded) while it
// moves a drive back and forth: whatever arrives, no RPDO carries a target outside the planned
// moves' range, and nothing crashes. Garbage on the drive's own TPDO id is the case
// (cangen on 0x182 made jouled command 5 852 rad).
#include <gtest/gtest.h>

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

class FeedbackFuzz : public testing::CycleTest {};

TEST_F(FeedbackFuzz, a_million_random_frames_never_make_a_target_outside_the_plan) {
  const std::uint64_t seed = joule::testing::test_seed("feedback_fuzz");
  std::mt19937_64 rng(seed);
  start({drives::StreamMode::kCsp});
  const double inc_per_rad = (1 << 20) / (2.0 * std::numbers::pi);
  const double lo_rad = cycle->status().axes[0].position_rad, hi_rad = lo_rad + 5.0;
  std::int64_t worst_outside = 0;
  std::uint64_t rpdos = 0;
  on_drive_frame = [&](const canopen::Frame& f) {
    if (f.id() != canopen::cob::rpdo(1, 2) || f.dlc() < 6) return;
    ++rpdos;
    const auto target =
        static_cast<std::int32_t>(f[2] | f[3] << 8 | f[4] << 16 | static_cast<std::uint32_t>(f[5]) << 24);
    const double lo = lo_rad * inc_per_rad - 0.01 * inc_per_rad, hi = hi_rad * inc_per_rad + 0.01 * inc_per_rad;
    const double outside = std::max(lo - target, target - hi);
    worst_outside = std::max<std::int64_t>(worst_outside, static_cast<std::int64_t>(outside));
  };
  // Garbage goes to the master only by id: the drive's own inputs (NMT, SYNC, its RPDOs and SDO)
  // are left out, so that what is tested is the master's handling, not the drive's.
  auto garbage = net.connect("garbage");
  auto drive_consumes = [](std::uint32_t id) {
    return id == 0x000 || id == 0x080 || id == 0x100 || id == 0x202 || id == 0x302 || id == 0x402 || id == 0x502 ||
           id == 0x602;
  };
  std::uniform_int_distribution<std::uint32_t> any_id(0, 0x7FF);
  std::uniform_int_distribution<int> any_len(0, 8), any_byte(0, 255), burst(0, 199);
  std::uint64_t sent = 0;
  double target = hi_rad;
  std::uint32_t id = 0;
  while (sent < 1'000'000) {
    // A move whenever the axis holds: back and forth between the ends, re-enabled after a fault.
    const AxisStatus& s = cycle->status().axes[0];
    if (s.phase == Phase::kHolding) {
      if (s.enable != drives::EnableStatus::kEnabled) {
        command(Command::Type::kFaultReset, 1);
      } else {
        // To the far end from wherever the last move stopped.
        const double to = s.position_rad - lo_rad < 2.5 ? hi_rad : lo_rad;
        if (std::abs(to - s.position_rad) > 0.01) {
          id = move(1, {profiles::plan_move(profiles::Kind::kTrapezoid, to - s.position_rad, 0.5).profile});
        }
        target = to;
      }
    }
    const int n = burst(rng);
    for (int k = 0; k < n; ++k) {
      std::uint32_t fid = any_id(rng);
      // In one cycle of 50, a quarter on the drive's own TPDO 1 (the case); between those
      // floods the moves run on under the other garbage.
      if (k % 4 == 0 && ticks % 50 == 0) fid = 0x182;
      if (drive_consumes(fid)) continue;
      std::array<std::uint8_t, 8> b{};
      const int len = any_len(rng);
      for (int i = 0; i < len; ++i) b[static_cast<std::size_t>(i)] = static_cast<std::uint8_t>(any_byte(rng));
      std::error_code ec;
      const canopen::Frame f = canopen::Frame::data(fid, std::span(b.data(), static_cast<std::size_t>(len)),
                                                    canopen::IdFormat::kStandard, ec);
      if (!ec) (void)garbage->send(f);
      ++sent;
    }
    tick();
  }
  (void)target;
  (void)id;
  const AxisStatus& s = cycle->status().axes[0];
  std::size_t completed = 0, ended = 0;
  for (const Event& e : events) {
    if (e.type != Event::Type::kMoveFinished) continue;
    ++ended;
    completed += e.result == MoveResult::kCompleted;
  }
  std::map<std::string, int> why;
  for (const Event& e : events) {
    if (e.type == Event::Type::kMoveFinished) ++why[std::string(to_string(e.reason))];
  }
  std::printf("%zu moves ended, %zu completed;", ended, completed);
  for (const auto& [reason, n] : why) std::printf(" %s: %d", reason.c_str(), n);
  std::printf("\n");
  // The axis kept moving while the garbage flowed; each move it hit was stopped with a ramp
  // ("implausible feedback"), as garbage on its TPDO ids arrives every few cycles.
  EXPECT_GT(ended, 100U);
  EXPECT_GT(why["implausible feedback from the drive"], 0);
  std::printf("%llu random frames, %llu RPDOs, %zu events; worst target outside the plan by %lld increments; axis %s\n",
              static_cast<unsigned long long>(sent), static_cast<unsigned long long>(rpdos), events.size(),
              static_cast<long long>(worst_outside), std::string(drives::to_string(s.state)).c_str());
  EXPECT_LE(worst_outside, 0) << "seed " << seed;
  EXPECT_GT(rpdos, 1000U);
  EXPECT_GT(count(Event::Type::kFeedbackRejected), 0U);
}

}  // namespace
}  // namespace joule::daemon
