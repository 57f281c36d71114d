// The channel-compression interface the codec runs (sender compresses C -> C' channels, receiver
// decompresses), and the identity. The learned compressors (linear 1x1, OpenCOOD's naive 3x3)
// and their loader are in the model runtime: fadelink/model/compressor.h.
//
// Thread safety: compressors are immutable after construction; all methods are const and may run
// concurrently. Outputs are caller-owned and resized (no allocation when capacity suffices).
#pragma once

#include <cstdint>
#include <span>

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
  // DecompressMap of a map that is zero outside `cells` (flat y * W + x, in range, any order):
  // the same output within fp32 rounding. A decoder with a small receptive field computes only
  // around the cells (the codec's decoders call this); the default runs DecompressMap.
  virtual void DecompressSparseMap(ConstTensorView in, std::span<const int32_t> cells,
                                   Tensor* out) const;
  // The same output at `cells` only: rows [k, C], row i for cells[i] (what a receiver keeps of
  // a sparse message). The default gathers DecompressSparseMap's map.
  virtual void DecompressAtCells(ConstTensorView in, std::span<const int32_t> cells,
                                 float* rows) const;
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

}  // namespace fadelink::core
