// FadeLink wire format, version 1. All integers and floats little-endian.
//
//   off  size  field
//    0    4    magic "FLNK" (0x46 0x4C 0x4E 0x4B)
//    4    1    version = 1
//    5    1    flags: bit 0 = body is one zstd frame; bits 1..7 must be 0
//    6    1    quantisation (Quant: 0 fp32, 1 fp16, 2 bf16, 3 int8)
//    7    1    policy (Policy, informational: how the sender selected the cells)
//    8    1    index coding (IndexCoding: 0 all, 1 bitmask, 2 delta varint, 3 raw u16, 4 raw u32)
//    9    1    reserved, must be 0
//   10    2    H   (u16, cells along y)
//   12    2    W   (u16, cells along x)
//   14    2    C   (u16, channels of the sender's feature map)
//   16    2    C'  (u16, channels on the wire; C' <= C, C' == C means no channel compression)
//   18    4    k   (u32, number of cells sent; k <= H*W)
//   22    4    sender id (u32)
//   26    4    frame sequence (u32)
//   30    8    timestamp (i64, ns)
//   38   48    sender pose, world from sensor, top 3 rows of the 4x4 matrix, f32 row-major
//              (the 4th row is 0 0 0 1 and not sent)
//   86   28    grid: x_min y_min z_min x_max y_max z_max voxel_size (f32)
//  114    2    grid downsample (u16)
//  116    4    index section size before zstd (u32)
//  120    4    payload section size before zstd (u32)
//  124    4    body size on the wire (u32); equals index + payload when flag bit 0 is clear
//  128    B    body: index section then payload section (or one zstd frame holding both)
//  128+B  8    XXH3-64 (seed 0) of bytes [0, 128 + B)
//
// Index section (cells are flat indices y * W + x, strictly increasing):
//   all (0):        empty; k == H*W
//   bitmask (1):    ceil(H*W / 8) bytes, cell i is bit (i % 8) of byte i / 8; padding bits 0
//   delta varint(2): k unsigned LEB128 varints (canonical, <= 5 bytes): the first cell, then
//                   the difference to the previous cell (>= 1)
//   raw u16 (3):    k u16 (only when H*W <= 65536); raw u32 (4): k u32
// Payload section, values cell-major ([k, C'] row-major):
//   fp32: k*C' f32; fp16 / bf16: k*C' u16 bit patterns;
//   int8: C' f32 scales, C' i8 zero points, then k*C' i8 q; value = (q - zero_point) * scale.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <string_view>

#include "fadelink/codec/payload.h"
#include "fadelink/core/bev_grid.h"
#include "fadelink/core/status.h"

namespace fadelink::codec {

inline constexpr std::array<uint8_t, 4> kMagic = {'F', 'L', 'N', 'K'};
inline constexpr uint8_t kFormatVersion = 1;
inline constexpr size_t kHeaderSize = 128;
inline constexpr size_t kChecksumSize = 8;
inline constexpr uint8_t kFlagZstd = 0x01;

enum class Quant : uint8_t { kFp32 = 0, kFp16 = 1, kBf16 = 2, kInt8 = 3 };
enum class Policy : uint8_t {
  kNone = 0,        // send no cells (a heartbeat carrying pose and time)
  kDense = 1,       // every cell
  kTopK = 2,        // k = floor(ratio * H * W) highest-confidence cells
  kThreshold = 3,   // confidence > threshold, capped at floor(ratio * H * W)
  kWhere2comm = 4,  // Gaussian-smoothed confidence (x (1 - receiver confidence) when given)
  kCosdh = 5,       // cells where the receiver has < 4 points, ranked by smoothed confidence
  kFadeLead = 6,    // (1 - minmax(density)) * confidence
  kCbp = 7,         // FadeLead foreground + background mined by Algorithm 1 (MineBG)
};
enum class IndexCoding : uint8_t {
  kAll = 0,
  kBitmask = 1,
  kDeltaVarint = 2,
  kRawU16 = 3,
  kRawU32 = 4,
};

std::string_view QuantName(Quant quant);               // "fp32", "fp16", "bf16", "int8"
std::string_view PolicyName(Policy policy);            // "none", "dense", "topk", "threshold", ...
std::string_view IndexCodingName(IndexCoding c);       // "all", "bitmask", "delta", "u16", "u32"
StatusOr<Quant> QuantFromName(std::string_view name);  // kInvalidArgument listing the options
StatusOr<Policy> PolicyFromName(std::string_view name);  // kInvalidArgument listing the options
// Bytes per value on the wire (4, 2, 2, 1).
size_t QuantValueBytes(Quant quant);

// The sender meta (payload.h) and the BEV grid; copied into the header verbatim.
struct MessageMeta : SenderMeta {
  core::BevGrid grid;  // its width() x height() must equal the feature map's W x H
};

// Everything the fixed 128-byte header says.
struct MessageHeader {
  uint8_t version = kFormatVersion;
  bool zstd = false;
  Quant quant = Quant::kFp16;
  Policy policy = Policy::kNone;
  IndexCoding index_coding = IndexCoding::kDeltaVarint;
  int height = 0, width = 0;
  int channels = 0;             // C
  int compressed_channels = 0;  // C'
  int64_t k = 0;
  MessageMeta meta;
  uint32_t index_bytes = 0;
  uint32_t payload_bytes = 0;
  uint32_t body_bytes = 0;

  int64_t cells() const { return int64_t{height} * width; }
  size_t total_bytes() const { return kHeaderSize + body_bytes + kChecksumSize; }
  double ratio() const { return cells() == 0 ? 0.0 : static_cast<double>(k) / cells(); }
};

// Size of the payload section for k cells of C' channels.
size_t PayloadBytes(Quant quant, int64_t k, int compressed_channels);
// Upper bound of any encoded message for this shape: header + bitmask-or-smaller index section +
// every cell's payload + checksum. Encoders never exceed it (zstd is kept only when it shrinks).
size_t MaxEncodedSize(int height, int width, int compressed_channels, Quant quant);

}  // namespace fadelink::codec
