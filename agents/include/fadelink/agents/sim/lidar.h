// Simulated spinning LiDAR: ray casting against the ground plane and upright boxes
// (buildings, vehicles), nearest hit wins, so what is behind a box is occluded.
//
// How it stays fast (about 57,600 rays per scan): a level sensor and upright boxes make the
// horizontal part of a ray independent of its elevation. Per scan every box within range is
// binned by the azimuth interval its footprint covers; per azimuth column each candidate box
// gets one 2-D slab test (the horizontal distances where the column enters and leaves the
// footprint), and each of the column's beams then needs only a 1-D height-interval test.
//
// Thread safety: a Lidar is a reusable context (scratch buffers); use one per thread.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <span>
#include <utility>
#include <vector>

#include "fadelink/agents/sim/scene.h"
#include "fadelink/core/status.h"

namespace fadelink::agents {

struct LidarOptions {
  int beams = 32;
  double min_elevation_deg = -25.0;
  double max_elevation_deg = 15.0;
  double azimuth_step_deg = 0.2;  // 1800 columns
  double max_range = 120.0;       // m
  double min_range = 0.5;         // returns closer than this are dropped
  double range_noise = 0.02;      // standard deviation (m), Gaussian

  Status Validate() const;
  int columns() const;
};

// Point labels (PointCloud::labels): a vehicle id (>= 0) or one of these.
inline constexpr int32_t kLabelGround = -1;
inline constexpr int32_t kLabelBuilding = -2;

struct LidarPoint {
  float x, y, z;  // sensor frame (m)
};

struct PointCloud {
  std::vector<LidarPoint> points;
  std::vector<int32_t> labels;  // what each ray hit: vehicle id, kLabelGround, kLabelBuilding
  void Clear() {
    points.clear();
    labels.clear();
  }
};

// Something a ray can hit: an upright box in the world frame (box.z is its centre height).
struct Obstacle {
  Box3 box;
  int32_t label = kLabelBuilding;
};

// Buildings and the vehicles of `frame`, leaving out the vehicle `skip_vehicle_id` (the
// sensor's own carrier; -1 keeps all).
void CollectObstacles(const Scene& scene, int skip_vehicle_id, std::vector<Obstacle>* out);

class Lidar {
 public:
  // REQUIRES: options.Validate().ok().
  explicit Lidar(const LidarOptions& options);

  const LidarOptions& options() const { return options_; }

  // Casts every ray from a level sensor at `world_from_sensor` (only its yaw and translation
  // are used) against the ground z = 0 and `obstacles`, and writes the returns into `out` in
  // the sensor frame. Range noise is drawn from `noise_seed`, so equal inputs give equal
  // clouds. A box containing the sensor's footprint position is ignored.
  void Scan(const Eigen::Matrix4d& world_from_sensor, std::span<const Obstacle> obstacles,
            uint64_t noise_seed, PointCloud* out);

 private:
  struct Candidate {
    float cx, cy;  // box centre, sensor frame
    float cos_yaw, sin_yaw;
    float half_l, half_w;
    float z_lo, z_hi;  // relative to the sensor
    int32_t label;
  };
  // Scan's steps (lidar.cc).
  void CollectCandidates(const Eigen::Matrix4d& world_from_sensor,
                         std::span<const Obstacle> obstacles);
  void BuildColumnLists();
  LidarOptions options_;
  std::vector<float> beam_tan_, beam_cos_, beam_sin_;
  std::vector<float> col_cos_, col_sin_;
  std::vector<Candidate> candidates_;
  std::vector<std::pair<int, int>> col_ranges_;            // per candidate: first column, count
  std::vector<int32_t> col_start_, col_items_, col_fill_;  // CSR: candidates per column
};

}  // namespace fadelink::agents
