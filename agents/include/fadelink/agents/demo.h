// `fadelink demo`: starts one `fadelink agent` process per agent (fork + exec of the same
// binary), shows a live table (per agent: on-air Mbit/s against its share, latency, AP so far
// fused and alone, rejected and stale messages), and when all are done (or after Ctrl-C, or a
// timeout) writes <output_dir>/report.json merging the agents' summaries with what the launcher
// saw (exit codes, signals, the fault it injected). It cleans up its children and the Fast DDS
// shared-memory files (/dev/shm/fastrtps_*) that no live process still uses, on every exit
// path. A child that crashes (or is killed by --kill-agent) is recorded; the others go on.
#pragma once

#include <string>
#include <vector>

#include "fadelink/agents/agent.h"
#include "fadelink/core/status.h"

namespace fadelink::agents {

struct DemoConfig {
  AgentConfig agent;          // the template every agent starts from (id set per child)
  std::string binary;         // the fadelink executable; empty: /proc/self/exe
  int kill_agent = -1;        // fault injection: SIGKILL this agent ...
  int kill_at_frame = -1;     // ... once any agent reports this frame
  double startup_s = 3.0;     // between launch and frame 0 (process start, DDS discovery)
  bool live_table = true;
};

// Runs the demo to completion. Returns kUnavailable when a child cannot be started, kIoError
// when the report cannot be written, kFailedPrecondition ("interrupted") after Ctrl-C (the
// partial report is still written).
Status RunDemo(const DemoConfig& config);

// Command-line arguments that make `fadelink agent` run `config` (used by RunDemo; exposed for
// tests).
std::vector<std::string> AgentArguments(const AgentConfig& config);

}  // namespace fadelink::agents
