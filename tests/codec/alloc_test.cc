// Steady-state encode and decode allocate nothing, and a decode allocates no more than its
// budget (counting_allocator.h counts every allocation and its bytes; own executable, since it
// replaces the global allocator).
#include <catch2/catch.hpp>
#include <tuple>

#include "counting_allocator.h"
#include "fadelink/codec/codec.h"
#include "fadelink/model/compressor.h"
#include "test_util.h"

namespace fadelink::codec {
namespace {

using testing::MakeMaps;
using testing::MakeMeta;
using testing::Maps;

std::unique_ptr<model::LinearCompressor> Linear(int c, int cp) {
  testing::Lcg rng(9);
  core::RowMatrixXf ew(cp, c), dw(c, cp);
  for (int64_t i = 0; i < ew.size(); ++i) ew.data()[i] = rng.Uniform() - 0.5f;
  for (int64_t i = 0; i < dw.size(); ++i) dw.data()[i] = rng.Uniform() - 0.5f;
  auto lc = model::LinearCompressor::FromWeights(ew, Eigen::VectorXf::Zero(cp), dw,
                                                 Eigen::VectorXf::Zero(c));
  REQUIRE(lc.ok());
  return std::move(lc).value();
}

struct Case {
  const char* name;
  EncoderOptions options;
};

// Runs each case over 6 frames until its buffers have grown, then checks 18 more round trips
// (encode, dense decode, sparse decode with expansion) allocate nothing.
void CheckSteadyState(const std::vector<Case>& cases, const core::ChannelCompressor* lc, int c,
                      int h, int w) {
  std::vector<Maps> frames;
  for (uint64_t seed = 1; seed <= 6; ++seed) frames.push_back(MakeMaps(c, h, w, seed));
  const MessageMeta meta = MakeMeta(h, w);
  DecoderOptions dopt;
  dopt.compressor = lc;
  for (const Case& cs : cases) {
    CAPTURE(cs.name, PolicyName(cs.options.policy));
    auto enc = Encoder::Create(cs.options);
    REQUIRE(enc.ok());
    Decoder dec(dopt);
    std::vector<uint8_t> bytes;
    DenseMessage dense;
    SparseMessage sparse;
    EncodeStats stats;
    auto round = [&](const Maps& m) {
      REQUIRE((*enc)->Encode(m.input(), meta, &bytes, &stats).ok());
      REQUIRE(dec.DecodeDense(bytes, &dense, Channels::kExpanded).ok());
      REQUIRE(dec.DecodeSparse(bytes, &sparse, Channels::kExpanded).ok());
    };
    for (int rep = 0; rep < 2; ++rep)
      for (const Maps& m : frames) round(m);
    const int64_t before = AllocationCount();
    for (int rep = 0; rep < 3; ++rep)
      for (const Maps& m : frames) round(m);
    CHECK(AllocationCount() - before == 0);
  }
}

TEST_CASE("encoder and decoder allocate nothing per message in steady state", "[codec]") {
  const int c = 64, h = 48, w = 88;
  auto lc = Linear(c, 8);
  std::vector<Case> cases;
  for (Policy p : {Policy::kTopK, Policy::kFadeLead, Policy::kDense}) {
    EncoderOptions o;
    o.policy = p;
    o.ratio = 0.05f;
    cases.push_back({"fixed ratio", o});
  }
  EncoderOptions t;
  t.policy = Policy::kThreshold;  // k varies from frame to frame
  t.threshold = 0.97f;
  t.ratio = 1.0f;
  t.quant = Quant::kInt8;
  t.compressor = lc.get();
  t.zstd_level = 1;
  cases.push_back({"threshold + compressor + zstd", t});
  EncoderOptions b;
  b.policy = Policy::kFadeLead;
  b.ratio = 1.0f;
  b.byte_budget = 4000;
  b.compressor = lc.get();
  cases.push_back({"rate control", b});

  CheckSteadyState(cases, lc.get(), c, h, w);
}

// core::GaussianSmooth keeps its kernel per thread, so the smoothing policies allocate nothing.
TEST_CASE("smoothing policies allocate nothing per message in steady state", "[codec]") {
  std::vector<Case> cases;
  for (Policy p : {Policy::kWhere2comm, Policy::kCosdh}) {
    EncoderOptions o;
    o.policy = p;
    o.ratio = 0.05f;
    cases.push_back({"smoothed", o});
  }
  CheckSteadyState(cases, nullptr, 64, 48, 88);
}

// Issue 19: a 31 KB message claiming 1000 x 1000 cells of 256 fp32 channels made the decoder
// allocate 3 GB although each buffer was under its 1 GiB cap. Counted here, not timed: the bytes
// the decoder asks for while decoding, through every allocator (ASan's malloc hook included).
TEST_CASE("a decode allocates no more than its budget, a refused one nothing", "[codec]") {
  // Slack for what the budget leaves out: error messages and Eigen's alignment padding.
  constexpr int64_t kSlack = 64 * 1024;
  SparseMessage sparse;
  DenseMessage dense;
  Decoder dec;
  const auto tiny = testing::AmplifiedMessage(4, 4, 2);
  REQUIRE(dec.DecodeSparse(tiny, &sparse, Channels::kCoded).ok());  // the zstd context, once
  const auto big = testing::AmplifiedMessage(1000, 1000, 256);
  int64_t before = AllocatedBytes();
  CHECK(dec.DecodeSparse(big, &sparse, Channels::kCoded).code() == StatusCode::kResourceExhausted);
  CHECK(dec.DecodeDense(big, &dense, Channels::kCoded).code() == StatusCode::kResourceExhausted);
  CHECK(AllocatedBytes() - before < kSlack);

  // Messages of growing shapes through one decoder whose budget fits the largest: each decode
  // allocates at most the budget, however much its predecessors left behind.
  const size_t budget = DecodeBudget(96, 128, 64);
  DecoderOptions o;
  o.max_decode_bytes = budget;
  Decoder bounded(o);
  SparseMessage s2;
  DenseMessage d2;
  REQUIRE(bounded.DecodeSparse(tiny, &s2, Channels::kCoded).ok());
  for (auto [h, w, c] : {std::tuple{32, 32, 8}, {64, 96, 64}, {96, 128, 32}, {96, 128, 64}}) {
    CAPTURE(h, w, c);
    const auto m = testing::AmplifiedMessage(h, w, c);
    before = AllocatedBytes();
    REQUIRE(bounded.DecodeSparse(m, &s2, Channels::kCoded).ok());
    CHECK(AllocatedBytes() - before <= static_cast<int64_t>(budget) + kSlack);
    before = AllocatedBytes();
    REQUIRE(bounded.DecodeDense(m, &d2, Channels::kCoded).ok());
    CHECK(AllocatedBytes() - before <= static_cast<int64_t>(budget) + kSlack);
  }
  // Twice the channels the budget is for is refused and allocates nothing.
  const auto wide = testing::AmplifiedMessage(96, 128, 128);
  before = AllocatedBytes();
  CHECK(bounded.DecodeDense(wide, &d2, Channels::kCoded).code() == StatusCode::kResourceExhausted);
  CHECK(AllocatedBytes() - before < kSlack);
}

}  // namespace
}  // namespace fadelink::codec
