#include "fadelink/agents/perception/learned_perception.h"

#include <utility>

#include "fadelink/codec/codec.h"

namespace fadelink::agents {

StatusOr<std::unique_ptr<LearnedPerception>> LearnedPerception::Load(const std::string& dir,
                                                                     const core::BevGrid& grid) {
  FADELINK_ASSIGN_OR_RETURN(std::unique_ptr<model::LearnedModel> learned,
                            model::LearnedModel::Load(dir, grid));
  if (learned->config().in_channels != bev::kGeometric)
    return Status(StatusCode::kInvalidArgument,
                  dir + ": the model reads " + std::to_string(learned->config().in_channels) +
                      " BEV channels; the BevEncoder gives " + std::to_string(bev::kGeometric));
  return std::unique_ptr<LearnedPerception>(new LearnedPerception(dir, std::move(learned)));
}

codec::Policy LearnedPerception::CodecPolicy() const {
  switch (config().selection) {
    case model::SelectionKind::kDensity:
      return codec::Policy::kFadeLead;
    case model::SelectionKind::kConfidence:
      return codec::Policy::kTopK;
    case model::SelectionKind::kWhere2comm:
      return codec::Policy::kWhere2comm;
    case model::SelectionKind::kCosdh:
      return codec::Policy::kCosdh;
    case model::SelectionKind::kNone:
      break;
  }
  return codec::Policy::kNone;
}

Status LearnedPerception::Perceive(BevFrame* bev, core::Tensor* geometry) {
  std::swap(bev->features, *geometry);
  FADELINK_RETURN_IF_ERROR(model_->Encode(*geometry, &bev->features));
  if (config().selection == model::SelectionKind::kNone) return OkStatus();  // single agent
  return model_->Confidence(bev->features, &bev->confidence);
}

Status LearnedPerception::FeaturesToSend(const BevFrame& bev, float ratio, core::Tensor* out) {
  out->Resize(bev.features.shape());
  std::copy_n(bev.features.data(), bev.features.size(), out->data());
  if (!config().fca) return OkStatus();
  FADELINK_RETURN_IF_ERROR(model_->ScoreFromConfidence(bev.confidence, bev.density, &score_));
  model_->SelectCells(score_, codec::CellsForRatio(ratio, score_.size()), &cells_);
  return model_->Enrich(cells_, out->view());
}

}  // namespace fadelink::agents
