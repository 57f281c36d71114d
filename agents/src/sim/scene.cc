#include "fadelink/agents/sim/scene.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <limits>
#include <string>

#include "fadelink/core/pose.h"
#include "sim/random.h"

namespace fadelink::agents {
namespace {

using internal::MixSeed;
using internal::Rng;

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kRightTurnRadius =
    5.0;  // largest radius keeping the outer lane off the curb is ~6 m
constexpr double kLeftTurnRadius = 8.0;  // keeps the arc inside the intersection box
constexpr double kRightTurnSpeed = 5.0;  // m/s
constexpr double kLeftTurnSpeed = 7.0;
constexpr double kSidewalk = 3.0;
constexpr double kAgentSpeed = 6.0;
constexpr double kRoofMount = 0.25;  // LiDAR above the vehicle's roof

struct Direction {
  Eigen::Vector2d d;  // heading
  int lanes;
  double half_length;
  Eigen::Vector2d right() const { return {d.y(), -d.x()}; }
};

// 0 eastbound, 1 westbound (main road); 2 northbound, 3 southbound (cross road).
Direction Dir(int k) {
  switch (k) {
    case 0:
      return {{1, 0}, Scene::kMainLanes, Scene::kMainHalfLength};
    case 1:
      return {{-1, 0}, Scene::kMainLanes, Scene::kMainHalfLength};
    case 2:
      return {{0, 1}, Scene::kCrossLanes, Scene::kCrossHalfLength};
    default:
      return {{0, -1}, Scene::kCrossLanes, Scene::kCrossHalfLength};
  }
}
// The direction whose heading is `h`.
int DirOf(const Eigen::Vector2d& h) {
  for (int k = 0; k < 4; ++k)
    if ((Dir(k).d - h).norm() < 1e-9) return k;
  FADELINK_CHECK(false, "heading is not one of the four road directions");
  return 0;
}
Eigen::Vector2d LaneCenter(const Direction& dir, int lane) {
  return dir.right() * ((lane + 0.5) * Scene::kLaneWidth);
}
double WrapAngle(double a) { return std::remainder(a, 2.0 * M_PI); }

}  // namespace

SizeRange ClassSizeRange(VehicleClass cls) {
  switch (cls) {
    case VehicleClass::kCar:
      return {3.8, 4.8, 1.7, 1.95, 1.4, 1.7};
    case VehicleClass::kVan:
      return {4.8, 5.8, 1.9, 2.1, 1.9, 2.5};
    case VehicleClass::kTruck:
      return {7.0, 10.0, 2.3, 2.55, 2.9, 3.6};
  }
  return {};
}

StatusOr<Scene> Scene::Create(const SceneOptions& options) {
  if (options.num_vehicles < 20 || options.num_vehicles > 60)
    return Status(
        StatusCode::kInvalidArgument,
        "scene: num_vehicles " + std::to_string(options.num_vehicles) + " outside 20..60");
  if (options.num_connected < 1 || options.num_connected > 5)
    return Status(
        StatusCode::kInvalidArgument,
        "scene: num_connected " + std::to_string(options.num_connected) + " outside 1..5");
  if (!(options.rate_hz > 0 && options.rate_hz <= 100))
    return Status(StatusCode::kInvalidArgument, "scene: rate_hz must be in (0, 100]");
  if (options.pose_noise && !(options.pose_noise_m >= 0 && options.pose_noise_deg >= 0))
    return Status(StatusCode::kInvalidArgument, "scene: pose noise must be non-negative");
  Scene scene;
  scene.options_ = options;
  scene.rng_state_ = MixSeed(options.seed, 0x5CE7E);
  scene.BuildMap();
  scene.BuildRoutes();
  uint64_t place_state = MixSeed(options.seed, 0x91ACE);
  scene.PlaceVehicles(&place_state);
  scene.UpdateFrame();
  return scene;
}

void Scene::BuildMap() {
  const double main_half_width = kMainLanes * kLaneWidth;
  const double cross_half_width = kCrossLanes * kLaneWidth;
  road_ = {{-kMainHalfLength, -main_half_width, kMainHalfLength, main_half_width},
           {-cross_half_width, -kCrossHalfLength, cross_half_width, kCrossHalfLength}};

  // Buildings behind a sidewalk on both roads, one on each corner first.
  Rng rng(MixSeed(options_.seed, 0xB1D));
  const double x_front = cross_half_width + kSidewalk;  // first x off the cross road
  const double y_front = main_half_width + kSidewalk;   // first y off the main road
  for (int sx : {-1, 1}) {
    for (int sy : {-1, 1}) {
      double corner_depth = 0;
      for (double x = x_front; x < 200.0;) {
        const double length = rng.Uniform(18, 40), depth = rng.Uniform(15, 30);
        const double height = rng.Uniform(8, 25);
        if (corner_depth == 0) corner_depth = depth;
        buildings_.push_back({sx * (x + length / 2), sy * (y_front + depth / 2), height / 2, length,
                              depth, height, 0});
        x += length + rng.Uniform(6, 15);
      }
      // Along the cross road; at most 20 m deep so they stay clear of the second main-road
      // building, which starts at least 24 m further out.
      for (double y = y_front + corner_depth + rng.Uniform(6, 12); y < 140.0;) {
        const double length = rng.Uniform(15, 30), depth = rng.Uniform(12, 20);
        const double height = rng.Uniform(8, 25);
        buildings_.push_back({sx * (x_front + depth / 2), sy * (y + length / 2), height / 2, depth,
                              length, height, 0});
        y += length + rng.Uniform(6, 15);
      }
    }
  }
}

void Scene::BuildRoutes() {
  auto add_route = [this](std::vector<Eigen::Vector2d> points, std::vector<double> limits,
                          const Direction& in) {
    Route r;
    r.main_road_entry = in.lanes == kMainLanes;
    // The stop line is 1 m before the crossing road's edge.
    r.stop_line =
        in.half_length - ((r.main_road_entry ? kCrossLanes : kMainLanes) * kLaneWidth + 1.0);
    r.points = std::move(points);
    r.speed_limit = std::move(limits);
    r.s.resize(r.points.size());
    r.s[0] = 0;
    for (size_t i = 1; i < r.points.size(); ++i)
      r.s[i] = r.s[i - 1] + (r.points[i] - r.points[i - 1]).norm();
    r.length = r.s.back();
    routes_.push_back(std::move(r));
    return static_cast<int>(routes_.size()) - 1;
  };
  // Straight routes first, indexed direction-major then lane, so agents can name theirs.
  for (int k = 0; k < 4; ++k) {
    const Direction dir = Dir(k);
    for (int lane = 0; lane < dir.lanes; ++lane) {
      const Eigen::Vector2d p = LaneCenter(dir, lane);
      straight_routes_.push_back(
          add_route({p - dir.d * dir.half_length, p + dir.d * dir.half_length}, {kInf}, dir));
    }
  }
  // Turns: right from the outer lane into the outer lane, left from the inner into the inner.
  for (int k = 0; k < 4; ++k) {
    const Direction in = Dir(k);
    for (bool right : {true, false}) {
      const Direction out = Dir(DirOf(right ? in.right() : Eigen::Vector2d(-in.right())));
      const Eigen::Vector2d p0 = LaneCenter(in, right ? in.lanes - 1 : 0);
      const Eigen::Vector2d p1 = LaneCenter(out, right ? out.lanes - 1 : 0);
      const double radius = right ? kRightTurnRadius : kLeftTurnRadius;
      // The lanes are perpendicular: their centre lines meet at q.
      const Eigen::Vector2d q = p0 + in.d * (p1 - p0).dot(in.d);
      const Eigen::Vector2d a = q - in.d * radius, b = q + out.d * radius;
      const Eigen::Vector2d center =
          a + (right ? in.right() : Eigen::Vector2d(-in.right())) * radius;
      std::vector<Eigen::Vector2d> pts = {p0 - in.d * in.half_length, a};
      std::vector<double> limits = {kInf};
      const double start = std::atan2(a.y() - center.y(), a.x() - center.x());
      constexpr int kArcSegments = 12;
      for (int i = 1; i <= kArcSegments; ++i) {
        const double ang = start + (right ? -1.0 : 1.0) * (M_PI / 2) * i / kArcSegments;
        pts.push_back(center + radius * Eigen::Vector2d(std::cos(ang), std::sin(ang)));
        limits.push_back(right ? kRightTurnSpeed : kLeftTurnSpeed);
      }
      pts.back() = b;  // exact end of the arc
      pts.push_back(p1 + out.d * out.half_length);
      limits.push_back(kInf);
      add_route(std::move(pts), std::move(limits), in);
    }
  }
}

void Scene::Pose(const Route& route, double s, Box3* box) const {
  s = std::clamp(s, 0.0, route.length);
  size_t i = std::upper_bound(route.s.begin(), route.s.end(), s) - route.s.begin();
  i = std::clamp<size_t>(i, 1, route.points.size() - 1);
  const Eigen::Vector2d p0 = route.points[i - 1], p1 = route.points[i];
  const double seg = route.s[i] - route.s[i - 1];
  const double t = seg > 0 ? (s - route.s[i - 1]) / seg : 0.0;
  const Eigen::Vector2d p = p0 + (p1 - p0) * t;
  box->x = p.x();
  box->y = p.y();
  box->z = box->h / 2;
  box->yaw = std::atan2(p1.y() - p0.y(), p1.x() - p0.x());
}

double Scene::SpeedLimitAhead(const Route& route, double s, double horizon) const {
  double limit = kInf;
  for (size_t i = 0; i + 1 < route.points.size(); ++i)
    if (route.s[i + 1] >= s && route.s[i] <= s + horizon)
      limit = std::min(limit, route.speed_limit[i]);
  return limit;
}

bool Scene::EntryClear(const Route& route, double min_gap) const {
  for (const Mover& m : movers_) {
    if (m.route < 0) continue;
    if (std::hypot(m.vehicle.box.x - route.points[0].x(), m.vehicle.box.y - route.points[0].y()) <
        min_gap)
      return false;
  }
  return true;
}

void Scene::PlaceVehicles(uint64_t* rng_state) {
  Rng rng(*rng_state);
  auto draw_size = [&rng](VehicleClass cls, Box3* box) {
    const SizeRange r = ClassSizeRange(cls);
    box->l = rng.Uniform(r.l_min, r.l_max);
    box->w = rng.Uniform(r.w_min, r.w_max);
    box->h = rng.Uniform(r.h_min, r.h_max);
  };
  // Connected vehicles start on straight lanes approaching the intersection from different
  // sides, so that they see into each other's occluded corners.
  struct Start {
    int dir, lane;
    double distance;  // before the intersection centre
  };
  constexpr Start kAgentStarts[5] = {{0, 1, 40}, {1, 0, 35}, {2, 0, 45}, {3, 1, 35}, {0, 2, 65}};
  int first_straight[4] = {0, 0, 0, 0};
  for (int k = 1; k < 4; ++k) first_straight[k] = first_straight[k - 1] + Dir(k - 1).lanes;

  for (int id = 0; id < options_.num_vehicles; ++id) {
    Mover m;
    m.vehicle.id = id;
    if (id < options_.num_connected) {
      const Start st = kAgentStarts[id];
      m.vehicle.cls = VehicleClass::kCar;
      m.vehicle.agent = id;
      draw_size(m.vehicle.cls, &m.vehicle.box);
      m.route = straight_routes_[first_straight[st.dir] + st.lane];
      m.s = Dir(st.dir).half_length - st.distance;
      m.desired_speed = kAgentSpeed;
    } else {
      const double u = rng.Uniform();
      m.vehicle.cls =
          u < 0.7 ? VehicleClass::kCar : (u < 0.9 ? VehicleClass::kVan : VehicleClass::kTruck);
      draw_size(m.vehicle.cls, &m.vehicle.box);
      const double vmax = m.vehicle.cls == VehicleClass::kTruck ? 10.0 : 14.0;
      m.desired_speed = rng.Uniform(vmax - 5.0, vmax);
      // Rejection sampling for a free spot at least 12 m from every placed vehicle.
      for (int attempt = 0; attempt < 1000; ++attempt) {
        const int route = rng.Index(static_cast<int>(routes_.size()));
        const double s = rng.Uniform(0, routes_[route].length);
        Box3 probe = m.vehicle.box;
        Pose(routes_[route], s, &probe);
        bool clear = true;
        for (const Mover& other : movers_)
          if (std::hypot(other.vehicle.box.x - probe.x, other.vehicle.box.y - probe.y) < 12.0)
            clear = false;
        if (clear) {
          m.route = route;
          m.s = s;
          break;
        }
      }
    }
    if (m.route >= 0) Pose(routes_[m.route], m.s, &m.vehicle.box);
    m.vehicle.speed = m.desired_speed * 0.8;
    movers_.push_back(m);
  }
  *rng_state = rng.Next();
}

void Scene::Step() {
  const double dt = 1.0 / options_.rate_hz;
  const size_t n = movers_.size();
  std::vector<double> target(n, 0.0);
  // Targets from the current state of everyone (simultaneous update, order-independent).
  for (size_t i = 0; i < n; ++i) {
    const Mover& me = movers_[i];
    if (me.route < 0) continue;
    const Box3& b = me.vehicle.box;
    const double c = std::cos(b.yaw), s = std::sin(b.yaw);
    double gap = kInf;
    for (size_t j = 0; j < n; ++j) {
      if (j == i || movers_[j].route < 0) continue;
      const Box3& o = movers_[j].vehicle.box;
      // Oncoming traffic never blocks (no deadlock between a left turner and oncoming cars).
      if (std::fabs(WrapAngle(o.yaw - b.yaw)) > 2.0) continue;
      const double dx = c * (o.x - b.x) + s * (o.y - b.y);
      const double dy = -s * (o.x - b.x) + c * (o.y - b.y);
      if (dx <= 0 || dx > 60 || std::fabs(dy) > (b.w + o.w) / 2 + 0.4) continue;
      gap = std::min(gap, dx - (b.l + o.l) / 2);
    }
    // A red light is a standing leader at the stop line (only before it, and only when the
    // vehicle can still stop: closer than 3 m it drives on).
    const Route& route = routes_[me.route];
    const double to_stop = route.stop_line - me.s - b.l / 2;
    if (to_stop > -0.5 && !GreenFor(route.main_road_entry, frame_.time)) {
      const double braking = me.vehicle.speed * me.vehicle.speed / (2 * 6.0);
      if (to_stop + 2.5 > braking - 3.0) gap = std::min(gap, to_stop + 2.5);
    }
    const double safe = gap == kInf ? kInf : std::max(0.0, (gap - 2.5) / 1.0);
    target[i] = std::min({me.desired_speed, SpeedLimitAhead(routes_[me.route], me.s, 15.0), safe});
  }
  Rng rng(rng_state_);
  for (size_t i = 0; i < n; ++i) {
    Mover& m = movers_[i];
    if (m.route < 0) {
      // Waiting vehicles re-enter on a random route whose entry is clear.
      const int route = rng.Index(static_cast<int>(routes_.size()));
      if (EntryClear(routes_[route], 15.0)) {
        m.route = route;
        m.s = 0;
        m.vehicle.speed = m.desired_speed * 0.8;
        Pose(routes_[route], 0, &m.vehicle.box);
      }
      continue;
    }
    double& v = m.vehicle.speed;
    v = std::max(0.0, v + std::clamp(target[i] - v, -8.0 * dt, 3.0 * dt));
    m.s += v * dt;
    if (m.s >= routes_[m.route].length) {
      if (m.vehicle.agent >= 0) {
        // A connected vehicle restarts its own lane (it must always have a pose), or waits at
        // the road end until the entry is clear.
        if (EntryClear(routes_[m.route], 15.0)) {
          m.s = 0;
        } else {
          m.s = routes_[m.route].length;
          v = 0;
        }
      } else {
        m.route = -1;
        continue;
      }
    }
    Pose(routes_[m.route], m.s, &m.vehicle.box);
  }
  rng_state_ = rng.Next();
  ++frame_.index;
  UpdateFrame();
}

void Scene::AdvanceTo(int index) {
  while (frame_.index < index) Step();
}

bool Scene::GreenFor(bool main_road, double time) const {
  const double t = std::fmod(time, 30.0);
  return main_road ? t < 18.0 : (t >= 20.0 && t < 28.0);
}

bool Scene::OnRoad(double x, double y) const {
  for (const RoadRect& r : road_)
    if (x >= r.x0 && x <= r.x1 && y >= r.y0 && y <= r.y1) return true;
  return false;
}

void Scene::UpdateFrame() {
  frame_.time = frame_.index / options_.rate_hz;
  frame_.vehicles.clear();
  frame_.agents.clear();
  for (const Mover& m : movers_)
    if (m.route >= 0) frame_.vehicles.push_back(m.vehicle);
  for (const Mover& m : movers_) {
    if (m.vehicle.agent < 0) continue;
    AgentState a;
    a.id = m.vehicle.agent;
    a.kind = AgentKind::kVehicle;
    a.vehicle_id = m.vehicle.id;
    a.sensor_height = m.vehicle.box.h + kRoofMount;
    a.world_from_sensor =
        core::LevelPose(m.vehicle.box.x, m.vehicle.box.y, a.sensor_height, m.vehicle.box.yaw);
    frame_.agents.push_back(a);
  }
  if (options_.roadside_unit) {
    AgentState a;
    a.id = static_cast<int>(frame_.agents.size());
    a.kind = AgentKind::kRoadsideUnit;
    a.sensor_height = 6.0;
    // On the south-west corner's sidewalk, looking into the intersection.
    a.world_from_sensor = core::LevelPose(-9.0, -12.0, a.sensor_height, M_PI / 4);
    frame_.agents.push_back(a);
  }
  for (AgentState& a : frame_.agents) {
    a.reported_pose = a.world_from_sensor;
    if (!options_.pose_noise) continue;
    Rng rng(MixSeed(options_.seed, static_cast<uint64_t>(frame_.index), 1000 + a.id));
    const double dx = rng.Normal() * options_.pose_noise_m;
    const double dy = rng.Normal() * options_.pose_noise_m;
    const double dyaw = rng.Normal() * options_.pose_noise_deg * M_PI / 180.0;
    const Eigen::Matrix4d& t = a.world_from_sensor;
    a.reported_pose = core::LevelPose(t(0, 3) + dx, t(1, 3) + dy, t(2, 3), core::PoseYaw(t) + dyaw);
  }
}

}  // namespace fadelink::agents
