// SPDX-License-Identifier: Apache-2.0
// AxisController's homing part: the drive homes itself (mode 6), the axis gives it the edge of
// bit 4 and watches its statusword (axis_controller.hpp).

#include <chrono>

#include "joule/daemon/axis_controller.hpp"

namespace joule::daemon {

void AxisController::start_homing(bool shutting_down) noexcept {
  const Reason r = not_ready(Activity::kHoming, shutting_down);
  if (r != Reason::kNone) {
    Event e{};
    e.type = Event::Type::kHomingRefused;
    e.reason = r;
    emit(e);
    return;
  }
  s_.phase = Phase::kHoming;
  s_.homing_step = HomingStep::kEdge;
  s_.homing_progress = false;
  s_.homing_ending_cycles = 0;
  s_.homed = false;  // the drive is about to set a new origin
  s_.move_cycle = 0;
  s_.move_id = 0;
  s_.pending_result = MoveResult::kCompleted;
  s_.pending_reason = Reason::kNone;
  s_.m = MoveMeasurement{};
  s_.m.energy_measured = s_.setup.current_feedback != drives::CurrentFeedback::kNone;
  s_.m.start_position_rad = drive_.feedback().position_rad;
}

void AxisController::home_done(bool ok) noexcept {
  if (s_.phase != Phase::kHoming || s_.homing_step != HomingStep::kDone) return;
  s_.phase = Phase::kHolding;
  drive_.set_homing(false, false);  // the hold is captured from the next sample
  s_.was_controllable = false;      // and the reference restarts there
  if (!ok) s_.homed = false;
}

// The drive homes itself (mode 6); the cycle gives it the edge of bit 4, watches the statusword
// and gives up after the timeout. A drive's statusword before it has seen the edge can still show
// the end of an earlier homing: an end counts once the drive has shown it is homing, or from the
// third sample after the edge (the first sample taken after it is the second).
void AxisController::run_homing(bool shutting_down) noexcept {
  const drives::Feedback& f = drive_.feedback();
  s_.ref_position = f.position_rad;  // no reference of jouled's: the drive moves itself
  s_.ref_velocity = s_.ref_acceleration = 0.0;
  s_.ref_history.fill(s_.ref_position);
  ++s_.move_cycle;
  const drives::HomingStatus status = drives::decode_homing(f.statusword);
  using Step = HomingStep;
  const Step entry = s_.homing_step;
  switch (s_.homing_step) {
    case Step::kEdge:  // one cycle with bit 4 low, for the edge
      s_.homing_step = Step::kRunning;
      s_.homing_edge_tpdos = f.tpdos + 1;
      break;
    case Step::kRunning: {
      const bool after_edge = f.tpdos >= s_.homing_edge_tpdos + 3;
      if (f.tpdos > s_.homing_edge_tpdos &&
          (status == drives::HomingStatus::kInProgress || status == drives::HomingStatus::kAttainedMoving))
        s_.homing_progress = true;
      const bool believed = s_.homing_progress || after_edge;
      const auto timeout =
          static_cast<std::uint64_t>(std::chrono::duration<double>(s_.setup.homing_timeout).count() / dt());
      if (believed && status == drives::HomingStatus::kCompleted) {
        end_homing(MoveResult::kCompleted, Reason::kNone);
      } else if (believed && (status == drives::HomingStatus::kError || status == drives::HomingStatus::kErrorMoving)) {
        stop(MoveResult::kFault, Reason::kHomingError);  // and wait until it rests
      } else if (s_.move_cycle > timeout) {
        stop(MoveResult::kFault, Reason::kHomingTimeout);
      }
      break;
    }
    case Step::kEnding: {  // bit 4 low: the drive stops its homing
      ++s_.homing_ending_cycles;
      const bool at_rest = (f.statusword & drives::statusword::kTargetReached) != 0 && s_.homing_ending_cycles >= 3;
      const auto limit = static_cast<std::uint64_t>(2.0 / dt()) + 3;
      if (at_rest || s_.homing_ending_cycles > limit) end_homing(s_.pending_result, s_.pending_reason);
      break;
    }
    case Step::kDone:
      if (shutting_down) {  // the worker may not switch the mode back: jouled disables it as it is
        s_.phase = Phase::kHolding;
        drive_.set_homing(false, false);
        s_.was_controllable = false;
        return;
      }
      break;
  }
  // Bit 4 is high from the cycle after the edge until the homing has ended.
  drive_.set_homing(true, entry == Step::kRunning && s_.homing_step != Step::kDone);
}

void AxisController::end_homing(MoveResult result, Reason reason) noexcept {
  s_.homing_step = HomingStep::kDone;
  drive_.set_homing(true, false);
  const drives::Feedback& f = drive_.feedback();
  if (result == MoveResult::kCompleted) {
    s_.homed = true;
    s_.position_unverified = false;  // the homing gave it a reference
  }
  s_.m.final_position_rad = f.position_rad;
  s_.m.elapsed_s = static_cast<double>(s_.move_cycle) * dt();
  Event e{};
  e.type = Event::Type::kHomingFinished;
  e.result = result;
  e.reason = reason;
  e.statusword = f.statusword;
  e.measurement = s_.m;
  emit(e);
}

}  // namespace joule::daemon
