// Multi-process tests of the participant: real child processes (fadelink_transport_peer) on
// loopback and in two network namespaces joined by a tbf-shaped veth pair. Each test uses its
// own DDS domain so parallel test runs do not see each other.
#include "fadelink/transport/participant.h"

#include <fcntl.h>
#include <signal.h>
#include <spawn.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <catch2/catch.hpp>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "fadelink/transport/testing/raw_publisher.h"
#include "loopback_participant.h"
#include "peer_payload.h"

extern char** environ;

namespace {

using nlohmann::json;

int TestDomain(int salt) { return 100 + (static_cast<int>(getpid()) * 7 + salt * 13) % 120; }

std::set<std::string> ShmFiles() {
  std::set<std::string> out;
  std::error_code ec;
  for (const auto& e : std::filesystem::directory_iterator("/dev/shm", ec)) {
    const std::string name = e.path().filename().string();
    if (name.rfind("fastrtps_", 0) == 0 || name.rfind("fast_datasharing", 0) == 0) out.insert(name);
  }
  return out;
}

// Removes the Fast DDS shared-memory files that appeared while `this` lived (our children's).
struct ShmCleanup {
  std::set<std::string> before = ShmFiles();
  ~ShmCleanup() {
    for (const std::string& f : ShmFiles()) {
      if (!before.count(f)) std::filesystem::remove("/dev/shm/" + f);
    }
  }
};

struct Child {
  pid_t pid = -1;
  std::string out_path;
};

Child Spawn(const std::vector<std::string>& argv, const std::string& tag) {
  Child c;
  c.out_path = (std::filesystem::temp_directory_path() /
                ("fadelink_peer_" + std::to_string(getpid()) + "_" + tag + ".json"))
                   .string();
  posix_spawn_file_actions_t fa;
  posix_spawn_file_actions_init(&fa);
  posix_spawn_file_actions_addopen(&fa, 1, c.out_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  std::vector<char*> args;
  for (const auto& a : argv) args.push_back(const_cast<char*>(a.c_str()));
  args.push_back(nullptr);
  const int rc = posix_spawn(&c.pid, args[0], &fa, nullptr, args.data(), environ);
  posix_spawn_file_actions_destroy(&fa);
  if (rc != 0) c.pid = -1;
  return c;
}

// Waits for every child (killing all at the deadline) and parses their JSON lines.
std::vector<json> Collect(std::vector<Child>& children, int timeout_s) {
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(timeout_s);
  std::vector<int> status(children.size(), -1);
  std::vector<bool> done(children.size(), false);
  size_t remaining = children.size();
  while (remaining > 0) {
    for (size_t i = 0; i < children.size(); ++i) {
      if (done[i]) continue;
      int st = 0;
      if (children[i].pid < 0 || waitpid(children[i].pid, &st, WNOHANG) == children[i].pid) {
        done[i] = true, status[i] = st, --remaining;
      }
    }
    if (remaining == 0) break;
    if (std::chrono::steady_clock::now() > deadline) {
      for (size_t i = 0; i < children.size(); ++i) {
        if (!done[i]) kill(children[i].pid, SIGKILL), waitpid(children[i].pid, nullptr, 0);
      }
      break;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  std::vector<json> out;
  for (auto& c : children) {
    std::ifstream in(c.out_path);
    std::string line;
    json j;
    while (std::getline(in, line)) {
      if (!line.empty() && line[0] == '{') j = json::parse(line, nullptr, false);
    }
    out.push_back(j);
    std::filesystem::remove(c.out_path);
  }
  return out;
}

std::vector<std::string> PeerArgs(int id, int domain, int agents, int frames, double x,
                                  const std::vector<std::string>& extra = {}) {
  std::vector<std::string> a = {
      FADELINK_TRANSPORT_PEER, "--id",     std::to_string(id),     "--domain",
      std::to_string(domain),  "--agents", std::to_string(agents), "--frames",
      std::to_string(frames),  "--x",      std::to_string(x)};
  a.insert(a.end(), extra.begin(), extra.end());
  return a;
}

// A child's log tag. (Not "a" + std::to_string(i): GCC 12 warns falsely on it, PR 105651.)
std::string Tag(const char* prefix, int i) { return std::string(prefix).append(std::to_string(i)); }

uint64_t U(const json& j, const char* key) { return j.contains(key) ? j[key].get<uint64_t>() : 0; }

// Every agent discovered the others, sent every frame within budget, and every message that the
// link model let through arrived byte for byte.
void CheckRun(const std::vector<json>& results, int agents, int frames, bool expect_no_link_loss) {
  REQUIRE(results.size() == static_cast<size_t>(agents));
  for (const json& r : results) {
    INFO(r.dump());
    REQUIRE(r.is_object());
    CHECK(r["discovered"].get<bool>());
    CHECK(U(r, "sent") == static_cast<uint64_t>(frames));
    CHECK(U(r, "refused") == 0);
    CHECK(U(r, "failed") == 0);
    CHECK(U(r, "mismatches") == 0);
    CHECK(U(r, "budget_violations") == 0);
    CHECK(U(r, "malformed_rejected") == 0);
    CHECK(U(r, "peak_frame_on_air_bytes") <= U(r, "capacity_bytes"));
    CHECK(U(r, "max_codec_budget") > 0);
    // Histories drained at the end and never past their QoS bounds (the soak's growth check).
    const json& h = r["history"];
    CHECK(U(h, "delivery_queue") == 0);
    for (const char* topic : {"bev", "status"}) {
      INFO(topic);
      CHECK(U(h[topic], "reader_limit") > 0);
      CHECK(U(h[topic], "writer_limit") > 0);
      CHECK(U(h[topic], "reader_unread_peak") <= U(h[topic], "reader_limit"));
      // (writer_acknowledged is not checked: a peer may exit before acking the last sample.)
      CHECK(h[topic].contains("writer_acknowledged"));
    }
    CHECK(U(h["bev"], "reader_unread") == 0);
    REQUIRE(r["links"].size() == static_cast<size_t>(agents - 1));
    for (const json& l : r["links"]) {
      const uint64_t sender = l["sender"].get<uint64_t>();
      // No DDS loss on loopback; the link model decides the rest, deterministically.
      CHECK(U(l, "received") == static_cast<uint64_t>(frames));
      CHECK(U(l, "delivered") + U(l, "link_dropped") == static_cast<uint64_t>(frames));
      if (expect_no_link_loss) CHECK(U(l, "link_dropped") == 0);
      // A sender whose every message the link model dropped (collisions on a busy channel) has
      // no intact entry.
      CHECK(r["intact"].value(std::to_string(sender), uint64_t{0}) == U(l, "delivered"));
    }
  }
}

}  // namespace

TEST_CASE("two agents on loopback exchange intact messages within budget",
          "[transport][multiprocess][dds]") {
  ShmCleanup shm;
  const int domain = TestDomain(1), frames = 20;
  std::vector<Child> kids;
  for (int i = 0; i < 2; ++i)
    kids.push_back(Spawn(PeerArgs(i + 1, domain, 2, frames, 10.0 * i), Tag("a", i)));
  CheckRun(Collect(kids, 40), 2, frames, /*expect_no_link_loss=*/false);
}

TEST_CASE("five agents on loopback share the channel within budget",
          "[transport][multiprocess][dds]") {
  ShmCleanup shm;
  const int domain = TestDomain(2), frames = 20;
  std::vector<Child> kids;
  // 5 agents along 40 m, all within range of each other: share = capacity / 5 each.
  for (int i = 0; i < 5; ++i) {
    kids.push_back(Spawn(PeerArgs(i + 1, domain, 5, frames, 10.0 * i), Tag("b", i)));
  }
  const auto results = Collect(kids, 60);
  CheckRun(results, 5, frames, false);
  for (const json& r : results) {
    // Share is a fifth of the frame capacity less the status reserve.
    CHECK(U(r, "share_bytes") <= U(r, "capacity_bytes") / 5);
    CHECK(U(r, "share_bytes") > U(r, "capacity_bytes") / 5 * 95 / 100);
  }
}

// Budget accounting follows the paper's per-frame constraint: compliant senders whose stamps
// jitter across window boundaries (two frames of a sender in one 100 ms stamp window) raise no
// violation; a sender over its share raises one in every frame at every receiver.
TEST_CASE("receivers account the budget per sender frame: jitter passes, over-share fails",
          "[transport][multiprocess][dds]") {
  ShmCleanup shm;
  const int frames = 10;
  {
    std::vector<Child> kids;
    for (int i = 0; i < 3; ++i) {
      kids.push_back(Spawn(PeerArgs(i + 1, TestDomain(6), 3, frames, 10.0 * i, {"--stamp-jitter"}),
                           Tag("j", i)));
    }
    CheckRun(Collect(kids, 40), 3, frames, false);
  }
  std::vector<Child> kids;
  // Agent 1 ignores its share (~170 kB of 350 kB) and sends 250 kB per frame.
  kids.push_back(Spawn(
      PeerArgs(1, TestDomain(7), 2, frames, 0.0, {"--no-enforce", "--bytes", "250000"}), "o1"));
  kids.push_back(Spawn(PeerArgs(2, TestDomain(7), 2, frames, 10.0), "o2"));
  const auto results = Collect(kids, 40);
  REQUIRE(results.size() == 2);
  for (const json& r : results) {
    INFO(r.dump());
    REQUIRE(r.is_object());
    CHECK(U(r, "sent") == static_cast<uint64_t>(frames));
    REQUIRE(r["links"].size() == 1);
    CHECK(U(r["links"][0], "received") == static_cast<uint64_t>(frames));
    CHECK(U(r, "budget_violations") == static_cast<uint64_t>(frames));
    CHECK(U(r, "peak_frame_on_air_bytes") > U(r, "capacity_bytes"));
  }
}

TEST_CASE("five agents send codec messages sized to their share by rate control",
          "[transport][multiprocess][dds]") {
  ShmCleanup shm;
  const int domain = TestDomain(5), frames = 15;
  std::vector<Child> kids;
  for (int i = 0; i < 5; ++i) {
    kids.push_back(Spawn(PeerArgs(i + 1, domain, 5, frames, 10.0 * i, {"--codec"}), Tag("c", i)));
  }
  const auto results = Collect(kids, 60);
  CheckRun(results, 5, frames, false);
  for (const json& r : results) {
    CHECK(U(r, "codec_errors") == 0);
    // Rate control filled the share: within 2 % below it, never above.
    const double acc = r["sent_on_air_mbps"].get<double>() / r["share_mbps"].get<double>();
    CHECK(acc <= 1.0);
    CHECK(acc >= 0.98);
  }
}

namespace {

// Peer 1 (with `sender_extra`) sends to peer 2, which runs without the link model; both
// results, the receiver's an object.
std::vector<json> SenderAndReceiver(int domain, int frames,
                                    const std::vector<std::string>& sender_extra, const char* tag) {
  std::vector<Child> kids;
  kids.push_back(Spawn(PeerArgs(1, domain, 2, frames, 0.0, sender_extra), Tag(tag, 0)));
  kids.push_back(Spawn(PeerArgs(2, domain, 2, frames, 5.0, {"--no-link-model"}), Tag(tag, 1)));
  std::vector<json> results = Collect(kids, 40);
  REQUIRE(results.size() == 2);
  REQUIRE(results[1].is_object());
  return results;
}

}  // namespace

TEST_CASE("garbage on the topic is rejected and counted while the receiver keeps working",
          "[transport][multiprocess][dds]") {
  ShmCleanup shm;
  const int frames = 10, garbage = 8;
  const auto results =
      SenderAndReceiver(TestDomain(3), frames, {"--garbage", std::to_string(garbage)}, "g");
  const json& rx = results[1];
  INFO(rx.dump());
  CHECK(U(results[0], "garbage_sent") == 2 * garbage);
  CHECK(U(rx, "malformed_rejected") == 2 * garbage);
  REQUIRE(rx["links"].size() == 1);
  CHECK(U(rx["links"][0], "delivered") == static_cast<uint64_t>(frames));
  CHECK(rx["intact"]["1"].get<uint64_t>() == static_cast<uint64_t>(frames));
  CHECK(U(rx, "mismatches") == 0);
}

TEST_CASE(
    "a flood of made-up sender ids is refused beyond the sender table and nothing real is lost",
    "[transport][multiprocess][dds]") {
  ShmCleanup shm;
  const int frames = 10, spoofed = 100;
  const auto results =
      SenderAndReceiver(TestDomain(9), frames, {"--spoof-senders", std::to_string(spoofed)}, "s");
  const json& rx = results[1];
  INFO(rx.dump());
  CHECK(U(results[0], "garbage_sent") == static_cast<uint64_t>(spoofed));
  // The table holds the real sender and 63 made-up ones; the rest were refused (a few of
  // the best-effort samples may be lost on the way, none evicted: all were heard just now).
  CHECK(rx["links"].size() == fadelink::transport::kMaxTrackedSenders);
  CHECK(U(rx, "senders_refused") >= spoofed - 63 - 5);
  CHECK(U(rx, "senders_refused") <= spoofed - 63);
  CHECK(U(rx, "senders_evicted") == 0);
  CHECK(U(rx, "malformed_rejected") == 0);
  CHECK(rx["intact"]["1"].get<uint64_t>() == static_cast<uint64_t>(frames));
  CHECK(rx["intact"].size() <= fadelink::transport::kMaxTrackedSenders);
  CHECK(U(rx, "mismatches") == 0);
}

namespace {

int Sh(const std::string& cmd) {
  const int rc = std::system((cmd + " >/dev/null 2>&1").c_str());
  return WIFEXITED(rc) ? WEXITSTATUS(rc) : -1;
}

std::string ShOut(const std::string& cmd) {
  std::string out;
  if (FILE* f = popen(cmd.c_str(), "r")) {
    char buf[4096];
    size_t n;
    while ((n = fread(buf, 1, sizeof buf, f)) > 0) out.append(buf, n);
    pclose(f);
  }
  return out;
}

// Two namespaces joined by a veth pair with 10.77.0.1/24 and 10.77.0.2/24, each side shaped by
// tbf to 28 Mbit/s. Everything is removed on destruction.
struct NetnsPair {
  std::string a, b;
  bool ok = false;
  std::string why;
  NetnsPair() {
    const std::string tag = std::to_string(getpid());
    a = "fl_h4_" + tag + "_a", b = "fl_h4_" + tag + "_b";
    if (geteuid() != 0) {
      why = "not root";
      return;
    }
    if (Sh("ip netns add " + a) != 0) {
      why = "ip netns add failed (no netns support?)";
      return;
    }
    if (Sh("ip netns add " + b) != 0) {
      why = "ip netns add failed";
      return;
    }
    const std::string va = "vfl" + tag + "a", vb = "vfl" + tag + "b";
    const std::vector<std::string> steps = {
        "ip link add " + va + " netns " + a + " type veth peer name " + vb + " netns " + b,
        "ip -n " + a + " addr add 10.77.0.1/24 dev " + va,
        "ip -n " + b + " addr add 10.77.0.2/24 dev " + vb, "ip -n " + a + " link set lo up",
        "ip -n " + b + " link set lo up", "ip -n " + a + " link set " + va + " up",
        "ip -n " + b + " link set " + vb + " up",
        // The queue holds a whole frame period at 28 Mbit/s: what the budget admits must pass.
        "tc -n " + a + " qdisc add dev " + va + " root tbf rate 28mbit burst 16kb latency 100ms",
        "tc -n " + b + " qdisc add dev " + vb + " root tbf rate 28mbit burst 16kb latency 100ms"};
    for (const auto& s : steps) {
      if (Sh(s) != 0) {
        why = "setup step failed: " + s;
        return;
      }
    }
    dev_a = va, dev_b = vb;
    // Fast DDS filters out interfaces that are not up yet: wait for both ends.
    for (int i = 0; i < 100; ++i) {
      if (ShOut("ip -n " + a + " link show " + va).find("LOWER_UP") != std::string::npos &&
          ShOut("ip -n " + b + " link show " + vb).find("LOWER_UP") != std::string::npos) {
        ok = true;
        break;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    if (!ok) why = "veth pair did not come up";
  }
  ~NetnsPair() {
    Sh("ip netns del " + a);
    Sh("ip netns del " + b);
  }
  uint64_t Dropped(const std::string& ns, const std::string& dev) const {
    const std::string s = ShOut("tc -n " + ns + " -s qdisc show dev " + dev);
    const auto pos = s.find("dropped ");
    return pos == std::string::npos ? ~0ull : std::stoull(s.substr(pos + 8));
  }
  uint64_t SentBytes(const std::string& ns, const std::string& dev) const {
    const std::string s = ShOut("tc -n " + ns + " -s qdisc show dev " + dev);
    const auto pos = s.find("Sent ");
    return pos == std::string::npos ? 0 : std::stoull(s.substr(pos + 5));
  }
  std::string dev_a, dev_b;
};

// A peer of a two-agent run in network namespace `ns`, on the reliable profile.
std::vector<std::string> NetnsPeerArgs(const std::string& ns, int id, int domain, int frames,
                                       double x, const std::string& interface,
                                       const std::string& peer) {
  std::vector<std::string> a = {"/usr/sbin/ip", "netns", "exec", ns};
  for (const std::string& arg :
       PeerArgs(id, domain, 2, frames, x,
                {"--interface", interface, "--peer", peer, "--profile", "reliable"})) {
    a.push_back(arg);
  }
  return a;
}

}  // namespace

TEST_CASE("agents in two network namespaces over a tbf 28 Mbit/s veth",
          "[transport][multiprocess][dds][netns]") {
  NetnsPair net;
  if (!net.ok) {
    // FADELINK_SKIP: makes ctest report it as skipped (tests/CMakeLists.txt).
    WARN("FADELINK_SKIP: netns test: " << net.why << " (needs root, ip netns, veth and tbf)");
    return;
  }
  ShmCleanup shm;
  const int domain = TestDomain(4), frames = 20;
  std::vector<Child> kids;
  kids.push_back(Spawn(NetnsPeerArgs(net.a, 1, domain, frames, 0, "10.77.0.1", "10.77.0.2"), "n0"));
  kids.push_back(
      Spawn(NetnsPeerArgs(net.b, 2, domain, frames, 20, "10.77.0.2", "10.77.0.1"), "n1"));
  // Reliable profile: a budget-sized message is ~9 fragments, and over a real link one lost
  // fragment would lose the whole best-effort sample; the qdisc must still drop nothing.
  const auto results = Collect(kids, 60);
  CheckRun(results, 2, frames, false);
  // The kernel-shaped link dropped nothing and carried at least the budgeted payloads.
  CHECK(net.Dropped(net.a, net.dev_a) == 0);
  CHECK(net.Dropped(net.b, net.dev_b) == 0);
  for (size_t i = 0; i < results.size(); ++i) {
    const uint64_t sent = net.SentBytes(i == 0 ? net.a : net.b, i == 0 ? net.dev_a : net.dev_b);
    CHECK(sent >= U(results[i], "sent_payload_bytes"));
  }
}

// In-process: the delivery thread holds a message until a ManualClock reaches its modelled radio
// arrival and releases it when the clock is moved there (woken by the clock, not by polling).
TEST_CASE("a manual clock holds messages until it reaches their modelled arrival",
          "[transport][dds]") {
  using namespace fadelink::transport;
  ManualClock clock(1'000'000'000'000);
  std::atomic<int64_t> delivered_at{0};
  auto make = [&](uint32_t id, double x) {
    ParticipantConfig c;
    c.agent_id = id;
    c.domain_id = TestDomain(8);
    c.clock = &clock;
    c.link.fading = false;
    c.status_rate_hz = 5;
    if (id == 2) c.on_message = [&](const ReceivedBev& r) { delivered_at = r.delivered_ns; };
    auto p = Participant::Create(c);
    REQUIRE(p.ok());
    (*p)->SetPose({x, 0, 0, 0, 0, 0});
    return std::move(p).value();
  };
  auto a = make(1, 0.0);
  auto b = make(2, 10.0);
  REQUIRE(a->WaitForNeighbours(1, 20'000'000'000LL));
  REQUIRE(b->WaitForNeighbours(1, 20'000'000'000LL));
  BevHeader h;
  h.stamp_ns = clock.NowNs();
  h.sequence = 0;
  const std::vector<uint8_t> payload(3000, 0x5a);
  REQUIRE(a->Publish(h, payload).ok());
  const AirCost cost = a->CostOfPayload(payload.size());
  auto link_of = [&] { return b->Stats().links[1]; };
  for (int i = 0; i < 500 && link_of().received == 0; ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  REQUIRE(link_of().received == 1);
  // Not before the airtime has passed on the clock.
  clock.Advance(cost.airtime_ns / 2);
  std::this_thread::sleep_for(std::chrono::milliseconds(100));
  CHECK(link_of().delivered == 0);
  CHECK(b->Stats().delivery_queue == 1);
  clock.Advance(cost.airtime_ns + b->config().link.processing_ns);
  REQUIRE(b->Drain(5'000'000'000LL));
  CHECK(link_of().delivered == 1);
  CHECK(delivered_at.load() == clock.NowNs());
  CHECK(b->Stats().delivery_queue == 0);
}

TEST_CASE(
    "a full sender table makes room for a new sender by evicting one silent beyond the timeout",
    "[transport][dds]") {
  using namespace fadelink::transport;
  ManualClock clock(1'000'000'000'000);
  auto make = [&](uint32_t id) {
    ParticipantConfig c;
    c.agent_id = id;
    c.domain_id = TestDomain(10);
    c.clock = &clock;
    c.apply_link_model = false;
    c.status_rate_hz = 5;
    auto p = Participant::Create(c);
    REQUIRE(p.ok());
    return std::move(p).value();
  };
  auto tx = make(1);
  auto rx = make(2);
  RawPublisher raw(*tx);
  REQUIRE(tx->WaitForNeighbours(1, 20'000'000'000LL));
  REQUIRE(rx->WaitForNeighbours(1, 20'000'000'000LL));
  auto wait_for = [&](auto done) {
    for (int i = 0; i < 500 && !done(rx->Stats()); ++i)
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    return done(rx->Stats());
  };
  // Fill the table (the real sender 1 is in it already, from its status; it sends no BEV, so
  // it has no link entry), one made-up id at a time.
  for (uint32_t i = 0; i + 1 < kMaxTrackedSenders; ++i) {
    REQUIRE(raw.Publish(fadelink::transport_test::SpoofedSampleCdr(20000 + i)).ok());
    REQUIRE(wait_for([&](const AgentStats& s) { return s.links.size() >= i + 1; }));
  }
  CHECK(rx->Stats().links.size() == kMaxTrackedSenders - 1);
  // Full and everybody heard just now: a new id is refused.
  REQUIRE(raw.Publish(fadelink::transport_test::SpoofedSampleCdr(30000)).ok());
  REQUIRE(wait_for([](const AgentStats& s) { return s.senders_refused == 1; }));
  CHECK(rx->Stats().senders_evicted == 0);
  CHECK(rx->Stats().links.count(30000) == 0);
  // The clock passes the neighbour timeout; after it only sender 1 (its status, 5 Hz) and
  // 20000 are heard: the new id takes the place of the one silent longest, 20001.
  clock.Advance(rx->config().neighbour_timeout_ns + 1);
  REQUIRE(raw.Publish(fadelink::transport_test::SpoofedSampleCdr(20000)).ok());
  REQUIRE(wait_for([](const AgentStats& s) { return s.links.at(20000).received == 2; }));
  auto heard_after_advance = [&] {
    for (const NeighbourInfo& n : rx->Neighbours()) {
      if (n.agent == 1 && n.last_heard_ns == clock.NowNs()) return true;
    }
    return false;
  };
  for (int i = 0; i < 300 && !heard_after_advance(); ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  REQUIRE(heard_after_advance());
  REQUIRE(raw.Publish(fadelink::transport_test::SpoofedSampleCdr(30000)).ok());
  REQUIRE(wait_for([](const AgentStats& s) { return s.links.count(30000) == 1; }));
  const AgentStats s = rx->Stats();
  CHECK(s.senders_evicted == 1);
  CHECK(s.senders_refused == 1);
  CHECK(s.links.size() == kMaxTrackedSenders - 1);
  CHECK(s.links.count(20001) == 0);
  CHECK(s.links.count(20000) == 1);
  CHECK(s.links.count(20002) == 1);
  CHECK(heard_after_advance());  // the real neighbour is still known
}

// Issue 18's forged-sequence run, in-process: another participant's writer claims sender 1
// with fresh stamps and sequences from 100,000 up while the genuine sender 1 publishes.
TEST_CASE("forged far-ahead sequences under a sender's id do not displace its frames",
          "[transport][dds]") {
  using namespace fadelink::transport;
  fadelink::transport_test::DeliveredLog delivered(1);
  auto make = [&](uint32_t id) {
    return fadelink::transport_test::LoopbackParticipant(id, TestDomain(11), [&](auto& c) {
      c.bev_profile = BevProfile::kReliable;  // every sample arrives: the counts are exact
      if (id == 2) c.on_message = delivered.Callback();
    });
  };
  auto genuine = make(1);
  auto forger = make(3);  // its raw writes claim sender 1
  auto rx = make(2);
  RawPublisher raw(*forger);
  REQUIRE(rx->WaitForNeighbours(2, 20'000'000'000LL));
  const std::vector<uint8_t> payload(3000, 0x5a);
  constexpr uint32_t kFrames = 40, kForged = 240, kFirstForged = 100'000;
  const Clock& clock = *SystemClock::Instance();
  uint32_t forged = 0;
  for (uint32_t f = 0; f < kFrames; ++f) {
    BevHeader h;
    h.sequence = f;
    h.stamp_ns = clock.NowNs();
    REQUIRE(genuine->Publish(h, payload).ok());
    // From frame 4 on, seven forged samples per frame (240 in all), each with a fresh stamp.
    for (int k = 0; f >= 4 && k < 7 && forged < kForged; ++k, ++forged) {
      REQUIRE(raw.Publish(fadelink::transport_test::SpoofedSampleCdr(1, kFirstForged + forged,
                                                                     clock.NowNs()))
                  .ok());
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  REQUIRE(forged == kForged);
  REQUIRE(genuine->Flush(5'000'000'000LL));
  REQUIRE(forger->Flush(5'000'000'000LL));
  auto link = [&] { return rx->Stats().links[1]; };
  for (int i = 0; i < 500 && link().received + link().sequence_jumps < kFrames + kForged; ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  REQUIRE(rx->Drain(5'000'000'000LL));
  const LinkStats l = link();
  CHECK(l.sequence_jumps == kForged);
  CHECK(l.received == kFrames);
  CHECK(l.highest_sequence == kFrames - 1);
  CHECK(l.lost == 0);
  std::vector<uint32_t> expected(kFrames);
  for (uint32_t f = 0; f < kFrames; ++f) expected[f] = f;
  CHECK(delivered.sequences() == expected);  // every genuine frame, nothing forged
}

// After kStreamSilenceNs without a sample in step, a far-ahead sequence restarts the stream (a
// sender that rejoined after a restart); the old sequences still arrive (counted reordered).
TEST_CASE("a far-ahead sequence restarts a stream silent for kStreamSilenceNs",
          "[transport][dds]") {
  using namespace fadelink::transport;
  ManualClock clock(1'000'000'000'000);
  auto make = [&](uint32_t id) {
    return fadelink::transport_test::LoopbackParticipant(id, TestDomain(12), [&](auto& c) {
      c.clock = &clock;
      c.bev_profile = BevProfile::kReliable;
    });
  };
  auto tx = make(1);
  auto rx = make(2);
  REQUIRE(tx->WaitForNeighbours(1, 20'000'000'000LL));
  REQUIRE(rx->WaitForNeighbours(1, 20'000'000'000LL));
  const std::vector<uint8_t> payload(500, 1);
  auto send = [&](uint32_t seq) {
    BevHeader h;
    h.sequence = seq;
    h.stamp_ns = clock.NowNs();
    REQUIRE(tx->Publish(h, payload).ok());
    REQUIRE(tx->Flush(5'000'000'000LL));
  };
  auto wait_for = [&](auto done) {
    for (int i = 0; i < 500 && !done(rx->Stats().links[1]); ++i)
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    return done(rx->Stats().links[1]);
  };
  send(0);
  REQUIRE(wait_for([](const LinkStats& l) { return l.received == 1; }));
  send(kMaxSequenceJump);  // the largest step in stream
  REQUIRE(wait_for([](const LinkStats& l) { return l.received == 2; }));
  send(2 * kMaxSequenceJump + 1);  // one more: dropped
  REQUIRE(wait_for([](const LinkStats& l) { return l.sequence_jumps == 1; }));
  clock.Advance(kStreamSilenceNs);  // not yet silent long enough
  send(2 * kMaxSequenceJump + 2);
  REQUIRE(wait_for([](const LinkStats& l) { return l.sequence_jumps == 2; }));
  clock.Advance(1);
  send(1000);
  REQUIRE(wait_for([](const LinkStats& l) { return l.received == 3; }));
  send(kMaxSequenceJump + 1);
  REQUIRE(wait_for([](const LinkStats& l) { return l.received == 4; }));
  const LinkStats l = rx->Stats().links[1];
  CHECK(l.highest_sequence == 1000);
  CHECK(l.reordered == 1);
  CHECK(l.sequence_jumps == 2);
}
