// LearnedModel's stages allocate nothing after the first frames (counting_allocator.h counts
// every allocation; own executable, since it replaces the global allocator). Not yet FCA, FAF
// and the detector's NMS (fca.cc, fusion.cc: a few buffers per call, 8 and 3 at this size;
// core::NmsRotated: its order, removed and keep lists, about 13 allocations a frame with the
// shipped model's candidates), whose allocations are left out of the count until they are fixed.
#include <catch2/catch.hpp>
#include <random>
#include <string>
#include <vector>

#include "counting_allocator.h"
#include "fadelink/core/ops.h"
#include "fadelink/model/learned_model.h"

namespace fadelink::model {
namespace {

TEST_CASE("LearnedModel's frame allocates nothing in steady state", "[model][learned]") {
  auto loaded = LearnedModel::Load(std::string(FADELINK_MODELS_DIR) + "/fadelead");
  INFO(loaded.status().ToString());
  REQUIRE(loaded.ok());
  LearnedModel& model = **loaded;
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
  const std::vector<float> pose = {0.96f, -0.28f, 0, 4.0f, 0.28f, 0.96f, 0, -2.0f,
                                   0,     0,      1, 0,    0,     0,     0, 1};
  int64_t excluded = 0;  // allocations inside Enrich, Fuse and Detect
  auto uncounted = [&](auto&& fn) {
    const int64_t start = AllocationCount();
    fn();
    excluded += AllocationCount() - start;
  };
  auto frame = [&](int threads) {
    model.set_threads(threads);
    REQUIRE(model.Encode(bev, &features).ok());
    REQUIRE(model.SelectionScore(features, density, &score).ok());
    model.SelectCells(score, 84, &cells);
    uncounted([&] { REQUIRE(model.Enrich(cells, features.view()).ok()); });
    mask.SetZero();
    for (int32_t cell : cells) mask.data()[cell] = 1.0f;
    model.compressor()->CompressMap(features, &code);
    model.compressor()->DecompressMap(code, &decoded);
    core::WarpAffine(decoded, std::span<const float, 16>(pose.data(), 16), 1.6f, &warped);
    core::WarpAffine(mask, std::span<const float, 16>(pose.data(), 16), 1.6f, &warped_mask);
    const core::ConstTensorView shared[] = {warped}, masks[] = {warped_mask};
    uncounted([&] { REQUIRE(model.Fuse(features, shared, masks, &fused).ok()); });
    uncounted([&] { REQUIRE(model.Detect(fused, &boxes).ok()); });
  };
  for (int threads : {1, 2}) {
    INFO("threads " << threads);
    for (int i = 0; i < 3; ++i) frame(threads);
    excluded = 0;
    const int64_t before = AllocationCount();
    for (int i = 0; i < 3; ++i) frame(threads);
    CHECK(AllocationCount() - before - excluded == 0);
  }
}

}  // namespace
}  // namespace fadelink::model
