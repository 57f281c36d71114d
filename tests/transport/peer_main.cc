// fadelink_transport_peer: one agent process for the multi-process transport tests. Discovers
// its neighbours, publishes --frames messages at --rate Hz sized to its codec byte budget, checks
// every received payload byte for byte against what the sender must have sent, and prints one
// JSON object (AgentStatsJson plus the checks) on stdout. Exit code 0 when it ran to the end.
#include <chrono>
#include <cstdio>
#include <cstring>
#include <mutex>
#include <thread>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include "fadelink/codec/codec.h"
#include "fadelink/transport/codec_bridge.h"
#include "fadelink/transport/participant.h"
#include "peer_payload.h"

namespace ft = fadelink::transport;

// Made-up senders (--spoof-senders) count from here; the real peers' ids are below.
constexpr uint32_t kSpoofedSenderBase = 10000;

int main(int argc, char** argv) {
  CLI::App app{"FadeLink transport test peer"};
  uint32_t id = 0;
  int domain = 0, agents = 2, frames = 20, garbage = 0, spoof_senders = 0;
  double rate = 10, x = 0, y = 0, fixed_bytes = 0, discovery_s = 15, linger_s = 5;
  std::string profile = "sensor";
  std::vector<std::string> interfaces = {"127.0.0.1"}, peers = {"127.0.0.1"};
  bool shm = false, no_link = false, no_flow = false, no_enforce = false, use_codec = false, jitter = false;
  app.add_option("--id", id)->required();
  app.add_option("--domain", domain)->required();
  app.add_option("--agents", agents, "agents in the run, this one included");
  app.add_option("--frames", frames);
  app.add_option("--rate", rate, "frames per second");
  app.add_option("--x", x);
  app.add_option("--y", y);
  app.add_option("--bytes", fixed_bytes, "payload bytes per message (0: the codec byte budget)");
  app.add_option("--profile", profile);
  app.add_option("--interface", interfaces);
  app.add_option("--peer", peers);
  app.add_option("--garbage", garbage, "publish this many malformed samples before the frames");
  app.add_option("--spoof-senders", spoof_senders,
                 "publish one well-formed sample from each of this many made-up sender ids first");
  app.add_option("--discovery-timeout", discovery_s);
  app.add_option("--linger", linger_s);
  app.add_flag("--shm", shm);
  app.add_flag("--no-link-model", no_link);
  app.add_flag("--no-flow-controller", no_flow);
  app.add_flag("--no-enforce", no_enforce);
  app.add_flag("--stamp-jitter", jitter,
               "frames start 60 % into a 100 ms window and take 45 / 5 % of a period to encode, "
               "alternately (the demo's processing jitter: two frames of a sender share a stamp window)");
  app.add_flag("--codec", use_codec, "send FadeLead codec messages sized by rate control to the share");
  CLI11_PARSE(app, argc, argv);

  std::mutex mu;
  uint64_t mismatches = 0;
  std::map<uint32_t, uint64_t> intact;
  ft::ParticipantConfig cfg;
  cfg.agent_id = id;
  cfg.domain_id = domain;
  cfg.bev_profile = profile;
  cfg.network.interfaces = interfaces;
  cfg.network.peers = peers;
  cfg.network.shared_memory = shm;
  cfg.apply_link_model = !no_link;
  cfg.flow_controller = !no_flow;
  cfg.enforce_share = !no_enforce;
  cfg.budget.frame_rate_hz = rate;
  cfg.status_rate_hz = 5;
  cfg.validator = [](const ft::BevHeader& h, std::span<const uint8_t> p) {
    return fadelink::transport_test::CheckPeerPayload(h.sender, h.sequence, p, /*full=*/false);
  };
  // With the codec: PeekHeader as the validator, a full decode (checksum) as the intact check.
  fadelink::codec::Decoder decoder;
  fadelink::codec::SparseMessage sparse;
  if (use_codec) cfg.validator = ft::CodecValidator();
  cfg.on_message = [&](const ft::ReceivedBev& r) {
    const bool ok = use_codec ? decoder.DecodeSparse(r.payload, &sparse, fadelink::codec::Channels::kCoded).ok()
                              : fadelink::transport_test::CheckPeerPayload(r.header.sender, r.header.sequence,
                                                                           r.payload, /*full=*/true).ok();
    std::lock_guard<std::mutex> lock(mu);
    if (ok) ++intact[r.header.sender];
    else ++mismatches;
  };
  auto created = ft::Participant::Create(cfg);
  if (!created.ok()) {
    std::fprintf(stderr, "peer %u: %s\n", id, created.status().ToString().c_str());
    return 2;
  }
  std::unique_ptr<ft::Participant> p = std::move(created).value();
  p->SetPose({x, y, 0, 0, 0, 0});
  const bool discovered = p->WaitForNeighbours(agents - 1, static_cast<int64_t>(discovery_s * 1e9));
  // Let every peer finish discovery and see full neighbourhoods before the first frame.
  std::this_thread::sleep_for(std::chrono::milliseconds(600));

  uint64_t garbage_sent = 0;
  for (int g = 0; g < garbage; ++g) {
    // Alternate undeserialisable CDR with well-formed samples whose payload is not ours.
    if (p->PublishRawSampleForTesting(fadelink::transport_test::GarbageCdr(id, g)).ok()) ++garbage_sent;
    ft::BevHeader h;
    h.sequence = 1000000 + g;
    std::vector<uint8_t> junk(257 + g, static_cast<uint8_t>(0xA5 ^ g));
    if (p->Publish(h, junk).ok()) ++garbage_sent;
    // Paced: a best-effort KEEP_LAST writer behind a flow controller replaces unsent samples.
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }

  // Valid samples (peer payloads) claiming sender ids kSpoofedSenderBase, + 1, ...
  for (int i = 0; i < spoof_senders; ++i) {
    const auto cdr = fadelink::transport_test::SpoofedSampleCdr(kSpoofedSenderBase + static_cast<uint32_t>(i));
    if (!cdr.empty() && p->PublishRawSampleForTesting(cdr).ok()) ++garbage_sent;
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }

  const int64_t period = static_cast<int64_t>(1e9 / rate);
  uint64_t refused = 0, failed = 0, max_budget = 0;
  const ft::Clock* clock = ft::SystemClock::Instance();
  int64_t tick = (clock->NowNs() / period + 1) * period + (jitter ? period * 6 / 10 : 0);
  std::vector<uint8_t> payload;
  // Codec mode: a C' = 16 fp16 FadeLead map of the OPV2V grid, every cell a candidate, so the
  // byte budget (the share) decides k.
  const fadelink::core::BevGrid grid = fadelink::core::BevGrid::Opv2v();
  fadelink::core::Tensor features(16, grid.height(), grid.width()), conf(1, grid.height(), grid.width()),
      density(1, grid.height(), grid.width());
  for (int64_t i = 0; i < features.size(); ++i) features.data()[i] = static_cast<float>((i * 7919 + id) % 997) / 997.0f;
  for (int64_t i = 0; i < conf.size(); ++i) conf.data()[i] = static_cast<float>((i * 104729 + id) % 1009) / 1009.0f;
  for (int64_t i = 0; i < density.size(); ++i) density.data()[i] = static_cast<float>(i % 13);
  fadelink::codec::EncoderOptions eo;
  eo.policy = fadelink::codec::Policy::kFadeLead;
  eo.ratio = 1.0f;
  auto encoder = fadelink::codec::Encoder::Create(eo);
  if (!encoder.ok()) return 3;
  uint64_t codec_errors = 0;
  for (int f = 0; f < frames; ++f) {
    // The encode start (stamp) of this frame: the tick, plus the processing time when jittered.
    const int64_t start = tick + (jitter ? period * (f % 2 == 0 ? 45 : 5) / 100 : 0);
    while (clock->NowNs() < start) {
      std::this_thread::sleep_for(std::chrono::nanoseconds(std::max<int64_t>(start - clock->NowNs(), 0)));
    }
    const uint64_t budget = p->CodecByteBudget();
    max_budget = std::max(max_budget, budget);
    const uint64_t n = fixed_bytes > 0 ? static_cast<uint64_t>(fixed_bytes) : budget;
    ft::BevHeader h;
    if (use_codec) {
      fadelink::codec::EncoderOptions o = (*encoder)->options();
      ft::ApplyShare(*p, &o);
      fadelink::codec::MessageMeta meta;
      meta.sender = id;
      meta.sequence = static_cast<uint32_t>(f);
      meta.stamp_ns = start;
      meta.grid = grid;
      meta.pose[3] = static_cast<float>(x), meta.pose[7] = static_cast<float>(y);
      if (!(*encoder)->SetOptions(o).ok() ||
          !(*encoder)->Encode({features.view(), conf.view(), density.view(), {}, {}}, meta, &payload).ok()) {
        ++codec_errors;
        tick += period;
        continue;
      }
      h = ft::HeaderFromCodec(*fadelink::codec::Decoder::PeekHeader(payload));
    } else {
      fadelink::transport_test::MakePeerPayload(id, static_cast<uint32_t>(f), n, &payload);
    }
    h.stamp_ns = start;
    h.sequence = static_cast<uint32_t>(f);
    const fadelink::Status st = p->Publish(h, payload);
    if (st.code() == fadelink::StatusCode::kResourceExhausted) ++refused;
    else if (!st.ok()) ++failed, std::fprintf(stderr, "peer %u: %s\n", id, st.ToString().c_str());
    tick += period;
  }
  // Wait for the neighbours' frames (they may have started a little later).
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::duration<double>(linger_s);
  while (std::chrono::steady_clock::now() < deadline) {
    auto s = p->Stats();
    uint64_t done = 0;
    for (auto& [sender, l] : s.links) {
      if (sender < kSpoofedSenderBase) done += l.delivered + l.link_dropped;
    }
    if (done >= static_cast<uint64_t>(frames) * (agents - 1)) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  p->Drain(2'000'000'000);
  const ft::AgentStats stats = p->Stats();
  nlohmann::json j = nlohmann::json::parse(ft::AgentStatsJson(stats));
  {
    std::lock_guard<std::mutex> lock(mu);
    j["mismatches"] = mismatches;
    nlohmann::json in = nlohmann::json::object();
    for (auto& [s, c] : intact) in[std::to_string(s)] = c;
    j["intact"] = in;
  }
  j["discovered"] = discovered;
  j["refused"] = refused;
  j["failed"] = failed;
  j["garbage_sent"] = garbage_sent;
  j["max_codec_budget"] = max_budget;
  j["codec_errors"] = codec_errors;
  j["frames"] = frames;
  std::printf("%s\n", j.dump().c_str());
  std::fflush(stdout);
  p.reset();
  return 0;
}
