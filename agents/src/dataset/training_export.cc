#include "fadelink/agents/dataset/training_export.h"

#include <openssl/evp.h>

#include <Eigen/LU>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <set>

#include "dataset/export_util.h"
#include "fadelink/agents/perception/bev_encoder.h"
#include "fadelink/agents/sim/ground_truth.h"
#include "fadelink/core/file_io.h"
#include "fadelink/core/half.h"
#include "fadelink/core/npy.h"
#include "sim/random.h"

namespace fadelink::agents {
namespace {

namespace fs = std::filesystem;
using Json = nlohmann::ordered_json;

constexpr int kBoxColumns = 12;
constexpr uint8_t kCentreBit = 1, kInsideBit = 2;

// SHA-256 of a whole file, hex, for the manifest (Python checks it with hashlib).
StatusOr<std::string> Sha256File(const fs::path& path) {
  std::FILE* f = std::fopen(path.c_str(), "rb");
  if (f == nullptr) return Status(StatusCode::kIoError, "cannot read back '" + path.string() + "'");
  std::unique_ptr<EVP_MD_CTX, decltype(&EVP_MD_CTX_free)> ctx(EVP_MD_CTX_new(), EVP_MD_CTX_free);
  EVP_DigestInit_ex(ctx.get(), EVP_sha256(), nullptr);
  std::vector<unsigned char> buffer(1 << 20);
  size_t n = 0;
  while ((n = std::fread(buffer.data(), 1, buffer.size(), f)) > 0)
    EVP_DigestUpdate(ctx.get(), buffer.data(), n);
  const bool failed = std::ferror(f) != 0;
  std::fclose(f);
  if (failed) return Status(StatusCode::kIoError, "cannot read back '" + path.string() + "'");
  unsigned char digest[EVP_MAX_MD_SIZE];
  unsigned int size = 0;
  EVP_DigestFinal_ex(ctx.get(), digest, &size);
  static constexpr char kHex[] = "0123456789abcdef";
  std::string hex;
  for (unsigned int i = 0; i < size; ++i) {
    hex.push_back(kHex[digest[i] >> 4]);
    hex.push_back(kHex[digest[i] & 15]);
  }
  return hex;
}

Status WriteJson(const fs::path& path, const Json& json) {
  return core::WriteFileAtomic(path.string(), json.dump(2) + "\n");
}

// Marks the centre cell (bit 0) and the cells whose centre lies inside the footprint (bit 1).
void DrawCentreMask(const core::Box3d& box, const core::BevGrid& grid, uint8_t* mask) {
  const int w = grid.width(), h = grid.height();
  int row = 0, col = 0;
  if (grid.CellOf(box.x, box.y, &row, &col)) mask[row * w + col] |= kCentreBit;
  const double c = std::cos(box.yaw), s = std::sin(box.yaw);
  const double reach = 0.5 * std::hypot(box.l, box.w);
  const float cell = grid.cell_size();
  const int c0 = std::max(0, static_cast<int>(std::floor((box.x - reach - grid.x_min) / cell)));
  const int c1 = std::min(w - 1, static_cast<int>(std::floor((box.x + reach - grid.x_min) / cell)));
  const int r0 = std::max(0, static_cast<int>(std::floor((box.y - reach - grid.y_min) / cell)));
  const int r1 = std::min(h - 1, static_cast<int>(std::floor((box.y + reach - grid.y_min) / cell)));
  for (int r = r0; r <= r1; ++r) {
    for (int q = c0; q <= c1; ++q) {
      const double dx = grid.CellCenterX(q) - box.x, dy = grid.CellCenterY(r) - box.y;
      const double along = c * dx + s * dy, across = -s * dx + c * dy;
      if (std::abs(along) <= 0.5 * box.l && std::abs(across) <= 0.5 * box.w)
        mask[r * w + q] |= kInsideBit;
    }
  }
}

using internal::IoError;
using internal::SceneFolder;
using internal::SceneSplit;

// The open .npy files of one scene; every frame appends one slice to each.
struct SceneFiles {
  std::unique_ptr<core::NpyStreamWriter> bev, density, center, world_from_sensor, pairwise;
  std::vector<float> boxes;  // rows of kBoxColumns, written at the end (N is known only then)
};

class SceneExporter {
 public:
  SceneExporter(const TrainingExportOptions& options, BevEncoder encoder)
      : options_(options),
        encoder_(std::move(encoder)),
        lidar_(options.lidar),
        start_(std::chrono::steady_clock::now()) {}

  // Writes one scene's folder; returns its manifest entry.
  StatusOr<Json> Export(const SceneSplit& s, const fs::path& root, int scene_index, int scenes,
                        TrainingExportProgress* progress);

 private:
  Status OpenFiles(const fs::path& dir, int agents, SceneFiles* files) const;
  Status ExportFrame(const Scene& scene, SceneFiles* files);

  const TrainingExportOptions& options_;
  BevEncoder encoder_;
  Lidar lidar_;
  std::chrono::steady_clock::time_point start_;
  std::vector<Obstacle> obstacles_;
  std::vector<PointCloud> clouds_;
  std::vector<std::vector<int>> own_hits_;
  std::vector<int> all_hits_;
  BevFrame bev_;
  std::vector<uint16_t> halves_;
  std::vector<uint8_t> mask_;
  std::vector<core::Box3d> boxes_;
  std::vector<int> ids_;
};

Status SceneExporter::OpenFiles(const fs::path& dir, int agents, SceneFiles* files) const {
  const int64_t f = options_.frames, a = agents, h = options_.grid.height(),
                w = options_.grid.width();
  using core::NpyDtype;
  const auto open = [&](const char* name, NpyDtype dtype, std::vector<int64_t> shape,
                        std::unique_ptr<core::NpyStreamWriter>* out) -> Status {
    FADELINK_ASSIGN_OR_RETURN(
        *out, core::NpyStreamWriter::Create((dir / name).string(), dtype, std::move(shape)));
    return OkStatus();
  };
  FADELINK_RETURN_IF_ERROR(
      open("bev.npy", NpyDtype::kFloat16, {f, a, bev::kGeometric, h, w}, &files->bev));
  FADELINK_RETURN_IF_ERROR(open("density.npy", NpyDtype::kFloat16, {f, a, h, w}, &files->density));
  FADELINK_RETURN_IF_ERROR(open("center.npy", NpyDtype::kUint8, {f, a, h, w}, &files->center));
  FADELINK_RETURN_IF_ERROR(
      open("world_from_sensor.npy", NpyDtype::kFloat64, {f, a, 4, 4}, &files->world_from_sensor));
  return open("pairwise.npy", NpyDtype::kFloat32, {f, a, a, 4, 4}, &files->pairwise);
}

// One frame of every agent: what each agent's own pipeline computes (same obstacles, noise seed
// and encoder), and the hits of every agent's LiDAR for the visibility of the boxes.
Status SceneExporter::ExportFrame(const Scene& scene, SceneFiles* files) {
  const SceneFrame& frame = scene.frame();
  const int agents = scene.num_agents();
  const core::BevGrid& grid = options_.grid;
  clouds_.resize(agents);
  own_hits_.resize(agents);
  all_hits_.assign(frame.vehicles.size() + 64, 0);
  for (int i = 0; i < agents; ++i) {
    const AgentState& agent = frame.agents[i];
    CollectObstacles(scene, agent.vehicle_id, &obstacles_);
    lidar_.Scan(agent.world_from_sensor, obstacles_,
                internal::MixSeed(scene.options().seed, frame.index, agent.id), &clouds_[i]);
    own_hits_[i].assign(all_hits_.size(), 0);
    CountVehicleHits(clouds_[i], &own_hits_[i]);
    CountVehicleHits(clouds_[i], &all_hits_);
  }
  const int64_t row = frame.index / options_.frame_stride;
  for (int i = 0; i < agents; ++i) {
    const AgentState& agent = frame.agents[i];
    FADELINK_RETURN_IF_ERROR(encoder_.Encode(clouds_[i], agent.sensor_height, &bev_));
    const auto half = [&](const core::Tensor& t) {
      halves_.resize(static_cast<size_t>(t.size()));
      core::FloatToHalfRow(t.data(), halves_.data(), halves_.size());
      return std::span<const uint16_t>(halves_);
    };
    FADELINK_RETURN_IF_ERROR(files->bev->Append(half(bev_.features)));
    FADELINK_RETURN_IF_ERROR(files->density->Append(half(bev_.density)));

    GroundTruthInSensorFrame(frame, agent, grid, all_hits_, 1, &boxes_, &ids_);
    mask_.assign(grid.cells(), 0);
    for (size_t b = 0; b < boxes_.size(); ++b) {
      const core::Box3d& box = boxes_[b];
      const int id = ids_[b];
      const int own = static_cast<size_t>(id) < own_hits_[i].size() ? own_hits_[i][id] : 0;
      if (all_hits_[id] >= options_.gt_min_points) DrawCentreMask(box, grid, mask_.data());
      const float values[kBoxColumns] = {static_cast<float>(row),
                                         static_cast<float>(i),
                                         box.x,
                                         box.y,
                                         box.z,
                                         box.l,
                                         box.w,
                                         box.h,
                                         box.yaw,
                                         static_cast<float>(id),
                                         static_cast<float>(own),
                                         static_cast<float>(all_hits_[id])};
      files->boxes.insert(files->boxes.end(), values, values + kBoxColumns);
    }
    FADELINK_RETURN_IF_ERROR(files->center->Append(std::span<const uint8_t>(mask_)));
    const Eigen::Matrix<double, 4, 4, Eigen::RowMajor> pose = agent.world_from_sensor;
    FADELINK_RETURN_IF_ERROR(
        files->world_from_sensor->Append(std::span<const double>(pose.data(), 16)));
  }
  for (int i = 0; i < agents; ++i) {
    for (int j = 0; j < agents; ++j) {
      const Eigen::Matrix<float, 4, 4, Eigen::RowMajor> t =
          (frame.agents[j].reported_pose.inverse() * frame.agents[i].reported_pose).cast<float>();
      FADELINK_RETURN_IF_ERROR(files->pairwise->Append(std::span<const float>(t.data(), 16)));
    }
  }
  return OkStatus();
}

StatusOr<Json> SceneExporter::Export(const SceneSplit& s, const fs::path& root, int scene_index,
                                     int scenes, TrainingExportProgress* progress) {
  SceneOptions scene_options = options_.scene;
  scene_options.seed = s.seed;
  FADELINK_ASSIGN_OR_RETURN(Scene scene, Scene::Create(scene_options));
  const fs::path rel = fs::path(s.split) / SceneFolder(s.seed);
  const fs::path dir = root / rel;
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec) return IoError("cannot create", dir, ec);

  SceneFiles files;
  const int agents = scene.num_agents();
  FADELINK_RETURN_IF_ERROR(OpenFiles(dir, agents, &files));
  for (int f = 0; f < options_.frames; ++f) {
    scene.AdvanceTo(f * options_.frame_stride);
    FADELINK_RETURN_IF_ERROR(ExportFrame(scene, &files));
    progress->scene = scene_index;
    progress->scenes = scenes;
    progress->frame = f + 1;
    progress->frames = options_.frames;
    progress->agent_frames += agents;
    progress->elapsed_s =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
    if (options_.progress) options_.progress(*progress);
  }
  for (auto* file :
       {&files.bev, &files.density, &files.center, &files.world_from_sensor, &files.pairwise})
    FADELINK_RETURN_IF_ERROR((*file)->Finish());
  const int64_t box_rows = static_cast<int64_t>(files.boxes.size() / kBoxColumns);
  {
    FADELINK_ASSIGN_OR_RETURN(auto boxes, core::NpyStreamWriter::Create(
                                              (dir / "boxes.npy").string(),
                                              core::NpyDtype::kFloat32, {box_rows, kBoxColumns}));
    FADELINK_RETURN_IF_ERROR(boxes->Append(std::span<const float>(files.boxes)));
    FADELINK_RETURN_IF_ERROR(boxes->Finish());
  }
  Json agent_list = Json::array();
  for (const AgentState& a : scene.frame().agents)
    agent_list.push_back({{"id", a.id},
                          {"kind", a.kind == AgentKind::kRoadsideUnit ? "rsu" : "cav"},
                          {"vehicle_id", a.vehicle_id},
                          {"sensor_height", a.sensor_height}});
  FADELINK_RETURN_IF_ERROR(WriteJson(dir / "agents.json", agent_list));

  Json entry = {{"dir", rel.string()},       {"split", s.split}, {"seed", s.seed},
                {"frames", options_.frames}, {"agents", agents}, {"boxes", box_rows},
                {"files", Json::object()}};
  for (const char* file : {"agents.json", "bev.npy", "density.npy", "center.npy",
                           "world_from_sensor.npy", "pairwise.npy", "boxes.npy"}) {
    FADELINK_ASSIGN_OR_RETURN(const std::string sha, Sha256File(dir / file));
    entry["files"][file] = sha;
    progress->bytes += fs::file_size(dir / file, ec);
  }
  return entry;
}

Json SeedList(const std::vector<uint64_t>& seeds) {
  Json list = Json::array();
  for (uint64_t s : seeds) list.push_back(s);
  return list;
}

// The manifest: what was exported with which options, and each scene's entry.
Json ManifestJson(const TrainingExportOptions& options, Json entries) {
  const core::BevGrid& g = options.grid;
  // The grid's floats as the decimals they were written as (140.8, not 140.8000030517578).
  const auto dec = [](float v) { return std::round(static_cast<double>(v) * 1e5) / 1e5; };
  const SceneOptions& so = options.scene;
  const LidarOptions& lo = options.lidar;
  Json manifest = {{"format", "fadelink-train"},
                   {"version", kTrainingFormatVersion},
                   {"exporter", "fadelink 0.1.0"},
                   {"grid",
                    {{"x_min", dec(g.x_min)},
                     {"x_max", dec(g.x_max)},
                     {"y_min", dec(g.y_min)},
                     {"y_max", dec(g.y_max)},
                     {"z_min", dec(g.z_min)},
                     {"z_max", dec(g.z_max)},
                     {"cell", dec(g.cell_size())},
                     {"H", g.height()},
                     {"W", g.width()}}},
                   {"channels", bev::kGeometric},
                   {"frame_stride", options.frame_stride},
                   {"rate_hz", so.rate_hz / options.frame_stride},
                   {"gt_min_points", options.gt_min_points},
                   {"scene",
                    {{"num_vehicles", so.num_vehicles},
                     {"num_connected", so.num_connected},
                     {"roadside_unit", so.roadside_unit},
                     {"pose_noise", so.pose_noise},
                     {"pose_noise_m", so.pose_noise_m},
                     {"pose_noise_deg", so.pose_noise_deg}}},
                   {"lidar",
                    {{"beams", lo.beams},
                     {"min_elevation_deg", lo.min_elevation_deg},
                     {"max_elevation_deg", lo.max_elevation_deg},
                     {"azimuth_step_deg", lo.azimuth_step_deg},
                     {"max_range", lo.max_range},
                     {"min_range", lo.min_range},
                     {"range_noise", lo.range_noise}}},
                   {"splits",
                    {{"train", SeedList(options.train_seeds)},
                     {"val", SeedList(options.val_seeds)},
                     {"test", SeedList(options.test_seeds)}}},
                   {"scenes", std::move(entries)}};
  return manifest;
}

}  // namespace

StatusOr<TrainingExportSummary> ExportTrainingData(const TrainingExportOptions& options) {
  FADELINK_RETURN_IF_ERROR(internal::ValidateExport(options));
  FADELINK_ASSIGN_OR_RETURN(const std::vector<SceneSplit> scenes,
                            internal::ScenesOf(options, {"train", "val", "test"}));
  const fs::path root(options.out_dir);
  std::error_code ec;
  const std::string manifest = (root / "manifest.json").string();
  if (fs::exists(manifest, ec) && !options.overwrite)
    return Status(StatusCode::kFailedPrecondition,
                  "'" + manifest + "' exists: an export is there already (overwrite it?)");
  fs::remove(root / "manifest.json", ec);
  fs::create_directories(root, ec);
  if (ec) return IoError("cannot create", root, ec);

  BevEncoderOptions bev_options;
  bev_options.grid = options.grid;
  bev_options.channels = bev::kGeometric;
  FADELINK_ASSIGN_OR_RETURN(BevEncoder encoder, BevEncoder::Create(bev_options));
  SceneExporter exporter(options, std::move(encoder));

  const auto start = std::chrono::steady_clock::now();
  TrainingExportProgress progress;
  TrainingExportSummary summary;
  Json entries = Json::array();
  for (size_t i = 0; i < scenes.size(); ++i) {
    FADELINK_ASSIGN_OR_RETURN(Json entry,
                              exporter.Export(scenes[i], root, static_cast<int>(i),
                                              static_cast<int>(scenes.size()), &progress));
    summary.boxes += entry["boxes"].get<int64_t>();
    entries.push_back(std::move(entry));
  }
  FADELINK_RETURN_IF_ERROR(
      WriteJson(root / "manifest.json", ManifestJson(options, std::move(entries))));
  summary.scenes = static_cast<int>(scenes.size());
  summary.agent_frames = progress.agent_frames;
  summary.bytes = progress.bytes + fs::file_size(root / "manifest.json", ec);
  summary.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return summary;
}

}  // namespace fadelink::agents
