#include "fadelink/agents/perception/warp.h"

#include <Eigen/LU>
#include <algorithm>
#include <array>
#include <cmath>

#include "fadelink/agents/perception/bev_encoder.h"
#include "fadelink/core/ops.h"
#include "fadelink/core/pose.h"

namespace fadelink::agents {

void WarpIntoEgo(core::ConstTensorView neighbour_map, const Eigen::Matrix4d& ego_pose,
                 const Eigen::Matrix4d& neighbour_pose, float cell_size, core::Tensor* out) {
  std::array<float, 16> m;
  core::PoseToRowMajor(core::EgoToNeighbour(ego_pose, neighbour_pose), m.data());
  core::WarpAffine(neighbour_map, m, cell_size, out);
}

namespace {

// Where the centre of sub-cell s of neighbour cell (x, y) lands in the ego grid.
class SubcellMapper {
 public:
  SubcellMapper(const Eigen::Matrix4d& ego_pose, const Eigen::Matrix4d& neighbour_pose,
                const core::BevGrid& grid)
      : grid_(grid), sub_(grid.cell_size() / bev::kSub) {
    const Eigen::Matrix4d to_ego = ego_pose.inverse() * neighbour_pose;  // neighbour -> ego
    r00_ = to_ego(0, 0), r01_ = to_ego(0, 1), r10_ = to_ego(1, 0), r11_ = to_ego(1, 1);
    tx_ = to_ego(0, 3), ty_ = to_ego(1, 3);
  }
  // False when it falls outside the ego grid.
  bool Map(int x, int y, int s, int64_t* cell, int* sub) const {
    constexpr int kS = bev::kSub;
    const int hh = grid_.height(), ww = grid_.width();
    const double px = grid_.x_min + (x * kS + s % kS + 0.5) * sub_;
    const double py = grid_.y_min + (y * kS + s / kS + 0.5) * sub_;
    const double ex = r00_ * px + r01_ * py + tx_, ey = r10_ * px + r11_ * py + ty_;
    const int sx = static_cast<int>(std::floor((ex - grid_.x_min) / sub_));
    const int sy = static_cast<int>(std::floor((ey - grid_.y_min) / sub_));
    if (sx < 0 || sy < 0 || sx >= ww * kS || sy >= hh * kS) return false;
    *cell = int64_t{sy / kS} * ww + sx / kS;
    *sub = (sy % kS) * kS + sx % kS;
    return true;
  }

 private:
  const core::BevGrid& grid_;
  const float sub_;
  double r00_, r01_, r10_, r11_, tx_, ty_;
};

}  // namespace

void RegridSubcells(core::ConstTensorView nb, const Eigen::Matrix4d& ego_pose,
                    const Eigen::Matrix4d& neighbour_pose, const core::BevGrid& grid,
                    core::Tensor* warped) {
  FADELINK_CHECK(nb.channels() >= bev::kGeometric && warped->shape() == nb.shape(),
                 "RegridSubcells needs two BevEncoder maps of one shape");
  const int hh = nb.height(), ww = nb.width();
  const int64_t cells = int64_t{hh} * ww;
  float* out = warped->data();
  std::fill(out, out + int64_t{bev::kLogCount} * cells, 0.0f);  // channels 0..47
  const SubcellMapper mapper(ego_pose, neighbour_pose, grid);
  const float* in = nb.data();
  for (int y = 0; y < hh; ++y)
    for (int x = 0; x < ww; ++x) {
      const int64_t c = int64_t{y} * ww + x;
      if (in[bev::kSeen * cells + c] <= 0.0f) continue;  // nothing sent or seen here
      for (int s = 0; s < bev::kSub * bev::kSub; ++s) {
        const float occ = in[(bev::kOccupancy + s) * cells + c];
        const float ground = in[(bev::kSubGround + s) * cells + c];
        int64_t tc;
        int ts;
        if ((occ <= 0.5f && ground <= 0.5f) || !mapper.Map(x, y, s, &tc, &ts)) continue;
        if (occ > 0.5f) {
          out[(bev::kOccupancy + ts) * cells + tc] = 1.0f;
          float& h = out[(bev::kSubHeight + ts) * cells + tc];
          h = std::max(h, in[(bev::kSubHeight + s) * cells + c]);
        }
        if (ground > 0.5f) out[(bev::kSubGround + ts) * cells + tc] = 1.0f;
      }
    }
}

void SparseNeighbourWarp::Run(const core::SparseMapView& nb, const Eigen::Matrix4d& ego_pose,
                              const Eigen::Matrix4d& neighbour_pose, const core::BevGrid& grid,
                              bool regrid, core::SparseMap* out) {
  std::array<float, 16> m;
  core::PoseToRowMajor(core::EgoToNeighbour(ego_pose, neighbour_pose), m.data());
  core::WarpAffineSparse(nb, m, grid.cell_size(), regrid ? &bilinear_ : out);
  if (!regrid) return;
  FADELINK_CHECK(nb.channels >= bev::kGeometric, "re-gridding needs the BevEncoder's channels");
  // 1. The sub-cells that move (as RegridSubcells).
  const SubcellMapper mapper(ego_pose, neighbour_pose, grid);
  moved_.clear();
  for (int64_t i = 0; i < nb.size(); ++i) {
    const float* row = nb.row(i);
    if (row[bev::kSeen] <= 0.0f) continue;
    const int x = nb.cells[i] % nb.width, y = nb.cells[i] / nb.width;
    for (int s = 0; s < bev::kSub * bev::kSub; ++s) {
      const bool occ = row[bev::kOccupancy + s] > 0.5f, ground = row[bev::kSubGround + s] > 0.5f;
      int64_t tc;
      int ts;
      if ((occ || ground) && mapper.Map(x, y, s, &tc, &ts))
        moved_.push_back({static_cast<int32_t>(tc), ts, row[bev::kSubHeight + s], occ, ground});
    }
  }
  // 2. Output cells: the bilinear footprint plus the cells only re-gridding reaches, in order.
  slot_.assign(static_cast<size_t>(nb.height) * nb.width, -1);
  for (int64_t i = 0; i < bilinear_.size(); ++i) slot_[bilinear_.cells()[i]] = 0;
  extra_.clear();
  for (const Moved& mv : moved_)
    if (slot_[mv.cell] < 0) {
      slot_[mv.cell] = 0;
      extra_.push_back(mv.cell);
    }
  std::sort(extra_.begin(), extra_.end());
  // 3. Merge; channels 0..47 come from the re-gridding only (as RegridSubcells overwrites them).
  const int ch = nb.channels;
  out->Reset(ch, nb.height, nb.width);
  const std::span<const int32_t> warped_cells = bilinear_.cells();
  size_t a = 0, b = 0;
  while (a < warped_cells.size() || b < extra_.size()) {
    const bool from_warp =
        b == extra_.size() || (a < warped_cells.size() && warped_cells[a] < extra_[b]);
    const int32_t cell = from_warp ? warped_cells[a] : extra_[b];
    float* row = out->Append(cell, from_warp ? bilinear_.mask()[a] : 0.0f);
    std::fill(row, row + bev::kLogCount, 0.0f);
    if (from_warp) {
      std::copy(bilinear_.row(a) + bev::kLogCount, bilinear_.row(a) + ch, row + bev::kLogCount);
      ++a;
    } else {
      std::fill(row + bev::kLogCount, row + ch, 0.0f);
      ++b;
    }
    slot_[cell] = static_cast<int32_t>(out->size() - 1);
  }
  // 4. Write the moved sub-cells.
  for (const Moved& mv : moved_) {
    float* row = out->mutable_row(slot_[mv.cell]);
    if (mv.occupied) {
      row[bev::kOccupancy + mv.sub] = 1.0f;
      row[bev::kSubHeight + mv.sub] = std::max(row[bev::kSubHeight + mv.sub], mv.height);
    }
    if (mv.ground) row[bev::kSubGround + mv.sub] = 1.0f;
  }
}

}  // namespace fadelink::agents
