// `fadelink bench model`: the learned modules at the OPV2V shape (256 x 48 x 176), ego plus 4
// neighbours each sharing 1 % of the cells. Times FAF (sparse evaluation and dense reference)
// and FCA over one agent's selected queries, then the same PyTorch modules on CPU with the same
// thread count in the same run (bench/python/model_peer.py under /usr/bin/python3), and the
// parity of the two at full scale. Weights are random (timing does not depend on them).
#include <unistd.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <filesystem>
#include <functional>
#include <iostream>
#include <limits>
#include <memory>
#include <nlohmann/json.hpp>
#include <numeric>
#include <optional>
#include <random>
#include <string>
#include <vector>

#include "bench_suites.h"
#include "cli_options.h"
#include "fadelink/codec/codec.h"
#include "fadelink/core/half.h"
#include "fadelink/core/ops.h"
#include "fadelink/core/safetensors.h"
#include "fadelink/core/sparse_map.h"
#include "fadelink/model/fca.h"
#include "fadelink/model/fusion.h"
#include "fadelink/model/learned_model.h"
#include "timing.h"

namespace fadelink::bench {
namespace {

using core::ConstTensorView;
using core::Tensor;
using Json = nlohmann::json;

struct ModelBenchOptions {
  bool json = false;
  int frames = 20;
  int neighbours = 4;
  double ratio = 0.01;
  int channels = 256;
  int heads = 8;
  int points = 4;
  bool torch = true;
  bool quick = false;              // --quick: 3 frames, one dense frame, no PyTorch peer
  std::string selection = "both";  // objects, uniform or both
  std::string python = "/usr/bin/python3";
  std::string peer;     // empty: PeerScript()
  std::string learned;  // trained model folder; empty: LearnedDir()'s default
  bool learned_only = false;
};

// model_peer.py: $FADELINK_BENCH_PYTHON_DIR, else the installed copy, else the source tree.
std::string PeerScript() {
  if (const char* env = std::getenv("FADELINK_BENCH_PYTHON_DIR")) {
    return std::string(env) + "/model_peer.py";
  }
  std::error_code ec;
#ifdef FADELINK_BENCH_PYTHON_INSTALL_DIR
  if (std::filesystem::exists(FADELINK_BENCH_PYTHON_INSTALL_DIR "/model_peer.py", ec)) {
    return FADELINK_BENCH_PYTHON_INSTALL_DIR "/model_peer.py";
  }
#endif
#ifdef FADELINK_BENCH_PYTHON_SOURCE_DIR
  return FADELINK_BENCH_PYTHON_SOURCE_DIR "/model_peer.py";
#else
  return "bench/python/model_peer.py";
#endif
}

constexpr int kHeight = 48, kWidth = 176;  // OPV2V: 281.6 m x 76.8 m at 1.6 m cells

// Sorted cell list of the `k` highest values of `score` (ties by index).
std::vector<int32_t> TopK(const std::vector<float>& score, int k) {
  std::vector<int32_t> idx(score.size());
  std::iota(idx.begin(), idx.end(), 0);
  std::partial_sort(idx.begin(), idx.begin() + k, idx.end(), [&](int32_t a, int32_t b) {
    return score[a] > score[b] || (score[a] == score[b] && a < b);
  });
  idx.resize(k);
  std::sort(idx.begin(), idx.end());
  return idx;
}

// One agent's selected cells: "objects" ranks a confidence made of car-sized Gaussian blobs
// around the objects it sees (as a trained generator would), "uniform" picks cells at random
// (the worst case for the sparse FAF: no overlap, maximal 3x3 spread).
std::vector<int32_t> Select(const std::string& mode,
                            const std::vector<std::array<float, 2>>& objects, int k,
                            std::mt19937& rng) {
  std::vector<float> score(kHeight * kWidth);
  std::uniform_real_distribution<float> noise(0.0f, 0.02f);
  for (float& s : score) s = noise(rng);
  if (mode == "objects") {
    std::bernoulli_distribution sees(0.6);
    for (const auto& o : objects) {
      if (!sees(rng)) continue;
      for (int y = 0; y < kHeight; ++y) {
        for (int x = 0; x < kWidth; ++x) {
          const float dx = (x - o[0]) / 1.6f, dy = (y - o[1]) / 0.9f;  // 3.9 m x 1.6 m cars
          score[y * kWidth + x] += std::exp(-0.5f * (dx * dx + dy * dy));
        }
      }
    }
  }
  return TopK(score, k);
}

void FillNormal(Tensor* t, std::mt19937& rng) {
  std::normal_distribution<float> normal(0.0f, 1.0f);
  for (int64_t i = 0; i < t->size(); ++i) t->data()[i] = normal(rng);
}

Status AddRandom(core::SafetensorsWriter* w, const std::string& name, std::vector<int64_t> shape,
                 float scale, float mean, std::mt19937& rng) {
  int64_t n = 1;
  for (int64_t d : shape) n *= d;
  std::vector<float> v(n);
  std::normal_distribution<float> normal(0.0f, 1.0f);
  for (float& x : v) x = mean + scale * normal(rng);
  return w->AddFloat(name, std::move(shape), v);
}

Status AddWeights(core::SafetensorsWriter* w, const ModelBenchOptions& o, std::mt19937& rng) {
  const int64_t c = o.channels;
  const float s1 = 1.0f / std::sqrt(float(c)), s2 = 1.0f / std::sqrt(2.0f * c);
  struct Spec {
    const char* name;
    std::vector<int64_t> shape;
    float scale, mean;
  };
  const Spec specs[] = {
      {"faf.ln_r.weight", {c}, 0.1f, 1.0f},
      {"faf.ln_r.bias", {c}, 0.1f, 0.0f},
      {"faf.proj_r.weight", {c, c, 1, 1}, s1, 0},
      {"faf.proj_r.bias", {c}, 0.1f, 0.0f},
      {"faf.ln_cat.weight", {2 * c}, 0.1f, 1.0f},
      {"faf.ln_cat.bias", {2 * c}, 0.1f, 0.0f},
      {"faf.proj_cat.weight", {c, 2 * c, 1, 1}, s2, 0},
      {"faf.proj_cat.bias", {c}, 0.1f, 0},
      {"faf.conv.weight", {c, c, 3, 3}, s1 / 3, 0},
      {"faf.conv.bias", {c}, 0.1f, 0.0f},
      {"faf.proj_out.weight", {c, c, 1, 1}, s1, 0},
      {"faf.proj_out.bias", {c}, 0.1f, 0.0f},
      {"fca.value_proj.weight", {c, c}, s1, 0},
      {"fca.value_proj.bias", {c}, 0.1f, 0.0f},
      {"fca.sampling_offsets.weight", {2 * o.heads * o.points, c}, 0.1f, 0},
      {"fca.sampling_offsets.bias", {2 * o.heads * o.points}, 2.0f, 0},
      {"fca.attention_weights.weight", {o.heads * o.points, c}, s1, 0},
      {"fca.attention_weights.bias", {o.heads * o.points}, 0.1f, 0},
      {"fca.output_proj.weight", {c, c}, s1, 0},
      {"fca.output_proj.bias", {c}, 0.1f, 0.0f},
  };
  for (const Spec& s : specs)
    FADELINK_RETURN_IF_ERROR(AddRandom(w, s.name, s.shape, s.scale, s.mean, rng));
  return OkStatus();
}

// Wall time and this thread's CPU time: on a shared machine the wall time includes waiting for
// a core, the CPU time does not (both sides report both).
struct Timing {
  double mean_ms = 0, median_ms = 0, min_ms = 0, cpu_ms = 0, cpu_median_ms = 0;
};

Timing Summarise(std::vector<double> ms, std::vector<double> cpu) {
  Timing t;
  if (ms.empty()) return t;
  std::sort(ms.begin(), ms.end());
  t.mean_ms = std::accumulate(ms.begin(), ms.end(), 0.0) / ms.size();
  t.median_ms = Median(ms);
  t.min_ms = ms.front();
  t.cpu_ms = cpu.empty() ? 0.0 : std::accumulate(cpu.begin(), cpu.end(), 0.0) / cpu.size();
  t.cpu_median_ms = Median(cpu);
  return t;
}

Timing TimeIt(int frames, const std::function<void()>& fn, int warmup = 2) {
  for (int i = 0; i < warmup; ++i) fn();  // scratch buffers grow, caches fill
  std::vector<double> ms, cpu;
  for (int i = 0; i < frames; ++i) {
    const double cpu_start = ThreadCpuSeconds() * 1e3;
    const auto start = std::chrono::steady_clock::now();
    fn();
    ms.push_back(std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start)
                     .count());
    cpu.push_back(ThreadCpuSeconds() * 1e3 - cpu_start);
  }
  return Summarise(ms, cpu);
}

double MaxRelativeError(const float* a, const float* b, int64_t n) {
  double diff = 0, scale = 0;
  for (int64_t i = 0; i < n; ++i) {
    if (std::isnan(a[i]) || std::isnan(b[i])) return std::numeric_limits<double>::infinity();
    diff = std::max(diff, std::fabs(double{a[i]} - double{b[i]}));
    scale = std::max(scale, std::fabs(double{b[i]}));
  }
  return diff / std::max(scale, 1e-30);
}

void Emit(const ModelBenchOptions& o, const Json& j) {
  if (o.json) {
    std::cout << j.dump() << "\n";
    return;
  }
  std::cout << j.value("case", "?");
  for (auto it = j.begin(); it != j.end(); ++it) {
    if (it.key() == "case" || it.key() == "suite") continue;
    std::cout << "  " << it.key() << "=" << it.value().dump();
  }
  std::cout << "\n";
}

// Runs the peer (`extra`: more arguments); returns its JSON, or an object with "error".
Json RunPeer(const ModelBenchOptions& o, const std::string& in, const std::string& out,
             int threads = 1, const std::string& extra = "", int frames = 0) {
  if (access(o.python.c_str(), X_OK) != 0) return Json{{"error", o.python + " not found"}};
  const std::string peer = o.peer.empty() ? PeerScript() : o.peer;
  if (access(peer.c_str(), R_OK) != 0) return Json{{"error", peer + " not found"}};
  const std::string cmd =
      o.python + " '" + peer + "' --input '" + in + "' --output '" + out + "' --frames " +
      std::to_string(frames > 0 ? frames : std::max(1, o.frames / 4)) + " --warmup 1 --threads " +
      std::to_string(threads) + " " + extra + " 2>&1";
  std::string text;
  if (FILE* f = popen(cmd.c_str(), "r")) {
    std::array<char, 4096> buf;
    size_t n;
    while ((n = fread(buf.data(), 1, buf.size(), f)) > 0) text.append(buf.data(), n);
    pclose(f);
  }
  const size_t line = text.rfind('{');
  if (line == std::string::npos) return Json{{"error", "peer printed no JSON: " + text}};
  Json j = Json::parse(text.substr(line), nullptr, false);
  if (j.is_discarded()) return Json{{"error", "peer printed bad JSON: " + text}};
  return j;
}

// One run of the selection benchmark (RunSelection's steps): the inputs, written to one
// safetensors file with the weights; the C++ timings; the figures; the PyTorch peer on the same
// file. The steps share the tensors, the loaded modules and the timings.
class SelectionRun {
 public:
  SelectionRun(const ModelBenchOptions& o, const std::string& mode)
      : o_(o),
        mode_(mode),
        c_(o.channels),
        k_(static_cast<int>(
            codec::CellsForRatio(static_cast<float>(o.ratio), int64_t{kHeight} * kWidth))) {}

  Status Run() {
    MakeInputs();
    FADELINK_RETURN_IF_ERROR(WriteAndLoad());
    FADELINK_RETURN_IF_ERROR(TimeFusion());
    FADELINK_RETURN_IF_ERROR(TimeWarped());
    FADELINK_RETURN_IF_ERROR(TimeFca());
    common_ = {{"suite", "model"},      {"selection", mode_}, {"c", c_},
               {"h", kHeight},          {"w", kWidth},        {"neighbours", o_.neighbours},
               {"cells_per_agent", k_}, {"threads", 1}};
    EmitFigures();
    if (o_.torch && !o_.quick) EmitPeer();
    std::filesystem::remove(in_path_);
    std::filesystem::remove(out_path_);
    return OkStatus();
  }

 private:
  void MakeInputs();
  // Weights and inputs in one file: the C++ modules and the PyTorch peer load the same bytes.
  Status WriteAndLoad();
  Status TimeFusion();
  // The receive path with the neighbours in their own frames (yaw 20-80 deg, 6-24 m away):
  // dense = WarpAffine of each scattered map and mask + FAF on the dense maps (masked reads);
  // sparse = WarpAffineSparse of each neighbour's cells + sparse-input FAF.
  Status TimeWarped();
  Status TimeFca();
  void EmitFigures() const;
  void EmitPeer() const;
  void EmitTiming(const std::string& name, const Timing& t, const Json& extra) const {
    Json j = common_;
    j["case"] = name;
    j["ms_per_frame"] = t.mean_ms;
    j["median_ms"] = t.median_ms;
    j["min_ms"] = t.min_ms;
    j["cpu_ms_per_frame"] = t.cpu_ms;
    j["cpu_median_ms"] = t.cpu_median_ms;
    if (extra.is_object()) j.update(extra);
    Emit(o_, j);
  }

  const ModelBenchOptions& o_;
  const std::string mode_;
  const int c_, k_;
  std::mt19937 rng_{2026};
  Json common_;
  // Inputs.
  Tensor ego_, masks_;
  std::vector<Tensor> shared_;
  std::vector<core::SparseMap> shared_cells_;  // the same maps as sent cells
  std::vector<int32_t> queries_;
  std::vector<ConstTensorView> sv_, mv_;
  std::string in_path_, out_path_;
  std::unique_ptr<core::SafetensorsFile> file_;
  std::optional<model::Faf> faf_, faf_masked_;
  std::optional<model::Fca> fca_;
  // Outputs and timings.
  Tensor fused_sparse_, fused_dense_, fused_masked_, fused_cells_, enriched_;
  Tensor fused_warped_cells_, fused_warped_masked_, fused_warped_dense_, max_cells_, max_dense_;
  Timing sparse_, masked_, dense_, cells_t_, warp_sparse_t_, warp_dense_t_, warped_cells_t_;
  Timing warped_masked_t_, max_cells_t_, max_dense_t_, fca_net_;
  double copy_ms_ = 0;
  int64_t sparse_active_ = 0, sparse_dep_ = 0, cells_active_ = 0, cells_dep_ = 0;
  int64_t warped_active_ = 0, warped_dep_ = 0, warped_touched_ = 0;
};

void SelectionRun::MakeInputs() {
  std::vector<std::array<float, 2>> objects(20);
  std::uniform_real_distribution<float> ox(4.0f, kWidth - 4.0f), oy(2.0f, kHeight - 2.0f);
  for (auto& obj : objects) obj = {ox(rng_), oy(rng_)};
  ego_ = Tensor(c_, kHeight, kWidth);
  FillNormal(&ego_, rng_);
  shared_cells_.resize(o_.neighbours);
  masks_ = Tensor(o_.neighbours, kHeight, kWidth);
  for (int j = 0; j < o_.neighbours; ++j) {
    Tensor s(c_, kHeight, kWidth);
    std::normal_distribution<float> normal(0.0f, 1.0f);
    shared_cells_[j].Reset(c_, kHeight, kWidth);
    for (int32_t cell : Select(mode_, objects, k_, rng_)) {
      masks_.channel_data(j)[cell] = 1.0f;
      float* row = shared_cells_[j].Append(cell, 1.0f);
      for (int ch = 0; ch < c_; ++ch) row[ch] = s.channel_data(ch)[cell] = normal(rng_);
    }
    shared_.push_back(std::move(s));
  }
  queries_ = Select(mode_, objects, k_, rng_);
  sv_.assign(shared_.begin(), shared_.end());
  for (int j = 0; j < o_.neighbours; ++j)
    mv_.emplace_back(masks_.channel_data(j), core::Shape3{1, kHeight, kWidth});
}

Status SelectionRun::WriteAndLoad() {
  const int c = c_;
  core::SafetensorsWriter writer;
  FADELINK_RETURN_IF_ERROR(AddWeights(&writer, o_, rng_));
  FADELINK_RETURN_IF_ERROR(writer.AddFloat("input.ego", {c, kHeight, kWidth},
                                           std::span<const float>(ego_.data(), ego_.size())));
  std::vector<float> all_shared;
  for (const Tensor& s : shared_)
    all_shared.insert(all_shared.end(), s.data(), s.data() + s.size());
  FADELINK_RETURN_IF_ERROR(
      writer.AddFloat("input.shared", {o_.neighbours, c, kHeight, kWidth}, all_shared));
  FADELINK_RETURN_IF_ERROR(writer.AddFloat("input.masks", {o_.neighbours, kHeight, kWidth},
                                           std::span<const float>(masks_.data(), masks_.size())));
  FADELINK_RETURN_IF_ERROR(writer.AddFloat("input.fca_features", {c, kHeight, kWidth},
                                           std::span<const float>(ego_.data(), ego_.size())));
  FADELINK_RETURN_IF_ERROR(
      writer.Add("input.fca_cells", core::DType::kI32, {static_cast<int64_t>(queries_.size())},
                 std::span<const uint8_t>(reinterpret_cast<const uint8_t*>(queries_.data()),
                                          queries_.size() * sizeof(int32_t))));
  writer.SetMetadata("heads", std::to_string(o_.heads));
  writer.SetMetadata("points", std::to_string(o_.points));
  const std::string base = (std::filesystem::temp_directory_path() /
                            ("fadelink_model_bench_" + std::to_string(getpid()) + "_" + mode_))
                               .string();
  in_path_ = base + "_in.safetensors", out_path_ = base + "_out.safetensors";
  FADELINK_RETURN_IF_ERROR(writer.Write(in_path_));
  FADELINK_ASSIGN_OR_RETURN(file_, core::SafetensorsFile::Open(in_path_));
  FADELINK_ASSIGN_OR_RETURN(model::Faf faf, model::Faf::Load(*file_, "faf."));
  faf_.emplace(std::move(faf));
  FADELINK_ASSIGN_OR_RETURN(model::Faf faf_masked,
                            model::Faf::Load(*file_, "faf.", {.shared_zero_outside_mask = true}));
  faf_masked_.emplace(std::move(faf_masked));
  FADELINK_ASSIGN_OR_RETURN(model::Fca fca, model::Fca::Load(*file_, "fca.", {.heads = o_.heads}));
  fca_.emplace(std::move(fca));
  return OkStatus();
}

Status SelectionRun::TimeFusion() {
  model::Faf& faf = *faf_;
  Status status;
  sparse_ = TimeIt(o_.frames, [&] { status = faf.Fuse(ego_, sv_, mv_, &fused_sparse_); });
  FADELINK_RETURN_IF_ERROR(status);
  sparse_active_ = faf.last_active_cells(), sparse_dep_ = faf.last_dependency_cells();
  masked_ = TimeIt(o_.frames, [&] { status = faf_masked_->Fuse(ego_, sv_, mv_, &fused_masked_); });
  FADELINK_RETURN_IF_ERROR(status);
  const int dense_frames = o_.quick ? 1 : std::max(1, o_.frames / 4);
  dense_ = TimeIt(
      dense_frames, [&] { status = faf.FuseDense(ego_, sv_, mv_, &fused_dense_); }, 1);
  FADELINK_RETURN_IF_ERROR(status);
  // Sparse inputs: the neighbours' cells instead of their dense maps.
  const std::vector<core::SparseMapView> cell_views(shared_cells_.begin(), shared_cells_.end());
  cells_t_ = TimeIt(o_.frames, [&] { status = faf.Fuse(ego_, cell_views, &fused_cells_); });
  FADELINK_RETURN_IF_ERROR(status);
  cells_active_ = faf.last_active_cells(), cells_dep_ = faf.last_dependency_cells();
  return OkStatus();
}

Status SelectionRun::TimeWarped() {
  std::vector<std::array<float, 16>> poses(o_.neighbours);
  for (int j = 0; j < o_.neighbours; ++j) {
    const double yaw = (20.0 + 20.0 * j) * 3.14159265358979323846 / 180.0;
    auto& m = poses[j];
    m = {};
    m[0] = static_cast<float>(std::cos(yaw)), m[1] = static_cast<float>(-std::sin(yaw));
    m[4] = static_cast<float>(std::sin(yaw)), m[5] = static_cast<float>(std::cos(yaw));
    m[10] = m[15] = 1.0f;
    m[3] = 6.0f * (j + 1), m[7] = (j % 2 ? -1.0f : 1.0f) * 2.0f * (j + 1);
  }
  constexpr float kCellSize = 1.6f;  // 0.4 m voxels x 4 downsampling
  std::vector<core::SparseMap> warped_cells(o_.neighbours);
  warp_sparse_t_ = TimeIt(o_.frames, [&] {
    warped_touched_ = 0;
    for (int j = 0; j < o_.neighbours; ++j) {
      core::WarpAffineSparse(shared_cells_[j], poses[j], kCellSize, &warped_cells[j]);
      warped_touched_ += warped_cells[j].size();
    }
  });
  std::vector<Tensor> warped_dense(o_.neighbours), warped_masks(o_.neighbours);
  warp_dense_t_ = TimeIt(
      std::max(1, o_.frames / 2),
      [&] {
        for (int j = 0; j < o_.neighbours; ++j) {
          core::WarpAffine(shared_[j], poses[j], kCellSize, &warped_dense[j]);
          core::WarpAffine(mv_[j], poses[j], kCellSize, &warped_masks[j]);
        }
      },
      1);
  const std::vector<core::SparseMapView> warped_views(warped_cells.begin(), warped_cells.end());
  const std::vector<ConstTensorView> wsv(warped_dense.begin(), warped_dense.end()),
      wmv(warped_masks.begin(), warped_masks.end());
  model::Faf& faf = *faf_;
  Status status;
  warped_cells_t_ =
      TimeIt(o_.frames, [&] { status = faf.Fuse(ego_, warped_views, &fused_warped_cells_); });
  FADELINK_RETURN_IF_ERROR(status);
  warped_active_ = faf.last_active_cells(), warped_dep_ = faf.last_dependency_cells();
  warped_masked_t_ =
      TimeIt(o_.frames, [&] { status = faf_masked_->Fuse(ego_, wsv, wmv, &fused_warped_masked_); });
  FADELINK_RETURN_IF_ERROR(status);
  FADELINK_RETURN_IF_ERROR(faf.FuseDense(ego_, wsv, wmv, &fused_warped_dense_));
  max_cells_t_ =
      TimeIt(o_.frames, [&] { status = model::MaxFusion(ego_, warped_views, &max_cells_); });
  FADELINK_RETURN_IF_ERROR(status);
  max_dense_t_ = TimeIt(o_.frames, [&] { status = model::MaxFusion(ego_, wsv, &max_dense_); });
  return status;
}

Timing Plus(Timing a, const Timing& b) {
  a.mean_ms += b.mean_ms, a.median_ms += b.median_ms, a.min_ms += b.min_ms;
  a.cpu_ms += b.cpu_ms, a.cpu_median_ms += b.cpu_median_ms;
  return a;
}

// a - b, at least 0, per figure.
Timing Minus(Timing a, const Timing& b) {
  a.mean_ms = std::max(0.0, a.mean_ms - b.mean_ms);
  a.median_ms = std::max(0.0, a.median_ms - b.median_ms);
  a.min_ms = std::max(0.0, a.min_ms - b.min_ms);
  a.cpu_ms = std::max(0.0, a.cpu_ms - b.cpu_ms);
  a.cpu_median_ms = std::max(0.0, a.cpu_median_ms - b.cpu_median_ms);
  return a;
}

Status SelectionRun::TimeFca() {
  Status status;
  const Timing fca_t = TimeIt(o_.frames, [&] {
    enriched_ = ego_;  // a fresh copy each frame; its cost is reported separately below
    status = fca_->Apply(queries_, enriched_.view());
  });
  FADELINK_RETURN_IF_ERROR(status);
  Tensor copy;
  const Timing copy_t = TimeIt(o_.frames, [&] { copy = ego_; });
  fca_net_ = Minus(fca_t, copy_t);
  copy_ms_ = copy_t.mean_ms;
  return OkStatus();
}

void SelectionRun::EmitFigures() const {
  EmitTiming("faf_sparse", sparse_,
             {{"active_cells", sparse_active_},
              {"dependency_cells", sparse_dep_},
              {"sparse_vs_dense_max_rel_err",
               MaxRelativeError(fused_sparse_.data(), fused_dense_.data(), fused_dense_.size())}});
  EmitTiming("faf_sparse_masked_reads", masked_,
             {{"note", "FafOptions::shared_zero_outside_mask (maps are zero off their masks)"},
              {"sparse_vs_dense_max_rel_err",
               MaxRelativeError(fused_masked_.data(), fused_dense_.data(), fused_dense_.size())}});
  EmitTiming("faf_dense", dense_, {});
  EmitTiming("faf_sparse_input", cells_t_,
             {{"active_cells", cells_active_},
              {"dependency_cells", cells_dep_},
              {"note", "Fuse(ego, SparseMapView cells): neighbours as sent cells, no dense maps"},
              {"sparse_vs_dense_max_rel_err",
               MaxRelativeError(fused_cells_.data(), fused_dense_.data(), fused_dense_.size())}});
  EmitTiming("warp_sparse", warp_sparse_t_,
             {{"maps", o_.neighbours},
              {"touched_cells", warped_touched_},
              {"note", "WarpAffineSparse of every neighbour's cells per frame (yaw 20-80 deg)"}});
  EmitTiming("warp_dense", warp_dense_t_,
             {{"maps", o_.neighbours},
              {"note", "WarpAffine of every neighbour's scattered map and mask per frame"}});
  EmitTiming("faf_sparse_input_warped", warped_cells_t_,
             {{"active_cells", warped_active_},
              {"dependency_cells", warped_dep_},
              {"note", "sparse-input FAF on the warped neighbour cells"},
              {"sparse_vs_dense_max_rel_err",
               MaxRelativeError(fused_warped_cells_.data(), fused_warped_dense_.data(),
                                fused_warped_dense_.size())}});
  EmitTiming("faf_sparse_masked_reads_warped", warped_masked_t_,
             {{"note", "dense-input FAF (masked reads) on the densely warped maps"},
              {"sparse_vs_dense_max_rel_err",
               MaxRelativeError(fused_warped_masked_.data(), fused_warped_dense_.data(),
                                fused_warped_dense_.size())}});
  EmitTiming("max_fusion_sparse_input_warped", max_cells_t_,
             {{"equal_to_dense",
               MaxRelativeError(max_cells_.data(), max_dense_.data(), max_dense_.size()) == 0.0}});
  EmitTiming("max_fusion_dense_warped", max_dense_t_, {});
  EmitTiming("receive_path_sparse", Plus(warp_sparse_t_, warped_cells_t_),
             {{"note", "warp_sparse + faf_sparse_input_warped"}});
  EmitTiming("receive_path_dense", Plus(warp_dense_t_, warped_masked_t_),
             {{"note", "warp_dense + faf_sparse_masked_reads_warped"}});
  EmitTiming(
      "fca", fca_net_,
      {{"queries", queries_.size()},
       {"heads", o_.heads},
       {"points", o_.points},
       {"note", "per agent and frame, map copy (" + std::to_string(copy_ms_) + " ms) subtracted"}});
}

void SelectionRun::EmitPeer() const {
  const Json peer = RunPeer(o_, in_path_, out_path_);
  if (peer.contains("error")) {
    Json j = common_;
    j["case"] = "torch";
    j["skipped"] = peer["error"];
    Emit(o_, j);
    return;
  }
  const Timing t_faf = Summarise(peer["faf_dense_ms"].get<std::vector<double>>(),
                                 peer["faf_dense_cpu_ms"].get<std::vector<double>>());
  const Timing t_fca = Summarise(peer["fca_ms"].get<std::vector<double>>(),
                                 peer["fca_cpu_ms"].get<std::vector<double>>());
  Json extra = {{"torch", peer["torch"]}, {"torch_threads", peer["threads"]}};
  EmitTiming("torch_faf", t_faf, extra);
  EmitTiming("torch_fca", t_fca, extra);
  Json ratio = common_;
  ratio["case"] = "speedup_vs_torch";
  ratio["faf_sparse"] = t_faf.mean_ms / sparse_.mean_ms;
  ratio["faf_sparse_masked_reads"] = t_faf.mean_ms / masked_.mean_ms;
  ratio["faf_sparse_input"] = t_faf.mean_ms / cells_t_.mean_ms;
  ratio["faf_dense"] = t_faf.mean_ms / dense_.mean_ms;
  ratio["fca"] = t_fca.mean_ms / std::max(1e-9, fca_net_.mean_ms);
  ratio["faf_sparse_cpu"] = t_faf.cpu_ms / std::max(1e-9, sparse_.cpu_ms);
  ratio["fca_cpu"] = t_fca.cpu_ms / std::max(1e-9, fca_net_.cpu_ms);
  auto out = core::SafetensorsFile::Open(out_path_);
  if (out.ok()) {
    auto torch_faf = (*out)->ReadTensor("output.faf");
    auto torch_fca = (*out)->ReadTensor("output.fca");
    if (torch_faf.ok() && torch_fca.ok()) {
      ratio["faf_max_rel_err_vs_torch"] =
          MaxRelativeError(fused_sparse_.data(), torch_faf->data(), torch_faf->size());
      ratio["fca_max_rel_err_vs_torch"] =
          MaxRelativeError(enriched_.data(), torch_fca->data(), torch_fca->size());
    }
  }
  Emit(o_, ratio);
}

Status RunSelection(const ModelBenchOptions& o, const std::string& mode) {
  return SelectionRun(o, mode).Run();
}

// The trained model's folder: --learned, else the shipped models/fadelead.
std::string LearnedDir(const ModelBenchOptions& o) {
  return o.learned.empty() ? FADELINK_SOURCE_DIR "/models/fadelead" : o.learned;
}

// The learned model at the OPV2V grid: the backbone alone, and one agent's frame (encode,
// selection score, top 1 %, FCA, compress to the fp16 code of the selected cells, decompress one
// neighbour's message - the same code -, FAF, head + NMS), C++ against PyTorch at
// 1 and 2 threads (C++: the backbone's 3x3 convs on 2 OpenMP threads, the rest on one). The BEV is
// random sparse occupancy (30 % of the cells); timing barely depends on the values.
Status RunLearned(const ModelBenchOptions& o) {
  const std::string dir = LearnedDir(o);
  FADELINK_ASSIGN_OR_RETURN(std::unique_ptr<model::LearnedModel> net,
                            model::LearnedModel::Load(dir));
  const model::LearnedConfig& cfg = net->config();
  const int h = net->grid().height(), w = net->grid().width();
  Tensor bev(cfg.in_channels, h, w), density(1, h, w);
  std::mt19937 rng(7);
  std::bernoulli_distribution occupied(0.3);
  std::uniform_real_distribution<float> value(0.0f, 3.0f);
  for (int64_t cell = 0; cell < int64_t{h} * w; ++cell) {
    if (!occupied(rng)) continue;
    density.data()[cell] = std::floor(value(rng) * 10.0f);
    for (int c = 0; c < cfg.in_channels; ++c) {
      if (occupied(rng)) bev.channel_data(c)[cell] = value(rng);
    }
  }
  const int64_t k = codec::CellsForRatio(static_cast<float>(o.ratio), int64_t{h} * w);
  Tensor features, score, code, decoded, fused, mask(1, h, w);
  std::vector<int32_t> cells;
  std::vector<uint16_t> half;
  std::vector<core::Box3d> boxes;
  Status status;
  Timing encode_t[2], frame_t[2];
  for (int threads : {1, 2}) {
    net->set_threads(threads);
    encode_t[threads - 1] = TimeIt(o.frames, [&] { status = net->Encode(bev, &features); });
    FADELINK_RETURN_IF_ERROR(status);
    frame_t[threads - 1] = TimeIt(o.frames, [&] {
      status = net->Encode(bev, &features);
      if (status.ok()) status = net->SelectionScore(features, density, &score);
      if (!status.ok()) return;
      net->SelectCells(score, k, &cells);
      status = net->Enrich(cells, features.view());
      if (!status.ok()) return;
      mask.SetZero();
      for (int32_t cell : cells) mask.data()[cell] = 1.0f;
      const core::ChannelCompressor* compressor = net->compressor();
      compressor->CompressMap(features, &code);
      half.resize(code.size());
      core::FloatToHalfRow(code.data(), half.data(), half.size());
      core::HalfToFloatRow(half.data(), code.data(), half.size());
      for (int c = 0; c < code.channels(); ++c) code.plane(c).array() *= mask.plane(0).array();
      compressor->DecompressSparseMap(code, cells, &decoded);
      for (int c = 0; c < decoded.channels(); ++c)
        decoded.plane(c).array() *= mask.plane(0).array();
      const ConstTensorView shared[] = {decoded}, masks[] = {mask};
      status = net->Fuse(features, shared, masks, &fused);
      if (status.ok()) status = net->Detect(fused, &boxes);
    });
    FADELINK_RETURN_IF_ERROR(status);
  }
  net->set_threads(1);
  // The receiver's decoder on the last frame's code: over the whole map, and only around the
  // sent cells (what the codec runs).
  Timing decode_full, decode_sparse, decode_cells;
  double decode_err = 0;
  if (const core::ChannelCompressor* compressor = net->compressor()) {
    decode_full = TimeIt(o.frames, [&] { compressor->DecompressMap(code, &decoded); });
    const Tensor full = decoded;
    decode_sparse =
        TimeIt(o.frames, [&] { compressor->DecompressSparseMap(code, cells, &decoded); });
    decode_err = MaxRelativeError(decoded.data(), full.data(), full.size());
    std::vector<float> rows(cells.size() * decoded.channels());
    decode_cells =
        TimeIt(o.frames, [&] { compressor->DecompressAtCells(code, cells, rows.data()); });
  }
  FADELINK_RETURN_IF_ERROR(net->Encode(bev, &features));
  const Tensor encoded = features;
  Json common = {{"suite", "model"},  {"model", dir}, {"variant", cfg.variant},
                 {"c", cfg.channels}, {"h", h},       {"w", w},
                 {"cells", k}};
  auto emit = [&](const std::string& name, const Timing& t, Json extra) {
    Json j = common;
    j["case"] = name;
    j["median_ms"] = t.median_ms;
    j["ms_per_frame"] = t.mean_ms;
    j["min_ms"] = t.min_ms;
    j["cpu_median_ms"] = t.cpu_median_ms;
    j.update(extra);
    Emit(o, j);
  };
  for (int threads : {1, 2}) {
    emit("learned_backbone", encode_t[threads - 1],
         {{"threads", threads}, {"note", "BevBackbone + shrink_conv + ReLU"}});
    emit("learned_frame", frame_t[threads - 1],
         {{"threads", threads},
          {"note",
           "encode, score, top-k, FCA, compress (fp16), decompress 1 neighbour, FAF, "
           "head; threads: the backbone's 3x3 convs"}});
  }
  if (net->compressor() != nullptr) {
    emit("learned_decode_full", decode_full,
         {{"note", "the compressor's decoder over the whole map (1 thread)"}});
    emit("learned_decode_sparse", decode_sparse,
         {{"note", "the same around the sent cells only"},
          {"max_rel_err_vs_full", decode_err},
          {"speedup", decode_full.median_ms / std::max(1e-9, decode_sparse.median_ms)}});
    emit("learned_decode_at_cells", decode_cells,
         {{"note", "the same at the sent cells only (what an agent keeps)"},
          {"speedup", decode_full.median_ms / std::max(1e-9, decode_cells.median_ms)}});
  }
  if (!o.torch || o.quick) return OkStatus();
  const std::string base = (std::filesystem::temp_directory_path() /
                            ("fadelink_model_bench_" + std::to_string(getpid()) + "_learned"))
                               .string();
  const std::string in = base + "_in.safetensors", out = base + "_out.safetensors";
  core::SafetensorsWriter writer;
  FADELINK_RETURN_IF_ERROR(writer.AddFloat("input.bev", {cfg.in_channels, h, w},
                                           std::span<const float>(bev.data(), bev.size())));
  FADELINK_RETURN_IF_ERROR(writer.AddFloat("input.density", {1, h, w},
                                           std::span<const float>(density.data(), density.size())));
  const float ratio = static_cast<float>(o.ratio);
  FADELINK_RETURN_IF_ERROR(writer.AddFloat("input.ratio", {1}, std::span<const float>(&ratio, 1)));
  FADELINK_RETURN_IF_ERROR(writer.Write(in));
  for (int threads : {1, 2}) {
    const Json peer = RunPeer(o, in, out, threads, "--learned '" + dir + "'", o.frames);
    if (peer.contains("error")) {
      Json j = common;
      j["case"] = "torch_learned";
      j["skipped"] = peer["error"];
      Emit(o, j);
      break;
    }
    const Timing t_encode = Summarise(peer["encode_ms"].get<std::vector<double>>(),
                                      peer["encode_cpu_ms"].get<std::vector<double>>());
    const Timing t_frame = Summarise(peer["frame_ms"].get<std::vector<double>>(),
                                     peer["frame_cpu_ms"].get<std::vector<double>>());
    Json extra = {{"torch", peer["torch"]}, {"threads", peer["threads"]}};
    auto torch_out = core::SafetensorsFile::Open(out);
    if (torch_out.ok()) {
      auto f = (*torch_out)->ReadTensor("output.features");
      if (f.ok() && f->size() == encoded.size()) {
        extra["features_max_rel_err_vs_torch"] =
            MaxRelativeError(encoded.data(), f->data(), f->size());
        extra["features_max_abs"] = f->matrix().cwiseAbs().maxCoeff();
      }
    }
    emit("torch_learned_backbone", t_encode, extra);
    emit("torch_learned_frame", t_frame, extra);
    Json ratio_j = common;
    ratio_j["case"] = "learned_speedup_vs_torch";
    ratio_j["threads"] = threads;
    ratio_j["backbone"] = t_encode.median_ms / std::max(1e-9, encode_t[threads - 1].median_ms);
    ratio_j["frame"] = t_frame.median_ms / std::max(1e-9, frame_t[threads - 1].median_ms);
    ratio_j["backbone_cpu"] =
        t_encode.cpu_median_ms / std::max(1e-9, encode_t[threads - 1].cpu_median_ms);
    Emit(o, ratio_j);
  }
  std::filesystem::remove(in);
  std::filesystem::remove(out);
  return OkStatus();
}

}  // namespace

void AddModelSuite(CLI::App& bench) {
  auto options = std::make_shared<ModelBenchOptions>();
  CLI::App* cmd = bench.add_subcommand(
      "model", "FAF (sparse and dense) and FCA at the OPV2V shape, against PyTorch on CPU");
  cmd->add_flag("--json", options->json, "One JSON object per line");
  cli::AddOption(cmd, "--frames", options->frames, "Timed frames per case")
      ->check(CLI::Range(1, 10000));
  cli::AddOption(cmd, "--neighbours", options->neighbours, "Collaborators")
      ->check(CLI::Range(1, 16));
  cli::AddOption(cmd, "--ratio", options->ratio, "Shared fraction of the cells per agent")
      ->check(CLI::Range(0.0001, 1.0));
  cli::AddOption(cmd, "--selection", options->selection, "objects, uniform or both")
      ->check(CLI::IsMember({"objects", "uniform", "both"}));
  cli::AddOption(cmd, "--python", options->python, "Interpreter with torch for the peer");
  cli::AddOption(cmd, "--peer", options->peer,
                 "Path of model_peer.py (default: found as bench all does)");
  cli::AddOption(cmd, "--learned", options->learned,
                 "Trained model folder (model.safetensors + config.json); default "
                 "models/fadelead, else the test model tests/testdata/model/learned");
  cmd->add_flag("--learned-only", options->learned_only,
                "Only the learned backbone and one-agent frame");
  cmd->add_flag("--quick", options->quick,
                "Smoke run: 3 frames per case, one dense frame, no PyTorch peer");
  cmd->add_flag(
      "--no-torch", [options](int64_t) { options->torch = false; }, "Skip the PyTorch comparison");
  cmd->callback([options] {
    if (options->quick) options->frames = std::min(options->frames, 3);
    for (const char* mode : {"objects", "uniform"}) {
      if (options->learned_only) break;
      if (options->selection != "both" && options->selection != mode) continue;
      const Status s = RunSelection(*options, mode);
      if (!s.ok()) {
        std::cerr << "bench model: " << s.ToString() << "\n";
        throw CLI::RuntimeError(1);
      }
    }
    const Status s = RunLearned(*options);
    if (!s.ok()) {
      std::cerr << "bench model: learned model: " << s.ToString() << "\n";
      throw CLI::RuntimeError(1);
    }
  });
}

}  // namespace fadelink::bench
