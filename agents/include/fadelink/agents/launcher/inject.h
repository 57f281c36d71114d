// `fadelink inject`: a hostile or broken sender for fault runs. It joins the agents' DDS domain
// with a participant of its own and publishes garbage on the BEV topic at a given on-air rate
// (by default the whole 28 Mbit/s channel), so a test or a benchmark can check that receivers
// reject it, count it, and keep their own frames on time.
//
// Two kinds of garbage, alternated in kMixed:
//  - kCdr: samples that are not a SparseBev at all (a CDR encapsulation header, then random
//    bytes): the receiver's DDS deserialisation fails;
//  - kPayload: well-formed SparseBev samples whose codec payload is random bytes: they pass DDS
//    and are rejected by the receiver's validator (codec::Decoder::PeekHeader).
// Both end in the receiver's AgentStats::malformed_rejected.
#pragma once

#include <atomic>
#include <cstdint>
#include <string>

#include "fadelink/core/status.h"

namespace fadelink::agents {

enum class InjectMode { kMixed, kCdr, kPayload };

// "mixed", "cdr", "payload"; kInvalidArgument names the accepted values otherwise.
StatusOr<InjectMode> InjectModeFromName(const std::string& name);
const char* InjectModeName(InjectMode mode);

struct InjectConfig {
  int domain_id = 0;
  uint32_t sender_id = 250;       // outside the agents' ids (0..5)
  double rate_bps = 28e6;         // on-air rate of the garbage (the link model's accounting)
  uint32_t message_bytes = 4000;  // payload (kPayload) or whole sample (kCdr) bytes
  InjectMode mode = InjectMode::kMixed;
  int64_t start_ns = 0;   // CLOCK_REALTIME to start at; 0: at once
  double seconds = 10.0;  // then stop (or earlier, when *stop becomes true)
  uint64_t seed = 1;
};

struct InjectStats {
  uint64_t sent_cdr = 0, sent_payload = 0, failed = 0;
  uint64_t wire_bytes = 0, on_air_bytes = 0;
  double seconds = 0;  // from the first to the last send
  uint64_t sent() const { return sent_cdr + sent_payload; }
  double on_air_mbps() const { return seconds > 0 ? on_air_bytes * 8 / seconds / 1e6 : 0; }
};

// Runs the injector. kInvalidArgument for a bad config, kUnavailable when DDS cannot start.
// Writes that DDS refuses are counted in `failed`, not returned.
StatusOr<InjectStats> RunInject(const InjectConfig& config, const std::atomic<bool>* stop);

// One JSON object (no newline): {"type":"inject_summary", counts, rates}.
std::string InjectStatsJson(const InjectConfig& config, const InjectStats& stats);

}  // namespace fadelink::agents
