// Float32 feature maps laid out C x H x W, contiguous, row-major within a channel
// (index = (c * H + y) * W + x, as PyTorch's NCHW with N = 1). `Tensor` owns its storage;
// `TensorView` / `ConstTensorView` borrow someone else's and must not outlive it.
// H x W planes (confidence, density) are tensors with C = 1.
#pragma once

#include <Eigen/Core>
#include <cstddef>
#include <cstdint>
#include <vector>

#include "fadelink/core/check.h"

namespace fadelink::core {

using RowMatrixXf = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using MatrixMap = Eigen::Map<RowMatrixXf, Eigen::Unaligned>;
using ConstMatrixMap = Eigen::Map<const RowMatrixXf, Eigen::Unaligned>;

struct Shape3 {
  int c = 0;
  int h = 0;
  int w = 0;
  int64_t cells() const { return int64_t{h} * w; }
  int64_t size() const { return int64_t{c} * h * w; }
  bool operator==(const Shape3&) const = default;
};

class ConstTensorView {
 public:
  ConstTensorView() = default;
  ConstTensorView(const float* data, Shape3 shape) : data_(data), shape_(shape) {}

  const Shape3& shape() const { return shape_; }
  int channels() const { return shape_.c; }
  int height() const { return shape_.h; }
  int width() const { return shape_.w; }
  int64_t size() const { return shape_.size(); }
  const float* data() const { return data_; }
  const float* channel_data(int c) const { return data_ + int64_t{c} * shape_.cells(); }
  float at(int c, int y, int x) const { return data_[Index(c, y, x)]; }
  int64_t Index(int c, int y, int x) const { return (int64_t{c} * shape_.h + y) * shape_.w + x; }

  // C x (H*W): one row per channel, one column per cell.
  ConstMatrixMap matrix() const { return ConstMatrixMap(data_, shape_.c, shape_.cells()); }
  // H x W map of one channel.
  ConstMatrixMap plane(int c) const { return ConstMatrixMap(channel_data(c), shape_.h, shape_.w); }

 private:
  const float* data_ = nullptr;
  Shape3 shape_;
};

class TensorView {
 public:
  TensorView() = default;
  TensorView(float* data, Shape3 shape) : data_(data), shape_(shape) {}

  const Shape3& shape() const { return shape_; }
  int channels() const { return shape_.c; }
  int height() const { return shape_.h; }
  int width() const { return shape_.w; }
  int64_t size() const { return shape_.size(); }
  float* data() const { return data_; }
  float* channel_data(int c) const { return data_ + int64_t{c} * shape_.cells(); }
  float& at(int c, int y, int x) const { return data_[(int64_t{c} * shape_.h + y) * shape_.w + x]; }
  MatrixMap matrix() const { return MatrixMap(data_, shape_.c, shape_.cells()); }
  MatrixMap plane(int c) const { return MatrixMap(channel_data(c), shape_.h, shape_.w); }
  operator ConstTensorView() const { return ConstTensorView(data_, shape_); }  // NOLINT

 private:
  float* data_ = nullptr;
  Shape3 shape_;
};

class Tensor {
 public:
  Tensor() = default;
  // Zero-filled.
  explicit Tensor(Shape3 shape) {
    Resize(shape);
    SetZero();
  }
  Tensor(int c, int h, int w) : Tensor(Shape3{c, h, w}) {}

  // Changes the shape, keeping capacity (no allocation when it shrinks or stays). Contents are
  // unspecified afterwards.
  void Resize(Shape3 shape) {
    FADELINK_CHECK(shape.c >= 0 && shape.h >= 0 && shape.w >= 0, "negative tensor dimension");
    shape_ = shape;
    if (static_cast<size_t>(shape.size()) > storage_.size()) storage_.resize(shape.size());
  }
  void SetZero() { std::fill(storage_.begin(), storage_.begin() + size(), 0.0f); }

  const Shape3& shape() const { return shape_; }
  int channels() const { return shape_.c; }
  int height() const { return shape_.h; }
  int width() const { return shape_.w; }
  int64_t size() const { return shape_.size(); }
  size_t capacity() const { return storage_.size(); }
  float* data() { return storage_.data(); }
  const float* data() const { return storage_.data(); }
  float* channel_data(int c) { return data() + int64_t{c} * shape_.cells(); }
  const float* channel_data(int c) const { return data() + int64_t{c} * shape_.cells(); }
  float& at(int c, int y, int x) { return storage_[(int64_t{c} * shape_.h + y) * shape_.w + x]; }
  float at(int c, int y, int x) const {
    return storage_[(int64_t{c} * shape_.h + y) * shape_.w + x];
  }

  MatrixMap matrix() { return MatrixMap(data(), shape_.c, shape_.cells()); }
  ConstMatrixMap matrix() const { return ConstMatrixMap(data(), shape_.c, shape_.cells()); }
  MatrixMap plane(int c) { return MatrixMap(channel_data(c), shape_.h, shape_.w); }
  ConstMatrixMap plane(int c) const { return ConstMatrixMap(channel_data(c), shape_.h, shape_.w); }

  TensorView view() { return TensorView(data(), shape_); }
  ConstTensorView view() const { return ConstTensorView(data(), shape_); }
  operator ConstTensorView() const { return view(); }  // NOLINT

 private:
  Shape3 shape_;
  std::vector<float, Eigen::aligned_allocator<float>> storage_;
};

}  // namespace fadelink::core
