#include "fadelink/transport/link_model.h"

#include <catch2/catch.hpp>
#include <cmath>
#include <vector>

using namespace fadelink::transport;

TEST_CASE("frame airtime follows preamble + signal + whole OFDM symbols", "[transport]") {
  LinkParams p;  // 28 Mbit/s: 224 data bits = 28 B per 8 us symbol
  REQUIRE(p.BitsPerSymbol() == 224);
  // 1398 + 36 = 1434 B = 11472 bits -> 52 symbols (51.2 rounded up).
  CHECK(FrameAirtimeNs(p, 1398) == 32'000 + 8'000 + 52 * 8'000);
  // 0 B payload still carries 36 B of framing: 288 bits -> 2 symbols.
  CHECK(FrameAirtimeNs(p, 0) == 40'000 + 2 * 8'000);
  p.rate_bps = 6e6;  // 48 bits per symbol
  CHECK(p.BitsPerSymbol() == 48);
  CHECK(FrameAirtimeNs(p, 100) == 40'000 + 23 * 8'000);  // 1088 bits / 48 = 22.7 -> 23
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
  CHECK(c.airtime_ns == 3 * FrameAirtimeNs(p, 1398) + FrameAirtimeNs(p, 1) + FrameAirtimeNs(p, 204));
  // On-air bytes are the airtime at R, rounded up.
  CHECK(c.on_air_bytes == static_cast<uint64_t>(std::ceil(c.airtime_ns * 28e6 / 8e9 - 1e-6)));
}

TEST_CASE("incomplete gamma matches closed forms", "[transport]") {
  // Q(1, x) = exp(-x); Q(0.5, x) = erfc(sqrt(x)); Q(2, x) = (1 + x) exp(-x).
  for (double x : {0.0, 0.01, 0.3, 1.0, 2.5, 7.0, 20.0}) {
    CHECK(RegularizedUpperGamma(1.0, x) == Approx(std::exp(-x)).epsilon(1e-10).margin(1e-14));
    CHECK(RegularizedUpperGamma(0.5, x) == Approx(std::erfc(std::sqrt(x))).epsilon(1e-10).margin(1e-14));
    CHECK(RegularizedUpperGamma(2.0, x) == Approx((1 + x) * std::exp(-x)).epsilon(1e-10).margin(1e-14));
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
    for (uint32_t s = 0; s < 4000; ++s) out.push_back(link.Receive(3, 1, s, s * 100'000'000LL, 65.0, cost).delivered);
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
