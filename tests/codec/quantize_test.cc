#include <algorithm>
#include <catch2/catch.hpp>
#include <cmath>
#include <cstring>
#include <limits>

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

// Checks every value of a one-channel int8 quantisation against the documented bound: the step
// (q - zp) * scale, exact in double, is within scale / 2 of x; the f32 decoded value adds the
// rounding of the f32 product, at most 2^-24 of its magnitude.
void CheckInt8Bound(const std::vector<float>& v, double* worst) {
  const int64_t k = static_cast<int64_t>(v.size());
  std::vector<uint8_t> bytes(PayloadBytes(Quant::kInt8, k, 1));
  REQUIRE(Quantize(Quant::kInt8, v.data(), k, 1, bytes.data()).ok());
  std::vector<float> back(v.size());
  REQUIRE(Dequantize(Quant::kInt8, bytes, k, 1, back.data()).ok());
  float scale;
  std::memcpy(&scale, bytes.data(), 4);
  const int zp = static_cast<int8_t>(bytes[4]);
  for (int64_t i = 0; i < k; ++i) {
    const int q = static_cast<int8_t>(bytes[5 + i]);
    const double err = std::fabs(double{v[i]} - double(q - zp) * scale);
    *worst = std::max(*worst, err / scale);
    REQUIRE(err <= 0.5 * scale);
    REQUIRE(std::fabs(double{v[i]} - back[i]) <= 0.5 * scale + 0x1p-24 * std::fabs(back[i]));
  }
}

TEST_CASE("int8 error is at most scale / 2 over many values, half steps included", "[codec]") {
  double worst = 0;
  // x * (1 / scale) in float put these 0.5000219 scale from their step: hi sets the scale.
  CheckInt8Bound({0.0f, 0x1.f19a64p+0f, 0x1.ecb984p+0f}, &worst);
  CheckInt8Bound({0.0f, 0x1.f787fp+0f, 0x1.eab22ap+0f}, &worst);
  testing::Lcg rng(19);
  for (int trial = 0; trial < 3000; ++trial) {
    // Magnitudes 2^-20 .. 2^20, ranges one-sided or straddling 0.
    const float a = std::ldexp(1.0f, trial % 41 - 20);
    const float shift = trial % 2 ? 0.0f : 0.3f * a;
    std::vector<float> v;
    for (int i = 0; i < 32; ++i) v.push_back((2.0f * rng.Uniform() - 1.0f) * a + shift);
    float lo = 0, hi = 0;
    for (float x : v) lo = std::min(lo, x), hi = std::max(hi, x);
    const float scale = (hi - lo) / 255.0f;
    // Half steps and their float neighbours, where the rounding decides.
    for (int i = 0; i < 32; ++i) {
      const float h =
          std::min(hi, (std::floor(lo / scale) + 1.5f + static_cast<float>(i * 8)) * scale);
      v.insert(v.end(), {h, std::nextafter(h, hi), std::nextafter(h, lo)});
    }
    CheckInt8Bound(v, &worst);
  }
  CHECK(worst <= 0.5);
  CHECK(worst > 0.49);  // the half steps were reached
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
