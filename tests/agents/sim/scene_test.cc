#include "fadelink/agents/sim/scene.h"

#include <catch2/catch.hpp>
#include <cmath>

#include "fadelink/core/pose.h"

namespace fadelink::agents {
namespace {

Scene MakeScene(uint64_t seed, int vehicles = 40, int connected = 4, bool rsu = true,
                bool noise = false) {
  SceneOptions o;
  o.seed = seed;
  o.num_vehicles = vehicles;
  o.num_connected = connected;
  o.roadside_unit = rsu;
  o.pose_noise = noise;
  auto s = Scene::Create(o);
  REQUIRE(s.ok());
  return std::move(s).value();
}

bool SameBox(const Box3& a, const Box3& b) {
  return a.x == b.x && a.y == b.y && a.z == b.z && a.l == b.l && a.w == b.w && a.h == b.h &&
         a.yaw == b.yaw;
}

TEST_CASE("same seed gives the same world, another seed another one", "[agents][scene]") {
  Scene a = MakeScene(7), b = MakeScene(7), c = MakeScene(8);
  a.AdvanceTo(120);
  b.AdvanceTo(120);
  c.AdvanceTo(120);
  REQUIRE(a.frame().vehicles.size() == b.frame().vehicles.size());
  for (size_t i = 0; i < a.frame().vehicles.size(); ++i) {
    CHECK(a.frame().vehicles[i].id == b.frame().vehicles[i].id);
    CHECK(SameBox(a.frame().vehicles[i].box, b.frame().vehicles[i].box));
  }
  REQUIRE(a.buildings().size() == b.buildings().size());
  for (size_t i = 0; i < a.buildings().size(); ++i)
    CHECK(SameBox(a.buildings()[i], b.buildings()[i]));
  bool differs = a.frame().vehicles.size() != c.frame().vehicles.size();
  for (size_t i = 0; !differs && i < a.frame().vehicles.size(); ++i)
    differs = !SameBox(a.frame().vehicles[i].box, c.frame().vehicles[i].box);
  CHECK(differs);
}

TEST_CASE("vehicles stay on the road and keep moving", "[agents][scene]") {
  Scene s = MakeScene(3, 60, 5);
  for (int f = 0; f < 400; ++f) {
    for (const Vehicle& v : s.frame().vehicles) {
      INFO("frame " << f << " vehicle " << v.id << " at " << v.box.x << ", " << v.box.y);
      REQUIRE(s.OnRoad(v.box.x, v.box.y));
      CHECK(v.box.z == Approx(v.box.h / 2));
    }
    s.Step();
  }
  // Connected vehicles drive: agent 0 moved from its start.
  Scene fresh = MakeScene(3, 60, 5);
  const auto& p0 = fresh.frame().agents[0].world_from_sensor;
  const auto& p1 = s.frame().agents[0].world_from_sensor;
  const double distance = std::hypot(p1(0, 3) - p0(0, 3), p1(1, 3) - p0(1, 3));
  CHECK(distance > 50.0);
}

TEST_CASE("sizes lie in their class ranges and counts match the options", "[agents][scene]") {
  Scene s = MakeScene(11, 50, 3);
  CHECK(s.frame().vehicles.size() == 50);  // the first frame places everyone
  int classes[3] = {0, 0, 0};
  for (const Vehicle& v : s.frame().vehicles) {
    const SizeRange r = ClassSizeRange(v.cls);
    CHECK(v.box.l >= r.l_min);
    CHECK(v.box.l <= r.l_max);
    CHECK(v.box.w >= r.w_min);
    CHECK(v.box.w <= r.w_max);
    CHECK(v.box.h >= r.h_min);
    CHECK(v.box.h <= r.h_max);
    ++classes[static_cast<int>(v.cls)];
  }
  CHECK(classes[0] > 0);
  CHECK(classes[1] + classes[2] > 0);
  REQUIRE(s.num_agents() == 4);  // three vehicles and the roadside unit
  CHECK(s.frame().agents[3].kind == AgentKind::kRoadsideUnit);
  CHECK(s.frame().agents[3].sensor_height == Approx(6.0));
  for (int i = 0; i < 3; ++i) {
    const AgentState& a = s.frame().agents[i];
    CHECK(a.vehicle_id == i);
    CHECK(s.frame().vehicles[i].agent == i);
    CHECK(a.world_from_sensor(2, 3) == Approx(s.frame().vehicles[i].box.h + 0.25));
  }
}

TEST_CASE("buildings stand off the road, on all four corners", "[agents][scene]") {
  Scene s = MakeScene(5);
  int corners[4] = {0, 0, 0, 0};
  for (const Box3& b : s.buildings()) {
    for (int k = 0; k < 4; ++k) {
      const double px = b.x + ((k & 1) ? 0.5 : -0.5) * b.l, py = b.y + ((k & 2) ? 0.5 : -0.5) * b.w;
      CHECK_FALSE(s.OnRoad(px, py));
    }
    if (std::fabs(b.x) < 60 && std::fabs(b.y) < 60)
      ++corners[(b.x > 0 ? 1 : 0) + (b.y > 0 ? 2 : 0)];
  }
  for (int q = 0; q < 4; ++q) CHECK(corners[q] >= 1);
}

TEST_CASE("pose noise perturbs the reported pose by about its sigma", "[agents][scene]") {
  Scene clean = MakeScene(9, 30, 5, false, false);
  Scene noisy = MakeScene(9, 30, 5, false, true);
  double sum_sq = 0, yaw_sq = 0;
  int n = 0;
  for (int f = 0; f < 100; ++f) {
    for (int a = 0; a < 5; ++a) {
      const auto& t = noisy.frame().agents[a].world_from_sensor;
      const auto& r = noisy.frame().agents[a].reported_pose;
      CHECK(t == clean.frame().agents[a].world_from_sensor);  // noise never moves the world
      CHECK(clean.frame().agents[a].reported_pose == t);
      sum_sq += std::pow(r(0, 3) - t(0, 3), 2) + std::pow(r(1, 3) - t(1, 3), 2);
      yaw_sq += std::pow(std::remainder(core::PoseYaw(r) - core::PoseYaw(t), 2 * M_PI), 2);
      n += 1;
    }
    clean.Step();
    noisy.Step();
  }
  CHECK(std::sqrt(sum_sq / (2 * n)) == Approx(0.2).epsilon(0.15));
  CHECK(std::sqrt(yaw_sq / n) * 180 / M_PI == Approx(0.2).epsilon(0.15));
}

TEST_CASE("the traffic light queues the cross road on red and releases it on green",
          "[agents][scene]") {
  Scene s = MakeScene(6, 60, 4);
  auto queued = [&s] {
    int n = 0;
    for (const Vehicle& v : s.frame().vehicles)
      if (std::fabs(std::cos(v.box.yaw)) < 0.2 && std::fabs(v.box.x) < 7 &&
          std::fabs(v.box.y) > 10.5 && std::fabs(v.box.y) < 80 && v.speed < 0.5)
        ++n;
    return n;
  };
  CHECK(s.GreenFor(true, 5.0));
  CHECK_FALSE(s.GreenFor(false, 5.0));
  CHECK(s.GreenFor(false, 24.0));
  CHECK_FALSE(s.GreenFor(true, 19.0));
  s.AdvanceTo(160);  // 16 s: red for the cross road since the start
  const int on_red = queued();
  CHECK(on_red >= 2);
  s.AdvanceTo(270);  // 27 s: green for 7 s
  CHECK(queued() < on_red);
}

TEST_CASE("bad options are rejected with kInvalidArgument", "[agents][scene]") {
  SceneOptions o;
  o.num_vehicles = 10;
  CHECK(Scene::Create(o).status().code() == StatusCode::kInvalidArgument);
  o.num_vehicles = 40;
  o.num_connected = 6;
  CHECK(Scene::Create(o).status().code() == StatusCode::kInvalidArgument);
  o.num_connected = 2;
  o.rate_hz = 0;
  CHECK(Scene::Create(o).status().code() == StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace fadelink::agents
