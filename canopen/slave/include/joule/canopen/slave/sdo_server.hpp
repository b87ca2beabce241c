// SPDX-License-Identifier: Apache-2.0
#pragma once
// SDO server (CiA 301, 7.2.4), the slave twin of SdoClient: expedited, segmented and block
// transfers in both directions over an object dictionary the application provides. Driven by
// received frames and polled for timeouts; one transfer at a time, as the standard has it.

#include <chrono>
#include <cstdint>
#include <span>
#include <system_error>
#include <vector>

#include "joule/canopen/bus.hpp"
#include "joule/canopen/cia301.hpp"
#include "joule/canopen/sdo_abort.hpp"

namespace joule::canopen::slave {

// What the server reads and writes. Errors are SdoAbort codes (kObjectDoesNotExist,
// kSubIndexDoesNotExist, kReadOfWriteOnly, kWriteOfReadOnly, kLengthMismatch, kValueTooHigh, ...).
class ObjectDictionary {
 public:
  virtual ~ObjectDictionary() = default;
  virtual std::error_code read(std::uint16_t index, std::uint8_t sub, std::vector<std::uint8_t>& out) = 0;
  virtual std::error_code write(std::uint16_t index, std::uint8_t sub, std::span<const std::uint8_t> data) = 0;
};

struct SdoServerConfig {
  std::chrono::milliseconds timeout{1000};  // for the client's next request within a transfer
  std::uint8_t block_size = 127;            // segments per block the server accepts on block download
};

struct SdoServerStats {
  std::uint64_t completed = 0;
  std::uint64_t aborted_by_client = 0;
  std::uint64_t aborted_locally = 0;
  std::uint64_t bad_frames = 0;
};

class SdoServer {
 public:
  using TimePoint = std::chrono::steady_clock::time_point;

  SdoServer(Bus& bus, NodeId node, ObjectDictionary& od, const SdoServerConfig& config = {});

  // A received frame; true when it was an SDO request to this node.
  bool on_frame(const Frame& frame, TimePoint now);
  void poll(TimePoint now);
  bool busy() const noexcept { return state_ != State::kIdle; }
  const SdoServerStats& stats() const noexcept { return stats_; }

 private:
  enum class State {
    kIdle,
    kUploadSegment,
    kDownloadSegment,
    kBlockDownload,
    kBlockDownloadEnd,
    kBlockUploadStart,
    kBlockUploadAck,
    kBlockUploadEnd
  };

  void handle(const Frame& f);
  void respond(std::uint8_t command, std::span<const std::uint8_t, 7> rest);
  void respond_multiplexed(std::uint8_t command, std::uint32_t value);
  void abort(SdoAbort code);
  void finish() noexcept;
  void send_upload_block();
  void on_block_download_segment(const Frame& f, std::uint8_t b0);
  void on_initiate_upload(std::uint16_t index, std::uint8_t sub);
  void on_upload_segment(std::uint8_t b0);
  void on_initiate_download(const Frame& f, std::uint8_t b0, std::uint16_t index, std::uint8_t sub);
  void on_download_segment(const Frame& f, std::uint8_t b0);
  void on_block_download(const Frame& f, std::uint8_t b0, std::uint16_t index, std::uint8_t sub);
  void on_block_upload(const Frame& f, std::uint8_t b0, std::uint16_t index, std::uint8_t sub);

  Bus& bus_;
  NodeId node_;
  ObjectDictionary& od_;
  SdoServerConfig config_;
  State state_ = State::kIdle;
  std::uint16_t index_ = 0;
  std::uint8_t sub_ = 0;
  std::vector<std::uint8_t> data_;
  std::size_t offset_ = 0;
  std::size_t expected_size_ = 0;
  bool size_indicated_ = false;
  bool toggle_ = false;
  bool client_crc_ = false;
  std::uint8_t block_size_ = 0;
  std::uint8_t sequence_ = 0;
  std::uint8_t sent_in_block_ = 0;
  bool last_seen_ = false;
  TimePoint deadline_{};
  SdoServerStats stats_{};
};

}  // namespace joule::canopen::slave
