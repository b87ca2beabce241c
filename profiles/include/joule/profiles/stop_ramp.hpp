// SPDX-License-Identifier: Apache-2.0
#pragma once
// jouled's own stop ramp (a stop command, a fault where the feedback is trusted): from any
// reference state, brake to rest with the acceleration following -sign(v)·min(A, sqrt(2J|v|)),
// so that it reaches zero with the velocity and changes by at most J·h per period. One period
// at a time, for the real-time cycle: no allocation, no throw.

namespace joule::profiles {

struct RampState {
  double position = 0.0;
  double velocity = 0.0;
  double acceleration = 0.0;
  bool at_rest() const noexcept { return velocity == 0.0 && acceleration == 0.0; }
};

// The state one period `h` later. `deceleration` > 0; `jerk` > 0 or infinite (no jerk limit).
RampState stop_ramp_step(const RampState& s, double deceleration, double jerk, double h) noexcept;

// Where that ramp comes to rest, relative to s.position, in continuous time: the time-optimal
// brake under `deceleration` and `jerk` (the acceleration to −min(D, …) at J, held, back to zero
// with the velocity), which is also what a drive's jerk-limited ramp brakes with (CiA 402 profile
// position, 0x6086 = 3). A deceleration too strong to take off before rest ends it at rest there.
double stop_ramp_distance(const RampState& s, double deceleration, double jerk) noexcept;

}  // namespace joule::profiles
