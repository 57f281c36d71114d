#include "fadelink/agents/perception/warp.h"

#include <Eigen/LU>
#include <catch2/catch.hpp>
#include <cmath>

#include "fadelink/agents/perception/bev_compressor.h"
#include "fadelink/agents/perception/bev_encoder.h"
#include "fadelink/agents/perception/detector.h"
#include "fadelink/agents/sim/ground_truth.h"
#include "fadelink/codec/codec.h"
#include "fadelink/core/pose.h"
#include "fadelink/core/sparse_map.h"
#include "fadelink/model/fusion.h"

namespace fadelink::agents {
namespace {

// Centroid (sensor frame, metres) of the cells with band points.
Eigen::Vector2d OccupiedCentroid(const core::Tensor& f, const core::BevGrid& g) {
  Eigen::Vector2d sum(0, 0);
  double n = 0;
  for (int y = 0; y < f.height(); ++y)
    for (int x = 0; x < f.width(); ++x) {
      const float w = f.at(bev::kLogBand, y, x);
      if (w <= 0.5f) continue;
      sum += w * Eigen::Vector2d(g.CellCenterX(x), g.CellCenterY(y));
      n += w;
    }
  return n > 0 ? Eigen::Vector2d(sum / n) : Eigen::Vector2d(1e9, 1e9);
}

TEST_CASE("a neighbour's map warped into the ego frame lines up with the ego's",
          "[agents][agent]") {
  const Box3 truck{10, 20, 1.5, 8, 2.5, 3, 0.4};
  const std::vector<Obstacle> world = {{truck, 3}};
  const Eigen::Matrix4d ego = core::LevelPose(0, 0, 1.8, 0.3);
  const Eigen::Matrix4d neighbour = core::LevelPose(30, 10, 1.8, 2.0);
  Lidar lidar(LidarOptions{});
  BevEncoder enc = BevEncoder::Create({}).value();
  const core::BevGrid g = enc.options().grid;
  PointCloud pc;
  BevFrame mine, theirs;
  lidar.Scan(ego, world, 1, &pc);
  REQUIRE(enc.Encode(pc, 1.8, &mine).ok());
  lidar.Scan(neighbour, world, 2, &pc);
  REQUIRE(enc.Encode(pc, 1.8, &theirs).ok());
  core::Tensor warped;
  WarpIntoEgo(theirs.features, ego, neighbour, g.cell_size(), &warped);
  REQUIRE(warped.shape() == mine.features.shape());
  // The truck's centre in the ego frame.
  const Eigen::Vector4d c = ego.inverse() * Eigen::Vector4d(truck.x, truck.y, 0, 1);
  const Eigen::Vector2d a = OccupiedCentroid(mine.features, g), b = OccupiedCentroid(warped, g);
  INFO("ego sees it at " << a.transpose() << ", the warped neighbour map at " << b.transpose()
                         << ", truth " << c.head<2>().transpose());
  CHECK((a - c.head<2>()).norm() < 3.0);
  CHECK((b - c.head<2>()).norm() < 3.0);
  // Re-gridded sub-cells put the truck's occupied sub-cells where the truck is, and the
  // detector finds it on the neighbour's map alone.
  RegridSubcells(theirs.features, ego, neighbour, g, &warped);
  Eigen::Vector2d sub_sum(0, 0);
  int n_sub = 0;
  for (int y = 0; y < warped.height(); ++y)
    for (int x = 0; x < warped.width(); ++x)
      for (int s = 0; s < 16; ++s)
        if (warped.at(bev::kOccupancy + s, y, x) > 0.5f) {
          sub_sum += Eigen::Vector2d(g.x_min + (x * 4 + s % 4 + 0.5) * 0.4,
                                     g.y_min + (y * 4 + s / 4 + 0.5) * 0.4);
          ++n_sub;
        }
  REQUIRE(n_sub > 5);
  CHECK((sub_sum / n_sub - c.head<2>()).norm() < 2.5);
  auto det = HeuristicDetector::Create(g);
  REQUIRE(det.ok());
  std::vector<core::Box3d> boxes;
  REQUIRE(det->Detect(warped, 1.8, &boxes).ok());
  REQUIRE(!boxes.empty());
  core::Box3d truth = BoxInSensorFrame(truck, ego);
  double best = 0;
  for (const auto& b : boxes) best = std::max(best, core::RotatedBevIou(b, truth));
  CHECK(best > 0.3);
  // The identity pair leaves a map unchanged.
  core::Tensor same;
  WarpIntoEgo(mine.features, ego, ego, g.cell_size(), &same);
  double max_diff = 0;
  for (int64_t i = 0; i < same.size(); ++i)
    max_diff = std::max(max_diff, double{std::fabs(same.data()[i] - mine.features.data()[i])});
  CHECK(max_diff < 1e-4);
}

// One scene frame: the ego's BEV and each neighbour's message (FadeLead at `ratio`, fp32).
struct SceneMessages {
  BevFrame ego;
  Eigen::Matrix4d ego_pose;
  std::vector<std::vector<uint8_t>> messages;
};

SceneMessages EncodeSceneFrame(const core::ChannelCompressor* compressor, float ratio) {
  SceneOptions so;
  so.roadside_unit = true;
  Scene scene = Scene::Create(so).value();
  scene.AdvanceTo(40);
  Lidar lidar(LidarOptions{});
  BevEncoder enc = BevEncoder::Create({}).value();
  std::vector<Obstacle> obstacles;
  PointCloud cloud;
  SceneMessages out;
  codec::EncoderOptions eo;
  eo.ratio = ratio;
  eo.quant = codec::Quant::kFp32;
  eo.compressor = compressor;
  auto encoder = codec::Encoder::Create(eo).value();
  for (const AgentState& a : scene.frame().agents) {
    CollectObstacles(scene, a.vehicle_id, &obstacles);
    lidar.Scan(a.world_from_sensor, obstacles, 11 + a.id, &cloud);
    BevFrame bev;
    REQUIRE(enc.Encode(cloud, a.sensor_height, &bev).ok());
    if (a.id == 0) {
      out.ego = std::move(bev);
      out.ego_pose = a.reported_pose;
      continue;
    }
    codec::MessageMeta meta;
    meta.sender = a.id;
    core::PoseToRowMajor(a.reported_pose, meta.pose.data());
    meta.grid = enc.options().grid;
    codec::EncodeInput in;
    in.features = bev.features;
    in.confidence = bev.confidence;
    in.density = bev.density;
    std::vector<uint8_t> msg;
    codec::EncodeStats st;
    REQUIRE(encoder->Encode(in, meta, &msg, &st).ok());
    REQUIRE(st.k > 0);
    out.messages.push_back(std::move(msg));
  }
  return out;
}

TEST_CASE("the sparse neighbour path fuses the same map as the dense path on a scene frame",
          "[agents][agent][sparse]") {
  const BevHeightCompressor bev16(bev::kWithContext);
  for (const core::ChannelCompressor* compressor :
       {static_cast<const core::ChannelCompressor*>(nullptr),
        static_cast<const core::ChannelCompressor*>(&bev16)}) {
    INFO((compressor ? "bev16" : "no compressor"));
    const SceneMessages scene = EncodeSceneFrame(compressor, 0.05f);
    REQUIRE(scene.messages.size() == 4);
    const core::BevGrid grid = core::BevGrid::Opv2v();
    codec::DecoderOptions dopt;
    dopt.compressor = compressor;
    codec::Decoder decoder(dopt);
    std::vector<core::Tensor> dense(4), dense_masks(4);
    std::vector<core::SparseMap> sparse(4);
    SparseNeighbourWarp warp;
    for (size_t i = 0; i < 4; ++i) {
      codec::DenseMessage dm;
      REQUIRE(decoder.DecodeDense(scene.messages[i], &dm, codec::Channels::kExpanded).ok());
      const Eigen::Matrix4d pose = core::PoseFromRowMajor(dm.header.meta.pose.data());
      WarpIntoEgo(dm.features, scene.ego_pose, pose, grid.cell_size(), &dense[i]);
      RegridSubcells(dm.features, scene.ego_pose, pose, grid, &dense[i]);
      WarpIntoEgo(dm.mask, scene.ego_pose, pose, grid.cell_size(), &dense_masks[i]);
      codec::SparseMessage sm;
      REQUIRE(decoder.DecodeSparse(scene.messages[i], &sm, codec::Channels::kExpanded).ok());
      warp.Run(sm.map(), scene.ego_pose, pose, grid, true, &sparse[i]);
      REQUIRE(core::ValidateSparseMap(sparse[i]).ok());
      // Each contribution, scattered, is the dense one: features and mask.
      core::Tensor scattered, mask;
      core::ScatterSparse(sparse[i], &scattered, &mask);
      REQUIRE(scattered.shape() == dense[i].shape());
      int64_t feature_diffs = 0, mask_diffs = 0, occupied = 0;
      for (int64_t j = 0; j < scattered.size(); ++j)
        feature_diffs += scattered.data()[j] != dense[i].data()[j];
      for (int64_t j = 0; j < mask.size(); ++j)
        mask_diffs += mask.data()[j] != dense_masks[i].data()[j];
      for (int64_t j = 0; j < 16 * int64_t{grid.height()} * grid.width(); ++j)
        occupied += dense[i].data()[j] > 0.5f;
      CHECK(feature_diffs == 0);
      CHECK(mask_diffs == 0);
      CHECK(occupied > 10);
    }
    core::Tensor fused_dense, fused_sparse;
    std::vector<core::ConstTensorView> dv(dense.begin(), dense.end());
    std::vector<core::SparseMapView> sv(sparse.begin(), sparse.end());
    REQUIRE(model::MaxFusion(scene.ego.features, dv, &fused_dense).ok());
    REQUIRE(model::MaxFusion(scene.ego.features, sv, &fused_sparse).ok());
    REQUIRE(fused_dense.shape() == fused_sparse.shape());
    int64_t diffs = 0, gained = 0;
    for (int64_t j = 0; j < fused_dense.size(); ++j) {
      diffs += fused_dense.data()[j] != fused_sparse.data()[j];
      gained += fused_sparse.data()[j] > scene.ego.features.data()[j];
    }
    CHECK(diffs == 0);
    CHECK(gained > 100);  // the neighbours added something
  }
}

}  // namespace
}  // namespace fadelink::agents
