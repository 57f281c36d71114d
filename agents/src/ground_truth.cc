#include "fadelink/agents/ground_truth.h"

#include <cmath>

#include <Eigen/LU>

namespace fadelink::agents {

core::Box3d BoxInSensorFrame(const Box3& b, const Eigen::Matrix4d& world_from_sensor) {
  const Eigen::Vector4d p = world_from_sensor.inverse() * Eigen::Vector4d(b.x, b.y, b.z, 1.0);
  core::Box3d out;
  out.x = static_cast<float>(p.x());
  out.y = static_cast<float>(p.y());
  out.z = static_cast<float>(p.z());
  out.l = static_cast<float>(b.l);
  out.w = static_cast<float>(b.w);
  out.h = static_cast<float>(b.h);
  out.yaw = static_cast<float>(std::remainder(b.yaw - PoseYaw(world_from_sensor), 2 * M_PI));
  return out;
}

void CountVehicleHits(const PointCloud& cloud, std::vector<int>* hits) {
  for (int32_t label : cloud.labels) {
    if (label < 0) continue;
    if (static_cast<size_t>(label) >= hits->size()) hits->resize(label + 1, 0);
    ++(*hits)[label];
  }
}

void GroundTruthInSensorFrame(const SceneFrame& frame, const AgentState& ego,
                              const core::BevGrid& range, const std::vector<int>& hits,
                              int min_points, std::vector<core::Box3d>* out) {
  out->clear();
  for (const Vehicle& v : frame.vehicles) {
    if (v.id == ego.vehicle_id) continue;
    const int n = static_cast<size_t>(v.id) < hits.size() ? hits[v.id] : 0;
    if (n < min_points) continue;
    const core::Box3d box = BoxInSensorFrame(v.box, ego.world_from_sensor);
    if (box.x < range.x_min || box.x >= range.x_max || box.y < range.y_min || box.y >= range.y_max)
      continue;
    out->push_back(box);
  }
}

}  // namespace fadelink::agents
