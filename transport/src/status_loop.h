// Internal to the transport layer: the thread that announces a participant on the status
// topic, now and then at a fixed rate until stopped. What it publishes is the participant's
// business (Participant::Impl::PublishStatus); this is only the timing and the shutdown.
#pragma once

#include <chrono>
#include <condition_variable>
#include <functional>
#include <mutex>
#include <thread>

namespace fadelink::transport::internal {

class StatusLoop {
 public:
  StatusLoop() = default;
  ~StatusLoop() { Stop(); }
  StatusLoop(const StatusLoop&) = delete;
  StatusLoop& operator=(const StatusLoop&) = delete;

  // Calls `tick` on a new thread at once and then every 1 / rate_hz seconds (at least every
  // 100 s: rates below 0.01 Hz count as 0.01 Hz). REQUIRES: not started.
  void Start(double rate_hz, std::function<void()> tick);
  // Wakes and joins the thread; a running tick finishes first. Idempotent.
  void Stop();

 private:
  std::mutex mu_;
  std::condition_variable cv_;
  bool stop_ = false;
  std::thread thread_;
};

}  // namespace fadelink::transport::internal
