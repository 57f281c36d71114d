// A trained model (models/<variant>, model::LearnedModel) as the agent's perception: the
// BevEncoder's 64 geometric channels go through the model's backbone, and the codec, the fusion
// and the detector run on what the model makes of them.
//
//   Perceive         geometry (BevEncoder, 64 channels) -> the model's C features, and the raw
//                    confidence the codec ranks by: sigmoid(confidence.conv) for the FadeLead
//                    variants, max over anchors of sigmoid(head.cls_head) for Where2comm and
//                    CoSDH (model.py's export writes it as confidence.conv too)
//   CodecPolicy      the codec policy that selects what the model selects from that confidence:
//                    fadelead ((1 - minmax D) C), topk (C), where2comm (Gaussian-smoothed C),
//                    cosdh (the receivers' predicted demand times smoothed C), none (single)
//   FeaturesToSend   the features the codec encodes: FCA applied, in a copy, at the cells the
//                    model selects at the configured ratio (the ego fuses its own features
//                    without FCA, as model.py does); the features themselves without FCA
// Fusion and detection are the model's (LearnedModel::Fuse, Detect). One per agent thread.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "fadelink/agents/perception/bev_encoder.h"
#include "fadelink/codec/wire_format.h"
#include "fadelink/core/bev_grid.h"
#include "fadelink/core/status.h"
#include "fadelink/core/tensor.h"
#include "fadelink/model/learned_model.h"

namespace fadelink::agents {

class LearnedPerception {
 public:
  // Loads DIR (model::LearnedModel::Load's errors, naming the file and tensor or key).
  // kInvalidArgument when the model does not read the BevEncoder's 64 geometric channels.
  static StatusOr<std::unique_ptr<LearnedPerception>> Load(const std::string& dir,
                                                           const core::BevGrid& grid);

  const std::string& dir() const { return dir_; }
  model::LearnedModel& model() { return *model_; }
  const model::LearnedConfig& config() const { return model_->config(); }
  codec::Policy CodecPolicy() const;

  // bev->features: in the BevEncoder's geometric channels, out the model's features (the
  // geometric map is swapped into *geometry, keeping both storages); bev->confidence: the raw
  // confidence (above). bev->density is read as it is.
  Status Perceive(BevFrame* bev, core::Tensor* geometry);

  // The features to encode at `ratio` (the configured cap; rate control may send fewer of the
  // same ranking), scored from bev.confidence as Perceive left it. Without FCA *out is a copy
  // of bev.features.
  Status FeaturesToSend(const BevFrame& bev, float ratio, core::Tensor* out);

 private:
  LearnedPerception(std::string dir, std::unique_ptr<model::LearnedModel> model)
      : dir_(std::move(dir)), model_(std::move(model)) {}

  std::string dir_;
  std::unique_ptr<model::LearnedModel> model_;
  core::Tensor score_;
  std::vector<int32_t> cells_;
};

}  // namespace fadelink::agents
