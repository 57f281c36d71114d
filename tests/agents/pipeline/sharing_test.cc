// Late- and early-fusion helpers: boxes and points moved between sensor frames, box merging by
// rotated NMS, payload validation by kind, and a neighbour's boxes that survive the object-list
// codec landing on the ego's ground truth.
#include "fadelink/agents/pipeline/sharing.h"

#include <unistd.h>

#include <Eigen/LU>
#include <catch2/catch.hpp>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "fadelink/agents/launcher/demo.h"
#include "fadelink/agents/perception/bev_encoder.h"
#include "fadelink/agents/sim/scene.h"
#include "fadelink/core/pose.h"
#include "launcher/demo_testing.h"

namespace fadelink::agents {
namespace {

Eigen::Matrix4d Pose(double x, double y, double z, double yaw) {
  Eigen::Matrix4d m = Eigen::Matrix4d::Identity();
  m(0, 0) = std::cos(yaw), m(0, 1) = -std::sin(yaw);
  m(1, 0) = std::sin(yaw), m(1, 1) = std::cos(yaw);
  m(0, 3) = x, m(1, 3) = y, m(2, 3) = z;
  return m;
}

TEST_CASE("share modes parse and name their payloads", "[agents]") {
  CHECK(*ShareModeFromName("late") == ShareMode::kLate);
  CHECK(*ShareModeFromName("early") == ShareMode::kEarly);
  CHECK(*ShareModeFromName("intermediate") == ShareMode::kIntermediate);
  CHECK(ShareModeFromName("boxes").status().code() == StatusCode::kInvalidArgument);
  CHECK(PayloadKindFor(ShareMode::kLate) == codec::PayloadKind::kObjectList);
  CHECK(PayloadKindFor(ShareMode::kEarly) == codec::PayloadKind::kPointCloud);
  CHECK(ClassFromLength(4.3f) == codec::ObjectClass::kCar);
  CHECK(ClassFromLength(5.3f) == codec::ObjectClass::kVan);
  CHECK(ClassFromLength(8.5f) == codec::ObjectClass::kTruck);
}

TEST_CASE("neighbour boxes move into the ego frame and outside ones are dropped", "[agents]") {
  const core::BevGrid grid = core::BevGrid::Opv2v();
  const Eigen::Matrix4d ego = Pose(100, 50, 1.8, 0.0);
  const Eigen::Matrix4d nb = Pose(120, 50, 6.0, M_PI / 2);  // 20 m ahead, facing +y, on a pole
  core::Box3d b;
  b.x = 5, b.y = 0, b.z = -5.2f, b.l = 4.3f, b.w = 1.8f, b.h = 1.6f, b.yaw = 0.1f, b.score = 0.9f;
  core::Box3d far = b;
  far.y = -200;  // behind the grid of the ego
  std::vector<core::Box3d> out;
  const core::Box3d in[] = {b, far};
  AppendBoxesInEgo(in, ego, nb, grid, &out);
  REQUIRE(out.size() == 1);
  // The neighbour's +x is the world's +y: (5, 0) in its frame is (120, 55) in the world.
  CHECK(out[0].x == Approx(20.0).margin(1e-4));
  CHECK(out[0].y == Approx(5.0).margin(1e-4));
  CHECK(out[0].z == Approx(-1.0).margin(1e-4));
  CHECK(out[0].yaw == Approx(0.1 + M_PI / 2).margin(1e-5));
  CHECK(out[0].score == 0.9f);
  CHECK(out[0].l == 4.3f);
}

TEST_CASE("merging keeps the best of overlapping boxes", "[agents]") {
  core::Box3d a;
  a.x = 10, a.y = 2, a.l = 4.3f, a.w = 1.8f, a.h = 1.6f, a.score = 0.6f;
  core::Box3d b = a;
  b.x += 0.3f, b.score = 0.8f;  // the same car seen by a neighbour
  core::Box3d c = a;
  c.x = 30, c.score = 0.5f;
  std::vector<core::Box3d> merged;
  const core::Box3d all[] = {a, b, c};
  MergeBoxes(all, 0.15, &merged);
  REQUIRE(merged.size() == 2);
  CHECK(merged[0].score == 0.8f);
  CHECK(merged[1].x == 30.0f);
}

TEST_CASE("neighbour points move into the ego frame, labelled shared", "[agents]") {
  PointCloud cloud;
  cloud.points.push_back({1, 2, 3});
  cloud.labels.push_back(kLabelGround);
  std::vector<float> xyz;
  CloudToXyz(cloud, &xyz);
  REQUIRE(xyz == std::vector<float>{1, 2, 3});
  const Eigen::Matrix4d ego = Pose(0, 0, 2.0, 0.0);
  const Eigen::Matrix4d nb = Pose(10, 0, 6.0, M_PI);
  const float pts[] = {2.0f, 1.0f, -6.0f};  // on the ground, 2 m in front of the neighbour
  AppendPointsInEgo(pts, ego, nb, &cloud);
  REQUIRE(cloud.points.size() == 2);
  CHECK(cloud.labels[1] == kLabelShared);
  CHECK(cloud.points[1].x == Approx(8.0f).margin(1e-4));
  CHECK(cloud.points[1].y == Approx(-1.0f).margin(1e-4));
  CHECK(cloud.points[1].z == Approx(-2.0f).margin(1e-4));  // the ground, 2 m below the ego sensor
  CHECK(AboveGroundZ(2.0) == Approx(0.3 - 2.0));
}

TEST_CASE("shared payloads validate by kind against the transport header", "[agents]") {
  codec::SenderMeta meta;
  meta.sender = 4;
  meta.sequence = 9;
  std::vector<uint8_t> objects, points;
  core::Box3d b;
  b.l = b.w = b.h = 1, b.score = 0.5f;
  REQUIRE(
      codec::EncodeObjectList(std::span<const core::Box3d>(&b, 1), {}, meta, {}, &objects).ok());
  codec::PointCloudEncoder enc;
  const float pts[] = {1, 2, 3, 4, 5, 6};
  REQUIRE(enc.Encode(pts, meta, {}, &points).ok());
  CHECK(ValidateSharedPayload(4, 9, objects).ok());
  CHECK(ValidateSharedPayload(4, 9, points).ok());
  CHECK(ValidateSharedPayload(5, 9, objects).code() == StatusCode::kCorrupt);
  CHECK(ValidateSharedPayload(4, 8, points).code() == StatusCode::kCorrupt);
  objects.pop_back();
  CHECK(ValidateSharedPayload(4, 9, objects).code() == StatusCode::kTruncated);
  const std::vector<uint8_t> junk = {'J', 'U', 'N', 'K', 0, 0};
  CHECK(ValidateSharedPayload(4, 9, junk).code() == StatusCode::kBadMagic);
}

TEST_CASE("a neighbour's boxes through the object-list codec land on the ego's ground truth",
          "[agents]") {
  // Ground truth in the ego frame of one scene frame; the neighbour "detects" the same vehicles
  // exactly, in its own frame; after encode, decode and the move they match to within a few cm.
  SceneOptions so;
  so.seed = 3;
  so.num_connected = 2;
  so.roadside_unit = true;
  auto scene = Scene::Create(so);
  REQUIRE(scene.ok());
  const AgentState& ego = scene->frame().agents[0];
  const AgentState& nb = scene->frame().agents[2];
  const Eigen::Matrix4d nb_inv = nb.world_from_sensor.inverse();
  std::vector<core::Box3d> seen;
  for (const Vehicle& v : scene->frame().vehicles) {
    const Eigen::Vector4d c = nb_inv * Eigen::Vector4d(v.box.x, v.box.y, v.box.z, 1);
    if (std::hypot(c.x(), c.y()) > 60) continue;
    core::Box3d b;
    b.x = static_cast<float>(c.x()), b.y = static_cast<float>(c.y()),
    b.z = static_cast<float>(c.z());
    b.l = static_cast<float>(v.box.l), b.w = static_cast<float>(v.box.w),
    b.h = static_cast<float>(v.box.h);
    b.yaw = static_cast<float>(v.box.yaw - core::PoseYaw(nb.world_from_sensor));
    b.score = 0.9f;
    seen.push_back(b);
  }
  REQUIRE(seen.size() >= 3);
  codec::SenderMeta meta;
  core::PoseToRowMajor(nb.world_from_sensor, meta.pose.data());
  std::vector<uint8_t> bytes;
  REQUIRE(codec::EncodeObjectList(seen, {}, meta, {}, &bytes).ok());
  codec::ObjectListMessage msg;
  REQUIRE(codec::DecodeObjectList(bytes, &msg).ok());
  std::vector<core::Box3d> in_ego;
  const core::BevGrid grid = core::BevGrid::Opv2v();
  AppendBoxesInEgo(msg.boxes, ego.world_from_sensor, core::PoseFromRowMajor(msg.meta.pose.data()),
                   grid, &in_ego);
  REQUIRE_FALSE(in_ego.empty());
  const Eigen::Matrix4d ego_inv = ego.world_from_sensor.inverse();
  for (const core::Box3d& b : in_ego) {
    double best = 0;
    for (const Vehicle& v : scene->frame().vehicles) {
      const Eigen::Vector4d c = ego_inv * Eigen::Vector4d(v.box.x, v.box.y, v.box.z, 1);
      core::Box3d g;
      g.x = static_cast<float>(c.x()), g.y = static_cast<float>(c.y());
      g.l = static_cast<float>(v.box.l), g.w = static_cast<float>(v.box.w);
      g.yaw = static_cast<float>(v.box.yaw - core::PoseYaw(ego.world_from_sensor));
      best = std::max(best, core::RotatedBevIou(b, g));
    }
    CHECK(best > 0.97);
  }
}

TEST_CASE("CoSDH demand is predicted beyond the receiver's range and behind occupied cells",
          "[agents]") {
  core::BevGrid grid;  // 20 x 10 cells of 1.6 m around the sender
  grid.x_min = -16, grid.x_max = 16, grid.y_min = -8, grid.y_max = 8;
  core::Tensor features(bev::kGeometric, grid.height(), grid.width());
  const int64_t cells = int64_t{grid.height()} * grid.width();
  auto at = [&](int x, int y) { return int64_t{y} * grid.width() + x; };
  features.data()[bev::kLogBand * cells + at(12, 5)] = 1.0f;  // a vehicle at x = 4, y = 0.8
  const Eigen::Vector2d receiver[] = {{-4.0, 0.8}};
  core::Tensor demand;
  PredictDemand(features, receiver, grid, 13.0, &demand);
  REQUIRE(demand.shape() == core::Shape3{1, grid.height(), grid.width()});
  CHECK(demand.data()[at(15, 5)] == 0.0f);            // behind the vehicle seen from the receiver
  CHECK(demand.data()[at(12, 5)] == kCosdhSupplied);  // the vehicle itself is visible
  CHECK(demand.data()[at(8, 2)] == kCosdhSupplied);   // in the open, near the receiver
  CHECK(demand.data()[at(0, 0)] == 0.0f);             // 13.8 m away: beyond the range
  // No receivers: nothing is in demand.
  PredictDemand(features, {}, grid, 13.0, &demand);
  for (int64_t c = 0; c < cells; ++c) CHECK(demand.data()[c] == kCosdhSupplied);
}

// Multi-process: boxes and points go through real agent processes over Fast DDS.
TEST_CASE("late and early fusion run through agent processes within the share",
          "[agents][demo][multiprocess][dds]") {
  for (ShareMode mode : {ShareMode::kLate, ShareMode::kEarly}) {
    const std::string dir = testing::FreshTempDir("share_" + std::string(ShareModeName(mode)));
    DemoConfig d = testing::SmallDemo(dir, 20);
    d.agent.share = mode;
    d.agent.image_frames = {10};  // the image path must cope without feature masks
    REQUIRE(RunDemo(d).ok());
    const auto report = testing::ReadJson(dir + "/report.json");
    REQUIRE(report["agents"].size() == 3);
    uint64_t fused_total = 0;
    for (const auto& a : report["agents"]) {
      INFO(a.dump());
      CHECK(a["exit_code"] == 0);
      CHECK(a["share"] == std::string(ShareModeName(mode)));
      CHECK(a["encode_failures"] == 0);
      CHECK(a["decode_rejected"] == 0);
      CHECK(a["transport"]["malformed_rejected"] == 0);
      const double bytes = a["bytes_per_frame"].get<double>();
      CHECK(bytes > 0);
      CHECK(bytes <= a["transport"]["share_bytes"].get<double>());
      if (mode == ShareMode::kLate) CHECK(bytes < 80 + 16 * 60);  // at most the scene's vehicles
      for (const auto& [id, n] : a["neighbours"].items())
        fused_total += n["frames_fused"].get<uint64_t>();
      CHECK(std::filesystem::exists(dir + "/agent_" + std::to_string(a["agent"].get<int>()) +
                                    "_frame_10.png"));
    }
    // Late fusion's few hundred bytes arrive in time on any machine; early fusion's ~100 kB per
    // agent fill the channel and may all be stale under load, so only late is required to fuse.
    if (mode == ShareMode::kLate) CHECK(fused_total >= 1);
    std::filesystem::remove_all(dir);
  }
}

}  // namespace
}  // namespace fadelink::agents
