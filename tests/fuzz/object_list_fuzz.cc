// libFuzzer harness for the object-list decoder (scripts/fuzz.sh objects). The first input byte
// picks a mode: bit 0 set re-seals the checksum of the rest, so mutations reach the per-object
// checks behind it. Anything the decoder accepts must be well formed.
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <vector>

#include "codec_internal.h"
#include "fadelink/codec/object_list.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace fadelink::codec;
  if (size == 0) return 0;
  std::vector<uint8_t> m(data + 1, data + size);
  if ((data[0] & 1) && m.size() >= kObjectListFixedBytes) {
    const size_t n = m.size() - kPayloadChecksumSize;
    internal::Put<uint64_t>(m.data() + n, internal::Checksum(m.data(), n));
  }
  static ObjectListMessage msg;
  size_t count = 0;
  const bool peek = PeekObjectList(m, &count).ok();
  if (!DecodeObjectList(m, &msg).ok()) return 0;
  if (!peek || count != msg.boxes.size() || msg.classes.size() != count) std::abort();
  if (m.size() != kObjectListFixedBytes + kObjectBytes * count) std::abort();
  for (size_t j = 0; j < count; ++j) {
    const auto& b = msg.boxes[j];
    if (!(b.l > 0 && b.w > 0 && b.h > 0) || std::fabs(b.yaw) > 3.1417f) std::abort();
    if (b.score < 0 || b.score > 1 || (j > 0 && b.score > msg.boxes[j - 1].score)) std::abort();
  }
  return 0;
}
