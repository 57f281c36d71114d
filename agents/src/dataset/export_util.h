// What the two exports (training_export.cc, opv2v_export.cc) share: the scene list of the
// splits and the option checks (their files appear only complete: core::WriteFileAtomic).
#pragma once

#include <array>
#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "fadelink/agents/dataset/training_export.h"
#include "fadelink/core/status.h"

namespace fadelink::agents::internal {

struct SceneSplit {
  uint64_t seed;
  std::string split;
};

// A scene's folder inside its split: "seed" and the seed in at least four digits.
std::string SceneFolder(uint64_t seed);

// The scenes of the train, val and test seeds, named `names` (e.g. train / val / test);
// kInvalidArgument for no seed or a seed in two splits.
StatusOr<std::vector<SceneSplit>> ScenesOf(const TrainingExportOptions& options,
                                           const std::array<const char*, 3>& names);

// kInvalidArgument for an option out of range (no folder, frames, stride, gt_min_points, LiDAR,
// grid).
Status ValidateExport(const TrainingExportOptions& options);

Status IoError(const std::string& what, const std::filesystem::path& path,
               const std::error_code& ec);

}  // namespace fadelink::agents::internal
