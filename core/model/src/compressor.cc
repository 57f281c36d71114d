#include "fadelink/model/compressor.h"

#include <algorithm>
#include <string>
#include <utility>
#include <vector>

#include "fadelink/model/weights.h"

namespace fadelink::model {
namespace {

// The cells of an h x w map within `radius` (in x and in y) of a listed cell, each once, in the
// order first reached: *near. (*slot)[q] is q's index in *near, -1 for the cells not in it.
void CellsNear(std::span<const int32_t> cells, int h, int w, int radius, std::vector<int32_t>* slot,
               std::vector<int32_t>* near) {
  slot->assign(size_t(h) * w, -1);
  near->clear();
  for (const int32_t cell : cells) {
    FADELINK_CHECK(cell >= 0 && cell < int64_t{h} * w, "NaiveCompressor: cell outside the map");
    const int y = cell / w, x = cell % w;
    for (int yy = std::max(0, y - radius); yy <= std::min(h - 1, y + radius); ++yy) {
      for (int xx = std::max(0, x - radius); xx <= std::min(w - 1, x + radius); ++xx) {
        int32_t& s = (*slot)[size_t(yy) * w + xx];
        if (s < 0) {
          s = static_cast<int32_t>(near->size());
          near->push_back(yy * w + xx);
        }
      }
    }
  }
}

constexpr float kNaiveBatchNormEps = 1e-3f;  // naive_compress.py: BatchNorm2d(..., eps=1e-3)

Status ShapeError(std::string_view what, int64_t got, int64_t want) {
  return Status(StatusCode::kShapeMismatch, std::string(what) + " has " + std::to_string(got) +
                                                " entries, expected " + std::to_string(want));
}

// Checks the size of a bias that may be absent (empty).
Status CheckBias(std::string_view what, const Eigen::VectorXf& bias, int64_t want) {
  if (bias.size() != 0 && bias.size() != want) return ShapeError(what, bias.size(), want);
  return OkStatus();
}

Status CheckBatchNorm(std::string_view what, const core::BatchNormParams& bn, int64_t want) {
  for (const Eigen::VectorXf* v : {&bn.gamma, &bn.beta, &bn.mean, &bn.var}) {
    if (v->size() != want) return ShapeError(what, v->size(), want);
  }
  return OkStatus();
}

void ApplyRows(const Eigen::Ref<const core::RowMatrixXf>& in, const core::ConvWeights& w,
               core::RowMatrixXf* out) {
  core::Linear(in, w.weight, w.bias, out);
}

void ConvRelu1x1(core::ConstTensorView in, const core::ConvWeights& w, core::Tensor* out) {
  core::Conv1x1(in, w, out);
  core::ReluInPlace(out->data(), out->size());
}

void ConvRelu(core::ConstTensorView in, const core::ConvWeights& w, core::Tensor* out) {
  core::Conv3x3(in, w, 1, out);
  core::ReluInPlace(out->data(), out->size());
}

}  // namespace

// ---- LinearCompressor

StatusOr<std::unique_ptr<LinearCompressor>> LinearCompressor::FromWeights(core::RowMatrixXf enc_w,
                                                                          Eigen::VectorXf enc_b,
                                                                          core::RowMatrixXf dec_w,
                                                                          Eigen::VectorXf dec_b) {
  const int64_t c = enc_w.cols(), c_small = enc_w.rows();
  if (c == 0 || c_small == 0) {
    return Status(StatusCode::kShapeMismatch, "linear compressor: empty encoder weight");
  }
  if (dec_w.rows() != c || dec_w.cols() != c_small) {
    return Status(StatusCode::kShapeMismatch,
                  "linear compressor: decoder weight is [" + std::to_string(dec_w.rows()) + ", " +
                      std::to_string(dec_w.cols()) + "], expected [" + std::to_string(c) + ", " +
                      std::to_string(c_small) + "]");
  }
  FADELINK_RETURN_IF_ERROR(CheckBias("linear compressor: encoder bias", enc_b, c_small));
  FADELINK_RETURN_IF_ERROR(CheckBias("linear compressor: decoder bias", dec_b, c));
  core::ConvWeights encoder{std::move(enc_w), std::move(enc_b), 1};
  core::ConvWeights decoder{std::move(dec_w), std::move(dec_b), 1};
  return std::unique_ptr<LinearCompressor>(
      new LinearCompressor(std::move(encoder), std::move(decoder)));
}

void LinearCompressor::CompressCells(const Eigen::Ref<const core::RowMatrixXf>& in,
                                     core::RowMatrixXf* out) const {
  ApplyRows(in, encoder_, out);
}

void LinearCompressor::DecompressCells(const Eigen::Ref<const core::RowMatrixXf>& in,
                                       core::RowMatrixXf* out) const {
  ApplyRows(in, decoder_, out);
}

void LinearCompressor::CompressMap(core::ConstTensorView in, core::Tensor* out) const {
  core::Conv1x1(in, encoder_, out);
}

void LinearCompressor::DecompressMap(core::ConstTensorView in, core::Tensor* out) const {
  core::Conv1x1(in, decoder_, out);
}

// ---- NaiveCompressor

StatusOr<std::unique_ptr<NaiveCompressor>> NaiveCompressor::FromLayers(
    const core::ConvWeights& encoder, const core::BatchNormParams& encoder_bn,
    const core::ConvWeights& decoder0, const core::BatchNormParams& decoder0_bn,
    const core::ConvWeights& decoder1, const core::BatchNormParams& decoder1_bn) {
  const core::ConvWeights* convs[] = {&encoder, &decoder0, &decoder1};
  const char* names[] = {"encoder", "decoder0", "decoder1"};
  for (int i = 0; i < 3; ++i) {
    if (convs[i]->kernel != 3 || convs[i]->weight.rows() == 0 || convs[i]->weight.cols() % 9 != 0 ||
        convs[i]->weight.cols() == 0) {
      return Status(StatusCode::kShapeMismatch,
                    std::string("naive compressor: ") + names[i] + " is not a 3x3 conv");
    }
    FADELINK_RETURN_IF_ERROR(CheckBias(std::string("naive compressor: ") + names[i] + " bias",
                                       convs[i]->bias, convs[i]->out_channels()));
  }
  const int c = encoder.in_channels(), c_small = encoder.out_channels();
  if (decoder0.in_channels() != c_small || decoder0.out_channels() != c ||
      decoder1.in_channels() != c || decoder1.out_channels() != c) {
    return Status(StatusCode::kShapeMismatch,
                  "naive compressor: layers do not chain C=" + std::to_string(c) +
                      " -> C'=" + std::to_string(c_small) + " -> C -> C");
  }
  FADELINK_RETURN_IF_ERROR(CheckBatchNorm("naive compressor: encoder BN", encoder_bn, c_small));
  FADELINK_RETURN_IF_ERROR(CheckBatchNorm("naive compressor: decoder0 BN", decoder0_bn, c));
  FADELINK_RETURN_IF_ERROR(CheckBatchNorm("naive compressor: decoder1 BN", decoder1_bn, c));
  return std::unique_ptr<NaiveCompressor>(new NaiveCompressor(
      core::FoldBatchNorm(encoder, encoder_bn), core::FoldBatchNorm(decoder0, decoder0_bn),
      core::FoldBatchNorm(decoder1, decoder1_bn)));
}

void NaiveCompressor::CompressMap(core::ConstTensorView in, core::Tensor* out) const {
  ConvRelu(in, encoder_, out);
}

NaiveCompressor::NaiveCompressor(core::ConvWeights encoder, core::ConvWeights decoder0,
                                 core::ConvWeights decoder1)
    : encoder_(std::move(encoder)),
      decoder0_(std::move(decoder0)),
      decoder1_(std::move(decoder1)),
      patch0_{decoder0_.weight, decoder0_.bias, 1},
      patch1_{decoder1_.weight, decoder1_.bias, 1} {
  DecompressMap(core::Tensor(encoder_.out_channels(), 3, 3), &zero_output_);
}

void NaiveCompressor::DecompressMap(core::ConstTensorView in, core::Tensor* out) const {
  thread_local core::Tensor hidden;
  ConvRelu(in, decoder0_, &hidden);
  ConvRelu(hidden, decoder1_, out);
}

void NaiveCompressor::DecompressSparseMap(core::ConstTensorView in, std::span<const int32_t> cells,
                                          core::Tensor* out) const {
  const int h = in.height(), w = in.width();
  // A single row or column has a border class the 3 x 3 zero output does not hold.
  if (h < 2 || w < 2) return DecompressMap(in, out);
  const int channels = in_channels();
  out->Resize({channels, h, w});
  for (int c = 0; c < channels; ++c) {
    for (int y = 0; y < h; ++y) {
      const float* zero = zero_output_.channel_data(c) + (y == 0 ? 0 : y == h - 1 ? 6 : 3);
      float* row = out->channel_data(c) + int64_t{y} * w;
      row[0] = zero[0];
      std::fill(row + 1, row + w - 1, zero[1]);
      row[w - 1] = zero[2];
    }
  }
  // The cells within 2 of a listed one (the decoder's reach), decoded as DecompressAtCells does.
  thread_local std::vector<int32_t> slot, targets;
  thread_local std::vector<float> rows;
  CellsNear(cells, h, w, 2, &slot, &targets);
  rows.resize(targets.size() * channels);
  DecompressAtCells(in, targets, rows.data());
  for (int c = 0; c < channels; ++c) {
    float* plane = out->channel_data(c);
    for (size_t i = 0; i < targets.size(); ++i) plane[targets[i]] = rows[i * channels + c];
  }
}

void NaiveCompressor::DecompressAtCells(core::ConstTensorView in, std::span<const int32_t> cells,
                                        float* rows) const {
  FADELINK_CHECK(in.channels() == out_channels(), "NaiveCompressor: input channels != C'");
  const int h = in.height(), w = in.width(), c_small = in.channels(), c = in_channels();
  const int k = static_cast<int>(cells.size());
  // The hidden layer is needed at the cells' 3 x 3 neighbourhoods: slot[q] is q's column.
  thread_local std::vector<int32_t> slot, needed;
  thread_local core::Tensor patches, hidden, out;
  CellsNear(cells, h, w, 1, &slot, &needed);
  // 3 x 3 patches as channels (c, ky, kx), the weights' column order; zero outside the map.
  // taps[t n + i]: the column of `plane` that tap t of cell at[i] reads, -1 outside the map.
  thread_local std::vector<int32_t> taps;
  auto gather = [&](int channels, auto plane, std::span<const int32_t> at, const int32_t* column,
                    core::Tensor* p) {
    const int n = static_cast<int>(at.size());
    taps.resize(size_t(9) * n);
    for (int i = 0; i < n; ++i) {
      const int y = at[i] / w, x = at[i] % w;
      for (int t = 0; t < 9; ++t) {
        const int yy = y + t / 3 - 1, xx = x + t % 3 - 1;
        const bool inside = yy >= 0 && yy < h && xx >= 0 && xx < w;
        const int q = yy * w + xx;
        taps[size_t(t) * n + i] = inside ? (column ? column[q] : q) : -1;
      }
    }
    p->Resize({9 * channels, 1, n});
    for (int ch = 0; ch < channels; ++ch) {
      const float* src = plane(ch);
      for (int t = 0; t < 9; ++t) {
        float* dst = p->channel_data(ch * 9 + t);
        const int32_t* tap = taps.data() + size_t(t) * n;
        for (int i = 0; i < n; ++i) dst[i] = tap[i] >= 0 ? src[tap[i]] : 0.0f;
      }
    }
  };
  gather(
      c_small, [&](int ch) { return in.channel_data(ch); }, needed, nullptr, &patches);
  ConvRelu1x1(patches, patch0_, &hidden);
  gather(
      c, [&](int ch) { return hidden.channel_data(ch); }, cells, slot.data(), &patches);
  ConvRelu1x1(patches, patch1_, &out);
  for (int ch = 0; ch < c; ++ch) {
    const float* src = out.channel_data(ch);
    for (int i = 0; i < k; ++i) rows[size_t(i) * c + ch] = src[i];
  }
}

// ---- loading

StatusOr<std::unique_ptr<core::ChannelCompressor>> LoadCompressor(const core::SafetensorsFile& file,
                                                                  std::string_view prefix) {
  const std::string p(prefix);
  if (file.Find(p + "encoder.weight") != nullptr) {
    FADELINK_ASSIGN_OR_RETURN(core::ConvWeights encoder, LoadConv(file, p + "encoder", 1));
    FADELINK_ASSIGN_OR_RETURN(
        core::ConvWeights decoder,
        LoadConv(file, p + "decoder", 1, encoder.in_channels(), encoder.out_channels()));
    FADELINK_ASSIGN_OR_RETURN(
        std::unique_ptr<LinearCompressor> linear,
        LinearCompressor::FromWeights(std::move(encoder.weight), std::move(encoder.bias),
                                      std::move(decoder.weight), std::move(decoder.bias)));
    return std::unique_ptr<core::ChannelCompressor>(std::move(linear));
  }
  if (file.Find(p + "encoder.0.weight") != nullptr) {
    FADELINK_ASSIGN_OR_RETURN(core::ConvWeights encoder, LoadConv(file, p + "encoder.0", 3));
    const int c = encoder.in_channels(), c_small = encoder.out_channels();
    FADELINK_ASSIGN_OR_RETURN(core::BatchNormParams encoder_bn,
                              LoadBatchNorm(file, p + "encoder.1", kNaiveBatchNormEps, c_small));
    FADELINK_ASSIGN_OR_RETURN(core::ConvWeights decoder0,
                              LoadConv(file, p + "decoder.0", 3, c, c_small));
    FADELINK_ASSIGN_OR_RETURN(core::BatchNormParams decoder0_bn,
                              LoadBatchNorm(file, p + "decoder.1", kNaiveBatchNormEps, c));
    FADELINK_ASSIGN_OR_RETURN(core::ConvWeights decoder1, LoadConv(file, p + "decoder.3", 3, c, c));
    FADELINK_ASSIGN_OR_RETURN(core::BatchNormParams decoder1_bn,
                              LoadBatchNorm(file, p + "decoder.4", kNaiveBatchNormEps, c));
    FADELINK_ASSIGN_OR_RETURN(std::unique_ptr<NaiveCompressor> naive,
                              NaiveCompressor::FromLayers(encoder, encoder_bn, decoder0,
                                                          decoder0_bn, decoder1, decoder1_bn));
    return std::unique_ptr<core::ChannelCompressor>(std::move(naive));
  }
  return Status(StatusCode::kNotFound, "no compressor at prefix '" + p + "': neither '" + p +
                                           "encoder.weight' (linear) nor '" + p +
                                           "encoder.0.weight' (naive) is present");
}

}  // namespace fadelink::model
