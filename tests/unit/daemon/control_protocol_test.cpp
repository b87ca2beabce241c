// SPDX-License-Identifier: Apache-2.0
// The control protocol on its own: every request type parsed into its typed form, and every
// error reply a client can get, with its id echoed. Seeded random lines never throw.
#include "joule/daemon/control_protocol.hpp"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <random>

#include "seed.hpp"

namespace joule::daemon::protocol {
namespace {

using ::testing::HasSubstr;

const std::vector<std::string> kAxes{"lift", "turn"};

Parsed parse(const std::string& line) { return parse_request(line, kAxes); }

// The error text of a line that must be refused; its id must come back with it.
std::string error_of(const Json& request) {
  const Parsed p = parse(request.dump());
  EXPECT_FALSE(p.request) << request.dump();
  if (!p.error_reply) return "(no error)";
  EXPECT_FALSE(p.error_reply->value("ok", true));
  if (request.is_object() && request.contains("id")) {
    EXPECT_EQ((*p.error_reply)["id"], request["id"]);
  }
  return p.error_reply->value("error", "");
}

template <typename T>
T body_of(const Json& request) {
  const Parsed p = parse(request.dump());
  EXPECT_TRUE(p.request) << request.dump() << " -> " << (p.error_reply ? p.error_reply->dump() : "");
  if (!p.request || !std::holds_alternative<T>(p.request->body)) {
    ADD_FAILURE() << "not the expected type: " << request.dump();
    return T{};
  }
  return std::get<T>(p.request->body);
}

TEST(ControlProtocol, blank_lines_are_nothing_and_what_is_not_a_request_object_says_so) {
  EXPECT_FALSE(parse("").request);
  EXPECT_FALSE(parse("").error_reply);
  EXPECT_FALSE(parse(" \t ").error_reply);
  const Parsed garbage = parse("{not json");
  ASSERT_TRUE(garbage.error_reply);
  EXPECT_THAT(garbage.error_reply->value("error", ""), HasSubstr("not JSON"));
  EXPECT_THAT(error_of(Json::array({1, 2})), HasSubstr("must be a JSON object"));
  EXPECT_THAT(error_of(Json(5)), HasSubstr("must be a JSON object"));
  EXPECT_THAT(error_of({{"id", 3}}), HasSubstr("missing \"cmd\""));
  EXPECT_THAT(error_of({{"id", "x"}, {"cmd", 5}}), HasSubstr("missing \"cmd\""));
  EXPECT_THAT(error_of({{"id", 4}, {"cmd", "fly"}}), HasSubstr("unknown cmd 'fly'"));
}

TEST(ControlProtocol, the_id_and_the_command_come_back_and_stopping_allows_only_the_read_only_commands) {
  const Parsed p = parse(R"({"id":{"seq":9},"cmd":"status"})");
  ASSERT_TRUE(p.request);
  EXPECT_EQ(p.request->id, Json({{"seq", 9}}));
  EXPECT_EQ(p.cmd, "status");
  EXPECT_TRUE(std::holds_alternative<StatusRequest>(p.request->body));
  for (const char* c : {"status", "energy", "watch", "unwatch"}) EXPECT_TRUE(allowed_while_stopping(c)) << c;
  for (const char* c : {"move", "enable", "disable", "stop", "fault-reset", "nmt", "sdo-read", "sdo-write", "x"}) {
    EXPECT_FALSE(allowed_while_stopping(c)) << c;
  }
  // The command is known even when the rest of the line is wrong (jouled says it is stopping).
  EXPECT_EQ(parse(R"({"cmd":"move"})").cmd, "move");
}

TEST(ControlProtocol, a_move_is_parsed_with_every_option_and_each_bad_field_is_named) {
  const auto m = body_of<MoveCommand>({{"cmd", "move"},
                                       {"targets", {{"lift", 1.5}, {"turn", -2}}},
                                       {"relative", true},
                                       {"duration", 0.8},
                                       {"profile", "s-curve"},
                                       {"timing", {{"x1", 0.2}, {"x2", 0.3}, {"r2", 0.5}}},
                                       {"limits", {{"velocity", 3}, {"acceleration", 4}, {"jerk", 50}}},
                                       {"wait", true}});
  ASSERT_EQ(m.move.targets.size(), 2U);
  EXPECT_TRUE(m.move.relative);
  EXPECT_TRUE(m.wait);
  EXPECT_EQ(m.move.duration_s, 0.8);
  EXPECT_EQ(m.move.kind, profiles::Kind::kSCurve);
  ASSERT_TRUE(m.move.timing);
  EXPECT_EQ(m.move.timing->r2, 0.5);
  EXPECT_EQ(m.move.limits.jerk, 50);
  const auto a = body_of<MoveCommand>(
      {{"cmd", "move"}, {"targets", {{"lift", 1}}}, {"duration", "auto"}, {"deadline", 2}, {"timing", "paper"}});
  EXPECT_FALSE(a.move.duration_s);
  EXPECT_EQ(a.move.deadline_s, 2.0);
  EXPECT_EQ(a.move.timing_mode, profiles::TimingMode::kPaper);
  EXPECT_FALSE(a.wait);

  const Json base = {{"id", 1}, {"cmd", "move"}, {"targets", {{"lift", 1}}}};
  auto with = [&](const char* key, Json v) {
    Json r = base;
    r[key] = std::move(v);
    return r;
  };
  EXPECT_THAT(error_of({{"id", 1}, {"cmd", "move"}}), HasSubstr("needs \"targets\""));
  EXPECT_THAT(error_of(with("targets", Json::object())), HasSubstr("needs \"targets\""));
  EXPECT_THAT(error_of(with("targets", {{"lift", "up"}})), HasSubstr("target of 'lift' must be a number"));
  EXPECT_THAT(error_of(with("relative", "yes")), HasSubstr("relative must be true or false"));
  EXPECT_THAT(error_of(with("duration", "soon")), HasSubstr("duration must be seconds or \"auto\""));
  EXPECT_THAT(error_of(with("deadline", "later")), HasSubstr("deadline must be seconds"));
  EXPECT_THAT(error_of(with("deadline", -1)), HasSubstr("deadline must be > 0 s"));
  EXPECT_THAT(error_of(with("profile", 3)), HasSubstr("profile must be a name"));
  EXPECT_THAT(error_of(with("profile", "zigzag")), HasSubstr("profile 'zigzag': expected"));
  EXPECT_THAT(error_of(with("timing", {{"x1", "a"}})), HasSubstr("timing.x1 must be a number"));
  EXPECT_THAT(error_of(with("timing", {{"x9", 1}})), HasSubstr("timing: unknown key 'x9'"));
  EXPECT_THAT(error_of(with("timing", 7)), HasSubstr("timing must be"));
  EXPECT_THAT(error_of(with("limits", 7)), HasSubstr("limits must be an object"));
  EXPECT_THAT(error_of(with("limits", {{"velocity", "fast"}})), HasSubstr("limits.velocity must be a number"));
  EXPECT_THAT(error_of(with("limits", {{"snap", 1}})), HasSubstr("limits: unknown key 'snap'"));
  EXPECT_THAT(error_of(with("wait", 1)), HasSubstr("wait must be true or false"));
}

TEST(ControlProtocol, axis_commands_resolve_names_to_a_mask_and_refuse_unknown_axes) {
  const auto all = body_of<AxesCommand>({{"cmd", "enable"}});
  EXPECT_EQ(all.type, Command::Type::kEnable);
  EXPECT_EQ(all.axes, 0b11U);
  EXPECT_TRUE(all.wait);
  const auto turn = body_of<AxesCommand>({{"cmd", "stop"}, {"axes", {"turn"}}, {"wait", false}});
  EXPECT_EQ(turn.type, Command::Type::kStop);
  EXPECT_EQ(turn.axes, 0b10U);
  EXPECT_FALSE(turn.wait);
  EXPECT_EQ(body_of<AxesCommand>({{"cmd", "disable"}, {"axes", Json::array()}}).axes, 0b11U);
  EXPECT_EQ(body_of<AxesCommand>({{"cmd", "fault-reset"}}).type, Command::Type::kFaultReset);
  EXPECT_EQ(body_of<ConfirmPosition>({{"cmd", "confirm-position"}, {"axes", {"lift"}}}).axes, 0b01U);
  EXPECT_THAT(error_of({{"id", 2}, {"cmd", "enable"}, {"axes", "lift"}}),
              HasSubstr("\"axes\" must be a list of axis names"));
  EXPECT_THAT(error_of({{"id", 2}, {"cmd", "enable"}, {"axes", {1}}}),
              HasSubstr("\"axes\" must be a list of axis names"));
  EXPECT_THAT(error_of({{"id", 2}, {"cmd", "disable"}, {"axes", {"arm"}}}), HasSubstr("unknown axis 'arm'"));
  EXPECT_THAT(error_of({{"id", 2}, {"cmd", "stop"}, {"wait", "no"}}), HasSubstr("wait must be true or false"));
}

TEST(ControlProtocol, energy_watch_and_nmt_are_range_checked) {
  EXPECT_EQ(body_of<EnergyQuery>({{"cmd", "energy"}}).last, 10U);
  EXPECT_EQ(body_of<EnergyQuery>({{"cmd", "energy"}, {"last", "0x10"}}).last, 16U);
  EXPECT_THAT(error_of({{"id", 5}, {"cmd", "energy"}, {"last", 1001}}), HasSubstr("last 1001 is above 1000"));
  EXPECT_THAT(error_of({{"id", 5}, {"cmd", "energy"}, {"last", -1}}), HasSubstr("last must be a number"));
  EXPECT_THAT(error_of({{"id", 5}, {"cmd", "energy"}, {"last", "ten"}}), HasSubstr("last 'ten' is not a number"));
  EXPECT_EQ(body_of<Watch>({{"cmd", "watch"}}).period, std::chrono::milliseconds{200});
  EXPECT_EQ(body_of<Watch>({{"cmd", "watch"}, {"period_ms", 1}}).period, std::chrono::milliseconds{10});
  EXPECT_THAT(error_of({{"id", 5}, {"cmd", "watch"}, {"period_ms", 60001}}), HasSubstr("above 60000"));
  EXPECT_TRUE(parse(R"({"cmd":"unwatch"})").request);

  const auto reset = body_of<NmtRequest>({{"cmd", "nmt"}, {"command", "reset"}, {"node", 5}});
  EXPECT_EQ(reset.command, canopen::NmtCommand::kResetNode);
  EXPECT_EQ(reset.node, 5U);
  EXPECT_EQ(body_of<NmtRequest>({{"cmd", "nmt"}, {"command", "start"}, {"node", "all"}}).node, 0U);
  EXPECT_EQ(body_of<NmtRequest>({{"cmd", "nmt"}, {"command", "reset-comm"}, {"node", 0}}).node, 0U);
  EXPECT_THAT(error_of({{"id", 6}, {"cmd", "nmt"}, {"command", "jump"}, {"node", 5}}), HasSubstr("nmt command 'jump'"));
  EXPECT_THAT(error_of({{"id", 6}, {"cmd", "nmt"}, {"command", 1}, {"node", 5}}), HasSubstr("nmt command '1'"));
  EXPECT_THAT(error_of({{"id", 6}, {"cmd", "nmt"}, {"command", "stop"}}), HasSubstr("nmt needs \"node\""));
  EXPECT_THAT(error_of({{"id", 6}, {"cmd", "nmt"}, {"command", "stop"}, {"node", 128}}),
              HasSubstr("node 128 is above 127"));
}

TEST(ControlProtocol, sdo_requests_carry_their_address_type_and_bytes_and_each_bad_field_is_named) {
  const auto read =
      body_of<SdoRequest>({{"cmd", "sdo-read"}, {"node", 2}, {"index", "0x6041"}, {"sub", 0}, {"type", "u16"}});
  EXPECT_TRUE(read.upload);
  EXPECT_EQ(read.node, 2);
  EXPECT_EQ(read.index, 0x6041);
  EXPECT_EQ(read.type, canopen::DataType::kUnsigned16);
  EXPECT_EQ(body_of<SdoRequest>({{"cmd", "sdo-read"}, {"node", 2}, {"index", 0x1008}}).type,
            canopen::DataType::kDomain);
  const auto write =
      body_of<SdoRequest>({{"cmd", "sdo-write"}, {"node", "3"}, {"index", "0x6060"}, {"type", "i8"}, {"value", 8}});
  EXPECT_FALSE(write.upload);
  EXPECT_EQ(write.data, std::vector<std::uint8_t>({8}));
  const auto domain = body_of<SdoRequest>(
      {{"cmd", "sdo-write"}, {"node", 3}, {"index", 0x2001}, {"sub", 1}, {"type", "domain"}, {"value", "0aFF"}});
  EXPECT_EQ(domain.data, std::vector<std::uint8_t>({0x0A, 0xFF}));

  const Json base = {{"id", 7}, {"cmd", "sdo-write"}, {"node", 3}, {"index", 0x6060}, {"type", "i8"}, {"value", 1}};
  auto with = [&](const char* key, Json v) {
    Json r = base;
    r[key] = std::move(v);
    return r;
  };
  auto without = [&](const char* key) {
    Json r = base;
    r.erase(key);
    return r;
  };
  EXPECT_THAT(error_of(without("node")), HasSubstr("sdo needs \"node\", \"index\""));
  EXPECT_THAT(error_of(without("index")), HasSubstr("sdo needs \"node\", \"index\""));
  EXPECT_THAT(error_of(with("node", 0)), HasSubstr("node must be 1..127"));
  EXPECT_THAT(error_of(with("node", 200)), HasSubstr("node 200 is above 127"));
  EXPECT_THAT(error_of(with("index", 0x10000)), HasSubstr("index 65536 is above 65535"));
  EXPECT_THAT(error_of(with("sub", 256)), HasSubstr("sub 256 is above 255"));
  EXPECT_THAT(error_of(with("sub", "0xZZ")), HasSubstr("sub '0xZZ' is not a number"));
  EXPECT_THAT(error_of(with("type", "u128")), HasSubstr("type 'u128': expected"));
  EXPECT_THAT(error_of(with("type", 3)), HasSubstr("type must be a name"));
  EXPECT_THAT(error_of(without("type")), HasSubstr("type '': expected"));
  EXPECT_THAT(error_of(without("value")), HasSubstr("sdo-write needs \"value\""));
  EXPECT_THAT(error_of(with("value", 300)), HasSubstr("300"));  // out of range for INTEGER8
  Json odd = with("type", "domain");
  odd["value"] = "abc";
  EXPECT_THAT(error_of(odd), HasSubstr("even number of digits"));
  odd["value"] = "zz";
  EXPECT_THAT(error_of(odd), HasSubstr("'zz' is not hex"));
}

TEST(ControlProtocol, replies_echo_the_id_and_the_sdo_answers_say_what_came_back) {
  EXPECT_EQ(reply_line(nullptr, {{"ok", true}}), R"({"ok":true})");
  EXPECT_EQ(Json::parse(reply_line(7, {{"ok", true}})), Json({{"id", 7}, {"ok", true}}));
  EXPECT_NO_THROW(Json::parse(reply_line(1, {{"error", std::string("bad \xff byte")}})));  // invalid UTF-8 replaced
  EXPECT_THAT(oversized_body(65536).value("error", ""), HasSubstr("longer than 65536 bytes"));
  MoveRefused refused("too fast", 1.25, "velocity");
  const Json r = refused_body(refused);
  EXPECT_EQ(r["minimum_duration_s"], 1.25);
  EXPECT_EQ(r["binding_limit"], "velocity");
  const std::vector<std::uint8_t> sw{0x37, 0x06};
  const Json up = sdo_upload_body(canopen::DataType::kUnsigned16, sw);
  EXPECT_EQ(up["hex"], "3706");
  EXPECT_TRUE(up.value("ok", false));
  EXPECT_THAT(up["value"].get<std::string>(), HasSubstr("1591"));
  const Json wrong = sdo_upload_body(canopen::DataType::kUnsigned32, sw);  // two bytes for a u32
  EXPECT_FALSE(wrong.value("ok", true));
  EXPECT_EQ(wrong["hex"], "3706");
  const Json abort = sdo_abort_body(canopen::make_error_code(canopen::SdoAbort::kObjectDoesNotExist), true);
  EXPECT_EQ(abort["abort_code"], "0x06020000");
  EXPECT_TRUE(abort["by_server"].get<bool>());
}

TEST(ControlProtocol, seeded_random_lines_never_throw_and_always_get_a_request_or_an_error) {
  const std::uint64_t seed = joule::testing::test_seed("control_protocol_random");
  std::mt19937_64 rng(seed);
  const std::vector<std::string> keys{"id",   "cmd",   "targets",   "axes",     "node",    "index",  "sub",
                                      "type", "value", "duration",  "deadline", "profile", "timing", "limits",
                                      "wait", "last",  "period_ms", "command",  "relative"};
  const std::vector<std::string> cmds{"status",           "move",   "stop", "enable",   "disable",   "fault-reset",
                                      "confirm-position", "energy", "nmt",  "sdo-read", "sdo-write", "watch",
                                      "unwatch",          "bogus"};
  auto random_value = [&](int depth, auto&& self) -> Json {
    switch (rng() % (depth > 1 ? 6 : 8)) {
      case 0: return nullptr;
      case 1: return static_cast<bool>(rng() % 2);
      case 2: return static_cast<std::int64_t>(rng()) - (1LL << 31);
      case 3: return std::uniform_real_distribution<double>(-1e12, 1e12)(rng);
      case 4: return cmds[rng() % cmds.size()];
      case 5: return std::string("0x") + std::to_string(rng() % 100000);
      case 6: {
        Json o = Json::object();
        for (int i = 0; i < 3; ++i) o[i == 0 ? "lift" : keys[rng() % keys.size()]] = self(depth + 1, self);
        return o;
      }
      default: {
        Json a = Json::array();
        for (int i = 0; i < 3; ++i) a.push_back(self(depth + 1, self));
        return a;
      }
    }
  };
  for (int n = 0; n < 20000; ++n) {
    Json r = Json::object();
    r["cmd"] = cmds[rng() % cmds.size()];
    const int fields = static_cast<int>(rng() % 6);
    for (int f = 0; f < fields; ++f) r[keys[rng() % keys.size()]] = random_value(0, random_value);
    std::string line = r.dump();
    if (rng() % 10 == 0) line.resize(rng() % (line.size() + 1));  // cut short
    Parsed p;
    ASSERT_NO_THROW(p = parse(line)) << "seed " << seed << ": " << line;
    EXPECT_TRUE(p.request.has_value() != p.error_reply.has_value() ||
                line.find_first_not_of(" \t") == std::string::npos)
        << "seed " << seed << ": " << line;
  }
}

}  // namespace
}  // namespace joule::daemon::protocol
