// The `fadelink agent` flags, defined once: the command line registers them from here
// (bench/cli/agent_commands.cc) and the demo turns an AgentConfig back into them
// (AgentArguments), so the two cannot drift apart.
//
// VisitAgentFlags and VisitAgentProcessFlags call, for every flag and in a fixed order, one of
//   visitor.Option(const FlagSpec&, T& value)      a flag with a value (int, float, string, ...)
//   visitor.Flag(const FlagSpec&, bool& value)     a flag that sets `value` to true
//   visitor.NegatedFlag(const FlagSpec&, bool& value)  a flag that sets `value` to false
// on the fields of an AgentFlagValues. Text-valued flags (policy, share, quant, grid, images,
// link rate, clock offset) are held as text there: AgentFlagValuesFor fills them from a config,
// FinishAgentFlags converts them into it.
#pragma once

#include <string>
#include <vector>

#include "fadelink/agents/pipeline/agent.h"
#include "fadelink/core/status.h"

namespace fadelink::agents {

struct FlagSpec {
  const char* name;  // "--seed"
  std::string help;
  bool show_default = true;  // the command line's --help shows the current value
  bool required = false;
};

// An AgentConfig with its text-valued flags as text.
struct AgentFlagValues {
  AgentConfig config;
  std::string policy = "fadelead";
  std::string share = "intermediate";
  std::string quant = "fp16";
  std::string grid = "opv2v";
  std::string images;
  double link_mbps = 28.0;
  double clock_offset_ms = 0.0;
  std::string ap_sort = "global";
  std::string access_category = "be";
};

// --ap-sort (model::ParseApSort reads its value); `bench detection` registers it too.
inline FlagSpec ApSortFlag() {
  return {"--ap-sort",
          "AP pooling: global (detections sorted by score, HEAL) or frame (frame order, "
          "OpenCOOD's default global_sort_detections=False)"};
}

// The text form of `config` (the grid by name: the presets are the only grids flags carry; a
// grid that is no preset keeps the default name).
AgentFlagValues AgentFlagValuesFor(const AgentConfig& config);
// Converts the text flags into values->config. kInvalidArgument naming the flag.
Status FinishAgentFlags(AgentFlagValues* values);

// The flags `agent` and `demo` share (scene, sensor, codec, transport, output).
template <typename Visitor>
void VisitAgentFlags(AgentFlagValues& v, Visitor& visitor) {
  AgentConfig& c = v.config;
  visitor.Option({"--seed", "Scene seed (every agent runs the same world)"}, c.scene.seed);
  visitor.Option({"--vehicles", "Vehicles in the scene (20..60)"}, c.scene.num_vehicles);
  visitor.Option({"--connected", "Connected vehicles (1..5)"}, c.scene.num_connected);
  // Two flags, not "--rsu,!--no-rsu": CLI11 would print "{false}" (what --no-rsu sets) as if it
  // were the default.
  visitor.Flag({"--rsu", std::string("Add a roadside unit on a pole at the corner (default: ") +
                             (c.scene.roadside_unit ? "on)" : "off)")},
               c.scene.roadside_unit);
  visitor.NegatedFlag({"--no-rsu", "No roadside unit"}, c.scene.roadside_unit);
  visitor.Flag({"--pose-noise", "Gaussian pose noise 0.2 m / 0.2 deg on sent poses"},
               c.scene.pose_noise);
  visitor.Option({"--frames", "Frames to run (10 Hz)"}, c.frames);
  visitor.Option({"--deadline-ms", "Frame deadline: later messages are stale"}, c.deadline_ms);
  visitor.Option(
      {"--stamp-tolerance-ms", "Messages stamped further ahead of this agent's clock are stale"},
      c.stamp_tolerance_ms);
  visitor.Option(
      {"--policy", "Selection policy (fadelead, topk, threshold, where2comm, dense, ...)"},
      v.policy);
  visitor.Option(
      {"--share", "What agents share: intermediate (BEV features), late (boxes) or early (points)"},
      v.share);
  visitor.Option({"--ratio", "Cap on the share of BEV cells sent"}, c.ratio);
  visitor.Option({"--quant", "fp32, fp16, bf16 or int8"}, v.quant);
  visitor.Option({"--zstd", "zstd level (0 off)"}, c.zstd_level);
  visitor.Option(
      {"--compressor",
       "Channel compressor: bev16 (default for the built-in BEV: 16 sub-cell heights), "
       "none (all C channels; default for --features), or a safetensors FILE (prefix compressor.)",
       false},
      c.compressor_path);
  visitor.Option({"--weights", "Model weights (prefixes confidence., faf., head.)", false},
                 c.weights_path);
  visitor.Option({"--model",
                  "A trained model folder (models/<variant>): backbone, selection, FCA, "
                  "compressor, fusion and head; the policy follows its variant",
                  false},
                 c.model_dir);
  visitor.Option(
      {"--features", "Stream feature maps + poses from DIR/agent_<id>/ instead of LiDAR", false},
      c.features_dir);
  visitor.Option({"--dataset",
                  "Replay a recorded scenario instead of the simulated scene: opv2v:DIR[/SCENARIO] "
                  "(OPV2V, V2XSet, a fadelink dataset export --format opv2v; docs/datasets.md)",
                  false},
                 c.dataset);
  visitor.Option({"--dataset-targets",
                  "Targets of a replayed scenario: opencood (its loader's rule) or recorded (the "
                  "live agents' targets a FadeLink export wrote)"},
                 c.dataset_targets);
  visitor.Option(
      {"--security",
       "DDS-Security on, with identities from scripts/make-security.sh DIR (off by default)",
       false},
      c.security_dir);
  visitor.Option({"--channels", "BEV channels: 64 or 256"}, c.bev.channels);
  visitor.Option({"--grid", "BEV grid: opv2v, v2xr or dair"}, v.grid);
  visitor.Option({"--domain", "DDS domain id"}, c.domain_id);
  visitor.Option({"--link-mbps", "Shared channel rate (Mbit/s)"}, v.link_mbps);
  visitor.Option(ApSortFlag(), v.ap_sort);
  visitor.Option({"--range", "Radio range (m)"}, c.range_m);
  visitor.NegatedFlag({"--no-link-model", "Deliver what DDS delivers (no DSRC model)"},
                      c.link_model);
  visitor.Option({"--access-category",
                  "EDCA access category of the BEV messages: bk, be, vi or vo (the channel "
                  "access each radio frame waits for)"},
                 v.access_category);
  visitor.NegatedFlag({"--no-channel-access",
                       "Link model without channel access (no EDCA wait, no collisions): the "
                       "PHY-only airtime, for comparison"},
                      c.channel_access);
  visitor.Option({"--gt-min-points", "LiDAR hits that make a vehicle a target"}, c.gt_min_points);
  visitor.Option({"--images", "Comma-separated frames to render as PNG"}, v.images);
  visitor.Option({"--output", "Output directory"}, c.output_dir);
}

// The flags of one agent process only (`agent`, not `demo`): which agent, and where it joins
// the demo's schedule.
template <typename Visitor>
void VisitAgentProcessFlags(AgentFlagValues& v, Visitor& visitor) {
  AgentConfig& c = v.config;
  visitor.Option({"--id", "Agent id (connected vehicles first, then the RSU)", false, true},
                 c.agent_id);
  visitor.Option({"--start-ns", "CLOCK_REALTIME of frame 0 (0: in one second)", false}, c.start_ns);
  visitor.Option({"--expected-agents", "Wait to discover this many agents", false},
                 c.expected_agents);
  visitor.Option({"--first-frame",
                  "Start at this frame of the --start-ns schedule (a restarted agent rejoins)"},
                 c.first_frame);
  visitor.Option({"--clock-offset-ms",
                  "Fault injection: shift this agent's clock (frame schedule and stamps)"},
                 v.clock_offset_ms);
}

// Command-line arguments that make `fadelink agent` run `config` (used by RunDemo): "agent",
// then every flag of VisitAgentFlags and VisitAgentProcessFlags (empty text and unset flags
// left out).
std::vector<std::string> AgentArguments(const AgentConfig& config);

}  // namespace fadelink::agents
