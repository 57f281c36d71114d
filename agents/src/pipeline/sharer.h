// What an agent shares and how it uses what its neighbours share: one Sharer per ShareMode
// (sharing.h), so the frame loop (agent.cc) runs the same stages for every mode:
//   Encode   this frame's shared content -> one payload and its DDS header
//   Consume  each neighbour's payload, decoded and moved into the ego frame
//   Fuse     the ego's map with what was consumed
//   Detect   fused (and alone)
// Internal to the agents library.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <memory>
#include <vector>

#include "fadelink/agents/perception/bev_encoder.h"
#include "fadelink/agents/perception/detector.h"
#include "fadelink/agents/pipeline/agent.h"
#include "fadelink/agents/pipeline/inbox.h"
#include "fadelink/agents/sim/lidar.h"
#include "fadelink/codec/codec.h"
#include "fadelink/codec/payload.h"
#include "fadelink/core/sparse_map.h"
#include "fadelink/core/tensor.h"
#include "fadelink/model/compressor.h"
#include "fadelink/model/detection.h"
#include "fadelink/model/fusion.h"
#include "fadelink/model/learned_model.h"
#include "fadelink/transport/participant.h"

namespace fadelink::agents {

// One frame's data as the stages pass it on. The pipeline keeps one and reuses its storage.
struct Frame {
  int index = 0;
  int64_t start_ns = 0;
  int64_t stamp_ns = 0;  // when this frame's sharing started (the e2e latency origin)
  double sensor_height = 0;
  Eigen::Matrix4d ego_pose = Eigen::Matrix4d::Identity();
  PointCloud cloud;  // the ego's scan (empty with user maps)
  BevFrame bev;      // the ego's map (with a learned model: its features and confidence)
  // With a learned model: the BevEncoder's map the model read (images, CoSDH's demand), and
  // the features the codec encodes (FCA applied; LearnedPerception::FeaturesToSend).
  core::Tensor geometry, sent_features;
  core::Tensor fused;
  std::vector<core::Box3d> boxes_fused, boxes_alone;
};

// Runs the detector the agent has on a BEV map: the learned model's, the learned head, else the
// heuristic one, else (user maps without a head) none, which leaves no boxes.
struct MapDetector {
  model::LearnedModel* learned = nullptr;
  model::DetectionHead* head = nullptr;
  HeuristicDetector* heuristic = nullptr;
  Status Run(core::ConstTensorView map, double sensor_height,
             std::vector<core::Box3d>* boxes) const;
};

// What the sharers read of the agent's set-up; the pointers outlive the sharer.
struct SharerContext {
  const AgentConfig* config = nullptr;
  core::BevGrid grid;
  const core::ChannelCompressor* compressor = nullptr;  // null: all C channels coded
  model::Faf* faf = nullptr;                            // null: max fusion
  // A trained model (--model): its fusion and detector, no sub-cell re-gridding in the warp,
  // and early fusion runs its backbone on the merged cloud's BEV.
  model::LearnedModel* learned = nullptr;
  BevEncoder* encoder = nullptr;  // early fusion re-encodes the merged cloud
  MapDetector detector;
  // The heuristic detector and the images read channels 0..63 only (bev_encoder.h), so without
  // learned fusion or head the fused map keeps just those.
  bool geometry_only = false;
  bool user_maps = false;  // --features: no LiDAR, no sub-cell re-gridding
};

class Sharer {
 public:
  virtual ~Sharer() = default;

  // Encodes what this agent shares of `frame` into *message within `budget` bytes (> 0), and
  // fills `header` (all but sender and sent time) and *k (cells, boxes or points sent).
  // `participant`: the neighbours (CoSDH's receivers).
  virtual Status Encode(Frame& frame, const transport::Participant& participant, uint64_t budget,
                        std::vector<uint8_t>* message, transport::BevHeader* header,
                        int64_t* k) = 0;
  // Drops the last frame's contributions.
  virtual void BeginConsume(const Frame& frame) = 0;
  // Decodes one neighbour's payload into the ego frame; false: rejected (nothing kept).
  virtual bool Consume(const Frame& frame, const Inbound& in) = 0;
  // frame.fused from the ego's map and the accepted contributions.
  virtual Status Fuse(Frame& frame) = 0;
  // frame.boxes_fused and frame.boxes_alone.
  virtual Status Detect(Frame& frame);
  // The i-th accepted contribution as ego-frame cells, for the images; null when the mode
  // shares no cells.
  virtual const core::SparseMap* Contribution(size_t) const { return nullptr; }

 protected:
  explicit Sharer(const SharerContext& context) : ctx_(context) {}
  SharerContext ctx_;
};

// x, y, z and yaw of a world-from-sensor pose (the sensors are level).
transport::Pose TransportPose(const Eigen::Matrix4d& pose);
// The sender block of a box or point payload for `frame`.
codec::SenderMeta SharedMeta(const AgentConfig& config, const Frame& frame);
// The DDS header of a box or point payload: codec version 1 and the payload's policy marker.
transport::BevHeader SharedPayloadHeader(const Frame& frame, const core::BevGrid& grid,
                                         uint8_t marker, int64_t k);

// The sharer for context.config->share. Errors: the codec's options (checked in every mode).
StatusOr<std::unique_ptr<Sharer>> CreateSharer(const SharerContext& context);

// One per mode (feature_sharer.cc, box_sharer.cc, point_sharer.cc). `options`: the BEV codec's.
std::unique_ptr<Sharer> MakeFeatureSharer(const SharerContext& context,
                                          const codec::EncoderOptions& options,
                                          std::unique_ptr<codec::Encoder> encoder);
std::unique_ptr<Sharer> MakeBoxSharer(const SharerContext& context);
std::unique_ptr<Sharer> MakePointSharer(const SharerContext& context);

}  // namespace fadelink::agents
