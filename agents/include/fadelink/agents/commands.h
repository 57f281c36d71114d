// The agents' subcommands of the `fadelink` CLI: `agent` (one agent process) and `demo` (the
// launcher). Both share one option set (scene, sensor, codec, transport, output).
#pragma once

#include <CLI/CLI.hpp>

namespace fadelink::agents {

void AddAgentCommands(CLI::App& app);

}  // namespace fadelink::agents
