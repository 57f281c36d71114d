// `fadelink bench detection`: AP at IoU 0.3 / 0.5 / 0.7 and bytes per frame of cooperative
// perception on the simulated scene, through real agent processes over Fast DDS with the DSRC
// link model (each configuration is one `fadelink demo` run: connected vehicles + RSU, the
// same seeds for every method). Also the sensor figures: LiDAR ms per scan and BEV encode ms.
//
// Methods: "No fusion" (each agent's own detections, measured in the same runs), "Dense
// intermediate" (policy dense, every cell, cut by rate control to the share), Where2Comm and
// FadeLead at each ratio. Late fusion (boxes) and early fusion (points) need message types the
// transport does not carry yet and are not run.
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "bench_suites.h"
#include "fadelink/agents/bev_encoder.h"
#include "fadelink/agents/demo.h"
#include "fadelink/agents/lidar.h"
#include "fadelink/agents/scene.h"

namespace fadelink::bench {
namespace {

using Json = nlohmann::json;

struct DetectionOptions {
  bool json = false;
  std::vector<uint64_t> seeds = {1, 2};
  std::vector<float> ratios = {0.01f, 0.05f, 0.10f};
  int frames = 100;
  int connected = 2;
  std::string output = "results/bench_detection";
};

void Emit(const DetectionOptions& o, const Json& j) {
  if (o.json) {
    std::printf("%s\n", j.dump().c_str());
  } else if (j.contains("method")) {
    std::printf("%-22s ratio %5.2f  AP30 %.3f  AP50 %.3f  AP70 %.3f  bytes/frame %10.0f\n",
                j["method"].get<std::string>().c_str(), j["ratio"].get<double>(),
                j["ap30"].get<double>(), j["ap50"].get<double>(), j["ap70"].get<double>(),
                j["bytes_per_frame"].get<double>());
  } else {
    std::printf("%s\n", j.dump().c_str());
  }
  std::fflush(stdout);
}

// Sensor and encoder speed on the demo's scene (5 agents, 60 vehicles).
void SensorFigures(const DetectionOptions& o) {
  agents::SceneOptions so;
  so.num_vehicles = 60;
  so.num_connected = 5;
  so.roadside_unit = true;
  auto scene = agents::Scene::Create(so);
  if (!scene.ok()) return;
  agents::Lidar lidar{agents::LidarOptions{}};
  auto encoder = agents::BevEncoder::Create({});
  if (!encoder.ok()) return;
  agents::PointCloud cloud;
  agents::BevFrame bev;
  std::vector<agents::Obstacle> obstacles;
  double lidar_ms = 0, bev_ms = 0, points = 0;
  int n = 0;
  for (int f = 0; f < 40; ++f) {
    for (const agents::AgentState& a : scene->frame().agents) {
      agents::CollectObstacles(*scene, a.vehicle_id, &obstacles);
      auto t0 = std::chrono::steady_clock::now();
      lidar.Scan(a.world_from_sensor, obstacles, f, &cloud);
      auto t1 = std::chrono::steady_clock::now();
      encoder->Encode(cloud, a.sensor_height, &bev).IgnoreError();
      auto t2 = std::chrono::steady_clock::now();
      lidar_ms += std::chrono::duration<double, std::milli>(t1 - t0).count();
      bev_ms += std::chrono::duration<double, std::milli>(t2 - t1).count();
      points += static_cast<double>(cloud.points.size());
      ++n;
    }
    scene->Step();
  }
  Emit(o, {{"suite", "detection"}, {"figure", "sensors"}, {"lidar_ms_per_scan", lidar_ms / n},
           {"bev_encode_ms", bev_ms / n}, {"points_per_scan", points / n},
           {"rays_per_scan", 32 * 1800}, {"scans", n}});
}

void Run(const DetectionOptions& o) {
  SensorFigures(o);
  struct Method {
    std::string name;
    codec::Policy policy;
    float ratio;
  };
  std::vector<Method> methods = {{"Dense intermediate", codec::Policy::kDense, 1.0f}};
  for (float r : o.ratios) {
    methods.push_back({"Where2Comm", codec::Policy::kWhere2comm, r});
    methods.push_back({"FadeLead", codec::Policy::kFadeLead, r});
  }
  Json no_fusion_sum = {{"ap30", 0.0}, {"ap50", 0.0}, {"ap70", 0.0}};
  int no_fusion_runs = 0;
  const auto t_start = std::chrono::steady_clock::now();
  for (const Method& m : methods) {
    double ap[3] = {0, 0, 0}, bytes = 0;
    int runs = 0;
    for (uint64_t seed : o.seeds) {
      agents::DemoConfig d;
      d.live_table = false;
      d.startup_s = 2.5;
      d.agent.scene.seed = seed;
      d.agent.scene.num_connected = o.connected;
      d.agent.scene.roadside_unit = true;
      d.agent.frames = o.frames;
      d.agent.policy = m.policy;
      d.agent.ratio = m.ratio;
      d.agent.deadline_ms = 300;  // this suite measures accuracy, not timeliness
      d.agent.image_frames.clear();
      d.agent.output_dir = o.output + "/" + std::string(codec::PolicyName(m.policy)) + "_" +
                           std::to_string(m.ratio) + "_seed" + std::to_string(seed);
      // The demo prints its table; keep this suite's output clean.
      std::fflush(stdout);
      const int saved = dup(1);
      std::FILE* devnull = std::fopen("/dev/null", "w");
      if (devnull) dup2(fileno(devnull), 1);
      const Status s = agents::RunDemo(d);
      std::fflush(stdout);
      dup2(saved, 1);
      close(saved);
      if (devnull) std::fclose(devnull);
      if (!s.ok()) {
        std::fprintf(stderr, "bench detection: %s seed %llu: %s\n", m.name.c_str(),
                     static_cast<unsigned long long>(seed), s.ToString().c_str());
        continue;
      }
      std::ifstream in(d.agent.output_dir + "/report.json");
      const Json report = Json::parse(in, nullptr, false);
      if (report.is_discarded()) continue;
      for (const auto& a : report["agents"]) {
        if (!a.contains("ap_fused")) continue;
        ap[0] += a["ap_fused"]["ap30"].get<double>();
        ap[1] += a["ap_fused"]["ap50"].get<double>();
        ap[2] += a["ap_fused"]["ap70"].get<double>();
        bytes += a["bytes_per_frame"].get<double>();
        no_fusion_sum["ap30"] = no_fusion_sum["ap30"].get<double>() + a["ap_alone"]["ap30"].get<double>();
        no_fusion_sum["ap50"] = no_fusion_sum["ap50"].get<double>() + a["ap_alone"]["ap50"].get<double>();
        no_fusion_sum["ap70"] = no_fusion_sum["ap70"].get<double>() + a["ap_alone"]["ap70"].get<double>();
        ++no_fusion_runs;
        ++runs;
      }
    }
    if (runs == 0) continue;
    Emit(o, {{"suite", "detection"}, {"method", m.name}, {"ratio", m.ratio}, {"ap30", ap[0] / runs},
             {"ap50", ap[1] / runs}, {"ap70", ap[2] / runs}, {"bytes_per_frame", bytes / runs},
             {"seeds", o.seeds}, {"agents", o.connected + 1}, {"frames", o.frames}});
  }
  if (no_fusion_runs > 0)
    Emit(o, {{"suite", "detection"}, {"method", "No fusion"}, {"ratio", 0.0},
             {"ap30", no_fusion_sum["ap30"].get<double>() / no_fusion_runs},
             {"ap50", no_fusion_sum["ap50"].get<double>() / no_fusion_runs},
             {"ap70", no_fusion_sum["ap70"].get<double>() / no_fusion_runs},
             {"bytes_per_frame", 0.0}, {"seeds", o.seeds}, {"agents", o.connected + 1},
             {"frames", o.frames}});
  Emit(o, {{"suite", "detection"}, {"figure", "run"},
           {"wall_time_s", std::chrono::duration<double>(std::chrono::steady_clock::now() - t_start).count()},
           {"not_run", {"Late fusion (boxes)", "Early fusion (points)", "CoSDH (needs the receiver's density)"}}});
}

}  // namespace

void AddDetectionSuite(CLI::App& bench) {
  auto o = std::make_shared<DetectionOptions>();
  CLI::App* cmd = bench.add_subcommand(
      "detection", "AP and bytes per frame per method on the simulated scene, through DDS");
  cmd->add_flag("--json", o->json, "One JSON object per line");
  cmd->add_option("--seeds", o->seeds, "Scene seeds")->capture_default_str();
  cmd->add_option("--ratios", o->ratios, "Ratios for the sparse methods")->capture_default_str();
  cmd->add_option("--frames", o->frames, "Frames per run")->capture_default_str();
  cmd->add_option("--connected", o->connected, "Connected vehicles (plus one RSU)")->capture_default_str();
  cmd->add_option("--output", o->output, "Where the runs' reports go")->capture_default_str();
  cmd->callback([o] { Run(*o); });
}

}  // namespace fadelink::bench
