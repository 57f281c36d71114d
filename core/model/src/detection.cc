// GCC 12 reports a false -Wmaybe-uninitialized inside its own AVX-512 intrinsics when Eigen's
// packet math is inlined (as in ops.cc).
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"

#include "fadelink/model/detection.h"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <numeric>
#include <string>

#include "fadelink/core/ops.h"

namespace fadelink::model {
namespace {

// OpenCOOD's limit_period in float, in the reference's operation order.
float LimitPeriod(float v, float offset, float period) {
  const float q = std::floor(v / period + offset);
  return v - q * period;
}

}  // namespace

StatusOr<DetectionHead> DetectionHead::Load(const core::SafetensorsFile& file,
                                            std::string_view prefix, const core::BevGrid& grid,
                                            DetectionOptions options) {
  FADELINK_RETURN_IF_ERROR(grid.Validate());
  if (!(options.anchor_l > 0 && options.anchor_w > 0 && options.anchor_h > 0) ||
      !(options.score_threshold >= 0 && options.score_threshold < 1) ||
      !(options.nms_iou >= 0 && options.nms_iou <= 1)) {
    return Status(StatusCode::kInvalidArgument,
                  "detection options need positive anchor sizes, a score threshold in [0, 1) and "
                  "an NMS IoU in [0, 1]");
  }
  const std::string p(prefix);
  DetectionHead head;
  FADELINK_ASSIGN_OR_RETURN(head.cls_, LoadConv(file, p + "cls_head", 1));
  const int a = head.cls_.out_channels(), c = head.cls_.in_channels();
  FADELINK_ASSIGN_OR_RETURN(head.reg_, LoadConv(file, p + "reg_head", 1, 7 * a, c));
  if (HasModule(file, p + "dir_head")) {
    FADELINK_ASSIGN_OR_RETURN(head.dir_, LoadConv(file, p + "dir_head", 1, 2 * a, c));
  }
  head.grid_ = grid;
  head.options_ = options;
  return head;
}

Status DetectionHead::Decode(core::ConstTensorView features, std::vector<core::Box3d>* candidates) {
  const int h = grid_.height(), w = grid_.width();
  if (features.channels() != channels() || features.height() != h || features.width() != w) {
    return Status(StatusCode::kShapeMismatch,
                  "detection head expects " + std::to_string(channels()) + " x " +
                      std::to_string(h) + " x " + std::to_string(w) + ", got " +
                      std::to_string(features.channels()) + " x " +
                      std::to_string(features.height()) + " x " + std::to_string(features.width()));
  }
  candidates->clear();
  const int a_count = anchors();
  const int64_t hw = features.shape().cells();
  core::Conv1x1(features, cls_, &logits_);
  core::SigmoidInPlace(logits_.data(), logits_.size());
  // Candidates in OpenCOOD's (row, col, anchor) order; regression only where needed.
  cells_.clear();
  anchor_of_.clear();
  column_of_.clear();
  for (int64_t cell = 0; cell < hw; ++cell) {
    bool any = false;
    for (int a = 0; a < a_count; ++a) {
      const float score = logits_.channel_data(a)[cell];
      if (score > options_.score_threshold) {
        if (!any) cells_.push_back(static_cast<int32_t>(cell));
        any = true;
        core::Box3d box;
        box.score = score;
        candidates->push_back(box);
        anchor_of_.push_back(a);
        column_of_.push_back(static_cast<int>(cells_.size()) - 1);
      }
    }
  }
  if (candidates->empty()) return OkStatus();
  core::Conv1x1AtCells(features, cells_, reg_, &reg_at_);
  if (has_direction()) core::Conv1x1AtCells(features, cells_, dir_, &dir_at_);

  const float la = options_.anchor_l, wa = options_.anchor_w, ha = options_.anchor_h;
  const float diag = std::sqrt(wa * wa + la * la);
  const float half_pi = static_cast<float>(std::numbers::pi / 2);
  const float pi = static_cast<float>(std::numbers::pi);
  const float two_pi = static_cast<float>(2 * std::numbers::pi);
  auto centre = [&](int col, int row, float* x, float* y) {
    if (options_.centres == AnchorCentres::kCellCentre) {
      *x = grid_.CellCenterX(col);
      *y = grid_.CellCenterY(row);
      return;
    }
    const float x0 = grid_.x_min + grid_.voxel_size, x1 = grid_.x_max - grid_.voxel_size;
    const float y0 = grid_.y_min + grid_.voxel_size, y1 = grid_.y_max - grid_.voxel_size;
    *x = w > 1 ? x0 + (x1 - x0) * col / (w - 1) : x0;
    *y = h > 1 ? y0 + (y1 - y0) * row / (h - 1) : y0;
  };
  for (size_t k = 0; k < candidates->size(); ++k) {
    const int a = anchor_of_[k], col = column_of_[k];
    const int cell = cells_[col];
    float xa, ya;
    centre(cell % w, cell / w, &xa, &ya);
    float d[7];
    for (int i = 0; i < 7; ++i) d[i] = reg_at_(7 * a + i, col);
    core::Box3d& box = (*candidates)[k];
    box.x = d[0] * diag + xa;
    box.y = d[1] * diag + ya;
    box.z = d[2] * ha + options_.anchor_z;
    box.h = std::exp(d[3]) * ha;
    box.w = std::exp(d[4]) * wa;
    box.l = std::exp(d[5]) * la;
    box.yaw = d[6] + (a % 2) * half_pi;
    if (has_direction()) {
      // torch.max picks the first of equal logits.
      const int bin = dir_at_(2 * a + 1, col) > dir_at_(2 * a, col) ? 1 : 0;
      const float rot = LimitPeriod(box.yaw - options_.dir_offset, 0.0f, pi);
      box.yaw = LimitPeriod(rot + options_.dir_offset + pi * static_cast<float>(bin), 0.5f, two_pi);
    }
  }
  return OkStatus();
}

Status DetectionHead::Detect(core::ConstTensorView features, std::vector<core::Box3d>* boxes) {
  FADELINK_RETURN_IF_ERROR(Decode(features, &candidates_));
  core::NmsRotated(candidates_, options_.nms_iou, options_.nms_top, &keep_);
  boxes->clear();
  for (int i : keep_) boxes->push_back(candidates_[i]);
  return OkStatus();
}

}  // namespace fadelink::model
