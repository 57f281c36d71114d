// Neural-network operators on C x H x W float maps, matching PyTorch (NCHW, N = 1) to fp32
// rounding. Weights follow PyTorch layouts: conv weight [C_out, C_in, kH, kW], linear weight
// [out, in]. Outputs are caller-owned and resized by the op (no allocation when capacity
// suffices; ops that need scratch keep a per-thread buffer that only grows). Outputs must not
// alias inputs. Shape mismatches between arguments are programming errors (FADELINK_CHECK).
// Thread safety: every op may run concurrently on different outputs.
#pragma once

#include <span>

#include "fadelink/core/tensor.h"

namespace fadelink::core {

// Conv weights: `weight` is [C_out, C_in * k * k] row-major (PyTorch's [C_out, C_in, k, k]
// flattened); `bias` has C_out entries or is empty.
struct ConvWeights {
  RowMatrixXf weight;
  Eigen::VectorXf bias;
  int kernel = 1;
  int in_channels() const {
    return kernel == 0 ? 0 : static_cast<int>(weight.cols()) / (kernel * kernel);
  }
  int out_channels() const { return static_cast<int>(weight.rows()); }
};

// Inference-mode BatchNorm2d parameters (PyTorch names: weight, bias, running_mean, running_var).
struct BatchNormParams {
  Eigen::VectorXf gamma, beta, mean, var;
  float eps = 1e-5f;
};

// Folds y = BN(conv(x)) into one conv: w' = w * g / sqrt(var + eps), b' = (b - mean) * g / sqrt(var
// + eps) + beta.
ConvWeights FoldBatchNorm(const ConvWeights& conv, const BatchNormParams& bn);

// 1x1 convolution as one GEMM: out[C_out, HW] = W[C_out, C_in] * in[C_in, HW] + b.
void Conv1x1(ConstTensorView in, const ConvWeights& w, Tensor* out);
// 1x1 convolution evaluated only at the listed cells (flat y * W + x); out is [C_out, n]
// (column k belongs to cells[k]). Gathers the cells, then one GEMM.
void Conv1x1AtCells(ConstTensorView in, std::span<const int32_t> cells, const ConvWeights& w,
                    RowMatrixXf* out);
// 3x3 convolution, zero padding 1, stride 1 or 2 (output H = floor((H + 2 - 3) / s) + 1).
// Blocked im2col into a per-thread buffer (about 512 output cells x 9 C_in), one GEMM per block.
// threads > 1 shares the blocks among that many OpenMP threads (the caller and threads - 1 workers
// the OpenMP runtime keeps); the result does not depend on the count.
void Conv3x3(ConstTensorView in, const ConvWeights& w, int stride, Tensor* out, int threads = 1);

// Transposed convolution with kernel = stride = s and no padding (ConvTranspose2d(k=s, stride=s)):
// output H s x W s, out[o, y s + ky, x s + kx] = sum_i W[o, i, ky, kx] in[i, y, x] + b[o]. `w` is
// in the conv layout [C_out, C_in * s * s] (w.kernel = s), i.e. PyTorch's [C_in, C_out, s, s]
// weight transposed in its first two dimensions (model::LoadConvTranspose does that), so
// FoldBatchNorm applies unchanged. s^2 GEMMs, one per tap; s = 1 is Conv1x1.
void ConvTranspose(ConstTensorView in, const ConvWeights& w, Tensor* out);

// LayerNorm over the channel dimension at every cell (as nn.LayerNorm(C) applied to the
// channel-last tensor): gamma, beta of size C. When given, `mean` and `inv_std` receive each
// cell's statistics (1 / sqrt(var + eps)), resized to H * W.
void LayerNormChannels(ConstTensorView in, const Eigen::VectorXf& gamma,
                       const Eigen::VectorXf& beta, float eps, Tensor* out,
                       Eigen::ArrayXf* mean_out = nullptr, Eigen::ArrayXf* inv_std_out = nullptr);
// out [m, n] = a [m, k] b [k, n], row-major (blocks with a row stride bind without a copy),
// through the per-thread packing buffers the convs use: no allocation once out has its size,
// where Eigen's operator* allocates its packing on every product above 128 KB.
void MatMul(const Eigen::Ref<const RowMatrixXf>& a, const Eigen::Ref<const RowMatrixXf>& b,
            RowMatrixXf* out);
// y = x W^T + b for a batch of rows: in [N, in], weight [out, in], out [N, out].
void Linear(const Eigen::Ref<const RowMatrixXf>& in, const RowMatrixXf& weight,
            const Eigen::VectorXf& bias, RowMatrixXf* out);

// Element-wise activations, in place over n values.
void ReluInPlace(float* x, int64_t n);
void SigmoidInPlace(float* x, int64_t n);
void GeluInPlace(float* x, int64_t n);  // exact erf form, PyTorch's default
// Softmax over each row of a row-major [rows, cols] block.
void SoftmaxRowsInPlace(float* x, int64_t rows, int64_t cols);

// Where2Comm's Gaussian smoothing of an H x W map: fixed k x k kernel (default k = 5, sigma = 1),
// weights 1/(2 pi sigma) * exp(-(x^2 + y^2) / (2 sigma^2)), not normalised, zero padding k/2.
void GaussianSmooth(ConstTensorView plane, int kernel_size, float sigma, Tensor* out);

// FadeLead's density refinement C' = (1 - norm(D)) * C with norm the min-max normalisation over
// the whole map: norm(D) = (D - min D) / (max D - min D). When D is constant (all cells equal,
// e.g. an empty sweep) it carries no prior and C' = C. `confidence` and `density` are 1 x H x W
// of the same shape (programming error otherwise); `refined` may alias `confidence`.
void RefineConfidence(ConstTensorView confidence, ConstTensorView density, TensorView refined);
// Resizing convenience form.
void RefineConfidence(ConstTensorView confidence, ConstTensorView density, Tensor* refined);

// Bilinear sample of all channels at continuous pixel coordinates (x along W, y along H,
// pixel centres at integers), zero outside the map: grid_sample's inner step with
// align_corners=False after unnormalising.
void BilinearSample(ConstTensorView in, float x, float y, float* out_channels);

// Warps a C x H x W map by the pairwise 4x4 transform `ego_to_neighbor` (row-major 16 floats)
// the way OpenCOOD/HEAL do: normalised 2x3 affine built from rows/cols [0,1] and [0,1,3],
// A[0,1] *= H/W, A[1,0] *= W/H, A[0,2] = tx / (cell_size * W) * 2, A[1,2] = ty / (cell_size * H) *
// 2, then affine_grid(align_corners=False) + grid_sample(bilinear, zeros). `ego_to_neighbor` is
// OpenCOOD's pairwise_t_matrix[ego, j] (= T_world_j^-1 * T_world_ego, maps ego-frame points into
// neighbour j's frame); `in` is neighbour j's map, the output is in the ego frame. cell_size is
// voxel size * downsample (metres per cell). The sampling grid is computed once (in double) and
// applied to every channel.
void WarpAffine(ConstTensorView in, std::span<const float, 16> ego_to_neighbor, float cell_size,
                Tensor* out);

}  // namespace fadelink::core
