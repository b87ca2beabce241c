// SPDX-License-Identifier: Apache-2.0
#pragma once
// What start-up needs from this machine beyond a valid configuration, as `jouled --check` reports
// it before anything is started: log.directory and the control socket's directory writable, or
// creatable (their nearest existing parent writable: jouled makes them, as systemd's
// LogsDirectory= and RuntimeDirectory= do); control.group existing; metrics.textfile's directory
// existing and writable. Checked for the user that runs the check.

#include <string>
#include <vector>

#include "joule/config/config.hpp"

namespace joule::daemon {

// Each problem as a line that names the path or group, the reason and what to do; empty: none.
std::vector<std::string> startup_problems(const config::Config& config);
// metrics.textfile's directory (set: it exists and this user can write into it), or empty.
std::string metrics_directory_problem(const config::Config& config);

}  // namespace joule::daemon
