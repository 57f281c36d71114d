#include "fadelink/model/detection.h"

#include <catch2/catch.hpp>
#include <cmath>
#include <numbers>

#include "model_golden.h"

namespace fadelink::model {
namespace {

using core::testing::OpenGolden;
using core::testing::ReadGolden;

// The golden files' grid: [-16, 16] x [-9.6, 9.6], 1.6 m cells -> 20 x 12.
core::BevGrid TestGrid() {
  core::BevGrid g;
  g.x_min = -16.0f;
  g.x_max = 16.0f;
  g.y_min = -9.6f;
  g.y_max = 9.6f;
  return g;
}

core::Box3d FromRow(const std::vector<float>& rows, size_t i) {
  const float* r = rows.data() + 7 * i;
  return core::Box3d{r[0], r[1], r[2], r[3], r[4], r[5], r[6], 0.0f};
}

void CheckBoxNear(const core::Box3d& got, const core::Box3d& want) {
  const float got_v[] = {got.x, got.y, got.z, got.l, got.w, got.h, got.yaw};
  const float want_v[] = {want.x, want.y, want.z, want.l, want.w, want.h, want.yaw};
  for (int k = 0; k < 7; ++k) {
    CAPTURE(k, got_v[k], want_v[k]);
    CHECK(std::fabs(got_v[k] - want_v[k]) <= 1e-5f * std::max(1.0f, std::fabs(want_v[k])));
  }
}

TEST_CASE("Detection head decodes, thresholds and suppresses exactly as the reference", "[model]") {
  auto file = OpenGolden("detection.safetensors");
  auto head = DetectionHead::Load(*file, "", TestGrid());
  REQUIRE(head.ok());
  CHECK(head->anchors() == 2);
  CHECK(head->has_direction());
  const core::Tensor features = ReadGolden(*file, "input.features");

  std::vector<core::Box3d> candidates;
  REQUIRE(head->Decode(features, &candidates).ok());
  const std::vector<float> want = core::testing::ReadValues(*file, "output.candidates");
  const std::vector<float> want_scores =
      core::testing::ReadValues(*file, "output.candidate_scores");
  REQUIRE(candidates.size() == want_scores.size());
  REQUIRE(candidates.size() > 50);
  for (size_t i = 0; i < candidates.size(); ++i) {
    CAPTURE(i);
    CheckBoxNear(candidates[i], FromRow(want, i));
    CHECK(std::fabs(candidates[i].score - want_scores[i]) <= 1e-6f);
  }

  // NMS on the reference's own candidates keeps the same rows, in the same order.
  std::vector<core::Box3d> reference(want_scores.size());
  for (size_t i = 0; i < reference.size(); ++i) {
    reference[i] = FromRow(want, i);
    reference[i].score = want_scores[i];
  }
  const std::vector<int32_t> kept = core::testing::ReadInt32(*file, "output.kept");
  const std::vector<int> nms = core::NmsRotated(reference, 0.15);
  CHECK(std::vector<int32_t>(nms.begin(), nms.end()) == kept);
  CHECK(kept.size() < candidates.size());

  std::vector<core::Box3d> boxes;
  REQUIRE(head->Detect(features, &boxes).ok());
  const std::vector<float> want_boxes = core::testing::ReadValues(*file, "output.boxes");
  const std::vector<float> want_box_scores = core::testing::ReadValues(*file, "output.scores");
  REQUIRE(boxes.size() == kept.size());
  for (size_t i = 0; i < boxes.size(); ++i) {
    CAPTURE(i);
    CheckBoxNear(boxes[i], FromRow(want_boxes, i));
    CHECK(std::fabs(boxes[i].score - want_box_scores[i]) <= 1e-6f);
  }
}

TEST_CASE("Detection head without a direction head keeps the regressed yaw", "[model]") {
  auto file = OpenGolden("detection.safetensors");
  // A checkpoint without dir_head: copy the other tensors.
  core::SafetensorsWriter writer;
  for (const char* name :
       {"cls_head.weight", "cls_head.bias", "reg_head.weight", "reg_head.bias"}) {
    const core::TensorInfo* info = file->Find(name);
    REQUIRE(info != nullptr);
    REQUIRE(writer.Add(name, info->dtype, info->shape, info->bytes).ok());
  }
  const std::vector<uint8_t> bytes = writer.Serialize();
  auto nodir = core::SafetensorsFile::FromBuffer(bytes);
  REQUIRE(nodir.ok());
  auto head = DetectionHead::Load(**nodir, "", TestGrid());
  REQUIRE(head.ok());
  CHECK_FALSE(head->has_direction());
  std::vector<core::Box3d> candidates;
  REQUIRE(head->Decode(ReadGolden(*file, "input.features"), &candidates).ok());
  const std::vector<float> want = core::testing::ReadValues(*file, "output.nodir_candidates");
  REQUIRE(candidates.size() * 7 == want.size());
  for (size_t i = 0; i < candidates.size(); ++i) CheckBoxNear(candidates[i], FromRow(want, i));
  std::vector<core::Box3d> boxes;
  REQUIRE(head->Detect(ReadGolden(*file, "input.features"), &boxes).ok());
  CHECK(boxes.size() == core::testing::ReadInt32(*file, "output.nodir_kept").size());
}

TEST_CASE("Detection golden comparison detects a perturbed regression weight", "[model]") {
  const std::vector<uint8_t> bytes =
      core::testing::PerturbedCopy("detection.safetensors", "reg_head.weight", 2, 1.05f);
  auto file = core::SafetensorsFile::FromBuffer(bytes);
  REQUIRE(file.ok());
  auto head = DetectionHead::Load(**file, "", TestGrid());
  REQUIRE(head.ok());
  std::vector<core::Box3d> candidates;
  REQUIRE(head->Decode(ReadGolden(**file, "input.features"), &candidates).ok());
  const std::vector<float> want = core::testing::ReadValues(**file, "output.candidates");
  REQUIRE(candidates.size() * 7 == want.size());
  double worst = 0;
  for (size_t i = 0; i < candidates.size(); ++i) {
    worst = std::max(worst, double(std::fabs(candidates[i].x - want[7 * i])));
  }
  CAPTURE(worst);
  CHECK(worst > 1e-4);
}

TEST_CASE("Detection head load and input errors", "[model]") {
  auto file = OpenGolden("detection.safetensors");
  auto missing = DetectionHead::Load(*file, "head.", TestGrid());
  REQUIRE_FALSE(missing.ok());
  CHECK(missing.status().code() == StatusCode::kNotFound);
  core::BevGrid bad = TestGrid();
  bad.voxel_size = 0;
  CHECK(DetectionHead::Load(*file, "", bad).status().code() == StatusCode::kInvalidArgument);
  DetectionOptions options;
  options.score_threshold = 1.5f;
  CHECK(DetectionHead::Load(*file, "", TestGrid(), options).status().code() ==
        StatusCode::kInvalidArgument);
  auto head = DetectionHead::Load(*file, "", core::BevGrid::Opv2v());
  REQUIRE(head.ok());
  std::vector<core::Box3d> boxes;
  CHECK(head->Detect(ReadGolden(*file, "input.features"), &boxes).code() ==
        StatusCode::kShapeMismatch);
}

TEST_CASE("OpenCOOD linspace anchors span [min + voxel, max - voxel]", "[model]") {
  // Zero regression and a saturated score: each candidate sits on its anchor.
  core::SafetensorsWriter writer;
  const int c = 2;
  std::vector<float> cls_w(2 * c, 0.0f), cls_b(2, 10.0f), reg_w(14 * c, 0.0f), reg_b(14, 0.0f);
  REQUIRE(writer.AddFloat("cls_head.weight", {2, c, 1, 1}, cls_w).ok());
  REQUIRE(writer.AddFloat("cls_head.bias", {2}, cls_b).ok());
  REQUIRE(writer.AddFloat("reg_head.weight", {14, c, 1, 1}, reg_w).ok());
  REQUIRE(writer.AddFloat("reg_head.bias", {14}, reg_b).ok());
  const std::vector<uint8_t> bytes = writer.Serialize();
  auto file = core::SafetensorsFile::FromBuffer(bytes);
  REQUIRE(file.ok());
  DetectionOptions options;
  options.centres = AnchorCentres::kOpenCoodLinspace;
  auto head = DetectionHead::Load(**file, "", TestGrid(), options);
  REQUIRE(head.ok());
  std::vector<core::Box3d> candidates;
  REQUIRE(head->Decode(core::Tensor(c, 12, 20), &candidates).ok());
  REQUIRE(candidates.size() == 12 * 20 * 2);
  CHECK(candidates.front().x == Approx(-15.6f));
  CHECK(candidates.front().y == Approx(-9.2f));
  CHECK(candidates.back().x == Approx(15.6f));
  CHECK(candidates.back().y == Approx(9.2f));
  CHECK(candidates[1].yaw == Approx(std::numbers::pi / 2));
  CHECK(candidates[0].l == Approx(3.9f));
  CHECK(candidates[0].z == Approx(-1.0f));

  auto centred = DetectionHead::Load(**file, "", TestGrid());
  REQUIRE(centred.ok());
  REQUIRE(centred->Decode(core::Tensor(c, 12, 20), &candidates).ok());
  CHECK(candidates.front().x == Approx(-15.2f));
  CHECK(candidates.back().y == Approx(8.8f));
}

}  // namespace
}  // namespace fadelink::model
