// GCC 12 reports a false -Wmaybe-uninitialized inside its own AVX-512 intrinsics when Eigen's
// packet math is inlined (as in ops.cc).
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"

#include "fadelink/model/backbone.h"

#include <string>
#include <utility>

#include "fadelink/model/weights.h"

namespace fadelink::model {
namespace {

constexpr float kBackboneBatchNormEps = 1e-3f;  // OpenCOOD BaseBEVBackbone: BatchNorm2d(eps=1e-3)

std::string Name(std::string_view prefix, const std::string& rest) {
  return std::string(prefix) + rest;
}

// A Conv (no bias) followed by its BatchNorm, folded.
StatusOr<core::ConvWeights> LoadConvBn(const core::SafetensorsFile& file, const std::string& conv,
                                       const std::string& bn, int kernel, int out, int in,
                                       bool transposed) {
  core::ConvWeights weights;
  if (transposed) {
    FADELINK_ASSIGN_OR_RETURN(weights, LoadConvTranspose(file, conv, kernel, out, in));
  } else {
    FADELINK_ASSIGN_OR_RETURN(weights, LoadConv(file, conv, kernel, out, in, false));
  }
  FADELINK_ASSIGN_OR_RETURN(core::BatchNormParams params,
                            LoadBatchNorm(file, bn, kBackboneBatchNormEps, weights.out_channels()));
  return core::FoldBatchNorm(weights, params);
}

void ConvRelu(core::ConstTensorView in, const core::ConvWeights& w, int stride, int threads,
              core::Tensor* out) {
  core::Conv3x3(in, w, stride, out, threads);
  core::ReluInPlace(out->data(), out->size());
}

}  // namespace

StatusOr<BevBackbone> BevBackbone::Load(const core::SafetensorsFile& file,
                                        std::string_view prefix) {
  BevBackbone net;
  const std::string blocks = Name(prefix, "backbone.blocks."),
                    deblocks = Name(prefix, "backbone.deblocks.");
  if (!HasModule(file, blocks + "0.1")) {
    return Status(StatusCode::kNotFound,
                  "no backbone: tensor '" + blocks + "0.1.weight' is missing");
  }
  int channels = kAnyDim, up_channels = 0, previous_stride = 1;
  for (int i = 0; HasModule(file, blocks + std::to_string(i) + ".1"); ++i) {
    const std::string block = blocks + std::to_string(i) + ".";
    const std::string deblock = deblocks + std::to_string(i) + ".";
    Block b;
    for (int k = 0; k == 0 || HasModule(file, block + std::to_string(1 + 3 * k)); ++k) {
      FADELINK_ASSIGN_OR_RETURN(
          core::ConvWeights conv,
          LoadConvBn(file, block + std::to_string(1 + 3 * k), block + std::to_string(2 + 3 * k), 3,
                     kAnyDim, channels, false));
      channels = conv.out_channels();
      b.convs.push_back(std::move(conv));
    }
    FADELINK_ASSIGN_OR_RETURN(b.deblock, LoadConvBn(file, deblock + "0", deblock + "1", kAnyDim,
                                                    kAnyDim, channels, true));
    b.up_stride = b.deblock.kernel;
    // Deblock i upsamples by the product of the strides so far, so its kernel is a multiple of
    // the previous deblock's and the quotient is this block's stride.
    if (b.up_stride % previous_stride != 0) {
      return Status(StatusCode::kShapeMismatch, "tensor '" + deblock + "0.weight' has kernel " +
                                                    std::to_string(b.up_stride) +
                                                    ", not a multiple of the previous deblock's " +
                                                    std::to_string(previous_stride) +
                                                    ": the blocks' strides would not concatenate");
    }
    b.stride = b.up_stride / previous_stride;
    if (b.stride != 1 && b.stride != 2) {
      return Status(StatusCode::kUnsupported,
                    "tensor '" + deblock + "0.weight' implies block " + std::to_string(i) +
                        " stride " + std::to_string(b.stride) + " (kernel " +
                        std::to_string(b.up_stride) + " / " + std::to_string(previous_stride) +
                        "); only strides 1 and 2 are supported");
    }
    previous_stride = b.up_stride;
    up_channels += b.deblock.out_channels();
    net.blocks_.push_back(std::move(b));
  }
  if (HasModule(file, deblocks + std::to_string(net.blocks_.size()) + ".0")) {
    return Status(StatusCode::kNotFound,
                  "tensor '" + deblocks + std::to_string(net.blocks_.size()) +
                      ".0.weight' has no block: '" + blocks + std::to_string(net.blocks_.size()) +
                      ".1.weight' is missing");
  }
  FADELINK_ASSIGN_OR_RETURN(net.shrink_,
                            LoadConv(file, Name(prefix, "shrink_conv"), 1, kAnyDim, up_channels));
  return net;
}

int BevBackbone::in_channels() const { return blocks_.front().convs.front().in_channels(); }

Status BevBackbone::Run(core::ConstTensorView bev, core::Tensor* features) {
  if (bev.channels() != in_channels()) {
    return Status(StatusCode::kShapeMismatch, "backbone expects " + std::to_string(in_channels()) +
                                                  " BEV channels, got " +
                                                  std::to_string(bev.channels()));
  }
  const int multiple = required_multiple();
  if (bev.height() % multiple != 0 || bev.width() % multiple != 0) {
    return Status(StatusCode::kShapeMismatch, "backbone input " + std::to_string(bev.height()) +
                                                  " x " + std::to_string(bev.width()) +
                                                  " is not a multiple of its total stride " +
                                                  std::to_string(multiple));
  }
  const int h = bev.height(), w = bev.width();
  int up_channels = 0;
  for (const Block& b : blocks_) up_channels += b.deblock.out_channels();
  concat_.Resize({up_channels, h, w});
  core::ConstTensorView x = bev;
  int offset = 0;
  for (const Block& b : blocks_) {
    // Ping-pong between a_ and b_; the block's output stays in `cur` for the next block.
    core::Tensor* cur = x.data() == a_.data() ? &b_ : &a_;
    for (size_t k = 0; k < b.convs.size(); ++k) {
      ConvRelu(x, b.convs[k], k == 0 ? b.stride : 1, threads_, cur);
      x = *cur;
      cur = cur == &a_ ? &b_ : &a_;
    }
    core::ConvTranspose(x, b.deblock, &up_);
    const int64_t n = up_.size();
    float* dst = concat_.channel_data(offset);
    const float* src = up_.data();
    for (int64_t i = 0; i < n; ++i) dst[i] = src[i] > 0.0f ? src[i] : 0.0f;
    offset += b.deblock.out_channels();
  }
  core::Conv1x1(concat_, shrink_, features);
  core::ReluInPlace(features->data(), features->size());
  return OkStatus();
}

}  // namespace fadelink::model
