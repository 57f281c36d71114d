// Late fusion: the ego's detected boxes go out as a codec object list; the neighbours' boxes,
// moved into the ego frame, are merged with the ego's by rotated NMS (sharing.h).
#include "fadelink/codec/object_list.h"
#include "fadelink/codec/payload.h"
#include "fadelink/core/pose.h"
#include "pipeline/sharer.h"

namespace fadelink::agents {
namespace {

class BoxSharer : public Sharer {
 public:
  explicit BoxSharer(const SharerContext& context) : Sharer(context) {}

  // The boxes are detected here, on the ego's map, before they are sent; Detect reuses them.
  Status Encode(Frame& f, const transport::Participant&, uint64_t budget,
                std::vector<uint8_t>* message, transport::BevHeader* header, int64_t* k) override {
    FADELINK_RETURN_IF_ERROR(ctx_.detector.Run(f.bev.features, f.sensor_height, &f.boxes_alone));
    classes_.resize(f.boxes_alone.size());
    for (size_t i = 0; i < f.boxes_alone.size(); ++i)
      classes_[i] = ClassFromLength(f.boxes_alone[i].l);
    codec::SenderMeta meta = SharedMeta(*ctx_.config, f);
    codec::ObjectListOptions o;
    o.byte_budget = budget;
    codec::ObjectListStats st;
    FADELINK_RETURN_IF_ERROR(
        codec::EncodeObjectList(f.boxes_alone, classes_, meta, o, message, &st));
    *k = static_cast<int64_t>(st.sent);
    *header = SharedPayloadHeader(f, ctx_.grid, codec::kPolicyMarkerObjectList, *k);
    return OkStatus();
  }

  void BeginConsume(const Frame&) override { shared_boxes_.clear(); }

  bool Consume(const Frame& f, const Inbound& in) override {
    if (!codec::DecodeObjectList(in.payload, &objects_in_).ok()) return false;
    AppendBoxesInEgo(objects_in_.boxes, f.ego_pose,
                     core::PoseFromRowMajor(objects_in_.meta.pose.data()), ctx_.grid,
                     &shared_boxes_);
    return true;
  }

  // Features are not fused (boxes are, in Detect); the fused map is the ego's own for the images.
  Status Fuse(Frame& f) override {
    return model::MaxFusion(f.bev.features, std::span<const core::ConstTensorView>(), &f.fused);
  }

  // Own boxes were detected when they were shared: fused = own + neighbours' after NMS.
  Status Detect(Frame& f) override {
    shared_boxes_.insert(shared_boxes_.end(), f.boxes_alone.begin(), f.boxes_alone.end());
    MergeBoxes(shared_boxes_, 0.15, &f.boxes_fused);
    return OkStatus();
  }

 private:
  codec::ObjectListMessage objects_in_;
  std::vector<codec::ObjectClass> classes_;
  std::vector<core::Box3d> shared_boxes_;  // this frame's neighbour boxes in the ego frame
};

}  // namespace

std::unique_ptr<Sharer> MakeBoxSharer(const SharerContext& context) {
  return std::make_unique<BoxSharer>(context);
}

}  // namespace fadelink::agents
