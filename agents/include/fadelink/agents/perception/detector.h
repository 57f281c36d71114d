// Detectors on a (fused) BEV map in the ego sensor frame.
//
// HeuristicDetector, the default without weights, reads the BevEncoder's channels back:
//   1. Occupancy at sub-cell resolution (0.4 m): sub-cell s of a cell is occupied when channel
//      bev::kOccupancy + s exceeds `occupancy_threshold` (warped maps are interpolated, hence a
//      threshold below 1) and the cell is not part of a building (channel bev::kLogTall, log of
//      the points above 4 m, at most `tall_threshold`).
//   2. Connected components of occupied sub-cells (8-connected).
//   3. Oriented box per component: the orientation (every `angle_step_deg` over 90 degrees)
//      maximising L-shape fitting's closeness criterion (sum over sub-cells of 1 / max(d, 0.1 m),
//      d the distance to the nearest edge of the bounding rectangle at that angle), then the
//      rectangle through the outermost sub-cell centres at that angle, padded by a quarter
//      sub-cell (an edge lies anywhere inside its sub-cell). A LiDAR sees only the
//      sides facing it, so the box is then completed to the class prior (car 4.3 x 1.8,
//      van 5.3 x 2.0, truck 8.5 x 2.45; class from the highest sub-cell, bev::kSubHeight) by
//      growing it away from the ego sensor; a single short face (no longer than a vehicle's
//      width + 1 m) is taken as the vehicle's front or back, so its length runs along the ray.
//      A box wider than the class allows (car 1.95, van 2.1, truck 2.55 m) is narrowed to that
//      about its centre: fused maps hold two staircased outlines of one vehicle.
//   4. Rejected: fewer than `min_subcells`, lower than 0.8 m (kerbs), longer than `max_length`
//      or wider than `max_width` (walls, merged clutter).
//   5. Score = (1 - exp(-n / 6)) * (0.5 + 0.5 * c) with n the component's sub-cells and c the
//      highest heuristic confidence (bev::kConfidence) among its cells.
// Box z is the box centre in the sensor frame (h / 2 - sensor height).
//
// With trained weights the agent uses model::DetectionHead instead (see agent.h).
#pragma once

#include <utility>
#include <vector>

#include "fadelink/core/bev_grid.h"
#include "fadelink/core/status.h"
#include "fadelink/core/tensor.h"
#include "fadelink/model/detection.h"

namespace fadelink::agents {

struct HeuristicDetectorOptions {
  float occupancy_threshold = 0.35f;
  float tall_threshold = 0.2f;
  int min_subcells = 2;
  float max_length = 13.0f;
  float max_width = 4.0f;
  float angle_step_deg = 1.0f;
};

class HeuristicDetector {
 public:
  // kInvalidArgument for a grid that does not validate or a non-positive angle step.
  static StatusOr<HeuristicDetector> Create(const core::BevGrid& grid,
                                            const HeuristicDetectorOptions& options = {});

  // `features` is at least 64 x H x W with the BevEncoder's channel layout (kShapeMismatch
  // otherwise). Boxes in descending score order. Reuses scratch: one detector per thread.
  Status Detect(core::ConstTensorView features, double sensor_height,
                std::vector<core::Box3d>* boxes);

 private:
  HeuristicDetector(const core::BevGrid& grid, const HeuristicDetectorOptions& options)
      : grid_(grid), options_(options) {}
  // Detect's steps (detector.cc).
  struct RectFit {
    double theta, u0, u1, v0, v1;
  };
  void MarkOccupied(const float* features);
  void FloodFill(int start, int label);
  bool BoxFromComponent(const float* features, double sensor_height, core::Box3d* box);
  RectFit FitRectangle(double cx, double cy);
  bool ShapeBox(const RectFit& fit, double cx, double cy, float top, float conf, int n,
                double sensor_height, core::Box3d* box);
  core::BevGrid grid_;
  HeuristicDetectorOptions options_;
  std::vector<uint8_t> occupied_;
  std::vector<int32_t> label_, stack_, members_;
  std::vector<std::pair<float, float>> proj_;
};

}  // namespace fadelink::agents
