// Multi-process fault runs (issue 8 item 4) through the demo launcher: a neighbour restarted
// mid-run, a sender whose clock is off by seconds, a garbage sender at the full link rate.
// Whether a given message beats its deadline depends on how loaded the machine is, so counts
// that depend on timing are checked summed over the receivers; what the fault must never cause
// (fusing a skewed or garbage sender, losing an agent's own frames) is checked exactly.
#include <unistd.h>

#include <catch2/catch.hpp>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>

#include "fadelink/agents/launcher/demo.h"
#include "fadelink/agents/launcher/inject.h"
#include "launcher/demo_testing.h"

namespace fadelink::agents {
namespace {

namespace fs = std::filesystem;
using Json = nlohmann::json;

std::string TempDir(const std::string& name) { return testing::FreshTempDir("fault_" + name); }
using testing::ReadJson;
using testing::SmallDemo;

const Json& AgentEntry(const Json& report, int id) {
  for (const Json& a : report["agents"])
    if (a["agent"] == id) return a;
  FAIL("no agent " << id << " in the report");
  return report;
}

uint64_t LinkCount(const Json& agent, int sender, const char* key) {
  for (const Json& link : agent["transport"]["links"])
    if (link["sender"] == sender) return link[key].get<uint64_t>();
  return 0;
}

TEST_CASE("faults: a restarted agent rejoins the schedule and is fused again",
          "[agents][faults][multiprocess][dds]") {
  const std::string dir = TempDir("restart");
  // 60 frames: the relaunch (process start, DDS discovery; slow under ASan) rejoins at about
  // frame 26 and still overlaps the others by 3 s.
  constexpr int kFrames = 60;
  DemoConfig d = SmallDemo(dir, kFrames);
  d.restart_agent = 1;
  d.restart_at_frame = 10;
  REQUIRE(RunDemo(d).ok());
  const Json report = ReadJson(dir + "/report.json");
  INFO(report["faults"].dump());
  REQUIRE(report["faults"].size() == 2);
  const Json& killed = report["faults"][0];
  const Json& restarted = report["faults"][1];
  CHECK(killed["agent"] == 1);
  CHECK(killed["event"].get<std::string>().find("SIGKILL") != std::string::npos);
  CHECK(killed["at_frame"].get<int>() >= 10);
  CHECK(restarted["agent"] == 1);
  CHECK(restarted["event"] == "restarted by the launcher");
  const int first = restarted["first_frame"].get<int>();
  // Relaunched on the running schedule, at least the restart margin after the kill.
  CHECK(first > killed["at_frame"].get<int>());
  REQUIRE(first < kFrames);

  const Json& victim = AgentEntry(report, 1);
  INFO(victim.dump());
  CHECK(victim["restarts"] == 1);
  CHECK(victim["restarted_at_frame"] == first);
  CHECK(victim["exit_code"] == 0);
  CHECK(victim["signal"] == 0);
  CHECK(victim["frames"] ==
        kFrames - first);  // the second life ran exactly the rest of the schedule

  // The others went on through the restart, and fused the restarted agent's messages again:
  // frames >= first with agent 1 among the senders fused (its first life ended before the kill).
  const int last_before = killed["last_frame_before"].get<int>();
  int fused_after = 0, fused_between = 0;
  for (int id : {0, 2}) {
    const Json& a = AgentEntry(report, id);
    INFO(a.dump());
    CHECK(a["frames"] == kFrames);
    CHECK(a["exit_code"] == 0);
    std::ifstream lines(dir + "/agent_" + std::to_string(id) + ".frames.jsonl");
    int frames_seen = 0;
    for (std::string line; std::getline(lines, line);) {
      const Json f = Json::parse(line);
      ++frames_seen;
      for (const Json& s : f["fused_from"]) {
        if (s != 1) continue;
        if (f["frame"].get<int>() >= first) ++fused_after;
        // Dead between its last frame (+1 it may have published unreported) and the restart.
        if (f["frame"].get<int>() > last_before + 1 && f["frame"].get<int>() < first)
          ++fused_between;
      }
    }
    CHECK(frames_seen == kFrames);
  }
  CHECK(fused_after > 0);
  CHECK(fused_between == 0);
  fs::remove_all(dir);
}

TEST_CASE("faults: a sender whose clock is off by seconds is counted stale and never fused",
          "[agents][faults][multiprocess][dds]") {
  const std::string dir = TempDir("clock");
  DemoConfig d = SmallDemo(dir, 40);
  d.clock_offset_agent = 1;
  d.clock_offset_ms = -2000;  // behind: its frame schedule and stamps are 2 s late
  REQUIRE(RunDemo(d).ok());
  const Json report = ReadJson(dir + "/report.json");
  CHECK(report["faults"].empty());
  CHECK(report["clock_offset"]["agent"] == 1);
  CHECK(report["clock_offset"]["offset_ms"] == -2000.0);
  uint64_t delivered_from_skewed = 0, fused_between_others = 0;
  for (int id : {0, 2}) {
    const Json& a = AgentEntry(report, id);
    INFO(a.dump());
    CHECK(a["frames"] == 40);
    CHECK(a["clock_offset_ms"] == 0.0);
    // Never fused; every message of it that the link model delivered was counted as stamped
    // too long before its arrival (2 s > the 300 ms deadline), not as late by sequence.
    CHECK_FALSE(a["neighbours"].contains("1"));
    const uint64_t delivered = LinkCount(a, 1, "delivered");
    CHECK(a["stale"]["stamp_too_old"].get<uint64_t>() >= delivered);
    delivered_from_skewed += delivered;
    for (const auto& [sender, n] : a["neighbours"].items())
      fused_between_others += n["frames_fused"].get<uint64_t>();
  }
  // The skewed agent heard the others 2 s "in the future" by its clock: stale the other way.
  const Json& skewed = AgentEntry(report, 1);
  INFO(skewed.dump());
  CHECK(skewed["clock_offset_ms"] == -2000.0);
  CHECK(skewed["neighbours"].empty());
  CHECK(skewed["stale"]["stamp_in_future"].get<uint64_t>() >=
        LinkCount(skewed, 0, "delivered") + LinkCount(skewed, 2, "delivered"));
  CHECK(delivered_from_skewed >= 1);  // not vacuous: its messages did reach the others
  CHECK(fused_between_others >= 1);   // the links between correct clocks fuse normally
  fs::remove_all(dir);
}

TEST_CASE("faults: garbage at the full link rate is rejected and every agent's frames complete",
          "[agents][faults][multiprocess][dds]") {
  const std::string dir = TempDir("burst");
  DemoConfig d = SmallDemo(dir, 30);
  d.inject_mbps = 28;
  d.inject_bytes = 4000;
  d.inject_mode = "mixed";
  REQUIRE(RunDemo(d).ok());
  const Json report = ReadJson(dir + "/report.json");
  CHECK(report["faults"].empty());
  const Json& inj = report["injector"];
  INFO(inj.dump());
  CHECK(inj["exit_code"] == 0);
  CHECK(inj["mode"] == "mixed");
  const uint64_t sent = inj["sent"].get<uint64_t>();
  CHECK(sent > 100);
  // Alternating kinds: both reached the wire.
  CHECK(inj["sent_cdr"].get<uint64_t>() >= sent / 2);
  CHECK(inj["sent_payload"].get<uint64_t>() + 1 >= sent / 2);
  for (const Json& a : report["agents"]) {
    INFO(a.dump());
    CHECK(a["exit_code"] == 0);
    CHECK(a["frames"] == 30);  // its own frames all completed
    const uint64_t rejected = a["transport"]["malformed_rejected"].get<uint64_t>();
    CHECK(rejected >= 1);
    CHECK(rejected <= sent);  // each garbage sample is counted once at most
    // Nothing from the injector got past validation: no link, no fusion.
    CHECK(LinkCount(a, static_cast<int>(InjectConfig{}.sender_id), "received") == 0);
    CHECK_FALSE(a["neighbours"].contains(std::to_string(InjectConfig{}.sender_id)));
    CHECK(a["decode_rejected"] == 0);
  }
  fs::remove_all(dir);
}

TEST_CASE("inject: modes by name", "[agents][faults]") {
  CHECK(InjectModeFromName("mixed").value() == InjectMode::kMixed);
  CHECK(InjectModeFromName("cdr").value() == InjectMode::kCdr);
  CHECK(InjectModeFromName("payload").value() == InjectMode::kPayload);
  CHECK(InjectModeFromName("noise").status().code() == StatusCode::kInvalidArgument);
  CHECK(std::string(InjectModeName(InjectMode::kPayload)) == "payload");
  InjectConfig bad;
  bad.message_bytes = 8;
  CHECK(RunInject(bad, nullptr).status().code() == StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace fadelink::agents
