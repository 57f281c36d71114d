// Foreground Context Attention (FadeLead paper IV-B): single-scale multi-head deformable
// attention (Deformable-DETR's MSDeformAttn) with queries at the selected foreground cells and
// values over the whole BEV map, added back into the map at those cells.
//
// Definition (identical in training/fadelead/reference.py, class Fca). For each query cell
// k at column x_k, row y_k of a C x H x W map F, with heads Hd, points P, Ch = C / Hd:
//   q_k        = F[:, y_k, x_k]                        (no positional embedding)
//   o_khp      = sampling_offsets(q_k)[(h P + p) 2 + {0, 1}]   offsets in cells (x, y)
//   a_kh·      = softmax_p(attention_weights(q_k)[h P + p])
//   s_khp      = (x_k + o_khp.x, y_k + o_khp.y)         = reference point (cell centre) plus
//                offset, in grid_sample's align_corners=False pixel frame
//   V          = value_proj(F) (per cell), head h owns channels [h Ch, (h + 1) Ch)
//   out_kh     = sum_p a_khp * bilinear(V_h, s_khp)    zero outside the map
//   F[:, y_k, x_k] += output_proj(concat_h out_kh)
// All queries read the unmodified F. value_proj is linear, so it is applied after sampling:
// bilinear(V_h, s) = W_h bilinear(F, s) + b_h * (sum of the in-map bilinear weights at s) —
// the bias is weighted by the part of the taps that did not fall into the zero padding.
// Cost per query: Hd * P bilinear samples of C channels plus 2 C^2 + 3 Hd P C multiply-adds.
//
// state_dict names (nn.Linear): value_proj, sampling_offsets, attention_weights, output_proj
// (".weight" [out, in], ".bias" [out]). C comes from the shapes, heads from Options (the shapes
// hold only heads * points), points = attention_weights rows / heads.
// Without weights FCA is off: the features are sent unchanged (the paper's "w/o FCA" row).
#pragma once

#include <cstdint>
#include <span>
#include <string_view>
#include <vector>

#include "fadelink/core/safetensors.h"
#include "fadelink/core/status.h"
#include "fadelink/core/tensor.h"
#include "fadelink/model/weights.h"

namespace fadelink::model {

struct FcaOptions {
  int heads = 8;
};

class Fca {
 public:
  using Options = FcaOptions;

  // kNotFound / kShapeMismatch naming the tensor; kInvalidArgument when heads does not divide
  // C or heads * points.
  static StatusOr<Fca> Load(const core::SafetensorsFile& file, std::string_view prefix = "",
                            Options options = {});

  int channels() const { return value_proj_.out_channels(); }
  int heads() const { return heads_; }
  int points() const { return points_; }

  // Adds the attention output into `features` at `cells` (flat y * W + x). Errors:
  // kShapeMismatch when C differs from the weights', kOutOfRange for a cell outside the map,
  // kInvalidArgument for a repeated cell. Keeps scratch: one Fca per thread.
  Status Apply(std::span<const int32_t> cells, core::TensorView features);

 private:
  core::ConvWeights value_proj_, sampling_offsets_, attention_weights_, output_proj_;
  std::vector<core::RowMatrixXf> value_heads_;  // value_proj's rows of each head, set by Load
  int heads_ = 0;
  int points_ = 0;
  // Scratch, reused across calls.
  core::RowMatrixXf queries_, offsets_, attention_, mix_, head_part_, head_out_, result_;
  Eigen::MatrixXf weight_sum_;  // [n, heads]
  std::vector<float> sample_;
  std::vector<uint8_t> seen_;
};

}  // namespace fadelink::model
