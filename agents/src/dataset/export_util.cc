#include "dataset/export_util.h"

#include <cstdio>
#include <map>

namespace fadelink::agents::internal {

namespace fs = std::filesystem;

StatusOr<std::vector<SceneSplit>> ScenesOf(const TrainingExportOptions& o,
                                           const std::array<const char*, 3>& names) {
  std::vector<SceneSplit> scenes;
  std::map<uint64_t, std::string> split_of;
  const std::vector<uint64_t>* seeds[3] = {&o.train_seeds, &o.val_seeds, &o.test_seeds};
  for (int s = 0; s < 3; ++s) {
    const std::string name = names[s];
    for (uint64_t seed : *seeds[s]) {
      const auto [it, fresh] = split_of.emplace(seed, name);
      if (!fresh)
        return Status(StatusCode::kInvalidArgument,
                      "scene seed " + std::to_string(seed) + " is in " +
                          (it->second == name ? "split " + it->second + " twice"
                                              : "two splits, " + it->second + " and " + name));
      scenes.push_back({seed, name});
    }
  }
  if (scenes.empty()) return Status(StatusCode::kInvalidArgument, "no scene seeds to export");
  return scenes;
}

Status ValidateExport(const TrainingExportOptions& o) {
  if (o.out_dir.empty()) return Status(StatusCode::kInvalidArgument, "no output folder");
  if (o.frames < 1)
    return Status(StatusCode::kInvalidArgument, "frames " + std::to_string(o.frames) + " < 1");
  if (o.frame_stride < 1)
    return Status(StatusCode::kInvalidArgument,
                  "frame stride " + std::to_string(o.frame_stride) + " < 1");
  if (o.gt_min_points < 1)
    return Status(StatusCode::kInvalidArgument,
                  "gt_min_points " + std::to_string(o.gt_min_points) + " < 1");
  FADELINK_RETURN_IF_ERROR(o.lidar.Validate());
  return o.grid.Validate();
}

std::string SceneFolder(uint64_t seed) {
  char name[32];
  std::snprintf(name, sizeof name, "seed%04llu", static_cast<unsigned long long>(seed));
  return name;
}

Status IoError(const std::string& what, const fs::path& path, const std::error_code& ec) {
  return Status(StatusCode::kIoError, what + " '" + path.string() + "': " + ec.message());
}

}  // namespace fadelink::agents::internal
