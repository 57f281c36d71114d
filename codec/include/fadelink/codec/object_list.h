// FadeLink object list, version 1: one agent's detected boxes for one frame (late fusion), in
// the sender's sensor frame, placed in the world by the sender pose. About the size of an ETSI
// Collective Perception Message's perceived-object container: 16 bytes per object plus 80.
// All integers little-endian.
//
//   off  size  field
//    0    4    magic "FLOB" (0x46 0x4C 0x4F 0x42)
//    4    1    version = 1
//    5    1    flags, must be 0
//    6    2    n, objects (u16)
//    8   64    sender id, frame sequence, timestamp, pose (payload.h's sender block)
//   72   16n   objects, each:
//                +0  x   i16  centre, sensor frame, cm
//                +2  y   i16  cm
//                +4  z   i16  cm
//                +6  l   u16  cm, > 0 (length, along yaw)
//                +8  w   u16  cm, > 0
//               +10  h   u16  cm, > 0
//               +12  yaw i16  1e-4 rad, in [-31416, 31416] (the angle wrapped into [-pi, pi])
//               +14  score u8 round(score * 255)
//               +15  class u8 (ObjectClass: 0 unknown .. 5 cyclist; larger is corrupt)
//   72+16n  8  XXH3-64 (seed 0) of bytes [0, 72 + 16n)
//
// Quantisation: positions and sizes round to the nearest cm (error <= 0.5 cm; centres within
// +-327.67 m, sizes up to 655.35 m), yaw to the nearest 1e-4 rad, score to 1/255.
#pragma once

#include <cstdint>
#include <span>
#include <string_view>
#include <vector>

#include "fadelink/codec/payload.h"
#include "fadelink/core/box.h"
#include "fadelink/core/status.h"

namespace fadelink::codec {

inline constexpr size_t kObjectListFixedBytes = kSenderBlockSize + kPayloadChecksumSize;  // 80
inline constexpr size_t kObjectBytes = 16;
inline constexpr size_t kMaxObjects = 65535;

enum class ObjectClass : uint8_t {
  kUnknown = 0,
  kCar = 1,
  kVan = 2,
  kTruck = 3,
  kPedestrian = 4,
  kCyclist = 5,
};
std::string_view ObjectClassName(ObjectClass c);  // "unknown", "car", ...

struct ObjectListOptions {
  // > 0: keep the highest-scoring boxes whose message fits (80 + 16 n <= byte_budget).
  size_t byte_budget = 0;
  float min_score = 0.0f;  // boxes below are not sent
};

struct ObjectListStats {
  size_t candidates = 0;  // boxes at or above min_score
  size_t sent = 0;
  size_t bytes = 0;
  bool budget_limited = false;
};

struct ObjectListMessage {
  SenderMeta meta;
  std::vector<core::Box3d> boxes;    // decoded values (quantised), highest score first
  std::vector<ObjectClass> classes;  // one per box
};

// Encodes the boxes (sensor frame; `classes` empty or one per box) into *out, highest score
// first (ties keep input order). Errors: kInvalidArgument (classes size differs, a non-finite
// field, score outside [0, 1], a size <= 0, class > 5, pose not finite or last row not
// 0 0 0 1), kOutOfRange (a centre beyond +-327.67 m or a size above 655.35 m; naming the box),
// kResourceExhausted (byte_budget below the 80-byte empty list). Same input, same bytes.
Status EncodeObjectList(std::span<const core::Box3d> boxes, std::span<const ObjectClass> classes,
                        const SenderMeta& meta, const ObjectListOptions& options,
                        std::vector<uint8_t>* out, ObjectListStats* stats = nullptr);

// The number of objects in a well-formed header (no checksum, no objects checked): kBadMagic,
// kTruncated (fewer than 80 bytes), kUnsupportedVersion, kCorrupt (flag bits, non-finite pose),
// kTruncated / kCorrupt (size differs from 80 + 16 n).
StatusOr<SenderMeta> PeekObjectList(std::span<const uint8_t> bytes, size_t* objects = nullptr);

// Full decode: PeekObjectList's checks, then kChecksumMismatch, then per object kCorrupt (a
// size of 0, class > 5, scores not in descending order) or kOutOfRange (yaw beyond +-pi). On
// error *out is unspecified.
Status DecodeObjectList(std::span<const uint8_t> bytes, ObjectListMessage* out);

}  // namespace fadelink::codec
