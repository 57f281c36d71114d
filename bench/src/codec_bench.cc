// `fadelink bench codec`: encode / decode timings and message sizes of every selection policy at
// 1 / 5 / 10 % and every quantisation, at the OPV2V (256 x 48 x 176) and DAIR-V2X
// (256 x 50 x 126) shapes, on synthetic maps (ReLU features, blob-shaped confidence, structured
// density). FadeLead and CoSDH also run with the paper's C' = 16 linear compression. Figures are
// medians. max_abs_err is the codec's own error: decoded values against the same cells pushed
// through the compressor in fp32 (against the raw features when C' = C). The dense decode is
// compared with the time to zero-fill a C x H x W tensor, measured in the same run.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "bench_suites.h"
#include "cli_options.h"
#include "fadelink/codec/codec.h"
#include "fadelink/core/bev_grid.h"
#include "fadelink/model/compressor.h"
#include "timing.h"

namespace fadelink::bench {
namespace {

struct CodecBenchOptions {
  bool json = false;
  int iters = 31;
  int cbp_iters = 5;  // cbp's similarity GEMM is a training-time cost
  std::string shape = "all";
  std::string policy = "all";
  std::string quant = "all";
  bool quick = false;
};

class Rng {
 public:
  explicit Rng(uint64_t seed) : s_(seed) {}
  uint32_t Next() {
    s_ = s_ * 6364136223846793005ull + 1442695040888963407ull;
    return static_cast<uint32_t>(s_ >> 33);
  }
  float Uniform() { return static_cast<float>(Next() >> 7) * (1.0f / 16777216.0f); }

 private:
  uint64_t s_;
};

struct Scene {
  core::Tensor features, confidence, density, receiver_confidence, receiver_density;
};

// Objects as Gaussian blobs of confidence (and of points); features ReLU'd noise, stronger on
// objects.
Scene MakeScene(int c, int h, int w, uint64_t seed) {
  Rng rng(seed);
  Scene s;
  s.features = core::Tensor(c, h, w);
  s.confidence = core::Tensor(1, h, w);
  s.density = core::Tensor(1, h, w);
  s.receiver_confidence = core::Tensor(1, h, w);
  s.receiver_density = core::Tensor(1, h, w);
  auto blobs = [&](core::Tensor* plane, int count, float peak) {
    for (int b = 0; b < count; ++b) {
      const float cx = rng.Uniform() * w, cy = rng.Uniform() * h,
                  sigma = 1.0f + 2.0f * rng.Uniform();
      for (int y = 0; y < h; ++y)
        for (int x = 0; x < w; ++x) {
          const float d2 = (x - cx) * (x - cx) + (y - cy) * (y - cy);
          plane->data()[y * w + x] += peak * std::exp(-d2 / (2 * sigma * sigma));
        }
    }
  };
  blobs(&s.confidence, 25, 0.9f);
  blobs(&s.receiver_confidence, 25, 0.9f);
  blobs(&s.density, 40, 30.0f);
  blobs(&s.receiver_density, 40, 30.0f);
  const int64_t n = int64_t{h} * w;
  for (int64_t i = 0; i < n; ++i) {
    float& conf = s.confidence.data()[i];
    conf = std::min(1.0f, conf + 0.05f * rng.Uniform());
    s.receiver_confidence.data()[i] = std::min(1.0f, s.receiver_confidence.data()[i]);
    s.density.data()[i] = std::floor(s.density.data()[i] + 3.0f * rng.Uniform());
    s.receiver_density.data()[i] = std::floor(s.receiver_density.data()[i] + 3.0f * rng.Uniform());
  }
  for (int ch = 0; ch < c; ++ch)
    for (int64_t i = 0; i < n; ++i) {
      const float v = (rng.Uniform() - 0.5f) * 2.0f + 2.0f * s.confidence.data()[i];
      s.features.data()[ch * n + i] = std::max(0.0f, v);
    }
  return s;
}

std::unique_ptr<model::LinearCompressor> RandomCompressor(int c, int cp) {
  Rng rng(99);
  core::RowMatrixXf ew(cp, c), dw(c, cp);
  const float scale = 1.0f / std::sqrt(static_cast<float>(c));
  for (int64_t i = 0; i < ew.size(); ++i) ew.data()[i] = (rng.Uniform() - 0.5f) * 2 * scale;
  for (int64_t i = 0; i < dw.size(); ++i) dw.data()[i] = (rng.Uniform() - 0.5f) * 2 * scale;
  auto lc = model::LinearCompressor::FromWeights(ew, Eigen::VectorXf::Zero(cp), dw,
                                                 Eigen::VectorXf::Zero(c));
  return lc.ok() ? std::move(lc).value() : nullptr;
}

struct Suite {
  const char* name;
  core::BevGrid grid;
};

// The codec's error on the sent cells: the decoded values against the features (through the
// compressor's round trip when it codes the channels).
double MaxSentCellError(const core::Tensor& features, int c, int64_t n,
                        const codec::SparseMessage& expanded,
                        const core::ChannelCompressor* compressor) {
  const int64_t k = static_cast<int64_t>(expanded.cells.size());
  core::RowMatrixXf ref(k, c);
  for (int64_t i = 0; i < k; ++i)
    for (int ch = 0; ch < c; ++ch) ref(i, ch) = features.data()[ch * n + expanded.cells[i]];
  if (compressor != nullptr && k > 0) {
    core::RowMatrixXf z, back;
    compressor->CompressCells(ref, &z);
    compressor->DecompressCells(z, &back);
    ref = back;
  }
  double max_err = 0;
  for (int64_t i = 0; i < k; ++i)
    for (int ch = 0; ch < c; ++ch)
      max_err = std::max(max_err, double(std::fabs(expanded.values[i * c + ch] - ref(i, ch))));
  return max_err;
}

// One figure: the message's size, encode and decode medians, and the error on the sent cells.
StatusOr<nlohmann::json> MeasureFigure(const CodecBenchOptions& opt, const Suite& suite,
                                       const Scene& scene, const codec::EncoderOptions& o, int c,
                                       int cp, double zero_us) {
  const int h = suite.grid.height(), w = suite.grid.width();
  const codec::EncodeInput input{scene.features, scene.confidence, scene.density,
                                 scene.receiver_confidence, scene.receiver_density};
  codec::MessageMeta meta;
  meta.grid = suite.grid;
  auto enc = codec::Encoder::Create(o);
  if (!enc.ok()) return enc.status();
  codec::DecoderOptions dopt;
  dopt.compressor = o.compressor;
  codec::Decoder dec(dopt);
  std::vector<uint8_t> bytes;
  codec::EncodeStats stats;
  codec::DenseMessage dense;
  codec::SparseMessage sparse, expanded;
  FADELINK_RETURN_IF_ERROR((*enc)->Encode(input, meta, &bytes, &stats));
  const int iters = o.policy == codec::Policy::kCbp ? opt.cbp_iters : opt.iters;
  const double enc_us =
      MedianUs(iters, [&] { (*enc)->Encode(input, meta, &bytes, &stats).IgnoreError(); });
  const double dense_us = MedianUs(
      opt.iters, [&] { dec.DecodeDense(bytes, &dense, codec::Channels::kExpanded).IgnoreError(); });
  const double sparse_us = MedianUs(
      opt.iters, [&] { dec.DecodeSparse(bytes, &sparse, codec::Channels::kCoded).IgnoreError(); });
  const double sparse_expand_us = MedianUs(opt.iters, [&] {
    dec.DecodeSparse(bytes, &expanded, codec::Channels::kExpanded).IgnoreError();
  });
  const double max_err =
      MaxSentCellError(scene.features, c, int64_t{h} * w, expanded, o.compressor);
  const std::string shape = std::to_string(c) + "x" + std::to_string(h) + "x" + std::to_string(w);
  return nlohmann::json{{"suite", suite.name},
                        {"shape", shape},
                        {"policy", codec::PolicyName(o.policy)},
                        {"ratio", o.ratio},
                        {"quant", codec::QuantName(o.quant)},
                        {"coded_channels", cp},
                        {"bytes", bytes.size()},
                        {"k", stats.k},
                        {"index_coding", codec::IndexCodingName(stats.index_coding)},
                        {"encode_us", enc_us},
                        {"decode_dense_us", dense_us},
                        {"zero_fill_us", zero_us},
                        {"dense_over_zero_fill", dense_us / zero_us},
                        {"decode_sparse_us", sparse_us},
                        {"decode_sparse_expand_us", sparse_expand_us},
                        {"max_abs_err", max_err},
                        {"iters", iters}};
}

void PrintFigure(bool json, const nlohmann::json& j) {
  if (json) {
    std::printf("%s\n", j.dump().c_str());
  } else {
    std::printf("%-6s %-10s %4.0f%% %-5s %3d %9zu %6lld %9.1f %9.1f %9.1f %9.1f %10.3g %6s\n",
                j["suite"].get<std::string>().c_str(), j["policy"].get<std::string>().c_str(),
                j["ratio"].get<float>() * 100, j["quant"].get<std::string>().c_str(),
                j["coded_channels"].get<int>(), j["bytes"].get<size_t>(),
                static_cast<long long>(j["k"].get<int64_t>()), j["encode_us"].get<double>(),
                j["decode_dense_us"].get<double>(), j["zero_fill_us"].get<double>(),
                j["decode_sparse_us"].get<double>(), j["max_abs_err"].get<double>(),
                j["index_coding"].get<std::string>().c_str());
  }
  std::fflush(stdout);
}

int RunCodecBench(const CodecBenchOptions& opt) {
  std::vector<Suite> suites;
  if (opt.shape == "all" || opt.shape == "opv2v")
    suites.push_back({"opv2v", core::BevGrid::Opv2v()});
  if (opt.shape == "all" || opt.shape == "dair")
    suites.push_back({"dair", core::BevGrid::DairV2x()});
  std::vector<codec::Policy> policies;
  for (codec::Policy p : {codec::Policy::kNone, codec::Policy::kDense, codec::Policy::kTopK,
                          codec::Policy::kThreshold, codec::Policy::kWhere2comm,
                          codec::Policy::kCosdh, codec::Policy::kFadeLead, codec::Policy::kCbp})
    if (opt.policy == "all" || opt.policy == codec::PolicyName(p)) policies.push_back(p);
  std::vector<codec::Quant> quants;
  for (codec::Quant q :
       {codec::Quant::kFp32, codec::Quant::kFp16, codec::Quant::kBf16, codec::Quant::kInt8})
    if (opt.quant == "all" || opt.quant == codec::QuantName(q)) quants.push_back(q);
  const int c = 256;
  auto compressor = RandomCompressor(c, 16);
  if (!opt.json)
    std::printf("%-6s %-10s %5s %-5s %3s %9s %6s %9s %9s %9s %9s %10s %6s\n", "suite", "policy",
                "ratio", "quant", "C'", "bytes", "k", "enc_us", "dense_us", "zero_us", "sparse_us",
                "max_err", "index");
  for (const Suite& suite : suites) {
    const Scene scene = MakeScene(c, suite.grid.height(), suite.grid.width(), 7);
    // The reference the dense decode is held to: zero-filling the C x H x W output.
    core::Tensor zero(c, suite.grid.height(), suite.grid.width());
    const double zero_us = MedianUs(opt.iters, [&] { zero.SetZero(); });
    for (codec::Policy policy : policies) {
      for (float ratio : {0.01f, 0.05f, 0.10f}) {
        for (codec::Quant quant : quants) {
          for (int cp : {c, 16}) {
            if (cp != c && policy != codec::Policy::kFadeLead && policy != codec::Policy::kCosdh)
              continue;
            codec::EncoderOptions o;
            o.policy = policy;
            o.ratio = ratio;
            o.quant = quant;
            o.compressor = cp == c ? nullptr : compressor.get();
            o.cbp.tau = ratio;
            auto figure = MeasureFigure(opt, suite, scene, o, c, cp, zero_us);
            if (!figure.ok()) {
              std::fprintf(stderr, "encode: %s\n", figure.status().ToString().c_str());
              return 1;
            }
            PrintFigure(opt.json, figure.value());
          }
        }
      }
    }
  }
  return 0;
}

}  // namespace

void AddCodecSuite(CLI::App& bench) {
  auto opt = std::make_shared<CodecBenchOptions>();
  CLI::App* cmd =
      bench.add_subcommand("codec", "Codec sizes and timings: every policy, ratio, quantisation");
  cmd->add_flag("--json", opt->json, "One JSON object per line");
  cli::AddOption(cmd, "--iters", opt->iters, "Repetitions per figure (median)")
      ->capture_default_str();
  cli::AddOption(cmd, "--cbp-iters", opt->cbp_iters, "Repetitions for cbp encodes")
      ->capture_default_str();
  cli::AddOption(cmd, "--shape", opt->shape, "opv2v, dair or all")->capture_default_str();
  cli::AddOption(cmd, "--policy", opt->policy, "One policy or all")->capture_default_str();
  cli::AddOption(cmd, "--quant", opt->quant, "One quantisation or all")->capture_default_str();
  cmd->add_flag("--quick", opt->quick, "3 repetitions (cbp 1), fp16 only unless --quant is given");
  cmd->callback([opt] {
    CodecBenchOptions o = *opt;
    if (o.quick) {
      o.iters = std::min(o.iters, 3);
      o.cbp_iters = std::min(o.cbp_iters, 1);
      if (o.quant == "all") o.quant = "fp16";
    }
    if (RunCodecBench(o) != 0) throw CLI::RuntimeError(1);
  });
}

}  // namespace fadelink::bench
