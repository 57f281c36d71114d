#include "pipeline/sharer.h"

#include "fadelink/core/pose.h"

namespace fadelink::agents {

transport::Pose TransportPose(const Eigen::Matrix4d& m) {
  transport::Pose p;
  p.x = m(0, 3);
  p.y = m(1, 3);
  p.z = m(2, 3);
  p.yaw = core::PoseYaw(m);
  return p;
}

codec::SenderMeta SharedMeta(const AgentConfig& config, const Frame& f) {
  codec::SenderMeta meta;
  meta.sender = static_cast<uint32_t>(config.agent_id);
  meta.sequence = static_cast<uint32_t>(f.index);
  meta.stamp_ns = f.stamp_ns;
  core::PoseToRowMajor(f.ego_pose, meta.pose.data());
  return meta;
}

transport::BevHeader SharedPayloadHeader(const Frame& f, const core::BevGrid& grid, uint8_t marker,
                                         int64_t k) {
  transport::BevHeader header;
  header.stamp_ns = f.stamp_ns;
  header.sequence = static_cast<uint32_t>(f.index);
  header.pose = TransportPose(f.ego_pose);
  header.grid = grid;
  header.codec = {1, 0, 0, 0, marker, static_cast<uint32_t>(k)};
  return header;
}

Status MapDetector::Run(core::ConstTensorView map, double sensor_height,
                        std::vector<core::Box3d>* boxes) const {
  if (learned) return learned->Detect(map, boxes);
  if (head) return head->Detect(map, boxes);
  if (heuristic) return heuristic->Detect(map, sensor_height, boxes);
  boxes->clear();
  return OkStatus();
}

Status Sharer::Detect(Frame& f) {
  FADELINK_RETURN_IF_ERROR(ctx_.detector.Run(f.fused, f.sensor_height, &f.boxes_fused));
  return ctx_.detector.Run(f.bev.features, f.sensor_height, &f.boxes_alone);
}

StatusOr<std::unique_ptr<Sharer>> CreateSharer(const SharerContext& context) {
  const AgentConfig& c = *context.config;
  codec::EncoderOptions options;
  options.policy = c.policy;
  options.ratio = c.ratio;
  options.quant = c.quant;
  options.zstd_level = c.zstd_level;
  options.compressor = context.compressor;
  FADELINK_ASSIGN_OR_RETURN(std::unique_ptr<codec::Encoder> encoder,
                            codec::Encoder::Create(options));
  switch (c.share) {
    case ShareMode::kLate:
      return MakeBoxSharer(context);
    case ShareMode::kEarly:
      return MakePointSharer(context);
    case ShareMode::kIntermediate:
      break;
  }
  return MakeFeatureSharer(context, options, std::move(encoder));
}

}  // namespace fadelink::agents
