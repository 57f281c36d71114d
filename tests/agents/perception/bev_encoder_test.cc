#include "fadelink/agents/perception/bev_encoder.h"

#include <algorithm>
#include <catch2/catch.hpp>
#include <cmath>

#include "fadelink/core/safetensors.h"

namespace fadelink::agents {
namespace {

using namespace bev;  // NOLINT

BevEncoder MakeEncoder(int channels = kWithContext) {
  BevEncoderOptions o;
  o.channels = channels;
  auto e = BevEncoder::Create(o);
  REQUIRE(e.ok());
  return std::move(e).value();
}

// A point at height h above ground for a sensor 2 m up.
LidarPoint At(float x, float y, float h) { return {x, y, h - 2.0f}; }

TEST_CASE("pillar channels carry the geometry of the points", "[agents][bev]") {
  BevEncoder enc = MakeEncoder();
  const core::BevGrid g = enc.options().grid;
  // Cell (row 24, col 88) spans x in [0, 1.6), y in [0, 1.6); sub-cells are 0.4 m.
  PointCloud pc;
  pc.points = {At(0.1f, 0.1f, 1.0f), At(0.1f, 0.1f, 1.5f),  // sub-cell 0
               At(0.5f, 0.9f, 2.0f),                        // sub-cell 2 * 4 + 1 = 9
               At(1.5f, 1.5f, 0.05f),                       // ground, sub-cell 15
               At(0.2f, 1.3f, 9.0f)};                       // tall
  BevFrame out;
  REQUIRE(enc.Encode(pc, 2.0, &out).ok());
  int row, col;
  REQUIRE(g.CellOf(0.1f, 0.1f, &row, &col));
  CHECK(row == 24);
  CHECK(col == 88);
  const auto& f = out.features;
  REQUIRE(f.channels() == 256);
  CHECK(f.at(kOccupancy + 0, row, col) == 1.0f);
  CHECK(f.at(kOccupancy + 9, row, col) == 1.0f);
  CHECK(f.at(kOccupancy + 15, row, col) == 0.0f);
  CHECK(f.at(kSubGround + 15, row, col) == 1.0f);
  CHECK(f.at(kSubHeight + 0, row, col) == Approx(1.5 / 4));
  CHECK(f.at(kSubHeight + 9, row, col) == Approx(2.0 / 4));
  CHECK(out.density.at(0, row, col) == 5.0f);
  CHECK(f.at(kLogCount, row, col) == Approx(std::log1p(5.0)));
  CHECK(f.at(kLogBand, row, col) == Approx(std::log1p(3.0)));
  CHECK(f.at(kLogTall, row, col) == Approx(std::log1p(1.0)));
  CHECK(f.at(kMeanHeight, row, col) == Approx(1.5 / 4));
  CHECK(f.at(kMinHeight, row, col) == Approx(1.0 / 4));
  CHECK(f.at(kMaxHeightAll, row, col) == Approx(9.0 / 20));
  CHECK(f.at(kBandFraction, row, col) == Approx(3.0 / 5));
  CHECK(f.at(kSeen, row, col) == 1.0f);
  CHECK(f.at(kSeen, row, col + 1) == 0.0f);
  // The tall point marks a building: confidence is damped.
  CHECK(out.confidence.at(0, row, col) == Approx((1 - std::exp(-3.0 / 4)) * 0.1));
  // Context channels are max pools: the neighbour cell sees the 3 x 3 pool of occupancy.
  CHECK(f.at(kGeometric + kOccupancy, row + 1, col + 1) == 1.0f);
  CHECK(f.at(kGeometric + kOccupancy, row + 2, col) == 0.0f);
  CHECK(f.at(2 * kGeometric + kOccupancy, row + 2, col) == 1.0f);
  CHECK(f.at(3 * kGeometric + kOccupancy, row - 4, col + 4) == 1.0f);
  CHECK(f.at(3 * kGeometric + kOccupancy, row - 5, col) == 0.0f);
}

TEST_CASE("vehicle-height clusters get high confidence, kerbs low", "[agents][bev]") {
  BevEncoder enc = MakeEncoder(kGeometric);
  PointCloud pc;
  for (int i = 0; i < 12; ++i) pc.points.push_back(At(10.2f + 0.1f * i, 5.0f, 0.5f + 0.1f * i));
  for (int i = 0; i < 12; ++i) pc.points.push_back(At(-20.0f + 0.1f * i, -5.0f, 0.4f));
  BevFrame out;
  REQUIRE(enc.Encode(pc, 2.0, &out).ok());
  CHECK(out.features.channels() == 64);
  int r1, c1, r2, c2;
  REQUIRE(enc.options().grid.CellOf(10.5f, 5.0f, &r1, &c1));
  REQUIRE(enc.options().grid.CellOf(-19.5f, -5.0f, &r2, &c2));
  CHECK(out.confidence.at(0, r1, c1) > 0.9f);
  CHECK(out.confidence.at(0, r2, c2) < 0.35f);
  CHECK(out.confidence.at(0, r1, c1) == out.features.at(kConfidence, r1, c1));
}

TEST_CASE("occupancy and height channels of a union are the max of the parts", "[agents][bev]") {
  BevEncoder enc = MakeEncoder();
  SceneOptions so;
  so.seed = 2;
  auto scene = Scene::Create(so);
  REQUIRE(scene.ok());
  std::vector<Obstacle> obstacles;
  CollectObstacles(*scene, 0, &obstacles);
  Lidar lidar{LidarOptions{}};
  PointCloud all, half_a, half_b;
  lidar.Scan(scene->frame().agents[0].world_from_sensor, obstacles, 3, &all);
  for (size_t i = 0; i < all.points.size(); ++i)
    (i % 2 ? half_a : half_b).points.push_back(all.points[i]);
  const double h = scene->frame().agents[0].sensor_height;
  BevFrame fa, fb, fu;
  REQUIRE(enc.Encode(all, h, &fu).ok());
  REQUIRE(enc.Encode(half_a, h, &fa).ok());
  REQUIRE(enc.Encode(half_b, h, &fb).ok());
  for (int ch : {kOccupancy, kOccupancy + 7, kSubHeight + 3, kSubGround + 12, kMaxHeightAll, kSeen,
                 kGeometric + kOccupancy + 5, 3 * kGeometric + kSubHeight})
    for (int y = 0; y < fu.features.height(); ++y)
      for (int x = 0; x < fu.features.width(); ++x)
        REQUIRE(fu.features.at(ch, y, x) ==
                std::max(fa.features.at(ch, y, x), fb.features.at(ch, y, x)));
  // Density counts every return inside the grid.
  double total = 0;
  for (int64_t c = 0; c < fu.density.size(); ++c) total += fu.density.data()[c];
  CHECK(total > 0.8 * all.points.size());
  CHECK(total <= all.points.size());
}

TEST_CASE("encoder options are validated", "[agents][bev]") {
  BevEncoderOptions o;
  o.channels = 128;
  CHECK(BevEncoder::Create(o).status().code() == StatusCode::kInvalidArgument);
  o.channels = 64;
  o.grid.voxel_size = 0;
  CHECK(BevEncoder::Create(o).status().code() == StatusCode::kInvalidArgument);
}

TEST_CASE("without the context the geometry is the same and channels 64..255 stay zero",
          "[agents][bev]") {
  PointCloud cloud;
  for (int i = 0; i < 400; ++i) {
    cloud.points.push_back(
        At(10.0f + 0.01f * i, -3.0f + 0.005f * i, 0.5f + 0.003f * i));  // a car-like blob
    cloud.points.push_back(At(-20.0f + 0.1f * i, 5.0f, 0.1f));          // ground
    cloud.points.push_back(At(30.0f, 12.0f + 0.02f * i, 6.0f));         // a wall
  }
  BevEncoderOptions o;
  BevEncoder with = BevEncoder::Create(o).value();
  o.context = false;
  BevEncoder without = BevEncoder::Create(o).value();
  BevFrame a, b;
  REQUIRE(with.Encode(cloud, 2.0, &a).ok());
  REQUIRE(without.Encode(cloud, 2.0, &b).ok());
  REQUIRE(b.features.channels() == kWithContext);
  const int64_t cells = int64_t{a.features.height()} * a.features.width();
  const float* fa = a.features.data();
  const float* fb = b.features.data();
  CHECK(std::equal(fa, fa + kGeometric * cells, fb));
  CHECK(std::all_of(fb + kGeometric * cells, fb + kWithContext * cells,
                    [](float v) { return v == 0.0f; }));
  CHECK(std::any_of(fa + kGeometric * cells, fa + kWithContext * cells,
                    [](float v) { return v > 0.0f; }));
  CHECK(std::equal(a.confidence.data(), a.confidence.data() + cells, b.confidence.data()));
  CHECK(std::equal(a.density.data(), a.density.data() + cells, b.density.data()));
  // A learned confidence head reads the context: refused without it.
  core::SafetensorsWriter w;
  const std::vector<float> weight(2 * kWithContext, 0.0f), bias(2, 0.0f);
  REQUIRE(w.AddFloat("conv.weight", {2, kWithContext, 1, 1}, weight).ok());
  REQUIRE(w.AddFloat("conv.bias", {2}, bias).ok());
  const std::vector<uint8_t> bytes = w.Serialize();
  auto file = core::SafetensorsFile::FromBuffer(bytes);
  REQUIRE(file.ok());
  auto head = model::ConfidenceGenerator::Load(**file);
  REQUIRE(head.ok());
  CHECK(without.SetConfidenceGenerator(*head).code() == StatusCode::kFailedPrecondition);
  CHECK(with.SetConfidenceGenerator(*head).ok());
}

}  // namespace
}  // namespace fadelink::agents
