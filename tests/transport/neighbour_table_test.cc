// The neighbour table under a ManualClock: timeout, eviction of the sender silent longest,
// refusal when full, range. No DDS: the participant tests cover the same rules end to end.
#include "fadelink/transport/internal/neighbour_table.h"

#include <catch2/catch.hpp>

#include "fadelink/transport/clock.h"

using fadelink::transport::kMaxNeighboursHeard;
using fadelink::transport::kMaxTrackedSenders;
using fadelink::transport::ManualClock;
using fadelink::transport::Pose;
using fadelink::transport::internal::NeighbourTable;

namespace {
constexpr int64_t kTimeout = 3'000'000'000;
constexpr int64_t kStart = 1'000'000'000'000;
}  // namespace

TEST_CASE("neighbour table: heard within the timeout after a status, not after", "[transport]") {
  ManualClock clock(kStart);
  NeighbourTable table(kTimeout, /*range_m=*/100.0);
  REQUIRE(table.OnStatus(7, clock.NowNs(), {30, 40, 0, 0, 0, 0}, 2).entry != nullptr);
  auto heard = table.Heard(clock.NowNs(), Pose{});
  REQUIRE(heard.size() == 1);
  CHECK(heard[0].agent == 7);
  CHECK(heard[0].distance_m == Approx(50.0));
  CHECK(heard[0].in_range);
  CHECK(heard[0].heard_count == 2);
  CHECK(heard[0].last_heard_ns == kStart);
  clock.Advance(kTimeout);  // exactly the timeout: still heard
  CHECK(table.Heard(clock.NowNs(), Pose{}).size() == 1);
  clock.Advance(1);
  CHECK(table.Heard(clock.NowNs(), Pose{}).empty());
  CHECK(table.size() == 1);  // forgotten for the share, still tracked
}

TEST_CASE("neighbour table: a BEV sample alone tracks the sender but is not a status",
          "[transport]") {
  ManualClock clock(kStart);
  NeighbourTable table(kTimeout, 100.0);
  const auto t = table.OnSample(9, clock.NowNs(), {1, 2, 0, 0, 0, 0});
  REQUIRE(t.entry != nullptr);
  CHECK_FALSE(t.evicted);
  CHECK(t.entry->pose.x == 1);
  CHECK(t.entry->last_sample_ns == kStart);
  CHECK(t.entry->last_heard_ns == 0);
  CHECK(table.Heard(clock.NowNs(), Pose{}).empty());
  // A later sample refreshes the pose the status announced.
  REQUIRE(table.OnStatus(9, clock.NowNs(), {5, 0, 0, 0, 0, 0}, 0).entry != nullptr);
  clock.Advance(10);
  REQUIRE(table.OnSample(9, clock.NowNs(), {6, 0, 0, 0, 0, 0}).entry != nullptr);
  const auto heard = table.Heard(clock.NowNs(), Pose{});
  REQUIRE(heard.size() == 1);
  CHECK(heard[0].pose.x == 6);
  CHECK(heard[0].last_heard_ns == kStart);
}

TEST_CASE("neighbour table: full, a new sender is refused while everybody was heard recently",
          "[transport]") {
  ManualClock clock(kStart);
  NeighbourTable table(kTimeout, 100.0);
  for (uint32_t id = 0; id < kMaxTrackedSenders; ++id) {
    const auto t = table.OnSample(1000 + id, clock.NowNs(), Pose{});
    REQUIRE(t.entry != nullptr);
    REQUIRE_FALSE(t.evicted);
    clock.Advance(1'000'000);
  }
  CHECK(table.size() == kMaxTrackedSenders);
  clock.Set(kStart + kTimeout);  // the first sender is silent exactly the timeout: not beyond
  const auto refused = table.OnSample(5000, clock.NowNs(), Pose{});
  CHECK(refused.entry == nullptr);
  CHECK_FALSE(refused.evicted);
  CHECK(table.Find(5000) == nullptr);
  CHECK(table.size() == kMaxTrackedSenders);
  // A known sender is never refused.
  CHECK(table.OnSample(1003, clock.NowNs(), Pose{}).entry != nullptr);
}

TEST_CASE("neighbour table: full, a new sender evicts the one silent longest beyond the timeout",
          "[transport]") {
  ManualClock clock(kStart);
  NeighbourTable table(kTimeout, 100.0);
  for (uint32_t id = 0; id < kMaxTrackedSenders; ++id) {
    REQUIRE(table.OnSample(1000 + id, clock.NowNs(), Pose{}).entry != nullptr);
  }
  clock.Advance(kTimeout + 1);
  // Everybody but 1000 and 1001 speaks again; those two were last heard at the same time.
  for (uint32_t id = 2; id < kMaxTrackedSenders; ++id) {
    REQUIRE(table.OnSample(1000 + id, clock.NowNs(), Pose{}).entry != nullptr);
  }
  const auto first = table.OnStatus(6000, clock.NowNs(), Pose{}, 0);
  REQUIRE(first.entry != nullptr);
  REQUIRE(first.evicted);
  CHECK(*first.evicted == 1000);  // the stalest; ties go to the lowest id
  const auto second = table.OnSample(6001, clock.NowNs(), Pose{});
  REQUIRE(second.evicted);
  CHECK(*second.evicted == 1001);
  CHECK(table.size() == kMaxTrackedSenders);
  CHECK(table.Find(1000) == nullptr);
  CHECK(table.Find(6000) != nullptr);
  // Nobody left silent beyond the timeout: the next new one is refused.
  CHECK(table.OnSample(6002, clock.NowNs(), Pose{}).entry == nullptr);
}

TEST_CASE("neighbour table: radio range and the status list", "[transport]") {
  ManualClock clock(kStart);
  NeighbourTable ranged(kTimeout, 100.0);
  NeighbourTable unranged(kTimeout, std::nullopt);
  for (NeighbourTable* t : {&ranged, &unranged}) {
    REQUIRE(t->OnStatus(1, clock.NowNs(), {100, 0, 0, 0, 0, 0}, 0).entry != nullptr);
    REQUIRE(t->OnStatus(2, clock.NowNs(), {100.5, 0, 0, 0, 0, 0}, 0).entry != nullptr);
  }
  CHECK(ranged.InRange(100.0));
  CHECK_FALSE(ranged.InRange(100.5));
  CHECK(unranged.InRange(1e9));
  CHECK(ranged.HeardInRange(clock.NowNs(), Pose{}) == std::vector<uint32_t>{1});
  CHECK(unranged.HeardInRange(clock.NowNs(), Pose{}) == std::vector<uint32_t>{1, 2});
  // The status list holds at most kMaxNeighboursHeard ids (a bigger table is possible).
  NeighbourTable big(kTimeout, std::nullopt, kMaxNeighboursHeard + 6);
  for (uint32_t id = 0; id < kMaxNeighboursHeard + 6; ++id) {
    REQUIRE(big.OnStatus(id, clock.NowNs(), Pose{}, 0).entry != nullptr);
  }
  CHECK(big.Heard(clock.NowNs(), Pose{}).size() == kMaxNeighboursHeard + 6);
  CHECK(big.HeardInRange(clock.NowNs(), Pose{}).size() == kMaxNeighboursHeard);
}
