#include "fadelink/agents/pipeline/inbox.h"

#include <algorithm>
#include <chrono>
#include <utility>

namespace fadelink::agents {

void Inbox::Put(uint32_t sender, uint32_t sequence, Inbound msg, int64_t now_ns) {
  std::lock_guard<std::mutex> lock(mu_);
  if (msg.stamp_ns > now_ns + future_ns_) {
    ++stale_.stamp_in_future;
  } else if (now_ns - msg.stamp_ns > max_age_ns_) {
    ++stale_.stamp_too_old;
  } else if (static_cast<int64_t>(sequence) < next_frame_) {
    ++stale_.late_by_sequence;
  } else if (static_cast<int64_t>(sequence) > next_frame_ + max_ahead_frames_) {
    ++stale_.ahead_of_receiver;
  } else {
    messages_[sender][sequence] = std::move(msg);
    cv_.notify_all();
  }
}

void Inbox::WaitFor(int frame, size_t count, int64_t deadline_ns, const transport::Clock& clock) {
  std::unique_lock<std::mutex> lock(mu_);
  while (true) {
    size_t have = 0;
    for (const auto& [sender, by_seq] : messages_) have += by_seq.count(frame);
    const int64_t now = clock.NowNs();
    if (have >= count || now >= deadline_ns) return;
    // Bounded waits: a manual clock in tests moves without notifying.
    cv_.wait_for(lock, std::chrono::nanoseconds(std::min<int64_t>(deadline_ns - now, 5'000'000)));
  }
}

std::map<uint32_t, Inbound> Inbox::Take(int frame) {
  std::lock_guard<std::mutex> lock(mu_);
  std::map<uint32_t, Inbound> out;
  for (auto& [sender, by_seq] : messages_) {
    for (auto it = by_seq.begin(); it != by_seq.end() && static_cast<int>(it->first) <= frame;) {
      if (static_cast<int>(it->first) == frame) {
        out[sender] = std::move(it->second);
      } else {
        ++stale_.late_by_sequence;
      }
      it = by_seq.erase(it);
    }
  }
  next_frame_ = frame + 1;
  return out;
}

StaleCounts Inbox::stale() const {
  std::lock_guard<std::mutex> lock(mu_);
  return stale_;
}

size_t Inbox::held() const {
  std::lock_guard<std::mutex> lock(mu_);
  size_t n = 0;
  for (const auto& [sender, by_seq] : messages_) n += by_seq.size();
  return n;
}

}  // namespace fadelink::agents
