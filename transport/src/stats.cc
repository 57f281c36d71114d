#include "fadelink/transport/stats.h"

#include <algorithm>
#include <cmath>
#include <nlohmann/json.hpp>

namespace fadelink::transport {

LatencyRecorder::LatencyRecorder() : counts_(kBuckets, 0) {}

size_t LatencyRecorder::BucketOf(int64_t latency_ns) {
  if (latency_ns < kLowestNs) return 0;
  const double b =
      std::floor(std::log(static_cast<double>(latency_ns) / kLowestNs) / std::log(kBucketRatio));
  return std::min(static_cast<size_t>(b) + 1, kBuckets - 1);
}

int64_t LatencyRecorder::BucketValue(size_t bucket) const {
  // Bucket b >= 1 holds [1 us * r^(b-1), 1 us * r^b): report its geometric midpoint.
  const double mid =
      bucket == 0 ? 0.0 : kLowestNs * std::pow(kBucketRatio, static_cast<double>(bucket) - 0.5);
  return std::clamp(static_cast<int64_t>(std::llround(mid)), min_ns_, max_ns_);
}

void LatencyRecorder::Add(int64_t latency_ns) {
  sum_ns_ += static_cast<double>(latency_ns);
  min_ns_ = count_ == 0 ? latency_ns : std::min(min_ns_, latency_ns);
  max_ns_ = count_ == 0 ? latency_ns : std::max(max_ns_, latency_ns);
  uint32_t& c = counts_[BucketOf(latency_ns)];
  if (c < UINT32_MAX) ++c;  // 4e9 samples of one bucket: over 13 years of one 10 Hz link
  ++count_;
}

void LatencyRecorder::Merge(const LatencyRecorder& other) {
  if (other.count_ == 0) return;
  min_ns_ = count_ == 0 ? other.min_ns_ : std::min(min_ns_, other.min_ns_);
  max_ns_ = count_ == 0 ? other.max_ns_ : std::max(max_ns_, other.max_ns_);
  for (size_t b = 0; b < kBuckets; ++b) {
    counts_[b] = static_cast<uint32_t>(
        std::min<uint64_t>(uint64_t{counts_[b]} + other.counts_[b], UINT32_MAX));
  }
  count_ += other.count_;
  sum_ns_ += other.sum_ns_;
}

int64_t LatencyRecorder::Quantile(double q) const {
  if (count_ == 0) return 0;
  const double rank =
      std::clamp(std::ceil(q * static_cast<double>(count_)), 1.0, static_cast<double>(count_));
  if (rank <= 1.0) return min_ns_;  // the extremes are kept exactly
  if (rank >= static_cast<double>(count_)) return max_ns_;
  uint64_t seen = 0;
  for (size_t b = 0; b < kBuckets; ++b) {
    seen += counts_[b];
    if (static_cast<double>(seen) >= rank) return BucketValue(b);
  }
  return max_ns_;
}

int64_t Percentile(std::vector<int64_t>& values, double q) {
  if (values.empty()) return 0;
  const double rank = std::ceil(q * static_cast<double>(values.size()));
  const size_t idx =
      static_cast<size_t>(std::clamp(rank, 1.0, static_cast<double>(values.size()))) - 1;
  std::nth_element(values.begin(), values.begin() + static_cast<std::ptrdiff_t>(idx), values.end());
  return values[idx];
}

LatencySummary LatencyRecorder::Summary() const {
  LatencySummary s;
  s.count = count_;
  if (count_ == 0) return s;
  s.p50_ms = Quantile(0.50) * 1e-6;
  s.p95_ms = Quantile(0.95) * 1e-6;
  s.p99_ms = Quantile(0.99) * 1e-6;
  s.max_ms = max_ns_ * 1e-6;
  s.mean_ms = sum_ns_ / static_cast<double>(count_) * 1e-6;
  return s;
}

LatencySummary SummarizeSamples(std::vector<int64_t> v) {
  LatencySummary s;
  s.count = v.size();
  if (v.empty()) return s;
  double sum = 0;
  for (int64_t x : v) sum += static_cast<double>(x);
  s.mean_ms = sum / static_cast<double>(v.size()) * 1e-6;
  s.max_ms = *std::max_element(v.begin(), v.end()) * 1e-6;
  s.p50_ms = Percentile(v, 0.50) * 1e-6;
  s.p95_ms = Percentile(v, 0.95) * 1e-6;
  s.p99_ms = Percentile(v, 0.99) * 1e-6;
  return s;
}

int64_t LateThresholdNs(double frame_rate_hz) {
  const double period_ns = 1e9 / frame_rate_hz;
  return static_cast<int64_t>(std::min(0.2 * period_ns, 5e6));
}

int64_t TooLateThresholdNs(double frame_rate_hz) {
  const double period_ns = 1e9 / frame_rate_hz;
  return static_cast<int64_t>(std::min(period_ns, 50e6));
}

Lateness ClassifyLatency(int64_t latency_ns, double frame_rate_hz) {
  if (latency_ns > TooLateThresholdNs(frame_rate_hz)) return Lateness::kTooLate;
  if (latency_ns > LateThresholdNs(frame_rate_hz)) return Lateness::kLate;
  return Lateness::kOnTime;
}

LinkStats AgentStats::Total() const {
  LinkStats t;
  for (const auto& [sender, l] : links) {
    t.received += l.received;
    t.delivered += l.delivered;
    t.link_dropped += l.link_dropped;
    t.link_collided += l.link_collided;
    t.lost += l.lost;
    t.reordered += l.reordered;
    t.sequence_jumps += l.sequence_jumps;
    t.late += l.late;
    t.too_late += l.too_late;
    t.payload_bytes += l.payload_bytes;
    t.on_air_bytes += l.on_air_bytes;
    t.latency.Merge(l.latency);
    t.transport_latency.Merge(l.transport_latency);
  }
  return t;
}

namespace {
nlohmann::json LatencyJson(const LatencySummary& s) {
  return {{"count", s.count},   {"p50_ms", s.p50_ms}, {"p95_ms", s.p95_ms},
          {"p99_ms", s.p99_ms}, {"max_ms", s.max_ms}, {"mean_ms", s.mean_ms}};
}
nlohmann::json HistoryJson(const TopicHistoryStats& h) {
  return {{"reader_unread", h.reader_unread},
          {"reader_unread_peak", h.reader_unread_peak},
          {"reader_limit", h.reader_limit},
          {"writer_limit", h.writer_limit},
          {"writer_acknowledged", h.writer_acknowledged}};
}
}  // namespace

std::string AgentStatsJson(const AgentStats& s) {
  nlohmann::json links = nlohmann::json::array();
  for (const auto& [sender, l] : s.links) {
    links.push_back({{"sender", sender},
                     {"received", l.received},
                     {"delivered", l.delivered},
                     {"link_dropped", l.link_dropped},
                     {"link_collided", l.link_collided},
                     {"lost", l.lost},
                     {"reordered", l.reordered},
                     {"sequence_jumps", l.sequence_jumps},
                     {"late", l.late},
                     {"too_late", l.too_late},
                     {"payload_bytes", l.payload_bytes},
                     {"on_air_bytes", l.on_air_bytes},
                     {"latency", LatencyJson(l.latency.Summary())},
                     {"transport_latency", LatencyJson(l.transport_latency.Summary())}});
  }
  nlohmann::json j = {{"agent", s.agent},
                      {"sent", s.sent},
                      {"sent_payload_bytes", s.sent_payload_bytes},
                      {"sent_on_air_bytes", s.sent_on_air_bytes},
                      {"sent_wire_bytes", s.sent_wire_bytes},
                      {"publish_failures", s.publish_failures},
                      {"over_share_refused", s.over_share_refused},
                      {"status_sent", s.status_sent},
                      {"status_received", s.status_received},
                      {"malformed_rejected", s.malformed_rejected},
                      {"senders_refused", s.senders_refused},
                      {"senders_evicted", s.senders_evicted},
                      {"identity_mismatch", s.identity_mismatch},
                      {"rtps_sequence_jumps", s.rtps_sequence_jumps},
                      {"budget_violations", s.budget_violations},
                      {"peak_frame_on_air_bytes", s.peak_frame_on_air_bytes},
                      {"capacity_bytes", s.capacity_bytes},
                      {"share_bytes", s.share_bytes},
                      {"share_mbps", s.share_mbps},
                      {"sent_on_air_mbps", s.sent_on_air_mbps},
                      {"history",
                       {{"bev", HistoryJson(s.bev_history)},
                        {"status", HistoryJson(s.status_history)},
                        {"delivery_queue", s.delivery_queue},
                        {"delivery_queue_peak", s.delivery_queue_peak}}},
                      {"links", links}};
  return j.dump();
}

}  // namespace fadelink::transport
