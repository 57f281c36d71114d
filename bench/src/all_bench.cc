// `fadelink bench all [--quick] [--out DIR]`: runs every registered suite as a child process of
// this binary (`/proc/self/exe bench <suite> --json [--quick]`), shows progress, tolerates a
// suite that is missing, fails or overruns (recorded, not fatal), measures the memory-bandwidth
// floor and the PyTorch peer of the codec pipeline in the same run, and writes results.jsonl, one
// CSV per suite, PNG plots (bench/python/plot_report.py) and report.md into the results folder.
#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <memory>
#include <numeric>
#include <set>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include "bench_suites.h"
#include "fadelink/codec/codec.h"
#include "fadelink/model/compressor.h"

namespace fadelink::bench {
namespace {

namespace fs = std::filesystem;
using json = nlohmann::ordered_json;  // keeps each suite's field order in tables and CSV
using Clock = std::chrono::steady_clock;

// Suites run in this order (bandwidth first: it is cheap and carries the relation table); any
// other registered suite runs after them.
const std::vector<std::string> kSuiteOrder = {"bandwidth", "core", "codec", "model",
                                              "transport", "security", "detection"};
// What the lead's plan expects; one missing from the binary is reported as "not registered".
const std::set<std::string> kExpected = {"core", "codec", "model", "transport",
                                         "security", "detection", "bandwidth"};
// Quick mode for a suite without a --quick flag: these options (read from the suites' sources),
// each passed only when the suite's --help lists it.
const std::map<std::string, std::vector<std::pair<std::string, std::string>>> kQuickFallback = {
    {"codec", {{"--iters", "3"}, {"--cbp-iters", "1"}, {"--quant", "fp16"}}},
    {"model", {{"--frames", "3"}, {"--no-torch", ""}}},
    {"detection", {{"--seeds", "1"}, {"--ratios", "0.01"}, {"--frames", "5"}}},
};

struct Options {
  bool quick = false;
  std::string out;
  std::vector<std::string> only, skip;
  double budget_s = 110;        // --quick: the whole run, suites included
  double suite_timeout_s = 1800;  // full mode: per suite
  std::string python = "/usr/bin/python3";
  bool no_peer = false, no_plots = false;
};

std::atomic<bool> g_interrupted{false};
void OnSignal(int) { g_interrupted = true; }

double Seconds(Clock::time_point since) {
  return std::chrono::duration<double>(Clock::now() - since).count();
}

std::string UtcStamp(const char* format) {
  const std::time_t now = std::time(nullptr);
  std::tm tm{};
  gmtime_r(&now, &tm);
  char buf[64];
  std::strftime(buf, sizeof buf, format, &tm);
  return buf;
}

// ---------------------------------------------------------------------------------------------
// Child processes.

struct ChildResult {
  int exit_code = -1;  // -1 when killed by a signal
  int signal = 0;
  bool timed_out = false;
  bool interrupted = false;
  bool spawn_failed = false;
  double seconds = 0;
};

// Runs argv with stdout piped line by line to on_line and stderr appended to stderr_path; the
// child leads its own process group, so a timeout or Ctrl-C stops the suite's helpers too.
ChildResult RunChild(const std::vector<std::string>& argv, double timeout_s,
                     const std::string& stderr_path, const std::function<void(const std::string&)>& on_line,
                     const std::function<void(double)>& on_tick) {
  ChildResult result;
  const auto start = Clock::now();
  int out_pipe[2];
  if (pipe2(out_pipe, O_CLOEXEC) != 0) {
    result.spawn_failed = true;
    return result;
  }
  std::fflush(nullptr);
  const pid_t pid = fork();
  if (pid < 0) {
    close(out_pipe[0]);
    close(out_pipe[1]);
    result.spawn_failed = true;
    return result;
  }
  if (pid == 0) {
    setpgid(0, 0);
    dup2(out_pipe[1], STDOUT_FILENO);
    const int err = stderr_path.empty() ? open("/dev/null", O_WRONLY)
                                        : open(stderr_path.c_str(), O_WRONLY | O_CREAT | O_APPEND, 0644);
    if (err >= 0) dup2(err, STDERR_FILENO);
    const int in = open("/dev/null", O_RDONLY);
    if (in >= 0) dup2(in, STDIN_FILENO);
    std::vector<char*> args;
    for (const std::string& a : argv) args.push_back(const_cast<char*>(a.c_str()));
    args.push_back(nullptr);
    execv(args[0], args.data());
    _exit(127);
  }
  setpgid(pid, pid);  // also from the parent, so the group exists before any kill
  close(out_pipe[1]);
  std::string buffer;
  char chunk[65536];
  bool open_pipe = true;
  bool killed = false;
  Clock::time_point term_sent{};
  while (open_pipe) {
    pollfd pfd{out_pipe[0], POLLIN, 0};
    const int ready = poll(&pfd, 1, 200);
    if (ready > 0) {
      const ssize_t n = read(out_pipe[0], chunk, sizeof chunk);
      if (n <= 0) {
        open_pipe = false;
      } else {
        buffer.append(chunk, static_cast<size_t>(n));
        size_t nl;
        while ((nl = buffer.find('\n')) != std::string::npos) {
          on_line(buffer.substr(0, nl));
          buffer.erase(0, nl + 1);
        }
      }
    }
    const double elapsed = Seconds(start);
    if (on_tick) on_tick(elapsed);
    if (!killed && (elapsed > timeout_s || g_interrupted)) {
      result.timed_out = !g_interrupted;
      result.interrupted = g_interrupted;
      kill(-pid, SIGTERM);
      killed = true;
      term_sent = Clock::now();
    }
    if (killed && Seconds(term_sent) > 3.0) {
      kill(-pid, SIGKILL);
      break;  // a grandchild may still hold the pipe; stop reading
    }
  }
  if (!buffer.empty()) on_line(buffer);
  close(out_pipe[0]);
  int status = 0;
  waitpid(pid, &status, 0);
  if (killed) kill(-pid, SIGKILL);  // leftovers of the group
  if (WIFEXITED(status)) {
    result.exit_code = WEXITSTATUS(status);
    if (result.exit_code == 127 && Seconds(start) < 1.0) result.spawn_failed = true;
  } else if (WIFSIGNALED(status)) {
    result.signal = WTERMSIG(status);
  }
  result.seconds = Seconds(start);
  return result;
}

std::string SelfExe() {
  std::error_code ec;
  const fs::path p = fs::read_symlink("/proc/self/exe", ec);
  return ec ? std::string("/proc/self/exe") : p.string();
}

// ---------------------------------------------------------------------------------------------
// Progress display on stderr: one rewritten line on a terminal, start / end lines otherwise.

class Progress {
 public:
  explicit Progress(Clock::time_point run_start) : run_start_(run_start), tty_(isatty(STDERR_FILENO)) {}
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
                 name_.c_str(), suite_s, lines_, Seconds(run_start_));
  }
  void End(const std::string& verdict, double suite_s) {
    if (tty_) std::fprintf(stderr, "\r\033[K");
    std::fprintf(stderr, "[%d/%d] %-10s %-28s %6.1f s  %4d records  (total %.1f s)\n", i_, n_,
                 name_.c_str(), verdict.c_str(), suite_s, lines_, Seconds(run_start_));
  }

 private:
  Clock::time_point run_start_;
  bool tty_;
  int i_ = 0, n_ = 0, lines_ = 0;
  std::string name_;
};

// ---------------------------------------------------------------------------------------------
// Memory-bandwidth floor, measured in this process: the fastest any codec stage that must touch
// every byte of its input (or output) can go on one core.

struct MemoryFloor {
  // At the dense OPV2V map's size (256 x 48 x 176 fp32 = 8.65 MB), buffers reused as the codec
  // reuses its own (cache-resident where the cache holds them): the floor the codec is held to.
  double memcpy_gbps = 0, read_gbps = 0, fill_gbps = 0;
  size_t bytes = 0;
  // Over buffers far beyond the last-level cache: DRAM bandwidth.
  double dram_memcpy_gbps = 0, dram_read_gbps = 0, dram_fill_gbps = 0;
  size_t dram_bytes = 0;
};

struct Bandwidths {
  double memcpy_gbps, read_gbps, fill_gbps;
};

Bandwidths MeasureBandwidths(size_t bytes, int reps) {
  const size_t n = bytes / sizeof(float);
  std::vector<float> a(n, 1.0f), b(n, 0.0f);
  auto best = [&](auto&& fn) {
    double best_s = 1e30;
    for (int r = 0; r < reps; ++r) {
      const auto t0 = Clock::now();
      fn();
      best_s = std::min(best_s, Seconds(t0));
    }
    return static_cast<double>(bytes) / best_s / 1e9;
  };
  Bandwidths out{};
  out.memcpy_gbps = best([&] { std::memcpy(b.data(), a.data(), bytes); });
  volatile float sink = 0;
  out.read_gbps = best([&] {
    float acc[16] = {};
    for (size_t i = 0; i + 16 <= n; i += 16) {
      for (int j = 0; j < 16; ++j) acc[j] += a[i + j];
    }
    sink = std::accumulate(acc, acc + 16, 0.0f);
  });
  out.fill_gbps = best([&] { std::memset(b.data(), 0, bytes); });
  (void)sink;
  return out;
}

MemoryFloor MeasureMemoryFloor(bool quick) {
  MemoryFloor f;
  f.bytes = size_t{256} * 48 * 176 * sizeof(float);
  const Bandwidths hot = MeasureBandwidths(f.bytes, quick ? 20 : 60);
  f.memcpy_gbps = hot.memcpy_gbps;
  f.read_gbps = hot.read_gbps;
  f.fill_gbps = hot.fill_gbps;
  f.dram_bytes = size_t{quick ? 128u : 256u} << 20;
  const Bandwidths dram = MeasureBandwidths(f.dram_bytes, quick ? 2 : 3);
  f.dram_memcpy_gbps = dram.memcpy_gbps;
  f.dram_read_gbps = dram.read_gbps;
  f.dram_fill_gbps = dram.fill_gbps;
  return f;
}

// ---------------------------------------------------------------------------------------------
// FadeLink's side of the PyTorch comparison: exactly the peer's pipeline (top-k selection on a
// given confidence, gather, 1x1 compression 256 -> 16, fp16; decode: fp16 -> fp32, 1x1 back to
// 256, scatter onto the dense grid), timed in this process on one thread.

struct PeerShape {
  const char* name;
  int c, h, w;
};
const PeerShape kPeerShapes[] = {{"opv2v", 256, 48, 176}, {"dair", 256, 50, 126}};
const float kPeerRatios[] = {0.01f, 0.05f, 0.10f};

double Median(std::vector<double> v) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

uint64_t Mix(uint64_t x) {
  x += 0x9E3779B97F4A7C15ull;
  x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ull;
  x = (x ^ (x >> 27)) * 0x94D049BB133111EBull;
  return x ^ (x >> 31);
}
float Unit(uint64_t i, uint64_t seed) {  // [0, 1)
  return static_cast<float>(Mix(i * 0x100000001B3ull + seed) >> 40) * (1.0f / 16777216.0f);
}

std::vector<json> TimeFadeLinkPipeline(int reps) {
  std::vector<json> out;
  for (const PeerShape& s : kPeerShapes) {
    core::Tensor features(s.c, s.h, s.w), confidence(1, s.h, s.w);
    for (int64_t i = 0; i < features.size(); ++i) features.data()[i] = 4.0f * Unit(i, 1) - 2.0f;
    for (int64_t i = 0; i < confidence.size(); ++i) confidence.data()[i] = Unit(i, 2);
    core::RowMatrixXf enc(16, s.c), dec(s.c, 16);
    for (int64_t i = 0; i < enc.size(); ++i) enc.data()[i] = (Unit(i, 3) - 0.5f) * 0.125f;
    for (int64_t i = 0; i < dec.size(); ++i) dec.data()[i] = (Unit(i, 4) - 0.5f) * 0.5f;
    auto comp = model::LinearCompressor::FromWeights(enc, Eigen::VectorXf::Zero(16), dec,
                                                    Eigen::VectorXf::Zero(s.c));
    if (!comp.ok()) continue;
    core::BevGrid grid;
    grid.x_min = -0.8f * s.w;
    grid.x_max = 0.8f * s.w;
    grid.y_min = -0.8f * s.h;
    grid.y_max = 0.8f * s.h;
    codec::MessageMeta meta;
    meta.grid = grid;
    codec::Decoder decoder(codec::DecoderOptions{comp.value().get()});
    codec::DenseMessage dense;
    codec::SparseMessage sparse;
    std::vector<uint8_t> msg;
    for (float r : kPeerRatios) {
      codec::EncoderOptions o;
      o.policy = codec::Policy::kTopK;
      o.ratio = r;
      o.quant = codec::Quant::kFp16;
      o.compressor = comp.value().get();
      auto encoder = codec::Encoder::Create(o);
      if (!encoder.ok()) continue;
      codec::EncodeInput in{features, confidence, {}, {}, {}};
      codec::EncodeStats stats;
      std::vector<double> te, td, ts;
      bool ok = true;
      for (int i = 0; i < reps + 5 && ok; ++i) {
        auto t0 = Clock::now();
        ok = encoder.value()->Encode(in, meta, &msg, &stats).ok();
        const double e = Seconds(t0) * 1e6;
        t0 = Clock::now();
        ok = ok && decoder.DecodeDense(msg, &dense, codec::Channels::kExpanded).ok();
        const double d = Seconds(t0) * 1e6;
        t0 = Clock::now();
        ok = ok && decoder.DecodeSparse(msg, &sparse, codec::Channels::kExpanded).ok();
        const double sp = Seconds(t0) * 1e6;
        if (i >= 5) {
          te.push_back(e);
          td.push_back(d);
          ts.push_back(sp);
        }
      }
      if (!ok) continue;
      out.push_back({{"suite", "peer"}, {"kind", "fadelink"}, {"shape", s.name},
                     {"c", s.c}, {"h", s.h}, {"w", s.w}, {"ratio", r}, {"k", stats.k},
                     {"bytes", msg.size()}, {"threads", 1}, {"reps", reps},
                     {"encode_us", Median(te)}, {"decode_dense_us", Median(td)},
                     {"decode_sparse_us", Median(ts)}});
    }
  }
  return out;
}

// ---------------------------------------------------------------------------------------------
// Files.

std::string PythonDir() {
  if (const char* env = std::getenv("FADELINK_BENCH_PYTHON_DIR")) return env;
  std::error_code ec;
  if (fs::exists(FADELINK_BENCH_PYTHON_INSTALL_DIR "/plot_report.py", ec)) return FADELINK_BENCH_PYTHON_INSTALL_DIR;
  return FADELINK_BENCH_PYTHON_SOURCE_DIR;
}

std::string CsvCell(const json& v) {
  std::string s;
  if (v.is_string()) {
    s = v.get<std::string>();
  } else if (v.is_null()) {
    return "";
  } else {
    s = v.dump();
  }
  if (s.find_first_of(",\"\n") == std::string::npos) return s;
  std::string q = "\"";
  for (char c : s) {
    if (c == '"') q += '"';
    q += c;
  }
  return q + "\"";
}

// Keys in order of first appearance over the records.
std::vector<std::string> Columns(const std::vector<json>& records, bool scalars_only) {
  std::vector<std::string> cols;
  std::set<std::string> seen;
  for (const json& r : records) {
    for (auto it = r.begin(); it != r.end(); ++it) {
      if (scalars_only && (it.value().is_array() || it.value().is_object())) continue;
      if (seen.insert(it.key()).second) cols.push_back(it.key());
    }
  }
  return cols;
}

void WriteCsv(const fs::path& path, const std::vector<json>& records) {
  std::ofstream f(path);
  const std::vector<std::string> cols = Columns(records, false);
  for (size_t i = 0; i < cols.size(); ++i) f << (i ? "," : "") << CsvCell(cols[i]);
  f << "\n";
  for (const json& r : records) {
    for (size_t i = 0; i < cols.size(); ++i) {
      f << (i ? "," : "");
      if (r.contains(cols[i])) f << CsvCell(r[cols[i]]);
    }
    f << "\n";
  }
}

std::string Fmt(const json& v) {
  if (v.is_number_float()) {
    const double d = v.get<double>();
    char buf[48];
    if (d != 0 && (std::abs(d) >= 1e7 || std::abs(d) < 1e-3)) {
      std::snprintf(buf, sizeof buf, "%.3g", d);
    } else if (std::abs(d) >= 100) {
      std::snprintf(buf, sizeof buf, "%.0f", d);
    } else {
      std::snprintf(buf, sizeof buf, "%.3g", d);
    }
    return buf;
  }
  if (v.is_string()) {
    std::string s = v.get<std::string>();
    std::replace(s.begin(), s.end(), '|', '/');
    return s;
  }
  if (v.is_null()) return "";
  return v.dump();
}

std::string Num(double v, const char* format = "%.1f") {
  char buf[48];
  std::snprintf(buf, sizeof buf, format, v);
  return buf;
}

// Nested objects one level deep become "outer.inner" fields (the transport suite nests its
// latency summaries); arrays are dropped.
json Flatten(const json& r) {
  json out = json::object();
  for (auto it = r.begin(); it != r.end(); ++it) {
    if (it.value().is_object()) {
      for (auto in = it.value().begin(); in != it.value().end(); ++in) {
        if (!in.value().is_structured()) out[it.key() + "." + in.key()] = in.value();
      }
    } else if (!it.value().is_array()) {
      out[it.key()] = it.value();
    }
  }
  return out;
}

// A generic Markdown table of the records' scalar fields (at most max_rows rows, max_cols columns).
std::string MarkdownTable(const std::vector<json>& raw, size_t max_rows, size_t max_cols,
                          const std::set<std::string>& drop = {"suite"}) {
  std::vector<json> records;
  for (const json& r : raw) records.push_back(Flatten(r));
  std::vector<std::string> cols;
  for (const std::string& c : Columns(records, true)) {
    if (!drop.count(c) && cols.size() < max_cols) cols.push_back(c);
  }
  if (cols.empty()) return "";
  std::ostringstream md;
  md << "|";
  for (const auto& c : cols) md << " " << c << " |";
  md << "\n|";
  for (size_t i = 0; i < cols.size(); ++i) md << "---|";
  md << "\n";
  for (size_t i = 0; i < records.size() && i < max_rows; ++i) {
    md << "|";
    for (const auto& c : cols) md << " " << (records[i].contains(c) ? Fmt(records[i][c]) : "") << " |";
    md << "\n";
  }
  if (records.size() > max_rows) md << "\n(" << records.size() - max_rows << " more rows in the CSV)\n";
  return md.str();
}

std::string ReadText(const fs::path& path) {
  std::ifstream f(path);
  std::ostringstream s;
  s << f.rdbuf();
  return s.str();
}

std::string CpuModel() {
  std::ifstream f("/proc/cpuinfo");
  std::string line;
  while (std::getline(f, line)) {
    if (line.rfind("model name", 0) == 0) {
      const size_t colon = line.find(':');
      if (colon != std::string::npos) return line.substr(colon + 2);
    }
  }
  return "unknown CPU";
}

// ---------------------------------------------------------------------------------------------
// The run.

struct SuiteRun {
  std::string name;
  std::string status;  // ok, failed, timeout, interrupted, not registered, skipped, no --json
  std::string detail;
  double seconds = 0;
  bool quick_flag = false;
  std::string quick_args;  // what quick mode passed
  size_t records = 0, other_lines = 0;
};

struct Run {
  Options opt;
  fs::path dir;
  Clock::time_point start = Clock::now();
  std::vector<SuiteRun> suites;
  std::vector<json> records;  // every JSON line, each with a "suite"
  std::vector<std::string> notes;
  std::vector<json> by_suite(const std::string& suite) const {
    std::vector<json> out;
    for (const json& r : records) {
      if (r.value("suite", "") == suite) out.push_back(r);
    }
    return out;
  }
};

// Remaining seconds of the quick budget, keeping `reserve_s` for what follows.
double QuickTimeout(const Run& run, size_t suites_left, double reserve_s) {
  const double left = run.opt.budget_s - Seconds(run.start) - reserve_s;
  const double share = left / static_cast<double>(std::max<size_t>(suites_left, 1));
  // A suite may use up to 1.6x its fair share: a fast suite before it leaves time over.
  return std::clamp(std::min(left, 1.6 * share), 3.0, 40.0);
}

void RunSuites(CLI::App& bench, Run* run) {
  std::vector<std::string> registered;
  for (const CLI::App* sub : bench.get_subcommands([](const CLI::App*) { return true; })) {
    if (sub->get_name() != "all") registered.push_back(sub->get_name());
  }
  std::vector<std::string> order;
  for (const std::string& s : kSuiteOrder) {
    if (std::find(registered.begin(), registered.end(), s) != registered.end()) order.push_back(s);
  }
  for (const std::string& s : registered) {
    if (std::find(order.begin(), order.end(), s) == order.end()) order.push_back(s);
  }
  for (const std::string& s : kExpected) {
    if (std::find(registered.begin(), registered.end(), s) == registered.end()) {
      run->suites.push_back({s, "not registered", "this fadelink binary has no `bench " + s + "`", 0, false, "", 0, 0});
    }
  }
  auto wanted = [&](const std::string& s) {
    if (!run->opt.only.empty() && std::find(run->opt.only.begin(), run->opt.only.end(), s) == run->opt.only.end()) return false;
    return std::find(run->opt.skip.begin(), run->opt.skip.end(), s) == run->opt.skip.end();
  };
  std::vector<std::string> todo;
  for (const std::string& s : order) {
    if (wanted(s)) {
      todo.push_back(s);
    } else {
      run->suites.push_back({s, "skipped", "left out by --only / --skip", 0, false, "", 0, 0});
    }
  }
  const std::string self = SelfExe();
  Progress progress(run->start);
  // The peer, plotting and the report need about this much of the quick budget at the end.
  const double reserve_s = run->opt.no_peer ? 10.0 : 28.0;
  for (size_t i = 0; i < todo.size(); ++i) {
    const std::string& name = todo[i];
    SuiteRun sr;
    sr.name = name;
    if (g_interrupted) {
      sr.status = "interrupted";
      run->suites.push_back(sr);
      continue;
    }
    // Which options the suite has: read from its own --help.
    std::string help;
    RunChild({self, "bench", name, "--help"}, 10.0, "", [&](const std::string& l) { help += l + "\n"; }, nullptr);
    const bool has_json = help.find("--json") != std::string::npos;
    sr.quick_flag = run->opt.quick && help.find("--quick") != std::string::npos;
    if (!has_json) {
      sr.status = "no --json";
      sr.detail = "the suite has no --json option; its figures cannot be collected";
      run->suites.push_back(sr);
      continue;
    }
    std::vector<std::string> argv = {self, "bench", name, "--json"};
    std::string quick_args;
    if (sr.quick_flag) {
      argv.push_back("--quick");
      quick_args = "--quick";
    } else if (run->opt.quick && kQuickFallback.count(name)) {
      for (const auto& [flag, value] : kQuickFallback.at(name)) {
        if (help.find(flag + " ") == std::string::npos && help.find(flag + "\n") == std::string::npos) continue;
        argv.push_back(flag);
        if (!value.empty()) argv.push_back(value);
        quick_args += (quick_args.empty() ? "" : " ") + flag + (value.empty() ? "" : " " + value);
      }
    }
    sr.quick_args = quick_args;
    const double timeout = run->opt.quick ? QuickTimeout(*run, todo.size() - i, reserve_s)
                                          : run->opt.suite_timeout_s;
    progress.Start(static_cast<int>(i + 1), static_cast<int>(todo.size()), name,
                   (!quick_args.empty() ? quick_args : (run->opt.quick ? "(no --quick option)" : "")) +
                       " timeout " + Num(timeout, "%.0f") + " s");
    const fs::path log = run->dir / ("logs/" + name + ".stderr.log");
    std::ofstream other(run->dir / ("logs/" + name + ".stdout.txt"));
    const ChildResult cr = RunChild(
        argv, timeout, log.string(),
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
    if (cr.spawn_failed) {
      sr.status = "failed";
      sr.detail = "could not start " + self;
    } else if (cr.interrupted) {
      sr.status = "interrupted";
      sr.detail = "Ctrl-C / SIGTERM; records so far kept";
    } else if (cr.timed_out) {
      sr.status = "timeout";
      sr.detail = "stopped after " + Num(timeout, "%.0f") + " s" +
                  (run->opt.quick && !sr.quick_flag ? " (the suite has no --quick option" +
                   (quick_args.empty() ? std::string(")") : "; ran with " + quick_args + ")") : "") +
                  "; records so far kept";
    } else if (cr.exit_code == 0) {
      sr.status = "ok";
    } else {
      sr.status = "failed";
      sr.detail = cr.signal ? "killed by signal " + std::to_string(cr.signal)
                            : "exit code " + std::to_string(cr.exit_code);
      // The suite's last stderr line usually says why.
      std::string tail = ReadText(log);
      while (!tail.empty() && (tail.back() == '\n' || tail.back() == '\r')) tail.pop_back();
      const size_t nl = tail.rfind('\n');
      tail = nl == std::string::npos ? tail : tail.substr(nl + 1);
      if (tail.size() > 160) tail = tail.substr(0, 160) + "...";
      if (!tail.empty()) sr.detail += ": " + tail;
    }
    progress.End(sr.status, sr.seconds);
    run->suites.push_back(sr);
  }
}

void RunPeer(Run* run) {
  const int reps = run->opt.quick ? 20 : 200;
  std::fprintf(stderr, "[peer] FadeLink codec pipeline, %d reps per shape and ratio...\n", reps);
  for (json& j : TimeFadeLinkPipeline(reps)) run->records.push_back(std::move(j));
  const std::string script = PythonDir() + "/codec_peer.py";
  std::vector<std::string> argv = {run->opt.python, script, "--threads", "1", "--reps",
                                   std::to_string(reps)};
  std::fprintf(stderr, "[peer] PyTorch (%s) on the same shapes, 1 thread...\n", run->opt.python.c_str());
  size_t got = 0;
  const ChildResult cr = RunChild(argv, run->opt.quick ? 40.0 : 600.0,
                                  (run->dir / "logs/peer.stderr.log").string(),
                                  [&](const std::string& line) {
                                    json j = json::parse(line, nullptr, false);
                                    if (!j.is_object()) return;
                                    if (!j.contains("suite")) j["suite"] = "peer";
                                    run->records.push_back(std::move(j));
                                    ++got;
                                  },
                                  nullptr);
  SuiteRun sr;
  sr.name = "peer";
  sr.seconds = cr.seconds;
  sr.records = got;
  bool skipped = false;
  for (const json& r : run->by_suite("peer")) {
    if (r.value("kind", "") == "skipped") {
      skipped = true;
      sr.detail = r.value("reason", "");
    }
  }
  if (cr.spawn_failed) {
    sr.status = "skipped";
    sr.detail = run->opt.python + " could not be started";
  } else if (skipped) {
    sr.status = "skipped";
  } else if (cr.timed_out) {
    sr.status = "timeout";
  } else {
    sr.status = cr.exit_code == 0 ? "ok" : "failed";
    if (cr.exit_code != 0) sr.detail = "exit code " + std::to_string(cr.exit_code) + " (see logs/peer.stderr.log)";
  }
  run->suites.push_back(sr);
}

// Joins FadeLink's and PyTorch's figures per shape and ratio; ratio > 1: FadeLink is faster.
std::vector<json> PeerComparison(const Run& run) {
  std::vector<json> out;
  const std::vector<json> peer = run.by_suite("peer");
  for (const json& f : peer) {
    if (f.value("kind", "") != "fadelink") continue;
    for (const json& t : peer) {
      if (t.value("kind", "") != "torch" || t.value("shape", "") != f.value("shape", "") ||
          std::abs(t.value("ratio", 0.0) - f.value("ratio", 0.0)) > 1e-6) {
        continue;
      }
      json c = {{"shape", f["shape"]}, {"ratio", f["ratio"]}, {"k", f["k"]}};
      for (const char* stage : {"encode_us", "decode_dense_us", "decode_sparse_us"}) {
        const double a = f.value(stage, 0.0), b = t.value(stage, 0.0);
        c[std::string("fadelink_") + stage] = a;
        c[std::string("torch_") + stage] = b;
        c[std::string("speedup_") + stage] = a > 0 ? b / a : 0.0;
      }
      // The codec suite's nearest figure (fadelead, C' = 16, fp16, same shape and ratio: the
      // density-refined ranking instead of plain top-k), for reference.
      for (const json& r : run.by_suite("codec")) {
        const std::string shape = r.value("shape", "");
        const bool same_shape = shape.find(std::to_string(f.value("h", 0)) + "x" + std::to_string(f.value("w", 0))) != std::string::npos ||
                                shape == f.value("shape", "");
        if (same_shape && r.value("policy", "") == "fadelead" && r.value("quant", "") == "fp16" &&
            r.value("coded_channels", 0) == 16 &&
            std::abs(r.value("ratio", 0.0) - f.value("ratio", 0.0)) < 1e-6 && r.contains("encode_us")) {
          c["codec_suite_encode_us"] = r["encode_us"];
          if (r.contains("decode_dense_us")) c["codec_suite_decode_dense_us"] = r["decode_dense_us"];
          break;
        }
      }
      out.push_back(std::move(c));
    }
  }
  return out;
}

// Codec throughput as GB/s of memory touched against the floor measured in this run.
std::vector<json> CodecVsFloor(const Run& run, const json& floor) {
  std::vector<json> out;
  if (floor.is_null()) return out;
  for (const json& r : run.by_suite("codec")) {
    if (!r.contains("encode_us") || !r.contains("shape") || !r.contains("k")) continue;
    if (r.value("policy", "") == "none") continue;  // sends nothing: no throughput to speak of
    int c = 0, h = 0, w = 0;
    if (std::sscanf(r.value("shape", "").c_str(), "%dx%dx%d", &c, &h, &w) != 3) {
      // Shapes named like "opv2v" carry their dimensions elsewhere.
      c = r.value("c", r.value("channels", 0));
      h = r.value("h", r.value("height", 0));
      w = r.value("w", r.value("width", 0));
    }
    if (c <= 0 || h <= 0 || w <= 0) continue;
    const double k = r.value("k", 0.0), bytes = r.value("bytes", 0.0);
    const double cells = static_cast<double>(h) * w;
    // Encode reads the confidence and density planes, gathers k cells of C fp32 and writes the message.
    const double enc_bytes = 2 * cells * 4 + k * c * 4 + bytes;
    // Dense decode writes the C x H x W map and the mask; sparse decode writes k cells.
    const double dense_bytes = static_cast<double>(c) * cells * 4 + cells * 4 + bytes;
    json o = {{"shape", r["shape"]}, {"policy", r.value("policy", "")}, {"ratio", r.value("ratio", 0.0)},
              {"quant", r.value("quant", "")}, {"coded_channels", r.value("coded_channels", c)}, {"bytes", bytes}};
    auto gbps = [](double b, double us) { return us > 0 ? b / (us * 1e-6) / 1e9 : 0.0; };
    const double enc = gbps(enc_bytes, r.value("encode_us", 0.0));
    o["encode_gbps"] = enc;
    o["encode_of_read_floor"] = enc / floor.value("read_gbps", 1.0);
    if (r.contains("decode_sparse_us")) {
      // Sparse decode reads the message and writes k cells of C' fp32 plus their indices.
      const double cp = r.value("coded_channels", c);
      const double d = gbps(bytes + k * cp * 4 + k * 4, r.value("decode_sparse_us", 0.0));
      o["decode_sparse_gbps"] = d;
      o["decode_sparse_of_memcpy_floor"] = d / floor.value("memcpy_gbps", 1.0);
    }
    if (r.contains("decode_dense_us")) {
      const double d = gbps(dense_bytes, r.value("decode_dense_us", 0.0));
      o["decode_dense_gbps"] = d;
      o["decode_dense_of_fill_floor"] = d / floor.value("fill_gbps", 1.0);
    }
    out.push_back(std::move(o));
  }
  return out;
}

void RunPlots(Run* run) {
  const std::string script = PythonDir() + "/plot_report.py";
  std::fprintf(stderr, "[plots] %s\n", script.c_str());
  std::string out_text;
  const ChildResult cr = RunChild({run->opt.python, script, "--results", (run->dir / "results.jsonl").string(),
                                   "--out", run->dir.string()},
                                  run->opt.quick ? 40.0 : 300.0, (run->dir / "logs/plots.stderr.log").string(),
                                  [&](const std::string& l) { out_text += l + "\n"; }, nullptr);
  if (cr.spawn_failed || cr.exit_code != 0) {
    run->notes.push_back("Plots were not drawn: " + run->opt.python + " " + script +
                         (cr.timed_out ? " timed out" : " failed (exit " + std::to_string(cr.exit_code) + ")") +
                         "; see logs/plots.stderr.log. The tables below carry the same figures.");
  }
}

// The plots the script drew, by id, from plots.json.
std::map<std::string, json> PlotIndex(const fs::path& dir) {
  std::map<std::string, json> out;
  std::ifstream f(dir / "plots.json");
  if (!f) return out;
  const json j = json::parse(f, nullptr, false);
  if (!j.is_object() || !j.contains("plots")) return out;
  for (const json& p : j["plots"]) out[p.value("id", "")] = p;
  return out;
}

void Plot(std::ostringstream& md, const std::map<std::string, json>& plots, const std::string& id,
          const std::string& missing) {
  auto it = plots.find(id);
  if (it != plots.end() && it->second.value("file", "") != "") {
    md << "![" << it->second.value("title", id) << "](" << it->second.value("file", "") << ")\n\n";
    if (it->second.contains("note")) md << it->second.value("note", "") << "\n\n";
  } else if (it != plots.end()) {
    md << "_Plot omitted: " << it->second.value("note", missing) << "_\n\n";
  } else {
    md << "_Plot omitted: " << missing << "_\n\n";
  }
}

std::string SuiteTable(const Run& run) {
  std::ostringstream md;
  md << "| suite | status | time (s) | records | quick options | detail |\n|---|---|---|---|---|---|\n";
  for (const SuiteRun& s : run.suites) {
    md << "| " << s.name << " | " << s.status << " | " << Num(s.seconds) << " | " << s.records << " | "
       << s.quick_args << " | " << s.detail << " |\n";
  }
  return md.str();
}

void WriteReport(Run* run, const json& floor, double total_s) {
  const auto plots = PlotIndex(run->dir);
  std::ostringstream md;
  md << "# FadeLink benchmark report\n\n";
  md << "- Run: " << UtcStamp("%Y-%m-%d %H:%M:%S UTC") << ", mode **" << (run->opt.quick ? "quick" : "full")
     << "**, " << Num(total_s) << " s in all\n";
  md << "- Machine: " << CpuModel() << ", " << std::thread::hardware_concurrency() << " hardware threads\n";
  md << "- Files: `results.jsonl` (every record), one CSV per suite, PNG plots, `logs/` (each suite's stderr)\n";
  md << "- Regenerate: `fadelink bench all" << (run->opt.quick ? " --quick" : "") << " --out DIR`\n\n";
  for (const std::string& n : run->notes) md << "> " << n << "\n\n";
  md << "## Suites\n\n" << SuiteTable(*run) << "\n";

  // Bandwidth.
  md << "## Bytes per frame per method\n\n";
  const std::vector<json> bw = run->by_suite("bandwidth");
  std::vector<json> methods, relations;
  std::string on_air_source;
  for (const json& r : bw) {
    const std::string kind = r.value("kind", "");
    if (kind == "method") methods.push_back(r);
    if (kind == "relation") relations.push_back(r);
    if (kind == "limit") on_air_source = r.value("on_air_source", "");
  }
  if (methods.empty()) {
    md << "_The bandwidth suite gave no figures (see the suites table)._\n\n";
  } else {
    Plot(md, plots, "bandwidth", "no plot");
    md << "Measured from real messages on the simulated scene (codec messages, packed points, packed "
          "boxes); on-air bytes from " << on_air_source << ". The 28 Mbit/s line is 350,000 bytes per "
          "100 ms frame.\n\n";
    md << "| dataset | shape | method | ratio | payload bytes | on-air bytes | radio frames | what is sent |\n"
          "|---|---|---|---|---|---|---|---|\n";
    for (const json& m : methods) {
      md << "| " << m.value("dataset_name", "") << " | " << m.value("shape", "") << " | " << m.value("method", "")
         << " | " << (m.value("ratio", 0.0) > 0 ? Num(m.value("ratio", 0.0) * 100, "%.0f%%") : "-") << " | "
         << Num(m.value("payload_bytes", 0.0), "%.0f") << " | " << Num(m.value("on_air_bytes", 0.0), "%.0f")
         << " | " << Num(m.value("radio_frames", 0.0), "%.0f") << " | " << Fmt(m.value("what", "")) << " |\n";
    }
    md << "\n";
  }
  md << "## Bandwidth relation\n\n";
  md << "The paper's relation V2VNet = V2XViT = AttFuse > When2Com > Early > 28 Mbit/s > Where2Comm = CORE > "
        "CoSDH = FadeLead > Late, checked on on-air bytes per dataset shape and ratio (\"=\" holds "
        "approximately when within x1.25).\n\n";
  if (relations.empty()) {
    md << "_No relation records (the bandwidth suite did not run)._\n\n";
  } else {
    // One row per link, one column per dataset and ratio.
    std::vector<std::string> keys, links;
    std::map<std::string, std::map<std::string, json>> cell;
    for (const json& r : relations) {
      const std::string key = r.value("dataset", "") + " " + Num(r.value("ratio", 0.0) * 100, "%.0f%%");
      const std::string link = r.value("link", "");
      if (std::find(keys.begin(), keys.end(), key) == keys.end()) keys.push_back(key);
      if (std::find(links.begin(), links.end(), link) == links.end()) links.push_back(link);
      cell[link][key] = r;
    }
    md << "| link |";
    for (const auto& k : keys) md << " " << k << " |";
    md << "\n|---|";
    for (size_t i = 0; i < keys.size(); ++i) md << "---|";
    md << "\n";
    for (const auto& l : links) {
      md << "| " << l << " |";
      for (const auto& k : keys) {
        const json& r = cell[l][k];
        const std::string v = r.value("verdict", "");
        md << " " << (v == "holds" || v == "holds exactly" ? "holds" : v == "holds approximately" ? "~ (x" + Num(r.value("factor", 0.0), "%.4f") + ")"
                      : v == "fails" ? "**fails** (x" + Num(r.value("factor", 0.0), "%.2f") + ")" : v)
           << " |";
      }
      md << "\n";
    }
    md << "\nWhere it does not hold, and why:\n\n";
    std::map<std::string, std::vector<std::string>> fails;
    std::map<std::string, std::string> explain;
    for (const json& r : relations) {
      if (r.value("verdict", "") != "fails") continue;
      fails[r.value("link", "")].push_back(r.value("dataset", "") + " " + Num(r.value("ratio", 0.0) * 100, "%.0f%%") +
                                           ": " + r.value("why", ""));
      explain[r.value("link", "")] = r.value("explain", "");
    }
    if (fails.empty()) md << "- It holds everywhere.\n";
    for (const auto& [link, where] : fails) {
      md << "- **" << link << "**: " << explain[link] << ". ";
      for (size_t i = 0; i < where.size(); ++i) md << (i ? "; " : "") << where[i];
      md << ".\n";
    }
    md << "\n";
  }

  // Detection.
  md << "## AP against bytes per frame\n\n";
  Plot(md, plots, "ap_vs_bytes", "the detection suite gave no records");
  const std::vector<json> det = run->by_suite("detection");
  if (!det.empty()) md << MarkdownTable(det, 60, 12, {"suite", "_suite_run"}) << "\n";

  // Transport.
  md << "## Latency distributions\n\n";
  Plot(md, plots, "latency_cdf", "the transport suite gave no latency records");
  md << "## Capacity: agents at 10 Hz within 28 Mbit/s\n\n";
  std::vector<json> capacity, transport_other;
  for (const json& r : run->by_suite("transport")) {
    const std::string tag = r.value("test", "") + r.value("kind", "") + r.value("bench", "") + r.value("what", "");
    if (tag.find("capacity") != std::string::npos) {
      capacity.push_back(r);
    } else {
      transport_other.push_back(r);
    }
  }
  Plot(md, plots, "capacity", "no capacity records from the transport suite");
  if (!capacity.empty()) md << MarkdownTable(capacity, 40, 12, {"suite", "_suite_run"}) << "\n";
  std::vector<json> latency;
  for (const json& r : transport_other) {
    if (r.value("test", "") == "latency") latency.push_back(r);
  }
  if (!latency.empty()) {
    // One row per message kind: p50 / p99 of each path the record summarises.
    md << "| kind | bytes | path | n | p50 ms | p95 ms | p99 ms |\n|---|---|---|---|---|---|---|\n";
    for (const json& r : latency) {
      for (auto it = r.begin(); it != r.end(); ++it) {
        if (!it.value().is_object() || !it.value().contains("p50_ms")) continue;
        const json& l = it.value();
        md << "| " << Fmt(r.value("kind", json())) << " " << Fmt(r.value("fadelink_publish", json())) << " | "
           << Fmt(r.value("bytes", json())) << " | " << it.key() << " | " << Fmt(l.value("n", json())) << " | "
           << Fmt(l.value("p50_ms", json())) << " | " << Fmt(l.value("p95_ms", json())) << " | "
           << Fmt(l.value("p99_ms", json())) << " |\n";
      }
      if (r.contains("p50_ratio")) {
        md << "| " << Fmt(r.value("kind", json())) << " " << Fmt(r.value("fadelink_publish", json()))
           << " | | FadeLink / bare DDS p50 | | " << Fmt(r["p50_ratio"]) << " | | |\n";
      }
    }
    md << "\n";
  }
  std::vector<json> transport_rest;
  for (const json& r : transport_other) {
    if (r.value("test", "") != "latency") transport_rest.push_back(r);
  }
  if (!transport_rest.empty()) {
    std::vector<json> slim;
    for (json r : transport_rest) {
      for (auto it = r.begin(); it != r.end();) it = it.value().is_array() ? r.erase(it) : std::next(it);
      slim.push_back(r);
    }
    md << "Transport figures:\n\n" << MarkdownTable(slim, 40, 14, {"suite", "_suite_run"}) << "\n";
  }

  // Codec against the floor.
  md << "## Codec throughput against the memory-bandwidth floor\n\n";
  if (!floor.is_null()) {
    md << "Measured in this run on one core, best of many repeats. The floor: buffers of the dense OPV2V map's size ("
       << Num(floor.value("bytes", 0.0) / 1e6, "%.2f") << " MB), reused as the codec reuses its own: memcpy "
       << Num(floor.value("memcpy_gbps", 0.0), "%.1f") << " GB/s, streaming read " << Num(floor.value("read_gbps", 0.0), "%.1f")
       << " GB/s, zero fill " << Num(floor.value("fill_gbps", 0.0), "%.1f") << " GB/s. DRAM (" << floor.value("dram_bytes", 0) / (1 << 20)
       << " MiB buffers): memcpy " << Num(floor.value("dram_memcpy_gbps", 0.0), "%.1f") << ", read "
       << Num(floor.value("dram_read_gbps", 0.0), "%.1f") << ", fill " << Num(floor.value("dram_fill_gbps", 0.0), "%.1f")
       << " GB/s.\n\n";
  }
  Plot(md, plots, "codec_floor", "the codec suite gave no timing records");
  const std::vector<json> vs_floor = CodecVsFloor(*run, floor);
  if (!vs_floor.empty()) {
    md << "Encode counts the confidence and density planes read, the k x C fp32 values gathered and the "
          "message written; dense decode counts the C x H x W map and mask written plus the message read. "
          "`*_of_*_floor` is the fraction of the floor reached (1.0 = memory bound).\n\n";
    std::vector<json> sel;
    for (const json& r : vs_floor) {
      if (r.value("quant", "") == "fp16") sel.push_back(r);
    }
    md << MarkdownTable(sel.empty() ? vs_floor : sel, 60, 12) << "\n";
  }

  // PyTorch peer.
  md << "## PyTorch peer of the codec pipeline\n\n";
  const std::vector<json> cmp = PeerComparison(*run);
  std::string peer_note;
  for (const json& r : run->by_suite("peer")) {
    if (r.value("kind", "") == "skipped") peer_note = r.value("reason", "");
    if (r.value("kind", "") == "torch_info") {
      md << "PyTorch " << r.value("torch", "") << " (" << r.value("python", "") << "), "
         << r.value("threads", 0) << " thread(s); FadeLink 1 thread.\n\n";
    }
  }
  if (cmp.empty()) {
    md << "_No comparison: " << (peer_note.empty() ? "the peer did not run (see the suites table)" : peer_note) << "._\n\n";
  } else {
    md << "The same pipeline on both sides: top-k cells by a given confidence, gather, 1x1 compression "
          "256 -> 16, fp16; decode: fp32, 1x1 back to 256, scatter onto the zeroed dense map (sparse: no "
          "scatter). FadeLink also writes and checks its wire format (index coding, header, XXH3), which "
          "the PyTorch side does not. Medians in microseconds; speed-up = PyTorch / FadeLink.\n\n";
    md << "| shape | ratio | k | encode FadeLink | encode PyTorch | speed-up | dense decode FadeLink | dense "
          "decode PyTorch | speed-up | sparse decode FadeLink | sparse decode PyTorch | speed-up |\n"
          "|---|---|---|---|---|---|---|---|---|---|---|---|\n";
    for (const json& c : cmp) {
      md << "| " << c.value("shape", "") << " | " << Num(c.value("ratio", 0.0) * 100, "%.0f%%") << " | " << c.value("k", 0);
      for (const char* s : {"encode_us", "decode_dense_us", "decode_sparse_us"}) {
        md << " | " << Num(c.value(std::string("fadelink_") + s, 0.0)) << " | "
           << Num(c.value(std::string("torch_") + s, 0.0)) << " | "
           << Num(c.value(std::string("speedup_") + s, 0.0), "%.2fx");
      }
      md << " |\n";
    }
    md << "\n";
  }

  // Everything else, generically.
  md << "## Other suites\n\n";
  for (const SuiteRun& s : run->suites) {
    if (s.name == "bandwidth" || s.name == "detection" || s.name == "transport" || s.name == "peer") continue;
    std::vector<json> recs = run->by_suite(s.name);
    if (recs.empty()) continue;
    for (json& r : recs) {
      for (auto it = r.begin(); it != r.end();) it = it.value().is_array() ? r.erase(it) : std::next(it);
    }
    md << "### " << s.name << "\n\n" << MarkdownTable(recs, 40, 14, {"suite", "_suite_run"}) << "\n";
  }
  std::ofstream(run->dir / "report.md") << md.str();
}

int RunAll(CLI::App& bench, Options opt) {
  Run run;
  run.opt = opt;
  if (opt.out.empty()) {
    const fs::path root = "results/bench";
    run.dir = root / UtcStamp("%Y%m%dT%H%M%SZ");
  } else {
    run.dir = opt.out;
  }
  std::error_code ec;
  fs::create_directories(run.dir / "logs", ec);
  if (ec) {
    std::fprintf(stderr, "bench all: cannot create %s: %s\n", run.dir.c_str(), ec.message().c_str());
    return 1;
  }
  if (opt.out.empty()) {
    const fs::path latest = run.dir.parent_path() / "latest";
    fs::remove(latest, ec);
    fs::create_directory_symlink(run.dir.filename(), latest, ec);
  }
  struct sigaction sa {};
  sa.sa_handler = OnSignal;
  sigaction(SIGINT, &sa, nullptr);
  sigaction(SIGTERM, &sa, nullptr);
  std::fprintf(stderr, "bench all (%s) -> %s\n", opt.quick ? "quick" : "full", run.dir.c_str());

  std::fprintf(stderr, "[floor] memory bandwidth...\n");
  const MemoryFloor mf = MeasureMemoryFloor(opt.quick);
  const json floor = {{"suite", "all"}, {"kind", "memory_floor"}, {"bytes", mf.bytes},
                      {"memcpy_gbps", mf.memcpy_gbps}, {"read_gbps", mf.read_gbps}, {"fill_gbps", mf.fill_gbps},
                      {"dram_bytes", mf.dram_bytes}, {"dram_memcpy_gbps", mf.dram_memcpy_gbps},
                      {"dram_read_gbps", mf.dram_read_gbps}, {"dram_fill_gbps", mf.dram_fill_gbps}};
  run.records.push_back(floor);

  RunSuites(bench, &run);
  if (!opt.no_peer && !g_interrupted) RunPeer(&run);
  for (const SuiteRun& s : run.suites) {
    run.records.push_back({{"suite", "all"}, {"kind", "suite_run"}, {"name", s.name}, {"status", s.status},
                           {"detail", s.detail}, {"seconds", s.seconds}, {"records", s.records},
                           {"quick_flag", s.quick_flag}, {"quick_args", s.quick_args}});
  }
  for (const json& c : PeerComparison(run)) {
    json r = c;
    r["suite"] = "peer";
    r["kind"] = "comparison";
    run.records.push_back(std::move(r));
  }
  for (const json& c : CodecVsFloor(run, floor)) {
    json r = c;
    r["suite"] = "all";
    r["kind"] = "codec_vs_floor";
    run.records.push_back(std::move(r));
  }
  {
    std::ofstream f(run.dir / "results.jsonl");
    for (const json& r : run.records) f << r.dump() << "\n";
  }
  std::map<std::string, std::vector<json>> per_suite;
  for (const json& r : run.records) per_suite[r.value("suite", "unknown")].push_back(r);
  for (const auto& [suite, recs] : per_suite) {
    std::string safe = suite;
    for (char& c : safe) {
      if (!std::isalnum(static_cast<unsigned char>(c)) && c != '-' && c != '_') c = '_';
    }
    WriteCsv(run.dir / (safe + ".csv"), recs);
  }
  if (!opt.no_plots) RunPlots(&run);
  const double total = Seconds(run.start);
  WriteReport(&run, floor, total);
  std::fprintf(stderr, "bench all: %.1f s; report %s\n", total, (run.dir / "report.md").c_str());
  for (const SuiteRun& s : run.suites) {
    if (s.status != "ok") std::fprintf(stderr, "  %s: %s %s\n", s.name.c_str(), s.status.c_str(), s.detail.c_str());
  }
  std::printf("%s\n", (run.dir / "report.md").c_str());
  return g_interrupted ? 130 : 0;
}

}  // namespace

void AddAllSuite(CLI::App& bench) {
  auto opt = std::make_shared<Options>();
  CLI::App* cmd = bench.add_subcommand(
      "all", "Run every suite, the memory floor and the PyTorch peer; write JSON lines, CSV, plots and report.md");
  cmd->add_flag("--quick", opt->quick, "Quick mode: each suite's --quick, the whole run within --budget seconds");
  cmd->add_option("--out", opt->out, "Results folder (default results/bench/<UTC time>, plus results/bench/latest)");
  cmd->add_option("--only", opt->only, "Run only these suites")->delimiter(',');
  cmd->add_option("--skip", opt->skip, "Leave out these suites")->delimiter(',');
  cmd->add_option("--budget", opt->budget_s, "Quick mode: seconds for the whole run")->check(CLI::PositiveNumber);
  cmd->add_option("--suite-timeout", opt->suite_timeout_s, "Full mode: seconds per suite")->check(CLI::PositiveNumber);
  cmd->add_option("--python", opt->python, "Python with torch and matplotlib (Debian's)");
  cmd->add_flag("--no-peer", opt->no_peer, "Skip the PyTorch peer");
  cmd->add_flag("--no-plots", opt->no_plots, "Skip the plots");
  CLI::App* bench_ptr = &bench;
  cmd->callback([opt, bench_ptr] {
    const int rc = RunAll(*bench_ptr, *opt);
    if (rc != 0) throw CLI::RuntimeError(rc);
  });
}

}  // namespace fadelink::bench
