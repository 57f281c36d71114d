#include "fadelink/core/half.h"

#include <bit>
#include <catch2/catch.hpp>
#include <cfloat>
#include <cmath>
#include <cstdint>
#include <vector>

namespace fadelink::core {
namespace {

constexpr size_t kRow = 16 + 8 + 3;  // one AVX-512 block, one 8-wide block, a scalar tail

uint32_t Bits(float f) { return std::bit_cast<uint32_t>(f); }
float FromBits(uint32_t b) { return std::bit_cast<float>(b); }

// Independent references in double arithmetic: scale to units of the target's ulp, round with
// nearbyint (ties to even in the default mode), rebuild the encoding.
uint16_t RefFloatToHalf(float x) {
  const uint32_t sign = (Bits(x) >> 16) & 0x8000u;
  if (std::isnan(x)) return static_cast<uint16_t>(sign | 0x7e00u | ((Bits(x) >> 13) & 0x3ffu));
  if (std::isinf(x)) return static_cast<uint16_t>(sign | 0x7c00u);
  const double a = std::fabs(static_cast<double>(x));
  if (a == 0) return static_cast<uint16_t>(sign);
  const int e = std::max(std::ilogb(a), -14);
  const double ulp = std::ldexp(1.0, e - 10);
  const double r = std::nearbyint(a / ulp) * ulp;
  if (r >= 65536.0) return static_cast<uint16_t>(sign | 0x7c00u);
  if (r < std::ldexp(1.0, -14))
    return static_cast<uint16_t>(sign | static_cast<uint32_t>(r / std::ldexp(1.0, -24)));
  const int re = std::ilogb(r);
  const uint32_t mant = static_cast<uint32_t>((r / std::ldexp(1.0, re) - 1.0) * 1024.0);
  return static_cast<uint16_t>(sign | (static_cast<uint32_t>(re + 15) << 10) | mant);
}

uint16_t RefFloatToBf16(float x) {
  if (std::isnan(x)) return static_cast<uint16_t>((Bits(x) >> 16) | 0x40u);
  const double a = static_cast<double>(x);
  if (a == 0 || std::isinf(a)) return static_cast<uint16_t>(Bits(x) >> 16);
  const double ulp = std::ldexp(1.0, std::max(std::ilogb(a), -126) - 7);
  const double r = std::nearbyint(a / ulp) * ulp;
  if (std::fabs(r) >= std::ldexp(1.0, 128)) return static_cast<uint16_t>(r > 0 ? 0x7f80u : 0xff80u);
  return static_cast<uint16_t>(Bits(static_cast<float>(r)) >> 16);
}

double RefHalfValue(uint16_t h) {
  const int exp = (h >> 10) & 0x1f, mant = h & 0x3ff;
  const double v = exp == 0    ? std::ldexp(mant, -24)
                   : exp == 31 ? (mant == 0 ? INFINITY : NAN)
                               : std::ldexp(1024 + mant, exp - 25);
  return (h & 0x8000) ? -v : v;
}

std::vector<uint16_t> AllHalves() {
  std::vector<uint16_t> all(65536);
  for (uint32_t i = 0; i < 65536; ++i) all[i] = static_cast<uint16_t>(i);
  return all;
}

// Floats that stress rounding: a strided sweep over all 2^32 bit patterns (every NaN class,
// subnormals, both signs) plus the exact midpoints between neighbouring halves and bf16 values
// and their float neighbours on either side.
std::vector<float> StressFloats() {
  std::vector<float> out;
  for (uint64_t b = 0; b < (uint64_t{1} << 32); b += 4099)
    out.push_back(FromBits(static_cast<uint32_t>(b)));
  for (uint32_t h = 0; h < 0x7bff; ++h) {
    const float mid = static_cast<float>(
        (RefHalfValue(static_cast<uint16_t>(h)) + RefHalfValue(static_cast<uint16_t>(h + 1))) / 2);
    for (int d = -1; d <= 1; ++d) {
      out.push_back(FromBits(Bits(mid) + d));
      out.push_back(-FromBits(Bits(mid) + d));
    }
  }
  for (uint32_t hi = 0; hi < 0x7f80; hi += 7) {  // bf16 midpoints 0x....8000
    const uint32_t mid = (hi << 16) | 0x8000u;
    for (uint32_t b : {mid - 1, mid, mid + 1}) {
      out.push_back(FromBits(b));
      out.push_back(FromBits(b | 0x80000000u));
    }
  }
  const float edges[] = {0.0f,
                         -0.0f,
                         INFINITY,
                         -INFINITY,
                         NAN,
                         -NAN,
                         65504.0f,
                         65519.0f,
                         65520.0f,
                         65536.0f,
                         FLT_MAX,
                         -FLT_MAX,
                         FLT_MIN,
                         FLT_TRUE_MIN,
                         std::ldexp(1.0f, -24),
                         std::ldexp(1.0f, -25),
                         std::ldexp(1.0f, -14)};
  out.insert(out.end(), std::begin(edges), std::end(edges));
  for (uint32_t nan : {0x7f800001u, 0x7fbfffffu, 0x7fc00000u, 0x7fffffffu, 0x7f802000u, 0x7fa00000u,
                       0xff800001u, 0xffc00001u, 0xffffe000u})
    out.push_back(FromBits(nan));
  return out;
}

TEST_CASE("half -> float is exact for all 65536 halves; float -> half inverts it", "[core][half]") {
  for (uint32_t i = 0; i < 65536; ++i) {
    const auto h = static_cast<uint16_t>(i);
    const float f = HalfToFloat(h);
    const bool is_nan = (h & 0x7c00) == 0x7c00 && (h & 0x3ff) != 0;
    CAPTURE(i);
    if (is_nan) {
      REQUIRE(std::isnan(f));
      CHECK(std::signbit(f) == ((h & 0x8000) != 0));
      CHECK(Bits(f) ==
            ((uint32_t{h & 0x8000u} << 16) | 0x7fc00000u | (uint32_t{h & 0x3ffu} << 13)));
      CHECK(FloatToHalf(f) == (h | 0x0200));  // quiet, payload and sign kept
    } else {
      REQUIRE(static_cast<double>(f) == RefHalfValue(h));
      CHECK(std::signbit(f) == ((h & 0x8000) != 0));
      CHECK(FloatToHalf(f) == h);
    }
  }
}

TEST_CASE("float -> half matches a double-precision reference", "[core][half]") {
  size_t mismatches = 0;
  for (float f : StressFloats()) {
    if (FloatToHalf(f) == RefFloatToHalf(f)) continue;
    if (++mismatches < 10) FAIL_CHECK("float bits 0x" << std::hex << Bits(f));
  }
  CHECK(mismatches == 0);
}

TEST_CASE("float -> half edge cases", "[core][half]") {
  const std::pair<float, uint16_t> cases[] = {
      {0.0f, 0x0000},
      {-0.0f, 0x8000},
      {INFINITY, 0x7c00},
      {-INFINITY, 0xfc00},
      {1.0f, 0x3c00},
      {-2.0f, 0xc000},
      {1.0f / 3.0f, 0x3555},
      {65504.0f, 0x7bff},
      {65519.0f, 0x7bff},
      {FromBits(0x477fefffu), 0x7bff},  // just below 65520
      {65520.0f, 0x7c00},
      {-65520.0f, 0xfc00},
      {65536.0f, 0x7c00},
      {FLT_MAX, 0x7c00},
      {std::ldexp(1.0f, -24), 0x0001},  // smallest subnormal
      {std::ldexp(1.0f, -25), 0x0000},  // half of it: tie to even 0
      {-std::ldexp(1.0f, -25), 0x8000},
      {std::nextafter(std::ldexp(1.0f, -25), 1.0f), 0x0001},  // just above the tie
      {1.5f * std::ldexp(1.0f, -24), 0x0002},                 // tie 1|2 -> 2
      {2.5f * std::ldexp(1.0f, -24), 0x0002},                 // tie 2|3 -> 2
      {1023.0f * std::ldexp(1.0f, -24), 0x03ff},              // largest subnormal
      {1023.5f * std::ldexp(1.0f, -24), 0x0400},              // tie -> smallest normal
      {std::ldexp(1.0f, -14), 0x0400},
      {1.0f + std::ldexp(1.0f, -11), 0x3c00},      // tie -> even 1.0
      {1.0f + 3 * std::ldexp(1.0f, -11), 0x3c02},  // tie -> even 1 + 2^-9
      {2047.5f, 0x6800},                           // tie at 2^11 -> carry
      {FLT_TRUE_MIN, 0x0000},
      {-FLT_TRUE_MIN, 0x8000},
      {FromBits(0x7fc00000u), 0x7e00},
      {FromBits(0xffc00000u), 0xfe00},
      {FromBits(0x7f800001u), 0x7e00},  // signalling, payload below the kept bits: still NaN
      {FromBits(0x7fa00000u), 0x7f00},  // signalling: quieted, top payload bits kept
      {FromBits(0x7f802000u), 0x7e01},
  };
  for (auto [f, h] : cases) {
    INFO("float bits 0x" << std::hex << Bits(f));
    CHECK(FloatToHalf(f) == h);
    CHECK(RefFloatToHalf(f) == h);
    const std::vector<float> in(kRow, f);  // long enough for the vector path and a tail
    std::vector<uint16_t> row(kRow);
    FloatToHalfRow(in.data(), row.data(), kRow);
    CHECK(row == std::vector<uint16_t>(kRow, h));
  }
}

TEST_CASE("half row converters: vector path equals portable path", "[core][half]") {
  INFO("path " << HalfRowPath());
  const std::vector<uint16_t> halves = AllHalves();
  std::vector<float> vec(halves.size()), port(halves.size());
  HalfToFloatRow(halves.data(), vec.data(), halves.size());
  HalfToFloatRowPortable(halves.data(), port.data(), halves.size());
  for (size_t i = 0; i < halves.size(); ++i) REQUIRE(Bits(vec[i]) == Bits(port[i]));

  const std::vector<float> floats = StressFloats();
  std::vector<uint16_t> hv(floats.size()), hp(floats.size());
  FloatToHalfRow(floats.data(), hv.data(), floats.size());
  FloatToHalfRowPortable(floats.data(), hp.data(), floats.size());
  size_t mismatches = 0;
  for (size_t i = 0; i < floats.size(); ++i) {
    if (hv[i] == hp[i]) continue;
    if (++mismatches < 10) FAIL_CHECK("float bits 0x" << std::hex << Bits(floats[i]));
  }
  CHECK(mismatches == 0);
  // Every float the halves decode to, and back.
  std::vector<uint16_t> back(halves.size());
  FloatToHalfRow(vec.data(), back.data(), vec.size());
  for (size_t i = 0; i < halves.size(); ++i) REQUIRE(back[i] == FloatToHalf(vec[i]));
}

TEST_CASE("row converters handle every tail length and misaligned rows", "[core][half]") {
  const std::vector<float> floats = StressFloats();
  for (size_t offset = 0; offset < 4; ++offset) {
    for (size_t n = 0; n <= 49; ++n) {
      const float* in = floats.data() + 1000 * (n + 1) + offset;
      std::vector<uint16_t> h(n + 2, 0xabcd), b(n + 2, 0xabcd);
      FloatToHalfRow(in, h.data() + 1, n);
      FloatToBf16Row(in, b.data() + 1, n);
      CHECK(h[0] == 0xabcd);
      CHECK(h[n + 1] == 0xabcd);  // nothing written past the end
      CHECK(b[n + 1] == 0xabcd);
      std::vector<float> f(n + 1, -7.0f), g(n + 1, -7.0f);
      HalfToFloatRow(h.data() + 1, f.data(), n);
      Bf16ToFloatRow(b.data() + 1, g.data(), n);
      CHECK(f[n] == -7.0f);
      CHECK(g[n] == -7.0f);
      for (size_t i = 0; i < n; ++i) {
        REQUIRE(h[i + 1] == FloatToHalf(in[i]));
        REQUIRE(b[i + 1] == FloatToBf16(in[i]));
        REQUIRE(Bits(f[i]) == Bits(HalfToFloat(h[i + 1])));
        REQUIRE(Bits(g[i]) == Bits(Bf16ToFloat(b[i + 1])));
      }
    }
  }
}

TEST_CASE("bf16 matches a double-precision reference and the vector path", "[core][half]") {
  INFO("path " << Bf16RowPath());
  const std::vector<float> floats = StressFloats();
  std::vector<uint16_t> bv(floats.size()), bp(floats.size());
  FloatToBf16Row(floats.data(), bv.data(), floats.size());
  FloatToBf16RowPortable(floats.data(), bp.data(), floats.size());
  size_t mismatches = 0;
  for (size_t i = 0; i < floats.size(); ++i) {
    if (bp[i] == RefFloatToBf16(floats[i]) && bv[i] == bp[i]) continue;
    if (++mismatches < 10) FAIL_CHECK("float bits 0x" << std::hex << Bits(floats[i]));
  }
  CHECK(mismatches == 0);
  // All 65536 bf16 patterns widen exactly (a shift) and narrow back; NaNs come back quiet.
  const std::vector<uint16_t> all = AllHalves();
  std::vector<float> fv(all.size()), fp(all.size());
  Bf16ToFloatRow(all.data(), fv.data(), all.size());
  Bf16ToFloatRowPortable(all.data(), fp.data(), all.size());
  for (size_t i = 0; i < all.size(); ++i) {
    REQUIRE(Bits(fv[i]) == uint32_t{all[i]} << 16);
    REQUIRE(Bits(fp[i]) == Bits(fv[i]));
    const bool is_nan = (all[i] & 0x7f80) == 0x7f80 && (all[i] & 0x7f) != 0;
    REQUIRE(FloatToBf16(fv[i]) == (is_nan ? (all[i] | 0x40) : all[i]));
  }
}

TEST_CASE("bf16 edge cases: ties, overflow, subnormals, NaN", "[core][half]") {
  const std::pair<uint32_t, uint16_t> cases[] = {
      {0x3f800000u, 0x3f80},  // 1.0
      {0x3f808000u, 0x3f80},  // tie -> even
      {0x3f818000u, 0x3f82},  // tie -> even (up)
      {0x3f808001u, 0x3f81},  // just above the tie
      {0x3f807fffu, 0x3f80},  // just below
      {0x7f7f7fffu, 0x7f7f},  // largest value that stays finite
      {0x7f7f8000u, 0x7f80},  // tie at the top rounds to even = Inf
      {0x7f7fffffu, 0x7f80},  // FLT_MAX overflows to Inf
      {0xff7fffffu, 0xff80}, {0x7f800000u, 0x7f80}, {0xff800000u, 0xff80},
      {0x00000001u, 0x0000},  // float subnormals round like any other value (no flush)
      {0x00008000u, 0x0000},  // tie -> even 0
      {0x00018000u, 0x0002}, {0x00010000u, 0x0001},  // smallest bf16 subnormal
      {0x80000000u, 0x8000}, {0x7fc00000u, 0x7fc0}, {0xffc00000u, 0xffc0},
      {0x7f800001u, 0x7fc0},  // signalling NaN with low payload: quiet NaN, not Inf
      {0xff810000u, 0xffc1},  // signalling: quieted, payload and sign kept
      {0x7fffffffu, 0x7fff},  // no rounding carry into the sign
  };
  for (auto [f, b] : cases) {
    INFO("float bits 0x" << std::hex << f);
    CHECK(FloatToBf16(FromBits(f)) == b);
    CHECK(RefFloatToBf16(FromBits(f)) == b);
    const std::vector<float> in(kRow, FromBits(f));
    std::vector<uint16_t> row(kRow);
    FloatToBf16Row(in.data(), row.data(), kRow);
    CHECK(row == std::vector<uint16_t>(kRow, b));
  }
}

}  // namespace
}  // namespace fadelink::core
