#include "fadelink/agents/dataset/training_export.h"

#include <Eigen/LU>
#include <catch2/catch.hpp>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "fadelink/agents/perception/bev_encoder.h"
#include "fadelink/agents/sim/ground_truth.h"
#include "fadelink/core/half.h"
#include "fadelink/core/npy.h"
#include "launcher/demo_testing.h"
#include "sim/random.h"

namespace fadelink::agents {
namespace {

namespace fs = std::filesystem;
using Catch::Matchers::Contains;

TrainingExportOptions SmallExport(const std::string& dir) {
  TrainingExportOptions o;
  o.out_dir = dir;
  o.train_seeds = {3};
  o.test_seeds = {4};
  o.frames = 3;
  o.frame_stride = 5;
  o.scene.num_vehicles = 30;
  o.scene.num_connected = 2;
  o.scene.roadside_unit = true;
  o.scene.pose_noise = true;
  return o;
}

TEST_CASE("training export holds what the agents compute, frame by frame", "[agents][dataset]") {
  const std::string dir = testing::FreshTempDir("training_export");
  const TrainingExportOptions o = SmallExport(dir);
  int calls = 0;
  TrainingExportOptions counted = o;
  counted.progress = [&calls](const TrainingExportProgress&) { ++calls; };
  auto summary = ExportTrainingData(counted);
  REQUIRE(summary.ok());
  CHECK(calls == 6);  // 2 scenes x 3 frames
  CHECK(summary->scenes == 2);
  CHECK(summary->agent_frames == 18);

  const nlohmann::json manifest = nlohmann::json::parse(std::ifstream(dir + "/manifest.json"));
  CHECK(manifest["format"] == "fadelink-train");
  CHECK(manifest["version"] == kTrainingFormatVersion);
  CHECK(manifest["grid"]["W"] == 176);
  CHECK(manifest["grid"]["x_max"] == 140.8);
  REQUIRE(manifest["scenes"].size() == 2);
  CHECK(manifest["scenes"][1]["dir"] == "test/seed0004");
  CHECK(manifest["scenes"][0]["files"]["bev.npy"].get<std::string>().size() == 64);  // SHA-256 hex
  CHECK(summary->boxes == manifest["scenes"][0]["boxes"].get<int64_t>() +
                              manifest["scenes"][1]["boxes"].get<int64_t>());

  // Re-run scene 3 as an agent would and compare frame 2 (scene frame 10) of agent 1.
  const std::string scene_dir = dir + "/train/seed0003";
  auto bev = core::ReadNpy(scene_dir + "/bev.npy");
  auto density = core::ReadNpy(scene_dir + "/density.npy");
  auto boxes = core::ReadNpy(scene_dir + "/boxes.npy");
  auto pairwise = core::ReadNpy(scene_dir + "/pairwise.npy");
  REQUIRE(bev.ok());
  REQUIRE(density.ok());
  REQUIRE(boxes.ok());
  REQUIRE(pairwise.ok());
  const int h = 48, w = 176, agents = 3;
  CHECK(bev->shape == std::vector<int64_t>{3, agents, 64, h, w});
  CHECK(density->shape == std::vector<int64_t>{3, agents, h, w});
  CHECK(pairwise->shape == std::vector<int64_t>{3, agents, agents, 4, 4});

  SceneOptions so = o.scene;
  so.seed = 3;
  auto scene = Scene::Create(so);
  REQUIRE(scene.ok());
  scene->AdvanceTo(10);
  const SceneFrame& frame = scene->frame();
  Lidar lidar(o.lidar);
  std::vector<Obstacle> obstacles;
  std::vector<PointCloud> clouds(agents);
  std::vector<int> all_hits(frame.vehicles.size() + 64, 0), own_hits(all_hits.size(), 0);
  for (int i = 0; i < agents; ++i) {
    CollectObstacles(*scene, frame.agents[i].vehicle_id, &obstacles);
    lidar.Scan(frame.agents[i].world_from_sensor, obstacles,
               internal::MixSeed(3, 10, frame.agents[i].id), &clouds[i]);
    CountVehicleHits(clouds[i], &all_hits);
  }
  CountVehicleHits(clouds[1], &own_hits);
  BevEncoderOptions bo;
  bo.channels = bev::kGeometric;
  auto encoder = BevEncoder::Create(bo);
  REQUIRE(encoder.ok());
  BevFrame expected;
  REQUIRE(encoder->Encode(clouds[1], frame.agents[1].sensor_height, &expected).ok());
  const size_t plane = size_t{64} * h * w, offset = (size_t{2} * agents + 1) * plane;
  size_t differ = 0;
  for (size_t k = 0; k < plane; ++k)
    differ += bev->values[offset + k] !=
              core::HalfToFloat(core::FloatToHalf(expected.features.data()[k]));
  CHECK(differ == 0);
  const size_t dplane = size_t{h} * w, doffset = (size_t{2} * agents + 1) * dplane;
  for (size_t k = 0; k < dplane; ++k)
    REQUIRE(density->values[doffset + k] == expected.density.data()[k]);

  std::vector<core::Box3d> gt;
  std::vector<int> ids;
  GroundTruthInSensorFrame(frame, frame.agents[1], o.grid, all_hits, 1, &gt, &ids);
  std::vector<const float*> rows;
  for (int64_t r = 0; r < boxes->shape[0]; ++r) {
    const float* row = boxes->values.data() + r * 12;
    if (row[0] == 2 && row[1] == 1) rows.push_back(row);
  }
  REQUIRE(rows.size() == gt.size());
  REQUIRE_FALSE(gt.empty());
  for (size_t b = 0; b < gt.size(); ++b) {
    CHECK(rows[b][2] == gt[b].x);
    CHECK(rows[b][8] == gt[b].yaw);
    CHECK(rows[b][9] == ids[b]);
    CHECK(rows[b][10] == own_hits[ids[b]]);
    CHECK(rows[b][11] == all_hits[ids[b]]);
  }

  // Pairwise from the reported (noisy) poses: agent 0's frame into agent 2's.
  const Eigen::Matrix4d t = frame.agents[2].reported_pose.inverse() * frame.agents[0].reported_pose;
  const float* exported = pairwise->values.data() + ((size_t{2} * agents + 0) * agents + 2) * 16;
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 4; ++c) CHECK(exported[r * 4 + c] == Approx(t(r, c)).margin(1e-5));
  CHECK(frame.agents[2].reported_pose != frame.agents[2].world_from_sensor);
  fs::remove_all(dir);
}

TEST_CASE("training export refuses overlapping splits and an existing export",
          "[agents][dataset]") {
  const std::string dir = testing::FreshTempDir("training_export_refuse");
  TrainingExportOptions o = SmallExport(dir);
  o.frames = 1;
  o.val_seeds = {3};
  auto overlapping = ExportTrainingData(o);
  CHECK(overlapping.status().code() == StatusCode::kInvalidArgument);
  CHECK_THAT(overlapping.status().message(),
             Contains("scene seed 3 is in two splits, train and val"));
  o.val_seeds.clear();
  o.train_seeds.clear();
  o.test_seeds.clear();
  CHECK(ExportTrainingData(o).status().code() == StatusCode::kInvalidArgument);
  o.train_seeds = {3};
  o.frame_stride = 0;
  CHECK(ExportTrainingData(o).status().code() == StatusCode::kInvalidArgument);
  o.frame_stride = 1;
  REQUIRE(ExportTrainingData(o).ok());
  const auto again = ExportTrainingData(o);
  CHECK(again.status().code() == StatusCode::kFailedPrecondition);
  CHECK_THAT(again.status().message(), Contains("manifest.json"));
  o.overwrite = true;
  CHECK(ExportTrainingData(o).ok());
  for (const auto& entry : fs::recursive_directory_iterator(dir))
    CHECK(entry.path().extension() != ".partial");
  fs::remove_all(dir);
}

}  // namespace
}  // namespace fadelink::agents
