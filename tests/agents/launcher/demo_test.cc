// Multi-process: the launcher starts real agent processes over Fast DDS on loopback.
#include "fadelink/agents/launcher/demo.h"

#include <unistd.h>

#include <catch2/catch.hpp>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "launcher/demo_testing.h"

namespace fadelink::agents {
namespace {

namespace fs = std::filesystem;

DemoConfig SmallDemo(const std::string& dir) {
  DemoConfig d = testing::SmallDemo(dir, 30);
  d.agent.image_frames = {20};
  return d;
}

nlohmann::json ReadReport(const std::string& dir) {
  return testing::ReadJson(dir + "/report.json");
}

TEST_CASE("demo: three agent processes share, fuse and report",
          "[agents][demo][multiprocess][dds]") {
  const std::string dir =
      (fs::temp_directory_path() / ("fadelink_demo_" + std::to_string(getpid()))).string();
  fs::remove_all(dir);
  REQUIRE(RunDemo(SmallDemo(dir)).ok());
  const auto report = ReadReport(dir);
  CHECK(report["agents_started"] == 3);
  CHECK(report["faults"].empty());
  REQUIRE(report["agents"].size() == 3);
  uint64_t fused_total = 0;
  for (const auto& a : report["agents"]) {
    INFO(a.dump());
    CHECK(a["frames"] == 30);
    CHECK(a["exit_code"] == 0);
    CHECK(a["bytes_per_frame"].get<double>() > 0);
    // Everyone received its neighbours' messages over DDS. Whether a message arrives before
    // its frame is fused depends on how loaded the machine is (late ones are stale), so fusion
    // is checked over all agents below.
    uint64_t received = 0;
    for (const auto& link : a["transport"]["links"]) received += link["received"].get<uint64_t>();
    CHECK(received >= 1);
    for (const auto& [id, n] : a["neighbours"].items())
      fused_total += n["frames_fused"].get<uint64_t>();
    CHECK(a["ap_fused"]["ground_truth"].get<int64_t>() > 0);
    // Targets the ego's own LiDAR misses are the same for both evaluations, and alone it
    // cannot detect one of them (if the marks were wrong, it would).
    CHECK(a["ap_fused"]["unseen_targets"] == a["ap_alone"]["unseen_targets"]);
    CHECK(a["ap_fused"]["unseen_targets"].get<int64_t>() <
          a["ap_fused"]["ground_truth"].get<int64_t>());
    CHECK(a["ap_alone"]["unseen_recall50"].get<double>() == 0.0);
    CHECK(fs::exists(dir + "/agent_" + std::to_string(a["agent"].get<int>()) + "_frame_20.png"));
  }
  CHECK(fused_total >= 1);
  CHECK(report["unseen_targets"].get<double>() > 0);  // the scene occludes vehicles from each agent
  CHECK(report["unseen_recall50_alone"].get<double>() == 0.0);
  fs::remove_all(dir);
}

// The shipped FadeLead model (models/fadelead, scripts/train.sh) in every agent process.
TEST_CASE("demo: the agents run the trained FadeLead model", "[agents][demo][multiprocess][dds]") {
  const std::string dir = testing::FreshTempDir("demo_learned");
  // 12 frames: a sanitizer build runs the learned agents at about 1.3 s of CPU a frame, and the
  // demo stops what has not finished by startup + 3 x the run + 30 s.
  DemoConfig d = testing::SmallDemo(dir, 12);
  d.agent.image_frames = {8};
  d.agent.model_dir = std::string(FADELINK_MODELS_DIR) + "/fadelead";
  REQUIRE(RunDemo(d).ok());
  const auto report = ReadReport(dir);
  REQUIRE(report["agents"].size() == 3);
  for (const auto& a : report["agents"]) {
    INFO(a.dump());
    CHECK(a["exit_code"] == 0);
    CHECK(a["model"]["variant"] == "fadelead");
    CHECK(a["policy"] == "fadelead");
    CHECK(a["fusion"] == "faf");
    CHECK(a["detector"] == "learned");
    CHECK(a["coded_channels"] == 16);
    CHECK(a["channels"] == 64);
    CHECK(a["bytes_per_frame"].get<double>() > 0);
    CHECK(a["timings"]["backbone_ms"].get<double>() > 0);
    CHECK(a["timings"]["fca_ms"].get<double>() > 0);
    // The agent's own detections do not depend on timing: the trained head finds vehicles
    // (random or mis-loaded weights score ~0 here). The roadside unit's pole view is the
    // model's weak spot (AP30 0.17 on this scene; the vehicles' 0.5 and more).
    CHECK(a["ap_alone"]["ap30"].get<double>() > (a["kind"] == "rsu" ? 0.1 : 0.3));
    CHECK(a["frames"] == 12);
    CHECK(fs::exists(dir + "/agent_" + std::to_string(a["agent"].get<int>()) + "_frame_8.png"));
  }
  fs::remove_all(dir);
}

TEST_CASE("demo: a killed agent is recorded and the others go on",
          "[agents][demo][multiprocess][dds]") {
  const std::string dir =
      (fs::temp_directory_path() / ("fadelink_demo_kill_" + std::to_string(getpid()))).string();
  fs::remove_all(dir);
  DemoConfig d = SmallDemo(dir);
  d.agent.image_frames.clear();
  d.kill_agent = 1;
  d.kill_at_frame = 10;
  REQUIRE(RunDemo(d).ok());
  const auto report = ReadReport(dir);
  REQUIRE(report["faults"].size() == 1);
  CHECK(report["faults"][0]["agent"] == 1);
  for (const auto& a : report["agents"]) {
    INFO(a.dump());
    if (a["agent"] == 1) {
      CHECK(a["killed_by_launcher"] == true);
      CHECK(a["signal"] == 9);
      continue;
    }
    CHECK(a["frames"] == 30);
    // Nothing from the killed agent after it died (if it was ever in range).
    if (a["neighbours"].contains("1")) CHECK(a["neighbours"]["1"]["last_frame"].get<int>() < 25);
  }
  fs::remove_all(dir);
}

}  // namespace
}  // namespace fadelink::agents
