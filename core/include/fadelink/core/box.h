// Rotated 3D boxes and their BEV geometry: what the detection head outputs, the codec's
// object-list format carries and the AP evaluator matches. Kept apart from the head so the codec
// needs no part of the model runtime.
#pragma once

#include <array>
#include <span>
#include <vector>

namespace fadelink::core {

// A 3D box, centre (x, y, z) in metres, length along the heading yaw (radians, about z).
struct Box3d {
  float x = 0, y = 0, z = 0;
  float l = 0, w = 0, h = 0;
  float yaw = 0;
  float score = 0;
};

// BEV corners, counter-clockwise, in double.
std::array<std::array<double, 2>, 4> BevCorners(const Box3d& box);
// Intersection over union of the two BEV rectangles (convex polygon clipping, double).
// 0 when the union is empty.
double RotatedBevIou(const Box3d& a, const Box3d& b);

// Indices of the boxes kept by rotated NMS, in descending score order (stable; a NaN score
// ranks last).
std::vector<int> NmsRotated(std::span<const Box3d> boxes, double iou_threshold, int top = 1000);
// The same into `keep`, which is also the working list: allocation-free once it has capacity
// for boxes.size() indices.
void NmsRotated(std::span<const Box3d> boxes, double iou_threshold, int top,
                std::vector<int>* keep);

}  // namespace fadelink::core
