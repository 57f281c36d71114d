// Internal to the transport layer and its tests (not a stable API): the senders a participant keeps
// state for, fed by both topics (a status sample says where a neighbour is and how many it hears; a
// BEV sample refreshes its pose). Bounded, because sender ids come from the network and without
// security anyone can claim any: with `capacity` known, a new sender takes the place of the one
// silent longest if that one has been silent beyond the timeout (vehicles pass by for hours), else
// it is refused (AgentStats::senders_evicted / senders_refused count both).
//
// Time is passed in, never read, so tests drive it with a ManualClock. Not thread-safe: the
// participant holds its state mutex around every call.
#pragma once

#include <cstddef>
#include <cstdint>
#include <map>
#include <optional>
#include <vector>

#include "fadelink/transport/participant.h"

namespace fadelink::transport::internal {

class NeighbourTable {
 public:
  struct Entry {
    Pose pose;
    uint32_t heard_count = 0;    // how many agents it hears (its last status)
    int64_t last_heard_ns = 0;   // last status sample; 0 when none yet
    int64_t last_sample_ns = 0;  // last sample of either topic (what eviction looks at)
  };
  // What happened to a sample's sender.
  struct Tracked {
    Entry* entry = nullptr;           // null: refused (full, and nobody silent long enough)
    std::optional<uint32_t> evicted;  // the sender whose place it took
  };

  // `timeout_ns`: how long a neighbour counts as heard after its last status, and how long a
  // sender must have been silent to be evicted. `range_m`: the radio range, nullopt when there
  // is none (no link model: every neighbour heard is in range).
  NeighbourTable(int64_t timeout_ns, std::optional<double> range_m,
                 size_t capacity = kMaxTrackedSenders);

  // A sample of either topic from `sender` at `now_ns`: finds or makes its entry and stamps
  // last_sample_ns.
  Tracked Track(uint32_t sender, int64_t now_ns);
  // A status sample: Track, then the pose, heard count and last_heard_ns it announces.
  Tracked OnStatus(uint32_t sender, int64_t now_ns, const Pose& pose, uint32_t heard_count);
  // A BEV sample: Track, then its pose (the freshest this table has of the sender).
  Tracked OnSample(uint32_t sender, int64_t now_ns, const Pose& pose);

  bool InRange(double distance_m) const { return !range_m_ || distance_m <= *range_m_; }
  // The neighbours heard (status) within the timeout at `now_ns`, by id, seen from `own`.
  std::vector<NeighbourInfo> Heard(int64_t now_ns, const Pose& own) const;
  // Ids of those heard and in range, at most kMaxNeighboursHeard (the status message's list).
  std::vector<uint32_t> HeardInRange(int64_t now_ns, const Pose& own) const;

  size_t size() const { return entries_.size(); }
  const Entry* Find(uint32_t sender) const;

 private:
  int64_t timeout_ns_;
  std::optional<double> range_m_;
  size_t capacity_;
  std::map<uint32_t, Entry> entries_;
};

}  // namespace fadelink::transport::internal
