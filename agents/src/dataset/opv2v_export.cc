// ExportOpv2v (opv2v.h): the simulator's scenes as OpenCDA's data dumper would have written them.
#include <charconv>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>

#include "dataset/export_util.h"
#include "fadelink/agents/dataset/opv2v.h"
#include "fadelink/agents/dataset/pcd.h"
#include "fadelink/agents/sim/ground_truth.h"
#include "fadelink/core/file_io.h"
#include "fadelink/core/pose.h"
#include "sim/random.h"

namespace fadelink::agents {
namespace {

namespace fs = std::filesystem;
constexpr double kDeg = 180.0 / M_PI;

// A double as PyYAML writes a Python float: the shortest text that reads back exactly.
std::string Num(double v) {
  char text[32];
  const auto r = std::to_chars(text, text + sizeof text, v);
  std::string s(text, r.ptr);
  if (s.find_first_of(".en") == std::string::npos) s += ".0";
  return s;
}

// A block sequence under a key, at the key's indentation (PyYAML's layout).
void Seq(std::string* y, const std::string& indent, const char* key,
         std::initializer_list<double> v) {
  *y += indent + key + ":\n";
  for (double x : v) *y += indent + "- " + Num(x) + "\n";
}

std::string CavId(const AgentState& a, int rsu_index) {
  return a.kind == AgentKind::kRoadsideUnit ? std::to_string(-1 - rsu_index)
                                            : std::to_string(a.vehicle_id);
}

class Opv2vExporter {
 public:
  explicit Opv2vExporter(const TrainingExportOptions& o)
      : o_(o), lidar_(o.lidar), visibility_(VisibilityOptions(o.lidar)) {}

  int64_t targets() const { return targets_; }
  Status Export(const internal::SceneSplit& s, const fs::path& root, int index, int scenes,
                TrainingExportProgress* progress);

 private:
  // As the agents re-cast the other agents' sensors for visibility (agent.cc).
  static LidarOptions VisibilityOptions(LidarOptions o) {
    o.range_noise = 0;
    o.azimuth_step_deg *= 2;
    return o;
  }
  Status Frame(const Scene& scene, const std::vector<fs::path>& dirs, uint64_t* bytes);
  std::string Yaml(const Scene& scene, int agent, const std::vector<int>& own_hits,
                   const std::vector<int>& target_ids) const;

  const TrainingExportOptions& o_;
  Lidar lidar_;
  VisibilityCounter visibility_;
  std::vector<Obstacle> obstacles_;
  std::vector<PointCloud> clouds_;
  std::vector<std::vector<int>> own_hits_;
  std::vector<int> hits_, ids_;
  std::vector<core::Box3d> boxes_;
  std::vector<float> xyz_;
  std::string text_;
  int64_t targets_ = 0;
  std::chrono::steady_clock::time_point start_ = std::chrono::steady_clock::now();
};

std::string Opv2vExporter::Yaml(const Scene& scene, int agent, const std::vector<int>& own_hits,
                                const std::vector<int>& target_ids) const {
  const SceneFrame& frame = scene.frame();
  const AgentState& a = frame.agents[agent];
  double speed = 0;
  for (const Vehicle& v : frame.vehicles)
    if (v.id == a.vehicle_id) speed = v.speed * 3.6;
  const Eigen::Matrix4d& t = a.world_from_sensor;
  const Eigen::Matrix4d& r = a.reported_pose;
  // Keys sorted, as yaml.dump writes them.
  std::string y = "ego_speed: " + Num(speed) + "\nfadelink_targets: [";
  for (size_t i = 0; i < target_ids.size(); ++i)
    y += (i ? ", " : "") + std::to_string(target_ids[i]);
  y += "]\n";
  Seq(&y, "", "lidar_pose", {t(0, 3), t(1, 3), t(2, 3), 0.0, core::PoseYaw(t) * kDeg, 0.0});
  Seq(&y, "", "predicted_ego_pos", {r(0, 3), r(1, 3), 0.0, 0.0, core::PoseYaw(r) * kDeg, 0.0});
  Seq(&y, "", "true_ego_pos", {t(0, 3), t(1, 3), 0.0, 0.0, core::PoseYaw(t) * kDeg, 0.0});
  std::string vehicles;
  for (const Vehicle& v : frame.vehicles) {  // sorted by id
    if (v.id == a.vehicle_id) continue;
    if (static_cast<size_t>(v.id) >= own_hits.size() || own_hits[v.id] < 1) continue;
    const Box3& b = v.box;
    vehicles += "  " + std::to_string(v.id) + ":\n";
    Seq(&vehicles, "    ", "angle", {0.0, b.yaw * kDeg, 0.0});
    Seq(&vehicles, "    ", "center", {0.0, 0.0, b.z});
    Seq(&vehicles, "    ", "extent", {b.l / 2, b.w / 2, b.h / 2});
    Seq(&vehicles, "    ", "location", {b.x, b.y, 0.0});
    vehicles += "    speed: " + Num(v.speed * 3.6) + "\n";
  }
  y += vehicles.empty() ? "vehicles: {}\n" : "vehicles:\n" + vehicles;
  return y;
}

Status Opv2vExporter::Frame(const Scene& scene, const std::vector<fs::path>& dirs,
                            uint64_t* bytes) {
  const SceneFrame& frame = scene.frame();
  const int agents = scene.num_agents();
  clouds_.resize(agents);
  own_hits_.resize(agents);
  char name[16];
  std::snprintf(name, sizeof name, "%06d", 60 + 2 * frame.index);
  for (int i = 0; i < agents; ++i) {
    const AgentState& a = frame.agents[i];
    CollectObstacles(scene, a.vehicle_id, &obstacles_);
    lidar_.Scan(a.world_from_sensor, obstacles_,
                internal::MixSeed(scene.options().seed, frame.index, a.id), &clouds_[i]);
    own_hits_[i].assign(frame.vehicles.size() + 64, 0);
    CountVehicleHits(clouds_[i], &own_hits_[i]);
  }
  for (int i = 0; i < agents; ++i) {
    const AgentState& a = frame.agents[i];
    // The live agent's targets (agent.cc, Targets): its own hits plus the others' re-cast.
    hits_ = own_hits_[i];
    visibility_.AddOtherAgents(scene, a, o_.grid, o_.gt_min_points, &hits_);
    GroundTruthInSensorFrame(frame, a, o_.grid, hits_, o_.gt_min_points, &boxes_, &ids_);
    targets_ += static_cast<int64_t>(ids_.size());

    xyz_.clear();
    for (const LidarPoint& p : clouds_[i].points) xyz_.insert(xyz_.end(), {p.x, p.y, p.z});
    text_.clear();
    AppendPcdAscii(xyz_, {}, &text_);
    const fs::path pcd = dirs[i] / (std::string(name) + ".pcd");
    FADELINK_RETURN_IF_ERROR(core::WriteFileAtomic(pcd.string(), text_));
    const std::string yaml = Yaml(scene, i, own_hits_[i], ids_);
    FADELINK_RETURN_IF_ERROR(
        core::WriteFileAtomic((dirs[i] / (std::string(name) + ".yaml")).string(), yaml));
    *bytes += text_.size() + yaml.size();
  }
  return OkStatus();
}

Status Opv2vExporter::Export(const internal::SceneSplit& s, const fs::path& root, int index,
                             int scenes, TrainingExportProgress* progress) {
  SceneOptions so = o_.scene;
  so.seed = s.seed;
  FADELINK_ASSIGN_OR_RETURN(Scene scene, Scene::Create(so));
  const fs::path dir = root / s.split / internal::SceneFolder(s.seed);
  std::error_code ec;
  fs::remove(dir / "data_protocol.yaml", ec);
  std::vector<fs::path> dirs;
  int rsus = 0;
  for (const AgentState& a : scene.frame().agents) {
    dirs.push_back(dir / CavId(a, a.kind == AgentKind::kRoadsideUnit ? rsus++ : 0));
    fs::create_directories(dirs.back(), ec);
    if (ec) return internal::IoError("cannot create", dirs.back(), ec);
  }
  for (int f = 0; f < o_.frames; ++f) {
    scene.AdvanceTo(f * o_.frame_stride);
    FADELINK_RETURN_IF_ERROR(Frame(scene, dirs, &progress->bytes));
    progress->scene = index;
    progress->scenes = scenes;
    progress->frame = f + 1;
    progress->frames = o_.frames;
    progress->agent_frames += scene.num_agents();
    progress->elapsed_s =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
    if (o_.progress) o_.progress(*progress);
  }
  const LidarOptions& l = o_.lidar;
  std::string p = "fadelink:\n  exporter: fadelink 0.1.0\n  format: opv2v\n";
  p += "  seed: " + std::to_string(s.seed) + "\n  frames: " + std::to_string(o_.frames) +
       "\n  frame_stride: " + std::to_string(o_.frame_stride) +
       "\n  rate_hz: " + Num(so.rate_hz / o_.frame_stride) +
       "\n  gt_min_points: " + std::to_string(o_.gt_min_points) +
       "\n  scene: {num_vehicles: " + std::to_string(so.num_vehicles) +
       ", num_connected: " + std::to_string(so.num_connected) +
       ", roadside_unit: " + (so.roadside_unit ? "true" : "false") +
       ", pose_noise: " + (so.pose_noise ? "true" : "false") + "}\n" +
       "  lidar: {beams: " + std::to_string(l.beams) +
       ", min_elevation_deg: " + Num(l.min_elevation_deg) +
       ", max_elevation_deg: " + Num(l.max_elevation_deg) +
       ", azimuth_step_deg: " + Num(l.azimuth_step_deg) + ", max_range: " + Num(l.max_range) +
       ", range_noise: " + Num(l.range_noise) + "}\n";
  FADELINK_RETURN_IF_ERROR(core::WriteFileAtomic((dir / "data_protocol.yaml").string(), p));
  progress->bytes += p.size();
  return OkStatus();
}

}  // namespace

StatusOr<TrainingExportSummary> ExportOpv2v(const TrainingExportOptions& options) {
  FADELINK_RETURN_IF_ERROR(internal::ValidateExport(options));
  FADELINK_ASSIGN_OR_RETURN(const std::vector<internal::SceneSplit> scenes,
                            internal::ScenesOf(options, {"train", "validate", "test"}));
  const fs::path root(options.out_dir);
  std::error_code ec;
  for (const auto& s : scenes) {
    const fs::path protocol = root / s.split / internal::SceneFolder(s.seed) / "data_protocol.yaml";
    if (fs::exists(protocol, ec) && !options.overwrite)
      return Status(StatusCode::kFailedPrecondition,
                    std::string("'") + protocol.string() +
                        "' exists: an export is there already (overwrite it?)");
  }
  const auto start = std::chrono::steady_clock::now();
  Opv2vExporter exporter(options);
  TrainingExportProgress progress;
  for (size_t i = 0; i < scenes.size(); ++i)
    FADELINK_RETURN_IF_ERROR(exporter.Export(scenes[i], root, static_cast<int>(i),
                                             static_cast<int>(scenes.size()), &progress));
  TrainingExportSummary summary;
  summary.scenes = static_cast<int>(scenes.size());
  summary.agent_frames = progress.agent_frames;
  summary.bytes = progress.bytes;
  summary.boxes = exporter.targets();
  summary.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return summary;
}

}  // namespace fadelink::agents
