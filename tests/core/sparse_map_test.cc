#include "fadelink/core/sparse_map.h"

#include <array>
#include <catch2/catch.hpp>
#include <cmath>
#include <numbers>
#include <random>
#include <vector>

#include "reference_ops.h"
#include "sparse_testing.h"

namespace fadelink::core {
namespace {

using testing::CompareSparseWarp;
using testing::RandomCells;
using testing::RandomTensor;
using testing::SparseFromDense;
using testing::Transform;

TEST_CASE("ValidateSparseMap rejects bad cells and mask sizes", "[core][sparse]") {
  const std::vector<float> values(3 * 2, 1.0f);
  const std::vector<int32_t> good = {0, 5, 11}, unordered = {0, 5, 5}, outside = {0, 5, 12};
  const std::vector<float> mask2 = {1.0f, 0.5f};
  SparseMapView view{2, 3, 4, good, values.data(), {}};
  CHECK(ValidateSparseMap(view).ok());
  view.cells = unordered;
  CHECK(ValidateSparseMap(view).code() == StatusCode::kInvalidArgument);
  view.cells = outside;
  CHECK(ValidateSparseMap(view).code() == StatusCode::kInvalidArgument);
  view.cells = good;
  view.mask = mask2;
  CHECK(ValidateSparseMap(view).code() == StatusCode::kInvalidArgument);
  view.mask = {};
  view.values = nullptr;
  CHECK(ValidateSparseMap(view).code() == StatusCode::kInvalidArgument);
}

TEST_CASE("SparseMap scatters to the dense map and mask and reuses its storage", "[core][sparse]") {
  std::mt19937 rng(3);
  const Tensor dense = RandomTensor({5, 4, 6}, rng);
  const std::vector<int32_t> cells = {1, 7, 23};
  const std::vector<float> mask = {1.0f, 0.25f, 0.5f};
  SparseMap map = SparseFromDense(dense, cells, mask);
  REQUIRE(ValidateSparseMap(map).ok());
  Tensor back, back_mask;
  ScatterSparse(map, &back, &back_mask);
  REQUIRE(back.shape() == dense.shape());
  for (int ch = 0; ch < 5; ++ch) {
    for (int64_t i = 0; i < 24; ++i) {
      const bool listed = i == 1 || i == 7 || i == 23;
      CHECK(back.data()[ch * 24 + i] == (listed ? dense.data()[ch * 24 + i] : 0.0f));
    }
  }
  CHECK(back_mask.data()[7] == 0.25f);
  CHECK(back_mask.data()[8] == 0.0f);
  const std::vector<float> one = {1.0f};
  SparseMapView no_mask = map.view();
  no_mask.mask = {};
  CHECK(no_mask.mask_at(2) == 1.0f);

  // Refilled with fewer cells: same storage.
  const float* storage = map.row(0);
  map.Reset(5, 4, 6);
  map.Append(3, 1.0f);
  CHECK(map.size() == 1);
  CHECK(map.row(0) == storage);
}

TEST_CASE("WarpAffineSparse equals WarpAffine of the scattered map on random transforms",
          "[core][sparse]") {
  std::mt19937 rng(21);
  std::uniform_real_distribution<double> yaw(-180.0, 180.0), unit(-1.0, 1.0);
  struct Shape {
    int c, h, w, k;
  };
  for (const Shape s : {Shape{7, 16, 40, 30}, Shape{9, 25, 17, 120}, Shape{3, 12, 12, 144}}) {
    const float cell = 0.4f;
    const Tensor dense = RandomTensor({s.c, s.h, s.w}, rng);
    for (int trial = 0; trial < 12; ++trial) {
      const std::vector<int32_t> cells = RandomCells(s.h, s.w, s.k, rng);
      std::vector<float> mask(cells.size());
      for (float& m : mask) m = static_cast<float>(0.5 + 0.5 * unit(rng));
      double angle = yaw(rng);
      if (trial == 0) angle = 0.0;
      if (trial == 1) angle = 90.0;
      // Translations up to 1.5 maps: part of the neighbour's map falls off the ego map.
      const double tx = 1.5 * unit(rng) * s.w * cell, ty = 1.5 * unit(rng) * s.h * cell;
      const std::array<float, 16> t = Transform(angle, tx, ty);
      const SparseMap map = SparseFromDense(
          dense, cells, trial % 2 ? std::span<const float>(mask) : std::span<const float>());
      const testing::SparseWarpCheck check = CompareSparseWarp(map, t, cell);
      CAPTURE(s.c, s.h, s.w, s.k, trial, angle, tx, ty);
      CHECK(check.increasing);
      CHECK(check.value_error == 0.0);  // the same arithmetic (WarpSum)
      CHECK(check.mask_error == 0.0);
      CHECK(check.nonzero_outside == 0);
    }
  }
}

TEST_CASE("WarpAffineSparse: identity, far translations, singular and degenerate maps",
          "[core][sparse]") {
  std::mt19937 rng(22);
  const float cell = 0.5f;
  const Tensor dense = RandomTensor({4, 10, 14}, rng);
  const std::vector<int32_t> cells = RandomCells(10, 14, 20, rng);
  const SparseMap map = SparseFromDense(dense, cells);
  SparseMap out;

  // Identity: the sent values back (the grid's rounding can give neighbours a weight ~1e-16, as
  // in WarpAffine, so a few extra cells may be listed with values ~0).
  WarpAffineSparse(map, Transform(0, 0, 0), cell, &out);
  REQUIRE(out.size() >= map.size());
  Tensor back, want, back_mask, want_mask;
  ScatterSparse(out, &back, &back_mask);
  ScatterSparse(map, &want, &want_mask);
  CHECK(testing::RelativeError(back.data(), want.data(), want.size()) <= 1e-6);
  CHECK(testing::RelativeError(back_mask.data(), want_mask.data(), want_mask.size()) <= 1e-6);
  // Off the map: nothing reaches the ego map (and huge offsets do not overflow).
  WarpAffineSparse(map, Transform(30, 100.0, 0), cell, &out);
  CHECK(out.size() == 0);
  WarpAffineSparse(map, Transform(10, 3e9, -3e9), cell, &out);
  CHECK(out.size() == 0);
  // A singular transform (all output cells sample one column) and a 3-D one.
  std::array<float, 16> singular{};
  singular[1] = 1.0f, singular[5] = 1.0f, singular[15] = 1.0f;
  testing::SparseWarpCheck check = CompareSparseWarp(map, singular, cell);
  CHECK(check.value_error == 0.0);  // the same arithmetic (WarpSum)
  CHECK(check.nonzero_outside == 0);
  std::array<float, 16> tilted = Transform(15, 0.7, -1.1);
  tilted[2] = 0.3f, tilted[6] = -0.2f, tilted[8] = 0.1f, tilted[11] = 2.0f;
  check = CompareSparseWarp(map, tilted, cell);
  CHECK(check.touched > 0);
  CHECK(check.value_error == 0.0);  // the same arithmetic (WarpSum)
  CHECK(check.nonzero_outside == 0);
  // Maps one cell high or wide take WarpAffine's cell-by-cell path.
  for (const Shape3 shape : {Shape3{3, 1, 9}, Shape3{3, 7, 1}}) {
    const Tensor thin = RandomTensor(shape, rng);
    const std::vector<int32_t> few = RandomCells(shape.h, shape.w, 4, rng);
    check = CompareSparseWarp(SparseFromDense(thin, few), Transform(20, 0.3, 0.2), cell);
    CAPTURE(shape.h, shape.w);
    CHECK(check.touched > 0);
    CHECK(check.value_error == 0.0);  // the same arithmetic (WarpSum)
    CHECK(check.mask_error == 0.0);
    CHECK(check.nonzero_outside == 0);
  }
  // No cells: empty output of the same shape.
  const SparseMap empty = SparseFromDense(dense, {});
  WarpAffineSparse(empty, Transform(45, 1, 1), cell, &out);
  CHECK(out.size() == 0);
  CHECK(out.channels() == 4);
}

}  // namespace
}  // namespace fadelink::core
