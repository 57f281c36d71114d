// GCC 12 reports a false -Wmaybe-uninitialized inside its own AVX-512 intrinsics when Eigen's
// packet math is inlined (as in ops.cc).
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"

#include "fadelink/model/fca.h"

#include <algorithm>
#include <cmath>
#include <string>

#include "fadelink/core/ops.h"

namespace fadelink::model {
namespace {

// Sum of the bilinear tap weights at (x, y) that land inside a w x h map (1 inside, falling to
// 0 across the one-cell border band), separable in x and y.
float InMapWeight(float x, float y, int w, int h) {
  auto along = [](float v, int n) {
    const float v0 = std::floor(v);
    const float frac = v - v0;
    const int i0 = static_cast<int>(v0);
    return (i0 >= 0 && i0 < n ? 1.0f - frac : 0.0f) + (i0 + 1 >= 0 && i0 + 1 < n ? frac : 0.0f);
  };
  if (!(x > -2.0f && x < w + 1.0f && y > -2.0f && y < h + 1.0f)) return 0.0f;
  return along(x, w) * along(y, h);
}

}  // namespace

StatusOr<Fca> Fca::Load(const core::SafetensorsFile& file, std::string_view prefix,
                        Options options) {
  const std::string p(prefix);
  Fca fca;
  FADELINK_ASSIGN_OR_RETURN(fca.value_proj_, LoadLinear(file, p + "value_proj"));
  const int c = fca.value_proj_.out_channels();
  if (fca.value_proj_.in_channels() != c) {
    return Status(StatusCode::kShapeMismatch, "tensor '" + p + "value_proj.weight' is not square");
  }
  FADELINK_ASSIGN_OR_RETURN(fca.sampling_offsets_,
                            LoadLinear(file, p + "sampling_offsets", kAnyDim, c));
  FADELINK_ASSIGN_OR_RETURN(fca.attention_weights_,
                            LoadLinear(file, p + "attention_weights", kAnyDim, c));
  FADELINK_ASSIGN_OR_RETURN(fca.output_proj_, LoadLinear(file, p + "output_proj", c, c));
  const int hp = fca.attention_weights_.out_channels();
  if (options.heads <= 0 || c % options.heads != 0 || hp % options.heads != 0) {
    return Status(StatusCode::kInvalidArgument, "FCA heads " + std::to_string(options.heads) +
                                                    " must divide C = " + std::to_string(c) +
                                                    " and heads * points = " + std::to_string(hp));
  }
  if (fca.sampling_offsets_.out_channels() != 2 * hp) {
    return Status(StatusCode::kShapeMismatch,
                  "tensor '" + p + "sampling_offsets.weight' has " +
                      std::to_string(fca.sampling_offsets_.out_channels()) +
                      " rows, expected 2 * heads * points = " + std::to_string(2 * hp));
  }
  fca.heads_ = options.heads;
  fca.points_ = hp / options.heads;
  const int ch_per_head = c / fca.heads_;
  for (int hd = 0; hd < fca.heads_; ++hd) {
    fca.value_heads_.push_back(fca.value_proj_.weight.middleRows(hd * ch_per_head, ch_per_head));
  }
  return fca;
}

Status Fca::Apply(std::span<const int32_t> cells, core::TensorView features) {
  const int c = channels();
  if (features.channels() != c) {
    return Status(StatusCode::kShapeMismatch, "FCA expects " + std::to_string(c) +
                                                  " feature channels, got " +
                                                  std::to_string(features.channels()));
  }
  const int h = features.height(), w = features.width();
  const int64_t hw = features.shape().cells();
  const int n = static_cast<int>(cells.size());
  if (n == 0) return OkStatus();
  seen_.assign(hw, 0);
  for (int k = 0; k < n; ++k) {
    if (cells[k] < 0 || cells[k] >= hw) {
      return Status(StatusCode::kOutOfRange,
                    "FCA query " + std::to_string(k) + ": cell " + std::to_string(cells[k]) +
                        " outside the " + std::to_string(h) + " x " + std::to_string(w) + " map");
    }
    if (seen_[cells[k]]++) {
      return Status(StatusCode::kInvalidArgument,
                    "FCA query cell " + std::to_string(cells[k]) + " is listed twice");
    }
  }

  const core::ConstTensorView f = features;
  queries_.resize(n, c);
  for (int ch = 0; ch < c; ++ch) {
    const float* src = f.channel_data(ch);
    for (int k = 0; k < n; ++k) queries_(k, ch) = src[cells[k]];
  }
  core::Linear(queries_, sampling_offsets_.weight, sampling_offsets_.bias, &offsets_);
  core::Linear(queries_, attention_weights_.weight, attention_weights_.bias, &attention_);
  core::SoftmaxRowsInPlace(attention_.data(), int64_t{n} * heads_, points_);

  // Per head: the attention-weighted mix of bilinear samples of F, then that head's slice of
  // value_proj; the bias enters with the in-map weight mass.
  const int ch_per_head = c / heads_;
  sample_.resize(c);
  const Eigen::Map<const Eigen::RowVectorXf> sample(sample_.data(), c);
  mix_.resize(n, c);
  weight_sum_.resize(n, heads_);
  head_out_.resize(n, c);
  for (int hd = 0; hd < heads_; ++hd) {
    for (int k = 0; k < n; ++k) {
      const float x = static_cast<float>(cells[k] % w), y = static_cast<float>(cells[k] / w);
      mix_.row(k).setZero();
      float mass = 0.0f;
      for (int p = 0; p < points_; ++p) {
        const int j = hd * points_ + p;
        const float a = attention_(k, j);
        const float sx = x + offsets_(k, 2 * j), sy = y + offsets_(k, 2 * j + 1);
        core::BilinearSample(f, sx, sy, sample_.data());
        mix_.row(k) += a * sample;
        mass += a * InMapWeight(sx, sy, w, h);
      }
      weight_sum_(k, hd) = mass;
    }
    // Through Linear's packing buffers (Eigen's product into a column block allocates).
    core::Linear(mix_, value_heads_[hd], {}, &head_part_);
    for (int k = 0; k < n; ++k) {
      const float mass = weight_sum_(k, hd);
      for (int j = 0; j < ch_per_head; ++j) {
        const int col = hd * ch_per_head + j;
        head_out_(k, col) = head_part_(k, j) + mass * value_proj_.bias[col];
      }
    }
  }
  core::Linear(head_out_, output_proj_.weight, output_proj_.bias, &result_);
  for (int ch = 0; ch < c; ++ch) {
    float* dst = features.channel_data(ch);
    for (int k = 0; k < n; ++k) dst[cells[k]] += result_(k, ch);
  }
  return OkStatus();
}

}  // namespace fadelink::model
