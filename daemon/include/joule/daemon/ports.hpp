// SPDX-License-Identifier: Apache-2.0
#pragma once
// The small interfaces through which the daemon's components (brakes, homing, moves, ...) reach
// the cycle, the drives' SDO servers and the log, so that each is tested on its own against a
// fake: a command sink to the cycle, the status it publishes, an SDO writer with typed
// completions, and a logger. Worker thread only.

#include <cstddef>
#include <cstdint>
#include <string>

#include "joule/canopen/data_type.hpp"
#include "joule/daemon/cycle_messages.hpp"
#include "joule/daemon/journal.hpp"

namespace joule::daemon {

// Commands to the cycle (every bus's: Machine). False: its queue is full, nothing was sent.
class CommandSink {
 public:
  virtual ~CommandSink() = default;
  [[nodiscard]] virtual bool submit(const Command& command) noexcept = 0;
};

// The cycle's last published status, every axis in configuration order.
class StatusView {
 public:
  virtual ~StatusView() = default;
  virtual const Status& status() noexcept = 0;
};

// Which axes' samples the cycle queues for the worker, every SYNC (0: none).
class SampleControl {
 public:
  virtual ~SampleControl() = default;
  virtual void sample_axes(AxisMask axes) noexcept = 0;
};

// One SDO download to an axis's drive, and how it ended. `tag` is the component's own.
struct SdoWrite {
  std::size_t axis = 0;
  std::uint16_t index = 0;
  std::uint8_t sub = 0;
  canopen::DataType type = canopen::DataType::kUnsigned32;
  std::int64_t value = 0;
  std::uint32_t tag = 0;
};
struct SdoCompletion {
  SdoWrite write;
  bool ok = false;
  std::string error;             // why not (an abort code and its meaning, a timeout)
  std::uint32_t abort_code = 0;  // the drive's SDO abort code, where it aborted (0: none, or a timeout)
};

// Queues SDO downloads to the drives; each completion comes back to whoever asked (see the
// component's `written`). False: the node's queue is full (nothing was queued).
class SdoWriter {
 public:
  virtual ~SdoWriter() = default;
  [[nodiscard]] virtual bool write(const SdoWrite& write) = 0;
};

// jouled's log (the journal, or stderr); `axis` names the axis and its node in the entry's fields.
class Logger {
 public:
  static constexpr std::size_t kNoAxis = ~std::size_t{0};
  virtual ~Logger() = default;
  virtual void log(Priority priority, const std::string& message, std::size_t axis = kNoAxis) = 0;
  virtual void log(Priority priority, const std::string& message, const LogFields& fields) = 0;
  // A line of a kind that may repeat fast: at most a burst per window per `key`.
  virtual void limited(Priority priority, const std::string& key, const std::string& message,
                       const LogFields& fields = {}) = 0;
};

}  // namespace joule::daemon
