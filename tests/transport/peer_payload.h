// Deterministic payloads for the multi-process tests: a 16-byte tag (magic, sender, sequence,
// length) then bytes derived from (sender, sequence), so a receiver can check every byte.
#pragma once

#include <cstdint>
#include <span>
#include <vector>

#include "SparseBevPubSubTypes.h"
#include "fadelink/core/status.h"

namespace fadelink::transport_test {

inline constexpr uint32_t kPeerMagic = 0x50544C46;  // "FLTP"

inline uint8_t PeerByte(uint32_t sender, uint32_t seq, uint64_t i) {
  uint64_t z = (uint64_t{sender} << 32 | seq) * 0x9e3779b97f4a7c15ULL + i * 0xbf58476d1ce4e5b9ULL;
  z ^= z >> 29;
  return static_cast<uint8_t>(z ^ (z >> 17));
}

inline void PutU32(uint8_t* p, uint32_t v) {
  for (int b = 0; b < 4; ++b) p[b] = static_cast<uint8_t>(v >> (8 * b));
}
inline uint32_t GetU32(const uint8_t* p) {
  return uint32_t{p[0]} | uint32_t{p[1]} << 8 | uint32_t{p[2]} << 16 | uint32_t{p[3]} << 24;
}

inline void MakePeerPayload(uint32_t sender, uint32_t seq, uint64_t bytes,
                            std::vector<uint8_t>* out) {
  out->resize(bytes < 16 ? 16 : bytes);
  uint8_t* p = out->data();
  PutU32(p, kPeerMagic);
  PutU32(p + 4, sender);
  PutU32(p + 8, seq);
  PutU32(p + 12, static_cast<uint32_t>(out->size()));
  for (uint64_t i = 16; i < out->size(); ++i) p[i] = PeerByte(sender, seq, i);
}

// full = false: the tag only (the validator); full = true: every byte (the intact check).
inline Status CheckPeerPayload(uint32_t sender, uint32_t seq, std::span<const uint8_t> p,
                               bool full) {
  if (p.size() < 16) return Status(StatusCode::kTruncated, "peer payload shorter than its tag");
  if (GetU32(p.data()) != kPeerMagic) return Status(StatusCode::kBadMagic, "peer payload magic");
  if (GetU32(p.data() + 4) != sender || GetU32(p.data() + 8) != seq ||
      GetU32(p.data() + 12) != p.size()) {
    return Status(StatusCode::kCorrupt, "peer payload tag disagrees with the header");
  }
  if (full) {
    for (uint64_t i = 16; i < p.size(); ++i) {
      if (p[i] != PeerByte(sender, seq, i))
        return Status(StatusCode::kChecksumMismatch, "peer payload byte");
    }
  }
  return OkStatus();
}

// A valid SparseBev sample as CDR (for transport::RawPublisher) claiming `sender`, with a
// peer payload of 64 B for `sequence`, stamped `stamp_ns`: what a made-up sender would send.
inline std::vector<uint8_t> SpoofedSampleCdr(uint32_t sender, uint32_t sequence = 0,
                                             int64_t stamp_ns = 0) {
  fadelink::msg::SparseBev m;
  m.sender(sender);
  m.sequence_number(sequence);
  m.header().stamp().sec(static_cast<int32_t>(stamp_ns / 1'000'000'000));
  m.header().stamp().nanosec(static_cast<uint32_t>(stamp_ns % 1'000'000'000));
  m.sent_ns(stamp_ns);
  std::vector<uint8_t> tagged;
  MakePeerPayload(sender, sequence, 64, &tagged);
  m.payload(tagged);
  fadelink::msg::SparseBevPubSubType type;
  eprosima::fastrtps::rtps::SerializedPayload_t cdr(type.m_typeSize);
  if (!type.serialize(&m, &cdr)) return {};
  return std::vector<uint8_t>(cdr.data, cdr.data + cdr.length);
}

// Bytes that are not a SparseBev sample: a CDR encapsulation then a length field pointing far
// past the end.
inline std::vector<uint8_t> GarbageCdr(uint32_t sender, int n) {
  std::vector<uint8_t> g = {0x00, 0x01, 0x00, 0x00};
  for (int i = 0; i < 12 + n % 7; ++i) g.push_back(static_cast<uint8_t>(0xFF - i));
  return g;
}

}  // namespace fadelink::transport_test
