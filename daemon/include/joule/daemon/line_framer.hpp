// SPDX-License-Identifier: Apache-2.0
#pragma once
// The control socket's framing: bytes as they arrive, in chunks of any size, cut into lines at
// '\n' (a '\r' before it is dropped). A line longer than the limit is reported once and
// discarded to its end; the next line is read normally. No allocation beyond the limit.

#include <cstddef>
#include <string>
#include <string_view>

namespace joule::daemon {

class LineFramer {
 public:
  explicit LineFramer(std::size_t max_line) : max_(max_line) {}

  // Calls on_line(std::string_view) for each complete line and on_oversized() for each line
  // over the limit. Either returns false to stop (the client is gone): feed then returns false.
  template <typename OnLine, typename OnOversized>
  bool feed(std::string_view data, OnLine&& on_line, OnOversized&& on_oversized) {
    while (!data.empty()) {
      const auto nl = data.find('\n');
      if (discarding_) {
        if (nl == std::string_view::npos) return true;
        discarding_ = false;
        data.remove_prefix(nl + 1);
        continue;
      }
      if (nl == std::string_view::npos) {
        if (in_.size() + data.size() > max_) {
          in_.clear();
          discarding_ = true;
          return on_oversized();
        }
        in_.append(data);
        return true;
      }
      const std::string_view piece = data.substr(0, nl);
      data.remove_prefix(nl + 1);
      if (in_.size() + piece.size() > max_) {
        in_.clear();
        if (!on_oversized()) return false;
        continue;
      }
      in_.append(piece);
      std::string line;
      line.swap(in_);
      if (!line.empty() && line.back() == '\r') line.pop_back();
      if (!on_line(std::string_view(line))) return false;
    }
    return true;
  }
  std::size_t buffered() const noexcept { return in_.size(); }
  bool discarding() const noexcept { return discarding_; }

 private:
  std::size_t max_;
  std::string in_;
  bool discarding_ = false;
};

}  // namespace joule::daemon
