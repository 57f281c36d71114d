// Ground truth for evaluating an agent in its own frame.
//
// An agent is scored on the vehicles whose centre lies inside its BEV grid's x-y range and
// that at least `min_points` LiDAR rays of the connected agents hit this frame (summed over
// all agents: a vehicle nobody can see is not a target, one that only a collaborator sees is,
// which is what cooperation is for). The agent's own carrier is never a target.
#pragma once

#include <Eigen/Core>
#include <vector>

#include "fadelink/agents/sim/lidar.h"
#include "fadelink/agents/sim/scene.h"
#include "fadelink/core/bev_grid.h"
#include "fadelink/core/box.h"

namespace fadelink::agents {

// A world box in the frame of a level sensor at `world_from_sensor` (score 0).
core::Box3d BoxInSensorFrame(const Box3& world_box, const Eigen::Matrix4d& world_from_sensor);

// Adds one cloud's vehicle hits to `hits` (indexed by vehicle id, grown as needed).
void CountVehicleHits(const PointCloud& cloud, std::vector<int>* hits);

// The targets of `ego` (see above) in its true sensor frame; `vehicle_ids` (optional) gets
// each target's vehicle id, parallel to `out`.
void GroundTruthInSensorFrame(const SceneFrame& frame, const AgentState& ego,
                              const core::BevGrid& range, const std::vector<int>& hits,
                              int min_points, std::vector<core::Box3d>* out,
                              std::vector<int>* vehicle_ids = nullptr);

// The other agents' share of the visibility count, as cheap as the result allows. The result
// equals adding CountVehicleHits of a full Scan (with `lidar`'s options) of every other agent's
// sensor, in agent order, as far as GroundTruthInSensorFrame can tell: a vehicle whose centre is
// in `range` of `ego` gets a count >= min_points exactly when the full counts would give it one
// (other counts may stay lower). Exact because only rays that can hit a still-unseen candidate
// matter:
//   * once every candidate (vehicle in range, not the ego's carrier, below min_points) has
//     enough hits, the remaining sensors are not scanned;
//   * a sensor scans only the candidates and the boxes that could occlude one of them: boxes
//     whose angular interval from that sensor overlaps a candidate's and that start nearer than
//     the candidate ends. Any other box is never the first hit of a ray that would otherwise hit
//     a candidate, so removing it changes no candidate's hits.
// Thread safety: a reusable context (scratch, one Lidar); one per thread.
class VisibilityCounter {
 public:
  explicit VisibilityCounter(const LidarOptions& lidar) : lidar_(lidar) {}

  // `hits` already holds the ego's own scan (CountVehicleHits); the other agents' hits are added.
  void AddOtherAgents(const Scene& scene, const AgentState& ego, const core::BevGrid& range,
                      int min_points, std::vector<int>* hits);
  // Sensors scanned by the last call (for the timings).
  int last_scans() const { return last_scans_; }

 private:
  struct Arc {                 // a box seen from the current sensor
    double center_az, lo, hi;  // angular interval [center_az + lo, center_az + hi]
    double near, far;          // distance bounds of its footprint
  };
  Lidar lidar_;
  std::vector<Obstacle> kept_;
  std::vector<Arc> candidate_arcs_;
  std::vector<int32_t> candidates_;
  PointCloud cloud_;
  int last_scans_ = 0;
};

}  // namespace fadelink::agents
