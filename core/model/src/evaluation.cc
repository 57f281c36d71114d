#include "fadelink/model/evaluation.h"

#include <algorithm>
#include <cmath>
#include <numeric>
#include <string>

namespace fadelink::model {

const char* ApSortName(ApSort sort) { return sort == ApSort::kFrame ? "frame" : "global"; }

StatusOr<ApSort> ParseApSort(std::string_view name) {
  if (name == "global") return ApSort::kGlobal;
  if (name == "frame") return ApSort::kFrame;
  return Status(StatusCode::kInvalidArgument,
                "AP sort must be global or frame, not '" + std::string(name) + "'");
}

bool EvalRange::Contains(const core::Box3d& box) const {
  for (const auto& c : core::BevCorners(box)) {
    if (!(c[0] >= x_min && c[0] <= x_max && c[1] >= y_min && c[1] <= y_max)) return false;
  }
  return true;
}

namespace {

// voc_ap over the pooled TP flags in the order `tp_at(k)`, k < n, visits them.
template <typename TpAt>
double VocAp(size_t n, int64_t gt_count, TpAt tp_at) {
  // mrec / mpre with the sentinels of voc_ap: [0, rec..., 1] and [0, prec..., 0].
  std::vector<double> mrec{0.0}, mpre{0.0};
  int64_t tp = 0, fp = 0;
  for (size_t k = 0; k < n; ++k) {
    if (tp_at(k))
      ++tp;
    else
      ++fp;
    mrec.push_back(static_cast<double>(tp) / static_cast<double>(gt_count));
    mpre.push_back(static_cast<double>(tp) / static_cast<double>(fp + tp));
  }
  mrec.push_back(1.0);
  mpre.push_back(0.0);
  for (size_t k = mpre.size() - 1; k-- > 0;) mpre[k] = std::max(mpre[k], mpre[k + 1]);
  double ap = 0.0;
  for (size_t k = 1; k < mrec.size(); ++k) {
    if (mrec[k] != mrec[k - 1]) ap += (mrec[k] - mrec[k - 1]) * mpre[k];
  }
  return ap;
}

}  // namespace

ApEvaluator::ApEvaluator(std::vector<double> iou_thresholds, int score_bins, ApSort sort)
    : thresholds_(std::move(iou_thresholds)),
      score_bins_(sort == ApSort::kFrame ? 0 : score_bins),
      sort_(sort),
      marked_matched_(thresholds_.size(), 0) {
  FADELINK_CHECK(score_bins >= 0, "score bins must be >= 0");
  if (sort_ == ApSort::kFrame) {
    frame_true_pos_.resize(thresholds_.size());
  } else if (score_bins_ == 0) {
    true_pos_.resize(thresholds_.size());
  } else {
    // Zero-filled now: the evaluator's resident memory does not change during the run.
    bin_count_.assign(static_cast<size_t>(score_bins_), 0);
    bin_true_pos_.assign(thresholds_.size(),
                         std::vector<uint32_t>(static_cast<size_t>(score_bins_), 0));
  }
}

void ApEvaluator::Reset() {
  scores_.clear();
  for (auto& tp : true_pos_) tp.clear();
  for (auto& tp : frame_true_pos_) tp.clear();
  std::fill(bin_count_.begin(), bin_count_.end(), 0);
  for (auto& tp : bin_true_pos_) std::fill(tp.begin(), tp.end(), 0);
  gt_count_ = 0;
  detection_count_ = 0;
  marked_count_ = 0;
  std::fill(marked_matched_.begin(), marked_matched_.end(), 0);
}

void ApEvaluator::AddFrame(std::span<const core::Box3d> detections,
                           std::span<const core::Box3d> ground_truth,
                           std::span<const uint8_t> marked) {
  FADELINK_CHECK(marked.empty() || marked.size() == ground_truth.size(),
                 "marked must be empty or have one flag per ground-truth box");
  if (!range_) return AddFiltered(detections, ground_truth, marked);
  std::vector<core::Box3d> det, gt;
  std::vector<uint8_t> mk;
  for (const auto& d : detections) {
    if (range_->Contains(d)) det.push_back(d);
  }
  for (size_t k = 0; k < ground_truth.size(); ++k) {
    if (!range_->Contains(ground_truth[k])) continue;
    gt.push_back(ground_truth[k]);
    if (!marked.empty()) mk.push_back(marked[k]);
  }
  AddFiltered(det, gt, mk);
}

void ApEvaluator::AddFiltered(std::span<const core::Box3d> detections,
                              std::span<const core::Box3d> ground_truth,
                              std::span<const uint8_t> marked) {
  gt_count_ += static_cast<int64_t>(ground_truth.size());
  for (uint8_t m : marked) marked_count_ += m ? 1 : 0;
  std::vector<int> order(detections.size());
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(),
                   [&](int i, int j) { return detections[i].score > detections[j].score; });
  // IoUs do not depend on the threshold: compute the det x GT table once.
  const size_t g = ground_truth.size();
  std::vector<double> iou(order.size() * g);
  for (size_t r = 0; r < order.size(); ++r) {
    for (size_t k = 0; k < g; ++k) {
      iou[r * g + k] = core::RotatedBevIou(detections[order[r]], ground_truth[k]);
    }
  }
  std::vector<size_t> bins;
  if (score_bins_ > 0) {
    for (int i : order) {
      const double b = std::floor(static_cast<double>(detections[i].score) * score_bins_);
      bins.push_back(static_cast<size_t>(std::clamp(b, 0.0, static_cast<double>(score_bins_ - 1))));
      ++bin_count_[bins.back()];
    }
  }
  for (size_t t = 0; t < thresholds_.size(); ++t) {
    std::vector<uint8_t> taken(g, 0);
    for (size_t r = 0; r < order.size(); ++r) {
      // Best remaining GT, first on ties (the reference pops matched GTs from its list, which
      // keeps the remaining ones in their original order).
      int best = -1;
      for (size_t k = 0; k < g; ++k) {
        if (!taken[k] && (best < 0 || iou[r * g + k] > iou[r * g + best])) best = int(k);
      }
      const bool tp = best >= 0 && !(iou[r * g + best] < thresholds_[t]);
      if (tp) {
        taken[best] = 1;
        if (!marked.empty() && marked[best]) ++marked_matched_[t];
      }
      if (sort_ == ApSort::kFrame)
        frame_true_pos_[t].push_back(tp);
      else if (score_bins_ > 0)
        bin_true_pos_[t][bins[r]] += tp ? 1 : 0;
      else
        true_pos_[t].push_back(tp ? 1 : 0);
    }
  }
  if (sort_ == ApSort::kGlobal && score_bins_ == 0) {
    for (int i : order) scores_.push_back(detections[i].score);
  }
  detection_count_ += static_cast<int64_t>(order.size());
}

double ApEvaluator::BinnedAveragePrecision(size_t i) const {
  // VOC AP = sum over recall steps of step * (precision made monotone from the right). From
  // the lowest bin up, the curve is walked from its end: the bins at and above b hold
  // tp_above TPs of n_above detections, and a bin's step is tp_b / #GT.
  const std::vector<uint32_t>& tp = bin_true_pos_[i];
  int64_t tp_above = 0, n_above = 0;
  for (size_t b = 0; b < bin_count_.size(); ++b) tp_above += tp[b], n_above += bin_count_[b];
  double ap = 0.0, best_precision = 0.0;
  for (size_t b = 0; b < bin_count_.size(); ++b) {
    if (bin_count_[b] == 0) continue;
    best_precision =
        std::max(best_precision, static_cast<double>(tp_above) / static_cast<double>(n_above));
    ap += static_cast<double>(tp[b]) / static_cast<double>(gt_count_) * best_precision;
    tp_above -= tp[b];
    n_above -= bin_count_[b];
  }
  return ap;
}

double ApEvaluator::AveragePrecision(size_t i) const {
  FADELINK_CHECK(i < thresholds_.size(), "AP threshold index out of range");
  if (gt_count_ == 0) return 0.0;
  if (sort_ == ApSort::kFrame) {
    const std::vector<bool>& tp = frame_true_pos_[i];
    return VocAp(tp.size(), gt_count_, [&](size_t k) { return bool(tp[k]); });
  }
  if (score_bins_ > 0) return BinnedAveragePrecision(i);
  std::vector<int> order(scores_.size());
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(),
                   [&](int a, int b) { return scores_[a] > scores_[b]; });
  return VocAp(order.size(), gt_count_, [&](size_t k) { return true_pos_[i][order[k]] != 0; });
}

double ApEvaluator::MarkedRecall(size_t i) const {
  FADELINK_CHECK(i < thresholds_.size(), "recall threshold index out of range");
  if (marked_count_ == 0) return 0.0;
  return static_cast<double>(marked_matched_[i]) / static_cast<double>(marked_count_);
}

StatusOr<double> ApEvaluator::AveragePrecisionAt(double iou_threshold) const {
  for (size_t i = 0; i < thresholds_.size(); ++i) {
    if (thresholds_[i] == iou_threshold) return AveragePrecision(i);
  }
  return Status(StatusCode::kNotFound,
                "AP at IoU " + std::to_string(iou_threshold) + " was not configured");
}

}  // namespace fadelink::model
