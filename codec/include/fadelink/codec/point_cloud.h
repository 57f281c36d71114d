// FadeLink point cloud, version 1: one agent's LiDAR points for one frame (early fusion), in
// the sender's sensor frame, quantised to centimetres and subsampled deterministically so the
// whole message fits a byte budget (the agent's share of the DSRC channel). All integers
// little-endian.
//
//   off  size  field
//    0    4    magic "FLPC" (0x46 0x4C 0x50 0x43)
//    4    1    version = 1
//    5    1    flags: bit 0 = body is one zstd frame; bits 1..7 must be 0
//    6    2    reserved, must be 0
//    8   64    sender id, frame sequence, timestamp, pose (payload.h's sender block)
//   72    4    scan points (u32): points in the sender's scan before subsampling (>= n)
//   76    4    n, points on the wire (u32)
//   80    4    body size on the wire, B (u32); = 6 n when bit 0 of flags is clear
//   84    B    body: x[n], y[n], z[n] as i16 cm, planar (all x, then all y, then all z), or one
//              zstd frame holding exactly those 6 n bytes
//   84+B  8    XXH3-64 (seed 0) of bytes [0, 84 + B)
//
// Quantisation: each coordinate rounds to the nearest cm (error <= 0.5 cm, the LiDAR's range
// noise is 2 cm); points with a coordinate beyond +-327.67 m are not sendable and are dropped
// (counted). Subsampling (PointCloudEncoder::Encode): points with z >= priority_z (the
// above-ground points, when the agent sets it from its sensor height) are kept before any
// other; when a class does not fit whole, m of its N points are taken evenly spaced in scan
// order (index floor((j + 0.5) N / m)); the kept points go out in scan order. Same input, same
// bytes.
#pragma once

#include <cstdint>
#include <limits>
#include <memory>
#include <span>
#include <vector>

#include "fadelink/codec/payload.h"
#include "fadelink/core/status.h"

namespace fadelink::codec {

inline constexpr size_t kPointCloudHeaderSize = 84;
inline constexpr size_t kPointCloudFixedBytes = kPointCloudHeaderSize + kPayloadChecksumSize;  // 92
inline constexpr size_t kPointBytes = 6;

struct PointCloudOptions {
  // > 0: the largest subsample whose message is <= byte_budget bytes (with zstd, when on, the
  // compressed size decides, so more points fit).
  size_t byte_budget = 0;
  int zstd_level = 0;  // 0 off; 1..22: compress the body, kept only when it shrinks
  // Points with z >= priority_z are kept before the others (-inf: no priority).
  float priority_z = -std::numeric_limits<float>::infinity();
};

struct PointCloudStats {
  size_t scan_points = 0;  // input points
  size_t unsendable = 0;   // beyond the i16 cm range, dropped
  size_t sent = 0;
  size_t bytes = 0;
  bool zstd = false;
  bool budget_limited = false;
};

struct PointCloudHeader {
  SenderMeta meta;
  bool zstd = false;
  uint32_t scan_points = 0;
  uint32_t points = 0;
  uint32_t body_bytes = 0;
  size_t total_bytes() const { return kPointCloudFixedBytes + body_bytes; }
};

// Reusable encoding context (scratch and the zstd context); one thread at a time.
class PointCloudEncoder {
 public:
  PointCloudEncoder();
  ~PointCloudEncoder();
  PointCloudEncoder(const PointCloudEncoder&) = delete;
  PointCloudEncoder& operator=(const PointCloudEncoder&) = delete;

  // `xyz` holds 3 floats per point (x, y, z, sensor frame, metres). Errors: kInvalidArgument
  // (size not a multiple of 3, a non-finite coordinate naming the point, zstd level outside
  // 0..22, a NaN priority_z, pose not finite or last row not 0 0 0 1), kOutOfRange (more than
  // 2^32 - 1 points), kResourceExhausted (byte_budget below the 92-byte empty cloud).
  Status Encode(std::span<const float> xyz, const SenderMeta& meta,
                const PointCloudOptions& options, std::vector<uint8_t>* out,
                PointCloudStats* stats = nullptr);

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

struct PointCloudDecoderOptions {
  // Refuse (kResourceExhausted) a message claiming more points: a header can claim 2^32.
  uint32_t max_points = 4u << 20;
};

class PointCloudDecoder {
 public:
  explicit PointCloudDecoder(const PointCloudDecoderOptions& options = {});
  ~PointCloudDecoder();
  PointCloudDecoder(const PointCloudDecoder&) = delete;
  PointCloudDecoder& operator=(const PointCloudDecoder&) = delete;

  // Header checks only: kBadMagic, kTruncated (< 92 bytes), kUnsupportedVersion, kCorrupt
  // (flag bits, reserved bytes, non-finite pose, n > scan points, body size != 6 n without
  // zstd), kTruncated / kCorrupt (size differs from 92 + B).
  static StatusOr<PointCloudHeader> Peek(std::span<const uint8_t> bytes);

  // Full decode into *xyz (3 n floats, metres): Peek's checks, kChecksumMismatch,
  // kResourceExhausted (n > max_points), kCorrupt (zstd frame invalid or not exactly 6 n
  // bytes). On error *xyz is unspecified.
  Status Decode(std::span<const uint8_t> bytes, PointCloudHeader* header, std::vector<float>* xyz);

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace fadelink::codec
