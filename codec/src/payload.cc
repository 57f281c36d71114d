#include "fadelink/codec/payload.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <string>

#include "codec_internal.h"
#include "fadelink/codec/wire_format.h"
#include "payload_internal.h"

namespace fadelink::codec {
PayloadKind PayloadKindOf(std::span<const uint8_t> bytes) {
  if (bytes.size() < 4) return PayloadKind::kUnknown;
  if (std::memcmp(bytes.data(), kMagic.data(), 4) == 0) return PayloadKind::kBev;
  if (std::memcmp(bytes.data(), kObjectListMagic.data(), 4) == 0) return PayloadKind::kObjectList;
  if (std::memcmp(bytes.data(), kPointCloudMagic.data(), 4) == 0) return PayloadKind::kPointCloud;
  return PayloadKind::kUnknown;
}

std::string_view PayloadKindName(PayloadKind kind) {
  switch (kind) {
    case PayloadKind::kUnknown:
      return "unknown";
    case PayloadKind::kBev:
      return "bev";
    case PayloadKind::kObjectList:
      return "objects";
    case PayloadKind::kPointCloud:
      return "points";
  }
  return "unknown";
}

namespace internal {

Status CheckSenderMeta(const SenderMeta& meta, std::string_view format) {
  for (int i = 0; i < 16; ++i)
    if (!std::isfinite(meta.pose[i]))
      return Status(StatusCode::kInvalidArgument, std::string(format) + ": sender pose entry " +
                                                      std::to_string(i) + " is not finite");
  if (meta.pose[12] != 0 || meta.pose[13] != 0 || meta.pose[14] != 0 || meta.pose[15] != 1)
    return Status(StatusCode::kInvalidArgument,
                  std::string(format) + ": sender pose's last row is not 0 0 0 1");
  return OkStatus();
}

void WriteSenderBlock(const std::array<uint8_t, 4>& magic, uint8_t flags, uint16_t field,
                      const SenderMeta& meta, uint8_t* p) {
  std::memcpy(p, magic.data(), 4);
  p[4] = 1;
  p[5] = flags;
  Put<uint16_t>(p + 6, field);
  Put<uint32_t>(p + 8, meta.sender);
  Put<uint32_t>(p + 12, meta.sequence);
  Put<int64_t>(p + 16, meta.stamp_ns);
  for (int i = 0; i < 12; ++i) Put<float>(p + 24 + 4 * i, meta.pose[i]);
}

StatusOr<SenderBlock> ReadSenderBlock(std::span<const uint8_t> bytes,
                                      const std::array<uint8_t, 4>& magic, size_t fixed_bytes,
                                      std::string_view format) {
  const size_t n = bytes.size();
  const uint8_t* p = bytes.data();
  const std::string name(format);
  if (n > 0 && std::memcmp(p, magic.data(), std::min<size_t>(n, 4)) != 0)
    return Status(StatusCode::kBadMagic, name + " does not start with its magic '" +
                                             std::string(magic.begin(), magic.end()) + "'");
  if (n < 5 || n < fixed_bytes) {
    if (n >= 5 && p[4] != 1)
      return Status(StatusCode::kUnsupportedVersion,
                    name + " version " + std::to_string(p[4]) + " (this build reads 1)");
    return Status(StatusCode::kTruncated, name + " has " + std::to_string(n) +
                                              " bytes, its fixed part needs " +
                                              std::to_string(fixed_bytes));
  }
  if (p[4] != 1)
    return Status(StatusCode::kUnsupportedVersion,
                  name + " version " + std::to_string(p[4]) + " (this build reads 1)");
  SenderBlock b;
  b.flags = p[5];
  b.field = Get<uint16_t>(p + 6);
  b.meta.sender = Get<uint32_t>(p + 8);
  b.meta.sequence = Get<uint32_t>(p + 12);
  b.meta.stamp_ns = Get<int64_t>(p + 16);
  for (int i = 0; i < 12; ++i) {
    b.meta.pose[i] = Get<float>(p + 24 + 4 * i);
    if (!std::isfinite(b.meta.pose[i]))
      return Status(StatusCode::kCorrupt,
                    name + ": sender pose entry " + std::to_string(i) + " is not finite");
  }
  b.meta.pose[12] = b.meta.pose[13] = b.meta.pose[14] = 0.0f;
  b.meta.pose[15] = 1.0f;
  return b;
}

Status CheckSeal(std::span<const uint8_t> bytes, uint64_t expected_total, std::string_view format) {
  const std::string name(format);
  if (bytes.size() < expected_total)
    return Status(StatusCode::kTruncated, name + " has " + std::to_string(bytes.size()) +
                                              " bytes, its header says " +
                                              std::to_string(expected_total));
  if (bytes.size() > expected_total)
    return Status(StatusCode::kCorrupt, name + " has " +
                                            std::to_string(bytes.size() - expected_total) +
                                            " bytes after its checksum");
  const size_t signed_bytes = bytes.size() - kPayloadChecksumSize;
  if (Checksum(bytes.data(), signed_bytes) != Get<uint64_t>(bytes.data() + signed_bytes))
    return Status(StatusCode::kChecksumMismatch, name + ": XXH3-64 checksum does not match");
  return OkStatus();
}

void AppendChecksum(std::vector<uint8_t>* out) {
  const uint64_t sum = Checksum(out->data(), out->size());
  const size_t n = out->size();
  out->resize(n + kPayloadChecksumSize);
  Put<uint64_t>(out->data() + n, sum);
}

}  // namespace internal
}  // namespace fadelink::codec
