// GCC 12 reports a false -Wmaybe-uninitialized / -Wuninitialized inside its own AVX-512
// intrinsics (_mm512_undefined_ps initialises __Y from itself) when Eigen's packet math
// (ptranspose) is inlined here.
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#pragma GCC diagnostic ignored "-Wuninitialized"

#include "fadelink/core/ops.h"

#include "warp_grid.h"

#ifdef __AVX__
#include <immintrin.h>
#endif

#include <algorithm>
#include <cmath>
#include <numbers>
#include <vector>

namespace fadelink::core {
namespace {

using StridedConstMap =
    Eigen::Map<const RowMatrixXf, Eigen::Unaligned, Eigen::Stride<Eigen::Dynamic, Eigen::Dynamic>>;

// Per-thread scratch that grows and never shrinks, so steady-state calls allocate nothing.
std::vector<float>& Scratch(int slot, size_t size) {
  thread_local std::vector<float> buffers[2];
  std::vector<float>& buffer = buffers[slot];
  if (buffer.size() < size) buffer.resize(size);
  return buffer;
}

// C [m, n] += A [m, k] B [k, n], all row-major with row strides lda, ldb, ldc, through Eigen's
// GEMM kernel with per-thread packing buffers: Eigen's operator* allocates them on every product
// above EIGEN_STACK_ALLOCATION_LIMIT (128 KB), some hundred times a backbone pass. The blocking is
// sized for large products once (run() clips it to each product's sizes). Eigen 3.4 internals:
// general_matrix_matrix_product and gemm_blocking_space.
// With kRhsOrder = ColMajor, B is given column-major (B^T row-major, stride ldb), as Linear's
// weight.
template <int kRhsOrder = Eigen::RowMajor>
void GemmAccumulate(const float* a, int64_t lda, const float* b, int64_t ldb, float* c, int64_t ldc,
                    int64_t m, int64_t n, int64_t k) {
  using Blocking =
      Eigen::internal::gemm_blocking_space<Eigen::RowMajor, float, float, Eigen::Dynamic,
                                           Eigen::Dynamic, Eigen::Dynamic>;
  using Gemm =
      Eigen::internal::general_matrix_matrix_product<Eigen::Index, float, Eigen::RowMajor, false,
                                                     float, kRhsOrder, false, Eigen::RowMajor, 1>;
  constexpr Eigen::Index kLarge = 4096;
  thread_local Blocking blocking(kLarge, kLarge, kLarge, 1, true);
  thread_local const bool allocated = (blocking.allocateAll(), true);
  (void)allocated;
  if (m == 0 || n == 0) return;
  if (k == 0) return;
  Gemm::run(m, n, k, a, lda, b, ldb, c, 1, ldc, 1.0f, blocking, nullptr);
}

// Sets each row of the [rows, cols] block at `out` (row stride ld) to its bias value (0 without).
void FillBias(const Eigen::VectorXf& bias, int64_t rows, int64_t cols, int64_t ld, float* out) {
  for (int64_t r = 0; r < rows; ++r) {
    std::fill(out + r * ld, out + r * ld + cols, bias.size() == 0 ? 0.0f : bias[r]);
  }
}

void CheckConv(const ConvWeights& w, int kernel, int in_channels) {
  FADELINK_CHECK(w.kernel == kernel, "conv kernel size does not match the op");
  FADELINK_CHECK(w.weight.cols() == int64_t{in_channels} * kernel * kernel,
                 "conv weight columns != C_in * k * k");
  FADELINK_CHECK(w.bias.size() == 0 || w.bias.size() == w.weight.rows(), "conv bias size != C_out");
}

}  // namespace

ConvWeights FoldBatchNorm(const ConvWeights& conv, const BatchNormParams& bn) {
  const int64_t out = conv.weight.rows();
  FADELINK_CHECK(bn.gamma.size() == out && bn.beta.size() == out && bn.mean.size() == out &&
                     bn.var.size() == out,
                 "batch-norm parameter size != conv C_out");
  // Computed in double so the folded conv differs from conv-then-BN only by fp32 rounding.
  ConvWeights folded;
  folded.kernel = conv.kernel;
  folded.weight.resize(out, conv.weight.cols());
  folded.bias.resize(out);
  for (int64_t o = 0; o < out; ++o) {
    const double scale = double{bn.gamma[o]} / std::sqrt(double{bn.var[o]} + double{bn.eps});
    folded.weight.row(o) = (conv.weight.row(o).cast<double>() * scale).cast<float>();
    const double b = conv.bias.size() == 0 ? 0.0 : double{conv.bias[o]};
    folded.bias[o] = static_cast<float>((b - bn.mean[o]) * scale + bn.beta[o]);
  }
  return folded;
}

void Conv1x1(ConstTensorView in, const ConvWeights& w, Tensor* out) {
  CheckConv(w, 1, in.channels());
  FADELINK_CHECK(out->data() != in.data() || out->size() == 0, "Conv1x1 cannot run in place");
  out->Resize({w.out_channels(), in.height(), in.width()});
  const int64_t hw = in.shape().cells();
  FillBias(w.bias, w.out_channels(), hw, hw, out->data());
  GemmAccumulate(w.weight.data(), w.weight.cols(), in.data(), hw, out->data(), hw, w.out_channels(),
                 hw, in.channels());
}

void Conv1x1AtCells(ConstTensorView in, std::span<const int32_t> cells, const ConvWeights& w,
                    RowMatrixXf* out) {
  CheckConv(w, 1, in.channels());
  const int n = static_cast<int>(cells.size());
  const int c_in = in.channels();
  const int64_t hw = in.shape().cells();
  // Gather the selected columns channel by channel (contiguous writes), then one GEMM.
  std::vector<float>& gathered = Scratch(0, size_t(c_in) * n);
  for (int c = 0; c < c_in; ++c) {
    const float* src = in.channel_data(c);
    float* dst = gathered.data() + int64_t{c} * n;
    for (int k = 0; k < n; ++k) {
      FADELINK_CHECK(cells[k] >= 0 && cells[k] < hw, "Conv1x1AtCells: cell index outside the map");
      dst[k] = src[cells[k]];
    }
  }
  out->resize(w.out_channels(), n);
  FillBias(w.bias, w.out_channels(), n, n, out->data());
  GemmAccumulate(w.weight.data(), c_in, gathered.data(), n, out->data(), n, w.out_channels(), n,
                 c_in);
}

// Blocked im2col: the output rows are taken in blocks of about kConvBlockCells cells; a block's
// 3x3 patches go into a per-thread buffer [9 C_in, cells] in the weight's column order (c, ky,
// kx), and one GEMM W [C_out, 9 C_in] x patches writes the block of every output channel. One
// GEMM of depth 9 C_in instead of nine of depth C_in writes each output once instead of
// accumulating it nine times, and the block's patches stay in L2.
void Conv3x3(ConstTensorView in, const ConvWeights& w, int stride, Tensor* out, int threads) {
  CheckConv(w, 3, in.channels());
  FADELINK_CHECK(stride == 1 || stride == 2, "Conv3x3 supports stride 1 and 2");
  FADELINK_CHECK(out->data() != in.data() || out->size() == 0, "Conv3x3 cannot run in place");
  constexpr int kConvBlockCells = 512;
  const int c_in = in.channels(), h = in.height(), wd = in.width();
  const int c_out = w.out_channels();
  const int h_out = (h - 1) / stride + 1;
  const int w_out = (wd - 1) / stride + 1;
  out->Resize({c_out, h_out, w_out});
  if (h == 0 || wd == 0) return;
  const int block_rows = std::max(1, kConvBlockCells / w_out);
  const int64_t out_plane = int64_t{h_out} * w_out;
  const int blocks = (h_out + block_rows - 1) / block_rows;
#pragma omp parallel for num_threads(threads) schedule(static) if (threads > 1 && blocks > 1)
  for (int block = 0; block < blocks; ++block) {
    const int y0 = block * block_rows;
    std::vector<float>& patches = Scratch(0, size_t(9) * c_in * block_rows * w_out);
    const int rows = std::min(block_rows, h_out - y0);
    const int64_t cols = int64_t{rows} * w_out;
    for (int c = 0; c < c_in; ++c) {
      const float* src = in.channel_data(c);
      for (int ky = 0; ky < 3; ++ky) {
        for (int kx = 0; kx < 3; ++kx) {
          float* dst = patches.data() + (int64_t{c} * 9 + ky * 3 + kx) * cols;
          // Output columns whose input column x s + kx - 1 lies inside the map.
          const int x_lo = std::min(w_out, kx == 0 ? 1 : 0);
          const int x_hi = std::max(x_lo, wd >= kx ? std::min(w_out, (wd - kx) / stride + 1) : 0);
          for (int r = 0; r < rows; ++r) {
            float* d = dst + int64_t{r} * w_out;
            const int y = (y0 + r) * stride + ky - 1;
            if (y < 0 || y >= h) {
              std::fill(d, d + w_out, 0.0f);
              continue;
            }
            const float* row = src + int64_t{y} * wd;
            std::fill(d, d + x_lo, 0.0f);
            if (stride == 1) {
              std::copy(row + x_lo + kx - 1, row + x_hi + kx - 1, d + x_lo);
            } else {
              for (int x = x_lo; x < x_hi; ++x) d[x] = row[2 * x + kx - 1];
            }
            std::fill(d + x_hi, d + w_out, 0.0f);
          }
        }
      }
    }
    float* y = out->data() + int64_t{y0} * w_out;
    FillBias(w.bias, c_out, cols, out_plane, y);
    GemmAccumulate(w.weight.data(), int64_t{9} * c_in, patches.data(), cols, y, out_plane, c_out,
                   cols, int64_t{9} * c_in);
  }
}

// Each tap (ky, kx) is one GEMM W_tap [C_out, C_in] x in [C_in, H W] whose result lands on the
// output's (ky, kx) phase: rows y s + ky, columns x s + kx.
void ConvTranspose(ConstTensorView in, const ConvWeights& w, Tensor* out) {
  const int s = w.kernel;
  FADELINK_CHECK(s >= 1, "ConvTranspose kernel (= stride) must be positive");
  if (s == 1) {
    Conv1x1(in, w, out);
    return;
  }
  CheckConv(w, s, in.channels());
  FADELINK_CHECK(out->data() != in.data() || out->size() == 0, "ConvTranspose cannot run in place");
  const int c_in = in.channels(), h = in.height(), wd = in.width();
  const int c_out = w.out_channels();
  const int taps = s * s;
  out->Resize({c_out, h * s, wd * s});
  const int64_t hw = int64_t{h} * wd;
  if (hw == 0) return;
  std::vector<float>& tap_buffer = Scratch(0, size_t(c_out) * hw);
  std::vector<float>& tap_weight = Scratch(1, size_t(c_out) * c_in);
  const int out_w = wd * s;
  for (int ky = 0; ky < s; ++ky) {
    for (int kx = 0; kx < s; ++kx) {
      const int tap = ky * s + kx;
      // The tap's [C_out, C_in] weights, contiguous for the GEMM.
      MatrixMap(tap_weight.data(), c_out, c_in) = StridedConstMap(
          w.weight.data() + tap, c_out, c_in,
          Eigen::Stride<Eigen::Dynamic, Eigen::Dynamic>(int64_t{taps} * c_in, taps));
      std::fill(tap_buffer.begin(), tap_buffer.begin() + int64_t{c_out} * hw, 0.0f);
      GemmAccumulate(tap_weight.data(), c_in, in.data(), hw, tap_buffer.data(), hw, c_out, hw,
                     c_in);
      for (int o = 0; o < c_out; ++o) {
        const float b = w.bias.size() == 0 ? 0.0f : w.bias[o];
        const float* src = tap_buffer.data() + o * hw;
        float* dst = out->channel_data(o);
        for (int y = 0; y < h; ++y) {
          float* row = dst + int64_t{y * s + ky} * out_w + kx;
          const float* src_row = src + int64_t{y} * wd;
          for (int x = 0; x < wd; ++x) row[int64_t{x} * s] = src_row[x] + b;
        }
      }
    }
  }
}

void LayerNormChannels(ConstTensorView in, const Eigen::VectorXf& gamma,
                       const Eigen::VectorXf& beta, float eps, Tensor* out,
                       Eigen::ArrayXf* mean_out, Eigen::ArrayXf* inv_std_out) {
  const int c = in.channels();
  FADELINK_CHECK(gamma.size() == c && beta.size() == c, "LayerNorm parameters != C");
  out->Resize(in.shape());
  const int64_t n = in.shape().cells();
  if (n == 0 || c == 0) return;
  // Two passes over the channel rows, vectorised across cells (biased variance, as PyTorch).
  std::vector<float>& stats = Scratch(0, 2 * size_t(n));
  Eigen::Map<Eigen::ArrayXf> mean(stats.data(), n);
  Eigen::Map<Eigen::ArrayXf> inv_std(stats.data() + n, n);
  const ConstMatrixMap x = in.matrix();
  mean = x.colwise().sum().transpose().array() / float(c);
  inv_std.setZero();
  for (int i = 0; i < c; ++i) inv_std += (x.row(i).transpose().array() - mean).square();
  inv_std = (inv_std / float(c) + eps).rsqrt();
  if (mean_out != nullptr) *mean_out = mean;
  if (inv_std_out != nullptr) *inv_std_out = inv_std;
  MatrixMap y = out->matrix();
  for (int i = 0; i < c; ++i) {
    y.row(i).transpose().array() =
        (x.row(i).transpose().array() - mean) * inv_std * gamma[i] + beta[i];
  }
}

void MatMul(const Eigen::Ref<const RowMatrixXf>& a, const Eigen::Ref<const RowMatrixXf>& b,
            RowMatrixXf* out) {
  FADELINK_CHECK(a.cols() == b.rows(), "MatMul: inner dimensions differ");
  FADELINK_CHECK(out->data() != a.data() && out->data() != b.data(), "MatMul cannot run in place");
  out->resize(a.rows(), b.cols());
  out->setZero();
  GemmAccumulate(a.data(), a.outerStride(), b.data(), b.outerStride(), out->data(), out->cols(),
                 a.rows(), b.cols(), a.cols());
}

void Linear(const Eigen::Ref<const RowMatrixXf>& in, const RowMatrixXf& weight,
            const Eigen::VectorXf& bias, RowMatrixXf* out) {
  FADELINK_CHECK(in.cols() == weight.cols(), "Linear: input width != weight columns");
  FADELINK_CHECK(bias.size() == 0 || bias.size() == weight.rows(), "Linear: bias size != out");
  out->resize(in.rows(), weight.rows());
  if (bias.size() != 0) {
    out->rowwise() = bias.transpose();
  } else {
    out->setZero();
  }
  GemmAccumulate<Eigen::ColMajor>(in.data(), in.outerStride(), weight.data(), weight.cols(),
                                  out->data(), out->cols(), in.rows(), weight.rows(), in.cols());
}

void ReluInPlace(float* x, int64_t n) {
  Eigen::Map<Eigen::ArrayXf> a(x, n);
  a = a.max(0.0f);
}

void SigmoidInPlace(float* x, int64_t n) {
  Eigen::Map<Eigen::ArrayXf> a(x, n);
  a = 1.0f / (1.0f + (-a).exp());
}

void GeluInPlace(float* x, int64_t n) {
  constexpr float kInvSqrt2 = 0.70710678118654752440f;
  for (int64_t i = 0; i < n; ++i) x[i] = 0.5f * x[i] * (1.0f + std::erf(x[i] * kInvSqrt2));
}

void SoftmaxRowsInPlace(float* x, int64_t rows, int64_t cols) {
  for (int64_t r = 0; r < rows; ++r) {
    Eigen::Map<Eigen::ArrayXf> a(x + r * cols, cols);
    if (cols == 0) continue;
    a = (a - a.maxCoeff()).exp();
    a /= a.sum();
  }
}

void GaussianSmooth(ConstTensorView plane, int kernel_size, float sigma, Tensor* out) {
  FADELINK_CHECK(plane.channels() == 1, "GaussianSmooth takes an H x W plane (C = 1)");
  FADELINK_CHECK(kernel_size > 0 && kernel_size % 2 == 1, "GaussianSmooth kernel must be odd");
  FADELINK_CHECK(out->data() != plane.data() || out->size() == 0, "GaussianSmooth in place");
  const int h = plane.height(), wd = plane.width();
  const int r = kernel_size / 2;
  // Where2Comm's kernel, rounded to fp32 as its Conv2d weights are; kept per thread and rebuilt
  // only when the size or sigma changes, so steady-state calls allocate nothing.
  thread_local std::vector<float> kernel;
  thread_local int cached_size = 0;
  thread_local float cached_sigma = 0.0f;
  if (cached_size != kernel_size || cached_sigma != sigma) {
    kernel.resize(size_t(kernel_size) * kernel_size);
    for (int dy = -r; dy <= r; ++dy) {
      for (int dx = -r; dx <= r; ++dx) {
        const double g = 1.0 / (2.0 * std::numbers::pi * sigma) *
                         std::exp(-double(dx * dx + dy * dy) / (2.0 * double{sigma} * sigma));
        kernel[(dy + r) * kernel_size + dx + r] = static_cast<float>(g);
      }
    }
    cached_size = kernel_size;
    cached_sigma = sigma;
  }
  out->Resize(plane.shape());
  const float* src = plane.data();
  float* dst = out->data();
  // The same sum, in the same order, for every cell: taps in the zero padding are skipped.
  auto smooth_cell = [&](int y, int x, int kx0, int kx1) {
    const int ky0 = std::max(0, r - y), ky1 = std::min(kernel_size, h + r - y);
    float sum = 0.0f;
    for (int ky = ky0; ky < ky1; ++ky) {
      const float* row = src + int64_t{y + ky - r} * wd + (x - r);
      const float* k = kernel.data() + ky * kernel_size;
      for (int kx = kx0; kx < kx1; ++kx) sum += k[kx] * row[kx];
    }
    dst[int64_t{y} * wd + x] = sum;
  };
  for (int y = 0; y < h; ++y) {
    const int x_begin = std::min(r, wd), x_end = std::max(x_begin, wd - r);
    for (int x = 0; x < x_begin; ++x) {
      smooth_cell(y, x, std::max(0, r - x), std::min(kernel_size, wd + r - x));
    }
    for (int x = x_begin; x < x_end; ++x) smooth_cell(y, x, 0, kernel_size);  // full rows
    for (int x = x_end; x < wd; ++x) {
      smooth_cell(y, x, std::max(0, r - x), std::min(kernel_size, wd + r - x));
    }
  }
}

namespace {

// The four taps of grid_sample's bilinear step at pixel coordinates (x, y); taps outside the
// map get weight 0 and index 0 (zero padding).
struct BilinearTaps {
  int32_t index[4];
  float weight[4];
};

BilinearTaps ComputeTaps(double x, double y, int h, int wd) {
  const double x0f = std::floor(x), y0f = std::floor(y);
  const int x0 = static_cast<int>(x0f), y0 = static_cast<int>(y0f);
  const float fx = static_cast<float>(x - x0f), fy = static_cast<float>(y - y0f);
  const float wx[2] = {1.0f - fx, fx};
  const float wy[2] = {1.0f - fy, fy};
  BilinearTaps taps;
  for (int dy = 0; dy < 2; ++dy) {
    for (int dx = 0; dx < 2; ++dx) {
      const int k = dy * 2 + dx;
      const int xi = x0 + dx, yi = y0 + dy;
      const bool inside = xi >= 0 && xi < wd && yi >= 0 && yi < h;
      taps.index[k] = inside ? yi * wd + xi : 0;
      taps.weight[k] = inside ? wx[dx] * wy[dy] : 0.0f;
    }
  }
  return taps;
}

}  // namespace

void BilinearSample(ConstTensorView in, float x, float y, float* out_channels) {
  const int h = in.height(), wd = in.width();
  // Far outside: avoid int overflow in floor; every tap is padding.
  if (!(x > -2.0f && x < wd + 1.0f && y > -2.0f && y < h + 1.0f)) {
    std::fill(out_channels, out_channels + in.channels(), 0.0f);
    return;
  }
  const BilinearTaps t = ComputeTaps(x, y, h, wd);
  const int64_t hw = in.shape().cells();
  const float* src = in.data();
  for (int c = 0; c < in.channels(); ++c, src += hw) {
    out_channels[c] = t.weight[0] * src[t.index[0]] + t.weight[1] * src[t.index[1]] +
                      t.weight[2] * src[t.index[2]] + t.weight[3] * src[t.index[3]];
  }
}

namespace internal {

WarpGrid::WarpGrid(std::span<const float, 16> m, float cell_size, int h, int wd)
    : h_(h),
      wd_(wd),
      // normalize_pairwise_tfm: rows/cols [0,1] and [0,1,3] of the 4x4, rescaled to [-1, 1].
      a00_(m[0]),
      a01_(double{m[1]} * h / wd),
      a02_(m[3] / (double{cell_size} * wd) * 2),
      a10_(double{m[4]} * wd / h),
      a11_(m[5]),
      a12_(m[7] / (double{cell_size} * h) * 2) {}

WarpTap MakeWarpTap(double x, double y, int h, int wd) {
  WarpTap t{0, {0.0f, 0.0f, 0.0f, 0.0f}};
  if (!(x > -1.0 && x < wd && y > -1.0 && y < h)) return t;  // every tap is padding
  const BilinearTaps taps = ComputeTaps(x, y, h, wd);
  const int x0 = static_cast<int>(std::floor(x)), y0 = static_cast<int>(std::floor(y));
  const int bx = std::clamp(x0, 0, wd - 2), by = std::clamp(y0, 0, h - 2);
  t.base = by * wd + bx;
  for (int dy = 0; dy < 2; ++dy) {
    for (int dx = 0; dx < 2; ++dx) {
      const int k = dy * 2 + dx;
      if (taps.weight[k] == 0.0f) continue;  // padding (or a zero weight: adds nothing)
      t.w[(y0 + dy - by) * 2 + (x0 + dx - bx)] = taps.weight[k];
    }
  }
  return t;
}

}  // namespace internal

namespace {

using internal::WarpTap;

// One channel per pass over the cells (the channels left over by the 8-channel blocks).
// Reads happen in plain scalar form on purpose: AVX-512 gathers measured ~4x slower than
// scalar loads on this machine kind.
void ApplyWarpPlane(const float* __restrict src, float* __restrict dst, const WarpTap* taps,
                    int64_t hw, int wd) {
  for (int64_t k = 0; k < hw; ++k) {
    const WarpTap& t = taps[k];
    const float* p = src + t.base;
    dst[k] = internal::WarpSum(t.w[0], t.w[1], t.w[2], t.w[3], p[0], p[1], p[wd], p[wd + 1]);
  }
}

// Blocks of 8 channels are interleaved cell-major ([H*W][8], one 32-byte vector per cell), so
// each bilinear tap is one contiguous 8-float load instead of 8 scalar loads from 8 planes.
constexpr int kWarpBlock = 8;

#ifdef __AVX__
inline void Transpose8x8(__m256 r[8]) {
  const __m256 t0 = _mm256_unpacklo_ps(r[0], r[1]), t1 = _mm256_unpackhi_ps(r[0], r[1]);
  const __m256 t2 = _mm256_unpacklo_ps(r[2], r[3]), t3 = _mm256_unpackhi_ps(r[2], r[3]);
  const __m256 t4 = _mm256_unpacklo_ps(r[4], r[5]), t5 = _mm256_unpackhi_ps(r[4], r[5]);
  const __m256 t6 = _mm256_unpacklo_ps(r[6], r[7]), t7 = _mm256_unpackhi_ps(r[6], r[7]);
  const __m256 s0 = _mm256_shuffle_ps(t0, t2, _MM_SHUFFLE(1, 0, 1, 0));
  const __m256 s1 = _mm256_shuffle_ps(t0, t2, _MM_SHUFFLE(3, 2, 3, 2));
  const __m256 s2 = _mm256_shuffle_ps(t1, t3, _MM_SHUFFLE(1, 0, 1, 0));
  const __m256 s3 = _mm256_shuffle_ps(t1, t3, _MM_SHUFFLE(3, 2, 3, 2));
  const __m256 s4 = _mm256_shuffle_ps(t4, t6, _MM_SHUFFLE(1, 0, 1, 0));
  const __m256 s5 = _mm256_shuffle_ps(t4, t6, _MM_SHUFFLE(3, 2, 3, 2));
  const __m256 s6 = _mm256_shuffle_ps(t5, t7, _MM_SHUFFLE(1, 0, 1, 0));
  const __m256 s7 = _mm256_shuffle_ps(t5, t7, _MM_SHUFFLE(3, 2, 3, 2));
  r[0] = _mm256_permute2f128_ps(s0, s4, 0x20);
  r[1] = _mm256_permute2f128_ps(s1, s5, 0x20);
  r[2] = _mm256_permute2f128_ps(s2, s6, 0x20);
  r[3] = _mm256_permute2f128_ps(s3, s7, 0x20);
  r[4] = _mm256_permute2f128_ps(s0, s4, 0x31);
  r[5] = _mm256_permute2f128_ps(s1, s5, 0x31);
  r[6] = _mm256_permute2f128_ps(s2, s6, 0x31);
  r[7] = _mm256_permute2f128_ps(s3, s7, 0x31);
}
#endif

// cells[k * 8 + u] = planes[u * hw + k] for u < 8.
void InterleaveBlock(const float* __restrict planes, int64_t hw, float* __restrict cells) {
  int64_t k = 0;
#ifdef __AVX__
  for (; k + 8 <= hw; k += 8) {
    __m256 r[8];
    for (int u = 0; u < 8; ++u) r[u] = _mm256_loadu_ps(planes + u * hw + k);
    Transpose8x8(r);
    for (int i = 0; i < 8; ++i) _mm256_storeu_ps(cells + (k + i) * 8, r[i]);
  }
#endif
  for (; k < hw; ++k) {
    for (int u = 0; u < 8; ++u) cells[k * 8 + u] = planes[u * hw + k];
  }
}

// Applies the grid to one interleaved 8-channel block and writes the 8 output planes
// (planes[u * hw + k]); with AVX + FMA 8 cells at a time are computed as vectors and transposed
// in registers, the same WarpSum arithmetic as the scalar form.
void ApplyWarpInterleaved(const float* __restrict in, const WarpTap* taps, int64_t hw, int wd,
                          float* __restrict planes) {
  const int64_t row = int64_t{wd} * kWarpBlock;
  int64_t k = 0;
#if defined(__AVX__) && defined(__FMA__)
  for (; k + 8 <= hw; k += 8) {
    __m256 r[8];
    for (int i = 0; i < 8; ++i) {
      const WarpTap& t = taps[k + i];
      const float* p0 = in + int64_t{t.base} * kWarpBlock;
      __m256 acc = _mm256_mul_ps(_mm256_set1_ps(t.w[0]), _mm256_loadu_ps(p0));
      acc = _mm256_fmadd_ps(_mm256_set1_ps(t.w[1]), _mm256_loadu_ps(p0 + kWarpBlock), acc);
      acc = _mm256_fmadd_ps(_mm256_set1_ps(t.w[2]), _mm256_loadu_ps(p0 + row), acc);
      acc = _mm256_fmadd_ps(_mm256_set1_ps(t.w[3]), _mm256_loadu_ps(p0 + row + kWarpBlock), acc);
      r[i] = acc;
    }
    Transpose8x8(r);
    for (int u = 0; u < 8; ++u) _mm256_storeu_ps(planes + u * hw + k, r[u]);
  }
#endif
  for (; k < hw; ++k) {
    const WarpTap& t = taps[k];
    const float* p0 = in + int64_t{t.base} * kWarpBlock;
    const float* p1 = p0 + kWarpBlock;
    const float* p2 = p0 + row;
    const float* p3 = p2 + kWarpBlock;
    for (int u = 0; u < kWarpBlock; ++u) {
      planes[u * hw + k] =
          internal::WarpSum(t.w[0], t.w[1], t.w[2], t.w[3], p0[u], p1[u], p2[u], p3[u]);
    }
  }
}

}  // namespace

void WarpAffine(ConstTensorView in, std::span<const float, 16> ego_to_neighbor, float cell_size,
                Tensor* out) {
  FADELINK_CHECK(cell_size > 0.0f, "WarpAffine: cell size must be positive");
  FADELINK_CHECK(out->data() != in.data() || out->size() == 0, "WarpAffine cannot run in place");
  const int c = in.channels(), h = in.height(), wd = in.width();
  out->Resize(in.shape());
  const int64_t hw = in.shape().cells();
  if (hw == 0) return;
  const internal::WarpGrid warp_grid(ego_to_neighbor, cell_size, h, wd);

  if (h < 2 || wd < 2) {  // degenerate maps: no 2 x 2 base; sample cell by cell
    std::vector<float> values(c);
    for (int i = 0; i < h; ++i) {
      for (int j = 0; j < wd; ++j) {
        double x, y;
        warp_grid.SamplePoint(i, j, &x, &y);
        BilinearSample(in, static_cast<float>(x), static_cast<float>(y), values.data());
        for (int ch = 0; ch < c; ++ch) out->at(ch, i, j) = values[ch];
      }
    }
    return;
  }

  thread_local std::vector<WarpTap> grid;
  if (grid.size() < static_cast<size_t>(hw)) grid.resize(hw);
  for (int i = 0; i < h; ++i) {
    for (int j = 0; j < wd; ++j) {
      double x, y;
      warp_grid.SamplePoint(i, j, &x, &y);
      grid[int64_t{i} * wd + j] = internal::MakeWarpTap(x, y, h, wd);
    }
  }
  thread_local std::vector<float> cells;
  if (cells.size() < static_cast<size_t>(hw) * kWarpBlock) cells.resize(hw * kWarpBlock);
  int ch = 0;
  for (; ch + kWarpBlock <= c; ch += kWarpBlock) {
    InterleaveBlock(in.channel_data(ch), hw, cells.data());
    ApplyWarpInterleaved(cells.data(), grid.data(), hw, wd, out->channel_data(ch));
  }
  for (; ch < c; ++ch) {
    ApplyWarpPlane(in.channel_data(ch), out->channel_data(ch), grid.data(), hw, wd);
  }
}

void RefineConfidence(ConstTensorView confidence, ConstTensorView density, TensorView refined) {
  FADELINK_CHECK(confidence.shape() == density.shape() && confidence.shape() == refined.shape(),
                 "RefineConfidence: confidence, density and output shapes differ");
  const int64_t n = confidence.size();
  if (n == 0) return;
  const auto [lo_it, hi_it] = std::minmax_element(density.data(), density.data() + n);
  const float lo = *lo_it, hi = *hi_it;
  if (!(hi > lo)) {  // constant density: no prior
    std::copy(confidence.data(), confidence.data() + n, refined.data());
    return;
  }
  // Same operation order as the PyTorch reference: (1 - (d - lo) / (hi - lo)) * c.
  const float range = hi - lo;
  for (int64_t i = 0; i < n; ++i) {
    refined.data()[i] = (1.0f - (density.data()[i] - lo) / range) * confidence.data()[i];
  }
}

void RefineConfidence(ConstTensorView confidence, ConstTensorView density, Tensor* refined) {
  if (refined->data() != confidence.data()) refined->Resize(confidence.shape());
  RefineConfidence(confidence, density, refined->view());
}

}  // namespace fadelink::core
