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
#include <cstdio>
#include <cstring>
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
#pragma GCC diagnostic pop

void print_status(const Json& s) {
  std::printf("%s, SYNC %s ms, cycle %s, %s; latency worst %s us, %s overruns\n", s.value("interface", "?").c_str(),
              num(s["period_ms"]).c_str(), num(s["cycle"], "%.0f").c_str(),
              s.value("realtime", false) ? "SCHED_FIFO" : "not real-time",
              num(s["stats"]["worst_latency_us"], "%.0f").c_str(), num(s["stats"]["overruns"], "%.0f").c_str());
  std::printf("%-10s %4s %4s %-22s %-8s %-9s %12s %12s %9s %s\n", "axis", "node", "mode", "state", "nmt", "phase",
              "position_rad", "velocity", "current_a", "");
  for (const Json& a : s["axes"]) {
    std::string flags = a.value("lost", false) ? "LOST" : "";
    if (!a.value("homed", true)) flags += " not homed";
    if (a.value("last_error_code", "0x0000") != "0x0000") flags += " last error " + a.value("last_error_code", "");
    std::printf("%-10s %4s %4s %-22s %-8s %-9s %12s %12s %9s %s\n", a.value("axis", "").c_str(),
                num(a["node_id"], "%.0f").c_str(), a.value("mode", "").c_str(), a.value("state", "").c_str(),
                a.value("nmt", "").c_str(), a.value("phase", "").c_str(), num(a["position_rad"], "%.5f").c_str(),
                num(a["velocity_rad_s"], "%.4f").c_str(), num(a["current_a"], "%.3f").c_str(), flags.c_str());
  }
}

// "0.1234±0.0012": a measured energy with its bound.
std::string with_bound(const Json& r, const char* field) {
  std::string out = num(r[field], "%.5g");
  const std::string bound = std::string(field) + "_uncertainty";
  if (r.contains(bound) && r[bound].is_number()) out += "±" + num(r[bound], "%.2g");
  return out;
}

void print_records(const Json& records) {
  std::printf("%-5s %-10s %-16s %-8s %8s %7s %12s %18s %18s %18s %8s %9s %-9s\n", "move", "axis", "profile", "timing",
              "theta", "T_s", "predicted_J", "copper_J", "electric_J", "no_regen_J", "peak_A", "final", "result");
  for (const Json& r : records) {
    std::printf("%-5s %-10s %-16s %-8s %8s %7s %12s %18s %18s %18s %8s %9s %-9s %s\n", num(r["move"], "%.0f").c_str(),
                r.value("axis", "").c_str(), r.value("profile", "").c_str(), r.value("timing", "").c_str(),
                num(r["theta_rad"]).c_str(), num(r["duration_s"]).c_str(), num(r["predicted_copper_j"], "%.5g").c_str(),
                with_bound(r, "measured_copper_j").c_str(), with_bound(r, "measured_electrical_j").c_str(),
                with_bound(r, "measured_electrical_noregen_j").c_str(), num(r["peak_current_a"], "%.3g").c_str(),
                num(r["final_position_rad"], "%.4f").c_str(), r.value("result", "").c_str(),
                r.contains("reason") ? ("(" + r["reason"].get<std::string>() +
                                        (r.contains("emcy_code") ? " " + r["emcy_code"].get<std::string>() : "") + ")")
                                           .c_str()
                                     : "");
  }
}

void print_plan(const Json& a) {
  std::printf("move %s accepted: %s s%s\n", num(a["move"], "%.0f").c_str(), num(a["duration_s"]).c_str(),
              a.value("deadline_bound", false) ? " (the deadline)" : "");
  for (const Json& x : a["axes"]) {
    std::printf("  %-10s %-16s %-8s x1 %.4g x2 %.4g r2 %.4g  M %.5g  %s -> %s rad, predicted copper %s J, peak %s A\n",
                x.value("axis", "").c_str(), x.value("profile", "").c_str(), x.value("timing", "").c_str(),
                x.value("x1", 0.0), x.value("x2", 0.0), x.value("r2", 0.0), x.value("m", 0.0),
                num(x["start_rad"]).c_str(), num(x["target_rad"]).c_str(), num(x["predicted_copper_j"], "%.5g").c_str(),
                num(x["predicted_peak_current_a"], "%.3g").c_str());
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
bool print_human(const Json& cmd, const Json& a) {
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
    if (a.contains("minimum_duration_s")) msg += " (shortest feasible duration " + num(a["minimum_duration_s"]) + " s)";
    if (a.contains("records")) print_records(a["records"]);
    if (cmd == "identify" && a.contains("inertia_kg_m2")) print_identify(a);
    std::fprintf(stderr, "joulectl: %s\n", msg.c_str());
    return false;
  }
  const std::string event = a.value("event", "");
  if (event == "status") {
    print_status(a);
  } else if (event == "move") {
    print_records(a["records"]);
  } else if (!event.empty()) {
    // An event's string fields in a fixed order (numbers, such as counts, stay in the JSON).
    std::string line = event;
    for (const char* key : {"axis", "error_code", "error", "reason", "state"}) {
      if (a.contains(key) && a[key].is_string() && !a[key].get<std::string>().empty())
        line += " " + a[key].get<std::string>();
    }
    std::printf("%s\n", line.c_str());
  } else if (cmd == "status") {
    print_status(a);
  } else if (cmd == "move") {
    if (a.contains("records"))
      print_records(a["records"]);
    else
      print_plan(a);
  } else if (cmd == "energy") {
    print_records(a["moves"]);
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
      if (stream) break;
      throw std::runtime_error("jouled closed the connection");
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
          print_plan(a);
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
      const bool good = o.json ? a.value("ok", true) : print_human(cmd, a);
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
