#include "fadelink/transport/link_model.h"

#include <catch2/catch.hpp>
#include <cmath>
#include <vector>

using namespace fadelink::transport;

TEST_CASE("frame airtime follows preamble + signal + whole OFDM symbols", "[transport]") {
  LinkParams p;              // 28 Mbit/s: 224 data bits = 28 B per 8 us symbol
  p.channel_access = false;  // the PHY's part; channel access is checked below
  REQUIRE(p.BitsPerSymbol() == 224);
  // 1398 + 36 = 1434 B = 11472 bits -> 52 symbols (51.2 rounded up).
  CHECK(FrameAirtimeNs(p, 1398) == 32'000 + 8'000 + 52 * 8'000);
  // 0 B payload still carries 36 B of framing: 288 bits -> 2 symbols.
  CHECK(FrameAirtimeNs(p, 0) == 40'000 + 2 * 8'000);
  p.rate_bps = 6e6;  // 48 bits per symbol
  CHECK(p.BitsPerSymbol() == 48);
  CHECK(FrameAirtimeNs(p, 100) == 40'000 + 23 * 8'000);  // 1088 bits / 48 = 22.7 -> 23
}

TEST_CASE("channel access adds AIFS and the mean backoff of the access category", "[transport]") {
  LinkParams p;  // 10 MHz OCB: slot 13 us, SIFS 32 us; AC_BE by default
  REQUIRE(p.channel_access);
  // AIFS = 32 + AIFSN x 13 us, mean backoff CWmin / 2 slots.
  CHECK(p.ChannelAccessNs() == 32'000 + 6 * 13'000 + 97'500);  // AC_BE: 207.5 us
  const struct {
    AccessCategory ac;
    const char* name;
    int aifsn, cw_min;
    int64_t access_ns;
  } table[] = {{AccessCategory::kBackground, "bk", 9, 15, 32'000 + 117'000 + 97'500},
               {AccessCategory::kBestEffort, "be", 6, 15, 32'000 + 78'000 + 97'500},
               {AccessCategory::kVideo, "vi", 3, 7, 32'000 + 39'000 + 45'500},
               {AccessCategory::kVoice, "vo", 2, 3, 32'000 + 26'000 + 19'500}};
  for (const auto& row : table) {
    INFO(row.name);
    p.access_category = row.ac;
    CHECK(OcbEdca(row.ac).aifsn == row.aifsn);
    CHECK(OcbEdca(row.ac).cw_min == row.cw_min);
    CHECK(p.ChannelAccessNs() == row.access_ns);
    CHECK(AccessCategoryName(row.ac) == row.name);
    CHECK(AccessCategoryFromName(row.name).value() == row.ac);
    LinkParams phy = p;
    phy.channel_access = false;
    for (uint32_t bytes : {0u, 100u, 1398u})
      CHECK(FrameAirtimeNs(p, bytes) == FrameAirtimeNs(phy, bytes) + row.access_ns);
  }
  CHECK_FALSE(AccessCategoryFromName("BE").ok());
  CHECK(AccessCategoryFromName("voice").status().message().find("bk, be, vi or vo") !=
        std::string::npos);
  p.channel_access = false;
  CHECK(p.ChannelAccessNs() == 0);
  CHECK(p.CollisionProbability(5) == 0.0);
}

TEST_CASE("a three-frame message pays channel access three times", "[transport]") {
  LinkParams p, phy;
  phy.channel_access = false;
  const std::vector<uint32_t> dgrams = {3000};  // 1398 + 1398 + 204
  const AirCost with = CostOfDatagrams(p, dgrams), without = CostOfDatagrams(phy, dgrams);
  CHECK(with.frames == 3);
  CHECK(with.airtime_ns == without.airtime_ns + 3 * 207'500);
  CHECK(with.wire_bytes == without.wire_bytes);
  // 207.5 us at 28 Mbit/s is 726.25 B of airtime a frame.
  CHECK(with.on_air_bytes - without.on_air_bytes == Approx(3 * 726.25).margin(1.0));
}

TEST_CASE("datagrams split into radio frames of at most 1398 B", "[transport]") {
  LinkParams p;
  const std::vector<uint32_t> one = {1398};
  AirCost c = CostOfDatagrams(p, one);
  CHECK(c.frames == 1);
  CHECK(c.wire_bytes == 1398);
  const std::vector<uint32_t> two = {1399, 3000};
  c = CostOfDatagrams(p, two);
  CHECK(c.frames == 2 + 3);  // 1398 + 1, then 1398 + 1398 + 204
  CHECK(c.wire_bytes == 4399);
  CHECK(c.airtime_ns ==
        3 * FrameAirtimeNs(p, 1398) + FrameAirtimeNs(p, 1) + FrameAirtimeNs(p, 204));
  // On-air bytes are the airtime at R, rounded up.
  CHECK(c.on_air_bytes == static_cast<uint64_t>(std::ceil(c.airtime_ns * 28e6 / 8e9 - 1e-6)));
}

TEST_CASE("incomplete gamma matches closed forms", "[transport]") {
  // Q(1, x) = exp(-x); Q(0.5, x) = erfc(sqrt(x)); Q(2, x) = (1 + x) exp(-x).
  for (double x : {0.0, 0.01, 0.3, 1.0, 2.5, 7.0, 20.0}) {
    CHECK(RegularizedUpperGamma(1.0, x) == Approx(std::exp(-x)).epsilon(1e-10).margin(1e-14));
    CHECK(RegularizedUpperGamma(0.5, x) ==
          Approx(std::erfc(std::sqrt(x))).epsilon(1e-10).margin(1e-14));
    CHECK(RegularizedUpperGamma(2.0, x) ==
          Approx((1 + x) * std::exp(-x)).epsilon(1e-10).margin(1e-14));
  }
}

TEST_CASE("delivery probability falls with distance and is zero beyond range", "[transport]") {
  LinkParams p;
  double prev = 1.0;
  for (double d = 0; d <= 70.0; d += 5) {
    const double s = FrameSuccessProbability(p, d);
    CHECK(s <= prev + 1e-12);
    CHECK(s > 0.9);
    prev = s;
  }
  CHECK(FrameSuccessProbability(p, 0) == 1.0);
  CHECK(FrameSuccessProbability(p, 70.01) == 0.0);
  CHECK(FrameSuccessProbability(p, std::nan("")) == 0.0);
  p.fading = false;
  CHECK(FrameSuccessProbability(p, 69) == 1.0);
  // m = 1.5 at 70 m: Q(1.5, 1.5 * (70/200)^2).
  p.fading = true;
  CHECK(FrameSuccessProbability(p, 70) == Approx(RegularizedUpperGamma(1.5, 1.5 * 0.35 * 0.35)));
}

TEST_CASE("link model queues on the shared channel under a manual clock", "[transport]") {
  ManualClock clock(1'000'000'000);
  LinkParams p;
  p.fading = false;
  LinkModel link(p, &clock);
  const std::vector<uint32_t> dgrams = {3000};
  const AirCost cost = CostOfDatagrams(p, dgrams);
  // Own transmission at t0 occupies the channel; a neighbour sending at the same time waits.
  const int64_t t0 = clock.NowNs();
  CHECK(link.Transmit(t0, cost) == t0 + cost.airtime_ns);
  LinkVerdict v = link.Receive(7, 1, 0, t0, 10.0, cost);
  CHECK(v.delivered);
  CHECK(v.queueing_ns == cost.airtime_ns);
  CHECK(v.arrival_ns == t0 + 2 * cost.airtime_ns + p.processing_ns);
  // After the channel is idle again there is no queueing.
  v = link.Receive(7, 1, 1, t0 + 10'000'000, 10.0, cost);
  CHECK(v.queueing_ns == 0);
  CHECK(v.arrival_ns == t0 + 10'000'000 + cost.airtime_ns + p.processing_ns);
  // Out of range: not delivered and the channel stays as it was.
  const int64_t busy = link.channel_busy_until_ns();
  v = link.Receive(8, 1, 0, t0 + 20'000'000, 71.0, cost);
  CHECK_FALSE(v.in_range);
  CHECK_FALSE(v.delivered);
  CHECK(link.channel_busy_until_ns() == busy);
}

TEST_CASE("fading loss is deterministic per seed and matches its probability", "[transport]") {
  ManualClock clock;
  LinkParams p;
  p.seed = 42;
  const std::vector<uint32_t> dgrams = {2800};
  const AirCost cost = CostOfDatagrams(p, dgrams);
  auto run = [&](uint64_t seed) {
    LinkParams q = p;
    q.seed = seed;
    LinkModel link(q, &clock);
    std::vector<bool> out;
    for (uint32_t s = 0; s < 4000; ++s)
      out.push_back(link.Receive(3, 1, s, s * 100'000'000LL, 65.0, cost).delivered);
    return out;
  };
  const std::vector<bool> a = run(42), b = run(42), c = run(43);
  CHECK(a == b);
  CHECK(a != c);
  const double expected = std::pow(FrameSuccessProbability(p, 65.0), cost.frames);
  double delivered = 0;
  for (bool x : a) delivered += x;
  CHECK(delivered / a.size() == Approx(expected).margin(0.03));
  CHECK(expected < 0.99);  // the test would be vacuous without loss at 65 m
}

TEST_CASE("senders waiting for the channel collide with the backoff's slot probability",
          "[transport]") {
  ManualClock clock;
  LinkParams p;
  p.fading = false;  // only collisions lose messages here
  const std::vector<uint32_t> one_frame = {1000};
  const AirCost cost = CostOfDatagrams(p, one_frame);
  REQUIRE(cost.frames == 1);
  // A long own transmission holds the channel; k senders then queue behind it one by one: the
  // i-th finds i others waiting.
  const std::vector<uint32_t> long_dgram = {60'000};
  const AirCost long_cost = CostOfDatagrams(p, long_dgram);
  constexpr int kWaiting = 5, kRounds = 3000;
  std::vector<double> delivered(kWaiting, 0.0);
  for (int round = 0; round < kRounds; ++round) {
    LinkParams q = p;
    q.seed = round;
    LinkModel link(q, &clock);
    const int64_t t0 = int64_t{round} * 1'000'000'000;
    link.Transmit(t0, long_cost);
    for (int i = 0; i < kWaiting; ++i) {
      const LinkVerdict v = link.Receive(10 + i, 1, 0, t0 + 1'000 * (i + 1), 20.0, cost);
      CHECK(v.contenders == static_cast<size_t>(i));
      CHECK(v.delivered != v.collided);
      delivered[i] += v.delivered;
    }
  }
  for (int i = 0; i < kWaiting; ++i) {
    INFO("contenders " << i);
    const double expected = std::pow(1.0 - 1.0 / 16.0, i);  // AC_BE: CWmin + 1 = 16 slots
    CHECK(p.CollisionProbability(i) == Approx(1.0 - expected));
    CHECK(delivered[i] / kRounds == Approx(expected).margin(0.025));
  }
  // On an idle channel nobody waits: no collision.
  LinkModel idle(p, &clock);
  for (uint32_t s = 0; s < 200; ++s) {
    const LinkVerdict v = idle.Receive(3, 1, s, int64_t{s} * 100'000'000, 20.0, cost);
    CHECK(v.contenders == 0);
    CHECK(v.delivered);
  }
  // Without channel access the same queue loses nothing.
  LinkParams phy = p;
  phy.channel_access = false;
  LinkModel link(phy, &clock);
  link.Transmit(0, CostOfDatagrams(phy, long_dgram));
  for (int i = 0; i < kWaiting; ++i) {
    const LinkVerdict v = link.Receive(10 + i, 1, 0, 1'000 * (i + 1), 20.0, cost);
    CHECK(v.delivered);
    CHECK_FALSE(v.collided);
  }
}
