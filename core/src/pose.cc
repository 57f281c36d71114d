#include "fadelink/core/pose.h"

#include <Eigen/Geometry>
#include <Eigen/LU>
#include <cmath>

namespace fadelink::core {

Eigen::Matrix4d LevelPose(double x, double y, double z, double yaw) {
  Eigen::Matrix4d m = Eigen::Matrix4d::Identity();
  m.topLeftCorner<3, 3>() = Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  m(0, 3) = x;
  m(1, 3) = y;
  m(2, 3) = z;
  return m;
}

double PoseYaw(const Eigen::Matrix4d& pose) { return std::atan2(pose(1, 0), pose(0, 0)); }

void PoseToRowMajor(const Eigen::Matrix4d& pose, float out[16]) {
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 4; ++c) out[r * 4 + c] = static_cast<float>(pose(r, c));
}

Eigen::Matrix4d PoseFromRowMajor(const float in[16]) {
  Eigen::Matrix4d m;
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 4; ++c) m(r, c) = in[r * 4 + c];
  return m;
}

Eigen::Matrix4d EgoToNeighbour(const Eigen::Matrix4d& ego_pose,
                               const Eigen::Matrix4d& neighbour_pose) {
  return neighbour_pose.inverse() * ego_pose;
}

}  // namespace fadelink::core
