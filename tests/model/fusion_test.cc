#include "fadelink/model/fusion.h"

#include <catch2/catch.hpp>
#include <random>

#include "model_golden.h"
#include "reference_ops.h"
#include "sparse_testing.h"

namespace fadelink::model {
namespace {

using core::testing::kGoldenTolerance;
using core::testing::MaxRelativeError;
using core::testing::OpenGolden;
using core::testing::ReadGolden;

// The golden FAF inputs: ego, the shared maps and their masks (views into the owned tensors).
struct FafInputs {
  core::Tensor ego;
  std::vector<core::Tensor> shared;
  core::Tensor masks;
  std::vector<core::ConstTensorView> shared_views, mask_views;
};

FafInputs ReadFafInputs(const core::SafetensorsFile& file) {
  FafInputs in;
  in.ego = ReadGolden(file, "input.ego");
  in.masks = ReadGolden(file, "input.masks");
  const std::vector<float> shared = core::testing::ReadValues(file, "input.shared");
  const core::Shape3 s = in.ego.shape();
  const int n = in.masks.channels();
  REQUIRE(shared.size() == static_cast<size_t>(n * s.size()));
  for (int j = 0; j < n; ++j) {
    core::Tensor t(s);
    std::copy(shared.begin() + j * s.size(), shared.begin() + (j + 1) * s.size(), t.data());
    in.shared.push_back(std::move(t));
  }
  for (int j = 0; j < n; ++j) {
    in.shared_views.push_back(in.shared[j]);
    in.mask_views.emplace_back(in.masks.channel_data(j), core::Shape3{1, s.h, s.w});
  }
  return in;
}

// The shared maps as sparse cells (their non-zero cells and mask values).
std::vector<core::SparseMap> SharedCells(const FafInputs& in) {
  std::vector<core::SparseMap> cells;
  for (size_t j = 0; j < in.shared.size(); ++j) {
    cells.push_back(core::testing::SparseFromPlanes(in.shared[j], in.mask_views[j]));
  }
  return cells;
}

TEST_CASE("FAF sparse and dense evaluations match PyTorch", "[model]") {
  auto file = OpenGolden("faf.safetensors");
  auto faf = Faf::Load(*file);
  REQUIRE(faf.ok());
  CHECK(faf->channels() == 32);
  const FafInputs in = ReadFafInputs(*file);
  const core::Tensor want = ReadGolden(*file, "output.fused");
  core::Tensor sparse, dense;
  REQUIRE(faf->Fuse(in.ego, in.shared_views, in.mask_views, &sparse).ok());
  CHECK(faf->last_active_cells() > 0);
  CHECK(faf->last_dependency_cells() > faf->last_active_cells());
  CHECK(faf->last_dependency_cells() < 240);
  REQUIRE(faf->FuseDense(in.ego, in.shared_views, in.mask_views, &dense).ok());
  const double err_sparse = MaxRelativeError(sparse, want);
  const double err_dense = MaxRelativeError(dense, want);
  CAPTURE(err_sparse, err_dense);
  CHECK(err_sparse <= kGoldenTolerance);
  CHECK(err_dense <= kGoldenTolerance);
  CHECK(MaxRelativeError(sparse, dense) <= 2e-6);

  // The same maps as sparse cells.
  const std::vector<core::SparseMap> cells = SharedCells(in);
  const std::vector<core::SparseMapView> cell_views(cells.begin(), cells.end());
  core::Tensor from_cells;
  REQUIRE(faf->Fuse(in.ego, cell_views, &from_cells).ok());
  const double err_cells = MaxRelativeError(from_cells, want);
  CAPTURE(err_cells);
  CHECK(err_cells <= kGoldenTolerance);
  CHECK(MaxRelativeError(from_cells, dense) <= 1e-5);

  // The golden shared maps are zero outside their masks, so the masked reads give the same.
  auto masked = Faf::Load(*file, "", {.shared_zero_outside_mask = true});
  REQUIRE(masked.ok());
  core::Tensor masked_out;
  REQUIRE(masked->Fuse(in.ego, in.shared_views, in.mask_views, &masked_out).ok());
  CHECK(MaxRelativeError(masked_out, sparse) <= 2e-6);  // same values, scratch alignment may differ
}

TEST_CASE("FAF golden comparison detects a perturbed weight", "[model]") {
  for (const char* name : {"conv.weight", "ln_r.bias", "proj_out.bias"}) {
    const std::vector<uint8_t> bytes =
        core::testing::PerturbedCopy("faf.safetensors", name, 7, 1.1f);
    auto file = core::SafetensorsFile::FromBuffer(bytes);
    REQUIRE(file.ok());
    auto faf = Faf::Load(**file);
    REQUIRE(faf.ok());
    const FafInputs in = ReadFafInputs(**file);
    core::Tensor out, from_cells;
    REQUIRE(faf->Fuse(in.ego, in.shared_views, in.mask_views, &out).ok());
    const core::Tensor want = ReadGolden(**file, "output.fused");
    const double err = MaxRelativeError(out, want);
    CAPTURE(name, err);
    CHECK(err > kGoldenTolerance);
    const std::vector<core::SparseMap> cells = SharedCells(in);
    const std::vector<core::SparseMapView> cell_views(cells.begin(), cells.end());
    REQUIRE(faf->Fuse(in.ego, cell_views, &from_cells).ok());
    CHECK(MaxRelativeError(from_cells, want) > kGoldenTolerance);
  }
}

// A FAF with random weights under `prefix`, via the writer (C channels).
std::unique_ptr<core::SafetensorsFile> RandomFaf(int c, const std::string& prefix,
                                                 std::vector<uint8_t>* storage) {
  std::mt19937 rng(11);
  std::normal_distribution<float> normal(0.0f, 1.0f);
  core::SafetensorsWriter writer;
  auto add = [&](const std::string& name, std::vector<int64_t> shape, float scale, float mean) {
    int64_t n = 1;
    for (int64_t d : shape) n *= d;
    std::vector<float> v(n);
    for (float& x : v) x = mean + scale * normal(rng);
    REQUIRE(writer.AddFloat(prefix + name, shape, v).ok());
  };
  const float s1 = 1.0f / std::sqrt(float(c)), s2 = 1.0f / std::sqrt(2.0f * c);
  add("ln_r.weight", {c}, 0.2f, 1.0f);
  add("ln_r.bias", {c}, 0.1f, 0.0f);
  add("proj_r.weight", {c, c, 1, 1}, s1, 0.0f);
  add("proj_r.bias", {c}, 0.1f, 0.0f);
  add("ln_cat.weight", {2 * c}, 0.2f, 1.0f);
  add("ln_cat.bias", {2 * c}, 0.1f, 0.0f);
  add("proj_cat.weight", {c, 2 * c, 1, 1}, s2, 0.0f);
  add("proj_cat.bias", {c}, 0.1f, 0.0f);
  add("conv.weight", {c, c, 3, 3}, s1 / 3, 0.0f);
  add("conv.bias", {c}, 0.1f, 0.0f);
  add("proj_out.weight", {c, c, 1, 1}, s1, 0.0f);
  add("proj_out.bias", {c}, 0.1f, 0.0f);
  *storage = writer.Serialize();
  auto file = core::SafetensorsFile::FromBuffer(*storage);
  REQUIRE(file.ok());
  return std::move(file).value();
}

TEST_CASE("FAF sparse evaluation equals dense on sparse masks at borders and corners", "[model]") {
  const int c = 16, h = 30, w = 41;
  std::vector<uint8_t> storage;
  auto file = RandomFaf(c, "fusion.", &storage);
  auto faf = Faf::Load(*file, "fusion.");
  REQUIRE(faf.ok());
  std::mt19937 rng(5);
  std::normal_distribution<float> normal(0.0f, 1.0f);
  std::uniform_int_distribution<int> cell(0, h * w - 1);
  core::Tensor ego(c, h, w);
  for (int64_t i = 0; i < ego.size(); ++i) ego.data()[i] = normal(rng);
  std::vector<core::Tensor> shared(4, core::Tensor(c, h, w)), masks(4, core::Tensor(1, h, w));
  for (int j = 0; j < 4; ++j) {
    for (int k = 0; k < 12; ++k) masks[j].data()[cell(rng)] = 1.0f;
  }
  masks[0].at(0, 0, 0) = 1.0f;           // corners and edges: the conv's zero padding
  masks[1].at(0, h - 1, w - 1) = 0.25f;  // fractional, as after a bilinear warp
  masks[2].at(0, 0, w / 2) = 1.0f;
  masks[3].at(0, h / 2, 0) = 1.0f;
  for (int j = 0; j < 4; ++j) {
    for (int ch = 0; ch < c; ++ch) {
      for (int64_t i = 0; i < h * w; ++i) {
        // Received features on the mask, plus stray values next to it on map 2: the sparse
        // path must not assume F_sh vanishes where M does.
        const bool on = masks[j].data()[i] != 0.0f || (j == 2 && i % 37 == 0);
        shared[j].channel_data(ch)[i] = on ? normal(rng) : 0.0f;
      }
    }
  }
  std::vector<core::ConstTensorView> sv(shared.begin(), shared.end()),
      mv(masks.begin(), masks.end());
  core::Tensor sparse, dense;
  REQUIRE(faf->Fuse(ego, sv, mv, &sparse).ok());
  REQUIRE(faf->FuseDense(ego, sv, mv, &dense).ok());
  CHECK(faf->last_dependency_cells() < h * w / 2);
  const double err = MaxRelativeError(sparse, dense);
  CAPTURE(err);
  CHECK(err <= 2e-6);

  // Sparse inputs: the same cells (plus the stray ones of map 2, mask 0 there), and a cell every
  // map lists with negative values and fractional masks (the max then starts from the maps alone).
  for (int j = 0; j < 4; ++j) {
    masks[j].at(0, 7, 9) = 0.2f + 0.1f * j;
    for (int ch = 0; ch < c; ++ch) shared[j].at(ch, 7, 9) = -1.0f - std::abs(normal(rng));
  }
  std::vector<core::SparseMap> cells;
  for (int j = 0; j < 4; ++j) cells.push_back(core::testing::SparseFromPlanes(shared[j], masks[j]));
  const std::vector<core::SparseMapView> cell_views(cells.begin(), cells.end());
  core::Tensor from_cells;
  REQUIRE(faf->FuseDense(ego, sv, mv, &dense).ok());
  REQUIRE(faf->Fuse(ego, cell_views, &from_cells).ok());
  const double err_cells = MaxRelativeError(from_cells, dense);
  CAPTURE(err_cells);
  CHECK(err_cells <= 1e-5);
  // Twice (scratch reused, per-cell counts reset), then with one map only.
  REQUIRE(faf->Fuse(ego, cell_views, &from_cells).ok());
  CHECK(MaxRelativeError(from_cells, dense) <= 1e-5);
  REQUIRE(faf->FuseDense(ego, std::span(sv).first(1), std::span(mv).first(1), &dense).ok());
  REQUIRE(faf->Fuse(ego, std::span(cell_views).first(1), &from_cells).ok());
  CHECK(MaxRelativeError(from_cells, dense) <= 1e-5);
  REQUIRE(faf->Fuse(ego, std::span<const core::SparseMapView>(), &from_cells).ok());
  REQUIRE(faf->FuseDense(ego, {}, {}, &dense).ok());
  CHECK(MaxRelativeError(from_cells, dense) <= 1e-5);
  core::SparseMap narrow;
  narrow.Reset(c - 1, h, w);
  const core::SparseMapView bad[] = {narrow};
  CHECK(faf->Fuse(ego, bad, &from_cells).code() == StatusCode::kShapeMismatch);

  // No collaborators: M = 0 everywhere, so the output is F_ego + proj_out.bias, both ways.
  REQUIRE(faf->Fuse(ego, {}, {}, &sparse).ok());
  REQUIRE(faf->FuseDense(ego, {}, {}, &dense).ok());
  CHECK(MaxRelativeError(sparse, dense) <= 2e-6);
  std::vector<float> bias;
  REQUIRE(file->ReadFloat("fusion.proj_out.bias", {}, &bias).ok());
  CHECK(sparse.at(3, 4, 5) == ego.at(3, 4, 5) + bias[3]);
}

TEST_CASE("FAF rejects mismatched inputs", "[model]") {
  auto file = OpenGolden("faf.safetensors");
  auto faf = Faf::Load(*file);
  REQUIRE(faf.ok());
  const FafInputs in = ReadFafInputs(*file);
  core::Tensor out;
  const std::vector<core::ConstTensorView> two_masks(in.mask_views.begin(),
                                                     in.mask_views.begin() + 2);
  CHECK(faf->Fuse(in.ego, in.shared_views, two_masks, &out).code() == StatusCode::kInvalidArgument);
  core::Tensor small(32, 6, 20);
  const std::vector<core::ConstTensorView> bad{in.shared_views[0], small, in.shared_views[2]};
  CHECK(faf->Fuse(in.ego, bad, in.mask_views, &out).code() == StatusCode::kShapeMismatch);
  core::Tensor narrow(16, 12, 20);
  CHECK(faf->Fuse(narrow, {}, {}, &out).code() == StatusCode::kShapeMismatch);
  auto missing = Faf::Load(*file, "faf.");
  REQUIRE_FALSE(missing.ok());
  CHECK(missing.status().code() == StatusCode::kNotFound);
}

TEST_CASE("Max fusion matches OpenCOOD's MaxFusion, zeros of unsent cells included", "[model]") {
  auto file = OpenGolden("faf.safetensors");
  const FafInputs in = ReadFafInputs(*file);
  core::Tensor out;
  REQUIRE(MaxFusion(in.ego, in.shared_views, &out).ok());
  CHECK(MaxRelativeError(out, ReadGolden(*file, "output.max_fused")) == 0.0);
  // A negative ego value where nobody sent anything becomes 0 (the scattered zeros).
  core::Tensor ego(1, 1, 2), shared(1, 1, 2);
  ego.at(0, 0, 0) = -1.0f;
  ego.at(0, 0, 1) = 2.0f;
  shared.at(0, 0, 1) = 3.0f;
  const core::ConstTensorView views[] = {shared};
  REQUIRE(MaxFusion(ego, views, &out).ok());
  CHECK(out.at(0, 0, 0) == 0.0f);
  CHECK(out.at(0, 0, 1) == 3.0f);
  REQUIRE(MaxFusion(ego, std::span<const core::ConstTensorView>(), &out).ok());
  CHECK(out.at(0, 0, 0) == -1.0f);
  core::Tensor wrong(1, 2, 2);
  const core::ConstTensorView bad[] = {wrong};
  CHECK(MaxFusion(ego, bad, &out).code() == StatusCode::kShapeMismatch);
}

TEST_CASE("Max fusion of sparse maps equals max fusion of the scattered maps", "[core][sparse]") {
  std::mt19937 rng(17);
  const int c = 6, h = 9, w = 13;
  const core::Tensor ego = core::testing::RandomTensor({c, h, w}, rng);
  for (int n : {0, 1, 3}) {
    std::vector<core::SparseMap> sparse;
    std::vector<core::Tensor> dense(n);
    std::vector<core::ConstTensorView> dense_views;
    for (int j = 0; j < n; ++j) {
      // Overlapping selections (40 of 117 cells each) so some cells are covered by all maps.
      const core::Tensor values = core::testing::RandomTensor({c, h, w}, rng);
      sparse.push_back(
          core::testing::SparseFromDense(values, core::testing::RandomCells(h, w, 40, rng)));
      core::ScatterSparse(sparse.back(), &dense[j]);
      dense_views.push_back(dense[j]);
    }
    // Cells every map sent: there the max starts from the ego value alone.
    const std::vector<int32_t> common = {5, 50, 100};
    for (core::SparseMap& map : sparse) {
      core::SparseMap merged;
      merged.Reset(c, h, w);
      std::vector<int32_t> cells(map.cells().begin(), map.cells().end());
      cells.insert(cells.end(), common.begin(), common.end());
      std::sort(cells.begin(), cells.end());
      cells.erase(std::unique(cells.begin(), cells.end()), cells.end());
      for (int32_t cell : cells) {
        float* row = merged.Append(cell, 1.0f);
        for (int ch = 0; ch < c; ++ch) row[ch] = -2.0f - std::abs(ego.data()[ch * h * w + cell]);
      }
      map = std::move(merged);
    }
    for (int j = 0; j < n; ++j) core::ScatterSparse(sparse[j], &dense[j]);
    std::vector<core::SparseMapView> views(sparse.begin(), sparse.end());
    core::Tensor want, got;
    REQUIRE(MaxFusion(ego, dense_views, &want).ok());
    REQUIRE(MaxFusion(ego, views, &got).ok());
    CAPTURE(n);
    REQUIRE(got.shape() == want.shape());
    CHECK(MaxRelativeError(got, want) == 0.0);
    if (n > 0)
      CHECK(got.at(0, 0, 5) == std::max(ego.at(0, 0, 5), -2.0f - std::abs(ego.at(0, 0, 5))));
    // Twice in a row (the per-thread coverage counts are reset).
    REQUIRE(MaxFusion(ego, views, &got).ok());
    CHECK(MaxRelativeError(got, want) == 0.0);
  }
  core::SparseMap wrong;
  wrong.Reset(c, h, w + 1);
  const core::SparseMapView bad[] = {wrong};
  core::Tensor out;
  CHECK(MaxFusion(ego, bad, &out).code() == StatusCode::kShapeMismatch);
}

}  // namespace
}  // namespace fadelink::model

namespace fadelink::model {
namespace {

TEST_CASE("AttentionFusion matches Where2comm's per-cell attention in PyTorch", "[model]") {
  auto file = core::testing::OpenGolden("attention.safetensors");
  const core::Tensor ego = core::testing::ReadGolden(*file, "input.ego");
  const core::Tensor expected = core::testing::ReadGolden(*file, "output.fused");
  const std::vector<float> all = core::testing::ReadValues(*file, "input.shared");
  const core::Shape3 s = ego.shape();
  const int n = static_cast<int>(all.size() / s.size());
  REQUIRE(n == 3);
  std::vector<core::ConstTensorView> shared;
  for (int j = 0; j < n; ++j) shared.emplace_back(all.data() + j * s.size(), s);
  core::Tensor out;
  REQUIRE(AttentionFusion(ego, shared, &out).ok());
  CHECK(core::testing::MaxRelativeError(out, expected) <= core::testing::kGoldenTolerance);

  // Alone, the ego attends only to itself.
  core::Tensor alone;
  REQUIRE(AttentionFusion(ego, {}, &alone).ok());
  CHECK(core::testing::MaxRelativeError(alone, ego) == 0.0);
  const core::Tensor wrong(s.c, s.h + 1, s.w);
  const core::ConstTensorView bad[] = {wrong};
  CHECK(AttentionFusion(ego, bad, &out).code() == StatusCode::kShapeMismatch);
}

}  // namespace
}  // namespace fadelink::model
