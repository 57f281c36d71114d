// One agent's Fast DDS participant: publishes one SparseBev message per frame, receives every
// neighbour's, applies the link model (link_model.h) and the budget (budget.h) to them and
// keeps statistics (stats.h). Topics, QoS and what is counted are in docs/transport.md.
//
// The core works on opaque payload bytes plus header fields; the codec plugs in through
// the payload (its encoded message), the byte budget (CodecByteBudget) and the validator
// (e.g. codec::Decoder::PeekHeader). No DDS type appears in this header. Fault injection
// (arbitrary bytes on the BEV topic) goes through testing/raw_publisher.h.
//
// Thread safety: Publish and SetPose may be called from any one thread; Stats, Neighbours,
// CodecByteBudget from any thread. Callbacks (validator, on_message) run on Fast DDS's
// listener thread or on the participant's delivery thread, one at a time.
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "fadelink/core/bev_grid.h"
#include "fadelink/core/status.h"
#include "fadelink/transport/budget.h"
#include "fadelink/transport/clock.h"
#include "fadelink/transport/link_model.h"
#include "fadelink/transport/qos.h"
#include "fadelink/transport/security.h"
#include "fadelink/transport/stats.h"

namespace fadelink::transport {

inline constexpr char kBevTopic[] = "rt/fadelink/sparse_bev";
inline constexpr char kStatusTopic[] = "rt/fadelink/agent_status";
// Bound of SparseBev.payload in idl/SparseBev.idl (9 MiB): a dense 256 x 48 x 176 fp32 map fits.
inline constexpr uint32_t kMaxPayloadBytes = 9437184;
inline constexpr uint32_t kMaxNeighboursHeard = 64;
// Senders a participant keeps state for (neighbour table, per-link statistics). A new sender
// replaces the one silent longest if that one is silent beyond the neighbour timeout
// (AgentStats::senders_evicted); otherwise its samples are refused (senders_refused).
inline constexpr size_t kMaxTrackedSenders = kMaxNeighboursHeard;
// A BEV sample whose sequence is more than this many frames ahead of its sender's highest is
// dropped (LinkStats::sequence_jumps) while that sender's stream is alive, i.e. a sample in
// step with it arrived within kStreamSilenceNs: without security anyone can claim a sender id,
// and a forged far-ahead sequence must not move the sender's state (statistics, pose, budget
// frames) away from its genuine frames. After that silence the next sample restarts the stream.
inline constexpr uint32_t kMaxSequenceJump = 64;
inline constexpr int64_t kStreamSilenceNs = 1'000'000'000;

// World pose of the sender: metres, radians.
struct Pose {
  double x = 0, y = 0, z = 0, roll = 0, pitch = 0, yaw = 0;
};

// Distance in the ground plane (x, y), what the radio range is compared with.
double GroundDistance(const Pose& a, const Pose& b);

struct CodecFields {
  uint16_t format_version = 0;
  uint16_t channels = 0;
  uint16_t compressed_channels = 0;
  uint8_t dtype = 0;
  uint8_t policy = 0;
  uint32_t k = 0;
};

struct BevHeader {
  int64_t stamp_ns = 0;   // when the sender started encoding (the e2e latency origin)
  std::string frame_id;   // empty: the participant's frame id
  uint32_t sender = 0;    // set by Publish
  uint32_t sequence = 0;  // the sender's frame sequence
  Pose pose;
  core::BevGrid grid;
  CodecFields codec;
  int64_t sent_ns = 0;  // set by Publish: when the sample was handed to DDS
};

struct ReceivedBev {
  const BevHeader& header;
  std::span<const uint8_t> payload;  // valid during the callback only
  int64_t dds_arrival_ns = 0;        // DDS handed it over
  int64_t delivered_ns = 0;          // the link model released it (>= dds_arrival_ns)
  double distance_m = 0;
  LinkVerdict verdict;
};

// Returns non-OK to reject a message as malformed (it is counted and dropped).
using Validator = std::function<Status(const BevHeader&, std::span<const uint8_t> payload)>;
using ReceiveCallback = std::function<void(const ReceivedBev&)>;

struct NetworkConfig {
  // Addresses the UDP transport binds and announces (whitelist). Never a public address.
  std::vector<std::string> interfaces = {"127.0.0.1"};
  // Unicast discovery peers (no multicast anywhere).
  std::vector<std::string> peers = {"127.0.0.1"};
  bool shared_memory = false;  // add Fast DDS's SHM transport (same host only)
  uint32_t shm_segment_bytes = 32u << 20;
  uint32_t socket_buffer_bytes = 4u << 20;
  uint32_t max_initial_peers_range = 16;  // participant ids probed per peer address
};

struct ParticipantConfig {
  uint32_t agent_id = 0;
  std::string frame_id;  // empty: "agent_<id>/bev"
  int domain_id = 0;
  std::string qos_file;  // empty: DefaultQosFile()
  // Profile pair for the BEV topic (qos.h; parse user input with BevProfileFromName).
  BevProfile bev_profile = BevProfile::kSensor;
  NetworkConfig network;
  LinkParams link;
  // false: deliver what DDS delivers; then there is no radio range either (every neighbour heard
  // is in range for the share, the budget and NeighbourInfo::in_range).
  bool apply_link_model = true;
  BudgetParams budget;
  // Refuse (kResourceExhausted) a message whose on-air cost exceeds the share.
  bool enforce_share = true;
  // Second line: a Fast DDS flow controller (ASYNCHRONOUS publish mode) caps this participant.
  bool flow_controller = true;
  double flow_limit_bps = 0;  // 0: link.rate_bps
  int flow_period_ms = 10;
  double status_rate_hz = 2.0;
  int64_t neighbour_timeout_ns = 3'000'000'000;
  const Clock* clock = nullptr;  // null: SystemClock; not owned
  Validator validator;
  ReceiveCallback on_message;
  // DDS-Security (off by default); when on, the wire model counts its per-datagram overhead.
  SecurityConfig security;
  // false: publish only, no BEV reader (a roadside unit under scripts/make-security.sh's
  // permissions shares but does not fuse).
  bool subscribe_bev = true;
};

// On-air cost of one SparseBev message with `payload_bytes` sent by a participant with this
// config (its frame id and flow controller decide the framing), without creating one.
AirCost MessageAirCost(const ParticipantConfig& config, uint64_t payload_bytes);
// The status reserve a participant with this config takes off its share per frame.
uint64_t StatusReserveBytes(const ParticipantConfig& config);

struct NeighbourInfo {
  uint32_t agent = 0;
  Pose pose;
  double distance_m = 0;
  bool in_range = false;
  uint32_t heard_count = 0;  // how many agents it hears (its status message)
  int64_t last_heard_ns = 0;
};

class Participant {
 public:
  // kInvalidArgument for a bad config, kNotFound for a missing QoS file, kUnavailable when
  // Fast DDS refuses to create an entity.
  static StatusOr<std::unique_ptr<Participant>> Create(const ParticipantConfig& config);
  ~Participant();
  Participant(const Participant&) = delete;
  Participant& operator=(const Participant&) = delete;

  // Publishes one frame. Errors: kInvalidArgument (payload over kMaxPayloadBytes),
  // kResourceExhausted (on-air cost over the share while enforce_share), kTimeout /
  // kUnavailable (DDS write failed). `header.sender` and `sent_ns` are overwritten.
  Status Publish(BevHeader header, std::span<const uint8_t> payload);

  void SetPose(const Pose& pose);
  Pose pose() const;

  // This agent's on-air share per frame now, and the codec byte budget it converts to.
  uint64_t ShareOnAirBytes() const;
  uint64_t CodecByteBudget() const;
  // On-air cost of a message with `payload_bytes` from this participant.
  AirCost CostOfPayload(uint64_t payload_bytes) const;

  std::vector<NeighbourInfo> Neighbours() const;
  // Waits until `count` neighbours are heard (status) and matched on the BEV topic both ways.
  bool WaitForNeighbours(size_t count, int64_t timeout_ns) const;
  // Blocks until this participant's samples have left (acknowledged by all readers with the
  // reliable profile; through the flow controller otherwise) or the timeout passes. The
  // destructor flushes for up to 3 s.
  bool Flush(int64_t timeout_ns);
  // Blocks until the delivery queue is empty or the timeout passes.
  bool Drain(int64_t timeout_ns) const;

  AgentStats Stats() const;
  uint32_t agent_id() const;
  const ParticipantConfig& config() const;

 private:
  struct Impl;
  friend class RawPublisher;  // fault injection (testing/raw_publisher.h) writes through impl_
  explicit Participant(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace fadelink::transport
