// Selection policies: which cells a message carries and in which order they rank. Internal to
// the codec (Encoder::Select is the public entry).
#pragma once

#include <cstdint>
#include <vector>

#include "fadelink/codec/advanced.h"
#include "fadelink/core/tensor.h"

namespace fadelink::codec::internal {

// Checks that the maps present agree on H x W, are finite where the policy reads them, and that
// the policy has what it needs. `confidence` is set to the map to use (the input's, or the one
// computed by options.confidence_fn into `scratch`).
Status ValidateInput(const EncoderOptions& options, const EncodeInput& input, core::Tensor* scratch,
                     core::ConstTensorView* confidence);

// Ranks cells best first. Top-k mode (no threshold) keeps floor(ratio * H * W) cells; threshold
// mode keeps cells with score > threshold, at most that many. Ties go to the lower cell index.
class Selector {
 public:
  Status Run(const EncoderOptions& options, const EncodeInput& input, Selection* out);

 private:
  // Sorts the eligible cells (score > threshold when given, eligible[i] != 0 when given) and
  // keeps the best `cap` in *ranking.
  void RankByScore(const float* score, const uint8_t* eligible, int64_t cells,
                   std::optional<float> threshold, int64_t cap, std::vector<int32_t>* ranking);
  void MineBackground(const EncoderOptions& options, const EncodeInput& input,
                      core::ConstTensorView confidence, Selection* out);

  core::Tensor confidence_;  // from confidence_fn
  core::Tensor smoothed_;    // where2comm / cosdh
  core::Tensor refined_;     // fadelead / cbp: core::RefineConfidence
  std::vector<float> score_;
  std::vector<uint8_t> eligible_;
  std::vector<uint64_t> keys_;
  // CBP scratch.
  std::vector<int32_t> background_, anchors_, pool_;
  std::vector<float> similarity_;
  core::RowMatrixXf anchor_features_, pool_block_, cosine_;
};

}  // namespace fadelink::codec::internal
