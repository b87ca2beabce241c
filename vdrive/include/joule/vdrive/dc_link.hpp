// SPDX-License-Identifier: Apache-2.0
#pragma once
// joule-vdrive's DC link: drives that share one supply (a battery). Each servo step every drive on
// the link adds its motor's electrical energy (r i² + K i ω over the step) to the step's slot on
// the steady clock's grid; once every drive has passed a slot, the slot's sum is what the bus
// carried: drawn from the supply at the motoring efficiency when positive; when negative, braking
// that the other drives did not take, back into the supply at the regeneration efficiency or,
// with a brake resistor, burnt. The truth of a shared supply (0x2006), at the servo's resolution.
//
// Drives on several simulated buses (threads) share a link by name (named()): it locks.

#include <array>
#include <chrono>
#include <cstdint>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

namespace joule::vdrive {

struct DcLinkTotals {
  double battery_j = 0.0;   // drawn / η_m − returned
  double drawn_j = 0.0;     // Σ max(ΣE, 0) over the slots
  double returned_j = 0.0;  // η_r Σ max(−ΣE, 0) (none with a brake resistor)
  double burnt_j = 0.0;     // Σ max(−ΣE, 0) with a brake resistor
};

class DcLink {
 public:
  using TimePoint = std::chrono::steady_clock::time_point;

  explicit DcLink(std::string name, double servo_rate_hz = 16000.0);
  // The process's link of this name, made on first use (jouled's simulated buses share it).
  static std::shared_ptr<DcLink> named(const std::string& name);

  // A drive joins: its member index.
  std::size_t join();
  // Member `member`'s electrical energy over the servo step that ends at `at`.
  void add(std::size_t member, TimePoint at, double energy_j);

  // Settled so far (every member past the slot, or a member silent for a second left out).
  DcLinkTotals totals();
  void set_regen_efficiency(double e);
  void set_motoring_efficiency(double e);
  void set_brake_resistor(bool on);
  double regen_efficiency();
  double motoring_efficiency();
  bool brake_resistor();
  std::size_t members();
  const std::string& name() const noexcept { return name_; }

 private:
  static constexpr std::int64_t kSlots = 1 << 15;  // two seconds at 16 kHz
  std::int64_t slot_of(TimePoint at) const noexcept;
  void settle_locked(std::int64_t through);
  void settle_ready_locked();

  std::string name_;
  std::int64_t step_ns_;
  std::mutex mutex_;
  std::vector<double> slots_;
  std::vector<std::int64_t> latest_;  // per member: the last slot it added to (−1: none yet)
  std::int64_t settled_ = -1;         // every slot up to here is in the totals
  std::int64_t newest_ = -1;
  DcLinkTotals totals_{};
  double regen_ = 1.0, motoring_ = 1.0;
  bool brake_resistor_ = false;
};

}  // namespace joule::vdrive
