#include "fadelink/agents/pipeline/sharing.h"

#include <Eigen/LU>
#include <algorithm>
#include <cmath>
#include <string>

#include "fadelink/agents/perception/bev_encoder.h"
#include "fadelink/codec/codec.h"

namespace fadelink::agents {

std::string_view ShareModeName(ShareMode mode) {
  switch (mode) {
    case ShareMode::kIntermediate:
      return "intermediate";
    case ShareMode::kLate:
      return "late";
    case ShareMode::kEarly:
      return "early";
  }
  return "unknown";
}

StatusOr<ShareMode> ShareModeFromName(std::string_view name) {
  for (ShareMode m : {ShareMode::kIntermediate, ShareMode::kLate, ShareMode::kEarly})
    if (name == ShareModeName(m)) return m;
  return Status(StatusCode::kInvalidArgument, "unknown share mode '" + std::string(name) +
                                                  "' (expected intermediate, late or early)");
}

codec::PayloadKind PayloadKindFor(ShareMode mode) {
  switch (mode) {
    case ShareMode::kIntermediate:
      return codec::PayloadKind::kBev;
    case ShareMode::kLate:
      return codec::PayloadKind::kObjectList;
    case ShareMode::kEarly:
      return codec::PayloadKind::kPointCloud;
  }
  return codec::PayloadKind::kUnknown;
}

codec::ObjectClass ClassFromLength(float length) {
  // Midpoints between the class priors.
  if (length < 4.8f) return codec::ObjectClass::kCar;
  if (length < 6.9f) return codec::ObjectClass::kVan;
  return codec::ObjectClass::kTruck;
}

void AppendBoxesInEgo(std::span<const core::Box3d> boxes, const Eigen::Matrix4d& ego_pose,
                      const Eigen::Matrix4d& sender_pose, const core::BevGrid& grid,
                      std::vector<core::Box3d>* out) {
  const Eigen::Matrix4d to_ego = ego_pose.inverse() * sender_pose;
  const double dyaw = std::atan2(to_ego(1, 0), to_ego(0, 0));
  for (const core::Box3d& b : boxes) {
    const Eigen::Vector4d c = to_ego * Eigen::Vector4d(b.x, b.y, b.z, 1.0);
    if (c.x() < grid.x_min || c.x() >= grid.x_max || c.y() < grid.y_min || c.y() >= grid.y_max)
      continue;
    core::Box3d e = b;
    e.x = static_cast<float>(c.x());
    e.y = static_cast<float>(c.y());
    e.z = static_cast<float>(c.z());
    e.yaw = static_cast<float>(std::remainder(b.yaw + dyaw, 2.0 * M_PI));
    out->push_back(e);
  }
}

void MergeBoxes(std::span<const core::Box3d> boxes, double nms_iou, std::vector<core::Box3d>* out) {
  const std::vector<int> keep =
      core::NmsRotated(boxes, nms_iou, static_cast<int>(boxes.size()) + 1);
  out->clear();
  for (int i : keep) out->push_back(boxes[i]);
}

void CloudToXyz(const PointCloud& cloud, std::vector<float>* xyz) {
  xyz->resize(3 * cloud.points.size());
  for (size_t i = 0; i < cloud.points.size(); ++i) {
    (*xyz)[3 * i] = cloud.points[i].x;
    (*xyz)[3 * i + 1] = cloud.points[i].y;
    (*xyz)[3 * i + 2] = cloud.points[i].z;
  }
}

void AppendPointsInEgo(std::span<const float> xyz, const Eigen::Matrix4d& ego_pose,
                       const Eigen::Matrix4d& sender_pose, PointCloud* cloud) {
  const Eigen::Matrix4f t = (ego_pose.inverse() * sender_pose).cast<float>();
  const Eigen::Matrix3f r = t.topLeftCorner<3, 3>();
  const Eigen::Vector3f o = t.topRightCorner<3, 1>();
  const size_t n = xyz.size() / 3;
  cloud->points.reserve(cloud->points.size() + n);
  cloud->labels.reserve(cloud->labels.size() + n);
  for (size_t i = 0; i < n; ++i) {
    const Eigen::Vector3f p = r * Eigen::Vector3f(xyz[3 * i], xyz[3 * i + 1], xyz[3 * i + 2]) + o;
    cloud->points.push_back({p.x(), p.y(), p.z()});
    cloud->labels.push_back(kLabelShared);
  }
}

float AboveGroundZ(double sensor_height) {
  return static_cast<float>(bev::kGroundHeight - sensor_height);
}

void PredictDemand(core::ConstTensorView features, std::span<const Eigen::Vector2d> receivers,
                   const core::BevGrid& grid, double range_m, core::Tensor* receiver_density) {
  const int hh = grid.height(), ww = grid.width();
  const int64_t cells = int64_t{hh} * ww;
  if (receiver_density->shape() != core::Shape3{1, hh, ww})
    *receiver_density = core::Tensor(1, hh, ww);
  float* out = receiver_density->data();
  std::fill(out, out + cells, kCosdhSupplied);
  const bool geometry =
      features.channels() >= bev::kGeometric && features.height() == hh && features.width() == ww;
  const float* band = geometry ? features.data() + bev::kLogBand * cells : nullptr;
  const float* tall = geometry ? features.data() + bev::kLogTall * cells : nullptr;
  const double cell = grid.cell_size();
  auto occupied = [&](double x, double y) {
    const int cx = static_cast<int>(std::floor((x - grid.x_min) / cell));
    const int cy = static_cast<int>(std::floor((y - grid.y_min) / cell));
    if (cx < 0 || cy < 0 || cx >= ww || cy >= hh) return false;
    const int64_t c = int64_t{cy} * ww + cx;
    return band[c] > 0.0f || tall[c] > 0.0f;
  };
  for (int y = 0; y < hh; ++y)
    for (int x = 0; x < ww; ++x) {
      const double px = grid.x_min + (x + 0.5) * cell, py = grid.y_min + (y + 0.5) * cell;
      bool demand = false;
      for (const Eigen::Vector2d& r : receivers) {
        const double dx = px - r.x(), dy = py - r.y(), d = std::hypot(dx, dy);
        if (d > range_m) {
          demand = true;
        } else if (geometry) {
          // March at half-cell steps from 3 m out to one cell short of the target.
          for (double s = 3.0; s < d - cell && !demand; s += 0.5 * cell)
            demand = occupied(r.x() + dx * s / d, r.y() + dy * s / d);
        }
        if (demand) break;
      }
      if (demand) out[int64_t{y} * ww + x] = 0.0f;
    }
}

Status ValidateSharedPayload(uint32_t sender, uint32_t sequence, std::span<const uint8_t> payload) {
  uint32_t got_sender = 0, got_sequence = 0;
  switch (codec::PayloadKindOf(payload)) {
    case codec::PayloadKind::kBev: {
      FADELINK_ASSIGN_OR_RETURN(codec::MessageHeader h, codec::Decoder::PeekHeader(payload));
      got_sender = h.meta.sender, got_sequence = h.meta.sequence;
      break;
    }
    case codec::PayloadKind::kObjectList: {
      FADELINK_ASSIGN_OR_RETURN(codec::SenderMeta m, codec::PeekObjectList(payload));
      got_sender = m.sender, got_sequence = m.sequence;
      break;
    }
    case codec::PayloadKind::kPointCloud: {
      FADELINK_ASSIGN_OR_RETURN(codec::PointCloudHeader h, codec::PointCloudDecoder::Peek(payload));
      got_sender = h.meta.sender, got_sequence = h.meta.sequence;
      break;
    }
    case codec::PayloadKind::kUnknown:
      return Status(StatusCode::kBadMagic,
                    "payload is not a FadeLink BEV, object list or point cloud");
  }
  if (got_sender != sender || got_sequence != sequence)
    return Status(StatusCode::kCorrupt, "payload says sender " + std::to_string(got_sender) +
                                            " frame " + std::to_string(got_sequence) +
                                            ", the transport header " + std::to_string(sender) +
                                            " / " + std::to_string(sequence));
  return OkStatus();
}

}  // namespace fadelink::agents
