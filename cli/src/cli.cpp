// SPDX-License-Identifier: Apache-2.0
#include "joule/cli/cli.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <numeric>

namespace joule::cli {
namespace {

std::size_t edit_distance(std::string_view a, std::string_view b) {
  std::vector<std::size_t> row(b.size() + 1);
  std::iota(row.begin(), row.end(), std::size_t{0});
  for (std::size_t i = 1; i <= a.size(); ++i) {
    std::size_t diagonal = row[0];
    row[0] = i;
    for (std::size_t j = 1; j <= b.size(); ++j) {
      const std::size_t up = row[j];
      const bool swap = i > 1 && j > 1 && a[i - 1] == b[j - 2] && a[i - 2] == b[j - 1];
      row[j] = std::min({row[j] + 1, row[j - 1] + 1, diagonal + (a[i - 1] == b[j - 1] ? 0 : 1)});
      if (swap) row[j] = std::min(row[j], diagonal);  // a transposition ("mvoe") costs one edit
      diagonal = up;
    }
  }
  return row[b.size()];
}

std::vector<std::string> command_names(const CLI::App& app) {
  std::vector<std::string> names;
  for (const CLI::App* s : app.get_subcommands([](const CLI::App*) { return true; })) names.push_back(s->get_name());
  return names;
}

// The first word of the command line that no command or option knows: a word where `at` expects
// a command, or an option none of the commands found so far has. Options' values are skipped.
struct Stray {
  std::string word;
  const CLI::App* at = nullptr;
  bool option = false;
};

bool has_commands(const CLI::App& app) {
  return !app.get_subcommands([](const CLI::App*) { return true; }).empty();
}

std::optional<Stray> stray_word(const CLI::App& top, int argc, const char* const* argv) {
  const CLI::App* app = &top;
  for (int i = 1; i < argc; ++i) {
    const std::string word = argv[i];
    if (word == "--") return std::nullopt;
    if (word.size() > 1 && word[0] == '-') {
      const std::string name = word.substr(0, word.find('='));
      const CLI::Option* opt = nullptr;
      for (const CLI::App* a = app; a != nullptr && opt == nullptr; a = a->get_parent()) {
        opt = a->get_option_no_throw(name);
      }
      if (opt == nullptr) return Stray{name, app, true};
      const bool joined = name.size() != word.size() || (word.rfind("--", 0) != 0 && word.size() > 2);
      if (opt->get_type_size() != 0 && !joined) ++i;  // its value is the next word
      continue;
    }
    if (!has_commands(*app)) continue;  // a positional argument
    const CLI::App* sub = nullptr;
    try {
      sub = app->get_subcommand(word);
    } catch (const CLI::OptionNotFound&) {
      sub = nullptr;
    }
    if (sub == nullptr) return Stray{word, app, false};
    app = sub;
  }
  return std::nullopt;
}

}  // namespace

std::string_view version() noexcept { return JOULE_VERSION; }

void add_version(CLI::App& app, std::string_view tool) {
  app.set_version_flag("--version", std::string(tool) + " " + std::string(version()), "print the version and exit");
}

CLI::Validator positive(std::string unit) {
  return CLI::Validator(
      [unit](std::string& text) -> std::string {
        std::size_t end = 0;
        double v = 0.0;
        try {
          v = std::stod(text, &end);
        } catch (const std::exception&) {
          end = 0;
        }
        if (end != text.size() || text.empty()) return "'" + text + "' is not a number";
        if (!std::isfinite(v) || v <= 0.0) return text + " is not above 0 " + unit;
        return {};
      },
      "> 0 " + unit);
}

std::string nearest(std::string_view word, const std::vector<std::string>& names) {
  std::string best;
  std::size_t best_distance = 3;
  for (const std::string& n : names) {
    const std::size_t d = edit_distance(word, n);
    if (d < best_distance || (d == best_distance && !best.empty() && n < best)) {
      best_distance = d;
      best = n;
    }
  }
  return best_distance <= 2 ? best : std::string();
}

std::string usage_message(const CLI::App& app, const CLI::ParseError& error, int argc, const char* const* argv) {
  if (const std::optional<Stray> stray = stray_word(app, argc, argv)) {
    if (stray->option) {
      std::vector<std::string> options;
      for (const CLI::App* a = stray->at; a != nullptr; a = a->get_parent()) {
        for (const CLI::Option* o : a->get_options()) {
          for (const std::string& n : o->get_lnames()) options.push_back("--" + n);
        }
      }
      const std::string guess = stray->word.rfind("--", 0) == 0 ? nearest(stray->word, options) : std::string();
      return "unknown option '" + stray->word + "'" + (guess.empty() ? "" : "; did you mean '" + guess + "'?");
    }
    const std::vector<std::string> names = command_names(*stray->at);
    const std::string guess = nearest(stray->word, names);
    const std::string m = "unknown command '" + stray->word + "'";
    if (!guess.empty()) return m + "; did you mean '" + guess + "'?";
    std::string all;
    for (const std::string& n : names) all += (all.empty() ? "" : ", ") + n;
    return m + " (the commands: " + all + ")";
  }
  std::string m = error.what();
  if (!m.empty() && m.back() == '\n') m.pop_back();
  return m;
}

std::optional<int> parse(CLI::App& app, int argc, const char* const* argv, std::string_view tool) {
  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForAllHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForVersion& e) {
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    std::fprintf(stderr, "%.*s: %s; see %.*s --help\n", static_cast<int>(tool.size()), tool.data(),
                 usage_message(app, e, argc, argv).c_str(), static_cast<int>(tool.size()), tool.data());
    return kUsageError;
  }
  return std::nullopt;
}

}  // namespace joule::cli
