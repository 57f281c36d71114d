// LearnedModel's stages allocate nothing after the first frames (counting_allocator.h counts
// every allocation; own executable, since it replaces the global allocator): backbone,
// selection, FCA, the compressor (the receiver's sparse decode too), FAF, head and NMS.
#include <catch2/catch.hpp>
#include <map>
#include <random>
#include <string>
#include <vector>

#include "counting_allocator.h"
#include "fadelink/core/ops.h"
#include "fadelink/core/sparse_map.h"
#include "fadelink/model/learned_model.h"

namespace fadelink::model {
namespace {

TEST_CASE("LearnedModel's frame allocates nothing in steady state", "[model][learned]") {
  auto loaded = LearnedModel::Load(std::string(FADELINK_MODELS_DIR) + "/fadelead");
  INFO(loaded.status().ToString());
  REQUIRE(loaded.ok());
  LearnedModel& model = **loaded;
  const std::unique_ptr<LearnedModel> dense = model.Clone();
  const int h = model.grid().height(), w = model.grid().width();
  core::Tensor bev(model.config().in_channels, h, w), density(1, h, w);
  std::mt19937 rng(3);
  std::uniform_real_distribution<float> value(0.0f, 2.0f);
  for (int64_t i = 0; i < bev.size(); i += 7) bev.data()[i] = value(rng);
  for (int64_t i = 0; i < density.size(); i += 3) density.data()[i] = value(rng) * 10.0f;
  core::Tensor features, neighbour, score, code, decoded, warped, warped_mask, fused;
  core::Tensor mask(1, h, w);
  std::vector<int32_t> cells;
  std::vector<core::Box3d> boxes;
  std::vector<float> rows;
  core::SparseMap warped_sparse;
  int64_t detections = 0;
  const std::vector<float> pose = {0.96f, -0.28f, 0, 4.0f, 0.28f, 0.96f, 0, -2.0f,
                                   0,     0,      1, 0,    0,     0,     0, 1};
  // Allocations per stage, so a failure names the stage.
  std::map<std::string, int64_t> allocations;
  auto stage = [&](const char* name, auto&& fn) {
    const int64_t start = AllocationCount();
    fn();
    allocations[name] += AllocationCount() - start;
  };
  auto frame = [&](int threads) {
    model.set_threads(threads);
    stage("encode", [&] { REQUIRE(model.Encode(bev, &features).ok()); });
    stage("select", [&] {
      REQUIRE(model.SelectionScore(features, density, &score).ok());
      model.SelectCells(score, 84, &cells);
    });
    stage("fca", [&] { REQUIRE(model.Enrich(cells, features.view()).ok()); });
    stage("compress", [&] {
      mask.SetZero();
      for (int32_t cell : cells) mask.data()[cell] = 1.0f;
      model.compressor()->CompressMap(features, &code);
      for (int c = 0; c < code.channels(); ++c) code.plane(c).array() *= mask.plane(0).array();
    });
    stage("decode", [&] {
      model.compressor()->DecompressMap(code, &decoded);
      model.compressor()->DecompressSparseMap(code, cells, &decoded);
      rows.resize(cells.size() * decoded.channels());
      model.compressor()->DecompressAtCells(code, cells, rows.data());
    });
    const std::span<const float, 16> ego_to_neighbour(pose.data(), 16);
    stage("warp", [&] {
      core::WarpAffine(decoded, ego_to_neighbour, 1.6f, &warped);
      core::WarpAffine(mask, ego_to_neighbour, 1.6f, &warped_mask);
    });
    // The dense path on a clone: its scratch is sized by the cells it fuses, which differ from
    // the sparse path's (bilinear vs cell-wise warp of the mask).
    stage("fuse", [&] {
      const core::ConstTensorView shared[] = {warped}, masks[] = {warped_mask};
      REQUIRE(dense->Fuse(features, shared, masks, &fused).ok());
    });
    // The agent's path: the sent cells' rows, warped sparse, fused sparse.
    const int c = decoded.channels();
    stage("warp sparse", [&] {
      const core::SparseMapView sent{c, h, w, cells, rows.data(), {}};
      core::WarpAffineSparse(sent, ego_to_neighbour, 1.6f, &warped_sparse);
    });
    stage("fuse sparse", [&] {
      const core::SparseMapView received[] = {warped_sparse.view()};
      REQUIRE(model.Fuse(features, received, &fused).ok());
    });
    stage("detect", [&] { REQUIRE(model.Detect(fused, &boxes).ok()); });
    detections += static_cast<int64_t>(boxes.size());
  };
  for (int threads : {1, 2}) {
    for (int i = 0; i < 3; ++i) frame(threads);
    allocations.clear();
    for (int i = 0; i < 3; ++i) frame(threads);
    for (const auto& [name, count] : allocations) {
      INFO("threads " << threads << ", stage " << name);
      CHECK(count == 0);
    }
  }
  CHECK(detections > 0);  // NMS had candidates to run on
}

}  // namespace
}  // namespace fadelink::model
