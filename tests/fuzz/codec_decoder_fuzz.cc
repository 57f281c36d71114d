// libFuzzer harness for the codec's decoder (scripts/fuzz.sh builds and runs it with clang-14,
// ASan and UBSan, seeded with the golden v1 messages). The first input byte picks a mode:
// bit 0 set re-seals the checksum of the rest, so mutations reach the checks behind it.
// Anything the decoder accepts must be well formed, and no decode may allocate more than the
// decoder's budget: under ASan its malloc hook counts every byte a decode asks for; elsewhere
// the accepted output alone is checked against the budget.
#include <atomic>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <vector>

#include "codec_internal.h"
#include "fadelink/codec/codec.h"

#if defined(__has_feature)
#if __has_feature(address_sanitizer)
#define FADELINK_FUZZ_ASAN 1
#endif
#endif
#if defined(__SANITIZE_ADDRESS__)
#define FADELINK_FUZZ_ASAN 1
#endif

namespace {

constexpr size_t kBudget = 64 << 20;  // stay inside libFuzzer's RSS limit
// What the decoder does not charge: the zstd context (once) and error messages.
constexpr int64_t kUncharged = 1 << 20;

std::atomic<int64_t> g_bytes{0};

#if FADELINK_FUZZ_ASAN
extern "C" int __sanitizer_install_malloc_and_free_hooks(void (*malloc_hook)(const volatile void*,
                                                                             size_t),
                                                         void (*free_hook)(const volatile void*));
void CountBytes(const volatile void*, size_t n) {
  g_bytes.fetch_add(static_cast<int64_t>(n), std::memory_order_relaxed);
}
[[maybe_unused]] const int g_hook = __sanitizer_install_malloc_and_free_hooks(&CountBytes, nullptr);
#endif

// Runs one decode and aborts when it allocated more than the budget.
template <typename Decode>
fadelink::Status WithinBudget(Decode decode) {
  const int64_t before = g_bytes.load();
  fadelink::Status s = decode();
  if (g_bytes.load() - before > static_cast<int64_t>(kBudget) + kUncharged) std::abort();
  return s;
}

}  // namespace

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
    o.max_decode_bytes = kBudget;
    return new Decoder(o);
  }();
  static SparseMessage sparse;
  static DenseMessage dense;
  auto header = Decoder::PeekHeader(m);
  const fadelink::Status s =
      WithinBudget([&] { return decoder->DecodeSparse(m, &sparse, Channels::kCoded); });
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
    if ((sparse.cells.size() + sparse.values.size()) * 4 > kBudget) std::abort();
  }
  const fadelink::Status d =
      WithinBudget([&] { return decoder->DecodeDense(m, &dense, Channels::kCoded); });
  if (d.ok() && static_cast<size_t>(dense.features.size() + dense.mask.size()) * 4 > kBudget)
    std::abort();
  if (d.ok() != s.ok() && d.code() != fadelink::StatusCode::kResourceExhausted) std::abort();
  return 0;
}
