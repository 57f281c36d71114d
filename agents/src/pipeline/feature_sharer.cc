// Intermediate fusion: the ego's BEV features go out as a codec message (the configured policy
// and ratio, sized by rate control to the agent's share); the neighbours' messages are decoded,
// warped into the ego frame and fused, sparse all the way.
#include <Eigen/LU>
#include <algorithm>

#include "fadelink/agents/perception/warp.h"
#include "fadelink/core/pose.h"
#include "fadelink/transport/codec_bridge.h"
#include "pipeline/sharer.h"

namespace fadelink::agents {
namespace {

class FeatureSharer : public Sharer {
 public:
  FeatureSharer(const SharerContext& context, const codec::EncoderOptions& options,
                std::unique_ptr<codec::Encoder> encoder)
      : Sharer(context), options_(options), encoder_(std::move(encoder)) {}

  Status Encode(Frame& f, const transport::Participant& participant, uint64_t budget,
                std::vector<uint8_t>* message, transport::BevHeader* header, int64_t* k) override {
    if (options_.byte_budget != budget) {
      options_.byte_budget = budget;
      FADELINK_RETURN_IF_ERROR(encoder_->SetOptions(options_));
    }
    codec::MessageMeta meta;
    static_cast<codec::SenderMeta&>(meta) = SharedMeta(*ctx_.config, f);
    meta.grid = ctx_.grid;
    codec::EncodeInput input;
    input.features = f.sent_features.size() ? f.sent_features : f.bev.features;
    input.confidence = f.bev.confidence;
    input.density = f.bev.density;
    if (ctx_.config->policy == codec::Policy::kCosdh) {
      PredictDemand(f.geometry.size() ? f.geometry : f.bev.features, Receivers(f, participant),
                    ctx_.grid, kCosdhDemandRange, &demand_);
      input.receiver_density = demand_;
    }
    codec::EncodeStats stats;
    FADELINK_RETURN_IF_ERROR(encoder_->Encode(input, meta, message, &stats));
    *k = stats.k;
    FADELINK_ASSIGN_OR_RETURN(const codec::MessageHeader h, codec::Decoder::PeekHeader(*message));
    *header = transport::HeaderFromCodec(h);
    // The pose the neighbour table and the range test read: the double pose the status messages
    // carry, not the message's float copy.
    header->pose = TransportPose(f.ego_pose);
    return OkStatus();
  }

  void BeginConsume(const Frame&) override { accepted_ = 0; }

  bool Consume(const Frame& f, const Inbound& in) override {
    // A message costs at most what one of this agent's own maps would: the decoder refuses any
    // that claims more before allocating (the shape is the agent's, fixed once it runs).
    if (!decoder_ || decoder_shape_ != f.bev.features.shape()) {
      decoder_shape_ = f.bev.features.shape();
      codec::DecoderOptions dec_options;
      dec_options.compressor = ctx_.compressor;
      dec_options.max_decode_bytes =
          codec::DecodeBudget(decoder_shape_.h, decoder_shape_.w, decoder_shape_.c);
      decoder_.emplace(dec_options);
    }
    // Sparse all the way: the sent cells are decoded, warped and fused without a dense plane.
    if (!decoder_->DecodeSparse(in.payload, &decoded_, codec::Channels::kExpanded).ok())
      return false;
    if (decoded_.map().shape() != f.bev.features.shape()) return false;
    const Eigen::Matrix4d neighbour_pose = core::PoseFromRowMajor(decoded_.header.meta.pose.data());
    core::SparseMapView map = decoded_.map();
    if (ctx_.geometry_only) {  // only channels 0..63 are read after fusion: warp and fuse just
                               // those
      narrowed_.resize(decoded_.cells.size() * bev::kGeometric);
      for (size_t i = 0; i < decoded_.cells.size(); ++i)
        std::copy_n(map.row(static_cast<int64_t>(i)), bev::kGeometric,
                    narrowed_.data() + i * bev::kGeometric);
      map.channels = bev::kGeometric;
      map.values = narrowed_.data();
    }
    if (contributions_.size() <= accepted_) contributions_.resize(accepted_ + 1);
    // Learned or user features are whole-cell maps: no sub-cell channels to re-grid.
    warper_.Run(map, f.ego_pose, neighbour_pose, ctx_.grid,
                /*regrid=*/!ctx_.user_maps && !ctx_.learned, &contributions_[accepted_]);
    ++accepted_;
    return true;
  }

  Status Fuse(Frame& f) override {
    std::vector<core::SparseMapView> shared;
    for (size_t i = 0; i < accepted_; ++i) shared.push_back(contributions_[i]);
    if (ctx_.learned) return ctx_.learned->Fuse(f.bev.features, shared, &f.fused);
    if (ctx_.faf) return ctx_.faf->Fuse(f.bev.features, shared, &f.fused);
    if (ctx_.geometry_only) {
      const core::ConstTensorView geometry(
          f.bev.features.data(), {bev::kGeometric, ctx_.grid.height(), ctx_.grid.width()});
      return model::MaxFusion(geometry, shared, &f.fused);
    }
    return model::MaxFusion(f.bev.features, shared, &f.fused);
  }

  const core::SparseMap* Contribution(size_t i) const override {
    return i < accepted_ ? &contributions_[i] : nullptr;
  }

 private:
  // Broadcast CoSDH: the receivers in range, in the ego's sensor frame (sharing.h).
  static std::vector<Eigen::Vector2d> Receivers(const Frame& f,
                                                const transport::Participant& participant) {
    std::vector<Eigen::Vector2d> receivers;
    const Eigen::Matrix4d sensor_from_world = f.ego_pose.inverse();
    for (const auto& n : participant.Neighbours()) {
      if (!n.in_range) continue;
      const Eigen::Vector4d p =
          sensor_from_world * Eigen::Vector4d(n.pose.x, n.pose.y, n.pose.z, 1.0);
      receivers.emplace_back(p.x(), p.y());
    }
    return receivers;
  }

  codec::EncoderOptions options_;
  std::unique_ptr<codec::Encoder> encoder_;
  std::optional<codec::Decoder> decoder_;
  core::Shape3 decoder_shape_;  // the map shape decoder_'s budget is for
  core::Tensor demand_;         // CoSDH's predicted receiver demand
  codec::SparseMessage decoded_;
  SparseNeighbourWarp warper_;
  std::vector<float> narrowed_;                 // a message's rows cut to channels 0..63
  std::vector<core::SparseMap> contributions_;  // the first accepted_ are this frame's
  size_t accepted_ = 0;
};

}  // namespace

std::unique_ptr<Sharer> MakeFeatureSharer(const SharerContext& context,
                                          const codec::EncoderOptions& options,
                                          std::unique_ptr<codec::Encoder> encoder) {
  return std::make_unique<FeatureSharer>(context, options, std::move(encoder));
}

}  // namespace fadelink::agents
