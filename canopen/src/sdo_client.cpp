// SPDX-License-Identifier: Apache-2.0
#include "joule/canopen/sdo_client.hpp"

#include "joule/canopen/little_endian.hpp"

#include <algorithm>
#include <array>
#include <new>

namespace joule::canopen {
namespace {

// The command bytes this client sends and the server's it expects (cia301.hpp names them).
constexpr std::uint8_t kAbort = sdo::kAbort;
constexpr std::uint8_t kUploadInitiate = sdo::kCcsUploadInitiate;
constexpr std::uint8_t kUploadSegment = sdo::kCcsUploadSegment;
constexpr std::uint8_t kDownloadInitiateSized = sdo::kCcsDownloadInitiate | sdo::kSizeIndicated;
constexpr std::uint8_t kDownloadExpedited = sdo::kCcsDownloadInitiate | sdo::kExpedited | sdo::kSizeIndicated;
constexpr std::uint8_t kBlockDownloadInitiate = sdo::kCcsBlockDownload | sdo::kBlockCrc | sdo::kBlockSizeIndicated;
constexpr std::uint8_t kBlockDownloadEnd = sdo::kCcsBlockDownload | sdo::kBlockEnd;
constexpr std::uint8_t kBlockUploadInitiate = sdo::kCcsBlockUpload | sdo::kBlockCrc;
constexpr std::uint8_t kBlockUploadStart = sdo::kCcsBlockUpload | sdo::kBlockUploadStart;
constexpr std::uint8_t kBlockUploadAck = sdo::kCcsBlockUpload | sdo::kBlockAck;
constexpr std::uint8_t kBlockUploadEnd = sdo::kCcsBlockUpload | sdo::kBlockEnd;
constexpr std::uint8_t kScsMask = sdo::kSpecifierMask;
constexpr std::uint8_t kScsUploadInitiate = sdo::kScsUploadInitiate;
constexpr std::uint8_t kScsUploadSegment = sdo::kScsUploadSegment;
constexpr std::uint8_t kScsDownloadInitiate = sdo::kScsDownloadInitiate;
constexpr std::uint8_t kScsDownloadSegment = sdo::kScsDownloadSegment;
constexpr std::uint8_t kScsBlockDownload = sdo::kScsBlockDownload;
constexpr std::uint8_t kScsBlockUpload = sdo::kScsBlockUpload;
static_assert(kDownloadExpedited == 0x23 && kBlockDownloadInitiate == 0xC6 && kBlockUploadInitiate == 0xA4 &&
              kBlockUploadStart == 0xA3 && kBlockUploadAck == 0xA2 && kBlockUploadEnd == 0xA1 &&
              kBlockDownloadEnd == 0xC1);
constexpr std::size_t kMaxReserve = 1 << 20;  // an indicated size is a hint, not a promise

std::uint32_t le32(const Frame& f, std::size_t at) noexcept { return load_le32(f.payload().subspan(at)); }

}  // namespace

std::uint16_t sdo_block_crc(std::span<const std::uint8_t> data, std::uint16_t crc) noexcept {
  for (std::uint8_t byte : data) {
    crc = static_cast<std::uint16_t>(crc ^ (std::uint16_t{byte} << 8));
    for (int bit = 0; bit < 8; ++bit) {
      crc = (crc & 0x8000U) != 0 ? static_cast<std::uint16_t>((crc << 1) ^ 0x1021U)
                                 : static_cast<std::uint16_t>(crc << 1);
    }
  }
  return crc;
}

std::optional<SdoAbort> sdo_block_ack_error(const Frame& ack, std::uint8_t sent) noexcept {
  if (ack[1] > sent) return SdoAbort::kInvalidSequenceNumber;
  if (ack[2] < 1 || ack[2] > 127) return SdoAbort::kInvalidBlockSize;
  return std::nullopt;
}

SdoBlockEnd sdo_block_end(std::span<const std::uint8_t> data, bool with_crc) noexcept {
  const std::size_t tail = data.size() % 7;
  SdoBlockEnd end;
  end.unused = static_cast<std::uint8_t>(data.empty() ? 7 : (tail == 0 ? 0 : 7 - tail));
  const std::uint16_t crc = with_crc ? sdo_block_crc(data) : 0;
  end.rest[0] = static_cast<std::uint8_t>(crc);
  end.rest[1] = static_cast<std::uint8_t>(crc >> 8);
  return end;
}

SdoClient::SdoClient(Bus& bus, NodeId server, const SdoConfig& config) : bus_(bus), server_(server), config_(config) {}

std::error_code SdoClient::send(std::uint8_t command, std::span<const std::uint8_t, 7> rest) noexcept {
  std::array<std::uint8_t, 8> bytes{command};
  std::copy(rest.begin(), rest.end(), bytes.begin() + 1);
  std::error_code ec;
  const Frame f = Frame::data(cob::sdo_rx(server_), bytes, IdFormat::kStandard, ec);
  if (ec) return ec;
  return bus_.send(f);
}

std::error_code SdoClient::send_multiplexed(std::uint8_t command, std::uint32_t value) noexcept {
  const std::array<std::uint8_t, 7> rest{static_cast<std::uint8_t>(index_),
                                         static_cast<std::uint8_t>(index_ >> 8),
                                         sub_,
                                         static_cast<std::uint8_t>(value),
                                         static_cast<std::uint8_t>(value >> 8),
                                         static_cast<std::uint8_t>(value >> 16),
                                         static_cast<std::uint8_t>(value >> 24)};
  return send(command, rest);
}

std::error_code SdoClient::send_initiate() noexcept {
  switch (state_) {
    case State::kUploadInitiate: return send_multiplexed(kUploadInitiate, 0);
    case State::kBlockUploadInitiate:
      // blksize in byte 4, protocol switch threshold 0 (never switch) in byte 5.
      return send_multiplexed(kBlockUploadInitiate, config_.block_size);
    case State::kDownloadInitiate: {
      const std::size_t n = data_.size();
      if (n >= 1 && n <= 4) {
        std::uint32_t value = 0;
        for (std::size_t i = 0; i < n; ++i) value |= std::uint32_t{data_[i]} << (8 * i);
        return send_multiplexed(static_cast<std::uint8_t>(kDownloadExpedited | ((4 - n) << 2)), value);
      }
      return send_multiplexed(kDownloadInitiateSized, static_cast<std::uint32_t>(n));
    }
    case State::kBlockDownloadInitiate:
      return send_multiplexed(kBlockDownloadInitiate, static_cast<std::uint32_t>(data_.size()));
    default: return {};
  }
}

std::error_code SdoClient::begin(std::uint16_t index, std::uint8_t sub, State state, TimePoint now) noexcept {
  index_ = index;
  sub_ = sub;
  state_ = state;
  retries_left_ = config_.retries;
  now_ = now;
  deadline_ = now + config_.timeout;
  if (std::error_code ec = send_initiate()) {
    state_ = State::kIdle;
    return ec;
  }
  return {};
}

std::error_code SdoClient::start_upload(std::uint16_t index, std::uint8_t sub, TimePoint now, SdoMode mode) {
  if (busy()) return std::make_error_code(std::errc::device_or_resource_busy);
  data_.clear();
  size_indicated_ = false;
  expected_size_ = 0;
  block_ = mode == SdoMode::kBlock;
  return begin(index, sub, block_ ? State::kBlockUploadInitiate : State::kUploadInitiate, now);
}

std::error_code SdoClient::start_download(std::uint16_t index, std::uint8_t sub, std::span<const std::uint8_t> data,
                                          TimePoint now, SdoMode mode) {
  if (busy()) return std::make_error_code(std::errc::device_or_resource_busy);
  if (data.size() > 0xFFFF'FFFFU) return std::make_error_code(std::errc::value_too_large);
  data_.assign(data.begin(), data.end());
  offset_ = 0;
  block_ = mode == SdoMode::kBlock || (mode == SdoMode::kAuto && data.size() > config_.block_threshold);
  return begin(index, sub, block_ ? State::kBlockDownloadInitiate : State::kDownloadInitiate, now);
}

std::error_code SdoClient::send_download_segment() noexcept {
  const std::size_t len = std::min<std::size_t>(7, data_.size() - offset_);
  const bool last = offset_ + len == data_.size();
  std::array<std::uint8_t, 7> rest{};
  std::copy_n(data_.begin() + static_cast<std::ptrdiff_t>(offset_), len, rest.begin());
  const auto command = static_cast<std::uint8_t>((toggle_ ? 0x10 : 0x00) | ((7 - len) << 1) | (last ? 1 : 0));
  return send(command, rest);
}

// Sends the segments of one block from block_start_; the last segment of the data carries c = 1.
std::error_code SdoClient::send_block() noexcept {
  std::size_t pos = block_start_;
  sequence_ = 0;
  last_segment_seen_ = false;
  for (std::uint8_t seq = 1; seq <= block_size_; ++seq) {
    const std::size_t len = std::min<std::size_t>(7, data_.size() - pos);
    const bool last = pos + len == data_.size();
    std::array<std::uint8_t, 7> rest{};
    std::copy_n(data_.begin() + static_cast<std::ptrdiff_t>(pos), len, rest.begin());
    if (std::error_code ec = send(static_cast<std::uint8_t>((last ? 0x80 : 0x00) | seq), rest)) return ec;
    pos += len;
    sequence_ = seq;
    if (last) {
      last_segment_seen_ = true;
      break;
    }
  }
  return {};
}

bool SdoClient::on_frame(const Frame& frame, TimePoint now) noexcept {
  if (frame.kind() != FrameKind::kData || frame.extended() || frame.id() != cob::sdo_tx(server_)) return false;
  if (frame.dlc() != 8 || state_ == State::kIdle) {
    ++stats_.bad_frames;
    return true;
  }
  now_ = now;
  const TimePoint before = deadline_;
  deadline_ = now + config_.timeout;
  stale_ = false;
  handle(frame);
  if (stale_) deadline_ = before;  // a stale answer is no progress: the transfer's timeout stands
  return true;
}

// An answer that belongs to an earlier transfer (one that timed out, answered late by a starved
// server): a segment, or an initiate answer for another object, while this transfer waits for its
// own initiate answer. Counted and ignored, so the late answer does not abort the new transfer.
void SdoClient::stale() noexcept {
  ++stats_.bad_frames;
  stale_ = true;
}

void SdoClient::poll(TimePoint now) noexcept {
  now_ = now;
  if (!busy() || now < deadline_) return;
  const bool initiating = state_ == State::kUploadInitiate || state_ == State::kDownloadInitiate ||
                          state_ == State::kBlockUploadInitiate || state_ == State::kBlockDownloadInitiate;
  if (initiating && retries_left_ > 0) {
    --retries_left_;
    ++stats_.retries;
    deadline_ = now + config_.timeout;
    if (!send_initiate()) return;
  }
  fail(SdoAbort::kProtocolTimedOut);
}

void SdoClient::abort(SdoAbort code) noexcept {
  if (busy()) fail(code);
}

void SdoClient::finish(std::error_code result, bool remote) noexcept {
  state_ = State::kIdle;
  result_ = result;
  remote_abort_ = remote;
  if (!result) {
    ++stats_.completed;
  } else if (remote) {
    ++stats_.aborted_by_server;
  } else {
    ++stats_.aborted_locally;
  }
}

void SdoClient::fail(SdoAbort code) noexcept {
  (void)send_multiplexed(kAbort, static_cast<std::uint32_t>(code));
  finish(code, false);
}

void SdoClient::handle(const Frame& f) noexcept {
  const std::uint8_t b0 = f[0];
  if (b0 == kAbort) {  // in block upload data, 0x80 would be "last segment 0", which is no segment
    finish(static_cast<SdoAbort>(le32(f, 4)), true);
    return;
  }
  const bool multiplexer_ok = (std::uint16_t{f[1]} | std::uint16_t{f[2]} << 8) == index_ && f[3] == sub_;
  try {
    switch (state_) {
      case State::kUploadInitiate: return on_upload_initiate(f, b0, multiplexer_ok);
      case State::kUploadSegment: return on_upload_segment(f, b0);
      case State::kDownloadInitiate: return on_download_initiate(b0, multiplexer_ok);
      case State::kDownloadSegment: return on_download_segment(b0);
      case State::kBlockDownloadInitiate: return on_block_download_initiate(f, b0, multiplexer_ok);
      case State::kBlockDownloadAck: return on_block_download_ack(f, b0);
      case State::kBlockDownloadEnd:
        if (b0 != (kScsBlockDownload | 0x01)) return fail(SdoAbort::kInvalidCommandSpecifier);
        return finish({}, false);
      case State::kBlockUploadInitiate: return on_block_upload_initiate(f, b0, multiplexer_ok);
      case State::kBlockUploadData: return on_block_upload_data(f, b0);
      case State::kBlockUploadEnd: return on_block_upload_end(f, b0);
      case State::kIdle: return;
    }
  } catch (const std::bad_alloc&) {
    fail(SdoAbort::kOutOfMemory);
  } catch (const std::length_error&) {
    fail(SdoAbort::kOutOfMemory);
  }
}

// The server's answer to an upload: expedited data, or the size before segments.
void SdoClient::on_upload_initiate(const Frame& f, std::uint8_t b0, bool multiplexer_ok) {
  if ((b0 & kScsMask) == kScsUploadSegment || ((b0 & kScsMask) == kScsUploadInitiate && !multiplexer_ok))
    return stale();
  if ((b0 & kScsMask) != kScsUploadInitiate) return fail(SdoAbort::kInvalidCommandSpecifier);
  const bool expedited = (b0 & 0x02) != 0, sized = (b0 & 0x01) != 0;
  if (expedited) {
    const std::size_t n = sized ? 4U - ((b0 >> 2) & 0x03U) : 4U;
    data_.assign(f.payload().begin() + 4, f.payload().begin() + 4 + static_cast<std::ptrdiff_t>(n));
    return finish({}, false);
  }
  size_indicated_ = sized;
  expected_size_ = sized ? le32(f, 4) : 0;
  data_.reserve(std::min(expected_size_, kMaxReserve));
  toggle_ = false;
  state_ = State::kUploadSegment;
  const std::array<std::uint8_t, 7> reserved{};
  if (send(kUploadSegment, reserved)) return fail(SdoAbort::kGeneralError);
}

// An upload segment: appended; the last ends the transfer.
void SdoClient::on_upload_segment(const Frame& f, std::uint8_t b0) {
  if ((b0 & kScsMask) != kScsUploadSegment) return fail(SdoAbort::kInvalidCommandSpecifier);
  if (((b0 & 0x10) != 0) != toggle_) return fail(SdoAbort::kToggleBitNotAlternated);
  const std::size_t len = 7U - ((b0 >> 1) & 0x07U);
  data_.insert(data_.end(), f.payload().begin() + 1, f.payload().begin() + 1 + static_cast<std::ptrdiff_t>(len));
  if (size_indicated_ && data_.size() > expected_size_) return fail(SdoAbort::kLengthTooHigh);
  if ((b0 & 0x01) != 0) {
    if (size_indicated_ && data_.size() != expected_size_) return fail(SdoAbort::kLengthTooLow);
    return finish({}, false);
  }
  toggle_ = !toggle_;
  const std::array<std::uint8_t, 7> none{};
  if (send(static_cast<std::uint8_t>(kUploadSegment | (toggle_ ? 0x10 : 0x00)), none))
    return fail(SdoAbort::kGeneralError);
}

// The server took the download: done if expedited, else the first segment.
void SdoClient::on_download_initiate(std::uint8_t b0, bool multiplexer_ok) {
  if ((b0 & 0xEF) == kScsDownloadSegment || (b0 == kScsDownloadInitiate && !multiplexer_ok)) return stale();
  if (b0 != kScsDownloadInitiate) return fail(SdoAbort::kInvalidCommandSpecifier);
  if (data_.size() >= 1 && data_.size() <= 4) return finish({}, false);
  toggle_ = false;
  state_ = State::kDownloadSegment;
  if (send_download_segment()) return fail(SdoAbort::kGeneralError);
}

// A download segment acknowledged: the next one, or done.
void SdoClient::on_download_segment(std::uint8_t b0) {
  if ((b0 & 0xEF) != kScsDownloadSegment) return fail(SdoAbort::kInvalidCommandSpecifier);
  if (((b0 & 0x10) != 0) != toggle_) return fail(SdoAbort::kToggleBitNotAlternated);
  offset_ += std::min<std::size_t>(7, data_.size() - offset_);
  if (offset_ == data_.size()) return finish({}, false);
  toggle_ = !toggle_;
  if (send_download_segment()) return fail(SdoAbort::kGeneralError);
}

// The server took a block download, with its block size: the first block.
void SdoClient::on_block_download_initiate(const Frame& f, std::uint8_t b0, bool multiplexer_ok) {
  if ((b0 & 0xFB) != kScsBlockDownload) return fail(SdoAbort::kInvalidCommandSpecifier);
  if (!multiplexer_ok) return fail(SdoAbort::kGeneralError);
  if (f[4] < 1 || f[4] > 127) return fail(SdoAbort::kInvalidBlockSize);
  server_crc_ = (b0 & 0x04) != 0;
  block_size_ = f[4];
  block_start_ = 0;
  state_ = State::kBlockDownloadAck;
  if (send_block()) return fail(SdoAbort::kGeneralError);
}

// A block acknowledged: the next block from the first segment not received, or the end.
void SdoClient::on_block_download_ack(const Frame& f, std::uint8_t b0) {
  if (b0 != (kScsBlockDownload | 0x02)) return fail(SdoAbort::kInvalidCommandSpecifier);
  if (const auto bad = sdo_block_ack_error(f, sequence_)) return fail(*bad);
  const std::uint8_t ackseq = f[1];
  const bool all_acked = last_segment_seen_ && ackseq == sequence_;
  block_start_ = std::min(data_.size(), block_start_ + 7U * ackseq);
  block_size_ = f[2];
  if (all_acked) {
    const SdoBlockEnd end = sdo_block_end(data_, server_crc_);
    state_ = State::kBlockDownloadEnd;
    if (send(static_cast<std::uint8_t>(kBlockDownloadEnd | (end.unused << 2)), end.rest))
      return fail(SdoAbort::kGeneralError);
    return;
  }
  if (send_block()) return fail(SdoAbort::kGeneralError);
}

// The server took a block upload: start it.
void SdoClient::on_block_upload_initiate(const Frame& f, std::uint8_t b0, bool multiplexer_ok) {
  if ((b0 & 0xF9) != kScsBlockUpload) return fail(SdoAbort::kInvalidCommandSpecifier);
  if (!multiplexer_ok) return fail(SdoAbort::kGeneralError);
  server_crc_ = (b0 & 0x04) != 0;
  size_indicated_ = (b0 & 0x02) != 0;
  expected_size_ = size_indicated_ ? le32(f, 4) : 0;
  data_.reserve(std::min(expected_size_, kMaxReserve));
  sequence_ = 0;
  last_segment_seen_ = false;
  state_ = State::kBlockUploadData;
  const std::array<std::uint8_t, 7> none{};
  if (send(kBlockUploadStart, none)) return fail(SdoAbort::kGeneralError);
}

// A block upload segment, by its sequence number: a block's last one is acknowledged.
void SdoClient::on_block_upload_data(const Frame& f, std::uint8_t b0) {
  const std::uint8_t seq = b0 & 0x7F;
  const bool last = (b0 & 0x80) != 0;
  if (seq == sequence_ + 1) {
    data_.insert(data_.end(), f.payload().begin() + 1, f.payload().end());
    sequence_ = seq;
    last_segment_seen_ = last;
  } else {
    ++stats_.bad_frames;  // lost or repeated: acknowledged below, the server repeats the rest
  }
  if (seq >= config_.block_size || last) {
    const std::array<std::uint8_t, 7> rest{sequence_, config_.block_size};
    const bool done = last_segment_seen_;
    state_ = done ? State::kBlockUploadEnd : State::kBlockUploadData;
    sequence_ = 0;
    if (send(kBlockUploadAck, rest)) return fail(SdoAbort::kGeneralError);
  }
}

// The block upload's end: unused bytes, size and CRC checked.
void SdoClient::on_block_upload_end(const Frame& f, std::uint8_t b0) {
  if ((b0 & 0xE3) != (kScsBlockUpload | 0x01)) return fail(SdoAbort::kInvalidCommandSpecifier);
  const std::size_t unused = (b0 >> 2) & 0x07U;
  if (unused > data_.size()) return fail(SdoAbort::kLengthTooLow);
  data_.resize(data_.size() - unused);
  if (size_indicated_ && data_.size() != expected_size_) return fail(SdoAbort::kLengthMismatch);
  if (server_crc_ && sdo_block_crc(data_) != (std::uint16_t{f[1]} | std::uint16_t{f[2]} << 8)) {
    return fail(SdoAbort::kCrcError);
  }
  const std::array<std::uint8_t, 7> none{};
  (void)send(kBlockUploadEnd, none);
  return finish({}, false);
}

namespace {

std::error_code run(SdoClient& client, Bus& bus, std::error_code started) {
  if (started) return started;
  ReceivedFrame r;
  std::error_code ec;
  while (client.busy()) {
    const auto now = std::chrono::steady_clock::now();
    bus.wait(std::max(client.deadline() - now, std::chrono::steady_clock::duration::zero()), ec);
    if (ec) {
      client.abort(SdoAbort::kGeneralError);
      return ec;
    }
    while (client.busy() && bus.receive(r, ec)) client.on_frame(r.frame, std::chrono::steady_clock::now());
    client.poll(std::chrono::steady_clock::now());
  }
  return client.result();
}

}  // namespace

std::error_code sdo_upload(Bus& bus, NodeId node, std::uint16_t index, std::uint8_t sub, std::vector<std::uint8_t>& out,
                           const SdoConfig& config, SdoMode mode) {
  SdoClient client(bus, node, config);
  const std::error_code ec = run(client, bus, client.start_upload(index, sub, std::chrono::steady_clock::now(), mode));
  if (!ec) out = client.data();
  return ec;
}

std::error_code sdo_download(Bus& bus, NodeId node, std::uint16_t index, std::uint8_t sub,
                             std::span<const std::uint8_t> data, const SdoConfig& config, SdoMode mode) {
  SdoClient client(bus, node, config);
  return run(client, bus, client.start_download(index, sub, data, std::chrono::steady_clock::now(), mode));
}

}  // namespace joule::canopen
