#include "fadelink/agents/tools/codec_files.h"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <memory>
#include <optional>

#include "fadelink/core/file_io.h"
#include "fadelink/core/npy.h"
#include "fadelink/core/safetensors.h"
#include "fadelink/model/compressor.h"
#include "fadelink/model/confidence.h"

namespace fadelink::agents {
namespace {

bool EndsWith(const std::string& s, const std::string& suffix) {
  return s.size() >= suffix.size() &&
         s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}

// The .npy files of one decode, all created before any is written and renamed together at the
// end, so a command that fails (a folder missing for the mask, a full disk) leaves none of them.
class NpyOutputs {
 public:
  Status Add(const std::string& path, std::vector<int64_t> shape, std::span<const float> values) {
    if (path.empty()) return OkStatus();
    auto writer = core::NpyStreamWriter::Create(path, core::NpyDtype::kFloat32, std::move(shape));
    if (!writer.ok()) return writer.status().WithContext("writing " + path);
    writers_.push_back(std::move(writer).value());
    values_.push_back(values);
    return OkStatus();
  }
  Status Write() {
    for (size_t i = 0; i < writers_.size(); ++i)
      FADELINK_RETURN_IF_ERROR(
          writers_[i]->Append(values_[i]).WithContext("writing " + writers_[i]->path()));
    for (size_t i = 0; i < writers_.size(); ++i) {
      const Status s = writers_[i]->Finish();
      if (s.ok()) continue;
      for (size_t j = 0; j < i; ++j) std::remove(writers_[j]->path().c_str());
      return s.WithContext("writing " + writers_[i]->path());
    }
    return OkStatus();
  }

 private:
  std::vector<std::unique_ptr<core::NpyStreamWriter>> writers_;
  std::vector<std::span<const float>> values_;
};

// The compressor and the file it maps (the compressor's weights are copies, the file may go).
StatusOr<std::unique_ptr<core::ChannelCompressor>> LoadCompressorFile(const std::string& path,
                                                                      const std::string& prefix) {
  FADELINK_ASSIGN_OR_RETURN(auto file, core::SafetensorsFile::Open(path));
  return model::LoadCompressor(*file, prefix);
}

// The planes an encode reads besides the features: empty spec -> no plane.
StatusOr<core::Tensor> OptionalPlane(const std::string& spec) {
  if (spec.empty()) return core::Tensor();
  auto t = ReadFeatureFile(spec);
  if (!t.ok()) return t.status().WithContext("reading " + spec);
  return t;
}

// Reconstruction error of the sent cells against the original features.
void MeasureError(const core::Tensor& features, const codec::SparseMessage& sparse,
                  EncodeFileResult* r) {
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
  r->max_abs_error = max_err;
  r->rmse = std::sqrt(sq / n);
  r->relative_error = ref > 0 ? std::sqrt(sq / ref) : 0.0;
}

}  // namespace

StatusOr<EncodeFileResult> EncodeFeatureFile(const EncodeFileOptions& a) {
  auto features_or = ReadFeatureFile(a.features);
  if (!features_or.ok()) return features_or.status().WithContext("reading " + a.features);
  const core::Tensor features = std::move(features_or).value();
  FADELINK_ASSIGN_OR_RETURN(const core::Tensor conf, OptionalPlane(a.confidence));
  FADELINK_ASSIGN_OR_RETURN(const core::Tensor dens, OptionalPlane(a.density));
  FADELINK_ASSIGN_OR_RETURN(const core::Tensor rconf, OptionalPlane(a.receiver_confidence));
  FADELINK_ASSIGN_OR_RETURN(const core::Tensor rdens, OptionalPlane(a.receiver_density));
  codec::EncoderOptions o;
  auto policy = codec::PolicyFromName(a.policy);
  if (!policy.ok()) return policy.status().WithContext("--policy");
  o.policy = *policy;
  auto quant = codec::QuantFromName(a.quant);
  if (!quant.ok()) return quant.status().WithContext("--quant");
  o.quant = *quant;
  o.ratio = a.ratio;
  o.threshold = a.threshold;
  o.zstd_level = a.zstd;
  o.byte_budget = a.budget;
  o.cbp.r = a.cbp_r;
  o.cbp.tau = a.cbp_tau;
  o.cbp.budget_mode = a.cbp_budget_mode;
  std::unique_ptr<core::ChannelCompressor> comp;
  if (!a.compressor.empty()) {
    auto loaded = LoadCompressorFile(a.compressor, a.compressor_prefix);
    if (!loaded.ok()) return loaded.status().WithContext("loading " + a.compressor);
    comp = std::move(loaded).value();
    o.compressor = comp.get();
  }
  std::unique_ptr<core::SafetensorsFile> head_file;
  std::optional<model::ConfidenceGenerator> head;
  if (!a.confidence_head.empty()) {
    auto file = core::SafetensorsFile::Open(a.confidence_head);
    if (!file.ok()) return file.status().WithContext("opening " + a.confidence_head);
    head_file = std::move(file).value();
    auto gen = model::ConfidenceGenerator::Load(*head_file);
    if (!gen.ok()) return gen.status().WithContext("loading the confidence head");
    head.emplace(std::move(gen).value());
    o.confidence_fn = [&](core::ConstTensorView f, core::Tensor* out) { return head->Run(f, out); };
  }
  auto encoder = codec::Encoder::Create(o);
  if (!encoder.ok()) return encoder.status().WithContext("encoder options");
  codec::MessageMeta meta;
  meta.sender = a.sender;
  meta.sequence = a.frame;
  meta.stamp_ns = std::chrono::duration_cast<std::chrono::nanoseconds>(
                      std::chrono::system_clock::now().time_since_epoch())
                      .count();
  auto grid = GridFor(a.grid, features.height(), features.width());
  if (!grid.ok()) return grid.status().WithContext("--grid");
  meta.grid = *grid;
  codec::EncodeInput in{features, conf, dens, rconf, rdens};
  EncodeFileResult r;
  r.channels = features.channels();
  r.height = features.height();
  r.width = features.width();
  FADELINK_RETURN_IF_ERROR(
      (*encoder)->Encode(in, meta, &r.message, &r.stats).WithContext("encoding " + a.features));
  if (!a.output.empty())
    FADELINK_RETURN_IF_ERROR(core::WriteFileAtomic(a.output, r.message).WithContext("writing"));
  codec::DecoderOptions dopt;
  dopt.compressor = comp.get();
  codec::Decoder decoder(dopt);
  codec::SparseMessage sparse;
  FADELINK_RETURN_IF_ERROR(decoder.DecodeSparse(r.message, &sparse, codec::Channels::kExpanded)
                               .WithContext("decoding the message back"));
  MeasureError(features, sparse, &r);
  return r;
}

StatusOr<DecodeFileResult> DecodeMessageFile(const DecodeFileOptions& a) {
  auto bytes = core::ReadFileBytes(a.input);
  if (!bytes.ok()) return bytes.status().WithContext("reading " + a.input);
  std::unique_ptr<core::ChannelCompressor> comp;
  if (!a.compressor.empty()) {
    auto loaded = LoadCompressorFile(a.compressor, a.prefix);
    if (!loaded.ok()) return loaded.status().WithContext("loading " + a.compressor);
    comp = std::move(loaded).value();
  }
  codec::DecoderOptions dopt;
  dopt.compressor = comp.get();
  dopt.max_decode_bytes = a.max_decode_bytes;
  codec::Decoder decoder(dopt);
  // With the compressor at hand the message's C' channels are expanded back to C.
  const codec::Channels channels =
      comp != nullptr ? codec::Channels::kExpanded : codec::Channels::kCoded;
  DecodeFileResult r;
  r.bytes = bytes->size();
  r.sparse = a.sparse;
  if (a.sparse) {
    codec::SparseMessage s;
    FADELINK_RETURN_IF_ERROR(
        decoder.DecodeSparse(*bytes, &s, channels).WithContext("decoding " + a.input));
    r.header = s.header;
    r.cells = s.cells.size();
    r.channels = s.channels;
    NpyOutputs outputs;
    FADELINK_RETURN_IF_ERROR(
        outputs.Add(a.output, {static_cast<int64_t>(s.cells.size()), s.channels}, s.values));
    FADELINK_RETURN_IF_ERROR(outputs.Write());
    return r;
  }
  codec::DenseMessage d;
  FADELINK_RETURN_IF_ERROR(
      decoder.DecodeDense(*bytes, &d, channels).WithContext("decoding " + a.input));
  r.header = d.header;
  r.channels = d.features.channels();
  r.height = d.features.height();
  r.width = d.features.width();
  auto plane = [](const core::Tensor& t) {
    return std::span<const float>(t.data(), static_cast<size_t>(t.size()));
  };
  NpyOutputs outputs;
  FADELINK_RETURN_IF_ERROR(
      outputs.Add(a.output, {r.channels, r.height, r.width}, plane(d.features)));
  FADELINK_RETURN_IF_ERROR(outputs.Add(a.mask, {1, r.height, r.width}, plane(d.mask)));
  FADELINK_RETURN_IF_ERROR(outputs.Write());
  return r;
}

StatusOr<InspectFileResult> InspectMessageFile(const std::string& input, size_t max_decode_bytes) {
  auto bytes = core::ReadFileBytes(input);
  if (!bytes.ok()) return bytes.status().WithContext("reading " + input);
  auto header = codec::Decoder::PeekHeader(*bytes);
  if (!header.ok()) return header.status().WithContext("header of " + input);
  InspectFileResult r;
  r.header = *header;
  r.bytes = bytes->size();
  codec::DecoderOptions dopt;
  dopt.max_decode_bytes = max_decode_bytes;
  codec::Decoder decoder(dopt);
  codec::SparseMessage s;
  r.full_decode = decoder.DecodeSparse(*bytes, &s, codec::Channels::kCoded);
  return r;
}

// PCA over every cell of every sample: encoder z = V^T (x - mean), decoder x = V z + mean, with V
// the top C' eigenvectors of the channel covariance.
StatusOr<FitFileResult> FitPcaCompressor(const std::vector<std::string>& inputs, int out_channels,
                                         const std::string& output, const std::string& prefix) {
  int c = -1;
  Eigen::VectorXd sum;
  Eigen::MatrixXd outer;
  int64_t samples = 0;
  for (const std::string& spec : inputs) {
    auto read = ReadFeatureFile(spec);
    if (!read.ok()) return read.status().WithContext("reading " + spec);
    const core::Tensor& f = *read;
    if (c < 0) {
      c = f.channels();
      sum = Eigen::VectorXd::Zero(c);
      outer = Eigen::MatrixXd::Zero(c, c);
    } else if (f.channels() != c) {
      return Status(StatusCode::kShapeMismatch,
                    "fit: " + spec + " has " + std::to_string(f.channels()) +
                        " channels, the first file " + std::to_string(c));
    }
    const Eigen::MatrixXd x = f.matrix().cast<double>();  // C x cells
    sum += x.rowwise().sum();
    outer.noalias() += x * x.transpose();
    samples += x.cols();
  }
  if (out_channels < 1 || out_channels > c)
    return Status(StatusCode::kInvalidArgument,
                  "fit: --channels must lie in [1, " + std::to_string(c) + "]");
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
    return writer.AddFloat(prefix + name, std::move(shape), std::span<const float>(p, n))
        .WithContext(name);
  };
  FADELINK_RETURN_IF_ERROR(
      add("encoder.weight", {out_channels, c, 1, 1}, enc_w.data(), enc_w.size()));
  FADELINK_RETURN_IF_ERROR(add("encoder.bias", {out_channels}, enc_b.data(), enc_b.size()));
  FADELINK_RETURN_IF_ERROR(
      add("decoder.weight", {c, out_channels, 1, 1}, dec_w.data(), dec_w.size()));
  FADELINK_RETURN_IF_ERROR(add("decoder.bias", {c}, dec_b.data(), dec_b.size()));
  writer.SetMetadata("fadelink", "pca linear compressor");
  writer.SetMetadata("samples", std::to_string(samples));
  FADELINK_RETURN_IF_ERROR(writer.Write(output).WithContext("writing " + output));
  FitFileResult r;
  r.files = inputs.size();
  r.samples = samples;
  r.channels = c;
  r.out_channels = out_channels;
  r.explained = total > 0 ? values.head(out_channels).sum() / total : 1.0;
  for (int i = 0; i < out_channels; ++i) r.component.push_back(total > 0 ? values[i] / total : 0.0);
  return r;
}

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

}  // namespace fadelink::agents
