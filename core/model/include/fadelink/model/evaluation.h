// Average precision of BEV detections, as OpenCOOD's opencood/utils/eval_utils.py computes it:
//   per frame and IoU threshold t (caluclate_tp_fp): detections in descending score order
//   (stable here; OpenCOOD's np.argsort is not, so only tied scores can differ); each takes the
//   remaining ground-truth box of highest rotated BEV IoU (first on ties); IoU >= t makes it a
//   true positive and removes that ground truth, otherwise it is a false positive.
//   Over all frames (calculate_ap): the pooled TP / FP lists, either
//    - ApSort::kGlobal (HEAL's way, global_sort_detections=True, the default here): re-sorted
//      by score (stable: frame order, then per-frame order, on ties), or
//    - ApSort::kFrame (OpenCOOD's inference default, global_sort_detections=False): kept in
//      frame order, each frame's detections in its own score order;
//   cumulative TP / FP, recall = TP / #GT, precision = TP / (TP + FP), voc_ap (VOC 2010: recall
//   framed by 0 and 1, precision by 0 and 0, made monotone from the right, sum of recall steps
//   times precision).
// AP is 0 when no ground truth was added (OpenCOOD divides by zero there).
//
// Range filter (set_range, off by default): before matching, a detection or ground-truth box is
// dropped unless all four BEV corners lie inside [x_min, x_max] x [y_min, y_max] (bounds
// included), as OpenCOOD's post-processing does with box_utils.
// get_mask_for_boxes_within_range_torch (detections, gt_range) and
// mask_boxes_outside_range_numpy (ground truth, all corners). OPV2V papers use x +-140.8 m,
// y +-40 m (EvalRange::Opv2v()).
//
// Two ways to keep the run (the matching is the same):
//  - exact (the default): score and TP flags of every detection (7 B each), the reference's
//    AP to the last bit; memory grows with the run.
//  - score bins (score_bins = B > 0): per bin of width 1/B over [0, 1] (scores clamped into
//    it) the detections and the TPs per threshold, in memory fixed at construction, for
//    agents that run for hours. A bin's detections count as tied: one recall step at the
//    bin's precision; with at most one detection per bin it equals the exact AP, otherwise
//    it differs by at most the bin's recall step times its precision spread.
//    Bins cannot keep frame order, so with ApSort::kFrame the bins are not used: the evaluator
//    keeps one TP bit per threshold and detection (no scores), in insertion order, and gives
//    the exact frame-order AP; that memory grows with the run, but at 1 bit per threshold per
//    detection (about 0.7 MB for 1.8 M detections at three thresholds).
#pragma once

#include <cstdint>
#include <optional>
#include <span>
#include <string_view>
#include <vector>

#include "fadelink/core/status.h"
#include "fadelink/model/detection.h"

namespace fadelink::model {

// How the pooled detections are ordered before the cumulative sums (see above).
enum class ApSort : uint8_t { kGlobal, kFrame };
// "global" / "frame".
const char* ApSortName(ApSort sort);
// Parses "global" or "frame"; kInvalidArgument otherwise.
StatusOr<ApSort> ParseApSort(std::string_view name);

// BEV evaluation range, in the frame the boxes are given in (the ego's).
struct EvalRange {
  double x_min = 0, x_max = 0, y_min = 0, y_max = 0;
  // OPV2V's evaluation range (OpenCOOD's OPV2V configs: x +-140.8 m, y +-40 m).
  static EvalRange Opv2v() { return {-140.8, 140.8, -40.0, 40.0}; }
  // True when all four BEV corners of `box` are inside (bounds included).
  bool Contains(const core::Box3d& box) const;
};

class ApEvaluator {
 public:
  // The paper's thresholds by default.
  explicit ApEvaluator(std::vector<double> iou_thresholds = {0.3, 0.5, 0.7}, int score_bins = 0,
                       ApSort sort = ApSort::kGlobal);

  // Drops boxes outside `range` (detections and ground truth, with their marked flags) in the
  // frames added after this call.
  void set_range(const EvalRange& range) { range_ = range; }
  const std::optional<EvalRange>& range() const { return range_; }
  ApSort sort() const { return sort_; }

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
  // The bins in use: 0 with ApSort::kFrame (see above).
  int score_bins() const { return score_bins_; }
  void Reset();

 private:
  double BinnedAveragePrecision(size_t i) const;

  void AddFiltered(std::span<const core::Box3d> detections,
                   std::span<const core::Box3d> ground_truth, std::span<const uint8_t> marked);

  std::vector<double> thresholds_;
  int score_bins_ = 0;
  ApSort sort_ = ApSort::kGlobal;
  std::optional<EvalRange> range_;
  int64_t detection_count_ = 0;
  // Score bins: detections per bin, TPs per threshold and bin (bin b: scores [b/B, (b+1)/B)).
  std::vector<uint32_t> bin_count_;
  std::vector<std::vector<uint32_t>> bin_true_pos_;
  // Exact: every detection, in insertion order; TP flags per threshold, parallel to scores_.
  std::vector<float> scores_;
  std::vector<std::vector<uint8_t>> true_pos_;
  // Frame order: TP bits per threshold, in insertion order (no scores needed).
  std::vector<std::vector<bool>> frame_true_pos_;
  int64_t gt_count_ = 0;
  int64_t marked_count_ = 0;
  std::vector<int64_t> marked_matched_;  // per threshold
};

}  // namespace fadelink::model
