#include "fadelink/agents/launcher/agent_flags.h"

#include <cmath>
#include <cstdio>
#include <limits>
#include <sstream>
#include <type_traits>

#include "fadelink/codec/codec.h"

namespace fadelink::agents {
namespace {

// Appends each flag as the command line would spell it.
struct ArgvWriter {
  std::vector<std::string>* argv;
  template <typename T>
  void Option(const FlagSpec& spec, const T& value) {
    if constexpr (std::is_same_v<T, std::string>) {
      if (value.empty()) return;
      argv->insert(argv->end(), {spec.name, value});
    } else if constexpr (std::is_floating_point_v<T>) {
      // max_digits10, so the agent parses back the very value (std::to_string keeps 6 decimals).
      char text[40];
      std::snprintf(text, sizeof(text), "%.*g", std::numeric_limits<T>::max_digits10,
                    static_cast<double>(value));
      argv->insert(argv->end(), {spec.name, text});
    } else {
      argv->insert(argv->end(), {spec.name, std::to_string(value)});
    }
  }
  void Flag(const FlagSpec& spec, bool value) {
    if (value) argv->push_back(spec.name);
  }
  void NegatedFlag(const FlagSpec& spec, bool value) {
    if (!value) argv->push_back(spec.name);
  }
};

}  // namespace

AgentFlagValues AgentFlagValuesFor(const AgentConfig& config) {
  AgentFlagValues v;
  v.config = config;
  v.policy = std::string(codec::PolicyName(config.policy));
  v.share = std::string(ShareModeName(config.share));
  v.quant = std::string(codec::QuantName(config.quant));
  for (const char* name : {"opv2v", "v2xr", "dair"})
    if (config.bev.grid == core::BevGrid::FromName(name).value()) v.grid = name;
  v.images.clear();
  for (int f : config.image_frames) {
    if (!v.images.empty()) v.images += ',';
    v.images += std::to_string(f);
  }
  v.link_mbps = config.rate_bps / 1e6;
  v.clock_offset_ms = config.clock_offset_ns / 1e6;
  v.ap_sort = model::ApSortName(config.ap_sort);
  v.access_category = std::string(transport::AccessCategoryName(config.access_category));
  return v;
}

Status FinishAgentFlags(AgentFlagValues* v) {
  AgentConfig& c = v->config;
  auto policy = codec::PolicyFromName(v->policy);
  if (!policy.ok()) return policy.status().WithContext("--policy");
  c.policy = *policy;
  auto share = ShareModeFromName(v->share);
  if (!share.ok()) return share.status().WithContext("--share");
  c.share = *share;
  auto quant = codec::QuantFromName(v->quant);
  if (!quant.ok()) return quant.status().WithContext("--quant");
  c.quant = *quant;
  auto grid = core::BevGrid::FromName(v->grid);
  if (!grid.ok()) return grid.status().WithContext("--grid");
  c.bev.grid = *grid;
  auto ap_sort = model::ParseApSort(v->ap_sort);
  if (!ap_sort.ok()) return ap_sort.status().WithContext("--ap-sort");
  c.ap_sort = *ap_sort;
  auto access_category = transport::AccessCategoryFromName(v->access_category);
  if (!access_category.ok()) return access_category.status().WithContext("--access-category");
  c.access_category = *access_category;
  c.rate_bps = v->link_mbps * 1e6;
  c.clock_offset_ns = static_cast<int64_t>(std::llround(v->clock_offset_ms * 1e6));
  c.image_frames.clear();
  std::stringstream ss(v->images);
  for (std::string item; std::getline(ss, item, ',');) {
    if (item.empty()) continue;
    try {
      c.image_frames.push_back(std::stoi(item));
    } catch (const std::exception&) {
      return Status(StatusCode::kInvalidArgument, "--images: not a frame number: " + item);
    }
  }
  return OkStatus();
}

std::vector<std::string> AgentArguments(const AgentConfig& config) {
  AgentFlagValues v = AgentFlagValuesFor(config);
  std::vector<std::string> argv = {"agent"};
  ArgvWriter writer{&argv};
  VisitAgentFlags(v, writer);
  VisitAgentProcessFlags(v, writer);
  return argv;
}

}  // namespace fadelink::agents
