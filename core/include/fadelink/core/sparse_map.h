// Sparse BEV feature maps: k listed cells with a C-vector each, zero everywhere else. This is
// what a collaborator sends (codec::SparseMessage::map() gives this view of a decoded message),
// and what WarpAffineSparse returns in the ego frame, so the fusion can work on the cells that
// were received instead of on scattered dense C x H x W maps.
//
// Cells are flat indices y * W + x, strictly increasing. Values are [k, C] row-major (one
// contiguous C-vector per cell, as on the wire). The optional per-cell mask is the cell's value
// in the collaborator's mask M_j: empty means 1 at every listed cell (the cells as sent); after
// a warp it is the bilinear mass of sent cells, i.e. what WarpAffine of the 0/1 mask gives.
// Unlisted cells have features 0 and mask 0.
#pragma once

#include <cstdint>
#include <span>
#include <vector>

#include "fadelink/core/status.h"
#include "fadelink/core/tensor.h"

namespace fadelink::core {

// Non-owning: the cells, values and mask must outlive the view.
struct SparseMapView {
  int channels = 0;
  int height = 0;
  int width = 0;
  std::span<const int32_t> cells;  // k flat indices, strictly increasing
  const float* values = nullptr;   // [k, channels] row-major
  std::span<const float> mask;     // k values, or empty (1 at every listed cell)

  Shape3 shape() const { return {channels, height, width}; }
  int64_t size() const { return static_cast<int64_t>(cells.size()); }
  const float* row(int64_t i) const { return values + i * channels; }
  float mask_at(int64_t i) const { return mask.empty() ? 1.0f : mask[i]; }
};

// kInvalidArgument when a cell is outside H x W, the cells are not strictly increasing, the
// mask size is neither 0 nor k, or values is null with k > 0 and C > 0. Call it on views built
// from untrusted input (a decoded codec message is already valid).
Status ValidateSparseMap(const SparseMapView& map);

// Owning sparse map with reused storage: Reset and Append never shrink capacity, so a map
// refilled every frame allocates nothing in steady state.
class SparseMap {
 public:
  // Empties the map and sets its shape (capacity kept).
  void Reset(int channels, int height, int width) {
    channels_ = channels;
    height_ = height;
    width_ = width;
    cells_.clear();
    values_.clear();
    mask_.clear();
  }
  // Appends a cell (larger than every listed one: the caller keeps the order) and returns its
  // C-vector to fill (contents unspecified). Valid until the next Append or Reset.
  float* Append(int32_t cell, float mask_value) {
    cells_.push_back(cell);
    mask_.push_back(mask_value);
    values_.resize(values_.size() + channels_);
    return values_.data() + values_.size() - channels_;
  }

  int channels() const { return channels_; }
  int height() const { return height_; }
  int width() const { return width_; }
  int64_t size() const { return static_cast<int64_t>(cells_.size()); }
  std::span<const int32_t> cells() const { return cells_; }
  std::span<const float> mask() const { return mask_; }
  const float* row(int64_t i) const { return values_.data() + i * channels_; }
  float* mutable_row(int64_t i) { return values_.data() + i * channels_; }

  SparseMapView view() const { return {channels_, height_, width_, cells_, values_.data(), mask_}; }
  operator SparseMapView() const { return view(); }  // NOLINT

 private:
  int channels_ = 0, height_ = 0, width_ = 0;
  std::vector<int32_t> cells_;
  std::vector<float> values_;
  std::vector<float> mask_;
};

// Writes the dense C x H x W map (zeros except the listed cells) and, when `mask` is not null,
// the 1 x H x W mask plane. Both resized.
void ScatterSparse(const SparseMapView& map, Tensor* dense, Tensor* mask = nullptr);

// WarpAffine (ops.h: the same transform, cell size and OpenCOOD affine_grid + grid_sample
// bilinear with zero padding) of the sparse map `in`: `out` lists the ego cells whose bilinear
// footprint touches a listed cell with non-zero weight, in increasing order, with the warped
// features and the warped mask. At every listed output cell the values are bit-identical to
// WarpAffine of the scattered dense map (the same taps and the same fused sum); every other
// cell is exactly 0 there. The cost is about
// 16 tap evaluations and 4 C multiply-adds per touched cell, independent of H * W * C.
// REQUIRES: `in` valid (ValidateSparseMap), cell_size > 0. Per-thread scratch of H * W ints.
void WarpAffineSparse(const SparseMapView& in, std::span<const float, 16> ego_to_neighbor,
                      float cell_size, SparseMap* out);

}  // namespace fadelink::core
