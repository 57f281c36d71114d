// Inbox: a receiving agent's neighbour messages waiting for their frame, and its clock.
//
// Filled by the participant's delivery thread (Put), drained by the frame loop (WaitFor, Take).
// A message is stale (dropped, never fused, counted by cause) when, by the receiver's clock at
// arrival, its stamp (the sender's clock when it started encoding) is more than `future_ns`
// ahead (the sender's clock is off) or more than `max_age_ns` old (older than a frame's
// deadline), or when its frame was already fused (late by sequence). The stamp is checked first:
// it is what tells a skewed clock from a slow link. A message for a frame more than
// `max_ahead_frames` after the next one this receiver fuses is dropped too (ahead of the
// receiver): a receiver that falls behind its senders (a saturated CPU) would otherwise hold
// their future frames without bound, and so would one fed huge sequence numbers.
//
// Thread safety: every method may be called from any thread.
#pragma once

#include <condition_variable>
#include <cstdint>
#include <map>
#include <mutex>
#include <vector>

#include "fadelink/transport/clock.h"

namespace fadelink::agents {

struct Inbound {
  std::vector<uint8_t> payload;
  int64_t stamp_ns = 0;
  int64_t delivered_ns = 0;
};

// Why neighbour messages were dropped unfused.
struct StaleCounts {
  uint64_t late_by_sequence = 0;   // its frame was already fused
  uint64_t stamp_too_old = 0;      // older than a frame deadline when it arrived
  uint64_t stamp_in_future = 0;    // stamped later than the receiver's clock + tolerance
  uint64_t ahead_of_receiver = 0;  // its frame is more than max_ahead_frames ahead of this one's
  uint64_t total() const {
    return late_by_sequence + stamp_too_old + stamp_in_future + ahead_of_receiver;
  }
};

class Inbox {
 public:
  // 50 frames: 5 s at 10 Hz, far more than any deadline waits.
  static constexpr int64_t kMaxAheadFrames = 50;
  Inbox(int64_t max_age_ns, int64_t future_ns, int64_t max_ahead_frames = kMaxAheadFrames)
      : max_age_ns_(max_age_ns), future_ns_(future_ns), max_ahead_frames_(max_ahead_frames) {}

  // Keeps the message for its frame, or counts it stale. `now_ns` is the receiver's clock.
  void Put(uint32_t sender, uint32_t sequence, Inbound msg, int64_t now_ns);
  // Waits until `count` senders have frame `frame` or `clock` reaches `deadline_ns`.
  void WaitFor(int frame, size_t count, int64_t deadline_ns, const transport::Clock& clock);
  // Takes frame `frame`'s messages by sender; older frames still waiting are stale (late by
  // sequence), and from now on so is every message of a frame <= `frame`.
  std::map<uint32_t, Inbound> Take(int frame);
  StaleCounts stale() const;
  // Messages held for frames not fused yet (the soak watches this).
  size_t held() const;

 private:
  const int64_t max_age_ns_, future_ns_, max_ahead_frames_;
  mutable std::mutex mu_;
  std::condition_variable cv_;
  std::map<uint32_t, std::map<uint32_t, Inbound>> messages_;
  int64_t next_frame_ = 0;
  StaleCounts stale_;
};

// An agent's clock: the system clock shifted by a fixed offset (AgentConfig::clock_offset_ns,
// for injecting clock skew).
class OffsetClock final : public transport::Clock {
 public:
  explicit OffsetClock(int64_t offset_ns) : offset_ns_(offset_ns) {}
  int64_t NowNs() const override {
    return transport::SystemClock::Instance()->NowNs() + offset_ns_;
  }

 private:
  const int64_t offset_ns_;
};

}  // namespace fadelink::agents
