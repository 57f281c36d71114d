#include "fadelink/agents/demo.h"

#include <fcntl.h>
#include <poll.h>
#include <sys/resource.h>
#include <sys/stat.h>
#include <sys/wait.h>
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
#include <set>
#include <string>
#include <thread>
#include <vector>

#include <nlohmann/json.hpp>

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
  double cpu_s = 0;        // user + system CPU of all its lives (wait4), every thread
  long max_rss_kb = 0;     // peak resident set of its lives
  Json last;     // latest frame line
  Json summary;  // its summary line
  std::ofstream frames_log;  // every frame line, across incarnations
};

// fork + exec of `binary args`, stdout into a non-blocking pipe (*fd), stderr into `log`
// (appended when `append`: a restarted agent keeps its first life's log).
Status Launch(const std::string& binary, const std::vector<std::string>& args, const std::string& log,
              bool append, pid_t* pid, int* fd) {
  int fds[2];
  if (pipe(fds) != 0) return Status(StatusCode::kUnavailable, "demo: pipe failed: " + std::string(std::strerror(errno)));
  const pid_t child = fork();
  if (child == 0) {
    dup2(fds[1], STDOUT_FILENO);
    close(fds[0]);
    close(fds[1]);
    const int log_fd = open(log.c_str(), O_WRONLY | O_CREAT | (append ? O_APPEND : O_TRUNC), 0644);
    if (log_fd >= 0) dup2(log_fd, STDERR_FILENO);
    signal(SIGINT, SIG_IGN);  // Ctrl-C reaches the launcher, which stops the children
    std::vector<char*> argv;
    argv.push_back(const_cast<char*>(binary.c_str()));
    for (const std::string& a : args) argv.push_back(const_cast<char*>(a.c_str()));
    argv.push_back(nullptr);
    execv(binary.c_str(), argv.data());
    std::fprintf(stderr, "exec %s failed: %s\n", binary.c_str(), std::strerror(errno));
    _exit(127);
  }
  close(fds[1]);
  if (child < 0) {
    close(fds[0]);
    return Status(StatusCode::kUnavailable, "demo: fork failed: " + std::string(std::strerror(errno)));
  }
  fcntl(fds[0], F_SETFL, fcntl(fds[0], F_GETFL) | O_NONBLOCK);
  *pid = child;
  *fd = fds[0];
  return OkStatus();
}

// Reads what a child printed; complete lines go to `on_line`.
template <typename OnLine>
void DrainPipe(int fd, std::string* buffer, OnLine on_line) {
  char buf[65536];
  while (true) {
    const ssize_t n = read(fd, buf, sizeof(buf));
    if (n <= 0) break;
    buffer->append(buf, static_cast<size_t>(n));
  }
  size_t pos;
  while ((pos = buffer->find('\n')) != std::string::npos) {
    on_line(buffer->substr(0, pos));
    buffer->erase(0, pos + 1);
  }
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
    std::string state = c.running ? "running" : (c.signal ? "killed sig " + std::to_string(c.signal)
                                                          : "exit " + std::to_string(c.exit_code));
    std::printf("%-5d %-7s %6d %8s %8s %8s %9s %9s %6s %8s %6s %s\n", c.id,
                c.kind.c_str(),
                c.last_frame, Fixed(l, "sent_mbps", 2).c_str(), Fixed(l, "share_mbps", 2).c_str(),
                Fixed(l, "latency_p50_ms", 1).c_str(), Fixed(l, "ap50", 3).c_str(),
                Fixed(l, "ap50_alone", 3).c_str(), l.contains("fused") ? std::to_string(l["fused"].get<int>()).c_str() : "-",
                l.contains("rejected") ? std::to_string(l["rejected"].get<uint64_t>()).c_str() : "-",
                l.contains("stale") ? std::to_string(l["stale"].get<uint64_t>()).c_str() : "-",
                state.c_str());
  }
  std::fflush(stdout);
}

void ReadLines(Child* c) {
  DrainPipe(c->fd, &c->buffer, [c](const std::string& line) {
    Json j = Json::parse(line, nullptr, false);
    if (j.is_discarded() || !j.is_object()) return;
    if (j.value("type", "") == "frame") {
      // With the launcher's clock when it read the line: the soak tells lag between agents by it.
      if (c->frames_log) c->frames_log << "{\"wall_ns\":" << RealtimeNs() << "," << line.substr(1) << "\n";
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

}  // namespace

std::vector<std::string> AgentArguments(const AgentConfig& c) {
  std::vector<std::string> a = {"agent",
                                "--id", std::to_string(c.agent_id),
                                "--seed", std::to_string(c.scene.seed),
                                "--vehicles", std::to_string(c.scene.num_vehicles),
                                "--connected", std::to_string(c.scene.num_connected),
                                c.scene.roadside_unit ? "--rsu" : "--no-rsu",
                                "--frames", std::to_string(c.frames),
                                "--deadline-ms", std::to_string(c.deadline_ms),
                                "--policy", std::string(codec::PolicyName(c.policy)),
                                "--share", std::string(ShareModeName(c.share)),
                                "--ratio", std::to_string(c.ratio),
                                "--quant", std::string(codec::QuantName(c.quant)),
                                "--zstd", std::to_string(c.zstd_level),
                                "--channels", std::to_string(c.bev.channels),
                                "--domain", std::to_string(c.domain_id),
                                "--link-mbps", std::to_string(c.rate_bps / 1e6),
                                "--range", std::to_string(c.range_m),
                                "--gt-min-points", std::to_string(c.gt_min_points),
                                "--output", c.output_dir,
                                "--start-ns", std::to_string(c.start_ns),
                                "--expected-agents", std::to_string(c.expected_agents),
                                "--stamp-tolerance-ms", std::to_string(c.stamp_tolerance_ms)};
  if (c.first_frame > 0) a.insert(a.end(), {"--first-frame", std::to_string(c.first_frame)});
  if (c.clock_offset_ns != 0) a.insert(a.end(), {"--clock-offset-ms", std::to_string(c.clock_offset_ns / 1e6)});
  if (c.scene.pose_noise) a.push_back("--pose-noise");
  if (!c.link_model) a.push_back("--no-link-model");
  if (!c.compressor_path.empty()) a.insert(a.end(), {"--compressor", c.compressor_path});
  if (!c.weights_path.empty()) a.insert(a.end(), {"--weights", c.weights_path});
  if (!c.features_dir.empty()) a.insert(a.end(), {"--features", c.features_dir});
  if (!c.security_dir.empty()) a.insert(a.end(), {"--security", c.security_dir});
  // The grid by name: the presets are the only grids the CLI knows.
  if (c.bev.grid == core::BevGrid::DairV2x()) a.insert(a.end(), {"--grid", "dair"});
  std::string images;
  for (int f : c.image_frames) {
    if (!images.empty()) images += ',';
    images += std::to_string(f);
  }
  if (!images.empty()) a.insert(a.end(), {"--images", images});
  return a;
}

Status RunDemo(const DemoConfig& config) {
  AgentConfig base = config.agent;
  const int n = base.scene.num_connected + (base.scene.roadside_unit ? 1 : 0);
  // A domain of our own, so concurrent DDS users on this host never join the demo.
  if (base.domain_id == 0) base.domain_id = 1 + static_cast<int>(getpid() % 200);
  base.expected_agents = n;
  std::error_code ec;
  fs::create_directories(base.output_dir, ec);
  if (ec) return Status(StatusCode::kIoError, "demo: cannot create " + base.output_dir + ": " + ec.message());
  const fs::file_time_type shm_since = fs::file_time_type::clock::now() - std::chrono::seconds(1);
  const std::string binary = config.binary.empty() ? fs::read_symlink("/proc/self/exe", ec).string() : config.binary;
  base.start_ns = RealtimeNs() + static_cast<int64_t>(config.startup_s * 1e9);
  const int64_t period_ns = static_cast<int64_t>(1e9 / base.scene.rate_hz);

  struct sigaction sa {};
  sa.sa_handler = OnInterrupt;
  sigemptyset(&sa.sa_mask);
  struct sigaction old_int {}, old_term {};
  sigaction(SIGINT, &sa, &old_int);
  sigaction(SIGTERM, &sa, &old_term);
  g_interrupted.store(false);

  auto agent_config = [&](int id, int first_frame) {
    AgentConfig ac = base;
    ac.agent_id = id;
    ac.first_frame = first_frame;
    if (id == config.clock_offset_agent)
      ac.clock_offset_ns = static_cast<int64_t>(std::llround(config.clock_offset_ms * 1e6));
    return ac;
  };
  auto log_path = [&](int id) { return base.output_dir + "/agent_" + std::to_string(id) + ".log"; };

  std::vector<Child> children(n);
  Status launch_error;
  for (int i = 0; i < n && launch_error.ok(); ++i) {
    Child& c = children[i];
    launch_error = Launch(binary, AgentArguments(agent_config(i, 0)), log_path(i), false, &c.pid, &c.fd);
    if (!launch_error.ok()) break;
    c.id = i;
    c.kind = i < base.scene.num_connected ? "vehicle" : "rsu";
    c.running = true;
    c.frames_log.open(base.output_dir + "/agent_" + std::to_string(i) + ".frames.jsonl", std::ios::trunc);
  }

  // The garbage sender, from frame 0 to the end of the run.
  struct Injector {
    pid_t pid = -1;
    int fd = -1;
    std::string buffer;
    bool running = false;
    int exit_code = 0, signal = 0;
    Json summary;
  } injector;
  auto read_injector = [&injector] {
    DrainPipe(injector.fd, &injector.buffer, [&injector](const std::string& line) {
      Json j = Json::parse(line, nullptr, false);
      if (j.is_object() && j.value("type", "") == "inject_summary") injector.summary = j;
    });
  };
  if (launch_error.ok() && config.inject_mbps > 0) {
    char mbps[32];
    std::snprintf(mbps, sizeof(mbps), "%g", config.inject_mbps);
    const std::vector<std::string> args = {
        "inject", "--domain", std::to_string(base.domain_id), "--mbps", mbps,
        "--bytes", std::to_string(config.inject_bytes), "--mode", config.inject_mode,
        "--start-ns", std::to_string(base.start_ns),
        "--seconds", std::to_string(base.frames / base.scene.rate_hz + 1.0)};
    launch_error = Launch(binary, args, base.output_dir + "/inject.log", false, &injector.pid, &injector.fd);
    injector.running = launch_error.ok();
  }

  const bool tty = config.live_table && isatty(STDOUT_FILENO);
  const auto t0 = std::chrono::steady_clock::now();
  const double limit_s = config.startup_s + base.frames / base.scene.rate_hz * 3 + 30;
  auto last_print = t0 - std::chrono::seconds(10);
  bool interrupted = false, timed_out = false;
  bool restart_killed = false, restart_done = false;
  Json faults = Json::array();
  auto reap = [&](Child& c, int status, const rusage& ru) {
    c.running = false;
    c.cpu_s += ru.ru_utime.tv_sec + ru.ru_utime.tv_usec * 1e-6 + ru.ru_stime.tv_sec + ru.ru_stime.tv_usec * 1e-6;
    c.max_rss_kb = std::max(c.max_rss_kb, ru.ru_maxrss);
    ReadLines(&c);
    close(c.fd);
    c.fd = -1;
    c.signal = WIFSIGNALED(status) ? WTERMSIG(status) : 0;
    c.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : 0;
  };
  while (launch_error.ok()) {
    std::vector<pollfd> pfds;
    for (Child& c : children)
      if (c.fd >= 0) pfds.push_back({c.fd, POLLIN, 0});
    if (!pfds.empty()) poll(pfds.data(), pfds.size(), 200);
    else std::this_thread::sleep_for(std::chrono::milliseconds(100));
    int max_frame = -1;
    for (Child& c : children) {
      if (c.fd >= 0) ReadLines(&c);
      max_frame = std::max(max_frame, c.last_frame);
    }
    if (injector.fd >= 0) read_injector();
    // Fault injection.
    if (config.kill_agent >= 0 && config.kill_agent < n && max_frame >= config.kill_at_frame) {
      Child& victim = children[config.kill_agent];
      if (victim.running && !victim.killed_by_us) {
        kill(victim.pid, SIGKILL);
        victim.killed_by_us = true;
        faults.push_back({{"agent", victim.id}, {"event", "killed by the launcher (SIGKILL)"},
                          {"at_frame", max_frame}});
      }
    }
    if (config.restart_agent >= 0 && config.restart_agent < n && !restart_killed &&
        max_frame >= config.restart_at_frame && children[config.restart_agent].running) {
      Child& victim = children[config.restart_agent];
      kill(victim.pid, SIGKILL);
      victim.killed_by_us = true;
      restart_killed = true;
      faults.push_back({{"agent", victim.id}, {"event", "killed by the launcher (SIGKILL) to restart it"},
                        {"at_frame", max_frame}, {"last_frame_before", victim.last_frame}});
    }
    // Reap.
    for (Child& c : children) {
      if (!c.running) continue;
      int status = 0;
      rusage ru{};
      if (wait4(c.pid, &status, WNOHANG, &ru) != c.pid) continue;
      reap(c, status, ru);
      if ((c.signal || c.exit_code) && !c.killed_by_us)
        faults.push_back({{"agent", c.id},
                          {"event", c.signal ? "crashed (signal " + std::to_string(c.signal) + ")"
                                             : "exited with code " + std::to_string(c.exit_code)},
                          {"at_frame", c.last_frame}});
    }
    // Restart: once the victim is reaped, relaunch it on the running schedule.
    if (restart_killed && !restart_done && !children[config.restart_agent].running) {
      restart_done = true;
      Child& c = children[config.restart_agent];
      const int64_t join_ns = RealtimeNs() + static_cast<int64_t>(config.restart_margin_s * 1e9);
      const int first = static_cast<int>((join_ns - base.start_ns + period_ns - 1) / period_ns);
      if (first >= base.frames) {
        faults.push_back({{"agent", c.id}, {"event", "not restarted: the run ends first"}, {"at_frame", max_frame}});
      } else {
        launch_error = Launch(binary, AgentArguments(agent_config(c.id, first)), log_path(c.id), true, &c.pid, &c.fd);
        if (launch_error.ok()) {
          c.running = true;
          c.killed_by_us = false;
          c.signal = c.exit_code = 0;
          c.summary = Json();
          ++c.restarts;
          c.first_frame = first;
          faults.push_back({{"agent", c.id}, {"event", "restarted by the launcher"}, {"at_frame", max_frame},
                            {"first_frame", first}});
        }
      }
    }
    bool any_running = false;
    for (const Child& c : children) any_running = any_running || c.running;
    const double elapsed = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    if (std::chrono::steady_clock::now() - last_print > std::chrono::seconds(tty ? 1 : 5) || !any_running) {
      PrintTable(children, base.frames, tty, elapsed);
      last_print = std::chrono::steady_clock::now();
    }
    if (!any_running) break;
    if (g_interrupted.load() || elapsed > limit_s) {
      interrupted = g_interrupted.load();
      timed_out = !interrupted;
      break;
    }
  }
  // Stop whoever is left (after Ctrl-C, a timeout or a launch error; the injector always):
  // SIGTERM lets the participants close; SIGKILL what is left after 3 s.
  for (Child& c : children)
    if (c.running) kill(c.pid, SIGTERM);
  if (injector.running) kill(injector.pid, SIGTERM);
  const auto grace = std::chrono::steady_clock::now() + std::chrono::seconds(3);
  while (std::chrono::steady_clock::now() < grace) {
    bool left = false;
    for (Child& c : children) {
      if (!c.running) continue;
      int status = 0;
      rusage ru{};
      if (wait4(c.pid, &status, WNOHANG, &ru) == c.pid) reap(c, status, ru);
      else left = true;
    }
    if (injector.running) {
      int status = 0;
      if (waitpid(injector.pid, &status, WNOHANG) == injector.pid) {
        injector.running = false;
        injector.signal = WIFSIGNALED(status) ? WTERMSIG(status) : 0;
        injector.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : 0;
      } else {
        left = true;
      }
    }
    if (!left) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  for (Child& c : children)
    if (c.running) {
      kill(c.pid, SIGKILL);
      int status = 0;
      rusage ru{};
      wait4(c.pid, &status, 0, &ru);
      reap(c, status, ru);
    }
  if (injector.running) {
    kill(injector.pid, SIGKILL);
    waitpid(injector.pid, nullptr, 0);
    injector.running = false;
    injector.signal = SIGKILL;
  }
  if (injector.fd >= 0) {
    read_injector();
    close(injector.fd);
  }
  for (Child& c : children) c.frames_log.close();
  sigaction(SIGINT, &old_int, nullptr);
  sigaction(SIGTERM, &old_term, nullptr);
  const int shm_removed = CleanSharedMemory(shm_since);
  const double elapsed = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();

  // The report.
  Json agents = Json::array();
  double ap_fused = 0, ap_alone = 0;
  double unseen = 0, unseen_fused = 0, unseen_alone = 0;  // pooled over the agents
  int with_summary = 0;
  for (const Child& c : children) {
    Json entry = c.summary.is_object() ? c.summary : Json{{"agent", c.id}, {"frames", c.last_frame + 1}};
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
      ap_fused += c.summary["ap_fused"].value("ap50", 0.0);
      ap_alone += c.summary["ap_alone"].value("ap50", 0.0);
      const double n_unseen = c.summary["ap_fused"].value("unseen_targets", 0.0);
      unseen += n_unseen;
      unseen_fused += n_unseen * c.summary["ap_fused"].value("unseen_recall50", 0.0);
      unseen_alone += n_unseen * c.summary["ap_alone"].value("unseen_recall50", 0.0);
      ++with_summary;
    }
    agents.push_back(entry);
  }
  Json report = {{"seed", base.scene.seed},
                 {"agents_started", n},
                 {"frames", base.frames},
                 {"rate_hz", base.scene.rate_hz},
                 {"policy", std::string(codec::PolicyName(base.policy))},
                 {"ratio", base.ratio},
                 {"quant", std::string(codec::QuantName(base.quant))},
                 {"vehicles", base.scene.num_vehicles},
                 {"roadside_unit", base.scene.roadside_unit},
                 {"pose_noise", base.scene.pose_noise},
                 {"link_mbps", base.rate_bps / 1e6},
                 {"range_m", base.range_m},
                 {"deadline_ms", base.deadline_ms},
                 {"domain", base.domain_id},
                 {"start_ns", base.start_ns},
                 {"wall_time_s", elapsed},
                 {"interrupted", interrupted},
                 {"timed_out", timed_out},
                 {"faults", faults},
                 {"shm_files_removed", shm_removed},
                 {"mean_ap50_fused", with_summary ? ap_fused / with_summary : 0.0},
                 {"mean_ap50_alone", with_summary ? ap_alone / with_summary : 0.0},
                 // Targets the ego's own LiDAR misses, over all agents and frames, and the share
                 // detected at IoU 0.5 (fused: thanks to the neighbours).
                 {"unseen_targets", unseen},
                 {"unseen_recall50_fused", unseen > 0 ? unseen_fused / unseen : 0.0},
                 {"unseen_recall50_alone", unseen > 0 ? unseen_alone / unseen : 0.0},
                 {"agents", agents}};
  if (config.clock_offset_agent >= 0)
    report["clock_offset"] = {{"agent", config.clock_offset_agent}, {"offset_ms", config.clock_offset_ms}};
  if (config.inject_mbps > 0) {
    Json inj = injector.summary.is_object() ? injector.summary : Json::object();
    inj["exit_code"] = injector.exit_code;
    inj["signal"] = injector.signal;
    report["injector"] = inj;
  }
  const std::string path = base.output_dir + "/report.json";
  std::ofstream out(path);
  out << report.dump(2) << "\n";
  out.close();
  if (!out) return Status(StatusCode::kIoError, "demo: cannot write " + path);
  std::printf("\nreport: %s  (mean AP50 fused %.3f, alone %.3f over %d agents; targets the ego's own "
              "LiDAR misses: %.0f, recall50 fused %.3f, alone %.3f; %.1f s)\n",
              path.c_str(), report["mean_ap50_fused"].get<double>(), report["mean_ap50_alone"].get<double>(),
              with_summary, unseen, report["unseen_recall50_fused"].get<double>(),
              report["unseen_recall50_alone"].get<double>(), elapsed);
  if (!launch_error.ok()) return launch_error;
  if (interrupted) return Status(StatusCode::kFailedPrecondition, "interrupted");
  return OkStatus();
}

}  // namespace fadelink::agents
