// SPDX-License-Identifier: Apache-2.0
#include "client.hpp"

#include <grp.h>
#include <poll.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/un.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cstdarg>
#include <cstdio>
#include <cstring>
#include <deque>
#include <fstream>
#include <stdexcept>

namespace joule::joulectl {
namespace {

using Json = nlohmann::json;

int connect_to(const std::string& path) {
  sockaddr_un a{};
  a.sun_family = AF_UNIX;
  if (path.size() >= sizeof a.sun_path) throw std::runtime_error("socket path too long: " + path);
  std::memcpy(a.sun_path, path.c_str(), path.size() + 1);
  const int fd = ::socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0);
  if (fd < 0 || ::connect(fd, reinterpret_cast<const sockaddr*>(&a), sizeof a) != 0) {
    const int err = errno;
    const std::string e = std::strerror(err);
    if (fd >= 0) ::close(fd);
    struct stat st {};
    if (err == EACCES && ::stat(path.c_str(), &st) == 0) {
      // The socket is there, and not for this user: not in its group (control.group).
      const struct group* g = ::getgrgid(st.st_gid);
      const std::string group = g != nullptr ? g->gr_name : std::to_string(st.st_gid);
      throw std::runtime_error("cannot reach jouled at " + path + " (" + e + "): the socket is for group '" + group +
                               "' (control.group); add yourself with: sudo usermod -aG " + group +
                               " $USER (then log in again)");
    }
    throw std::runtime_error("cannot reach jouled at " + path + " (" + e +
                             "): is it running (systemctl status jouled)? --socket or $JOULE_SOCKET name another; "
                             "--iface talks to the bus directly");
  }
  return fd;
}

#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wformat-nonliteral"  // the formats are the literals of this file
std::string num(const Json& v, const char* f = "%.4g") {
  if (!v.is_number()) return v.is_null() ? "-" : v.is_string() ? v.get<std::string>() : v.dump();
  char b[32];
  std::snprintf(b, sizeof b, f, v.get<double>());
  return b;
}
// A table row without its trailing blanks (an empty last column).
__attribute__((format(printf, 1, 2))) void row(const char* format, ...) {
  char line[1024];
  va_list args;
  va_start(args, format);
  std::vsnprintf(line, sizeof line, format, args);
  va_end(args);
  std::string text = line;
  while (!text.empty() && (text.back() == ' ' || text.back() == '\n')) text.pop_back();
  std::printf("%s\n", text.c_str());
}
#pragma GCC diagnostic pop

// One line per bus, one for the machine, then the axes: within 100 columns, and all of it with
// --wide (the reference and the statusword too).
void print_status(const Json& s, bool wide) {
  const Json& buses = s.contains("buses") && s["buses"].is_array() ? s["buses"] : Json::array({s});
  for (const Json& b : buses) {
    std::printf("bus %s (%s): %s, SYNC %s ms from %s, load %s %%, cycle %s\n", b.value("name", "-").c_str(),
                b.value("interface", "?").c_str(), b.value("bus", "?").c_str(), num(b["period_ms"]).c_str(),
                b.contains("sync") ? b["sync"].value("source", "?").c_str() : "?",
                b["bus_load"].is_number() ? num(Json(100.0 * b["bus_load"].get<double>()), "%.1f").c_str() : "-",
                num(b["cycle"], "%.0f").c_str());
  }
  unsigned enabled = 0, moving = 0, faults = 0, lost = 0, total = 0;
  for (const Json& a : s["axes"]) {
    ++total;
    enabled += a.value("enable", "") == "enabled" ? 1U : 0U;
    moving += a.value("phase", "holding") != "holding" ? 1U : 0U;
    faults += a.value("state", "").find("ault") != std::string::npos ? 1U : 0U;
    lost += a.value("lost", false) ? 1U : 0U;
  }
  std::printf("%u/%u axes enabled, %u moving, %u in fault, %u lost%s; %s, latency worst %s us, %s overruns\n", enabled,
              total, moving, faults, lost, s.value("stopping", false) ? ", stopping" : "",
              s.value("realtime", false) ? "SCHED_FIFO" : "not real-time",
              num(s["stats"]["worst_latency_us"], "%.0f").c_str(), num(s["stats"]["overruns"], "%.0f").c_str());
  row("%-11s %4s %4s %-21s %-11s %-8s %11s %10s %8s%s %s\n", "axis", "node", "mode", "state", "nmt", "phase",
      "position", "rad/s", "A", wide ? "    reference statusword" : "", "");
  for (const Json& a : s["axes"]) {
    std::string flags = a.value("lost", false) ? "LOST" : "";
    if (!a.value("homed", true)) flags += " not homed";
    if (a.value("last_error_code", "0x0000") != "0x0000") flags += " last error " + a.value("last_error_code", "");
    std::string extra;
    if (wide) {
      char b[64];
      std::snprintf(b, sizeof b, " %12s %10s", num(a["reference_rad"], "%.5f").c_str(),
                    a.value("statusword", "-").c_str());
      extra = b;
    }
    row("%-11s %4s %4s %-21s %-11s %-8s %11s %10s %8s%s %s\n", a.value("axis", "").c_str(),
        num(a["node_id"], "%.0f").c_str(), a.value("mode", "").c_str(), a.value("state", "").c_str(),
        a.value("nmt", "").c_str(), a.value("phase", "").c_str(), num(a["position_rad"], "%.5f").c_str(),
        num(a["velocity_rad_s"], "%.4f").c_str(), num(a["current_a"], "%.3f").c_str(), extra.c_str(), flags.c_str());
  }
}

// "0.1234±0.0012": a measured energy with its bound.
std::string with_bound(const Json& r, const char* field, const char* format = "%.5g") {
  std::string out = num(r[field], format);
  const std::string bound = std::string(field) + "_uncertainty";
  if (r.contains(bound) && r[bound].is_number()) out += "±" + num(r[bound], "%.2g");
  return out;
}

// The moves: within 100 columns (what they cost, predicted and measured); --wide adds the timing,
// the distance, the energy without regeneration, the peak current and the final position.
void print_records(const Json& records, bool wide) {
  if (wide) {
    row("%-5s %-10s %-16s %-8s %8s %7s %12s %18s %18s %18s %8s %9s %-9s\n", "move", "axis", "profile", "timing",
        "theta", "T_s", "predicted_J", "copper_J", "electric_J", "no_regen_J", "peak_A", "final", "result");
  } else {
    row("%-5s %-10s %-16s %6s %11s %17s %17s %-9s\n", "move", "axis", "profile", "T_s", "predicted_J", "copper_J",
        "electric_J", "result");
  }
  for (const Json& r : records) {
    const std::string reason =
        r.contains("reason") && r["reason"].is_string()
            ? "(" + r["reason"].get<std::string>() +
                  (r.contains("emcy_code") && r["emcy_code"].is_string() ? " " + r["emcy_code"].get<std::string>()
                                                                         : "") +
                  ")"
            : "";
    if (wide) {
      row("%-5s %-10s %-16s %-8s %8s %7s %12s %18s %18s %18s %8s %9s %-9s %s\n", num(r["move"], "%.0f").c_str(),
          r.value("axis", "").c_str(), r.value("profile", "").c_str(), r.value("timing", "").c_str(),
          num(r["theta_rad"]).c_str(), num(r["duration_s"]).c_str(), num(r["predicted_copper_j"], "%.5g").c_str(),
          with_bound(r, "measured_copper_j").c_str(), with_bound(r, "measured_electrical_j").c_str(),
          with_bound(r, "measured_electrical_noregen_j").c_str(), num(r["peak_current_a"], "%.3g").c_str(),
          num(r["final_position_rad"], "%.4f").c_str(), r.value("result", "").c_str(), reason.c_str());
    } else {
      row("%-5s %-10s %-16s %6s %11s %17s %17s %-9s %s\n", num(r["move"], "%.0f").c_str(), r.value("axis", "").c_str(),
          r.value("profile", "").c_str(), num(r["duration_s"]).c_str(), num(r["predicted_copper_j"], "%.4g").c_str(),
          with_bound(r, "measured_copper_j", "%.4g").c_str(), with_bound(r, "measured_electrical_j", "%.4g").c_str(),
          r.value("result", "").c_str(), reason.c_str());
    }
  }
}

void print_plan(const Json& a, bool wide) {
  std::printf("move %s accepted: %s s%s\n", num(a["move"], "%.0f").c_str(), num(a["duration_s"]).c_str(),
              a.value("deadline_bound", false) ? " (the deadline)" : "");
  for (const Json& x : a["axes"]) {
    std::string timing;
    if (wide) {
      char b[160];
      std::snprintf(b, sizeof b, "  %s timing x1 %.4g x2 %.4g r2 %.4g M %.5g", x.value("timing", "").c_str(),
                    x.value("x1", 0.0), x.value("x2", 0.0), x.value("r2", 0.0), x.value("m", 0.0));
      timing = b;
    }
    std::printf("  %-10s %-16s %s -> %s rad, predicted copper %s J, peak %s A%s\n", x.value("axis", "").c_str(),
                x.value("profile", "").c_str(), num(x["start_rad"]).c_str(), num(x["target_rad"]).c_str(),
                num(x["predicted_copper_j"], "%.5g").c_str(), num(x["predicted_peak_current_a"], "%.3g").c_str(),
                timing.c_str());
    if (x.contains("note")) std::printf("  %-10s note: %s\n", "", x["note"].get<std::string>().c_str());
    if (x.contains("looser_limits") && x["looser_limits"].is_array()) {
      for (const Json& l : x["looser_limits"]) {
        if (l.is_string())
          std::fprintf(stderr, "joulectl: warning: axis '%s': %s\n", x.value("axis", "").c_str(),
                       l.get<std::string>().c_str());
      }
    }
  }
}

void print_identify(const Json& a) {
  auto row = [&](const char* what, const char* key, const char* unit) {
    std::printf("  %-18s %12s ± %-10s %s\n", what, num(a[key], "%.5g").c_str(),
                num(a[std::string(key) + "_stderr"], "%.2g").c_str(), unit);
  };
  std::printf("%s, from %s of %s samples (R² %s, top speed %s rad/s at the motor):\n", a.value("axis", "").c_str(),
              num(a["samples_used"], "%g").c_str(), num(a["samples"], "%g").c_str(), num(a["r2"], "%.5f").c_str(),
              num(a["max_speed_rad_s"], "%.3g").c_str());
  row("inertia", "inertia_kg_m2", "kg·m²");
  row("viscous friction", "viscous_nm_s_rad", "N·m·s/rad");
  row("Coulomb friction", "coulomb_nm", "N·m");
  row("constant load", "load_nm", "N·m");
  if (a.contains("problem")) std::printf("not determined: %s\n", a.value("problem", "").c_str());
  if (a.contains("svg")) std::printf("plot: %s\n", a.value("svg", "").c_str());
  std::printf("%s", a.value("applied", false) ? "applied: jouled plans with it now\n" : "");
}

void print_homing(const Json& a) {
  if (!a.contains("axes") || !a["axes"].is_array()) return;
  for (const Json& x : a["axes"]) {
    if (x.value("homed", false)) {
      std::printf("%-10s homed in %s s, now at %s rad\n", x.value("axis", "").c_str(),
                  num(x["elapsed_s"], "%.2f").c_str(), num(x["position_rad"], "%.5f").c_str());
    } else {
      std::printf("%-10s not homed: %s\n", x.value("axis", "").c_str(), x.value("error", "?").c_str());
    }
  }
}

// A human reading of one answer; false when it says something failed.
// watch on a terminal: the latest status redrawn in place, the last events below it.
struct Screen {
  Json status;
  std::deque<std::string> events;
  void draw(bool wide) const {
    std::printf("\x1b[H\x1b[J");  // home, clear to the end
    if (!status.is_null()) print_status(status, wide);
    if (!events.empty()) std::printf("\nlast events:\n");
    for (const std::string& e : events) std::printf("%s\n", e.c_str());
  }
};

bool print_human(const Json& cmd, const Json& a, const ClientOptions& o, Screen& screen) {
  const bool wide = o.wide;
  if (!a.value("ok", true)) {
    if (cmd == "home") print_homing(a);
    std::string msg = a.value("error", "");
    if (msg.empty() && a.contains("records") && a["records"].is_array()) {
      // A move that did not complete: each axis that did not, with its result and why.
      for (const Json& r : a["records"]) {
        if (!r.is_object() || r.value("result", "") == "completed") continue;
        msg += std::string(msg.empty() ? "move " + num(a.value("move", Json())) + " did not complete: " : "; ") +
               "axis '" + r.value("axis", "?") + "' " + r.value("result", "ended");
        if (!r.value("reason", "").empty()) msg += " (" + r.value("reason", "") + ")";
      }
    }
    if (msg.empty()) msg = "failed (jouled gave no reason)";
    if (a.contains("minimum_duration_s") && msg.find("shortest feasible duration") == std::string::npos)
      msg += " (shortest feasible duration " + num(a["minimum_duration_s"]) + " s)";
    if (a.contains("records")) print_records(a["records"], wide);
    if (cmd == "identify" && a.contains("inertia_kg_m2")) print_identify(a);
    std::fprintf(stderr, "joulectl: %s\n", msg.c_str());
    return false;
  }
  const std::string event = a.value("event", "");
  if (event == "status") {
    if (o.redraw) {
      screen.status = a;
      screen.draw(wide);
    } else {
      print_status(a, wide);
    }
  } else if (!event.empty()) {
    // An event's string fields in a fixed order (numbers, such as counts, stay in the JSON).
    std::string line = event;
    if (event == "move" && a.contains("records") && a["records"].is_array()) {
      for (const Json& r : a["records"]) {
        if (!r.is_object()) continue;
        line += " " + r.value("axis", "?") + " " + r.value("result", "") + " copper " +
                with_bound(r, "measured_copper_j", "%.4g") + " J (predicted " + num(r["predicted_copper_j"]) + ")";
      }
    }
    for (const char* key : {"axis", "error_code", "error", "reason", "state"}) {
      if (a.contains(key) && a[key].is_string() && !a[key].get<std::string>().empty())
        line += " " + a[key].get<std::string>();
    }
    if (o.redraw) {
      screen.events.push_back(line);
      while (screen.events.size() > 10) screen.events.pop_front();
      screen.draw(wide);
    } else if (event == "move") {
      print_records(a["records"], wide);
    } else {
      std::printf("%s\n", line.c_str());
    }
  } else if (cmd == "status") {
    print_status(a, wide);
  } else if (cmd == "move") {
    if (a.contains("records"))
      print_records(a["records"], wide);
    else
      print_plan(a, wide);
  } else if (cmd == "energy") {
    print_records(a["moves"], wide);
    for (const Json& t : a["since_start"]) {
      std::printf("since start %-10s copper %s J, electrical %s J\n", t.value("axis", "").c_str(),
                  num(t["copper_j"], "%.5g").c_str(), num(t["electrical_j"], "%.5g").c_str());
    }
  } else if (cmd == "identify") {
    print_identify(a);
  } else if (cmd == "home") {
    print_homing(a);
  } else if (cmd == "sdo-read") {
    std::printf("%s\n", a.contains("value")
                            ? (a["value"].is_string() ? a["value"].get<std::string>() : a["value"].dump()).c_str()
                            : "");
  } else if (cmd != "watch") {
    std::printf("ok\n");
  }
  return true;
}

}  // namespace

int request(const ClientOptions& o, Json req, bool stream, std::optional<unsigned long> count,
            std::optional<double> seconds) {
  const int fd = connect_to(o.socket);
  req["id"] = 1;
  const std::string cmd = req.value("cmd", "");
  const std::string line = req.dump() + "\n";
  if (::send(fd, line.data(), line.size(), MSG_NOSIGNAL) != static_cast<ssize_t>(line.size())) {
    ::close(fd);
    throw std::runtime_error(std::string("cannot send to jouled: ") + std::strerror(errno));
  }
  double timeout = o.timeout_s;
  if (req.contains("duration") && req["duration"].is_number()) timeout += req["duration"].get<double>();
  if (req.contains("deadline") && req["deadline"].is_number()) timeout += req["deadline"].get<double>();
  if (cmd == "home") timeout += 3600.0;  // jouled ends every homing within its homing.timeout_ms (at most 1 h)
  const auto start = std::chrono::steady_clock::now();
  std::string buffer;
  unsigned long lines = 0;
  bool ok = true;
  bool waiting_for_end = req.value("wait", false);
  Screen screen;
  for (;;) {
    const double elapsed = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    const double limit = stream ? seconds.value_or(1e9) : timeout;
    if (elapsed >= limit) {
      if (stream) break;
      ::close(fd);
      throw std::runtime_error("no answer from jouled within " + num(Json(timeout)) + " s");
    }
    pollfd p{fd, POLLIN, 0};
    if (::poll(&p, 1, static_cast<int>(std::min(1000.0, (limit - elapsed) * 1000.0)) + 1) <= 0) continue;
    char chunk[65536];
    const ssize_t n = ::read(fd, chunk, sizeof chunk);
    if (n <= 0) {
      ::close(fd);
      // (A stream that got what it asked for has returned already: this is jouled going away.)
      throw std::runtime_error(stream ? "jouled went away (it stopped, or restarted): the watch has ended"
                                      : "jouled closed the connection");
    }
    buffer.append(chunk, static_cast<std::size_t>(n));
    std::size_t nl;
    while ((nl = buffer.find('\n')) != std::string::npos) {
      const std::string text = buffer.substr(0, nl);
      buffer.erase(0, nl + 1);
      const Json a = Json::parse(text, nullptr, false);
      if (a.is_discarded()) continue;
      if (o.json) std::printf("%s\n", text.c_str());
      if (waiting_for_end && a.value("accepted", false)) {
        if (a.contains("duration_s") && a["duration_s"].is_number()) timeout += a["duration_s"].get<double>();
        if (cmd == "identify") {
          if (!o.json)
            std::printf("identifying %s: %s moves, about %s s\n", a.value("axis", "").c_str(),
                        num(a["moves"], "%g").c_str(), num(a["duration_s"], "%.3g").c_str());
        } else if (!o.json) {
          print_plan(a, o.wide);
        }
        std::fflush(stdout);
        continue;
      }
      if (cmd == "identify" && !o.write_file.empty() && a.contains("motor_yaml") && a["motor_yaml"].is_string()) {
        std::ofstream out(o.write_file);
        out << a["motor_yaml"].get<std::string>();
        if (!out) throw std::runtime_error("cannot write " + o.write_file);
        if (!o.json) std::printf("wrote %s\n", o.write_file.c_str());
      }
      const bool good = o.json ? a.value("ok", true) : print_human(cmd, a, o, screen);
      if (!good && o.json && a.contains("error"))
        std::fprintf(stderr, "joulectl: %s\n", a["error"].get<std::string>().c_str());
      ok = ok && good;
      std::fflush(stdout);
      ++lines;
      if (!stream || (count && lines >= *count + 1)) {
        ::close(fd);
        return ok ? 0 : 1;
      }
    }
  }
  ::close(fd);
  return ok ? 0 : 1;
}

}  // namespace joule::joulectl
