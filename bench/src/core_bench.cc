// `fadelink bench core [--json] [--repeats N] [--quick]`: the core layer's hot loops against the
// issue's targets on this machine.
//   fp16 / bf16  row conversion of a 256 x 48 x 176 feature map (8.65 MB of float) and of an
//                L2-resident 64 Ki-value row, vector and portable paths, both directions; GB/s
//                of float data (read for float -> half, written for half -> float). memcpy of
//                the same buffer is measured alongside as the memory floor. Target >= 4 GB/s.
//   conv1x1      core::Conv1x1 256 -> 16 over 48 x 176 cells (GFLOP/s, 2 * Cout * Cin * HW flops)
//                against a plain Eigen float GEMM of the same shape and a large square Eigen
//                GEMM measured in the same run. Target: within 2x of the Eigen GEMM rate.
//   warp         core::WarpAffine of a 256 x 48 x 176 map by a pairwise transform (ms).
//                Target <= 3 ms.
// Each figure is the median over --repeats timed repeats; one repeat runs the operation enough
// times to last a few milliseconds and reports the time per call. Figures, never assertions.
#include <time.h>

#include <Eigen/Core>
#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <functional>
#include <memory>
#include <nlohmann/json.hpp>
#include <numbers>
#include <random>
#include <span>
#include <string>
#include <thread>
#include <vector>

#include "bench_suites.h"
#include "cli_options.h"
#include "fadelink/core/half.h"
#include "fadelink/core/ops.h"
#include "fadelink/core/tensor.h"
#include "timing.h"

namespace fadelink::bench {
namespace {

using Clock = std::chrono::steady_clock;
using nlohmann::json;

constexpr int kC = 256, kH = 48, kW = 176;  // OPV2V BEV feature map
constexpr int kConvOut = 16;
constexpr double kFp16TargetGBps = 4.0;
constexpr double kWarpTargetMs = 3.0;
constexpr double kConvTargetRatio = 2.0;  // Eigen GEMM rate / conv1x1 rate at most this

struct CoreBenchOptions {
  bool json = false;
  bool quick = false;
  int repeats = 9;
};

// Wall-clock time per call (the figures) and this thread's CPU time per call: on a shared
// machine the two differ when the bench was descheduled, which the output then shows.
struct Timing {
  double median_s = 0, min_s = 0, max_s = 0, cpu_median_s = 0;
};

// Times `fn` per call: `repeats` repeats of as many calls as fill `min_repeat_s` (calibrated on
// a first untimed call, which also warms caches and scratch buffers).
Timing TimePerCall(int repeats, double min_repeat_s, const std::function<void()>& fn) {
  const auto t0 = Clock::now();
  fn();
  const double once = std::chrono::duration<double>(Clock::now() - t0).count();
  const int calls = std::max(1, static_cast<int>(min_repeat_s / std::max(once, 1e-9)));
  std::vector<double> per_call, cpu_per_call;
  for (int r = 0; r < repeats; ++r) {
    const double cpu_start = ThreadCpuSeconds();
    const auto start = Clock::now();
    for (int i = 0; i < calls; ++i) fn();
    per_call.push_back(std::chrono::duration<double>(Clock::now() - start).count() / calls);
    cpu_per_call.push_back((ThreadCpuSeconds() - cpu_start) / calls);
  }
  Timing t;
  t.median_s = Median(per_call);
  t.min_s = *std::min_element(per_call.begin(), per_call.end());
  t.max_s = *std::max_element(per_call.begin(), per_call.end());
  t.cpu_median_s = Median(cpu_per_call);
  return t;
}

class Reporter {
 public:
  explicit Reporter(bool json) : json_(json) {}
  // One figure: `value` in `unit`, with the raw median time per call in microseconds.
  void Figure(json record) {
    record["suite"] = "core";
    if (json_) {
      std::printf("%s\n", record.dump().c_str());
    } else {
      std::string line = "  " + record.value("bench", "") + " " + record.value("what", "");
      std::printf(
          "%-56s %9.3f %-7s (median of %d: %.1f us/call, min %.1f, max %.1f, cpu %.1f)%s\n",
          line.c_str(), record.value("value", 0.0), record.value("unit", "").c_str(),
          record.value("repeats", 0), record.value("median_us", 0.0), record.value("min_us", 0.0),
          record.value("max_us", 0.0), record.value("cpu_median_us", 0.0),
          record.contains("meets_target")
              ? (record["meets_target"].get<bool>() ? "  [target met]" : "  [TARGET MISSED]")
              : "");
    }
    std::fflush(stdout);
  }
  void Heading(const std::string& text) {
    if (!json_) std::printf("%s\n", text.c_str());
  }

 private:
  bool json_;
};

// `record` with the timing fields added.
json WithTiming(json record, const Timing& t, int repeats) {
  record.update(json{{"median_us", t.median_s * 1e6},
                     {"min_us", t.min_s * 1e6},
                     {"max_us", t.max_s * 1e6},
                     {"cpu_median_us", t.cpu_median_s * 1e6},
                     {"repeats", repeats}});
  return record;
}

// Float data that exercises normal values of both signs, like ReLU'd and raw features.
std::vector<float> RandomFloats(size_t n, uint32_t seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<float> dist(0.0f, 2.0f);
  std::vector<float> v(n);
  for (float& x : v) x = dist(rng);
  return v;
}

volatile float g_sink = 0;  // keeps results observable

void BenchConversions(const CoreBenchOptions& opt, double repeat_s, Reporter* out) {
  out->Heading("fp16 / bf16 row conversion (GB/s of float data; half path " +
               std::string(core::HalfRowPath()) + ", bf16 path " +
               std::string(core::Bf16RowPath()) + ")");
  struct Size {
    const char* name;
    size_t n;
  };
  const Size sizes[] = {{"map_256x48x176", size_t{kC} * kH * kW}, {"l2_64k", size_t{1} << 16}};
  using ToNarrow = void (*)(const float*, uint16_t*, size_t);
  using ToWide = void (*)(const uint16_t*, float*, size_t);
  struct Path {
    const char* format;
    const char* path;
    ToNarrow narrow;
    ToWide widen;
  };
  const std::string half_path(core::HalfRowPath()), bf16_path(core::Bf16RowPath());
  const Path paths[] = {
      {"fp16", half_path.c_str(), core::FloatToHalfRow, core::HalfToFloatRow},
      {"fp16", "portable", core::FloatToHalfRowPortable, core::HalfToFloatRowPortable},
      {"bf16", bf16_path.c_str(), core::FloatToBf16Row, core::Bf16ToFloatRow},
      {"bf16", "portable", core::FloatToBf16RowPortable, core::Bf16ToFloatRowPortable},
  };
  for (const Size& size : sizes) {
    const std::vector<float> in = RandomFloats(size.n, 7);
    std::vector<uint16_t> narrow(size.n);
    std::vector<float> wide(size.n), copy(size.n);
    const double float_bytes = static_cast<double>(size.n) * sizeof(float);
    const Timing memcpy_t = TimePerCall(opt.repeats, repeat_s, [&] {
      std::memcpy(copy.data(), in.data(), size.n * sizeof(float));
      g_sink = g_sink + copy[size.n / 2];
    });
    out->Figure(WithTiming(json{{"bench", "memcpy"},
                                {"what", std::string("float buffer ") + size.name},
                                {"size", size.name},
                                {"bytes", float_bytes},
                                {"value", float_bytes / memcpy_t.median_s / 1e9},
                                {"unit", "GB/s"}},
                           memcpy_t, opt.repeats));
    for (const Path& p : paths) {
      const bool is_vector = std::string(p.path) != "portable";
      for (const bool to_narrow : {true, false}) {
        const std::string direction =
            std::string(to_narrow ? "float_to_" : "") + p.format + (to_narrow ? "" : "_to_float");
        p.narrow(in.data(), narrow.data(), size.n);
        const Timing t = TimePerCall(opt.repeats, repeat_s, [&] {
          if (to_narrow) {
            p.narrow(in.data(), narrow.data(), size.n);
            g_sink = g_sink + narrow[size.n / 3];
          } else {
            p.widen(narrow.data(), wide.data(), size.n);
            g_sink = g_sink + wide[size.n / 3];
          }
        });
        const double gbps = float_bytes / t.median_s / 1e9;
        json r = {{"bench", p.format},
                  {"what", direction + " " + p.path + " " + size.name},
                  {"direction", direction},
                  {"path", p.path},
                  {"size", size.name},
                  {"elements", size.n},
                  {"value", gbps},
                  {"unit", "GB/s"},
                  {"memcpy_gb_per_s", float_bytes / memcpy_t.median_s / 1e9}};
        // The target applies to the vector fp16 path on a full feature map.
        if (is_vector && std::string(p.format) == "fp16" && size.n == size_t{kC} * kH * kW) {
          r["target"] = kFp16TargetGBps;
          r["meets_target"] = gbps >= kFp16TargetGBps;
        }
        out->Figure(WithTiming(r, t, opt.repeats));
      }
    }
  }
}

void BenchConv1x1(const CoreBenchOptions& opt, double repeat_s, Reporter* out) {
  out->Heading("conv1x1 256 -> 16 over 48 x 176 cells vs Eigen GEMM (GFLOP/s, Eigen " +
               std::to_string(EIGEN_WORLD_VERSION) + "." + std::to_string(EIGEN_MAJOR_VERSION) +
               "." + std::to_string(EIGEN_MINOR_VERSION) + ", " +
               std::to_string(Eigen::nbThreads()) + " thread)");
  const std::vector<float> values = RandomFloats(size_t{kC} * kH * kW, 11);
  core::Tensor in(kC, kH, kW);
  std::copy(values.begin(), values.end(), in.data());
  core::ConvWeights w;
  w.kernel = 1;
  w.weight = core::RowMatrixXf::Random(kConvOut, kC);
  w.bias = Eigen::VectorXf::Random(kConvOut);
  core::Tensor conv_out;
  const double conv_flops = 2.0 * kConvOut * kC * kH * kW;
  const Timing conv_t = TimePerCall(opt.repeats, repeat_s, [&] {
    core::Conv1x1(in, w, &conv_out);
    g_sink = g_sink + conv_out.data()[123];
  });

  // The same product as a plain Eigen GEMM: row-major [16, 256] x [256, 8448] into row-major.
  core::RowMatrixXf gemm_out(kConvOut, int64_t{kH} * kW);
  const Timing gemm_t = TimePerCall(opt.repeats, repeat_s, [&] {
    gemm_out.noalias() = w.weight * in.matrix();
    g_sink = g_sink + gemm_out(3, 77);
  });

  // A large square GEMM: the machine's Eigen float rate when the shape is favourable.
  const int n = opt.quick ? 512 : 1024;
  const Eigen::MatrixXf a = Eigen::MatrixXf::Random(n, n), b = Eigen::MatrixXf::Random(n, n);
  Eigen::MatrixXf c(n, n);
  const Timing square_t = TimePerCall(opt.repeats, repeat_s, [&] {
    c.noalias() = a * b;
    g_sink = g_sink + c(1, 2);
  });
  const double square_flops = 2.0 * n * n * n;

  const double conv_rate = conv_flops / conv_t.median_s / 1e9;
  const double gemm_rate = conv_flops / gemm_t.median_s / 1e9;
  const double square_rate = square_flops / square_t.median_s / 1e9;
  out->Figure(WithTiming(json{{"bench", "eigen_gemm"},
                              {"what", "square " + std::to_string(n) + "^3"},
                              {"n", n},
                              {"value", square_rate},
                              {"unit", "GFLOP/s"}},
                         square_t, opt.repeats));
  out->Figure(WithTiming(json{{"bench", "eigen_gemm"},
                              {"what", "same shape [16x256]x[256x8448]"},
                              {"value", gemm_rate},
                              {"unit", "GFLOP/s"}},
                         gemm_t, opt.repeats));
  // Within 2x of the Eigen GEMM rate: judged against the better of the two Eigen figures.
  const double reference = std::max(gemm_rate, square_rate);
  out->Figure(WithTiming(json{{"bench", "conv1x1"},
                              {"what", "256->16 48x176 core::Conv1x1"},
                              {"value", conv_rate},
                              {"unit", "GFLOP/s"},
                              {"ratio_to_square_gemm", square_rate / conv_rate},
                              {"ratio_to_same_shape_gemm", gemm_rate / conv_rate},
                              {"target", "eigen_rate / conv_rate <= 2"},
                              {"meets_target", reference / conv_rate <= kConvTargetRatio}},
                         conv_t, opt.repeats));
  if (!opt.json)
    std::printf(
        "    conv1x1 is %.2fx slower than the square GEMM rate, %.2fx than the same-shape GEMM\n",
        square_rate / conv_rate, gemm_rate / conv_rate);
}

void BenchWarp(const CoreBenchOptions& opt, double repeat_s, Reporter* out) {
  out->Heading("warp of a 256 x 48 x 176 map (ms)");
  const std::vector<float> values = RandomFloats(size_t{kC} * kH * kW, 13);
  core::Tensor in(kC, kH, kW);
  std::copy(values.begin(), values.end(), in.data());
  core::Tensor warped;
  const float cell = 0.4f * 4;  // OPV2V cell size
  struct Case {
    const char* what;
    float yaw_deg, tx, ty;
  };
  const Case cases[] = {{"rotation 12 deg + translation (18.4 m, -3.1 m)", 12.0f, 18.4f, -3.1f},
                        {"translation only (25.0 m, 4.0 m)", 0.0f, 25.0f, 4.0f}};
  for (const Case& c : cases) {
    const float yaw = c.yaw_deg * std::numbers::pi_v<float> / 180.0f;
    const std::array<float, 16> t = {std::cos(yaw),
                                     -std::sin(yaw),
                                     0,
                                     c.tx,
                                     std::sin(yaw),
                                     std::cos(yaw),
                                     0,
                                     c.ty,
                                     0,
                                     0,
                                     1,
                                     0,
                                     0,
                                     0,
                                     0,
                                     1};
    const Timing warp_t = TimePerCall(opt.repeats, repeat_s, [&] {
      core::WarpAffine(in, std::span<const float, 16>(t), cell, &warped);
      g_sink = g_sink + warped.data()[4567];
    });
    const double ms = warp_t.median_s * 1e3;
    out->Figure(WithTiming(json{{"bench", "warp"},
                                {"what", c.what},
                                {"value", ms},
                                {"unit", "ms"},
                                {"target", kWarpTargetMs},
                                {"meets_target", ms <= kWarpTargetMs}},
                           warp_t, opt.repeats));
  }
}

// The 1-minute load average: figures from a machine busy with other work read low.
double LoadAverage() {
  double load = -1;
  if (std::FILE* f = std::fopen("/proc/loadavg", "r")) {
    if (std::fscanf(f, "%lf", &load) != 1) load = -1;
    std::fclose(f);
  }
  return load;
}

void RunCoreBench(const CoreBenchOptions& opt) {
  Reporter out(opt.json);
  const double load_before = LoadAverage();
  CoreBenchOptions run = opt;
  if (opt.quick) run.repeats = std::min(opt.repeats, 5);
  const double repeat_s = opt.quick ? 0.003 : 0.02;
  BenchConversions(run, repeat_s, &out);
  BenchConv1x1(run, repeat_s, &out);
  BenchWarp(run, repeat_s, &out);
  const json machine = {{"suite", "core"},
                        {"bench", "machine"},
                        {"loadavg_before", load_before},
                        {"loadavg_after", LoadAverage()},
                        {"cores", std::thread::hardware_concurrency()},
                        {"half_path", core::HalfRowPath()},
                        {"bf16_path", core::Bf16RowPath()}};
  if (opt.json)
    std::printf("%s\n", machine.dump().c_str());
  else
    std::printf("load average %.2f before, %.2f after, on %u cores\n", load_before, LoadAverage(),
                std::thread::hardware_concurrency());
}

}  // namespace

void AddCoreSuite(CLI::App& bench) {
  auto opt = std::make_shared<CoreBenchOptions>();
  CLI::App* cmd = bench.add_subcommand(
      "core", "fp16/bf16 conversion, conv1x1 vs Eigen GEMM and BEV warp throughput");
  cmd->add_flag("--json", opt->json, "One JSON object per line");
  cmd->add_flag("--quick", opt->quick, "Short repeats and a smaller square GEMM");
  cli::AddOption(cmd, "--repeats", opt->repeats, "Timed repeats per figure (median reported)")
      ->check(CLI::Range(1, 1000));
  cmd->callback([opt] { RunCoreBench(*opt); });
}

}  // namespace fadelink::bench
