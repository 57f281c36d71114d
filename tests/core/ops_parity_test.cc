// PyTorch parity of the warp and the Gaussian smoothing against golden files written by
// tests/python/make_golden_ops.py (affine_grid + grid_sample as OpenCOOD/HEAL call them;
// Where2Comm's smoothing conv).
#include <array>
#include <catch2/catch.hpp>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include "fadelink/core/ops.h"
#include "fadelink/core/safetensors.h"
#include "reference_ops.h"
#include "sparse_testing.h"

namespace fadelink::core {
namespace {

using testing::MaxError;

std::unique_ptr<SafetensorsFile> OpenGolden(const std::string& leaf) {
  auto file = SafetensorsFile::Open(std::string(FADELINK_TESTDATA_DIR) + "/ops/" + leaf);
  INFO((file.ok() ? std::string() : file.status().ToString()));
  REQUIRE(file.ok());
  return std::move(file).value();
}

int CaseCount(const SafetensorsFile& file) {
  const auto it = file.metadata().find("cases");
  REQUIRE(it != file.metadata().end());
  return std::stoi(it->second);
}

float Scalar(const SafetensorsFile& file, const std::string& name) {
  std::vector<float> v;
  const std::vector<int64_t> shape = {1};
  REQUIRE(file.ReadFloat(name, shape, &v).ok());
  return v[0];
}

struct GoldenCase {
  Tensor input, expected;
  std::vector<float> transform;  // warp cases: the 4x4
  float cell_size = 0.0f;
};

GoldenCase ReadCase(const SafetensorsFile& file, const std::string& prefix) {
  auto input = file.ReadTensor(prefix + "input");
  auto expected = file.ReadTensor(prefix + "output");
  REQUIRE(input.ok());
  REQUIRE(expected.ok());
  return {std::move(input).value(), std::move(expected).value(), {}, 0.0f};
}

GoldenCase ReadWarpCase(const SafetensorsFile& file, const std::string& prefix) {
  GoldenCase golden = ReadCase(file, prefix);
  const std::vector<int64_t> shape = {4, 4};
  REQUIRE(file.ReadFloat(prefix + "transform", shape, &golden.transform).ok());
  golden.cell_size = Scalar(file, prefix + "cell_size");
  return golden;
}

TEST_CASE("WarpAffine matches PyTorch affine_grid + grid_sample", "[core][ops][parity]") {
  const auto file = OpenGolden("warp.safetensors");
  const int cases = CaseCount(*file);
  REQUIRE(cases >= 8);
  for (int i = 0; i < cases; ++i) {
    const std::string p = "case" + std::to_string(i) + ".";
    const GoldenCase golden = ReadWarpCase(*file, p);
    Tensor out;
    WarpAffine(golden.input, std::span<const float, 16>(golden.transform.data(), 16),
               golden.cell_size, &out);
    INFO("case " << i);
    CHECK(MaxError(out, golden.expected) <= 1e-5);
  }
}

TEST_CASE("WarpAffineSparse matches the golden warps on all and on random cells",
          "[core][ops][parity][sparse]") {
  const auto file = OpenGolden("warp.safetensors");
  const int cases = CaseCount(*file);
  std::mt19937 rng(4);
  for (int i = 0; i < cases; ++i) {
    const std::string p = "case" + std::to_string(i) + ".";
    const GoldenCase golden = ReadWarpCase(*file, p);
    const std::span<const float, 16> transform(golden.transform.data(), 16);
    const float cell = golden.cell_size;
    const Shape3 s = golden.input.shape();
    INFO("case " << i);
    // Every cell sent: the sparse warp is PyTorch's warp.
    const std::vector<int32_t> all = testing::RandomCells(s.h, s.w, s.h * s.w, rng);
    SparseMap warped;
    WarpAffineSparse(testing::SparseFromDense(golden.input, all), transform, cell, &warped);
    Tensor scattered;
    ScatterSparse(warped, &scattered);
    CHECK(MaxError(scattered, golden.expected) <= 1e-5);
    // A tenth of the cells: equal to the dense warp of the scattered map.
    const std::vector<int32_t> some = testing::RandomCells(s.h, s.w, s.h * s.w / 10 + 1, rng);
    const testing::SparseWarpCheck check =
        testing::CompareSparseWarp(testing::SparseFromDense(golden.input, some), transform, cell);
    CHECK(check.value_error == 0.0);  // the same arithmetic (WarpSum)
    CHECK(check.mask_error == 0.0);
    CHECK(check.nonzero_outside == 0);
  }
}

TEST_CASE("GaussianSmooth matches Where2Comm's smoothing conv", "[core][ops][parity]") {
  const auto file = OpenGolden("smooth.safetensors");
  const int cases = CaseCount(*file);
  REQUIRE(cases >= 2);
  for (int i = 0; i < cases; ++i) {
    const std::string p = "case" + std::to_string(i) + ".";
    const GoldenCase golden = ReadCase(*file, p);
    Tensor out;
    GaussianSmooth(golden.input, static_cast<int>(Scalar(*file, p + "kernel_size")),
                   Scalar(*file, p + "sigma"), &out);
    INFO("case " << i);
    CHECK(MaxError(out, golden.expected) <= 1e-5);
  }
}

}  // namespace
}  // namespace fadelink::core

namespace fadelink::core {
namespace {

TEST_CASE("ConvTranspose matches PyTorch conv_transpose2d (kernel = stride)",
          "[core][ops][parity]") {
  const auto file = OpenGolden("convtranspose.safetensors");
  const int cases = CaseCount(*file);
  REQUIRE(cases >= 4);
  for (int i = 0; i < cases; ++i) {
    const std::string p = "case" + std::to_string(i) + ".";
    INFO("case " << i);
    const GoldenCase golden = ReadCase(*file, p);
    const TensorInfo* info = file->Find(p + "weight");
    REQUIRE(info != nullptr);
    const int64_t c_in = info->shape[0], c_out = info->shape[1], s = info->shape[2];
    REQUIRE(static_cast<float>(s) == Scalar(*file, p + "stride"));
    std::vector<float> weight, bias;
    REQUIRE(file->ReadFloat(p + "weight", {}, &weight).ok());
    REQUIRE(file->ReadFloat(p + "bias", {}, &bias).ok());
    // PyTorch's [in, out, s, s] into the op's conv layout [out, in * s * s].
    ConvWeights w;
    w.kernel = static_cast<int>(s);
    w.weight.resize(c_out, c_in * s * s);
    for (int64_t ci = 0; ci < c_in; ++ci)
      for (int64_t o = 0; o < c_out; ++o)
        for (int64_t t = 0; t < s * s; ++t)
          w.weight(o, ci * s * s + t) = weight[(ci * c_out + o) * s * s + t];
    w.bias = Eigen::Map<const Eigen::VectorXf>(bias.data(), c_out);
    Tensor out;
    ConvTranspose(golden.input, w, &out);
    REQUIRE(out.shape() == golden.expected.shape());
    CHECK(MaxError(out, golden.expected) <= 1e-5);
  }
}

}  // namespace
}  // namespace fadelink::core
