#include "fadelink/core/half.h"

#include <bit>

#if defined(__F16C__) || defined(__AVX2__) || defined(__AVX512F__)
#include <immintrin.h>
#if defined(__GNUC__) && !defined(__clang__)
// GCC 12's AVX-512 intrinsics start from self-initialised "undefined" vectors, which trips these
// warnings at every inlined call site; the code is correct.
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#pragma GCC diagnostic ignored "-Wuninitialized"
#endif
#endif

namespace fadelink::core {

uint16_t FloatToHalf(float value) {
  const uint32_t f = std::bit_cast<uint32_t>(value);
  const uint32_t sign = (f >> 16) & 0x8000u;
  const uint32_t abs = f & 0x7fffffffu;
  if (abs >= 0x7f800000u) {  // Inf or NaN
    if (abs == 0x7f800000u) return static_cast<uint16_t>(sign | 0x7c00u);
    // Quiet NaN keeping the top 9 payload bits: what VCVTPS2PH produces.
    return static_cast<uint16_t>(sign | 0x7e00u | ((abs >> 13) & 0x3ffu));
  }
  if (abs >= 0x477ff000u) return static_cast<uint16_t>(sign | 0x7c00u);  // rounds to >= 65520
  if (abs < 0x38800000u) {  // below the smallest normal half: subnormal or zero
    if (abs <= 0x33000000u) return static_cast<uint16_t>(sign);  // <= 2^-25 rounds (to even) to 0
    const uint32_t exp = abs >> 23;
    const uint32_t mant = (abs & 0x7fffffu) | 0x800000u;
    const uint32_t shift = 126 - exp;  // value = mant * 2^(exp - 150), half unit 2^-24
    const uint32_t rounded = mant >> shift;
    const uint32_t rem = mant & ((1u << shift) - 1);
    const uint32_t halfway = 1u << (shift - 1);
    const uint32_t out = rounded + ((rem > halfway || (rem == halfway && (rounded & 1))) ? 1 : 0);
    return static_cast<uint16_t>(sign | out);
  }
  // Normal: rebias the exponent and round the 13 dropped mantissa bits to nearest even; a carry
  // out of the mantissa correctly bumps the exponent.
  uint32_t out = abs - 0x38000000u;
  out += 0xfffu + ((out >> 13) & 1u);
  return static_cast<uint16_t>(sign | (out >> 13));
}

float HalfToFloat(uint16_t bits) {
  const uint32_t sign = static_cast<uint32_t>(bits & 0x8000u) << 16;
  const uint32_t exp = (bits >> 10) & 0x1fu;
  uint32_t mant = bits & 0x3ffu;
  uint32_t f;
  if (exp == 0x1f) {
    // Inf, or NaN made quiet as VCVTPH2PS does.
    f = sign | 0x7f800000u | (mant << 13) | (mant != 0 ? 0x400000u : 0u);
  } else if (exp != 0) {
    f = sign | ((exp + 112) << 23) | (mant << 13);
  } else if (mant == 0) {
    f = sign;
  } else {  // subnormal half: normalise
    int e = -1;
    do {
      ++e;
      mant <<= 1;
    } while ((mant & 0x400u) == 0);
    f = sign | ((112 - e) << 23) | ((mant & 0x3ffu) << 13);
  }
  return std::bit_cast<float>(f);
}

uint16_t FloatToBf16(float value) {
  const uint32_t f = std::bit_cast<uint32_t>(value);
  if ((f & 0x7fffffffu) > 0x7f800000u)
    return static_cast<uint16_t>((f >> 16) | 0x40u);  // quiet NaN
  const uint32_t rounded = f + 0x7fffu + ((f >> 16) & 1u);
  return static_cast<uint16_t>(rounded >> 16);
}

float Bf16ToFloat(uint16_t bits) { return std::bit_cast<float>(static_cast<uint32_t>(bits) << 16); }

void FloatToHalfRowPortable(const float* in, uint16_t* out, size_t n) {
  for (size_t i = 0; i < n; ++i) out[i] = FloatToHalf(in[i]);
}
void HalfToFloatRowPortable(const uint16_t* in, float* out, size_t n) {
  for (size_t i = 0; i < n; ++i) out[i] = HalfToFloat(in[i]);
}
void FloatToBf16RowPortable(const float* in, uint16_t* out, size_t n) {
  for (size_t i = 0; i < n; ++i) out[i] = FloatToBf16(in[i]);
}
void Bf16ToFloatRowPortable(const uint16_t* in, float* out, size_t n) {
  for (size_t i = 0; i < n; ++i) out[i] = Bf16ToFloat(in[i]);
}

// Each vector path converts whole blocks and leaves the tail to the scalar function, which gives
// the same bits.

void FloatToHalfRow(const float* in, uint16_t* out, size_t n) {
  size_t i = 0;
#if defined(__AVX512F__)
  for (; i + 16 <= n; i += 16) {
    const __m256i h =
        _mm512_cvtps_ph(_mm512_loadu_ps(in + i), _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC);
    _mm256_storeu_si256(reinterpret_cast<__m256i*>(out + i), h);
  }
#endif
#if defined(__F16C__)
  for (; i + 8 <= n; i += 8) {
    const __m128i h =
        _mm256_cvtps_ph(_mm256_loadu_ps(in + i), _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC);
    _mm_storeu_si128(reinterpret_cast<__m128i*>(out + i), h);
  }
#endif
  FloatToHalfRowPortable(in + i, out + i, n - i);
}

void HalfToFloatRow(const uint16_t* in, float* out, size_t n) {
  size_t i = 0;
#if defined(__AVX512F__)
  for (; i + 16 <= n; i += 16)
    _mm512_storeu_ps(out + i,
                     _mm512_cvtph_ps(_mm256_loadu_si256(reinterpret_cast<const __m256i*>(in + i))));
#endif
#if defined(__F16C__)
  for (; i + 8 <= n; i += 8)
    _mm256_storeu_ps(out + i,
                     _mm256_cvtph_ps(_mm_loadu_si128(reinterpret_cast<const __m128i*>(in + i))));
#endif
  HalfToFloatRowPortable(in + i, out + i, n - i);
}

// bf16 uses integer ops replicating FloatToBf16. AVX512_BF16's VCVTNEPS2BF16 is not used: it
// flushes float subnormals to zero, so it would disagree with the portable path.
void FloatToBf16Row(const float* in, uint16_t* out, size_t n) {
  size_t i = 0;
#if defined(__AVX512F__)
  {
    const __m512i abs_mask = _mm512_set1_epi32(0x7fffffff), inf = _mm512_set1_epi32(0x7f800000);
    const __m512i one = _mm512_set1_epi32(1), bias = _mm512_set1_epi32(0x7fff);
    const __m512i quiet = _mm512_set1_epi32(0x400000);
    for (; i + 16 <= n; i += 16) {
      const __m512i f = _mm512_loadu_si512(in + i);
      const __mmask16 nan = _mm512_cmpgt_epi32_mask(_mm512_and_si512(f, abs_mask), inf);
      const __m512i lsb = _mm512_and_si512(_mm512_srli_epi32(f, 16), one);
      const __m512i rounded = _mm512_add_epi32(f, _mm512_add_epi32(bias, lsb));
      const __m512i r = _mm512_mask_mov_epi32(rounded, nan, _mm512_or_si512(f, quiet));
      _mm256_storeu_si256(reinterpret_cast<__m256i*>(out + i),
                          _mm512_cvtepi32_epi16(_mm512_srli_epi32(r, 16)));
    }
  }
#endif
#if defined(__AVX2__)
  {
    const __m256i abs_mask = _mm256_set1_epi32(0x7fffffff), inf = _mm256_set1_epi32(0x7f800000);
    const __m256i one = _mm256_set1_epi32(1), bias = _mm256_set1_epi32(0x7fff);
    const __m256i quiet = _mm256_set1_epi32(0x400000);
    for (; i + 8 <= n; i += 8) {
      const __m256i f = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(in + i));
      const __m256i nan = _mm256_cmpgt_epi32(_mm256_and_si256(f, abs_mask), inf);
      const __m256i lsb = _mm256_and_si256(_mm256_srli_epi32(f, 16), one);
      const __m256i rounded = _mm256_add_epi32(f, _mm256_add_epi32(bias, lsb));
      const __m256i r =
          _mm256_srli_epi32(_mm256_blendv_epi8(rounded, _mm256_or_si256(f, quiet), nan), 16);
      // packus works per 128-bit lane: gather the two lanes' low halves.
      const __m256i packed = _mm256_permute4x64_epi64(_mm256_packus_epi32(r, r), 0x08);
      _mm_storeu_si128(reinterpret_cast<__m128i*>(out + i), _mm256_castsi256_si128(packed));
    }
  }
#endif
  FloatToBf16RowPortable(in + i, out + i, n - i);
}

void Bf16ToFloatRow(const uint16_t* in, float* out, size_t n) {
  size_t i = 0;
#if defined(__AVX512F__)
  for (; i + 16 <= n; i += 16) {
    const __m512i w =
        _mm512_cvtepu16_epi32(_mm256_loadu_si256(reinterpret_cast<const __m256i*>(in + i)));
    _mm512_storeu_si512(out + i, _mm512_slli_epi32(w, 16));
  }
#endif
#if defined(__AVX2__)
  for (; i + 8 <= n; i += 8) {
    const __m256i w =
        _mm256_cvtepu16_epi32(_mm_loadu_si128(reinterpret_cast<const __m128i*>(in + i)));
    _mm256_storeu_si256(reinterpret_cast<__m256i*>(out + i), _mm256_slli_epi32(w, 16));
  }
#endif
  Bf16ToFloatRowPortable(in + i, out + i, n - i);
}

std::string_view HalfRowPath() {
#if defined(__AVX512F__)
  return "avx512";
#elif defined(__F16C__)
  return "f16c";
#else
  return "portable";
#endif
}

std::string_view Bf16RowPath() {
#if defined(__AVX512F__)
  return "avx512";
#elif defined(__AVX2__)
  return "avx2";
#else
  return "portable";
#endif
}

}  // namespace fadelink::core
