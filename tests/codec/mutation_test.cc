// Deterministic mutation test: the golden v1 messages flipped, overwritten, truncated, extended
// and spliced thousands of times, half of them re-sealed with a fresh checksum so the checks
// behind it are reached. The decoder must return OK or a specific error, never crash (this runs
// under ASan + UBSan in CI), and anything it accepts must be well formed.
#include <catch2/catch.hpp>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <map>

#include "codec_internal.h"
#include "fadelink/codec/codec.h"
#include "test_util.h"

namespace fadelink::codec {
namespace {

std::vector<std::vector<uint8_t>> Corpus() {
  std::vector<std::vector<uint8_t>> out;
  const std::filesystem::path dir = std::filesystem::path(FADELINK_TESTDATA_DIR) / "codec";
  std::vector<std::filesystem::path> files;
  for (const auto& e : std::filesystem::directory_iterator(dir))
    if (e.path().extension() == ".flnk") files.push_back(e.path());
  std::sort(files.begin(), files.end());  // directory order is not deterministic
  for (const auto& f : files) {
    std::ifstream in(f, std::ios::binary);
    out.emplace_back(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
  }
  return out;
}

void Mutate(testing::Lcg& rng, std::vector<uint8_t>* m) {
  const int ops = 1 + static_cast<int>(rng.Next() % 3);
  for (int op = 0; op < ops; ++op) {
    const size_t n = m->size();
    switch (rng.Next() % 7) {
      case 0:  // flip one bit
        if (n) (*m)[rng.Next() % n] ^= static_cast<uint8_t>(1u << (rng.Next() % 8));
        break;
      case 1:  // overwrite a byte, biased to the header
        if (n)
          (*m)[rng.Next() % std::min<size_t>(n, rng.Next() % 2 ? kHeaderSize : n)] =
              rng.Next() & 0xff;
        break;
      case 2:  // truncate
        m->resize(n ? rng.Next() % n : 0);
        break;
      case 3:  // insert bytes
        m->insert(m->begin() + (n ? rng.Next() % (n + 1) : 0), 1 + rng.Next() % 4,
                  static_cast<uint8_t>(rng.Next()));
        break;
      case 4:  // erase a byte
        if (n) m->erase(m->begin() + rng.Next() % n);
        break;
      case 5:  // extreme values in a header field
        if (n >= kHeaderSize) {
          const size_t offsets[] = {10, 12, 14, 16, 18, 116, 120, 124};
          const size_t off = offsets[rng.Next() % 8];
          const uint32_t v = (rng.Next() % 2) ? 0xffffffffu : rng.Next() % 70000;
          std::memcpy(m->data() + off, &v, off < 18 ? 2 : 4);
        }
        break;
      case 6:  // duplicate a run of bytes in place (index / payload splices)
        if (n > 8) {
          const size_t a = rng.Next() % (n - 4), b = rng.Next() % (n - 4);
          std::memmove(m->data() + a, m->data() + b, 4);
        }
        break;
    }
  }
  if (m->size() >= kHeaderSize + kChecksumSize && rng.Next() % 2) testing::Reseal(m);
}

// The output of an accepted decode, which the decoder's budget must cover.
size_t OutputBytes(const SparseMessage& m) {
  return m.cells.size() * sizeof(int32_t) + m.values.size() * sizeof(float);
}
size_t OutputBytes(const DenseMessage& m) {
  return static_cast<size_t>(m.features.size() + m.mask.size()) * sizeof(float);
}

TEST_CASE("decoder survives thousands of mutated golden messages", "[codec]") {
  auto corpus = Corpus();
  REQUIRE(corpus.size() >= 11);
  // Issue 19: 2 KB of zstd body claiming 64 MiB of values, which the per-buffer limit let
  // through at three times the limit; it and its mutations must stay within the budget.
  corpus.push_back(testing::AmplifiedMessage(256, 256, 256));
  DecoderOptions opt;
  opt.max_decode_bytes = 64 << 20;
  Decoder dec(opt);
  SparseMessage sparse;
  DenseMessage dense;
  testing::Lcg rng(2024);
  std::map<StatusCode, int> codes;
  const int kMutations = 6000;
  for (int i = 0; i < kMutations; ++i) {
    std::vector<uint8_t> m = corpus[i % corpus.size()];
    Mutate(rng, &m);
    const Status s = dec.DecodeSparse(m, &sparse, Channels::kCoded);
    const Status d = dec.DecodeDense(m, &dense, Channels::kCoded);
    ++codes[s.code()];
    if (d.ok()) CHECK(OutputBytes(dense) <= opt.max_decode_bytes);
    if (s.ok()) {
      CHECK(OutputBytes(sparse) <= opt.max_decode_bytes);
      const MessageHeader& h = sparse.header;
      REQUIRE(static_cast<int64_t>(sparse.cells.size()) == h.k);
      for (size_t j = 0; j < sparse.cells.size(); ++j) {
        REQUIRE(sparse.cells[j] < h.cells());
        if (j > 0) REQUIRE(sparse.cells[j] > sparse.cells[j - 1]);
      }
      for (float v : sparse.values) REQUIRE(std::isfinite(v));
    } else {
      CHECK_FALSE(s.message().empty());
    }
    // Dense may additionally refuse for size; otherwise both paths agree.
    if (d.code() != StatusCode::kResourceExhausted) CHECK(d.code() == s.code());
  }
  // Mutations must reach well past the checksum: structural errors dominate among re-sealed ones.
  CHECK(codes[StatusCode::kChecksumMismatch] < kMutations);
  CHECK(codes[StatusCode::kCorrupt] + codes[StatusCode::kOutOfRange] +
            codes[StatusCode::kTruncated] >
        kMutations / 4);
}

// The zstd golden with a second frame or a skippable frame around its one frame, re-sealed:
// `variant` 0 keeps it canonical, 1 appends an empty frame, 2 prepends a skippable frame, 3
// appends one. The body decodes to the same sections in every variant.
std::vector<uint8_t> Reframe(testing::Lcg& rng, const std::vector<uint8_t>& golden, int variant) {
  MessageHeader h = internal::ParseHeader(golden).value();
  std::vector<uint8_t> body(golden.begin() + kHeaderSize,
                            golden.begin() + kHeaderSize + h.body_bytes);
  if (variant == 1) body = testing::Concat(body, testing::ZstdFrame(0, 0));
  if (variant == 2)
    body = testing::Concat(testing::SkippableZstdFrame({static_cast<uint8_t>(rng.Next())}), body);
  if (variant == 3) body = testing::Concat(body, testing::SkippableZstdFrame({}));
  return testing::Sealed(h, body);
}

TEST_CASE("zstd bodies of more than one frame are refused, mutated or not", "[codec]") {
  const auto corpus = Corpus();
  DecoderOptions opt;
  opt.max_decode_bytes = 64 << 20;
  Decoder dec(opt);
  SparseMessage sparse;
  testing::Lcg rng(19);
  int zstd_goldens = 0;
  for (const auto& golden : corpus) {
    if (!internal::ParseHeader(golden).value().zstd) continue;
    ++zstd_goldens;
    for (int variant = 0; variant < 4; ++variant) {
      const std::vector<uint8_t> m = Reframe(rng, golden, variant);
      const StatusCode want = variant == 0 ? StatusCode::kOk : StatusCode::kUnsupported;
      CHECK(dec.DecodeSparse(m, &sparse, Channels::kCoded).code() == want);
      for (int i = 0; i < 500; ++i) {  // and mutated: OK or a specific error, never a crash
        std::vector<uint8_t> mutated = m;
        Mutate(rng, &mutated);
        const Status s = dec.DecodeSparse(mutated, &sparse, Channels::kCoded);
        if (!s.ok()) CHECK_FALSE(s.message().empty());
      }
    }
  }
  CHECK(zstd_goldens >= 1);
}

}  // namespace
}  // namespace fadelink::codec
