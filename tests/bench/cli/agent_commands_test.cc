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

// The demo starts each agent with AgentArguments(config): what that prints, parsed by the real
// `agent` command, is the same config, field by field. Values off the defaults and off round
// numbers, so a dropped flag or digits lost in printing show.
TEST_CASE("AgentArguments parse back into the config they were made from", "[agents][commands]") {
  AgentConfig c;
  c.agent_id = 3;
  c.scene.seed = 987654321987ull;
  c.scene.num_vehicles = 37;
  c.scene.num_connected = 5;
  c.scene.roadside_unit = true;
  c.scene.pose_noise = true;
  c.bev.grid = core::BevGrid::FromName("dair").value();
  c.bev.channels = 256;
  c.frames = 123;
  c.start_ns = 1'760'000'000'123'456'789;
  c.first_frame = 17;
  c.deadline_ms = 73.123456789;
  c.clock_offset_ns = -1'234'567;
  c.stamp_tolerance_ms = 12.3456789;
  c.share = ShareMode::kLate;
  c.policy = codec::Policy::kWhere2comm;
  c.ratio = 0.0123457f;
  c.quant = codec::Quant::kInt8;
  c.zstd_level = 7;
  c.compressor_path = "/tmp/compressor with space.safetensors";
  c.weights_path = "/tmp/weights.safetensors";
  c.model_dir = "models/fadelead";
  c.features_dir = "/tmp/features";
  c.dataset = "opv2v:/data/opv2v/test";
  c.dataset_targets = "recorded";
  c.domain_id = 42;
  c.security_dir = "/tmp/pki";
  c.rate_bps = 27.123456789e6;
  c.range_m = 65.4321987;
  c.link_model = false;
  c.channel_access = false;
  c.access_category = transport::AccessCategory::kVideo;
  c.gt_min_points = 9;
  c.ap_sort = model::ApSort::kFrame;
  c.image_frames = {3, 150, 122};
  c.output_dir = "/tmp/out dir";
  c.expected_agents = 6;

  std::vector<std::string> args = AgentArguments(c);
  std::string printed;
  for (const std::string& a : args) printed += a + " ";
  INFO(printed);
  const Parsed p = Parse(args);
  REQUIRE(p.agent);
  const AgentConfig& r = *p.agent;
  CHECK(r.agent_id == c.agent_id);
  CHECK(r.scene.seed == c.scene.seed);
  CHECK(r.scene.num_vehicles == c.scene.num_vehicles);
  CHECK(r.scene.num_connected == c.scene.num_connected);
  CHECK(r.scene.roadside_unit == c.scene.roadside_unit);
  CHECK(r.scene.pose_noise == c.scene.pose_noise);
  CHECK(r.bev.grid == c.bev.grid);
  CHECK(r.bev.channels == c.bev.channels);
  CHECK(r.frames == c.frames);
  CHECK(r.start_ns == c.start_ns);
  CHECK(r.first_frame == c.first_frame);
  CHECK(r.deadline_ms == c.deadline_ms);
  CHECK(r.clock_offset_ns == c.clock_offset_ns);
  CHECK(r.stamp_tolerance_ms == c.stamp_tolerance_ms);
  CHECK(r.share == c.share);
  CHECK(r.policy == c.policy);
  CHECK(r.ratio == c.ratio);
  CHECK(r.quant == c.quant);
  CHECK(r.zstd_level == c.zstd_level);
  CHECK(r.compressor_path == c.compressor_path);
  CHECK(r.weights_path == c.weights_path);
  CHECK(r.model_dir == c.model_dir);
  CHECK(r.features_dir == c.features_dir);
  CHECK(r.dataset == c.dataset);
  CHECK(r.dataset_targets == c.dataset_targets);
  CHECK(r.domain_id == c.domain_id);
  CHECK(r.security_dir == c.security_dir);
  CHECK(r.rate_bps == c.rate_bps);
  CHECK(r.range_m == c.range_m);
  CHECK(r.link_model == c.link_model);
  CHECK(r.channel_access == c.channel_access);
  CHECK(r.access_category == c.access_category);
  CHECK(r.gt_min_points == c.gt_min_points);
  CHECK(r.ap_sort == c.ap_sort);
  CHECK(r.image_frames == c.image_frames);
  CHECK(r.output_dir == c.output_dir);
  CHECK(r.expected_agents == c.expected_agents);
  // The flags' defaults print back too: a default config is the parsed default config.
  AgentConfig d;
  d.agent_id = 1;
  const Parsed dp = Parse(AgentArguments(d));
  REQUIRE(dp.agent);
  CHECK(dp.agent->deadline_ms == d.deadline_ms);
  CHECK(dp.agent->ratio == d.ratio);
  CHECK(dp.agent->rate_bps == d.rate_bps);
  CHECK(dp.agent->scene.roadside_unit == d.scene.roadside_unit);
  CHECK(dp.agent->image_frames.empty());
}

}  // namespace
}  // namespace fadelink::agents
