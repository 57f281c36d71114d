// fadelink_transport_peer: one agent process for the multi-process transport tests. Discovers
// its neighbours, publishes --frames messages at --rate Hz sized to its codec byte budget, checks
// every received payload byte for byte against what the sender must have sent, and prints one
// JSON object (AgentStatsJson plus the checks) on stdout. Exit code 0 when it ran to the end.
#include <CLI/CLI.hpp>
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <map>
#include <memory>
#include <mutex>
#include <nlohmann/json.hpp>
#include <string>
#include <thread>
#include <vector>

#include "fadelink/codec/codec.h"
#include "fadelink/transport/codec_bridge.h"
#include "fadelink/transport/participant.h"
#include "fadelink/transport/testing/raw_publisher.h"
#include "peer_payload.h"

namespace {

namespace ft = fadelink::transport;

// Made-up senders (--spoof-senders) count from here; the real peers' ids are below.
constexpr uint32_t kSpoofedSenderBase = 10000;

struct PeerOptions {
  uint32_t id = 0;
  int domain = 0, agents = 2, frames = 20, garbage = 0, spoof_senders = 0;
  double rate = 10, x = 0, y = 0, fixed_bytes = 0, discovery_s = 15, linger_s = 5;
  std::string profile = "sensor";
  std::string security;  // an agent dir of scripts/make-security.sh; empty: unsecured
  std::vector<std::string> interfaces = {"127.0.0.1"}, peers = {"127.0.0.1"};
  bool shm = false, no_link = false, no_flow = false, no_enforce = false, use_codec = false;
  bool jitter = false;
};

void AddOptions(CLI::App& app, PeerOptions& o) {
  app.add_option("--id", o.id)->required();
  app.add_option("--domain", o.domain)->required();
  app.add_option("--agents", o.agents, "agents in the run, this one included");
  app.add_option("--frames", o.frames);
  app.add_option("--rate", o.rate, "frames per second");
  app.add_option("--x", o.x);
  app.add_option("--y", o.y);
  app.add_option("--bytes", o.fixed_bytes, "payload bytes per message (0: the codec byte budget)");
  app.add_option("--profile", o.profile, "BEV QoS profile: sensor or reliable");
  app.add_option("--interface", o.interfaces);
  app.add_option("--peer", o.peers);
  app.add_option("--garbage", o.garbage, "publish this many malformed samples before the frames");
  app.add_option("--spoof-senders", o.spoof_senders,
                 "publish one well-formed sample from each of this many made-up sender ids first");
  app.add_option("--discovery-timeout", o.discovery_s);
  app.add_option("--linger", o.linger_s);
  app.add_flag("--shm", o.shm);
  app.add_flag("--no-link-model", o.no_link);
  app.add_flag("--no-flow-controller", o.no_flow);
  app.add_flag("--no-enforce", o.no_enforce);
  app.add_flag("--stamp-jitter", o.jitter,
               "frames start 60 % into a 100 ms window and take 45 / 5 % of a period to encode, "
               "alternately (the demo's processing jitter: two frames of a sender share a stamp "
               "window)");
  app.add_option("--security", o.security,
                 "DDS-Security with this agent dir (scripts/make-security.sh OUT/<agent>)");
  app.add_flag("--codec", o.use_codec,
               "send FadeLead codec messages sized by rate control to the share");
}

// The receiving side's checks: with the codec a full decode (checksum), else every byte of
// the peer payload (peer_payload.h).
class Receiver {
 public:
  explicit Receiver(bool use_codec) : use_codec_(use_codec) {}

  void OnMessage(const ft::ReceivedBev& r) {
    const bool ok =
        use_codec_
            ? decoder_.DecodeSparse(r.payload, &sparse_, fadelink::codec::Channels::kCoded).ok()
            : fadelink::transport_test::CheckPeerPayload(r.header.sender, r.header.sequence,
                                                         r.payload, /*full=*/true)
                  .ok();
    std::lock_guard<std::mutex> lock(mu_);
    if (ok)
      ++intact_[r.header.sender];
    else
      ++mismatches_;
  }

  void AddTo(nlohmann::json* j) {
    std::lock_guard<std::mutex> lock(mu_);
    (*j)["mismatches"] = mismatches_;
    nlohmann::json in = nlohmann::json::object();
    for (auto& [s, c] : intact_) in[std::to_string(s)] = c;
    (*j)["intact"] = in;
  }

 private:
  const bool use_codec_;
  fadelink::codec::Decoder decoder_;  // delivery thread only
  fadelink::codec::SparseMessage sparse_;
  std::mutex mu_;
  uint64_t mismatches_ = 0;
  std::map<uint32_t, uint64_t> intact_;
};

ft::ParticipantConfig MakeConfig(const PeerOptions& o, ft::BevProfile profile, Receiver* rx) {
  ft::ParticipantConfig cfg;
  cfg.agent_id = o.id;
  cfg.domain_id = o.domain;
  cfg.bev_profile = profile;
  cfg.network.interfaces = o.interfaces;
  cfg.network.peers = o.peers;
  cfg.network.shared_memory = o.shm;
  cfg.apply_link_model = !o.no_link;
  cfg.flow_controller = !o.no_flow;
  cfg.enforce_share = !o.no_enforce;
  cfg.budget.frame_rate_hz = o.rate;
  cfg.status_rate_hz = 5;
  if (!o.security.empty()) cfg.security = ft::SecurityConfig::FromAgentDir(o.security);
  // With the codec: PeekHeader as the validator, a full decode as the intact check.
  cfg.validator = [](const ft::BevHeader& h, std::span<const uint8_t> p) {
    return fadelink::transport_test::CheckPeerPayload(h.sender, h.sequence, p, /*full=*/false);
  };
  if (o.use_codec) cfg.validator = ft::CodecValidator();
  cfg.on_message = [rx](const ft::ReceivedBev& r) { rx->OnMessage(r); };
  return cfg;
}

// Alternates undeserialisable CDR with well-formed samples whose payload is not ours; then
// valid samples (peer payloads) claiming sender ids kSpoofedSenderBase, + 1, ... Returns how
// many were sent.
uint64_t SendFaults(const PeerOptions& o, ft::Participant& p) {
  ft::RawPublisher raw(p);
  uint64_t sent = 0;
  for (int g = 0; g < o.garbage; ++g) {
    if (raw.Publish(fadelink::transport_test::GarbageCdr(o.id, g)).ok()) ++sent;
    ft::BevHeader h;
    h.sequence = 1000000 + g;
    std::vector<uint8_t> junk(257 + g, static_cast<uint8_t>(0xA5 ^ g));
    if (p.Publish(h, junk).ok()) ++sent;
    // Paced: a best-effort KEEP_LAST writer behind a flow controller replaces unsent samples.
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  for (int i = 0; i < o.spoof_senders; ++i) {
    const auto cdr =
        fadelink::transport_test::SpoofedSampleCdr(kSpoofedSenderBase + static_cast<uint32_t>(i));
    if (!cdr.empty() && raw.Publish(cdr).ok()) ++sent;
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  return sent;
}

// Codec mode: a C' = 16 fp16 FadeLead map of the OPV2V grid, every cell a candidate, so the
// byte budget (the share) decides k.
struct CodecSource {
  fadelink::core::BevGrid grid = fadelink::core::BevGrid::Opv2v();
  fadelink::core::Tensor features{16, grid.height(), grid.width()};
  fadelink::core::Tensor conf{1, grid.height(), grid.width()};
  fadelink::core::Tensor density{1, grid.height(), grid.width()};
  std::unique_ptr<fadelink::codec::Encoder> encoder;

  // Fills the maps; false when the encoder cannot be made.
  bool Init(uint32_t id) {
    for (int64_t i = 0; i < features.size(); ++i) {
      features.data()[i] = static_cast<float>((i * 7919 + id) % 997) / 997.0f;
    }
    for (int64_t i = 0; i < conf.size(); ++i) {
      conf.data()[i] = static_cast<float>((i * 104729 + id) % 1009) / 1009.0f;
    }
    for (int64_t i = 0; i < density.size(); ++i) density.data()[i] = static_cast<float>(i % 13);
    fadelink::codec::EncoderOptions eo;
    eo.policy = fadelink::codec::Policy::kFadeLead;
    eo.ratio = 1.0f;
    auto e = fadelink::codec::Encoder::Create(eo);
    if (!e.ok()) return false;
    encoder = std::move(e).value();
    return true;
  }

  // Frame `f` encoded to this participant's share, and the header the codec implies.
  bool Encode(ft::Participant& p, const PeerOptions& o, int f, int64_t start,
              std::vector<uint8_t>* payload, ft::BevHeader* h) {
    fadelink::codec::EncoderOptions opts = encoder->options();
    ft::ApplyShare(p, &opts);
    fadelink::codec::MessageMeta meta;
    meta.sender = o.id;
    meta.sequence = static_cast<uint32_t>(f);
    meta.stamp_ns = start;
    meta.grid = grid;
    meta.pose[3] = static_cast<float>(o.x), meta.pose[7] = static_cast<float>(o.y);
    if (!encoder->SetOptions(opts).ok() ||
        !encoder->Encode({features.view(), conf.view(), density.view(), {}, {}}, meta, payload)
             .ok()) {
      return false;
    }
    *h = ft::HeaderFromCodec(*fadelink::codec::Decoder::PeekHeader(*payload));
    return true;
  }
};

struct SendCounts {
  uint64_t refused = 0, failed = 0, max_budget = 0, codec_errors = 0;
};

// Publishes the frames on a --rate tick (with --stamp-jitter, the demo's processing jitter).
SendCounts SendFrames(const PeerOptions& o, ft::Participant& p, CodecSource& codec) {
  SendCounts c;
  const int64_t period = static_cast<int64_t>(1e9 / o.rate);
  const ft::Clock* clock = ft::SystemClock::Instance();
  int64_t tick = (clock->NowNs() / period + 1) * period + (o.jitter ? period * 6 / 10 : 0);
  std::vector<uint8_t> payload;
  for (int f = 0; f < o.frames; ++f, tick += period) {
    // The encode start (stamp) of this frame: the tick, plus the processing time when jittered.
    const int64_t start = tick + (o.jitter ? period * (f % 2 == 0 ? 45 : 5) / 100 : 0);
    while (clock->NowNs() < start) {
      std::this_thread::sleep_for(
          std::chrono::nanoseconds(std::max<int64_t>(start - clock->NowNs(), 0)));
    }
    const uint64_t budget = p.CodecByteBudget();
    c.max_budget = std::max(c.max_budget, budget);
    ft::BevHeader h;
    if (!o.use_codec) {
      const uint64_t n = o.fixed_bytes > 0 ? static_cast<uint64_t>(o.fixed_bytes) : budget;
      fadelink::transport_test::MakePeerPayload(o.id, static_cast<uint32_t>(f), n, &payload);
    } else if (!codec.Encode(p, o, f, start, &payload, &h)) {
      ++c.codec_errors;
      continue;
    }
    h.stamp_ns = start;
    h.sequence = static_cast<uint32_t>(f);
    const fadelink::Status st = p.Publish(h, payload);
    if (st.code() == fadelink::StatusCode::kResourceExhausted) {
      ++c.refused;
    } else if (!st.ok()) {
      ++c.failed;
      std::fprintf(stderr, "peer %u: %s\n", o.id, st.ToString().c_str());
    }
  }
  return c;
}

// Waits for the neighbours' frames (they may have started a little later), then for delivery.
void Linger(const PeerOptions& o, ft::Participant& p) {
  const auto deadline =
      std::chrono::steady_clock::now() + std::chrono::duration<double>(o.linger_s);
  while (std::chrono::steady_clock::now() < deadline) {
    uint64_t done = 0;
    for (auto& [sender, l] : p.Stats().links) {
      if (sender < kSpoofedSenderBase) done += l.delivered + l.link_dropped;
    }
    if (done >= static_cast<uint64_t>(o.frames) * (o.agents - 1)) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  p.Drain(2'000'000'000);
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"FadeLink transport test peer"};
  PeerOptions o;
  AddOptions(app, o);
  CLI11_PARSE(app, argc, argv);
  const auto profile = ft::BevProfileFromName(o.profile);
  if (!profile.ok()) {
    std::fprintf(stderr, "peer %u: %s\n", o.id, profile.status().ToString().c_str());
    return 2;
  }
  Receiver receiver(o.use_codec);
  auto created = ft::Participant::Create(MakeConfig(o, *profile, &receiver));
  if (!created.ok()) {
    std::fprintf(stderr, "peer %u: %s\n", o.id, created.status().ToString().c_str());
    return 2;
  }
  std::unique_ptr<ft::Participant> p = std::move(created).value();
  p->SetPose({o.x, o.y, 0, 0, 0, 0});
  const bool discovered =
      p->WaitForNeighbours(o.agents - 1, static_cast<int64_t>(o.discovery_s * 1e9));
  // Let every peer finish discovery and see full neighbourhoods before the first frame.
  std::this_thread::sleep_for(std::chrono::milliseconds(600));
  const uint64_t garbage_sent = SendFaults(o, *p);
  CodecSource codec;
  if (!codec.Init(o.id)) return 3;
  const SendCounts sent = SendFrames(o, *p, codec);
  Linger(o, *p);
  nlohmann::json j = nlohmann::json::parse(ft::AgentStatsJson(p->Stats()));
  receiver.AddTo(&j);
  j["discovered"] = discovered;
  j["refused"] = sent.refused;
  j["failed"] = sent.failed;
  j["garbage_sent"] = garbage_sent;
  j["max_codec_budget"] = sent.max_budget;
  j["codec_errors"] = sent.codec_errors;
  j["frames"] = o.frames;
  std::printf("%s\n", j.dump().c_str());
  std::fflush(stdout);
  p.reset();
  return 0;
}
