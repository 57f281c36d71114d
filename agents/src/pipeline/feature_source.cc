#include "fadelink/agents/pipeline/feature_source.h"

#include <algorithm>
#include <cmath>
#include <filesystem>

#include "fadelink/core/npy.h"
#include "fadelink/core/safetensors.h"

namespace fadelink::agents {
namespace {

namespace fs = std::filesystem;

bool EndsWith(const std::string& s, const std::string& suffix) {
  return s.size() >= suffix.size() &&
         s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}

// A plane read as C x H x W with C = 1, checked against the grid.
Status CheckPlane(const core::Tensor& t, const core::BevGrid& g, const std::string& what) {
  if (t.channels() != 1 || t.height() != g.height() || t.width() != g.width())
    return Status(StatusCode::kShapeMismatch,
                  what + " is " + std::to_string(t.channels()) + " x " +
                      std::to_string(t.height()) + " x " + std::to_string(t.width()) +
                      ", the grid needs 1 x " + std::to_string(g.height()) + " x " +
                      std::to_string(g.width()));
  return OkStatus();
}

Status ToPose(const std::vector<float>& values, const std::string& what, Eigen::Matrix4d* pose) {
  if (values.size() != 16)
    return Status(StatusCode::kShapeMismatch,
                  what + " must have 16 values (4 x 4), has " + std::to_string(values.size()));
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 4; ++c) (*pose)(r, c) = values[r * 4 + c];
  return OkStatus();
}

}  // namespace

void NormConfidence(core::ConstTensorView f, core::Tensor* confidence) {
  confidence->Resize({1, f.height(), f.width()});
  const int64_t cells = f.shape().cells();
  float* out = confidence->data();
  std::fill(out, out + cells, 0.0f);
  for (int c = 0; c < f.channels(); ++c) {
    const float* ch = f.channel_data(c);
    for (int64_t i = 0; i < cells; ++i) out[i] += ch[i] * ch[i];
  }
  float max_norm = 0;
  for (int64_t i = 0; i < cells; ++i) max_norm = std::max(max_norm, out[i] = std::sqrt(out[i]));
  if (max_norm > 0)
    for (int64_t i = 0; i < cells; ++i) out[i] /= max_norm;
}

StatusOr<FeatureSource> FeatureSource::Open(const std::string& dir, int agent_id,
                                            const core::BevGrid& grid) {
  FADELINK_RETURN_IF_ERROR(grid.Validate());
  const fs::path folder = fs::path(dir) / ("agent_" + std::to_string(agent_id));
  std::error_code ec;
  std::vector<std::string> files;
  for (const auto& entry : fs::directory_iterator(folder, ec)) {
    const std::string p = entry.path().string();
    if (EndsWith(p, ".safetensors") || EndsWith(p, ".features.npy")) files.push_back(p);
  }
  if (ec)
    return Status(StatusCode::kNotFound,
                  "features: cannot list " + folder.string() + ": " + ec.message());
  if (files.empty())
    return Status(StatusCode::kNotFound,
                  "features: no *.safetensors or *.features.npy in " + folder.string());
  std::sort(files.begin(), files.end());
  return FeatureSource(std::move(files), grid);
}

Status FeatureSource::Load(int frame, BevFrame* out, Eigen::Matrix4d* pose,
                           bool* has_confidence) const {
  const std::string& path = files_[static_cast<size_t>(frame) % files_.size()];
  *has_confidence = false;
  bool has_density = false;
  if (EndsWith(path, ".safetensors")) {
    FADELINK_ASSIGN_OR_RETURN(auto file, core::SafetensorsFile::Open(path));
    auto features = file->ReadTensor("features");
    if (!features.ok()) return features.status().WithContext(path);
    out->features = std::move(features).value();
    std::vector<float> pose_values;
    FADELINK_RETURN_IF_ERROR(file->ReadFloat("pose", {}, &pose_values).WithContext(path));
    FADELINK_RETURN_IF_ERROR(ToPose(pose_values, path + ": pose", pose));
    if (file->Find("density")) {
      auto d = file->ReadTensor("density");
      if (!d.ok()) return d.status().WithContext(path);
      out->density = std::move(d).value();
      has_density = true;
    }
    if (file->Find("confidence")) {
      auto c = file->ReadTensor("confidence");
      if (!c.ok()) return c.status().WithContext(path);
      out->confidence = std::move(c).value();
      *has_confidence = true;
    }
  } else {
    const std::string stem = path.substr(0, path.size() - std::string(".features.npy").size());
    FADELINK_ASSIGN_OR_RETURN(out->features, core::ReadNpyTensor(path));
    FADELINK_ASSIGN_OR_RETURN(core::NpyArray p, core::ReadNpy(stem + ".pose.npy"));
    FADELINK_RETURN_IF_ERROR(ToPose(p.values, stem + ".pose.npy", pose));
    if (fs::exists(stem + ".density.npy")) {
      FADELINK_ASSIGN_OR_RETURN(out->density, core::ReadNpyTensor(stem + ".density.npy"));
      has_density = true;
    }
    if (fs::exists(stem + ".confidence.npy")) {
      FADELINK_ASSIGN_OR_RETURN(out->confidence, core::ReadNpyTensor(stem + ".confidence.npy"));
      *has_confidence = true;
    }
  }
  if (out->features.height() != grid_.height() || out->features.width() != grid_.width())
    return Status(StatusCode::kShapeMismatch,
                  path + ": features are " + std::to_string(out->features.height()) + " x " +
                      std::to_string(out->features.width()) + " cells, the grid is " +
                      std::to_string(grid_.height()) + " x " + std::to_string(grid_.width()));
  if (has_density) {
    FADELINK_RETURN_IF_ERROR(CheckPlane(out->density, grid_, path + ": density"));
  } else {
    out->density = core::Tensor(1, grid_.height(), grid_.width());
  }
  if (*has_confidence)
    FADELINK_RETURN_IF_ERROR(CheckPlane(out->confidence, grid_, path + ": confidence"));
  return OkStatus();
}

}  // namespace fadelink::agents
