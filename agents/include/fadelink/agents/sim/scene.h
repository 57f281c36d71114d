// Scene: a deterministic road world at 10 Hz for the simulated agents.
//
// The map is fixed: a 500 m east-west road with three lanes per direction crossing a 300 m
// north-south road with two lanes per direction at a four-way intersection at the origin;
// buildings line both roads and stand on all four corners, so vehicles around the corner are
// occluded. A traffic light alternates the two roads. Vehicles (cars, vans, trucks) follow lane
// routes (straight on, or turning left or right at the intersection), stop at red lights, keep
// their distance to whatever is ahead and re-enter at a road end when their route ends. A few of
// them are connected vehicles carrying a LiDAR; optionally a roadside unit is mounted high on a
// pole at the south-west corner (as in DAIR-V2X).
//
// Everything is a function of SceneOptions (seed included): every agent process runs its own
// copy of the same scene and sees the same world, so no world state is ever sent.
//
// World frame: x east, y north, z up, ground at z = 0, right-hand traffic. Sensors are level
// (no roll or pitch); sensor poses are 4x4 world-from-sensor transforms.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <vector>

#include "fadelink/core/status.h"

namespace fadelink::agents {

enum class VehicleClass : uint8_t { kCar = 0, kVan = 1, kTruck = 2 };

// Size ranges of each class (metres), inclusive; the scene draws sizes uniformly inside them.
struct SizeRange {
  double l_min, l_max, w_min, w_max, h_min, h_max;
};
SizeRange ClassSizeRange(VehicleClass cls);

// An upright box: centre (x, y, z), length along its heading, width, height, heading yaw
// (radians, counter-clockwise from +x).
struct Box3 {
  double x = 0, y = 0, z = 0;
  double l = 0, w = 0, h = 0;
  double yaw = 0;
};

struct Vehicle {
  int id = 0;
  VehicleClass cls = VehicleClass::kCar;
  Box3 box;
  double speed = 0;  // m/s
  int agent = -1;    // agent id when this vehicle is connected, else -1
};

enum class AgentKind : uint8_t { kVehicle = 0, kRoadsideUnit = 1 };

struct AgentState {
  int id = 0;
  AgentKind kind = AgentKind::kVehicle;
  int vehicle_id = -1;       // the vehicle carrying the sensor; -1 for the roadside unit
  double sensor_height = 0;  // sensor above the ground (m)
  Eigen::Matrix4d world_from_sensor = Eigen::Matrix4d::Identity();  // true pose
  // The pose the agent believes and sends: the true pose with pose noise when enabled.
  Eigen::Matrix4d reported_pose = Eigen::Matrix4d::Identity();
};

struct SceneOptions {
  uint64_t seed = 1;
  int num_vehicles = 40;  // 20..60, connected vehicles included
  int num_connected = 4;  // connected vehicles, 1..5
  bool roadside_unit = false;
  double rate_hz = 10.0;
  bool pose_noise = false;
  double pose_noise_m = 0.2;    // standard deviation of x and y
  double pose_noise_deg = 0.2;  // standard deviation of yaw
};

struct SceneFrame {
  int index = 0;
  double time = 0;                 // seconds since the start
  std::vector<Vehicle> vehicles;   // vehicles on the road this frame, sorted by id
  std::vector<AgentState> agents;  // by agent id: connected vehicles first, then the RSU
};

// A drivable axis-aligned rectangle of the road surface.
struct RoadRect {
  double x0, y0, x1, y1;
};

class Scene {
 public:
  // kInvalidArgument when a count or rate is out of range.
  static StatusOr<Scene> Create(const SceneOptions& options);

  const SceneOptions& options() const { return options_; }
  const SceneFrame& frame() const { return frame_; }
  const std::vector<Box3>& buildings() const { return buildings_; }
  const std::vector<RoadRect>& road() const { return road_; }
  int num_agents() const { return static_cast<int>(frame_.agents.size()); }

  // Advances the world by one period (1 / rate_hz).
  void Step();
  // Steps until frame().index == index (no-op when already there or past).
  void AdvanceTo(int index);

  // The traffic light (30 s cycle): the east-west road has green for [0, 18) s, the
  // north-south road for [20, 28) s, all red in between.
  bool GreenFor(bool main_road, double time) const;

  // True when (x, y) lies on the road surface (lanes and intersection).
  bool OnRoad(double x, double y) const;

  // Four-way-intersection map constants (metres).
  static constexpr double kLaneWidth = 3.5;
  static constexpr int kMainLanes = 3;   // per direction, east-west road
  static constexpr int kCrossLanes = 2;  // per direction, north-south road
  static constexpr double kMainHalfLength = 250.0;
  static constexpr double kCrossHalfLength = 150.0;

 private:
  struct Route {
    std::vector<Eigen::Vector2d> points;
    std::vector<double> s;            // arc length at each point
    std::vector<double> speed_limit;  // per segment (points[i] -> points[i + 1])
    double length = 0;
    bool main_road_entry = true;  // enters the intersection from the east-west road
    double stop_line = 0;         // arc length of the stop line before the intersection
  };
  struct Mover {
    Vehicle vehicle;
    int route = -1;  // -1: waiting to re-enter
    double s = 0;
    double desired_speed = 0;
  };

  Scene() = default;
  void BuildMap();
  void BuildRoutes();
  void PlaceVehicles(uint64_t* rng_state);
  void Pose(const Route& route, double s, Box3* box) const;
  double SpeedLimitAhead(const Route& route, double s, double horizon) const;
  bool EntryClear(const Route& route, double min_gap) const;
  void UpdateFrame();

  SceneOptions options_;
  std::vector<Box3> buildings_;
  std::vector<RoadRect> road_;
  std::vector<Route> routes_;
  std::vector<int> straight_routes_;
  std::vector<Mover> movers_;
  SceneFrame frame_;
  uint64_t rng_state_ = 0;
};

}  // namespace fadelink::agents
