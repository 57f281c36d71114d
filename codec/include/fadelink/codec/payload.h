// What a shared payload is, and the sender block the object-list and point-cloud formats share.
//
// FadeLink agents share one of three payloads per frame, each self-describing by its magic:
//   "FLNK"  BEV features (wire_format.h, intermediate fusion)
//   "FLOB"  an object list: detected boxes (object_list.h, late fusion)
//   "FLPC"  a point cloud (point_cloud.h, early fusion)
// The object-list and point-cloud formats start with the same 72-byte block, little-endian:
//
//   off  size  field
//    0    4    magic
//    4    1    version = 1
//    5    1    flags (format specific; unknown bits must be 0)
//    6    2    format specific (u16)
//    8    4    sender id (u32)
//   12    4    frame sequence (u32)
//   16    8    timestamp (i64, ns)
//   24   48    sender pose, world from sensor: top 3 rows of the 4x4 matrix, f32 row-major
//
// and end with the XXH3-64 (seed 0) of every byte before it, like the BEV format.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <span>
#include <string_view>

#include "fadelink/core/status.h"

namespace fadelink::codec {

inline constexpr std::array<uint8_t, 4> kObjectListMagic = {'F', 'L', 'O', 'B'};
inline constexpr std::array<uint8_t, 4> kPointCloudMagic = {'F', 'L', 'P', 'C'};

enum class PayloadKind : uint8_t { kUnknown = 0, kBev = 1, kObjectList = 2, kPointCloud = 3 };

// Markers for a transport header's policy byte (CodecFields::policy), so a receiver can route a
// payload without parsing it. BEV messages carry their Policy (0..7); these never collide.
inline constexpr uint8_t kPolicyMarkerObjectList = 0x40;
inline constexpr uint8_t kPolicyMarkerPointCloud = 0x41;

// The kind named by the first four bytes (kUnknown for anything else or fewer bytes).
PayloadKind PayloadKindOf(std::span<const uint8_t> bytes);
std::string_view PayloadKindName(PayloadKind kind);  // "unknown", "bev", "objects", "points"

// Identity of the sender and of the frame, the same in all three formats (the BEV header's
// MessageMeta adds the grid), copied into the message verbatim. The names match transport's
// BevHeader: sender, sequence, stamp_ns.
struct SenderMeta {
  uint32_t sender = 0;
  uint32_t sequence = 0;
  int64_t stamp_ns = 0;
  // World from sensor, row-major 4x4; the last row must be 0 0 0 1 (kInvalidArgument otherwise).
  std::array<float, 16> pose = {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1};
};

inline constexpr size_t kSenderBlockSize = 72;
inline constexpr size_t kPayloadChecksumSize = 8;

}  // namespace fadelink::codec
