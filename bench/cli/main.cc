// The `fadelink` command: codec tools, agents, the demo and the benchmark suites. The one
// program that links CLI11: every subcommand is registered here, in bench/cli/.
#include <CLI/CLI.hpp>
#include <cstdio>
#include <exception>
#include <string>

#include "agent_commands.h"
#include "bench_suites.h"
#include "codec_commands.h"
#include "dataset_commands.h"

int main(int argc, char** argv) {
  CLI::App app{
      "FadeLink: foreground-aware sparse BEV feature sharing over DDS within a V2X budget"};
  app.require_subcommand(1);
  app.set_version_flag("--version", "fadelink 0.1.0");

  fadelink::cli::AddAgentCommands(app);
  fadelink::cli::AddCodecCommands(app);
  fadelink::cli::AddDatasetCommands(app);

  CLI::App* bench = app.add_subcommand("bench", "Run a benchmark suite and print its figures");
  bench->require_subcommand(1);
  fadelink::bench::AddCoreSuite(*bench);
  fadelink::bench::AddSecuritySuite(*bench);
  fadelink::bench::AddCodecSuite(*bench);
  fadelink::bench::AddTransportSuite(*bench);
  fadelink::bench::AddModelSuite(*bench);
  fadelink::bench::AddDetectionSuite(*bench);
  fadelink::bench::AddBandwidthSuite(*bench);
  fadelink::bench::AddAllSuite(*bench);

  // Errors are one line on stderr ("fadelink: --budget: '-5' is not an integer in [...]"), and
  // nothing a command throws ends the program with an uncaught exception (an abort, exit 134).
  app.failure_message([](const CLI::App*, const CLI::Error& e) {
    return std::string("fadelink: ") + e.what() + "\n";
  });
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "fadelink: %s\n", e.what());
    return 1;
  }
  return 0;
}
