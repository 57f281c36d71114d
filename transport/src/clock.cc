#include "fadelink/transport/clock.h"

#include <chrono>

namespace fadelink::transport {

int64_t SystemClock::NowNs() const {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}

const SystemClock* SystemClock::Instance() {
  static const SystemClock* const clock = new SystemClock();
  return clock;
}

uint64_t ManualClock::AddObserver(std::function<void()> on_change) const {
  std::lock_guard<std::mutex> lock(observers_mu_);
  const uint64_t id = next_observer_++;
  observers_.emplace(id, std::move(on_change));
  return id;
}

void ManualClock::RemoveObserver(uint64_t id) const {
  std::lock_guard<std::mutex> lock(observers_mu_);
  observers_.erase(id);
}

void ManualClock::Notify() const {
  std::lock_guard<std::mutex> lock(observers_mu_);
  for (const auto& [id, fn] : observers_) fn();
}

}  // namespace fadelink::transport
