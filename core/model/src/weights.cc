// GCC 12 reports a false -Wmaybe-uninitialized inside its own AVX-512 intrinsics when Eigen's
// packet math is inlined (as in ops.cc).
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"

#include "fadelink/model/weights.h"

#include <utility>
#include <vector>

namespace fadelink::model {
namespace {

std::string ShapeText(std::span<const int64_t> shape) {
  std::string s = "[";
  for (size_t i = 0; i < shape.size(); ++i) s += (i ? ", " : "") + std::to_string(shape[i]);
  return s + "]";
}

std::string DimText(int64_t dim) { return dim == kAnyDim ? "*" : std::to_string(dim); }

// Finds `name` and checks its shape against `want` (kAnyDim entries match any positive size).
StatusOr<std::vector<int64_t>> CheckedShape(const core::SafetensorsFile& file,
                                            const std::string& name,
                                            std::span<const int64_t> want) {
  const core::TensorInfo* info = file.Find(name);
  if (info == nullptr) return Status(StatusCode::kNotFound, "tensor '" + name + "' is missing");
  bool ok = info->shape.size() == want.size();
  for (size_t i = 0; ok && i < want.size(); ++i) {
    ok = info->shape[i] > 0 && (want[i] == kAnyDim || info->shape[i] == want[i]);
  }
  if (!ok) {
    std::string expected = "[";
    for (size_t i = 0; i < want.size(); ++i) expected += (i ? ", " : "") + DimText(want[i]);
    return Status(StatusCode::kShapeMismatch, "tensor '" + name + "' has shape " +
                                                  ShapeText(info->shape) + ", expected " +
                                                  expected + "]");
  }
  return info->shape;
}

Status ReadVector(const core::SafetensorsFile& file, const std::string& name, int64_t size,
                  Eigen::VectorXf* out) {
  const int64_t want[] = {size};
  FADELINK_RETURN_IF_ERROR(CheckedShape(file, name, want).status());
  std::vector<float> values;
  FADELINK_RETURN_IF_ERROR(file.ReadFloat(name, want, &values));
  *out = Eigen::Map<const Eigen::VectorXf>(values.data(), size);
  return OkStatus();
}

}  // namespace

bool HasModule(const core::SafetensorsFile& file, std::string_view name) {
  return file.Find(std::string(name) + ".weight") != nullptr;
}

StatusOr<core::ConvWeights> LoadConv(const core::SafetensorsFile& file, std::string_view name,
                                     int kernel, int out_channels, int in_channels,
                                     bool bias_required) {
  const std::string weight = std::string(name) + ".weight";
  const int64_t want[] = {out_channels, in_channels, kernel, kernel};
  FADELINK_ASSIGN_OR_RETURN(std::vector<int64_t> shape, CheckedShape(file, weight, want));
  std::vector<float> values;
  FADELINK_RETURN_IF_ERROR(file.ReadFloat(weight, shape, &values));
  core::ConvWeights conv;
  conv.kernel = kernel;
  conv.weight = core::ConstMatrixMap(values.data(), shape[0], shape[1] * kernel * kernel);
  const std::string bias = std::string(name) + ".bias";
  if (bias_required || file.Find(bias) != nullptr) {
    FADELINK_RETURN_IF_ERROR(ReadVector(file, bias, shape[0], &conv.bias));
  }
  return conv;
}

StatusOr<core::ConvWeights> LoadConvTranspose(const core::SafetensorsFile& file,
                                              std::string_view name, int kernel, int out_channels,
                                              int in_channels) {
  const std::string weight = std::string(name) + ".weight";
  const int64_t want[] = {in_channels, out_channels, kernel, kernel};
  FADELINK_ASSIGN_OR_RETURN(std::vector<int64_t> shape, CheckedShape(file, weight, want));
  if (shape[2] != shape[3]) {
    return Status(StatusCode::kShapeMismatch, "tensor '" + weight + "' has shape " +
                                                  ShapeText(shape) + ", expected a square kernel");
  }
  std::vector<float> values;
  FADELINK_RETURN_IF_ERROR(file.ReadFloat(weight, shape, &values));
  const int64_t c_in = shape[0], c_out = shape[1], taps = shape[2] * shape[3];
  core::ConvWeights conv;
  conv.kernel = static_cast<int>(shape[2]);
  conv.weight.resize(c_out, c_in * taps);
  // [in, out, ky, kx] -> [out, (in, ky, kx)].
  for (int64_t i = 0; i < c_in; ++i) {
    for (int64_t o = 0; o < c_out; ++o) {
      for (int64_t t = 0; t < taps; ++t)
        conv.weight(o, i * taps + t) = values[(i * c_out + o) * taps + t];
    }
  }
  const std::string bias = std::string(name) + ".bias";
  if (file.Find(bias) != nullptr)
    FADELINK_RETURN_IF_ERROR(ReadVector(file, bias, c_out, &conv.bias));
  return conv;
}

StatusOr<core::ConvWeights> LoadLinear(const core::SafetensorsFile& file, std::string_view name,
                                       int out_features, int in_features) {
  const std::string weight = std::string(name) + ".weight";
  const int64_t want[] = {out_features, in_features};
  FADELINK_ASSIGN_OR_RETURN(std::vector<int64_t> shape, CheckedShape(file, weight, want));
  std::vector<float> values;
  FADELINK_RETURN_IF_ERROR(file.ReadFloat(weight, shape, &values));
  core::ConvWeights linear;
  linear.kernel = 1;
  linear.weight = core::ConstMatrixMap(values.data(), shape[0], shape[1]);
  FADELINK_RETURN_IF_ERROR(ReadVector(file, std::string(name) + ".bias", shape[0], &linear.bias));
  return linear;
}

StatusOr<LayerNormWeights> LoadLayerNorm(const core::SafetensorsFile& file, std::string_view name,
                                         int channels) {
  const std::string weight = std::string(name) + ".weight";
  const int64_t want[] = {channels};
  FADELINK_ASSIGN_OR_RETURN(std::vector<int64_t> shape, CheckedShape(file, weight, want));
  LayerNormWeights ln;
  FADELINK_RETURN_IF_ERROR(ReadVector(file, weight, shape[0], &ln.gamma));
  FADELINK_RETURN_IF_ERROR(ReadVector(file, std::string(name) + ".bias", shape[0], &ln.beta));
  return ln;
}

StatusOr<core::BatchNormParams> LoadBatchNorm(const core::SafetensorsFile& file,
                                              std::string_view name, float eps, int channels) {
  const std::string prefix = std::string(name) + ".";
  const int64_t want[] = {channels};
  FADELINK_ASSIGN_OR_RETURN(std::vector<int64_t> shape,
                            CheckedShape(file, prefix + "weight", want));
  core::BatchNormParams bn;
  bn.eps = eps;
  const std::pair<const char*, Eigen::VectorXf*> fields[] = {{"weight", &bn.gamma},
                                                             {"bias", &bn.beta},
                                                             {"running_mean", &bn.mean},
                                                             {"running_var", &bn.var}};
  for (const auto& [field, target] : fields) {
    FADELINK_RETURN_IF_ERROR(ReadVector(file, prefix + field, shape[0], target));
  }
  return bn;
}

}  // namespace fadelink::model
