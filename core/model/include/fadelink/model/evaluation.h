// Average precision of BEV detections, as OpenCOOD's opencood/utils/eval_utils.py computes it
// (with HEAL's global score sort):
//   per frame and IoU threshold t: detections in descending score order (stable); each takes
//   the remaining ground-truth box of highest rotated BEV IoU (first on ties); IoU >= t makes it
//   a true positive and removes that ground truth, otherwise it is a false positive.
//   Over all frames: detections sorted by score (stable, frame order then per-frame order),
//   cumulative TP / FP, recall = TP / #GT, precision = TP / (TP + FP), VOC all-point AP
//   (precision made monotone from the right, sum of recall steps times precision).
// AP is 0 when no ground truth was added (OpenCOOD divides by zero there).
//
// Two ways to keep the run (the matching is the same):
//  - exact (the default): score and TP flags of every detection (7 B each), the reference's
//    AP to the last bit; memory grows with the run.
//  - score bins (score_bins = B > 0): per bin of width 1/B over [0, 1] (scores clamped into
//    it) the detections and the TPs per threshold, in memory fixed at construction, for
//    agents that run for hours. A bin's detections count as tied: one recall step at the
//    bin's precision; with at most one detection per bin it equals the exact AP, otherwise
//    it differs by at most the bin's recall step times its precision spread.
#pragma once

#include <cstdint>
#include <span>
#include <vector>

#include "fadelink/core/status.h"
#include "fadelink/model/detection.h"

namespace fadelink::model {

class ApEvaluator {
 public:
  // The paper's thresholds by default.
  explicit ApEvaluator(std::vector<double> iou_thresholds = {0.3, 0.5, 0.7}, int score_bins = 0);

  // Matches one frame's detections (scores in Box3d::score) against its ground truth.
  // `marked` (empty, or one flag per ground-truth box) picks a subset of the targets - the
  // agents mark those the ego's own sensor does not see - whose recall MarkedRecall reports:
  // the share of marked targets that some detection (any score) matched as a TP.
  void AddFrame(std::span<const core::Box3d> detections, std::span<const core::Box3d> ground_truth,
                std::span<const uint8_t> marked = {});

  const std::vector<double>& thresholds() const { return thresholds_; }
  // AP at thresholds()[i] (REQUIRES: i < thresholds().size()), in [0, 1].
  double AveragePrecision(size_t i) const;
  // AP at a threshold given to the constructor; kNotFound for any other value.
  StatusOr<double> AveragePrecisionAt(double iou_threshold) const;

  // Recall of the marked targets at thresholds()[i]; 0 when none was marked.
  double MarkedRecall(size_t i) const;
  int64_t marked_count() const { return marked_count_; }

  int64_t ground_truth_count() const { return gt_count_; }
  int64_t detection_count() const { return detection_count_; }
  int score_bins() const { return score_bins_; }
  void Reset();

 private:
  double BinnedAveragePrecision(size_t i) const;

  std::vector<double> thresholds_;
  int score_bins_ = 0;
  int64_t detection_count_ = 0;
  // Score bins: detections per bin, TPs per threshold and bin (bin b: scores [b/B, (b+1)/B)).
  std::vector<uint32_t> bin_count_;
  std::vector<std::vector<uint32_t>> bin_true_pos_;
  // Exact: every detection, in insertion order; TP flags per threshold, parallel to scores_.
  std::vector<float> scores_;
  std::vector<std::vector<uint8_t>> true_pos_;
  int64_t gt_count_ = 0;
  int64_t marked_count_ = 0;
  std::vector<int64_t> marked_matched_;  // per threshold
};

}  // namespace fadelink::model
