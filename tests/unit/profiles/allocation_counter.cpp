// SPDX-License-Identifier: Apache-2.0
// Replaces global operator new to count allocations; kept in its own translation unit so that
// the compiler never sees a delete inlined against a new it did not write.
#include "allocation_counter.hpp"

#include <atomic>
#include <cstdlib>
#include <new>

namespace {
std::atomic<long> g_allocations{0};
}  // namespace

namespace joule::testing {
long allocations() noexcept { return g_allocations.load(std::memory_order_relaxed); }
}  // namespace joule::testing

void* operator new(std::size_t n) {
  g_allocations.fetch_add(1, std::memory_order_relaxed);
  if (void* p = std::malloc(n ? n : 1)) return p;
  throw std::bad_alloc();
}
void operator delete(void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }
