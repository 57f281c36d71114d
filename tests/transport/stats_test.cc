#include "fadelink/transport/stats.h"

#include <catch2/catch.hpp>
#include <nlohmann/json.hpp>

using namespace fadelink::transport;

TEST_CASE("percentiles are nearest-rank", "[transport]") {
  std::vector<int64_t> v;
  for (int i = 100; i >= 1; --i) v.push_back(i);
  CHECK(Percentile(v, 0.5) == 50);
  CHECK(Percentile(v, 0.95) == 95);
  CHECK(Percentile(v, 0.99) == 99);
  CHECK(Percentile(v, 1.0) == 100);
  std::vector<int64_t> empty;
  CHECK(Percentile(empty, 0.5) == 0);
  LatencyRecorder r;
  for (int i = 1; i <= 1000; ++i) r.Add(i * 1'000'000LL);
  const LatencySummary s = r.Summary();
  CHECK(s.count == 1000);
  CHECK(s.p50_ms == Approx(500));
  CHECK(s.p99_ms == Approx(990));
  CHECK(s.max_ms == Approx(1000));
}

TEST_CASE("latency recorder stays bounded: percentiles over the recent window, count/mean/max over all",
          "[transport]") {
  LatencyRecorder r(100);
  r.Add(5'000'000'000);  // one early outlier, later pushed out of the window
  for (int i = 1; i <= 1000; ++i) r.Add(i * 1'000'000LL);
  CHECK(r.size() == 100);
  const LatencySummary s = r.Summary();
  CHECK(s.count == 1001);
  CHECK(s.max_ms == Approx(5000));
  CHECK(s.mean_ms == Approx((5000.0 + 500.5 * 1000) / 1001));
  CHECK(s.p50_ms == Approx(950));  // the window holds 901..1000 ms
  CHECK(s.p99_ms == Approx(999));
  LatencyRecorder total;
  total.Merge(r);
  total.Merge(r);
  CHECK(total.Summary().count == 2002);
  CHECK(total.Summary().max_ms == Approx(5000));
  CHECK(total.Summary().mean_ms == Approx(s.mean_ms));
}

TEST_CASE("late and too-late thresholds follow ros2-performance", "[transport]") {
  CHECK(LateThresholdNs(10) == 5'000'000);       // min(20 ms, 5 ms)
  CHECK(TooLateThresholdNs(10) == 50'000'000);   // min(100 ms, 50 ms)
  CHECK(LateThresholdNs(100) == 2'000'000);      // 20 % of 10 ms
  CHECK(TooLateThresholdNs(100) == 10'000'000);
  // Exclusive categories, as ros2-performance counts them.
  CHECK(ClassifyLatency(5'000'000, 10) == Lateness::kOnTime);
  CHECK(ClassifyLatency(5'000'001, 10) == Lateness::kLate);
  CHECK(ClassifyLatency(50'000'000, 10) == Lateness::kLate);
  CHECK(ClassifyLatency(50'000'001, 10) == Lateness::kTooLate);
  CHECK(ClassifyLatency(3'000'000, 100) == Lateness::kLate);
}

TEST_CASE("agent stats serialise to JSON with per-link entries", "[transport]") {
  AgentStats s;
  s.agent = 3;
  s.sent = 5;
  LinkStats& l = s.links[7];
  l.sender = 7;
  l.delivered = 4;
  l.lost = 1;
  l.latency.Add(2'000'000);
  s.bev_history.reader_unread = 2;
  s.bev_history.writer_limit = 4;
  s.status_history.writer_acknowledged = false;
  s.delivery_queue_peak = 9;
  const auto j = nlohmann::json::parse(AgentStatsJson(s));
  CHECK(j["agent"] == 3);
  CHECK(j["sent"] == 5);
  REQUIRE(j["links"].size() == 1);
  CHECK(j["links"][0]["sender"] == 7);
  CHECK(j["links"][0]["lost"] == 1);
  CHECK(j["links"][0]["latency"]["p50_ms"] == Approx(2.0));
  CHECK(s.Total().delivered == 4);
  CHECK(j["history"]["bev"]["reader_unread"] == 2);
  CHECK(j["history"]["bev"]["writer_limit"] == 4);
  CHECK(j["history"]["status"]["writer_acknowledged"] == false);
  CHECK(j["history"]["delivery_queue_peak"] == 9);
}
