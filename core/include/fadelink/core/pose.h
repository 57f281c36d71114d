// Pose maths for sensors on the ground: 4x4 world-from-sensor transforms (double), their
// row-major float form (what core::WarpAffine and the wire formats carry) and the pairwise
// transform two agents warp with.
#pragma once

#include <Eigen/Core>

namespace fadelink::core {

// Row-major 16 floats of a 4x4 pose, as core::WarpAffine and the wire format take it.
void PoseToRowMajor(const Eigen::Matrix4d& pose, float out[16]);
Eigen::Matrix4d PoseFromRowMajor(const float in[16]);
// A level pose: rotation yaw about z, translation (x, y, z).
Eigen::Matrix4d LevelPose(double x, double y, double z, double yaw);
// Yaw of a pose's rotation (atan2 of its first column).
double PoseYaw(const Eigen::Matrix4d& pose);

// The pairwise transform OpenCOOD/HEAL warp with: ego frame -> neighbour frame,
// T = T_world_neighbour^-1 * T_world_ego (poses are world-from-sensor).
Eigen::Matrix4d EgoToNeighbour(const Eigen::Matrix4d& ego_pose,
                               const Eigen::Matrix4d& neighbour_pose);

}  // namespace fadelink::core
