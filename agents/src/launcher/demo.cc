// The demo launcher: its child processes (child_process.h), the live table, the faults
// it injects and the report. Over 600 lines because one run's steps (DemoRun) share the children
// and what the launcher saw of them.
#include "fadelink/agents/launcher/demo.h"

#include <poll.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <cstring>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include "fadelink/agents/dataset/opv2v_source.h"
#include "fadelink/agents/launcher/agent_flags.h"
#include "fadelink/agents/launcher/child_process.h"
#include "fadelink/core/file_io.h"

namespace fadelink::agents {
namespace {

using Json = nlohmann::json;
namespace fs = std::filesystem;

std::atomic<bool> g_interrupted{false};
extern "C" void OnInterrupt(int) { g_interrupted.store(true); }

int64_t RealtimeNs() {
  timespec ts;
  clock_gettime(CLOCK_REALTIME, &ts);
  return int64_t{ts.tv_sec} * 1'000'000'000 + ts.tv_nsec;
}

struct Child {
  int id = 0;
  std::string kind;
  pid_t pid = -1;
  int fd = -1;  // read end of its stdout
  std::string buffer;
  bool running = false;
  int exit_code = 0, signal = 0;
  bool killed_by_us = false;
  int last_frame = -1;
  int restarts = 0, first_frame = 0;  // of the current incarnation
  double cpu_s = 0;                   // user + system CPU of all its lives (wait4), every thread
  long max_rss_kb = 0;                // peak resident set of its lives
  Json last;                          // latest frame line
  Json summary;                       // its summary line
  std::ofstream frames_log;           // every frame line, across incarnations
};

// `binary args` (child_process.h), stderr into `log` (appended when `append`: a restarted agent
// keeps its first life's log); Ctrl-C reaches the launcher, which stops the children.
Status Launch(const std::string& binary, const std::vector<std::string>& args,
              const std::string& log, bool append, pid_t* pid, int* fd) {
  std::vector<std::string> argv = {binary};
  argv.insert(argv.end(), args.begin(), args.end());
  ChildOptions options;
  options.stderr_path = log;
  options.append_stderr = append;
  options.ignore_sigint = true;
  ChildHandle child;
  const Status started = StartChild(argv, options, &child);
  if (!started.ok()) return Status(started.code(), "demo: " + started.message());
  *pid = child.pid;
  *fd = child.stdout_fd;
  return OkStatus();
}

// Fast DDS shared-memory files that no live process has open or mapped and that appeared
// since `since` (so another user's running session is never touched).
int CleanSharedMemory(fs::file_time_type since) {
  std::set<std::string> in_use;
  std::error_code ec;
  for (const auto& proc : fs::directory_iterator("/proc", ec)) {
    const std::string pid = proc.path().filename();
    if (pid.empty() || !std::isdigit(static_cast<unsigned char>(pid[0]))) continue;
    std::error_code ec2;
    for (const auto& fd : fs::directory_iterator(proc.path() / "fd", ec2)) {
      std::error_code ec3;
      const fs::path target = fs::read_symlink(fd.path(), ec3);
      if (!ec3) in_use.insert(target.string());
    }
    std::ifstream maps(proc.path() / "maps");
    for (std::string line; std::getline(maps, line);) {
      const size_t at = line.find("/dev/shm/");
      if (at != std::string::npos) in_use.insert(line.substr(at));
    }
  }
  int removed = 0;
  for (const auto& entry : fs::directory_iterator("/dev/shm", ec)) {
    const std::string name = entry.path().filename();
    if (name.rfind("fastrtps_", 0) != 0 && name.rfind("sem.fastrtps_", 0) != 0) continue;
    std::error_code ec2;
    if (fs::last_write_time(entry.path(), ec2) < since || ec2) continue;
    if (in_use.count(entry.path().string())) continue;
    if (fs::remove(entry.path(), ec2)) ++removed;
  }
  return removed;
}

std::string Fixed(const Json& j, const char* key, int digits) {
  if (!j.contains(key) || !j[key].is_number()) return "-";
  char buf[32];
  std::snprintf(buf, sizeof(buf), "%.*f", digits, j[key].get<double>());
  return buf;
}

void PrintTable(const std::vector<Child>& children, int frames, bool tty, double elapsed_s) {
  if (tty) std::printf("\x1b[H\x1b[2J");
  std::printf("fadelink demo  %.1f s  (frames %d at 10 Hz)\n", elapsed_s, frames);
  std::printf("%-5s %-7s %6s %8s %8s %8s %9s %9s %6s %8s %6s %s\n", "agent", "kind", "frame",
              "Mbit/s", "share", "lat p50", "AP50 fus", "AP50 alo", "fused", "rejected", "stale",
              "state");
  for (const Child& c : children) {
    const Json& l = c.last;
    std::string state = c.running ? "running"
                                  : (c.signal ? "killed sig " + std::to_string(c.signal)
                                              : "exit " + std::to_string(c.exit_code));
    std::printf(
        "%-5d %-7s %6d %8s %8s %8s %9s %9s %6s %8s %6s %s\n", c.id, c.kind.c_str(), c.last_frame,
        Fixed(l, "sent_mbps", 2).c_str(), Fixed(l, "share_mbps", 2).c_str(),
        Fixed(l, "latency_p50_ms", 1).c_str(), Fixed(l, "ap50", 3).c_str(),
        Fixed(l, "ap50_alone", 3).c_str(),
        l.contains("fused") ? std::to_string(l["fused"].get<int>()).c_str() : "-",
        l.contains("rejected") ? std::to_string(l["rejected"].get<uint64_t>()).c_str() : "-",
        l.contains("stale") ? std::to_string(l["stale"].get<uint64_t>()).c_str() : "-",
        state.c_str());
  }
  std::fflush(stdout);
}

void ReadLines(Child* c) {
  ReadChildLines(c->fd, &c->buffer, [c](const std::string& line) {
    Json j = Json::parse(line, nullptr, false);
    if (j.is_discarded() || !j.is_object()) return;
    if (j.value("type", "") == "frame") {
      // With the launcher's clock when it read the line: the soak tells lag between agents by it.
      if (c->frames_log)
        c->frames_log << "{\"wall_ns\":" << RealtimeNs() << "," << line.substr(1) << "\n";
      // Keep the last AP figures: they are only on every tenth line.
      for (const char* key : {"ap50", "ap50_alone"})
        if (!j.contains(key) && c->last.contains(key)) j[key] = c->last[key];
      c->last = j;
      c->last_frame = j.value("frame", c->last_frame);
    } else if (j.value("type", "") == "summary") {
      c->summary = j;
    }
  });
}

// The garbage sender, from frame 0 to the end of the run.
struct Injector {
  pid_t pid = -1;
  int fd = -1;
  std::string buffer;
  bool running = false;
  int exit_code = 0, signal = 0;
  Json summary;
};

// One run of the demo: RunDemo's steps, sharing the children and what the launcher saw.
class DemoRun {
 public:
  explicit DemoRun(const DemoConfig& config) : config_(config), base_(config.agent) {}

  // The agents' common configuration, the output directory, the binary and the schedule.
  Status Prepare();
  // Starts every agent and the injector (stops at the first launch error).
  void LaunchAll();
  // Polls the children until all are done, Ctrl-C or the time limit; injects the faults.
  void Supervise();
  // SIGTERM whoever is left, SIGKILL after 3 s; restores the signal handlers, cleans /dev/shm.
  void StopAll();
  // <output_dir>/report.json and its summary line; the run's status.
  Status WriteReport();

 private:
  AgentConfig ConfigFor(int id, int first_frame) const;
  std::string LogPath(int id) const {
    return base_.output_dir + "/agent_" + std::to_string(id) + ".log";
  }
  void ReadInjector();
  void Reap(Child& c, const ChildExit& exit);
  // Reads every child's lines; the highest frame any agent reported.
  int ReadAll();
  void InjectFaults(int max_frame);
  void ReapExited();
  void RestartVictim(int max_frame);
  Json AgentsJson(double* ap_fused, double* ap_alone, double* unseen, double* unseen_fused,
                  double* unseen_alone, int* with_summary) const;

  const DemoConfig& config_;
  AgentConfig base_;
  int n_ = 0;
  std::vector<bool> rsu_;  // per agent: a roadside unit
  std::string binary_;
  fs::file_time_type shm_since_;
  int64_t period_ns_ = 0;
  struct sigaction old_int_ {
  }, old_term_{};
  std::vector<Child> children_;
  Injector injector_;
  Status launch_error_;
  std::chrono::steady_clock::time_point t0_;
  bool interrupted_ = false, timed_out_ = false;
  bool restart_killed_ = false, restart_done_ = false;
  Json faults_ = Json::array();
  int shm_removed_ = 0;
  double elapsed_ = 0;
};

Status DemoRun::Prepare() {
  n_ = base_.scene.num_connected + (base_.scene.roadside_unit ? 1 : 0);
  rsu_.assign(n_, false);
  if (base_.scene.roadside_unit) rsu_.back() = true;
  if (!base_.dataset.empty()) {
    // One agent per CAV and roadside unit of the recorded scenario, for as long as it lasts.
    FADELINK_ASSIGN_OR_RETURN(DatasetSource d,
                              DatasetSource::Open(base_.dataset, base_.dataset_targets, 0));
    n_ = d.scenario().num_agents();
    rsu_.clear();
    for (const Opv2vAgent& a : d.scenario().agents()) rsu_.push_back(a.rsu);
    base_.frames = std::min(base_.frames, d.frames());
    std::printf("demo: replaying %s (%d agents, %d frames)\n", d.scenario().dir().c_str(), n_,
                base_.frames);
  }
  // A domain of our own, so concurrent DDS users on this host never join the demo.
  if (base_.domain_id == 0) base_.domain_id = 1 + static_cast<int>(getpid() % 200);
  base_.expected_agents = n_;
  std::error_code ec;
  fs::create_directories(base_.output_dir, ec);
  if (ec)
    return Status(StatusCode::kIoError,
                  "demo: cannot create " + base_.output_dir + ": " + ec.message());
  shm_since_ = fs::file_time_type::clock::now() - std::chrono::seconds(1);
  binary_ =
      config_.binary.empty() ? fs::read_symlink("/proc/self/exe", ec).string() : config_.binary;
  base_.start_ns = RealtimeNs() + static_cast<int64_t>(config_.startup_s * 1e9);
  period_ns_ = static_cast<int64_t>(1e9 / base_.scene.rate_hz);

  struct sigaction sa {};
  sa.sa_handler = OnInterrupt;
  sigemptyset(&sa.sa_mask);
  sigaction(SIGINT, &sa, &old_int_);
  sigaction(SIGTERM, &sa, &old_term_);
  g_interrupted.store(false);
  return OkStatus();
}

AgentConfig DemoRun::ConfigFor(int id, int first_frame) const {
  AgentConfig ac = base_;
  ac.agent_id = id;
  ac.first_frame = first_frame;
  if (id == config_.clock_offset_agent)
    ac.clock_offset_ns = static_cast<int64_t>(std::llround(config_.clock_offset_ms * 1e6));
  return ac;
}

void DemoRun::LaunchAll() {
  children_.resize(n_);
  for (int i = 0; i < n_ && launch_error_.ok(); ++i) {
    Child& c = children_[i];
    launch_error_ =
        Launch(binary_, AgentArguments(ConfigFor(i, 0)), LogPath(i), false, &c.pid, &c.fd);
    if (!launch_error_.ok()) break;
    c.id = i;
    c.kind = rsu_[i] ? "rsu" : "vehicle";
    c.running = true;
    c.frames_log.open(base_.output_dir + "/agent_" + std::to_string(i) + ".frames.jsonl",
                      std::ios::trunc);
  }
  if (launch_error_.ok() && config_.inject_mbps > 0) {
    char mbps[32];
    std::snprintf(mbps, sizeof(mbps), "%g", config_.inject_mbps);
    const std::vector<std::string> args = {
        "inject",
        "--domain",
        std::to_string(base_.domain_id),
        "--mbps",
        mbps,
        "--bytes",
        std::to_string(config_.inject_bytes),
        "--mode",
        config_.inject_mode,
        "--start-ns",
        std::to_string(base_.start_ns),
        "--seconds",
        std::to_string(base_.frames / base_.scene.rate_hz + 1.0)};
    launch_error_ = Launch(binary_, args, base_.output_dir + "/inject.log", false, &injector_.pid,
                           &injector_.fd);
    injector_.running = launch_error_.ok();
  }
}

void DemoRun::ReadInjector() {
  ReadChildLines(injector_.fd, &injector_.buffer, [this](const std::string& line) {
    Json j = Json::parse(line, nullptr, false);
    if (j.is_object() && j.value("type", "") == "inject_summary") injector_.summary = j;
  });
}

void DemoRun::Reap(Child& c, const ChildExit& exit) {
  c.running = false;
  c.cpu_s += exit.cpu_s;
  c.max_rss_kb = std::max(c.max_rss_kb, exit.max_rss_kb);
  ReadLines(&c);
  close(c.fd);
  c.fd = -1;
  c.signal = exit.signal;
  c.exit_code = exit.signal ? 0 : exit.exit_code;
}

int DemoRun::ReadAll() {
  std::vector<pollfd> pfds;
  for (Child& c : children_)
    if (c.fd >= 0) pfds.push_back({c.fd, POLLIN, 0});
  if (!pfds.empty())
    poll(pfds.data(), pfds.size(), 200);
  else
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  int max_frame = -1;
  for (Child& c : children_) {
    if (c.fd >= 0) ReadLines(&c);
    max_frame = std::max(max_frame, c.last_frame);
  }
  if (injector_.fd >= 0) ReadInjector();
  return max_frame;
}

void DemoRun::InjectFaults(int max_frame) {
  if (config_.kill_agent >= 0 && config_.kill_agent < n_ && max_frame >= config_.kill_at_frame) {
    Child& victim = children_[config_.kill_agent];
    if (victim.running && !victim.killed_by_us) {
      kill(victim.pid, SIGKILL);
      victim.killed_by_us = true;
      faults_.push_back({{"agent", victim.id},
                         {"event", "killed by the launcher (SIGKILL)"},
                         {"at_frame", max_frame}});
    }
  }
  if (config_.restart_agent >= 0 && config_.restart_agent < n_ && !restart_killed_ &&
      max_frame >= config_.restart_at_frame && children_[config_.restart_agent].running) {
    Child& victim = children_[config_.restart_agent];
    kill(victim.pid, SIGKILL);
    victim.killed_by_us = true;
    restart_killed_ = true;
    faults_.push_back({{"agent", victim.id},
                       {"event", "killed by the launcher (SIGKILL) to restart it"},
                       {"at_frame", max_frame},
                       {"last_frame_before", victim.last_frame}});
  }
}

void DemoRun::ReapExited() {
  for (Child& c : children_) {
    if (!c.running) continue;
    ChildExit exit;
    if (!ReapChild(c.pid, false, &exit)) continue;
    Reap(c, exit);
    if ((c.signal || c.exit_code) && !c.killed_by_us)
      faults_.push_back({{"agent", c.id},
                         {"event", c.signal ? "crashed (signal " + std::to_string(c.signal) + ")"
                                            : "exited with code " + std::to_string(c.exit_code)},
                         {"at_frame", c.last_frame}});
  }
}

// Once the restart victim is reaped, relaunches it on the running schedule.
void DemoRun::RestartVictim(int max_frame) {
  if (!restart_killed_ || restart_done_ || children_[config_.restart_agent].running) return;
  restart_done_ = true;
  Child& c = children_[config_.restart_agent];
  const int64_t join_ns = RealtimeNs() + static_cast<int64_t>(config_.restart_margin_s * 1e9);
  const int first = static_cast<int>((join_ns - base_.start_ns + period_ns_ - 1) / period_ns_);
  if (first >= base_.frames) {
    faults_.push_back(
        {{"agent", c.id}, {"event", "not restarted: the run ends first"}, {"at_frame", max_frame}});
    return;
  }
  launch_error_ =
      Launch(binary_, AgentArguments(ConfigFor(c.id, first)), LogPath(c.id), true, &c.pid, &c.fd);
  if (!launch_error_.ok()) return;
  c.running = true;
  c.killed_by_us = false;
  c.signal = c.exit_code = 0;
  c.summary = Json();
  ++c.restarts;
  c.first_frame = first;
  faults_.push_back({{"agent", c.id},
                     {"event", "restarted by the launcher"},
                     {"at_frame", max_frame},
                     {"first_frame", first}});
}

void DemoRun::Supervise() {
  const bool tty = config_.live_table && isatty(STDOUT_FILENO);
  t0_ = std::chrono::steady_clock::now();
  const double limit_s = config_.startup_s + base_.frames / base_.scene.rate_hz * 3 + 30;
  auto last_print = t0_ - std::chrono::seconds(10);
  while (launch_error_.ok()) {
    const int max_frame = ReadAll();
    InjectFaults(max_frame);
    ReapExited();
    RestartVictim(max_frame);
    bool any_running = false;
    for (const Child& c : children_) any_running = any_running || c.running;
    const double elapsed =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t0_).count();
    if (std::chrono::steady_clock::now() - last_print > std::chrono::seconds(tty ? 1 : 5) ||
        !any_running) {
      PrintTable(children_, base_.frames, tty, elapsed);
      last_print = std::chrono::steady_clock::now();
    }
    if (!any_running) break;
    if (g_interrupted.load() || elapsed > limit_s) {
      interrupted_ = g_interrupted.load();
      timed_out_ = !interrupted_;
      break;
    }
  }
}

void DemoRun::StopAll() {
  // After Ctrl-C, a timeout or a launch error; the injector always. SIGTERM lets the
  // participants close.
  for (Child& c : children_)
    if (c.running) kill(c.pid, SIGTERM);
  if (injector_.running) kill(injector_.pid, SIGTERM);
  const auto grace = std::chrono::steady_clock::now() + std::chrono::seconds(3);
  while (std::chrono::steady_clock::now() < grace) {
    bool left = false;
    for (Child& c : children_) {
      if (!c.running) continue;
      ChildExit exit;
      if (ReapChild(c.pid, false, &exit))
        Reap(c, exit);
      else
        left = true;
    }
    if (injector_.running) {
      ChildExit exit;
      if (ReapChild(injector_.pid, false, &exit)) {
        injector_.running = false;
        injector_.signal = exit.signal;
        injector_.exit_code = exit.signal ? 0 : exit.exit_code;
      } else {
        left = true;
      }
    }
    if (!left) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  for (Child& c : children_)
    if (c.running) {
      kill(c.pid, SIGKILL);
      ChildExit exit;
      ReapChild(c.pid, true, &exit);
      Reap(c, exit);
    }
  if (injector_.running) {
    kill(injector_.pid, SIGKILL);
    ChildExit exit;
    ReapChild(injector_.pid, true, &exit);
    injector_.running = false;
    injector_.signal = SIGKILL;
  }
  if (injector_.fd >= 0) {
    ReadInjector();
    close(injector_.fd);
  }
  for (Child& c : children_) c.frames_log.close();
  sigaction(SIGINT, &old_int_, nullptr);
  sigaction(SIGTERM, &old_term_, nullptr);
  shm_removed_ = CleanSharedMemory(shm_since_);
  elapsed_ = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0_).count();
}

// Each agent's summary with what the launcher saw of it; the AP and unseen-target sums pooled
// over the agents with a summary.
Json DemoRun::AgentsJson(double* ap_fused, double* ap_alone, double* unseen, double* unseen_fused,
                         double* unseen_alone, int* with_summary) const {
  Json agents = Json::array();
  for (const Child& c : children_) {
    Json entry =
        c.summary.is_object() ? c.summary : Json{{"agent", c.id}, {"frames", c.last_frame + 1}};
    entry["exit_code"] = c.exit_code;
    entry["signal"] = c.signal;
    entry["killed_by_launcher"] = c.killed_by_us;
    entry["restarts"] = c.restarts;
    // CPU of the whole process (frame loop, DDS and delivery threads): load-independent, unlike
    // the frame loop's wall-clock busy time.
    entry["cpu_s"] = c.cpu_s;
    const int frames_run = c.summary.is_object() ? c.summary.value("frames", 0) : c.last_frame + 1;
    entry["cpu_ms_per_frame"] = frames_run > 0 ? c.cpu_s * 1e3 / frames_run : 0.0;
    entry["max_rss_kb"] = c.max_rss_kb;
    if (c.restarts) entry["restarted_at_frame"] = c.first_frame;
    if (c.summary.is_object()) {
      *ap_fused += c.summary["ap_fused"].value("ap50", 0.0);
      *ap_alone += c.summary["ap_alone"].value("ap50", 0.0);
      const double n_unseen = c.summary["ap_fused"].value("unseen_targets", 0.0);
      *unseen += n_unseen;
      *unseen_fused += n_unseen * c.summary["ap_fused"].value("unseen_recall50", 0.0);
      *unseen_alone += n_unseen * c.summary["ap_alone"].value("unseen_recall50", 0.0);
      ++*with_summary;
    }
    agents.push_back(entry);
  }
  return agents;
}

Status DemoRun::WriteReport() {
  double ap_fused = 0, ap_alone = 0;
  double unseen = 0, unseen_fused = 0, unseen_alone = 0;  // pooled over the agents
  int with_summary = 0;
  Json agents =
      AgentsJson(&ap_fused, &ap_alone, &unseen, &unseen_fused, &unseen_alone, &with_summary);
  Json report = {{"seed", base_.scene.seed},
                 {"dataset", base_.dataset},
                 {"agents_started", n_},
                 {"frames", base_.frames},
                 {"rate_hz", base_.scene.rate_hz},
                 {"policy", std::string(codec::PolicyName(base_.policy))},
                 {"ratio", base_.ratio},
                 {"quant", std::string(codec::QuantName(base_.quant))},
                 {"vehicles", base_.scene.num_vehicles},
                 {"roadside_unit", base_.scene.roadside_unit},
                 {"pose_noise", base_.scene.pose_noise},
                 {"link_mbps", base_.rate_bps / 1e6},
                 {"range_m", base_.range_m},
                 {"deadline_ms", base_.deadline_ms},
                 {"domain", base_.domain_id},
                 {"start_ns", base_.start_ns},
                 {"wall_time_s", elapsed_},
                 {"interrupted", interrupted_},
                 {"timed_out", timed_out_},
                 {"faults", faults_},
                 {"shm_files_removed", shm_removed_},
                 // The AP pooling the means below (and every agent's summary) used.
                 {"ap_sort", std::string(model::ApSortName(base_.ap_sort))},
                 {"mean_ap50_fused", with_summary ? ap_fused / with_summary : 0.0},
                 {"mean_ap50_alone", with_summary ? ap_alone / with_summary : 0.0},
                 // Targets the ego's own LiDAR misses, over all agents and frames, and the share
                 // detected at IoU 0.5 (fused: thanks to the neighbours).
                 {"unseen_targets", unseen},
                 {"unseen_recall50_fused", unseen > 0 ? unseen_fused / unseen : 0.0},
                 {"unseen_recall50_alone", unseen > 0 ? unseen_alone / unseen : 0.0},
                 {"agents", agents}};
  if (config_.clock_offset_agent >= 0)
    report["clock_offset"] = {{"agent", config_.clock_offset_agent},
                              {"offset_ms", config_.clock_offset_ms}};
  if (config_.inject_mbps > 0) {
    Json inj = injector_.summary.is_object() ? injector_.summary : Json::object();
    inj["exit_code"] = injector_.exit_code;
    inj["signal"] = injector_.signal;
    report["injector"] = inj;
  }
  const std::string path = base_.output_dir + "/report.json";
  FADELINK_RETURN_IF_ERROR(core::WriteFileAtomic(path, report.dump(2) + "\n").WithContext("demo"));
  std::printf(
      "\nreport: %s  (mean AP50 fused %.3f, alone %.3f over %d agents; targets the ego's own "
      "LiDAR misses: %.0f, recall50 fused %.3f, alone %.3f; %.1f s)\n",
      path.c_str(), report["mean_ap50_fused"].get<double>(),
      report["mean_ap50_alone"].get<double>(), with_summary, unseen,
      report["unseen_recall50_fused"].get<double>(), report["unseen_recall50_alone"].get<double>(),
      elapsed_);
  if (!launch_error_.ok()) return launch_error_;
  if (interrupted_) return Status(StatusCode::kFailedPrecondition, "interrupted");
  return OkStatus();
}

}  // namespace

Status RunDemo(const DemoConfig& config) {
  DemoRun run(config);
  FADELINK_RETURN_IF_ERROR(run.Prepare());
  run.LaunchAll();
  run.Supervise();
  run.StopAll();
  return run.WriteReport();
}

}  // namespace fadelink::agents
