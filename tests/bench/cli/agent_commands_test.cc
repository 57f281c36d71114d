#include "agent_commands.h"

#include <catch2/catch.hpp>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "fadelink/agents/launcher/agent_flags.h"

namespace fadelink::agents {
namespace {

// Parses `args` with the real `agent` / `demo` commands and returns what they would run.
struct Parsed {
  std::optional<AgentConfig> agent;
  std::optional<DemoConfig> demo;
};

Parsed Parse(std::vector<std::string> args) {
  Parsed out;
  CLI::App app("fadelink");
  app.require_subcommand(1);
  cli::AgentCommandRunners runners;
  runners.agent = [&out](const AgentConfig& c) {
    out.agent = c;
    return OkStatus();
  };
  runners.demo = [&out](const DemoConfig& c) {
    out.demo = c;
    return OkStatus();
  };
  cli::AddAgentCommands(app, runners);
  std::reverse(args.begin(), args.end());  // CLI11 takes the arguments last-first
  app.parse(args);
  return out;
}

std::string Help(const std::string& command) {
  CLI::App app("fadelink");
  cli::AddAgentCommands(app);
  return app.get_subcommand(command)->help();
}

// Everything a parsed command would run with, as text (the agent's own argument list plus the
// launcher's fields), so two parses compare equal exactly when they configure the same run.
std::string Fingerprint(const Parsed& p) {
  std::string s;
  const AgentConfig& a = p.agent ? *p.agent : p.demo->agent;
  for (const std::string& arg : AgentArguments(a)) s += arg + " ";
  s += std::to_string(a.clock_offset_ns) + " ";
  if (p.demo) {
    const DemoConfig& d = *p.demo;
    s += std::to_string(d.kill_agent) + " " + std::to_string(d.kill_at_frame) + " " +
         std::to_string(d.restart_agent) + " " + std::to_string(d.restart_at_frame) + " " +
         std::to_string(d.restart_margin_s) + " " + std::to_string(d.clock_offset_agent) + " " +
         std::to_string(d.clock_offset_ms) + " " + std::to_string(d.inject_mbps) + " " +
         std::to_string(d.inject_bytes) + " " + d.inject_mode + " " + std::to_string(d.startup_s) +
         " " + std::to_string(d.live_table);
  }
  return s;
}

TEST_CASE("demo defaults: 4 connected vehicles + RSU, 40 vehicles, 400 frames, image of frame 150",
          "[agents][commands]") {
  const Parsed p = Parse({"demo"});
  REQUIRE(p.demo);
  const AgentConfig& a = p.demo->agent;
  CHECK(a.scene.num_connected == 4);
  CHECK(a.scene.roadside_unit);
  CHECK(a.scene.num_vehicles == 40);
  CHECK(a.frames == 400);
  CHECK(a.image_frames == std::vector<int>{150});
  CHECK(p.demo->live_table);
  CHECK(!Parse({"demo", "--no-rsu"}).demo->agent.scene.roadside_unit);
  CHECK(!Parse({"demo", "--no-table"}).demo->live_table);
  CHECK(Parse({"demo", "--images", ""}).demo->agent.image_frames.empty());
  const Parsed agent = Parse({"agent", "--id", "2"});
  REQUIRE(agent.agent);
  CHECK(agent.agent->agent_id == 2);
  CHECK(!agent.agent->scene.roadside_unit);
  CHECK(agent.agent->image_frames.empty());
  CHECK(Parse({"agent", "--id", "0", "--rsu"}).agent->scene.roadside_unit);
  CHECK(Parse({"agent", "--id", "0", "--clock-offset-ms", "-2.5"}).agent->clock_offset_ns ==
        -2'500'000);
  // OpenCOOD's frame-order AP on both commands; HEAL's global sort by default.
  CHECK(a.ap_sort == model::ApSort::kGlobal);
  CHECK(Parse({"agent", "--id", "0", "--ap-sort", "frame"}).agent->ap_sort ==
        model::ApSort::kFrame);
  CHECK(Parse({"demo", "--ap-sort", "frame"}).demo->agent.ap_sort == model::ApSort::kFrame);
}

TEST_CASE("--help shows the defaults the commands really use", "[agents][commands]") {
  const std::string demo = Help("demo"), agent = Help("agent");
  INFO(demo);
  CHECK(demo.find("{false}") == std::string::npos);
  CHECK(demo.find("--images TEXT=150") != std::string::npos);
  CHECK(demo.find("--frames INT=400") != std::string::npos);
  CHECK(demo.find("--vehicles INT=40") != std::string::npos);
  CHECK(demo.find("--connected INT=4") != std::string::npos);
  CHECK(demo.find("corner (default: on)") != std::string::npos);
  CHECK(agent.find("corner (default: off)") != std::string::npos);
  CHECK(agent.find("{false}") == std::string::npos);

  // Every option that shows a default: giving that value explicitly changes nothing.
  for (const std::string command : {"demo", "agent"}) {
    CLI::App app("fadelink");
    cli::AddAgentCommands(app);
    const std::vector<std::string> base = command == "agent"
                                              ? std::vector<std::string>{"agent", "--id", "1"}
                                              : std::vector<std::string>{"demo"};
    const std::string expected = Fingerprint(Parse(base));
    int checked = 0;
    for (const CLI::Option* opt : app.get_subcommand(command)->get_options()) {
      const std::string shown = opt->get_default_str();
      if (shown.empty() || opt->get_lnames().empty() || opt->get_expected_min() == 0) continue;
      std::vector<std::string> args = base;
      args.push_back("--" + opt->get_lnames().front());
      args.push_back(shown);
      INFO(command << " --" << opt->get_lnames().front() << " " << shown);
      CHECK(Fingerprint(Parse(args)) == expected);
      ++checked;
    }
    CHECK(checked >= 20);
  }
}

}  // namespace
}  // namespace fadelink::agents
