// The bandwidth budget (docs/transport.md): channel capacity per frame period, each sender's
// share of it, the conversion of an on-air share into the codec's byte budget, and the
// receiver-side accounting of the paper's constraint sum_j |P_j->i| <= B per frame (the
// senders' frame sequence).
//
// Bytes are counted as on the air: the CDR sample (payload + message fields) wrapped by RTPS
// (WireModel), UDP and IPv4, split into radio frames with link framing (link_model.h), and
// expressed as airtime * R / 8 so that "sum of on-air bytes <= R / 8 / frame rate" is exactly
// "the transmissions fit in one frame period of airtime".
#pragma once

#include <cstdint>
#include <map>
#include <mutex>
#include <span>
#include <vector>

#include "fadelink/transport/link_model.h"

namespace fadelink::transport {

// How Fast DDS 2.9.1 (Debian) puts one sample of `serialized_bytes` (CDR incl. the 4 B
// encapsulation) into UDP datagrams to one reader, as measured with tshark on loopback
// (docs/transport.md, tests/transport/capture_check.sh):
//   DATA datagram      = 28 + 20 + 16 + 12 + 24 + pad4(sample) + 60
//   DATA_FRAG datagram = 28 + 20 + 16 + 12 + 36 + pad4(fragment) + 60
// (IPv4+UDP, RTPS header, INFO_DST, INFO_TS, DATA / DATA_FRAG header, data, and the 60 B
// vendor submessage 0x80 that Debian's statistics-enabled build appends to every datagram).
// Fragments hold max_message_bytes - 176 bytes; max_message_bytes is the UDP transport's 65,500
// or, behind a flow controller, its max_bytes_per_period.
struct WireModel {
  uint32_t ip_udp_bytes = 28;       // IPv4 20 + UDP 8
  uint32_t rtps_header_bytes = 20;  // "RTPS", version, vendor, GUID prefix
  uint32_t info_dst_bytes = 16;     // INFO_DST (Fast DDS addresses each unicast reader)
  uint32_t info_ts_bytes = 12;      // INFO_TS
  uint32_t data_bytes = 24;         // DATA submessage header (no inline QoS)
  uint32_t data_frag_bytes = 36;    // DATA_FRAG submessage header
  uint32_t statistics_bytes = 60;   // vendor submessage 0x80 (FASTDDS_STATISTICS build)
  uint32_t security_bytes = 0;      // DDS-Security per datagram (SecurityOverhead) when enabled
  uint32_t max_message_bytes = 65500;
  uint32_t fragment_reserve_bytes = 176;

  uint32_t FragmentSize() const { return max_message_bytes - fragment_reserve_bytes; }
  // Datagram sizes (IP bytes) for one sample.
  std::vector<uint32_t> Datagrams(uint64_t serialized_bytes) const;
};

// The on-air cost of one sample of `serialized_bytes`.
AirCost SampleAirCost(const LinkParams& link, const WireModel& wire, uint64_t serialized_bytes);

enum class SharePolicy {
  // capacity / (1 + |N_i|): the fair share among the senders this agent hears.
  kFair,
  // capacity / (1 + max(|N_i|, max_{j in N_i} |N_j|)): fair share of the most crowded
  // neighbourhood this agent is heard in, so every receiver's total stays within capacity
  // even when neighbourhoods differ (the default).
  kTwoHopFair,
};

struct BudgetParams {
  double frame_rate_hz = 10.0;
  SharePolicy policy = SharePolicy::kTwoHopFair;
  // On-air bytes each agent reserves per frame for its status message (AgentStatus), taken off
  // its share so status traffic never pushes a frame over capacity.
  uint64_t status_reserve_bytes = 0;

  int64_t FramePeriodNs() const;
};

// R / 8 / frame rate, rounded down.
uint64_t FrameCapacityBytes(const LinkParams& link, const BudgetParams& budget);

// This agent's on-air bytes per frame. `heard_counts` holds, for each neighbour in range, how
// many agents that neighbour hears (from its status message). 0 when the reserve eats it all.
uint64_t ShareBytes(const LinkParams& link, const BudgetParams& budget, size_t neighbours_in_range,
                    std::span<const uint32_t> heard_counts);

// The largest codec message (bytes) whose sample, with `fixed_sample_bytes` of CDR around the
// payload (encapsulation, header fields, sequence length), costs <= share_on_air_bytes on the
// air; 0 when nothing fits. Monotone search, exact for the WireModel.
uint64_t CodecBudgetForShare(const LinkParams& link, const WireModel& wire,
                             uint64_t fixed_sample_bytes, uint64_t share_on_air_bytes,
                             uint64_t max_payload_bytes);

// Receiver-side accounting of the paper's constraint sum_j |P_j->i| <= B per frame: on-air
// bytes per collaboration frame over every transmission this agent hears or makes, a frame over
// capacity is a violation, reported once. A frame is the senders' frame sequence number (the
// agents number frames from one shared scene clock, so the same number is the same round at
// every agent), not the arrival or stamp window: stamps jitter with each sender's processing
// time, so one window can hold two frames of a sender, and a window count would report
// compliant senders as over budget. Thread-safe.
class BudgetAccountant {
 public:
  struct Violation {
    int64_t frame = 0;          // the senders' frame sequence number
    uint64_t on_air_bytes = 0;  // the frame's total when it first went over
    uint64_t capacity_bytes = 0;
  };

  explicit BudgetAccountant(uint64_t capacity_bytes);

  // Adds one transmission of frame `frame_sequence`. Returns true when it put the frame over
  // capacity (first time only). Keeps the most recent kWindowFrames frames.
  bool Add(uint32_t frame_sequence, uint64_t on_air_bytes);

  static constexpr size_t kWindowFrames = 64;
  uint64_t capacity_bytes() const { return capacity_; }
  std::vector<Violation> Violations() const;
  size_t violation_count() const;
  // Largest per-frame total seen, in bytes.
  uint64_t PeakFrameBytes() const;

 private:
  struct Frame {
    uint64_t total = 0;
    bool reported = false;
  };
  const uint64_t capacity_;
  mutable std::mutex mu_;
  std::map<uint32_t, Frame> frames_;  // recent frames only
  std::vector<Violation> violations_;
  uint64_t peak_ = 0;
};

}  // namespace fadelink::transport
