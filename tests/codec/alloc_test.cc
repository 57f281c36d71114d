// Steady-state encode and decode allocate nothing. Every global operator new is counted; in
// builds without ASan, malloc / calloc / realloc are counted too (Eigen allocates with malloc).
// Own executable, since replacing the global allocator affects everything linked with it.
#include <atomic>
#include <cstdlib>
#include <new>

#include <catch2/catch.hpp>

#include "fadelink/codec/codec.h"
#include "fadelink/model/compressor.h"
#include "test_util.h"

namespace {
std::atomic<int64_t> g_allocations{0};
}

#if !defined(__SANITIZE_ADDRESS__)
extern "C" void* __libc_malloc(size_t);
#define FADELINK_RAW_MALLOC __libc_malloc
#else
#define FADELINK_RAW_MALLOC std::malloc
#endif

void* operator new(size_t n) {
  g_allocations.fetch_add(1, std::memory_order_relaxed);
  if (void* p = FADELINK_RAW_MALLOC(n == 0 ? 1 : n)) return p;
  throw std::bad_alloc();
}
void* operator new[](size_t n) { return operator new(n); }
void* operator new(size_t n, std::align_val_t a) {
  g_allocations.fetch_add(1, std::memory_order_relaxed);
  const size_t al = static_cast<size_t>(a);
  if (void* p = std::aligned_alloc(al, (n + al - 1) / al * al)) return p;
  throw std::bad_alloc();
}
void* operator new[](size_t n, std::align_val_t a) { return operator new(n, a); }
// Every form is replaced, nothrow included, so no allocation and release pair mixes ours with
// the runtime's (ASan checks that they match).
void* operator new(size_t n, const std::nothrow_t&) noexcept {
  try {
    return operator new(n);
  } catch (...) {
    return nullptr;
  }
}
void* operator new[](size_t n, const std::nothrow_t& t) noexcept { return operator new(n, t); }
void* operator new(size_t n, std::align_val_t a, const std::nothrow_t&) noexcept {
  try {
    return operator new(n, a);
  } catch (...) {
    return nullptr;
  }
}
void* operator new[](size_t n, std::align_val_t a, const std::nothrow_t& t) noexcept {
  return operator new(n, a, t);
}
void operator delete(void* p, const std::nothrow_t&) noexcept { std::free(p); }
void operator delete[](void* p, const std::nothrow_t&) noexcept { std::free(p); }
void operator delete(void* p, std::align_val_t, const std::nothrow_t&) noexcept { std::free(p); }
void operator delete[](void* p, std::align_val_t, const std::nothrow_t&) noexcept { std::free(p); }
void operator delete(void* p) noexcept { std::free(p); }
void operator delete[](void* p) noexcept { std::free(p); }
void operator delete(void* p, size_t) noexcept { std::free(p); }
void operator delete[](void* p, size_t) noexcept { std::free(p); }
void operator delete(void* p, std::align_val_t) noexcept { std::free(p); }
void operator delete[](void* p, std::align_val_t) noexcept { std::free(p); }
void operator delete(void* p, size_t, std::align_val_t) noexcept { std::free(p); }
void operator delete[](void* p, size_t, std::align_val_t) noexcept { std::free(p); }

#if !defined(__SANITIZE_ADDRESS__)
// glibc's own entry points; ours interpose for the whole process (shared libraries included).
extern "C" {
void* __libc_calloc(size_t, size_t);
void* __libc_realloc(void*, size_t);
void* malloc(size_t n) {
  g_allocations.fetch_add(1, std::memory_order_relaxed);
  return __libc_malloc(n);
}
void* calloc(size_t n, size_t m) {
  g_allocations.fetch_add(1, std::memory_order_relaxed);
  return __libc_calloc(n, m);
}
void* realloc(void* p, size_t n) {
  g_allocations.fetch_add(1, std::memory_order_relaxed);
  return __libc_realloc(p, n);
}
}
#endif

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
void CheckSteadyState(const std::vector<Case>& cases, const core::ChannelCompressor* lc,
                      int c, int h, int w) {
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
    const int64_t before = g_allocations.load();
    for (int rep = 0; rep < 3; ++rep)
      for (const Maps& m : frames) round(m);
    CHECK(g_allocations.load() - before == 0);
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

}  // namespace
}  // namespace fadelink::codec
