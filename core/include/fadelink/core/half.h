// IEEE binary16 (fp16) and bfloat16 carried as uint16_t bit patterns.
// Float -> half/bf16 rounds to nearest, ties to even; +-Inf stays Inf, overflow becomes Inf,
// subnormals are produced and read exactly. NaN stays NaN with its sign and the top payload bits,
// and comes out quiet: float -> half/bf16 sets the quiet bit, half -> float sets it too (as F16C
// does), so a signalling half NaN does not survive a round trip unchanged. bf16 -> float is the
// exact 16-bit shift (a signalling bf16 NaN stays signalling).
// The row converters use AVX-512 / F16C when the build targets them and otherwise a portable
// loop; both give the same bits for every input, whatever the MXCSR DAZ/FTZ flags (F16C ignores
// FTZ, and DAZ only zeroes float subnormals, which round to +-0 in half anyway).
#pragma once

#include <cstddef>
#include <cstdint>
#include <string_view>

namespace fadelink::core {

uint16_t FloatToHalf(float value);
float HalfToFloat(uint16_t bits);
uint16_t FloatToBf16(float value);
float Bf16ToFloat(uint16_t bits);

// Bulk converters; `in` and `out` must not overlap. No alignment required.
void FloatToHalfRow(const float* in, uint16_t* out, size_t n);
void HalfToFloatRow(const uint16_t* in, float* out, size_t n);
void FloatToBf16Row(const float* in, uint16_t* out, size_t n);
void Bf16ToFloatRow(const uint16_t* in, float* out, size_t n);

// Portable scalar loops, exposed so tests and benchmarks can check the vector paths against them.
void FloatToHalfRowPortable(const float* in, uint16_t* out, size_t n);
void HalfToFloatRowPortable(const uint16_t* in, float* out, size_t n);
void FloatToBf16RowPortable(const float* in, uint16_t* out, size_t n);
void Bf16ToFloatRowPortable(const uint16_t* in, float* out, size_t n);

// Which instructions this build's row converters use: "avx512", "f16c" / "avx2" or "portable".
std::string_view HalfRowPath();
std::string_view Bf16RowPath();

}  // namespace fadelink::core
