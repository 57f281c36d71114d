#include "fadelink/agents/sim/lidar.h"

#include <catch2/catch.hpp>
#include <cmath>

#include "fadelink/core/pose.h"

namespace fadelink::agents {
namespace {

LidarOptions Exact() {
  LidarOptions o;
  o.range_noise = 0;
  return o;
}

Obstacle BoxAt(double x, double y, double l, double w, double h, int32_t label) {
  return {{x, y, h / 2, l, w, h, 0}, label};
}

int CountLabel(const PointCloud& pc, int32_t label) {
  int n = 0;
  for (int32_t l : pc.labels) n += l == label;
  return n;
}

TEST_CASE("a wall at a known distance gives the expected ranges", "[agents][lidar]") {
  Lidar lidar(Exact());
  const std::vector<Obstacle> wall = {BoxAt(10.5, 0, 1.0, 40.0, 10.0, kLabelBuilding)};
  PointCloud pc;
  lidar.Scan(core::LevelPose(0, 0, 1.8, 0), wall, 1, &pc);
  int on_axis = 0;
  for (size_t i = 0; i < pc.points.size(); ++i) {
    if (pc.labels[i] != kLabelBuilding) continue;
    const LidarPoint& p = pc.points[i];
    CHECK(p.x == Approx(10.0).margin(1e-3));  // every wall return lies on its face
    if (std::fabs(p.y) < 1e-4) {
      ++on_axis;
      const double el = std::atan2(p.z, p.x);
      CHECK(std::hypot(p.x, p.z) == Approx(10.0 / std::cos(el)).margin(1e-3));
    }
  }
  // Column 0 sees the wall with every beam above atan(-1.8 / 10) = -10.2 degrees: beams 12..31
  // of -25 + b * 40 / 31 degrees.
  CHECK(on_axis == 20);
}

TEST_CASE("a box behind a box is occluded", "[agents][lidar]") {
  Lidar lidar(Exact());
  const Obstacle front = BoxAt(10, 0, 2, 2, 2, 1), back = BoxAt(20, 0, 2, 2, 2, 2);
  PointCloud pc;
  const std::vector<Obstacle> both = {front, back}, only_back = {back};
  lidar.Scan(core::LevelPose(0, 0, 1.0, 0), both, 1, &pc);
  CHECK(CountLabel(pc, 1) > 50);
  CHECK(CountLabel(pc, 2) == 0);
  lidar.Scan(core::LevelPose(0, 0, 1.0, 0), only_back, 1, &pc);
  CHECK(CountLabel(pc, 2) > 20);
  // Seen from the side the back box is visible again.
  lidar.Scan(core::LevelPose(20, -15, 1.0, M_PI / 2), both, 1, &pc);
  CHECK(CountLabel(pc, 2) > 20);
}

TEST_CASE("ground returns lie on the ground at the expected distances", "[agents][lidar]") {
  const LidarOptions o = Exact();
  Lidar lidar(o);
  PointCloud pc;
  lidar.Scan(core::LevelPose(3, 4, 1.8, 0.7), {}, 1, &pc);
  int beams_hitting = 0;
  for (int b = 0; b < o.beams; ++b) {
    const double el =
        (o.min_elevation_deg + b * (o.max_elevation_deg - o.min_elevation_deg) / (o.beams - 1)) *
        M_PI / 180;
    if (el < 0 && 1.8 / std::sin(-el) <= o.max_range) ++beams_hitting;
  }
  CHECK(pc.points.size() == static_cast<size_t>(beams_hitting * o.columns()));
  double min_h = 1e9;
  for (const LidarPoint& p : pc.points) {
    CHECK(p.z == Approx(-1.8).margin(1e-3));
    min_h = std::min(min_h, std::hypot(double{p.x}, double{p.y}));
  }
  CHECK(min_h == Approx(1.8 / std::tan(25 * M_PI / 180)).margin(1e-3));
}

TEST_CASE("points are in the sensor frame", "[agents][lidar]") {
  Lidar lidar(Exact());
  // A wall north of a sensor that faces north is straight ahead (+x).
  const std::vector<Obstacle> wall = {BoxAt(0, 10.5, 40.0, 1.0, 10.0, kLabelBuilding)};
  PointCloud pc;
  lidar.Scan(core::LevelPose(0, 0, 1.8, M_PI / 2), wall, 1, &pc);
  REQUIRE(CountLabel(pc, kLabelBuilding) > 0);
  for (size_t i = 0; i < pc.points.size(); ++i)
    if (pc.labels[i] == kLabelBuilding) CHECK(pc.points[i].x == Approx(10.0).margin(1e-3));
}

TEST_CASE("range noise has its sigma and is reproducible by seed", "[agents][lidar]") {
  Lidar lidar{LidarOptions{}};
  PointCloud a, b, c;
  lidar.Scan(core::LevelPose(0, 0, 1.8, 0), {}, 42, &a);
  lidar.Scan(core::LevelPose(0, 0, 1.8, 0), {}, 42, &b);
  lidar.Scan(core::LevelPose(0, 0, 1.8, 0), {}, 43, &c);
  REQUIRE(a.points.size() == b.points.size());
  double sq = 0;
  bool differs = false;
  for (size_t i = 0; i < a.points.size(); ++i) {
    CHECK(a.points[i].x == b.points[i].x);
    differs |= a.points[i].x != c.points[i].x;
    // The noise moves points along their ray: the range error shows in the height.
    const double r = std::sqrt(a.points[i].x * a.points[i].x + a.points[i].y * a.points[i].y +
                               a.points[i].z * a.points[i].z);
    const double exact = r * 1.8 / -a.points[i].z;
    sq += (r - exact) * (r - exact);
  }
  CHECK(differs);
  CHECK(std::sqrt(sq / a.points.size()) == Approx(0.02).epsilon(0.1));
}

TEST_CASE("a scene scan sees vehicles, buildings and ground", "[agents][lidar]") {
  SceneOptions so;
  so.seed = 4;
  auto scene = Scene::Create(so);
  REQUIRE(scene.ok());
  std::vector<Obstacle> obstacles;
  const AgentState& agent = scene->frame().agents[0];
  CollectObstacles(*scene, agent.vehicle_id, &obstacles);
  CHECK(obstacles.size() == scene->buildings().size() + scene->frame().vehicles.size() - 1);
  Lidar lidar{LidarOptions{}};
  PointCloud pc;
  lidar.Scan(agent.world_from_sensor, obstacles, 1, &pc);
  CHECK(CountLabel(pc, kLabelGround) > 10000);
  CHECK(CountLabel(pc, kLabelBuilding) > 1000);
  CHECK(CountLabel(pc, agent.vehicle_id) == 0);  // never hits its own carrier
  int vehicle_points = 0;
  for (int32_t l : pc.labels) vehicle_points += l >= 0;
  CHECK(vehicle_points > 100);
}

}  // namespace
}  // namespace fadelink::agents
