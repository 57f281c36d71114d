#include <catch2/catch.hpp>

#include "fadelink/codec/advanced.h"
#include "fadelink/model/compressor.h"
#include "test_util.h"

namespace fadelink::codec {
namespace {

using testing::MakeMaps;
using testing::MakeMeta;

TEST_CASE("rate control: the largest k in ranking order whose message fits", "[codec]") {
  const int c = 8, h = 24, w = 30;
  const auto m = MakeMaps(c, h, w, 31);
  for (Quant q : {Quant::kFp16, Quant::kInt8}) {
    EncoderOptions o;
    o.policy = Policy::kFadeLead;
    o.ratio = 1.0f;
    o.quant = q;
    auto enc = Encoder::Create(o);
    REQUIRE(enc.ok());
    Selection sel;
    REQUIRE((*enc)->Select(m.input(), &sel).ok());
    for (size_t budget : {size_t{136 + 5 * 8}, size_t{300}, size_t{1000}, size_t{1397},
                          size_t{4096}, size_t{20000}}) {
      CAPTURE(QuantName(q), budget);
      o.byte_budget = budget;
      REQUIRE((*enc)->SetOptions(o).ok());
      std::vector<uint8_t> bytes;
      EncodeStats stats;
      REQUIRE((*enc)->Encode(m.input(), MakeMeta(h, w), &bytes, &stats).ok());
      CHECK(bytes.size() <= budget);
      CHECK(stats.ratio == Approx(double(stats.k) / (h * w)));
      const std::span<const int32_t> r(sel.ranking);
      CHECK((*enc)->EncodedSize(r.first(stats.k), h, w, c) == bytes.size());
      if (stats.k < sel.selected) {
        CHECK(stats.budget_limited);
        CHECK((*enc)->EncodedSize(r.first(stats.k + 1), h, w, c) > budget);
      }
      // Same plan from the standalone function.
      std::vector<int32_t> scratch;
      auto plan = PlanRate(sel.ranking, sel.selected, h, w, c, q, budget, &scratch);
      REQUIRE(plan.ok());
      CHECK(plan->k == stats.k);
      CHECK(plan->bytes == bytes.size());
      CHECK(plan->index_coding == stats.index_coding);
    }
  }
}

TEST_CASE("rate control: a budget below the empty message is resource exhaustion", "[codec]") {
  const auto m = MakeMaps(2, 4, 4);
  EncoderOptions o;
  o.byte_budget = kHeaderSize + kChecksumSize - 1;
  auto enc = Encoder::Create(o);
  REQUIRE(enc.ok());
  std::vector<uint8_t> bytes;
  CHECK((*enc)->Encode(m.input(), MakeMeta(4, 4), &bytes).code() == StatusCode::kResourceExhausted);
  o.byte_budget = kHeaderSize + kChecksumSize;
  REQUIRE((*enc)->SetOptions(o).ok());
  EncodeStats stats;
  REQUIRE((*enc)->Encode(m.input(), MakeMeta(4, 4), &bytes, &stats).ok());
  CHECK(stats.k == 0);
}

TEST_CASE("FadeLead at 1% on the OPV2V grid with C' = 16 fp16 fits the 3,100-byte target",
          "[codec]") {
  const int c = 256, h = 48, w = 176;
  const auto m = MakeMaps(c, h, w, 77);
  testing::Lcg rng(1);
  core::RowMatrixXf ew(16, c), dw(c, 16);
  for (int64_t i = 0; i < ew.size(); ++i) ew.data()[i] = 0.1f * (rng.Uniform() - 0.5f);
  for (int64_t i = 0; i < dw.size(); ++i) dw.data()[i] = 0.1f * (rng.Uniform() - 0.5f);
  auto lc = model::LinearCompressor::FromWeights(ew, Eigen::VectorXf::Zero(16), dw,
                                                 Eigen::VectorXf::Zero(c));
  REQUIRE(lc.ok());
  EncoderOptions o;
  o.policy = Policy::kFadeLead;
  o.ratio = 0.01f;
  o.compressor = lc->get();
  auto enc = Encoder::Create(o);
  REQUIRE(enc.ok());
  std::vector<uint8_t> bytes;
  EncodeStats stats;
  REQUIRE((*enc)->Encode(m.input(), MakeMeta(h, w), &bytes, &stats).ok());
  CHECK(stats.k == 84);
  CHECK(stats.payload_bytes == 84u * 16 * 2);
  CHECK(bytes.size() <= 3100);
}

}  // namespace
}  // namespace fadelink::codec
