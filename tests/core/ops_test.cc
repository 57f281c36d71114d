// GCC 12 false positive inside its AVX-512 intrinsics when Eigen reductions are inlined.
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"

#include "fadelink/core/ops.h"

#include <array>
#include <catch2/catch.hpp>
#include <cmath>
#include <numbers>
#include <random>
#include <vector>

#include "model_golden.h"
#include "reference_ops.h"

namespace fadelink::core {
namespace {

using testing::MaxError;
using testing::RandomConv;
using testing::RandomTensor;
using testing::ReferenceConv;
using testing::Transform;

TEST_CASE("Conv1x1 equals the reference loop and reuses its output", "[core][ops]") {
  std::mt19937 rng(1);
  const Tensor in = RandomTensor({24, 5, 7}, rng);
  for (const bool bias : {true, false}) {
    const ConvWeights w = RandomConv(6, 24, 1, bias, rng);
    Tensor out;
    Conv1x1(in, w, &out);
    REQUIRE(out.shape() == Shape3{6, 5, 7});
    CHECK(MaxError(out, ReferenceConv(in, w, 1)) < 1e-5);
    const float* storage = out.data();
    Conv1x1(in, w, &out);
    CHECK(out.data() == storage);
  }
}

TEST_CASE("Conv1x1AtCells equals the dense conv at those cells", "[core][ops]") {
  std::mt19937 rng(2);
  const Tensor in = RandomTensor({16, 6, 9}, rng);
  const ConvWeights w = RandomConv(5, 16, 1, true, rng);
  Tensor dense;
  Conv1x1(in, w, &dense);
  const std::vector<int32_t> cells = {0, 53, 17, 8, 9, 40};
  RowMatrixXf at_cells;
  Conv1x1AtCells(in, cells, w, &at_cells);
  REQUIRE(at_cells.rows() == 5);
  REQUIRE(at_cells.cols() == 6);
  for (int o = 0; o < 5; ++o) {
    for (size_t k = 0; k < cells.size(); ++k) {
      CHECK(at_cells(o, k) == Approx(dense.channel_data(o)[cells[k]]).margin(1e-5));
    }
  }
  Conv1x1AtCells(in, {}, w, &at_cells);
  CHECK(at_cells.cols() == 0);
}

TEST_CASE("FoldBatchNorm equals conv followed by batch norm", "[core][ops]") {
  std::mt19937 rng(3);
  const Tensor in = RandomTensor({8, 6, 5}, rng);
  for (const int k : {1, 3}) {
    const ConvWeights conv = RandomConv(4, 8, k, k == 3, rng);
    const BatchNormParams bn = testing::RandomBatchNorm(4, 1e-3f, rng);
    Tensor expected = ReferenceConv(in, conv, 1);
    testing::ReferenceBatchNorm(bn, /*relu=*/false, &expected);
    const ConvWeights folded = FoldBatchNorm(conv, bn);
    Tensor out;
    if (k == 1) {
      Conv1x1(in, folded, &out);
    } else {
      Conv3x3(in, folded, 1, &out);
    }
    CHECK(MaxError(out, expected) < 1e-5);
  }
}

TEST_CASE("Conv3x3 equals the reference loop at stride 1 and 2", "[core][ops]") {
  std::mt19937 rng(4);
  for (const Shape3 shape :
       {Shape3{7, 9, 13}, Shape3{3, 8, 10}, Shape3{5, 1, 1}, Shape3{4, 2, 5}}) {
    const Tensor in = RandomTensor(shape, rng);
    for (const int stride : {1, 2}) {
      const ConvWeights w = RandomConv(6, shape.c, 3, stride == 1, rng);
      Tensor out;
      Conv3x3(in, w, stride, &out);
      const Tensor expected = ReferenceConv(in, w, stride);
      INFO("shape " << shape.c << "x" << shape.h << "x" << shape.w << " stride " << stride);
      CHECK(MaxError(out, expected) < 1e-5);
    }
  }
}

TEST_CASE("Linear equals x W^T + b", "[core][ops]") {
  std::mt19937 rng(5);
  std::normal_distribution<float> normal(0.0f, 1.0f);
  RowMatrixXf in(7, 10), weight(4, 10);
  Eigen::VectorXf bias(4);
  for (int64_t i = 0; i < in.size(); ++i) in.data()[i] = normal(rng);
  for (int64_t i = 0; i < weight.size(); ++i) weight.data()[i] = normal(rng);
  for (int i = 0; i < 4; ++i) bias[i] = normal(rng);
  RowMatrixXf out;
  Linear(in, weight, bias, &out);
  REQUIRE(out.rows() == 7);
  REQUIRE(out.cols() == 4);
  for (int r = 0; r < 7; ++r) {
    for (int o = 0; o < 4; ++o) {
      double sum = bias[o];
      for (int i = 0; i < 10; ++i) sum += double{in(r, i)} * weight(o, i);
      CHECK(out(r, o) == Approx(sum).margin(1e-5));
    }
  }
  // A block of rows is accepted without a copy by the caller.
  Linear(in.middleRows(2, 3), weight, Eigen::VectorXf(), &out);
  REQUIRE(out.rows() == 3);
  CHECK(out(0, 1) == Approx(double((in.row(2) * weight.row(1).transpose()).value())).margin(1e-5));
}

TEST_CASE("MatMul equals the product, blocks with a row stride included", "[core][ops]") {
  std::mt19937 rng(6);
  std::normal_distribution<float> normal(0.0f, 1.0f);
  RowMatrixXf a(40, 70), b(70, 300);
  for (int64_t i = 0; i < a.size(); ++i) a.data()[i] = normal(rng);
  for (int64_t i = 0; i < b.size(); ++i) b.data()[i] = normal(rng);
  RowMatrixXf out;
  MatMul(a, b, &out);
  const RowMatrixXf expected = (a.cast<double>() * b.cast<double>()).cast<float>();
  REQUIRE(out.rows() == 40);
  REQUIRE(out.cols() == 300);
  CHECK((out - expected).cwiseAbs().maxCoeff() < 1e-4);
  // Blocks: a's left columns times b's top-left corner.
  MatMul(a.leftCols(20), b.topLeftCorner(20, 33), &out);
  const RowMatrixXf block =
      (a.leftCols(20).cast<double>() * b.topLeftCorner(20, 33).cast<double>()).cast<float>();
  REQUIRE(out.cols() == 33);
  CHECK((out - block).cwiseAbs().maxCoeff() < 1e-4);
}

TEST_CASE("Activations equal their formulas", "[core][ops]") {
  std::vector<float> x = {-30.0f, -3.5f, -1.0f, -1e-4f, 0.0f, 0.25f, 1.0f, 2.5f, 30.0f, 88.0f};
  const std::vector<float> original = x;
  const int64_t n = static_cast<int64_t>(x.size());

  ReluInPlace(x.data(), n);
  for (int64_t i = 0; i < n; ++i) CHECK(x[i] == std::max(0.0f, original[i]));

  x = original;
  SigmoidInPlace(x.data(), n);
  for (int64_t i = 0; i < n; ++i) {
    CHECK(x[i] == Approx(1.0 / (1.0 + std::exp(-double{original[i]}))).epsilon(1e-6).margin(1e-12));
  }

  x = original;
  GeluInPlace(x.data(), n);
  for (int64_t i = 0; i < n; ++i) {
    const double v = original[i];
    CHECK(x[i] ==
          Approx(0.5 * v * (1.0 + std::erf(v / std::sqrt(2.0)))).epsilon(1e-6).margin(1e-7));
  }

  std::vector<float> rows = {1.0f, 2.0f, 3.0f, 1000.0f, 1000.0f, -1000.0f};
  SoftmaxRowsInPlace(rows.data(), 2, 3);
  const double e = std::exp(1.0), e2 = std::exp(2.0), e3 = std::exp(3.0);
  CHECK(rows[0] == Approx(e / (e + e2 + e3)));
  CHECK(rows[1] == Approx(e2 / (e + e2 + e3)));
  CHECK(rows[2] == Approx(e3 / (e + e2 + e3)));
  CHECK(rows[3] == Approx(0.5));  // no overflow: max is subtracted first
  CHECK(rows[4] == Approx(0.5));
  CHECK(rows[5] == 0.0f);
}

TEST_CASE("LayerNormChannels equals nn.LayerNorm over channels", "[core][ops]") {
  std::mt19937 rng(6);
  Tensor in = RandomTensor({12, 4, 5}, rng);
  for (int64_t i = 0; i < in.size(); ++i) in.data()[i] = in.data()[i] * 3.0f + 5.0f;  // offset mean
  Eigen::VectorXf gamma(12), beta(12);
  for (int i = 0; i < 12; ++i) gamma[i] = 0.5f + 0.1f * i, beta[i] = 0.2f * i - 1.0f;
  Tensor out;
  LayerNormChannels(in, gamma, beta, 1e-5f, &out);
  REQUIRE(out.shape() == in.shape());
  Tensor expected(in.shape());
  for (int y = 0; y < 4; ++y) {
    for (int x = 0; x < 5; ++x) {
      double mean = 0.0, var = 0.0;
      for (int c = 0; c < 12; ++c) mean += in.at(c, y, x);
      mean /= 12;
      for (int c = 0; c < 12; ++c) var += (in.at(c, y, x) - mean) * (in.at(c, y, x) - mean);
      var /= 12;
      for (int c = 0; c < 12; ++c) {
        expected.at(c, y, x) = static_cast<float>(
            (in.at(c, y, x) - mean) / std::sqrt(var + 1e-5) * gamma[c] + beta[c]);
      }
    }
  }
  CHECK(MaxError(out, expected) < 1e-5);
}

TEST_CASE("GaussianSmooth equals Where2Comm's unnormalised 5x5 kernel with zero padding",
          "[core][ops]") {
  std::mt19937 rng(7);
  const Tensor plane = RandomTensor({1, 9, 11}, rng);
  for (const int k : {5, 3}) {
    const double sigma = k == 5 ? 1.0 : 0.7;
    Tensor out;
    GaussianSmooth(plane, k, static_cast<float>(sigma), &out);
    REQUIRE(out.shape() == plane.shape());
    const int r = k / 2;
    Tensor expected(plane.shape());
    for (int y = 0; y < 9; ++y) {
      for (int x = 0; x < 11; ++x) {
        double sum = 0.0;
        for (int dy = -r; dy <= r; ++dy) {
          for (int dx = -r; dx <= r; ++dx) {
            if (y + dy < 0 || y + dy >= 9 || x + dx < 0 || x + dx >= 11) continue;
            sum += 1.0 / (2.0 * std::numbers::pi * sigma) *
                   std::exp(-(dx * dx + dy * dy) / (2.0 * sigma * sigma)) *
                   plane.at(0, y + dy, x + dx);
          }
        }
        expected.at(0, y, x) = static_cast<float>(sum);
      }
    }
    CHECK(MaxError(out, expected) < 1e-5);
  }
  // The centre weight of the k = 5, sigma = 1 kernel is 1 / (2 pi): not normalised.
  Tensor impulse(1, 7, 7), out;
  impulse.at(0, 3, 3) = 1.0f;
  GaussianSmooth(impulse, 5, 1.0f, &out);
  CHECK(out.at(0, 3, 3) == Approx(1.0 / (2.0 * std::numbers::pi)));
  CHECK(out.at(0, 3, 5) == Approx(std::exp(-2.0) / (2.0 * std::numbers::pi)));
  CHECK(out.at(0, 0, 3) == 0.0f);
}

TEST_CASE("BilinearSample interpolates and pads with zeros", "[core][ops]") {
  std::mt19937 rng(8);
  const Tensor in = RandomTensor({3, 4, 5}, rng);
  float v[3];
  BilinearSample(in, 2.0f, 1.0f, v);
  for (int c = 0; c < 3; ++c) CHECK(v[c] == in.at(c, 1, 2));
  BilinearSample(in, 2.25f, 1.5f, v);
  for (int c = 0; c < 3; ++c) {
    const double top = 0.75 * in.at(c, 1, 2) + 0.25 * in.at(c, 1, 3);
    const double bottom = 0.75 * in.at(c, 2, 2) + 0.25 * in.at(c, 2, 3);
    CHECK(v[c] == Approx(0.5 * top + 0.5 * bottom).margin(1e-6));
  }
  BilinearSample(in, -0.5f, 0.0f, v);  // half of the first column, half padding
  for (int c = 0; c < 3; ++c) CHECK(v[c] == Approx(0.5 * in.at(c, 0, 0)).margin(1e-6));
  BilinearSample(in, 4.0f, 3.75f, v);  // bottom edge
  for (int c = 0; c < 3; ++c) CHECK(v[c] == Approx(0.25 * in.at(c, 3, 4)).margin(1e-6));
  for (const auto& [x, y] : {std::pair{-1.0f, 1.0f}, std::pair{5.0f, 1.0f}, std::pair{2.0f, 4.0f},
                             std::pair{1e30f, -1e30f}, std::pair{NAN, 0.0f}}) {
    BilinearSample(in, x, y, v);
    for (int c = 0; c < 3; ++c) CHECK(v[c] == 0.0f);
  }
}

TEST_CASE("WarpAffine: identity, whole-cell translation, 90 degree rotation", "[core][ops]") {
  std::mt19937 rng(9);
  const int h = 6, w = 10;
  const float cell = 0.8f;
  const Tensor in = RandomTensor({4, h, w}, rng);
  Tensor out;

  WarpAffine(in, Transform(0, 0, 0), cell, &out);
  REQUIRE(out.shape() == in.shape());
  CHECK(MaxError(out, in) < 1e-6);

  // Output cell (y, x) sees the neighbour's cell (y + 1, x + 2).
  WarpAffine(in, Transform(0, 2 * cell, 1 * cell), cell, &out);
  for (int c = 0; c < 4; ++c) {
    for (int y = 0; y < h; ++y) {
      for (int x = 0; x < w; ++x) {
        const float want = (y + 1 < h && x + 2 < w) ? in.at(c, y + 1, x + 2) : 0.0f;
        CHECK(out.at(c, y, x) == Approx(want).margin(1e-6));
      }
    }
  }

  // Yaw 90: metric (x, y) -> (-y, x); with the grid centred between cells (even H, W) every
  // output cell centre lands on an input cell centre.
  WarpAffine(in, Transform(90, 0, 0), cell, &out);
  int inside = 0;
  for (int c = 0; c < 4; ++c) {
    for (int y = 0; y < h; ++y) {
      for (int x = 0; x < w; ++x) {
        const int xs = (h + w) / 2 - 1 - y, ys = x - w / 2 + h / 2;
        const bool in_map = xs >= 0 && xs < w && ys >= 0 && ys < h;
        inside += in_map;
        CHECK(out.at(c, y, x) == Approx(in_map ? in.at(c, ys, xs) : 0.0f).margin(1e-5));
      }
    }
  }
  CHECK(inside == 4 * h * h);  // the rotated 10 x 6 map covers a 6 x 6 square of the output
}

TEST_CASE("WarpAffine equals BilinearSample at every cell for a general transform", "[core][ops]") {
  std::mt19937 rng(10);
  const float cell = 0.4f;
  // 3 channels: the one-plane path only; 19 channels on 7 x 13: two 8-channel interleaved blocks,
  // three leftover planes, and a cell count that is not a multiple of 8.
  for (const Shape3 shape : {Shape3{3, 12, 20}, Shape3{19, 7, 13}}) {
    const int h = shape.h, w = shape.w;
    const Tensor in = RandomTensor(shape, rng);
    const std::array<float, 16> m = Transform(23.0, 1.3, -0.7);
    Tensor out;
    WarpAffine(in, m, cell, &out);
    // Metric position of each output cell centre, transformed, back to pixel coordinates.
    std::vector<float> v(shape.c);
    for (int y = 0; y < h; ++y) {
      for (int x = 0; x < w; ++x) {
        const double px = (x + 0.5 - w / 2.0) * cell, py = (y + 0.5 - h / 2.0) * cell;
        const double qx = m[0] * px + m[1] * py + m[3], qy = m[4] * px + m[5] * py + m[7];
        BilinearSample(in, static_cast<float>(qx / cell + w / 2.0 - 0.5),
                       static_cast<float>(qy / cell + h / 2.0 - 0.5), v.data());
        for (int c = 0; c < shape.c; ++c) CHECK(out.at(c, y, x) == Approx(v[c]).margin(1e-5));
      }
    }
  }
}

TEST_CASE("Density refinement matches PyTorch", "[core]") {
  auto file = testing::OpenGolden("confidence.safetensors");
  const Tensor conf = testing::ReadGolden(*file, "output.confidence");
  const Tensor density = testing::ReadGolden(*file, "input.density");
  Tensor refined;
  RefineConfidence(conf, density, &refined);
  CHECK(testing::MaxRelativeError(refined, testing::ReadGolden(*file, "output.refined")) <=
        testing::kGoldenTolerance);
  // In place gives the same.
  Tensor in_place = conf;
  RefineConfidence(in_place, density, in_place.view());
  CHECK(testing::MaxRelativeError(in_place, refined) == 0.0);
}

TEST_CASE("Density refinement: densest cell goes to zero, constant density is no prior", "[core]") {
  Tensor conf(1, 1, 3), density(1, 1, 3), out;
  conf.at(0, 0, 0) = 0.5f;
  conf.at(0, 0, 1) = 0.8f;
  conf.at(0, 0, 2) = 0.9f;
  density.at(0, 0, 0) = 2;
  density.at(0, 0, 1) = 6;
  density.at(0, 0, 2) = 10;
  RefineConfidence(conf, density, &out);
  CHECK(out.at(0, 0, 0) == Approx(0.5f));         // least dense: unchanged
  CHECK(out.at(0, 0, 1) == Approx(0.8f * 0.5f));  // halfway
  CHECK(out.at(0, 0, 2) == 0.0f);                 // densest: reliable negative
  density.SetZero();
  for (int i = 0; i < 3; ++i) density.at(0, 0, i) = 7;
  RefineConfidence(conf, density, &out);
  for (int i = 0; i < 3; ++i) CHECK(out.at(0, 0, i) == conf.at(0, 0, i));
}

}  // namespace
}  // namespace fadelink::core
