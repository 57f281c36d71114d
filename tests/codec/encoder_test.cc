#include <catch2/catch.hpp>
#include <cmath>

#include "fadelink/codec/advanced.h"
#include "fadelink/core/half.h"
#include "fadelink/model/compressor.h"
#include "test_util.h"

namespace fadelink::codec {
namespace {

using testing::MakeMaps;
using testing::MakeMeta;
using testing::Maps;

std::unique_ptr<Encoder> MakeEncoder(const EncoderOptions& o) {
  auto e = Encoder::Create(o);
  REQUIRE(e.ok());
  return std::move(e).value();
}

TEST_CASE(
    "Encode into a caller-owned span: same bytes as the vector form, bounded by "
    "MaxEncodedSize",
    "[codec]") {
  const int c = 8, h = 12, w = 10;
  const Maps m = MakeMaps(c, h, w);
  const MessageMeta meta = MakeMeta(h, w);
  for (int zstd_level : {0, 3}) {
    CAPTURE(zstd_level);
    EncoderOptions o;
    o.ratio = 0.3f;
    o.zstd_level = zstd_level;
    auto enc = MakeEncoder(o);
    std::vector<uint8_t> want;
    REQUIRE(enc->Encode(m.input(), meta, &want).ok());

    std::vector<uint8_t> buffer(MaxEncodedSize(h, w, c, o.quant), 0xee);
    size_t written = 0;
    EncodeStats stats;
    REQUIRE(enc->Encode(m.input(), meta, std::span<uint8_t>(buffer), &written, &stats).ok());
    CHECK(written == want.size());
    CHECK(stats.total_bytes == written);
    CHECK(std::equal(want.begin(), want.end(), buffer.begin()));

    // A buffer one byte short of the uncompressed message is refused.
    const size_t raw = kHeaderSize + stats.index_bytes + stats.payload_bytes + kChecksumSize;
    std::vector<uint8_t> small(raw - 1);
    CHECK(enc->Encode(m.input(), meta, std::span<uint8_t>(small), &written).code() ==
          StatusCode::kResourceExhausted);
  }
}

// Largest error the quantisation may introduce for a value v in a channel spanning [lo, hi].
float Bound(Quant q, float v, float lo, float hi) {
  switch (q) {
    case Quant::kFp32:
      return 0.0f;
    case Quant::kFp16:
      return std::fabs(v) * 0x1p-11f + 0x1p-25f;
    case Quant::kBf16:
      return std::fabs(v) * 0x1p-8f;
    case Quant::kInt8:
      return (std::max(hi, 0.0f) - std::min(lo, 0.0f)) / 510.0f * 1.001f;
  }
  return 0.0f;
}

std::unique_ptr<model::LinearCompressor> RandomLinear(int c, int cp, uint64_t seed) {
  testing::Lcg rng(seed);
  core::RowMatrixXf ew(cp, c), dw(c, cp);
  Eigen::VectorXf eb(cp), db(c);
  for (int64_t i = 0; i < ew.size(); ++i) ew.data()[i] = rng.Uniform() - 0.5f;
  for (int64_t i = 0; i < dw.size(); ++i) dw.data()[i] = rng.Uniform() - 0.5f;
  for (int i = 0; i < cp; ++i) eb[i] = rng.Uniform() - 0.5f;
  for (int i = 0; i < c; ++i) db[i] = rng.Uniform() - 0.5f;
  auto lc = model::LinearCompressor::FromWeights(ew, eb, dw, db);
  REQUIRE(lc.ok());
  return std::move(lc).value();
}

TEST_CASE("every policy and quantisation round-trips within the quantisation bound", "[codec]") {
  const int c = 6, h = 12, w = 20;
  const Maps m = MakeMaps(c, h, w, 17);
  const MessageMeta meta = MakeMeta(h, w);
  Decoder decoder;
  for (Policy p : {Policy::kNone, Policy::kDense, Policy::kTopK, Policy::kThreshold,
                   Policy::kWhere2comm, Policy::kCosdh, Policy::kFadeLead, Policy::kCbp}) {
    for (Quant q : {Quant::kFp32, Quant::kFp16, Quant::kBf16, Quant::kInt8}) {
      CAPTURE(PolicyName(p), QuantName(q));
      EncoderOptions o;
      o.policy = p;
      o.quant = q;
      o.ratio = 0.1f;
      auto enc = MakeEncoder(o);
      Selection sel;
      REQUIRE(enc->Select(m.input(), &sel).ok());
      std::vector<int32_t> expected(sel.ranking.begin(), sel.ranking.begin() + sel.selected);
      std::sort(expected.begin(), expected.end());

      std::vector<uint8_t> bytes;
      EncodeStats stats;
      REQUIRE(enc->Encode(m.input(), meta, &bytes, &stats).ok());
      CHECK(stats.total_bytes == bytes.size());
      CHECK(stats.k == static_cast<int64_t>(expected.size()));
      CHECK(bytes.size() <= MaxEncodedSize(h, w, c, q));

      SparseMessage sparse;
      REQUIRE(decoder.DecodeSparse(bytes, &sparse, Channels::kCoded).ok());
      CHECK(sparse.cells == expected);
      CHECK(sparse.channels == c);
      const MessageHeader& hd = sparse.header;
      CHECK(hd.policy == p);
      CHECK(hd.quant == q);
      CHECK(hd.meta.sender == meta.sender);
      CHECK(hd.meta.sequence == meta.sequence);
      CHECK(hd.meta.stamp_ns == meta.stamp_ns);
      CHECK(hd.meta.pose == meta.pose);
      CHECK(hd.meta.grid == meta.grid);
      CHECK(hd.index_coding == stats.index_coding);
      const int64_t n = h * w;
      for (int ch = 0; ch < c; ++ch) {
        float lo = 0, hi = 0;
        for (int32_t cell : expected) {
          lo = std::min(lo, m.features.data()[ch * n + cell]);
          hi = std::max(hi, m.features.data()[ch * n + cell]);
        }
        for (size_t i = 0; i < expected.size(); ++i) {
          const float v = m.features.data()[ch * n + expected[i]];
          CHECK(std::fabs(sparse.values[i * c + ch] - v) <= Bound(q, v, lo, hi));
        }
      }
      DenseMessage dense;
      REQUIRE(decoder.DecodeDense(bytes, &dense, Channels::kExpanded).ok());
      REQUIRE(dense.features.shape() == core::Shape3{c, h, w});
      std::vector<float> mask(n, 0.0f);
      for (int32_t cell : expected) mask[cell] = 1.0f;
      CHECK(std::equal(mask.begin(), mask.end(), dense.mask.data()));
      for (int ch = 0; ch < c; ++ch)
        for (int64_t cell = 0; cell < n; ++cell) {
          const auto it = std::lower_bound(expected.begin(), expected.end(), cell);
          const float want = (it != expected.end() && *it == cell)
                                 ? sparse.values[(it - expected.begin()) * c + ch]
                                 : 0.0f;
          if (dense.features.data()[ch * n + cell] != want) FAIL("dense != sparse at " << cell);
        }
    }
  }
}

TEST_CASE("encoding is deterministic: twice, and on a second encoder, gives identical bytes",
          "[codec]") {
  const Maps m = MakeMaps(5, 10, 10, 2);
  EncoderOptions o;
  o.ratio = 0.2f;
  o.zstd_level = 3;
  auto a = MakeEncoder(o), b = MakeEncoder(o);
  std::vector<uint8_t> x, y, z;
  REQUIRE(a->Encode(m.input(), MakeMeta(10, 10), &x).ok());
  REQUIRE(a->Encode(m.input(), MakeMeta(10, 10), &y).ok());
  REQUIRE(b->Encode(m.input(), MakeMeta(10, 10), &z).ok());
  CHECK(x == y);
  CHECK(x == z);
}

TEST_CASE("zstd is kept only when it shrinks the body", "[codec]") {
  const int c = 16, h = 16, w = 16;
  Maps m = MakeMaps(c, h, w, 8);
  EncoderOptions o;
  o.policy = Policy::kDense;
  o.quant = Quant::kInt8;
  o.zstd_level = 3;
  auto enc = MakeEncoder(o);
  std::vector<uint8_t> noise, sparse;
  EncodeStats s1, s2;
  REQUIRE(enc->Encode(m.input(), MakeMeta(h, w), &noise, &s1).ok());
  CHECK_FALSE(s1.zstd);  // uniform int8 does not compress
  for (int64_t i = 0; i < m.features.size(); ++i)
    if (i % 10 != 0) m.features.data()[i] = 0.0f;
  REQUIRE(enc->Encode(m.input(), MakeMeta(h, w), &sparse, &s2).ok());
  CHECK(s2.zstd);
  CHECK(s2.body_bytes < s2.index_bytes + s2.payload_bytes);
  Decoder dec;
  DenseMessage d;
  REQUIRE(dec.DecodeDense(sparse, &d, Channels::kExpanded).ok());
  CHECK(d.header.zstd);
  for (int64_t i = 0; i < m.features.size(); ++i)
    CHECK(d.features.data()[i] == Approx(m.features.data()[i]).margin(4.0f / 510));
}

TEST_CASE("linear channel compression: C -> C' on the wire, expanded by the decoder", "[codec]") {
  const int c = 8, cp = 3, h = 6, w = 10;
  const Maps m = MakeMaps(c, h, w, 4);
  auto lc = RandomLinear(c, cp, 5);
  EncoderOptions o;
  o.policy = Policy::kTopK;
  o.ratio = 0.3f;  // 18 cells
  o.quant = Quant::kFp32;
  o.compressor = lc.get();
  auto enc = MakeEncoder(o);
  std::vector<uint8_t> bytes;
  EncodeStats stats;
  REQUIRE(enc->Encode(m.input(), MakeMeta(h, w), &bytes, &stats).ok());
  CHECK(stats.payload_bytes == 18u * cp * 4);

  Decoder plain;
  SparseMessage coded;
  REQUIRE(plain.DecodeSparse(bytes, &coded, Channels::kCoded).ok());
  CHECK(coded.channels == cp);
  CHECK(coded.header.channels == c);
  CHECK(coded.header.compressed_channels == cp);
  DenseMessage dense;
  CHECK(plain.DecodeDense(bytes, &dense, Channels::kExpanded).code() ==
        StatusCode::kFailedPrecondition);
  REQUIRE(plain.DecodeDense(bytes, &dense, Channels::kCoded).ok());
  CHECK(dense.features.channels() == cp);

  // Reference: the compressor's own cell paths on the gathered [k, C] block.
  core::RowMatrixXf gathered(18, c), z, x;
  for (int i = 0; i < 18; ++i)
    for (int ch = 0; ch < c; ++ch) gathered(i, ch) = m.features.data()[ch * h * w + coded.cells[i]];
  lc->CompressCells(gathered, &z);
  lc->DecompressCells(z, &x);
  for (int i = 0; i < 18; ++i)
    for (int ch = 0; ch < cp; ++ch)
      CHECK(coded.values[i * cp + ch] == Approx(z(i, ch)).margin(1e-5));

  DecoderOptions dopt;
  dopt.compressor = lc.get();
  Decoder expanding(dopt);
  SparseMessage full;
  REQUIRE(expanding.DecodeSparse(bytes, &full, Channels::kExpanded).ok());
  CHECK(full.channels == c);
  REQUIRE(expanding.DecodeDense(bytes, &dense, Channels::kExpanded).ok());
  CHECK(dense.features.channels() == c);
  for (int i = 0; i < 18; ++i)
    for (int ch = 0; ch < c; ++ch) {
      CHECK(full.values[i * c + ch] == Approx(x(i, ch)).margin(1e-5));
      CHECK(dense.features.data()[ch * h * w + full.cells[i]] == full.values[i * c + ch]);
    }

  auto other = RandomLinear(c, 4, 6);
  dopt.compressor = other.get();
  Decoder wrong(dopt);
  CHECK(wrong.DecodeSparse(bytes, &full, Channels::kExpanded).code() == StatusCode::kShapeMismatch);
}

TEST_CASE("non-finite features: refused in a selected cell, ignored elsewhere", "[codec]") {
  Maps m = MakeMaps(3, 5, 5, 12);
  EncoderOptions o;
  o.policy = Policy::kTopK;
  o.ratio = 0.2f;
  auto enc = MakeEncoder(o);
  Selection sel;
  REQUIRE(enc->Select(m.input(), &sel).ok());
  std::vector<bool> chosen(25, false);
  for (int64_t i = 0; i < sel.selected; ++i) chosen[sel.ranking[i]] = true;
  const int unchosen =
      static_cast<int>(std::find(chosen.begin(), chosen.end(), false) - chosen.begin());
  std::vector<uint8_t> bytes;
  m.features.data()[25 + unchosen] = NAN;
  CHECK(enc->Encode(m.input(), MakeMeta(5, 5), &bytes).ok());
  m.features.data()[50 + sel.ranking[0]] = -INFINITY;
  CHECK(enc->Encode(m.input(), MakeMeta(5, 5), &bytes).code() == StatusCode::kInvalidArgument);
}

TEST_CASE("encoder refuses inconsistent metadata", "[codec]") {
  const Maps m = MakeMaps(2, 5, 6);
  auto enc = MakeEncoder({});
  std::vector<uint8_t> bytes;
  MessageMeta meta = MakeMeta(5, 6);
  meta.pose[15] = 2.0f;
  CHECK(enc->Encode(m.input(), meta, &bytes).code() == StatusCode::kInvalidArgument);
  CHECK(enc->Encode(m.input(), MakeMeta(6, 5), &bytes).code() == StatusCode::kShapeMismatch);
  EncoderOptions o;
  auto lc = RandomLinear(4, 2, 1);
  o.compressor = lc.get();
  REQUIRE(enc->SetOptions(o).ok());
  CHECK(enc->Encode(m.input(), MakeMeta(5, 6), &bytes).code() == StatusCode::kShapeMismatch);
}

TEST_CASE("policy none still sends a header the receiver can decode", "[codec]") {
  const Maps m = MakeMaps(4, 3, 4);
  EncoderOptions o;
  o.policy = Policy::kNone;
  auto enc = MakeEncoder(o);
  std::vector<uint8_t> bytes;
  REQUIRE(enc->Encode(m.input(), MakeMeta(3, 4), &bytes).ok());
  CHECK(bytes.size() == kHeaderSize + kChecksumSize);
  Decoder dec;
  DenseMessage d;
  REQUIRE(dec.DecodeDense(bytes, &d, Channels::kExpanded).ok());
  CHECK(d.header.k == 0);
  CHECK(d.mask.plane(0).sum() == 0.0f);
  CHECK(d.features.matrix().cwiseAbs().sum() == 0.0f);
}

}  // namespace
}  // namespace fadelink::codec

namespace fadelink::codec {
namespace {

core::ConvWeights RandomConv3(int out, int in, testing::Lcg& rng) {
  core::ConvWeights w;
  w.kernel = 3;
  w.weight.resize(out, in * 9);
  w.bias.resize(out);
  for (int64_t i = 0; i < w.weight.size(); ++i) w.weight.data()[i] = 0.3f * (rng.Uniform() - 0.5f);
  for (int i = 0; i < out; ++i) w.bias[i] = 0.1f * rng.Uniform();
  return w;
}
core::BatchNormParams RandomBn(int c, testing::Lcg& rng) {
  core::BatchNormParams bn;
  bn.gamma = Eigen::VectorXf::Constant(c, 1.0f);
  bn.beta = Eigen::VectorXf::Zero(c);
  bn.mean = Eigen::VectorXf::Zero(c);
  bn.var = Eigen::VectorXf::Constant(c, 1.0f);
  for (int i = 0; i < c; ++i) bn.gamma[i] += 0.2f * rng.Uniform();
  bn.eps = 1e-3f;
  return bn;
}

TEST_CASE("OpenCOOD NaiveCompressor (3x3, not pointwise): whole-map paths", "[codec]") {
  const int c = 4, cp = 2, h = 6, w = 8;
  const Maps m = MakeMaps(c, h, w, 40);
  testing::Lcg rng(41);
  auto naive = model::NaiveCompressor::FromLayers(RandomConv3(cp, c, rng), RandomBn(cp, rng),
                                                  RandomConv3(c, cp, rng), RandomBn(c, rng),
                                                  RandomConv3(c, c, rng), RandomBn(c, rng));
  REQUIRE(naive.ok());
  const core::ChannelCompressor* comp = naive->get();
  EncoderOptions o;
  o.policy = Policy::kTopK;
  o.ratio = 0.25f;  // 12 cells
  o.quant = Quant::kFp32;
  o.compressor = comp;
  auto enc = MakeEncoder(o);
  std::vector<uint8_t> bytes;
  REQUIRE(enc->Encode(m.input(), MakeMeta(h, w), &bytes).ok());
  DecoderOptions dopt;
  dopt.compressor = comp;
  Decoder dec(dopt);
  SparseMessage coded;
  REQUIRE(dec.DecodeSparse(bytes, &coded, Channels::kCoded).ok());
  REQUIRE(coded.cells.size() == 12);
  // The sender compresses the whole map and sends the selected cells of it.
  core::Tensor z;
  comp->CompressMap(m.features, &z);
  for (size_t i = 0; i < 12; ++i)
    for (int ch = 0; ch < cp; ++ch)
      CHECK(coded.values[i * cp + ch] == z.data()[ch * h * w + coded.cells[i]]);
  // The receiver decompresses the coded map, zero where nothing was sent.
  core::Tensor sent(cp, h, w), expect;
  for (size_t i = 0; i < 12; ++i)
    for (int ch = 0; ch < cp; ++ch)
      sent.data()[ch * h * w + coded.cells[i]] = coded.values[i * cp + ch];
  comp->DecompressMap(sent, &expect);
  DenseMessage dense;
  REQUIRE(dec.DecodeDense(bytes, &dense, Channels::kExpanded).ok());
  REQUIRE(dense.features.shape() == expect.shape());
  for (int64_t i = 0; i < expect.size(); ++i) CHECK(dense.features.data()[i] == expect.data()[i]);
  // The sparse decode expands at the sent cells only (DecompressAtCells): the same sums in
  // another GEMM blocking, so equal within float rounding of the map's scale.
  SparseMessage full;
  REQUIRE(dec.DecodeSparse(bytes, &full, Channels::kExpanded).ok());
  float scale = 0.0f;
  for (int64_t i = 0; i < expect.size(); ++i) scale = std::max(scale, std::fabs(expect.data()[i]));
  REQUIRE(scale > 0.0f);
  for (size_t i = 0; i < 12; ++i)
    for (int ch = 0; ch < c; ++ch)
      CHECK(std::fabs(full.values[i * c + ch] - expect.data()[ch * h * w + full.cells[i]]) <=
            1e-6f * scale);
}

}  // namespace
}  // namespace fadelink::codec
