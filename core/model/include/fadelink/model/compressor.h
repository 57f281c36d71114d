// Channel compressors C x H x W -> C' x H x W and back, shared by the codec (sender compresses,
// receiver decompresses) and the model runtime. Weights load from safetensors with the tensor
// names of the PyTorch state_dict:
//
//   linear (1x1 conv each way, FadeLead / CoSDH style):
//     <prefix>encoder.weight [C', C, 1, 1]   <prefix>encoder.bias [C']
//     <prefix>decoder.weight [C, C', 1, 1]   <prefix>decoder.bias [C]
//   naive (OpenCOOD / HEAL opencood/models/sub_modules/naive_compress.py, all convs 3x3 pad 1,
//   every BatchNorm2d eps 1e-3, folded into its conv at load time):
//     <prefix>encoder.0.{weight [C', C, 3, 3], bias [C']}                       Conv2d(C, C')
//     <prefix>encoder.1.{weight, bias, running_mean, running_var} [C']         BN, then ReLU
//     <prefix>decoder.0.{weight [C, C', 3, 3], bias [C]}                        Conv2d(C', C)
//     <prefix>decoder.1.{weight, bias, running_mean, running_var} [C]          BN, then ReLU
//     <prefix>decoder.3.{weight [C, C, 3, 3], bias [C]}                         Conv2d(C, C)
//     <prefix>decoder.4.{weight, bias, running_mean, running_var} [C]          BN, then ReLU
//   (num_batches_tracked is ignored.)
//
// Thread safety: compressors are immutable after construction; all methods are const and may run
// concurrently. Outputs are caller-owned and resized (no allocation when capacity suffices).
#pragma once

#include <cstdint>
#include <memory>
#include <span>
#include <string_view>

#include "fadelink/core/channel_compressor.h"
#include "fadelink/core/ops.h"
#include "fadelink/core/safetensors.h"
#include "fadelink/core/status.h"
#include "fadelink/core/tensor.h"

namespace fadelink::model {

// Encoder and decoder are each a 1x1 conv with bias (no activation).
class LinearCompressor final : public core::ChannelCompressor {
 public:
  // enc_w [C', C], enc_b [C'], dec_w [C, C'], dec_b [C]. kShapeMismatch when they disagree.
  static StatusOr<std::unique_ptr<LinearCompressor>> FromWeights(core::RowMatrixXf enc_w,
                                                                 Eigen::VectorXf enc_b,
                                                                 core::RowMatrixXf dec_w,
                                                                 Eigen::VectorXf dec_b);
  int in_channels() const override { return encoder_.in_channels(); }
  int out_channels() const override { return encoder_.out_channels(); }
  bool is_pointwise() const override { return true; }
  void CompressCells(const Eigen::Ref<const core::RowMatrixXf>& in,
                     core::RowMatrixXf* out) const override;
  void DecompressCells(const Eigen::Ref<const core::RowMatrixXf>& in,
                       core::RowMatrixXf* out) const override;
  void CompressMap(core::ConstTensorView in, core::Tensor* out) const override;
  void DecompressMap(core::ConstTensorView in, core::Tensor* out) const override;

  const core::ConvWeights& encoder() const { return encoder_; }
  const core::ConvWeights& decoder() const { return decoder_; }

 private:
  LinearCompressor(core::ConvWeights encoder, core::ConvWeights decoder)
      : encoder_(std::move(encoder)), decoder_(std::move(decoder)) {}
  core::ConvWeights encoder_, decoder_;
};

// OpenCOOD's NaiveCompressor (layout above): 3x3 convs, so it is not pointwise and only the map
// paths apply. The BatchNorms are folded into the convs.
class NaiveCompressor final : public core::ChannelCompressor {
 public:
  // Conv weights with kernel 3 and biases (may be empty); BN parameters as in PyTorch.
  // kShapeMismatch when shapes disagree (encoder C -> C', decoder C' -> C -> C).
  static StatusOr<std::unique_ptr<NaiveCompressor>> FromLayers(
      const core::ConvWeights& encoder, const core::BatchNormParams& encoder_bn,
      const core::ConvWeights& decoder0, const core::BatchNormParams& decoder0_bn,
      const core::ConvWeights& decoder1, const core::BatchNormParams& decoder1_bn);
  int in_channels() const override { return encoder_.in_channels(); }
  int out_channels() const override { return encoder_.out_channels(); }
  bool is_pointwise() const override { return false; }
  void CompressMap(core::ConstTensorView in, core::Tensor* out) const override;
  // Uses a per-thread intermediate C x H x W map.
  void DecompressMap(core::ConstTensorView in, core::Tensor* out) const override;
  // The decoder's two 3x3 convs see 5 x 5 input cells, so away from the cells the output is the
  // zero map's, kept from construction; the cells within 2 of one are decoded as
  // DecompressAtCells decodes (per-thread scratch). Equal to DecompressMap up to the order fp32
  // sums run in, other GEMMs (within 1e-6 of the map's largest value; the tests measure it).
  void DecompressSparseMap(core::ConstTensorView in, std::span<const int32_t> cells,
                           core::Tensor* out) const override;
  // Per cell, not per window: the hidden layer at the cells' 3 x 3 neighbourhoods, then the
  // output at the cells, each one GEMM over gathered 3 x 3 patches (per-thread scratch).
  void DecompressAtCells(core::ConstTensorView in, std::span<const int32_t> cells,
                         float* rows) const override;

 private:
  NaiveCompressor(core::ConvWeights encoder, core::ConvWeights decoder0,
                  core::ConvWeights decoder1);

  core::ConvWeights encoder_, decoder0_, decoder1_;  // BN folded
  // decoder0_, decoder1_ as 1x1 convs over 9 C' (9 C) patch channels, for DecompressAtCells.
  core::ConvWeights patch0_, patch1_;
  // The decoder's output on a zero C' x 3 x 3 map, C x 3 x 3: row (column) 0 is a map's first
  // row (column), 1 its interior, 2 its last; zero padding makes the border differ.
  core::Tensor zero_output_;
};

// Loads a compressor whose tensors are named `<prefix>encoder...` (see the top of this file);
// the layout is detected by the names: `<prefix>encoder.weight` -> linear,
// `<prefix>encoder.0.weight` -> naive. Errors name the tensor: kNotFound (neither layout or a
// missing tensor), kShapeMismatch (wrong rank or size), and the reader's dtype errors.
StatusOr<std::unique_ptr<core::ChannelCompressor>> LoadCompressor(const core::SafetensorsFile& file,
                                                                  std::string_view prefix);

}  // namespace fadelink::model
