// GCC 12 reports a false -Wmaybe-uninitialized / -Wuninitialized inside its own AVX-512
// intrinsics when Eigen's packet math is inlined (as in ops.cc).
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#pragma GCC diagnostic ignored "-Wuninitialized"

#include "fadelink/model/fusion.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>
#include <vector>

#include "fadelink/core/ops.h"

namespace fadelink::model {
namespace {

using ArrayMap = Eigen::Map<Eigen::ArrayXf>;
using ConstArrayMap = Eigen::Map<const Eigen::ArrayXf>;

std::string ShapeText(const core::Shape3& s) {
  return std::to_string(s.c) + " x " + std::to_string(s.h) + " x " + std::to_string(s.w);
}

Status CheckShared(core::ConstTensorView ego, std::span<const core::ConstTensorView> shared) {
  for (size_t j = 0; j < shared.size(); ++j) {
    if (shared[j].shape() != ego.shape()) {
      return Status(StatusCode::kShapeMismatch, "shared map " + std::to_string(j) + " is " +
                                                    ShapeText(shared[j].shape()) +
                                                    ", the ego map " + ShapeText(ego.shape()));
    }
  }
  return OkStatus();
}

Status CheckSparseShared(core::ConstTensorView ego, std::span<const core::SparseMapView> shared) {
  for (size_t j = 0; j < shared.size(); ++j) {
    if (shared[j].shape() != ego.shape()) {
      return Status(StatusCode::kShapeMismatch, "shared sparse map " + std::to_string(j) + " is " +
                                                    ShapeText(shared[j].shape()) +
                                                    ", the ego map " + ShapeText(ego.shape()));
    }
  }
  return OkStatus();
}

// mask = max_j masks[j] over one H x W plane (zeros when there are none).
void MaxMask(std::span<const core::ConstTensorView> masks, core::Shape3 plane, core::Tensor* mask) {
  mask->Resize(plane);
  ArrayMap m(mask->data(), plane.cells());
  if (masks.empty()) {
    m.setZero();
    return;
  }
  m = ConstArrayMap(masks[0].data(), plane.cells());
  for (size_t j = 1; j < masks.size(); ++j) {
    m = m.max(ConstArrayMap(masks[j].data(), plane.cells()));
  }
}

}  // namespace

Status MaxFusion(core::ConstTensorView ego, std::span<const core::ConstTensorView> shared,
                 core::Tensor* out) {
  FADELINK_RETURN_IF_ERROR(CheckShared(ego, shared));
  out->Resize(ego.shape());
  ArrayMap y(out->data(), ego.size());
  y = ConstArrayMap(ego.data(), ego.size());
  for (const core::ConstTensorView& s : shared) y = y.max(ConstArrayMap(s.data(), s.size()));
  return OkStatus();
}

// Vectorised across cells: one pass per (agent, channel) row for the scores, a softmax over
// the agents per cell, one more pass per row for the weighted sum.
Status AttentionFusion(core::ConstTensorView ego, std::span<const core::ConstTensorView> shared,
                       core::Tensor* out) {
  FADELINK_RETURN_IF_ERROR(CheckShared(ego, shared));
  FADELINK_CHECK(out->data() != ego.data() || out->size() == 0, "AttentionFusion in place");
  const int c = ego.channels();
  const int64_t hw = ego.shape().cells();
  const int agents = static_cast<int>(shared.size()) + 1;
  out->Resize(ego.shape());
  thread_local std::vector<float> weights;  // [agents, hw]: scores, then softmax weights
  if (weights.size() < size_t(agents) * hw) weights.resize(size_t(agents) * hw);
  auto agent = [&](int j) { return j == 0 ? ego : shared[j - 1]; };
  const float scale = 1.0f / std::sqrt(static_cast<float>(c));
  for (int j = 0; j < agents; ++j) {
    ArrayMap score(weights.data() + j * hw, hw);
    score.setZero();
    for (int ch = 0; ch < c; ++ch) {
      score +=
          ConstArrayMap(ego.channel_data(ch), hw) * ConstArrayMap(agent(j).channel_data(ch), hw);
    }
    score *= scale;
  }
  thread_local Eigen::ArrayXf peak, total;
  peak = ConstArrayMap(weights.data(), hw);
  for (int j = 1; j < agents; ++j) peak = peak.max(ConstArrayMap(weights.data() + j * hw, hw));
  total.setZero(hw);
  for (int j = 0; j < agents; ++j) {
    ArrayMap w(weights.data() + j * hw, hw);
    w = (w - peak).exp();
    total += w;
  }
  total = total.inverse();
  for (int j = 0; j < agents; ++j) ArrayMap(weights.data() + j * hw, hw) *= total;
  for (int ch = 0; ch < c; ++ch) {
    ArrayMap dst(out->channel_data(ch), hw);
    dst = ConstArrayMap(weights.data(), hw) * ConstArrayMap(ego.channel_data(ch), hw);
    for (int j = 1; j < agents; ++j) {
      dst += ConstArrayMap(weights.data() + j * hw, hw) *
             ConstArrayMap(shared[j - 1].channel_data(ch), hw);
    }
  }
  return OkStatus();
}

Status MaxFusion(core::ConstTensorView ego, std::span<const core::SparseMapView> shared,
                 core::Tensor* out) {
  FADELINK_RETURN_IF_ERROR(CheckSparseShared(ego, shared));
  out->Resize(ego.shape());
  const int c = ego.channels();
  const int64_t hw = ego.shape().cells(), n = ego.size();
  ArrayMap y(out->data(), n);
  if (shared.empty()) {
    y = ConstArrayMap(ego.data(), n);
    return OkStatus();
  }
  // Some collaborator's zero takes part wherever not every one of them sent the cell; where all
  // did, the max starts from the ego value alone.
  y = ConstArrayMap(ego.data(), n).max(0.0f);
  thread_local std::vector<int32_t> coverage;
  if (coverage.size() < static_cast<size_t>(hw)) coverage.resize(hw, 0);
  for (const core::SparseMapView& s : shared) {
    for (int32_t cell : s.cells) ++coverage[cell];
  }
  const int32_t all = static_cast<int32_t>(shared.size());
  for (const core::SparseMapView& s : shared) {
    for (int32_t cell : s.cells) {
      if (coverage[cell] == all) {
        for (int ch = 0; ch < c; ++ch) out->data()[ch * hw + cell] = ego.data()[ch * hw + cell];
      }
    }
  }
  for (const core::SparseMapView& s : shared) {
    for (int64_t i = 0; i < s.size(); ++i) {
      const float* row = s.row(i);
      float* dst = out->data() + s.cells[i];
      for (int ch = 0; ch < c; ++ch) dst[ch * hw] = std::max(dst[ch * hw], row[ch]);
    }
  }
  for (const core::SparseMapView& s : shared) {
    for (int32_t cell : s.cells) coverage[cell] = 0;
  }
  return OkStatus();
}

StatusOr<Faf> Faf::Load(const core::SafetensorsFile& file, std::string_view prefix,
                        FafOptions options) {
  const std::string p(prefix);
  Faf faf;
  faf.options_ = options;
  FADELINK_ASSIGN_OR_RETURN(faf.proj_r_, LoadConv(file, p + "proj_r", 1));
  const int c = faf.proj_r_.out_channels();
  if (faf.proj_r_.in_channels() != c) {
    return Status(StatusCode::kShapeMismatch, "tensor '" + p + "proj_r.weight' is not C x C");
  }
  FADELINK_ASSIGN_OR_RETURN(faf.ln_r_, LoadLayerNorm(file, p + "ln_r", c));
  FADELINK_ASSIGN_OR_RETURN(faf.ln_cat_, LoadLayerNorm(file, p + "ln_cat", 2 * c));
  FADELINK_ASSIGN_OR_RETURN(faf.proj_cat_, LoadConv(file, p + "proj_cat", 1, c, 2 * c));
  FADELINK_ASSIGN_OR_RETURN(faf.conv_, LoadConv(file, p + "conv", 3, c, c));
  FADELINK_ASSIGN_OR_RETURN(faf.proj_out_, LoadConv(file, p + "proj_out", 1, c, c));
  // LN of an all-zero vector is exactly beta, so F_r of an empty cell is a constant.
  faf.r_empty_ = faf.proj_r_.weight * faf.ln_r_.beta + faf.proj_r_.bias;
  // proj_cat's F_r half applied to ln_cat of an empty cell's F_r = r_empty_ (see FuseGathered),
  // in double: K = W_r (gamma_r * r_empty), G = W_r gamma_r, B = W_r beta_r + proj_cat.bias.
  {
    const Eigen::MatrixXd w_r = faf.proj_cat_.weight.rightCols(c).cast<double>();
    const Eigen::VectorXd gamma_r = faf.ln_cat_.gamma.tail(c).cast<double>();
    const Eigen::VectorXd beta_r = faf.ln_cat_.beta.tail(c).cast<double>();
    faf.cat_empty_k_ = (w_r * gamma_r.cwiseProduct(faf.r_empty_.cast<double>())).cast<float>();
    faf.cat_empty_g_ = (w_r * gamma_r).cast<float>();
    faf.cat_empty_b_ = (w_r * beta_r + faf.proj_cat_.bias.cast<double>()).cast<float>();
  }
  return faf;
}

Status Faf::CheckInputs(core::ConstTensorView ego, std::span<const core::ConstTensorView> shared,
                        std::span<const core::ConstTensorView> masks) const {
  if (ego.channels() != channels()) {
    return Status(StatusCode::kShapeMismatch, "FAF expects " + std::to_string(channels()) +
                                                  " channels, the ego map has " +
                                                  std::to_string(ego.channels()));
  }
  FADELINK_RETURN_IF_ERROR(CheckShared(ego, shared));
  if (masks.size() != shared.size()) {
    return Status(StatusCode::kInvalidArgument, std::to_string(shared.size()) +
                                                    " shared maps but " +
                                                    std::to_string(masks.size()) + " masks");
  }
  const core::Shape3 plane{1, ego.height(), ego.width()};
  for (size_t j = 0; j < masks.size(); ++j) {
    if (masks[j].shape() != plane) {
      return Status(StatusCode::kShapeMismatch, "mask " + std::to_string(j) + " is " +
                                                    ShapeText(masks[j].shape()) + ", expected " +
                                                    ShapeText(plane));
    }
  }
  return OkStatus();
}

Status Faf::Fuse(core::ConstTensorView ego, std::span<const core::ConstTensorView> shared,
                 std::span<const core::ConstTensorView> masks, core::Tensor* out) {
  FADELINK_RETURN_IF_ERROR(CheckInputs(ego, shared, masks));
  const int c = channels(), h = ego.height(), w = ego.width();

  out->Resize(ego.shape());
  MaxMask(masks, {1, h, w}, &mask_);
  if (!ListActiveAndDependencies(h, w)) {  // the empty-cell value everywhere
    out->matrix() = ego.matrix().colwise() + proj_out_.bias;
    return OkStatus();
  }
  const int nd = static_cast<int>(dep_.size());

  // max_j F_sh_j on D, and which columns are not all zero (something was received).
  gathered_.resize(c, nd);
  received_.assign(nd, 0);
  if (options_.shared_zero_outside_mask) {
    // Map j is read only where M_j != 0; elsewhere it is zero by the caller's guarantee, so a
    // cell starts at 0 unless every map covers it.
    const size_t n_maps = shared.size();
    visit_.resize(n_maps);
    std::vector<int32_t>& covered = covered_;
    covered.assign(nd, 0);
    for (size_t j = 0; j < n_maps; ++j) {
      visit_[j].clear();
      const float* m = masks[j].data();
      for (int k = 0; k < nd; ++k) {
        if (m[dep_[k]] != 0.0f) {
          visit_[j].push_back(k);
          ++covered[k];
        }
      }
    }
    start_.resize(nd);
    for (int k = 0; k < nd; ++k) {
      start_[k] = static_cast<size_t>(covered[k]) == n_maps
                      ? -std::numeric_limits<float>::infinity()
                      : 0.0f;
    }
    for (int ch = 0; ch < c; ++ch) {
      float* row = gathered_.row(ch).data();
      std::copy(start_.begin(), start_.end(), row);
      for (size_t j = 0; j < n_maps; ++j) {
        const float* sj = shared[j].channel_data(ch);
        for (int32_t k : visit_[j]) row[k] = std::max(row[k], sj[dep_[k]]);
      }
    }
    for (int ch = 0; ch < c; ++ch) {
      const float* row = gathered_.row(ch).data();
      for (int k = 0; k < nd; ++k) received_[k] |= row[k] != 0.0f;
    }
  } else {
    for (int ch = 0; ch < c; ++ch) {
      float* row = gathered_.row(ch).data();
      const float* s0 = shared[0].channel_data(ch);
      for (int k = 0; k < nd; ++k) row[k] = s0[dep_[k]];
      for (size_t j = 1; j < shared.size(); ++j) {
        const float* sj = shared[j].channel_data(ch);
        for (int k = 0; k < nd; ++k) row[k] = std::max(row[k], sj[dep_[k]]);
      }
      for (int k = 0; k < nd; ++k) received_[k] |= row[k] != 0.0f;
    }
  }
  FuseGathered(ego, out);
  return OkStatus();
}

Status Faf::Fuse(core::ConstTensorView ego, std::span<const core::SparseMapView> shared,
                 core::Tensor* out) {
  if (ego.channels() != channels()) {
    return Status(StatusCode::kShapeMismatch, "FAF expects " + std::to_string(channels()) +
                                                  " channels, the ego map has " +
                                                  std::to_string(ego.channels()));
  }
  FADELINK_RETURN_IF_ERROR(CheckSparseShared(ego, shared));
  const int c = channels(), h = ego.height(), w = ego.width();
  const int64_t hw = ego.shape().cells();
  out->Resize(ego.shape());

  // M = max_j M_j with the unlisted cells' zeros, exactly as over the scattered mask planes:
  // listed_count_ counts the maps that list a cell (kept all zero between calls).
  mask_.Resize({1, h, w});
  mask_.SetZero();
  if (listed_count_.size() < static_cast<size_t>(hw)) listed_count_.resize(hw, 0);
  const int32_t n_maps = static_cast<int32_t>(shared.size());
  for (const core::SparseMapView& s : shared) {
    for (int64_t i = 0; i < s.size(); ++i) {
      const int32_t cell = s.cells[i];
      float& m = mask_.data()[cell];
      m = listed_count_[cell]++ == 0 ? s.mask_at(i) : std::max(m, s.mask_at(i));
    }
  }
  for (const core::SparseMapView& s : shared) {
    for (int32_t cell : s.cells) {
      if (listed_count_[cell] < n_maps) mask_.data()[cell] = std::max(mask_.data()[cell], 0.0f);
    }
  }
  const bool any_active = ListActiveAndDependencies(h, w);
  if (!any_active) {
    for (const core::SparseMapView& s : shared) {
      for (int32_t cell : s.cells) listed_count_[cell] = 0;
    }
    out->matrix() = ego.matrix().colwise() + proj_out_.bias;
    return OkStatus();
  }
  const int nd = static_cast<int>(dep_.size());

  // max_j F_sh_j on D, one contiguous C-vector per cell: it starts at 0 unless every map lists
  // the cell (then from the maps alone), and each map's rows that fall in D are max-ed in.
  cell_major_.resize(nd, c);
  for (int k = 0; k < nd; ++k) {
    const bool all = listed_count_[dep_[k]] == n_maps;
    cell_major_.row(k).setConstant(all ? -std::numeric_limits<float>::infinity() : 0.0f);
  }
  for (const core::SparseMapView& s : shared) {
    for (int64_t i = 0; i < s.size(); ++i) {
      const int32_t col = slot_[s.cells[i]];
      if (col < 0) continue;
      Eigen::Map<Eigen::ArrayXf> dst(cell_major_.row(col).data(), c);
      dst = dst.max(Eigen::Map<const Eigen::ArrayXf>(s.row(i), c));
    }
  }
  for (const core::SparseMapView& s : shared) {
    for (int32_t cell : s.cells) listed_count_[cell] = 0;
  }
  received_.resize(nd);
  for (int k = 0; k < nd; ++k) {
    received_[k] = (cell_major_.row(k).array() != 0.0f).any();
  }
  gathered_.resize(c, nd);
  gathered_ = cell_major_.transpose();
  FuseGathered(ego, out);
  return OkStatus();
}

bool Faf::ListActiveAndDependencies(int h, int w) {
  const int64_t hw = int64_t{h} * w;
  active_.clear();
  for (int64_t i = 0; i < hw; ++i) {
    if (mask_.data()[i] != 0.0f) active_.push_back(static_cast<int32_t>(i));
  }
  dep_.clear();
  if (active_.empty()) return false;

  // D = A dilated by the 3x3 conv, listed in flat order; slot_ maps a cell to its column.
  slot_.assign(hw, -1);
  for (int32_t a : active_) {
    const int y = a / w, x = a % w;
    for (int yy = std::max(0, y - 1); yy <= std::min(h - 1, y + 1); ++yy) {
      for (int xx = std::max(0, x - 1); xx <= std::min(w - 1, x + 1); ++xx) slot_[yy * w + xx] = 0;
    }
  }
  for (int64_t i = 0; i < hw; ++i) {
    if (slot_[i] == 0) {
      slot_[i] = static_cast<int32_t>(dep_.size());
      dep_.push_back(static_cast<int32_t>(i));
    }
  }
  return true;
}

// Scratch matrices are channel-major (one row per channel, one column per cell), as the ops'
// LayerNorm and 1x1 conv read a C x 1 x n view; every loop below runs along a row.
void Faf::FuseGathered(core::ConstTensorView ego, core::Tensor* out) {
  dep_nonzero_.clear();
  for (int k = 0; k < static_cast<int>(dep_.size()); ++k) {
    if (received_[k]) dep_nonzero_.push_back(k);
  }
  BuildCat(ego, out);
  ProjectCat();
  AddGatedMerge(ego.height(), ego.width(), out);
}

void Faf::BuildCat(core::ConstTensorView ego, core::Tensor* out) {
  const int c = channels();
  const int64_t hw = ego.shape().cells();
  const int nd = static_cast<int>(dep_.size());
  const int nz = static_cast<int>(dep_nonzero_.size());
  // One streaming pass over F_ego: the empty-cell value F_ego + proj_out.bias everywhere, and
  // cat_ = [F_ego; F_r] on D gathered while the channel row is in cache (F_r = r_empty_ where
  // nothing was received).
  cat_.resize(2 * c, nd);
  for (int ch = 0; ch < c; ++ch) {
    const float* src = ego.channel_data(ch);
    float* row_out = out->channel_data(ch);
    const float bias = proj_out_.bias[ch];
    for (int64_t i = 0; i < hw; ++i) row_out[i] = src[i] + bias;
    float* dst = cat_.row(ch).data();
    for (int k = 0; k < nd; ++k) dst[k] = src[dep_[k]];
    cat_.row(c + ch).setConstant(r_empty_[ch]);
  }
  if (nz > 0) {
    normed_.resize(c, nz);
    for (int ch = 0; ch < c; ++ch) {
      const float* src = gathered_.row(ch).data();
      float* dst = normed_.row(ch).data();
      for (int i = 0; i < nz; ++i) dst[i] = src[dep_nonzero_[i]];
    }
    core::LayerNormChannels(core::ConstTensorView(normed_.data(), {c, 1, nz}), ln_r_.gamma,
                            ln_r_.beta, ln_r_.eps, &lnbuf_);
    core::MatMul(proj_r_.weight, lnbuf_.matrix(), &projected_);
    for (int ch = 0; ch < c; ++ch) {
      const float* src = projected_.row(ch).data();
      const float bias = proj_r_.bias[ch];
      float* dst = cat_.row(c + ch).data();
      for (int i = 0; i < nz; ++i) dst[dep_nonzero_[i]] = src[i] + bias;
    }
  }
}

void Faf::ProjectCat() {
  const int c = channels();
  const int nd = static_cast<int>(dep_.size());
  const int nz = static_cast<int>(dep_nonzero_.size());
  core::LayerNormChannels(core::ConstTensorView(cat_.data(), {2 * c, 1, nd}), ln_cat_.gamma,
                          ln_cat_.beta, ln_cat_.eps, &lnbuf_, &ln_mean_, &ln_inv_std_);
  x_.resize(c, nd);
  if (nz * 4 >= nd * 3) {  // mostly received: one GEMM over all of D
    core::MatMul(proj_cat_.weight, lnbuf_.matrix(), &x_);
    x_.colwise() += proj_cat_.bias;
  } else {
    ProjectCatMostlyEmpty();
  }
}

void Faf::ProjectCatMostlyEmpty() {
  const int c = channels();
  const int nd = static_cast<int>(dep_.size());
  const int nz = static_cast<int>(dep_nonzero_.size());
  // Where nothing was received F_r is the constant r_empty_, so the F_r half of ln_cat's
  // output is gamma_r (r_empty_ - mu) s + beta_r with the column's mean mu and 1/std s, and its
  // product with proj_cat's right half is s (K - mu G) + W_r beta_r (precomputed at load):
  // those columns need only the C x C ego half of the GEMM.
  empty_cols_.clear();
  for (int k = 0; k < nd; ++k) {
    if (!received_[k]) empty_cols_.push_back(k);
  }
  const int ne = static_cast<int>(empty_cols_.size());
  const core::MatrixMap ln = lnbuf_.matrix();
  split_in_.resize(2 * c, std::max(nz, ne));
  for (int r = 0; r < 2 * c; ++r) {  // received columns, both halves
    const float* src = ln.row(r).data();
    float* dst = split_in_.row(r).data();
    for (int i = 0; i < nz; ++i) dst[i] = src[dep_nonzero_[i]];
  }
  core::MatMul(proj_cat_.weight, split_in_.leftCols(nz), &split_out_);
  for (int ch = 0; ch < c; ++ch) {
    const float* src = split_out_.row(ch).data();
    float* dst = x_.row(ch).data();
    const float bias = proj_cat_.bias[ch];
    for (int i = 0; i < nz; ++i) dst[dep_nonzero_[i]] = src[i] + bias;
  }
  for (int r = 0; r < c; ++r) {  // empty columns, ego half
    const float* src = ln.row(r).data();
    float* dst = split_in_.row(r).data();
    for (int i = 0; i < ne; ++i) dst[i] = src[empty_cols_[i]];
  }
  // Its own output: one matrix resized between two sizes would reallocate every frame.
  core::MatMul(proj_cat_.weight.leftCols(c), split_in_.topLeftCorner(c, ne), &split_empty_out_);
  for (int ch = 0; ch < c; ++ch) {
    const float* src = split_empty_out_.row(ch).data();
    float* dst = x_.row(ch).data();
    const float k_ch = cat_empty_k_[ch], g_ch = cat_empty_g_[ch], b_ch = cat_empty_b_[ch];
    for (int i = 0; i < ne; ++i) {
      const int col = empty_cols_[i];
      dst[col] = src[i] + ln_inv_std_[col] * (k_ch - ln_mean_[col] * g_ch) + b_ch;
    }
  }
}

void Faf::AddGatedMerge(int h, int w, core::Tensor* out) {
  const int c = channels();
  const int na = static_cast<int>(active_.size());
  // 3x3 conv at the active cells: im2col rows ordered (c_in, ky, kx) as PyTorch's weight; the
  // tap -> column table (-1: outside the map, the conv's zero padding) is shared by all channels.
  tap_col_.resize(9 * size_t(na));
  for (int i = 0; i < na; ++i) {
    const int y = active_[i] / w, x = active_[i] % w;
    for (int t = 0; t < 9; ++t) {
      const int yy = y + t / 3 - 1, xx = x + t % 3 - 1;
      const bool inside = yy >= 0 && yy < h && xx >= 0 && xx < w;
      tap_col_[size_t(t) * na + i] = inside ? slot_[yy * w + xx] : -1;
    }
  }
  im2col_.resize(9 * c, na);
  for (int ch = 0; ch < c; ++ch) {
    const float* src = x_.row(ch).data();
    for (int t = 0; t < 9; ++t) {
      float* dst = im2col_.row(ch * 9 + t).data();
      const int32_t* col = tap_col_.data() + size_t(t) * na;
      for (int i = 0; i < na; ++i) dst[i] = col[i] >= 0 ? src[col[i]] : 0.0f;
    }
  }
  core::MatMul(conv_.weight, im2col_, &merge_);
  gate_.resize(c, na);
  for (int ch = 0; ch < c; ++ch) {
    const float* m = merge_.row(ch).data();
    const float* fr = cat_.row(c + ch).data();
    const float bias = conv_.bias[ch];
    float* g = gate_.row(ch).data();
    for (int i = 0; i < na; ++i) {
      g[i] = (m[i] + bias) * fr[slot_[active_[i]]] * mask_.data()[active_[i]];
    }
  }
  core::MatMul(proj_out_.weight, gate_, &delta_);
  for (int ch = 0; ch < c; ++ch) {
    float* dst = out->channel_data(ch);
    const float* src = delta_.row(ch).data();
    for (int i = 0; i < na; ++i) dst[active_[i]] += src[i];
  }
}

Status Faf::FuseDense(core::ConstTensorView ego, std::span<const core::ConstTensorView> shared,
                      std::span<const core::ConstTensorView> masks, core::Tensor* out) {
  FADELINK_RETURN_IF_ERROR(CheckInputs(ego, shared, masks));
  const int c = channels(), h = ego.height(), w = ego.width();
  const int64_t n = ego.size();
  max_.Resize(ego.shape());
  ArrayMap m(max_.data(), n);
  if (shared.empty()) {
    m.setZero();
  } else {
    m = ConstArrayMap(shared[0].data(), n);
    for (size_t j = 1; j < shared.size(); ++j) m = m.max(ConstArrayMap(shared[j].data(), n));
  }
  core::LayerNormChannels(max_, ln_r_.gamma, ln_r_.beta, ln_r_.eps, &ln_);
  core::Conv1x1(ln_, proj_r_, &fr_);
  MaxMask(masks, {1, h, w}, &mask_);
  cat_dense_.Resize({2 * c, h, w});
  std::copy(ego.data(), ego.data() + n, cat_dense_.data());
  std::copy(fr_.data(), fr_.data() + n, cat_dense_.data() + n);
  core::LayerNormChannels(cat_dense_, ln_cat_.gamma, ln_cat_.beta, ln_cat_.eps, &cat_ln_);
  core::Conv1x1(cat_ln_, proj_cat_, &cat_proj_);
  core::Conv3x3(cat_proj_, conv_, 1, &merge_dense_);
  gated_.Resize(ego.shape());
  gated_.matrix() = merge_dense_.matrix().cwiseProduct(fr_.matrix());
  gated_.matrix().array().rowwise() *= ConstArrayMap(mask_.data(), ego.shape().cells()).transpose();
  core::Conv1x1(gated_, proj_out_, &out_proj_);
  out->Resize(ego.shape());
  out->matrix() = ego.matrix() + out_proj_.matrix();
  return OkStatus();
}

}  // namespace fadelink::model
