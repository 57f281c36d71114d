#include "fadelink/transport/budget.h"

#include <algorithm>
#include <cmath>

#include "fadelink/core/check.h"

namespace fadelink::transport {

namespace {
uint32_t Pad4(uint64_t n) { return static_cast<uint32_t>((n + 3) & ~uint64_t{3}); }
}  // namespace

std::vector<uint32_t> WireModel::Datagrams(uint64_t serialized_bytes) const {
  const uint32_t prefix = ip_udp_bytes + rtps_header_bytes + info_dst_bytes + info_ts_bytes;
  const uint32_t fragment = FragmentSize();
  std::vector<uint32_t> out;
  if (serialized_bytes <= fragment) {
    out.push_back(prefix + data_bytes + Pad4(serialized_bytes) + statistics_bytes + security_bytes);
    return out;
  }
  const uint64_t fragments = (serialized_bytes + fragment - 1) / fragment;
  out.reserve(fragments);
  for (uint64_t f = 0; f < fragments; ++f) {
    const uint64_t len = std::min<uint64_t>(fragment, serialized_bytes - f * fragment);
    out.push_back(prefix + data_frag_bytes + Pad4(len) + statistics_bytes + security_bytes);
  }
  return out;
}

AirCost SampleAirCost(const LinkParams& link, const WireModel& wire, uint64_t serialized_bytes) {
  const std::vector<uint32_t> datagrams = wire.Datagrams(serialized_bytes);
  return CostOfDatagrams(link, datagrams);
}

int64_t BudgetParams::FramePeriodNs() const {
  FADELINK_CHECK(frame_rate_hz > 0, "frame rate must be positive");
  return static_cast<int64_t>(std::llround(1e9 / frame_rate_hz));
}

uint64_t FrameCapacityBytes(const LinkParams& link, const BudgetParams& budget) {
  FADELINK_CHECK(budget.frame_rate_hz > 0, "frame rate must be positive");
  return static_cast<uint64_t>(std::floor(link.rate_bps / 8.0 / budget.frame_rate_hz));
}

uint64_t ShareBytes(const LinkParams& link, const BudgetParams& budget, size_t neighbours_in_range,
                    std::span<const uint32_t> heard_counts) {
  size_t crowd = neighbours_in_range;
  if (budget.policy == SharePolicy::kTwoHopFair) {
    for (uint32_t c : heard_counts) crowd = std::max<size_t>(crowd, c);
  }
  const uint64_t share = FrameCapacityBytes(link, budget) / (1 + crowd);
  return share > budget.status_reserve_bytes ? share - budget.status_reserve_bytes : 0;
}

uint64_t CodecBudgetForShare(const LinkParams& link, const WireModel& wire,
                             uint64_t fixed_sample_bytes, uint64_t share_on_air_bytes,
                             uint64_t max_payload_bytes) {
  auto fits = [&](uint64_t payload) {
    return SampleAirCost(link, wire, fixed_sample_bytes + payload).on_air_bytes <=
           share_on_air_bytes;
  };
  if (!fits(0)) return 0;
  // The on-air cost is monotone in the payload size: binary search the largest that fits.
  uint64_t lo = 0, hi = max_payload_bytes;
  if (fits(hi)) return hi;
  while (hi - lo > 1) {
    const uint64_t mid = lo + (hi - lo) / 2;
    (fits(mid) ? lo : hi) = mid;
  }
  return lo;
}

BudgetAccountant::BudgetAccountant(uint64_t capacity_bytes) : capacity_(capacity_bytes) {}

bool BudgetAccountant::Add(uint32_t frame_sequence, uint64_t on_air_bytes) {
  std::lock_guard<std::mutex> lock(mu_);
  Frame& f = frames_[frame_sequence];
  f.total += on_air_bytes;
  peak_ = std::max(peak_, f.total);
  const bool newly_over = f.total > capacity_ && !f.reported;
  if (newly_over) {
    f.reported = true;
    violations_.push_back({frame_sequence, f.total, capacity_});
  }
  // Frames older than the window are complete: nothing of theirs is still on the way.
  while (frames_.size() > kWindowFrames) frames_.erase(frames_.begin());
  return newly_over;
}

std::vector<BudgetAccountant::Violation> BudgetAccountant::Violations() const {
  std::lock_guard<std::mutex> lock(mu_);
  return violations_;
}

size_t BudgetAccountant::violation_count() const {
  std::lock_guard<std::mutex> lock(mu_);
  return violations_.size();
}

uint64_t BudgetAccountant::PeakFrameBytes() const {
  std::lock_guard<std::mutex> lock(mu_);
  return peak_;
}

}  // namespace fadelink::transport
