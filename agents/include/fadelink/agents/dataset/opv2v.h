// The OPV2V dataset format (OpenCDA's data dumper, read by OpenCOOD; V2XSet, V2V4Real and
// OPV2V-H share it), written from the simulator and read back for replay.
//
// Layout, one folder per scenario:
//   <root>/<split>/<scenario>/data_protocol.yaml     what made the scenario (FadeLink: the
//                                                    scene and LiDAR options)
//   <root>/<split>/<scenario>/<cav_id>/<frame>.pcd   the agent's LiDAR sweep in its sensor frame
//                                                    (pcd.h: ASCII x y z rgb, intensity as red)
//   <root>/<split>/<scenario>/<cav_id>/<frame>.yaml  its metadata (below)
// split: train, validate or test; cav_id: the carrying vehicle's id, roadside units negative
// (-1, -2, ...); frame: a CARLA-like frame counter "%06d" (OpenCDA dumps every second 20 Hz tick
// after 60 warm-up ticks: FadeLink writes 60 + 2 * scene frame), the same names in every agent.
//
// Frame yaml (the fields OpenCOOD's loader reads; poses [x, y, z, roll, yaw, pitch], metres and
// degrees, world frame; rotation as OpenCOOD's x_to_world):
//   lidar_pose, true_ego_pos, predicted_ego_pos   the sensor; the vehicle (its base, z = ground);
//                                                 the localised vehicle (FadeLink: the reported
//                                                 pose's vehicle, pose noise included)
//   ego_speed                                     km/h
//   vehicles: {id: {location: [x, y, z], center: [dx, dy, dz], angle: [roll, yaw, pitch],
//                   extent: [l/2, w/2, h/2], speed}}   vehicles this agent's LiDAR hits (not its
//                                                 own carrier); box centre = location + center,
//                                                 added without rotation (OpenCOOD's
//                                                 project_world_objects); speed km/h
//   fadelink_targets: [ids]                       FadeLink only (OpenCOOD ignores it): the ids the
//                                                 live agent scored as its targets this frame
//
// Reading (Opv2vScenario): the agents are the scenario's CAV folders in OpenCOOD's order (names
// sorted as strings, the ego first; roadside units, negative, last); the frames are the ego's
// yaml names, and every agent must have each of them.
#pragma once

#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "fadelink/agents/dataset/training_export.h"
#include "fadelink/agents/dataset/yaml_lite.h"
#include "fadelink/agents/sim/lidar.h"
#include "fadelink/core/box.h"
#include "fadelink/core/status.h"

namespace fadelink::agents {

// Writes the OPV2V format for the seeds of `options` (training_export.h; the splits are named
// train / validate / test here, grid and gt_min_points choose fadelink_targets as the agents
// would). Errors as ExportTrainingData's; every file is written as <name>.partial and renamed,
// and data_protocol.yaml last, so a scenario without it is incomplete.
StatusOr<TrainingExportSummary> ExportOpv2v(const TrainingExportOptions& options);

// [x, y, z, roll, yaw, pitch] (degrees) -> world-from-x, as OpenCOOD's x_to_world.
Eigen::Matrix4d Opv2vPoseMatrix(const std::array<double, 6>& pose);

struct Opv2vVehicle {
  int64_t id = 0;
  std::array<double, 3> location{}, center{}, angle{}, extent{};
  double speed = 0;
};

struct Opv2vFrameYaml {
  std::array<double, 6> lidar_pose{}, true_ego_pos{}, predicted_ego_pos{};
  double ego_speed = 0;
  std::vector<Opv2vVehicle> vehicles;  // in file order
  bool has_targets = false;
  std::vector<int64_t> targets;  // fadelink_targets
};

// Reads the fields above from a parsed frame yaml. kParseError naming `name`, the line and the
// field for a missing or malformed field; kOutOfRange for a non-finite pose or box value.
// Other fields (camera*, plan_trajectory, ...) are ignored.
Status ParseOpv2vFrame(const YamlNode& root, const std::string& name, Opv2vFrameYaml* out);
Status ReadOpv2vFrame(const std::string& path, Opv2vFrameYaml* out);

struct Opv2vAgent {
  std::string cav_id;  // folder name
  bool rsu = false;    // negative id
  std::string dir;
};

// How the targets of an ego are built from the frame yamls.
enum class Opv2vTargets : uint8_t {
  // As OpenCOOD's intermediate / early fusion loaders: every agent whose lidar_pose is within
  // com_range (x-y) of the ego's contributes its vehicles, projected into the ego's LiDAR frame;
  // a box is kept when all 8 corners are inside the evaluation range (GT_RANGE), and a vehicle id
  // listed by several agents is taken from the first in agent order (the ego first). The ego's
  // own vehicle is a target when a neighbour lists it, as there.
  kOpenCood = 0,
  // The ids in the ego yaml's fadelink_targets (what the live agent scored), boxes from whichever
  // agent lists the vehicle; no range filter (the live agent applied its own).
  kRecorded = 1,
};
StatusOr<Opv2vTargets> ParseOpv2vTargets(const std::string& name);  // "opencood" | "recorded"

struct Opv2vTargetOptions {
  Opv2vTargets rule = Opv2vTargets::kOpenCood;
  double com_range = 70.0;  // OpenCOOD's COM_RANGE (m)
  // OpenCOOD's GT_RANGE [x, y, z min; x, y, z max] in the ego's LiDAR frame. For a roadside unit
  // as the ego (never one in OpenCOOD) z is measured from 1.9 m above its ground instead (a
  // CAV's roof LiDAR in OPV2V), else its pole height would put every vehicle below the range.
  std::array<double, 6> range{-140, -40, -3, 140, 40, 1};
};

// One agent's frame, read for replay.
struct Opv2vAgentFrame {
  PointCloud cloud;  // sensor frame, labels empty
  size_t dropped_points = 0;
  Eigen::Matrix4d world_from_sensor = Eigen::Matrix4d::Identity();
  double sensor_height = 0;          // lidar_pose z - true_ego_pos z (1.9 m when that is < 0.3 m)
  std::vector<core::Box3d> targets;  // in the sensor frame
  std::vector<int64_t> target_ids;
  std::vector<uint8_t> unseen;  // per target: not in this agent's own vehicles list
};

class Opv2vScenario {
 public:
  // `dir` is a scenario folder (holding CAV folders) or a folder of scenarios (the first in
  // name order is taken). kNotFound for no such folder, no CAV folder, or no frame; kParseError
  // for a folder name that is not an integer id; kCorrupt when a CAV folder lacks a frame of the
  // ego's or has frames the ego lacks (naming the folder and frame).
  static StatusOr<Opv2vScenario> Open(const std::string& dir);

  const std::string& dir() const { return dir_; }
  const std::vector<Opv2vAgent>& agents() const { return agents_; }
  const std::vector<std::string>& frames() const { return frames_; }  // names, in order
  int num_agents() const { return static_cast<int>(agents_.size()); }
  int num_frames() const { return static_cast<int>(frames_.size()); }

  // Agent `agent`'s frame `frame`: its points, pose and targets (every agent's yaml is read for
  // them). Errors from the readers, naming the file; the caller skips such a frame.
  Status Load(int agent, int frame, const Opv2vTargetOptions& targets, Opv2vAgentFrame* out) const;

 private:
  std::string dir_;
  std::vector<Opv2vAgent> agents_;
  std::vector<std::string> frames_;
};

}  // namespace fadelink::agents
