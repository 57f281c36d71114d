#include "fadelink/transport/internal/delivery_queue.h"

#include <algorithm>
#include <chrono>
#include <utility>

namespace fadelink::transport::internal {

namespace {
// Delivered payload buffers kept for reuse.
constexpr size_t kSpareBuffers = 4;
}  // namespace

DeliveryQueue::DeliveryQueue(const Clock* clock, Deliver deliver)
    : clock_(clock), deliver_(std::move(deliver)) {}

void DeliveryQueue::Start() {
  clock_observer_ = clock_->AddObserver([this] {
    // Taking the lock orders the move before the delivery thread's next look at the clock.
    { std::lock_guard<std::mutex> lock(mu_); }
    cv_.notify_all();
  });
  observed_ = clock_observer_ != 0;
  thread_ = std::thread([this] { Loop(); });
}

void DeliveryQueue::Stop() {
  if (clock_observer_ != 0) clock_->RemoveObserver(clock_observer_);
  clock_observer_ = 0;
  {
    std::lock_guard<std::mutex> lock(mu_);
    stop_ = true;
  }
  cv_.notify_all();
  if (thread_.joinable()) thread_.join();
}

void DeliveryQueue::Push(Pending p, std::vector<uint8_t>* payload) {
  {
    std::lock_guard<std::mutex> lock(mu_);
    p.payload.swap(*payload);
    if (!spare_buffers_.empty()) {
      payload->swap(spare_buffers_.back());
      spare_buffers_.pop_back();
    }
    queue_.push(std::move(p));
    peak_ = std::max<uint64_t>(peak_, queue_.size());
  }
  cv_.notify_all();
}

bool DeliveryQueue::Drain(int64_t timeout_ns) const {
  std::unique_lock<std::mutex> lock(mu_);
  return cv_.wait_for(lock, std::chrono::nanoseconds(timeout_ns),
                      [this] { return queue_.empty() && !delivering_; });
}

DeliveryQueue::Occupancy DeliveryQueue::occupancy() const {
  std::lock_guard<std::mutex> lock(mu_);
  return {queue_.size(), peak_};
}

void DeliveryQueue::Loop() {
  std::unique_lock<std::mutex> lock(mu_);
  while (!stop_) {
    if (queue_.empty()) {
      cv_.wait(lock, [this] { return stop_ || !queue_.empty(); });
      continue;
    }
    const int64_t now = clock_->NowNs();
    const int64_t due = queue_.top().due_ns;
    if (due > now) {
      // Woken by a new message, stop, or (manual clock) a clock move; a paced clock sleeps
      // for the difference; only a manual clock without observers is polled.
      if (clock_->Paced()) {
        cv_.wait_for(lock, std::chrono::nanoseconds(due - now));
      } else if (observed_) {
        cv_.wait(lock);
      } else {
        cv_.wait_for(lock, std::chrono::nanoseconds(std::min<int64_t>(due - now, 2'000'000)));
      }
      continue;
    }
    Pending p = std::move(const_cast<Pending&>(queue_.top()));
    queue_.pop();
    delivering_ = true;
    lock.unlock();
    deliver_(p);
    lock.lock();
    if (spare_buffers_.size() < kSpareBuffers) spare_buffers_.push_back(std::move(p.payload));
    delivering_ = false;
    cv_.notify_all();
  }
}

}  // namespace fadelink::transport::internal
