// FeatureSource: users stream their own model's BEV features instead of the built-in encoder
// (`--features DIR`). Agent i reads DIR/agent_<i>/, one frame per file, in name order:
//   <name>.safetensors with tensors "features" [C, H, W] (F32, F16 or BF16), "pose" [4, 4]
//   (world from sensor) and optionally "density" and "confidence" ([H, W] or [1, H, W]); or
//   <name>.features.npy with <name>.pose.npy beside it (and optionally <name>.density.npy,
//   <name>.confidence.npy).
// Frames past the last file wrap around. H x W must be the grid's. Without a confidence map the
// agent's confidence head is used when weights give one, else the per-cell L2 norm of the
// feature vector divided by the map's largest norm. Without density, D = 0 everywhere.
#pragma once

#include <Eigen/Core>
#include <string>
#include <vector>

#include "fadelink/agents/perception/bev_encoder.h"
#include "fadelink/core/bev_grid.h"
#include "fadelink/core/status.h"

namespace fadelink::agents {

class FeatureSource {
 public:
  // kNotFound when the directory holds no frame files, kInvalidArgument for a bad grid.
  static StatusOr<FeatureSource> Open(const std::string& dir, int agent_id,
                                      const core::BevGrid& grid);

  int frames() const { return static_cast<int>(files_.size()); }

  // Loads frame `frame` (modulo frames()). `has_confidence` tells whether the file carried one.
  // Errors from the readers (naming the file), kShapeMismatch when a map's H x W is not the
  // grid's or the pose is not 4 x 4.
  Status Load(int frame, BevFrame* out, Eigen::Matrix4d* pose, bool* has_confidence) const;

 private:
  FeatureSource(std::vector<std::string> files, const core::BevGrid& grid)
      : files_(std::move(files)), grid_(grid) {}
  std::vector<std::string> files_;  // .safetensors or .features.npy paths, sorted
  core::BevGrid grid_;
};

// The fallback confidence: per-cell L2 norm of the C-vector over the map's largest (0 map -> 0).
void NormConfidence(core::ConstTensorView features, core::Tensor* confidence);

}  // namespace fadelink::agents
