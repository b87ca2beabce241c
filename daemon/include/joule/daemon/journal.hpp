// SPDX-License-Identifier: Apache-2.0
#pragma once
// jouled's messages as journal entries. Under systemd (stderr connected to the journal: systemd
// sets JOURNAL_STREAM to its device and inode) each message goes through sd_journal_sendv with
// fields a fleet can filter on:
//   journalctl -u jouled AXIS=lift        journalctl MESSAGE_ID=<one of the ids below>
//   MESSAGE_ID (per kind of event), PRIORITY, SYSLOG_IDENTIFIER=jouled, AXIS, NODE, MOVE, RESULT,
//   ENERGY_J (a move's measured electrical energy), EMCY (the error code, 0x....)
// Elsewhere, plain lines on stderr. Worker thread only.

#include <cstdint>
#include <string>
#include <string_view>

namespace joule::daemon {

// One MESSAGE_ID per kind of event (sd-id128 format, fixed for good: tools match on them).
namespace message_id {
inline constexpr std::string_view kReady = "8479f83c6d3a4d78a1eb9f325386d8c8";
inline constexpr std::string_view kStopping = "730eb3491dbb456cb8b9b82d7dcb13e1";
inline constexpr std::string_view kStopped = "91d1fa59571a47cea2e91976a819106e";
inline constexpr std::string_view kMoveEnded = "52eb440886784a2a9f4363af2ecdc366";
inline constexpr std::string_view kDriveFault = "16fa738b8ebe4e5ba15f1eb48714c7a5";
inline constexpr std::string_view kEmcy = "d7e31a67af9049a9b2d05c27390f37e1";
inline constexpr std::string_view kHeartbeatLost = "6db87640146b4dafb0acc05fca888c7f";
inline constexpr std::string_view kHeartbeatBack = "306d288cf6be46a68832bb438822f995";
inline constexpr std::string_view kBooted = "d14fc60555fc4cca8558334c09d45af2";
inline constexpr std::string_view kEnabled = "f21b8ebd2a4240c1a35f50b233c7320d";
inline constexpr std::string_view kEnableFailed = "475b17b5687e4c06a2983306498d60c2";
inline constexpr std::string_view kBusState = "c27da902939e4c8bb50b42e0116444e4";
inline constexpr std::string_view kOtherMaster = "c21ba548f8a745beadd349265146923d";
inline constexpr std::string_view kFeedbackRejected = "7cc96d801f64436e8805bd710852d6ce";
inline constexpr std::string_view kPositionJump = "b653d962a54c428bb63d2bf22cbfddda";
inline constexpr std::string_view kFeedbackLost = "9b84fea407b441ef9ae7581fd3289e93";
inline constexpr std::string_view kTwoSources = "ce742a8049bf4453a495cd682ef4a90c";
inline constexpr std::string_view kQuickStop = "79fe070db6744e128ebaa56c31baa904";
inline constexpr std::string_view kLogError = "e1aa601a76ed4452a1c92da09beeb341";
}  // namespace message_id

// syslog(3)'s priorities, by name (the journal's PRIORITY field, sd-daemon(3)'s <N> prefix).
enum class Priority : int { kCritical = 2, kError = 3, kWarning = 4, kNotice = 5, kInfo = 6, kDebug = 7 };

// The structured part of a message; empty members are left out.
struct LogFields {
  std::string_view message_id;
  std::string axis;
  int node = -1;
  std::uint32_t move = 0;
  std::string result;
  double energy_j = 0.0;
  bool has_energy = false;
  int emcy = -1;  // the EMCY error code
};

inline LogFields with_id(std::string_view message_id) {
  LogFields f;
  f.message_id = message_id;
  return f;
}

class Journal {
 public:
  // Whether stderr is the journal's stream: JOURNAL_STREAM is "<device>:<inode>" of stderr.
  static bool stderr_is_journal() noexcept;

  // One entry; false when the journal did not take it (the caller then writes stderr).
  static bool send(Priority priority, std::string_view message, const LogFields& fields) noexcept;
};

}  // namespace joule::daemon
