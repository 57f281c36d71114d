// `fadelink bench all [--quick] [--out DIR]`: runs every registered suite as a child process of
// this binary (`/proc/self/exe bench <suite> --json [--quick]`), shows progress, tolerates a
// suite that is missing, fails or overruns (recorded, the run goes on but exits 1), measures the
// memory-bandwidth floor and the PyTorch peer of the codec pipeline in the same run (all_peer.cc),
// and writes results.jsonl, one CSV per suite, PNG plots (all_plots.cc) and report.md
// (all_report.cc) into the results folder. Each suite owns what its --quick means; this file only
// passes it on.
#include "all_bench.h"

#include <signal.h>
#include <unistd.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>
#include <set>
#include <string>
#include <vector>

#include "bench_suites.h"
#include "cli_options.h"
#include "timing.h"

namespace fadelink::bench {
namespace {

namespace fs = std::filesystem;
using json = AllJson;
using Clock = std::chrono::steady_clock;

// Suites run in this order (bandwidth first: it is cheap and carries the relation table); any
// other registered suite runs after them.
const std::vector<std::string> kSuiteOrder = {"bandwidth", "core",     "codec",    "model",
                                              "transport", "security", "detection"};
// What the lead's plan expects; one missing from the binary is reported as "not registered".
const std::set<std::string> kExpected = {"core",     "codec",     "model",    "transport",
                                         "security", "detection", "bandwidth"};

std::atomic<bool> g_interrupted{false};
void OnSignal(int) { g_interrupted = true; }

std::string SelfExe() {
  std::error_code ec;
  const fs::path p = fs::read_symlink("/proc/self/exe", ec);
  return ec ? std::string("/proc/self/exe") : p.string();
}

// ---------------------------------------------------------------------------------------------
// Progress display on stderr: one rewritten line on a terminal, start / end lines otherwise.

class Progress {
 public:
  explicit Progress(Clock::time_point run_start)
      : run_start_(run_start), tty_(isatty(STDERR_FILENO)) {}
  void Start(int i, int n, const std::string& name, const std::string& detail) {
    i_ = i;
    n_ = n;
    name_ = name;
    lines_ = 0;
    if (!tty_) std::fprintf(stderr, "[%d/%d] %s %s...\n", i, n, name.c_str(), detail.c_str());
  }
  void Line() { ++lines_; }
  void Tick(double suite_s) {
    if (!tty_) return;
    std::fprintf(stderr, "\r\033[K[%d/%d] %-10s %6.1f s  %4d records  (total %.1f s)", i_, n_,
                 name_.c_str(), suite_s, lines_, SecondsSince(run_start_));
  }
  void End(const std::string& verdict, double suite_s) {
    if (tty_) std::fprintf(stderr, "\r\033[K");
    std::fprintf(stderr, "[%d/%d] %-10s %-28s %6.1f s  %4d records  (total %.1f s)\n", i_, n_,
                 name_.c_str(), verdict.c_str(), suite_s, lines_, SecondsSince(run_start_));
  }

 private:
  Clock::time_point run_start_;
  bool tty_;
  int i_ = 0, n_ = 0, lines_ = 0;
  std::string name_;
};

// Remaining seconds of the quick budget, keeping `reserve_s` for what follows.
double QuickTimeout(const AllRun& run, size_t suites_left, double reserve_s) {
  const double left = run.opt.budget_s - SecondsSince(run.start) - reserve_s;
  const double share = left / static_cast<double>(std::max<size_t>(suites_left, 1));
  // A suite may use up to 1.6x its fair share: a fast suite before it leaves time over.
  return std::clamp(std::min(left, 1.6 * share), 3.0, 40.0);
}

bool Contains(const std::vector<std::string>& names, const std::string& name) {
  return std::find(names.begin(), names.end(), name) != names.end();
}

// The registered suites in kSuiteOrder, then the rest; the expected but missing ones and those
// left out by --only / --skip are recorded in run->suites.
std::vector<std::string> SuitesToRun(CLI::App& bench, AllRun* run) {
  std::vector<std::string> registered;
  for (const CLI::App* sub : bench.get_subcommands([](const CLI::App*) { return true; })) {
    if (sub->get_name() != "all") registered.push_back(sub->get_name());
  }
  std::vector<std::string> order;
  for (const std::string& s : kSuiteOrder) {
    if (Contains(registered, s)) order.push_back(s);
  }
  for (const std::string& s : registered) {
    if (!Contains(order, s)) order.push_back(s);
  }
  for (const std::string& s : kExpected) {
    if (!Contains(registered, s)) {
      run->suites.push_back({s, "not registered", "this fadelink binary has no `bench " + s + "`",
                             0, false, "", 0, 0});
    }
  }
  std::vector<std::string> todo;
  for (const std::string& s : order) {
    const bool wanted =
        (run->opt.only.empty() || Contains(run->opt.only, s)) && !Contains(run->opt.skip, s);
    if (wanted) {
      todo.push_back(s);
    } else {
      run->suites.push_back({s, "skipped", "left out by --only / --skip", 0, false, "", 0, 0});
    }
  }
  return todo;
}

// The suite's status and detail from how its process ended.
void SetVerdict(const agents::ChildRunResult& cr, const AllRun& run, const std::string& self,
                double timeout, const fs::path& log, SuiteRun* sr) {
  if (cr.spawn_failed) {
    sr->status = "failed";
    sr->detail = "could not start " + self;
  } else if (cr.interrupted) {
    sr->status = "interrupted";
    sr->detail = "Ctrl-C / SIGTERM; records so far kept";
  } else if (cr.timed_out) {
    sr->status = "timeout";
    sr->detail = "stopped after " + Num(timeout, "%.0f") + " s" +
                 (run.opt.quick && !sr->quick_flag ? " (the suite has no --quick option)" : "") +
                 "; records so far kept";
  } else if (cr.exit.exit_code == 0) {
    sr->status = "ok";
  } else {
    sr->status = "failed";
    sr->detail = cr.exit.signal ? "killed by signal " + std::to_string(cr.exit.signal)
                                : "exit code " + std::to_string(cr.exit.exit_code);
    // The suite's last stderr line usually says why.
    std::string tail = ReadText(log);
    while (!tail.empty() && (tail.back() == '\n' || tail.back() == '\r')) tail.pop_back();
    const size_t nl = tail.rfind('\n');
    tail = nl == std::string::npos ? tail : tail.substr(nl + 1);
    if (tail.size() > 160) tail = tail.substr(0, 160) + "...";
    if (!tail.empty()) sr->detail += ": " + tail;
  }
}

// One suite: its options read from its own --help, then `bench <name> --json [--quick]`.
SuiteRun RunSuite(const std::string& self, const std::string& name, int index, int count,
                  double timeout, Progress& progress, AllRun* run) {
  SuiteRun sr;
  sr.name = name;
  std::string help;
  RunAllChild(
      *run, {self, "bench", name, "--help"}, 10.0, "",
      [&](const std::string& l) { help += l + "\n"; }, nullptr);
  if (help.find("--json") == std::string::npos) {
    sr.status = "no --json";
    sr.detail = "the suite has no --json option; its figures cannot be collected";
    return sr;
  }
  sr.quick_flag = run->opt.quick && help.find("--quick") != std::string::npos;
  std::vector<std::string> argv = {self, "bench", name, "--json"};
  if (name == run->opt.testing_crash)
    argv = {"/bin/sh", "-c",
            "echo 'bench all --testing-crash: aborted on purpose' >&2; kill -ABRT $$"};
  if (sr.quick_flag) {
    argv.push_back("--quick");
    sr.quick_args = "--quick";
  }
  // The full run adds the shipped models' learned rows to the detection suite (about 8 minutes
  // more); the quick one keeps to the hand-made rows.
  const std::string models = FADELINK_SOURCE_DIR "/models";
  std::error_code ec;
  if (name == "detection" && !run->opt.quick && fs::exists(models + "/fadelead", ec)) {
    argv.push_back("--models");
    argv.push_back(models);
  }
  progress.Start(index, count, name,
                 (sr.quick_flag ? sr.quick_args : (run->opt.quick ? "(no --quick option)" : "")) +
                     " timeout " + Num(timeout, "%.0f") + " s");
  const fs::path log = run->dir / ("logs/" + name + ".stderr.log");
  std::ofstream other(run->dir / ("logs/" + name + ".stdout.txt"));
  const agents::ChildRunResult cr = RunAllChild(
      *run, argv, timeout, log.string(),
      [&](const std::string& line) {
        const json j = json::parse(line, nullptr, false);
        if (j.is_object()) {
          json r = j;
          // Records belong to the suite that printed them; a suite that uses "suite" for
          // something else (the codec suite names the dataset) keeps it as "suite_tag".
          if (r.contains("suite") && r["suite"] != name) r["suite_tag"] = r["suite"];
          r["suite"] = name;
          r["_suite_run"] = name;
          run->records.push_back(std::move(r));
          ++sr.records;
          progress.Line();
        } else if (!line.empty()) {
          other << line << "\n";
          ++sr.other_lines;
        }
      },
      [&](double s) { progress.Tick(s); });
  sr.seconds = cr.seconds;
  SetVerdict(cr, *run, self, timeout, log, &sr);
  progress.End(sr.status, sr.seconds);
  return sr;
}

void RunSuites(CLI::App& bench, AllRun* run) {
  const std::vector<std::string> todo = SuitesToRun(bench, run);
  const std::string self = SelfExe();
  Progress progress(run->start);
  // The peer, plotting and the report need about this much of the quick budget at the end.
  const double reserve_s = run->opt.no_peer ? 10.0 : 28.0;
  for (size_t i = 0; i < todo.size(); ++i) {
    if (g_interrupted) {
      SuiteRun sr;
      sr.name = todo[i];
      sr.status = "interrupted";
      run->suites.push_back(sr);
      continue;
    }
    const double timeout =
        run->opt.quick ? QuickTimeout(*run, todo.size() - i, reserve_s) : run->opt.suite_timeout_s;
    run->suites.push_back(RunSuite(self, todo[i], static_cast<int>(i + 1),
                                   static_cast<int>(todo.size()), timeout, progress, run));
  }
}

// The results folder: --out, else results/bench/<UTC time> with results/bench/latest on it.
bool MakeResultsDir(AllRun* run) {
  if (run->opt.out.empty()) {
    const fs::path root = "results/bench";
    run->dir = root / UtcStamp("%Y%m%dT%H%M%SZ");
  } else {
    run->dir = run->opt.out;
  }
  std::error_code ec;
  fs::create_directories(run->dir / "logs", ec);
  if (ec) {
    std::fprintf(stderr, "bench all: cannot create %s: %s\n", run->dir.c_str(),
                 ec.message().c_str());
    return false;
  }
  if (run->opt.out.empty()) {
    const fs::path latest = run->dir.parent_path() / "latest";
    fs::remove(latest, ec);
    fs::create_directory_symlink(run->dir.filename(), latest, ec);
  }
  return true;
}

// The run's own records: one per suite run, the peer comparison and the codec against the floor.
void AddSummaryRecords(AllRun* run, const json& floor) {
  for (const SuiteRun& s : run->suites) {
    run->records.push_back({{"suite", "all"},
                            {"kind", "suite_run"},
                            {"name", s.name},
                            {"status", s.status},
                            {"detail", s.detail},
                            {"seconds", s.seconds},
                            {"records", s.records},
                            {"quick_flag", s.quick_flag},
                            {"quick_args", s.quick_args}});
  }
  for (const json& c : PeerComparison(*run)) {
    json r = c;
    r["suite"] = "peer";
    r["kind"] = "comparison";
    run->records.push_back(std::move(r));
  }
  for (const json& c : CodecVsFloor(*run, floor)) {
    json r = c;
    r["suite"] = "all";
    r["kind"] = "codec_vs_floor";
    run->records.push_back(std::move(r));
  }
}

int RunAll(CLI::App& bench, AllOptions opt) {
  AllRun run;
  run.opt = opt;
  run.interrupted = &g_interrupted;
  if (!MakeResultsDir(&run)) return 1;
  struct sigaction sa {};
  sa.sa_handler = OnSignal;
  sigaction(SIGINT, &sa, nullptr);
  sigaction(SIGTERM, &sa, nullptr);
  std::fprintf(stderr, "bench all (%s) -> %s\n", opt.quick ? "quick" : "full", run.dir.c_str());

  std::fprintf(stderr, "[floor] memory bandwidth...\n");
  const json floor = MeasureMemoryFloor(opt.quick);
  run.records.push_back(floor);

  RunSuites(bench, &run);
  if (!opt.no_peer && !g_interrupted) RunPeer(&run);
  AddSummaryRecords(&run, floor);
  Status written = WriteResults(run);
  if (!opt.no_plots && written.ok()) RunPlots(&run);
  const double total = SecondsSince(run.start);
  if (written.ok()) written = WriteReport(run, floor, total);
  if (!written.ok()) {
    std::fprintf(stderr, "bench all: %s\n", written.ToString().c_str());
    return 1;
  }
  std::fprintf(stderr, "bench all: %.1f s; report %s\n", total, (run.dir / "report.md").c_str());
  int failed = 0;
  for (const SuiteRun& s : run.suites) {
    if (s.status != "ok")
      std::fprintf(stderr, "  %s: %s %s\n", s.name.c_str(), s.status.c_str(), s.detail.c_str());
    failed += SuiteFailed(s);
  }
  std::printf("%s\n", (run.dir / "report.md").c_str());
  if (g_interrupted) return 130;
  if (failed > 0) std::fprintf(stderr, "bench all: %d suite(s) did not pass\n", failed);
  return failed > 0 ? 1 : 0;
}

}  // namespace

bool SuiteFailed(const SuiteRun& s) {
  return s.status == "failed" || s.status == "timeout" || s.status == "not registered" ||
         s.status == "no --json" || s.status == "interrupted";
}

agents::ChildRunResult RunAllChild(const AllRun& run, const std::vector<std::string>& argv,
                                   double timeout_s, const std::string& stderr_path,
                                   const std::function<void(const std::string&)>& on_line,
                                   const std::function<void(double)>& on_tick) {
  agents::ChildOptions options;
  options.stderr_path = stderr_path;
  options.stdin_null = true;
  return agents::RunChild(argv, options, timeout_s, run.interrupted, on_line, on_tick);
}

void AddAllSuite(CLI::App& bench) {
  auto opt = std::make_shared<AllOptions>();
  CLI::App* cmd = bench.add_subcommand("all",
                                       "Run every suite, the memory floor and the PyTorch peer; "
                                       "write JSON lines, CSV, plots and report.md");
  cmd->add_flag("--quick", opt->quick,
                "Quick mode: each suite's --quick, the whole run within --budget seconds");
  cli::AddOption(cmd, "--out", opt->out,
                 "Results folder (default results/bench/<UTC time>, plus results/bench/latest)");
  cli::AddOption(cmd, "--only", opt->only, "Run only these suites")->delimiter(',');
  cli::AddOption(cmd, "--skip", opt->skip, "Leave out these suites")->delimiter(',');
  cli::AddOption(cmd, "--budget", opt->budget_s, "Quick mode: seconds for the whole run")
      ->check(CLI::PositiveNumber);
  cli::AddOption(cmd, "--suite-timeout", opt->suite_timeout_s, "Full mode: seconds per suite")
      ->check(CLI::PositiveNumber);
  cli::AddOption(cmd, "--python", opt->python, "Python with torch and matplotlib (Debian's)");
  cmd->add_flag("--no-peer", opt->no_peer, "Skip the PyTorch peer");
  cmd->add_flag("--no-plots", opt->no_plots, "Skip the plots");
  cmd->add_option("--testing-crash", opt->testing_crash, "Testing: this suite aborts")->group("");
  CLI::App* bench_ptr = &bench;
  cmd->callback([opt, bench_ptr] {
    const int rc = RunAll(*bench_ptr, *opt);
    if (rc != 0) throw CLI::RuntimeError(rc);
  });
}

}  // namespace fadelink::bench
