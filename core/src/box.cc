#include "fadelink/core/box.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <numeric>

namespace fadelink::core {
namespace {

using Point = std::array<double, 2>;

double Cross(const Point& a, const Point& b, const Point& p) {
  return (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0]);
}

double Area(std::span<const Point> poly) {
  double twice = 0.0;
  for (size_t i = 0; i < poly.size(); ++i) {
    const Point& p = poly[i];
    const Point& q = poly[(i + 1) % poly.size()];
    twice += p[0] * q[1] - q[0] * p[1];
  }
  return std::fabs(twice) * 0.5;
}

// Sutherland-Hodgman: clips `subject` by each edge of the counter-clockwise convex `clip`.
// Two rectangles give at most 8 vertices.
int ClipConvex(std::span<const Point, 4> subject, std::span<const Point, 4> clip,
               std::array<Point, 16>* out) {
  std::array<Point, 16> buffer;
  std::array<Point, 16>* in = &buffer;
  std::copy(subject.begin(), subject.end(), in->begin());
  int n_in = 4;
  std::array<Point, 16>* cur = out;
  for (int e = 0; e < 4 && n_in > 0; ++e) {
    const Point& a = clip[e];
    const Point& b = clip[(e + 1) % 4];
    int n_out = 0;
    for (int j = 0; j < n_in; ++j) {
      const Point& p = (*in)[j];
      const Point& q = (*in)[(j + 1) % n_in];
      const double sp = Cross(a, b, p), sq = Cross(a, b, q);
      if (sp >= 0) (*cur)[n_out++] = p;
      if ((sp >= 0) != (sq >= 0)) {
        const double t = sp / (sp - sq);
        (*cur)[n_out++] = {p[0] + t * (q[0] - p[0]), p[1] + t * (q[1] - p[1])};
      }
    }
    std::swap(in, cur);
    n_in = n_out;
  }
  if (in != out) std::copy(in->begin(), in->begin() + n_in, out->begin());
  return n_in;
}

}  // namespace

std::array<Point, 4> BevCorners(const Box3d& box) {
  const double c = std::cos(double{box.yaw}), s = std::sin(double{box.yaw});
  const double hl = double{box.l} / 2, hw = double{box.w} / 2;
  const double dx[4] = {hl, -hl, -hl, hl};
  const double dy[4] = {hw, hw, -hw, -hw};
  std::array<Point, 4> corners;
  for (int i = 0; i < 4; ++i) {
    corners[i] = {box.x + dx[i] * c - dy[i] * s, box.y + dx[i] * s + dy[i] * c};
  }
  return corners;
}

double RotatedBevIou(const Box3d& a, const Box3d& b) {
  const std::array<Point, 4> pa = BevCorners(a), pb = BevCorners(b);
  std::array<Point, 16> inter;
  const int n = ClipConvex(pa, pb, &inter);
  const double ia = n >= 3 ? Area(std::span<const Point>(inter.data(), n)) : 0.0;
  const double uni = Area(pa) + Area(pb) - ia;
  return uni > 0 ? ia / uni : 0.0;
}

std::vector<int> NmsRotated(std::span<const Box3d> boxes, double iou_threshold, int top) {
  std::vector<int> keep;
  NmsRotated(boxes, iou_threshold, top, &keep);
  return keep;
}

void NmsRotated(std::span<const Box3d> boxes, double iou_threshold, int top,
                std::vector<int>* keep) {
  std::vector<int>& order = *keep;
  order.resize(boxes.size());
  std::iota(order.begin(), order.end(), 0);
  // Ties broken by index give stable_sort's order without its temporary buffer.
  const auto rank = [&](int i) {
    const float s = boxes[i].score;
    return std::isnan(s) ? -std::numeric_limits<float>::infinity() : s;
  };
  std::sort(order.begin(), order.end(),
            [&](int i, int j) { return rank(i) > rank(j) || (rank(i) == rank(j) && i < j); });
  if (top >= 0 && order.size() > static_cast<size_t>(top)) order.resize(top);
  // Suppressed entries become -1; the kept ones move to the front (they are not read again).
  size_t kept = 0;
  for (size_t i = 0; i < order.size(); ++i) {
    const int a = order[i];
    if (a < 0) continue;
    order[kept++] = a;
    for (size_t j = i + 1; j < order.size(); ++j) {
      if (order[j] >= 0 && RotatedBevIou(boxes[a], boxes[order[j]]) > iou_threshold) order[j] = -1;
    }
  }
  order.resize(kept);
}

}  // namespace fadelink::core
