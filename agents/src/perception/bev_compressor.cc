#include "fadelink/agents/perception/bev_compressor.h"

#include <algorithm>
#include <cmath>

#include "fadelink/agents/perception/bev_encoder.h"
#include "fadelink/core/check.h"

namespace fadelink::agents {

using namespace bev;  // NOLINT: the channel constants

BevHeightCompressor::BevHeightCompressor(int channels) : channels_(channels) {
  FADELINK_CHECK(channels == kGeometric || channels == kWithContext,
                 "BevHeightCompressor takes the BevEncoder's 64 or 256 channels");
}

void BevHeightCompressor::CompressCell(const float* in, int64_t stride, float* out,
                                       int64_t out_stride) const {
  const bool tall = in[kLogTall * stride] > 0.0f;
  for (int s = 0; s < kCodedChannels; ++s)
    out[s * out_stride] = tall ? 0.0f : in[(kSubHeight + s) * stride];
}

void BevHeightCompressor::DecompressCell(const float* in, int64_t stride, float* out,
                                         int64_t out_stride) const {
  for (int ch = 0; ch < channels_; ++ch) out[ch * out_stride] = 0.0f;
  int occupied = 0;
  float top = 0.0f;
  for (int s = 0; s < kCodedChannels; ++s) {
    const float h = in[s * stride];
    if (!(h > 0.0f)) continue;
    ++occupied;
    top = std::max(top, h);
    out[(kOccupancy + s) * out_stride] = 1.0f;
    out[(kSubHeight + s) * out_stride] = h;
  }
  if (occupied > 0) {
    const float n = static_cast<float>(occupied);
    out[kLogBand * out_stride] = std::log1p(n);
    out[kMaxHeightAll * out_stride] = std::min(1.0f, top * kBandScale / kTallScale);
    const float body = top * kBandScale >= 0.8f ? 1.0f : 0.3f;
    out[kConfidence * out_stride] = (1.0f - std::exp(-n / 4.0f)) * body;
    out[kSeen * out_stride] = 1.0f;
  }
  // Context: the cell's own geometric values (see the header).
  for (int ch = kGeometric; ch < channels_; ++ch)
    out[ch * out_stride] = out[(ch % kGeometric) * out_stride];
}

void BevHeightCompressor::CompressCells(const Eigen::Ref<const core::RowMatrixXf>& in,
                                        core::RowMatrixXf* out) const {
  FADELINK_CHECK(in.cols() == channels_, "BevHeightCompressor: wrong input channels");
  out->resize(in.rows(), kCodedChannels);
  for (int64_t r = 0; r < in.rows(); ++r) CompressCell(in.row(r).data(), 1, out->row(r).data(), 1);
}

void BevHeightCompressor::DecompressCells(const Eigen::Ref<const core::RowMatrixXf>& in,
                                          core::RowMatrixXf* out) const {
  FADELINK_CHECK(in.cols() == kCodedChannels, "BevHeightCompressor: wrong coded channels");
  out->resize(in.rows(), channels_);
  for (int64_t r = 0; r < in.rows(); ++r)
    DecompressCell(in.row(r).data(), 1, out->row(r).data(), 1);
}

void BevHeightCompressor::CompressMap(core::ConstTensorView in, core::Tensor* out) const {
  FADELINK_CHECK(in.channels() == channels_, "BevHeightCompressor: wrong input channels");
  const int64_t cells = int64_t{in.height()} * in.width();
  out->Resize({kCodedChannels, in.height(), in.width()});
  for (int64_t c = 0; c < cells; ++c) CompressCell(in.data() + c, cells, out->data() + c, cells);
}

void BevHeightCompressor::DecompressMap(core::ConstTensorView in, core::Tensor* out) const {
  FADELINK_CHECK(in.channels() == kCodedChannels, "BevHeightCompressor: wrong coded channels");
  const int64_t cells = int64_t{in.height()} * in.width();
  out->Resize({channels_, in.height(), in.width()});
  for (int64_t c = 0; c < cells; ++c) DecompressCell(in.data() + c, cells, out->data() + c, cells);
}

}  // namespace fadelink::agents
