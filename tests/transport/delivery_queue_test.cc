// The delivery queue under a ManualClock: messages leave in due order when the clock reaches
// them (the thread is woken by the clock's moves), payload buffers are recycled.
#include "fadelink/transport/internal/delivery_queue.h"

#include <atomic>
#include <catch2/catch.hpp>
#include <chrono>
#include <mutex>
#include <thread>
#include <vector>

#include "fadelink/transport/clock.h"

using fadelink::transport::ManualClock;
using fadelink::transport::internal::DeliveryQueue;
using fadelink::transport::internal::Pending;

namespace {

Pending Due(int64_t due_ns, uint32_t sequence) {
  Pending p;
  p.due_ns = due_ns;
  p.header.sequence = sequence;
  return p;
}

}  // namespace

TEST_CASE("delivery queue: holds messages until the manual clock reaches them, in due order",
          "[transport]") {
  ManualClock clock(1'000);
  std::mutex mu;
  std::vector<uint32_t> order;
  std::vector<int64_t> at;
  std::vector<size_t> sizes;
  DeliveryQueue queue(&clock, [&](const Pending& p) {
    std::lock_guard<std::mutex> lock(mu);
    order.push_back(p.header.sequence);
    at.push_back(clock.NowNs());
    sizes.push_back(p.payload.size());
  });
  queue.Start();
  std::vector<uint8_t> bytes(100, 1);
  queue.Push(Due(3'000, 2), &bytes);
  CHECK(bytes.empty());  // moved into the queue; no spare buffer yet
  bytes.assign(50, 2);
  queue.Push(Due(2'000, 1), &bytes);
  CHECK(queue.occupancy().queued == 2);
  CHECK(queue.occupancy().peak == 2);
  std::this_thread::sleep_for(std::chrono::milliseconds(50));
  CHECK_FALSE(queue.Drain(0));
  clock.Set(2'000);
  auto delivered = [&] {
    std::lock_guard<std::mutex> lock(mu);
    return order.size();
  };
  for (int i = 0; i < 500 && delivered() != 1; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
  REQUIRE(delivered() == 1);
  CHECK(queue.occupancy().queued == 1);
  clock.Set(5'000);
  REQUIRE(queue.Drain(5'000'000'000LL));
  std::lock_guard<std::mutex> lock(mu);
  CHECK(order == std::vector<uint32_t>{1, 2});
  CHECK(at.front() == 2'000);
  CHECK(sizes == std::vector<size_t>{50, 100});
  CHECK(queue.occupancy().queued == 0);
  CHECK(queue.occupancy().peak == 2);
}

TEST_CASE("delivery queue: a delivered payload's buffer is handed back to the next push",
          "[transport]") {
  ManualClock clock(1'000);
  std::atomic<int> delivered{0};
  DeliveryQueue queue(&clock, [&](const Pending&) { ++delivered; });
  queue.Start();
  std::vector<uint8_t> bytes(4096, 7);
  const uint8_t* buffer = bytes.data();
  queue.Push(Due(0, 0), &bytes);  // due already
  REQUIRE(queue.Drain(5'000'000'000LL));
  CHECK(delivered == 1);
  std::vector<uint8_t> next(10, 3);
  queue.Push(Due(1'000'000, 1), &next);
  CHECK(next.data() == buffer);  // the recycled buffer, capacity kept
  CHECK(next.capacity() >= 4096);
  queue.Stop();  // what is queued is not delivered
  CHECK(delivered == 1);
}
