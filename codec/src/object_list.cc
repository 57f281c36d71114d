#include "fadelink/codec/object_list.h"

#include <algorithm>
#include <cmath>
#include <numeric>
#include <string>

#include "codec_internal.h"
#include "payload_internal.h"

namespace fadelink::codec {
namespace {

constexpr std::string_view kFormat = "object list";
constexpr int kYawLimit = 31416;  // round(pi / 1e-4)

std::string BoxName(size_t i) { return "box " + std::to_string(i); }

// Wraps into [-pi, pi] (in double) before quantising.
double WrapYaw(double yaw) {
  yaw = std::remainder(yaw, 2.0 * 3.14159265358979323846);
  return yaw;
}

Status CheckBox(const core::Box3d& b, size_t i) {
  const float fields[] = {b.x, b.y, b.z, b.l, b.w, b.h, b.yaw, b.score};
  for (float v : fields)
    if (!std::isfinite(v))
      return Status(StatusCode::kInvalidArgument,
                    std::string(kFormat) + ": " + BoxName(i) + " has a non-finite field");
  if (b.score < 0.0f || b.score > 1.0f)
    return Status(StatusCode::kInvalidArgument, std::string(kFormat) + ": " + BoxName(i) +
                                                    " score " + std::to_string(b.score) +
                                                    " outside [0, 1]");
  if (b.l <= 0.0f || b.w <= 0.0f || b.h <= 0.0f)
    return Status(StatusCode::kInvalidArgument,
                  std::string(kFormat) + ": " + BoxName(i) + " has a size <= 0");
  for (float v : {b.x, b.y, b.z})
    if (std::round(std::fabs(v) * 100.0f) > 32767.0f)
      return Status(StatusCode::kOutOfRange,
                    std::string(kFormat) + ": " + BoxName(i) + " centre beyond +-327.67 m");
  for (float v : {b.l, b.w, b.h})
    if (std::round(v * 100.0f) > 65535.0f)
      return Status(StatusCode::kOutOfRange,
                    std::string(kFormat) + ": " + BoxName(i) + " size above 655.35 m");
  return OkStatus();
}

}  // namespace

std::string_view ObjectClassName(ObjectClass c) {
  switch (c) {
    case ObjectClass::kUnknown:
      return "unknown";
    case ObjectClass::kCar:
      return "car";
    case ObjectClass::kVan:
      return "van";
    case ObjectClass::kTruck:
      return "truck";
    case ObjectClass::kPedestrian:
      return "pedestrian";
    case ObjectClass::kCyclist:
      return "cyclist";
  }
  return "unknown";
}

Status EncodeObjectList(std::span<const core::Box3d> boxes, std::span<const ObjectClass> classes,
                        const SenderMeta& meta, const ObjectListOptions& options,
                        std::vector<uint8_t>* out, ObjectListStats* stats) {
  using internal::Put;
  if (!classes.empty() && classes.size() != boxes.size())
    return Status(StatusCode::kInvalidArgument,
                  std::string(kFormat) + ": " + std::to_string(classes.size()) + " classes for " +
                      std::to_string(boxes.size()) + " boxes");
  FADELINK_RETURN_IF_ERROR(internal::CheckSenderMeta(meta, kFormat));
  if (options.byte_budget > 0 && options.byte_budget < kObjectListFixedBytes)
    return Status(StatusCode::kResourceExhausted,
                  std::string(kFormat) + ": byte budget " + std::to_string(options.byte_budget) +
                      " below the " + std::to_string(kObjectListFixedBytes) + "-byte empty list");
  for (size_t i = 0; i < boxes.size(); ++i) {
    FADELINK_RETURN_IF_ERROR(CheckBox(boxes[i], i));
    if (!classes.empty() &&
        static_cast<uint8_t>(classes[i]) > static_cast<uint8_t>(ObjectClass::kCyclist))
      return Status(StatusCode::kInvalidArgument, std::string(kFormat) + ": " + BoxName(i) +
                                                      " has an unknown class " +
                                                      std::to_string(static_cast<int>(classes[i])));
  }
  std::vector<size_t> order;
  order.reserve(boxes.size());
  for (size_t i = 0; i < boxes.size(); ++i)
    if (boxes[i].score >= options.min_score) order.push_back(i);
  std::stable_sort(order.begin(), order.end(),
                   [&](size_t a, size_t b) { return boxes[a].score > boxes[b].score; });
  const size_t candidates = order.size();
  size_t n = std::min(candidates, kMaxObjects);
  if (options.byte_budget > 0)
    n = std::min(n, (options.byte_budget - kObjectListFixedBytes) / kObjectBytes);
  out->resize(kSenderBlockSize + kObjectBytes * n);
  uint8_t* p = out->data();
  internal::WriteSenderBlock(kObjectListMagic, 0, static_cast<uint16_t>(n), meta, p);
  p += kSenderBlockSize;
  for (size_t j = 0; j < n; ++j, p += kObjectBytes) {
    const core::Box3d& b = boxes[order[j]];
    Put<int16_t>(p + 0, static_cast<int16_t>(std::lround(b.x * 100.0)));
    Put<int16_t>(p + 2, static_cast<int16_t>(std::lround(b.y * 100.0)));
    Put<int16_t>(p + 4, static_cast<int16_t>(std::lround(b.z * 100.0)));
    // A positive size below 0.5 cm still goes out as 1 cm: the decoder rejects 0.
    Put<uint16_t>(p + 6, static_cast<uint16_t>(std::max<long>(1, std::lround(b.l * 100.0))));
    Put<uint16_t>(p + 8, static_cast<uint16_t>(std::max<long>(1, std::lround(b.w * 100.0))));
    Put<uint16_t>(p + 10, static_cast<uint16_t>(std::max<long>(1, std::lround(b.h * 100.0))));
    const long yaw = std::clamp<long>(std::lround(WrapYaw(b.yaw) * 1e4), -kYawLimit, kYawLimit);
    Put<int16_t>(p + 12, static_cast<int16_t>(yaw));
    p[14] = static_cast<uint8_t>(std::lround(b.score * 255.0f));
    p[15] = classes.empty() ? 0 : static_cast<uint8_t>(classes[order[j]]);
  }
  internal::AppendChecksum(out);
  if (stats) {
    stats->candidates = candidates;
    stats->sent = n;
    stats->bytes = out->size();
    stats->budget_limited = n < candidates;
  }
  return OkStatus();
}

StatusOr<SenderMeta> PeekObjectList(std::span<const uint8_t> bytes, size_t* objects) {
  FADELINK_ASSIGN_OR_RETURN(
      internal::SenderBlock b,
      internal::ReadSenderBlock(bytes, kObjectListMagic, kObjectListFixedBytes, kFormat));
  if (b.flags != 0)
    return Status(StatusCode::kCorrupt,
                  std::string(kFormat) + " byte 5: unknown flag bits " + std::to_string(b.flags));
  const size_t total = kObjectListFixedBytes + kObjectBytes * size_t{b.field};
  if (bytes.size() < total)
    return Status(StatusCode::kTruncated,
                  std::string(kFormat) + " has " + std::to_string(bytes.size()) + " bytes, " +
                      std::to_string(b.field) + " objects need " + std::to_string(total));
  if (bytes.size() > total)
    return Status(StatusCode::kCorrupt, std::string(kFormat) + " has " +
                                            std::to_string(bytes.size() - total) +
                                            " bytes after its checksum");
  if (objects) *objects = b.field;
  return b.meta;
}

Status DecodeObjectList(std::span<const uint8_t> bytes, ObjectListMessage* out) {
  using internal::Get;
  size_t n = 0;
  FADELINK_ASSIGN_OR_RETURN(out->meta, PeekObjectList(bytes, &n));
  FADELINK_RETURN_IF_ERROR(
      internal::CheckSeal(bytes, kObjectListFixedBytes + kObjectBytes * n, kFormat));
  out->boxes.resize(n);
  out->classes.resize(n);
  const uint8_t* p = bytes.data() + kSenderBlockSize;
  for (size_t j = 0; j < n; ++j, p += kObjectBytes) {
    core::Box3d& b = out->boxes[j];
    b.x = Get<int16_t>(p + 0) * 0.01f;
    b.y = Get<int16_t>(p + 2) * 0.01f;
    b.z = Get<int16_t>(p + 4) * 0.01f;
    const uint16_t l = Get<uint16_t>(p + 6), w = Get<uint16_t>(p + 8), h = Get<uint16_t>(p + 10);
    if (l == 0 || w == 0 || h == 0)
      return Status(StatusCode::kCorrupt,
                    std::string(kFormat) + ": object " + std::to_string(j) + " has a size of 0");
    b.l = l * 0.01f, b.w = w * 0.01f, b.h = h * 0.01f;
    const int16_t yaw = Get<int16_t>(p + 12);
    if (yaw < -kYawLimit || yaw > kYawLimit)
      return Status(StatusCode::kOutOfRange, std::string(kFormat) + ": object " +
                                                 std::to_string(j) + " yaw " + std::to_string(yaw) +
                                                 " beyond +-31416 (pi)");
    b.yaw = yaw * 1e-4f;
    b.score = p[14] / 255.0f;
    if (j > 0 && p[14] > p[14 - static_cast<ptrdiff_t>(kObjectBytes)])
      return Status(StatusCode::kCorrupt, std::string(kFormat) + ": object " + std::to_string(j) +
                                              " scores higher than the one before it");
    if (p[15] > static_cast<uint8_t>(ObjectClass::kCyclist))
      return Status(StatusCode::kCorrupt, std::string(kFormat) + ": object " + std::to_string(j) +
                                              " has unknown class " + std::to_string(p[15]));
    out->classes[j] = static_cast<ObjectClass>(p[15]);
  }
  return OkStatus();
}

}  // namespace fadelink::codec
