// Fusion of the ego BEV map with the maps received from collaborators (all already warped into
// the ego frame, C x H x W each).
//
// MaxFusion (the paper's "w/o FAF" ablation and the parameter-free default): the element-wise
// max over [F_ego, F_sh_1, ..., F_sh_N], exactly OpenCOOD/Where2Comm's MaxFusion
// (torch.max over the stacked agents). Cells a collaborator did not send are zeros after the
// scatter and take part in the max like any value, so there an ego value below zero becomes 0.
//
// Faf (Foreground Amplification Fusion, paper IV-D), with LN = LayerNorm over the channels at
// every cell (eps 1e-5), Proj = 1x1 conv, Conv = 3x3 conv with zero padding 1:
//   F_r     = proj_r(ln_r(max_j F_sh_j))                 M = max_j M_j
//   F_merge = conv(proj_cat(ln_cat([F_ego, F_r])))        (concat: ego channels first)
//   F_fused = F_ego + proj_out(F_merge * F_r * M)
// state_dict names (training/fadelead/reference.py, class Faf): ln_r, proj_r, ln_cat,
// proj_cat, conv, proj_out with ".weight" / ".bias" in PyTorch layouts.
//
// Sparse evaluation (Fuse): wherever M = 0 the gate zeroes the product, so F_fused = F_ego +
// proj_out.bias there. Only the active cells A = {M != 0} need F_merge; F_merge at a cell needs
// X = proj_cat(ln_cat([F_ego, F_r])) on its 3x3 neighbourhood, so X and F_r are computed on
// D = A dilated by one cell (clipped to the map; the conv's zero padding is zero X, not X of an
// empty cell). F_r at a cell of D is computed from the actual max of the shared maps; where
// every shared map is exactly zero (nothing received) it is the constant proj_r(ln_r(0)) =
// W_r beta_r + b_r, computed once. The result equals FuseDense within fp32 rounding for any
// inputs (no assumption that F_sh_j vanishes outside M_j, unless FafOptions says so).
// Cost: 2 C^2 |D| (proj_cat; C^2 for the cells of D where nothing was received, whose F_r half
// of proj_cat folds into precomputed vectors) + C^2 per received cell (proj_r) + 10 C^2 |A|
// (conv, proj_out)
// multiply-adds plus one pass writing F_ego + bias, against 13 C^2 H W dense.
// Inputs: dense shared maps + masks (every map is read at the cells of D), or the shared maps
// as sparse cells (sparse_map.h: the cells sent, or WarpAffineSparse's output), which reads
// only the listed C-vectors; both give the same result.
// Without weights the fusion is MaxFusion.
#pragma once

#include <cstdint>
#include <span>
#include <string_view>
#include <vector>

#include "fadelink/core/safetensors.h"
#include "fadelink/core/sparse_map.h"
#include "fadelink/core/status.h"
#include "fadelink/core/tensor.h"
#include "fadelink/model/weights.h"

namespace fadelink::model {

// `out` = max(ego, shared...) element-wise (resized). kShapeMismatch when a shared map's shape
// differs from the ego map's. With no shared maps out = ego.
Status MaxFusion(core::ConstTensorView ego, std::span<const core::ConstTensorView> shared,
                 core::Tensor* out);
// The same with sparse shared maps (sparse_map.h, already in the ego frame, e.g. from
// WarpAffineSparse): equal to MaxFusion of the scattered dense maps, so where any collaborator
// sent nothing its zero takes part. Reads the ego map once and each shared map's cells only.
// kShapeMismatch when a shared map's C, H or W differs from the ego map's. Per-thread scratch of
// H * W ints.
Status MaxFusion(core::ConstTensorView ego, std::span<const core::SparseMapView> shared,
                 core::Tensor* out);

// Where2comm's attention fusion (training/fadelead/model.py, attention_fusion): at every cell,
// with x_0 = F_ego and x_j = F_sh_j the C-vectors of the N + 1 agents,
//   out = sum_j softmax_j(x_0 . x_j / sqrt(C)) x_j
// (the ego's row of scaled dot-product self-attention over the agents, no projections). Cells a
// collaborator did not send are zeros and still take part (score 0). With no shared maps
// out = ego. kShapeMismatch when a shared map's shape differs from the ego map's.
Status AttentionFusion(core::ConstTensorView ego, std::span<const core::ConstTensorView> shared,
                       core::Tensor* out);

struct FafOptions {
  // The caller guarantees F_sh_j = 0 wherever M_j = 0 (true for maps scattered from the sent
  // cells, and for maps and masks warped by the same bilinear sampler). Fuse then reads map j
  // only where M_j != 0, about 3x fewer scattered loads from the dense neighbour maps; the
  // result is unchanged for inputs that satisfy the guarantee (and wrong for others).
  bool shared_zero_outside_mask = false;
};

class Faf {
 public:
  using Options = FafOptions;

  // C from proj_r; every other tensor is checked against it. kNotFound / kShapeMismatch naming
  // the tensor.
  static StatusOr<Faf> Load(const core::SafetensorsFile& file, std::string_view prefix = "",
                            FafOptions options = {});

  int channels() const { return proj_r_.out_channels(); }

  // Sparse evaluation (see above). `shared[j]` is C x H x W, `masks[j]` 1 x H x W (one per
  // shared map, the same H x W as ego). With no shared maps out = F_ego + proj_out.bias (M = 0
  // everywhere). kShapeMismatch on any shape disagreement, kInvalidArgument when the counts of
  // maps and masks differ. Keeps scratch: one Faf per thread; `out` must not alias an input.
  Status Fuse(core::ConstTensorView ego, std::span<const core::ConstTensorView> shared,
              std::span<const core::ConstTensorView> masks, core::Tensor* out);
  // The same sparse evaluation with the shared maps given as their cells (sparse_map.h, already
  // in the ego frame, e.g. from WarpAffineSparse; M_j = the view's mask, 1 where it has none, 0
  // off the listed cells; F_sh_j = 0 off them). Equal to Fuse / FuseDense of the scattered maps
  // and masks within fp32 rounding, but reads each shared map's cells only, not H x W x C
  // planes. kShapeMismatch when C, H or W disagree with the ego map or the weights.
  Status Fuse(core::ConstTensorView ego, std::span<const core::SparseMapView> shared,
              core::Tensor* out);
  // The same formula evaluated on every cell with the dense ops (reference and benchmark).
  Status FuseDense(core::ConstTensorView ego, std::span<const core::ConstTensorView> shared,
                   std::span<const core::ConstTensorView> masks, core::Tensor* out);

  // Cells evaluated by the last Fuse: |A| and |D|.
  int64_t last_active_cells() const { return active_.size(); }
  int64_t last_dependency_cells() const { return dep_.size(); }

 private:
  Status CheckInputs(core::ConstTensorView ego, std::span<const core::ConstTensorView> shared,
                     std::span<const core::ConstTensorView> masks) const;

  // M (in mask_) -> active_; D, slot_ (cell -> D column). False when nothing is active.
  bool ListActiveAndDependencies(int h, int w);
  // From gathered_ (max_j F_sh_j on D, channel-major) and received_: the output.
  void FuseGathered(core::ConstTensorView ego, core::Tensor* out);
  // FuseGathered's stages: out = F_ego + proj_out.bias and cat_ = [F_ego; F_r] on D; x_ =
  // proj_cat(ln_cat(cat_)) on D (the mostly-empty form skips the F_r half where nothing was
  // received); out += proj_out(conv(x_) * F_r * mask) at the active cells.
  void BuildCat(core::ConstTensorView ego, core::Tensor* out);
  void ProjectCat();
  void ProjectCatMostlyEmpty();
  void AddGatedMerge(int h, int w, core::Tensor* out);

  FafOptions options_;
  LayerNormWeights ln_r_, ln_cat_;
  core::ConvWeights proj_r_, proj_cat_, conv_, proj_out_;
  Eigen::VectorXf r_empty_;  // proj_r(ln_r(0)): F_r where nothing was received
  Eigen::VectorXf cat_empty_k_, cat_empty_g_, cat_empty_b_;  // proj_cat's F_r half there
  // Sparse scratch.
  core::Tensor mask_;
  std::vector<int32_t> active_, dep_, dep_nonzero_, slot_, tap_col_;
  std::vector<uint8_t> received_;
  std::vector<int32_t> covered_;
  std::vector<int32_t> listed_count_;  // sparse input: maps listing a cell (H * W, kept zero)
  core::RowMatrixXf cell_major_;       // sparse input: max_j F_sh_j on D, one row per cell
  std::vector<int32_t> empty_cols_;    // D columns where nothing was received
  core::RowMatrixXf split_in_, split_out_, split_empty_out_;
  Eigen::ArrayXf ln_mean_, ln_inv_std_;
  std::vector<std::vector<int32_t>> visit_;  // per map: the D columns where M_j != 0
  std::vector<float> start_;
  core::RowMatrixXf gathered_, normed_, projected_, cat_, x_, im2col_, merge_, gate_, delta_;
  core::Tensor lnbuf_;
  // Dense scratch.
  core::Tensor max_, ln_, fr_, cat_dense_, cat_ln_, cat_proj_, merge_dense_, gated_, out_proj_;
};

}  // namespace fadelink::model
