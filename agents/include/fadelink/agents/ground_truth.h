// Ground truth for evaluating an agent in its own frame.
//
// An agent is scored on the vehicles whose centre lies inside its BEV grid's x-y range and
// that at least `min_points` LiDAR rays of the connected agents hit this frame (summed over
// all agents: a vehicle nobody can see is not a target, one that only a collaborator sees is,
// which is what cooperation is for). The agent's own carrier is never a target.
#pragma once

#include <vector>

#include <Eigen/Core>

#include "fadelink/agents/lidar.h"
#include "fadelink/agents/scene.h"
#include "fadelink/core/bev_grid.h"
#include "fadelink/core/detection.h"

namespace fadelink::agents {

// A world box in the frame of a level sensor at `world_from_sensor` (score 0).
core::Box3d BoxInSensorFrame(const Box3& world_box, const Eigen::Matrix4d& world_from_sensor);

// Adds one cloud's vehicle hits to `hits` (indexed by vehicle id, grown as needed).
void CountVehicleHits(const PointCloud& cloud, std::vector<int>* hits);

// The targets of `ego` (see above) in its true sensor frame.
void GroundTruthInSensorFrame(const SceneFrame& frame, const AgentState& ego,
                              const core::BevGrid& range, const std::vector<int>& hits,
                              int min_points, std::vector<core::Box3d>* out);

}  // namespace fadelink::agents
