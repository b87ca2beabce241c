// SPDX-License-Identifier: Apache-2.0
#include "joule/canopen/slave/sdo_server.hpp"

#include <algorithm>
#include <array>

#include "joule/canopen/little_endian.hpp"
#include "joule/canopen/sdo_client.hpp"  // sdo_block_crc, sdo_block_ack_error, sdo_block_end

namespace joule::canopen::slave {
namespace {

std::uint32_t le32(const Frame& f, std::size_t at) noexcept { return load_le32(f.payload().subspan(at)); }

constexpr std::array<std::uint8_t, 7> kNothing{};

}  // namespace

SdoServer::SdoServer(Bus& bus, NodeId node, ObjectDictionary& od, const SdoServerConfig& config)
    : bus_(bus), node_(node), od_(od), config_(config) {}

void SdoServer::respond(std::uint8_t command, std::span<const std::uint8_t, 7> rest) {
  std::array<std::uint8_t, 8> b{command};
  std::copy(rest.begin(), rest.end(), b.begin() + 1);
  (void)bus_.send(Frame::data(cob::sdo_tx(node_), b));
}

void SdoServer::respond_multiplexed(std::uint8_t command, std::uint32_t value) {
  const std::array<std::uint8_t, 7> rest{static_cast<std::uint8_t>(index_),
                                         static_cast<std::uint8_t>(index_ >> 8),
                                         sub_,
                                         static_cast<std::uint8_t>(value),
                                         static_cast<std::uint8_t>(value >> 8),
                                         static_cast<std::uint8_t>(value >> 16),
                                         static_cast<std::uint8_t>(value >> 24)};
  respond(command, rest);
}

void SdoServer::abort(SdoAbort code) {
  respond_multiplexed(sdo::kAbort, static_cast<std::uint32_t>(code));
  ++stats_.aborted_locally;
  state_ = State::kIdle;
}

void SdoServer::finish() noexcept {
  ++stats_.completed;
  state_ = State::kIdle;
}

bool SdoServer::on_frame(const Frame& f, TimePoint now) {
  if (f.kind() != FrameKind::kData || f.extended() || f.id() != cob::sdo_rx(node_)) return false;
  if (f.dlc() != 8) {
    ++stats_.bad_frames;
    return true;
  }
  deadline_ = now + config_.timeout;
  handle(f);
  return true;
}

void SdoServer::poll(TimePoint now) {
  if (busy() && now >= deadline_) abort(SdoAbort::kProtocolTimedOut);
}

void SdoServer::send_upload_block() {
  std::size_t pos = offset_;
  sent_in_block_ = 0;
  for (std::uint8_t seq = 1; seq <= block_size_; ++seq) {
    const std::size_t len = std::min<std::size_t>(7, data_.size() - pos);
    const bool last = pos + len == data_.size();
    std::array<std::uint8_t, 7> rest{};
    std::copy_n(data_.begin() + static_cast<std::ptrdiff_t>(pos), len, rest.begin());
    respond(static_cast<std::uint8_t>((last ? sdo::kLastBlockSegment : 0) | seq), rest);
    pos += len;
    sent_in_block_ = seq;
    if (last) {
      last_seen_ = true;
      break;
    }
  }
}

void SdoServer::handle(const Frame& f) {
  const std::uint8_t b0 = f[0];
  if (b0 == sdo::kAbort) {  // the client aborts: nothing to answer
    if (busy()) ++stats_.aborted_by_client;
    state_ = State::kIdle;
    return;
  }
  if (state_ == State::kBlockDownload) return on_block_download_segment(f, b0);
  const std::uint8_t ccs = b0 >> 5;
  const auto index = static_cast<std::uint16_t>(f[1] | f[2] << 8);
  const std::uint8_t sub = f[3];
  switch (ccs) {
    case 2: return on_initiate_upload(index, sub);
    case 3: return on_upload_segment(b0);
    case 1: return on_initiate_download(f, b0, index, sub);
    case 0: return on_download_segment(f, b0);
    case 6: return on_block_download(f, b0, index, sub);
    case 5: return on_block_upload(f, b0, index, sub);
    default:  // answer with the multiplexer the request carried
      index_ = index;
      sub_ = sub;
      return abort(SdoAbort::kInvalidCommandSpecifier);
  }
}

// Block download segments carry a sequence number in byte 0, not a command specifier.
void SdoServer::on_block_download_segment(const Frame& f, std::uint8_t b0) {
  const std::uint8_t seq = b0 & 0x7F;
  const bool last = (b0 & sdo::kLastBlockSegment) != 0;
  if (seq == sequence_ + 1) {
    data_.insert(data_.end(), f.payload().begin() + 1, f.payload().end());
    sequence_ = seq;
    last_seen_ = last;
  }
  if (seq >= block_size_ || last) {
    const std::array<std::uint8_t, 7> rest{sequence_, config_.block_size};
    respond(sdo::kScsBlockDownload | sdo::kBlockAck, rest);
    state_ = last_seen_ ? State::kBlockDownloadEnd : State::kBlockDownload;
    sequence_ = 0;
    block_size_ = config_.block_size;
  }
}

// Initiate upload: expedited up to 4 bytes, else segmented.
void SdoServer::on_initiate_upload(std::uint16_t index, std::uint8_t sub) {
  index_ = index;
  sub_ = sub;
  data_.clear();
  if (std::error_code ec = od_.read(index_, sub_, data_)) return abort(static_cast<SdoAbort>(ec.value()));
  if (!data_.empty() && data_.size() <= 4) {
    std::uint32_t v = 0;
    for (std::size_t i = 0; i < data_.size(); ++i) v |= std::uint32_t{data_[i]} << (8 * i);
    respond_multiplexed(static_cast<std::uint8_t>(sdo::kScsUploadInitiate | sdo::kExpedited | sdo::kSizeIndicated |
                                                  sdo::unused_bytes(4 - data_.size(), 2)),
                        v);
    return finish();
  }
  respond_multiplexed(sdo::kScsUploadInitiate | sdo::kSizeIndicated, static_cast<std::uint32_t>(data_.size()));
  offset_ = 0;
  toggle_ = false;
  state_ = State::kUploadSegment;
}

// Upload segment: the next 7 bytes, with the toggle bit.
void SdoServer::on_upload_segment(std::uint8_t b0) {
  if (state_ != State::kUploadSegment) return abort(SdoAbort::kInvalidCommandSpecifier);
  if (((b0 & 0x10) != 0) != toggle_) return abort(SdoAbort::kToggleBitNotAlternated);
  const std::size_t len = std::min<std::size_t>(7, data_.size() - offset_);
  const bool last = offset_ + len == data_.size();
  std::array<std::uint8_t, 7> rest{};
  std::copy_n(data_.begin() + static_cast<std::ptrdiff_t>(offset_), len, rest.begin());
  respond(static_cast<std::uint8_t>(sdo::kScsUploadSegment | (toggle_ ? sdo::kToggle : 0) |
                                    sdo::unused_bytes(7 - len, 1) | (last ? sdo::kNoMoreSegments : 0)),
          rest);
  offset_ += len;
  toggle_ = !toggle_;
  if (last) finish();
}

// Initiate download: expedited (written at once) or segmented.
void SdoServer::on_initiate_download(const Frame& f, std::uint8_t b0, std::uint16_t index, std::uint8_t sub) {
  index_ = index;
  sub_ = sub;
  if ((b0 & sdo::kExpedited) != 0) {
    const std::size_t n = (b0 & sdo::kSizeIndicated) != 0 ? 4U - ((b0 >> 2) & 3U) : 4U;
    if (std::error_code ec = od_.write(index_, sub_, f.payload().subspan(4, n)))
      return abort(static_cast<SdoAbort>(ec.value()));
    respond_multiplexed(sdo::kScsDownloadInitiate, 0);
    return finish();
  }
  size_indicated_ = (b0 & sdo::kSizeIndicated) != 0;
  expected_size_ = size_indicated_ ? le32(f, 4) : 0;
  data_.clear();
  toggle_ = false;
  respond_multiplexed(sdo::kScsDownloadInitiate, 0);
  state_ = State::kDownloadSegment;
}

// Download segment: appended, written with the last one.
void SdoServer::on_download_segment(const Frame& f, std::uint8_t b0) {
  if (state_ != State::kDownloadSegment) return abort(SdoAbort::kInvalidCommandSpecifier);
  if (((b0 & 0x10) != 0) != toggle_) return abort(SdoAbort::kToggleBitNotAlternated);
  const std::size_t len = 7U - ((b0 >> 1) & 7U);
  data_.insert(data_.end(), f.payload().begin() + 1, f.payload().begin() + 1 + static_cast<std::ptrdiff_t>(len));
  if (size_indicated_ && data_.size() > expected_size_) return abort(SdoAbort::kLengthTooHigh);
  const std::uint8_t ack = sdo::kScsDownloadSegment | (toggle_ ? sdo::kToggle : 0);
  toggle_ = !toggle_;
  if ((b0 & sdo::kNoMoreSegments) != 0) {
    if (size_indicated_ && data_.size() != expected_size_) return abort(SdoAbort::kLengthTooLow);
    if (std::error_code ec = od_.write(index_, sub_, data_)) return abort(static_cast<SdoAbort>(ec.value()));
    respond(ack, kNothing);
    return finish();
  }
  respond(ack, kNothing);
}

// Block download: initiate, or end (unused bytes, size, CRC) and write.
void SdoServer::on_block_download(const Frame& f, std::uint8_t b0, std::uint16_t index, std::uint8_t sub) {
  if ((b0 & sdo::kBlockEnd) == 0) {
    index_ = index;
    sub_ = sub;
    client_crc_ = (b0 & sdo::kBlockCrc) != 0;
    size_indicated_ = (b0 & sdo::kBlockSizeIndicated) != 0;
    expected_size_ = size_indicated_ ? le32(f, 4) : 0;
    data_.clear();
    sequence_ = 0;
    last_seen_ = false;
    block_size_ = config_.block_size;
    respond_multiplexed(sdo::kScsBlockDownload | sdo::kBlockCrc, config_.block_size);  // blksize in byte 4
    state_ = State::kBlockDownload;
    return;
  }
  if (state_ != State::kBlockDownloadEnd) return abort(SdoAbort::kInvalidCommandSpecifier);
  const std::size_t unused = (b0 >> 2) & 7U;
  if (unused > data_.size()) return abort(SdoAbort::kLengthTooLow);
  data_.resize(data_.size() - unused);
  if (size_indicated_ && data_.size() != expected_size_) return abort(SdoAbort::kLengthMismatch);
  if (client_crc_ && sdo_block_crc(data_) != (f[1] | f[2] << 8)) return abort(SdoAbort::kCrcError);
  if (std::error_code ec = od_.write(index_, sub_, data_)) return abort(static_cast<SdoAbort>(ec.value()));
  respond(sdo::kScsBlockDownload | sdo::kBlockEnd, kNothing);
  return finish();
}

// Block upload: initiate, start, a block's acknowledgement, end.
void SdoServer::on_block_upload(const Frame& f, std::uint8_t b0, std::uint16_t index, std::uint8_t sub) {
  switch (b0 & 0x03) {
    case 0: {
      index_ = index;
      sub_ = sub;
      client_crc_ = (b0 & sdo::kBlockCrc) != 0;
      if (f[4] < 1 || f[4] > 127) return abort(SdoAbort::kInvalidBlockSize);
      block_size_ = f[4];
      data_.clear();
      if (std::error_code ec = od_.read(index_, sub_, data_)) return abort(static_cast<SdoAbort>(ec.value()));
      respond_multiplexed(sdo::kScsBlockUpload | sdo::kBlockCrc | sdo::kBlockSizeIndicated,
                          static_cast<std::uint32_t>(data_.size()));
      offset_ = 0;
      last_seen_ = false;
      state_ = State::kBlockUploadStart;
      return;
    }
    case 3:
      if (state_ != State::kBlockUploadStart) return abort(SdoAbort::kInvalidCommandSpecifier);
      send_upload_block();
      state_ = State::kBlockUploadAck;
      return;
    case 2: {
      if (state_ != State::kBlockUploadAck) return abort(SdoAbort::kInvalidCommandSpecifier);
      if (const auto bad = sdo_block_ack_error(f, sent_in_block_)) return abort(*bad);
      const std::uint8_t ackseq = f[1];
      const bool all = last_seen_ && ackseq == sent_in_block_;
      offset_ = std::min(data_.size(), offset_ + 7U * ackseq);
      block_size_ = f[2];
      if (all) {
        const SdoBlockEnd end = sdo_block_end(data_, client_crc_);
        respond(static_cast<std::uint8_t>(sdo::kScsBlockUpload | sdo::kBlockEnd | sdo::unused_bytes(end.unused, 2)),
                end.rest);
        state_ = State::kBlockUploadEnd;
        return;
      }
      last_seen_ = false;
      send_upload_block();
      return;
    }
    default:
      if (state_ != State::kBlockUploadEnd) return abort(SdoAbort::kInvalidCommandSpecifier);
      return finish();
  }
}

}  // namespace joule::canopen::slave
