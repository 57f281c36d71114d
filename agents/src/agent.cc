#include "fadelink/agents/agent.h"

#include <algorithm>
#include <array>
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

#include <sys/resource.h>
#include <time.h>

#include <Eigen/LU>
#include <nlohmann/json.hpp>

#include "fadelink/agents/bev_compressor.h"
#include "fadelink/agents/detector.h"
#include "fadelink/agents/feature_source.h"
#include "fadelink/agents/ground_truth.h"
#include "fadelink/agents/image.h"
#include "fadelink/agents/inbox.h"
#include "fadelink/codec/codec.h"
#include "fadelink/model/compressor.h"
#include "fadelink/model/confidence.h"
#include "fadelink/model/detection.h"
#include "fadelink/model/evaluation.h"
#include "fadelink/model/fusion.h"
#include "fadelink/core/ops.h"
#include "fadelink/core/safetensors.h"
#include "fadelink/core/sparse_map.h"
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

Json StaleJson(const StaleCounts& s) {
  return {{"late_by_sequence", s.late_by_sequence},
          {"stamp_too_old", s.stamp_too_old},
          {"stamp_in_future", s.stamp_in_future},
          {"ahead_of_receiver", s.ahead_of_receiver}};
}

// CPU time of the calling thread and of the whole process (every thread), in ms.
double ThreadCpuMs() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return ts.tv_sec * 1e3 + ts.tv_nsec / 1e6;
}
double ProcessCpuMs() {
  rusage ru{};
  getrusage(RUSAGE_SELF, &ru);
  return (ru.ru_utime.tv_sec + ru.ru_stime.tv_sec) * 1e3 +
         (ru.ru_utime.tv_usec + ru.ru_stime.tv_usec) / 1e3;
}

struct Timings {
  double lidar = 0, bev = 0, encode = 0, publish = 0, decode_warp = 0, fuse = 0, detect = 0,
         ground_truth = 0, frame = 0;
  // CPU, not wall: the frame loop's busy stages, and the process (DDS threads included) over
  // the frames run; comparable on a loaded machine.
  double busy_cpu = 0, process_cpu = 0;
  int frames = 0;
  Json ToJson() const {
    const double n = std::max(1, frames);
    return {{"lidar_ms", lidar / n},         {"bev_ms", bev / n},
            {"encode_ms", encode / n},       {"publish_ms", publish / n},
            {"decode_warp_ms", decode_warp / n}, {"fuse_ms", fuse / n},
            {"detect_ms", detect / n},       {"ground_truth_ms", ground_truth / n},
            {"busy_ms_per_frame", frame / n},
            {"busy_cpu_ms_per_frame", busy_cpu / n},
            {"process_cpu_ms_per_frame", process_cpu / n}};
  }
};

Json ApJson(const model::ApEvaluator& ap) {
  return {{"ap30", ap.AveragePrecision(0)},
          {"ap50", ap.AveragePrecision(1)},
          {"ap70", ap.AveragePrecision(2)},
          {"ground_truth", ap.ground_truth_count()},
          {"detections", ap.detection_count()},
          {"score_bins", ap.score_bins()},
          // Recall of the targets the ego's own LiDAR does not see (every detection counts).
          {"unseen_targets", ap.marked_count()},
          {"unseen_recall30", ap.MarkedRecall(0)},
          {"unseen_recall50", ap.MarkedRecall(1)},
          {"unseen_recall70", ap.MarkedRecall(2)}};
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
  std::optional<model::Faf> faf;
  std::optional<model::DetectionHead> head;
  std::optional<model::ConfidenceGenerator> confidence;  // for --features maps without one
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

namespace {

// Where the centre of sub-cell s of neighbour cell (x, y) lands in the ego grid.
class SubcellMapper {
 public:
  SubcellMapper(const Eigen::Matrix4d& ego_pose, const Eigen::Matrix4d& neighbour_pose,
                const core::BevGrid& grid)
      : grid_(grid), sub_(grid.cell_size() / bev::kSub) {
    const Eigen::Matrix4d to_ego = ego_pose.inverse() * neighbour_pose;  // neighbour -> ego
    r00_ = to_ego(0, 0), r01_ = to_ego(0, 1), r10_ = to_ego(1, 0), r11_ = to_ego(1, 1);
    tx_ = to_ego(0, 3), ty_ = to_ego(1, 3);
  }
  // False when it falls outside the ego grid.
  bool Map(int x, int y, int s, int64_t* cell, int* sub) const {
    constexpr int kS = bev::kSub;
    const int hh = grid_.height(), ww = grid_.width();
    const double px = grid_.x_min + (x * kS + s % kS + 0.5) * sub_;
    const double py = grid_.y_min + (y * kS + s / kS + 0.5) * sub_;
    const double ex = r00_ * px + r01_ * py + tx_, ey = r10_ * px + r11_ * py + ty_;
    const int sx = static_cast<int>(std::floor((ex - grid_.x_min) / sub_));
    const int sy = static_cast<int>(std::floor((ey - grid_.y_min) / sub_));
    if (sx < 0 || sy < 0 || sx >= ww * kS || sy >= hh * kS) return false;
    *cell = int64_t{sy / kS} * ww + sx / kS;
    *sub = (sy % kS) * kS + sx % kS;
    return true;
  }

 private:
  const core::BevGrid& grid_;
  const float sub_;
  double r00_, r01_, r10_, r11_, tx_, ty_;
};

}  // namespace

void RegridSubcells(core::ConstTensorView nb, const Eigen::Matrix4d& ego_pose,
                    const Eigen::Matrix4d& neighbour_pose, const core::BevGrid& grid,
                    core::Tensor* warped) {
  FADELINK_CHECK(nb.channels() >= bev::kGeometric && warped->shape() == nb.shape(),
                 "RegridSubcells needs two BevEncoder maps of one shape");
  const int hh = nb.height(), ww = nb.width();
  const int64_t cells = int64_t{hh} * ww;
  float* out = warped->data();
  std::fill(out, out + int64_t{bev::kLogCount} * cells, 0.0f);  // channels 0..47
  const SubcellMapper mapper(ego_pose, neighbour_pose, grid);
  const float* in = nb.data();
  for (int y = 0; y < hh; ++y)
    for (int x = 0; x < ww; ++x) {
      const int64_t c = int64_t{y} * ww + x;
      if (in[bev::kSeen * cells + c] <= 0.0f) continue;  // nothing sent or seen here
      for (int s = 0; s < bev::kSub * bev::kSub; ++s) {
        const float occ = in[(bev::kOccupancy + s) * cells + c];
        const float ground = in[(bev::kSubGround + s) * cells + c];
        int64_t tc;
        int ts;
        if ((occ <= 0.5f && ground <= 0.5f) || !mapper.Map(x, y, s, &tc, &ts)) continue;
        if (occ > 0.5f) {
          out[(bev::kOccupancy + ts) * cells + tc] = 1.0f;
          float& h = out[(bev::kSubHeight + ts) * cells + tc];
          h = std::max(h, in[(bev::kSubHeight + s) * cells + c]);
        }
        if (ground > 0.5f) out[(bev::kSubGround + ts) * cells + tc] = 1.0f;
      }
    }
}

void SparseNeighbourWarp::Run(const core::SparseMapView& nb, const Eigen::Matrix4d& ego_pose,
                              const Eigen::Matrix4d& neighbour_pose, const core::BevGrid& grid,
                              bool regrid, core::SparseMap* out) {
  std::array<float, 16> m;
  PoseToRowMajor(EgoToNeighbour(ego_pose, neighbour_pose), m.data());
  core::WarpAffineSparse(nb, m, grid.cell_size(), regrid ? &bilinear_ : out);
  if (!regrid) return;
  FADELINK_CHECK(nb.channels >= bev::kGeometric, "re-gridding needs the BevEncoder's channels");
  // 1. The sub-cells that move (as RegridSubcells).
  const SubcellMapper mapper(ego_pose, neighbour_pose, grid);
  moved_.clear();
  for (int64_t i = 0; i < nb.size(); ++i) {
    const float* row = nb.row(i);
    if (row[bev::kSeen] <= 0.0f) continue;
    const int x = nb.cells[i] % nb.width, y = nb.cells[i] / nb.width;
    for (int s = 0; s < bev::kSub * bev::kSub; ++s) {
      const bool occ = row[bev::kOccupancy + s] > 0.5f, ground = row[bev::kSubGround + s] > 0.5f;
      int64_t tc;
      int ts;
      if ((occ || ground) && mapper.Map(x, y, s, &tc, &ts))
        moved_.push_back({static_cast<int32_t>(tc), ts, row[bev::kSubHeight + s], occ, ground});
    }
  }
  // 2. Output cells: the bilinear footprint plus the cells only re-gridding reaches, in order.
  slot_.assign(static_cast<size_t>(nb.height) * nb.width, -1);
  for (int64_t i = 0; i < bilinear_.size(); ++i) slot_[bilinear_.cells()[i]] = 0;
  extra_.clear();
  for (const Moved& mv : moved_)
    if (slot_[mv.cell] < 0) {
      slot_[mv.cell] = 0;
      extra_.push_back(mv.cell);
    }
  std::sort(extra_.begin(), extra_.end());
  // 3. Merge; channels 0..47 come from the re-gridding only (as RegridSubcells overwrites them).
  const int ch = nb.channels;
  out->Reset(ch, nb.height, nb.width);
  const std::span<const int32_t> warped_cells = bilinear_.cells();
  size_t a = 0, b = 0;
  while (a < warped_cells.size() || b < extra_.size()) {
    const bool from_warp = b == extra_.size() || (a < warped_cells.size() && warped_cells[a] < extra_[b]);
    const int32_t cell = from_warp ? warped_cells[a] : extra_[b];
    float* row = out->Append(cell, from_warp ? bilinear_.mask()[a] : 0.0f);
    std::fill(row, row + bev::kLogCount, 0.0f);
    if (from_warp) {
      std::copy(bilinear_.row(a) + bev::kLogCount, bilinear_.row(a) + ch, row + bev::kLogCount);
      ++a;
    } else {
      std::fill(row + bev::kLogCount, row + ch, 0.0f);
      ++b;
    }
    slot_[cell] = static_cast<int32_t>(out->size() - 1);
  }
  // 4. Write the moved sub-cells.
  for (const Moved& mv : moved_) {
    float* row = out->mutable_row(slot_[mv.cell]);
    if (mv.occupied) {
      row[bev::kOccupancy + mv.sub] = 1.0f;
      row[bev::kSubHeight + mv.sub] = std::max(row[bev::kSubHeight + mv.sub], mv.height);
    }
    if (mv.ground) row[bev::kSubGround + mv.sub] = 1.0f;
  }
}

namespace {

// One agent's pipeline. Every frame runs the stages in order:
//   Sense    LiDAR + BEV encode (or the user's maps)
//   Share    encode what this agent shares and publish it          <- shared content produced
//   Targets  ground truth for the evaluation
//   Receive  wait until the deadline, take the neighbours' frame-f messages
//   Consume  decode + warp each neighbour's content into the ego frame  <- shared content consumed
//   Fuse     max or FAF fusion of the ego map and what was consumed
//   Detect   fused and alone
//   Evaluate AP fused and alone
//   Report   images of chosen frames, the status line
// Sharing modes other than intermediate features (boxes, points) plug into Share and Consume
// (and, for points, Sense): the stages between them stay as they are.
class AgentPipeline {
 public:
  static StatusOr<std::unique_ptr<AgentPipeline>> Create(const AgentConfig& config);
  Status Run(std::FILE* status_out, const std::atomic<bool>* stop);

 private:
  explicit AgentPipeline(const AgentConfig& config, Scene scene, BevEncoder encoder,
                         HeuristicDetector detector)
      : config_(config),
        where_("agent " + std::to_string(config.agent_id) + ": "),
        grid_(config.bev.grid),
        scene_(std::move(scene)),
        encoder_(std::move(encoder)),
        detector_(std::move(detector)),
        lidar_(config.lidar),
        visibility_(VisibilityLidar(config.lidar)),
        clock_(config.clock_offset_ns),
        inbox_(static_cast<int64_t>(config.deadline_ms * 1e6),
               static_cast<int64_t>(config.stamp_tolerance_ms * 1e6)) {}

  // The other agents' sensors re-cast for visibility only: no noise, half the resolution.
  static LidarOptions VisibilityLidar(LidarOptions o) {
    o.range_noise = 0;
    o.azimuth_step_deg *= 2;
    return o;
  }

  // Set-up, in Create's order.
  Status LoadModels();
  Status CreateCodec();
  Status StartTransport();

  // Stages (see the class comment).
  void WaitForFrameStart();
  Status Sense();
  Status Share();
  void Targets();
  void Receive();
  void Consume();
  Status Fuse();
  Status Detect();
  void Evaluate();
  Status Report(std::FILE* status_out);
  Status WriteSummary(std::FILE* status_out);

  // Intermediate features: the codec message of this agent's map, and a received one decoded
  // and warped into the ego frame (false: rejected).
  Status EncodeFeatures(std::vector<uint8_t>* message, codec::EncodeStats* stats);
  bool ConsumeFeatures(uint32_t sender, const Inbound& in);
  // The heuristic detector and the images read channels 0..63 only (bev_encoder.h), so without
  // learned fusion or head the fused map keeps just those: the same detections for a quarter of
  // the fusion's memory traffic.
  bool GeometryOnly() const { return !models_.faf && !models_.head && !source_; }
  // Late / early fusion (sharing.h): this agent's boxes or points as a codec payload sized to
  // the share, one received payload moved into the ego frame (false: rejected), and the
  // fusion of what arrived.
  Status EncodeShared(std::vector<uint8_t>* message);
  bool ConsumeShared(const Inbound& in);
  Status FuseShared();

  const AgentConfig config_;
  const std::string where_;
  const core::BevGrid grid_;
  Scene scene_;
  BevEncoder encoder_;
  HeuristicDetector detector_;
  Lidar lidar_;
  VisibilityCounter visibility_;
  std::unique_ptr<core::SafetensorsFile> compressor_file_;
  std::unique_ptr<core::ChannelCompressor> compressor_;
  Models models_;
  std::optional<FeatureSource> source_;
  codec::EncoderOptions enc_options_;
  std::unique_ptr<codec::Encoder> codec_encoder_;
  std::optional<codec::Decoder> decoder_;
  // Late / early fusion: codec contexts, and this frame's neighbour boxes and merged cloud in
  // the ego frame.
  codec::PointCloudEncoder points_encoder_;
  codec::PointCloudDecoder points_decoder_;
  codec::ObjectListMessage objects_in_;
  std::vector<codec::ObjectClass> classes_;
  std::vector<float> xyz_, xyz_in_;
  std::vector<core::Box3d> shared_boxes_;
  core::Tensor demand_;  // CoSDH's predicted receiver demand
  PointCloud merged_cloud_;
  BevFrame merged_bev_;
  // The frame schedule and the stamps sent use this agent's (possibly offset) clock; the
  // participant keeps the system clock: the link model simulates the radio in true time.
  const OffsetClock clock_;
  Inbox inbox_;
  std::atomic<uint64_t> decode_rejects_{0};
  std::unique_ptr<transport::Participant> participant_;
  int64_t period_ns_ = 0, start_ns_ = 0;

  // The current frame.
  int frame_ = 0;
  int64_t frame_start_ns_ = 0;
  int64_t stamp_ns_ = 0;  // when this frame's sharing started (the e2e latency origin)
  const AgentState* ego_ = nullptr;
  Eigen::Matrix4d ego_pose_ = Eigen::Matrix4d::Identity();
  PointCloud cloud_;
  std::vector<Obstacle> obstacles_;
  BevFrame bev_;
  std::vector<uint8_t> message_;
  bool shared_ok_ = false;
  codec::EncodeStats estats_;
  size_t in_range_ = 0;
  std::map<uint32_t, Inbound> received_;
  // What the neighbours contributed this frame, in the ego frame: features and sent-cell masks.
  codec::SparseMessage decoded_;
  SparseNeighbourWarp warper_;
  std::vector<core::SparseMap> contributions_;  // one per fused neighbour (senders_)
  std::vector<float> narrowed_;                 // a message's rows cut to channels 0..63
  core::Tensor scattered_, scattered_mask_;     // images only
  std::vector<uint32_t> senders_;
  std::vector<double> fused_latency_ms_;  // stamp -> delivery of each fused message (soak percentiles)
  core::Tensor fused_;
  std::vector<core::Box3d> boxes_fused_, boxes_alone_, gt_;
  std::vector<int> hits_, own_hits_, gt_ids_;  // LiDAR hits per vehicle id: all agents', the ego's
  std::vector<uint8_t> unseen_;                // per target: the ego's own LiDAR misses it

  // The run.
  // Score bins keep the run's AP in fixed memory (an agent may run for hours; the exact
  // evaluator keeps 7 B per detection): bins 6e-5 wide, 256 KB per evaluator.
  static constexpr int kApScoreBins = 1 << 14;
  model::ApEvaluator ap_fused_{{0.3, 0.5, 0.7}, kApScoreBins}, ap_alone_{{0.3, 0.5, 0.7}, kApScoreBins};
  Timings t_;
  std::map<uint32_t, int> last_frame_from_;  // neighbour -> last frame fused from it
  std::map<uint32_t, uint64_t> fused_from_;  // neighbour -> frames fused
  uint64_t publish_failures_ = 0, encode_failures_ = 0, frames_behind_ = 0;
  double bytes_sent_ = 0;
  int frames_done_ = 0;
};

}  // namespace

bool NeedsBevContext(const AgentConfig& config) {
  const bool bev16 = config.compressor_path.empty() || config.compressor_path == kBuiltinCompressor;
  const bool cbp = config.share == ShareMode::kIntermediate && config.policy == codec::Policy::kCbp;
  return !config.weights_path.empty() || !config.features_dir.empty() || !bev16 || cbp;
}

namespace {

StatusOr<std::unique_ptr<AgentPipeline>> AgentPipeline::Create(const AgentConfig& config) {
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
  BevEncoderOptions bev = config.bev;
  bev.context = bev.context && NeedsBevContext(config);
  FADELINK_ASSIGN_OR_RETURN(BevEncoder encoder, BevEncoder::Create(bev));
  FADELINK_ASSIGN_OR_RETURN(HeuristicDetector detector, HeuristicDetector::Create(config.bev.grid));
  std::unique_ptr<AgentPipeline> p(
      new AgentPipeline(config, std::move(scene), std::move(encoder), std::move(detector)));
  FADELINK_RETURN_IF_ERROR(p->LoadModels());
  FADELINK_RETURN_IF_ERROR(p->CreateCodec());
  FADELINK_RETURN_IF_ERROR(p->StartTransport());
  return p;
}

Status AgentPipeline::LoadModels() {
  if (!config_.weights_path.empty()) {
    FADELINK_ASSIGN_OR_RETURN(models_.file, core::SafetensorsFile::Open(config_.weights_path));
    if (HasPrefix(*models_.file, "confidence.")) {
      FADELINK_ASSIGN_OR_RETURN(model::ConfidenceGenerator gen,
                                model::ConfidenceGenerator::Load(*models_.file, "confidence."));
      models_.confidence.emplace(gen);
      FADELINK_RETURN_IF_ERROR(encoder_.SetConfidenceGenerator(std::move(gen)));
    }
    if (HasPrefix(*models_.file, "faf.")) {
      FADELINK_ASSIGN_OR_RETURN(model::Faf faf, model::Faf::Load(*models_.file, "faf."));
      models_.faf.emplace(std::move(faf));
    }
    if (HasPrefix(*models_.file, "head.")) {
      FADELINK_ASSIGN_OR_RETURN(model::DetectionHead head,
                                model::DetectionHead::Load(*models_.file, "head.", grid_));
      models_.head.emplace(std::move(head));
    }
  }
  if (!config_.features_dir.empty()) {
    FADELINK_ASSIGN_OR_RETURN(FeatureSource fs,
                              FeatureSource::Open(config_.features_dir, config_.agent_id, grid_));
    source_.emplace(std::move(fs));
  }
  return OkStatus();
}

Status AgentPipeline::CreateCodec() {
  const std::string& name = config_.compressor_path;
  if (name == kBuiltinCompressor || (name.empty() && !source_)) {
    if (source_)
      return Status(StatusCode::kInvalidArgument,
                    where_ + "--compressor bev16 needs the built-in BEV, not --features maps");
    compressor_ = std::make_unique<BevHeightCompressor>(encoder_.channels());
  } else if (!name.empty() && name != kNoCompressor) {
    FADELINK_ASSIGN_OR_RETURN(compressor_file_, core::SafetensorsFile::Open(name));
    FADELINK_ASSIGN_OR_RETURN(compressor_, model::LoadCompressor(*compressor_file_, "compressor."));
  }
  enc_options_.policy = config_.policy;
  enc_options_.ratio = config_.ratio;
  enc_options_.quant = config_.quant;
  enc_options_.zstd_level = config_.zstd_level;
  enc_options_.compressor = compressor_.get();
  FADELINK_ASSIGN_OR_RETURN(codec_encoder_, codec::Encoder::Create(enc_options_));
  codec::DecoderOptions dec_options;
  dec_options.compressor = compressor_.get();
  decoder_.emplace(dec_options);
  return OkStatus();
}

Status AgentPipeline::StartTransport() {
  transport::ParticipantConfig pc;
  pc.agent_id = static_cast<uint32_t>(config_.agent_id);
  pc.domain_id = config_.domain_id;
  pc.link.rate_bps = config_.rate_bps;
  pc.link.range_m = config_.range_m;
  pc.link.seed = config_.scene.seed;
  pc.apply_link_model = config_.link_model;
  pc.budget.frame_rate_hz = config_.scene.rate_hz;
  pc.validator = [](const transport::BevHeader& h, std::span<const uint8_t> payload) -> Status {
    return ValidateSharedPayload(h.sender, h.sequence, payload);  // BEV, boxes or points
  };
  pc.on_message = [this](const transport::ReceivedBev& m) {
    if (!m.verdict.delivered) return;
    Inbound in;
    in.payload.assign(m.payload.begin(), m.payload.end());
    in.stamp_ns = m.header.stamp_ns;
    in.delivered_ns = m.delivered_ns;
    inbox_.Put(m.header.sender, m.header.sequence, std::move(in), clock_.NowNs());
  };
  pc.network.shared_memory = false;
  const AgentState& me = scene_.frame().agents[config_.agent_id];
  if (!config_.security_dir.empty()) {
    const bool is_rsu = me.kind == AgentKind::kRoadsideUnit;
    pc.security = transport::SecurityConfig::FromAgentDir(
        config_.security_dir +
        (is_rsu ? "/rsu_1" : "/vehicle_" + std::to_string(config_.agent_id + 1)));
    // The RSU role may publish BEV but not read it: it shares and evaluates alone.
    pc.subscribe_bev = !is_rsu;
  }
  auto participant = transport::Participant::Create(pc);
  if (!participant.ok()) return participant.status().WithContext(where_ + "starting DDS");
  participant_ = std::move(participant).value();
  participant_->SetPose(ToTransportPose(me.reported_pose));
  period_ns_ = static_cast<int64_t>(1e9 / config_.scene.rate_hz);
  start_ns_ = config_.start_ns > 0 ? config_.start_ns : clock_.NowNs() + 1'000'000'000;
  return OkStatus();
}

Status AgentPipeline::Run(std::FILE* status_out, const std::atomic<bool>* stop) {
  if (config_.expected_agents > 1)
    participant_->WaitForNeighbours(
        config_.expected_agents - 1,
        std::max<int64_t>(0, std::min<int64_t>(start_ns_ + config_.first_frame * period_ns_ - clock_.NowNs(),
                                               5'000'000'000)));
  if (!config_.output_dir.empty()) {
    std::error_code ec;
    std::filesystem::create_directories(config_.output_dir, ec);
  }
  // A restarted agent rejoins the running schedule at first_frame.
  const double process_cpu0 = ProcessCpuMs();
  for (frame_ = config_.first_frame; frame_ < config_.frames; ++frame_) {
    if (stop && stop->load()) break;
    WaitForFrameStart();
    const auto busy0 = SteadyClock::now();
    double cpu0 = ThreadCpuMs();
    FADELINK_RETURN_IF_ERROR(Sense());
    FADELINK_RETURN_IF_ERROR(Share());
    Targets();
    t_.frame += MsSince(busy0);
    t_.busy_cpu += ThreadCpuMs() - cpu0;
    Receive();  // waits: not busy time
    const auto busy1 = SteadyClock::now();
    cpu0 = ThreadCpuMs();
    Consume();
    FADELINK_RETURN_IF_ERROR(Fuse());
    FADELINK_RETURN_IF_ERROR(Detect());
    Evaluate();
    t_.frame += MsSince(busy1);
    t_.busy_cpu += ThreadCpuMs() - cpu0;
    t_.process_cpu = ProcessCpuMs() - process_cpu0;
    ++t_.frames;
    ++frames_done_;
    FADELINK_RETURN_IF_ERROR(Report(status_out));
  }
  participant_->Drain(200'000'000);
  return WriteSummary(status_out);
}

void AgentPipeline::WaitForFrameStart() {
  frame_start_ns_ = start_ns_ + frame_ * period_ns_;
  const int64_t now = clock_.NowNs();
  if (now < frame_start_ns_) {
    std::this_thread::sleep_for(std::chrono::nanoseconds(frame_start_ns_ - now));
  } else if (now > frame_start_ns_ + period_ns_) {
    ++frames_behind_;
  }
  scene_.AdvanceTo(frame_);
  ego_ = &scene_.frame().agents[config_.agent_id];
  ego_pose_ = ego_->reported_pose;
  participant_->SetPose(ToTransportPose(ego_pose_));
}

Status AgentPipeline::Sense() {
  auto t0 = SteadyClock::now();
  if (source_) {
    bool has_confidence = false;
    FADELINK_RETURN_IF_ERROR(source_->Load(frame_, &bev_, &ego_pose_, &has_confidence));
    if (!has_confidence) {
      if (models_.confidence) {
        FADELINK_RETURN_IF_ERROR(models_.confidence->Run(bev_.features, &bev_.confidence));
      } else {
        NormConfidence(bev_.features, &bev_.confidence);
      }
    }
    participant_->SetPose(ToTransportPose(ego_pose_));
    t_.bev += MsSince(t0);
    return OkStatus();
  }
  CollectObstacles(scene_, ego_->vehicle_id, &obstacles_);
  lidar_.Scan(ego_->world_from_sensor, obstacles_,
              internal::MixSeed(config_.scene.seed, frame_, config_.agent_id), &cloud_);
  t_.lidar += MsSince(t0);
  t0 = SteadyClock::now();
  FADELINK_RETURN_IF_ERROR(encoder_.Encode(cloud_, ego_->sensor_height, &bev_));
  t_.bev += MsSince(t0);
  return OkStatus();
}

Status AgentPipeline::Share() {
  auto t0 = SteadyClock::now();
  stamp_ns_ = clock_.NowNs();
  const Status encoded = config_.share == ShareMode::kIntermediate ? EncodeFeatures(&message_, &estats_)
                                                                  : EncodeShared(&message_);
  shared_ok_ = encoded.ok();
  t_.encode += MsSince(t0);
  t0 = SteadyClock::now();
  if (shared_ok_) {
    transport::BevHeader header;
    header.stamp_ns = stamp_ns_;
    header.sequence = static_cast<uint32_t>(frame_);
    header.pose = ToTransportPose(ego_pose_);
    header.grid = grid_;
    header.codec.format_version = codec::kFormatVersion;
    header.codec.channels = static_cast<uint16_t>(bev_.features.channels());
    header.codec.compressed_channels =
        static_cast<uint16_t>(compressor_ ? compressor_->out_channels() : bev_.features.channels());
    header.codec.dtype = static_cast<uint8_t>(config_.quant);
    header.codec.policy = static_cast<uint8_t>(config_.policy);
    header.codec.k = static_cast<uint32_t>(estats_.k);
    if (config_.share != ShareMode::kIntermediate)  // boxes or points: version 1 + a marker
      header.codec = {1, 0, 0, 0,
                      config_.share == ShareMode::kLate ? codec::kPolicyMarkerObjectList
                                                        : codec::kPolicyMarkerPointCloud,
                      static_cast<uint32_t>(estats_.k)};
    if (participant_->Publish(header, message_).ok()) {
      bytes_sent_ += message_.size();
    } else {
      ++publish_failures_;
    }
  } else {
    ++encode_failures_;
  }
  t_.publish += MsSince(t0);
  return OkStatus();
}

Status AgentPipeline::EncodeFeatures(std::vector<uint8_t>* message, codec::EncodeStats* stats) {
  const uint64_t budget = participant_->CodecByteBudget();
  if (budget == 0) return Status(StatusCode::kResourceExhausted, "no share");
  if (enc_options_.byte_budget != budget) {
    enc_options_.byte_budget = budget;
    FADELINK_RETURN_IF_ERROR(codec_encoder_->SetOptions(enc_options_));
  }
  codec::MessageMeta meta;
  meta.sender = static_cast<uint32_t>(config_.agent_id);
  meta.sequence = static_cast<uint32_t>(frame_);
  meta.stamp_ns = stamp_ns_;
  PoseToRowMajor(ego_pose_, meta.pose.data());
  meta.grid = grid_;
  codec::EncodeInput input;
  input.features = bev_.features;
  input.confidence = bev_.confidence;
  input.density = bev_.density;
  if (config_.policy == codec::Policy::kCosdh) {
    // Broadcast CoSDH: the receivers' demand predicted from this map (sharing.h).
    std::vector<Eigen::Vector2d> receivers;
    const Eigen::Matrix4d sensor_from_world = ego_pose_.inverse();
    for (const auto& n : participant_->Neighbours()) {
      if (!n.in_range) continue;
      const Eigen::Vector4d p = sensor_from_world * Eigen::Vector4d(n.pose.x, n.pose.y, n.pose.z, 1.0);
      receivers.emplace_back(p.x(), p.y());
    }
    PredictDemand(bev_.features, receivers, grid_, kCosdhDemandRange, &demand_);
    input.receiver_density = demand_;
  }
  return codec_encoder_->Encode(input, meta, message, stats);
}

// Ground truth: what any connected agent's LiDAR hits this frame.
void AgentPipeline::Targets() {
  const auto t0 = SteadyClock::now();
  gt_.clear();
  if (!source_) {
    hits_.assign(scene_.frame().vehicles.size() + 64, 0);
    CountVehicleHits(cloud_, &hits_);
    own_hits_ = hits_;
    visibility_.AddOtherAgents(scene_, *ego_, grid_, config_.gt_min_points, &hits_);
    GroundTruthInSensorFrame(scene_.frame(), *ego_, grid_, hits_, config_.gt_min_points, &gt_, &gt_ids_);
    // Targets the ego's own LiDAR does not see (occluded or beyond it): only a neighbour can
    // give them; their recall is what cooperation adds.
    unseen_.clear();
    for (int id : gt_ids_) {
      const int own = static_cast<size_t>(id) < own_hits_.size() ? own_hits_[id] : 0;
      unseen_.push_back(own < config_.gt_min_points ? 1 : 0);
    }
  }
  t_.ground_truth += MsSince(t0);
}

// Until the deadline, or until every neighbour in range has sent.
void AgentPipeline::Receive() {
  in_range_ = 0;
  for (const auto& n : participant_->Neighbours()) in_range_ += n.in_range;
  inbox_.WaitFor(frame_, in_range_,
                 frame_start_ns_ + static_cast<int64_t>(config_.deadline_ms * 1e6), clock_);
  received_ = inbox_.Take(frame_);
}

void AgentPipeline::Consume() {
  const auto t0 = SteadyClock::now();
  if (contributions_.size() < received_.size()) contributions_.resize(received_.size());
  senders_.clear();
  fused_latency_ms_.clear();
  shared_boxes_.clear();
  if (config_.share == ShareMode::kEarly) merged_cloud_ = cloud_;
  for (const auto& [sender, in] : received_) {
    if (!(config_.share == ShareMode::kIntermediate ? ConsumeFeatures(sender, in) : ConsumeShared(in))) {
      decode_rejects_.fetch_add(1);
      continue;
    }
    senders_.push_back(sender);
    fused_latency_ms_.push_back(static_cast<double>(in.delivered_ns - in.stamp_ns) / 1e6);
    last_frame_from_[sender] = frame_;
    ++fused_from_[sender];
  }
  t_.decode_warp += MsSince(t0);
}

bool AgentPipeline::ConsumeFeatures(uint32_t, const Inbound& in) {
  // Sparse all the way: the sent cells are decoded, warped and fused without a dense plane.
  if (!decoder_->DecodeSparse(in.payload, &decoded_, codec::Channels::kExpanded).ok()) return false;
  if (decoded_.map().shape() != bev_.features.shape()) return false;
  const Eigen::Matrix4d neighbour_pose = PoseFromRowMajor(decoded_.header.meta.pose.data());
  core::SparseMapView map = decoded_.map();
  if (GeometryOnly()) {  // only channels 0..63 are read after fusion: warp and fuse just those
    narrowed_.resize(decoded_.cells.size() * bev::kGeometric);
    for (size_t i = 0; i < decoded_.cells.size(); ++i)
      std::copy_n(map.row(static_cast<int64_t>(i)), bev::kGeometric, narrowed_.data() + i * bev::kGeometric);
    map.channels = bev::kGeometric;
    map.values = narrowed_.data();
  }
  warper_.Run(map, ego_pose_, neighbour_pose, grid_, /*regrid=*/!source_,
              &contributions_[senders_.size()]);
  return true;
}

Status AgentPipeline::EncodeShared(std::vector<uint8_t>* message) {
  const uint64_t budget = participant_->CodecByteBudget();
  if (budget == 0) return Status(StatusCode::kResourceExhausted, "no share");
  codec::SenderMeta meta;
  meta.sender = static_cast<uint32_t>(config_.agent_id);
  meta.sequence = static_cast<uint32_t>(frame_);
  meta.stamp_ns = stamp_ns_;
  PoseToRowMajor(ego_pose_, meta.pose.data());
  estats_ = {};
  if (config_.share == ShareMode::kLate) {
    if (models_.head) {
      FADELINK_RETURN_IF_ERROR(models_.head->Detect(bev_.features, &boxes_alone_));
    } else if (!source_) {
      FADELINK_RETURN_IF_ERROR(detector_.Detect(bev_.features, ego_->sensor_height, &boxes_alone_));
    } else {
      boxes_alone_.clear();
    }
    classes_.resize(boxes_alone_.size());
    for (size_t i = 0; i < boxes_alone_.size(); ++i) classes_[i] = ClassFromLength(boxes_alone_[i].l);
    codec::ObjectListOptions o;
    o.byte_budget = budget;
    codec::ObjectListStats st;
    FADELINK_RETURN_IF_ERROR(codec::EncodeObjectList(boxes_alone_, classes_, meta, o, message, &st));
    estats_.k = static_cast<int64_t>(st.sent);
  } else {
    if (source_)
      return Status(StatusCode::kFailedPrecondition, "early fusion needs the built-in LiDAR");
    CloudToXyz(cloud_, &xyz_);
    codec::PointCloudOptions o;
    o.byte_budget = budget;
    o.zstd_level = config_.zstd_level;
    o.priority_z = AboveGroundZ(ego_->sensor_height);
    codec::PointCloudStats st;
    FADELINK_RETURN_IF_ERROR(points_encoder_.Encode(xyz_, meta, o, message, &st));
    estats_.k = static_cast<int64_t>(st.sent);
  }
  estats_.total_bytes = message->size();
  return OkStatus();
}

bool AgentPipeline::ConsumeShared(const Inbound& in) {
  if (config_.share == ShareMode::kLate) {
    if (!codec::DecodeObjectList(in.payload, &objects_in_).ok()) return false;
    AppendBoxesInEgo(objects_in_.boxes, ego_pose_, PoseFromRowMajor(objects_in_.meta.pose.data()),
                     grid_, &shared_boxes_);
    return true;
  }
  codec::PointCloudHeader h;
  if (!points_decoder_.Decode(in.payload, &h, &xyz_in_).ok()) return false;
  AppendPointsInEgo(xyz_in_, ego_pose_, PoseFromRowMajor(h.meta.pose.data()), &merged_cloud_);
  return true;
}

// Early: the ego's BevEncoder on its scan plus the neighbours' points. Late: features are not
// fused (boxes are, in Detect); the fused map is the ego's own for the images.
Status AgentPipeline::FuseShared() {
  if (config_.share == ShareMode::kEarly) {
    FADELINK_RETURN_IF_ERROR(encoder_.Encode(merged_cloud_, ego_->sensor_height, &merged_bev_));
    std::swap(fused_, merged_bev_.features);  // both keep their storage across frames
    return OkStatus();
  }
  return model::MaxFusion(bev_.features, std::span<const core::ConstTensorView>(), &fused_);
}

Status AgentPipeline::Fuse() {
  const auto t0 = SteadyClock::now();
  if (config_.share != ShareMode::kIntermediate) {
    FADELINK_RETURN_IF_ERROR(FuseShared());
    t_.fuse += MsSince(t0);
    return OkStatus();
  }
  std::vector<core::SparseMapView> shared;
  for (size_t i = 0; i < senders_.size(); ++i) shared.push_back(contributions_[i]);
  if (models_.faf) {
    FADELINK_RETURN_IF_ERROR(models_.faf->Fuse(bev_.features, shared, &fused_));
  } else if (GeometryOnly()) {
    const core::ConstTensorView geometry(bev_.features.data(),
                                         {bev::kGeometric, grid_.height(), grid_.width()});
    FADELINK_RETURN_IF_ERROR(model::MaxFusion(geometry, shared, &fused_));
  } else {
    FADELINK_RETURN_IF_ERROR(model::MaxFusion(bev_.features, shared, &fused_));
  }
  t_.fuse += MsSince(t0);
  return OkStatus();
}

Status AgentPipeline::Detect() {
  const auto t0 = SteadyClock::now();
  if (config_.share == ShareMode::kLate) {
    // Own boxes were detected when they were shared: fused = own + neighbours' after NMS.
    shared_boxes_.insert(shared_boxes_.end(), boxes_alone_.begin(), boxes_alone_.end());
    MergeBoxes(shared_boxes_, 0.15, &boxes_fused_);
    t_.detect += MsSince(t0);
    return OkStatus();
  }
  if (models_.head) {
    FADELINK_RETURN_IF_ERROR(models_.head->Detect(fused_, &boxes_fused_));
    FADELINK_RETURN_IF_ERROR(models_.head->Detect(bev_.features, &boxes_alone_));
  } else if (!source_) {
    FADELINK_RETURN_IF_ERROR(detector_.Detect(fused_, ego_->sensor_height, &boxes_fused_));
    FADELINK_RETURN_IF_ERROR(detector_.Detect(bev_.features, ego_->sensor_height, &boxes_alone_));
  }
  t_.detect += MsSince(t0);
  return OkStatus();
}

// User maps (--features) have no ground truth: nothing is evaluated.
void AgentPipeline::Evaluate() {
  if (source_) return;
  ap_fused_.AddFrame(boxes_fused_, gt_, unseen_);
  ap_alone_.AddFrame(boxes_alone_, gt_, unseen_);
}

Status AgentPipeline::Report(std::FILE* status_out) {
  const bool image = std::find(config_.image_frames.begin(), config_.image_frames.end(), frame_) !=
                     config_.image_frames.end();
  if (image && !config_.output_dir.empty() && !source_) {
    static constexpr uint8_t kColours[6][3] = {{255, 80, 80}, {80, 200, 255}, {255, 180, 40},
                                               {200, 80, 255}, {80, 255, 120}, {255, 255, 255}};
    static constexpr uint8_t kGreen[3] = {0, 255, 0}, kRed[3] = {255, 40, 40};
    std::vector<RgbImage> panels(4);
    RenderBev(bev_.features, &panels[0]);
    RenderBev(fused_, &panels[1]);
    RenderBev(bev_.features, &panels[2]);
    for (size_t i = 0; config_.share == ShareMode::kIntermediate && i < senders_.size(); ++i) {
      core::ScatterSparse(contributions_[i], &scattered_, &scattered_mask_);
      TintCells(scattered_mask_, kColours[senders_[i] % 6], 0.6f, &panels[2]);
    }
    RenderBev(fused_, &panels[3]);
    DrawBoxes(grid_, gt_, kGreen, &panels[3]);
    DrawBoxes(grid_, boxes_fused_, kRed, &panels[3]);
    RgbImage composite;
    StackVertically(panels, 6, &composite);
    const std::string path = config_.output_dir + "/agent_" + std::to_string(config_.agent_id) +
                             "_frame_" + std::to_string(frame_) + ".png";
    FADELINK_RETURN_IF_ERROR(WritePng(path, composite));
  }
  if (!status_out) return OkStatus();
  const transport::AgentStats st = participant_->Stats();
  const transport::LinkStats total = st.Total();
  Json line = {{"type", "frame"},
               {"agent", config_.agent_id},
               {"frame", frame_},
               {"sent_mbps", st.sent_on_air_mbps},
               {"share_mbps", st.share_mbps},
               {"bytes", shared_ok_ ? message_.size() : 0},
               {"k", shared_ok_ ? estats_.k : 0},
               {"latency_p50_ms", total.latency.Summary().p50_ms},
               {"fused", senders_.size()},
               {"in_range", in_range_},
               {"rejected", st.malformed_rejected + decode_rejects_.load()},
               {"stale", inbox_.stale().total()},
               {"behind", frames_behind_},
               {"fused_from", senders_},
               {"fused_latency_ms", fused_latency_ms_}};
  if (frame_ % 10 == 9 || frame_ + 1 == config_.frames) {
    line["ap50"] = ap_fused_.AveragePrecision(1);
    line["ap50_alone"] = ap_alone_.AveragePrecision(1);
    line["history"] = {{"bev_unread", st.bev_history.reader_unread},
                       {"bev_unread_peak", st.bev_history.reader_unread_peak},
                       {"delivery_queue", st.delivery_queue},
                       {"delivery_queue_peak", st.delivery_queue_peak},
                       {"inbox_held", inbox_.held()}};
  }
  std::fprintf(status_out, "%s\n", line.dump().c_str());
  std::fflush(status_out);
  return OkStatus();
}

Status AgentPipeline::WriteSummary(std::FILE* status_out) {
  const transport::AgentStats st = participant_->Stats();
  const StaleCounts stale = inbox_.stale();
  Json summary = {{"type", "summary"},
                  {"agent", config_.agent_id},
                  {"kind", ego_ && ego_->kind == AgentKind::kRoadsideUnit ? "rsu" : "vehicle"},
                  {"frames", frames_done_},
                  {"frames_requested", config_.frames},
                  {"frames_behind_real_time", frames_behind_},
                  {"policy", std::string(codec::PolicyName(config_.policy))},
                  {"ratio", config_.ratio},
                  {"quant", std::string(codec::QuantName(config_.quant))},
                  {"fusion", models_.faf ? "faf" : "max"},
                  {"detector", models_.head ? "learned" : (source_ ? "none" : "heuristic")},
                  {"features", source_ ? config_.features_dir : "built-in LiDAR + BevEncoder"},
                  {"ap_fused", ApJson(ap_fused_)},
                  {"ap_alone", ApJson(ap_alone_)},
                  {"bytes_per_frame", frames_done_ ? bytes_sent_ / frames_done_ : 0.0},
                  {"clock_offset_ms", config_.clock_offset_ns / 1e6},
                  {"stale_dropped", stale.total()},
                  {"stale", StaleJson(stale)},
                  {"decode_rejected", decode_rejects_.load()},
                  {"publish_failures", publish_failures_},
                  {"encode_failures", encode_failures_},
                  {"timings", t_.ToJson()},
                  {"transport", Json::parse(transport::AgentStatsJson(st))}};
  Json neighbours = Json::object();
  for (const auto& [sender, last] : last_frame_from_)
    neighbours[std::to_string(sender)] = {{"last_frame", last}, {"frames_fused", fused_from_[sender]}};
  summary["neighbours"] = neighbours;
  summary["share"] = std::string(ShareModeName(config_.share));
  summary["channels"] = bev_.features.channels();
  summary["bev_context"] = encoder_.options().context;
  summary["coded_channels"] = compressor_ ? compressor_->out_channels() : bev_.features.channels();
  if (status_out) {
    std::fprintf(status_out, "%s\n", summary.dump().c_str());
    std::fflush(status_out);
  }
  if (!config_.output_dir.empty()) {
    const std::string path =
        config_.output_dir + "/agent_" + std::to_string(config_.agent_id) + ".json";
    std::ofstream out(path);
    out << summary.dump(2) << "\n";
    if (!out) return Status(StatusCode::kIoError, where_ + "cannot write " + path);
  }
  return OkStatus();
}

}  // namespace

Status RunAgent(const AgentConfig& config, std::FILE* status_out, const std::atomic<bool>* stop) {
  FADELINK_ASSIGN_OR_RETURN(std::unique_ptr<AgentPipeline> pipeline, AgentPipeline::Create(config));
  return pipeline->Run(status_out, stop);
}

}  // namespace fadelink::agents
