#include "fadelink/transport/internal/neighbour_table.h"

#include <algorithm>

namespace fadelink::transport::internal {

NeighbourTable::NeighbourTable(int64_t timeout_ns, std::optional<double> range_m, size_t capacity)
    : timeout_ns_(timeout_ns), range_m_(range_m), capacity_(capacity) {}

NeighbourTable::Tracked NeighbourTable::Track(uint32_t sender, int64_t now_ns) {
  Tracked out;
  if (!entries_.contains(sender) && entries_.size() >= capacity_) {
    auto stalest =
        std::min_element(entries_.begin(), entries_.end(), [](const auto& a, const auto& b) {
          return a.second.last_sample_ns < b.second.last_sample_ns;
        });
    if (now_ns - stalest->second.last_sample_ns <= timeout_ns_) return out;
    out.evicted = stalest->first;
    entries_.erase(stalest);
  }
  Entry& e = entries_[sender];
  e.last_sample_ns = now_ns;
  out.entry = &e;
  return out;
}

NeighbourTable::Tracked NeighbourTable::OnStatus(uint32_t sender, int64_t now_ns, const Pose& pose,
                                                 uint32_t heard_count) {
  Tracked t = Track(sender, now_ns);
  if (t.entry != nullptr) {
    t.entry->pose = pose;
    t.entry->heard_count = heard_count;
    t.entry->last_heard_ns = now_ns;
  }
  return t;
}

NeighbourTable::Tracked NeighbourTable::OnSample(uint32_t sender, int64_t now_ns,
                                                 const Pose& pose) {
  Tracked t = Track(sender, now_ns);
  if (t.entry != nullptr) t.entry->pose = pose;
  return t;
}

std::vector<NeighbourInfo> NeighbourTable::Heard(int64_t now_ns, const Pose& own) const {
  std::vector<NeighbourInfo> out;
  for (const auto& [id, e] : entries_) {
    if (now_ns - e.last_heard_ns > timeout_ns_) continue;
    const double distance = GroundDistance(own, e.pose);
    out.push_back({id, e.pose, distance, InRange(distance), e.heard_count, e.last_heard_ns});
  }
  return out;
}

std::vector<uint32_t> NeighbourTable::HeardInRange(int64_t now_ns, const Pose& own) const {
  std::vector<uint32_t> heard;
  for (const NeighbourInfo& n : Heard(now_ns, own)) {
    if (n.in_range && heard.size() < kMaxNeighboursHeard) heard.push_back(n.agent);
  }
  return heard;
}

const NeighbourTable::Entry* NeighbourTable::Find(uint32_t sender) const {
  auto it = entries_.find(sender);
  return it == entries_.end() ? nullptr : &it->second;
}

}  // namespace fadelink::transport::internal
