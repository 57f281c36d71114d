// BevHeightCompressor: the built-in BevEncoder's channel compressor, C -> C' = 16 (the paper's
// 256 -> 16), the demo's default for the built-in BEV (`--compressor bev16`).
//
// A learned 16-channel code would blur what the receiver's heuristic detector and the exact
// sub-cell re-gridding need, so this one sends those quantities themselves.
//
// Sent per cell (C' = 16): channel s = the max band height of sub-cell s / 4 m
// (bev::kSubHeight + s; 0 when the sub-cell has no band point). Band points are at least
// bev::kGroundHeight = 0.3 m high, so a sent value is >= 0.075 exactly where sub-cell s is
// occupied. Cells with tall points (building walls, bev::kLogTall > 0) are sent as zeros: the
// detector rejects them anyway, and without the tall flag the receiver would take them for
// vehicle parts.
//
// Rebuilt per cell by the decompressor (C = 64 or 256), from the 16 values alone:
//   0..15   occupancy: 1 where the height is > 0                    (exact)
//   16..31  the heights                                              (exact, up to quantisation)
//   49      log(1 + n) with n = the occupied sub-cells, a lower bound of the band points
//   53      max height of any point / 20 m: the highest sub-cell's height (band points only)
//   62      confidence: the BevEncoder's heuristic with n for the band count, no tall
//           neighbour: (1 - exp(-n / 4)) * (1 if the highest sub-cell is >= 0.8 m, else 0.3)
//   63      seen: 1 when any sub-cell is occupied
//   64..255 each context channel gets the cell's own value of the channel it pools (a lower
//           bound of the max-pool; exact for an isolated cell)
// Lost (0 after decompression): ground evidence (32..47), the point counts other than 49, the
// band height statistics and centroids (52, 54..61), the tall flag (51), and the context of
// neighbouring cells that were not sent.
#pragma once

#include "fadelink/model/compressor.h"

namespace fadelink::agents {

class BevHeightCompressor final : public core::ChannelCompressor {
 public:
  static constexpr int kCodedChannels = 16;

  // REQUIRES: channels is bev::kGeometric or bev::kWithContext (the BevEncoder's C).
  explicit BevHeightCompressor(int channels);

  int in_channels() const override { return channels_; }
  int out_channels() const override { return kCodedChannels; }
  bool is_pointwise() const override { return true; }
  void CompressCells(const Eigen::Ref<const core::RowMatrixXf>& in,
                     core::RowMatrixXf* out) const override;
  void DecompressCells(const Eigen::Ref<const core::RowMatrixXf>& in,
                       core::RowMatrixXf* out) const override;
  void CompressMap(core::ConstTensorView in, core::Tensor* out) const override;
  void DecompressMap(core::ConstTensorView in, core::Tensor* out) const override;

  // One cell: `in` C values -> `out` 16, and back (`out` C values, every one written).
  void CompressCell(const float* in, int64_t stride, float* out, int64_t out_stride) const;
  void DecompressCell(const float* in, int64_t stride, float* out, int64_t out_stride) const;

 private:
  int channels_;
};

}  // namespace fadelink::agents
