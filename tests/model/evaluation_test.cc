#include "fadelink/model/evaluation.h"

#include <algorithm>
#include <catch2/catch.hpp>
#include <cmath>
#include <string>

#include "model_golden.h"

namespace fadelink::model {
namespace {

std::vector<core::Box3d> Boxes(const std::vector<float>& rows, const std::vector<float>* scores) {
  std::vector<core::Box3d> out(rows.size() / 7);
  for (size_t i = 0; i < out.size(); ++i) {
    const float* r = rows.data() + 7 * i;
    out[i] = core::Box3d{r[0], r[1], r[2], r[3], r[4], r[5], r[6], scores ? (*scores)[i] : 0.0f};
  }
  return out;
}

TEST_CASE("AP evaluator reproduces the Python VOC AP exactly", "[model]") {
  auto file = core::testing::OpenGolden("ap.safetensors");
  const int frames = std::stoi(file->metadata().at("frames"));
  ApEvaluator eval;
  for (int f = 0; f < frames; ++f) {
    const std::string p = "input.frame" + std::to_string(f) + ".";
    const std::vector<float> scores = core::testing::ReadValues(*file, p + "score");
    eval.AddFrame(Boxes(core::testing::ReadValues(*file, p + "det"), &scores),
                  Boxes(core::testing::ReadValues(*file, p + "gt"), nullptr));
  }
  CHECK(eval.ground_truth_count() > 20);
  // The reference's float64 values, printed with repr: equal to the last bit.
  const double want[] = {std::stod(file->metadata().at("ap30")),
                         std::stod(file->metadata().at("ap50")),
                         std::stod(file->metadata().at("ap70"))};
  for (size_t i = 0; i < 3; ++i) {
    CAPTURE(i, eval.AveragePrecision(i), want[i]);
    CHECK(eval.AveragePrecision(i) == want[i]);
  }
  CHECK(want[0] > want[2]);  // the data is not degenerate
  CHECK(*eval.AveragePrecisionAt(0.5) == want[1]);
  CHECK(eval.AveragePrecisionAt(0.6).status().code() == StatusCode::kNotFound);
}

TEST_CASE("AP evaluator with score bins equals the exact AP when no two detections share a bin",
          "[model]") {
  auto file = core::testing::OpenGolden("ap.safetensors");
  const int frames = std::stoi(file->metadata().at("frames"));
  ApEvaluator exact, fine({0.3, 0.5, 0.7}, 1 << 20), coarse({0.3, 0.5, 0.7}, 4);
  int serial = 0;
  for (int f = 0; f < frames; ++f) {
    const std::string p = "input.frame" + std::to_string(f) + ".";
    std::vector<float> scores = core::testing::ReadValues(*file, p + "score");
    // The reference data has deliberate score ties; separate them by more than a fine bin.
    for (float& sc : scores) sc = std::min(1.0f, sc + static_cast<float>(++serial) * 2e-6f);
    const auto det = Boxes(core::testing::ReadValues(*file, p + "det"), &scores);
    const auto gt = Boxes(core::testing::ReadValues(*file, p + "gt"), nullptr);
    for (ApEvaluator* e : {&exact, &fine, &coarse}) e->AddFrame(det, gt);
  }
  CHECK(fine.detection_count() == exact.detection_count());
  CHECK(fine.ground_truth_count() == exact.ground_truth_count());
  for (size_t i = 0; i < 3; ++i) {
    CAPTURE(i, fine.AveragePrecision(i), coarse.AveragePrecision(i), exact.AveragePrecision(i));
    CHECK(fine.AveragePrecision(i) == Approx(exact.AveragePrecision(i)).margin(1e-12));
    // Four bins lump most detections together: still an AP, but not the exact one.
    CHECK(coarse.AveragePrecision(i) >= 0.0);
    CHECK(coarse.AveragePrecision(i) <= 1.0);
  }
  CHECK(std::abs(coarse.AveragePrecision(0) - exact.AveragePrecision(0)) > 1e-4);
}

TEST_CASE("AP evaluator with score bins treats a bin as tied scores", "[model]") {
  const core::Box3d car{0, 0, -1, 4, 2, 1.5f, 0, 0};
  core::Box3d other = car, tp = car, fp = car;
  other.x = 20;
  fp.x = 40;  // matches nothing
  const core::Box3d gt[] = {car, other};
  // FP at 0.61 above TP at 0.6: exact rec [0, 0.5], prec [0, 0.5] -> AP 0.25.
  tp.score = 0.6f;
  fp.score = 0.61f;
  const core::Box3d dets[] = {tp, fp};
  ApEvaluator exact, same_bin({0.5}, 10), own_bins({0.5}, 100);
  for (ApEvaluator* e : {&exact, &same_bin, &own_bins}) e->AddFrame(dets, gt);
  CHECK(exact.AveragePrecision(0) == Approx(0.25));
  CHECK(own_bins.AveragePrecision(0) == Approx(0.25));
  // One bin [0.6, 0.7): one step to recall 0.5 at precision 1/2.
  CHECK(same_bin.AveragePrecision(0) == Approx(0.25));
  // TP above FP in one bin: exact 0.5, binned the bin's precision 1/2 -> 0.25.
  tp.score = 0.65f;
  const core::Box3d dets2[] = {tp, fp};
  ApEvaluator exact2, same_bin2({0.5}, 10);
  exact2.AddFrame(dets2, gt);
  same_bin2.AddFrame(dets2, gt);
  CHECK(exact2.AveragePrecision(0) == Approx(0.5));
  CHECK(same_bin2.AveragePrecision(0) == Approx(0.25));
  // Scores outside [0, 1] land in the end bins; Reset empties the bins.
  core::Box3d high = car;
  high.score = 1.5f;
  const core::Box3d one[] = {high};
  same_bin2.Reset();
  CHECK(same_bin2.detection_count() == 0);
  CHECK(same_bin2.AveragePrecision(0) == 0.0);
  same_bin2.AddFrame(one, gt);
  CHECK(same_bin2.detection_count() == 1);
  CHECK(same_bin2.AveragePrecision(0) == Approx(0.5));
}

TEST_CASE("AP evaluator on hand-made frames", "[model]") {
  const core::Box3d car{0, 0, -1, 4, 2, 1.5f, 0, 0};
  core::Box3d other = car;
  other.x = 20;
  ApEvaluator eval;
  CHECK(eval.AveragePrecision(0) == 0.0);  // no ground truth at all
  SECTION("perfect detections give AP 1") {
    core::Box3d d1 = car, d2 = other;
    d1.score = 0.9f;
    d2.score = 0.8f;
    const core::Box3d gt[] = {car, other};
    const core::Box3d dets[] = {d1, d2};
    eval.AddFrame(dets, gt);
    for (size_t i = 0; i < 3; ++i) CHECK(eval.AveragePrecision(i) == 1.0);
  }
  SECTION("a duplicate is a false positive, a miss caps recall") {
    core::Box3d d1 = car, dup = car;
    d1.score = 0.9f;
    dup.score = 0.8f;
    dup.x = 0.1f;
    const core::Box3d gt[] = {car, other};
    const core::Box3d dets[] = {d1, dup};
    eval.AddFrame(dets, gt);
    // rec [0.5, 0.5], prec [1, 0.5]: AP = 0.5 * 1.
    CHECK(eval.AveragePrecision(1) == 0.5);
    CHECK(eval.detection_count() == 2);
  }
  SECTION("the global sort interleaves frames by score") {
    core::Box3d fp = other;
    fp.score = 0.95f;
    core::Box3d tp = car;
    tp.score = 0.5f;
    const core::Box3d gt[] = {car};
    const core::Box3d frame1[] = {fp};
    const core::Box3d frame2[] = {tp};
    eval.AddFrame(frame1, {});
    eval.AddFrame(frame2, gt);
    // Sorted: FP (0.95), TP (0.5): rec [0, 1], prec [0, 0.5] -> AP 0.5.
    CHECK(eval.AveragePrecision(0) == 0.5);
    eval.Reset();
    CHECK(eval.ground_truth_count() == 0);
  }
}

TEST_CASE("AP evaluator: global and frame order give different AP on hand-made frames", "[model]") {
  const core::Box3d a{0, 0, -1, 4, 2, 1.5f, 0, 0};
  core::Box3d b = a, far = a;
  b.x = 20;
  far.x = 60;  // IoU 0 with both
  core::Box3d d1 = a, d2 = far, d3 = b;
  d1.score = 0.5f;  // frame 1: a TP at 0.5
  d2.score = 0.9f;  // frame 2: an FP at 0.9, then a TP at 0.8
  d3.score = 0.8f;
  const core::Box3d gt1[] = {a}, gt2[] = {b};
  const core::Box3d frame1[] = {d1}, frame2[] = {d2, d3};
  for (ApSort sort : {ApSort::kGlobal, ApSort::kFrame}) {
    for (int bins : {0, 64}) {
      ApEvaluator eval({0.3, 0.5, 0.7}, bins, sort);
      CHECK(eval.sort() == sort);
      eval.AddFrame(frame1, gt1);
      eval.AddFrame(frame2, gt2);
      // #GT 2. Global: FP(.9) TP(.8) TP(.5): rec [0, .5, 1], prec [0, 1/2, 2/3]; envelope
      // 2/3 everywhere: AP = .5 * 2/3 + .5 * 2/3 = 2/3.
      // Frame: TP(.5) FP(.9) TP(.8): rec [.5, .5, 1], prec [1, 1/2, 2/3]; envelope
      // [1, 2/3, 2/3]: AP = .5 * 1 + .5 * 2/3 = 5/6.
      const double want = sort == ApSort::kGlobal ? 2.0 / 3.0 : 5.0 / 6.0;
      for (size_t i = 0; i < 3; ++i) {
        CAPTURE(ApSortName(sort), bins, i);
        CHECK(eval.AveragePrecision(i) == Approx(want).epsilon(1e-15));
      }
      // Bins cannot keep frame order: frame order keeps TP bits and no bins.
      CHECK(eval.score_bins() == (sort == ApSort::kFrame ? 0 : bins));
      eval.Reset();
      CHECK(eval.detection_count() == 0);
      CHECK(eval.AveragePrecision(0) == 0.0);
    }
  }
  CHECK(std::string(ApSortName(ApSort::kFrame)) == "frame");
  CHECK(ParseApSort("global").value() == ApSort::kGlobal);
  CHECK(ParseApSort("frame").value() == ApSort::kFrame);
  CHECK(ParseApSort("heal").status().code() == StatusCode::kInvalidArgument);
}

TEST_CASE("AP evaluator range filter drops boxes by their BEV corners, not centres", "[model]") {
  const EvalRange opv2v = EvalRange::Opv2v();
  const core::Box3d a{0, 0, -1, 4, 2, 1.5f, 0, 0};
  core::Box3d edge = a, touch = a, outside = a;
  edge.x = 140;  // centre inside, front corners at x = 142 > 140.8: dropped
  touch.y = 38;  // w 4, yaw 0: corners at y = 40 exactly, kept (bounds included)
  touch.w = 4;
  outside.x = 150;
  CHECK(opv2v.Contains(a));
  CHECK_FALSE(opv2v.Contains(edge));
  CHECK(opv2v.Contains(touch));
  CHECK_FALSE(opv2v.Contains(outside));
  core::Box3d rotated = a;
  rotated.y = 38.5f;  // corners at y = 39.5 along the axes, beyond 40 when turned 45 degrees
  CHECK(opv2v.Contains(rotated));
  rotated.yaw = static_cast<float>(M_PI / 4);
  CHECK_FALSE(opv2v.Contains(rotated));

  core::Box3d d_a = a, d_edge = edge, d_out = outside;
  d_out.score = 0.95f;  // an FP outside the range
  d_a.score = 0.9f;
  d_edge.score = 0.8f;
  const core::Box3d gt[] = {a, edge, touch};
  const uint8_t marked[] = {0, 1, 1};
  const core::Box3d dets[] = {d_out, d_a, d_edge};
  ApEvaluator all;
  all.AddFrame(dets, gt, marked);
  // Unfiltered: #GT 3, FP TP TP: rec [0, 1/3, 2/3], prec [0, 1/2, 2/3] -> AP 2/3 * 2/3 = 4/9.
  CHECK(all.AveragePrecision(0) == Approx(4.0 / 9.0).epsilon(1e-15));
  CHECK(all.marked_count() == 2);
  ApEvaluator ranged;
  ranged.set_range(opv2v);
  REQUIRE(ranged.range().has_value());
  ranged.AddFrame(dets, gt, marked);
  // Filtered: GT {a, touch}, detections {d_a}: rec [1/2], prec [1] -> AP 1/2; edge's mark goes
  // with it.
  CHECK(ranged.ground_truth_count() == 2);
  CHECK(ranged.detection_count() == 1);
  CHECK(ranged.marked_count() == 1);
  CHECK(ranged.AveragePrecision(0) == 0.5);
  CHECK(ranged.MarkedRecall(0) == 0.0);
}

TEST_CASE("AP evaluator matches the Python OpenCOOD reference in both sort modes and ranges",
          "[model]") {
  // tests/python/make_ap_opencood.py wrote the file with training/fadelead/boxes.py.
  auto file = core::testing::OpenGolden("ap_opencood.safetensors");
  const int frames = std::stoi(file->metadata().at("frames"));
  for (ApSort sort : {ApSort::kGlobal, ApSort::kFrame}) {
    for (bool ranged : {false, true}) {
      ApEvaluator eval({0.3, 0.5, 0.7}, 0, sort);
      if (ranged) eval.set_range(EvalRange::Opv2v());
      for (int f = 0; f < frames; ++f) {
        const std::string p = "input.frame" + std::to_string(f) + ".";
        const std::vector<float> scores = core::testing::ReadValues(*file, p + "score");
        eval.AddFrame(Boxes(core::testing::ReadValues(*file, p + "det"), &scores),
                      Boxes(core::testing::ReadValues(*file, p + "gt"), nullptr));
      }
      const std::string key = std::string("ap_") + ApSortName(sort) + (ranged ? "_range_" : "_");
      const char* thr[] = {"30", "50", "70"};
      for (size_t i = 0; i < 3; ++i) {
        const double want = std::stod(file->metadata().at(key + thr[i]));
        CAPTURE(key + thr[i], eval.AveragePrecision(i), want);
        CHECK(std::abs(eval.AveragePrecision(i) - want) <= 1e-12);
      }
    }
  }
}

TEST_CASE("AP evaluator counts the recall of marked targets with the same matching", "[model]") {
  const core::Box3d car{0, 0, -1, 4, 2, 1.5f, 0, 0};
  core::Box3d hidden = car, far = car;
  hidden.x = 20;
  far.x = 40;
  const core::Box3d gt[] = {car, hidden, far};
  const uint8_t marked[] = {0, 1, 1};  // hidden and far are marked (the ego does not see them)
  core::Box3d d_car = car, d_hidden = hidden, d_dup = car;
  d_car.score = 0.9f;
  d_hidden.score = 0.4f;
  d_hidden.x += 1.5f;  // IoU 5 / 11 = 0.45 with its target: a TP at 0.3 only
  d_dup.score = 0.95f;
  d_dup.y = 0.1f;
  for (int bins : {0, 1 << 14}) {
    ApEvaluator eval({0.3, 0.5}, bins);
    CHECK(eval.MarkedRecall(0) == 0.0);  // nothing marked yet
    const core::Box3d dets[] = {d_car, d_hidden, d_dup};
    eval.AddFrame(dets, gt, marked);
    CHECK(eval.marked_count() == 2);
    CHECK(eval.MarkedRecall(0) == Approx(0.5));  // hidden matched at IoU 0.3; far missed
    CHECK(eval.MarkedRecall(1) == 0.0);
    // Frames without marks add targets but no marked ones.
    const core::Box3d hidden_det[] = {hidden};
    eval.AddFrame(hidden_det, std::span<const core::Box3d>(gt + 1, 1));
    CHECK(eval.marked_count() == 2);
    CHECK(eval.ground_truth_count() == 4);
    eval.Reset();
    CHECK(eval.marked_count() == 0);
    CHECK(eval.MarkedRecall(0) == 0.0);
  }
}

}  // namespace
}  // namespace fadelink::model
