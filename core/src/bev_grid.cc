#include "fadelink/core/bev_grid.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <string>

namespace fadelink::core {
namespace {
int CellsAlong(float lo, float hi, float cell) {
  return static_cast<int>(std::lround((hi - lo) / cell));
}
}  // namespace

int BevGrid::width() const { return CellsAlong(x_min, x_max, cell_size()); }
int BevGrid::height() const { return CellsAlong(y_min, y_max, cell_size()); }

bool BevGrid::CellOf(float x, float y, int* row, int* col) const {
  const float fc = std::floor((x - x_min) / cell_size());
  const float fr = std::floor((y - y_min) / cell_size());
  if (!(fc >= 0 && fr >= 0 && fc < width() && fr < height())) return false;
  *row = static_cast<int>(fr);
  *col = static_cast<int>(fc);
  return true;
}

Status BevGrid::Validate() const {
  if (!(voxel_size > 0) || downsample <= 0)
    return Status(StatusCode::kInvalidArgument, "grid voxel size and downsample must be positive");
  if (!(x_max > x_min) || !(y_max > y_min) || !(z_max > z_min))
    return Status(StatusCode::kInvalidArgument, "grid range must have max > min on every axis");
  for (float extent : {x_max - x_min, y_max - y_min}) {
    const float cells = extent / cell_size();
    if (std::fabs(cells - std::round(cells)) > 1e-3f)
      return Status(StatusCode::kInvalidArgument, "grid extent " + std::to_string(extent) +
                                                      " m is not a whole number of " +
                                                      std::to_string(cell_size()) + " m cells");
  }
  if (width() > 65535 || height() > 65535)
    return Status(StatusCode::kOutOfRange, "grid larger than 65535 cells along an axis");
  return OkStatus();
}

BevGrid BevGrid::Opv2v() { return BevGrid{}; }
BevGrid BevGrid::V2xR() { return BevGrid{}; }
BevGrid BevGrid::DairV2x() {
  BevGrid g;
  g.x_min = -100.8f;
  g.y_min = -40.0f;
  g.z_min = -3.5f;
  g.x_max = 100.8f;
  g.y_max = 40.0f;
  g.z_max = 1.5f;
  g.voxel_size = 0.4f;
  g.downsample = 4;
  return g;
}

StatusOr<BevGrid> BevGrid::FromName(std::string_view name) {
  std::string lower(name);
  std::transform(lower.begin(), lower.end(), lower.begin(),
                 [](unsigned char ch) { return static_cast<char>(std::tolower(ch)); });
  if (lower == "opv2v") return Opv2v();
  if (lower == "v2xr" || lower == "v2x-r") return V2xR();
  if (lower == "dair" || lower == "dair-v2x" || lower == "dairv2x") return DairV2x();
  return Status(StatusCode::kInvalidArgument,
                "unknown grid '" + std::string(name) + "' (expected opv2v, v2xr or dair)");
}

}  // namespace fadelink::core
