#include "fadelink/agents/sim/lidar.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>

#include "fadelink/core/pose.h"
#include "sim/random.h"

namespace fadelink::agents {
namespace {
constexpr float kFInf = std::numeric_limits<float>::infinity();
constexpr double kDeg = M_PI / 180.0;

// One candidate's hit interval along the horizontal distance of the current column.
struct Span {
  float s_in, s_out, z_lo, z_hi;
  int32_t label;
};

// The 1-D height test of every beam of one column against its spans (and the ground); the
// nearest return within range, with range noise drawn from `rng`, into `out`.
struct BeamCaster {
  const float *beam_tan, *beam_cos, *beam_sin;  // per beam
  int nb;
  float ground_z, max_r, min_r, noise;

  void Cast(const std::vector<Span>& spans, float ux, float uy, internal::Rng& rng,
            PointCloud* out) const {
    for (int b = 0; b < nb; ++b) {
      const float tan_e = beam_tan[b];
      float best = kFInf;
      int32_t label = kLabelGround;
      if (tan_e < 0) best = ground_z / tan_e;
      for (const Span& sp : spans) {
        float v_lo, v_hi;
        if (tan_e > 0) {
          v_lo = sp.z_lo / tan_e;
          v_hi = sp.z_hi / tan_e;
        } else if (tan_e < 0) {
          v_lo = sp.z_hi / tan_e;
          v_hi = sp.z_lo / tan_e;
        } else {
          if (sp.z_lo > 0 || sp.z_hi < 0) continue;
          v_lo = 0;
          v_hi = kFInf;
        }
        const float lo = std::max(sp.s_in, v_lo), hi = std::min(sp.s_out, v_hi);
        if (lo <= hi && lo < best) {
          best = lo;
          label = sp.label;
        }
      }
      if (best == kFInf) continue;
      const float range = best / beam_cos[b];
      if (range > max_r || range < min_r) continue;
      // Without noise the draw is skipped: same ranges, and Box-Muller is most of a scan's cost.
      const float r = noise > 0 ? range + noise * static_cast<float>(rng.Normal()) : range;
      const float h = r * beam_cos[b];
      out->points.push_back({h * ux, h * uy, r * beam_sin[b]});
      out->labels.push_back(label);
    }
  }
};

}  // namespace

Status LidarOptions::Validate() const {
  if (beams < 1 || beams > 1024)
    return Status(StatusCode::kInvalidArgument, "lidar: beams must be in 1..1024");
  if (!(max_elevation_deg > min_elevation_deg) || min_elevation_deg < -89 || max_elevation_deg > 89)
    return Status(StatusCode::kInvalidArgument,
                  "lidar: elevations must satisfy -89 <= min < max <= 89 degrees");
  if (!(azimuth_step_deg >= 0.01 && azimuth_step_deg <= 45))
    return Status(StatusCode::kInvalidArgument,
                  "lidar: azimuth step must be in [0.01, 45] degrees");
  if (!(max_range > min_range && min_range >= 0))
    return Status(StatusCode::kInvalidArgument, "lidar: need 0 <= min_range < max_range");
  if (!(range_noise >= 0))
    return Status(StatusCode::kInvalidArgument, "lidar: negative range noise");
  return OkStatus();
}

int LidarOptions::columns() const {
  return static_cast<int>(std::lround(360.0 / azimuth_step_deg));
}

void CollectObstacles(const Scene& scene, int skip_vehicle_id, std::vector<Obstacle>* out) {
  out->clear();
  for (const Box3& b : scene.buildings()) out->push_back({b, kLabelBuilding});
  for (const Vehicle& v : scene.frame().vehicles)
    if (v.id != skip_vehicle_id) out->push_back({v.box, v.id});
}

Lidar::Lidar(const LidarOptions& options) : options_(options) {
  FADELINK_CHECK(options_.Validate().ok(), options_.Validate().ToString());
  const int nb = options_.beams;
  for (int b = 0; b < nb; ++b) {
    const double el =
        nb == 1 ? options_.min_elevation_deg
                : options_.min_elevation_deg +
                      b * (options_.max_elevation_deg - options_.min_elevation_deg) / (nb - 1);
    beam_tan_.push_back(static_cast<float>(std::tan(el * kDeg)));
    beam_cos_.push_back(static_cast<float>(std::cos(el * kDeg)));
    beam_sin_.push_back(static_cast<float>(std::sin(el * kDeg)));
  }
  const int nc = options_.columns();
  for (int k = 0; k < nc; ++k) {
    const double az = 2.0 * M_PI * k / nc;
    col_cos_.push_back(static_cast<float>(std::cos(az)));
    col_sin_.push_back(static_cast<float>(std::sin(az)));
  }
}

void Lidar::Scan(const Eigen::Matrix4d& world_from_sensor, std::span<const Obstacle> obstacles,
                 uint64_t noise_seed, PointCloud* out) {
  out->Clear();
  const int nc = options_.columns();
  const int nb = options_.beams;
  const double sz = world_from_sensor(2, 3);
  CollectCandidates(world_from_sensor, obstacles);
  BuildColumnLists();

  // 3. Per column: 2-D slab per candidate, then the 1-D height test per beam.
  internal::Rng rng(noise_seed);
  BeamCaster caster{beam_tan_.data(),
                    beam_cos_.data(),
                    beam_sin_.data(),
                    nb,
                    static_cast<float>(-sz),
                    static_cast<float>(options_.max_range),
                    static_cast<float>(options_.min_range),
                    static_cast<float>(options_.range_noise)};
  std::vector<Span> spans;
  spans.reserve(64);
  out->points.reserve(static_cast<size_t>(nc) * nb);
  out->labels.reserve(static_cast<size_t>(nc) * nb);
  for (int k = 0; k < nc; ++k) {
    const float ux = col_cos_[k], uy = col_sin_[k];
    spans.clear();
    for (int32_t idx = col_start_[k]; idx < col_start_[k + 1]; ++idx) {
      const Candidate& c = candidates_[col_items_[idx]];
      // Ray origin and direction in the box's frame.
      const float ox = -(c.cos_yaw * c.cx + c.sin_yaw * c.cy);
      const float oy = -(-c.sin_yaw * c.cx + c.cos_yaw * c.cy);
      const float dx = c.cos_yaw * ux + c.sin_yaw * uy;
      const float dy = -c.sin_yaw * ux + c.cos_yaw * uy;
      float t_in = 0, t_out = kFInf;
      auto slab = [&](float o, float d, float half) {
        if (std::fabs(d) < 1e-9f) {
          if (std::fabs(o) > half) t_out = -1;
          return;
        }
        float t1 = (-half - o) / d, t2 = (half - o) / d;
        if (t1 > t2) std::swap(t1, t2);
        t_in = std::max(t_in, t1);
        t_out = std::min(t_out, t2);
      };
      slab(ox, dx, c.half_l);
      slab(oy, dy, c.half_w);
      if (t_out >= t_in) spans.push_back({t_in, t_out, c.z_lo, c.z_hi, c.label});
    }
    caster.Cast(spans, ux, uy, rng, out);
  }
}

// 1. Boxes within range, in the sensor frame, with the column interval each one covers.
void Lidar::CollectCandidates(const Eigen::Matrix4d& world_from_sensor,
                              std::span<const Obstacle> obstacles) {
  const int nc = options_.columns();
  const double sx = world_from_sensor(0, 3), sy = world_from_sensor(1, 3),
               sz = world_from_sensor(2, 3);
  const double yaw = core::PoseYaw(world_from_sensor);
  const double cy = std::cos(yaw), syaw = std::sin(yaw);
  const double step = 2.0 * M_PI / nc;
  candidates_.clear();
  std::vector<std::pair<int, int>>& cols = col_ranges_;
  cols.clear();
  for (const Obstacle& ob : obstacles) {
    const Box3& b = ob.box;
    const double wx = b.x - sx, wy = b.y - sy;
    const double cx = cy * wx + syaw * wy, cyy = -syaw * wx + cy * wy;
    const double radius = 0.5 * std::hypot(b.l, b.w);
    const double dist = std::hypot(cx, cyy);
    if (dist - radius > options_.max_range) continue;
    const double rel_yaw = b.yaw - yaw;
    Candidate c;
    c.cx = static_cast<float>(cx);
    c.cy = static_cast<float>(cyy);
    c.cos_yaw = static_cast<float>(std::cos(rel_yaw));
    c.sin_yaw = static_cast<float>(std::sin(rel_yaw));
    c.half_l = static_cast<float>(b.l / 2);
    c.half_w = static_cast<float>(b.w / 2);
    c.z_lo = static_cast<float>(b.z - b.h / 2 - sz);
    c.z_hi = static_cast<float>(b.z + b.h / 2 - sz);
    c.label = ob.label;
    // The sensor inside the footprint: the box is its own carrier or a mount, not a target.
    const double lx = c.cos_yaw * -cx + c.sin_yaw * -cyy, ly = -c.sin_yaw * -cx + c.cos_yaw * -cyy;
    if (std::fabs(lx) <= b.l / 2 && std::fabs(ly) <= b.w / 2) continue;
    const double center_az = std::atan2(cyy, cx);
    double lo = 0, hi = 0;
    for (int corner = 0; corner < 4; ++corner) {
      const double px = ((corner & 1) ? 1 : -1) * b.l / 2, py = ((corner & 2) ? 1 : -1) * b.w / 2;
      const double qx = cx + c.cos_yaw * px - c.sin_yaw * py;
      const double qy = cyy + c.sin_yaw * px + c.cos_yaw * py;
      const double d = std::remainder(std::atan2(qy, qx) - center_az, 2.0 * M_PI);
      lo = std::min(lo, d);
      hi = std::max(hi, d);
    }
    const int k_lo = static_cast<int>(std::ceil((center_az + lo) / step));
    const int k_hi = static_cast<int>(std::floor((center_az + hi) / step));
    if (k_hi < k_lo) continue;  // thinner than one column
    candidates_.push_back(c);
    cols.emplace_back(k_lo, std::min(k_hi - k_lo + 1, nc));
  }
}

// 2. CSR lists of candidates per column.
void Lidar::BuildColumnLists() {
  const int nc = options_.columns();
  const std::vector<std::pair<int, int>>& cols = col_ranges_;
  col_start_.assign(nc + 1, 0);
  for (const auto& [first, count] : cols)
    for (int i = 0; i < count; ++i) ++col_start_[((first + i) % nc + nc) % nc + 1];
  for (int k = 0; k < nc; ++k) col_start_[k + 1] += col_start_[k];
  col_items_.resize(col_start_[nc]);
  col_fill_.assign(col_start_.begin(), col_start_.end() - 1);
  for (size_t ci = 0; ci < cols.size(); ++ci)
    for (int i = 0; i < cols[ci].second; ++i)
      col_items_[col_fill_[((cols[ci].first + i) % nc + nc) % nc]++] = static_cast<int32_t>(ci);
}

}  // namespace fadelink::agents
