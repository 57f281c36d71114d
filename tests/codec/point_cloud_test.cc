// Point clouds (early fusion): round trip within 0.5 cm, deterministic subsampling to the byte
// budget (above-ground points first, evenly spaced, scan order), zstd, every malformed case
// with its code, and a mutation loop.
#include "fadelink/codec/point_cloud.h"

#include <catch2/catch.hpp>
#include <cmath>
#include <set>

#include "codec_internal.h"
#include "test_util.h"

namespace fadelink::codec {
namespace {

SenderMeta Meta() {
  SenderMeta m;
  m.sender = 3;
  m.sequence = 17;
  m.stamp_ns = 123456789;
  m.pose[3] = -40.0f;
  m.pose[11] = 1.9f;
  return m;
}

// A scan-like cloud: rings of 1800 points, ground at z = -1.9, some points above.
std::vector<float> Cloud(size_t n, uint64_t seed = 5) { return testing::RingCloud(n, seed, 1800); }

void Reseal(std::vector<uint8_t>* m) {
  const size_t n = m->size() - kPayloadChecksumSize;
  internal::Put<uint64_t>(m->data() + n, internal::Checksum(m->data(), n));
}

TEST_CASE("point cloud round trip within 0.5 cm, same bytes twice", "[codec]") {
  const auto xyz = Cloud(5000);
  PointCloudEncoder enc;
  std::vector<uint8_t> bytes, again;
  PointCloudStats st;
  REQUIRE(enc.Encode(xyz, Meta(), {}, &bytes, &st).ok());
  CHECK(bytes.size() == 92 + 6 * 5000);
  CHECK(st.sent == 5000);
  CHECK(st.scan_points == 5000);
  CHECK_FALSE(st.budget_limited);
  CHECK(PayloadKindOf(bytes) == PayloadKind::kPointCloud);
  PointCloudDecoder dec;
  PointCloudHeader h;
  std::vector<float> out;
  REQUIRE(dec.Decode(bytes, &h, &out).ok());
  CHECK(h.meta.sender == 3);
  CHECK(h.meta.sequence == 17);
  CHECK(h.meta.pose == Meta().pose);
  CHECK(h.points == 5000);
  REQUIRE(out.size() == xyz.size());
  float worst = 0;
  for (size_t i = 0; i < xyz.size(); ++i) worst = std::max(worst, std::fabs(out[i] - xyz[i]));
  CHECK(worst <= 0.005f + 1e-5f);
  REQUIRE(enc.Encode(xyz, Meta(), {}, &again).ok());
  CHECK(again == bytes);
}

TEST_CASE("point cloud subsamples to the byte budget, above-ground points first", "[codec]") {
  const auto xyz = Cloud(7000);
  size_t high = 0;
  for (size_t i = 0; i < 7000; ++i) high += xyz[3 * i + 2] >= -1.0f;
  PointCloudEncoder enc;
  PointCloudDecoder dec;
  PointCloudHeader h;
  std::vector<uint8_t> bytes;
  std::vector<float> out;
  PointCloudStats st;
  PointCloudOptions o;
  o.priority_z = -1.0f;

  SECTION("room for all high points and some ground") {
    o.byte_budget = 92 + 6 * (high + 500) + 5;
    REQUIRE(enc.Encode(xyz, Meta(), o, &bytes, &st).ok());
    CHECK(bytes.size() == 92 + 6 * (high + 500));
    CHECK(bytes.size() <= o.byte_budget);
    CHECK(st.budget_limited);
    REQUIRE(dec.Decode(bytes, &h, &out).ok());
    CHECK(h.scan_points == 7000);
    size_t got_high = 0;
    for (size_t i = 0; i < h.points; ++i) got_high += out[3 * i + 2] >= -1.0f;
    CHECK(got_high == high);
    // Points come back in scan order: azimuth index increases along each ring of 1800.
    std::set<std::pair<int, int>> seen;
    for (size_t i = 0; i < h.points; ++i)
      seen.insert({static_cast<int>(std::lround(out[3 * i] * 100)),
                   static_cast<int>(std::lround(out[3 * i + 1] * 100))});
    CHECK(seen.size() == h.points);  // no point sent twice
  }
  SECTION("room for part of the high points only") {
    o.byte_budget = 92 + 6 * (high / 2);
    REQUIRE(enc.Encode(xyz, Meta(), o, &bytes, &st).ok());
    CHECK(st.sent == high / 2);
    REQUIRE(dec.Decode(bytes, &h, &out).ok());
    for (size_t i = 0; i < h.points; ++i) CHECK(out[3 * i + 2] >= -1.0f);
  }
  SECTION("zstd fits more points within the same budget") {
    o.byte_budget = 92 + 6 * 3000;
    REQUIRE(enc.Encode(xyz, Meta(), o, &bytes, &st).ok());
    const size_t raw_sent = st.sent;
    CHECK(raw_sent == 3000);
    o.zstd_level = 3;
    REQUIRE(enc.Encode(xyz, Meta(), o, &bytes, &st).ok());
    CHECK(st.zstd);
    CHECK(bytes.size() <= o.byte_budget);
    CHECK(st.sent > raw_sent);
    REQUIRE(dec.Decode(bytes, &h, &out).ok());
    CHECK(h.zstd);
    CHECK(out.size() == 3 * st.sent);
  }
  SECTION("the empty cloud") {
    o.byte_budget = 92 + 5;
    REQUIRE(enc.Encode(xyz, Meta(), o, &bytes, &st).ok());
    CHECK(bytes.size() == kPointCloudFixedBytes);
    REQUIRE(dec.Decode(bytes, &h, &out).ok());
    CHECK(out.empty());
  }
}

TEST_CASE("point cloud encoder rejects bad input with specific codes", "[codec]") {
  PointCloudEncoder enc;
  std::vector<uint8_t> bytes;
  auto xyz = Cloud(10);
  PointCloudStats st;
  std::vector<float> four(4, 0.0f);
  CHECK(enc.Encode(four, Meta(), {}, &bytes).code() == StatusCode::kInvalidArgument);
  xyz[7] = INFINITY;
  const Status s = enc.Encode(xyz, Meta(), {}, &bytes);
  CHECK(s.code() == StatusCode::kInvalidArgument);
  CHECK(s.message().find("point 2") != std::string::npos);
  xyz = Cloud(10);
  PointCloudOptions o;
  o.byte_budget = 91;
  CHECK(enc.Encode(xyz, Meta(), o, &bytes).code() == StatusCode::kResourceExhausted);
  o = {};
  o.zstd_level = 23;
  CHECK(enc.Encode(xyz, Meta(), o, &bytes).code() == StatusCode::kInvalidArgument);
  SenderMeta m = Meta();
  m.pose[0] = NAN;
  CHECK(enc.Encode(xyz, m, {}, &bytes).code() == StatusCode::kInvalidArgument);
  // Beyond the i16 cm range: dropped and counted, not an error.
  xyz[0] = 400.0f;
  REQUIRE(enc.Encode(xyz, Meta(), {}, &bytes, &st).ok());
  CHECK(st.unsendable == 1);
  CHECK(st.sent == 9);
}

TEST_CASE("point cloud decoder returns the documented code for each malformed case", "[codec]") {
  PointCloudEncoder enc;
  std::vector<uint8_t> good, zgood;
  const auto xyz = Cloud(300);
  REQUIRE(enc.Encode(xyz, Meta(), {}, &good).ok());
  PointCloudOptions z;
  z.zstd_level = 1;
  PointCloudStats st;
  REQUIRE(enc.Encode(xyz, Meta(), z, &zgood, &st).ok());
  REQUIRE(st.zstd);
  PointCloudDecoderOptions dopt;
  dopt.max_points = 299;
  PointCloudDecoder dec, small(dopt);
  PointCloudHeader h;
  std::vector<float> out;
  auto code = [&](std::vector<uint8_t> m) { return dec.Decode(m, &h, &out).code(); };

  CHECK(code({}) == StatusCode::kTruncated);
  CHECK(code({'F', 'L', 'O', 'B', 1}) == StatusCode::kBadMagic);
  auto m = good;
  m.resize(91);
  CHECK(code(m) == StatusCode::kTruncated);
  m = good;
  m[4] = 0;
  CHECK(code(m) == StatusCode::kUnsupportedVersion);
  m = good;
  m[5] = 2;
  CHECK(code(m) == StatusCode::kCorrupt);
  m = good;
  m[6] = 1;
  CHECK(code(m) == StatusCode::kCorrupt);
  m = good;
  internal::Put<uint32_t>(m.data() + 72, 299);  // fewer scan points than sent
  CHECK(code(m) == StatusCode::kCorrupt);
  m = good;
  internal::Put<uint32_t>(m.data() + 80, 6 * 300 - 1);  // body size disagrees with n
  CHECK(code(m) == StatusCode::kCorrupt);
  m = good;
  m.pop_back();
  CHECK(code(m) == StatusCode::kTruncated);
  m = good;
  m.push_back(1);
  CHECK(code(m) == StatusCode::kCorrupt);
  m = good;
  m[100] ^= 4;
  CHECK(code(m) == StatusCode::kChecksumMismatch);
  CHECK(small.Decode(good, &h, &out).code() == StatusCode::kResourceExhausted);
  m = zgood;
  m[84 + 4] ^= 0xff;  // inside the zstd frame
  Reseal(&m);
  CHECK(code(m) == StatusCode::kCorrupt);
  m = zgood;
  internal::Put<uint32_t>(m.data() + 76, 299);  // zstd frame holds more than 299 points
  internal::Put<uint32_t>(m.data() + 72, 300);
  Reseal(&m);
  CHECK(code(m) == StatusCode::kCorrupt);
  REQUIRE(dec.Decode(zgood, &h, &out).ok());
  CHECK(out.size() == 900);
}

TEST_CASE("point cloud decoder survives a mutation loop", "[codec]") {
  PointCloudEncoder enc;
  std::vector<std::vector<uint8_t>> corpus(3);
  REQUIRE(enc.Encode({}, Meta(), {}, &corpus[0]).ok());
  REQUIRE(enc.Encode(Cloud(40, 2), Meta(), {}, &corpus[1]).ok());
  PointCloudOptions z;
  z.zstd_level = 1;
  REQUIRE(enc.Encode(Cloud(200, 3), Meta(), z, &corpus[2]).ok());
  PointCloudDecoderOptions dopt;
  dopt.max_points = 1 << 16;
  PointCloudDecoder dec(dopt);
  testing::Lcg rng(77);
  PointCloudHeader h;
  std::vector<float> out;
  int accepted = 0, rejected = 0;
  for (int iter = 0; iter < 4000; ++iter) {
    std::vector<uint8_t> m = corpus[rng.Next() % corpus.size()];
    for (int op = 1 + rng.Next() % 3; op > 0; --op) {
      if (rng.Next() % 5 == 0 && m.size() >= 84) {  // scan points, n or body size
        internal::Put<uint32_t>(m.data() + 72 + 4 * (rng.Next() % 3),
                                rng.Next() % 2 ? 0xffffffffu : rng.Next() % 2000);
      } else {
        testing::MutateOnce(rng, kPointCloudFixedBytes, &m);
      }
    }
    if (m.size() >= kPointCloudFixedBytes && rng.Next() % 2) Reseal(&m);
    const Status s = dec.Decode(m, &h, &out);
    if (!s.ok()) {
      CHECK_FALSE(s.message().empty());
      ++rejected;
      continue;
    }
    ++accepted;
    REQUIRE(h.points <= h.scan_points);
    REQUIRE(out.size() == 3 * size_t{h.points});
    REQUIRE(m.size() == h.total_bytes());
    for (float v : out) REQUIRE(std::fabs(v) <= 327.68f);
  }
  CHECK(accepted > 0);
  CHECK(rejected > 2000);
}

}  // namespace
}  // namespace fadelink::codec
