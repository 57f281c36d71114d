#include "fadelink/agents/codec_commands.h"

#include <Eigen/Eigenvalues>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <iterator>
#include <memory>

#include "fadelink/codec/codec.h"
#include "fadelink/model/compressor.h"
#include "fadelink/model/confidence.h"
#include "fadelink/core/npy.h"
#include "fadelink/core/safetensors.h"

namespace fadelink::agents {
namespace {

// Reports a failed Status the CLI11 way: message on stderr, non-zero exit.
void Check(const Status& s, const std::string& what) {
  if (!s.ok()) {
    std::fprintf(stderr, "fadelink: %s: %s\n", what.c_str(), s.ToString().c_str());
    throw CLI::RuntimeError(1);
  }
}
template <typename T>
T Take(StatusOr<T> v, const std::string& what) {
  Check(v.status(), what);
  return std::move(v).value();
}

bool EndsWith(const std::string& s, const std::string& suffix) {
  return s.size() >= suffix.size() && s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}

StatusOr<std::vector<uint8_t>> ReadBytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return Status(StatusCode::kIoError, "cannot open " + path);
  return std::vector<uint8_t>(std::istreambuf_iterator<char>(in), {});
}

Status WriteBytes(const std::string& path, const std::vector<uint8_t>& bytes) {
  std::ofstream out(path, std::ios::binary);
  out.write(reinterpret_cast<const char*>(bytes.data()), static_cast<std::streamsize>(bytes.size()));
  if (!out) return Status(StatusCode::kIoError, "cannot write " + path);
  return OkStatus();
}

// The compressor and the file it maps (the compressor's weights are copies, the file may go).
StatusOr<std::unique_ptr<core::ChannelCompressor>> LoadCompressorFile(const std::string& path,
                                                                      const std::string& prefix) {
  FADELINK_ASSIGN_OR_RETURN(auto file, core::SafetensorsFile::Open(path));
  return model::LoadCompressor(*file, prefix);
}

void PrintHeader(const codec::MessageHeader& h, size_t bytes) {
  std::printf("message     %zu bytes (header %zu, index %u, payload %u, body on wire %u%s, checksum %zu)\n",
              bytes, codec::kHeaderSize, h.index_bytes, h.payload_bytes, h.body_bytes,
              h.zstd ? " zstd" : "", codec::kChecksumSize);
  std::printf("version     %u\n", h.version);
  std::printf("sender      %u  frame %u  timestamp %lld ns\n", h.meta.sender, h.meta.sequence,
              static_cast<long long>(h.meta.stamp_ns));
  std::printf("grid        %d x %d cells (W x H), x [%g, %g] y [%g, %g] m, voxel %g m, downsample %d\n",
              h.width, h.height, h.meta.grid.x_min, h.meta.grid.x_max, h.meta.grid.y_min,
              h.meta.grid.y_max, h.meta.grid.voxel_size, h.meta.grid.downsample);
  std::printf("channels    C %d  C' %d  %s\n", h.channels, h.compressed_channels,
              std::string(codec::QuantName(h.quant)).c_str());
  std::printf("selection   policy %s  k %lld  ratio %.4f%%  index coding %s\n",
              std::string(codec::PolicyName(h.policy)).c_str(), static_cast<long long>(h.k),
              100.0 * h.ratio(), std::string(codec::IndexCodingName(h.index_coding)).c_str());
  const auto& p = h.meta.pose;
  std::printf("pose        [%g %g %g %g; %g %g %g %g; %g %g %g %g]\n", p[0], p[1], p[2], p[3], p[4],
              p[5], p[6], p[7], p[8], p[9], p[10], p[11]);
}

struct EncodeArgs {
  std::string features, confidence, density, receiver_confidence, receiver_density;
  std::string confidence_head, compressor, compressor_prefix, grid = "auto", output;
  std::string policy = "fadelead", quant = "fp16";
  float ratio = 0.01f;
  std::optional<float> threshold;
  int zstd = 0;
  size_t budget = 0;
  uint32_t sender = 0, frame = 0;
  bool cbp_budget_mode = false;
  float cbp_r = 0.1f, cbp_tau = 0.01f;
};

void RunEncode(const EncodeArgs& a) {
  const core::Tensor features = Take(ReadFeatureFile(a.features), "reading " + a.features);
  auto optional_plane = [](const std::string& spec) {
    return spec.empty() ? core::Tensor() : Take(ReadFeatureFile(spec), "reading " + spec);
  };
  const core::Tensor conf = optional_plane(a.confidence), dens = optional_plane(a.density),
                     rconf = optional_plane(a.receiver_confidence),
                     rdens = optional_plane(a.receiver_density);
  codec::EncoderOptions o;
  o.policy = Take(codec::PolicyFromName(a.policy), "--policy");
  o.quant = Take(codec::QuantFromName(a.quant), "--quant");
  o.ratio = a.ratio;
  o.threshold = a.threshold;
  o.zstd_level = a.zstd;
  o.byte_budget = a.budget;
  o.cbp.r = a.cbp_r;
  o.cbp.tau = a.cbp_tau;
  o.cbp.budget_mode = a.cbp_budget_mode;
  std::unique_ptr<core::ChannelCompressor> comp;
  if (!a.compressor.empty()) {
    comp = Take(LoadCompressorFile(a.compressor, a.compressor_prefix), "loading " + a.compressor);
    o.compressor = comp.get();
  }
  std::unique_ptr<core::SafetensorsFile> head_file;
  std::optional<model::ConfidenceGenerator> head;
  if (!a.confidence_head.empty()) {
    head_file = Take(core::SafetensorsFile::Open(a.confidence_head), "opening " + a.confidence_head);
    head.emplace(Take(model::ConfidenceGenerator::Load(*head_file), "loading the confidence head"));
    o.confidence_fn = [&](core::ConstTensorView f, core::Tensor* out) { return head->Run(f, out); };
  }
  auto encoder = Take(codec::Encoder::Create(o), "encoder options");
  codec::MessageMeta meta;
  meta.sender = a.sender;
  meta.sequence = a.frame;
  meta.stamp_ns = std::chrono::duration_cast<std::chrono::nanoseconds>(
                          std::chrono::system_clock::now().time_since_epoch())
                          .count();
  meta.grid = Take(GridFor(a.grid, features.height(), features.width()), "--grid");
  codec::EncodeInput in{features, conf, dens, rconf, rdens};
  std::vector<uint8_t> bytes;
  codec::EncodeStats stats;
  Check(encoder->Encode(in, meta, &bytes, &stats), "encoding " + a.features);
  if (!a.output.empty()) Check(WriteBytes(a.output, bytes), "writing");

  // Reconstruction error of the sent cells against the original features.
  codec::DecoderOptions dopt;
  dopt.compressor = comp.get();
  codec::Decoder decoder(dopt);
  codec::SparseMessage sparse;
  Check(decoder.DecodeSparse(bytes, &sparse, codec::Channels::kExpanded), "decoding the message back");
  double max_err = 0, sq = 0, ref = 0;
  const int c = features.channels();
  const int64_t hw = features.shape().cells();
  for (size_t i = 0; i < sparse.cells.size(); ++i)
    for (int ch = 0; ch < c; ++ch) {
      const double x = features.data()[ch * hw + sparse.cells[i]];
      const double e = sparse.values[i * c + ch] - x;
      max_err = std::max(max_err, std::fabs(e));
      sq += e * e;
      ref += x * x;
    }
  const double n = std::max<double>(1.0, static_cast<double>(sparse.cells.size()) * c);
  const double dense_bytes = static_cast<double>(features.size()) * 4;
  std::printf("input       %d x %d x %d (%.0f bytes as fp32)\n", c, features.height(),
              features.width(), dense_bytes);
  std::printf("sent        k %lld of %lld candidates, ratio %.4f%%%s, index coding %s\n",
              static_cast<long long>(stats.k), static_cast<long long>(stats.candidates),
              100.0 * stats.ratio, stats.budget_limited ? " (budget-limited)" : "",
              std::string(codec::IndexCodingName(stats.index_coding)).c_str());
  std::printf("bytes       %zu total = %zu header + %zu index + %zu payload -> %zu body%s + %zu checksum\n",
              stats.total_bytes, codec::kHeaderSize, stats.index_bytes, stats.payload_bytes,
              stats.body_bytes, stats.zstd ? " (zstd)" : "", codec::kChecksumSize);
  std::printf("compression %.1fx against dense fp32\n", dense_bytes / static_cast<double>(bytes.size()));
  std::printf("error       max abs %.6g  rmse %.6g  relative %.6g (sent cells, C' -> C included)\n",
              max_err, std::sqrt(sq / n), ref > 0 ? std::sqrt(sq / ref) : 0.0);
}

void RunDecode(const std::string& input, const std::string& output, const std::string& mask,
               const std::string& compressor, const std::string& prefix, bool sparse_only) {
  const auto bytes = Take(ReadBytes(input), "reading " + input);
  std::unique_ptr<core::ChannelCompressor> comp;
  if (!compressor.empty())
    comp = Take(LoadCompressorFile(compressor, prefix), "loading " + compressor);
  codec::DecoderOptions dopt;
  dopt.compressor = comp.get();
  codec::Decoder decoder(dopt);
  const bool expand = comp != nullptr;
  if (sparse_only) {
    codec::SparseMessage s;
    Check(decoder.DecodeSparse(bytes, &s, expand ? codec::Channels::kExpanded : codec::Channels::kCoded), "decoding " + input);
    PrintHeader(s.header, bytes.size());
    if (!output.empty())
      Check(core::WriteNpy(output, {static_cast<int64_t>(s.cells.size()), s.channels},
                           s.values.data()),
            "writing " + output);
    std::printf("sparse      %zu cells x %d channels%s\n", s.cells.size(), s.channels,
                output.empty() ? "" : (" -> " + output).c_str());
    return;
  }
  codec::DenseMessage d;
  Check(decoder.DecodeDense(bytes, &d, expand ? codec::Channels::kExpanded : codec::Channels::kCoded), "decoding " + input);
  PrintHeader(d.header, bytes.size());
  if (!output.empty()) Check(core::WriteNpy(output, d.features), "writing " + output);
  if (!mask.empty()) Check(core::WriteNpy(mask, d.mask), "writing " + mask);
  std::printf("dense       %d x %d x %d%s\n", d.features.channels(), d.features.height(),
              d.features.width(), output.empty() ? "" : (" -> " + output).c_str());
}

void RunInspect(const std::string& input) {
  const auto bytes = Take(ReadBytes(input), "reading " + input);
  const auto header = Take(codec::Decoder::PeekHeader(bytes), "header of " + input);
  PrintHeader(header, bytes.size());
  codec::Decoder decoder;
  codec::SparseMessage s;
  const Status full = decoder.DecodeSparse(bytes, &s, codec::Channels::kCoded);
  std::printf("valid       %s\n", full.ok() ? "yes (checksum, index and payload verified)"
                                            : full.ToString().c_str());
  if (!full.ok()) throw CLI::RuntimeError(1);
}

// PCA over every cell of every sample: encoder z = V^T (x - mean), decoder x = V z + mean, with V
// the top C' eigenvectors of the channel covariance.
void RunFit(const std::vector<std::string>& inputs, int out_channels, const std::string& output,
            const std::string& prefix) {
  int c = -1;
  Eigen::VectorXd sum;
  Eigen::MatrixXd outer;
  int64_t samples = 0;
  for (const std::string& spec : inputs) {
    const core::Tensor f = Take(ReadFeatureFile(spec), "reading " + spec);
    if (c < 0) {
      c = f.channels();
      sum = Eigen::VectorXd::Zero(c);
      outer = Eigen::MatrixXd::Zero(c, c);
    } else if (f.channels() != c) {
      Check(Status(StatusCode::kShapeMismatch, spec + " has " + std::to_string(f.channels()) +
                                                   " channels, the first file " + std::to_string(c)),
            "fit");
    }
    const Eigen::MatrixXd x = f.matrix().cast<double>();  // C x cells
    sum += x.rowwise().sum();
    outer.noalias() += x * x.transpose();
    samples += x.cols();
  }
  if (out_channels < 1 || out_channels > c)
    Check(Status(StatusCode::kInvalidArgument, "--channels must lie in [1, " + std::to_string(c) + "]"), "fit");
  const Eigen::VectorXd mean = sum / static_cast<double>(samples);
  const Eigen::MatrixXd cov = outer / static_cast<double>(samples) - mean * mean.transpose();
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(cov);
  // Eigen sorts eigenvalues ascending: the last C' columns are the principal directions.
  const Eigen::MatrixXd v = eig.eigenvectors().rightCols(out_channels).rowwise().reverse();
  const Eigen::VectorXd values = eig.eigenvalues().reverse().cwiseMax(0.0);
  const double total = values.sum();
  core::RowMatrixXf enc_w = v.transpose().cast<float>();  // [C', C]
  Eigen::VectorXf enc_b = (-(v.transpose() * mean)).cast<float>();
  core::RowMatrixXf dec_w = v.cast<float>();  // [C, C']
  Eigen::VectorXf dec_b = mean.cast<float>();
  core::SafetensorsWriter writer;
  auto add = [&](const std::string& name, std::vector<int64_t> shape, const float* p, size_t n) {
    Check(writer.AddFloat(prefix + name, std::move(shape), std::span<const float>(p, n)), name);
  };
  add("encoder.weight", {out_channels, c, 1, 1}, enc_w.data(), enc_w.size());
  add("encoder.bias", {out_channels}, enc_b.data(), enc_b.size());
  add("decoder.weight", {c, out_channels, 1, 1}, dec_w.data(), dec_w.size());
  add("decoder.bias", {c}, dec_b.data(), dec_b.size());
  writer.SetMetadata("fadelink", "pca linear compressor");
  writer.SetMetadata("samples", std::to_string(samples));
  Check(writer.Write(output), "writing " + output);
  std::printf("fit         %zu files, %lld cells, C %d -> C' %d\n", inputs.size(),
              static_cast<long long>(samples), c, out_channels);
  std::printf("explained   %.4f%% of the variance\n",
              total > 0 ? 100.0 * values.head(out_channels).sum() / total : 100.0);
  for (int i = 0; i < std::min(out_channels, 8); ++i)
    std::printf("  component %d: %.4f%%\n", i, total > 0 ? 100.0 * values[i] / total : 0.0);
  std::printf("wrote       %s (%sencoder.weight/bias, %sdecoder.weight/bias)\n", output.c_str(),
              prefix.c_str(), prefix.c_str());
}

}  // namespace

StatusOr<core::Tensor> ReadFeatureFile(const std::string& spec) {
  if (EndsWith(spec, ".npy")) return core::ReadNpyTensor(spec);
  std::string path = spec, name;
  const size_t colon = spec.rfind(':');
  if (colon != std::string::npos && EndsWith(spec.substr(0, colon), ".safetensors")) {
    path = spec.substr(0, colon);
    name = spec.substr(colon + 1);
  }
  if (!EndsWith(path, ".safetensors"))
    return Status(StatusCode::kInvalidArgument,
                  "'" + spec + "': expected a .npy or .safetensors[:tensor] file");
  FADELINK_ASSIGN_OR_RETURN(auto file, core::SafetensorsFile::Open(path));
  if (name.empty()) {
    if (file->tensors().size() != 1)
      return Status(StatusCode::kInvalidArgument,
                    path + " holds " + std::to_string(file->tensors().size()) +
                        " tensors: name one as file.safetensors:name");
    name = file->tensors()[0].name;
  }
  return file->ReadTensor(name);
}

StatusOr<core::BevGrid> GridFor(const std::string& name, int height, int width) {
  if (name != "auto") return core::BevGrid::FromName(name);
  for (const core::BevGrid& g : {core::BevGrid::Opv2v(), core::BevGrid::DairV2x()})
    if (g.height() == height && g.width() == width) return g;
  core::BevGrid g;
  const float half_w = 0.5f * width * g.cell_size(), half_h = 0.5f * height * g.cell_size();
  g.x_min = -half_w;
  g.x_max = half_w;
  g.y_min = -half_h;
  g.y_max = half_h;
  FADELINK_RETURN_IF_ERROR(g.Validate());
  return g;
}

void AddCodecCommands(CLI::App& app) {
  auto encode_args = std::make_shared<EncodeArgs>();
  CLI::App* enc = app.add_subcommand("encode", "Encode a feature map into one FadeLink message");
  EncodeArgs& e = *encode_args;
  enc->add_option("features", e.features, "C x H x W features (.npy or .safetensors[:tensor])")->required();
  enc->add_option("-o,--output", e.output, "Write the message here");
  enc->add_option("--confidence", e.confidence, "1 x H x W confidence map");
  enc->add_option("--density", e.density, "1 x H x W points per cell");
  enc->add_option("--receiver-confidence", e.receiver_confidence, "Receiver's confidence (where2comm request)");
  enc->add_option("--receiver-density", e.receiver_density, "Receiver's density (cosdh demand)");
  enc->add_option("--confidence-head", e.confidence_head, "Confidence generator weights when no map is given");
  enc->add_option("--policy", e.policy, "none, dense, topk, threshold, where2comm, cosdh, fadelead, cbp")->capture_default_str();
  enc->add_option("--ratio", e.ratio, "Cap on the fraction of cells sent")->capture_default_str();
  enc->add_option("--threshold", e.threshold, "Threshold mode: score > t");
  enc->add_option("--quant", e.quant, "fp32, fp16, bf16, int8")->capture_default_str();
  enc->add_option("--zstd", e.zstd, "zstd level, 0 = off")->capture_default_str();
  enc->add_option("--budget", e.budget, "Byte budget per message (rate control)");
  enc->add_option("--compressor", e.compressor, "Channel compressor weights (.safetensors)");
  enc->add_option("--compressor-prefix", e.compressor_prefix, "Tensor name prefix in that file");
  enc->add_option("--grid", e.grid, "opv2v, dair, v2xr or auto")->capture_default_str();
  enc->add_option("--sender", e.sender, "Sender id");
  enc->add_option("--frame", e.frame, "Frame sequence number");
  enc->add_option("--cbp-r", e.cbp_r, "CBP anchor ratio r")->capture_default_str();
  enc->add_option("--cbp-tau", e.cbp_tau, "CBP mined ratio tau")->capture_default_str();
  enc->add_flag("--cbp-budget-mode", e.cbp_budget_mode, "Spend leftover budget on mined background");
  enc->callback([encode_args] { RunEncode(*encode_args); });

  struct DecodeArgs {
    std::string input, output, mask, compressor, prefix;
    bool sparse = false;
  };
  auto da = std::make_shared<DecodeArgs>();
  CLI::App* dec = app.add_subcommand("decode", "Decode a message to a dense .npy (or sparse cells)");
  dec->add_option("message", da->input, "Encoded message")->required();
  dec->add_option("-o,--output", da->output, "Dense C x H x W .npy (sparse: [k, C] .npy)");
  dec->add_option("--mask", da->mask, "1 x H x W mask .npy");
  dec->add_option("--compressor", da->compressor, "Decompressor weights for C' -> C");
  dec->add_option("--compressor-prefix", da->prefix, "Tensor name prefix in that file");
  dec->add_flag("--sparse", da->sparse, "Decode cells only, no dense map");
  dec->callback([da] { RunDecode(da->input, da->output, da->mask, da->compressor, da->prefix, da->sparse); });

  auto inspect_input = std::make_shared<std::string>();
  CLI::App* ins = app.add_subcommand("inspect", "Print a message's header and check it");
  ins->add_option("message", *inspect_input, "Encoded message")->required();
  ins->callback([inspect_input] { RunInspect(*inspect_input); });

  struct FitArgs {
    std::vector<std::string> inputs;
    int channels = 16;
    std::string output, prefix;
  };
  auto fa = std::make_shared<FitArgs>();
  CLI::App* fit = app.add_subcommand("fit", "Fit a PCA channel compressor C -> C' from sample feature files");
  fit->add_option("features", fa->inputs, "Sample C x H x W feature files")->required();
  fit->add_option("--channels", fa->channels, "C'")->capture_default_str();
  fit->add_option("-o,--output", fa->output, "Output .safetensors")->required();
  fit->add_option("--prefix", fa->prefix, "Tensor name prefix");
  fit->callback([fa] { RunFit(fa->inputs, fa->channels, fa->output, fa->prefix); });
}

}  // namespace fadelink::agents
