// Helpers of the sparse-map tests: build a sparse map from chosen cells of a dense one, and check
// that WarpAffineSparse equals WarpAffine of the scattered dense map at every cell.
#pragma once

#include <algorithm>
#include <catch2/catch.hpp>
#include <cmath>
#include <random>
#include <span>
#include <vector>

#include "fadelink/core/ops.h"
#include "fadelink/core/sparse_map.h"

namespace fadelink::core::testing {

// `cells` (increasing) of `dense`, with `mask` values per cell (empty: no mask).
inline SparseMap SparseFromDense(const Tensor& dense, std::span<const int32_t> cells,
                                 std::span<const float> mask = {}) {
  SparseMap map;
  map.Reset(dense.channels(), dense.height(), dense.width());
  const int64_t hw = dense.shape().cells();
  for (size_t i = 0; i < cells.size(); ++i) {
    float* row = map.Append(cells[i], mask.empty() ? 1.0f : mask[i]);
    for (int ch = 0; ch < dense.channels(); ++ch) row[ch] = dense.data()[ch * hw + cells[i]];
  }
  return map;
}

// The cells of a dense map and its mask plane where either is non-zero, with the plane's mask
// values: the sparse form of a scattered (or warped) collaborator map.
inline SparseMap SparseFromPlanes(ConstTensorView dense, ConstTensorView mask) {
  const int64_t hw = dense.shape().cells();
  std::vector<int32_t> cells;
  std::vector<float> values;
  for (int64_t i = 0; i < hw; ++i) {
    bool listed = mask.data()[i] != 0.0f;
    for (int ch = 0; ch < dense.channels(); ++ch) listed |= dense.data()[ch * hw + i] != 0.0f;
    if (listed) {
      cells.push_back(static_cast<int32_t>(i));
      values.push_back(mask.data()[i]);
    }
  }
  Tensor copy(dense.shape());
  std::copy(dense.data(), dense.data() + dense.size(), copy.data());
  return SparseFromDense(copy, cells, values);
}

// `count` distinct random cells of an h x w map, increasing.
inline std::vector<int32_t> RandomCells(int h, int w, int count, std::mt19937& rng) {
  std::vector<int32_t> all(int64_t{h} * w);
  for (size_t i = 0; i < all.size(); ++i) all[i] = static_cast<int32_t>(i);
  std::shuffle(all.begin(), all.end(), rng);
  all.resize(std::min<size_t>(count, all.size()));
  std::sort(all.begin(), all.end());
  return all;
}

// max |a - b| / max |b| over two equally shaped buffers (0 when both are all zero).
inline double RelativeError(const float* a, const float* b, int64_t n) {
  double num = 0.0, den = 0.0;
  for (int64_t i = 0; i < n; ++i) {
    num = std::max(num, std::abs(double{a[i]} - b[i]));
    den = std::max(den, std::abs(double{b[i]}));
  }
  return den == 0.0 ? num : num / den;
}

struct SparseWarpCheck {
  int64_t touched = 0;          // cells listed by WarpAffineSparse
  double value_error = 0.0;     // relative, vs WarpAffine of the scattered map
  double mask_error = 0.0;      // relative, vs WarpAffine of the mask plane
  int64_t nonzero_outside = 0;  // dense values or mask != 0 at cells the sparse warp left out
  bool increasing = true;
};

inline SparseWarpCheck CompareSparseWarp(const SparseMapView& in, std::span<const float, 16> t,
                                         float cell) {
  SparseMap warped;
  WarpAffineSparse(in, t, cell, &warped);
  Tensor dense, mask, dense_warped, mask_warped, sparse_dense, sparse_mask;
  ScatterSparse(in, &dense, &mask);
  WarpAffine(dense, t, cell, &dense_warped);
  WarpAffine(mask, t, cell, &mask_warped);
  ScatterSparse(warped, &sparse_dense, &sparse_mask);
  SparseWarpCheck check;
  check.touched = warped.size();
  check.value_error = RelativeError(sparse_dense.data(), dense_warped.data(), dense.size());
  check.mask_error = RelativeError(sparse_mask.data(), mask_warped.data(), mask.size());
  std::vector<uint8_t> listed(dense.shape().cells(), 0);
  for (int64_t i = 0; i < warped.size(); ++i) {
    listed[warped.cells()[i]] = 1;
    if (i > 0 && warped.cells()[i] <= warped.cells()[i - 1]) check.increasing = false;
  }
  const int64_t hw = dense.shape().cells();
  for (int64_t cell_index = 0; cell_index < hw; ++cell_index) {
    if (listed[cell_index]) continue;
    bool nonzero = mask_warped.data()[cell_index] != 0.0f;
    for (int ch = 0; ch < dense.channels(); ++ch) {
      nonzero |= dense_warped.data()[ch * hw + cell_index] != 0.0f;
    }
    check.nonzero_outside += nonzero;
  }
  return check;
}

}  // namespace fadelink::core::testing
