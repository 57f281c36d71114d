#include "agent_commands.h"

#include <cmath>
#include <csignal>
#include <cstdio>
#include <functional>
#include <memory>
#include <string>

#include "cli_options.h"
#include "fadelink/agents/launcher/agent_flags.h"
#include "fadelink/agents/launcher/inject.h"

namespace fadelink::cli {

using namespace fadelink::agents;  // the flags, configs and runners of the agents
namespace {

std::atomic<bool> g_stop{false};
extern "C" void OnStopSignal(int) { g_stop.store(true); }

// Registers the flags of agents/launcher/agent_flags.h with CLI11.
struct CliFlagRegistrar {
  CLI::App* cmd;
  template <typename T>
  void Option(const FlagSpec& spec, T& value) {
    CLI::Option* o = AddOption(cmd, spec.name, value, spec.help);
    if (spec.show_default) o->capture_default_str();
    if (spec.required) o->required();
  }
  void Flag(const FlagSpec& spec, bool& value) { cmd->add_flag(spec.name, value, spec.help); }
  void NegatedFlag(const FlagSpec& spec, bool& value) {
    cmd->add_flag_callback(
        spec.name, [&value] { value = false; }, spec.help);
  }
};

// Converts the text flags; throws CLI::ValidationError with the message.
void Finish(AgentFlagValues* v) {
  const Status s = FinishAgentFlags(v);
  if (!s.ok()) throw CLI::ValidationError(s.message());
}

// `agent`: one agent process, its flags from agent_flags.h.
void AddAgentCommand(CLI::App& app, std::function<Status(const AgentConfig&)> run) {
  auto agent_opts = std::make_shared<AgentFlagValues>();
  CLI::App* agent =
      app.add_subcommand("agent", "Run one simulated agent (normally started by `demo`)");
  CliFlagRegistrar agent_flags{agent};
  VisitAgentFlags(*agent_opts, agent_flags);
  VisitAgentProcessFlags(*agent_opts, agent_flags);
  agent->callback([agent_opts, run = std::move(run)] {
    Finish(agent_opts.get());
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
}

// `demo`: the launcher, the agents' shared flags plus its fault injection.
void AddDemoCommand(CLI::App& app, std::function<Status(const DemoConfig&)> run) {
  auto demo_opts = std::make_shared<AgentFlagValues>();
  auto demo_cfg = std::make_shared<DemoConfig>();
  demo_opts->config.scene.roadside_unit = true;
  demo_opts->config.frames = 400;
  demo_opts->config.image_frames = {150};
  demo_opts->images = "150";
  CLI::App* demo = app.add_subcommand(
      "demo", "Run the multi-process cooperative-perception demo (outputs in --output)");
  CliFlagRegistrar demo_flags{demo};
  VisitAgentFlags(*demo_opts, demo_flags);
  demo->get_option("--domain")->description("DDS domain id (0: the demo picks 1 + its pid % 200)");
  AddOption(demo, "--kill-agent", demo_cfg->kill_agent, "Fault injection: SIGKILL this agent ...");
  AddOption(demo, "--kill-at-frame", demo_cfg->kill_at_frame,
            "... when the run reaches this frame");
  AddOption(demo, "--restart-agent", demo_cfg->restart_agent,
            "Fault injection: SIGKILL this agent and start it again ...");
  AddOption(demo, "--restart-at-frame", demo_cfg->restart_at_frame,
            "... when the run reaches this frame");
  AddOption(demo, "--restart-margin", demo_cfg->restart_margin_s,
            "Seconds from the relaunch to the frame it rejoins at")
      ->capture_default_str();
  AddOption(demo, "--clock-offset-agent", demo_cfg->clock_offset_agent,
            "Fault injection: this agent's clock is off ...");
  AddOption(demo, "--clock-offset-ms", demo_cfg->clock_offset_ms,
            "... by this much (ms, + ahead, - behind)");
  AddOption(
      demo, "--inject-mbps", demo_cfg->inject_mbps,
      "Fault injection: a `fadelink inject` process sends garbage BEV samples at this on-air rate");
  AddOption(demo, "--inject-bytes", demo_cfg->inject_bytes, "Bytes per garbage sample")
      ->capture_default_str();
  AddOption(demo, "--inject-mode", demo_cfg->inject_mode, "Garbage kind: mixed, cdr or payload")
      ->capture_default_str();
  AddOption(demo, "--startup", demo_cfg->startup_s, "Seconds between launch and frame 0")
      ->capture_default_str();
  demo->add_flag_callback(
      "--no-table", [demo_cfg] { demo_cfg->live_table = false; },
      "Print progress lines instead of the live table");
  demo->callback([demo_opts, demo_cfg, run = std::move(run)] {
    Finish(demo_opts.get());
    DemoConfig cfg = *demo_cfg;
    cfg.agent = demo_opts->config;
    if (!InjectModeFromName(cfg.inject_mode).ok())
      throw CLI::ValidationError("--inject-mode",
                                 InjectModeFromName(cfg.inject_mode).status().message());
    const Status s = run ? run(cfg) : RunDemo(cfg);
    if (!s.ok()) {
      std::fprintf(stderr, "fadelink demo: %s\n", s.ToString().c_str());
      throw CLI::RuntimeError(s.code() == StatusCode::kFailedPrecondition ? 130 : 1);
    }
  });
}

// `inject`: garbage on the agents' DDS domain.
void AddInjectCommand(CLI::App& app) {
  auto inject_cfg = std::make_shared<InjectConfig>();
  auto inject_mode = std::make_shared<std::string>("mixed");
  auto inject_mbps = std::make_shared<double>(28.0);
  CLI::App* inject = app.add_subcommand(
      "inject",
      "Fault injection: publish garbage BEV samples on the agents' DDS domain at a given rate");
  AddOption(inject, "--domain", inject_cfg->domain_id, "DDS domain id of the agents")->required();
  AddOption(inject, "--mbps", *inject_mbps, "On-air rate of the garbage (Mbit/s)")
      ->capture_default_str();
  AddOption(inject, "--bytes", inject_cfg->message_bytes, "Bytes per sample")
      ->capture_default_str();
  AddOption(inject, "--mode", *inject_mode,
            "mixed, cdr (not a SparseBev) or payload (garbage codec bytes)")
      ->capture_default_str();
  AddOption(inject, "--seconds", inject_cfg->seconds, "Duration")->capture_default_str();
  AddOption(inject, "--start-ns", inject_cfg->start_ns, "CLOCK_REALTIME to start at (0: now)");
  AddOption(inject, "--sender", inject_cfg->sender_id, "Sender id it claims")
      ->capture_default_str();
  AddOption(inject, "--seed", inject_cfg->seed, "Seed of the garbage bytes")->capture_default_str();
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

}  // namespace

void AddAgentCommands(CLI::App& app, AgentCommandRunners runners) {
  AddAgentCommand(app, std::move(runners.agent));
  AddDemoCommand(app, std::move(runners.demo));
  AddInjectCommand(app);
}

}  // namespace fadelink::cli
