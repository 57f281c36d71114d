// GCC 12 reports a false -Wmaybe-uninitialized inside its own AVX-512 intrinsics when Eigen's
// packet math is inlined (as in ops.cc).
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"

#include "fadelink/core/confidence.h"

#include <algorithm>
#include <string>

#include "fadelink/core/ops.h"

namespace fadelink::core {

void RefineConfidence(ConstTensorView confidence, ConstTensorView density, TensorView refined) {
  FADELINK_CHECK(confidence.shape() == density.shape() && confidence.shape() == refined.shape(),
                 "RefineConfidence: confidence, density and output shapes differ");
  const int64_t n = confidence.size();
  if (n == 0) return;
  const auto [lo_it, hi_it] = std::minmax_element(density.data(), density.data() + n);
  const float lo = *lo_it, hi = *hi_it;
  if (!(hi > lo)) {  // constant density: no prior
    std::copy(confidence.data(), confidence.data() + n, refined.data());
    return;
  }
  // Same operation order as the PyTorch reference: (1 - (d - lo) / (hi - lo)) * c.
  const float range = hi - lo;
  for (int64_t i = 0; i < n; ++i) {
    refined.data()[i] = (1.0f - (density.data()[i] - lo) / range) * confidence.data()[i];
  }
}

void RefineConfidence(ConstTensorView confidence, ConstTensorView density, Tensor* refined) {
  if (refined->data() != confidence.data()) refined->Resize(confidence.shape());
  RefineConfidence(confidence, density, refined->view());
}

StatusOr<ConfidenceGenerator> ConfidenceGenerator::Load(const SafetensorsFile& file,
                                                        std::string_view prefix,
                                                        Options options) {
  if (options.smooth && (options.kernel_size <= 0 || options.kernel_size % 2 == 0 ||
                         !(options.sigma > 0))) {
    return Status(StatusCode::kInvalidArgument,
                  "confidence smoothing needs an odd positive kernel size and sigma > 0, got k " +
                      std::to_string(options.kernel_size) + ", sigma " +
                      std::to_string(options.sigma));
  }
  ConfidenceGenerator g;
  FADELINK_ASSIGN_OR_RETURN(g.conv_, LoadConv(file, std::string(prefix) + "conv", 1));
  g.options_ = options;
  return g;
}

Status ConfidenceGenerator::Run(ConstTensorView features, Tensor* confidence) {
  if (features.channels() != channels()) {
    return Status(StatusCode::kShapeMismatch,
                  "confidence generator expects " + std::to_string(channels()) +
                      " feature channels, got " + std::to_string(features.channels()));
  }
  Conv1x1(features, conv_, &logits_);
  SigmoidInPlace(logits_.data(), logits_.size());
  Tensor* target = options_.smooth ? &raw_ : confidence;
  target->Resize({1, features.height(), features.width()});
  MatrixMap out = target->matrix();
  out = logits_.matrix().colwise().maxCoeff();
  if (options_.smooth) GaussianSmooth(raw_, options_.kernel_size, options_.sigma, confidence);
  return OkStatus();
}

}  // namespace fadelink::core
