// SPDX-License-Identifier: Apache-2.0
#pragma once
// The traces jouled keeps beside its moves (log.trace_csv, log.trace_candump): the cycle's samples
// as CSV rows, and every bus's frames as candump -L lines. Drained in bounded passes of the worker
// loop: a bus busier than the trace can be written (a slow disk, a slow CPU) must not keep the
// loop from signals and clients. What a trace socket cannot hold, the kernel drops; what the
// cycle's trace queue cannot, the cycle counts (trace_dropped).

#include <cstddef>
#include <functional>
#include <span>

#include "joule/canopen/bus.hpp"
#include "joule/config/config.hpp"
#include "joule/daemon/cycle_messages.hpp"
#include "joule/daemon/logs.hpp"

namespace joule::daemon {

class TraceWriter {
 public:
  static constexpr std::size_t kSamplesPerPass = 4096;
  static constexpr std::size_t kFramesPerPass = 1024;  // per bus

  explicit TraceWriter(const config::Config& config) : config_(config) {}
  // The files the config asks for, in log.directory. Throws with the path when one cannot open.
  void open();
  // One pass: up to kSamplesPerPass samples from `next` (each handed to `sample` as well, traced or
  // not) and up to kFramesPerPass frames from each bus's trace socket (null: none).
  void drain(const std::function<bool(TraceSample&)>& next, const std::function<void(const TraceSample&)>& sample,
             std::span<canopen::Bus* const> trace_sockets);
  void reopen();  // SIGHUP: logrotate moved them
  void close();

 private:
  const config::Config& config_;
  LogFile csv_, candump_;
};

}  // namespace joule::daemon
