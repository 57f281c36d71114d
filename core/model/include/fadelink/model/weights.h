// Reading PyTorch state_dict tensors from a safetensors file into the ops' weight structs.
// Every loader checks rank and every dimension before copying and returns kNotFound /
// kShapeMismatch naming the tensor, so a checkpoint that does not fit the module is an input
// error, never an abort.
#pragma once

#include <string>
#include <string_view>

#include "fadelink/core/ops.h"
#include "fadelink/core/safetensors.h"
#include "fadelink/core/status.h"

namespace fadelink::model {

// Any dimension passed as kAnyDim is taken from the file.
inline constexpr int kAnyDim = -1;

// nn.Conv2d `name`.weight [out, in, k, k] and `name`.bias [out] (bias optional when
// `bias_required` is false: an absent bias loads as empty).
StatusOr<core::ConvWeights> LoadConv(const core::SafetensorsFile& file, std::string_view name,
                                     int kernel, int out_channels = kAnyDim,
                                     int in_channels = kAnyDim, bool bias_required = true);
// nn.ConvTranspose2d `name`.weight [in, out, k, k] (and `name`.bias [out] when present) in the
// conv layout core::ConvTranspose takes: weight [out, in * k * k], kernel k. k = kAnyDim takes it
// from the file (kShapeMismatch when the kernel is not square).
StatusOr<core::ConvWeights> LoadConvTranspose(const core::SafetensorsFile& file,
                                              std::string_view name, int kernel = kAnyDim,
                                              int out_channels = kAnyDim,
                                              int in_channels = kAnyDim);
// nn.Linear `name`.weight [out, in] and `name`.bias [out], as a kernel-1 ConvWeights (the ops'
// Linear takes its weight and bias).
StatusOr<core::ConvWeights> LoadLinear(const core::SafetensorsFile& file, std::string_view name,
                                       int out_features = kAnyDim, int in_features = kAnyDim);

// nn.LayerNorm(C) `name`.weight and `name`.bias, both [C].
struct LayerNormWeights {
  Eigen::VectorXf gamma, beta;
  float eps = 1e-5f;  // PyTorch's default; not stored in a state_dict
};
StatusOr<LayerNormWeights> LoadLayerNorm(const core::SafetensorsFile& file, std::string_view name,
                                         int channels = kAnyDim);

// nn.BatchNorm2d `name`.{weight, bias, running_mean, running_var}, each [C] (eps is not stored
// in a state_dict: the module's constructor argument).
StatusOr<core::BatchNormParams> LoadBatchNorm(const core::SafetensorsFile& file,
                                              std::string_view name, float eps,
                                              int channels = kAnyDim);

// True when the file holds `name`.weight (lets a module tell "not in this checkpoint" from a
// malformed entry).
bool HasModule(const core::SafetensorsFile& file, std::string_view name);

}  // namespace fadelink::model
