#include "status_loop.h"

#include <algorithm>
#include <cstdint>
#include <utility>

namespace fadelink::transport::internal {

void StatusLoop::Start(double rate_hz, std::function<void()> tick) {
  const auto period = std::chrono::nanoseconds(static_cast<int64_t>(1e9 / std::max(0.01, rate_hz)));
  thread_ = std::thread([this, period, tick = std::move(tick)] {
    std::unique_lock<std::mutex> lock(mu_);
    while (!stop_) {
      lock.unlock();
      tick();
      lock.lock();
      cv_.wait_for(lock, period, [this] { return stop_; });
    }
  });
}

void StatusLoop::Stop() {
  {
    std::lock_guard<std::mutex> lock(mu_);
    stop_ = true;
  }
  cv_.notify_all();
  if (thread_.joinable()) thread_.join();
}

}  // namespace fadelink::transport::internal
