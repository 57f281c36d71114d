// libFuzzer harness for the PCD reader (scripts/fuzz.sh with FUZZ_TARGET=pcd; the corpus in
// tests/fuzz/corpus/pcd is replayed by ctest). Anything the reader accepts must be consistent.
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <string_view>

#include "fadelink/agents/dataset/pcd.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  fadelink::agents::PcdPoints points;
  const std::string_view bytes(reinterpret_cast<const char*>(data), size);
  if (!fadelink::agents::ParsePcd(bytes, "fuzz.pcd", &points).ok()) return 0;
  if (points.xyz.size() % 3 != 0 || points.intensity.size() != points.size()) std::abort();
  for (float v : points.xyz)
    if (!std::isfinite(v)) std::abort();
  return 0;
}
