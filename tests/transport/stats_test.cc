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
  const LatencySummary exact = SummarizeSamples({40'000'000, 10'000'000, 30'000'000, 20'000'000});
  CHECK(exact.count == 4);
  CHECK(exact.p50_ms == 20);
  CHECK(exact.p99_ms == 40);
  CHECK(exact.mean_ms == 25);
  CHECK(exact.max_ms == 40);
}

TEST_CASE(
    "latency recorder: fixed memory, percentiles within 0.5 % of nearest rank, exact "
    "count/mean/min/max",
    "[transport]") {
  LatencyRecorder r;
  std::vector<int64_t> all;
  r.Add(5'000'000'000);  // one early outlier stays in the whole-run figures
  all.push_back(5'000'000'000);
  for (int i = 1; i <= 1000; ++i) {
    r.Add(i * 1'000'000LL);
    all.push_back(i * 1'000'000LL);
  }
  const LatencySummary s = r.Summary();
  const LatencySummary e = SummarizeSamples(all);
  CHECK(s.count == 1001);
  CHECK(s.max_ms == Approx(5000));
  CHECK(s.mean_ms == Approx((5000.0 + 500.5 * 1000) / 1001));
  CHECK(s.p50_ms == Approx(e.p50_ms).epsilon(0.005));
  CHECK(s.p95_ms == Approx(e.p95_ms).epsilon(0.005));
  CHECK(s.p99_ms == Approx(e.p99_ms).epsilon(0.005));
  CHECK(r.Quantile(1.0) == 5'000'000'000);  // the extremes are exact
  CHECK(r.Quantile(1e-9) == 1'000'000);
  CHECK(r.Quantile(2.0 / 1001) == Approx(2'000'000).epsilon(0.005));  // rank 2
  // Bucket edges: 1 us * 1.01^b; everything below 1 us (also negative: skewed clocks) and
  // above 1,000 s is kept in the under/overflow buckets.
  CHECK(LatencyRecorder::BucketOf(-5) == 0);
  CHECK(LatencyRecorder::BucketOf(999) == 0);
  CHECK(LatencyRecorder::BucketOf(1'000) == 1);
  CHECK(LatencyRecorder::BucketOf(1'009) == 1);
  CHECK(LatencyRecorder::BucketOf(1'011) == 2);
  CHECK(LatencyRecorder::BucketOf(2'000'000'000'000) == LatencyRecorder::kBuckets - 1);
  CHECK(LatencyRecorder::BucketOf(999'000'000'000) < LatencyRecorder::kBuckets - 1);
  LatencyRecorder skewed;
  skewed.Add(-2'000'000);
  skewed.Add(-1'000'000);
  skewed.Add(-1'500'000);
  CHECK(skewed.Summary().p50_ms ==
        Approx(-1.0));  // the underflow bucket's 0, clamped into [min, max]
  CHECK(skewed.Summary().mean_ms == Approx(-1.5));
  CHECK(skewed.Quantile(1.0) == -1'000'000);

  // A whole run in constant memory: a million samples later the percentiles still track
  // the exact ones of every sample.
  LatencyRecorder big;
  std::vector<int64_t> big_all;
  uint64_t x = 88172645463325252ull;
  for (int i = 0; i < 1'000'000; ++i) {
    x ^= x << 13, x ^= x >> 7, x ^= x << 17;
    const int64_t v = 100'000 + static_cast<int64_t>(x % 50'000'000);  // 0.1 .. 50 ms
    big.Add(v);
    big_all.push_back(v);
  }
  const LatencySummary bs = big.Summary(), be = SummarizeSamples(big_all);
  CHECK(bs.count == 1'000'000);
  CHECK(bs.p50_ms == Approx(be.p50_ms).epsilon(0.005));
  CHECK(bs.p99_ms == Approx(be.p99_ms).epsilon(0.005));
  CHECK(bs.max_ms == Approx(be.max_ms));

  LatencyRecorder total;
  total.Merge(r);
  total.Merge(r);
  CHECK(total.Summary().count == 2002);
  CHECK(total.Summary().max_ms == Approx(5000));
  CHECK(total.Summary().mean_ms == Approx(s.mean_ms));
  CHECK(total.Summary().p50_ms == Approx(s.p50_ms));
  LatencyRecorder empty;
  total.Merge(empty);
  CHECK(total.Summary().count == 2002);
  CHECK(empty.Summary().count == 0);
  CHECK(empty.Quantile(0.5) == 0);
}

TEST_CASE("late and too-late thresholds follow ros2-performance", "[transport]") {
  CHECK(LateThresholdNs(10) == 5'000'000);      // min(20 ms, 5 ms)
  CHECK(TooLateThresholdNs(10) == 50'000'000);  // min(100 ms, 50 ms)
  CHECK(LateThresholdNs(100) == 2'000'000);     // 20 % of 10 ms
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
