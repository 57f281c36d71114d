#include "fadelink/core/box.h"

#include <catch2/catch.hpp>
#include <cmath>
#include <limits>
#include <numbers>

#include "model_golden.h"

namespace fadelink::core {
namespace {

using testing::OpenGolden;

Box3d FromRow(const std::vector<float>& rows, size_t i) {
  const float* r = rows.data() + 7 * i;
  return Box3d{r[0], r[1], r[2], r[3], r[4], r[5], r[6], 0.0f};
}

TEST_CASE("Rotated BEV IoU matches the Python polygon clip", "[core]") {
  auto file = OpenGolden("ap.safetensors");
  const std::vector<float> a = testing::ReadValues(*file, "input.iou_a");
  const std::vector<float> b = testing::ReadValues(*file, "input.iou_b");
  const std::vector<float> want = testing::ReadValues(*file, "output.iou");
  for (size_t i = 0; i < want.size(); ++i) {
    CAPTURE(i);
    CHECK(RotatedBevIou(FromRow(a, i), FromRow(b, i)) == Approx(want[i]).margin(1e-7));
  }
  CHECK(want[1] == 1.0f);
  CHECK(want[2] == 0.0f);
  CHECK(want[3] == Approx(0.25f));
  // Symmetric, and a box rotated by pi is the same rectangle.
  const Box3d p = FromRow(a, 0), q = FromRow(b, 0);
  CHECK(RotatedBevIou(p, q) == Approx(RotatedBevIou(q, p)).epsilon(1e-12));
  Box3d flipped = p;
  flipped.yaw += static_cast<float>(std::numbers::pi);
  CHECK(RotatedBevIou(p, flipped) == Approx(1.0).epsilon(1e-6));
}

TEST_CASE("NMS drops overlaps above the threshold only, highest score first", "[core]") {
  std::vector<Box3d> boxes = {
      {0, 0, 0, 4, 2, 1.5f, 0, 0.5f},
      {0.2f, 0, 0, 4, 2, 1.5f, 0, 0.9f},   // overlaps box 0 heavily, higher score
      {10, 0, 0, 4, 2, 1.5f, 0, 0.3f},     // far away
      {13.4f, 0, 0, 4, 2, 1.5f, 0, 0.2f},  // IoU with box 2: 0.6 / 7.4 < 0.15
  };
  CHECK(NmsRotated(boxes, 0.15) == std::vector<int>{1, 2, 3});
  CHECK(NmsRotated(boxes, 0.15, 2) == std::vector<int>{1});  // top 2 by score before NMS
  CHECK(NmsRotated(boxes, 0.95) == std::vector<int>{1, 0, 2, 3});
  CHECK(NmsRotated({}, 0.15).empty());

  // Equal scores keep index order (as a stable sort); a NaN score ranks last. The list form
  // reuses its vector and gives the same indices.
  boxes[3].score = boxes[2].score;
  boxes[0].score = std::numeric_limits<float>::quiet_NaN();
  std::vector<int> keep = {7, 7, 7, 7, 7, 7};
  NmsRotated(boxes, 0.95, 1000, &keep);
  CHECK(keep == std::vector<int>{1, 2, 3, 0});
  CHECK(NmsRotated(boxes, 0.95) == keep);
  NmsRotated(boxes, 0.15, 1000, &keep);
  CHECK(keep == std::vector<int>{1, 2, 3});
}

}  // namespace
}  // namespace fadelink::core
