// Each benchmark suite registers itself as a subcommand of `fadelink bench`. Suites print
// human-readable figures, or one JSON object per line with --json; they never assert.
#pragma once

#include <CLI/CLI.hpp>

namespace fadelink::bench {

void AddCoreSuite(CLI::App& bench);

}  // namespace fadelink::bench
