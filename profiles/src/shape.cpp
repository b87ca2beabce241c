// SPDX-License-Identifier: Apache-2.0
#include "joule/profiles/shape.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include "arc.hpp"

namespace joule::profiles {

ShapeMetrics measure_shape(std::span<const Piece> shape) noexcept {
  ShapeMetrics s;
  double p = 0.0, v = 0.0, a_prev = 0.0;
  bool steps = false;
  for (const Piece& piece : shape) {
    const double d = piece.duration;
    if (d <= 0.0) continue;
    const double a = piece.acceleration, j = piece.jerk;
    if (std::abs(a - a_prev) > 1e-9 * (std::abs(a) + std::abs(a_prev) + 1.0)) steps = true;
    if (piece.rate > 0.0) {
      const detail::Arc arc(piece.rate, d, v, a, piece.end_acceleration);
      const detail::ArcState end = arc.at(d);
      s.m += arc.acceleration_squared();
      s.w += arc.velocity_squared();
      s.peak_acceleration = std::max({s.peak_acceleration, std::abs(a), std::abs(end.acceleration)});
      s.peak_velocity = std::max({s.peak_velocity, std::abs(v), std::abs(end.velocity)});
      s.peak_jerk = std::max({s.peak_jerk, std::abs(arc.at(0.0).jerk), std::abs(end.jerk)});
      p += end.position;
      v = end.velocity;
      a_prev = end.acceleration;
      continue;
    }
    const double d2 = d * d, d3 = d2 * d, d4 = d3 * d, d5 = d4 * d;
    s.m += a * a * d + a * j * d2 + j * j * d3 / 3.0;
    s.w += v * v * d + v * a * d2 + (a * a + v * j) * d3 / 3.0 + a * j * d4 / 4.0 + j * j * d5 / 20.0;
    const double a_end = a + j * d;
    const double v_end = v + a * d + j * d2 / 2.0;
    s.peak_acceleration = std::max({s.peak_acceleration, std::abs(a), std::abs(a_end)});
    s.peak_velocity = std::max({s.peak_velocity, std::abs(v), std::abs(v_end)});
    if (j != 0.0) {
      const double tau = -a / j;
      if (tau > 0.0 && tau < d)
        s.peak_velocity = std::max(s.peak_velocity, std::abs(v + a * tau + j * tau * tau / 2.0));
      s.peak_jerk = std::max(s.peak_jerk, std::abs(j));
    }
    p += v * d + a * d2 / 2.0 + j * d3 / 6.0;
    v = v_end;
    a_prev = a_end;
  }
  if (std::abs(a_prev) > 1e-9 * (std::abs(a_prev) + 1.0)) steps = true;
  if (steps) s.peak_jerk = std::numeric_limits<double>::infinity();
  s.end_position = p;
  s.end_velocity = v;
  return s;
}

std::size_t append_mirror(std::span<const Piece> accel, std::array<Piece, kMaxSegments>& out,
                          std::size_t count) noexcept {
  for (auto it = accel.rbegin(); it != accel.rend() && count < out.size(); ++it) {
    if (it->duration <= 0.0) continue;
    if (it->rate > 0.0) {
      out[count++] = {it->duration, -it->end_acceleration, 0.0, it->rate, -it->acceleration};
    } else {
      out[count++] = {it->duration, -(it->acceleration + it->jerk * it->duration), it->jerk};
    }
  }
  return count;
}

}  // namespace joule::profiles
