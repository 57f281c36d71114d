// The learned BEV backbone: OpenCOOD's BaseBEVBackbone followed by FadeLead's shrink_conv and a
// ReLU (training/fadelead/model.py, FadeLeadModel.encode):
//   x_0 = BEV (C_in x H x W)
//   block i:   x_{i+1} = ReLU(BN(Conv3x3(x_i, stride s_i))) then n_i x ReLU(BN(Conv3x3(., 1)))
//   deblock i: u_i = ReLU(BN(ConvTranspose(x_{i+1}, kernel = stride = S_i)))
//              with S_i = s_0 * ... * s_i, so every u_i is H x W again
//   F = ReLU(shrink_conv(concat_i u_i))                        (1x1 conv with bias)
// state_dict names (prefix + ...):
//   backbone.blocks.<i>.<1 + 3k>.weight  [c_i, c_in, 3, 3]  (index 0 is the ZeroPad2d(1), then
//   backbone.blocks.<i>.<2 + 3k>.*       BN (eps 1e-3)       Conv / BN / ReLU triplets; k = 0 is
//                                                            the strided conv, k >= 1 the n_i more)
//   backbone.deblocks.<i>.0.weight       [c_i, u_i, S_i, S_i] (ConvTranspose2d, no bias)
//   backbone.deblocks.<i>.1.*            BN (eps 1e-3)
//   shrink_conv.{weight [C, sum u_i, 1, 1], bias [C]}
// The block and layer counts come from the tensor names, the strides from the deblock kernel
// sizes (s_i = S_i / S_{i-1}); each BatchNorm is folded into its conv at load. Deblocks that
// downsample (OpenCOOD's Conv2d branch for upsample strides < 1) are not supported.
//
// Thread safety: Run keeps per-object scratch (one BevBackbone per thread; copies are cheap
// next to a frame). Steady-state calls allocate nothing.
#pragma once

#include <string_view>
#include <vector>

#include "fadelink/core/ops.h"
#include "fadelink/core/safetensors.h"
#include "fadelink/core/status.h"
#include "fadelink/core/tensor.h"

namespace fadelink::model {

class BevBackbone {
 public:
  // Errors name the tensor: kNotFound (a missing conv, BN or deblock of a block that exists, or
  // no block at all), kShapeMismatch (a dimension that does not chain with its neighbours, a
  // deblock kernel that is not a multiple of the previous one, a non-square deblock kernel),
  // kUnsupported (a block stride other than 1 or 2: Conv3x3 has no other).
  static StatusOr<BevBackbone> Load(const core::SafetensorsFile& file,
                                    std::string_view prefix = "");

  int in_channels() const;
  int out_channels() const { return shrink_.out_channels(); }
  int blocks() const { return static_cast<int>(blocks_.size()); }
  // s_i and S_i of block i.
  int block_stride(int i) const { return blocks_[i].stride; }
  int total_stride(int i) const { return blocks_[i].up_stride; }
  // H and W must be multiples of the largest total stride so the deblocks concatenate.
  int required_multiple() const { return blocks_.back().up_stride; }

  // Threads for the 3x3 convs (core::Conv3x3's `threads`); 1 by default.
  void set_threads(int threads) { threads_ = threads < 1 ? 1 : threads; }

  // bev C_in x H x W -> features C x H x W (resized). kShapeMismatch when C_in differs from the
  // weights' or H, W are not multiples of required_multiple(). `features` must not alias `bev`.
  Status Run(core::ConstTensorView bev, core::Tensor* features);

 private:
  struct Block {
    int stride = 1;                        // s_i: the first conv's
    int up_stride = 1;                     // S_i: the deblock's kernel and stride
    std::vector<core::ConvWeights> convs;  // BN folded
    core::ConvWeights deblock;             // BN folded, ConvTranspose layout (ops.h)
  };
  std::vector<Block> blocks_;
  core::ConvWeights shrink_;
  int threads_ = 1;
  // Scratch.
  core::Tensor a_, b_, up_, concat_;
};

}  // namespace fadelink::model
