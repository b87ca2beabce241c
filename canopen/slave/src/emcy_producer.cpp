// SPDX-License-Identifier: Apache-2.0
#include "joule/canopen/slave/emcy_producer.hpp"

namespace joule::canopen::slave {

EmcyProducer::EmcyProducer(Bus& bus, NodeId node, Dictionary& d) : bus_(bus), node_(node), od_(d) {
  if (!d.find(od::kErrorRegister, 0))
    d.add(od::kErrorRegister, 0, "Error register", DataType::kUnsigned8, Access::kReadOnly, 0, true);
  auto& count = d.add(od::kPreDefinedErrorField, 0, "Number of errors", DataType::kUnsigned8, Access::kReadWrite, 0);
  count.on_write = [this](const ObjectEntry& e) -> std::error_code {
    if (e.value[0] != 0) return SdoAbort::kInvalidValue;  // only 0 may be written: clear the history
    for (std::uint8_t s = 1; s <= kHistory; ++s) od_.set_int(od::kPreDefinedErrorField, s, 0);
    return {};
  };
  for (std::uint8_t s = 1; s <= kHistory; ++s) {
    d.add(od::kPreDefinedErrorField, s, "Standard error field", DataType::kUnsigned32, Access::kReadOnly, 0);
  }
  d.add(od::kCobIdEmcy, 0, "COB-ID EMCY", DataType::kUnsigned32, Access::kReadWrite, cob::emcy(node));
  d.add(od::kInhibitTimeEmcy, 0, "Inhibit time EMCY", DataType::kUnsigned16, Access::kReadWrite, 0);
}

void EmcyProducer::send(std::uint16_t code, std::uint8_t reg, const std::array<std::uint8_t, 5>& m, TimePoint now) {
  last_sent_ = now;
  const auto id = static_cast<std::uint32_t>(od_.get_int(od::kCobIdEmcy, 0));
  if (silent_ || (id & 0x8000'0000U) != 0) return;
  const std::array<std::uint8_t, 8> b{
      static_cast<std::uint8_t>(code), static_cast<std::uint8_t>(code >> 8), reg, m[0], m[1], m[2], m[3], m[4]};
  std::error_code ec;
  (void)bus_.send(Frame::data(id & kMaxStandardId, b, IdFormat::kStandard, ec));
}

void EmcyProducer::raise(std::uint16_t code, std::uint8_t bits, TimePoint now, std::array<std::uint8_t, 5> m) {
  const auto reg = static_cast<std::uint8_t>(od_.get_int(od::kErrorRegister, 0) | bits | error_register::kGeneric);
  od_.set_int(od::kErrorRegister, 0, reg);
  for (std::uint8_t s = kHistory; s > 1; --s) {
    od_.set_int(od::kPreDefinedErrorField, s, od_.get_int(od::kPreDefinedErrorField, static_cast<std::uint8_t>(s - 1)));
  }
  od_.set_int(od::kPreDefinedErrorField, 1, code);
  od_.set_int(od::kPreDefinedErrorField, 0,
              std::min<std::int64_t>(kHistory, od_.get_int(od::kPreDefinedErrorField, 0) + 1));
  const auto inhibit = std::chrono::microseconds{100 * od_.get_int(od::kInhibitTimeEmcy, 0)};
  if (last_sent_ && now - *last_sent_ < inhibit) {
    pending_ = Pending{code, reg, m};
    return;
  }
  send(code, reg, m, now);
}

void EmcyProducer::clear(TimePoint now) {
  od_.set_int(od::kErrorRegister, 0, 0);
  pending_.reset();
  send(0x0000, 0, {}, now);
}

void EmcyProducer::poll(TimePoint now) {
  if (!pending_) return;
  const auto inhibit = std::chrono::microseconds{100 * od_.get_int(od::kInhibitTimeEmcy, 0)};
  if (last_sent_ && now - *last_sent_ < inhibit) return;
  const Pending p = *pending_;
  pending_.reset();
  send(p.code, p.reg, p.manufacturer, now);
}

}  // namespace joule::canopen::slave
