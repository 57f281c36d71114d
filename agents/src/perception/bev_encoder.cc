#include "fadelink/agents/perception/bev_encoder.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>

namespace fadelink::agents {

using namespace bev;  // NOLINT: the channel constants

namespace {
// One 3 x 3 max-pool pass (zero padding), in -> out via tmp; branch-free interior loops.
void MaxPool3(const float* in, int h, int w, float* tmp, float* out) {
  for (int y = 0; y < h; ++y) {
    const float* r = in + int64_t{y} * w;
    float* t = tmp + int64_t{y} * w;
    if (w == 1) {
      t[0] = r[0];
      continue;
    }
    t[0] = std::max(r[0], r[1]);
    for (int x = 1; x + 1 < w; ++x) t[x] = std::max(std::max(r[x - 1], r[x]), r[x + 1]);
    t[w - 1] = std::max(r[w - 2], r[w - 1]);
  }
  for (int y = 0; y < h; ++y) {
    const float* up = tmp + int64_t{std::max(0, y - 1)} * w;
    const float* mid = tmp + int64_t{y} * w;
    const float* down = tmp + int64_t{std::min(h - 1, y + 1)} * w;
    float* o = out + int64_t{y} * w;
    for (int x = 0; x < w; ++x) o[x] = std::max(std::max(up[x], mid[x]), down[x]);
  }
}
}  // namespace

StatusOr<BevEncoder> BevEncoder::Create(const BevEncoderOptions& options) {
  FADELINK_RETURN_IF_ERROR(options.grid.Validate());
  if (options.channels != kGeometric && options.channels != kWithContext)
    return Status(StatusCode::kInvalidArgument, "bev encoder: channels must be 64 or 256, got " +
                                                    std::to_string(options.channels));
  return BevEncoder(options);
}

Status BevEncoder::SetConfidenceGenerator(model::ConfidenceGenerator generator) {
  if (generator.channels() != options_.channels)
    return Status(StatusCode::kShapeMismatch,
                  "bev encoder: confidence head expects " + std::to_string(generator.channels()) +
                      " channels, the encoder produces " + std::to_string(options_.channels));
  if (options_.channels == kWithContext && !options_.context)
    return Status(StatusCode::kFailedPrecondition,
                  "bev encoder: a confidence head reads the context channels, which are off");
  generator_.emplace(std::move(generator));
  return OkStatus();
}

Status BevEncoder::Encode(const PointCloud& cloud, double sensor_height, BevFrame* out) {
  const core::BevGrid& g = options_.grid;
  const int hh = g.height(), ww = g.width();
  const int64_t cells = int64_t{hh} * ww;
  out->features.Resize({options_.channels, hh, ww});
  out->features.SetZero();
  out->density.Resize({1, hh, ww});
  out->density.SetZero();
  out->confidence.Resize({1, hh, ww});
  out->confidence.SetZero();
  constexpr float kInf = std::numeric_limits<float>::infinity();
  stats_.assign(cells, CellStats{0, 0, 0, 0, 0, 0, kInf, 0, 0, 0, 0, 0, 0, 0});
  AccumulatePoints(cloud, sensor_height, out);
  WriteCellFeatures(out);
  WriteConfidence(out);
  float* f = out->features.data();
  if (options_.channels == kWithContext && options_.context) {
    // 3 x 3 of the geometry, 5 x 5 = 3 x 3 of that, 9 x 9 = two more 3 x 3 passes.
    pool_tmp_.resize(2 * cells);
    float* tmp = pool_tmp_.data();
    float* mid = pool_tmp_.data() + cells;
    for (int ch = 0; ch < kGeometric; ++ch) {
      const float* base = f + ch * cells;
      float* p3 = f + (kGeometric + ch) * cells;
      float* p5 = f + (2 * kGeometric + ch) * cells;
      float* p9 = f + (3 * kGeometric + ch) * cells;
      MaxPool3(base, hh, ww, tmp, p3);
      MaxPool3(p3, hh, ww, tmp, p5);
      MaxPool3(p5, hh, ww, tmp, mid);
      MaxPool3(mid, hh, ww, tmp, p9);
    }
  }
  if (generator_) return generator_->Run(out->features, &out->confidence);
  return OkStatus();
}

// Per-cell statistics of the points (stats_) and the sub-cell channels.
void BevEncoder::AccumulatePoints(const PointCloud& cloud, double sensor_height, BevFrame* out) {
  const core::BevGrid& g = options_.grid;
  const int ww = g.width();
  const int64_t cells = int64_t{g.height()} * ww;
  const float cell = g.cell_size();
  float* f = out->features.data();
  auto at = [f, cells](int ch, int64_t c) -> float& { return f[ch * cells + c]; };
  for (const LidarPoint& p : cloud.points) {
    int row, col;
    if (!g.CellOf(p.x, p.y, &row, &col)) continue;
    const int64_t c = int64_t{row} * ww + col;
    const float lx = (p.x - g.x_min) / cell - col, ly = (p.y - g.y_min) / cell - row;  // 0..1
    const int s = std::min(kSub - 1, static_cast<int>(ly * kSub)) * kSub +
                  std::min(kSub - 1, static_cast<int>(lx * kSub));
    const float h = p.z + static_cast<float>(sensor_height);
    CellStats& st = stats_[c];
    ++st.n_all;
    st.max_all = std::max(st.max_all, h);
    if (h < kGroundHeight) {
      ++st.n_ground;
      at(kSubGround + s, c) = 1;
    } else if (h < kTallHeight) {
      ++st.n_band;
      st.sum_h += h;
      st.sum_h2 += h * h;
      st.min_h = std::min(st.min_h, h);
      st.max_h = std::max(st.max_h, h);
      st.sum_x += lx;
      st.sum_y += ly;
      st.sum_x2 += lx * lx;
      st.sum_y2 += ly * ly;
      st.sum_xy += lx * ly;
      at(kOccupancy + s, c) = 1;
      at(kSubHeight + s, c) = std::max(at(kSubHeight + s, c), h / kBandScale);
    } else {
      ++st.n_tall;
    }
  }
}

// The per-cell channels from stats_, and the density.
void BevEncoder::WriteCellFeatures(BevFrame* out) {
  const int64_t cells = int64_t{options_.grid.height()} * options_.grid.width();
  float* f = out->features.data();
  auto at = [f, cells](int ch, int64_t c) -> float& { return f[ch * cells + c]; };
  float* density = out->density.data();
  for (int64_t c = 0; c < cells; ++c) {
    const CellStats& st = stats_[c];
    density[c] = static_cast<float>(st.n_all);
    if (st.n_all == 0) continue;
    at(kSeen, c) = 1;
    at(kLogCount, c) = std::log1p(static_cast<float>(st.n_all));
    at(kLogBand, c) = std::log1p(static_cast<float>(st.n_band));
    at(kLogGround, c) = std::log1p(static_cast<float>(st.n_ground));
    at(kLogTall, c) = std::log1p(static_cast<float>(st.n_tall));
    at(kMaxHeightAll, c) = std::clamp(st.max_all / kTallScale, 0.0f, 1.0f);
    at(kBandFraction, c) = static_cast<float>(st.n_band) / st.n_all;
    if (st.n_band == 0) continue;
    const float n = static_cast<float>(st.n_band);
    const float mean_h = st.sum_h / n;
    at(kMeanHeight, c) = mean_h / kBandScale;
    at(kMinHeight, c) = st.min_h / kBandScale;
    at(kStdHeight, c) = std::sqrt(std::max(0.0f, st.sum_h2 / n - mean_h * mean_h)) / kBandScale;
    const float mx = st.sum_x / n, my = st.sum_y / n;
    const float vx = std::max(0.0f, st.sum_x2 / n - mx * mx),
                vy = std::max(0.0f, st.sum_y2 / n - my * my);
    at(kCentroidX, c) = mx;
    at(kCentroidY, c) = my;
    at(kSpreadX, c) = std::sqrt(vx);
    at(kSpreadY, c) = std::sqrt(vy);
    const float denom = std::sqrt(vx * vy);
    at(kCorrelation, c) =
        denom > 1e-9f ? 0.5f * (1.0f + std::clamp((st.sum_xy / n - mx * my) / denom, -1.0f, 1.0f))
                      : 0.5f;
  }
}

// Heuristic vehicle confidence: band points, a body at least 0.8 m high, no tall cell near.
void BevEncoder::WriteConfidence(BevFrame* out) {
  const int hh = options_.grid.height(), ww = options_.grid.width();
  const int64_t cells = int64_t{hh} * ww;
  float* f = out->features.data();
  auto at = [f, cells](int ch, int64_t c) -> float& { return f[ch * cells + c]; };
  float* conf = out->confidence.data();
  for (int y = 0; y < hh; ++y)
    for (int x = 0; x < ww; ++x) {
      const int64_t c = int64_t{y} * ww + x;
      const CellStats& st = stats_[c];
      if (st.n_band == 0) continue;
      bool tall_near = false;
      for (int dy = std::max(0, y - 1); dy <= std::min(hh - 1, y + 1); ++dy)
        for (int dx = std::max(0, x - 1); dx <= std::min(ww - 1, x + 1); ++dx)
          tall_near |= stats_[int64_t{dy} * ww + dx].n_tall > 0;
      const float body = st.max_h >= 0.8f ? 1.0f : 0.3f;
      conf[c] = (1.0f - std::exp(-static_cast<float>(st.n_band) / 4.0f)) * body *
                (tall_near ? 0.1f : 1.0f);
      at(kConfidence, c) = conf[c];
    }
}

}  // namespace fadelink::agents
