#include "idl_conversion.h"

#include <cmath>
#include <cstring>

namespace fadelink::transport::internal {

namespace rtps = eprosima::fastrtps::rtps;

bool BevType::serialize(void* data, rtps::SerializedPayload_t* payload) {
  auto* sample = static_cast<BevSample*>(data);
  if (!sample->use_raw) return SparseBevPubSubType::serialize(&sample->msg, payload);
  if (sample->raw.size() > payload->max_size) return false;
  std::memcpy(payload->data, sample->raw.data(), sample->raw.size());
  payload->length = static_cast<uint32_t>(sample->raw.size());
  payload->encapsulation = CDR_LE;
  return true;
}

bool BevType::deserialize(rtps::SerializedPayload_t* payload, void* data) {
  bool ok = false;
  try {
    ok = SparseBevPubSubType::deserialize(payload, &static_cast<BevSample*>(data)->msg);
  } catch (...) {  // Fast CDR throws more than the one exception the generated code catches
    ok = false;
  }
  if (!ok) failures_->fetch_add(1, std::memory_order_relaxed);
  return ok;
}

std::function<uint32_t()> BevType::getSerializedSizeProvider(void* data) {
  auto* sample = static_cast<BevSample*>(data);
  if (sample->use_raw) {
    const auto n = static_cast<uint32_t>(sample->raw.size());
    return [n] { return n; };
  }
  return SparseBevPubSubType::getSerializedSizeProvider(&sample->msg);
}

int64_t ToNs(const fadelink::msg::Time& t) {
  return int64_t{t.sec()} * 1'000'000'000 + t.nanosec();
}

fadelink::msg::Time FromNs(int64_t ns) {
  fadelink::msg::Time t;
  int64_t sec = ns / 1'000'000'000, rem = ns % 1'000'000'000;
  if (rem < 0) rem += 1'000'000'000, --sec;
  t.sec(static_cast<int32_t>(sec));
  t.nanosec(static_cast<uint32_t>(rem));
  return t;
}

void ToIdl(const Pose& p, fadelink::msg::Pose3D* out) {
  out->x(p.x), out->y(p.y), out->z(p.z), out->roll(p.roll), out->pitch(p.pitch), out->yaw(p.yaw);
}

Pose FromIdl(const fadelink::msg::Pose3D& p) {
  return {p.x(), p.y(), p.z(), p.roll(), p.pitch(), p.yaw()};
}

void ToIdl(const BevHeader& h, fadelink::msg::SparseBev* m) {
  m->header().stamp(FromNs(h.stamp_ns));
  m->header().frame_id(h.frame_id);
  m->sender(h.sender);
  m->sequence_number(h.sequence);
  m->sent_ns(h.sent_ns);
  ToIdl(h.pose, &m->pose());
  auto& g = m->grid();
  g.x_min(h.grid.x_min), g.y_min(h.grid.y_min), g.z_min(h.grid.z_min);
  g.x_max(h.grid.x_max), g.y_max(h.grid.y_max), g.z_max(h.grid.z_max);
  g.voxel_size(h.grid.voxel_size);
  g.downsample(static_cast<uint16_t>(h.grid.downsample));
  const bool valid = h.grid.Validate().ok();
  g.height(static_cast<uint16_t>(valid ? h.grid.height() : 0));
  g.width(static_cast<uint16_t>(valid ? h.grid.width() : 0));
  auto& c = m->codec();
  c.format_version(h.codec.format_version), c.channels(h.codec.channels);
  c.compressed_channels(h.codec.compressed_channels), c.dtype(h.codec.dtype);
  c.policy(h.codec.policy), c.k(h.codec.k);
}

Status FromIdl(const fadelink::msg::SparseBev& m, BevHeader* h) {
  if (m.payload().size() > kMaxPayloadBytes) {
    return Status(StatusCode::kOutOfRange,
                  "SparseBev payload of " + std::to_string(m.payload().size()) +
                      " B exceeds the bound " + std::to_string(kMaxPayloadBytes));
  }
  if (m.header().frame_id().size() > 256) {
    return Status(StatusCode::kCorrupt, "SparseBev frame_id longer than 256 characters");
  }
  if (m.header().stamp().nanosec() >= 1'000'000'000u) {
    return Status(StatusCode::kCorrupt, "SparseBev stamp nanosec >= 1e9");
  }
  const auto& p = m.pose();
  for (double v : {p.x(), p.y(), p.z(), p.roll(), p.pitch(), p.yaw()}) {
    if (!std::isfinite(v)) return Status(StatusCode::kCorrupt, "SparseBev pose is not finite");
  }
  h->stamp_ns = ToNs(m.header().stamp());
  h->frame_id = m.header().frame_id();
  h->sender = m.sender();
  h->sequence = m.sequence_number();
  h->sent_ns = m.sent_ns();
  h->pose = FromIdl(m.pose());
  const auto& g = m.grid();
  h->grid.x_min = g.x_min(), h->grid.y_min = g.y_min(), h->grid.z_min = g.z_min();
  h->grid.x_max = g.x_max(), h->grid.y_max = g.y_max(), h->grid.z_max = g.z_max();
  h->grid.voxel_size = g.voxel_size();
  h->grid.downsample = g.downsample();
  const auto& c = m.codec();
  h->codec = {c.format_version(), c.channels(), c.compressed_channels(),
              c.dtype(),          c.policy(),   c.k()};
  return OkStatus();
}

uint64_t SampleBytes(const fadelink::msg::SparseBev& m) {
  return fadelink::msg::SparseBev::getCdrSerializedSize(m) + 4;
}

uint64_t FixedSampleBytes(const std::string& frame_id) {
  fadelink::msg::SparseBev m;
  m.header().frame_id(frame_id);
  return SampleBytes(m);
}

uint64_t MaxStatusSampleBytes(const std::string& frame_id) {
  fadelink::msg::AgentStatus s;
  s.header().frame_id(frame_id);
  s.neighbours_heard(std::vector<uint32_t>(kMaxNeighboursHeard, 0));
  return fadelink::msg::AgentStatus::getCdrSerializedSize(s) + 4;
}

fadelink::msg::AgentStatus MakeStatus(int64_t stamp_ns, const std::string& frame_id,
                                      uint32_t sender, uint32_t sequence, const Pose& pose,
                                      double frame_rate_hz, std::vector<uint32_t> heard) {
  fadelink::msg::AgentStatus s;
  s.header().stamp(FromNs(stamp_ns));
  s.header().frame_id(frame_id);
  s.sender(sender);
  s.sequence_number(sequence);
  ToIdl(pose, &s.pose());
  s.frame_rate_hz(static_cast<float>(frame_rate_hz));
  s.neighbours_heard(std::move(heard));
  return s;
}

}  // namespace fadelink::transport::internal
