#include "fadelink/agents/dataset/opv2v.h"

#include <Eigen/LU>
#include <catch2/catch.hpp>
#include <filesystem>
#include <fstream>

#include "fadelink/agents/dataset/opv2v_source.h"
#include "fadelink/agents/dataset/pcd.h"
#include "fadelink/agents/sim/ground_truth.h"
#include "launcher/demo_testing.h"
#include "sim/random.h"

namespace fadelink::agents {
namespace {

namespace fs = std::filesystem;
using Catch::Matchers::Contains;

TrainingExportOptions SmallOpv2v(const std::string& dir, uint64_t seed, int frames) {
  TrainingExportOptions o;
  o.out_dir = dir;
  o.test_seeds = {seed};
  o.frames = frames;
  o.scene.seed = seed;
  o.scene.num_vehicles = 30;
  o.scene.num_connected = 2;
  o.scene.roadside_unit = true;
  return o;
}

void Write(const fs::path& path, const std::string& text) {
  fs::create_directories(path.parent_path());
  std::ofstream(path) << text;
}

TEST_CASE("OPV2V export: OpenCDA's layout, read back as the live agents saw it",
          "[agents][dataset]") {
  const std::string dir = testing::FreshTempDir("opv2v_export");
  const TrainingExportOptions o = SmallOpv2v(dir, 3, 3);
  auto summary = ExportOpv2v(o);
  REQUIRE(summary.ok());
  CHECK(summary->agent_frames == 9);
  const fs::path scenario = fs::path(dir) / "test" / "seed0003";
  CHECK(fs::exists(scenario / "data_protocol.yaml"));
  for (const char* cav : {"0", "1", "-1"})
    for (const char* f : {"000060", "000062", "000064"}) {
      CHECK(fs::exists(scenario / cav / (std::string(f) + ".pcd")));
      CHECK(fs::exists(scenario / cav / (std::string(f) + ".yaml")));
    }
  for (const auto& e : fs::recursive_directory_iterator(dir))
    CHECK(e.path().extension() != ".partial");
  CHECK(ExportOpv2v(o).status().code() == StatusCode::kFailedPrecondition);

  auto opened = Opv2vScenario::Open(dir + "/test");  // a split folder: its first scenario
  REQUIRE(opened.ok());
  const Opv2vScenario& s = *opened;
  REQUIRE(s.num_agents() == 3);
  CHECK(s.agents()[0].cav_id == "0");
  CHECK(s.agents()[2].cav_id == "-1");
  CHECK(s.agents()[2].rsu);
  CHECK(s.frames() == std::vector<std::string>{"000060", "000062", "000064"});

  // Frame by frame, what the live agent computes: its scan, pose and targets.
  SceneOptions so = o.scene;
  auto scene = Scene::Create(so);
  REQUIRE(scene.ok());
  Lidar lidar(o.lidar);
  LidarOptions vis = o.lidar;
  vis.range_noise = 0;
  vis.azimuth_step_deg *= 2;
  VisibilityCounter visibility(vis);
  Opv2vTargetOptions recorded;
  recorded.rule = Opv2vTargets::kRecorded;
  for (int f = 0; f < 3; ++f) {
    scene->AdvanceTo(f);
    for (int i = 0; i < 3; ++i) {
      const AgentState& a = scene->frame().agents[i];
      std::vector<Obstacle> obstacles;
      CollectObstacles(*scene, a.vehicle_id, &obstacles);
      PointCloud cloud;
      lidar.Scan(a.world_from_sensor, obstacles, internal::MixSeed(3, f, a.id), &cloud);
      std::vector<int> hits(scene->frame().vehicles.size() + 64, 0);
      CountVehicleHits(cloud, &hits);
      visibility.AddOtherAgents(*scene, a, o.grid, 1, &hits);
      std::vector<core::Box3d> gt;
      std::vector<int> ids;
      GroundTruthInSensorFrame(scene->frame(), a, o.grid, hits, 1, &gt, &ids);

      Opv2vAgentFrame read;
      REQUIRE(s.Load(i, f, recorded, &read).ok());
      REQUIRE(read.cloud.points.size() == cloud.points.size());
      for (size_t p = 0; p < cloud.points.size(); ++p) {
        CHECK(read.cloud.points[p].x == cloud.points[p].x);
        CHECK(read.cloud.points[p].z == cloud.points[p].z);
      }
      CHECK((read.world_from_sensor - a.world_from_sensor).cwiseAbs().maxCoeff() < 1e-12);
      CHECK(read.sensor_height == Approx(a.sensor_height).margin(1e-12));
      REQUIRE(read.targets.size() == gt.size());
      for (size_t t = 0; t < gt.size(); ++t) {
        const auto it = std::find(read.target_ids.begin(), read.target_ids.end(), ids[t]);
        REQUIRE(it != read.target_ids.end());
        const core::Box3d& b = read.targets[it - read.target_ids.begin()];
        CHECK(b.x == Approx(gt[t].x).margin(1e-4));
        CHECK(b.y == Approx(gt[t].y).margin(1e-4));
        CHECK(b.z == Approx(gt[t].z).margin(1e-4));
        CHECK(b.l == Approx(gt[t].l).margin(1e-5));
        CHECK(b.h == Approx(gt[t].h).margin(1e-5));
        CHECK(std::remainder(b.yaw - gt[t].yaw, 2 * M_PI) == Approx(0).margin(1e-5));
      }
    }
  }
}

// A scenario written by hand: ego "3" at the origin, "12" 50 m east (sorted before "3" as a
// string, so "12" is the ego), "40" 100 m away, roadside unit "-1".
std::string FrameYaml(double x, const std::string& vehicles, double z = 1.9) {
  return "lidar_pose: [" + std::to_string(x) + ", 0, " + std::to_string(z) +
         ", 0, 0, 0]\ntrue_ego_pos: [" + std::to_string(x) + ", 0, 0, 0, 0, 0]\nego_speed: 0\n" +
         "vehicles:" + (vehicles.empty() ? " {}\n" : "\n" + vehicles);
}
std::string Vehicle(int id, double x, double y, double half_h = 0.75, double yaw = 0) {
  return "  " + std::to_string(id) + ":\n    location: [" + std::to_string(x) + ", " +
         std::to_string(y) + ", 0]\n    center: [0, 0, " + std::to_string(half_h) +
         "]\n    angle: [0, " + std::to_string(yaw) + ", 0]\n    extent: [2, 1, " +
         std::to_string(half_h) + "]\n    speed: 10\n";
}

TEST_CASE("OpenCOOD's targets: communication range, all corners in range, first listing wins",
          "[agents][dataset]") {
  const fs::path dir = testing::FreshTempDir("opv2v_opencood");
  std::string empty_pcd;
  AppendPcdAscii({}, {}, &empty_pcd);
  const auto agent = [&](const std::string& id, const std::string& yaml) {
    Write(dir / id / "000100.yaml", yaml);
    Write(dir / id / "000100.pcd", empty_pcd);
  };
  agent("12", FrameYaml(50, Vehicle(7, 60, 0, 0.75, 90) + Vehicle(8, 50, 39.5)));
  agent("3", FrameYaml(0, Vehicle(7, 61, 0) + Vehicle(9, 55, 0, 2.5) + Vehicle(12, 50, 0)));
  agent("40", FrameYaml(150, Vehicle(10, 140, 0)));
  agent("-1", FrameYaml(30, Vehicle(11, 40, 5), 6.0));
  auto s = Opv2vScenario::Open(dir.string());
  REQUIRE(s.ok());
  REQUIRE(s->num_agents() == 4);
  CHECK(s->agents()[0].cav_id == "12");
  CHECK(s->agents()[1].cav_id == "3");
  CHECK(s->agents()[3].cav_id == "-1");

  Opv2vAgentFrame f;
  REQUIRE(s->Load(0, 0, {}, &f).ok());
  // 7 from the ego's own list (yaw 90), 8 dropped (corners beyond y = 40), 9 dropped (top above
  // z = 1), 12 (the ego's own vehicle, listed by "3"), 11 from the RSU; 10 is from "40", 100 m
  // away.
  CHECK(f.target_ids == std::vector<int64_t>{7, 12, 11});
  CHECK(f.targets[0].x == Approx(10));
  CHECK(f.targets[0].yaw == Approx(M_PI / 2));
  CHECK(f.targets[0].l == Approx(4));
  CHECK(f.targets[0].z == Approx(0.75 - 1.9));
  CHECK(f.unseen == std::vector<uint8_t>{0, 1, 1});

  // The RSU as the ego: z measured from 1.9 m above its ground, so its vehicles pass.
  REQUIRE(s->Load(3, 0, {}, &f).ok());
  CHECK(f.sensor_height == Approx(6.0));
  CHECK(std::find(f.target_ids.begin(), f.target_ids.end(), 11) != f.target_ids.end());
}

TEST_CASE("bad OPV2V input: errors name the folder, file, line and field", "[agents][dataset]") {
  const fs::path dir = testing::FreshTempDir("opv2v_bad");
  std::string pcd;
  AppendPcdAscii(std::vector<float>{1, 2, 3}, {}, &pcd);
  const auto frame = [&](const std::string& cav, const std::string& name, const std::string& yaml) {
    Write(dir / cav / (name + ".yaml"), yaml);
    Write(dir / cav / (name + ".pcd"), pcd);
  };
  CHECK(Opv2vScenario::Open((dir / "none").string()).status().code() == StatusCode::kNotFound);
  const fs::path empty = dir.string() + "_empty";
  fs::create_directories(empty / "scenario");
  Status st = Opv2vScenario::Open(empty.string()).status();
  CHECK(st.code() == StatusCode::kNotFound);
  CHECK_THAT(st.message(), Contains("holds no scenario"));

  frame("1", "000010", FrameYaml(0, ""));
  frame("1", "000012", FrameYaml(0, ""));
  frame("2", "000010", FrameYaml(5, ""));
  frame("2", "000012", FrameYaml(5, ""));
  frame("2", "000014", FrameYaml(5, ""));
  st = Opv2vScenario::Open(dir.string()).status();
  CHECK(st.code() == StatusCode::kCorrupt);
  CHECK_THAT(st.message(), Contains("/2' has frame 000014"));
  fs::remove(dir / "2" / "000014.yaml");
  fs::remove(dir / "2" / "000012.yaml");
  st = Opv2vScenario::Open(dir.string()).status();
  CHECK(st.code() == StatusCode::kCorrupt);
  CHECK_THAT(st.message(), Contains("lacks frame 000012"));
  frame("2", "000012", FrameYaml(5, ""));
  fs::create_directories(dir / "camera");
  st = Opv2vScenario::Open(dir.string()).status();
  CHECK(st.code() == StatusCode::kParseError);
  CHECK_THAT(st.message(), Contains("'camera' is not a CAV id"));
  fs::remove(dir / "camera");
  auto s = Opv2vScenario::Open(dir.string());
  REQUIRE(s.ok());

  Opv2vAgentFrame f;
  REQUIRE(s->Load(0, 0, {}, &f).ok());
  Write(dir / "1" / "000010.yaml", "true_ego_pos: [0, 0, 0, 0, 0, 0]\nvehicles: {}\n");
  st = s->Load(0, 0, {}, &f);
  CHECK(st.code() == StatusCode::kParseError);
  CHECK_THAT(st.message(), Contains("000010.yaml:1: lidar_pose: missing"));
  Write(dir / "1" / "000010.yaml",
        "lidar_pose: [0, 0, .nan, 0, 0, 0]\ntrue_ego_pos: [0, 0, 0, 0, 0, 0]\nvehicles: {}\n");
  st = s->Load(0, 0, {}, &f);
  CHECK(st.code() == StatusCode::kOutOfRange);
  CHECK_THAT(st.message(), Contains("lidar_pose[2]: not finite"));
  Write(dir / "1" / "000010.yaml",
        FrameYaml(0,
                  "  5:\n    location: [1, 2]\n    center: [0, 0, 0]\n    angle: [0, 0, 0]\n"
                  "    extent: [1, 1, 1]\n"));
  st = s->Load(0, 0, {}, &f);
  CHECK(st.code() == StatusCode::kParseError);
  CHECK_THAT(st.message(), Contains("000010.yaml:6: vehicles.5.location: not a list of 3"));
  Write(dir / "1" / "000010.yaml", FrameYaml(0, ""));
  Write(dir / "1" / "000010.pcd", pcd.substr(0, pcd.size() - 4));
  st = s->Load(0, 0, {}, &f);
  CHECK(st.code() == StatusCode::kParseError);  // "1 2" of "1 2 3 0": a short line
  Write(dir / "1" / "000010.pcd", pcd.substr(0, pcd.rfind("1 2 3")));
  st = s->Load(0, 0, {}, &f);
  CHECK(st.code() == StatusCode::kTruncated);
  CHECK_THAT(st.message(), Contains("000010.pcd:"));
  // The other frame still reads: the caller skips the bad one.
  CHECK(s->Load(0, 1, {}, &f).ok());
}

// The round trip through the agents: the live demo, its scenario exported and replayed by the
// same agents (recorded targets) give the same targets and the same AP alone; fused AP depends
// on which messages made the deadline in each run, so it agrees within a tolerance.
TEST_CASE("OPV2V round trip: a replayed export scores as the live run",
          "[agents][dataset][demo][dds]") {
  const std::string dir = testing::FreshTempDir("opv2v_round_trip");
  constexpr int kFrames = 20;
  DemoConfig live = testing::SmallDemo(dir + "/live", kFrames);
  // What is fused must not depend on timing (sanitizer builds run far behind real time): no
  // link model, and every frame waits up to 2 s for its neighbours.
  live.agent.link_model = false;
  live.agent.deadline_ms = 2000;
  REQUIRE(RunDemo(live).ok());

  TrainingExportOptions o = SmallOpv2v(dir + "/export", live.agent.scene.seed, kFrames);
  o.scene = live.agent.scene;
  REQUIRE(ExportOpv2v(o).ok());
  DemoConfig replay = testing::SmallDemo(dir + "/replay", kFrames + 5);  // capped at 20
  replay.agent.dataset = "opv2v:" + dir + "/export/test/seed0003";
  replay.agent.dataset_targets = "recorded";
  replay.agent.link_model = false;
  replay.agent.deadline_ms = 2000;
  REQUIRE(RunDemo(replay).ok());

  const auto a = testing::ReadJson(dir + "/live/report.json");
  const auto b = testing::ReadJson(dir + "/replay/report.json");
  CHECK(b["frames"] == kFrames);
  REQUIRE(a["agents"].size() == 3);
  REQUIRE(b["agents"].size() == 3);
  for (int i = 0; i < 3; ++i) {
    const auto& la = a["agents"][i];
    const auto& ra = b["agents"][i];
    INFO("agent " << i);
    CHECK(ra["kind"] == la["kind"]);
    CHECK(ra["frames_unread"] == 0);
    for (const char* key : {"ground_truth", "detections", "unseen_targets"})
      CHECK(ra["ap_alone"][key] == la["ap_alone"][key]);
    CHECK(ra["ap_fused"]["ground_truth"] == la["ap_fused"]["ground_truth"]);
    for (const char* key : {"ap30", "ap50", "ap70"}) {
      CHECK(ra["ap_alone"][key].get<double>() ==
            Approx(la["ap_alone"][key].get<double>()).margin(1e-6));
      CHECK(ra["ap_fused"][key].get<double>() ==
            Approx(la["ap_fused"][key].get<double>()).margin(0.1));
    }
  }

  // A frame whose points do not read is skipped and counted; the agent goes on.
  const fs::path bad = fs::path(dir) / "export/test/seed0003/1/000062.pcd";
  Write(bad, "not a point cloud\n");
  DemoConfig skipped = testing::SmallDemo(dir + "/skipped", 4);
  skipped.agent.dataset = replay.agent.dataset;
  REQUIRE(RunDemo(skipped).ok());
  const auto c = testing::ReadJson(dir + "/skipped/report.json");
  CHECK(c["agents"][1]["frames_unread"] == 1);
  CHECK(c["agents"][1]["frames"] == 3);
  CHECK(c["agents"][0]["frames_unread"] == 0);
}

}  // namespace
}  // namespace fadelink::agents
