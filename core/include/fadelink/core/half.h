// IEEE binary16 (fp16) and bfloat16 carried as uint16_t bit patterns.
// Float -> half/bf16 rounds to nearest, ties to even; NaN stays NaN (quiet, sign kept),
// +-Inf stays Inf, overflow becomes Inf, subnormals are produced and read exactly.
// The row converters use F16C / AVX-512 when the build targets them and otherwise a portable
// loop; both give the same bits for every input.
#pragma once

#include <cstddef>
#include <cstdint>

namespace fadelink::core {

uint16_t FloatToHalf(float value);
float HalfToFloat(uint16_t bits);
uint16_t FloatToBf16(float value);
float Bf16ToFloat(uint16_t bits);

// Bulk converters; `in` and `out` must not overlap.
void FloatToHalfRow(const float* in, uint16_t* out, size_t n);
void HalfToFloatRow(const uint16_t* in, float* out, size_t n);
void FloatToBf16Row(const float* in, uint16_t* out, size_t n);
void Bf16ToFloatRow(const uint16_t* in, float* out, size_t n);

// Portable scalar loops, exposed so tests can check the vector paths give the same bits.
void FloatToHalfRowPortable(const float* in, uint16_t* out, size_t n);
void HalfToFloatRowPortable(const uint16_t* in, float* out, size_t n);

}  // namespace fadelink::core
