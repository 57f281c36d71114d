// What an agent shares besides BEV features, and how the receiver uses it:
//   late fusion  (ShareMode::kLate):  its detected boxes (codec object list). The receiver moves
//                every neighbour's boxes into its own sensor frame with T = ego^-1 * sender
//                (poses world-from-sensor, from the messages), keeps those whose centre lies in
//                its grid, merges them with its own detections and runs rotated BEV NMS (IoU
//                0.15, OpenCOOD's late-fusion post-processing); scores are kept as sent.
//   early fusion (ShareMode::kEarly): its LiDAR points (codec point cloud, subsampled to the
//                share with the above-ground points first). The receiver moves the points into
//                its own sensor frame, appends them to its own scan and runs the same BevEncoder
//                and detector on the merged cloud.
// kIntermediate is the BEV feature path (codec.h) the agent runs by default.
#pragma once

#include <Eigen/Core>
#include <span>
#include <string_view>
#include <vector>

#include "fadelink/agents/sim/lidar.h"
#include "fadelink/codec/object_list.h"
#include "fadelink/codec/payload.h"
#include "fadelink/codec/point_cloud.h"
#include "fadelink/core/bev_grid.h"
#include "fadelink/core/box.h"
#include "fadelink/core/status.h"
#include "fadelink/core/tensor.h"

namespace fadelink::agents {

enum class ShareMode : uint8_t { kIntermediate = 0, kLate = 1, kEarly = 2 };
std::string_view ShareModeName(ShareMode mode);  // "intermediate", "late", "early"
// kInvalidArgument listing the options.
StatusOr<ShareMode> ShareModeFromName(std::string_view name);
// The payload kind a mode sends.
codec::PayloadKind PayloadKindFor(ShareMode mode);

// Label of points received from another agent (PointCloud::labels): not a ray of this sensor.
inline constexpr int32_t kLabelShared = -3;

// The class a box's length suggests (the scene's priors: car 4.3, van 5.3, truck 8.5 m).
codec::ObjectClass ClassFromLength(float length);

// Appends `boxes` (the sender's sensor frame) moved into the ego's sensor frame, keeping those
// whose centre lies inside `grid`. Yaw is wrapped into [-pi, pi].
void AppendBoxesInEgo(std::span<const core::Box3d> boxes, const Eigen::Matrix4d& ego_pose,
                      const Eigen::Matrix4d& sender_pose, const core::BevGrid& grid,
                      std::vector<core::Box3d>* out);
// Rotated BEV NMS over `boxes`; the kept boxes, highest score first, into *out.
void MergeBoxes(std::span<const core::Box3d> boxes, double nms_iou, std::vector<core::Box3d>* out);

// The scan's points as 3 floats each (codec::PointCloudEncoder's input).
void CloudToXyz(const PointCloud& cloud, std::vector<float>* xyz);
// Appends points (3 floats each, the sender's sensor frame) moved into the ego's sensor frame,
// labelled kLabelShared.
void AppendPointsInEgo(std::span<const float> xyz, const Eigen::Matrix4d& ego_pose,
                       const Eigen::Matrix4d& sender_pose, PointCloud* cloud);
// The codec's priority height for a sensor `sensor_height` above the ground: points above the
// BevEncoder's ground band go first (bev::kGroundHeight).
float AboveGroundZ(double sensor_height);

// CoSDH in broadcast. CoSDH's demand is the receiver's own point density (cells with fewer than
// 4 points), which a broadcasting sender does not have, so the sender predicts it from its own
// BEV map (`features`, BevEncoder layout) and the receivers' positions in its sensor frame: a
// cell is in demand for a receiver when its centre is more than `range_m` from the receiver
// (the simulated LiDAR's ground rings are 40 m and 80 m apart beyond 40 m: few returns there),
// or when the straight line from the receiver to it crosses a cell the sender sees occupied
// (vehicle-band or tall points; the first 3 m and the cell itself excepted). With fewer than
// bev::kGeometric channels only the range test applies. Writes the codec's receiver-density
// input (1 x H x W): 0 where any receiver demands the cell, kCosdhSupplied elsewhere.
inline constexpr double kCosdhDemandRange = 40.0;
inline constexpr float kCosdhSupplied = 1e6f;
void PredictDemand(core::ConstTensorView features, std::span<const Eigen::Vector2d> receivers,
                   const core::BevGrid& grid, double range_m, core::Tensor* receiver_density);

// Receive-side check for any shared payload: the codec's header check for the payload's kind
// (BEV PeekHeader, PeekObjectList, PointCloudDecoder::Peek), and the payload's sender and frame
// must equal the transport header's. kBadMagic for a payload of no known kind.
Status ValidateSharedPayload(uint32_t sender, uint32_t sequence, std::span<const uint8_t> payload);

}  // namespace fadelink::agents
