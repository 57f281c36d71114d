#include "fadelink/agents/commands.h"

#include <cmath>
#include <csignal>
#include <cstdio>
#include <memory>
#include <sstream>
#include <string>

#include "fadelink/agents/agent.h"
#include "fadelink/agents/demo.h"
#include "fadelink/agents/inject.h"

namespace fadelink::agents {
namespace {

std::atomic<bool> g_stop{false};
extern "C" void OnStopSignal(int) { g_stop.store(true); }

// Options shared by `agent` and `demo`, parsed as text and converted after parsing.
struct SharedOptions {
  AgentConfig config;
  std::string policy = "fadelead";
  std::string share = "intermediate";
  std::string quant = "fp16";
  std::string grid = "opv2v";
  std::string images;
  double link_mbps = 28.0;
  bool no_link_model = false;
};

void AddShared(CLI::App* cmd, SharedOptions* o) {
  AgentConfig& c = o->config;
  cmd->add_option("--seed", c.scene.seed, "Scene seed (every agent runs the same world)")->capture_default_str();
  cmd->add_option("--vehicles", c.scene.num_vehicles, "Vehicles in the scene (20..60)")->capture_default_str();
  cmd->add_option("--connected", c.scene.num_connected, "Connected vehicles (1..5)")->capture_default_str();
  // Two flags, not "--rsu,!--no-rsu": CLI11 would print "{false}" (what --no-rsu sets) as if it
  // were the default.
  cmd->add_flag("--rsu", c.scene.roadside_unit,
                std::string("Add a roadside unit on a pole at the corner (default: ") +
                    (c.scene.roadside_unit ? "on)" : "off)"));
  cmd->add_flag_callback("--no-rsu", [&c] { c.scene.roadside_unit = false; }, "No roadside unit");
  cmd->add_flag("--pose-noise", c.scene.pose_noise, "Gaussian pose noise 0.2 m / 0.2 deg on sent poses");
  cmd->add_option("--frames", c.frames, "Frames to run (10 Hz)")->capture_default_str();
  cmd->add_option("--deadline-ms", c.deadline_ms, "Frame deadline: later messages are stale")->capture_default_str();
  cmd->add_option("--stamp-tolerance-ms", c.stamp_tolerance_ms,
                  "Messages stamped further ahead of this agent's clock are stale")->capture_default_str();
  cmd->add_option("--policy", o->policy, "Selection policy (fadelead, topk, threshold, where2comm, dense, ...)")->capture_default_str();
  cmd->add_option("--share", o->share, "What agents share: intermediate (BEV features), late (boxes) or early (points)")->capture_default_str();
  cmd->add_option("--ratio", c.ratio, "Cap on the share of BEV cells sent")->capture_default_str();
  cmd->add_option("--quant", o->quant, "fp32, fp16, bf16 or int8")->capture_default_str();
  cmd->add_option("--zstd", c.zstd_level, "zstd level (0 off)")->capture_default_str();
  cmd->add_option("--compressor", c.compressor_path,
                  "Channel compressor: bev16 (default for the built-in BEV: 16 sub-cell heights), "
                  "none (all C channels; default for --features), or a safetensors FILE (prefix compressor.)");
  cmd->add_option("--weights", c.weights_path, "Model weights (prefixes confidence., faf., head.)");
  cmd->add_option("--features", c.features_dir, "Stream feature maps + poses from DIR/agent_<id>/ instead of LiDAR");
  cmd->add_option("--security", c.security_dir,
                  "DDS-Security on, with identities from scripts/make-security.sh DIR (off by default)");
  cmd->add_option("--channels", c.bev.channels, "BEV channels: 64 or 256")->capture_default_str();
  cmd->add_option("--grid", o->grid, "BEV grid: opv2v, v2xr or dair")->capture_default_str();
  cmd->add_option("--domain", c.domain_id, "DDS domain id")->capture_default_str();  // demo: see below
  cmd->add_option("--link-mbps", o->link_mbps, "Shared channel rate (Mbit/s)")->capture_default_str();
  cmd->add_option("--range", c.range_m, "Radio range (m)")->capture_default_str();
  cmd->add_flag("--no-link-model", o->no_link_model, "Deliver what DDS delivers (no DSRC model)");
  cmd->add_option("--gt-min-points", c.gt_min_points, "LiDAR hits that make a vehicle a target")->capture_default_str();
  cmd->add_option("--images", o->images, "Comma-separated frames to render as PNG")->capture_default_str();
  cmd->add_option("--output", c.output_dir, "Output directory")->capture_default_str();
}

// Converts the text options; throws CLI::ValidationError with the codec's message.
void Finish(SharedOptions* o) {
  AgentConfig& c = o->config;
  auto policy = codec::PolicyFromName(o->policy);
  if (!policy.ok()) throw CLI::ValidationError("--policy", policy.status().message());
  c.policy = *policy;
  auto share = ShareModeFromName(o->share);
  if (!share.ok()) throw CLI::ValidationError("--share", share.status().message());
  c.share = *share;
  auto quant = codec::QuantFromName(o->quant);
  if (!quant.ok()) throw CLI::ValidationError("--quant", quant.status().message());
  c.quant = *quant;
  auto grid = core::BevGrid::FromName(o->grid);
  if (!grid.ok()) throw CLI::ValidationError("--grid", grid.status().message());
  c.bev.grid = *grid;
  c.rate_bps = o->link_mbps * 1e6;
  c.link_model = !o->no_link_model;
  c.image_frames.clear();
  std::stringstream ss(o->images);
  for (std::string item; std::getline(ss, item, ',');) {
    if (item.empty()) continue;
    try {
      c.image_frames.push_back(std::stoi(item));
    } catch (const std::exception&) {
      throw CLI::ValidationError("--images", "not a frame number: " + item);
    }
  }
}

}  // namespace

void AddAgentCommands(CLI::App& app, AgentCommandRunners runners) {
  auto agent_opts = std::make_shared<SharedOptions>();
  CLI::App* agent = app.add_subcommand("agent", "Run one simulated agent (normally started by `demo`)");
  AddShared(agent, agent_opts.get());
  agent->add_option("--id", agent_opts->config.agent_id, "Agent id (connected vehicles first, then the RSU)")->required();
  agent->add_option("--start-ns", agent_opts->config.start_ns, "CLOCK_REALTIME of frame 0 (0: in one second)");
  agent->add_option("--expected-agents", agent_opts->config.expected_agents, "Wait to discover this many agents");
  agent->add_option("--first-frame", agent_opts->config.first_frame,
                    "Start at this frame of the --start-ns schedule (a restarted agent rejoins)")->capture_default_str();
  auto clock_offset_ms = std::make_shared<double>(0.0);
  agent->add_option("--clock-offset-ms", *clock_offset_ms,
                    "Fault injection: shift this agent's clock (frame schedule and stamps)")->capture_default_str();
  agent->callback([agent_opts, clock_offset_ms, run = runners.agent] {
    Finish(agent_opts.get());
    agent_opts->config.clock_offset_ns = static_cast<int64_t>(std::llround(*clock_offset_ms * 1e6));
    Status s;
    if (run) {
      s = run(agent_opts->config);
    } else {
      std::signal(SIGTERM, OnStopSignal);
      std::signal(SIGINT, OnStopSignal);
      s = RunAgent(agent_opts->config, stdout, &g_stop);
    }
    if (!s.ok()) {
      std::fprintf(stderr, "fadelink agent: %s\n", s.ToString().c_str());
      throw CLI::RuntimeError(1);
    }
  });

  auto demo_opts = std::make_shared<SharedOptions>();
  auto demo_cfg = std::make_shared<DemoConfig>();
  demo_opts->config.scene.roadside_unit = true;
  demo_opts->config.frames = 400;
  demo_opts->config.image_frames = {150};
  demo_opts->images = "150";
  CLI::App* demo = app.add_subcommand(
      "demo", "Run the multi-process cooperative-perception demo (outputs in --output)");
  AddShared(demo, demo_opts.get());
  demo->get_option("--domain")->description("DDS domain id (0: the demo picks 1 + its pid % 200)");
  demo->add_option("--kill-agent", demo_cfg->kill_agent, "Fault injection: SIGKILL this agent ...");
  demo->add_option("--kill-at-frame", demo_cfg->kill_at_frame, "... when the run reaches this frame");
  demo->add_option("--restart-agent", demo_cfg->restart_agent, "Fault injection: SIGKILL this agent and start it again ...");
  demo->add_option("--restart-at-frame", demo_cfg->restart_at_frame, "... when the run reaches this frame");
  demo->add_option("--restart-margin", demo_cfg->restart_margin_s,
                   "Seconds from the relaunch to the frame it rejoins at")->capture_default_str();
  demo->add_option("--clock-offset-agent", demo_cfg->clock_offset_agent, "Fault injection: this agent's clock is off ...");
  demo->add_option("--clock-offset-ms", demo_cfg->clock_offset_ms, "... by this much (ms, + ahead, - behind)");
  demo->add_option("--inject-mbps", demo_cfg->inject_mbps,
                   "Fault injection: a `fadelink inject` process sends garbage BEV samples at this on-air rate");
  demo->add_option("--inject-bytes", demo_cfg->inject_bytes, "Bytes per garbage sample")->capture_default_str();
  demo->add_option("--inject-mode", demo_cfg->inject_mode, "Garbage kind: mixed, cdr or payload")->capture_default_str();
  demo->add_option("--startup", demo_cfg->startup_s, "Seconds between launch and frame 0")->capture_default_str();
  demo->add_flag_callback("--no-table", [demo_cfg] { demo_cfg->live_table = false; },
                          "Print progress lines instead of the live table");
  demo->callback([demo_opts, demo_cfg, run = runners.demo] {
    Finish(demo_opts.get());
    DemoConfig cfg = *demo_cfg;
    cfg.agent = demo_opts->config;
    if (!InjectModeFromName(cfg.inject_mode).ok())
      throw CLI::ValidationError("--inject-mode", InjectModeFromName(cfg.inject_mode).status().message());
    const Status s = run ? run(cfg) : RunDemo(cfg);
    if (!s.ok()) {
      std::fprintf(stderr, "fadelink demo: %s\n", s.ToString().c_str());
      throw CLI::RuntimeError(s.code() == StatusCode::kFailedPrecondition ? 130 : 1);
    }
  });

  auto inject_cfg = std::make_shared<InjectConfig>();
  auto inject_mode = std::make_shared<std::string>("mixed");
  auto inject_mbps = std::make_shared<double>(28.0);
  CLI::App* inject = app.add_subcommand(
      "inject", "Fault injection: publish garbage BEV samples on the agents' DDS domain at a given rate");
  inject->add_option("--domain", inject_cfg->domain_id, "DDS domain id of the agents")->required();
  inject->add_option("--mbps", *inject_mbps, "On-air rate of the garbage (Mbit/s)")->capture_default_str();
  inject->add_option("--bytes", inject_cfg->message_bytes, "Bytes per sample")->capture_default_str();
  inject->add_option("--mode", *inject_mode, "mixed, cdr (not a SparseBev) or payload (garbage codec bytes)")->capture_default_str();
  inject->add_option("--seconds", inject_cfg->seconds, "Duration")->capture_default_str();
  inject->add_option("--start-ns", inject_cfg->start_ns, "CLOCK_REALTIME to start at (0: now)");
  inject->add_option("--sender", inject_cfg->sender_id, "Sender id it claims")->capture_default_str();
  inject->add_option("--seed", inject_cfg->seed, "Seed of the garbage bytes")->capture_default_str();
  inject->callback([inject_cfg, inject_mode, inject_mbps] {
    auto mode = InjectModeFromName(*inject_mode);
    if (!mode.ok()) throw CLI::ValidationError("--mode", mode.status().message());
    InjectConfig cfg = *inject_cfg;
    cfg.mode = *mode;
    cfg.rate_bps = *inject_mbps * 1e6;
    std::signal(SIGTERM, OnStopSignal);
    std::signal(SIGINT, OnStopSignal);
    const StatusOr<InjectStats> stats = RunInject(cfg, &g_stop);
    if (!stats.ok()) {
      std::fprintf(stderr, "fadelink inject: %s\n", stats.status().ToString().c_str());
      throw CLI::RuntimeError(1);
    }
    std::printf("%s\n", InjectStatsJson(cfg, *stats).c_str());
    std::fflush(stdout);
  });
}

}  // namespace fadelink::agents
