#include "fadelink/core/sparse_map.h"

#include <algorithm>
#include <cmath>
#include <string>

#include "fadelink/core/ops.h"
#include "warp_grid.h"

namespace fadelink::core {

Status ValidateSparseMap(const SparseMapView& map) {
  if (map.channels < 0 || map.height < 0 || map.width < 0) {
    return Status(StatusCode::kInvalidArgument, "sparse map has a negative dimension");
  }
  const int64_t hw = int64_t{map.height} * map.width;
  const int64_t k = map.size();
  if (!map.mask.empty() && static_cast<int64_t>(map.mask.size()) != k) {
    return Status(StatusCode::kInvalidArgument,
                  "sparse map has " + std::to_string(k) + " cells but " +
                      std::to_string(map.mask.size()) + " mask values");
  }
  if (k > 0 && map.channels > 0 && map.values == nullptr) {
    return Status(StatusCode::kInvalidArgument, "sparse map has cells but no values");
  }
  for (int64_t i = 0; i < k; ++i) {
    const int32_t cell = map.cells[i];
    if (cell < 0 || cell >= hw) {
      return Status(StatusCode::kInvalidArgument, "sparse map cell " + std::to_string(i) + " = " +
                                                      std::to_string(cell) + " is outside the " +
                                                      std::to_string(map.height) + " x " +
                                                      std::to_string(map.width) + " map");
    }
    if (i > 0 && cell <= map.cells[i - 1]) {
      return Status(StatusCode::kInvalidArgument,
                    "sparse map cells are not strictly increasing at " + std::to_string(i));
    }
  }
  return OkStatus();
}

void ScatterSparse(const SparseMapView& map, Tensor* dense, Tensor* mask) {
  const int64_t hw = int64_t{map.height} * map.width;
  dense->Resize(map.shape());
  dense->SetZero();
  for (int64_t i = 0; i < map.size(); ++i) {
    const float* row = map.row(i);
    float* dst = dense->data() + map.cells[i];
    for (int ch = 0; ch < map.channels; ++ch) dst[ch * hw] = row[ch];
  }
  if (mask != nullptr) {
    mask->Resize({1, map.height, map.width});
    mask->SetZero();
    for (int64_t i = 0; i < map.size(); ++i) mask->data()[map.cells[i]] = map.mask_at(i);
  }
}

namespace {

// An output cell of the sparse warp: its tap weights and the input rows they read (-1: not sent).
struct TouchedCell {
  int32_t cell;
  float w[4];
  int32_t row[4];
};

struct SparseWarpScratch {
  std::vector<int32_t> row_of;  // H * W: input row of a sent cell, -1 elsewhere (kept so)
  std::vector<uint8_t> seen;    // H * W: candidate already tested (kept all zero between calls)
  std::vector<int32_t> tested;
  std::vector<TouchedCell> touched;
  std::vector<float> zero_row;
  Tensor dense, dense_mask, warped, warped_mask, indicator, warped_indicator;  // degenerate maps
};

// H or W below 2: WarpAffine samples cell by cell; warp the scattered maps densely (tiny maps)
// and list the cells an indicator of the sent cells reaches.
void WarpDegenerate(const SparseMapView& in, std::span<const float, 16> t, float cell_size,
                    SparseWarpScratch* s, SparseMap* out) {
  ScatterSparse(in, &s->dense, &s->dense_mask);
  s->indicator.Resize(s->dense_mask.shape());
  s->indicator.SetZero();
  for (int32_t cell : in.cells) s->indicator.data()[cell] = 1.0f;
  WarpAffine(s->dense, t, cell_size, &s->warped);
  WarpAffine(s->dense_mask, t, cell_size, &s->warped_mask);
  WarpAffine(s->indicator, t, cell_size, &s->warped_indicator);
  const int64_t hw = s->indicator.size();
  for (int64_t cell = 0; cell < hw; ++cell) {
    if (s->warped_indicator.data()[cell] == 0.0f) continue;
    float* row = out->Append(static_cast<int32_t>(cell), s->warped_mask.data()[cell]);
    for (int ch = 0; ch < in.channels; ++ch) row[ch] = s->warped.data()[ch * hw + cell];
  }
}

// Output cell -> taps exactly as WarpAffine computes them; kept (in s->touched) when a tap with
// non-zero weight reads a sent cell (s->row_of).
void TestCell(const internal::WarpGrid& grid, int h, int wd, int32_t cell, SparseWarpScratch* s) {
  double x, y;
  grid.SamplePoint(cell / wd, cell % wd, &x, &y);
  const internal::WarpTap tap = internal::MakeWarpTap(x, y, h, wd);
  TouchedCell t{cell, {}, {}};
  const int32_t offsets[4] = {0, 1, wd, wd + 1};
  bool any = false;
  for (int q = 0; q < 4; ++q) {
    t.w[q] = tap.w[q];
    t.row[q] = s->row_of[tap.base + offsets[q]];
    any |= tap.w[q] != 0.0f && t.row[q] >= 0;
  }
  if (any) s->touched.push_back(t);
}

// The output cells that read a sent cell, in increasing order, into s->touched.
void FindTouchedCells(const SparseMapView& in, const internal::WarpGrid& grid,
                      SparseWarpScratch* s) {
  const int h = in.height, wd = in.width;
  const int64_t hw = int64_t{h} * wd;
  const int32_t k = static_cast<int32_t>(in.size());
  s->tested.clear();
  s->touched.clear();
  // The grid is affine in (j, i): x = x0 + xj j + xi i, y = y0 + yj j + yi i. A sent cell (sx, sy)
  // gets non-zero weight only from sample points with |x - sx| < 1 and |y - sy| < 1, so the
  // candidates are the output cells inside the inverse image of that square.
  double x0, y0, x1, y1, x2, y2;
  grid.SamplePoint(0, 0, &x0, &y0);
  grid.SamplePoint(0, 1, &x1, &y1);
  grid.SamplePoint(1, 0, &x2, &y2);
  const double xj = x1 - x0, yj = y1 - y0, xi = x2 - x0, yi = y2 - y0;
  const double det = xj * yi - xi * yj;
  if (!(std::abs(det) > 1e-9)) {  // singular transform: test every output cell
    for (int32_t cell = 0; cell < hw; ++cell) TestCell(grid, h, wd, cell, s);
  } else {
    constexpr double kSlack = 1e-6;  // the exact test decides; this only widens the box
    for (int32_t r = 0; r < k; ++r) {
      const double sx = in.cells[r] % wd, sy = in.cells[r] / wd;
      double j_lo = 1e300, j_hi = -1e300, i_lo = 1e300, i_hi = -1e300;
      for (int corner = 0; corner < 4; ++corner) {
        const double dx = sx + (corner & 1 ? 1.0 : -1.0) - x0;
        const double dy = sy + (corner & 2 ? 1.0 : -1.0) - y0;
        const double j = (yi * dx - xi * dy) / det;
        const double i = (xj * dy - yj * dx) / det;
        j_lo = std::min(j_lo, j), j_hi = std::max(j_hi, j);
        i_lo = std::min(i_lo, i), i_hi = std::max(i_hi, i);
      }
      // Clamp in double before converting (a translation far off the map gives huge values).
      const double jb = std::max(0.0, std::ceil(j_lo - kSlack));
      const double je = std::min(wd - 1.0, std::floor(j_hi + kSlack));
      const double ib = std::max(0.0, std::ceil(i_lo - kSlack));
      const double ie = std::min(h - 1.0, std::floor(i_hi + kSlack));
      if (!(jb <= je && ib <= ie)) continue;
      for (int i = static_cast<int>(ib); i <= static_cast<int>(ie); ++i) {
        for (int j = static_cast<int>(jb); j <= static_cast<int>(je); ++j) {
          const int32_t cell = i * wd + j;
          if (s->seen[cell]) continue;
          s->seen[cell] = 1;
          s->tested.push_back(cell);
          TestCell(grid, h, wd, cell, s);
        }
      }
    }
    for (int32_t cell : s->tested) s->seen[cell] = 0;
    std::sort(s->touched.begin(), s->touched.end(),
              [](const TouchedCell& a, const TouchedCell& b) { return a.cell < b.cell; });
  }
}

// WarpAffine's sum over the touched cells' taps into *out.
void SumTouchedCells(const SparseMapView& in, SparseWarpScratch* s, SparseMap* out) {
  const int c = in.channels;
  // WarpAffine's sum (WarpSum), with a zero row for the taps that were not sent.
  s->zero_row.assign(c, 0.0f);
  for (const TouchedCell& t : s->touched) {
    const float* p[4];
    float m[4];
    for (int q = 0; q < 4; ++q) {
      p[q] = t.row[q] >= 0 ? in.row(t.row[q]) : s->zero_row.data();
      m[q] = t.row[q] >= 0 ? in.mask_at(t.row[q]) : 0.0f;
    }
    const float mask = internal::WarpSum(t.w[0], t.w[1], t.w[2], t.w[3], m[0], m[1], m[2], m[3]);
    float* dst = out->Append(t.cell, mask);
    const float w0 = t.w[0], w1 = t.w[1], w2 = t.w[2], w3 = t.w[3];
    const float* __restrict p0 = p[0], * __restrict p1 = p[1], * __restrict p2 = p[2], * __restrict p3 = p[3];
    for (int ch = 0; ch < c; ++ch) {
      dst[ch] = internal::WarpSum(w0, w1, w2, w3, p0[ch], p1[ch], p2[ch], p3[ch]);
    }
  }
}

}  // namespace

void WarpAffineSparse(const SparseMapView& in, std::span<const float, 16> ego_to_neighbor,
                      float cell_size, SparseMap* out) {
  FADELINK_CHECK(cell_size > 0.0f, "WarpAffineSparse: cell size must be positive");
  const int c = in.channels, h = in.height, wd = in.width;
  out->Reset(c, h, wd);
  const int64_t hw = int64_t{h} * wd;
  if (hw == 0 || in.size() == 0) return;
  thread_local SparseWarpScratch s;
  if (h < 2 || wd < 2) {
    WarpDegenerate(in, ego_to_neighbor, cell_size, &s, out);
    return;
  }
  if (s.row_of.size() < static_cast<size_t>(hw)) {
    s.row_of.resize(hw, -1);
    s.seen.resize(hw, 0);
  }
  const int32_t k = static_cast<int32_t>(in.size());
  for (int32_t r = 0; r < k; ++r) {
    FADELINK_CHECK(in.cells[r] >= 0 && in.cells[r] < hw, "WarpAffineSparse: cell outside the map");
    s.row_of[in.cells[r]] = r;
  }
  FindTouchedCells(in, internal::WarpGrid(ego_to_neighbor, cell_size, h, wd), &s);
  for (int32_t r = 0; r < k; ++r) s.row_of[in.cells[r]] = -1;
  SumTouchedCells(in, &s, out);
}

}  // namespace fadelink::core
