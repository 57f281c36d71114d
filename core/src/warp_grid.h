// Internal to fadelink::core: the sampling grid of WarpAffine (OpenCOOD's affine_grid +
// grid_sample bilinear, zeros padding), shared by the dense warp (ops.cc) and the sparse warp
// (sparse_map.cc) so both compute bit-identical taps.
#pragma once

#include <cstdint>
#include <span>

namespace fadelink::core::internal {

// normalize_pairwise_tfm + affine_grid(align_corners=False) + grid_sample's unnormalisation:
// output cell (i, j) samples the input at pixel coordinates (x, y).
class WarpGrid {
 public:
  WarpGrid(std::span<const float, 16> ego_to_neighbor, float cell_size, int h, int wd);

  int height() const { return h_; }
  int width() const { return wd_; }
  void SamplePoint(int i, int j, double* x, double* y) const {
    const double yn = (2.0 * i + 1.0) / h_ - 1.0;
    const double xn = (2.0 * j + 1.0) / wd_ - 1.0;
    *x = ((a00_ * xn + a01_ * yn + a02_ + 1.0) * wd_ - 1.0) / 2.0;
    *y = ((a10_ * xn + a11_ * yn + a12_ + 1.0) * h_ - 1.0) / 2.0;
  }

 private:
  int h_, wd_;
  double a00_, a01_, a02_, a10_, a11_, a12_;
};

// One output cell of the warp: the four taps are base, base + 1, base + W, base + W + 1 (the
// base is clamped into the map, and taps that fall in the zero padding get weight 0), so the
// per-channel loop needs no index arithmetic and no bounds checks. Requires H, W >= 2.
struct WarpTap {
  int32_t base;
  float w[4];
};

WarpTap MakeWarpTap(double x, double y, int h, int wd);

// The bilinear sum of one output value, in one fixed order with explicit fused multiply-adds
// (when the target has them), so the dense and the sparse warp round identically whatever the
// compiler's contraction choices.
inline float WarpSum(float w0, float w1, float w2, float w3, float p0, float p1, float p2,
                     float p3) {
#ifdef __FMA__
  return __builtin_fmaf(w3, p3, __builtin_fmaf(w2, p2, __builtin_fmaf(w1, p1, w0 * p0)));
#else
  return w3 * p3 + (w2 * p2 + (w1 * p1 + w0 * p0));
#endif
}

}  // namespace fadelink::core::internal
