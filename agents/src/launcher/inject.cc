#include "fadelink/agents/launcher/inject.h"

#include <algorithm>
#include <chrono>
#include <memory>
#include <nlohmann/json.hpp>
#include <thread>
#include <vector>

#include "fadelink/transport/clock.h"
#include "fadelink/transport/participant.h"
#include "fadelink/transport/testing/raw_publisher.h"
#include "sim/random.h"

namespace fadelink::agents {

StatusOr<InjectMode> InjectModeFromName(const std::string& name) {
  if (name == "mixed") return InjectMode::kMixed;
  if (name == "cdr") return InjectMode::kCdr;
  if (name == "payload") return InjectMode::kPayload;
  return Status(StatusCode::kInvalidArgument,
                "inject mode '" + name + "': expected mixed, cdr or payload");
}

const char* InjectModeName(InjectMode mode) {
  switch (mode) {
    case InjectMode::kCdr:
      return "cdr";
    case InjectMode::kPayload:
      return "payload";
    case InjectMode::kMixed:
      break;
  }
  return "mixed";
}

namespace {
constexpr int64_t kCatchUpNs = 10'000'000;

Status ValidateInject(const InjectConfig& config) {
  if (!(config.rate_bps > 0))
    return Status(StatusCode::kInvalidArgument, "inject: rate must be > 0");
  if (config.message_bytes < 16 || config.message_bytes > transport::kMaxPayloadBytes)
    return Status(StatusCode::kInvalidArgument,
                  "inject: message bytes " + std::to_string(config.message_bytes) +
                      " outside 16.." + std::to_string(transport::kMaxPayloadBytes));
  if (!(config.seconds > 0))
    return Status(StatusCode::kInvalidArgument, "inject: seconds must be > 0");
  return OkStatus();
}

StatusOr<std::unique_ptr<transport::Participant>> InjectParticipant(const InjectConfig& config) {
  transport::ParticipantConfig pc;
  pc.agent_id = config.sender_id;
  pc.domain_id = config.domain_id;
  pc.network.shared_memory = false;  // as the agents: UDP on loopback
  pc.apply_link_model = false;
  pc.enforce_share = false;    // a hostile sender ignores the budget
  pc.flow_controller = false;  // the pacing below is the rate
  pc.subscribe_bev = false;
  // It announces itself as rarely as the participant allows: receivers would otherwise count it
  // as a neighbour and shrink their shares (a hostile sender need not announce at all).
  pc.status_rate_hz = 0.01;
  auto participant = transport::Participant::Create(pc);
  if (!participant.ok()) return participant.status().WithContext("inject: starting DDS");
  return participant;
}

// Message i: random bytes, as undeserialisable CDR (through `raw`) or as a well-formed BEV sample
// whose codec payload is garbage (through the participant), by the mode.
Status SendGarbage(const InjectConfig& config, uint32_t i, int64_t now, internal::Rng& rng,
                   transport::Participant& participant, transport::RawPublisher& raw,
                   std::vector<uint8_t>& bytes, bool* cdr) {
  for (size_t b = 0; b < bytes.size(); b += 8) {
    const uint64_t r = rng.Next();
    for (size_t k = 0; k < 8 && b + k < bytes.size(); ++k)
      bytes[b + k] = static_cast<uint8_t>(r >> (8 * k));
  }
  *cdr = config.mode == InjectMode::kCdr || (config.mode == InjectMode::kMixed && i % 2 == 0);
  if (*cdr) {
    // A little-endian CDR encapsulation, so DDS gets as far as the first length fields.
    bytes[0] = 0x00;
    bytes[1] = 0x01;
    bytes[2] = bytes[3] = 0x00;
    return raw.Publish(bytes);
  }
  transport::BevHeader header;
  header.stamp_ns = now;
  header.sequence = i;
  header.codec.channels = 256;
  header.codec.compressed_channels = 256;
  return participant.Publish(header, bytes);
}

}  // namespace

StatusOr<InjectStats> RunInject(const InjectConfig& config, const std::atomic<bool>* stop) {
  FADELINK_RETURN_IF_ERROR(ValidateInject(config));
  FADELINK_ASSIGN_OR_RETURN(std::unique_ptr<transport::Participant> participant,
                            InjectParticipant(config));
  transport::RawPublisher raw(*participant);  // the undeserialisable samples

  const transport::Clock& clock = *transport::SystemClock::Instance();
  const transport::AirCost cost = participant->CostOfPayload(config.message_bytes);
  const int64_t spacing_ns = std::max<int64_t>(
      1, static_cast<int64_t>(static_cast<double>(cost.on_air_bytes) * 8e9 / config.rate_bps));
  int64_t next_ns = std::max(config.start_ns, clock.NowNs());
  const int64_t end_ns = next_ns + static_cast<int64_t>(config.seconds * 1e9);

  internal::Rng rng(config.seed);
  std::vector<uint8_t> bytes(config.message_bytes);
  InjectStats stats;
  int64_t first_ns = 0, last_ns = 0;
  for (uint32_t i = 0; !(stop && stop->load()); ++i) {
    int64_t now = clock.NowNs();
    if (now >= end_ns) break;
    if (now < next_ns) {
      std::this_thread::sleep_for(std::chrono::nanoseconds(next_ns - now));
      now = clock.NowNs();
    }
    // Behind schedule (late wake-ups on a loaded machine): catch up on at most 10 ms of sends
    // back to back, so the average holds the rate without long bursts.
    next_ns = std::max(next_ns + spacing_ns, now - kCatchUpNs);
    bool cdr = false;
    if (!SendGarbage(config, i, now, rng, *participant, raw, bytes, &cdr).ok()) {
      ++stats.failed;
      continue;
    }
    ++(cdr ? stats.sent_cdr : stats.sent_payload);
    stats.wire_bytes += cost.wire_bytes;
    stats.on_air_bytes += cost.on_air_bytes;
    if (first_ns == 0) first_ns = now;
    last_ns = now;
  }
  participant->Flush(1'000'000'000);
  // The span of the sends plus one spacing: n sends at the target rate take n spacings.
  stats.seconds = stats.sent() ? static_cast<double>(last_ns - first_ns + spacing_ns) / 1e9 : 0.0;
  return stats;
}

std::string InjectStatsJson(const InjectConfig& config, const InjectStats& stats) {
  const nlohmann::json j = {{"type", "inject_summary"},
                            {"sender", config.sender_id},
                            {"mode", InjectModeName(config.mode)},
                            {"message_bytes", config.message_bytes},
                            {"target_mbps", config.rate_bps / 1e6},
                            {"sent", stats.sent()},
                            {"sent_cdr", stats.sent_cdr},
                            {"sent_payload", stats.sent_payload},
                            {"failed", stats.failed},
                            {"wire_bytes", stats.wire_bytes},
                            {"on_air_bytes", stats.on_air_bytes},
                            {"seconds", stats.seconds},
                            {"on_air_mbps", stats.on_air_mbps()}};
  return j.dump();
}

}  // namespace fadelink::agents
