#include "fadelink/transport/internal/sequence_guard.h"

#include <algorithm>
#include <chrono>
#include <cstring>
#include <utility>

#include "fadelink/transport/internal/receive_filter.h"

namespace fadelink::transport::internal {
namespace {

// RTPS 2.x: a 20-byte header ("RTPS", version, vendor, 12-byte GUID prefix), then submessages
// of a 4-byte header (id, flags with bit 0 = little endian, octetsToNextHeader) and a body.
constexpr size_t kHeaderBytes = 20;
constexpr uint8_t kInfoSrc = 0x0c, kData = 0x15, kDataFrag = 0x16;

uint32_t Read32(const uint8_t* p, bool little) {
  return little
             ? uint32_t{p[0]} | uint32_t{p[1]} << 8 | uint32_t{p[2]} << 16 | uint32_t{p[3]} << 24
             : uint32_t{p[3]} | uint32_t{p[2]} << 8 | uint32_t{p[1]} << 16 | uint32_t{p[0]} << 24;
}

}  // namespace

bool SequenceGuard::FitsLocked(const Guid& writer, uint64_t sn, int64_t now_ns) {
  auto it = streams_.find(writer);
  if (it == streams_.end()) {
    if (streams_.size() >= kMaxWriters) {
      streams_.erase(std::min_element(streams_.begin(), streams_.end(), [](auto& a, auto& b) {
        return a.second.in_step_ns < b.second.in_step_ns;
      }));
    }
    streams_.emplace(writer, Stream{sn, now_ns});
    return true;
  }
  Stream& s = it->second;
  if (sn > s.highest && sn - s.highest > kMaxJump && now_ns - s.in_step_ns <= kSilenceNs)
    return false;
  s.highest = std::max(s.highest, sn);
  s.in_step_ns = now_ns;
  return true;
}

bool SequenceGuard::Admit(const uint8_t* data, size_t size, int64_t now_ns) {
  if (size < kHeaderBytes || std::memcmp(data, "RTPS", 4) != 0) return true;
  Guid writer{};
  std::memcpy(writer.data(), data + 8, 12);  // the source prefix until an INFO_SRC changes it
  std::lock_guard<std::mutex> lock(mu_);
  for (size_t pos = kHeaderBytes; pos + 4 <= size;) {
    const uint8_t id = data[pos];
    const bool little = (data[pos + 1] & 1) != 0;
    const uint16_t length = static_cast<uint16_t>(little ? data[pos + 2] | data[pos + 3] << 8
                                                         : data[pos + 3] | data[pos + 2] << 8);
    const uint8_t* body = data + pos + 4;
    // 0 means "to the end of the message" for the submessages that may be last.
    const size_t body_size =
        length == 0 ? size - pos - 4 : std::min<size_t>(length, size - pos - 4);
    if (id == kInfoSrc && body_size >= 20) {
      std::memcpy(writer.data(), body + 8, 12);
    } else if ((id == kData || id == kDataFrag) && body_size >= 20) {
      // extraFlags(2) octetsToInlineQos(2) readerId(4) writerId(4) writerSN(high 4, low 4)
      Guid guid = writer;
      std::memcpy(guid.data() + 12, body + 8, 4);
      const uint64_t sn = uint64_t{Read32(body + 12, little)} << 32 | Read32(body + 16, little);
      if (!FitsLocked(guid, sn, now_ns)) {
        ++dropped_;
        return false;
      }
    }
    if (length == 0) break;
    pos += 4 + size_t{length};
  }
  return true;
}

uint64_t SequenceGuard::dropped() const {
  std::lock_guard<std::mutex> lock(mu_);
  return dropped_;
}

std::shared_ptr<eprosima::fastdds::rtps::TransportDescriptorInterface> GuardedTransport(
    std::shared_ptr<eprosima::fastdds::rtps::TransportDescriptorInterface> udp,
    std::shared_ptr<SequenceGuard> guard) {
  return FilteredTransport(
      std::move(udp), [guard = std::move(guard)](const uint8_t* data, uint32_t size, uint16_t) {
        const int64_t now = std::chrono::duration_cast<std::chrono::nanoseconds>(
                                std::chrono::steady_clock::now().time_since_epoch())
                                .count();
        return guard->Admit(data, size, now);
      });
}

}  // namespace fadelink::transport::internal
