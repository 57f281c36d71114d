#include "fadelink/core/pose.h"

#include <Eigen/Core>
#include <catch2/catch.hpp>

namespace fadelink::core {
namespace {

TEST_CASE("row-major pose round trip", "[core][pose]") {
  const Eigen::Matrix4d p = LevelPose(1.5, -2.0, 1.8, 0.3);
  float rm[16];
  PoseToRowMajor(p, rm);
  CHECK(rm[3] == Approx(1.5));
  CHECK(rm[7] == Approx(-2.0));
  CHECK(PoseFromRowMajor(rm).isApprox(p, 1e-6));
  CHECK(PoseYaw(p) == Approx(0.3));
}

TEST_CASE("the pairwise transform maps ego points into the neighbour frame", "[core][pose]") {
  const Eigen::Matrix4d ego = LevelPose(5, -3, 1.8, 0.7), nb = LevelPose(-20, 14, 6.0, -1.1);
  const Eigen::Vector4d p_ego(12, 4, 0, 1);
  const Eigen::Vector4d world = ego * p_ego;
  const Eigen::Vector4d p_nb = EgoToNeighbour(ego, nb) * p_ego;
  CHECK((nb * p_nb - world).norm() < 1e-9);
}

}  // namespace
}  // namespace fadelink::core
