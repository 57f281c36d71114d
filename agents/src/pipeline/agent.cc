// The agent's frame loop (AgentPipeline): set-up, the stages in frame order and the status and
// summary it reports. Over 600 lines because the stages read best in one file, in the order
// they run; what differs per share mode is in the sharers (sharer.h).
#include "fadelink/agents/pipeline/agent.h"

#include <sys/resource.h>
#include <time.h>

#include <Eigen/LU>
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
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <thread>

#include "fadelink/agents/dataset/opv2v_source.h"
#include "fadelink/agents/perception/bev_compressor.h"
#include "fadelink/agents/perception/detector.h"
#include "fadelink/agents/perception/learned_perception.h"
#include "fadelink/agents/pipeline/feature_source.h"
#include "fadelink/agents/pipeline/inbox.h"
#include "fadelink/agents/render/image.h"
#include "fadelink/agents/sim/ground_truth.h"
#include "fadelink/codec/codec.h"
#include "fadelink/core/file_io.h"
#include "fadelink/core/ops.h"
#include "fadelink/core/pose.h"
#include "fadelink/core/safetensors.h"
#include "fadelink/core/sparse_map.h"
#include "fadelink/model/compressor.h"
#include "fadelink/model/confidence.h"
#include "fadelink/model/detection.h"
#include "fadelink/model/evaluation.h"
#include "fadelink/model/fusion.h"
#include "fadelink/transport/clock.h"
#include "fadelink/transport/participant.h"
#include "pipeline/sharer.h"
#include "sim/random.h"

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
  double lidar = 0, bev = 0, backbone = 0, fca = 0, encode = 0, publish = 0, decode_warp = 0,
         fuse = 0, detect = 0, ground_truth = 0, frame = 0;
  // CPU, not wall: the frame loop's busy stages, and the process (DDS threads included) over
  // the frames run; comparable on a loaded machine.
  double busy_cpu = 0, process_cpu = 0;
  int frames = 0;
  Json ToJson() const {
    const double n = std::max(1, frames);
    return {{"lidar_ms", lidar / n},
            {"bev_ms", bev / n},
            {"backbone_ms", backbone / n},  // a learned model's backbone and confidence
            {"fca_ms", fca / n},            // its FCA on a copy of the features to send
            {"encode_ms", encode / n},
            {"publish_ms", publish / n},
            {"decode_warp_ms", decode_warp / n},
            {"fuse_ms", fuse / n},
            {"detect_ms", detect / n},
            {"ground_truth_ms", ground_truth / n},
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
          {"sort", model::ApSortName(ap.sort())},
          {"score_bins", ap.score_bins()},
          // Recall of the targets the ego's own LiDAR does not see (every detection counts).
          {"unseen_targets", ap.marked_count()},
          {"unseen_recall30", ap.MarkedRecall(0)},
          {"unseen_recall50", ap.MarkedRecall(1)},
          {"unseen_recall70", ap.MarkedRecall(2)}};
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
// What is shared is a Sharer (sharer.h: features, boxes or points) that Share, Consume, Fuse and
// Detect call; the stages pass the frame's data on in one Frame.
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
  Status CreateSharer();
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
  Status WriteFrameImage();
  Status WriteSummary(std::FILE* status_out);

  // The heuristic detector and the images read channels 0..63 only (bev_encoder.h), so without
  // learned fusion or head the fused map keeps just those: the same detections for a quarter of
  // the fusion's memory traffic.
  // What the codec compresses with: the model's compressor, compressor_, or none.
  const core::ChannelCompressor* Coder() const {
    return learned_ ? learned_->model().compressor() : compressor_.get();
  }
  bool GeometryOnly() const { return !models_.faf && !models_.head && !source_ && !learned_; }

  const AgentConfig config_;
  const std::string where_;
  const core::BevGrid grid_;
  Scene scene_;
  BevEncoder encoder_;
  HeuristicDetector detector_;
  Lidar lidar_;
  VisibilityCounter visibility_;
  std::unique_ptr<core::SafetensorsFile> compressor_file_;
  std::unique_ptr<core::ChannelCompressor> compressor_;  // --compressor (not with --model)
  Models models_;
  std::unique_ptr<LearnedPerception> learned_;  // --model
  std::optional<FeatureSource> source_;
  std::optional<DatasetSource> dataset_;  // --dataset: recorded frames replace the scene
  AgentState dataset_state_;              // the replayed agent's current state
  bool frame_unread_ = false;             // this frame's files did not read: skipped
  uint64_t frames_unread_ = 0;
  std::unique_ptr<Sharer> sharer_;  // features, boxes or points (sharer.h)
  // The frame schedule and the stamps sent use this agent's (possibly offset) clock; the
  // participant keeps the system clock: the link model simulates the radio in true time.
  const OffsetClock clock_;
  Inbox inbox_;
  std::atomic<uint64_t> decode_rejects_{0};
  std::unique_ptr<transport::Participant> participant_;
  int64_t period_ns_ = 0, start_ns_ = 0;

  // The current frame: what the stages pass on, and the frame's bookkeeping.
  Frame f_;
  const AgentState* ego_ = nullptr;
  std::vector<Obstacle> obstacles_;
  std::vector<uint8_t> message_;
  bool shared_ok_ = false;
  int64_t k_ = 0;  // cells, boxes or points sent
  size_t in_range_ = 0;
  std::map<uint32_t, Inbound> received_;
  core::Tensor scattered_, scattered_mask_;  // images only
  std::vector<uint32_t> senders_;            // the neighbours fused, in sharer_'s order
  std::vector<double>
      fused_latency_ms_;  // stamp -> delivery of each fused message (soak percentiles)
  std::vector<core::Box3d> gt_;
  std::vector<int> hits_, own_hits_, gt_ids_;  // LiDAR hits per vehicle id: all agents', the ego's
  std::vector<uint8_t> unseen_;                // per target: the ego's own LiDAR misses it

  // The run.
  // Score bins keep the run's AP in fixed memory (an agent may run for hours; the exact
  // evaluator keeps 7 B per detection): bins 6e-5 wide, 256 KB per evaluator. Frame order
  // cannot use bins and keeps 1 bit per threshold and detection instead.
  static constexpr int kApScoreBins = 1 << 14;
  model::ApEvaluator ap_fused_{{0.3, 0.5, 0.7}, kApScoreBins, config_.ap_sort},
      ap_alone_{{0.3, 0.5, 0.7}, kApScoreBins, config_.ap_sort};
  Timings t_;
  std::map<uint32_t, int> last_frame_from_;  // neighbour -> last frame fused from it
  std::map<uint32_t, uint64_t> fused_from_;  // neighbour -> frames fused
  uint64_t publish_failures_ = 0, encode_failures_ = 0, frames_behind_ = 0;
  double bytes_sent_ = 0;
  int frames_done_ = 0;
};

}  // namespace

bool NeedsBevContext(const AgentConfig& config) {
  if (!config.model_dir.empty()) return false;
  const bool bev16 = config.compressor_path.empty() || config.compressor_path == kBuiltinCompressor;
  const bool cbp = config.share == ShareMode::kIntermediate && config.policy == codec::Policy::kCbp;
  return !config.weights_path.empty() || !config.features_dir.empty() || !bev16 || cbp;
}

namespace {

StatusOr<std::unique_ptr<AgentPipeline>> AgentPipeline::Create(const AgentConfig& config) {
  const std::string where = "agent " + std::to_string(config.agent_id) + ": ";
  FADELINK_ASSIGN_OR_RETURN(Scene scene, Scene::Create(config.scene));
  std::optional<DatasetSource> dataset;
  if (!config.dataset.empty()) {
    if (!config.features_dir.empty())
      return Status(StatusCode::kInvalidArgument,
                    where + "--dataset and --features exclude each other");
    auto opened = DatasetSource::Open(config.dataset, config.dataset_targets, config.agent_id);
    if (!opened.ok()) return opened.status().WithContext(where + "--dataset");
    dataset.emplace(std::move(opened).value());
  }
  // With --dataset the scenario's agents replace the scene's (DatasetSource::Open checks the id).
  if (!dataset && (config.agent_id < 0 || config.agent_id >= scene.num_agents()))
    return Status(StatusCode::kInvalidArgument,
                  where + "id outside 0.." + std::to_string(scene.num_agents() - 1));
  if (config.frames < 1) return Status(StatusCode::kInvalidArgument, where + "frames must be >= 1");
  if (config.first_frame < 0 || config.first_frame >= config.frames)
    return Status(StatusCode::kInvalidArgument,
                  where + "first frame " + std::to_string(config.first_frame) + " outside 0.." +
                      std::to_string(config.frames - 1));
  FADELINK_RETURN_IF_ERROR(config.lidar.Validate());
  // A trained model reads the BevEncoder's geometric channels and chooses the codec policy.
  AgentConfig effective = config;
  if (dataset) effective.frames = std::min(config.frames, dataset->frames());
  std::unique_ptr<LearnedPerception> learned;
  if (!config.model_dir.empty()) {
    if (!config.weights_path.empty() || !config.features_dir.empty() ||
        !config.compressor_path.empty())
      return Status(StatusCode::kInvalidArgument,
                    where +
                        "--model brings its own modules: no --weights, --features or "
                        "--compressor with it");
    auto loaded = LearnedPerception::Load(config.model_dir, config.bev.grid);
    if (!loaded.ok()) return loaded.status().WithContext(where + "--model");
    learned = std::move(loaded).value();
    // Dense stays dense (every cell of the model's features: the accuracy ceiling).
    if (config.policy != codec::Policy::kDense) effective.policy = learned->CodecPolicy();
    effective.bev.channels = bev::kGeometric;
  }
  BevEncoderOptions bev = effective.bev;
  bev.context = bev.context && NeedsBevContext(effective);
  FADELINK_ASSIGN_OR_RETURN(BevEncoder encoder, BevEncoder::Create(bev));
  FADELINK_ASSIGN_OR_RETURN(HeuristicDetector detector, HeuristicDetector::Create(config.bev.grid));
  std::unique_ptr<AgentPipeline> p(
      new AgentPipeline(effective, std::move(scene), std::move(encoder), std::move(detector)));
  p->learned_ = std::move(learned);
  if (dataset) {
    p->dataset_state_ = dataset->initial_state();
    p->dataset_.emplace(std::move(*dataset));
  }
  FADELINK_RETURN_IF_ERROR(p->LoadModels());
  FADELINK_RETURN_IF_ERROR(p->CreateSharer());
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

Status AgentPipeline::CreateSharer() {
  const std::string& name = config_.compressor_path;
  // With --model the codec runs the model's compressor (Coder()); --compressor is refused.
  if (!learned_ && (name == kBuiltinCompressor || (name.empty() && !source_))) {
    if (source_)
      return Status(StatusCode::kInvalidArgument,
                    where_ + "--compressor bev16 needs the built-in BEV, not --features maps");
    compressor_ = std::make_unique<BevHeightCompressor>(encoder_.channels());
  } else if (!learned_ && !name.empty() && name != kNoCompressor) {
    FADELINK_ASSIGN_OR_RETURN(compressor_file_, core::SafetensorsFile::Open(name));
    FADELINK_ASSIGN_OR_RETURN(compressor_, model::LoadCompressor(*compressor_file_, "compressor."));
  }
  SharerContext ctx;
  ctx.config = &config_;
  ctx.grid = grid_;
  ctx.compressor = Coder();
  ctx.faf = models_.faf ? &*models_.faf : nullptr;
  ctx.learned = learned_ ? &learned_->model() : nullptr;
  ctx.encoder = &encoder_;
  ctx.detector.learned = ctx.learned;
  ctx.detector.head = models_.head ? &*models_.head : nullptr;
  ctx.detector.heuristic = source_ || learned_ ? nullptr : &detector_;
  ctx.geometry_only = GeometryOnly();
  ctx.user_maps = source_.has_value();
  FADELINK_ASSIGN_OR_RETURN(sharer_, agents::CreateSharer(ctx));
  return OkStatus();
}

Status AgentPipeline::StartTransport() {
  transport::ParticipantConfig pc;
  pc.agent_id = static_cast<uint32_t>(config_.agent_id);
  pc.domain_id = config_.domain_id;
  pc.link.rate_bps = config_.rate_bps;
  pc.link.range_m = config_.range_m;
  pc.link.channel_access = config_.channel_access;
  pc.link.access_category = config_.access_category;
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
  const AgentState& me = dataset_ ? dataset_state_ : scene_.frame().agents[config_.agent_id];
  if (!config_.security_dir.empty()) {
    // scripts/make-security.sh's names: agent i is vehicle_<i+1>, the roadside unit rsu_1.
    std::vector<std::string> names;
    const auto name_of = [&names](bool rsu) {
      return rsu ? std::string("rsu_1") : "vehicle_" + std::to_string(names.size() + 1);
    };
    if (dataset_) {
      for (const Opv2vAgent& a : dataset_->scenario().agents()) names.push_back(name_of(a.rsu));
    } else {
      for (const AgentState& a : scene_.frame().agents)
        names.push_back(name_of(a.kind == AgentKind::kRoadsideUnit));
    }
    pc.security = transport::SecurityConfig::FromAgentDir(
        config_.security_dir + "/" + names.at(static_cast<size_t>(config_.agent_id)));
    // Each sender id only from its own certificate.
    pc.security.sender_subject = [names](uint32_t id) {
      return id < names.size() ? transport::AgentSubject(names[id]) : std::string();
    };
    // The RSU role may publish BEV but not read it: it shares and evaluates alone.
    pc.subscribe_bev = me.kind != AgentKind::kRoadsideUnit;
  }
  auto participant = transport::Participant::Create(pc);
  if (!participant.ok()) return participant.status().WithContext(where_ + "starting DDS");
  participant_ = std::move(participant).value();
  participant_->SetPose(TransportPose(me.reported_pose));
  period_ns_ = static_cast<int64_t>(1e9 / config_.scene.rate_hz);
  start_ns_ = config_.start_ns > 0 ? config_.start_ns : clock_.NowNs() + 1'000'000'000;
  return OkStatus();
}

Status AgentPipeline::Run(std::FILE* status_out, const std::atomic<bool>* stop) {
  if (config_.expected_agents > 1)
    participant_->WaitForNeighbours(
        config_.expected_agents - 1,
        std::max<int64_t>(
            0, std::min<int64_t>(start_ns_ + config_.first_frame * period_ns_ - clock_.NowNs(),
                                 5'000'000'000)));
  if (!config_.output_dir.empty()) {
    std::error_code ec;
    std::filesystem::create_directories(config_.output_dir, ec);
  }
  // A restarted agent rejoins the running schedule at first_frame.
  const double process_cpu0 = ProcessCpuMs();
  for (f_.index = config_.first_frame; f_.index < config_.frames; ++f_.index) {
    if (stop && stop->load()) break;
    WaitForFrameStart();
    const auto busy0 = SteadyClock::now();
    double cpu0 = ThreadCpuMs();
    FADELINK_RETURN_IF_ERROR(Sense());
    if (frame_unread_) {  // counted; its messages are taken so they are not held
      ++frames_unread_;
      inbox_.Take(f_.index);
      continue;
    }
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
  f_.start_ns = start_ns_ + f_.index * period_ns_;
  const int64_t now = clock_.NowNs();
  if (now < f_.start_ns) {
    std::this_thread::sleep_for(std::chrono::nanoseconds(f_.start_ns - now));
  } else if (now > f_.start_ns + period_ns_) {
    ++frames_behind_;
  }
  if (dataset_) {
    ego_ = &dataset_state_;  // Sense reads the frame's state
  } else {
    scene_.AdvanceTo(f_.index);
    ego_ = &scene_.frame().agents[config_.agent_id];
  }
  f_.ego_pose = ego_->reported_pose;
  f_.sensor_height = ego_->sensor_height;
  participant_->SetPose(TransportPose(f_.ego_pose));
}

Status AgentPipeline::Sense() {
  auto t0 = SteadyClock::now();
  if (source_) {
    bool has_confidence = false;
    FADELINK_RETURN_IF_ERROR(source_->Load(f_.index, &f_.bev, &f_.ego_pose, &has_confidence));
    if (!has_confidence) {
      if (models_.confidence) {
        FADELINK_RETURN_IF_ERROR(models_.confidence->Run(f_.bev.features, &f_.bev.confidence));
      } else {
        NormConfidence(f_.bev.features, &f_.bev.confidence);
      }
    }
    participant_->SetPose(TransportPose(f_.ego_pose));
    t_.bev += MsSince(t0);
    return OkStatus();
  }
  frame_unread_ = false;
  if (dataset_) {
    const Status read = dataset_->Load(f_.index, &dataset_state_, &f_.cloud, &gt_, &unseen_);
    if (!read.ok()) {
      std::fprintf(stderr, "%sframe %d skipped: %s\n", where_.c_str(), f_.index,
                   read.ToString().c_str());
      frame_unread_ = true;
      return OkStatus();
    }
    f_.ego_pose = dataset_state_.reported_pose;
    f_.sensor_height = dataset_state_.sensor_height;
    participant_->SetPose(TransportPose(f_.ego_pose));
  } else {
    CollectObstacles(scene_, ego_->vehicle_id, &obstacles_);
    lidar_.Scan(ego_->world_from_sensor, obstacles_,
                internal::MixSeed(config_.scene.seed, f_.index, config_.agent_id), &f_.cloud);
  }
  t_.lidar += MsSince(t0);
  t0 = SteadyClock::now();
  FADELINK_RETURN_IF_ERROR(encoder_.Encode(f_.cloud, ego_->sensor_height, &f_.bev));
  t_.bev += MsSince(t0);
  if (learned_) {
    t0 = SteadyClock::now();
    FADELINK_RETURN_IF_ERROR(learned_->Perceive(&f_.bev, &f_.geometry));
    t_.backbone += MsSince(t0);
  }
  return OkStatus();
}

Status AgentPipeline::Share() {
  auto t0 = SteadyClock::now();
  f_.stamp_ns = clock_.NowNs();
  transport::BevHeader header;
  if (learned_ && config_.share == ShareMode::kIntermediate &&
      config_.policy != codec::Policy::kNone) {
    FADELINK_RETURN_IF_ERROR(learned_->FeaturesToSend(f_.bev, config_.ratio, &f_.sent_features));
    t_.fca += MsSince(t0);
    t0 = SteadyClock::now();
  }
  const uint64_t budget = participant_->CodecByteBudget();
  const Status encoded = budget == 0
                             ? Status(StatusCode::kResourceExhausted, "no share")
                             : sharer_->Encode(f_, *participant_, budget, &message_, &header, &k_);
  shared_ok_ = encoded.ok();
  t_.encode += MsSince(t0);
  t0 = SteadyClock::now();
  if (shared_ok_) {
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

void AgentPipeline::Targets() {
  const auto t0 = SteadyClock::now();
  if (dataset_) return;  // Sense read the recorded targets
  gt_.clear();
  if (!source_) {
    hits_.assign(scene_.frame().vehicles.size() + 64, 0);
    CountVehicleHits(f_.cloud, &hits_);
    own_hits_ = hits_;
    visibility_.AddOtherAgents(scene_, *ego_, grid_, config_.gt_min_points, &hits_);
    GroundTruthInSensorFrame(scene_.frame(), *ego_, grid_, hits_, config_.gt_min_points, &gt_,
                             &gt_ids_);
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
  inbox_.WaitFor(f_.index, in_range_, f_.start_ns + static_cast<int64_t>(config_.deadline_ms * 1e6),
                 clock_);
  received_ = inbox_.Take(f_.index);
}

void AgentPipeline::Consume() {
  const auto t0 = SteadyClock::now();
  senders_.clear();
  fused_latency_ms_.clear();
  sharer_->BeginConsume(f_);
  for (const auto& [sender, in] : received_) {
    if (!sharer_->Consume(f_, in)) {
      decode_rejects_.fetch_add(1);
      continue;
    }
    senders_.push_back(sender);
    fused_latency_ms_.push_back(static_cast<double>(in.delivered_ns - in.stamp_ns) / 1e6);
    last_frame_from_[sender] = f_.index;
    ++fused_from_[sender];
  }
  t_.decode_warp += MsSince(t0);
}

Status AgentPipeline::Fuse() {
  const auto t0 = SteadyClock::now();
  FADELINK_RETURN_IF_ERROR(sharer_->Fuse(f_));
  t_.fuse += MsSince(t0);
  return OkStatus();
}

Status AgentPipeline::Detect() {
  const auto t0 = SteadyClock::now();
  FADELINK_RETURN_IF_ERROR(sharer_->Detect(f_));
  t_.detect += MsSince(t0);
  return OkStatus();
}

void AgentPipeline::Evaluate() {
  if (source_) return;
  ap_fused_.AddFrame(f_.boxes_fused, gt_, unseen_);
  ap_alone_.AddFrame(f_.boxes_alone, gt_, unseen_);
}

// Four titled panels: the ego's BEV with the frame's figures and a scale bar; the fused BEV
// (with a learned model, whose features are no picture: its confidence); the cells each
// neighbour sent over the ego's BEV, with a legend of senders; detections against truth.
Status AgentPipeline::WriteFrameImage() {
  static constexpr std::array<uint8_t, 3> kColours[6] = {{{255, 80, 80}},  {{80, 200, 255}},
                                                         {{255, 180, 40}}, {{200, 80, 255}},
                                                         {{80, 255, 120}}, {{255, 255, 255}}};
  static constexpr uint8_t kGreen[3] = {0, 255, 0}, kRed[3] = {255, 40, 40};
  const core::Tensor& ego = learned_ ? f_.geometry : f_.bev.features;
  const bool rsu = ego_->kind == AgentKind::kRoadsideUnit;
  char text[160];
  std::vector<RgbImage> panels(4);
  RenderBev(ego, &panels[0]);
  DrawScaleBar(grid_, 20.0, &panels[0]);
  std::snprintf(text, sizeof(text), "AGENT %d %s, FRAME %d: %zu B SENT, %zu/%zu FUSED",
                config_.agent_id, rsu ? "RSU" : "VEHICLE", f_.index,
                shared_ok_ ? message_.size() : size_t{0}, senders_.size(), in_range_);
  AddTitle(text, &panels[0]);
  if (learned_ && learned_->config().selection != model::SelectionKind::kNone) {
    RenderHeat(f_.bev.confidence, &panels[1]);
    AddTitle("LEARNED CONFIDENCE: BLACK 0, RED, YELLOW, WHITE 1", &panels[1]);
  } else if (learned_) {
    RenderBev(ego, &panels[1]);
    AddTitle("EGO BEV (A SINGLE-AGENT MODEL FUSES NOTHING)", &panels[1]);
  } else {
    RenderBev(f_.fused, &panels[1]);
    AddTitle("FUSED BEV: EGO + NEIGHBOURS' CELLS", &panels[1]);
  }
  RenderBev(ego, &panels[2]);
  std::vector<LegendEntry> legend;
  for (size_t i = 0; i < senders_.size() && sharer_->Contribution(i); ++i) {
    core::ScatterSparse(*sharer_->Contribution(i), &scattered_, &scattered_mask_);
    const auto& colour = kColours[senders_[i] % 6];
    TintCells(scattered_mask_, colour.data(), 0.6f, &panels[2]);
    legend.push_back({colour, "AGENT " + std::to_string(senders_[i])});
  }
  AddTitle("CELLS EACH NEIGHBOUR SENT, IN THE EGO FRAME", &panels[2]);
  if (legend.empty()) legend.push_back({{{48, 48, 48}}, "NOTHING FUSED THIS FRAME"});
  AddLegend(legend, &panels[2]);
  RenderBev(learned_ ? ego : f_.fused, &panels[3]);
  DrawBoxes(grid_, gt_, kGreen, &panels[3]);
  DrawBoxes(grid_, f_.boxes_fused, kRed, &panels[3]);
  model::ApEvaluator frame_ap({0.5});
  frame_ap.AddFrame(f_.boxes_fused, gt_, unseen_);
  std::snprintf(text, sizeof(text), "DETECTED (RED), TRUTH (GREEN): FRAME AP50 %.2f",
                frame_ap.AveragePrecision(0));
  AddTitle(text, &panels[3]);
  RgbImage composite;
  StackVertically(panels, 6, &composite);
  return WritePng(config_.output_dir + "/agent_" + std::to_string(config_.agent_id) + "_frame_" +
                      std::to_string(f_.index) + ".png",
                  composite);
}

Status AgentPipeline::Report(std::FILE* status_out) {
  const bool image = std::find(config_.image_frames.begin(), config_.image_frames.end(),
                               f_.index) != config_.image_frames.end();
  if (image && !config_.output_dir.empty() && !source_) FADELINK_RETURN_IF_ERROR(WriteFrameImage());
  if (!status_out) return OkStatus();
  const transport::AgentStats st = participant_->Stats();
  const transport::LinkStats total = st.Total();
  Json line = {{"type", "frame"},
               {"agent", config_.agent_id},
               {"frame", f_.index},
               {"sent_mbps", st.sent_on_air_mbps},
               {"share_mbps", st.share_mbps},
               {"bytes", shared_ok_ ? message_.size() : 0},
               {"k", shared_ok_ ? k_ : 0},
               {"latency_p50_ms", total.latency.Summary().p50_ms},
               {"fused", senders_.size()},
               {"in_range", in_range_},
               {"rejected", st.malformed_rejected + decode_rejects_.load()},
               {"stale", inbox_.stale().total()},
               {"behind", frames_behind_},
               {"fused_from", senders_},
               {"fused_latency_ms", fused_latency_ms_}};
  if (f_.index % 10 == 9 || f_.index + 1 == config_.frames) {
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
  Json summary = {
      {"type", "summary"},
      {"agent", config_.agent_id},
      {"kind", ego_ && ego_->kind == AgentKind::kRoadsideUnit ? "rsu" : "vehicle"},
      {"frames", frames_done_},
      {"frames_requested", config_.frames},
      {"frames_behind_real_time", frames_behind_},
      {"policy", std::string(codec::PolicyName(config_.policy))},
      {"ratio", config_.ratio},
      {"quant", std::string(codec::QuantName(config_.quant))},
      {"fusion",
       learned_ ? model::FusionKindName(learned_->config().fusion) : (models_.faf ? "faf" : "max")},
      {"detector", learned_ || models_.head ? "learned" : (source_ ? "none" : "heuristic")},
      {"features", source_ ? config_.features_dir : "built-in LiDAR + BevEncoder"},
      {"dataset", config_.dataset},
      {"frames_unread", frames_unread_},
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
    neighbours[std::to_string(sender)] = {{"last_frame", last},
                                          {"frames_fused", fused_from_[sender]}};
  summary["neighbours"] = neighbours;
  summary["share"] = std::string(ShareModeName(config_.share));
  summary["channels"] = f_.bev.features.channels();
  summary["bev_context"] = encoder_.options().context;
  const core::ChannelCompressor* coder = Coder();
  summary["coded_channels"] = coder ? coder->out_channels() : f_.bev.features.channels();
  if (learned_)
    summary["model"] = {{"dir", learned_->dir()}, {"variant", learned_->config().variant}};
  if (status_out) {
    std::fprintf(status_out, "%s\n", summary.dump().c_str());
    std::fflush(status_out);
  }
  if (!config_.output_dir.empty()) {
    const std::string path =
        config_.output_dir + "/agent_" + std::to_string(config_.agent_id) + ".json";
    FADELINK_RETURN_IF_ERROR(core::WriteFileAtomic(path, summary.dump(2) + "\n")
                                 .WithContext("agent " + std::to_string(config_.agent_id)));
  }
  return OkStatus();
}

}  // namespace

Status RunAgent(const AgentConfig& config, std::FILE* status_out, const std::atomic<bool>* stop) {
  FADELINK_ASSIGN_OR_RETURN(std::unique_ptr<AgentPipeline> pipeline, AgentPipeline::Create(config));
  return pipeline->Run(status_out, stop);
}

}  // namespace fadelink::agents
