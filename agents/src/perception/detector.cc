#include "fadelink/agents/perception/detector.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>

#include "fadelink/agents/perception/bev_encoder.h"

namespace fadelink::agents {
namespace {

// Typical size and largest width of a class (the scene's size ranges, scene.h).
struct Prior {
  float l, w, max_w;
};
Prior ClassPrior(float height) {
  if (height < 1.85f) return {4.3f, 1.8f, 1.95f};  // car
  if (height < 2.7f) return {5.3f, 2.0f, 2.1f};    // van
  return {8.5f, 2.45f, 2.55f};                     // truck
}

}  // namespace

StatusOr<HeuristicDetector> HeuristicDetector::Create(const core::BevGrid& grid,
                                                      const HeuristicDetectorOptions& options) {
  FADELINK_RETURN_IF_ERROR(grid.Validate());
  if (!(options.angle_step_deg > 0 && options.angle_step_deg <= 45))
    return Status(StatusCode::kInvalidArgument,
                  "heuristic detector: angle step must be in (0, 45]");
  if (options.min_subcells < 1)
    return Status(StatusCode::kInvalidArgument, "heuristic detector: min_subcells must be >= 1");
  return HeuristicDetector(grid, options);
}

Status HeuristicDetector::Detect(core::ConstTensorView features, double sensor_height,
                                 std::vector<core::Box3d>* boxes) {
  boxes->clear();
  const int hh = grid_.height(), ww = grid_.width();
  if (features.channels() < bev::kGeometric || features.height() != hh || features.width() != ww)
    return Status(StatusCode::kShapeMismatch,
                  "heuristic detector: features are " + std::to_string(features.channels()) +
                      " x " + std::to_string(features.height()) + " x " +
                      std::to_string(features.width()) + ", need >= 64 x " + std::to_string(hh) +
                      " x " + std::to_string(ww));
  const float* f = features.data();
  MarkOccupied(f);
  label_.assign(occupied_.size(), -1);
  int next_label = 0;
  for (int start = 0; start < static_cast<int>(occupied_.size()); ++start) {
    if (!occupied_[start] || label_[start] >= 0) continue;
    FloodFill(start, next_label++);
    core::Box3d box;
    if (BoxFromComponent(f, sensor_height, &box)) boxes->push_back(box);
  }
  std::stable_sort(boxes->begin(), boxes->end(),
                   [](const core::Box3d& a, const core::Box3d& b) { return a.score > b.score; });
  return OkStatus();
}

// Sub-cells with a point, below tall cells (buildings, poles).
void HeuristicDetector::MarkOccupied(const float* f) {
  constexpr int kS = bev::kSub;
  const int hh = grid_.height(), ww = grid_.width();
  const int ws = ww * kS;
  const int64_t cells = int64_t{hh} * ww;
  occupied_.assign(static_cast<size_t>(hh * kS) * ws, 0);
  for (int y = 0; y < hh; ++y)
    for (int x = 0; x < ww; ++x) {
      const int64_t c = int64_t{y} * ww + x;
      if (f[bev::kLogTall * cells + c] > options_.tall_threshold) continue;
      for (int s = 0; s < kS * kS; ++s)
        if (f[(bev::kOccupancy + s) * cells + c] > options_.occupancy_threshold)
          occupied_[static_cast<size_t>(y * kS + s / kS) * ws + x * kS + s % kS] = 1;
    }
}

// The 8-connected component of occupied sub-cells from `start` into members_, labelled `label`.
void HeuristicDetector::FloodFill(int start, int label) {
  const int hs = grid_.height() * bev::kSub, ws = grid_.width() * bev::kSub;
  members_.clear();
  stack_.assign(1, start);
  label_[start] = label;
  while (!stack_.empty()) {
    const int32_t p = stack_.back();
    stack_.pop_back();
    members_.push_back(p);
    const int py = p / ws, px = p % ws;
    for (int dy = -1; dy <= 1; ++dy)
      for (int dx = -1; dx <= 1; ++dx) {
        const int qy = py + dy, qx = px + dx;
        if (qy < 0 || qx < 0 || qy >= hs || qx >= ws) continue;
        const int32_t q = qy * ws + qx;
        if (occupied_[q] && label_[q] < 0) {
          label_[q] = label;
          stack_.push_back(q);
        }
      }
  }
}

// The box of the component in members_; false when it is too small, too low or too large.
bool HeuristicDetector::BoxFromComponent(const float* f, double sensor_height, core::Box3d* box) {
  constexpr int kS = bev::kSub;
  const int ww = grid_.width(), ws = ww * kS;
  const float sub = grid_.cell_size() / kS;
  const int64_t cells = int64_t{grid_.height()} * ww;
  const int n = static_cast<int>(members_.size());
  if (n < options_.min_subcells) return false;
  // Component statistics: sub-cell centres, highest point, best confidence.
  float top = 0, conf = 0;
  double cx = 0, cy = 0;
  for (int32_t p : members_) {
    const int sy = p / ws, sx = p % ws;
    const int64_t c = int64_t{sy / kS} * ww + sx / kS;
    const int s = (sy % kS) * kS + sx % kS;
    top = std::max(top, f[(bev::kSubHeight + s) * cells + c] * bev::kBandScale);
    conf = std::max(conf, f[bev::kConfidence * cells + c]);
    cx += grid_.x_min + (sx + 0.5) * sub;
    cy += grid_.y_min + (sy + 0.5) * sub;
  }
  if (top < 0.8f) return false;
  cx /= n;
  cy /= n;
  const RectFit fit = FitRectangle(cx, cy);
  return ShapeBox(fit, cx, cy, top, conf, n, sensor_height, box);
}

// Orientation by L-shape fitting's closeness criterion (sub-cells near the rectangle's
// edges score high; robust to the 0.4 m staircase), extents at the best angle; the
// rectangle in the frame rotated by theta about the component's centre (cx, cy).
HeuristicDetector::RectFit HeuristicDetector::FitRectangle(double cx, double cy) {
  const int ws = grid_.width() * bev::kSub;
  const float sub = grid_.cell_size() / bev::kSub;
  double best_score = -1, best_theta = 0;
  double best_u0 = 0, best_u1 = 0, best_v0 = 0, best_v1 = 0;
  for (float deg = 0; deg < 90.0f; deg += options_.angle_step_deg) {
    const double th = deg * M_PI / 180.0, c = std::cos(th), s = std::sin(th);
    double u0 = 1e30, u1 = -1e30, v0 = 1e30, v1 = -1e30;
    proj_.clear();
    for (int32_t p : members_) {
      const double px = grid_.x_min + (p % ws + 0.5) * sub - cx;
      const double py = grid_.y_min + (p / ws + 0.5) * sub - cy;
      const double u = c * px + s * py, v = -s * px + c * py;
      proj_.push_back({static_cast<float>(u), static_cast<float>(v)});
      u0 = std::min(u0, u);
      u1 = std::max(u1, u);
      v0 = std::min(v0, v);
      v1 = std::max(v1, v);
    }
    double closeness = 0;
    for (const auto& [u, v] : proj_) {
      const double du = std::min(u - u0, u1 - u), dv = std::min(v - v0, v1 - v);
      closeness += 1.0 / std::max(std::min(du, dv), 0.1);
    }
    if (closeness > best_score + 1e-9) {
      // Extents between sub-cell centres: an object's edge lies anywhere inside its edge
      // sub-cell, so the centre is the unbiased estimate (padding by the half sub-cell made
      // fully seen vehicles 0.4 m too long and too wide). Thin faces get at least one sub-cell.
      const double pad = 0.5 * sub * 0.5;
      best_score = closeness;
      best_theta = th;
      best_u0 = u0 - pad;
      best_u1 = u1 + pad;
      best_v0 = v0 - pad;
      best_v1 = v1 + pad;
    }
  }
  return {best_theta, best_u0, best_u1, best_v0, best_v1};
}

// The fitted rectangle as a vehicle box: length along the longer side (or along the viewing
// ray when only one short face is seen), grown to the class prior away from the sensor.
// False when it is larger than any vehicle.
bool HeuristicDetector::ShapeBox(const RectFit& fit, double cx, double cy, float top, float conf,
                                 int n, double sensor_height, core::Box3d* out) {
  const double best_theta = fit.theta, best_u0 = fit.u0, best_u1 = fit.u1, best_v0 = fit.v0,
               best_v1 = fit.v1;
  // Box axes: a along yaw (length), b across.
  double ext_u = best_u1 - best_u0, ext_v = best_v1 - best_v0;
  double mid_u = 0.5 * (best_u0 + best_u1), mid_v = 0.5 * (best_v0 + best_v1);
  double ax = std::cos(best_theta), ay = std::sin(best_theta);
  double center_x = cx + ax * mid_u - ay * mid_v, center_y = cy + ay * mid_u + ax * mid_v;
  double len = ext_u, wid = ext_v;
  if (ext_v > ext_u) {
    std::swap(len, wid);
    const double t = ax;
    ax = -ay;
    ay = t;
  }
  if (len > options_.max_length || wid > options_.max_width) return false;
  const Prior prior = ClassPrior(top);
  const double range = std::hypot(center_x, center_y);
  const double rx = range > 1e-6 ? center_x / range : 1.0,
               ry = range > 1e-6 ? center_y / range : 0.0;
  if (len <= prior.w + 1.0) {
    // One short face (its staircase of sub-cells included): the vehicle extends along the
    // viewing ray.
    const double along_a = std::fabs(ax * rx + ay * ry);
    if (along_a < std::sqrt(0.5)) {
      std::swap(len, wid);
      const double t = ax;
      ax = -ay;
      ay = t;
    }
  }
  // Grow the unseen sides away from the sensor.
  auto grow = [&](double* extent, double need, double dir_x, double dir_y) {
    if (*extent >= need) return;
    const double sign = (dir_x * center_x + dir_y * center_y) >= 0 ? 1.0 : -1.0;
    const double shift = 0.5 * (need - *extent) * sign;
    center_x += dir_x * shift;
    center_y += dir_y * shift;
    *extent = need;
  };
  grow(&len, prior.l, ax, ay);
  grow(&wid, prior.w, -ay, ax);
  // No wider than the class allows: a fused map holds two outlines of one vehicle, each
  // staircased and re-gridded at 0.4 m, whose union overshoots on both sides (fused boxes
  // came out 0.37 m too wide on average, which halved fused AP70).
  wid = std::min(wid, double{prior.max_w});

  core::Box3d box;
  box.x = static_cast<float>(center_x);
  box.y = static_cast<float>(center_y);
  box.h = top;
  box.z = static_cast<float>(top / 2 - sensor_height);
  box.l = static_cast<float>(len);
  box.w = static_cast<float>(wid);
  box.yaw = static_cast<float>(std::atan2(ay, ax));
  box.score = static_cast<float>((1.0 - std::exp(-n / 6.0)) * (0.5 + 0.5 * conf));
  *out = box;
  return true;
}

}  // namespace fadelink::agents
