// The agents' subcommands of the `fadelink` CLI: `agent` (one agent process) and `demo` (the
// launcher). Both share one option set (scene, sensor, codec, transport, output).
#pragma once

#include <functional>

#include <CLI/CLI.hpp>

#include "fadelink/agents/agent.h"
#include "fadelink/agents/demo.h"
#include "fadelink/core/status.h"

namespace fadelink::agents {

// What the parsed commands run. Empty: RunAgent (status lines on stdout, SIGTERM / SIGINT stop
// it) and RunDemo. Tests of the command line put recorders here.
struct AgentCommandRunners {
  std::function<Status(const AgentConfig&)> agent;
  std::function<Status(const DemoConfig&)> demo;
};

void AddAgentCommands(CLI::App& app, AgentCommandRunners runners = {});

}  // namespace fadelink::agents
