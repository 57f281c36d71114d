// Internal pieces of the codec shared by encoder, decoder and tests: little-endian access, the
// header codec, index coding and quantisation. Not installed.
#pragma once

#include <bit>
#include <cstdint>
#include <cstring>
#include <span>
#include <vector>

#include "fadelink/codec/wire_format.h"
#include "fadelink/core/status.h"

namespace fadelink::codec::internal {

// Little-endian loads and stores; memcpy keeps them free of alignment and aliasing UB.
template <typename T>
inline void Put(uint8_t* p, T v) {
  static_assert(std::endian::native == std::endian::little, "big-endian hosts need byte swaps");
  std::memcpy(p, &v, sizeof(T));
}
template <typename T>
inline T Get(const uint8_t* p) {
  T v;
  std::memcpy(&v, p, sizeof(T));
  return v;
}

// Writes the 128-byte header at p.
void WriteHeader(const MessageHeader& header, uint8_t* p);
// Reads and validates the header fields (not the body, not the checksum).
StatusOr<MessageHeader> ParseHeader(std::span<const uint8_t> bytes);
// XXH3-64 of the first n bytes.
uint64_t Checksum(const uint8_t* p, size_t n);

// Index coding. `cells` are strictly increasing flat indices < num_cells.
// Size in bytes of one coding, or SIZE_MAX when it cannot represent the set.
size_t IndexBytes(IndexCoding coding, std::span<const int32_t> cells, int64_t num_cells);
// The smallest applicable coding (ties go to the lower enumerator) and its size.
IndexCoding ChooseIndexCoding(std::span<const int32_t> cells, int64_t num_cells, size_t* bytes);
// Writes exactly IndexBytes(coding, ...) bytes.
void WriteIndex(IndexCoding coding, std::span<const int32_t> cells, int64_t num_cells,
                uint8_t* out);
// Decodes and validates k cells into *cells (resized to k).
Status ReadIndex(IndexCoding coding, std::span<const uint8_t> in, int64_t k, int64_t num_cells,
                 std::vector<int32_t>* cells);
// The range of sizes an index section of this coding may have for k cells (checked by
// ParseHeader before the body is touched).
void IndexBytesRange(IndexCoding coding, int64_t k, int64_t num_cells, uint64_t* min_bytes,
                     uint64_t* max_bytes);

// Quantisation of a [k, C'] row-major block into the payload section (PayloadBytes bytes).
// fp16 saturates to +-65504 and bf16 to its largest finite value, so a message never carries
// Inf; values must be finite (the encoder checks). int8: per channel, the range [lo, hi] of
// that channel's values widened to include 0, scale = (hi - lo) / 255 (1 when hi == lo),
// zero_point = clamp(-128 - round(lo / scale), -128, 127), q = clamp(round(x / scale) + zp);
// the error is at most scale / 2 per value. Fails (kInvalidArgument) only when hi - lo
// overflows float for int8.
Status Quantize(Quant quant, const float* values, int64_t k, int channels, uint8_t* out);
// Inverse; kCorrupt when a value or an int8 scale is not finite (or a scale <= 0).
Status Dequantize(Quant quant, std::span<const uint8_t> in, int64_t k, int channels, float* out);

}  // namespace fadelink::codec::internal
