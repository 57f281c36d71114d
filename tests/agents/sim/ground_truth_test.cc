#include "fadelink/agents/sim/ground_truth.h"

#include <algorithm>
#include <catch2/catch.hpp>

namespace fadelink::agents {
namespace {

// The reference: every other agent's sensor scanned in full (what the agent did before).
std::vector<core::Box3d> FullTargets(const Scene& scene, const AgentState& ego,
                                     const PointCloud& own, const LidarOptions& options,
                                     int min_points) {
  Lidar lidar(options);
  std::vector<int> hits(scene.frame().vehicles.size() + 64, 0);
  CountVehicleHits(own, &hits);
  std::vector<Obstacle> obstacles;
  PointCloud cloud;
  for (const AgentState& other : scene.frame().agents) {
    if (other.id == ego.id) continue;
    CollectObstacles(scene, other.vehicle_id, &obstacles);
    lidar.Scan(other.world_from_sensor, obstacles, 0, &cloud);
    CountVehicleHits(cloud, &hits);
  }
  std::vector<core::Box3d> out;
  GroundTruthInSensorFrame(scene.frame(), ego, core::BevGrid::Opv2v(), hits, min_points, &out);
  return out;
}

TEST_CASE("targets come with their vehicle ids, hits decide who is a target",
          "[agents][ground_truth]") {
  auto scene = Scene::Create(SceneOptions{});
  REQUIRE(scene.ok());
  const AgentState& ego = scene->frame().agents[0];
  const core::BevGrid grid = core::BevGrid::Opv2v();
  std::vector<int> hits(scene->frame().vehicles.size() + 64, 0);
  for (const Vehicle& v : scene->frame().vehicles) hits[v.id] = v.id % 2 == 0 ? 5 : 1;
  std::vector<core::Box3d> out;
  std::vector<int> ids = {99, 98};  // cleared first
  GroundTruthInSensorFrame(scene->frame(), ego, grid, hits, 3, &out, &ids);
  REQUIRE(ids.size() == out.size());
  REQUIRE(!ids.empty());
  for (size_t i = 0; i < ids.size(); ++i) {
    CHECK(ids[i] % 2 == 0);  // 1 hit < min_points 3: not a target
    CHECK(ids[i] != ego.vehicle_id);
    const auto it = std::find_if(scene->frame().vehicles.begin(), scene->frame().vehicles.end(),
                                 [&](const Vehicle& v) { return v.id == ids[i]; });
    REQUIRE(it != scene->frame().vehicles.end());
    const core::Box3d b = BoxInSensorFrame(it->box, ego.world_from_sensor);
    CHECK(b.x == out[i].x);
    CHECK(b.y == out[i].y);
  }
}

TEST_CASE("visibility with pruned scans gives the targets of full scans",
          "[agents][ground_truth]") {
  LidarOptions visibility;
  visibility.range_noise = 0;
  visibility.azimuth_step_deg = 0.4;
  Lidar lidar(LidarOptions{});
  VisibilityCounter counter(visibility);
  std::vector<Obstacle> obstacles;
  PointCloud own;
  int compared = 0, targets = 0, skipped_scans = 0;
  for (uint64_t seed : {1, 7}) {
    SceneOptions so;
    so.seed = seed;
    so.roadside_unit = true;
    so.num_vehicles = seed == 1 ? 40 : 60;
    Scene scene = Scene::Create(so).value();
    for (int f : {0, 45, 120}) {
      scene.AdvanceTo(f);
      for (const AgentState& ego : scene.frame().agents) {
        CollectObstacles(scene, ego.vehicle_id, &obstacles);
        lidar.Scan(ego.world_from_sensor, obstacles, 3, &own);
        for (int min_points : {1, 5}) {
          const auto full = FullTargets(scene, ego, own, visibility, min_points);
          std::vector<int> hits(scene.frame().vehicles.size() + 64, 0);
          CountVehicleHits(own, &hits);
          counter.AddOtherAgents(scene, ego, core::BevGrid::Opv2v(), min_points, &hits);
          std::vector<core::Box3d> fast;
          GroundTruthInSensorFrame(scene.frame(), ego, core::BevGrid::Opv2v(), hits, min_points,
                                   &fast);
          INFO("seed " << seed << " frame " << f << " ego " << ego.id << " min_points "
                       << min_points);
          REQUIRE(fast.size() == full.size());
          for (size_t i = 0; i < fast.size(); ++i) {
            CHECK(fast[i].x == full[i].x);
            CHECK(fast[i].y == full[i].y);
            CHECK(fast[i].yaw == full[i].yaw);
          }
          ++compared;
          targets += static_cast<int>(full.size());
          skipped_scans += scene.num_agents() - 1 - counter.last_scans();
        }
      }
    }
  }
  CHECK(compared == 2 * 3 * 5 * 2);
  CHECK(targets > 300);
  INFO("sensor scans skipped: " << skipped_scans);
}

}  // namespace
}  // namespace fadelink::agents
