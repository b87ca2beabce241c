// SPDX-License-Identifier: Apache-2.0
#include "joule/daemon/preflight.hpp"

#include <grp.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <filesystem>

namespace joule::daemon {
namespace {

namespace fs = std::filesystem;

// Empty when `dir` is a writable directory, or can be made (its nearest existing parent is one).
std::string directory_problem(const std::string& what, const fs::path& dir) {
  std::error_code ec;
  fs::path p = dir;
  while (!p.empty() && !fs::exists(p, ec)) {
    if (p == p.parent_path()) break;
    p = p.parent_path();
  }
  if (p.empty()) p = ".";
  if (!fs::is_directory(p, ec)) return what + " " + dir.string() + ": " + p.string() + " is not a directory";
  if (::access(p.c_str(), W_OK | X_OK) != 0) {
    const std::string why = std::strerror(errno);
    if (p == dir) return what + " " + dir.string() + " is not writable: " + why;
    return what + " " + dir.string() + " does not exist and cannot be made in " + p.string() + ": " + why;
  }
  return {};
}

}  // namespace

std::vector<std::string> startup_problems(const config::Config& config) {
  std::vector<std::string> problems;
  const auto add = [&problems](std::string p) {
    if (!p.empty()) problems.push_back(std::move(p));
  };
  add(directory_problem("log.directory", config.log.directory));
  add(directory_problem("control.socket's directory", fs::path(config.control.socket).parent_path()));
  if (!config.control.group.empty() && ::getgrnam(config.control.group.c_str()) == nullptr) {
    add("control.group '" + config.control.group +
        "' does not exist: create it (the package's systemd-sysusers makes 'joule') or change control.group");
  }
  add(metrics_directory_problem(config));
  return problems;
}

std::string metrics_directory_problem(const config::Config& config) {
  if (config.metrics.textfile.empty()) return {};
  const fs::path dir = fs::path(config.metrics.textfile).parent_path();
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) {
    return "metrics.textfile " + config.metrics.textfile + ": " + dir.string() + " does not exist (" +
           std::strerror(ec ? ec.value() : ENOENT) +
           "; node-exporter's textfile directory, made by its package or by hand)";
  }
  if (::access(dir.c_str(), W_OK | X_OK) != 0) {
    return "metrics.textfile " + config.metrics.textfile + ": cannot write into " + dir.string() + ": " +
           std::strerror(errno) + " (let jouled's user write there, e.g. with group joule)";
  }
  return {};
}

}  // namespace joule::daemon
