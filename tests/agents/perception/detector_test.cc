#include "fadelink/agents/perception/detector.h"

#include <catch2/catch.hpp>
#include <cmath>

#include "fadelink/agents/perception/bev_encoder.h"
#include "fadelink/agents/sim/ground_truth.h"
#include "fadelink/core/pose.h"
#include "fadelink/model/evaluation.h"

namespace fadelink::agents {
namespace {

struct Pipeline {
  Lidar lidar{LidarOptions{}};
  BevEncoder encoder = BevEncoder::Create({}).value();
  HeuristicDetector detector = HeuristicDetector::Create(core::BevGrid::Opv2v()).value();
  PointCloud cloud;
  BevFrame bev;
  std::vector<core::Box3d> boxes;

  void Run(const Eigen::Matrix4d& pose, double height, std::span<const Obstacle> obstacles) {
    lidar.Scan(pose, obstacles, 5, &cloud);
    REQUIRE(encoder.Encode(cloud, height, &bev).ok());
    REQUIRE(detector.Detect(bev.features, height, &boxes).ok());
  }
};

TEST_CASE("a lone car becomes one box that overlaps it", "[agents][detector]") {
  Pipeline p;
  const Box3 car{15, 5, 0.75, 4.5, 1.8, 1.5, 0.3};
  const std::vector<Obstacle> scene = {{car, 7}};
  const Eigen::Matrix4d pose = core::LevelPose(0, 0, 1.8, 0);
  p.Run(pose, 1.8, scene);
  REQUIRE(p.boxes.size() == 1);
  const core::Box3d gt = BoxInSensorFrame(car, pose);
  // Only the back is visible (the side is edge-on): the box is completed along the ray.
  CHECK(core::RotatedBevIou(p.boxes[0], gt) > 0.3);
  CHECK(p.boxes[0].score > 0.5f);
  // No beam grazes the roof at 15 m: the highest return is on the side, below 1.5 m.
  CHECK(p.boxes[0].h > 1.2f);
  CHECK(p.boxes[0].h <= 1.52f);
}

TEST_CASE("a car seen on two sides is boxed accurately", "[agents][detector]") {
  Pipeline p;
  const Box3 car{12, 6, 0.8, 4.6, 1.85, 1.6, 0.0};
  const std::vector<Obstacle> scene = {{car, 7}};
  const Eigen::Matrix4d pose = core::LevelPose(0, 0, 1.8, 0);
  p.Run(pose, 1.8, scene);
  REQUIRE(p.boxes.size() == 1);
  CHECK(core::RotatedBevIou(p.boxes[0], BoxInSensorFrame(car, pose)) > 0.6);
}

TEST_CASE("buildings and kerb-high clutter give no boxes", "[agents][detector]") {
  Pipeline p;
  const std::vector<Obstacle> scene = {{{25, 20, 6, 30, 20, 12, 0}, kLabelBuilding},
                                       {{10, -6, 0.1, 3, 1, 0.2, 0}, 3}};
  p.Run(core::LevelPose(0, 0, 1.8, 0), 1.8, scene);
  CHECK(p.boxes.empty());
}

TEST_CASE("the heuristic detector finds most visible vehicles of a scene", "[agents][detector]") {
  SceneOptions so;
  so.seed = 12;
  auto scene = Scene::Create(so);
  REQUIRE(scene.ok());
  Pipeline p;
  model::ApEvaluator ap;
  std::vector<Obstacle> obstacles;
  std::vector<core::Box3d> gt;
  for (int f = 0; f < 10; ++f) {
    const AgentState& ego = scene->frame().agents[0];
    CollectObstacles(*scene, ego.vehicle_id, &obstacles);
    p.Run(ego.world_from_sensor, ego.sensor_height, obstacles);
    std::vector<int> hits;
    CountVehicleHits(p.cloud, &hits);
    GroundTruthInSensorFrame(scene->frame(), ego, core::BevGrid::Opv2v(), hits, 10, &gt);
    ap.AddFrame(p.boxes, gt);
    for (int i = 0; i < 5; ++i) scene->Step();
  }
  INFO("AP30 " << ap.AveragePrecision(0) << " AP50 " << ap.AveragePrecision(1) << " AP70 "
               << ap.AveragePrecision(2) << " over " << ap.ground_truth_count() << " boxes");
  CHECK(ap.ground_truth_count() > 30);
  CHECK(ap.AveragePrecision(0) > 0.6);
  CHECK(ap.AveragePrecision(1) > 0.4);
}

TEST_CASE("detector rejects maps of the wrong shape", "[agents][detector]") {
  auto d = HeuristicDetector::Create(core::BevGrid::Opv2v());
  REQUIRE(d.ok());
  core::Tensor small(32, 48, 176);
  std::vector<core::Box3d> boxes;
  CHECK(d->Detect(small, 1.8, &boxes).code() == StatusCode::kShapeMismatch);
  core::Tensor wrong(64, 50, 126);
  CHECK(d->Detect(wrong, 1.8, &boxes).code() == StatusCode::kShapeMismatch);
}

}  // namespace
}  // namespace fadelink::agents
