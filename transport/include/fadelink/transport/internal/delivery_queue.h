// Internal to the transport layer and its tests (not a stable API): messages between Fast DDS's
// receive thread and the application. The receive path pushes every accepted message with the time
// the link model releases it; one delivery thread hands each over (in due order) when the
// participant's clock reaches that time. A slow callback (decode) then never runs on the receive
// thread, where it would let the socket buffer overflow. Payload buffers are recycled: the next
// take deserialises into warm memory instead of a fresh allocation.
#pragma once

#include <condition_variable>
#include <cstdint>
#include <functional>
#include <mutex>
#include <queue>
#include <thread>
#include <vector>

#include "fadelink/transport/clock.h"
#include "fadelink/transport/link_model.h"
#include "fadelink/transport/participant.h"

namespace fadelink::transport::internal {

struct Pending {
  int64_t due_ns = 0;  // the clock time it is delivered at
  int64_t dds_arrival_ns = 0;
  BevHeader header;
  std::vector<uint8_t> payload;
  double distance_m = 0;
  LinkVerdict verdict;
  bool operator>(const Pending& o) const { return due_ns > o.due_ns; }
};

class DeliveryQueue {
 public:
  // Runs on the delivery thread, one message at a time, with no lock of the queue held.
  using Deliver = std::function<void(const Pending&)>;

  // `clock` must outlive the queue.
  DeliveryQueue(const Clock* clock, Deliver deliver);
  ~DeliveryQueue() { Stop(); }
  DeliveryQueue(const DeliveryQueue&) = delete;
  DeliveryQueue& operator=(const DeliveryQueue&) = delete;

  // Starts the delivery thread (and, with a clock that announces its moves, listens to it).
  void Start();
  // Stops and joins the thread; what is still queued is not delivered. Idempotent.
  void Stop();

  // Queues `p` with the bytes of `*payload`, which gets a recycled buffer (or an empty one)
  // in exchange. Thread-safe.
  void Push(Pending p, std::vector<uint8_t>* payload);
  // Blocks until nothing is queued or being delivered, or the timeout passes.
  bool Drain(int64_t timeout_ns) const;

  struct Occupancy {
    uint64_t queued = 0;
    uint64_t peak = 0;  // the most queued at once since construction
  };
  Occupancy occupancy() const;

 private:
  void Loop();

  const Clock* clock_;
  Deliver deliver_;
  mutable std::mutex mu_;
  mutable std::condition_variable cv_;
  std::priority_queue<Pending, std::vector<Pending>, std::greater<>> queue_;
  std::vector<std::vector<uint8_t>> spare_buffers_;  // delivered payloads, reused by takes
  uint64_t peak_ = 0;
  bool delivering_ = false;
  bool stop_ = false;
  std::thread thread_;
  uint64_t clock_observer_ = 0;  // a ManualClock wakes the thread when it moves
  bool observed_ = false;        // set before the thread starts, then only read
};

}  // namespace fadelink::transport::internal
