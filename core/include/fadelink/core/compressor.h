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

#include <memory>
#include <string_view>

#include "fadelink/core/ops.h"
#include "fadelink/core/safetensors.h"
#include "fadelink/core/status.h"
#include "fadelink/core/tensor.h"

namespace fadelink::core {

class ChannelCompressor {
 public:
  virtual ~ChannelCompressor();

  virtual int in_channels() const = 0;   // C
  virtual int out_channels() const = 0;  // C'
  // True when it acts on each cell alone (1x1), so the codec may run it on gathered cells only.
  virtual bool is_pointwise() const = 0;

  // Gathered cells, one row per cell: in [n, C] -> out [n, C'], and back.
  // REQUIRES: is_pointwise() (a programming error otherwise).
  virtual void CompressCells(const Eigen::Ref<const RowMatrixXf>& in, RowMatrixXf* out) const;
  virtual void DecompressCells(const Eigen::Ref<const RowMatrixXf>& in, RowMatrixXf* out) const;

  // Dense maps: C x H x W -> C' x H x W, and back. `out` must not alias `in`.
  virtual void CompressMap(ConstTensorView in, Tensor* out) const = 0;
  virtual void DecompressMap(ConstTensorView in, Tensor* out) const = 0;
};

// C' = C, output = input: the "no channel compression" setting.
class IdentityCompressor final : public ChannelCompressor {
 public:
  explicit IdentityCompressor(int channels) : channels_(channels) {}
  int in_channels() const override { return channels_; }
  int out_channels() const override { return channels_; }
  bool is_pointwise() const override { return true; }
  void CompressCells(const Eigen::Ref<const RowMatrixXf>& in, RowMatrixXf* out) const override;
  void DecompressCells(const Eigen::Ref<const RowMatrixXf>& in, RowMatrixXf* out) const override;
  void CompressMap(ConstTensorView in, Tensor* out) const override;
  void DecompressMap(ConstTensorView in, Tensor* out) const override;

 private:
  int channels_;
};

// Encoder and decoder are each a 1x1 conv with bias (no activation).
class LinearCompressor final : public ChannelCompressor {
 public:
  // enc_w [C', C], enc_b [C'], dec_w [C, C'], dec_b [C]. kShapeMismatch when they disagree.
  static StatusOr<std::unique_ptr<LinearCompressor>> FromWeights(RowMatrixXf enc_w,
                                                                 Eigen::VectorXf enc_b,
                                                                 RowMatrixXf dec_w,
                                                                 Eigen::VectorXf dec_b);
  int in_channels() const override { return encoder_.in_channels(); }
  int out_channels() const override { return encoder_.out_channels(); }
  bool is_pointwise() const override { return true; }
  void CompressCells(const Eigen::Ref<const RowMatrixXf>& in, RowMatrixXf* out) const override;
  void DecompressCells(const Eigen::Ref<const RowMatrixXf>& in, RowMatrixXf* out) const override;
  void CompressMap(ConstTensorView in, Tensor* out) const override;
  void DecompressMap(ConstTensorView in, Tensor* out) const override;

  const ConvWeights& encoder() const { return encoder_; }
  const ConvWeights& decoder() const { return decoder_; }

 private:
  LinearCompressor(ConvWeights encoder, ConvWeights decoder)
      : encoder_(std::move(encoder)), decoder_(std::move(decoder)) {}
  ConvWeights encoder_, decoder_;
};

// OpenCOOD's NaiveCompressor (layout above): 3x3 convs, so it is not pointwise and only the map
// paths apply. The BatchNorms are folded into the convs.
class NaiveCompressor final : public ChannelCompressor {
 public:
  // Conv weights with kernel 3 and biases (may be empty); BN parameters as in PyTorch.
  // kShapeMismatch when shapes disagree (encoder C -> C', decoder C' -> C -> C).
  static StatusOr<std::unique_ptr<NaiveCompressor>> FromLayers(
      const ConvWeights& encoder, const BatchNormParams& encoder_bn, const ConvWeights& decoder0,
      const BatchNormParams& decoder0_bn, const ConvWeights& decoder1,
      const BatchNormParams& decoder1_bn);
  int in_channels() const override { return encoder_.in_channels(); }
  int out_channels() const override { return encoder_.out_channels(); }
  bool is_pointwise() const override { return false; }
  void CompressMap(ConstTensorView in, Tensor* out) const override;
  // Uses a per-thread intermediate C x H x W map.
  void DecompressMap(ConstTensorView in, Tensor* out) const override;

 private:
  NaiveCompressor(ConvWeights encoder, ConvWeights decoder0, ConvWeights decoder1)
      : encoder_(std::move(encoder)), decoder0_(std::move(decoder0)),
        decoder1_(std::move(decoder1)) {}
  ConvWeights encoder_, decoder0_, decoder1_;  // BN folded
};

// Loads a compressor whose tensors are named `<prefix>encoder...` (see the top of this file);
// the layout is detected by the names: `<prefix>encoder.weight` -> linear,
// `<prefix>encoder.0.weight` -> naive. Errors name the tensor: kNotFound (neither layout or a
// missing tensor), kShapeMismatch (wrong rank or size), and the reader's dtype errors.
StatusOr<std::unique_ptr<ChannelCompressor>> LoadCompressor(const SafetensorsFile& file,
                                                            std::string_view prefix);

}  // namespace fadelink::core
