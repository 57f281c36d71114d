// Statistics per agent and per link (sender -> this agent): counts, bytes, on-air rate against
// the share, end-to-end latency percentiles and the iRobot ros2-performance categories
// (REFERENCE §3): late > min(20 % of the period, 5 ms), too late > min(period, 50 ms),
// lost = sequence gaps.
#pragma once

#include <cstdint>
#include <map>
#include <string>
#include <vector>

namespace fadelink::transport {

struct LatencySummary {
  uint64_t count = 0;
  double p50_ms = 0, p95_ms = 0, p99_ms = 0, max_ms = 0, mean_ms = 0;
};

// Summarises a latency stream in fixed memory, so an agent that runs for hours neither grows
// nor slows (the agents summarise every frame): a log-spaced histogram (HdrHistogram's idea)
// with buckets 1 % wide from 1 us to 1,000 s, allocated whole at construction, so resident
// memory is flat from the first sample. Count, mean, min and max are exact; a percentile is
// its nearest-rank bucket's geometric midpoint (clamped to [min, max]), within 0.5 % of the
// exact nearest-rank value; values below 1 us (and negative ones, from skewed clocks) share
// the first bucket, values above 1,000 s the last.
class LatencyRecorder {
 public:
  static constexpr double kBucketRatio = 1.01;
  static constexpr int64_t kLowestNs = 1'000;
  static constexpr size_t kBuckets = 2'085;  // 1 us * 1.01^2083 > 1,000 s, plus under/overflow

  LatencyRecorder();
  void Add(int64_t latency_ns);
  LatencySummary Summary() const;
  // Nearest-rank quantile (0 < q <= 1), to the histogram's precision; 0 when empty.
  int64_t Quantile(double q) const;
  void Merge(const LatencyRecorder& other);
  uint64_t count() const { return count_; }

  static size_t BucketOf(int64_t latency_ns);

 private:
  int64_t BucketValue(size_t bucket) const;

  uint64_t count_ = 0;
  double sum_ns_ = 0;
  int64_t min_ns_ = 0, max_ns_ = 0;
  std::vector<uint32_t> counts_;  // kBuckets, zero-filled (touched) up front
};

// Exact nearest-rank summary of a sample set (benchmarks, which keep their samples).
LatencySummary SummarizeSamples(std::vector<int64_t> samples_ns);

// Nearest-rank percentile of `values` (0 < q <= 1); 0 when empty. Reorders values.
int64_t Percentile(std::vector<int64_t>& values, double q);

// Late / too-late thresholds for a stream of `frame_rate_hz`.
int64_t LateThresholdNs(double frame_rate_hz);
int64_t TooLateThresholdNs(double frame_rate_hz);

// ros2-performance's categories are exclusive: a message over the too-late threshold is too
// late and not late (irobot-ros/ros2-performance Tracker::scan); both still count as received
// and in the latency distribution.
enum class Lateness { kOnTime, kLate, kTooLate };
Lateness ClassifyLatency(int64_t latency_ns, double frame_rate_hz);

struct LinkStats {
  uint32_t sender = 0;
  uint64_t received = 0;       // delivered by DDS and valid
  uint64_t delivered = 0;      // passed the link model to the application
  uint64_t link_dropped = 0;   // dropped by the link model (range, fading or a collision)
  uint64_t link_collided = 0;  // of those, lost to a collision (channel access)
  uint64_t lost = 0;           // sequence gaps at DDS level (never arrived)
  uint64_t reordered = 0;      // arrived with a sequence below the highest seen
  // Dropped unaccounted: more than kMaxSequenceJump ahead of the sender's stream while that
  // stream is alive (participant.h), e.g. forged by another writer claiming this sender.
  uint64_t sequence_jumps = 0;
  uint64_t late = 0, too_late = 0;  // exclusive (ClassifyLatency), of the e2e latency
  uint64_t payload_bytes = 0;       // codec bytes delivered
  uint64_t on_air_bytes = 0;        // on-air bytes of everything received from this sender
  int64_t first_stamp_ns = 0, last_stamp_ns = 0;
  uint32_t highest_sequence = 0;
  int64_t last_in_stream_ns = 0;  // receiver's clock at the last sample that fit the stream
  bool any = false;
  LatencyRecorder latency;            // stamp (encode start) -> receive callback done (decode done)
  LatencyRecorder transport_latency;  // sent -> DDS delivery (publish to take)
};

// Occupancy of one topic's DDS histories, sampled when Stats() is called (the soak watches
// these for growth). Fast DDS 2.9's DDS API exposes the reader's unread count but no writer
// history size: the writer side reports its QoS bound (KEEP_LAST depth or KEEP_ALL
// max_samples, which it cannot exceed: write() blocks and then fails, counted in
// publish_failures) and, for a reliable writer, whether every sample is acknowledged.
struct TopicHistoryStats {
  uint64_t reader_unread = 0;       // samples in the reader history not yet taken, now
  uint64_t reader_unread_peak = 0;  // largest backlog seen when a take began
  uint64_t reader_limit = 0;        // reader history bound (depth or max_samples)
  uint64_t writer_limit = 0;        // writer history bound
  bool writer_acknowledged = true;  // reliable: nothing unacknowledged now; best effort: true
};

struct AgentStats {
  uint32_t agent = 0;
  uint64_t sent = 0, sent_payload_bytes = 0, sent_on_air_bytes = 0, sent_wire_bytes = 0;
  uint64_t publish_failures = 0;    // write() refused or timed out
  uint64_t over_share_refused = 0;  // Publish refused because the message exceeded the share
  uint64_t status_sent = 0, status_received = 0;
  uint64_t malformed_rejected = 0;  // undeserialisable samples + validation failures
  uint64_t senders_refused = 0;     // samples refused: kMaxTrackedSenders known, none silent
  uint64_t senders_evicted = 0;     // silent senders dropped from the table for a new one
  // DDS-Security with SecurityConfig::sender_subject: BEV and status samples dropped because
  // their writer's certificate is not the one their sender id must hold.
  uint64_t identity_mismatch = 0;
  // Datagrams dropped before RTPS: a writer's sequence number far ahead of its live stream
  // (internal/sequence_guard.h; what a forged RTPS header with a real writer's GUID does).
  uint64_t rtps_sequence_jumps = 0;
  uint64_t budget_violations = 0;  // frames over capacity at this receiver
  uint64_t peak_frame_on_air_bytes = 0;
  uint64_t capacity_bytes = 0;  // per frame
  uint64_t share_bytes = 0;     // current per-frame share
  double share_mbps = 0;        // share * frame rate * 8
  double sent_on_air_mbps = 0;  // over the sending interval
  int64_t first_sent_ns = 0, last_sent_ns = 0;
  std::map<uint32_t, LinkStats> links;
  TopicHistoryStats bev_history, status_history;
  // FadeLink's own queue of messages the link model holds until their modelled arrival.
  uint64_t delivery_queue = 0, delivery_queue_peak = 0;

  // Totals over every link.
  LinkStats Total() const;
};

// One JSON object (no newline) with the agent's figures and one entry per link.
std::string AgentStatsJson(const AgentStats& stats);

}  // namespace fadelink::transport
