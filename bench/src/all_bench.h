// `fadelink bench all`, by job: all_bench.cc runs the suites as child processes, all_peer.cc
// measures the memory-bandwidth floor and the PyTorch peer of the codec pipeline, all_plots.cc
// draws the plots (bench/python/plot_report.py) and all_report.cc writes the CSV files and
// report.md. What they share: the run's options and what it collected.
#pragma once

#include <atomic>
#include <chrono>
#include <cstddef>
#include <filesystem>
#include <functional>
#include <map>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "fadelink/agents/launcher/child_process.h"

namespace fadelink::bench {

using AllJson = nlohmann::ordered_json;  // keeps each suite's field order in tables and CSV

struct AllOptions {
  bool quick = false;
  std::string out;
  std::vector<std::string> only, skip;
  double budget_s = 110;          // --quick: the whole run, suites included
  double suite_timeout_s = 1800;  // full mode: per suite
  std::string python = "/usr/bin/python3";
  bool no_peer = false, no_plots = false;
  // Testing only (hidden from --help): this suite's process aborts instead of running, so a
  // test sees that a crashed suite fails the run.
  std::string testing_crash;
};

struct SuiteRun {
  std::string name;
  std::string status;  // ok, failed, timeout, interrupted, not registered, skipped, no --json
  std::string detail;
  double seconds = 0;
  bool quick_flag = false;
  std::string quick_args;  // what quick mode passed
  size_t records = 0, other_lines = 0;
};

// A suite that failed, timed out, is missing or has no --json fails the run; one left out by
// --only / --skip, or the peer without torch, does not.
bool SuiteFailed(const SuiteRun& s);

struct AllRun {
  AllOptions opt;
  std::filesystem::path dir;
  std::chrono::steady_clock::time_point start = std::chrono::steady_clock::now();
  const std::atomic<bool>* interrupted = nullptr;  // set by SIGINT / SIGTERM
  std::vector<SuiteRun> suites;
  std::vector<AllJson> records;  // every JSON line, each with a "suite"
  std::vector<std::string> notes;
  std::vector<AllJson> by_suite(const std::string& suite) const {
    std::vector<AllJson> out;
    for (const AllJson& r : records) {
      if (r.value("suite", "") == suite) out.push_back(r);
    }
    return out;
  }
};

// all_bench.cc
// argv as a child of the run (child_process.h): stdin from /dev/null, stderr to stderr_path
// (empty: /dev/null), stopped on Ctrl-C as on a timeout.
agents::ChildRunResult RunAllChild(const AllRun& run, const std::vector<std::string>& argv,
                                   double timeout_s, const std::string& stderr_path,
                                   const std::function<void(const std::string&)>& on_line,
                                   const std::function<void(double)>& on_tick);

// all_peer.cc
// The memory-bandwidth floor on one core, as the record {"suite": "all", "kind": "memory_floor"}.
AllJson MeasureMemoryFloor(bool quick);
// FadeLink's and the PyTorch peer's timings of the same pipeline; a "peer" SuiteRun.
void RunPeer(AllRun* run);
// FadeLink's and PyTorch's figures joined per shape and ratio; speed-up > 1: FadeLink is faster.
std::vector<AllJson> PeerComparison(const AllRun& run);
// Codec throughput as GB/s of memory touched against the floor measured in this run.
std::vector<AllJson> CodecVsFloor(const AllRun& run, const AllJson& floor);

// all_plots.cc
// bench/python: FADELINK_BENCH_PYTHON_DIR, else the installed copy, else the source tree.
std::string PythonDir();
void RunPlots(AllRun* run);
// The plots the script drew, by id, from plots.json.
std::map<std::string, AllJson> PlotIndex(const std::filesystem::path& dir);
// The plot's image and note, or why it is missing.
void Plot(std::ostringstream& md, const std::map<std::string, AllJson>& plots,
          const std::string& id, const std::string& missing);

// all_report.cc
std::string UtcStamp(const char* format);
std::string Num(double v, const char* format = "%.1f");
std::string ReadText(const std::filesystem::path& path);
// results.jsonl and one CSV per suite; then report.md. Each file is written atomically
// (fadelink/core/file_io.h); kIoError naming the file.
Status WriteResults(const AllRun& run);
Status WriteReport(const AllRun& run, const AllJson& floor, double total_s);

}  // namespace fadelink::bench
