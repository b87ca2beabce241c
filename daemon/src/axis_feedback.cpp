// SPDX-License-Identifier: Apache-2.0
// AxisController's feedback part: what the drive layer made of the samples, the quick stop
// jouled commanded, and the energy account of the current feedback (axis_controller.hpp).

#include <algorithm>
#include <cmath>
#include <limits>

#include "joule/canopen/cia301.hpp"
#include "joule/daemon/axis_controller.hpp"

namespace joule::daemon {
namespace {

// Trusted samples at rest that end a quick stop (Disable Operation after it).
constexpr unsigned kQuickStopRestSamples = 3;

bool fault_state(drives::State s) noexcept {
  return s == drives::State::kFault || s == drives::State::kFaultReactionActive;
}

}  // namespace

// What the drive layer made of this cycle's samples. Rejected frames and single-frame states
// are reported and counted in the move's record (its energy is then flagged); nothing of them
// steers the axis. A jump of a powered drive, two sources on its COB-ID and lost feedback are
// faults: the drive quick-stops on its own encoder, since jouled's feedback cannot steer a ramp.
// A new origin (power stage off, or a homing) restarts the energy account and, unless a homing
// set it, leaves the position to be confirmed.
void AxisController::check_feedback() noexcept {
  const drives::Feedback& f = drive_.feedback();
  if (f.rejected != s_.rejected_seen) {
    const auto fresh = static_cast<std::uint32_t>(std::min<std::uint64_t>(f.rejected - s_.rejected_seen, UINT32_MAX));
    s_.rejected_seen = f.rejected;
    if (s_.phase != Phase::kHolding) s_.m.feedback_faults += fresh;
    Event e{};
    e.type = Event::Type::kFeedbackRejected;
    e.feedback_fault = f.last_fault;
    e.count = static_cast<std::uint32_t>(std::min<std::uint64_t>(f.rejected, UINT32_MAX));
    emit(e);
  }
  if (f.garbage_states != s_.garbage_seen) {
    s_.garbage_seen = f.garbage_states;
    Event e{};
    e.type = Event::Type::kGarbageState;
    e.state = drive_.trust().garbage_state();
    e.count = static_cast<std::uint32_t>(std::min<std::uint64_t>(f.garbage_states, UINT32_MAX));
    emit(e);
  }
  if (f.second_source != s_.second_source_seen) {
    s_.second_source_seen = f.second_source;
    if (!s_.two_sources) {
      s_.two_sources = true;  // until a fault reset: neither source is followed
      Event e{};
      e.type = Event::Type::kTwoSources;
      e.cob_id = static_cast<std::uint16_t>(canopen::cob::tpdo(1, s_.setup.node));
      emit(e);
      fault(Reason::kTwoSources, 0);
    }
  }
  if (f.enabled_jumps != s_.enabled_jumps_seen) {
    const bool first = drive_.reaction() == drives::Reaction::kNone;
    s_.enabled_jumps_seen = f.enabled_jumps;
    if (first) {  // one report a fault: the rest are the same jump seen again
      Event e{};
      e.type = Event::Type::kEnabledJump;
      e.measurement.start_position_rad = s_.setup.units.position_from_drive(drive_.trust().jump_from());
      e.measurement.final_position_rad = s_.setup.units.position_from_drive(drive_.trust().jump_to());
      emit(e);
      fault(Reason::kPositionJump, 0);
    }
  }
  if (f.losses != s_.losses_seen) {
    s_.losses_seen = f.losses;
    Event e{};
    e.type = Event::Type::kFeedbackLost;
    e.count = drive_.lost_age_periods();
    e.measurement.elapsed_s = static_cast<double>(e.count) * dt();
    e.measurement.final_position_rad = f.position_rad;
    emit(e);
    // A drive jouled drives (the drive layer quick-stops it): a fault; one left disabled: a report.
    if (drive_.reaction() != drives::Reaction::kNone || s_.phase != Phase::kHolding) fault(Reason::kFeedbackLost, 0);
  }
  if (f.position_jumps != s_.jumps_seen) {
    s_.jumps_seen = f.position_jumps;
    s_.meter.restart();
    // The power stage was off (or the drive homes): the drive counts from a new origin. A
    // homing's is what it is for; any other must be confirmed before the next move.
    if (s_.phase != Phase::kHoming) {
      report_position_jump();
      s_.position_unverified = true;
    }
    if (s_.phase != Phase::kHolding && s_.phase != Phase::kHoming) finish_move(MoveResult::kFault, Reason::kFeedback);
  }
  // The first sample after a boot-up: where the drive now says it is, against where it was.
  if (s_.boot_report && f.fresh_tpdos > 0) {
    s_.boot_report = false;
    if (std::abs(f.position_rad - s_.last_good_rad) > s_.setup.position_tolerance_rad) report_position_jump();
  }
  if (f.fresh_tpdos > 0) s_.last_good_rad = f.position_rad;
}

void AxisController::report_position_jump() noexcept {
  Event e{};
  e.type = Event::Type::kPositionJump;
  e.measurement.start_position_rad = s_.last_good_rad;
  e.measurement.final_position_rad = drive_.feedback().position_rad;
  emit(e);
}

// jouled commanded Quick Stop: the drive brakes on its own. It rests once it has left Operation
// Enabled (option codes 1-4 end in Switch On Disabled, 5-8 hold in Quick Stop Active) and its
// trusted samples show no motion; then Disable Operation.
void AxisController::run_quick_stop() noexcept {
  const drives::Reaction r = drive_.reaction();
  if (r != s_.last_reaction && r == drives::Reaction::kRested) {
    Event e{};
    e.type = Event::Type::kQuickStopRested;
    emit(e);
  }
  s_.last_reaction = r;
  if (r != drives::Reaction::kQuickStop) return;
  ++s_.quick_stop_cycles;
  const drives::Feedback& f = drive_.feedback();
  const bool fresh = drive_.trusted() && s_.cycles_since_sample == 0 && !s_.two_sources;
  const bool off = f.state == drives::State::kSwitchOnDisabled || f.state == drives::State::kReadyToSwitchOn ||
                   f.state == drives::State::kSwitchedOn || fault_state(f.state);
  const bool still =
      drive_.trust().has_step() && std::abs(s_.setup.units.position_from_drive(drive_.trust().last_step()) -
                                            s_.setup.units.position_from_drive(0)) <= s_.setup.position_tolerance_rad;
  const bool resting = fresh && (off || (f.state == drives::State::kQuickStopActive && still));
  s_.rest_samples = resting ? s_.rest_samples + 1 : 0;
  // Without feedback to tell, the longest a quick stop can take: from the velocity limit at the
  // quick stop deceleration, with half again and half a second to spare (3 s when either is unknown).
  const double v = s_.setup.motion.has_velocity() ? s_.setup.motion.velocity : 0.0;
  const double q = s_.setup.quick_stop_deceleration_rad_s2;
  const double longest_s = v > 0.0 && q > 0.0 ? 1.5 * v / q + 0.5 : 3.0;
  if (s_.rest_samples >= kQuickStopRestSamples || static_cast<double>(s_.quick_stop_cycles) * dt() > longest_s)
    drive_.quick_stop_rested();
}

void AxisController::integrate_energy(std::uint64_t syncs) noexcept {
  const drives::Feedback& f = drive_.feedback();
  if (f.tpdos == s_.last_tpdos) return;
  s_.last_tpdos = f.tpdos;
  // The SYNC this sample answers. A drive answers its SYNCs in order, one TPDO each: one it still
  // owes beyond what it owes for good is answered late (a burst after a starved moment, an
  // adapter's batching), and each late answer is one period. What it owes for good (the fewest
  // it owed over the last samples) is an answer that never came: a gap the next sample covers,
  // its bound growing with the gap.
  const unsigned owed = drive_.unanswered_syncs();
  s_.owed_low = std::min(s_.owed_low, owed);
  if (++s_.owed_samples >= kOwedWindow) {
    s_.owed_floor = s_.owed_low;
    s_.owed_low = UINT_MAX;
    s_.owed_samples = 0;
  }
  const std::uint64_t late = std::min<std::uint64_t>(owed - std::min(owed, s_.owed_floor), syncs);
  const std::uint64_t answered = syncs - late;
  const auto periods = static_cast<unsigned>(
      answered > s_.sample_sync ? std::clamp<std::uint64_t>(answered - s_.sample_sync, 1, 1000) : 1);
  s_.sample_sync = std::max(answered, s_.sample_sync + 1);
  const profiles::Motor& m = s_.setup.motor;
  if (s_.setup.current_feedback == drives::CurrentFeedback::kNone) {  // nothing to measure with
    if (s_.phase != Phase::kHolding) s_.m.energy_measured = false;
    return;
  }
  double i = f.current_a;
  if (!std::isfinite(i)) i = m.torque_constant_nm_a > 0 ? f.torque_nm / m.torque_constant_nm_a : 0.0;
  const double mean =
      s_.setup.current_mean && f.mean_tpdos == f.tpdos ? f.current_mean_a : std::numeric_limits<double>::quiet_NaN();
  // Without the mean, the current inside the interval may leave the line between its samples by
  // the inertial current of the setpoints' acceleration change around it.
  const auto [lo, hi] = std::minmax_element(s_.acc_history.begin(), s_.acc_history.end());
  const double hidden =
      m.torque_constant_nm_a > 0.0 ? m.inertia_kg_m2 * m.gear_ratio * (*hi - *lo) / m.torque_constant_nm_a : 0.0;
  const EnergySums e = s_.meter.sample(f.position_increments, i, mean, periods, hidden);
  s_.total.add(e);
  s_.mechanical_returned_j += std::max(0.0, -e.mechanical_j);
  s_.electrical_returned_j += std::max(0.0, -e.electrical_j);
  s_.supply.electrical_j += e.electrical_j;
  s_.supply.uncertainty_j += e.electrical_uncertainty_j;
  if (s_.phase == Phase::kHolding) return;
  s_.m.add(e);
  s_.m.peak_current_a = std::max(s_.m.peak_current_a, std::abs(i));
}

}  // namespace joule::daemon
