// `fadelink demo`: starts one `fadelink agent` process per agent (fork + exec of the same
// binary), shows a live table (per agent: on-air Mbit/s against its share, latency, AP so far
// fused and alone, rejected and stale messages), and when all are done (or after Ctrl-C, or a
// timeout) writes <output_dir>/report.json merging the agents' summaries with what the launcher
// saw (exit codes, signals, the faults it injected, the injector's counts). Every agent's frame
// lines are kept in <output_dir>/agent_<i>.frames.jsonl, each with the launcher's CLOCK_REALTIME
// when it read the line ("wall_ns"; the soak and the fault tests read them). It cleans up its
// children and the Fast DDS shared-memory files (/dev/shm/fastrtps_*) that no live process still
// uses, on every exit path. A child that crashes (or is killed by --kill-agent) is recorded; the
// others go on.
#pragma once

#include <string>
#include <vector>

#include "fadelink/agents/pipeline/agent.h"
#include "fadelink/core/status.h"

namespace fadelink::agents {

struct DemoConfig {
  AgentConfig agent;       // the template every agent starts from (id set per child)
  std::string binary;      // the fadelink executable; empty: /proc/self/exe
  int kill_agent = -1;     // fault injection: SIGKILL this agent ...
  int kill_at_frame = -1;  // ... once any agent reports this frame
  // Fault: SIGKILL this agent once any agent reports restart_at_frame, then start it again
  // at the first frame of the running schedule at least restart_margin_s ahead (process start
  // and DDS discovery), so it rejoins and is fused again.
  int restart_agent = -1;
  int restart_at_frame = -1;
  double restart_margin_s = 1.5;
  // Fault: this agent's clock is off by clock_offset_ms (AgentConfig::clock_offset_ns).
  int clock_offset_agent = -1;
  double clock_offset_ms = 0;
  // Fault: a `fadelink inject` process publishes garbage on the BEV topic at this on-air rate
  // (0: none) from frame 0 to the end of the run (inject.h).
  double inject_mbps = 0;
  uint32_t inject_bytes = 4000;
  std::string inject_mode = "mixed";
  double startup_s = 3.0;  // between launch and frame 0 (process start, DDS discovery)
  bool live_table = true;
};

// Runs the demo to completion. Returns kUnavailable when a child cannot be started, kIoError
// when the report cannot be written, kFailedPrecondition ("interrupted") after Ctrl-C (the
// partial report is still written).
Status RunDemo(const DemoConfig& config);

}  // namespace fadelink::agents
