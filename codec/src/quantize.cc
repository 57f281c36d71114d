// Quantisation of the [k, C'] payload block (layout in wire_format.h, error bounds in
// codec_internal.h).
#include <algorithm>
#include <cmath>
#include <limits>
#include <string>

#include "codec_internal.h"
#include "fadelink/core/half.h"

namespace fadelink::codec::internal {
namespace {

constexpr float kHalfMax = 65504.0f;
constexpr float kBf16Max = 3.38953139e38f;  // 0x7f7f
constexpr size_t kChunk = 256;

// Clamps through a stack buffer so the row converters never see a value that would round to Inf.
template <typename Convert>
void ClampConvert(const float* in, size_t n, float limit, uint16_t* out, Convert convert) {
  float buf[kChunk];
  for (size_t i = 0; i < n; i += kChunk) {
    const size_t m = std::min(kChunk, n - i);
    for (size_t j = 0; j < m; ++j) buf[j] = std::clamp(in[i + j], -limit, limit);
    convert(buf, out + i, m);
  }
}

Status NonFinite(int64_t index, int channels) {
  return Status(StatusCode::kCorrupt, "non-finite value in the payload at cell " +
                                          std::to_string(index / channels) + ", channel " +
                                          std::to_string(index % channels));
}

}  // namespace

Status Quantize(Quant quant, const float* values, int64_t k, int channels, uint8_t* out) {
  const size_t n = static_cast<size_t>(k) * channels;
  switch (quant) {
    case Quant::kFp32:
      if (n > 0) std::memcpy(out, values, n * 4);  // k = 0 may come with null pointers
      return OkStatus();
    case Quant::kFp16: {
      // The payload may sit at any byte offset: convert into an aligned chunk, then copy.
      uint16_t bits[kChunk];
      for (size_t i = 0; i < n; i += kChunk) {
        const size_t m = std::min(kChunk, n - i);
        ClampConvert(values + i, m, kHalfMax, bits, core::FloatToHalfRow);
        std::memcpy(out + 2 * i, bits, 2 * m);
      }
      return OkStatus();
    }
    case Quant::kBf16: {
      uint16_t bits[kChunk];
      for (size_t i = 0; i < n; i += kChunk) {
        const size_t m = std::min(kChunk, n - i);
        ClampConvert(values + i, m, kBf16Max, bits, core::FloatToBf16Row);
        std::memcpy(out + 2 * i, bits, 2 * m);
      }
      return OkStatus();
    }
    case Quant::kInt8: {
      uint8_t* scales = out;
      uint8_t* zero_points = out + 4 * channels;
      int8_t* q = reinterpret_cast<int8_t*>(out + 5 * channels);
      for (int c = 0; c < channels; ++c) {
        float lo = 0.0f, hi = 0.0f;
        for (int64_t i = 0; i < k; ++i) {
          const float v = values[i * channels + c];
          lo = std::min(lo, v);
          hi = std::max(hi, v);
        }
        float scale = (hi - lo) / 255.0f;
        if (!(scale <= std::numeric_limits<float>::max() / 256))
          return Status(StatusCode::kInvalidArgument,
                        "int8: value range of channel " + std::to_string(c) + " overflows float");
        // A constant channel gets scale 1; a subnormal range the smallest normal scale, so
        // x / scale stays finite.
        if (hi == lo)
          scale = 1.0f;
        else if (scale < std::numeric_limits<float>::min())
          scale = std::numeric_limits<float>::min();
        // round(x / scale) as documented, the quotient of the two floats in double: x * (1 / scale)
        // in float rounds twice and missed the nearest step by up to 4e-6 scale. The double
        // quotient of two floats is never close enough to a half step to round the wrong way.
        const double s = scale;
        const int zp = static_cast<int>(std::clamp(-128.0 - std::nearbyint(lo / s), -128.0, 127.0));
        Put<float>(scales + 4 * c, scale);
        zero_points[c] = static_cast<uint8_t>(static_cast<int8_t>(zp));
        for (int64_t i = 0; i < k; ++i) {
          const double r = std::nearbyint(values[i * channels + c] / s) + zp;
          q[i * channels + c] = static_cast<int8_t>(std::clamp(r, -128.0, 127.0));
        }
      }
      return OkStatus();
    }
  }
  return Status(StatusCode::kInvalidArgument, "unknown quantisation");
}

Status Dequantize(Quant quant, std::span<const uint8_t> in, int64_t k, int channels, float* out) {
  const size_t n = static_cast<size_t>(k) * channels;
  const uint8_t* p = in.data();
  switch (quant) {
    case Quant::kFp32:
      if (n > 0) std::memcpy(out, p, n * 4);  // k = 0 may come with null pointers
      for (size_t i = 0; i < n; ++i)
        if (!std::isfinite(out[i])) return NonFinite(static_cast<int64_t>(i), channels);
      return OkStatus();
    case Quant::kFp16:
    case Quant::kBf16: {
      const uint16_t exp_mask = quant == Quant::kFp16 ? 0x7c00 : 0x7f80;
      uint16_t bits[kChunk];
      for (size_t i = 0; i < n; i += kChunk) {
        const size_t m = std::min(kChunk, n - i);
        std::memcpy(bits, p + 2 * i, 2 * m);
        uint16_t all_ones = 0;
        for (size_t j = 0; j < m; ++j) all_ones |= ((bits[j] & exp_mask) == exp_mask);
        if (all_ones != 0) {
          for (size_t j = 0; j < m; ++j)
            if ((bits[j] & exp_mask) == exp_mask)
              return NonFinite(static_cast<int64_t>(i + j), channels);
        }
        if (quant == Quant::kFp16)
          core::HalfToFloatRow(bits, out + i, m);
        else
          core::Bf16ToFloatRow(bits, out + i, m);
      }
      return OkStatus();
    }
    case Quant::kInt8: {
      const uint8_t* zero_points = p + 4 * channels;
      const int8_t* q = reinterpret_cast<const int8_t*>(p + 5 * channels);
      float scale_buf[kChunk];
      for (int c0 = 0; c0 < channels; c0 += static_cast<int>(kChunk)) {
        const int m = std::min<int>(kChunk, channels - c0);
        for (int j = 0; j < m; ++j) {
          scale_buf[j] = Get<float>(p + 4 * (c0 + j));
          // 255 steps of the scale must stay finite.
          if (!(scale_buf[j] > 0.0f) || !(scale_buf[j] <= std::numeric_limits<float>::max() / 256))
            return Status(StatusCode::kCorrupt, "int8 scale of channel " + std::to_string(c0 + j) +
                                                    " is not a positive finite number");
        }
        for (int64_t i = 0; i < k; ++i)
          for (int j = 0; j < m; ++j) {
            const int c = c0 + j;
            const int zp = static_cast<int8_t>(zero_points[c]);
            out[i * channels + c] = static_cast<float>(q[i * channels + c] - zp) * scale_buf[j];
          }
      }
      return OkStatus();
    }
  }
  return Status(StatusCode::kCorrupt, "unknown quantisation");
}

}  // namespace fadelink::codec::internal
