// `fadelink bench bandwidth`: bytes per frame per cooperative-perception method for the OPV2V,
// V2X-R and DAIR-V2X shapes, measured from messages actually built (codec messages, packed point
// clouds, packed boxes) on the agents' simulated scene, and their on-air cost; then the paper's
// ordering V2VNet = V2XViT = AttFuse > When2Com > Early > 28 Mbit/s > Where2Comm = CORE > CoSDH
// = FadeLead > Late checked per shape and ratio. What each method sends is stated
// in kMethods below and in docs/benchmarks.md.
#include <CLI/CLI.hpp>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "bench_suites.h"
#include "cli_options.h"
#include "fadelink/agents/perception/bev_encoder.h"
#include "fadelink/agents/sim/ground_truth.h"
#include "fadelink/agents/sim/lidar.h"
#include "fadelink/agents/sim/scene.h"
#include "fadelink/codec/codec.h"
#include "fadelink/core/pose.h"
#include "fadelink/model/compressor.h"
#include "fadelink/transport/budget.h"
#include "fadelink/transport/participant.h"

namespace fadelink::bench {
namespace {

using nlohmann::json;

// 28 Mbit/s at 10 Hz: what one frame period of the DSRC channel carries.
constexpr uint64_t kDsrcFrameBytes = 350'000;
constexpr float kRatios[] = {0.01f, 0.05f, 0.10f};
// When2Com's handshake (assumed from its paper's description: a 32-d query and a 1024-d key,
// fp32) plus its feature map at half the BEV resolution (one more stride-2 stage), fp32.
constexpr int kWhen2ComQuery = 32;
constexpr int kWhen2ComKey = 1024;
// CORE (zllxot/CORE): autoencoder 256 -> 32 channels, then only the top 80% activations of each
// sent cell travel, with a bitmask saying which.
constexpr int kCoreChannels = 32;
constexpr double kCoreKeep = 0.8;
constexpr int kSparseChannels = 16;  // CoSDH and FadeLead: C' = 16, fp16 (paper's Appendix)
// A packed message for early / late fusion: sender u32, sequence u32, stamp i64, count u32, pad.
constexpr size_t kPackedHeader = 24;
constexpr size_t kPointBytes = 16;  // x, y, z, intensity as f32
constexpr size_t kBoxBytes = 32;    // x, y, z, l, w, h, yaw, score as f32 (core::Box3d)
constexpr int kLateMinPoints = 5;   // a vehicle the sender's own LiDAR hits this often is reported

struct Dataset {
  const char* key;
  const char* name;
  core::BevGrid grid;
  bool rsu;  // DAIR-V2X: the roadside unit sends to the one vehicle
};

struct Options {
  bool json = false;
  bool quick = false;
  uint64_t seed = 1;
  int frames = 10;
};

// One method's bytes per frame, averaged over the frames measured.
struct Measure {
  std::string dataset, method;
  double ratio = 0;  // 0: the method sends no selected subset
  double payload_bytes = 0, on_air_bytes = 0, radio_frames = 0, airtime_us = 0;
  double k = 0;
  int channels = 0;
  std::string quant, what;
};

class Lcg {
 public:
  explicit Lcg(uint64_t seed) : s_(seed * 6364136223846793005ull + 1442695040888963407ull) {}
  float Uniform() {  // [-1, 1)
    s_ = s_ * 6364136223846793005ull + 1442695040888963407ull;
    return static_cast<float>(s_ >> 40) * (2.0f / 16777216.0f) - 1.0f;
  }

 private:
  uint64_t s_;
};

// A 1x1 compressor C -> C' with fixed pseudo-random weights: message sizes depend on C' only.
std::unique_ptr<model::LinearCompressor> MakeCompressor(int c, int c_out, uint64_t seed) {
  Lcg rng(seed);
  core::RowMatrixXf enc(c_out, c), dec(c, c_out);
  const float scale = 1.0f / std::sqrt(static_cast<float>(c));
  for (int64_t i = 0; i < enc.size(); ++i) enc.data()[i] = rng.Uniform() * scale;
  for (int64_t i = 0; i < dec.size(); ++i) dec.data()[i] = rng.Uniform() * scale;
  auto made = model::LinearCompressor::FromWeights(std::move(enc), Eigen::VectorXf::Zero(c_out),
                                                   std::move(dec), Eigen::VectorXf::Zero(c));
  FADELINK_CHECK(made.ok(), made.status().ToString());
  return std::move(made).value();
}

// On-air cost from the transport's own accounting (transport::MessageAirCost: the SparseBev CDR
// sample + RTPS + UDP/IP, split into 802.11p frames with their framing, as airtime at 28 Mbit/s),
// for a participant with the default configuration, as the agents run it.
class AirCounter {
 public:
  AirCounter() { config_.agent_id = 0; }
  transport::AirCost Cost(uint64_t payload_bytes) const {
    return transport::MessageAirCost(config_, payload_bytes);
  }
  std::string Source() const {
    return "transport::MessageAirCost (SparseBev CDR sample + RTPS + UDP/IP + 802.11p framing, "
           "airtime at 28 Mbit/s)";
  }

 private:
  transport::ParticipantConfig config_;
};

// The maps one agent produces this frame.
struct AgentView {
  agents::PointCloud cloud;
  agents::BevFrame bev;
  std::array<float, 16> pose{};
  size_t late_boxes = 0;
};

Status Sense(const agents::Scene& scene, const agents::AgentState& agent, const core::BevGrid& grid,
             agents::Lidar* lidar, agents::BevEncoder* encoder, uint64_t noise_seed,
             AgentView* out) {
  std::vector<agents::Obstacle> obstacles;
  agents::CollectObstacles(scene, agent.vehicle_id, &obstacles);
  lidar->Scan(agent.world_from_sensor, obstacles, noise_seed, &out->cloud);
  FADELINK_RETURN_IF_ERROR(encoder->Encode(out->cloud, agent.sensor_height, &out->bev));
  core::PoseToRowMajor(agent.reported_pose, out->pose.data());
  // Late fusion sends the boxes of what the sender itself sees (an ideal detector on its scan).
  std::vector<int> hits;
  agents::CountVehicleHits(out->cloud, &hits);
  std::vector<core::Box3d> boxes;
  agents::GroundTruthInSensorFrame(scene.frame(), agent, grid, hits, kLateMinPoints, &boxes);
  out->late_boxes = boxes.size();
  return OkStatus();
}

// 2 x 2 average pooling of a C x H x W map (odd edges keep their last row / column alone).
void HalfResolution(const core::Tensor& in, core::Tensor* out) {
  const int c = in.channels(), h = in.height(), w = in.width();
  const int h2 = (h + 1) / 2, w2 = (w + 1) / 2;
  out->Resize({c, h2, w2});
  for (int ch = 0; ch < c; ++ch) {
    for (int y = 0; y < h2; ++y) {
      for (int x = 0; x < w2; ++x) {
        float sum = 0;
        int n = 0;
        for (int dy = 0; dy < 2 && 2 * y + dy < h; ++dy) {
          for (int dx = 0; dx < 2 && 2 * x + dx < w; ++dx, ++n)
            sum += in.at(ch, 2 * y + dy, 2 * x + dx);
        }
        out->at(ch, y, x) = sum / static_cast<float>(n);
      }
    }
  }
}

class Accumulator {
 public:
  Accumulator(const AirCounter* air, int frames) : air_(air), frames_(frames) {}
  // Adds one frame's message of `bytes` for (dataset, method, ratio).
  void Add(const std::string& dataset, const std::string& method, double ratio, uint64_t bytes,
           int64_t k, int channels, std::string_view quant, const std::string& what) {
    Measure* m = Find(dataset, method, ratio);
    if (m == nullptr) {
      rows_.emplace_back();
      m = &rows_.back();
      m->dataset = dataset;
      m->method = method;
      m->ratio = ratio;
      m->channels = channels;
      m->quant = quant;
      m->what = what;
    }
    const transport::AirCost cost = air_->Cost(bytes);
    m->payload_bytes += static_cast<double>(bytes) / frames_;
    m->on_air_bytes += static_cast<double>(cost.on_air_bytes) / frames_;
    m->radio_frames += static_cast<double>(cost.frames) / frames_;
    m->airtime_us += static_cast<double>(cost.airtime_ns) / 1e3 / frames_;
    m->k += static_cast<double>(k) / frames_;
  }
  Measure* Find(const std::string& dataset, const std::string& method, double ratio) {
    for (Measure& m : rows_) {
      if (m.dataset == dataset && m.method == method && std::abs(m.ratio - ratio) < 1e-9) return &m;
    }
    return nullptr;
  }
  const std::vector<Measure>& rows() const { return rows_; }

 private:
  const AirCounter* air_;
  int frames_;
  std::vector<Measure> rows_;
};

struct Encoders {
  std::unique_ptr<model::LinearCompressor> to16, to32;
  std::unique_ptr<codec::Encoder> dense, where2comm, core, cosdh, fadelead;
};

StatusOr<std::unique_ptr<codec::Encoder>> MakeEncoder(codec::Policy policy, codec::Quant quant,
                                                      const core::ChannelCompressor* compressor) {
  codec::EncoderOptions o;
  o.policy = policy;
  o.quant = quant;
  o.ratio = 1.0f;
  o.compressor = compressor;
  return codec::Encoder::Create(o);
}

Status SetRatio(codec::Encoder* encoder, float ratio) {
  codec::EncoderOptions o = encoder->options();
  o.ratio = ratio;
  return encoder->SetOptions(o);
}

// The methods that send the same at every ratio: dense maps, When2Com, raw points, boxes.
Status MeasureWholeFrame(const std::string& dataset, const AgentView& sender,
                         const codec::EncodeInput& in, const codec::MessageMeta& meta,
                         Encoders* enc, Accumulator* acc) {
  std::vector<uint8_t> msg;
  codec::EncodeStats stats;
  core::Tensor half, half_confidence;
  // Dense intermediate fusion: the whole fp32 map.
  FADELINK_RETURN_IF_ERROR(enc->dense->Encode(in, meta, &msg, &stats));
  for (const char* m : {"V2VNet", "V2XViT", "AttFuse"}) {
    acc->Add(dataset, m, 0, msg.size(), stats.k, sender.bev.features.channels(), "fp32",
             "whole C x H x W map, fp32 (one codec message, dense policy)");
  }
  // When2Com: handshake + the map at half resolution.
  HalfResolution(sender.bev.features, &half);
  codec::MessageMeta half_meta = meta;
  half_meta.grid.downsample *= 2;
  HalfResolution(sender.bev.confidence, &half_confidence);
  codec::EncodeInput half_in{half, half_confidence, {}, {}, {}};
  FADELINK_RETURN_IF_ERROR(enc->dense->Encode(half_in, half_meta, &msg, &stats));
  acc->Add(dataset, "When2Com", 0, msg.size() + 4 * (kWhen2ComQuery + kWhen2ComKey), stats.k,
           half.channels(), "fp32",
           "assumed: 32-d query + 1024-d key (fp32) + the C x H/2 x W/2 map, fp32");
  // Early fusion: the raw point cloud.
  const size_t points = sender.cloud.points.size();
  acc->Add(dataset, "Early", 0, kPackedHeader + kPointBytes * points, static_cast<int64_t>(points),
           4, "fp32", "raw LiDAR points of the simulated 32-beam scan, x y z intensity f32");
  // Late fusion: boxes.
  acc->Add(dataset, "Late", 0, kPackedHeader + kBoxBytes * sender.late_boxes,
           static_cast<int64_t>(sender.late_boxes), 8, "fp32",
           "boxes of the vehicles the sender sees: 7 f32 + score (ETSI CPM: tens of bytes per "
           "object)");
  return OkStatus();
}

// The sparse methods at each of kRatios.
Status MeasureSparse(const std::string& dataset, const codec::EncodeInput& in,
                     const codec::MessageMeta& meta, Encoders* enc, Accumulator* acc) {
  std::vector<uint8_t> msg;
  codec::EncodeStats stats;
  for (float r : kRatios) {
    FADELINK_RETURN_IF_ERROR(SetRatio(enc->where2comm.get(), r));
    FADELINK_RETURN_IF_ERROR(enc->where2comm->Encode(
        {in.features, in.confidence, in.density, {}, {}}, meta, &msg, &stats));
    acc->Add(dataset, "Where2Comm", r, msg.size(), stats.k, 256, "fp32",
             "smoothed-confidence top-k cells, 256 channels, fp32");

    FADELINK_RETURN_IF_ERROR(SetRatio(enc->core.get(), r));
    FADELINK_RETURN_IF_ERROR(enc->core->Encode(in, meta, &msg, &stats));
    // Activation sampling keeps ceil(0.8 k C') values plus a k C'-bit mask of which.
    const uint64_t values = static_cast<uint64_t>(stats.k) * kCoreChannels;
    const uint64_t kept = static_cast<uint64_t>(std::ceil(kCoreKeep * static_cast<double>(values)));
    const uint64_t core_bytes = msg.size() - stats.payload_bytes + 4 * kept + (values + 7) / 8;
    acc->Add(dataset, "CORE", r, core_bytes, stats.k, kCoreChannels, "fp32",
             "assumed: request-aware top-k cells, autoencoder 256->32 ch, top-80% activations "
             "(fp32 + bitmask)");

    FADELINK_RETURN_IF_ERROR(SetRatio(enc->cosdh.get(), r));
    FADELINK_RETURN_IF_ERROR(enc->cosdh->Encode(in, meta, &msg, &stats));
    acc->Add(dataset, "CoSDH", r, msg.size(), stats.k, kSparseChannels, "fp16",
             "demand x supply cells, 1x1 256->16 ch, fp16");

    FADELINK_RETURN_IF_ERROR(SetRatio(enc->fadelead.get(), r));
    FADELINK_RETURN_IF_ERROR(enc->fadelead->Encode(in, meta, &msg, &stats));
    acc->Add(dataset, "FadeLead", r, msg.size(), stats.k, kSparseChannels, "fp16",
             "density-refined confidence top-k cells, 1x1 256->16 ch, fp16");
  }
  return OkStatus();
}

// Measures every method on `frames` frames of one dataset's scene.
Status MeasureDataset(const Dataset& ds, const Options& opt, Encoders* enc, Accumulator* acc) {
  agents::SceneOptions so;
  so.seed = opt.seed;
  so.num_vehicles = 40;
  so.num_connected = ds.rsu ? 1 : 4;
  so.roadside_unit = ds.rsu;
  FADELINK_ASSIGN_OR_RETURN(agents::Scene scene, agents::Scene::Create(so));
  agents::Lidar lidar{agents::LidarOptions{}};
  FADELINK_ASSIGN_OR_RETURN(agents::BevEncoder bev_encoder,
                            agents::BevEncoder::Create({ds.grid, agents::bev::kWithContext}));
  const int sender_id = ds.rsu ? 1 : 0, receiver_id = ds.rsu ? 0 : 1;
  AgentView sender, receiver;
  const std::string dataset = ds.key;
  for (int f = 0; f < opt.frames; ++f) {
    scene.AdvanceTo(5 + 10 * f);  // one frame a second, after the start
    const auto& agents_now = scene.frame().agents;
    FADELINK_RETURN_IF_ERROR(Sense(scene, agents_now[sender_id], ds.grid, &lidar, &bev_encoder,
                                   opt.seed * 1000 + f, &sender));
    FADELINK_RETURN_IF_ERROR(Sense(scene, agents_now[receiver_id], ds.grid, &lidar, &bev_encoder,
                                   opt.seed * 1000 + f + 500, &receiver));
    codec::MessageMeta meta;
    meta.sender = sender_id;
    meta.sequence = f;
    meta.stamp_ns = static_cast<int64_t>(scene.frame().time * 1e9);
    meta.pose = sender.pose;
    meta.grid = ds.grid;
    // The receiver's maps stand in for their warp into the sender's frame: sizes do not depend on
    // it.
    codec::EncodeInput in{sender.bev.features, sender.bev.confidence, sender.bev.density,
                          receiver.bev.confidence, receiver.bev.density};

    FADELINK_RETURN_IF_ERROR(MeasureWholeFrame(dataset, sender, in, meta, enc, acc));
    FADELINK_RETURN_IF_ERROR(MeasureSparse(dataset, in, meta, enc, acc));
  }
  return OkStatus();
}

// One link of the paper's chain, "left op right".
struct Link {
  const char* left;
  const char* op;  // ">" or "="
  const char* right;
};
constexpr Link kChain[] = {
    {"V2VNet", "=", "V2XViT"},   {"V2XViT", "=", "AttFuse"},  {"AttFuse", ">", "When2Com"},
    {"When2Com", ">", "Early"},  {"Early", ">", "28 Mbit/s"}, {"28 Mbit/s", ">", "Where2Comm"},
    {"Where2Comm", "=", "CORE"}, {"CORE", ">", "CoSDH"},      {"CoSDH", "=", "FadeLead"},
    {"FadeLead", ">", "Late"},
};
// "=" within this factor counts as approximately equal.
constexpr double kApproxFactor = 1.25;

std::string Human(double bytes) {
  char buf[32];
  if (bytes >= 1e6) {
    std::snprintf(buf, sizeof buf, "%.2f MB", bytes / 1e6);
  } else if (bytes >= 1e3) {
    std::snprintf(buf, sizeof buf, "%.1f kB", bytes / 1e3);
  } else {
    std::snprintf(buf, sizeof buf, "%.0f B", bytes);
  }
  return buf;
}

// Checks the chain on on-air bytes (what the DSRC channel spends) for one dataset and ratio.
std::vector<json> CheckChain(Accumulator* acc, const std::string& dataset, double ratio) {
  auto bytes_of = [&](const std::string& method) -> double {
    if (method == "28 Mbit/s") return static_cast<double>(kDsrcFrameBytes);
    Measure* m = acc->Find(dataset, method, 0);
    if (m == nullptr) m = acc->Find(dataset, method, ratio);
    return m == nullptr ? -1.0 : m->on_air_bytes;
  };
  std::vector<json> out;
  for (const Link& link : kChain) {
    const double l = bytes_of(link.left), r = bytes_of(link.right);
    json j = {{"suite", "bandwidth"},
              {"kind", "relation"},
              {"dataset", dataset},
              {"ratio", ratio},
              {"link", std::string(link.left) + " " + link.op + " " + link.right},
              {"left", link.left},
              {"op", link.op},
              {"right", link.right},
              {"left_bytes", l},
              {"right_bytes", r}};
    const double hi = std::max(l, r), lo = std::min(l, r);
    const double factor = lo > 0 ? hi / lo : 0.0;
    j["factor"] = factor;
    std::string verdict, why;
    if (l < 0 || r < 0) {
      verdict = "missing";
      why = "a method was not measured";
    } else if (std::string(link.op) == ">") {
      verdict = l > r ? "holds" : "fails";
      why = Human(l) + (l > r ? " > " : " <= ") + Human(r) + " (x" +
            std::to_string(factor).substr(0, 5) + ")";
    } else if (l == r) {
      verdict = "holds exactly";
      why = "both send " + Human(l);
    } else if (factor <= kApproxFactor) {
      verdict = "holds approximately";
      why = Human(l) + " vs " + Human(r) + ", within x" + std::to_string(factor).substr(0, 5);
    } else {
      verdict = "fails";
      why = Human(l) + " vs " + Human(r) + ": differ by x" + std::to_string(factor).substr(0, 5);
    }
    j["verdict"] = verdict;
    j["holds"] = verdict.rfind("holds", 0) == 0;
    j["why"] = why;
    out.push_back(std::move(j));
  }
  return out;
}

// Why a failing link fails, for the text table (the methods' definitions explain it).
std::string Explain(const std::string& left, const std::string& right) {
  if (right == "Where2Comm")
    return "Where2Comm sends 256 fp32 channels: 1 kB per cell, so above ~340 cells (about 4% of "
           "OPV2V) it exceeds a DSRC frame";
  if (left == "Where2Comm" && right == "CORE")
    return "CORE sends 32 channels x 80% of activations per cell vs Where2Comm's 256: about 10x "
           "fewer bytes at the same ratio";
  if (left == "When2Com")
    return "When2Com's half-resolution map vs a 32-beam point cloud: depends on the LiDAR's point "
           "count";
  if (left == "Early") return "the simulated scan's points x 16 B vs the 350 kB frame budget";
  return "";
}

void PrintText(const std::vector<Dataset>& datasets, Accumulator* acc, const AirCounter& air,
               const std::vector<json>& relations) {
  std::printf("Bytes per frame per method (mean over frames), on-air from %s\n",
              air.Source().c_str());
  std::printf("28 Mbit/s DSRC line: %llu bytes per 100 ms frame\n\n",
              static_cast<unsigned long long>(kDsrcFrameBytes));
  for (const Dataset& ds : datasets) {
    std::printf("%s (%d x %d x %d)\n", ds.name, 256, ds.grid.height(), ds.grid.width());
    std::printf("  %-11s %6s %14s %14s %8s\n", "method", "ratio", "payload B", "on-air B",
                "frames");
    for (const Measure& m : acc->rows()) {
      if (m.dataset != ds.key) continue;
      const std::string ratio =
          m.ratio > 0 ? std::to_string(static_cast<int>(std::lround(m.ratio * 100))) + "%" : "-";
      std::printf("  %-11s %6s %14.0f %14.0f %8.0f\n", m.method.c_str(), ratio.c_str(),
                  m.payload_bytes, m.on_air_bytes, m.radio_frames);
    }
    std::printf("\n");
  }
  std::printf("The paper's relation, on on-air bytes (\"=\" holds approximately within x%.2f):\n",
              kApproxFactor);
  std::printf("| dataset | ratio | link | verdict | bytes |\n|---|---|---|---|---|\n");
  for (const json& j : relations) {
    std::printf("| %s | %.0f%% | %s | %s | %s |\n", j["dataset"].get<std::string>().c_str(),
                j["ratio"].get<double>() * 100, j["link"].get<std::string>().c_str(),
                j["verdict"].get<std::string>().c_str(), j["why"].get<std::string>().c_str());
  }
}

// The encoders every dataset reuses; false (with a line on stderr) when one cannot be made.
bool MakeEncoders(Encoders* enc) {
  enc->to16 = MakeCompressor(256, kSparseChannels, 16);
  enc->to32 = MakeCompressor(256, kCoreChannels, 32);
  auto check = [](auto made, std::unique_ptr<codec::Encoder>* out) {
    if (!made.ok()) {
      std::fprintf(stderr, "bench bandwidth: %s\n", made.status().ToString().c_str());
      return false;
    }
    *out = std::move(made).value();
    return true;
  };
  if (!check(MakeEncoder(codec::Policy::kDense, codec::Quant::kFp32, nullptr), &enc->dense) ||
      !check(MakeEncoder(codec::Policy::kWhere2comm, codec::Quant::kFp32, nullptr),
             &enc->where2comm) ||
      !check(MakeEncoder(codec::Policy::kWhere2comm, codec::Quant::kFp32, enc->to32.get()),
             &enc->core) ||
      !check(MakeEncoder(codec::Policy::kCosdh, codec::Quant::kFp16, enc->to16.get()),
             &enc->cosdh) ||
      !check(MakeEncoder(codec::Policy::kFadeLead, codec::Quant::kFp16, enc->to16.get()),
             &enc->fadelead)) {
    return false;
  }
  return true;
}

// The 28 Mbit/s limit, one record per method and dataset, then the relation records.
void PrintJson(const Options& opt, const std::vector<Dataset>& datasets, const Accumulator& acc,
               const AirCounter& air, const std::vector<json>& relations) {
  std::printf("%s\n", json({{"suite", "bandwidth"},
                            {"kind", "limit"},
                            {"name", "28 Mbit/s"},
                            {"bytes", kDsrcFrameBytes},
                            {"rate_bps", 28e6},
                            {"frame_rate_hz", 10},
                            {"on_air_source", air.Source()},
                            {"frames", opt.frames},
                            {"seed", opt.seed}})
                          .dump()
                          .c_str());
  for (const Dataset& ds : datasets) {
    for (const Measure& m : acc.rows()) {
      if (m.dataset != ds.key) continue;
      json j = {{"suite", "bandwidth"},
                {"kind", "method"},
                {"dataset", m.dataset},
                {"dataset_name", ds.name},
                {"shape",
                 "256x" + std::to_string(ds.grid.height()) + "x" + std::to_string(ds.grid.width())},
                {"method", m.method},
                {"ratio", m.ratio},
                {"payload_bytes", m.payload_bytes},
                {"on_air_bytes", m.on_air_bytes},
                {"radio_frames", m.radio_frames},
                {"airtime_us", m.airtime_us},
                {"k", m.k},
                {"channels", m.channels},
                {"quant", m.quant},
                {"what", m.what}};
      std::printf("%s\n", j.dump().c_str());
    }
  }
  for (const json& j : relations) std::printf("%s\n", j.dump().c_str());
}

int Run(const Options& opt) {
  const std::vector<Dataset> datasets = {
      {"opv2v", "OPV2V", core::BevGrid::Opv2v(), false},
      {"v2xr", "V2X-R", core::BevGrid::V2xR(), false},
      {"dair", "DAIR-V2X", core::BevGrid::DairV2x(), true},
  };
  Encoders enc;
  if (!MakeEncoders(&enc)) return 1;
  const AirCounter air;
  Accumulator acc(&air, opt.frames);
  for (const Dataset& ds : datasets) {
    const Status s = MeasureDataset(ds, opt, &enc, &acc);
    if (!s.ok()) {
      std::fprintf(stderr, "bench bandwidth: %s: %s\n", ds.name, s.ToString().c_str());
      return 1;
    }
  }
  std::vector<json> relations;
  for (const Dataset& ds : datasets) {
    for (float r : kRatios) {
      for (json& j : CheckChain(&acc, ds.key, r)) {
        if (j["verdict"] == "fails") j["explain"] = Explain(j["left"], j["right"]);
        relations.push_back(std::move(j));
      }
    }
  }
  if (!opt.json) {
    PrintText(datasets, &acc, air, relations);
    return 0;
  }
  PrintJson(opt, datasets, acc, air, relations);
  return 0;
}

}  // namespace

void AddBandwidthSuite(CLI::App& bench) {
  auto opt = std::make_shared<Options>();
  CLI::App* cmd = bench.add_subcommand(
      "bandwidth",
      "Bytes per frame per method (OPV2V, V2X-R, DAIR-V2X shapes) and the paper's relation");
  cmd->add_flag("--json", opt->json, "One JSON object per line");
  cmd->add_flag("--quick", opt->quick, "Fewer frames (2)");
  cli::AddOption(cmd, "--seed", opt->seed, "Scene seed");
  cli::AddOption(cmd, "--frames", opt->frames, "Frames averaged per dataset")
      ->check(CLI::Range(1, 100));
  cmd->callback([opt] {
    Options o = *opt;
    if (o.quick) o.frames = std::min(o.frames, 2);
    const int rc = Run(o);
    if (rc != 0) throw CLI::RuntimeError(rc);
  });
}

}  // namespace fadelink::bench
