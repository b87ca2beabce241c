// SPDX-License-Identifier: Apache-2.0
#pragma once
// The control protocol: one JSON object per line, in and out. parse_request turns a line into a
// typed request (every field range-checked, axis names resolved) or into the error reply the
// client gets; the answer builders give the replies that do not depend on the daemon's state.
// No I/O, no state: the daemon carries the requests out.

#include <chrono>
#include <cstdint>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <variant>
#include <vector>

#include <nlohmann/json.hpp>

#include "joule/canopen/data_type.hpp"
#include "joule/canopen/nmt.hpp"
#include "joule/daemon/cycle.hpp"
#include "joule/daemon/planner.hpp"

namespace joule::daemon::protocol {

using Json = nlohmann::json;

inline constexpr std::size_t kMaxEnergyRecords = 1000;  // `energy` returns at most this many moves

struct StatusRequest {};
struct MoveCommand {
  MoveRequest move;
  bool wait = false;  // answer "accepted" at once and the records when the move ends
};
// stop, enable, disable, fault-reset: the axes, and whether to answer only when they got there.
struct AxesCommand {
  Command::Type type = Command::Type::kStop;
  AxisMask axes = 0;
  bool wait = true;
};
struct ConfirmPosition {
  AxisMask axes = 0;
};
// The drives home themselves (CiA 402 homing mode 6); answered when every axis has ended.
struct Home {
  AxisMask axes = 0;
};
struct EnergyQuery {
  std::size_t last = 10;
};
struct NmtRequest {
  canopen::NmtCommand command = canopen::NmtCommand::kStart;
  unsigned node = 0;  // 0: all nodes
  std::string bus;    // the bus's name; empty: the one bus, or the one the node is on
};
struct SdoRequest {
  canopen::NodeId node = 0;
  std::string bus;  // as NmtRequest's
  bool upload = true;
  std::uint16_t index = 0;
  std::uint8_t sub = 0;
  canopen::DataType type = canopen::DataType::kDomain;
  std::vector<std::uint8_t> data;  // a download's bytes
};
struct Watch {
  std::chrono::milliseconds period{200};  // 10 ms .. 60 s
};
struct Unwatch {};
// Moves one axis back and forth within `travel_rad` of where it stands and fits its mechanics.
struct Identify {
  std::size_t axis = 0;
  double travel_rad = 1.0;  // axis side, each way from the start (0 < travel ≤ 1e6)
  bool apply = false;       // replace the axis's model in jouled when the fit is determined
};

// Velocity commands: {axis: rad/s}, each a change from where the axis is; with no new command
// within the timeout (the request's timeout_ms, or each axis's velocity_commands.timeout_ms) the
// axes ramp to rest.
struct VelocityCommand {
  std::vector<std::pair<std::size_t, double>> velocities;  // axis index, rad/s
  std::optional<std::chrono::milliseconds> timeout;        // 1 ms .. 60 s
};

using Body = std::variant<StatusRequest, MoveCommand, AxesCommand, ConfirmPosition, EnergyQuery, NmtRequest, SdoRequest,
                          Watch, Unwatch, Identify, Home, VelocityCommand>;

struct Request {
  Json id;          // echoed in every reply (null when the client sent none)
  std::string cmd;  // as sent
  Body body;
};

// What a line is: nothing (blank), a request, or the error reply to send (with the request's id
// where it had one).
struct Parsed {
  std::string cmd;  // the "cmd" when the line had one, also when the rest was wrong
  std::optional<Request> request;
  std::optional<Json> error_reply;
};
// status, energy, watch and unwatch are answered while jouled stops; the others are refused.
bool allowed_while_stopping(std::string_view cmd) noexcept;

// `axes` are the configured axis names, in order (an AxisMask bit per axis).
Parsed parse_request(std::string_view line, std::span<const std::string> axes);

// A reply line: the id (when not null) first, then the body's members.
std::string reply_line(const Json& id, const Json& body);
Json error_body(const std::string& message);
Json refused_body(const MoveRefused& refused);
Json oversized_body(std::size_t max_line);

// The answers to an SDO transfer.
Json sdo_upload_body(canopen::DataType type, std::span<const std::uint8_t> data);
Json sdo_abort_body(std::error_code abort, bool by_server);

// The plan of an axis, as the move's acceptance and its record show it; of each axis.
Json planned_axis(const PlannedAxis& axis);
Json planned_axes(const PlannedMove& plan);

// Hex digits, two per byte, to bytes. Throws std::invalid_argument.
std::vector<std::uint8_t> from_hex(const std::string& hex);

}  // namespace joule::daemon::protocol
