#include <algorithm>
#include <catch2/catch.hpp>
#include <cmath>
#include <numeric>
#include <optional>

#include "fadelink/codec/advanced.h"
#include "fadelink/core/ops.h"
#include "test_util.h"

namespace fadelink::codec {
namespace {

using testing::MakeMaps;
using testing::Maps;

// Reference ranking: stable sort by descending score keeps ties in cell order.
std::vector<int32_t> Reference(const std::vector<float>& score, int64_t cap,
                               std::optional<float> threshold = std::nullopt,
                               const std::vector<bool>* eligible = nullptr) {
  std::vector<int32_t> idx;
  for (int32_t i = 0; i < static_cast<int32_t>(score.size()); ++i) {
    if (eligible && !(*eligible)[i]) continue;
    if (threshold && !(score[i] > *threshold)) continue;
    idx.push_back(i);
  }
  std::stable_sort(idx.begin(), idx.end(),
                   [&](int32_t a, int32_t b) { return score[a] > score[b]; });
  if (static_cast<int64_t>(idx.size()) > cap) idx.resize(cap);
  return idx;
}

std::vector<float> Plane(const core::Tensor& t) {
  return std::vector<float>(t.data(), t.data() + t.size());
}

Selection Run(const EncoderOptions& options, const EncodeInput& input) {
  auto encoder = Encoder::Create(options);
  REQUIRE(encoder.ok());
  Selection sel;
  REQUIRE((*encoder)->Select(input, &sel).ok());
  return sel;
}

TEST_CASE("topk keeps floor(ratio * H * W) cells, ties broken by cell index", "[codec]") {
  Maps m = MakeMaps(4, 6, 10);
  // Many ties: confidence quantised to 4 levels.
  for (int64_t i = 0; i < 60; ++i)
    m.confidence.data()[i] = std::floor(m.confidence.data()[i] * 4) / 4;
  EncoderOptions o;
  o.policy = Policy::kTopK;
  o.ratio = 0.25f;  // 15 cells
  const Selection sel = Run(o, m.input());
  CHECK(sel.selected == 15);
  CHECK(sel.ranking == Reference(Plane(m.confidence), 15));
  // Reproducible.
  CHECK(Run(o, m.input()).ranking == sel.ranking);
}

TEST_CASE("the cell count of a ratio is the decimal ratio's floor (float ratios below it)",
          "[codec]") {
  EncoderOptions o;
  o.policy = Policy::kTopK;
  // DAIR-V2X 126 x 50: 0.01f * 6300 is 62.9999986 in float arithmetic, 63 meant.
  Maps dair = MakeMaps(2, 50, 126);
  o.ratio = 0.01f;
  CHECK(Run(o, dair.input()).selected == 63);
  Maps small = MakeMaps(2, 10, 10);
  o.ratio = 0.29f;  // 0.28999999 * 100
  CHECK(Run(o, small.input()).selected == 29);
  o.ratio = 0.295f;  // a genuine fraction still rounds down
  CHECK(Run(o, small.input()).selected == 29);
  o.ratio = 1.0f;
  CHECK(Run(o, small.input()).selected == 100);
}

TEST_CASE("CellsForRatio is the exact floor of the typed four-digit ratio on the OPV2V grid",
          "[codec]") {
  // 176 x 48 = 8448 cells. The old floor(double(r) * HW * (1 + 1e-6)) sent one cell too many at
  // 32 of these ratios, e.g. 0.2558 -> 2161 and 0.5799 -> 4899.
  constexpr int64_t kCells = 176 * 48;
  for (int n = 0; n <= 10000; ++n)
    REQUIRE(CellsForRatio(static_cast<float>(n / 10000.0), kCells) == n * kCells / 10000);
  CHECK(CellsForRatio(0.2558f, kCells) == 2160);
  CHECK(CellsForRatio(0.3183f, kCells) == 2688);
  CHECK(CellsForRatio(0.4491f, kCells) == 3793);
  CHECK(CellsForRatio(0.5799f, kCells) == 4898);
  CHECK(CellsForRatio(0.01f, 6300) == 63);  // the float is 0.0099999998
  CHECK(CellsForRatio(1e-30f, kCells) == 0);
  CHECK(CellsForRatio(-0.5f, kCells) == 0);
  CHECK(CellsForRatio(std::nanf(""), kCells) == 0);
  CHECK(CellsForRatio(2.0f, kCells) == kCells);
  CHECK(CellsForRatio(0.5f, int64_t{1} << 62) == int64_t{1} << 61);
  // Selection sends exactly that many.
  EncoderOptions o;
  o.policy = Policy::kTopK;
  Maps opv2v = MakeMaps(2, 48, 176);
  o.ratio = 0.2558f;
  CHECK(Run(o, opv2v.input()).selected == 2160);
  o.ratio = 0.5799f;
  CHECK(Run(o, opv2v.input()).selected == 4898);
}

TEST_CASE("threshold selects score > t capped by ratio; default t = 0.5", "[codec]") {
  Maps m = MakeMaps(2, 8, 8, 3);
  EncoderOptions o;
  o.policy = Policy::kThreshold;
  o.ratio = 1.0f;
  Selection sel = Run(o, m.input());
  CHECK(sel.ranking == Reference(Plane(m.confidence), 64, 0.5f));
  o.threshold = 0.9f;
  o.ratio = 0.05f;  // cap 3
  sel = Run(o, m.input());
  CHECK(sel.ranking == Reference(Plane(m.confidence), 3, 0.9f));
  // topk with a threshold is threshold mode too.
  o.policy = Policy::kTopK;
  CHECK(Run(o, m.input()).ranking == sel.ranking);
}

TEST_CASE("where2comm ranks Gaussian-smoothed confidence, request-aware with the receiver's",
          "[codec]") {
  Maps m = MakeMaps(2, 12, 16, 5);
  core::Tensor smoothed;
  core::GaussianSmooth(m.confidence, 5, 1.0f, &smoothed);
  std::vector<float> score = Plane(smoothed);
  EncoderOptions o;
  o.policy = Policy::kWhere2comm;
  o.ratio = 0.1f;  // 19
  EncodeInput in = m.input();
  in.receiver_confidence = {};
  CHECK(Run(o, in).ranking == Reference(score, 19));
  o.threshold = 0.01f;
  o.ratio = 1.0f;
  CHECK(Run(o, in).ranking == Reference(score, 192, 0.01f));
  // Request-aware: (1 - receiver confidence) * smoothed confidence.
  for (size_t i = 0; i < score.size(); ++i) score[i] *= 1.0f - m.receiver_confidence.data()[i];
  o.threshold.reset();
  o.ratio = 0.1f;
  CHECK(Run(o, m.input()).ranking == Reference(score, 19));
}

TEST_CASE("cosdh sends cells the receiver sees with < 4 points, ranked by smoothed confidence",
          "[codec]") {
  Maps m = MakeMaps(2, 10, 10, 9);
  core::Tensor smoothed;
  core::GaussianSmooth(m.confidence, 5, 1.0f, &smoothed);
  std::vector<bool> demand(100);
  for (int i = 0; i < 100; ++i) demand[i] = m.receiver_density.data()[i] < 4.0f;
  EncoderOptions o;
  o.policy = Policy::kCosdh;
  o.ratio = 0.2f;
  const Selection sel = Run(o, m.input());
  CHECK(sel.ranking == Reference(Plane(smoothed), 20, std::nullopt, &demand));
  for (int32_t c : sel.ranking) CHECK(m.receiver_density.data()[c] < 4.0f);
}

TEST_CASE("fadelead ranks (1 - minmax(density)) * confidence", "[codec]") {
  Maps m = MakeMaps(2, 9, 11, 11);
  std::vector<float> score(99);
  const float* d = m.density.data();
  const float lo = *std::min_element(d, d + 99), hi = *std::max_element(d, d + 99);
  for (int i = 0; i < 99; ++i) score[i] = (1.0f - (d[i] - lo) / (hi - lo)) * m.confidence.data()[i];
  EncoderOptions o;
  o.policy = Policy::kFadeLead;
  o.ratio = 0.1f;  // 9
  const Selection sel = Run(o, m.input());
  CHECK(sel.selected == 9);
  CHECK(sel.ranking == Reference(score, 9));
}

TEST_CASE("cbp: foreground then background mined by max cosine to the anchors", "[codec]") {
  const int c = 8, h = 10, w = 12, n = h * w;
  Maps m = MakeMaps(c, h, w, 21);
  EncoderOptions o;
  o.policy = Policy::kCbp;
  o.ratio = 0.05f;    // 6 foreground cells
  o.cbp.r = 0.1f;     // 12 anchors
  o.cbp.tau = 0.08f;  // 9 mined
  const Selection sel = Run(o, m.input());

  // Reference MineBG, written out naively.
  EncoderOptions fg_only = o;
  fg_only.policy = Policy::kFadeLead;
  const std::vector<int32_t> fg = Run(fg_only, m.input()).ranking;
  REQUIRE(fg.size() == 6);
  std::vector<bool> background(n, true);
  for (int32_t i : fg) background[i] = false;
  std::vector<float> c_bg(n);
  for (int i = 0; i < n; ++i) c_bg[i] = (1.0f - m.confidence.data()[i]) * m.density.data()[i];
  const std::vector<int32_t> anchors = Reference(c_bg, 12, std::nullopt, &background);
  std::vector<bool> pool = background;
  for (int32_t a : anchors) pool[a] = false;
  auto feature = [&](int cell, int ch) { return m.features.data()[ch * n + cell]; };
  std::vector<float> sim(n, -2.0f);
  for (int p = 0; p < n; ++p) {
    if (!pool[p]) continue;
    for (int32_t a : anchors) {
      double dot = 0, np = 0, na = 0;
      for (int ch = 0; ch < c; ++ch) {
        dot += double(feature(p, ch)) * feature(a, ch);
        np += double(feature(p, ch)) * feature(p, ch);
        na += double(feature(a, ch)) * feature(a, ch);
      }
      sim[p] = std::max(sim[p], static_cast<float>(dot / std::sqrt(np * na)));
    }
  }
  const std::vector<int32_t> mined = Reference(sim, 9, std::nullopt, &pool);
  std::vector<int32_t> expected = fg;
  expected.insert(expected.end(), mined.begin(), mined.end());
  CHECK(sel.selected == 15);
  REQUIRE(sel.ranking.size() == expected.size());
  // Same set; order may differ only where float rounding of the cosine swaps near-ties.
  CHECK(std::equal(fg.begin(), fg.end(), sel.ranking.begin()));
  std::vector<int32_t> a(sel.ranking.begin() + 6, sel.ranking.end()), b(mined);
  std::sort(a.begin(), a.end());
  std::sort(b.begin(), b.end());
  CHECK(a == b);

  SECTION("no anchors (r * H * W < 1): foreground only") {
    o.cbp.r = 0.005f;
    const Selection s = Run(o, m.input());
    CHECK(s.ranking == fg);
    CHECK(s.selected == 6);
  }
  SECTION("budget mode ranks the whole pool after the foreground") {
    o.cbp.budget_mode = true;
    o.byte_budget = 100000;
    const Selection s = Run(o, m.input());
    CHECK(s.selected == n - 12);  // everything but the anchors
    CHECK(std::equal(sel.ranking.begin(), sel.ranking.begin() + 6, s.ranking.begin()));
  }
}

TEST_CASE("curriculum schedule follows the paper: r0 * gamma^(epoch / 5), then 0", "[codec]") {
  const CurriculumSchedule s;  // 0.1, 0.8, every 5 epochs
  CHECK(s.RatioAt(0) == Approx(0.1f));
  CHECK(s.RatioAt(4) == Approx(0.1f));
  CHECK(s.RatioAt(5) == Approx(0.08f));
  CHECK(s.RatioAt(12) == Approx(0.064f));
  // 0.1 * 0.8^n < 1e-3 from n = 21, i.e. epoch 105.
  CHECK(s.RatioAt(104) > 0.0f);
  CHECK(s.RatioAt(105) == 0.0f);
  const CurriculumSchedule t(0.2f, 0.5f, 2, 0.05f);
  CHECK(t.RatioAt(3) == Approx(0.1f));
  CHECK(t.RatioAt(6) == 0.0f);  // 0.025 < floor
}

TEST_CASE("dense sends every cell, none sends nothing, neither needs confidence", "[codec]") {
  Maps m = MakeMaps(2, 4, 5);
  EncodeInput in{m.features, {}, {}, {}, {}};
  EncoderOptions o;
  o.policy = Policy::kDense;
  Selection sel = Run(o, in);
  std::vector<int32_t> all(20);
  std::iota(all.begin(), all.end(), 0);
  CHECK(sel.ranking == all);
  CHECK(sel.selected == 20);
  o.policy = Policy::kNone;
  sel = Run(o, in);
  CHECK(sel.ranking.empty());
  CHECK(sel.selected == 0);
}

TEST_CASE("selection input errors carry specific codes", "[codec]") {
  Maps m = MakeMaps(2, 4, 5);
  EncoderOptions o;
  o.policy = Policy::kFadeLead;
  auto enc = Encoder::Create(o);
  REQUIRE(enc.ok());
  Selection sel;
  EncodeInput in = m.input();
  in.density = {};
  CHECK((*enc)->Select(in, &sel).code() == StatusCode::kInvalidArgument);
  in = m.input();
  in.confidence = {};
  CHECK((*enc)->Select(in, &sel).code() == StatusCode::kInvalidArgument);
  core::Tensor wrong(1, 5, 4);
  in = m.input();
  in.confidence = wrong;
  CHECK((*enc)->Select(in, &sel).code() == StatusCode::kShapeMismatch);
  m.confidence.data()[3] = std::nanf("");
  CHECK((*enc)->Select(m.input(), &sel).code() == StatusCode::kInvalidArgument);
  m.confidence.data()[3] = 0.5f;
  m.density.data()[7] = INFINITY;
  CHECK((*enc)->Select(m.input(), &sel).code() == StatusCode::kInvalidArgument);
  core::Tensor empty(2, 0, 5);
  in = {empty, {}, {}, {}, {}};
  CHECK((*enc)->Select(in, &sel).code() == StatusCode::kInvalidArgument);
  o.policy = Policy::kCosdh;
  REQUIRE((*enc)->SetOptions(o).ok());
  const Maps fresh = MakeMaps(2, 4, 5);  // the views borrow it: it must outlive them
  in = fresh.input();
  in.receiver_density = {};
  CHECK((*enc)->Select(in, &sel).code() == StatusCode::kInvalidArgument);

  o.ratio = 1.5f;
  CHECK(Encoder::Create(o).status().code() == StatusCode::kInvalidArgument);
  o.ratio = 0.1f;
  o.zstd_level = 99;
  CHECK(Encoder::Create(o).status().code() == StatusCode::kInvalidArgument);
  o.zstd_level = 0;
  o.threshold = NAN;
  CHECK(Encoder::Create(o).status().code() == StatusCode::kInvalidArgument);
}

TEST_CASE("confidence_fn supplies the map when the input has none", "[codec]") {
  Maps m = MakeMaps(3, 6, 6, 4);
  EncoderOptions o;
  o.policy = Policy::kTopK;
  o.ratio = 0.25f;
  int calls = 0;
  o.confidence_fn = [&](core::ConstTensorView f, core::Tensor* conf) {
    ++calls;
    conf->Resize({1, f.height(), f.width()});
    std::copy(m.confidence.data(), m.confidence.data() + 36, conf->data());
    return OkStatus();
  };
  EncodeInput in = m.input();
  in.confidence = {};
  CHECK(Run(o, in).ranking == Reference(Plane(m.confidence), 9));
  CHECK(calls == 1);
}

}  // namespace
}  // namespace fadelink::codec
