#include "selection.h"

#include <algorithm>
#include <bit>
#include <charconv>
#include <cmath>
#include <numeric>
#include <string>

#include "fadelink/core/ops.h"

namespace fadelink::codec::internal {
namespace {

bool Empty(core::ConstTensorView v) { return v.data() == nullptr || v.size() == 0; }

Status CheckPlane(core::ConstTensorView plane, const char* name, int h, int w) {
  if (plane.channels() != 1 || plane.height() != h || plane.width() != w)
    return Status(StatusCode::kShapeMismatch,
                  std::string(name) + " is " + std::to_string(plane.channels()) + " x " +
                      std::to_string(plane.height()) + " x " + std::to_string(plane.width()) +
                      ", expected 1 x " + std::to_string(h) + " x " + std::to_string(w));
  const float* p = plane.data();
  const int64_t n = plane.size();
  for (int64_t i = 0; i < n; ++i)
    if (!std::isfinite(p[i]))
      return Status(StatusCode::kInvalidArgument,
                    std::string(name) + " is not finite at cell " + std::to_string(i));
  return OkStatus();
}

Status Needs(Policy policy, const char* what) {
  return Status(StatusCode::kInvalidArgument,
                "policy " + std::string(PolicyName(policy)) + " needs " + what);
}

// Float order as unsigned order (-0 folded into +0 by the caller).
inline uint32_t Ordered(float f) {
  const uint32_t b = std::bit_cast<uint32_t>(f);
  return (b & 0x80000000u) ? ~b : (b | 0x80000000u);
}
// Ascending keys = descending score, then ascending cell.
inline uint64_t Key(float score, int32_t cell) {
  return (static_cast<uint64_t>(~Ordered(score + 0.0f)) << 32) | static_cast<uint32_t>(cell);
}

void KeepBest(std::vector<uint64_t>* keys, int64_t cap, std::vector<int32_t>* ranking) {
  if (static_cast<int64_t>(keys->size()) > cap) {
    std::nth_element(keys->begin(), keys->begin() + cap, keys->end());
    keys->resize(static_cast<size_t>(cap));
  }
  std::sort(keys->begin(), keys->end());
  for (uint64_t key : *keys) ranking->push_back(static_cast<int32_t>(key & 0xffffffffu));
}

// Copies the C features of `cells` into the first n rows of *out ([rows, C], rows >= n, the
// rest zero), each scaled to unit L2 norm (zero rows stay zero: their cosine to anything is 0).
// A fixed row count keeps Eigen from reallocating per message.
void GatherNormalised(core::ConstTensorView f, const int32_t* cells, int64_t n, int64_t rows,
                      core::RowMatrixXf* out) {
  const int channels = f.channels();
  const int64_t hw = f.shape().cells();
  out->resize(rows, channels);
  for (int c = 0; c < channels; ++c) {
    const float* plane = f.data() + c * hw;
    for (int64_t i = 0; i < n; ++i) (*out)(i, c) = plane[cells[i]];
  }
  out->bottomRows(rows - n).setZero();
  for (int64_t i = 0; i < n; ++i) {
    const float norm = out->row(i).norm();
    if (norm > 0.0f) out->row(i) /= norm;
  }
}

}  // namespace

Status ValidateInput(const EncoderOptions& options, const EncodeInput& input, core::Tensor* scratch,
                     core::ConstTensorView* confidence) {
  const core::ConstTensorView& f = input.features;
  if (Empty(f) || f.channels() <= 0 || f.height() <= 0 || f.width() <= 0)
    return Status(StatusCode::kInvalidArgument,
                  "empty feature map (" + std::to_string(f.channels()) + " x " +
                      std::to_string(f.height()) + " x " + std::to_string(f.width()) + ")");
  if (f.channels() > 65535 || f.height() > 65535 || f.width() > 65535)
    return Status(StatusCode::kOutOfRange, "feature map dimension exceeds 65535");
  const int h = f.height(), w = f.width();
  const Policy policy = options.policy;
  const bool needs_conf = policy != Policy::kNone && policy != Policy::kDense;
  *confidence = input.confidence;
  if (!Empty(input.confidence)) {
    FADELINK_RETURN_IF_ERROR(CheckPlane(input.confidence, "confidence", h, w));
  } else if (needs_conf) {
    if (!options.confidence_fn) return Needs(policy, "a confidence map (or confidence_fn)");
    FADELINK_RETURN_IF_ERROR(options.confidence_fn(f, scratch));
    *confidence = scratch->view();
    FADELINK_RETURN_IF_ERROR(CheckPlane(*confidence, "computed confidence", h, w));
  }
  if (!Empty(input.density)) {
    FADELINK_RETURN_IF_ERROR(CheckPlane(input.density, "density", h, w));
  } else if (policy == Policy::kFadeLead || policy == Policy::kCbp) {
    return Needs(policy, "a density map");
  }
  if (!Empty(input.receiver_confidence))
    FADELINK_RETURN_IF_ERROR(CheckPlane(input.receiver_confidence, "receiver confidence", h, w));
  if (!Empty(input.receiver_density)) {
    FADELINK_RETURN_IF_ERROR(CheckPlane(input.receiver_density, "receiver density", h, w));
  } else if (policy == Policy::kCosdh) {
    return Needs(policy, "the receiver's density map");
  }
  return OkStatus();
}

void Selector::RankByScore(const float* score, const uint8_t* eligible, int64_t cells,
                           std::optional<float> threshold, int64_t cap,
                           std::vector<int32_t>* ranking) {
  keys_.clear();
  keys_.reserve(static_cast<size_t>(cells));
  const float t = threshold.value_or(-std::numeric_limits<float>::infinity());
  for (int64_t i = 0; i < cells; ++i) {
    if (eligible != nullptr && eligible[i] == 0) continue;
    if (threshold && !(score[i] > t)) continue;
    keys_.push_back(Key(score[i], static_cast<int32_t>(i)));
  }
  KeepBest(&keys_, cap, ranking);
}

Status Selector::Run(const EncoderOptions& options, const EncodeInput& input, Selection* out) {
  core::ConstTensorView conf;
  FADELINK_RETURN_IF_ERROR(ValidateInput(options, input, &confidence_, &conf));
  const int h = input.features.height(), w = input.features.width();
  const int64_t cells = int64_t{h} * w;
  const int64_t cap = CellsForRatio(options.ratio, cells);
  out->ranking.clear();
  out->ranking.reserve(static_cast<size_t>(cells));
  switch (options.policy) {
    case Policy::kNone:
      break;
    case Policy::kDense:
      out->ranking.resize(static_cast<size_t>(cells));
      std::iota(out->ranking.begin(), out->ranking.end(), 0);
      break;
    case Policy::kTopK:
      RankByScore(conf.data(), nullptr, cells, options.threshold, cap, &out->ranking);
      break;
    case Policy::kThreshold:
      RankByScore(conf.data(), nullptr, cells, options.threshold.value_or(0.5f), cap,
                  &out->ranking);
      break;
    case Policy::kWhere2comm: {
      core::GaussianSmooth(conf, options.smooth_kernel, options.smooth_sigma, &smoothed_);
      const float* score = smoothed_.data();
      if (!Empty(input.receiver_confidence)) {
        // CORE's request map: what the receiver is unsure of, weighted by what we see.
        score_.resize(static_cast<size_t>(cells));
        const float* rc = input.receiver_confidence.data();
        for (int64_t i = 0; i < cells; ++i) score_[i] = (1.0f - rc[i]) * smoothed_.data()[i];
        score = score_.data();
      }
      RankByScore(score, nullptr, cells, options.threshold, cap, &out->ranking);
      break;
    }
    case Policy::kCosdh: {
      core::GaussianSmooth(conf, options.smooth_kernel, options.smooth_sigma, &smoothed_);
      eligible_.resize(static_cast<size_t>(cells));
      const float* rd = input.receiver_density.data();
      for (int64_t i = 0; i < cells; ++i) eligible_[i] = rd[i] < options.cosdh_demand_points;
      RankByScore(smoothed_.data(), eligible_.data(), cells, options.threshold, cap, &out->ranking);
      break;
    }
    case Policy::kFadeLead:
    case Policy::kCbp:
      core::RefineConfidence(conf, input.density, &refined_);
      RankByScore(refined_.data(), nullptr, cells, options.threshold, cap, &out->ranking);
      break;
  }
  out->selected = static_cast<int64_t>(out->ranking.size());
  if (options.policy == Policy::kCbp) MineBackground(options, input, conf, out);
  return OkStatus();
}

void Selector::MineBackground(const EncoderOptions& options, const EncodeInput& input,
                              core::ConstTensorView confidence, Selection* out) {
  const core::ConstTensorView& f = input.features;
  const int64_t cells = f.shape().cells();
  eligible_.assign(static_cast<size_t>(cells), 1);  // 1 = background
  for (int32_t c : out->ranking) eligible_[c] = 0;
  // Anchors: confident background, ranked by (1 - C) * D.
  score_.resize(static_cast<size_t>(cells));
  const float* conf = confidence.data();
  const float* dens = input.density.data();
  for (int64_t i = 0; i < cells; ++i) score_[i] = (1.0f - conf[i]) * dens[i];
  const int64_t k_a = CellsForRatio(options.cbp.r, cells);
  anchors_.clear();
  RankByScore(score_.data(), eligible_.data(), cells, std::nullopt, k_a, &anchors_);
  for (int32_t c : anchors_) eligible_[c] = 0;
  pool_.clear();
  for (int64_t i = 0; i < cells; ++i)
    if (eligible_[i]) pool_.push_back(static_cast<int32_t>(i));
  if (anchors_.empty() || pool_.empty()) return;
  // Similarity of a pool cell = max cosine over the anchors, in blocks to bound scratch.
  const int64_t n_anchors = static_cast<int64_t>(anchors_.size());
  GatherNormalised(f, anchors_.data(), n_anchors, n_anchors, &anchor_features_);
  similarity_.resize(pool_.size());
  constexpr int64_t kBlock = 512;
  const int64_t n_pool = static_cast<int64_t>(pool_.size());
  for (int64_t b = 0; b < n_pool; b += kBlock) {
    const int64_t m = std::min(kBlock, n_pool - b);
    GatherNormalised(f, pool_.data() + b, m, kBlock, &pool_block_);
    cosine_.noalias() = pool_block_ * anchor_features_.transpose();
    for (int64_t i = 0; i < m; ++i) similarity_[b + i] = cosine_.row(i).maxCoeff();
  }
  keys_.clear();
  for (int64_t i = 0; i < n_pool; ++i) keys_.push_back(Key(similarity_[i], pool_[i]));
  const int64_t k_tau = std::min(CellsForRatio(options.cbp.tau, cells), n_pool);
  const bool budget = options.cbp.budget_mode && options.byte_budget > 0;
  KeepBest(&keys_, budget ? n_pool : k_tau, &out->ranking);
  out->selected += budget ? n_pool : k_tau;
}

}  // namespace fadelink::codec::internal

namespace fadelink::codec {

// GCC / Clang's 128-bit integer; __extension__ keeps -Wpedantic quiet.
__extension__ using U128 = unsigned __int128;

int64_t CellsForRatio(float ratio, int64_t cells) {
  if (!(ratio > 0.0f) || cells <= 0) return 0;
  if (ratio >= 1.0f) return cells;
  // Shortest round-trip decimal: digits m and exponent e with ratio = m.ddd * 10^e, e < 0 here.
  char buf[32];
  const auto end = std::to_chars(buf, buf + sizeof buf, ratio, std::chars_format::scientific).ptr;
  U128 mantissa = 0;
  int fraction_digits = -1;  // digits after the first one
  const char* p = buf;
  for (; p != end && *p != 'e'; ++p) {
    if (*p == '.') continue;
    mantissa = mantissa * 10 + static_cast<unsigned>(*p - '0');
    ++fraction_digits;
  }
  int exponent = 0;
  std::from_chars(p + 1, end, exponent);
  // ratio = mantissa / 10^shift, shift = fraction_digits - exponent >= 1.
  const int shift = fraction_digits - exponent;
  // mantissa < 10^9 and cells < 2^63, so the product stays below 10^28 < 10^38.
  if (shift > 38) return 0;
  U128 denominator = 1;
  for (int i = 0; i < shift; ++i) denominator *= 10;
  const U128 k = mantissa * static_cast<U128>(cells) / denominator;
  return static_cast<int64_t>(std::min<U128>(k, static_cast<U128>(cells)));
}

}  // namespace fadelink::codec
