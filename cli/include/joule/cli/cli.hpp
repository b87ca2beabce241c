// SPDX-License-Identifier: Apache-2.0
#pragma once
// What joule's command-line tools share: `--version` ("joulectl 0.1.0"), and a parse whose usage
// errors say what was wrong on one line ("joulectl: unknown command 'mvoe'; did you mean 'move'?")
// and exit 2, as the tools' manuals say; --help and --version exit 0.

#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include <CLI/CLI.hpp>

namespace joule::cli {

inline constexpr int kUsageError = 2;

// The project's version ("0.1.0").
std::string_view version() noexcept;
// `--version` on `app`, printing "TOOL VERSION".
void add_version(CLI::App& app, std::string_view tool);
// Parses the command line. Empty: go on; else the exit status (0 after --help or --version,
// kUsageError after a usage error, printed to stderr as "TOOL: what; see TOOL --help").
std::optional<int> parse(CLI::App& app, int argc, const char* const* argv, std::string_view tool);
// A check for an option that must be a finite number above 0 ("--duration: 0 is not above 0 s").
CLI::Validator positive(std::string unit);
// The name among `names` nearest to `word`, within two edits (empty: none is).
std::string nearest(std::string_view word, const std::vector<std::string>& names);
// A usage error's line without the tool's name: for a word where a command was due, "unknown
// command 'W'; did you mean 'C'?" (or the commands there are); else CLI11's message.
std::string usage_message(const CLI::App& app, const CLI::ParseError& error, int argc, const char* const* argv);

}  // namespace joule::cli
