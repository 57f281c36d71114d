#include "fadelink/core/evaluation.h"

#include <algorithm>
#include <numeric>
#include <string>

namespace fadelink::core {

ApEvaluator::ApEvaluator(std::vector<double> iou_thresholds)
    : thresholds_(std::move(iou_thresholds)), true_pos_(thresholds_.size()) {}

void ApEvaluator::Reset() {
  scores_.clear();
  for (auto& tp : true_pos_) tp.clear();
  gt_count_ = 0;
}

void ApEvaluator::AddFrame(std::span<const Box3d> detections,
                           std::span<const Box3d> ground_truth) {
  gt_count_ += static_cast<int64_t>(ground_truth.size());
  std::vector<int> order(detections.size());
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(), [&](int i, int j) {
    return detections[i].score > detections[j].score;
  });
  // IoUs do not depend on the threshold: compute the det x GT table once.
  const size_t g = ground_truth.size();
  std::vector<double> iou(order.size() * g);
  for (size_t r = 0; r < order.size(); ++r) {
    for (size_t k = 0; k < g; ++k) {
      iou[r * g + k] = RotatedBevIou(detections[order[r]], ground_truth[k]);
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
      if (tp) taken[best] = 1;
      true_pos_[t].push_back(tp ? 1 : 0);
    }
  }
  for (int i : order) scores_.push_back(detections[i].score);
}

double ApEvaluator::AveragePrecision(size_t i) const {
  FADELINK_CHECK(i < thresholds_.size(), "AP threshold index out of range");
  if (gt_count_ == 0) return 0.0;
  std::vector<int> order(scores_.size());
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(),
                   [&](int a, int b) { return scores_[a] > scores_[b]; });
  // mrec / mpre with the sentinels of voc_ap: [0, rec..., 1] and [0, prec..., 0].
  std::vector<double> mrec{0.0}, mpre{0.0};
  int64_t tp = 0, fp = 0;
  for (int k : order) {
    if (true_pos_[i][k]) ++tp; else ++fp;
    mrec.push_back(static_cast<double>(tp) / static_cast<double>(gt_count_));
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

StatusOr<double> ApEvaluator::AveragePrecisionAt(double iou_threshold) const {
  for (size_t i = 0; i < thresholds_.size(); ++i) {
    if (thresholds_[i] == iou_threshold) return AveragePrecision(i);
  }
  return Status(StatusCode::kNotFound,
                "AP at IoU " + std::to_string(iou_threshold) + " was not configured");
}

}  // namespace fadelink::core
