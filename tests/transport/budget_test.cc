#include "fadelink/transport/budget.h"
#include "fadelink/transport/participant.h"
#include "fadelink/transport/security.h"

#include <catch2/catch.hpp>

using namespace fadelink::transport;

TEST_CASE("wire model matches the datagrams captured from Fast DDS 2.9.1", "[transport]") {
  WireModel w;
  // Captured on loopback: a 3,144 B sample went out as one 3,304 B IP datagram.
  auto d = w.Datagrams(3144);
  REQUIRE(d.size() == 1);
  CHECK(d[0] == 3304);
  CHECK(w.Datagrams(3145)[0] == 3308);  // padded to 4
  // 150,144 B without flow controller: 2 x 65,496 + 19,668.
  d = w.Datagrams(150144);
  REQUIRE(d.size() == 3);
  CHECK(d[0] == 65496);
  CHECK(d[1] == 65496);
  CHECK(d[2] == 19668);
  // Behind a 35,000 B-per-period flow controller: 4 x 34,996 + 11,020.
  w.max_message_bytes = 35000;
  d = w.Datagrams(150144);
  REQUIRE(d.size() == 5);
  CHECK(d[0] == 34996);
  CHECK(d[4] == 11020);
}

TEST_CASE("capacity and fair shares", "[transport]") {
  LinkParams link;
  BudgetParams b;
  CHECK(FrameCapacityBytes(link, b) == 350000);  // 28e6 / 8 / 10
  const std::vector<uint32_t> none;
  CHECK(ShareBytes(link, b, 0, none) == 350000);
  const std::vector<uint32_t> counts = {1, 4};
  b.policy = SharePolicy::kFair;
  CHECK(ShareBytes(link, b, 2, counts) == 350000 / 3);
  b.policy = SharePolicy::kTwoHopFair;  // a neighbour hears 4 agents: use 1 + 4
  CHECK(ShareBytes(link, b, 2, counts) == 350000 / 5);
  b.status_reserve_bytes = 1000;
  CHECK(ShareBytes(link, b, 2, counts) == 350000 / 5 - 1000);
  b.status_reserve_bytes = 10'000'000;
  CHECK(ShareBytes(link, b, 2, counts) == 0);
}

TEST_CASE("codec budget is the largest payload whose sample fits the share", "[transport]") {
  LinkParams link;
  WireModel w;
  const uint64_t fixed = 120;
  for (uint64_t share : {2000ull, 5000ull, 70000ull, 350000ull}) {
    const uint64_t n = CodecBudgetForShare(link, w, fixed, share, 9437184);
    REQUIRE(n > 0);
    CHECK(SampleAirCost(link, w, fixed + n).on_air_bytes <= share);
    CHECK(SampleAirCost(link, w, fixed + n + 1).on_air_bytes > share);
    // Within a radio frame's overhead of the share.
    CHECK(SampleAirCost(link, w, fixed + n).on_air_bytes * 1.0 > share * 0.97);
  }
  CHECK(CodecBudgetForShare(link, w, fixed, 10, 9437184) == 0);
}

TEST_CASE("budget accountant reports every frame over capacity once", "[transport]") {
  BudgetAccountant acc(1000, 100'000'000);
  CHECK_FALSE(acc.Add(0, 600));
  CHECK_FALSE(acc.Add(99'999'999, 400));   // exactly at capacity: fine
  CHECK(acc.Add(99'999'999, 1));           // over
  CHECK_FALSE(acc.Add(50'000'000, 500));   // same frame: reported already
  CHECK_FALSE(acc.Add(100'000'000, 1000)); // next frame
  CHECK(acc.Add(250'000'000, 1001));
  const auto v = acc.Violations();
  REQUIRE(v.size() == 2);
  CHECK(v[0].frame == 0);
  CHECK(v[0].on_air_bytes == 1001);
  CHECK(v[1].frame == 2);
  CHECK(acc.PeakFrameBytes() == 1501);
}

TEST_CASE("secured participants pay DDS-Security's bytes on every datagram", "[transport]") {
  ParticipantConfig plain;
  ParticipantConfig secured = plain;
  secured.security.enabled = true;
  // One datagram, and a dense map that fragments: secured fragments carry 292 B less, so more
  // datagrams (each of them possibly one radio frame shorter).
  const AirCost small_plain = MessageAirCost(plain, 3000);
  const AirCost small_secured = MessageAirCost(secured, 3000);
  CHECK(small_secured.wire_bytes == small_plain.wire_bytes + SecurityOverhead::kBytesPerDatagram);
  const uint64_t dense = 256ull * 48 * 176 * 4;
  const AirCost dense_plain = MessageAirCost(plain, dense);
  const AirCost dense_secured = MessageAirCost(secured, dense);
  CHECK(dense_secured.wire_bytes > dense_plain.wire_bytes + SecurityOverhead::kBytesPerDatagram);
  CHECK(dense_secured.on_air_bytes > dense_plain.on_air_bytes);
}
