#include "fadelink/agents/agent.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>

#include <Eigen/LU>
#include <nlohmann/json.hpp>

#include "fadelink/agents/detector.h"
#include "fadelink/agents/feature_source.h"
#include "fadelink/agents/ground_truth.h"
#include "fadelink/agents/image.h"
#include "fadelink/codec/codec.h"
#include "fadelink/core/compressor.h"
#include "fadelink/core/confidence.h"
#include "fadelink/core/detection.h"
#include "fadelink/core/evaluation.h"
#include "fadelink/core/fusion.h"
#include "fadelink/core/ops.h"
#include "fadelink/core/safetensors.h"
#include "fadelink/transport/clock.h"
#include "fadelink/transport/participant.h"
#include "random.h"

namespace fadelink::agents {
namespace {

using Json = nlohmann::json;
using SteadyClock = std::chrono::steady_clock;

double MsSince(SteadyClock::time_point t0) {
  return std::chrono::duration<double, std::milli>(SteadyClock::now() - t0).count();
}

// A neighbour's message waiting for its frame.
struct Inbound {
  std::vector<uint8_t> payload;
  int64_t stamp_ns = 0;
  int64_t delivered_ns = 0;
};

// Why a neighbour's message was dropped unfused.
struct StaleCounts {
  uint64_t late_by_sequence = 0;  // its frame was already fused
  uint64_t stamp_too_old = 0;     // older than a frame deadline when it arrived
  uint64_t stamp_in_future = 0;   // stamped later than the receiver's clock + tolerance
  uint64_t total() const { return late_by_sequence + stamp_too_old + stamp_in_future; }
  Json ToJson() const {
    return {{"late_by_sequence", late_by_sequence},
            {"stamp_too_old", stamp_too_old},
            {"stamp_in_future", stamp_in_future}};
  }
};

// Filled by the participant's callback thread, drained by the frame loop.
class Inbox {
 public:
  // `max_age_ns`: a message whose stamp is older than this on arrival is stale; `future_ns`: one
  // stamped more than this ahead of the receiver's clock is stale too (the sender's clock is off).
  Inbox(int64_t max_age_ns, int64_t future_ns) : max_age_ns_(max_age_ns), future_ns_(future_ns) {}

  // Keeps the message for its frame, or counts it stale. `now_ns` is the receiver's clock.
  void Put(uint32_t sender, uint32_t sequence, Inbound msg, int64_t now_ns) {
    std::lock_guard<std::mutex> lock(mu_);
    // The stamp is checked first: it is what tells a skewed clock from a slow link.
    if (msg.stamp_ns > now_ns + future_ns_) {
      ++stale_.stamp_in_future;
    } else if (now_ns - msg.stamp_ns > max_age_ns_) {
      ++stale_.stamp_too_old;
    } else if (static_cast<int64_t>(sequence) < next_frame_) {
      ++stale_.late_by_sequence;
    } else {
      messages_[sender][sequence] = std::move(msg);
      cv_.notify_all();
    }
  }
  // Waits until `count` senders have frame f or the deadline passes.
  void WaitFor(int frame, size_t count, int64_t deadline_ns, const transport::Clock& clock) {
    std::unique_lock<std::mutex> lock(mu_);
    while (true) {
      size_t have = 0;
      for (const auto& [sender, by_seq] : messages_) have += by_seq.count(frame);
      const int64_t now = clock.NowNs();
      if (have >= count || now >= deadline_ns) return;
      cv_.wait_for(lock, std::chrono::nanoseconds(std::min<int64_t>(deadline_ns - now, 5'000'000)));
    }
  }
  // Takes frame f's messages; everything older is stale (it missed its deadline).
  std::map<uint32_t, Inbound> Take(int frame) {
    std::lock_guard<std::mutex> lock(mu_);
    std::map<uint32_t, Inbound> out;
    for (auto& [sender, by_seq] : messages_) {
      for (auto it = by_seq.begin(); it != by_seq.end() && static_cast<int>(it->first) <= frame;) {
        if (static_cast<int>(it->first) == frame) {
          out[sender] = std::move(it->second);
        } else {
          ++stale_.late_by_sequence;
        }
        it = by_seq.erase(it);
      }
    }
    next_frame_ = frame + 1;
    return out;
  }
  StaleCounts stale() const {
    std::lock_guard<std::mutex> lock(mu_);
    return stale_;
  }

 private:
  const int64_t max_age_ns_, future_ns_;
  mutable std::mutex mu_;
  std::condition_variable cv_;
  std::map<uint32_t, std::map<uint32_t, Inbound>> messages_;
  int64_t next_frame_ = 0;
  StaleCounts stale_;
};

// This agent's clock: the system clock shifted by AgentConfig::clock_offset_ns (fault injection).
class OffsetClock final : public transport::Clock {
 public:
  explicit OffsetClock(int64_t offset_ns) : offset_ns_(offset_ns) {}
  int64_t NowNs() const override { return transport::SystemClock::Instance()->NowNs() + offset_ns_; }

 private:
  const int64_t offset_ns_;
};

struct Timings {
  double lidar = 0, bev = 0, encode = 0, publish = 0, decode_warp = 0, fuse = 0, detect = 0,
         ground_truth = 0, frame = 0;
  int frames = 0;
  Json ToJson() const {
    const double n = std::max(1, frames);
    return {{"lidar_ms", lidar / n},         {"bev_ms", bev / n},
            {"encode_ms", encode / n},       {"publish_ms", publish / n},
            {"decode_warp_ms", decode_warp / n}, {"fuse_ms", fuse / n},
            {"detect_ms", detect / n},       {"ground_truth_ms", ground_truth / n},
            {"busy_ms_per_frame", frame / n}};
  }
};

Json ApJson(const core::ApEvaluator& ap) {
  return {{"ap30", ap.AveragePrecision(0)},
          {"ap50", ap.AveragePrecision(1)},
          {"ap70", ap.AveragePrecision(2)},
          {"ground_truth", ap.ground_truth_count()},
          {"detections", ap.detection_count()}};
}

transport::Pose ToTransportPose(const Eigen::Matrix4d& m) {
  transport::Pose p;
  p.x = m(0, 3);
  p.y = m(1, 3);
  p.z = m(2, 3);
  p.yaw = PoseYaw(m);
  return p;
}

// The learned modules a weights file may carry.
struct Models {
  std::unique_ptr<core::SafetensorsFile> file;
  std::optional<core::Faf> faf;
  std::optional<core::DetectionHead> head;
  std::optional<core::ConfidenceGenerator> confidence;  // for --features maps without one
};

bool HasPrefix(const core::SafetensorsFile& file, const std::string& prefix) {
  for (const auto& t : file.tensors())
    if (t.name.rfind(prefix, 0) == 0) return true;
  return false;
}

}  // namespace

Eigen::Matrix4d EgoToNeighbour(const Eigen::Matrix4d& ego_pose, const Eigen::Matrix4d& neighbour_pose) {
  return neighbour_pose.inverse() * ego_pose;
}

void WarpIntoEgo(core::ConstTensorView neighbour_map, const Eigen::Matrix4d& ego_pose,
                 const Eigen::Matrix4d& neighbour_pose, float cell_size, core::Tensor* out) {
  std::array<float, 16> m;
  PoseToRowMajor(EgoToNeighbour(ego_pose, neighbour_pose), m.data());
  core::WarpAffine(neighbour_map, m, cell_size, out);
}

void RegridSubcells(core::ConstTensorView nb, const Eigen::Matrix4d& ego_pose,
                    const Eigen::Matrix4d& neighbour_pose, const core::BevGrid& grid,
                    core::Tensor* warped) {
  FADELINK_CHECK(nb.channels() >= bev::kGeometric && warped->shape() == nb.shape(),
                 "RegridSubcells needs two BevEncoder maps of one shape");
  constexpr int kS = bev::kSub;
  const int hh = nb.height(), ww = nb.width();
  const int64_t cells = int64_t{hh} * ww;
  float* out = warped->data();
  std::fill(out, out + int64_t{bev::kLogCount} * cells, 0.0f);  // channels 0..47
  // neighbour sensor frame -> ego sensor frame
  const Eigen::Matrix4d to_ego = ego_pose.inverse() * neighbour_pose;
  const double r00 = to_ego(0, 0), r01 = to_ego(0, 1), r10 = to_ego(1, 0), r11 = to_ego(1, 1);
  const double tx = to_ego(0, 3), ty = to_ego(1, 3);
  const float sub = grid.cell_size() / kS;
  const float* in = nb.data();
  for (int y = 0; y < hh; ++y)
    for (int x = 0; x < ww; ++x) {
      const int64_t c = int64_t{y} * ww + x;
      if (in[bev::kSeen * cells + c] <= 0.0f) continue;  // nothing sent or seen here
      for (int s = 0; s < kS * kS; ++s) {
        const float occ = in[(bev::kOccupancy + s) * cells + c];
        const float ground = in[(bev::kSubGround + s) * cells + c];
        if (occ <= 0.5f && ground <= 0.5f) continue;
        const double px = grid.x_min + (x * kS + s % kS + 0.5) * sub;
        const double py = grid.y_min + (y * kS + s / kS + 0.5) * sub;
        const double ex = r00 * px + r01 * py + tx, ey = r10 * px + r11 * py + ty;
        const int sx = static_cast<int>(std::floor((ex - grid.x_min) / sub));
        const int sy = static_cast<int>(std::floor((ey - grid.y_min) / sub));
        if (sx < 0 || sy < 0 || sx >= ww * kS || sy >= hh * kS) continue;
        const int64_t tc = int64_t{sy / kS} * ww + sx / kS;
        const int ts = (sy % kS) * kS + sx % kS;
        if (occ > 0.5f) {
          out[(bev::kOccupancy + ts) * cells + tc] = 1.0f;
          float& h = out[(bev::kSubHeight + ts) * cells + tc];
          h = std::max(h, in[(bev::kSubHeight + s) * cells + c]);
        }
        if (ground > 0.5f) out[(bev::kSubGround + ts) * cells + tc] = 1.0f;
      }
    }
}

Status RunAgent(const AgentConfig& config, std::FILE* status_out, const std::atomic<bool>* stop) {
  const std::string where = "agent " + std::to_string(config.agent_id) + ": ";
  FADELINK_ASSIGN_OR_RETURN(Scene scene, Scene::Create(config.scene));
  if (config.agent_id < 0 || config.agent_id >= scene.num_agents())
    return Status(StatusCode::kInvalidArgument,
                  where + "id outside 0.." + std::to_string(scene.num_agents() - 1));
  if (config.frames < 1) return Status(StatusCode::kInvalidArgument, where + "frames must be >= 1");
  if (config.first_frame < 0 || config.first_frame >= config.frames)
    return Status(StatusCode::kInvalidArgument, where + "first frame " + std::to_string(config.first_frame) +
                                                    " outside 0.." + std::to_string(config.frames - 1));
  FADELINK_RETURN_IF_ERROR(config.lidar.Validate());
  const core::BevGrid grid = config.bev.grid;
  FADELINK_ASSIGN_OR_RETURN(BevEncoder encoder, BevEncoder::Create(config.bev));
  FADELINK_ASSIGN_OR_RETURN(HeuristicDetector detector, HeuristicDetector::Create(grid));
  Lidar lidar(config.lidar);
  LidarOptions exact = config.lidar;
  exact.range_noise = 0;
  exact.azimuth_step_deg = 2 * config.lidar.azimuth_step_deg;  // visibility needs no more
  Lidar gt_lidar(exact);  // the other agents' sensors, for visibility only

  // Optional weights.
  std::unique_ptr<core::SafetensorsFile> compressor_file;
  std::unique_ptr<core::ChannelCompressor> compressor;
  if (!config.compressor_path.empty()) {
    FADELINK_ASSIGN_OR_RETURN(compressor_file, core::SafetensorsFile::Open(config.compressor_path));
    FADELINK_ASSIGN_OR_RETURN(compressor, core::LoadCompressor(*compressor_file, "compressor."));
  }
  Models models;
  if (!config.weights_path.empty()) {
    FADELINK_ASSIGN_OR_RETURN(models.file, core::SafetensorsFile::Open(config.weights_path));
    if (HasPrefix(*models.file, "confidence.")) {
      FADELINK_ASSIGN_OR_RETURN(core::ConfidenceGenerator gen,
                                core::ConfidenceGenerator::Load(*models.file, "confidence."));
      models.confidence.emplace(gen);
      FADELINK_RETURN_IF_ERROR(encoder.SetConfidenceGenerator(std::move(gen)));
    }
    if (HasPrefix(*models.file, "faf.")) {
      FADELINK_ASSIGN_OR_RETURN(core::Faf faf, core::Faf::Load(*models.file, "faf."));
      models.faf.emplace(std::move(faf));
    }
    if (HasPrefix(*models.file, "head.")) {
      FADELINK_ASSIGN_OR_RETURN(core::DetectionHead head,
                                core::DetectionHead::Load(*models.file, "head.", grid));
      models.head.emplace(std::move(head));
    }
  }

  std::optional<FeatureSource> source;
  if (!config.features_dir.empty()) {
    FADELINK_ASSIGN_OR_RETURN(FeatureSource fs, FeatureSource::Open(config.features_dir, config.agent_id, grid));
    source.emplace(std::move(fs));
  }
  const bool evaluate = !source.has_value();

  codec::EncoderOptions enc_options;
  enc_options.policy = config.policy;
  enc_options.ratio = config.ratio;
  enc_options.quant = config.quant;
  enc_options.zstd_level = config.zstd_level;
  enc_options.compressor = compressor.get();
  FADELINK_ASSIGN_OR_RETURN(std::unique_ptr<codec::Encoder> codec_encoder,
                            codec::Encoder::Create(enc_options));
  codec::DecoderOptions dec_options;
  dec_options.compressor = compressor.get();
  codec::Decoder decoder(dec_options);

  // Transport.
  // The frame schedule and the stamps sent use this agent's (possibly offset) clock; the
  // participant keeps the system clock: the link model simulates the radio in true time.
  const OffsetClock clock(config.clock_offset_ns);
  Inbox inbox(static_cast<int64_t>(config.deadline_ms * 1e6),
              static_cast<int64_t>(config.stamp_tolerance_ms * 1e6));
  std::atomic<uint64_t> decode_rejects{0};
  transport::ParticipantConfig pc;
  pc.agent_id = static_cast<uint32_t>(config.agent_id);
  pc.domain_id = config.domain_id;
  pc.link.rate_bps = config.rate_bps;
  pc.link.range_m = config.range_m;
  pc.link.seed = config.scene.seed;
  pc.apply_link_model = config.link_model;
  pc.budget.frame_rate_hz = config.scene.rate_hz;
  pc.validator = [](const transport::BevHeader&, std::span<const uint8_t> payload) -> Status {
    return codec::Decoder::PeekHeader(payload).status();
  };
  pc.on_message = [&inbox, &clock](const transport::ReceivedBev& m) {
    if (!m.verdict.delivered) return;
    Inbound in;
    in.payload.assign(m.payload.begin(), m.payload.end());
    in.stamp_ns = m.header.stamp_ns;
    in.delivered_ns = m.delivered_ns;
    inbox.Put(m.header.sender, m.header.sequence, std::move(in), clock.NowNs());
  };
  pc.network.shared_memory = false;
  if (!config.security_dir.empty()) {
    const bool is_rsu = scene.frame().agents[config.agent_id].kind == AgentKind::kRoadsideUnit;
    pc.security = transport::SecurityConfig::FromAgentDir(
        config.security_dir + (is_rsu ? "/rsu_1" : "/vehicle_" + std::to_string(config.agent_id + 1)));
    // The RSU role may publish BEV but not read it: it shares and evaluates alone.
    pc.subscribe_bev = !is_rsu;
  }
  auto participant_or = transport::Participant::Create(pc);
  if (!participant_or.ok()) return participant_or.status().WithContext(where + "starting DDS");
  std::unique_ptr<transport::Participant> participant = std::move(participant_or).value();
  participant->SetPose(ToTransportPose(scene.frame().agents[config.agent_id].reported_pose));

  const int64_t period_ns = static_cast<int64_t>(1e9 / config.scene.rate_hz);
  const int64_t start_ns = config.start_ns > 0 ? config.start_ns : clock.NowNs() + 1'000'000'000;
  if (config.expected_agents > 1)
    participant->WaitForNeighbours(
        config.expected_agents - 1,
        std::max<int64_t>(0, std::min<int64_t>(start_ns + config.first_frame * period_ns - clock.NowNs(),
                                               5'000'000'000)));
  if (!config.output_dir.empty()) {
    std::error_code ec;
    std::filesystem::create_directories(config.output_dir, ec);
  }

  // Per-frame state, reused.
  PointCloud cloud, other_cloud;
  std::vector<Obstacle> obstacles;
  BevFrame bev;
  std::vector<uint8_t> message;
  codec::DenseMessage decoded;
  std::vector<core::Tensor> warped, warped_masks;
  core::Tensor fused;
  std::vector<core::Box3d> boxes_fused, boxes_alone, gt;
  std::vector<int> hits;
  core::ApEvaluator ap_fused, ap_alone;
  Timings t;
  std::map<uint32_t, int> last_frame_from;  // neighbour -> last frame fused from it
  std::map<uint32_t, uint64_t> fused_from;  // neighbour -> frames fused
  uint64_t publish_failures = 0, encode_failures = 0, frames_behind = 0;
  double bytes_sent = 0;
  int frames_done = 0;
  const AgentState* ego = nullptr;

  for (int f = config.first_frame; f < config.frames; ++f) {
    if (stop && stop->load()) break;
    const int64_t frame_start = start_ns + f * period_ns;
    const int64_t now0 = clock.NowNs();
    if (now0 < frame_start) {
      std::this_thread::sleep_for(std::chrono::nanoseconds(frame_start - now0));
    } else if (now0 > frame_start + period_ns) {
      ++frames_behind;
    }
    const auto busy0 = SteadyClock::now();
    scene.AdvanceTo(f);
    ego = &scene.frame().agents[config.agent_id];
    participant->SetPose(ToTransportPose(ego->reported_pose));

    // 1. Sense and encode (or read the user's maps).
    auto t0 = SteadyClock::now();
    Eigen::Matrix4d ego_pose = ego->reported_pose;
    if (source) {
      bool has_confidence = false;
      FADELINK_RETURN_IF_ERROR(source->Load(f, &bev, &ego_pose, &has_confidence));
      if (!has_confidence) {
        if (models.confidence) {
          FADELINK_RETURN_IF_ERROR(models.confidence->Run(bev.features, &bev.confidence));
        } else {
          NormConfidence(bev.features, &bev.confidence);
        }
      }
      participant->SetPose(ToTransportPose(ego_pose));
      t.bev += MsSince(t0);
    } else {
      CollectObstacles(scene, ego->vehicle_id, &obstacles);
      lidar.Scan(ego->world_from_sensor, obstacles, internal::MixSeed(config.scene.seed, f, config.agent_id), &cloud);
      t.lidar += MsSince(t0);
      t0 = SteadyClock::now();
      FADELINK_RETURN_IF_ERROR(encoder.Encode(cloud, ego->sensor_height, &bev));
      t.bev += MsSince(t0);
    }

    // 2. Select, compress and publish within the share.
    t0 = SteadyClock::now();
    const int64_t stamp = clock.NowNs();
    const uint64_t budget = participant->CodecByteBudget();
    if (enc_options.byte_budget != budget) {
      enc_options.byte_budget = budget;
      FADELINK_RETURN_IF_ERROR(codec_encoder->SetOptions(enc_options));
    }
    codec::MessageMeta meta;
    meta.sender_id = static_cast<uint32_t>(config.agent_id);
    meta.frame_seq = static_cast<uint32_t>(f);
    meta.timestamp_ns = stamp;
    PoseToRowMajor(ego_pose, meta.pose.data());
    meta.grid = grid;
    codec::EncodeInput input;
    input.features = bev.features;
    input.confidence = bev.confidence;
    input.density = bev.density;
    codec::EncodeStats estats;
    const Status encoded = budget == 0 ? Status(StatusCode::kResourceExhausted, "no share")
                                       : codec_encoder->Encode(input, meta, &message, &estats);
    t.encode += MsSince(t0);
    t0 = SteadyClock::now();
    if (encoded.ok()) {
      transport::BevHeader header;
      header.stamp_ns = stamp;
      header.sequence = static_cast<uint32_t>(f);
      header.pose = ToTransportPose(ego_pose);
      header.grid = grid;
      header.codec.format_version = codec::kFormatVersion;
      header.codec.channels = static_cast<uint16_t>(bev.features.channels());
      header.codec.compressed_channels =
          static_cast<uint16_t>(compressor ? compressor->out_channels() : bev.features.channels());
      header.codec.dtype = static_cast<uint8_t>(config.quant);
      header.codec.policy = static_cast<uint8_t>(config.policy);
      header.codec.k = static_cast<uint32_t>(estats.k);
      if (participant->Publish(header, message).ok()) {
        bytes_sent += message.size();
      } else {
        ++publish_failures;
      }
    } else {
      ++encode_failures;
    }
    t.publish += MsSince(t0);

    // 3. Ground truth: what any connected agent's LiDAR hits this frame.
    t0 = SteadyClock::now();
    gt.clear();
    if (evaluate) {
      hits.assign(scene.frame().vehicles.size() + 64, 0);
      CountVehicleHits(cloud, &hits);
      for (const AgentState& other : scene.frame().agents) {
        if (other.id == config.agent_id) continue;
        CollectObstacles(scene, other.vehicle_id, &obstacles);
        gt_lidar.Scan(other.world_from_sensor, obstacles, 0, &other_cloud);
        CountVehicleHits(other_cloud, &hits);
      }
      GroundTruthInSensorFrame(scene.frame(), *ego, grid, hits, config.gt_min_points, &gt);
    }
    t.ground_truth += MsSince(t0);
    t.frame += MsSince(busy0);

    // 4. Receive until the deadline (or until every neighbour in range has sent).
    size_t in_range = 0;
    for (const auto& n : participant->Neighbours()) in_range += n.in_range;
    inbox.WaitFor(f, in_range, frame_start + static_cast<int64_t>(config.deadline_ms * 1e6), clock);
    const auto busy1 = SteadyClock::now();
    std::map<uint32_t, Inbound> received = inbox.Take(f);

    // 5. Decode and warp into the ego frame.
    t0 = SteadyClock::now();
    warped.resize(received.size());
    warped_masks.resize(received.size());
    std::vector<uint32_t> senders;
    std::vector<double> fused_latency_ms;  // stamp -> delivery of each fused message (soak percentiles)
    size_t used = 0;
    for (auto& [sender, in] : received) {
      if (!decoder.DecodeDense(in.payload, &decoded).ok()) {
        decode_rejects.fetch_add(1);
        continue;
      }
      if (decoded.features.channels() != bev.features.channels() ||
          decoded.features.height() != bev.features.height() ||
          decoded.features.width() != bev.features.width()) {
        decode_rejects.fetch_add(1);
        continue;
      }
      const Eigen::Matrix4d neighbour_pose = PoseFromRowMajor(decoded.header.meta.pose.data());
      WarpIntoEgo(decoded.features, ego_pose, neighbour_pose, grid.cell_size(), &warped[used]);
      if (!source) RegridSubcells(decoded.features, ego_pose, neighbour_pose, grid, &warped[used]);
      WarpIntoEgo(decoded.mask, ego_pose, neighbour_pose, grid.cell_size(), &warped_masks[used]);
      senders.push_back(sender);
      fused_latency_ms.push_back(static_cast<double>(in.delivered_ns - in.stamp_ns) / 1e6);
      last_frame_from[sender] = f;
      ++fused_from[sender];
      ++used;
    }
    t.decode_warp += MsSince(t0);

    // 6. Fuse.
    t0 = SteadyClock::now();
    std::vector<core::ConstTensorView> shared, masks;
    for (size_t i = 0; i < used; ++i) {
      shared.push_back(warped[i]);
      masks.push_back(warped_masks[i]);
    }
    if (models.faf) {
      FADELINK_RETURN_IF_ERROR(models.faf->Fuse(bev.features, shared, masks, &fused));
    } else {
      FADELINK_RETURN_IF_ERROR(core::MaxFusion(bev.features, shared, &fused));
    }
    t.fuse += MsSince(t0);

    // 7. Detect, fused and alone, and evaluate.
    t0 = SteadyClock::now();
    if (models.head) {
      FADELINK_RETURN_IF_ERROR(models.head->Detect(fused, &boxes_fused));
      FADELINK_RETURN_IF_ERROR(models.head->Detect(bev.features, &boxes_alone));
    } else if (!source) {
      FADELINK_RETURN_IF_ERROR(detector.Detect(fused, ego->sensor_height, &boxes_fused));
      FADELINK_RETURN_IF_ERROR(detector.Detect(bev.features, ego->sensor_height, &boxes_alone));
    }
    if (evaluate) {
      ap_fused.AddFrame(boxes_fused, gt);
      ap_alone.AddFrame(boxes_alone, gt);
    }
    t.detect += MsSince(t0);
    t.frame += MsSince(busy1);
    ++t.frames;
    ++frames_done;

    // 8. Images of the chosen frames.
    if (std::find(config.image_frames.begin(), config.image_frames.end(), f) != config.image_frames.end() &&
        !config.output_dir.empty() && !source) {
      static constexpr uint8_t kColours[6][3] = {{255, 80, 80}, {80, 200, 255}, {255, 180, 40},
                                                 {200, 80, 255}, {80, 255, 120}, {255, 255, 255}};
      static constexpr uint8_t kGreen[3] = {0, 255, 0}, kRed[3] = {255, 40, 40};
      std::vector<RgbImage> panels(4);
      RenderBev(bev.features, &panels[0]);
      RenderBev(fused, &panels[1]);
      RenderBev(bev.features, &panels[2]);
      for (size_t i = 0; i < used; ++i) TintCells(warped_masks[i], kColours[senders[i] % 6], 0.6f, &panels[2]);
      RenderBev(fused, &panels[3]);
      DrawBoxes(grid, gt, kGreen, &panels[3]);
      DrawBoxes(grid, boxes_fused, kRed, &panels[3]);
      RgbImage composite;
      StackVertically(panels, 6, &composite);
      const std::string path = config.output_dir + "/agent_" + std::to_string(config.agent_id) +
                               "_frame_" + std::to_string(f) + ".png";
      FADELINK_RETURN_IF_ERROR(WritePng(path, composite));
    }

    // 9. Status line for the launcher.
    if (status_out) {
      const transport::AgentStats st = participant->Stats();
      const transport::LinkStats total = st.Total();
      Json line = {{"type", "frame"},
                   {"agent", config.agent_id},
                   {"frame", f},
                   {"sent_mbps", st.sent_on_air_mbps},
                   {"share_mbps", st.share_mbps},
                   {"bytes", encoded.ok() ? message.size() : 0},
                   {"k", encoded.ok() ? estats.k : 0},
                   {"latency_p50_ms", total.latency.Summary().p50_ms},
                   {"fused", used},
                   {"in_range", in_range},
                   {"rejected", st.malformed_rejected + decode_rejects.load()},
                   {"stale", inbox.stale().total()},
                   {"behind", frames_behind},
                   {"fused_from", senders},
                   {"fused_latency_ms", fused_latency_ms}};
      if (f % 10 == 9 || f + 1 == config.frames) {
        line["ap50"] = ap_fused.AveragePrecision(1);
        line["ap50_alone"] = ap_alone.AveragePrecision(1);
      }
      std::fprintf(status_out, "%s\n", line.dump().c_str());
      std::fflush(status_out);
    }
  }
  participant->Drain(200'000'000);

  // Summary.
  const transport::AgentStats st = participant->Stats();
  Json summary = {{"type", "summary"},
                  {"agent", config.agent_id},
                  {"kind", ego && ego->kind == AgentKind::kRoadsideUnit ? "rsu" : "vehicle"},
                  {"frames", frames_done},
                  {"frames_requested", config.frames},
                  {"frames_behind_real_time", frames_behind},
                  {"policy", std::string(codec::PolicyName(config.policy))},
                  {"ratio", config.ratio},
                  {"quant", std::string(codec::QuantName(config.quant))},
                  {"fusion", models.faf ? "faf" : "max"},
                  {"detector", models.head ? "learned" : (source ? "none" : "heuristic")},
                  {"features", source ? config.features_dir : "built-in LiDAR + BevEncoder"},
                  {"ap_fused", ApJson(ap_fused)},
                  {"ap_alone", ApJson(ap_alone)},
                  {"bytes_per_frame", frames_done ? bytes_sent / frames_done : 0.0},
                  {"clock_offset_ms", config.clock_offset_ns / 1e6},
                  {"stale_dropped", inbox.stale().total()},
                  {"stale", inbox.stale().ToJson()},
                  {"decode_rejected", decode_rejects.load()},
                  {"publish_failures", publish_failures},
                  {"encode_failures", encode_failures},
                  {"timings", t.ToJson()},
                  {"transport", Json::parse(transport::AgentStatsJson(st))}};
  Json neighbours = Json::object();
  for (const auto& [sender, last] : last_frame_from)
    neighbours[std::to_string(sender)] = {{"last_frame", last}, {"frames_fused", fused_from[sender]}};
  summary["neighbours"] = neighbours;
  if (status_out) {
    std::fprintf(status_out, "%s\n", summary.dump().c_str());
    std::fflush(status_out);
  }
  if (!config.output_dir.empty()) {
    const std::string path = config.output_dir + "/agent_" + std::to_string(config.agent_id) + ".json";
    std::ofstream out(path);
    out << summary.dump(2) << "\n";
    if (!out) return Status(StatusCode::kIoError, where + "cannot write " + path);
  }
  return OkStatus();
}

}  // namespace fadelink::agents
