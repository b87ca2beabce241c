// SPDX-License-Identifier: Apache-2.0
#include "joule/daemon/trace_writer.hpp"

#include <array>
#include <string>
#include <system_error>

#include "joule/canopen/candump_log.hpp"

namespace joule::daemon {

void TraceWriter::open() {
  if (config_.log.trace_csv) {
    csv_ = LogFile(config_.log.directory + "/trace.csv", trace_csv_header());
    csv_.open();
  }
  if (config_.log.trace_candump) {
    candump_ = LogFile(config_.log.directory + "/bus.log");
    candump_.open();
  }
}

void TraceWriter::drain(const std::function<bool(TraceSample&)>& next,
                        const std::function<void(const TraceSample&)>& sample,
                        std::span<canopen::Bus* const> trace_sockets) {
  TraceSample t;
  std::string lines;
  for (std::size_t n = 0; n < kSamplesPerPass && next(t); ++n) {
    sample(t);
    if (!csv_.is_open()) continue;
    if (!lines.empty()) lines += '\n';
    lines += trace_csv_row(t, config_.axes[t.axis].name);
  }
  if (!lines.empty()) (void)csv_.write(lines);  // a failure keeps the lines (LogFile holds them)
  std::array<canopen::ReceivedFrame, 64> batch;
  lines.clear();
  std::error_code ec;
  for (std::size_t b = 0; b < trace_sockets.size(); ++b) {
    if (trace_sockets[b] == nullptr) continue;
    for (std::size_t total = 0; total < kFramesPerPass;) {
      const std::size_t got = trace_sockets[b]->receive_batch(batch, ec);
      for (std::size_t k = 0; k < got; ++k) {
        canopen::LogEntry e;
        e.timestamp = batch[k].timestamp;
        e.interface = config_.buses[b].interface;
        e.frame = batch[k].frame;
        if (!lines.empty()) lines += '\n';
        lines += canopen::format_log_line(e);
      }
      total += got;
      if (got < batch.size()) break;
    }
  }
  if (!lines.empty()) (void)candump_.write(lines);
}

void TraceWriter::reopen() {
  if (csv_.is_open()) csv_.reopen();
  if (candump_.is_open()) candump_.reopen();
}

void TraceWriter::close() {
  csv_.close();
  candump_.close();
}

}  // namespace joule::daemon
