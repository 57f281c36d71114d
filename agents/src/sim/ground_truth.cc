#include "fadelink/agents/sim/ground_truth.h"

#include <Eigen/LU>
#include <algorithm>
#include <cmath>

#include "fadelink/core/pose.h"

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
  out.yaw = static_cast<float>(std::remainder(b.yaw - core::PoseYaw(world_from_sensor), 2 * M_PI));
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
                              int min_points, std::vector<core::Box3d>* out,
                              std::vector<int>* vehicle_ids) {
  out->clear();
  if (vehicle_ids) vehicle_ids->clear();
  for (const Vehicle& v : frame.vehicles) {
    if (v.id == ego.vehicle_id) continue;
    const int n = static_cast<size_t>(v.id) < hits.size() ? hits[v.id] : 0;
    if (n < min_points) continue;
    const core::Box3d box = BoxInSensorFrame(v.box, ego.world_from_sensor);
    if (box.x < range.x_min || box.x >= range.x_max || box.y < range.y_min || box.y >= range.y_max)
      continue;
    out->push_back(box);
    if (vehicle_ids) vehicle_ids->push_back(v.id);
  }
}

namespace {

bool InRange(const Box3& b, const AgentState& ego, const core::BevGrid& range) {
  const core::Box3d box = BoxInSensorFrame(b, ego.world_from_sensor);
  return box.x >= range.x_min && box.x < range.x_max && box.y >= range.y_min && box.y < range.y_max;
}

// How the footprint of `b` looks from (sx, sy): the angular interval of its corners and
// conservative distance bounds (centre distance -/+ the circumscribed radius).
template <typename Arc>
Arc ArcOf(const Box3& b, double sx, double sy) {
  Arc a;
  const double dx = b.x - sx, dy = b.y - sy;
  const double radius = 0.5 * std::hypot(b.l, b.w), dist = std::hypot(dx, dy);
  a.center_az = std::atan2(dy, dx);
  a.near = dist - radius;
  a.far = dist + radius;
  a.lo = a.hi = 0;
  const double c = std::cos(b.yaw), s = std::sin(b.yaw);
  for (int corner = 0; corner < 4; ++corner) {
    const double px = ((corner & 1) ? 1 : -1) * b.l / 2, py = ((corner & 2) ? 1 : -1) * b.w / 2;
    const double d = std::remainder(
        std::atan2(dy + s * px + c * py, dx + c * px - s * py) - a.center_az, 2 * M_PI);
    a.lo = std::min(a.lo, d);
    a.hi = std::max(a.hi, d);
  }
  return a;
}

template <typename Arc>
bool Overlap(const Arc& a, const Arc& b) {
  constexpr double kMargin = 1e-3;  // radians; only ever keeps more boxes
  // Wide arcs (a box close around the sensor): keep, the remainder test below assumes < pi.
  if (a.hi - a.lo > M_PI / 2 || b.hi - b.lo > M_PI / 2 || a.near <= 0 || b.near <= 0) return true;
  const double d = std::remainder(b.center_az - a.center_az, 2 * M_PI);
  return std::max(a.lo, d + b.lo) <= std::min(a.hi, d + b.hi) + kMargin;
}

}  // namespace

void VisibilityCounter::AddOtherAgents(const Scene& scene, const AgentState& ego,
                                       const core::BevGrid& range, int min_points,
                                       std::vector<int>* hits) {
  const SceneFrame& frame = scene.frame();
  last_scans_ = 0;
  for (const AgentState& other : frame.agents) {
    if (other.id == ego.id) continue;
    // Candidates: vehicles in range that are not targets yet.
    candidates_.clear();
    for (const Vehicle& v : frame.vehicles) {
      if (v.id == ego.vehicle_id) continue;
      if (static_cast<size_t>(v.id) >= hits->size()) hits->resize(v.id + 1, 0);
      if ((*hits)[v.id] < min_points && InRange(v.box, ego, range)) candidates_.push_back(v.id);
    }
    if (candidates_.empty()) return;
    const double sx = other.world_from_sensor(0, 3), sy = other.world_from_sensor(1, 3);
    candidate_arcs_.clear();
    for (const Vehicle& v : frame.vehicles)
      if (std::binary_search(candidates_.begin(), candidates_.end(), v.id))
        candidate_arcs_.push_back(ArcOf<Arc>(v.box, sx, sy));
    auto may_occlude = [&](const Box3& b) {
      const Arc a = ArcOf<Arc>(b, sx, sy);
      for (const Arc& c : candidate_arcs_)
        if (a.near < c.far && Overlap(a, c)) return true;
      return false;
    };
    kept_.clear();
    for (const Box3& b : scene.buildings())
      if (may_occlude(b)) kept_.push_back({b, kLabelBuilding});
    for (const Vehicle& v : frame.vehicles) {
      if (v.id == other.vehicle_id) continue;  // the sensor's carrier
      if (std::binary_search(candidates_.begin(), candidates_.end(), v.id) || may_occlude(v.box))
        kept_.push_back({v.box, v.id});
    }
    lidar_.Scan(other.world_from_sensor, kept_, 0, &cloud_);
    CountVehicleHits(cloud_, hits);
    ++last_scans_;
  }
}

}  // namespace fadelink::agents
