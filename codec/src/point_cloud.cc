#include "fadelink/codec/point_cloud.h"

#include <zstd.h>

#include <algorithm>
#include <cmath>
#include <string>

#include "codec_internal.h"
#include "payload_internal.h"

namespace fadelink::codec {
namespace {

constexpr std::string_view kFormat = "point cloud";
constexpr uint8_t kFlagZstdBody = 0x01;

// Appends m of `from`'s indices, evenly spaced (from.size() >= m), to *out.
void EvenlySpaced(const std::vector<uint32_t>& from, size_t m, std::vector<uint32_t>* out) {
  const double step = static_cast<double>(from.size()) / static_cast<double>(m);
  for (size_t j = 0; j < m; ++j) out->push_back(from[static_cast<size_t>((j + 0.5) * step)]);
}

}  // namespace

struct PointCloudEncoder::Impl {
  std::vector<int16_t> q;           // 3 per input point (valid for sendable points only)
  std::vector<uint32_t> high, low;  // sendable point indices by priority, scan order
  std::vector<uint32_t> picked_high, picked_low, keep;
  std::vector<uint8_t> body, zbody;
  ZSTD_CCtx* zstd = nullptr;
  ~Impl() { ZSTD_freeCCtx(zstd); }

  // Quantises every point to cm (q) and sorts the sendable ones by priority (high, low);
  // kInvalidArgument naming a non-finite point.
  Status Quantise(std::span<const float> xyz, float priority_z, size_t* unsendable);
  // How many of the sendable points go out (*n) under the byte budget, and the body they make.
  Status FitBudget(const PointCloudOptions& options, size_t* n, size_t* body_bytes,
                   bool* zstd_used);

  // The m points to send, in scan order.
  void Pick(size_t m) {
    picked_high.clear();
    picked_low.clear();
    if (m >= high.size()) {
      picked_high = high;
      if (m > high.size()) EvenlySpaced(low, m - high.size(), &picked_low);
    } else if (m > 0) {
      EvenlySpaced(high, m, &picked_high);
    }
    keep.resize(picked_high.size() + picked_low.size());
    std::merge(picked_high.begin(), picked_high.end(), picked_low.begin(), picked_low.end(),
               keep.begin());
  }
  // Writes the planar raw body of `keep`.
  void WriteBody() {
    const size_t n = keep.size();
    body.resize(kPointBytes * n);
    for (int axis = 0; axis < 3; ++axis) {
      uint8_t* p = body.data() + 2 * n * axis;
      for (size_t i = 0; i < n; ++i)
        internal::Put<int16_t>(p + 2 * i, q[3 * size_t{keep[i]} + axis]);
    }
  }
  // Compresses `body` into `zbody`; false when zstd fails or does not shrink it.
  Status Compress(int level, bool* shrunk) {
    *shrunk = false;
    if (body.empty()) return OkStatus();
    if (zstd == nullptr) zstd = ZSTD_createCCtx();
    if (zstd == nullptr) return Status(StatusCode::kInternal, "ZSTD_createCCtx failed");
    zbody.resize(ZSTD_compressBound(body.size()));
    const size_t z =
        ZSTD_compressCCtx(zstd, zbody.data(), zbody.size(), body.data(), body.size(), level);
    if (ZSTD_isError(z))
      return Status(StatusCode::kInternal,
                    std::string("zstd compression failed: ") + ZSTD_getErrorName(z));
    zbody.resize(z);
    *shrunk = z < body.size();
    return OkStatus();
  }
  // Body bytes of m points (compressed when that is smaller and zstd is on).
  Status SizeOf(size_t m, int level, size_t* body_bytes, bool* zstd_used) {
    Pick(m);
    WriteBody();
    *zstd_used = false;
    *body_bytes = body.size();
    if (level > 0) {
      FADELINK_RETURN_IF_ERROR(Compress(level, zstd_used));
      if (*zstd_used) *body_bytes = zbody.size();
    }
    return OkStatus();
  }
};

PointCloudEncoder::PointCloudEncoder() : impl_(std::make_unique<Impl>()) {}
PointCloudEncoder::~PointCloudEncoder() = default;

namespace {

// The option and input checks of PointCloudEncoder::Encode.
Status CheckPointCloudInput(std::span<const float> xyz, const SenderMeta& meta,
                            const PointCloudOptions& options) {
  const std::string name(kFormat);
  if (xyz.size() % 3 != 0)
    return Status(StatusCode::kInvalidArgument,
                  name + ": " + std::to_string(xyz.size()) + " floats is not 3 per point");
  if (options.zstd_level < 0 || options.zstd_level > ZSTD_maxCLevel())
    return Status(StatusCode::kInvalidArgument,
                  name + ": zstd level " + std::to_string(options.zstd_level) + " outside 0.." +
                      std::to_string(ZSTD_maxCLevel()));
  if (std::isnan(options.priority_z))
    return Status(StatusCode::kInvalidArgument, name + ": priority_z is NaN");
  FADELINK_RETURN_IF_ERROR(internal::CheckSenderMeta(meta, kFormat));
  if (options.byte_budget > 0 && options.byte_budget < kPointCloudFixedBytes)
    return Status(StatusCode::kResourceExhausted,
                  name + ": byte budget " + std::to_string(options.byte_budget) + " below the " +
                      std::to_string(kPointCloudFixedBytes) + "-byte empty cloud");
  if (xyz.size() / 3 > 0xffffffffu)
    return Status(StatusCode::kOutOfRange, name + ": more than 2^32 - 1 points");
  return OkStatus();
}

}  // namespace

Status PointCloudEncoder::Impl::Quantise(std::span<const float> xyz, float priority_z,
                                         size_t* unsendable) {
  const size_t points = xyz.size() / 3;
  q.resize(3 * points);
  high.clear();
  low.clear();
  *unsendable = 0;
  for (size_t i = 0; i < points; ++i) {
    bool sendable = true;
    for (int axis = 0; axis < 3; ++axis) {
      const float v = xyz[3 * i + axis];
      if (!std::isfinite(v))
        return Status(
            StatusCode::kInvalidArgument,
            std::string(kFormat) + ": point " + std::to_string(i) + " has a non-finite coordinate");
      const float cm = std::round(v * 100.0f);
      if (std::fabs(cm) > 32767.0f) {
        sendable = false;
        continue;
      }
      q[3 * i + axis] = static_cast<int16_t>(cm);
    }
    if (!sendable) {
      ++*unsendable;
      continue;
    }
    (xyz[3 * i + 2] >= priority_z ? high : low).push_back(static_cast<uint32_t>(i));
  }
  return OkStatus();
}

Status PointCloudEncoder::Impl::FitBudget(const PointCloudOptions& options, size_t* n,
                                          size_t* body_bytes, bool* zstd_used) {
  const size_t sendable = high.size() + low.size();
  *n = sendable;
  if (options.byte_budget > 0)
    *n = std::min(*n, (options.byte_budget - kPointCloudFixedBytes) / kPointBytes);
  FADELINK_RETURN_IF_ERROR(SizeOf(*n, options.zstd_level, body_bytes, zstd_used));
  if (options.byte_budget > 0 && options.zstd_level > 0 && *n < sendable) {
    // zstd makes room for more points: binary search the largest count that still fits.
    // Compressed size is nearly but not strictly monotone, so only counts that were checked to
    // fit are kept, and the search is capped.
    const size_t room = options.byte_budget - kPointCloudFixedBytes;
    size_t lo = *n, hi = sendable;
    size_t best = *n;
    for (int iter = 0; iter < 14 && lo < hi; ++iter) {
      const size_t mid = lo + (hi - lo + 1) / 2;
      size_t b = 0;
      bool z = false;
      FADELINK_RETURN_IF_ERROR(SizeOf(mid, options.zstd_level, &b, &z));
      if (b <= room) {
        lo = mid;
        best = mid;
      } else {
        hi = mid - 1;
      }
    }
    *n = best;
    FADELINK_RETURN_IF_ERROR(SizeOf(*n, options.zstd_level, body_bytes, zstd_used));
  }
  return OkStatus();
}

Status PointCloudEncoder::Encode(std::span<const float> xyz, const SenderMeta& meta,
                                 const PointCloudOptions& options, std::vector<uint8_t>* out,
                                 PointCloudStats* stats) {
  FADELINK_RETURN_IF_ERROR(CheckPointCloudInput(xyz, meta, options));
  const size_t points = xyz.size() / 3;
  Impl& s = *impl_;
  size_t unsendable = 0;
  FADELINK_RETURN_IF_ERROR(s.Quantise(xyz, options.priority_z, &unsendable));
  const size_t sendable = s.high.size() + s.low.size();
  size_t n = 0, body_bytes = 0;
  bool zstd_used = false;
  FADELINK_RETURN_IF_ERROR(s.FitBudget(options, &n, &body_bytes, &zstd_used));
  const std::vector<uint8_t>& body = zstd_used ? s.zbody : s.body;
  out->resize(kPointCloudHeaderSize + body.size());
  uint8_t* p = out->data();
  internal::WriteSenderBlock(kPointCloudMagic, zstd_used ? kFlagZstdBody : 0, 0, meta, p);
  internal::Put<uint32_t>(p + 72, static_cast<uint32_t>(points));
  internal::Put<uint32_t>(p + 76, static_cast<uint32_t>(n));
  internal::Put<uint32_t>(p + 80, static_cast<uint32_t>(body.size()));
  if (!body.empty()) std::memcpy(p + kPointCloudHeaderSize, body.data(), body.size());
  internal::AppendChecksum(out);
  if (stats) {
    stats->scan_points = points;
    stats->unsendable = unsendable;
    stats->sent = n;
    stats->bytes = out->size();
    stats->zstd = zstd_used;
    stats->budget_limited = n < sendable;
  }
  return OkStatus();
}

struct PointCloudDecoder::Impl {
  PointCloudDecoderOptions options;
  std::vector<uint8_t> body;
  ZSTD_DCtx* zstd = nullptr;
  ~Impl() { ZSTD_freeDCtx(zstd); }
};

PointCloudDecoder::PointCloudDecoder(const PointCloudDecoderOptions& options)
    : impl_(std::make_unique<Impl>()) {
  impl_->options = options;
}
PointCloudDecoder::~PointCloudDecoder() = default;

StatusOr<PointCloudHeader> PointCloudDecoder::Peek(std::span<const uint8_t> bytes) {
  using internal::Get;
  const std::string name(kFormat);
  FADELINK_ASSIGN_OR_RETURN(
      internal::SenderBlock b,
      internal::ReadSenderBlock(bytes, kPointCloudMagic, kPointCloudFixedBytes, kFormat));
  if ((b.flags & ~kFlagZstdBody) != 0)
    return Status(StatusCode::kCorrupt,
                  name + " byte 5: unknown flag bits " + std::to_string(b.flags));
  if (b.field != 0) return Status(StatusCode::kCorrupt, name + " bytes 6..7: reserved, not 0");
  PointCloudHeader h;
  h.meta = b.meta;
  h.zstd = (b.flags & kFlagZstdBody) != 0;
  h.scan_points = Get<uint32_t>(bytes.data() + 72);
  h.points = Get<uint32_t>(bytes.data() + 76);
  h.body_bytes = Get<uint32_t>(bytes.data() + 80);
  if (h.points > h.scan_points)
    return Status(StatusCode::kCorrupt, name + ": " + std::to_string(h.points) +
                                            " points on the wire but " +
                                            std::to_string(h.scan_points) + " in the scan");
  const uint64_t raw = uint64_t{kPointBytes} * h.points;
  if (!h.zstd && h.body_bytes != raw)
    return Status(StatusCode::kCorrupt, name + ": body of " + std::to_string(h.body_bytes) +
                                            " bytes for " + std::to_string(h.points) +
                                            " points (expected " + std::to_string(raw) + ")");
  if (h.zstd && (h.points == 0 || h.body_bytes == 0))
    return Status(StatusCode::kCorrupt, name + ": zstd flag on an empty body");
  const uint64_t total = uint64_t{kPointCloudFixedBytes} + h.body_bytes;
  if (bytes.size() < total)
    return Status(StatusCode::kTruncated, name + " has " + std::to_string(bytes.size()) +
                                              " bytes, its header says " + std::to_string(total));
  if (bytes.size() > total)
    return Status(StatusCode::kCorrupt, name + " has " + std::to_string(bytes.size() - total) +
                                            " bytes after its checksum");
  return h;
}

Status PointCloudDecoder::Decode(std::span<const uint8_t> bytes, PointCloudHeader* header,
                                 std::vector<float>* xyz) {
  const std::string name(kFormat);
  FADELINK_ASSIGN_OR_RETURN(*header, Peek(bytes));
  const PointCloudHeader& h = *header;
  FADELINK_RETURN_IF_ERROR(internal::CheckSeal(bytes, h.total_bytes(), kFormat));
  if (h.points > impl_->options.max_points)
    return Status(StatusCode::kResourceExhausted, name + ": " + std::to_string(h.points) +
                                                      " points exceed the limit of " +
                                                      std::to_string(impl_->options.max_points));
  const size_t n = h.points;
  const uint8_t* body = bytes.data() + kPointCloudHeaderSize;
  if (h.zstd) {
    Impl& s = *impl_;
    if (s.zstd == nullptr) s.zstd = ZSTD_createDCtx();
    if (s.zstd == nullptr) return Status(StatusCode::kInternal, "ZSTD_createDCtx failed");
    s.body.resize(kPointBytes * n);
    const size_t got =
        ZSTD_decompressDCtx(s.zstd, s.body.data(), s.body.size(), body, h.body_bytes);
    if (ZSTD_isError(got))
      return Status(StatusCode::kCorrupt,
                    name + ": zstd body does not decode: " + ZSTD_getErrorName(got));
    if (got != s.body.size())
      return Status(StatusCode::kCorrupt, name + ": zstd body decodes to " + std::to_string(got) +
                                              " bytes, " + std::to_string(n) + " points need " +
                                              std::to_string(s.body.size()));
    body = s.body.data();
  }
  xyz->resize(3 * n);
  for (int axis = 0; axis < 3; ++axis) {
    const uint8_t* p = body + 2 * n * axis;
    for (size_t i = 0; i < n; ++i) (*xyz)[3 * i + axis] = internal::Get<int16_t>(p + 2 * i) * 0.01f;
  }
  return OkStatus();
}

}  // namespace fadelink::codec
