#include "fadelink/model/compressor.h"

#include <Eigen/LU>
#include <algorithm>
#include <catch2/catch.hpp>
#include <cmath>
#include <random>
#include <string>
#include <utility>
#include <vector>

#include "reference_ops.h"

namespace fadelink::model {
namespace {

using Catch::Matchers::Contains;
using core::testing::MaxError;
using core::testing::RandomBatchNorm;
using core::testing::RandomConv;
using core::testing::RandomTensor;
using core::testing::ReferenceBatchNorm;
using core::testing::ReferenceConv;

double MaxAbsDifference(const core::Tensor& a, const core::Tensor& b) {
  REQUIRE(a.shape() == b.shape());
  return (a.matrix() - b.matrix()).cwiseAbs().maxCoeff();
}

// Rows = cells: [HW, C] from a C x H x W map.
core::RowMatrixXf CellsOf(const core::Tensor& t) { return t.matrix().transpose(); }

std::unique_ptr<LinearCompressor> RandomLinear(int c, int c_small, std::mt19937& rng) {
  const core::ConvWeights enc = RandomConv(c_small, c, 1, true, rng);
  const core::ConvWeights dec = RandomConv(c, c_small, 1, true, rng);
  auto linear = LinearCompressor::FromWeights(enc.weight, enc.bias, dec.weight, dec.bias);
  REQUIRE(linear.ok());
  return std::move(linear).value();
}

TEST_CASE("LinearCompressor: exact round trip when the decoder inverts the encoder",
          "[model][compressor]") {
  std::mt19937 rng(2);
  const int c = 8;
  // A well-conditioned encoder: identity plus a small perturbation, and its exact inverse.
  core::RowMatrixXf enc =
      core::RowMatrixXf::Identity(c, c) + 0.1f * RandomConv(c, c, 1, false, rng).weight;
  Eigen::VectorXf enc_b = RandomConv(c, c, 1, true, rng).bias;
  const core::RowMatrixXf dec = enc.cast<double>().inverse().cast<float>();
  const Eigen::VectorXf dec_b = -(dec * enc_b);
  auto linear = LinearCompressor::FromWeights(enc, enc_b, dec, dec_b);
  REQUIRE(linear.ok());
  const core::Tensor map = RandomTensor({c, 5, 7}, rng);
  core::Tensor small, back;
  (*linear)->CompressMap(map, &small);
  (*linear)->DecompressMap(small, &back);
  CHECK(MaxError(back, map) < 1e-5);
}

TEST_CASE("LinearCompressor: cell and map paths agree with the 1x1 conv reference",
          "[model][compressor]") {
  std::mt19937 rng(3);
  const auto linear = RandomLinear(12, 4, rng);
  CHECK(linear->in_channels() == 12);
  CHECK(linear->out_channels() == 4);
  CHECK(linear->is_pointwise());
  const core::Tensor map = RandomTensor({12, 5, 6}, rng);

  core::Tensor small_map;
  linear->CompressMap(map, &small_map);
  REQUIRE(small_map.shape() == core::Shape3{4, 5, 6});
  CHECK(MaxError(small_map, ReferenceConv(map, linear->encoder(), 1)) < 1e-5);

  core::RowMatrixXf small_cells;
  linear->CompressCells(CellsOf(map), &small_cells);
  REQUIRE(small_cells.rows() == 30);
  REQUIRE(small_cells.cols() == 4);
  const core::RowMatrixXf map_cells = CellsOf(small_map);
  CHECK(MaxError(small_cells.data(), map_cells.data(), small_cells.size()) < 1e-5);

  // A subset of gathered cells (as the codec sends) gives the same rows.
  const core::RowMatrixXf some = CellsOf(map).middleRows(7, 3);
  core::RowMatrixXf some_small;
  linear->CompressCells(some, &some_small);
  const core::RowMatrixXf expected_rows = map_cells.middleRows(7, 3);
  CHECK(MaxError(some_small.data(), expected_rows.data(), some_small.size()) < 1e-5);

  core::Tensor back_map;
  linear->DecompressMap(small_map, &back_map);
  REQUIRE(back_map.shape() == core::Shape3{12, 5, 6});
  CHECK(MaxError(back_map, ReferenceConv(small_map, linear->decoder(), 1)) < 1e-5);
  core::RowMatrixXf back_cells;
  linear->DecompressCells(small_cells, &back_cells);
  const core::RowMatrixXf back_map_cells = CellsOf(back_map);
  CHECK(MaxError(back_cells.data(), back_map_cells.data(), back_cells.size()) < 1e-5);
}

TEST_CASE("LinearCompressor::FromWeights rejects inconsistent shapes", "[model][compressor]") {
  const core::RowMatrixXf enc = core::RowMatrixXf::Ones(4, 12);
  CHECK(LinearCompressor::FromWeights(enc, Eigen::VectorXf(4), core::RowMatrixXf::Ones(12, 5),
                                      Eigen::VectorXf(12))
            .status()
            .code() == StatusCode::kShapeMismatch);
  CHECK(LinearCompressor::FromWeights(enc, Eigen::VectorXf(3), core::RowMatrixXf::Ones(12, 4),
                                      Eigen::VectorXf(12))
            .status()
            .code() == StatusCode::kShapeMismatch);
  CHECK(LinearCompressor::FromWeights(core::RowMatrixXf(), Eigen::VectorXf(), core::RowMatrixXf(),
                                      Eigen::VectorXf())
            .status()
            .code() == StatusCode::kShapeMismatch);
  // Biases may be absent.
  CHECK(LinearCompressor::FromWeights(enc, Eigen::VectorXf(), core::RowMatrixXf::Ones(12, 4),
                                      Eigen::VectorXf())
            .ok());
}

struct NaiveLayers {
  core::ConvWeights enc, dec0, dec1;
  core::BatchNormParams enc_bn, dec0_bn, dec1_bn;
};

NaiveLayers RandomNaive(int c, int c_small, std::mt19937& rng) {
  NaiveLayers l;
  l.enc = RandomConv(c_small, c, 3, true, rng);
  l.dec0 = RandomConv(c, c_small, 3, true, rng);
  l.dec1 = RandomConv(c, c, 3, true, rng);
  l.enc_bn = RandomBatchNorm(c_small, 1e-3f, rng);
  l.dec0_bn = RandomBatchNorm(c, 1e-3f, rng);
  l.dec1_bn = RandomBatchNorm(c, 1e-3f, rng);
  return l;
}

TEST_CASE("NaiveCompressor equals explicit conv + BN + ReLU", "[model][compressor]") {
  std::mt19937 rng(4);
  const NaiveLayers l = RandomNaive(8, 2, rng);
  auto naive = NaiveCompressor::FromLayers(l.enc, l.enc_bn, l.dec0, l.dec0_bn, l.dec1, l.dec1_bn);
  REQUIRE(naive.ok());
  CHECK_FALSE((*naive)->is_pointwise());
  CHECK((*naive)->in_channels() == 8);
  CHECK((*naive)->out_channels() == 2);
  const core::Tensor map = RandomTensor({8, 6, 9}, rng);

  core::Tensor expected_small = ReferenceConv(map, l.enc, 1);
  ReferenceBatchNorm(l.enc_bn, true, &expected_small);
  core::Tensor small;
  (*naive)->CompressMap(map, &small);
  CHECK(MaxError(small, expected_small) < 1e-5);

  core::Tensor expected_back = ReferenceConv(expected_small, l.dec0, 1);
  ReferenceBatchNorm(l.dec0_bn, true, &expected_back);
  expected_back = ReferenceConv(expected_back, l.dec1, 1);
  ReferenceBatchNorm(l.dec1_bn, true, &expected_back);
  core::Tensor back;
  (*naive)->DecompressMap(expected_small, &back);
  CHECK(MaxError(back, expected_back) < 1e-5);

  // Layers that do not chain are input errors.
  CHECK(NaiveCompressor::FromLayers(l.enc, l.enc_bn, l.dec1, l.dec1_bn, l.dec1, l.dec1_bn)
            .status()
            .code() == StatusCode::kShapeMismatch);
  CHECK(NaiveCompressor::FromLayers(l.enc, l.dec0_bn, l.dec0, l.dec0_bn, l.dec1, l.dec1_bn)
            .status()
            .code() == StatusCode::kShapeMismatch);
}

TEST_CASE("NaiveCompressor decodes a sparse map around its cells as the full decode does",
          "[model][compressor]") {
  std::mt19937 rng(9);
  const NaiveLayers l = RandomNaive(16, 8, rng);
  auto naive = NaiveCompressor::FromLayers(l.enc, l.enc_bn, l.dec0, l.dec0_bn, l.dec1, l.dec1_bn);
  REQUIRE(naive.ok());
  std::normal_distribution<float> normal(0.0f, 1.0f);
  // A taller map, an odd width, two rows, and one row (decoded in full).
  for (const auto& [h, w] :
       {std::pair{21, 48}, std::pair{21, 30}, std::pair{2, 9}, std::pair{1, 7}}) {
    const int last = h * w - 1;
    std::vector<std::vector<int32_t>> sets = {
        {},
        {0, w - 1, last - (w - 1), last},                         // corners
        {w / 2, (h / 2) * w, (h / 2) * w + w - 1, last - w / 2},  // edges
        {},                                                       // random, below
        {},                                                       // every cell
    };
    std::bernoulli_distribution sent(0.05);
    for (int32_t c = 0; c <= last; ++c) {
      if (sent(rng)) sets[3].push_back(c);
      sets[4].push_back(c);
    }
    if (h > 8) {
      for (int x = 10; x < 15; ++x) sets[3].insert(sets[3].end(), {7 * w + x, 8 * w + x});
    }
    core::Tensor zero_map(8, h, w), zero_out;
    (*naive)->DecompressMap(zero_map, &zero_out);
    for (size_t s = 0; s < sets.size(); ++s) {
      INFO(h << " x " << w << ", cell set " << s);
      core::Tensor map(8, h, w);
      for (const int32_t cell : sets[s]) {
        for (int c = 0; c < 8; ++c) map.channel_data(c)[cell] = normal(rng);
      }
      core::Tensor full, sparse;
      (*naive)->DecompressMap(map, &full);
      (*naive)->DecompressSparseMap(map, sets[s], &sparse);
      // fp32 sums in another order only: within 1e-6 of the map's scale.
      const double scale = full.matrix().cwiseAbs().maxCoeff();
      CHECK(MaxAbsDifference(sparse, full) <= 1e-6 * scale);
      // At the cells only, as a receiver keeps them.
      std::vector<float> rows(sets[s].size() * 16, -1.0f);
      (*naive)->DecompressAtCells(map, sets[s], rows.data());
      double worst = 0;
      for (size_t i = 0; i < sets[s].size(); ++i) {
        for (int c = 0; c < 16; ++c) {
          worst = std::max(worst,
                           double{std::abs(rows[i * 16 + c] - full.channel_data(c)[sets[s][i]])});
        }
      }
      CHECK(worst <= 1e-6 * scale);
      // The cells change the output, so the comparison above is not the zero map's.
      if (!sets[s].empty()) CHECK(MaxError(full, zero_out) > 1e-3);
    }
  }
}

// Writes conv + BN tensors under PyTorch's state_dict names.
void AddConv(core::SafetensorsWriter* w, const std::string& name, const core::ConvWeights& conv) {
  const int64_t k = conv.kernel;
  REQUIRE(w->AddFloat(name + ".weight", {conv.out_channels(), conv.in_channels(), k, k},
                      std::span<const float>(conv.weight.data(), conv.weight.size()))
              .ok());
  REQUIRE(w->AddFloat(name + ".bias", {conv.out_channels()},
                      std::span<const float>(conv.bias.data(), conv.bias.size()))
              .ok());
}
void AddBatchNorm(core::SafetensorsWriter* w, const std::string& name,
                  const core::BatchNormParams& bn) {
  const int64_t n = bn.gamma.size();
  const std::pair<const char*, const Eigen::VectorXf*> fields[] = {{".weight", &bn.gamma},
                                                                   {".bias", &bn.beta},
                                                                   {".running_mean", &bn.mean},
                                                                   {".running_var", &bn.var}};
  for (const auto& [suffix, v] : fields) {
    REQUIRE(w->AddFloat(name + suffix, {n}, std::span<const float>(v->data(), n)).ok());
  }
  const int64_t tracked = 7;
  REQUIRE(w->Add(name + ".num_batches_tracked", core::DType::kI64, {},
                 std::span<const uint8_t>(reinterpret_cast<const uint8_t*>(&tracked), 8))
              .ok());
}

core::SafetensorsWriter NaiveFile(const NaiveLayers& l, const std::string& prefix) {
  core::SafetensorsWriter w;
  AddConv(&w, prefix + "encoder.0", l.enc);
  AddBatchNorm(&w, prefix + "encoder.1", l.enc_bn);
  AddConv(&w, prefix + "decoder.0", l.dec0);
  AddBatchNorm(&w, prefix + "decoder.1", l.dec0_bn);
  AddConv(&w, prefix + "decoder.3", l.dec1);
  AddBatchNorm(&w, prefix + "decoder.4", l.dec1_bn);
  return w;
}

StatusOr<std::unique_ptr<core::ChannelCompressor>> LoadFrom(const std::vector<uint8_t>& bytes,
                                                            std::string_view prefix) {
  auto file = core::SafetensorsFile::FromBuffer(bytes);
  REQUIRE(file.ok());
  return LoadCompressor(**file, prefix);
}

TEST_CASE("LoadCompressor reads the linear layout by state_dict names", "[model][compressor]") {
  std::mt19937 rng(5);
  const core::ConvWeights enc = RandomConv(4, 12, 1, true, rng);
  const core::ConvWeights dec = RandomConv(12, 4, 1, true, rng);
  core::SafetensorsWriter w;
  AddConv(&w, "fusion.compressor.encoder", enc);
  AddConv(&w, "fusion.compressor.decoder", dec);
  const std::vector<uint8_t> bytes = w.Serialize();

  auto loaded = LoadFrom(bytes, "fusion.compressor.");
  REQUIRE(loaded.ok());
  const core::ChannelCompressor& c = **loaded;
  CHECK(c.is_pointwise());
  CHECK(c.in_channels() == 12);
  CHECK(c.out_channels() == 4);
  const core::Tensor map = RandomTensor({12, 3, 5}, rng);
  core::Tensor small, back;
  c.CompressMap(map, &small);
  CHECK(MaxError(small, ReferenceConv(map, enc, 1)) < 1e-5);
  c.DecompressMap(small, &back);
  CHECK(MaxError(back, ReferenceConv(small, dec, 1)) < 1e-5);

  const Status wrong_prefix = LoadFrom(bytes, "compressor.").status();
  CHECK(wrong_prefix.code() == StatusCode::kNotFound);
  CHECK_THAT(wrong_prefix.message(), Contains("compressor.encoder.weight"));
}

TEST_CASE("LoadCompressor reads the naive layout and folds its BatchNorms", "[model][compressor]") {
  std::mt19937 rng(6);
  const NaiveLayers l = RandomNaive(6, 3, rng);
  auto loaded = LoadFrom(NaiveFile(l, "").Serialize(), "");
  REQUIRE(loaded.ok());
  CHECK_FALSE((*loaded)->is_pointwise());
  const core::Tensor map = RandomTensor({6, 4, 5}, rng);
  core::Tensor expected = ReferenceConv(map, l.enc, 1);
  ReferenceBatchNorm(l.enc_bn, true, &expected);
  core::Tensor small;
  (*loaded)->CompressMap(map, &small);
  CHECK(MaxError(small, expected) < 1e-5);
}

// Rebuilds a file without `drop`, or with `reshape` given a wrong shape.
std::vector<uint8_t> Edited(const std::vector<uint8_t>& bytes, const std::string& drop,
                            const std::string& reshape) {
  auto file = core::SafetensorsFile::FromBuffer(bytes);
  REQUIRE(file.ok());
  core::SafetensorsWriter w;
  for (const core::TensorInfo& t : (*file)->tensors()) {
    if (t.name == drop) continue;
    std::vector<int64_t> shape = t.shape;
    std::span<const uint8_t> data = t.bytes;
    if (t.name == reshape) {
      shape[0] -= 1;  // one output channel fewer
      data = data.first(data.size() / t.shape[0] * shape[0]);
    }
    REQUIRE(w.Add(t.name, t.dtype, shape, data).ok());
  }
  return w.Serialize();
}

TEST_CASE("LoadCompressor errors name the tensor", "[model][compressor]") {
  std::mt19937 rng(7);
  const std::vector<uint8_t> naive = NaiveFile(RandomNaive(4, 2, rng), "m.").Serialize();
  REQUIRE(LoadFrom(naive, "m.").ok());

  for (const std::string name :
       {"m.encoder.0.bias", "m.encoder.1.running_var", "m.decoder.0.weight", "m.decoder.1.weight",
        "m.decoder.3.bias", "m.decoder.4.running_mean"}) {
    const Status missing = LoadFrom(Edited(naive, name, ""), "m.").status();
    INFO(missing.ToString());
    CHECK(missing.code() == StatusCode::kNotFound);
    CHECK_THAT(missing.message(), Contains("'" + name + "'"));
  }
  for (const std::string name : {"m.encoder.1.weight", "m.decoder.0.weight", "m.decoder.3.bias",
                                 "m.decoder.4.running_var"}) {
    const Status wrong = LoadFrom(Edited(naive, "", name), "m.").status();
    INFO(wrong.ToString());
    CHECK(wrong.code() == StatusCode::kShapeMismatch);
    CHECK_THAT(wrong.message(), Contains("'" + name + "'"));
  }

  std::mt19937 rng2(8);
  core::SafetensorsWriter w;
  AddConv(&w, "encoder", RandomConv(4, 12, 1, true, rng2));
  AddConv(&w, "decoder", RandomConv(12, 4, 3, true, rng2));  // a 3x3 decoder is not linear
  const Status wrong_kernel = LoadFrom(w.Serialize(), "").status();
  CHECK(wrong_kernel.code() == StatusCode::kShapeMismatch);
  CHECK_THAT(wrong_kernel.message(), Contains("'decoder.weight'"));

  const Status nothing = LoadFrom(core::SafetensorsWriter().Serialize(), "x.").status();
  CHECK(nothing.code() == StatusCode::kNotFound);
  CHECK_THAT(nothing.message(), Contains("x.encoder.0.weight"));
}

}  // namespace
}  // namespace fadelink::model
