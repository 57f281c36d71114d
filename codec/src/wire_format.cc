#include "fadelink/codec/wire_format.h"

#include <xxhash.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <string>

#include "codec_internal.h"

namespace fadelink::codec {
namespace {

std::string Lower(std::string_view s) {
  std::string out(s);
  std::transform(out.begin(), out.end(), out.begin(),
                 [](unsigned char ch) { return static_cast<char>(std::tolower(ch)); });
  return out;
}

constexpr Policy kPolicies[] = {Policy::kNone,      Policy::kDense,      Policy::kTopK,
                                Policy::kThreshold, Policy::kWhere2comm, Policy::kCosdh,
                                Policy::kFadeLead,  Policy::kCbp};
constexpr Quant kQuants[] = {Quant::kFp32, Quant::kFp16, Quant::kBf16, Quant::kInt8};

Status Corrupt(std::string message) { return Status(StatusCode::kCorrupt, std::move(message)); }

}  // namespace

std::string_view QuantName(Quant quant) {
  switch (quant) {
    case Quant::kFp32:
      return "fp32";
    case Quant::kFp16:
      return "fp16";
    case Quant::kBf16:
      return "bf16";
    case Quant::kInt8:
      return "int8";
  }
  return "unknown";
}

std::string_view PolicyName(Policy policy) {
  switch (policy) {
    case Policy::kNone:
      return "none";
    case Policy::kDense:
      return "dense";
    case Policy::kTopK:
      return "topk";
    case Policy::kThreshold:
      return "threshold";
    case Policy::kWhere2comm:
      return "where2comm";
    case Policy::kCosdh:
      return "cosdh";
    case Policy::kFadeLead:
      return "fadelead";
    case Policy::kCbp:
      return "cbp";
  }
  return "unknown";
}

std::string_view IndexCodingName(IndexCoding c) {
  switch (c) {
    case IndexCoding::kAll:
      return "all";
    case IndexCoding::kBitmask:
      return "bitmask";
    case IndexCoding::kDeltaVarint:
      return "delta";
    case IndexCoding::kRawU16:
      return "u16";
    case IndexCoding::kRawU32:
      return "u32";
  }
  return "unknown";
}

StatusOr<Quant> QuantFromName(std::string_view name) {
  const std::string lower = Lower(name);
  for (Quant q : kQuants)
    if (lower == QuantName(q)) return q;
  return Status(StatusCode::kInvalidArgument, "unknown quantisation '" + std::string(name) +
                                                  "' (expected fp32, fp16, bf16 or int8)");
}

StatusOr<Policy> PolicyFromName(std::string_view name) {
  const std::string lower = Lower(name);
  for (Policy p : kPolicies)
    if (lower == PolicyName(p)) return p;
  return Status(
      StatusCode::kInvalidArgument,
      "unknown policy '" + std::string(name) +
          "' (expected none, dense, topk, threshold, where2comm, cosdh, fadelead or cbp)");
}

size_t QuantValueBytes(Quant quant) {
  switch (quant) {
    case Quant::kFp32:
      return 4;
    case Quant::kFp16:
    case Quant::kBf16:
      return 2;
    case Quant::kInt8:
      return 1;
  }
  return 4;
}

size_t PayloadBytes(Quant quant, int64_t k, int compressed_channels) {
  const size_t values = static_cast<size_t>(k) * static_cast<size_t>(compressed_channels);
  if (quant == Quant::kInt8) return 5 * static_cast<size_t>(compressed_channels) + values;
  return values * QuantValueBytes(quant);
}

size_t MaxEncodedSize(int height, int width, int compressed_channels, Quant quant) {
  const int64_t cells = int64_t{height} * width;
  return kHeaderSize + static_cast<size_t>((cells + 7) / 8) +
         PayloadBytes(quant, cells, compressed_channels) + kChecksumSize;
}

namespace internal {

uint64_t Checksum(const uint8_t* p, size_t n) { return XXH3_64bits(p, n); }

void WriteHeader(const MessageHeader& h, uint8_t* p) {
  std::memcpy(p, kMagic.data(), 4);
  p[4] = h.version;
  p[5] = h.zstd ? kFlagZstd : 0;
  p[6] = static_cast<uint8_t>(h.quant);
  p[7] = static_cast<uint8_t>(h.policy);
  p[8] = static_cast<uint8_t>(h.index_coding);
  p[9] = 0;
  Put<uint16_t>(p + 10, static_cast<uint16_t>(h.height));
  Put<uint16_t>(p + 12, static_cast<uint16_t>(h.width));
  Put<uint16_t>(p + 14, static_cast<uint16_t>(h.channels));
  Put<uint16_t>(p + 16, static_cast<uint16_t>(h.compressed_channels));
  Put<uint32_t>(p + 18, static_cast<uint32_t>(h.k));
  Put<uint32_t>(p + 22, h.meta.sender);
  Put<uint32_t>(p + 26, h.meta.sequence);
  Put<int64_t>(p + 30, h.meta.stamp_ns);
  for (int i = 0; i < 12; ++i) Put<float>(p + 38 + 4 * i, h.meta.pose[i]);
  const core::BevGrid& g = h.meta.grid;
  const float grid[7] = {g.x_min, g.y_min, g.z_min, g.x_max, g.y_max, g.z_max, g.voxel_size};
  for (int i = 0; i < 7; ++i) Put<float>(p + 86 + 4 * i, grid[i]);
  Put<uint16_t>(p + 114, static_cast<uint16_t>(g.downsample));
  Put<uint32_t>(p + 116, h.index_bytes);
  Put<uint32_t>(p + 120, h.payload_bytes);
  Put<uint32_t>(p + 124, h.body_bytes);
}

namespace {

// The checks of ParseHeader, in the order of the header bytes (wire_format.h); each reads its
// fields of `p` (kHeaderSize bytes) into *h.
// Magic, version and length: whether this is a v1 FadeLink message at all.
Status CheckPrefix(std::span<const uint8_t> bytes) {
  const size_t n = bytes.size();
  const uint8_t* p = bytes.data();
  // Magic first on whatever is there, so a foreign short buffer reads as foreign.
  if (n > 0 && std::memcmp(p, kMagic.data(), std::min<size_t>(n, 4)) != 0)
    return Status(StatusCode::kBadMagic, "message does not start with the FadeLink magic 'FLNK'");
  if (n < 5)
    return Status(StatusCode::kTruncated, "message has " + std::to_string(n) +
                                              " bytes, the header needs " +
                                              std::to_string(kHeaderSize));
  if (p[4] != kFormatVersion)
    return Status(StatusCode::kUnsupportedVersion,
                  "wire format version " + std::to_string(p[4]) + " (this build reads 1)");
  if (n < kHeaderSize)
    return Status(StatusCode::kTruncated, "message has " + std::to_string(n) +
                                              " bytes, the header needs " +
                                              std::to_string(kHeaderSize));
  return OkStatus();
}

// Bytes 5..9: flags, quantisation, policy, index coding, reserved.
Status ParseEnums(const uint8_t* p, MessageHeader* hp) {
  MessageHeader& h = *hp;
  h.version = p[4];
  if ((p[5] & ~kFlagZstd) != 0)
    return Corrupt("header byte 5: unknown flag bits 0x" + std::to_string(p[5]));
  h.zstd = (p[5] & kFlagZstd) != 0;
  if (p[6] > static_cast<uint8_t>(Quant::kInt8))
    return Corrupt("header byte 6: unknown quantisation " + std::to_string(p[6]));
  h.quant = static_cast<Quant>(p[6]);
  if (p[7] > static_cast<uint8_t>(Policy::kCbp))
    return Corrupt("header byte 7: unknown policy " + std::to_string(p[7]));
  h.policy = static_cast<Policy>(p[7]);
  if (p[8] > static_cast<uint8_t>(IndexCoding::kRawU32))
    return Corrupt("header byte 8: unknown index coding " + std::to_string(p[8]));
  h.index_coding = static_cast<IndexCoding>(p[8]);
  if (p[9] != 0) return Corrupt("header byte 9: reserved byte is not 0");
  return OkStatus();
}

// Bytes 10..21: H, W, C, C', k.
Status ParseShape(const uint8_t* p, MessageHeader* hp) {
  MessageHeader& h = *hp;
  h.height = Get<uint16_t>(p + 10);
  h.width = Get<uint16_t>(p + 12);
  h.channels = Get<uint16_t>(p + 14);
  h.compressed_channels = Get<uint16_t>(p + 16);
  h.k = Get<uint32_t>(p + 18);
  if (h.height == 0 || h.width == 0 || h.channels == 0 || h.compressed_channels == 0)
    return Corrupt("empty grid or channels: H " + std::to_string(h.height) + " W " +
                   std::to_string(h.width) + " C " + std::to_string(h.channels) + " C' " +
                   std::to_string(h.compressed_channels));
  if (h.compressed_channels > h.channels)
    return Status(StatusCode::kOutOfRange, "C' = " + std::to_string(h.compressed_channels) +
                                               " exceeds C = " + std::to_string(h.channels));
  if (h.k > h.cells())
    return Status(StatusCode::kOutOfRange,
                  "k = " + std::to_string(h.k) + " exceeds H*W = " + std::to_string(h.cells()));
  return OkStatus();
}

// Bytes 22..85: sender, sequence, stamp, pose (3 x 4; the last row is implied).
Status ParseSender(const uint8_t* p, MessageHeader* hp) {
  MessageHeader& h = *hp;
  h.meta.sender = Get<uint32_t>(p + 22);
  h.meta.sequence = Get<uint32_t>(p + 26);
  h.meta.stamp_ns = Get<int64_t>(p + 30);
  for (int i = 0; i < 12; ++i) {
    h.meta.pose[i] = Get<float>(p + 38 + 4 * i);
    if (!std::isfinite(h.meta.pose[i])) return Corrupt("sender pose has a non-finite entry");
  }
  h.meta.pose[12] = h.meta.pose[13] = h.meta.pose[14] = 0.0f;
  h.meta.pose[15] = 1.0f;
  return OkStatus();
}

// Bytes 86..115: the BEV grid, which must match H x W.
Status ParseGrid(const uint8_t* p, MessageHeader* hp) {
  MessageHeader& h = *hp;
  core::BevGrid& g = h.meta.grid;
  float* grid[7] = {&g.x_min, &g.y_min, &g.z_min, &g.x_max, &g.y_max, &g.z_max, &g.voxel_size};
  for (int i = 0; i < 7; ++i) *grid[i] = Get<float>(p + 86 + 4 * i);
  g.downsample = Get<uint16_t>(p + 114);
  for (int i = 0; i < 7; ++i)
    if (!std::isfinite(*grid[i])) return Corrupt("grid has a non-finite extent");
  if (Status s = g.Validate(); !s.ok()) return Corrupt("grid: " + s.message());
  if (g.width() != h.width || g.height() != h.height)
    return Corrupt("grid is " + std::to_string(g.width()) + " x " + std::to_string(g.height()) +
                   " cells but the header says W x H = " + std::to_string(h.width) + " x " +
                   std::to_string(h.height));
  return OkStatus();
}

// Bytes 116..127: section sizes, consistent with k, C', the quantisation and zstd.
Status ParseSections(const uint8_t* p, MessageHeader* hp) {
  MessageHeader& h = *hp;
  h.index_bytes = Get<uint32_t>(p + 116);
  h.payload_bytes = Get<uint32_t>(p + 120);
  h.body_bytes = Get<uint32_t>(p + 124);
  uint64_t min_index = 0, max_index = 0;
  IndexBytesRange(h.index_coding, h.k, h.cells(), &min_index, &max_index);
  if (h.index_bytes < min_index || h.index_bytes > max_index)
    return Corrupt("index section of " + std::to_string(h.index_bytes) + " bytes cannot hold " +
                   std::to_string(h.k) + " cells in " +
                   std::string(IndexCodingName(h.index_coding)) + " coding");
  const uint64_t payload =
      static_cast<uint64_t>(h.k) * h.compressed_channels * QuantValueBytes(h.quant) +
      (h.quant == Quant::kInt8 ? 5u * h.compressed_channels : 0u);
  if (h.payload_bytes != payload)
    return Corrupt("payload section of " + std::to_string(h.payload_bytes) + " bytes, " +
                   std::to_string(h.k) + " cells x " + std::to_string(h.compressed_channels) + " " +
                   std::string(QuantName(h.quant)) + " need " + std::to_string(payload));
  const uint64_t raw = uint64_t{h.index_bytes} + h.payload_bytes;
  if (!h.zstd && h.body_bytes != raw)
    return Corrupt("body of " + std::to_string(h.body_bytes) + " bytes, sections need " +
                   std::to_string(raw));
  if (h.zstd && (h.body_bytes == 0 || h.body_bytes >= raw))
    return Corrupt("zstd body of " + std::to_string(h.body_bytes) +
                   " bytes does not shrink sections of " + std::to_string(raw));
  return OkStatus();
}

}  // namespace

StatusOr<MessageHeader> ParseHeader(std::span<const uint8_t> bytes) {
  FADELINK_RETURN_IF_ERROR(CheckPrefix(bytes));
  const uint8_t* p = bytes.data();
  MessageHeader h;
  FADELINK_RETURN_IF_ERROR(ParseEnums(p, &h));
  FADELINK_RETURN_IF_ERROR(ParseShape(p, &h));
  FADELINK_RETURN_IF_ERROR(ParseSender(p, &h));
  FADELINK_RETURN_IF_ERROR(ParseGrid(p, &h));
  FADELINK_RETURN_IF_ERROR(ParseSections(p, &h));
  return h;
}

}  // namespace internal
}  // namespace fadelink::codec
