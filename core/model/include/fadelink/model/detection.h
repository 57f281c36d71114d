// OpenCOOD's PointPillars detection head and its post-processing (box geometry and NMS:
// fadelink/core/box.h).
//
// Head (state_dict names cls_head, reg_head, dir_head; 1x1 convs): cls [A, C], reg [7A, C],
// dir [2A, C] (optional). Per cell A = 2 anchors, yaw 0 and 90 degrees, l 3.9, w 1.6, h 1.56,
// z -1, centred on the BevGrid cell centres (or OpenCOOD's linspace, see AnchorCentres).
// Channel layouts follow OpenCOOD's permute(0, 2, 3, 1): cls channel a, reg channels
// [7a, 7a + 7) = (dx, dy, dz, dh, dw, dl, dyaw), dir channels [2a, 2a + 2).
// Decoding (delta_to_boxes3d): diag = sqrt(w_a^2 + l_a^2); x = dx diag + x_a, y = dy diag + y_a,
// z = dz h_a + z_a, (h, w, l) = exp(d) * anchor, yaw = dyaw + yaw_a. With a dir head, HEAL's
// direction classifier: bin = argmax of the anchor's 2 dir logits, r = limit(yaw - offset, 0,
// pi), yaw = limit(r + offset + pi bin, 0.5, 2 pi), limit(v, o, p) = v - floor(v / p + o) p.
// Candidates: sigmoid(cls) > score_threshold, in (row, col, anchor) order. NMS: by score
// (stable: ties keep candidate order), at most nms_top boxes, a box is dropped when its BEV IoU
// with a kept box is > nms_iou. (OpenCOOD's extra filters on box size, z range and the
// detection range are not applied.)
// The head has no parameter-free behaviour: detection needs trained weights.
#pragma once

#include <array>
#include <span>
#include <string_view>
#include <vector>

#include "fadelink/core/bev_grid.h"
#include "fadelink/core/box.h"
#include "fadelink/core/safetensors.h"
#include "fadelink/core/status.h"
#include "fadelink/core/tensor.h"
#include "fadelink/model/weights.h"

namespace fadelink::model {

enum class AnchorCentres {
  kCellCentre,        // BevGrid::CellCenterX/Y (the golden files and FadeLink's default)
  kOpenCoodLinspace,  // OpenCOOD: linspace(x_min + voxel, x_max - voxel, W), same for y
};

struct DetectionOptions {
  float score_threshold = 0.2f;
  float nms_iou = 0.15f;
  int nms_top = 1000;
  float dir_offset = 0.7853f;
  float anchor_l = 3.9f, anchor_w = 1.6f, anchor_h = 1.56f, anchor_z = -1.0f;
  AnchorCentres centres = AnchorCentres::kCellCentre;
};

class DetectionHead {
 public:
  // Anchor yaws are 0, 90, 0, 90, ... degrees for A anchors (A from cls_head). dir_head is used
  // when present. kNotFound / kShapeMismatch naming the tensor; kInvalidArgument for a bad grid
  // or options.
  static StatusOr<DetectionHead> Load(const core::SafetensorsFile& file, std::string_view prefix,
                                      const core::BevGrid& grid, DetectionOptions options = {});

  int channels() const { return cls_.in_channels(); }
  int anchors() const { return cls_.out_channels(); }
  bool has_direction() const { return dir_.out_channels() > 0; }

  // Score-thresholded, decoded candidates (before NMS). kShapeMismatch when the map is not
  // C x grid.height() x grid.width().
  Status Decode(core::ConstTensorView features, std::vector<core::Box3d>* candidates);
  // Decode followed by NMS: the detections, highest score first.
  Status Detect(core::ConstTensorView features, std::vector<core::Box3d>* boxes);

 private:
  core::ConvWeights cls_, reg_, dir_;
  core::BevGrid grid_;
  DetectionOptions options_;
  core::Tensor logits_;
  std::vector<int32_t> cells_;
  std::vector<int> anchor_of_, column_of_;  // per candidate: anchor, column in cells_
  core::RowMatrixXf reg_at_, dir_at_;
  std::vector<core::Box3d> candidates_;
  std::vector<int> keep_;  // NMS working list
};

}  // namespace fadelink::model
