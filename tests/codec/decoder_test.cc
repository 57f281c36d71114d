// Every malformed message gets its specific code. Cases that would otherwise stop at the checksum
// are re-sealed (checksum recomputed) so the check behind it is reached.
#include <catch2/catch.hpp>

#include "codec_internal.h"
#include "fadelink/codec/codec.h"
#include "test_util.h"

namespace fadelink::codec {
namespace {

using testing::MakeMaps;
using testing::MakeMeta;
using testing::Reseal;

// Assembles a message from a header and raw sections, sealed.
std::vector<uint8_t> Craft(MessageHeader h, const std::vector<uint8_t>& index,
                           const std::vector<uint8_t>& payload) {
  h.index_bytes = static_cast<uint32_t>(index.size());
  h.payload_bytes = static_cast<uint32_t>(payload.size());
  return testing::Sealed(h, testing::Concat(index, payload));
}

MessageHeader BaseHeader(int h, int w, int c, int64_t k) {
  MessageHeader hd;
  hd.height = h;
  hd.width = w;
  hd.channels = c;
  hd.compressed_channels = c;
  hd.k = k;
  hd.quant = Quant::kFp16;
  hd.meta = MakeMeta(h, w);
  return hd;
}

std::vector<uint8_t> Valid() {
  const auto m = MakeMaps(4, 8, 10, 3);
  EncoderOptions o;
  o.policy = Policy::kTopK;
  o.ratio = 0.1f;
  auto enc = Encoder::Create(o);
  REQUIRE(enc.ok());
  std::vector<uint8_t> bytes;
  REQUIRE((*enc)->Encode(m.input(), MakeMeta(8, 10), &bytes).ok());
  return bytes;
}

StatusCode Sparse(const std::vector<uint8_t>& m, size_t budget = kDefaultDecodeBudget) {
  DecoderOptions o;
  o.max_decode_bytes = budget;
  Decoder d(o);
  SparseMessage s;
  return d.DecodeSparse(m, &s, Channels::kCoded).code();
}
StatusCode Dense(const std::vector<uint8_t>& m, size_t budget = kDefaultDecodeBudget) {
  DecoderOptions o;
  o.max_decode_bytes = budget;
  Decoder d(o);
  DenseMessage s;
  return d.DecodeDense(m, &s, Channels::kExpanded).code();
}

TEST_CASE("valid message decodes; PeekHeader reads it without the body", "[codec]") {
  const auto m = Valid();
  CHECK(Sparse(m) == StatusCode::kOk);
  CHECK(Dense(m) == StatusCode::kOk);
  auto h = Decoder::PeekHeader(std::span<const uint8_t>(m.data(), kHeaderSize));
  REQUIRE(h.ok());
  CHECK(h->k == 8);
  CHECK(h->total_bytes() == m.size());
  CHECK(h->meta.sender == 7);
}

TEST_CASE("truncated at every length: kTruncated", "[codec]") {
  const auto m = Valid();
  for (size_t n = 0; n < m.size(); ++n) {
    CAPTURE(n);
    std::vector<uint8_t> t(m.begin(), m.begin() + n);
    CHECK(Sparse(t) == StatusCode::kTruncated);
  }
}

TEST_CASE("bad magic, unknown version, wrong checksum, trailing bytes", "[codec]") {
  auto m = Valid();
  auto bad = m;
  bad[0] = 'G';
  CHECK(Sparse(bad) == StatusCode::kBadMagic);
  CHECK(Sparse({'x'}) == StatusCode::kBadMagic);
  bad = m;
  bad[4] = 2;
  CHECK(Sparse(bad) == StatusCode::kUnsupportedVersion);
  bad[4] = 0;
  CHECK(Sparse(bad) == StatusCode::kUnsupportedVersion);
  bad = m;
  bad[kHeaderSize + 1] ^= 0x10;
  CHECK(Sparse(bad) == StatusCode::kChecksumMismatch);
  bad = m;
  bad.back() ^= 1;
  CHECK(Sparse(bad) == StatusCode::kChecksumMismatch);
  bad = m;
  bad.push_back(0);
  CHECK(Sparse(bad) == StatusCode::kCorrupt);
}

TEST_CASE("header fields outside v1: kCorrupt / kOutOfRange", "[codec]") {
  const auto m = Valid();
  auto with = [&](size_t offset, uint8_t value) {
    auto b = m;
    b[offset] = value;
    Reseal(&b);
    return Sparse(b);
  };
  CHECK(with(5, 0x02) == StatusCode::kCorrupt);  // unknown flag
  CHECK(with(6, 9) == StatusCode::kCorrupt);     // quantisation
  CHECK(with(7, 8) == StatusCode::kCorrupt);     // policy
  CHECK(with(8, 5) == StatusCode::kCorrupt);     // index coding
  CHECK(with(9, 1) == StatusCode::kCorrupt);     // reserved
  auto field = [&](size_t offset, auto value) {
    auto b = m;
    internal::Put(b.data() + offset, value);
    Reseal(&b);
    return Sparse(b);
  };
  CHECK(field(18, uint32_t{81}) == StatusCode::kOutOfRange);  // k > H*W = 80
  CHECK(field(16, uint16_t{5}) == StatusCode::kOutOfRange);   // C' > C
  CHECK(field(10, uint16_t{0}) == StatusCode::kCorrupt);      // empty grid
  CHECK(field(12, uint16_t{0}) == StatusCode::kCorrupt);
  CHECK(field(14, uint16_t{0}) == StatusCode::kCorrupt);      // no channels
  CHECK(field(10, uint16_t{9}) == StatusCode::kCorrupt);      // grid disagrees with H
  CHECK(field(38, NAN) == StatusCode::kCorrupt);              // pose
  CHECK(field(86, INFINITY) == StatusCode::kCorrupt);         // grid extent
  CHECK(field(116, uint32_t{1000}) == StatusCode::kCorrupt);  // index size vs coding
  CHECK(field(120, uint32_t{3}) == StatusCode::kCorrupt);     // payload size vs k * C'
  CHECK(field(124, uint32_t{3}) == StatusCode::kCorrupt);     // body size vs sections
  CHECK(field(18, uint32_t{7}) == StatusCode::kCorrupt);      // k disagrees with sizes
}

TEST_CASE("cells out of range, unsorted or duplicated", "[codec]") {
  const std::vector<uint8_t> payload(2 * 2 * 4, 0);  // 2 cells x 4 channels fp16 zeros
  MessageHeader h = BaseHeader(8, 10, 4, 2);
  h.index_coding = IndexCoding::kRawU16;
  CHECK(Sparse(Craft(h, {3, 0, 9, 0}, payload)) == StatusCode::kOk);
  CHECK(Sparse(Craft(h, {9, 0, 3, 0}, payload)) == StatusCode::kCorrupt);      // unsorted
  CHECK(Sparse(Craft(h, {3, 0, 3, 0}, payload)) == StatusCode::kCorrupt);      // duplicated
  CHECK(Sparse(Craft(h, {3, 0, 80, 0}, payload)) == StatusCode::kOutOfRange);  // >= H*W
  h.index_coding = IndexCoding::kDeltaVarint;
  CHECK(Sparse(Craft(h, {3, 0}, payload)) == StatusCode::kCorrupt);  // duplicated
  CHECK(Sparse(Craft(h, {3, 77}, payload)) == StatusCode::kOutOfRange);
  h.index_coding = IndexCoding::kBitmask;
  std::vector<uint8_t> mask(10, 0);
  mask[0] = 0x07;  // three cells, k = 2
  CHECK(Sparse(Craft(h, mask, payload)) == StatusCode::kCorrupt);
}

TEST_CASE("non-finite payload values, broken zstd, oversized claims", "[codec]") {
  MessageHeader h = BaseHeader(8, 10, 2, 1);
  h.index_coding = IndexCoding::kDeltaVarint;
  CHECK(Sparse(Craft(h, {5}, {0x00, 0x3c, 0x00, 0x7c})) == StatusCode::kCorrupt);  // +Inf
  CHECK(Sparse(Craft(h, {5}, {0x00, 0x3c, 0x01, 0xfe})) == StatusCode::kCorrupt);  // NaN
  // zstd flag on a body that is not a zstd frame (and does not shrink).
  h.zstd = true;
  auto m = Craft(h, {5}, {0x00, 0x3c, 0x00, 0x3c});
  CHECK(Sparse(m) == StatusCode::kCorrupt);
  // A zstd body smaller than the sections but garbage.
  h.index_bytes = 1;
  h.payload_bytes = 4;
  h.body_bytes = 3;
  std::vector<uint8_t> z(kHeaderSize);
  internal::WriteHeader(h, z.data());
  z.insert(z.end(), {0x28, 0xb5, 0x2f});
  z.resize(z.size() + kChecksumSize);
  Reseal(&z);
  CHECK(Sparse(z) == StatusCode::kCorrupt);
  // A header claiming a 60000 x 60000 x 256 map: refused before allocating.
  MessageHeader big = BaseHeader(60000, 60000, 256, 0);
  const auto huge = Craft(big, {}, {});
  CHECK(Sparse(huge) == StatusCode::kOk);  // no cells, nothing to allocate
  CHECK(Dense(huge) == StatusCode::kResourceExhausted);
  CHECK(Dense(Valid(), 100) == StatusCode::kResourceExhausted);
}

// Issue 19: the limit used to cap each buffer, not their sum, so a 31 KB message (every cell of
// 1000 x 1000, C = 256 fp32 zeros in RLE blocks) decoded at 3.2 GB peak RSS. The budget now
// covers body, cells, coded values and output together and is checked before allocating.
TEST_CASE("one budget covers every buffer of a decode, refused before allocating", "[codec]") {
  const auto big = testing::AmplifiedMessage(1000, 1000, 256);
  CHECK(big.size() < 33000);
  Decoder dec;  // the embedder's default budget
  SparseMessage sparse;
  DenseMessage dense;
  const Status s = dec.DecodeSparse(big, &sparse, Channels::kCoded);
  CHECK(s.code() == StatusCode::kResourceExhausted);
  CHECK_THAT(s.message(), Catch::Contains("needs 3076000000 bytes") &&
                              Catch::Contains("budget is " + std::to_string(kDefaultDecodeBudget)));
  CHECK(dec.DecodeDense(big, &dense, Channels::kCoded).code() == StatusCode::kResourceExhausted);

  // 64 x 64 cells of C' = 16: a message decodes at exactly its cost, one byte less is refused.
  const auto small = testing::AmplifiedMessage(64, 64, 16);
  const size_t cells = 64 * 64, values = cells * 16 * sizeof(float);
  const size_t body = values, index = cells * sizeof(int32_t);
  const size_t sparse_cost = body + index + values + values;
  const size_t dense_cost = body + index + values + (16 + 1) * cells * sizeof(float);
  CHECK(Sparse(small, sparse_cost) == StatusCode::kOk);
  CHECK(Sparse(small, sparse_cost - 1) == StatusCode::kResourceExhausted);
  CHECK(Dense(small, dense_cost) == StatusCode::kOk);
  CHECK(Dense(small, dense_cost - 1) == StatusCode::kResourceExhausted);
  // The receiver's budget for its own shape takes every message of that shape.
  CHECK(DecodeBudget(64, 64, 16) >= dense_cost);
  CHECK(Dense(small, DecodeBudget(64, 64, 16)) == StatusCode::kOk);
  // Four times the channels it expects is refused.
  CHECK(Dense(testing::AmplifiedMessage(64, 64, 64), DecodeBudget(64, 64, 16)) ==
        StatusCode::kResourceExhausted);
  // The default takes the costliest message of the largest preset grid at C = 256.
  CHECK(DecodeBudget(48, 176, 256) < kDefaultDecodeBudget);
  CHECK(DecodeBudget(48, 176, 256) > kDefaultDecodeBudget / 2);
}

// A zstd body sealed under a header for all 80 cells of an 8 x 10 x 2 fp16 map (index coding
// kAll): its 320 payload bytes are zeros, which one RLE frame holds in 13 bytes.
std::vector<uint8_t> ZstdMessage(const std::vector<uint8_t>& body) {
  MessageHeader h = BaseHeader(8, 10, 2, 80);
  h.index_coding = IndexCoding::kAll;
  h.zstd = true;
  h.index_bytes = 0;
  h.payload_bytes = 80 * 2 * 2;
  return testing::Sealed(h, body);
}

TEST_CASE("a zstd body is exactly one zstd frame: a second or a skippable frame is refused",
          "[codec]") {
  using testing::Concat;
  using testing::SkippableZstdFrame;
  using testing::ZstdFrame;
  CHECK(Sparse(ZstdMessage(ZstdFrame(0, 320))) == StatusCode::kOk);
  // Each decodes to the same 320 bytes, so before the check they were accepted.
  const auto two = ZstdMessage(Concat(ZstdFrame(0, 100), ZstdFrame(0, 220)));
  const auto empty_second = ZstdMessage(Concat(ZstdFrame(0, 320), ZstdFrame(0, 0)));
  const auto skip_first = ZstdMessage(Concat(SkippableZstdFrame({1, 2, 3}), ZstdFrame(0, 320)));
  const auto skip_last = ZstdMessage(Concat(ZstdFrame(0, 320), SkippableZstdFrame({})));
  for (const auto& m : {two, empty_second, skip_first, skip_last}) {
    CHECK(Sparse(m) == StatusCode::kUnsupported);
    CHECK(Dense(m) == StatusCode::kUnsupported);
  }
}

// Fuzzer finding: an fp32 message with k = 0 passed null to memcpy in a fresh decoder (UB).
TEST_CASE("regression: fp32 messages without cells, fresh decoder and encoder", "[codec]") {
  MessageHeader h = BaseHeader(8, 10, 2, 0);
  h.quant = Quant::kFp32;
  CHECK(Sparse(Craft(h, {}, {})) == StatusCode::kOk);
  CHECK(Dense(Craft(h, {}, {})) == StatusCode::kOk);
  EncoderOptions o;
  o.policy = Policy::kNone;
  o.quant = Quant::kFp32;
  auto enc = Encoder::Create(o);
  REQUIRE(enc.ok());
  const auto m = MakeMaps(2, 8, 10);
  std::vector<uint8_t> bytes;
  CHECK((*enc)->Encode(m.input(), MakeMeta(8, 10), &bytes).ok());
}

TEST_CASE("empty grids are refused by the encoder", "[codec]") {
  auto enc = Encoder::Create({});
  REQUIRE(enc.ok());
  core::Tensor f(4, 0, 0);
  std::vector<uint8_t> out;
  CHECK((*enc)->Encode({f, {}, {}, {}, {}}, {}, &out).code() == StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace fadelink::codec
