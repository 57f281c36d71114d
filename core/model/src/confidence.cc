// GCC 12 reports a false -Wmaybe-uninitialized inside its own AVX-512 intrinsics when Eigen's
// packet math is inlined (as in ops.cc).
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"

#include "fadelink/model/confidence.h"

#include <algorithm>
#include <string>

#include "fadelink/core/ops.h"

namespace fadelink::model {

StatusOr<ConfidenceGenerator> ConfidenceGenerator::Load(const core::SafetensorsFile& file,
                                                        std::string_view prefix, Options options) {
  if (options.smooth &&
      (options.kernel_size <= 0 || options.kernel_size % 2 == 0 || !(options.sigma > 0))) {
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

Status ConfidenceGenerator::Run(core::ConstTensorView features, core::Tensor* confidence) {
  if (features.channels() != channels()) {
    return Status(StatusCode::kShapeMismatch,
                  "confidence generator expects " + std::to_string(channels()) +
                      " feature channels, got " + std::to_string(features.channels()));
  }
  core::Conv1x1(features, conv_, &logits_);
  core::SigmoidInPlace(logits_.data(), logits_.size());
  core::Tensor* target = options_.smooth ? &raw_ : confidence;
  target->Resize({1, features.height(), features.width()});
  core::MatrixMap out = target->matrix();
  out = logits_.matrix().colwise().maxCoeff();
  if (options_.smooth) core::GaussianSmooth(raw_, options_.kernel_size, options_.sigma, confidence);
  return OkStatus();
}

}  // namespace fadelink::model
