#include <cmath>
#include <limits>

#include <catch2/catch.hpp>

#include "codec_internal.h"
#include "fadelink/core/half.h"
#include "test_util.h"

namespace fadelink::codec::internal {
namespace {

std::vector<float> RoundTrip(Quant q, const std::vector<float>& v, int64_t k, int c) {
  std::vector<uint8_t> bytes(PayloadBytes(q, k, c));
  REQUIRE(Quantize(q, v.data(), k, c, bytes.data()).ok());
  std::vector<float> back(v.size());
  REQUIRE(Dequantize(q, bytes, k, c, back.data()).ok());
  return back;
}

TEST_CASE("quantisation error stays within each format's documented bound", "[codec]") {
  testing::Lcg rng(3);
  const int64_t k = 37;
  const int c = 9;
  std::vector<float> v(k * c);
  for (float& x : v) x = 20.0f * rng.Uniform() - 5.0f;
  v[4] = 0.0f;
  v[5] = -0.0f;
  v[6] = 1e-6f;  // fp16 subnormal range
  CHECK(RoundTrip(Quant::kFp32, v, k, c) == v);
  const auto h = RoundTrip(Quant::kFp16, v, k, c);
  const auto b = RoundTrip(Quant::kBf16, v, k, c);
  for (size_t i = 0; i < v.size(); ++i) {
    CHECK(h[i] == core::HalfToFloat(core::FloatToHalf(v[i])));
    CHECK(std::fabs(h[i] - v[i]) <= std::fabs(v[i]) * 0x1p-11f + 0x1p-25f);
    CHECK(std::fabs(b[i] - v[i]) <= std::fabs(v[i]) * 0x1p-8f);
  }
  const auto q = RoundTrip(Quant::kInt8, v, k, c);
  for (int ch = 0; ch < c; ++ch) {
    float lo = 0, hi = 0;
    for (int64_t i = 0; i < k; ++i) {
      lo = std::min(lo, v[i * c + ch]);
      hi = std::max(hi, v[i * c + ch]);
    }
    const float scale = (hi - lo) / 255.0f;
    for (int64_t i = 0; i < k; ++i)
      CHECK(std::fabs(q[i * c + ch] - v[i * c + ch]) <= scale * 0.5f * 1.001f);
  }
}

TEST_CASE("int8 handles constant and all-zero channels; 0 is exact", "[codec]") {
  const std::vector<float> v = {3.0f, 0.0f, 3.0f, 0.0f, 3.0f, 0.0f};  // 3 cells x 2 channels
  const auto q = RoundTrip(Quant::kInt8, v, 3, 2);
  for (size_t i = 0; i < v.size(); ++i) CHECK(q[i] == Approx(v[i]).margin(3.0f / 510));
  CHECK(q[1] == 0.0f);
  const std::vector<float> neg = {-1.0f, -2.0f, -0.5f};
  const auto qn = RoundTrip(Quant::kInt8, neg, 3, 1);
  for (size_t i = 0; i < neg.size(); ++i) CHECK(qn[i] == Approx(neg[i]).margin(2.0f / 510));
}

TEST_CASE("fp16 and bf16 saturate instead of producing Inf", "[codec]") {
  const std::vector<float> v = {1e6f, -1e6f, 65504.0f, 3.4e38f};
  const auto h = RoundTrip(Quant::kFp16, v, 4, 1);
  CHECK(h[0] == 65504.0f);
  CHECK(h[1] == -65504.0f);
  CHECK(h[2] == 65504.0f);
  const auto b = RoundTrip(Quant::kBf16, v, 4, 1);
  CHECK(std::isfinite(b[3]));
}

TEST_CASE("dequantisation refuses non-finite values and bad int8 scales", "[codec]") {
  float out[4];
  const uint8_t half_inf[] = {0x00, 0x7c, 0x00, 0x3c};
  CHECK(Dequantize(Quant::kFp16, half_inf, 2, 1, out).code() == StatusCode::kCorrupt);
  const uint8_t bf16_nan[] = {0xc1, 0x7f};
  CHECK(Dequantize(Quant::kBf16, bf16_nan, 1, 1, out).code() == StatusCode::kCorrupt);
  const float nan = std::numeric_limits<float>::quiet_NaN();
  uint8_t f32[4];
  std::memcpy(f32, &nan, 4);
  CHECK(Dequantize(Quant::kFp32, f32, 1, 1, out).code() == StatusCode::kCorrupt);
  uint8_t int8[6] = {0, 0, 0, 0, 0, 1};  // scale 0
  CHECK(Dequantize(Quant::kInt8, int8, 1, 1, out).code() == StatusCode::kCorrupt);
  const float big = 3e38f;
  std::memcpy(int8, &big, 4);
  CHECK(Dequantize(Quant::kInt8, int8, 1, 1, out).code() == StatusCode::kCorrupt);
}

}  // namespace
}  // namespace fadelink::codec::internal
