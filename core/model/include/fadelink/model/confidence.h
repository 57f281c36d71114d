// Where2Comm's confidence generator (FadeLead's density prior, RefineConfidence, is an op:
// fadelink/core/ops.h).
//
// ConfidenceGenerator (PyTorch reference: training/fadelead/reference.py, state_dict names
// "conv.weight" [A, C, 1, 1], "conv.bias" [A]):
//   conf = max over the A anchors of sigmoid(conv(F))           (1 x H x W, in (0, 1))
//   optionally smoothed by Where2Comm's fixed Gaussian (GaussianSmooth, k 5, sigma 1, not
//   normalised, so smoothed values may exceed 1).
// Without weights there is no generator: the caller supplies the confidence map (e.g. the
// detector's own cls output, or a density-based demand), as the paper's baselines do.
#pragma once

#include <string_view>

#include "fadelink/core/safetensors.h"
#include "fadelink/core/status.h"
#include "fadelink/core/tensor.h"
#include "fadelink/model/weights.h"

namespace fadelink::model {

struct ConfidenceOptions {
  bool smooth = false;  // apply Where2Comm's Gaussian after the max over anchors
  int kernel_size = 5;
  float sigma = 1.0f;
};

class ConfidenceGenerator {
 public:
  using Options = ConfidenceOptions;

  // Loads `prefix` + "conv.weight" / "conv.bias"; C and the anchor count come from the shapes.
  // kNotFound / kShapeMismatch naming the tensor; kInvalidArgument for a bad smoothing option.
  static StatusOr<ConfidenceGenerator> Load(const core::SafetensorsFile& file,
                                            std::string_view prefix = "", Options options = {});

  int channels() const { return conv_.in_channels(); }
  int anchors() const { return conv_.out_channels(); }

  // features C x H x W -> confidence 1 x H x W (resized). kShapeMismatch when C differs from
  // the weights'. Keeps scratch: one generator per thread.
  Status Run(core::ConstTensorView features, core::Tensor* confidence);

 private:
  core::ConvWeights conv_;
  Options options_;
  core::Tensor logits_;
  core::Tensor raw_;
};

}  // namespace fadelink::model
