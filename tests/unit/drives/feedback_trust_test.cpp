// SPDX-License-Identifier: Apache-2.0
// The trust model on its own, sample by sample: what becomes feedback, what waits, what is a
// fault, and that nothing a single frame says can lock the real drive out.
#include "joule/drives/feedback_trust.hpp"

#include <gtest/gtest.h>

#include <random>
#include <vector>

#include "seed.hpp"

namespace joule::drives {
namespace {

constexpr State kOe = State::kOperationEnabled;
constexpr State kSod = State::kSwitchOnDisabled;
constexpr State kQsa = State::kQuickStopActive;
constexpr State kFault = State::kFault;
constexpr State kFra = State::kFaultReactionActive;

Sample at(State s, std::int32_t p) { return Sample{s, 0, p}; }

// A drive trusted in `state` at 1000 increments; 100 increments a period at most.
FeedbackTrust trusted_at(State state) {
  FeedbackTrust t(TrustConfig{100.0, 4, 2, 3});
  for (int i = 0; i < 3; ++i) {
    t.period();
    t.take(at(state, 1000));
  }
  EXPECT_TRUE(t.established());
  return t;
}

struct Step {
  State state;
  std::int32_t position;
  Verdict verdict;
  State trusted_after;
};

void run(FeedbackTrust& t, const std::vector<Step>& steps) {
  for (std::size_t i = 0; i < steps.size(); ++i) {
    t.period();
    EXPECT_EQ(t.take(at(steps[i].state, steps[i].position)), steps[i].verdict) << "step " << i;
    EXPECT_EQ(t.trusted().state, steps[i].trusted_after) << "step " << i;
  }
}

TEST(FeedbackTrust, a_new_state_counts_from_its_second_sample_and_a_single_frame_is_garbage) {
  FeedbackTrust t = trusted_at(kOe);
  run(t, {{kQsa, 1010, Verdict::kPending, kOe},
          {kOe, 1020, Verdict::kTrusted, kOe},  // the quick stop was one frame: garbage
          {kSod, 1030, Verdict::kPending, kOe},
          {kSod, 1040, Verdict::kTrusted, kSod}});  // two in a row: the drive's
  EXPECT_EQ(t.counts().garbage_states, 1U);
  EXPECT_EQ(t.garbage_state(), kQsa);
}

TEST(FeedbackTrust, fault_reaction_then_fault_is_one_state_and_a_change_cia402_lacks_needs_three) {
  FeedbackTrust t = trusted_at(kOe);
  run(t, {{kFra, 1000, Verdict::kPending, kOe}, {kFault, 1000, Verdict::kTrusted, kFault}});
  EXPECT_EQ(t.counts().garbage_states, 0U);
  // Fault straight to Operation Enabled does not exist: a third sample makes it (never a lock-out).
  run(t, {{kOe, 1000, Verdict::kPending, kFault},
          {kOe, 1000, Verdict::kPending, kFault},
          {kOe, 1000, Verdict::kTrusted, kOe}});
}

// The first case: a fault-reaction frame inside the window, then only real samples. The
// real drive is never locked out, and a garbage jump long after is still a jump.
TEST(FeedbackTrust, one_frame_of_fault_reaction_does_not_lock_out_the_real_drive) {
  FeedbackTrust t = trusted_at(kOe);
  run(t, {{kFra, 1050, Verdict::kPending, kOe}});
  for (int i = 0; i < 430; ++i) {
    t.period();
    ASSERT_EQ(t.take(at(kOe, 1000 + i)), Verdict::kTrusted) << i;
  }
  t.period();
  EXPECT_EQ(t.take(at(kFault, -40'000'000)), Verdict::kRejected);
  EXPECT_EQ(t.counts().enabled_jumps, 1U);
  EXPECT_EQ(t.trusted().position, 1429);
}

TEST(FeedbackTrust, the_window_is_capped_however_many_samples_were_missed) {
  FeedbackTrust t = trusted_at(kOe);
  for (int i = 0; i < 1000; ++i) t.period();
  EXPECT_EQ(t.take(at(kOe, 1000 + 401)), Verdict::kRejected);  // 4 periods of 100, not 1000
  EXPECT_EQ(t.take(at(kOe, 1000 + 399)), Verdict::kTrusted);
}

// The second case: a constant foreign frame far off, agreeing with itself: while the
// drive applies torque it is never an origin, and coming back and forth it is a second source.
TEST(FeedbackTrust, agreeing_jumps_of_a_powered_drive_are_faults_and_alternation_is_two_sources) {
  FeedbackTrust t = trusted_at(kOe);
  for (int i = 0; i < 6; ++i) {
    t.period();
    EXPECT_EQ(t.take(at(kOe, 1000 + 50'000)), Verdict::kRejected);
  }
  EXPECT_EQ(t.counts().new_origins, 0U);
  EXPECT_EQ(t.counts().enabled_jumps, 6U);
  EXPECT_EQ(t.jump_from(), 1000);
  EXPECT_EQ(t.jump_to(), 51'000);
  EXPECT_EQ(t.counts().alternations, 0U);
  for (int i = 0; i < 3; ++i) {  // the real drive answers again, the other node too
    t.period();
    EXPECT_EQ(t.take(at(kOe, 1000)), Verdict::kTrusted);
    EXPECT_EQ(t.take(at(kOe, 51'000)), Verdict::kRejected);
  }
  EXPECT_EQ(t.counts().alternations, 3U);
}

TEST(FeedbackTrust, only_a_homing_takes_agreeing_jumps_as_a_new_origin) {
  FeedbackTrust t = trusted_at(kSod);
  run(t, {{kSod, 90'000, Verdict::kRejected, kSod},
          {kSod, 90'010, Verdict::kRejected, kSod},
          {kSod, 90'020, Verdict::kRejected, kSod}});
  EXPECT_EQ(t.counts().new_origins, 0U);
  EXPECT_EQ(t.counts().enabled_jumps, 0U);  // the power stage is off: no fault either
  FeedbackTrust h = trusted_at(kOe);
  h.set_homing(true);
  run(h, {{kOe, -5000, Verdict::kPending, kOe},
          {kOe, -5000, Verdict::kPending, kOe},
          {kOe, -5000, Verdict::kTrusted, kOe}});
  EXPECT_EQ(h.counts().new_origins, 1U);
  EXPECT_EQ(h.counts().enabled_jumps, 0U);
}

TEST(FeedbackTrust, after_a_reset_samples_confirm_each_other_and_a_loss_keeps_the_old_origin) {
  FeedbackTrust t = trusted_at(kOe);
  t.reset(false);  // a feedback loss
  run(t, {{kQsa, 1010, Verdict::kPending, kOe},
          {kQsa, 1020, Verdict::kPending, kOe},
          {kQsa, 1030, Verdict::kTrusted, kQsa}});
  EXPECT_EQ(t.counts().far_chains, 0U);  // near where it was
  // Lost again: samples that agree on a place no drive can have reached in the time are not it,
  // powered or not; the chain starts again, as often as they come.
  for (const State s : {kOe, kSod}) {
    t.reset(false);
    for (int i = 0; i < 6; ++i) {
      t.period();
      const Verdict v = t.take(at(s, 10'000'000));
      EXPECT_EQ(v, i % 3 == 2 ? Verdict::kRejected : Verdict::kPending) << i;
    }
    EXPECT_FALSE(t.established());
  }
  EXPECT_EQ(t.counts().far_chains, 4U);
  // Where it can have got to in the time (15 periods at 100 increments): trusted again.
  for (int i = 0; i < 3; ++i) {
    t.period();
    t.take(at(kSod, 1030 + 1000));
  }
  EXPECT_TRUE(t.established());
  t.reset(true);  // a boot-up: a new origin is what it is
  for (int i = 0; i < 3; ++i) {
    t.period();
    t.take(at(kSod, -5'000'000));
  }
  EXPECT_TRUE(t.established());
  EXPECT_EQ(t.counts().far_chains, 4U);
  EXPECT_EQ(t.trusted().position, -5'000'000);
  EXPECT_EQ(t.counts().new_origins, 0U);
}

TEST(FeedbackTrust, two_agreeing_steps_give_the_velocity) {
  FeedbackTrust t = trusted_at(kSod);
  run(t, {{kSod, 1020, Verdict::kTrusted, kSod}, {kSod, 1041, Verdict::kTrusted, kSod}});
  ASSERT_TRUE(t.has_step() && t.has_previous_step());
  EXPECT_EQ(t.last_step(), 21);
  EXPECT_EQ(t.previous_step(), 20);
  t.period();
  t.period();  // a missed sample: the next step is not one period
  t.take(at(kSod, 1080));
  EXPECT_FALSE(t.has_step());
}

// Seeded: whatever garbage comes in place of real samples (any state, any position), the next
// real sample is trusted, and no garbage position far from the
// drive is ever trusted.
TEST(FeedbackTrust, random_garbage_never_becomes_the_position_and_never_locks_the_drive_out) {
  const std::uint64_t seed = joule::testing::test_seed("feedback_trust");
  std::mt19937_64 rng(seed);
  const State states[] = {kOe, kSod, kQsa, kFault, kFra, State::kSwitchedOn, State::kReadyToSwitchOn};
  std::uniform_int_distribution<int> any_state(0, 6), coin(0, 3);
  std::uniform_int_distribution<std::int32_t> any_pos(-2'000'000'000, 2'000'000'000);
  FeedbackTrust t = trusted_at(kOe);
  std::int32_t real = 1000;
  unsigned untrusted_run = 0, worst_run = 0;
  for (int k = 0; k < 200'000; ++k) {
    t.period();
    real += 25;            // a quarter of the bound: 16 garbage samples in a row would outrun the window
    if (coin(rng) == 0) {  // garbage replaces the sample
      t.take(at(states[any_state(rng)], any_pos(rng)));
    } else {
      const Verdict v = t.take(at(kOe, real));
      untrusted_run = v == Verdict::kTrusted ? 0 : untrusted_run + 1;
      worst_run = std::max(worst_run, untrusted_run);
    }
    const auto off = static_cast<std::int64_t>(t.trusted().position) - real;
    ASSERT_LE(std::abs(off), 400) << "seed " << seed << " sample " << k;
  }
  std::printf("seed %llu: real samples untrusted at most %u in a row\n", static_cast<unsigned long long>(seed),
              worst_run);
  EXPECT_EQ(worst_run, 0U) << "seed " << seed;
}

}  // namespace
}  // namespace joule::drives
