#include "fadelink/agents/pipeline/inbox.h"

#include <catch2/catch.hpp>

namespace fadelink::agents {
namespace {

constexpr int64_t kMs = 1'000'000;

Inbound Stamped(int64_t stamp_ns) {
  Inbound in;
  in.stamp_ns = stamp_ns;
  in.payload = {1, 2, 3};
  return in;
}

TEST_CASE("inbox: stale by stamp (too old, in the future) and by sequence, each counted once",
          "[agents][inbox]") {
  Inbox inbox(/*max_age_ns=*/80 * kMs, /*future_ns=*/20 * kMs);
  const int64_t now = 1'000'000 * kMs;
  inbox.Put(1, 0, Stamped(now - 30 * kMs), now);  // fine
  inbox.Put(2, 0, Stamped(now + 15 * kMs), now);  // ahead, but within the tolerance
  inbox.Put(3, 0, Stamped(now + 25 * kMs), now);  // sender's clock ahead: future
  inbox.Put(4, 0, Stamped(now - 81 * kMs), now);  // older than a deadline: too old
  inbox.Put(1, 1, Stamped(now - 10 * kMs), now);  // next frame, kept for later
  StaleCounts s = inbox.stale();
  CHECK(s.stamp_in_future == 1);
  CHECK(s.stamp_too_old == 1);
  CHECK(s.late_by_sequence == 0);
  auto frame0 = inbox.Take(0);
  REQUIRE(frame0.size() == 2);
  CHECK(frame0.count(1) == 1);
  CHECK(frame0.count(2) == 1);
  CHECK(frame0[1].payload == std::vector<uint8_t>{1, 2, 3});
  // Frame 0 is fused: a fresh-stamped message for it is now late by sequence.
  inbox.Put(5, 0, Stamped(now), now);
  // A message that is both too old and late counts once, by its stamp.
  inbox.Put(6, 0, Stamped(now - 200 * kMs), now);
  s = inbox.stale();
  CHECK(s.late_by_sequence == 1);
  CHECK(s.stamp_too_old == 2);
  CHECK(s.total() == 4);
  // A frame skipped while waiting (frame 1 never taken) goes stale when a later frame is taken.
  auto frame2 = inbox.Take(2);
  CHECK(frame2.empty());
  CHECK(inbox.stale().late_by_sequence == 2);
}

TEST_CASE(
    "inbox: frames too far ahead of the receiver are dropped and counted, so it holds a bounded "
    "number",
    "[agents][inbox]") {
  Inbox inbox(80 * kMs, 20 * kMs, /*max_ahead_frames=*/10);
  const int64_t now = 1'000'000 * kMs;
  // A receiver behind its senders: they deliver frames 0..99 while it has fused nothing.
  for (uint32_t f = 0; f < 100; ++f)
    for (uint32_t sender : {1u, 2u}) inbox.Put(sender, f, Stamped(now), now);
  CHECK(inbox.held() == 2 * 11);  // frames 0..10 of each sender
  CHECK(inbox.stale().ahead_of_receiver == 2 * 89);
  CHECK(inbox.stale().total() == 2 * 89);
  // A sender claiming a huge sequence number is not held either.
  inbox.Put(3, 4'000'000'000u, Stamped(now), now);
  CHECK(inbox.held() == 22);
  CHECK(inbox.stale().ahead_of_receiver == 2 * 89 + 1);
  // Once frames are fused the window moves with the receiver.
  CHECK(inbox.Take(5).size() == 2);     // frames 0..4 stale by sequence, 5 taken
  CHECK(inbox.held() == 2 * 5);         // 6..10
  inbox.Put(1, 16, Stamped(now), now);  // next frame 6 + 10: inside the window
  inbox.Put(1, 17, Stamped(now), now);  // outside
  CHECK(inbox.held() == 11);
  CHECK(inbox.stale().ahead_of_receiver == 2 * 89 + 2);
  CHECK(inbox.stale().late_by_sequence == 2 * 5);
}

TEST_CASE("inbox: waits for the senders of a frame or until the deadline by the given clock",
          "[agents][inbox]") {
  Inbox inbox(80 * kMs, 20 * kMs);
  transport::ManualClock clock(1000 * kMs);
  inbox.Put(1, 3, Stamped(clock.NowNs()), clock.NowNs());
  inbox.Put(2, 3, Stamped(clock.NowNs()), clock.NowNs());
  inbox.WaitFor(3, 2, clock.NowNs() + 50 * kMs, clock);  // both there: returns at once
  clock.Advance(60 * kMs);
  inbox.WaitFor(3, 3, clock.NowNs() - 10 * kMs, clock);  // deadline passed: returns at once
  CHECK(inbox.Take(3).size() == 2);
}

TEST_CASE("offset clock: the system clock shifted by a fixed amount", "[agents][inbox]") {
  const OffsetClock ahead(250 * kMs);
  const int64_t before = transport::SystemClock::Instance()->NowNs();
  const int64_t shifted = ahead.NowNs();
  const int64_t after = transport::SystemClock::Instance()->NowNs();
  CHECK(shifted >= before + 250 * kMs);
  CHECK(shifted <= after + 250 * kMs);
}

}  // namespace
}  // namespace fadelink::agents
