// Early fusion: the ego's LiDAR points go out as a codec point cloud; the neighbours' points,
// moved into the ego frame, join the ego's scan, which the BevEncoder encodes again (sharing.h).
#include "fadelink/codec/point_cloud.h"
#include "fadelink/core/pose.h"
#include "pipeline/sharer.h"

namespace fadelink::agents {
namespace {

class PointSharer : public Sharer {
 public:
  explicit PointSharer(const SharerContext& context) : Sharer(context) {}

  Status Encode(Frame& f, const transport::Participant&, uint64_t budget,
                std::vector<uint8_t>* message, transport::BevHeader* header, int64_t* k) override {
    if (ctx_.user_maps)
      return Status(StatusCode::kFailedPrecondition, "early fusion needs the built-in LiDAR");
    CloudToXyz(f.cloud, &xyz_);
    codec::PointCloudOptions o;
    o.byte_budget = budget;
    o.zstd_level = ctx_.config->zstd_level;
    o.priority_z = AboveGroundZ(f.sensor_height);
    codec::PointCloudStats st;
    FADELINK_RETURN_IF_ERROR(encoder_.Encode(xyz_, SharedMeta(*ctx_.config, f), o, message, &st));
    *k = static_cast<int64_t>(st.sent);
    *header = SharedPayloadHeader(f, ctx_.grid, codec::kPolicyMarkerPointCloud, *k);
    return OkStatus();
  }

  void BeginConsume(const Frame& f) override { merged_cloud_ = f.cloud; }

  bool Consume(const Frame& f, const Inbound& in) override {
    codec::PointCloudHeader h;
    if (!decoder_.Decode(in.payload, &h, &xyz_in_).ok()) return false;
    AppendPointsInEgo(xyz_in_, f.ego_pose, core::PoseFromRowMajor(h.meta.pose.data()),
                      &merged_cloud_);
    return true;
  }

  // The ego's BevEncoder (and a learned model's backbone) on its scan plus the neighbours'
  // points.
  Status Fuse(Frame& f) override {
    FADELINK_RETURN_IF_ERROR(ctx_.encoder->Encode(merged_cloud_, f.sensor_height, &merged_bev_));
    if (ctx_.learned) return ctx_.learned->Encode(merged_bev_.features, &f.fused);
    std::swap(f.fused, merged_bev_.features);  // both keep their storage across frames
    return OkStatus();
  }

 private:
  codec::PointCloudEncoder encoder_;
  codec::PointCloudDecoder decoder_;
  std::vector<float> xyz_, xyz_in_;
  PointCloud merged_cloud_;  // this frame's: the ego's scan and the neighbours' points
  BevFrame merged_bev_;
};

}  // namespace

std::unique_ptr<Sharer> MakePointSharer(const SharerContext& context) {
  return std::make_unique<PointSharer>(context);
}

}  // namespace fadelink::agents
