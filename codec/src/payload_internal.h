// The sender block and checksum shared by the object-list and point-cloud formats (payload.h).
// Not installed.
#pragma once

#include <array>
#include <cstdint>
#include <span>
#include <string_view>
#include <vector>

#include "fadelink/codec/payload.h"
#include "fadelink/core/status.h"

namespace fadelink::codec::internal {

struct SenderBlock {
  uint8_t flags = 0;
  uint16_t field = 0;  // bytes 6..7, format specific
  SenderMeta meta;
};

// kInvalidArgument when the pose is not finite or its last row is not 0 0 0 1.
Status CheckSenderMeta(const SenderMeta& meta, std::string_view format);
// Writes the 72-byte block at p (version 1).
void WriteSenderBlock(const std::array<uint8_t, 4>& magic, uint8_t flags, uint16_t field,
                      const SenderMeta& meta, uint8_t* p);
// Checks, in order: magic on whatever bytes are there (kBadMagic), at least 5 bytes
// (kTruncated), version 1 (kUnsupportedVersion), at least `fixed_bytes` (kTruncated), a finite
// pose (kCorrupt). `format` names the format in messages.
StatusOr<SenderBlock> ReadSenderBlock(std::span<const uint8_t> bytes,
                                      const std::array<uint8_t, 4>& magic, size_t fixed_bytes,
                                      std::string_view format);
// Size against what the header says (kTruncated shorter, kCorrupt longer), then the XXH3-64
// over everything before the last 8 bytes (kChecksumMismatch).
Status CheckSeal(std::span<const uint8_t> bytes, uint64_t expected_total, std::string_view format);
// Appends the XXH3-64 of *out's bytes.
void AppendChecksum(std::vector<uint8_t>* out);

}  // namespace fadelink::codec::internal
