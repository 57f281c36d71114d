// Clocks for everything timed in the transport (link model, budget frames, statistics).
// Injectable so tests drive time by hand (vanetza-style ManualClock) and get deterministic
// results; production uses SystemClock, whose epoch (Unix time) is shared by every process and
// network namespace on a host, so a sender's stamp and a receiver's clock are comparable.
#pragma once

#include <atomic>
#include <cstdint>

namespace fadelink::transport {

class Clock {
 public:
  virtual ~Clock() = default;
  // Nanoseconds since the Unix epoch (or since the ManualClock's start). Thread-safe.
  virtual int64_t NowNs() const = 0;
};

// CLOCK_REALTIME: comparable across processes on one host.
class SystemClock final : public Clock {
 public:
  int64_t NowNs() const override;
  // A process-wide instance (never destroyed).
  static const SystemClock* Instance();
};

// Time moves only when a test says so.
class ManualClock final : public Clock {
 public:
  explicit ManualClock(int64_t start_ns = 0) : now_ns_(start_ns) {}
  int64_t NowNs() const override { return now_ns_.load(std::memory_order_acquire); }
  void Set(int64_t now_ns) { now_ns_.store(now_ns, std::memory_order_release); }
  void Advance(int64_t delta_ns) { now_ns_.fetch_add(delta_ns, std::memory_order_acq_rel); }

 private:
  std::atomic<int64_t> now_ns_;
};

}  // namespace fadelink::transport
