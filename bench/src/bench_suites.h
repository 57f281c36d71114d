// Each benchmark suite registers itself as a subcommand of `fadelink bench`. Suites print
// human-readable figures, or one JSON object per line with --json; they never assert.
#pragma once

#include <CLI/CLI.hpp>

namespace fadelink::bench {

void AddCoreSuite(CLI::App& bench);
// `bench security`: DDS-Security bytes per message and latency, plain vs secured
// (security_bench.cc).
void AddSecuritySuite(CLI::App& bench);
// `bench codec`: sizes and timings of every policy, ratio and quantisation (codec_bench.cc).
void AddCodecSuite(CLI::App& bench);
// `bench transport`: latency vs a bare Fast DDS writer, end to end, budget accuracy, capacity
// (transport_bench.cc).
void AddTransportSuite(CLI::App& bench);
// `bench model`: FAF (sparse, dense) and FCA at the OPV2V shape against PyTorch (model_bench.cc).
void AddModelSuite(CLI::App& bench);
// `bench bandwidth`: bytes per frame per method and the paper's relation (bandwidth_bench.cc).
void AddBandwidthSuite(CLI::App& bench);
// `bench detection`: AP and bytes per frame per method through agent processes
// (detection_bench.cc).
void AddDetectionSuite(CLI::App& bench);
// `bench all`: every registered suite as a child process, then report.md (all_bench.cc).
void AddAllSuite(CLI::App& bench);

}  // namespace fadelink::bench
