// BevGrid: the metric extent of a bird's-eye-view feature map and the cell <-> metric mapping.
// x runs along W (columns), y along H (rows); cell (row, col) covers
// [x_min + col * cell, x_min + (col + 1) * cell) x [y_min + row * cell, ...). The grid is
// centred on the sensor for the presets, as OpenCOOD/HEAL assume when they warp features.
#pragma once

#include <string>
#include <string_view>

#include "fadelink/core/status.h"

namespace fadelink::core {

struct BevGrid {
  float x_min = -140.8f, y_min = -38.4f, z_min = -3.0f;
  float x_max = 140.8f, y_max = 38.4f, z_max = 1.0f;
  float voxel_size = 0.4f;  // PointPillars pillar size (m)
  int downsample = 4;       // backbone stride: one BEV cell is voxel_size * downsample metres

  float cell_size() const { return voxel_size * downsample; }
  int width() const;   // cells along x
  int height() const;  // cells along y
  int64_t cells() const { return int64_t{width()} * height(); }

  // Metric centre of a cell.
  float CellCenterX(int col) const { return x_min + (col + 0.5f) * cell_size(); }
  float CellCenterY(int row) const { return y_min + (row + 0.5f) * cell_size(); }
  // The cell containing (x, y); false when outside the grid.
  bool CellOf(float x, float y, int* row, int* col) const;

  // Checks extents, voxel size and downsample describe a non-empty grid of whole cells.
  Status Validate() const;

  // OPV2V / V2X-R: [-140.8, -38.4, -3, 140.8, 38.4, 1], 0.4 m voxels, stride 4 -> 176 x 48.
  static BevGrid Opv2v();
  static BevGrid V2xR();
  // DAIR-V2X: [-100.8, -40, -3.5, 100.8, 40, 1.5] -> 126 x 50 (1.6 m cells: 0.4 m voxels with a
  // total stride of 4; the paper's "downsample 2" is on top of a stride-2 backbone).
  static BevGrid DairV2x();
  // "opv2v", "v2xr", "dair" (case-insensitive); kInvalidArgument naming the options otherwise.
  static StatusOr<BevGrid> FromName(std::string_view name);

  bool operator==(const BevGrid&) const = default;
};

}  // namespace fadelink::core
