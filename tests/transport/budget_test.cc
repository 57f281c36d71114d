#include "fadelink/transport/budget.h"

#include <catch2/catch.hpp>
#include <map>

#include "fadelink/transport/participant.h"
#include "fadelink/transport/security.h"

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

TEST_CASE("datagrams without INFO_DST as captured with two readers per writer", "[transport]") {
  // tests/transport/capture_check.sh with 3 peers: each writer's 3,144 B sample went to its two
  // readers as one 3,288 B datagram each, its 150,144 B sample as 65,480 + 65,480 + 19,652
  // (the participant sets info_dst_bytes to 0 unless exactly one remote participant reads).
  WireModel w;
  w.info_dst_bytes = 0;
  CHECK(w.Datagrams(3144) == std::vector<uint32_t>{3288});
  CHECK(w.Datagrams(150144) == std::vector<uint32_t>({65480, 65480, 19652}));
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
    // What is left of the share is less than one more (shortest) radio frame would cost.
    const double shortest_frame = FrameAirtimeNs(link, 1) * link.rate_bps / 8e9;
    CHECK(share - SampleAirCost(link, w, fixed + n).on_air_bytes < shortest_frame);
  }
  CHECK(CodecBudgetForShare(link, w, fixed, 10, 9437184) == 0);
}

TEST_CASE("budget accountant reports every frame over capacity once", "[transport]") {
  BudgetAccountant acc(1000);
  CHECK_FALSE(acc.Add(0, 600));
  CHECK_FALSE(acc.Add(0, 400));   // exactly at capacity: fine
  CHECK(acc.Add(0, 1));           // over
  CHECK_FALSE(acc.Add(0, 500));   // same frame: reported already
  CHECK_FALSE(acc.Add(1, 1000));  // next frame
  CHECK(acc.Add(2, 1001));
  const auto v = acc.Violations();
  REQUIRE(v.size() == 2);
  CHECK(v[0].frame == 0);
  CHECK(v[0].on_air_bytes == 1001);
  CHECK(v[1].frame == 2);
  CHECK(acc.PeakFrameBytes() == 1501);
}

// The demo's case: five senders within their shares whose stamps jitter with processing time
// across the 100 ms windows (frame start 60 ms into a window, 5 or 45 ms of processing), so two
// frames of a sender share a stamp window. Per frame sequence (the paper's constraint) they fit.
TEST_CASE("budget accountant counts per sender frame, not per stamp window", "[transport]") {
  const uint64_t capacity = 350'000, share = 69'300;
  const int64_t period = 100'000'000;
  BudgetAccountant acc(capacity);
  std::map<int64_t, uint64_t> per_window;  // what a stamp-window count would have seen
  for (uint32_t f = 0; f < 20; ++f) {
    for (int sender = 0; sender < 5; ++sender) {
      const int64_t stamp =
          f * period + period * 6 / 10 + (f % 2 == 0 ? 45 : 5) * 1'000'000 + sender;
      per_window[stamp / period] += share;
      CHECK_FALSE(acc.Add(f, share));
    }
  }
  CHECK(acc.violation_count() == 0);
  CHECK(acc.PeakFrameBytes() == 5 * share);
  uint64_t window_peak = 0;
  for (const auto& [w, total] : per_window) window_peak = std::max(window_peak, total);
  CHECK(window_peak == 10 * share);  // > capacity: the old count's false violations

  // One sender over its share in frame 7 puts that frame, and only that one, over capacity.
  BudgetAccountant over(capacity);
  for (uint32_t f = 0; f < 20; ++f) {
    for (int sender = 0; sender < 5; ++sender)
      over.Add(f, sender == 2 && f == 7 ? share + 5'000 : share);
  }
  const auto v = over.Violations();
  REQUIRE(v.size() == 1);
  CHECK(v[0].frame == 7);
  CHECK(v[0].on_air_bytes == 5 * share + 5'000);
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
  CHECK(small_secured.on_air_bytes > small_plain.on_air_bytes);
  // On the PHY alone the extra bytes cost more airtime; with channel access counted, the secured
  // map's fewer, longer datagrams can need fewer radio frames, each paying AIFS and backoff.
  plain.link.channel_access = secured.link.channel_access = false;
  CHECK(MessageAirCost(secured, dense).on_air_bytes > MessageAirCost(plain, dense).on_air_bytes);
}
