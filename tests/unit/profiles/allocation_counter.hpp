// SPDX-License-Identifier: Apache-2.0
#pragma once
// The test binary's heap allocations so far (global operator new is replaced to count them).

namespace joule::testing {
long allocations() noexcept;
}  // namespace joule::testing
