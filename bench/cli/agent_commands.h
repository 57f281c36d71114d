// The agents' subcommands of the `fadelink` CLI: `agent` (one agent process), `demo` (the
// launcher) and `inject` (fault injection). `agent` and `demo` share one flag set, defined in
// agents/launcher/agent_flags.h.
#pragma once

#include <CLI/CLI.hpp>
#include <functional>

#include "fadelink/agents/launcher/demo.h"
#include "fadelink/agents/pipeline/agent.h"
#include "fadelink/core/status.h"

namespace fadelink::cli {

// What the parsed commands run. Empty: RunAgent (status lines on stdout, SIGTERM / SIGINT stop
// it) and RunDemo. Tests of the command line put recorders here.
struct AgentCommandRunners {
  std::function<Status(const agents::AgentConfig&)> agent;
  std::function<Status(const agents::DemoConfig&)> demo;
};

void AddAgentCommands(CLI::App& app, AgentCommandRunners runners = {});

}  // namespace fadelink::cli
