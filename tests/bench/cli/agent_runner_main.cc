// The agents' CLI alone (`agent`, `demo`, `inject`), so the multi-process tests need not build the
// whole fadelink binary.
#include <CLI/CLI.hpp>

#include "agent_commands.h"

int main(int argc, char** argv) {
  CLI::App app{"fadelink agents test runner"};
  app.require_subcommand(1);
  fadelink::cli::AddAgentCommands(app);
  CLI11_PARSE(app, argc, argv);
  return 0;
}
