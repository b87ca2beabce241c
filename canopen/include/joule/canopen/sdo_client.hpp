// SPDX-License-Identifier: Apache-2.0
#pragma once
// SDO client (CiA 301, 7.2.4): expedited, segmented and block transfers, upload and download,
// for one server node. Non-blocking: start a transfer, feed it the frames the bus receives and
// poll it for timeouts. One transfer per server at a time; a client per node lets several nodes
// transfer concurrently. Transfer buffers are allocated when a transfer starts, never per frame.

#include <array>
#include <chrono>
#include <cstdint>
#include <optional>
#include <span>
#include <system_error>
#include <vector>

#include "joule/canopen/bus.hpp"
#include "joule/canopen/cia301.hpp"
#include "joule/canopen/sdo_abort.hpp"

namespace joule::canopen {

struct SdoConfig {
  std::chrono::milliseconds timeout{1000};  // for every answer the client waits for
  unsigned retries = 1;                     // re-sends of an initiate request that got no answer
  std::uint8_t block_size = 127;            // segments per block the client accepts (block upload)
  std::size_t block_threshold = 64;         // kAuto downloads larger than this use block transfer
};

// kAuto: expedited or segmented, block for downloads above the threshold. kSegmented includes
// expedited (up to 4 bytes).
enum class SdoMode { kAuto, kSegmented, kBlock };

struct SdoStats {
  std::uint64_t completed = 0;
  std::uint64_t aborted_by_server = 0;
  std::uint64_t aborted_locally = 0;  // protocol errors and timeouts; an abort frame was sent
  std::uint64_t retries = 0;
  std::uint64_t bad_frames = 0;  // wrong DLC, an answer that fits no transfer, or a late one of an earlier transfer
};

// The 16-bit CRC of block transfers (CRC-16/XMODEM: polynomial 0x1021, initial value 0).
std::uint16_t sdo_block_crc(std::span<const std::uint8_t> data, std::uint16_t crc = 0) noexcept;

// Both sides of a block transfer, in one place: a block acknowledgement (ackseq in byte 1, the next
// block size in byte 2) checked against the segments sent in the block, and the end of a transfer
// of `data`: the unused bytes of its last segment (n, for bits 4..2 of the command byte) and the
// CRC in bytes 1-2 when the other side asked for it.
std::optional<SdoAbort> sdo_block_ack_error(const Frame& ack, std::uint8_t sent) noexcept;
struct SdoBlockEnd {
  std::uint8_t unused = 0;
  std::array<std::uint8_t, 7> rest{};
};
SdoBlockEnd sdo_block_end(std::span<const std::uint8_t> data, bool with_crc) noexcept;

class SdoClient {
 public:
  using TimePoint = std::chrono::steady_clock::time_point;

  SdoClient(Bus& bus, NodeId server, const SdoConfig& config = {});

  // Start a transfer. std::errc::device_or_resource_busy while one is running; a send error as is.
  std::error_code start_upload(std::uint16_t index, std::uint8_t sub, TimePoint now, SdoMode mode = SdoMode::kAuto);
  std::error_code start_download(std::uint16_t index, std::uint8_t sub, std::span<const std::uint8_t> data,
                                 TimePoint now, SdoMode mode = SdoMode::kAuto);

  // A received frame; true when it was this server's SDO response (consumed).
  bool on_frame(const Frame& frame, TimePoint now) noexcept;
  // Times out a transfer whose answer is late: re-sends an initiate while retries remain, else
  // aborts with "SDO protocol timed out".
  void poll(TimePoint now) noexcept;
  // Aborts a running transfer locally (sends the abort frame).
  void abort(SdoAbort code) noexcept;

  bool busy() const noexcept { return state_ != State::kIdle; }
  TimePoint deadline() const noexcept { return deadline_; }
  // The outcome of the last finished transfer: empty on success, an SdoAbort code otherwise.
  std::error_code result() const noexcept { return result_; }
  bool aborted_by_server() const noexcept { return remote_abort_; }
  // The bytes of the last upload.
  const std::vector<std::uint8_t>& data() const noexcept { return data_; }
  NodeId server() const noexcept { return server_; }
  const SdoStats& stats() const noexcept { return stats_; }

 private:
  enum class State {
    kIdle,
    kUploadInitiate,
    kUploadSegment,
    kDownloadInitiate,
    kDownloadSegment,
    kBlockDownloadInitiate,
    kBlockDownloadAck,
    kBlockDownloadEnd,
    kBlockUploadInitiate,
    kBlockUploadData,
    kBlockUploadEnd,
  };

  std::error_code begin(std::uint16_t index, std::uint8_t sub, State state, TimePoint now) noexcept;
  std::error_code send(std::uint8_t command, std::span<const std::uint8_t, 7> rest) noexcept;
  std::error_code send_multiplexed(std::uint8_t command, std::uint32_t value) noexcept;
  std::error_code send_initiate() noexcept;
  std::error_code send_download_segment() noexcept;
  std::error_code send_block() noexcept;
  void handle(const Frame& frame) noexcept;
  // handle()'s steps by state (a std::bad_alloc they throw, handle() turns into an abort)
  void on_upload_initiate(const Frame& f, std::uint8_t b0, bool multiplexer_ok);
  void on_upload_segment(const Frame& f, std::uint8_t b0);
  void on_download_initiate(std::uint8_t b0, bool multiplexer_ok);
  void on_download_segment(std::uint8_t b0);
  void on_block_download_initiate(const Frame& f, std::uint8_t b0, bool multiplexer_ok);
  void on_block_download_ack(const Frame& f, std::uint8_t b0);
  void on_block_upload_initiate(const Frame& f, std::uint8_t b0, bool multiplexer_ok);
  void on_block_upload_data(const Frame& f, std::uint8_t b0);
  void on_block_upload_end(const Frame& f, std::uint8_t b0);
  void finish(std::error_code result, bool remote) noexcept;
  void fail(SdoAbort code) noexcept;  // local abort: frame to the server, transfer over
  void stale() noexcept;              // an earlier transfer's late answer: ignored, counted

  Bus& bus_;
  NodeId server_;
  SdoConfig config_;
  State state_ = State::kIdle;
  bool block_ = false;
  std::uint16_t index_ = 0;
  std::uint8_t sub_ = 0;
  std::vector<std::uint8_t> data_;  // download source or upload destination
  std::size_t offset_ = 0;          // download: bytes sent and acknowledged
  std::size_t expected_size_ = 0;   // upload: size the server indicated
  bool size_indicated_ = false;
  bool toggle_ = false;
  bool server_crc_ = false;
  std::uint8_t block_size_ = 0;  // segments in the current block
  std::uint8_t sequence_ = 0;    // block upload: last segment received in order
  bool last_segment_seen_ = false;
  std::size_t block_start_ = 0;  // block download: offset of the current block
  unsigned retries_left_ = 0;
  TimePoint now_{};
  TimePoint deadline_{};
  std::error_code result_{};
  bool remote_abort_ = false;
  bool stale_ = false;  // the frame being handled belonged to an earlier transfer
  SdoStats stats_{};
};

// For tools and setup code: drives one transfer on `bus` to its end, with the steady clock.
// Frames for other nodes are dropped. Returns the result.
std::error_code sdo_upload(Bus& bus, NodeId node, std::uint16_t index, std::uint8_t sub, std::vector<std::uint8_t>& out,
                           const SdoConfig& config = {}, SdoMode mode = SdoMode::kAuto);
std::error_code sdo_download(Bus& bus, NodeId node, std::uint16_t index, std::uint8_t sub,
                             std::span<const std::uint8_t> data, const SdoConfig& config = {},
                             SdoMode mode = SdoMode::kAuto);

}  // namespace joule::canopen
