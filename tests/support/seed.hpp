// SPDX-License-Identifier: Apache-2.0
#pragma once
// Seeded randomness for tests: the seed is printed so that any failure can be replayed with
// JOULE_TEST_SEED=<seed>.

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <random>
#include <string>

namespace joule::testing {

inline std::uint64_t test_seed(const char* test_name) {
  std::uint64_t seed = 20261214;
  if (const char* env = std::getenv("JOULE_TEST_SEED")) seed = std::strtoull(env, nullptr, 10);
  std::printf("%s: seed %llu (set JOULE_TEST_SEED to replay)\n", test_name, static_cast<unsigned long long>(seed));
  return seed;
}

inline double uniform(std::mt19937_64& rng, double lo, double hi) {
  return std::uniform_real_distribution<double>(lo, hi)(rng);
}

// Log-uniform, for quantities that span decades (limits, durations).
inline double log_uniform(std::mt19937_64& rng, double lo, double hi) {
  return std::exp(uniform(rng, std::log(lo), std::log(hi)));
}

}  // namespace joule::testing
