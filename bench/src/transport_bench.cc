// fadelink bench transport: one-way latency of FadeLink against a bare Fast DDS writer of the
// same bytes (FadeLead 1 % and dense maps, receiver in a child process), end to end with
// encode and decode, budget accuracy of rate control to the share, and the capacity table.
// Figures only; nothing is asserted. --json prints one object per line.
// One file of ~650 lines: the latency, budget and capacity runs share the message kinds, encoders,
// participant configurations and the receiver child defined at the top.
#include <sys/resource.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <mutex>
#include <nlohmann/json.hpp>
#include <string>
#include <thread>
#include <vector>

#include "bare_dds_endpoint.h"
#include "bench_suites.h"
#include "cli_options.h"
#include "fadelink/agents/launcher/child_process.h"
#include "fadelink/codec/codec.h"
#include "fadelink/core/bev_grid.h"
#include "fadelink/core/tensor.h"
#include "fadelink/transport/codec_bridge.h"
#include "fadelink/transport/participant.h"

namespace fadelink::bench {
namespace {

namespace ft = fadelink::transport;
namespace fc = fadelink::codec;
using nlohmann::json;

struct Args {
  bool json = false, quick = false;
  std::string role;  // "" (parent) or "rx" (child receiver)
  std::string kind = "fadelead1";
  int domain = 0, count = 0;
  bool flow = false;
  bool samples = false;
  bool control = false;  // A/A: a second bare writer instead of FadeLink
  double rate = 0;   // latency runs: messages per second (0: 2 Hz dense, 20 Hz FadeLead)  // raw
                     // latency samples (ms) in the latency records
  std::string only;  // one part: capacity, latency-fadelead, latency-dense, budget
};

// A message kind: what the sender encodes.
struct Kind {
  std::string name;
  int channels;
  fc::Policy policy;
  fc::Quant quant;
  float ratio;
};

Kind KindByName(const std::string& name) {
  if (name == "dense") return {"dense", 256, fc::Policy::kDense, fc::Quant::kFp32, 1.0f};
  if (name.rfind("where2comm", 0) == 0) {
    return {name, 256, fc::Policy::kWhere2comm, fc::Quant::kFp32,
            std::stoi(name.substr(10)) / 100.0f};
  }
  // FadeLead sends C' = 16 fp16 channels: the encoder sees the already compressed map.
  return {name, 16, fc::Policy::kFadeLead, fc::Quant::kFp16, std::stoi(name.substr(8)) / 100.0f};
}

struct Scene {
  core::BevGrid grid = core::BevGrid::Opv2v();
  core::Tensor features, confidence, density;
  explicit Scene(int channels, uint32_t seed) {
    const int h = grid.height(), w = grid.width();
    features = core::Tensor(channels, h, w);
    confidence = core::Tensor(1, h, w);
    density = core::Tensor(1, h, w);
    uint64_t s = seed * 0x9e3779b97f4a7c15ULL + 1;
    auto next = [&s] {
      s = s * 6364136223846793005ULL + 1442695040888963407ULL;
      return static_cast<float>((s >> 40) & 0xFFFFFF) / 16777216.0f;
    };
    for (int64_t i = 0; i < features.size(); ++i) features.data()[i] = next() * 2 - 1;
    for (int64_t i = 0; i < confidence.size(); ++i) confidence.data()[i] = next();
    for (int64_t i = 0; i < density.size(); ++i) density.data()[i] = std::floor(next() * 20);
  }
  fc::EncodeInput Input() const {
    return {features.view(), confidence.view(), density.view(), {}, {}};
  }
};

std::unique_ptr<fc::Encoder> MakeEncoder(const Kind& k, size_t budget = 0) {
  fc::EncoderOptions o;
  o.policy = k.policy;
  o.quant = k.quant;
  o.ratio = k.ratio;
  o.byte_budget = budget;
  auto e = fc::Encoder::Create(o);
  FADELINK_CHECK(e.ok(), e.status().ToString());
  return std::move(e).value();
}

int64_t Now() { return ft::SystemClock::Instance()->NowNs(); }

json Lat(const ft::LatencySummary& s) {
  return {{"n", s.count}, {"p50_ms", s.p50_ms}, {"p95_ms", s.p95_ms}, {"p99_ms", s.p99_ms}};
}

json SamplesMs(const std::vector<int64_t>& samples) {
  json out = json::array();
  for (int64_t v : samples) out.push_back(std::round(v * 1e-3) / 1e3);
  return out;
}

// Dense maps need every fragment: the reliable profile; the rest best effort.
ft::BevProfile ProfileFor(const Kind& k) {
  return k.name == "dense" ? ft::BevProfile::kReliable : ft::BevProfile::kSensor;
}

ft::ParticipantConfig LatencyConfig(uint32_t id, int domain, const Kind& k, bool flow) {
  ft::ParticipantConfig c;
  c.agent_id = id;
  c.domain_id = domain;
  c.bev_profile = ProfileFor(k);
  c.apply_link_model = false;  // transport figures: what DDS does, not the radio
  c.enforce_share = false;
  c.flow_controller = flow;
  return c;
}

// Messages sent before the measured ones and not recorded: the first samples of a topic pay
// for Fast DDS's pool allocations and page faults (100-350 ms for dense maps).
constexpr int kWarmupMessages = 3;

double CpuSeconds() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return u.ru_utime.tv_sec + u.ru_stime.tv_sec + (u.ru_utime.tv_usec + u.ru_stime.tv_usec) * 1e-6;
}

// The measured side of a latency run: FadeLink's Participant, or (the A/A control) a second bare
// endpoint, so the same harness shows how far two identical bare writers differ.
struct SideA {
  std::unique_ptr<ft::Participant> fadelink;
  std::unique_ptr<BareDdsEndpoint> bare;
};

// ---- child: receiver ----------------------------------------------------------------------------
// What the receiver child records, from Fast DDS's and the delivery thread. Raw samples (a few
// hundred per run) for exact percentiles and the CDF plots.
struct ReceiverRecord {
  std::mutex mu;
  std::vector<int64_t> a_lat, a_e2e, bare_lat;
  size_t a_n = 0, bare_n = 0, decoded = 0, decode_errors = 0;
  fc::Decoder decoder;  // delivery thread only
  fc::SparseMessage sparse;

  // A bare endpoint's sample, on side A or on the bare baseline.
  BareDdsEndpoint::OnSample BareSink(bool side_a) {
    return [this, side_a](uint32_t seq, int64_t sent, int64_t taken, std::span<const uint8_t>) {
      std::lock_guard<std::mutex> lock(mu);
      ++(side_a ? a_n : bare_n);
      if (seq >= kWarmupMessages) (side_a ? a_lat : bare_lat).push_back(taken - sent);
    };
  }

  void OnFadeLink(const ft::ReceivedBev& r) {
    const bool ok = decoder.DecodeSparse(r.payload, &sparse, codec::Channels::kCoded).ok();
    const int64_t done = Now();
    std::lock_guard<std::mutex> lock(mu);
    ok ? ++decoded : ++decode_errors;
    ++a_n;
    if (r.header.sequence >= kWarmupMessages) {
      // Transport: what the participant records (sent -> DDS take); e2e: encode start -> decoded.
      a_lat.push_back(r.dds_arrival_ns - r.header.sent_ns);
      a_e2e.push_back(done - r.header.stamp_ns);
    }
  }

  bool Complete(size_t expected) {
    std::lock_guard<std::mutex> lock(mu);
    return a_n >= expected && bare_n >= expected;
  }

  json Result(const Args& a, double cpu0) {
    std::lock_guard<std::mutex> lock(mu);
    const double messages = static_cast<double>(std::max<size_t>(1, a_n + bare_n));
    json j = {{"a_transport", Lat(ft::SummarizeSamples(a_lat))},
              {"a_received", a_n},
              {"bare", Lat(ft::SummarizeSamples(bare_lat))},
              {"bare_received", bare_n},
              {"decoded", decoded},
              {"decode_errors", decode_errors},
              {"cpu_ms_per_message", (CpuSeconds() - cpu0) * 1e3 / messages}};
    if (!a.control) j["a_e2e"] = Lat(ft::SummarizeSamples(a_e2e));
    if (a.samples) {
      j["bare"]["samples_ms"] = SamplesMs(bare_lat);
      j["a_transport"]["samples_ms"] = SamplesMs(a_lat);
    }
    return j;
  }
};

int RunReceiver(const Args& a) {
  const Kind k = KindByName(a.kind);
  ReceiverRecord rec;
  const double cpu0 = CpuSeconds();
  SideA side;
  Status created;
  if (a.control) {
    auto b = BareDdsEndpoint::Create(LatencyConfig(2, a.domain, k, a.flow), rec.BareSink(true));
    if (b.ok())
      side.bare = std::move(b).value();
    else
      created = b.status();
  } else {
    ft::ParticipantConfig cfg = LatencyConfig(2, a.domain, k, a.flow);
    cfg.on_message = [&rec](const ft::ReceivedBev& r) { rec.OnFadeLink(r); };
    auto p = ft::Participant::Create(cfg);
    if (p.ok())
      side.fadelink = std::move(p).value();
    else
      created = p.status();
  }
  auto bare =
      BareDdsEndpoint::Create(LatencyConfig(2, a.domain + 1, k, a.flow), rec.BareSink(false));
  if (!created.ok() || !bare.ok()) {
    std::fprintf(stderr, "receiver: %s %s\n", created.ToString().c_str(),
                 bare.status().ToString().c_str());
    return 2;
  }
  const size_t expected = static_cast<size_t>(a.count + kWarmupMessages);
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(a.quick ? 40 : 120);
  while (std::chrono::steady_clock::now() < deadline && !rec.Complete(expected)) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  if (side.fadelink) side.fadelink->Drain(2'000'000'000);
  std::printf("%s\n", rec.Result(a, cpu0).dump().c_str());
  std::fflush(stdout);
  return 0;
}

// ---- parent: latency ----------------------------------------------------------------------------
// The receiver child (this binary, --role rx) for a latency run, its stdout readable; null
// (and why in `*error`) when it cannot be started.
// The receiver child (child_process.h): its result line on stdout, its stderr the suite's.
bool StartReceiver(const Args& a, const Kind& k, int domain, int count, bool flow, bool control,
                   agents::ChildHandle* child, std::string* error) {
  *error = "could not start the receiver";
  char exe[4096];
  const ssize_t n = readlink("/proc/self/exe", exe, sizeof exe - 1);
  if (n <= 0) {
    *error = "no /proc/self/exe";
    return false;
  }
  exe[n] = '\0';
  std::vector<std::string> argv = {exe,
                                   "bench",
                                   "transport",
                                   "--role",
                                   "rx",
                                   "--kind",
                                   k.name,
                                   "--domain",
                                   std::to_string(domain),
                                   "--count",
                                   std::to_string(count)};
  if (flow) argv.push_back("--flow");
  if (a.quick) argv.push_back("--quick");
  if (a.samples) argv.push_back("--samples");
  if (control) argv.push_back("--control");
  agents::ChildOptions options;
  options.inherit_stderr = true;
  return agents::StartChild(argv, options, child).ok();
}

// Side A on `domain` (FadeLink, or a second bare endpoint with `control`) and the bare
// writer on domain + 1.
Status CreateSenders(const Kind& k, int domain, bool flow, bool control, SideA* side,
                     std::unique_ptr<BareDdsEndpoint>* bare) {
  auto bare_or = BareDdsEndpoint::Create(LatencyConfig(1, domain + 1, k, flow), nullptr);
  Status created;
  if (control) {
    auto b = BareDdsEndpoint::Create(LatencyConfig(1, domain, k, flow), nullptr);
    if (b.ok())
      side->bare = std::move(b).value();
    else
      created = b.status();
  } else {
    auto p = ft::Participant::Create(LatencyConfig(1, domain, k, flow));
    if (p.ok())
      side->fadelink = std::move(p).value();
    else
      created = p.status();
  }
  if (!created.ok()) return created;
  if (!bare_or.ok()) return bare_or.status();
  *bare = std::move(bare_or).value();
  return OkStatus();
}

// Both senders matched by the receiver (bounded waits), then a settling pause.
bool WaitForReceiver(const SideA& side, const BareDdsEndpoint& bare) {
  bool matched = true;
  if (side.fadelink) {
    matched = side.fadelink->WaitForNeighbours(1, 20'000'000'000LL);
  } else {
    for (int i = 0; i < 2000 && side.bare->MatchedReaders() < 1; ++i) {
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
  }
  for (int i = 0; i < 2000 && bare.MatchedReaders() < 1; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  return matched;
}

// The sending half of a latency run: side A and the bare writer send the same bytes half a
// period apart, never overlapping, swapping order every message. Each side encodes its own
// copy right before it sends (same input and options: the same bytes), so both sends follow
// the same CPU and memory work and nothing runs on the sender while the other side's
// fragments drain. Encoding once and copying for the bare writer made whichever side sent
// first after the encode slower (A/A control: ~2x the loss repairs).
struct AlternatingSender {
  AlternatingSender(const Kind& kind, SideA& a, BareDdsEndpoint& b) : k(kind), side(a), bare(b) {}

  const Kind& k;
  SideA& side;
  BareDdsEndpoint& bare;
  Scene scene{k.channels, 7};
  std::unique_ptr<fc::Encoder> enc = MakeEncoder(k), bare_enc = MakeEncoder(k);
  std::vector<uint8_t> bytes, bare_bytes;
  size_t message_bytes = 0;
  double encode_cpu = 0;
  Status encode_error;  // the bare side's
  Status side_a_error;

  void WriteBare(int i) {
    fc::MessageMeta m = Meta(i);
    const double e0 = CpuSeconds();
    Status st = bare_enc->Encode(scene.Input(), m, &bare_bytes);
    encode_cpu += CpuSeconds() - e0;
    if (!st.ok())
      encode_error = st;
    else
      (void)bare.Write(static_cast<uint32_t>(i), bare_bytes);
  }

  // Side A: stamp at encode start, encode, publish. False when the encode failed.
  bool WriteSideA(int i) {
    fc::MessageMeta m = Meta(i);
    const double e0 = CpuSeconds();
    Status st = enc->Encode(scene.Input(), m, &bytes);
    encode_cpu += CpuSeconds() - e0;
    if (!st.ok()) {
      side_a_error = st;
      return false;
    }
    message_bytes = bytes.size();
    if (side.fadelink) {
      const auto h = fc::Decoder::PeekHeader(bytes);
      (void)side.fadelink->Publish(ft::HeaderFromCodec(*h), bytes);
    } else {
      (void)side.bare->Write(static_cast<uint32_t>(i), bytes);
    }
    return true;
  }

  void Run(int total, double rate) {
    const int64_t period = static_cast<int64_t>(1e9 / rate);
    int64_t tick = Now();
    for (int i = 0; i < total; ++i) {
      if (i % 2 == 1) {
        WriteBare(i);
        std::this_thread::sleep_for(std::chrono::nanoseconds(period / 2));
      }
      if (!WriteSideA(i)) break;
      if (i % 2 == 0) {
        std::this_thread::sleep_for(std::chrono::nanoseconds(period / 2));
        WriteBare(i);
      }
      tick += period;
      std::this_thread::sleep_for(std::chrono::nanoseconds(std::max<int64_t>(0, tick - Now())));
    }
    if (side.fadelink)
      side.fadelink->Flush(10'000'000'000LL);
    else
      side.bare->Flush(10'000'000'000LL);
    bare.Flush(10'000'000'000LL);
  }

  fc::MessageMeta Meta(int i) const {
    fc::MessageMeta m;
    m.sender = 1;
    m.grid = scene.grid;
    m.sequence = static_cast<uint32_t>(i);
    m.stamp_ns = Now();
    return m;
  }
};

// Everything the receiver printed, then the receiver reaped.
std::string ReadAll(const agents::ChildHandle& child) {
  std::string text;
  agents::ReadChildToEnd(child.stdout_fd, [&](const std::string& l) { text += l + "\n"; });
  close(child.stdout_fd);
  agents::ChildExit exit;
  agents::ReapChild(child.pid, true, &exit);
  return text;
}

// The receiver's figures into the run's record.
void AddReceiverResult(const json& rx, bool control, json* out) {
  json& o = *out;
  o[control ? "bare_dds_2" : "fadelink"] = rx["a_transport"];
  o["bare_dds"] = rx["bare"];
  if (!control) o["end_to_end"] = rx["a_e2e"], o["decoded"] = rx["decoded"];
  o["received"] = {{"a", rx["a_received"]}, {"bare", rx["bare_received"]}};
  o["receiver_cpu_ms_per_message"] = rx["cpu_ms_per_message"];
  const double bare_p50 = rx["bare"]["p50_ms"].get<double>();
  o["p50_ratio"] = bare_p50 > 0 ? rx["a_transport"]["p50_ms"].get<double>() / bare_p50 : 0.0;
}

// One-way latency of side A (FadeLink, or a second bare writer with `control`) against a bare
// Fast DDS writer of the same bytes, same QoS profile and publish mode, receiver in a child
// process (AlternatingSender).
json RunLatency(const Args& a, const std::string& kind_name, bool flow, bool control = false) {
  const Kind k = KindByName(kind_name);
  const bool dense = k.name == "dense";
  const int count = dense ? (a.quick ? 8 : 30) : (a.quick ? 100 : 300);
  const double rate = a.rate > 0 ? a.rate : dense ? 2.0 : 20.0;
  const int domain = 150 + static_cast<int>(getpid() % 40) * 2;
  std::string start_error;
  agents::ChildHandle child;
  if (!StartReceiver(a, k, domain, count, flow, control, &child, &start_error))
    return {{"error", start_error}};
  json out = {{"suite", "transport"},
              {"test", control ? "latency_control" : "latency"},
              {"kind", k.name},
              {"profile", ft::BevProfileName(ProfileFor(k))},
              {"publish", flow ? "async+flow" : "sync"},  // both sides alike
              {"side_a", control ? "bare_dds_2" : "fadelink"}};
  SideA side;
  std::unique_ptr<BareDdsEndpoint> bare;
  if (Status st = CreateSenders(k, domain, flow, control, &side, &bare); !st.ok()) {
    ReadAll(child);
    out["error"] = st.ToString();
    return out;
  }
  const bool matched = WaitForReceiver(side, *bare);
  const int total = count + kWarmupMessages;
  AlternatingSender sender{k, side, *bare};
  const double cpu0 = CpuSeconds();
  sender.Run(total, rate);
  const double sender_cpu = CpuSeconds() - cpu0;
  const std::string line = ReadAll(child);
  if (!sender.side_a_error.ok()) out["error"] = sender.side_a_error.ToString();
  out["matched"] = matched;
  out["bytes"] = sender.message_bytes;
  out["messages"] = count;
  out["warmup_messages"] = kWarmupMessages;
  out["rate_hz"] = rate;
  if (!sender.encode_error.ok()) out["error"] = sender.encode_error.ToString();
  out["sender_cpu_ms_per_message"] = (sender_cpu - sender.encode_cpu) * 1e3 / (2.0 * total);
  out["encode_cpu_ms"] = sender.encode_cpu * 1e3 / total;
  const json rx = json::parse(line, nullptr, false);
  if (!rx.is_object()) {
    out["error"] = "receiver printed no result";
    return out;
  }
  AddReceiverResult(rx, control, &out);
  return out;
}

// ---- budget accuracy ----------------------------------------------------------------------------
// Rate control's accuracy to the share per agent, and what the receivers accounted.
void AddBudgetResult(const std::vector<std::unique_ptr<ft::Participant>>& ps, json* out) {
  double worst_low = 1e9, worst_high = 0;
  uint64_t violations = 0, peak = 0, capacity = 0, malformed = 0;
  json per = json::array();
  for (auto& p : ps) {
    const auto s = p->Stats();
    const double acc = s.share_mbps > 0 ? s.sent_on_air_mbps / s.share_mbps : 0;
    worst_low = std::min(worst_low, acc);
    worst_high = std::max(worst_high, acc);
    violations += s.budget_violations;
    peak = std::max(peak, s.peak_frame_on_air_bytes);
    capacity = s.capacity_bytes;
    malformed += s.malformed_rejected;
    per.push_back({{"agent", s.agent},
                   {"on_air_mbps", s.sent_on_air_mbps},
                   {"share_mbps", s.share_mbps},
                   {"accuracy", acc}});
  }
  json& o = *out;
  o["per_agent"] = per;
  o["accuracy_min"] = worst_low;
  o["accuracy_max"] = worst_high;
  o["budget_violations"] = violations;
  o["malformed_rejected"] = malformed;
  o["peak_frame_on_air_bytes"] = peak;
  o["capacity_bytes"] = capacity;
}

json RunBudget(const Args& a, int agents) {
  const int frames = a.quick ? 10 : 30;
  const int domain = 151 + static_cast<int>(getpid() % 40) * 2;
  const Kind k = KindByName("fadelead100");
  std::vector<std::unique_ptr<ft::Participant>> ps;
  json out = {{"suite", "transport"}, {"test", "budget"}, {"agents", agents}, {"frames", frames}};
  for (int i = 0; i < agents; ++i) {
    ft::ParticipantConfig c;
    c.agent_id = static_cast<uint32_t>(i + 1);
    c.domain_id = domain;
    c.status_rate_hz = 5;
    c.validator = ft::CodecValidator();
    auto p = ft::Participant::Create(c);
    if (!p.ok()) {
      out["error"] = p.status().ToString();
      return out;
    }
    (*p)->SetPose({5.0 * i, 0, 0, 0, 0, 0});
    ps.push_back(std::move(p).value());
  }
  for (auto& p : ps) p->WaitForNeighbours(agents - 1, 20'000'000'000LL);
  std::this_thread::sleep_for(std::chrono::milliseconds(800));
  Scene scene(k.channels, 11);
  std::vector<std::unique_ptr<fc::Encoder>> encs;
  for (int i = 0; i < agents; ++i) encs.push_back(MakeEncoder(k));
  std::vector<uint8_t> bytes;
  const int64_t period = 100'000'000;
  int64_t tick = (Now() / period + 1) * period;
  uint64_t refused = 0;
  double ratio_sum = 0;
  for (int f = 0; f < frames; ++f) {
    std::this_thread::sleep_for(std::chrono::nanoseconds(std::max<int64_t>(0, tick - Now())));
    for (int i = 0; i < agents; ++i) {
      fc::EncoderOptions o = encs[i]->options();
      ft::ApplyShare(*ps[i], &o);  // rate control to this agent's share
      encs[i]->SetOptions(o).IgnoreError();
      fc::MessageMeta meta;
      meta.sender = static_cast<uint32_t>(i + 1);
      meta.sequence = static_cast<uint32_t>(f);
      meta.stamp_ns = tick;
      meta.grid = scene.grid;
      meta.pose[3] = 5.0f * i;
      fc::EncodeStats es;
      if (!encs[i]->Encode(scene.Input(), meta, &bytes, &es).ok()) continue;
      ratio_sum += es.ratio;
      const auto h = fc::Decoder::PeekHeader(bytes);
      if (ps[i]->Publish(ft::HeaderFromCodec(*h), bytes).code() == StatusCode::kResourceExhausted)
        ++refused;
    }
    tick += period;
  }
  for (auto& p : ps) p->Flush(2'000'000'000);
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  AddBudgetResult(ps, &out);
  out["refused"] = refused;
  out["mean_cell_ratio"] = ratio_sum / std::max(1, frames * agents);
  return out;
}

// ---- capacity -----------------------------------------------------------------------------------
// channel_access: the link model's EDCA wait per radio frame (AC_BE) or the PHY-only cost.
json RunCapacity(const std::string& kind_name, bool channel_access) {
  const Kind k = KindByName(kind_name);
  Scene scene(k.channels, 3);
  auto enc = MakeEncoder(k);
  std::vector<uint8_t> bytes;
  fc::MessageMeta meta;
  meta.grid = scene.grid;
  ft::ParticipantConfig c;  // defaults: 28 Mbit/s, 10 Hz, flow controller on
  c.link.channel_access = channel_access;
  json out = {{"suite", "transport"},
              {"test", "capacity"},
              {"kind", channel_access ? k.name : k.name + " phy-only"},
              {"channel_access", channel_access
                                     ? std::string(ft::AccessCategoryName(c.link.access_category))
                                     : std::string("off")}};
  if (Status st = enc->Encode(scene.Input(), meta, &bytes); !st.ok()) {
    out["error"] = st.ToString();
    return out;
  }
  const ft::AirCost cost = ft::MessageAirCost(c, bytes.size());
  c.budget.status_reserve_bytes = ft::StatusReserveBytes(c);
  int most = 0;
  for (int n = 1; n <= 1000; ++n) {
    std::vector<uint32_t> counts(n - 1, static_cast<uint32_t>(n - 1));
    if (ft::ShareBytes(c.link, c.budget, n - 1, counts) >= cost.on_air_bytes)
      most = n;
    else
      break;
  }
  out["message_bytes"] = bytes.size();
  out["on_air_bytes"] = cost.on_air_bytes;
  out["radio_frames"] = cost.frames;
  out["mbps_per_agent_at_10hz"] = cost.on_air_bytes * 8.0 * 10 / 1e6;
  out["max_agents_at_10hz"] = most;
  return out;
}

void Print(const Args& a, const json& j) {
  if (a.json) {
    std::printf("%s\n", j.dump().c_str());
  } else {
    std::printf("%s\n", j.dump(2).c_str());
  }
  std::fflush(stdout);
}

void Run(const Args& a) {
  if (a.role == "rx") {
    std::exit(RunReceiver(a));
  }
  auto part = [&a](const char* name) { return a.only.empty() || a.only == name; };
  if (part("capacity")) {
    for (bool channel_access : {true, false})
      for (const char* kind : {"dense", "where2comm1", "where2comm5", "where2comm10", "fadelead1",
                               "fadelead5", "fadelead10"})
        Print(a, RunCapacity(kind, channel_access));
  }
  if (part("latency-fadelead")) {
    Print(a, RunLatency(a, "fadelead1", false));
    Print(a, RunLatency(a, "fadelead1", true));
  }
  if (part("latency-dense")) {
    Print(a, RunLatency(a, "dense", false));
    Print(a, RunLatency(a, "dense", false, /*control=*/true));
  }
  if (part("budget")) {
    Print(a, RunBudget(a, 2));
    Print(a, RunBudget(a, 5));
  }
}

}  // namespace

void AddTransportSuite(CLI::App& bench) {
  auto args = std::make_shared<Args>();
  CLI::App* cmd = bench.add_subcommand(
      "transport",
      "Fast DDS transport: latency vs a bare writer, end to end, budget accuracy, capacity");
  cmd->add_flag("--json", args->json, "one JSON object per line");
  cmd->add_flag("--quick", args->quick, "fewer messages (smoke run)");
  cli::AddOption(cmd, "--only", args->only,
                 "one part: capacity, latency-fadelead, latency-dense, budget")
      ->check(CLI::IsMember({"capacity", "latency-fadelead", "latency-dense", "budget"}));
  cmd->add_flag("--samples", args->samples, "raw latency samples (ms) in the latency records");
  // Internal: the receiver child process.
  cli::AddOption(cmd, "--role", args->role)->group("");
  cli::AddOption(cmd, "--kind", args->kind)->group("");
  cli::AddOption(cmd, "--domain", args->domain)->group("");
  cli::AddOption(cmd, "--count", args->count)->group("");
  cmd->add_flag("--flow", args->flow)->group("");
  cmd->add_flag("--control", args->control)->group("");
  cli::AddOption(cmd, "--rate", args->rate,
                 "latency runs: messages per second (default 2 dense, 20 FadeLead)");
  cmd->callback([args] { Run(*args); });
}

}  // namespace fadelink::bench
