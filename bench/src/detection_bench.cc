// `fadelink bench detection`: the paper's Table I on the simulated scene. AP at IoU 0.3 / 0.5 /
// 0.7 and bytes per frame per method, through real agent processes over Fast DDS with the DSRC
// link model: each (method, seed) is one `fadelink demo` run (connected vehicles + RSU, the same
// seeds for every method), and a row averages every agent of every seed (per-seed values are
// in the JSON). Also the sensor figures: LiDAR ms per scan and BEV encode ms.
//
// Methods: "No fusion" (each agent's own detections, measured in the same runs), "Late fusion
// (boxes)" (--share late: object lists, merged by rotated NMS), "Early fusion (points)"
// (--share early: LiDAR points subsampled to the share), "Dense intermediate" (policy dense, cut
// by rate control to the share), Where2Comm, CoSDH and FadeLead at each ratio. Intermediate
// rows use the demo's default channel compressor and quantisation, and each row says what went
// on the wire (C', quantisation) as the agents report it.
//
// With --models DIR (the shipped models/ folder) the learned rows follow, each run by the
// agents on a trained model (agent --model DIR/<variant>): no fusion and late fusion (single),
// dense (fadelead's features, cut to the share; and uncut, with the link model off and a
// 10 Gbit/s channel, the accuracy ceiling), Where2comm / CoSDH / FadeLead at every ratio and the
// ablations (no_cbp, no_fca, no_faf) at the first. Every record names its model ("hand-made"
// for the built-in perception); the seeds default to the models' test split.
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "bench_suites.h"
#include "cli_options.h"
#include "fadelink/agents/launcher/agent_flags.h"
#include "fadelink/agents/launcher/demo.h"
#include "fadelink/agents/perception/bev_encoder.h"
#include "fadelink/agents/pipeline/sharing.h"
#include "fadelink/agents/sim/lidar.h"
#include "fadelink/agents/sim/scene.h"

namespace fadelink::bench {
namespace {

using Json = nlohmann::json;

struct DetectionOptions {
  bool json = false;
  bool quick = false;
  std::vector<uint64_t> seeds = {1, 2, 3};
  std::vector<float> ratios = {0.01f, 0.05f, 0.10f};
  int frames = 100;
  int connected = 2;
  std::string output = "results/bench_detection";
  std::string compressor;  // empty: the demo's default (bev16 for the built-in BEV)
  // Later messages are stale. 300 ms by default: this suite measures accuracy, not
  // timeliness; the demo's 80 ms shows what a real-time agent gets.
  double deadline_ms = 300;
  std::string ap_sort = "global";  // model::ParseApSort; recorded in every record
  std::string models;              // --models: the learned rows' folder (models/)
  bool hand_made = true;           // --no-hand-made: the learned rows only
};

// The built-in (untrained) perception's label in the records' "model" field.
constexpr const char* kHandMade = "hand-made";

void Emit(const DetectionOptions& o, const Json& j) {
  if (o.json) {
    std::printf("%s\n", j.dump().c_str());
  } else if (j.contains("method")) {
    std::printf(
        "%-22s %5.2f  %-10s AP30 %.3f  AP50 %.3f  AP70 %.3f  bytes/frame %9.0f  fused %5.1f %%  "
        "unseen recall50 %.3f  (%.0f s)\n",
        j["method"].get<std::string>().c_str(), j["ratio"].get<double>(),
        j.value("wire", std::string("")).c_str(), j["ap30"].get<double>(), j["ap50"].get<double>(),
        j["ap70"].get<double>(), j["bytes_per_frame"].get<double>(),
        100.0 * j.value("neighbour_frames_fused", 0.0), j.value("unseen_recall50", 0.0),
        j.value("run_time_s", 0.0));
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
  const int frames = o.quick ? 10 : 40;
  for (int f = 0; f < frames; ++f) {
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
  Emit(o, {{"suite", "detection"},
           {"figure", "sensors"},
           {"lidar_ms_per_scan", lidar_ms / n},
           {"bev_encode_ms", bev_ms / n},
           {"points_per_scan", points / n},
           {"rays_per_scan", 32 * 1800},
           {"scans", n}});
}

struct Method {
  std::string name;
  agents::ShareMode share;
  codec::Policy policy;
  float ratio;             // 0 for the methods that send no BEV cells
  std::string model = {};  // a trained model folder (models/<variant>); empty: hand-made
  bool uncut = false;      // no link model and a 10 Gbit/s channel: the byte budget never binds
};

std::string ModelLabel(const Method& m) {
  return m.model.empty() ? kHandMade : std::filesystem::path(m.model).filename().string();
}

// Sums over the agents of one run.
struct RunTotals {
  double ap[3] = {0, 0, 0}, alone[3] = {0, 0, 0}, bytes = 0;
  double neighbour_frames_fused = 0, neighbour_frames = 0;  // fused of (frames x other agents)
  // Targets the ego's own LiDAR misses, and how many of them were detected at IoU 0.5.
  double unseen = 0, unseen_fused = 0, unseen_alone = 0;
  int agents = 0;
  Json wire;  // what the agents said went on the wire (first agent)
};

// One demo run; false (with a message on stderr) when it fails or leaves no report.
bool RunOne(const DetectionOptions& o, const Method& m, uint64_t seed, RunTotals* t) {
  agents::DemoConfig d;
  d.live_table = false;
  d.startup_s = 2.5;
  d.agent.scene.seed = seed;
  d.agent.scene.num_connected = o.connected;
  d.agent.scene.roadside_unit = true;
  d.agent.frames = o.frames;
  d.agent.share = m.share;
  d.agent.policy = m.policy;
  if (m.ratio > 0) d.agent.ratio = m.ratio;
  if (!m.model.empty()) {
    d.agent.model_dir = m.model;
  } else if (!o.compressor.empty()) {
    d.agent.compressor_path = o.compressor;
  }
  if (m.uncut) {
    d.agent.link_model = false;
    d.agent.rate_bps = 10e9;
  }
  d.agent.deadline_ms = o.deadline_ms;
  d.agent.ap_sort = model::ParseApSort(o.ap_sort).value();  // checked by the option
  d.agent.image_frames.clear();
  std::string tag = ModelLabel(m) + "_" + std::string(agents::ShareModeName(m.share));
  if (m.share == agents::ShareMode::kIntermediate)
    tag += "_" + std::string(codec::PolicyName(m.policy)) + "_" + std::to_string(m.ratio);
  if (m.uncut) tag += "_uncut";
  d.agent.output_dir = o.output + "/" + tag + "_seed" + std::to_string(seed);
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
    return false;
  }
  std::ifstream in(d.agent.output_dir + "/report.json");
  const Json report = Json::parse(in, nullptr, false);
  if (report.is_discarded() || !report.contains("agents")) return false;
  // The demo pools the unseen targets' recall over its agents.
  t->unseen = report.value("unseen_targets", 0.0);
  t->unseen_fused = t->unseen * report.value("unseen_recall50_fused", 0.0);
  t->unseen_alone = t->unseen * report.value("unseen_recall50_alone", 0.0);
  for (const auto& a : report["agents"]) {
    if (!a.contains("ap_fused")) continue;
    const char* keys[3] = {"ap30", "ap50", "ap70"};
    for (int i = 0; i < 3; ++i) {
      t->ap[i] += a["ap_fused"][keys[i]].get<double>();
      t->alone[i] += a["ap_alone"][keys[i]].get<double>();
    }
    t->bytes += a["bytes_per_frame"].get<double>();
    if (a.contains("neighbours")) {
      for (const auto& [id, n] : a["neighbours"].items())
        t->neighbour_frames_fused += n.value("frames_fused", 0.0);
    }
    t->neighbour_frames +=
        static_cast<double>(o.frames) * o.connected;  // the other agents of connected + RSU
    if (t->agents == 0) {
      for (const char* k : {"share", "quant", "coded_channels", "channels", "compressor"})
        if (a.contains(k)) t->wire[k] = a[k];
    }
    ++t->agents;
  }
  return t->agents > 0;
}

// "C'=16 fp16", "boxes", "points": what a row sent, from the agents' own reports.
std::string WireLabel(const Method& m, const Json& wire) {
  if (m.share == agents::ShareMode::kLate) return "boxes";
  if (m.share == agents::ShareMode::kEarly) return "points";
  std::string label;
  if (wire.contains("coded_channels"))
    label += "C'=" + wire["coded_channels"].dump();
  else if (wire.contains("channels"))
    label += "C'=" + wire["channels"].dump();
  if (wire.contains("quant"))
    label += (label.empty() ? "" : " ") + wire["quant"].get<std::string>();
  return label;
}

// Late and early fusion, dense maps, and the sparse methods at each of o.ratios (hand-made),
// then the learned rows of the models in o.models that exist.
std::vector<Method> Methods(const DetectionOptions& o) {
  using agents::ShareMode;
  using codec::Policy;
  std::vector<Method> methods;
  if (o.hand_made) {
    methods = {{"Late fusion (boxes)", ShareMode::kLate, Policy::kNone, 0.0f},
               {"Early fusion (points)", ShareMode::kEarly, Policy::kNone, 0.0f},
               {"Dense intermediate", ShareMode::kIntermediate, Policy::kDense, 1.0f}};
    for (float r : o.ratios) {
      methods.push_back({"Where2Comm", ShareMode::kIntermediate, Policy::kWhere2comm, r});
      methods.push_back({"CoSDH", ShareMode::kIntermediate, Policy::kCosdh, r});
      methods.push_back({"FadeLead", ShareMode::kIntermediate, Policy::kFadeLead, r});
    }
  }
  if (o.models.empty()) return methods;
  std::vector<Method> learned;
  const auto model = [&](const char* variant) { return o.models + "/" + variant; };
  learned.push_back(
      {"Late fusion (boxes)", ShareMode::kLate, Policy::kNone, 0.0f, model("single")});
  learned.push_back(
      {"Dense intermediate", ShareMode::kIntermediate, Policy::kDense, 1.0f, model("fadelead")});
  learned.push_back({"Dense, uncut (no link model)", ShareMode::kIntermediate, Policy::kDense, 1.0f,
                     model("fadelead"), true});
  for (float r : o.ratios) {
    // The policy follows the model's variant (agent.h); it is set here for the records.
    learned.push_back(
        {"Where2Comm", ShareMode::kIntermediate, Policy::kWhere2comm, r, model("where2comm")});
    learned.push_back({"CoSDH", ShareMode::kIntermediate, Policy::kCosdh, r, model("cosdh")});
    learned.push_back(
        {"FadeLead", ShareMode::kIntermediate, Policy::kFadeLead, r, model("fadelead")});
  }
  const float first = o.ratios.empty() ? 0.01f : o.ratios.front();
  learned.push_back(
      {"FadeLead w/o CBP", ShareMode::kIntermediate, Policy::kFadeLead, first, model("no_cbp")});
  learned.push_back(
      {"FadeLead w/o FCA", ShareMode::kIntermediate, Policy::kTopK, first, model("no_fca")});
  learned.push_back(
      {"FadeLead w/o FAF", ShareMode::kIntermediate, Policy::kFadeLead, first, model("no_faf")});
  for (Method& m : learned) {
    std::error_code ec;
    if (std::filesystem::exists(m.model + "/model.safetensors", ec)) {
      methods.push_back(std::move(m));
    } else {
      std::fprintf(stderr, "bench detection: %s: no %s/model.safetensors, row skipped\n",
                   m.name.c_str(), m.model.c_str());
    }
  }
  return methods;
}

// No fusion: every agent's own detections in every run (they do not depend on the method, only
// on the model). Per seed: ap30, ap50, ap70, agents, unseen targets, of them detected at IoU 0.5.
using AloneBySeed = std::map<uint64_t, std::array<double, 6>>;
using AloneByModel = std::map<std::string, AloneBySeed>;

// One method over every seed: its figures, and the agents' own detections into *alone_by_seed.
void MeasureMethod(const DetectionOptions& o, const Method& m, AloneByModel* alone_by_model) {
  AloneBySeed* alone_by_seed = &(*alone_by_model)[ModelLabel(m)];
  const auto t0 = std::chrono::steady_clock::now();
  double ap[3] = {0, 0, 0}, bytes = 0, fused = 0, fusable = 0, unseen = 0, unseen_found = 0;
  int agents_total = 0;
  Json per_seed = Json::array();
  Json wire = Json::object();
  std::vector<uint64_t> seeds_done;
  for (uint64_t seed : o.seeds) {
    RunTotals t;
    if (!RunOne(o, m, seed, &t)) continue;
    for (int i = 0; i < 3; ++i) ap[i] += t.ap[i];
    bytes += t.bytes;
    fused += t.neighbour_frames_fused;
    unseen += t.unseen;
    unseen_found += t.unseen_fused;
    fusable += t.neighbour_frames;
    agents_total += t.agents;
    auto& a = (*alone_by_seed)[seed];
    for (int i = 0; i < 3; ++i) a[i] += t.alone[i];
    a[3] += t.agents;
    a[4] += t.unseen;
    a[5] += t.unseen_alone;
    if (wire.empty()) wire = t.wire;
    seeds_done.push_back(seed);
    per_seed.push_back({{"seed", seed},
                        {"ap30", t.ap[0] / t.agents},
                        {"ap50", t.ap[1] / t.agents},
                        {"ap70", t.ap[2] / t.agents},
                        {"bytes_per_frame", t.bytes / t.agents},
                        {"agents", t.agents}});
  }
  if (agents_total == 0) return;
  Emit(o, {{"suite", "detection"},
           {"method", m.name},
           {"model", ModelLabel(m)},
           {"ratio", m.ratio},
           {"share", std::string(agents::ShareModeName(m.share))},
           {"policy", m.share == agents::ShareMode::kIntermediate
                          ? std::string(codec::PolicyName(m.policy))
                          : ""},
           {"wire", WireLabel(m, wire)},
           {"wire_detail", wire},
           {"ap_sort", o.ap_sort},
           {"ap30", ap[0] / agents_total},
           {"ap50", ap[1] / agents_total},
           {"ap70", ap[2] / agents_total},
           {"bytes_per_frame", bytes / agents_total},
           {"seeds", seeds_done},
           {"per_seed", per_seed},
           {"neighbour_frames_fused", fusable > 0 ? fused / fusable : 0.0},
           {"deadline_ms", o.deadline_ms},
           {"link_model", !m.uncut},
           {"unseen_targets", unseen},
           {"unseen_recall50", unseen > 0 ? unseen_found / unseen : 0.0},
           {"agents", o.connected + 1},
           {"frames", o.frames},
           {"run_time_s",
            std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count()}});
}

void EmitNoFusion(const DetectionOptions& o, const std::string& model,
                  const AloneBySeed& alone_by_seed) {
  double alone[3] = {0, 0, 0}, n = 0, unseen = 0, unseen_found = 0;
  Json per_seed = Json::array();
  std::vector<uint64_t> seeds_done;
  for (const auto& [seed, a] : alone_by_seed) {
    for (int i = 0; i < 3; ++i) alone[i] += a[i];
    n += a[3];
    unseen += a[4];
    unseen_found += a[5];
    seeds_done.push_back(seed);
    per_seed.push_back({{"seed", seed},
                        {"ap30", a[0] / a[3]},
                        {"ap50", a[1] / a[3]},
                        {"ap70", a[2] / a[3]},
                        {"bytes_per_frame", 0.0},
                        {"agent_runs", a[3]}});
  }
  if (n > 0)
    Emit(o, {{"suite", "detection"},
             {"method", "No fusion"},
             {"model", model},
             {"ratio", 0.0},
             {"share", "none"},
             {"policy", ""},
             {"wire", "-"},
             {"ap_sort", o.ap_sort},
             {"ap30", alone[0] / n},
             {"ap50", alone[1] / n},
             {"ap70", alone[2] / n},
             {"bytes_per_frame", 0.0},
             {"seeds", seeds_done},
             {"unseen_targets", unseen},
             {"unseen_recall50", unseen > 0 ? unseen_found / unseen : 0.0},
             {"per_seed", per_seed},
             {"agents", o.connected + 1},
             {"frames", o.frames},
             {"note", "each agent's own detections, from every run above"}});
}

// The test split's seeds the models were evaluated on (config.json "scenes": {"test": [...]},
// written by training/train.py), from the first variant folder that has them.
StatusOr<std::vector<uint64_t>> ModelTestSeeds(const std::string& models) {
  for (const char* v :
       {"fadelead", "single", "where2comm", "cosdh", "no_cbp", "no_fca", "no_faf"}) {
    std::ifstream in(models + "/" + v + "/config.json");
    if (!in) continue;
    const Json j = Json::parse(in, nullptr, false);
    const Json* test = j.is_object() && j.contains("scenes") && j["scenes"].is_object() &&
                               j["scenes"].contains("test")
                           ? &j["scenes"]["test"]
                           : nullptr;
    if (!test || !test->is_array() || test->empty()) continue;
    std::vector<uint64_t> seeds;
    for (const Json& s : *test) {
      if (!s.is_number_unsigned())
        return Status(StatusCode::kInvalidArgument,
                      models + "/" + v + "/config.json: scenes.test holds " + s.dump());
      seeds.push_back(s.get<uint64_t>());
    }
    return seeds;
  }
  return Status(StatusCode::kNotFound,
                models + ": no <variant>/config.json with scenes.test (pass --seeds)");
}

void Run(DetectionOptions o) {
  if (o.quick) {
    o.seeds.resize(1);
    o.ratios = {0.01f};
    o.frames = std::min(o.frames, 30);
  }
  SensorFigures(o);
  const std::vector<Method> methods = Methods(o);
  const auto t_start = std::chrono::steady_clock::now();
  AloneByModel alone;
  for (const Method& m : methods) MeasureMethod(o, m, &alone);
  for (const auto& [model, by_seed] : alone) EmitNoFusion(o, model, by_seed);
  Emit(o, {{"suite", "detection"},
           {"figure", "run"},
           {"wall_time_s",
            std::chrono::duration<double>(std::chrono::steady_clock::now() - t_start).count()},
           {"seeds", o.seeds},
           {"frames", o.frames},
           {"agents", o.connected + 1},
           {"quick", o.quick},
           {"deadline_ms", o.deadline_ms}});
}

}  // namespace

void AddDetectionSuite(CLI::App& bench) {
  auto o = std::make_shared<DetectionOptions>();
  CLI::App* cmd = bench.add_subcommand(
      "detection", "AP and bytes per frame per method on the simulated scene, through DDS");
  cmd->add_flag("--json", o->json, "One JSON object per line");
  cmd->add_flag("--quick", o->quick, "One seed, ratio 1 % only, at most 30 frames");
  cli::AddOption(cmd, "--seeds", o->seeds, "Scene seeds")->capture_default_str();
  cli::AddOption(cmd, "--ratios", o->ratios, "Ratios for the sparse methods")
      ->capture_default_str();
  cli::AddOption(cmd, "--frames", o->frames, "Frames per run")->capture_default_str();
  cli::AddOption(cmd, "--connected", o->connected, "Connected vehicles (plus one RSU)")
      ->capture_default_str();
  cli::AddOption(cmd, "--output", o->output, "Where the runs' reports go")->capture_default_str();
  cli::AddOption(cmd, "--deadline-ms", o->deadline_ms,
                 "Frame deadline of the agents (the demo's is 80 ms)")
      ->capture_default_str()
      ->check(CLI::Range(1.0, 10000.0));
  const agents::FlagSpec ap_sort = agents::ApSortFlag();
  cli::AddOption(cmd, ap_sort.name, o->ap_sort, ap_sort.help)
      ->capture_default_str()
      ->check([](const std::string& v) {
        auto s = model::ParseApSort(v);
        return s.ok() ? std::string() : s.status().message();
      });
  cli::AddOption(
      cmd, "--compressor", o->compressor,
      "Channel compressor for the hand-made intermediate rows (bev16, none, FILE; default: the "
      "demo's)");
  cli::AddOption(cmd, "--models", o->models,
                 "The trained models' folder (models/): adds the learned rows, on the models' "
                 "test seeds unless --seeds is given")
      ->check(CLI::ExistingDirectory);
  cmd->add_flag("!--no-hand-made", o->hand_made, "Only the learned rows (with --models)");
  cmd->callback([o, cmd] {
    if (!o->models.empty() && cmd->count("--seeds") == 0) {
      auto seeds = ModelTestSeeds(o->models);
      if (!seeds.ok()) throw CLI::ValidationError("--models", seeds.status().ToString());
      o->seeds = *seeds;
    }
    Run(*o);
  });
}

}  // namespace fadelink::bench
