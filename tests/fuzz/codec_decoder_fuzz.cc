// libFuzzer harness for the codec's decoder (scripts/fuzz.sh builds and runs it with clang-14,
// ASan and UBSan, seeded with the golden v1 messages). The first input byte picks a mode:
// bit 0 set re-seals the checksum of the rest, so mutations reach the checks behind it.
// Anything the decoder accepts must be well formed.
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <vector>

#include "codec_internal.h"
#include "fadelink/codec/codec.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace fadelink::codec;
  if (size == 0) return 0;
  const uint8_t mode = data[0];
  std::vector<uint8_t> m(data + 1, data + size);
  if ((mode & 1) && m.size() >= kHeaderSize + kChecksumSize) {
    const size_t n = m.size() - kChecksumSize;
    internal::Put<uint64_t>(m.data() + n, internal::Checksum(m.data(), n));
  }
  static Decoder* decoder = [] {
    DecoderOptions o;
    o.max_output_bytes = 64 << 20;  // stay inside libFuzzer's RSS limit
    return new Decoder(o);
  }();
  static SparseMessage sparse;
  static DenseMessage dense;
  auto header = Decoder::PeekHeader(m);
  const fadelink::Status s = decoder->DecodeSparse(m, &sparse, Channels::kCoded);
  if (s.ok()) {
    if (!header.ok()) std::abort();  // a full decode implies a valid header
    const MessageHeader& h = sparse.header;
    if (static_cast<int64_t>(sparse.cells.size()) != h.k) std::abort();
    for (size_t i = 0; i < sparse.cells.size(); ++i) {
      if (sparse.cells[i] < 0 || sparse.cells[i] >= h.cells()) std::abort();
      if (i > 0 && sparse.cells[i] <= sparse.cells[i - 1]) std::abort();
    }
    for (float v : sparse.values)
      if (!std::isfinite(v)) std::abort();
  }
  const fadelink::Status d = decoder->DecodeDense(m, &dense, Channels::kCoded);
  if (d.ok() != s.ok() && d.code() != fadelink::StatusCode::kResourceExhausted) std::abort();
  return 0;
}
