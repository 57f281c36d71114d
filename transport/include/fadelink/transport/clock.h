// Clocks for everything timed in the transport (link model, budget frames, statistics).
// Injectable so tests drive time by hand (vanetza-style ManualClock) and get deterministic
// results; production uses SystemClock, whose epoch (Unix time) is shared by every process and
// network namespace on a host, so a sender's stamp and a receiver's clock are comparable.
#pragma once

#include <atomic>
#include <cstdint>
#include <functional>
#include <map>
#include <mutex>

namespace fadelink::transport {

class Clock {
 public:
  virtual ~Clock() = default;
  // Nanoseconds since the Unix epoch (or since the ManualClock's start). Thread-safe.
  virtual int64_t NowNs() const = 0;
  // True when time moves by itself at real speed, so a wait for a clock time can sleep for the
  // difference (SystemClock and clocks derived from it). ManualClock: false.
  virtual bool Paced() const { return true; }
  // Clocks that move only when told call `on_change` (on the thread that moves them) after
  // every move until RemoveObserver(id), so waiters wake on events instead of polling. Returns
  // 0 when the clock has no observers (then a non-paced clock must be polled).
  virtual uint64_t AddObserver(std::function<void()> on_change) const { return 0; }
  // Blocks until no call of that observer is running; afterwards it is never called again.
  virtual void RemoveObserver(uint64_t id) const {}
};

// CLOCK_REALTIME: comparable across processes on one host.
class SystemClock final : public Clock {
 public:
  int64_t NowNs() const override;
  // A process-wide instance (never destroyed).
  static const SystemClock* Instance();
};

// Time moves only when a test says so; every move is announced to the observers.
class ManualClock final : public Clock {
 public:
  explicit ManualClock(int64_t start_ns = 0) : now_ns_(start_ns) {}
  int64_t NowNs() const override { return now_ns_.load(std::memory_order_acquire); }
  bool Paced() const override { return false; }
  void Set(int64_t now_ns) {
    now_ns_.store(now_ns, std::memory_order_release);
    Notify();
  }
  void Advance(int64_t delta_ns) {
    now_ns_.fetch_add(delta_ns, std::memory_order_acq_rel);
    Notify();
  }
  uint64_t AddObserver(std::function<void()> on_change) const override;
  void RemoveObserver(uint64_t id) const override;

 private:
  void Notify() const;

  std::atomic<int64_t> now_ns_;
  mutable std::mutex observers_mu_;  // held while observers run, so removal waits for them
  mutable std::map<uint64_t, std::function<void()>> observers_;
  mutable uint64_t next_observer_ = 1;
};

}  // namespace fadelink::transport
