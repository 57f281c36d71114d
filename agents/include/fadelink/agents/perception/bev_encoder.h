// BevEncoder: hand-crafted pillar features from a LiDAR sweep, standing in for a learned BEV
// encoder so the whole pipeline (selection, codec, fusion, detection) runs on real geometry
// without a checkpoint.
//
// Output per sweep, on a core::BevGrid (OPV2V's 176 x 48 cells of 1.6 m by default):
//   features   C x H x W, C = 64 (geometry) or 256 (geometry + context, the default, the C the
//              codec and transport figures assume);
//   density    1 x H x W, D = points per cell (every return inside the cell);
//   confidence 1 x H x W in [0, 1], the heuristic vehicle confidence below, or the learned
//              ConfidenceGenerator's output when one is set.
//
// Heights are above the ground: h = z + sensor_height (sensors are level, ground at z = 0).
// Points with h < kGroundHeight are ground, kGroundHeight <= h < kTallHeight the "vehicle band",
// h >= kTallHeight "tall" (buildings, which are 8-25 m high; trucks stay below 3.6 m).
// Each cell is split into 4 x 4 sub-cells of cell/4 (0.4 m, the PointPillars pillar); sub-cell
// s = 4 * sub_row + sub_col, sub_row along y, sub_col along x.
//
// Channels (all >= 0 and meaningful under an element-wise max, so max fusion of two agents'
// maps is the map of the union of what they saw, up to the warp's interpolation):
//   0..15   occupancy of sub-cell s by band points (1 or 0)
//   16..31  max band height in sub-cell s / 4 m (0 when empty)
//   32..47  sub-cell s has ground returns (free-space evidence)
//   48      log(1 + all points)       49  log(1 + band points)
//   50      log(1 + ground points)    51  log(1 + tall points)
//   52      mean band height / 4 m    53  max height of any point / 20 m (clipped to 1)
//   54      min band height / 4 m     55  standard deviation of band heights / 4 m
//   56      band points / all points
//   57, 58  band centroid in the cell along x, y (0..1)
//   59, 60  standard deviation of band x, y / cell size
//   61      band x-y correlation mapped to 0..1
//   62      heuristic vehicle confidence (as `confidence`)
//   63      1 when the cell has any return (seen)
//   64..255 context when C = 256: channels 0..63 max-pooled over 3 x 3 (64..127), 5 x 5
//           (128..191) and 9 x 9 (192..255) cells, a fixed receptive field like a backbone's.
//
// Heuristic confidence: c = (1 - exp(-band / 4)) * g * t with g = 1 when the highest band
// point is at least 0.8 m above ground (a vehicle body, not a kerb) and 0.3 otherwise, and
// t = 0.1 when any cell of the 3 x 3 neighbourhood has tall points (a building wall), else 1.
#pragma once

#include <memory>
#include <optional>

#include "fadelink/agents/sim/lidar.h"
#include "fadelink/core/bev_grid.h"
#include "fadelink/core/status.h"
#include "fadelink/core/tensor.h"
#include "fadelink/model/confidence.h"

namespace fadelink::agents {

namespace bev {
inline constexpr int kSub = 4;  // sub-cells per side
inline constexpr int kOccupancy = 0;
inline constexpr int kSubHeight = 16;
inline constexpr int kSubGround = 32;
inline constexpr int kLogCount = 48;
inline constexpr int kLogBand = 49;
inline constexpr int kLogGround = 50;
inline constexpr int kLogTall = 51;
inline constexpr int kMeanHeight = 52;
inline constexpr int kMaxHeightAll = 53;
inline constexpr int kMinHeight = 54;
inline constexpr int kStdHeight = 55;
inline constexpr int kBandFraction = 56;
inline constexpr int kCentroidX = 57;
inline constexpr int kCentroidY = 58;
inline constexpr int kSpreadX = 59;
inline constexpr int kSpreadY = 60;
inline constexpr int kCorrelation = 61;
inline constexpr int kConfidence = 62;
inline constexpr int kSeen = 63;
inline constexpr int kGeometric = 64;
inline constexpr int kWithContext = 256;
inline constexpr float kGroundHeight = 0.3f;
inline constexpr float kTallHeight = 4.0f;
inline constexpr float kBandScale = 4.0f;   // band heights are divided by this
inline constexpr float kTallScale = 20.0f;  // channel 53's scale
}  // namespace bev

struct BevEncoderOptions {
  core::BevGrid grid = core::BevGrid::Opv2v();
  int channels = bev::kWithContext;  // 64 or 256
  // With 256 channels: compute the context (64..255). False leaves them 0 - for pipelines that
  // read only the geometry (the bev16 compressor, the heuristic detector, max fusion, images):
  // the pooling is about 0.7 ms of a sweep. A learned confidence head needs them.
  bool context = true;
};

struct BevFrame {
  core::Tensor features;    // C x H x W
  core::Tensor density;     // 1 x H x W
  core::Tensor confidence;  // 1 x H x W
};

class BevEncoder {
 public:
  // kInvalidArgument for a grid that does not validate or channels other than 64 / 256.
  static StatusOr<BevEncoder> Create(const BevEncoderOptions& options);

  const BevEncoderOptions& options() const { return options_; }
  int channels() const { return options_.channels; }

  // With a generator the confidence output is its Run() on the features (channel 62 keeps the
  // heuristic). kShapeMismatch when its C differs from channels(); kFailedPrecondition when
  // the context is off (the head would read zeros).
  Status SetConfidenceGenerator(model::ConfidenceGenerator generator);

  // Encodes one sweep (sensor frame) of a sensor `sensor_height` metres above the ground.
  // Reuses `out`'s storage. Errors only from the learned confidence head.
  Status Encode(const PointCloud& cloud, double sensor_height, BevFrame* out);

 private:
  explicit BevEncoder(const BevEncoderOptions& options) : options_(options) {}
  struct CellStats {
    int n_all, n_band, n_ground, n_tall;
    float sum_h, sum_h2, min_h, max_h, max_all, sum_x, sum_y, sum_x2, sum_y2, sum_xy;
  };
  // Encode's steps (bev_encoder.cc).
  void AccumulatePoints(const PointCloud& cloud, double sensor_height, BevFrame* out);
  void WriteCellFeatures(BevFrame* out);
  void WriteConfidence(BevFrame* out);
  BevEncoderOptions options_;
  std::vector<CellStats> stats_;
  std::vector<float> pool_tmp_;
  std::optional<model::ConfidenceGenerator> generator_;
};

}  // namespace fadelink::agents
