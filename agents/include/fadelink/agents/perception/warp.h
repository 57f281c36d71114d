// A neighbour's BEV map moved into the ego's grid: the bilinear warp of whole cells
// (core::WarpAffine) and the exact re-gridding of the BevEncoder's sub-cell channels, dense and
// sparse. Poses are world-from-sensor (core/pose.h).
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <vector>

#include "fadelink/core/bev_grid.h"
#include "fadelink/core/sparse_map.h"
#include "fadelink/core/tensor.h"

namespace fadelink::agents {

// Warps a neighbour's C x H x W map (or 1 x H x W mask) into the ego's grid (core::WarpAffine).
void WarpIntoEgo(core::ConstTensorView neighbour_map, const Eigen::Matrix4d& ego_pose,
                 const Eigen::Matrix4d& neighbour_pose, float cell_size, core::Tensor* out);
// The BevEncoder's sub-cell channels (occupancy, height, ground: 0..47) are positions inside a
// cell in the sender's orientation, which a bilinear warp of whole cells cannot rotate. This
// re-grids them exactly: every set sub-cell of the neighbour's map is moved, as a point, into
// the ego frame and written into the ego sub-cell it falls in (height by max), overwriting
// channels 0..47 of `warped` (the WarpAffine output of the same map). Needs >= 64 channels.
void RegridSubcells(core::ConstTensorView neighbour_map, const Eigen::Matrix4d& ego_pose,
                    const Eigen::Matrix4d& neighbour_pose, const core::BevGrid& grid,
                    core::Tensor* warped);

// The sparse neighbour path: a neighbour's sent cells (codec::SparseMessage::map(), in its
// frame) -> its contribution in the ego frame as listed cells. At every cell it equals the dense
// path on the scattered map: WarpIntoEgo, then RegridSubcells when `regrid`, with the mask of
// WarpIntoEgo of the sent-cell mask (0 at cells only the re-gridding reaches); unlisted cells are
// 0 there. Cost grows with the cells sent, not with H x W x C. Reusable scratch: one per thread.
class SparseNeighbourWarp {
 public:
  // REQUIRES: `neighbour` valid (core::ValidateSparseMap) on `grid`'s H x W; with `regrid`
  // >= bev::kGeometric channels.
  void Run(const core::SparseMapView& neighbour, const Eigen::Matrix4d& ego_pose,
           const Eigen::Matrix4d& neighbour_pose, const core::BevGrid& grid, bool regrid,
           core::SparseMap* out);

 private:
  struct Moved {  // one re-gridded sub-cell
    int32_t cell;
    int32_t sub;
    float height;
    bool occupied, ground;
  };
  core::SparseMap bilinear_;
  std::vector<Moved> moved_;
  std::vector<int32_t> slot_, extra_;
};

}  // namespace fadelink::agents
