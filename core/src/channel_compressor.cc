#include "fadelink/core/channel_compressor.h"

#include <algorithm>

namespace fadelink::core {

ChannelCompressor::~ChannelCompressor() = default;

void ChannelCompressor::CompressCells(const Eigen::Ref<const RowMatrixXf>&, RowMatrixXf*) const {
  FADELINK_CHECK(false, "CompressCells on a compressor that is not pointwise");
}

void ChannelCompressor::DecompressCells(const Eigen::Ref<const RowMatrixXf>&, RowMatrixXf*) const {
  FADELINK_CHECK(false, "DecompressCells on a compressor that is not pointwise");
}

void ChannelCompressor::DecompressSparseMap(ConstTensorView in, std::span<const int32_t>,
                                            Tensor* out) const {
  DecompressMap(in, out);
}

void ChannelCompressor::DecompressAtCells(ConstTensorView in, std::span<const int32_t> cells,
                                          float* rows) const {
  thread_local Tensor map;
  DecompressSparseMap(in, cells, &map);
  const int c = map.channels();
  for (int ch = 0; ch < c; ++ch) {
    const float* plane = map.channel_data(ch);
    for (size_t i = 0; i < cells.size(); ++i) rows[i * c + ch] = plane[cells[i]];
  }
}

// ---- IdentityCompressor

void IdentityCompressor::CompressCells(const Eigen::Ref<const RowMatrixXf>& in,
                                       RowMatrixXf* out) const {
  FADELINK_CHECK(in.cols() == channels_, "IdentityCompressor: input width != C");
  *out = in;
}

void IdentityCompressor::DecompressCells(const Eigen::Ref<const RowMatrixXf>& in,
                                         RowMatrixXf* out) const {
  CompressCells(in, out);
}

void IdentityCompressor::CompressMap(ConstTensorView in, Tensor* out) const {
  FADELINK_CHECK(in.channels() == channels_, "IdentityCompressor: input channels != C");
  out->Resize(in.shape());
  std::copy(in.data(), in.data() + in.size(), out->data());
}

void IdentityCompressor::DecompressMap(ConstTensorView in, Tensor* out) const {
  CompressMap(in, out);
}

}  // namespace fadelink::core
