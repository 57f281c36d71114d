// libFuzzer harness for the point-cloud decoder (scripts/fuzz.sh points). The first input byte
// picks a mode: bit 0 set re-seals the checksum of the rest, so mutations reach the zstd body.
// Anything the decoder accepts must be well formed.
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <vector>

#include "codec_internal.h"
#include "fadelink/codec/point_cloud.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace fadelink::codec;
  if (size == 0) return 0;
  std::vector<uint8_t> m(data + 1, data + size);
  if ((data[0] & 1) && m.size() >= kPointCloudFixedBytes) {
    const size_t n = m.size() - kPayloadChecksumSize;
    internal::Put<uint64_t>(m.data() + n, internal::Checksum(m.data(), n));
  }
  static PointCloudDecoder* decoder = [] {
    PointCloudDecoderOptions o;
    o.max_points = 1u << 20;  // 12 MiB of output at most: inside libFuzzer's RSS limit
    return new PointCloudDecoder(o);
  }();
  static std::vector<float> xyz;
  PointCloudHeader h;
  const bool peek = PointCloudDecoder::Peek(m).ok();
  if (!decoder->Decode(m, &h, &xyz).ok()) return 0;
  if (!peek || h.points > h.scan_points || m.size() != h.total_bytes()) std::abort();
  if (xyz.size() != 3 * size_t{h.points}) std::abort();
  for (float v : xyz)
    if (!std::isfinite(v) || std::fabs(v) > 327.68f) std::abort();
  return 0;
}
