// GCC 12 reports a false -Wmaybe-uninitialized inside its own AVX-512 intrinsics when Eigen's
// packet math is inlined (as in ops.cc).
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"

#include "fadelink/model/learned_model.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <nlohmann/json.hpp>
#include <numeric>
#include <optional>
#include <sstream>
#include <utility>

#include "fadelink/core/ops.h"
#include "fadelink/core/safetensors.h"
#include "fadelink/model/backbone.h"
#include "fadelink/model/compressor.h"
#include "fadelink/model/confidence.h"
#include "fadelink/model/fca.h"
#include "fadelink/model/fusion.h"

namespace fadelink::model {
namespace {

using Json = nlohmann::json;

// training/fadelead/model.py VARIANTS: the config names the variant, the variant fixes the
// selection, FCA and fusion (CBP acts in training only).
struct VariantSpec {
  const char* name;
  SelectionKind selection;
  bool fca;
  FusionKind fusion;
};
constexpr VariantSpec kVariants[] = {
    {"fadelead", SelectionKind::kDensity, true, FusionKind::kFaf},
    {"no_cbp", SelectionKind::kDensity, true, FusionKind::kFaf},
    {"no_fca", SelectionKind::kConfidence, false, FusionKind::kFaf},
    {"no_faf", SelectionKind::kDensity, true, FusionKind::kMax},
    {"where2comm", SelectionKind::kWhere2comm, false, FusionKind::kAttention},
    {"cosdh", SelectionKind::kCosdh, false, FusionKind::kMax},
    {"single", SelectionKind::kNone, false, FusionKind::kNone},
};

// Reads keys of config.json by dotted path; every error names the file and the key.
class ConfigReader {
 public:
  ConfigReader(const Json& root, std::string file) : root_(root), file_(std::move(file)) {}

  Status Error(const std::string& key, const std::string& what) const {
    return Status(StatusCode::kInvalidArgument, file_ + ": key " + key + ": " + what);
  }

  StatusOr<const Json*> Find(const std::string& key) const {
    const Json* node = &root_;
    size_t start = 0;
    while (true) {
      const size_t dot = key.find('.', start);
      const std::string part = key.substr(start, dot == std::string::npos ? dot : dot - start);
      if (!node->is_object() || !node->contains(part)) return Error(key, "missing");
      node = &(*node)[part];
      if (dot == std::string::npos) return node;
      start = dot + 1;
    }
  }
  StatusOr<double> Number(const std::string& key) const {
    FADELINK_ASSIGN_OR_RETURN(const Json* v, Find(key));
    if (!v->is_number()) return Error(key, "expected a number, got " + v->dump());
    return v->get<double>();
  }
  StatusOr<int> Int(const std::string& key, int min) const {
    FADELINK_ASSIGN_OR_RETURN(const Json* v, Find(key));
    if (!v->is_number_integer() || v->get<int64_t>() < min || v->get<int64_t>() > (1 << 20)) {
      return Error(key, "expected an integer >= " + std::to_string(min) + ", got " + v->dump());
    }
    return v->get<int>();
  }
  StatusOr<bool> Bool(const std::string& key) const {
    FADELINK_ASSIGN_OR_RETURN(const Json* v, Find(key));
    if (!v->is_boolean()) return Error(key, "expected true or false, got " + v->dump());
    return v->get<bool>();
  }
  StatusOr<std::string> String(const std::string& key) const {
    FADELINK_ASSIGN_OR_RETURN(const Json* v, Find(key));
    if (!v->is_string()) return Error(key, "expected a string, got " + v->dump());
    return v->get<std::string>();
  }
  StatusOr<std::vector<double>> Numbers(const std::string& key) const {
    FADELINK_ASSIGN_OR_RETURN(const Json* v, Find(key));
    std::vector<double> out;
    if (v->is_array()) {
      for (const Json& e : *v) {
        if (!e.is_number()) break;
        out.push_back(e.get<double>());
      }
    }
    if (!v->is_array() || out.size() != v->size() || out.empty()) {
      return Error(key, "expected a non-empty list of numbers, got " + v->dump());
    }
    return out;
  }

 private:
  const Json& root_;
  std::string file_;
};

StatusOr<LearnedConfig> ParseConfig(const ConfigReader& r, std::vector<double>* layer_strides,
                                    std::vector<double>* upsample_strides,
                                    std::vector<double>* yaws, DetectionOptions* detection) {
  LearnedConfig c;
  FADELINK_ASSIGN_OR_RETURN(c.variant, r.String("config.variant"));
  const VariantSpec* spec = nullptr;
  for (const VariantSpec& v : kVariants) {
    if (c.variant == v.name) spec = &v;
  }
  if (spec == nullptr) {
    return r.Error("config.variant", "'" + c.variant +
                                         "' is not one of fadelead, no_cbp, no_fca, no_faf, "
                                         "where2comm, cosdh, single");
  }
  c.selection = spec->selection, c.fca = spec->fca, c.fusion = spec->fusion;
  FADELINK_ASSIGN_OR_RETURN(c.in_channels, r.Int("config.in_channels", 1));
  FADELINK_ASSIGN_OR_RETURN(c.channels, r.Int("config.channels", 1));
  FADELINK_ASSIGN_OR_RETURN(bool compressor, r.Bool("config.compressor"));
  c.compressor = compressor && c.fusion != FusionKind::kNone;  // model.py: no sender, no codec
  FADELINK_ASSIGN_OR_RETURN(c.compressed_channels, r.Int("config.compressed", 1));
  if (!c.compressor) c.compressed_channels = c.channels;
  FADELINK_ASSIGN_OR_RETURN(c.fp16, r.Bool("config.fp16"));
  FADELINK_ASSIGN_OR_RETURN(c.fca_heads, r.Int("config.fca.heads", 1));
  FADELINK_ASSIGN_OR_RETURN(c.fca_points, r.Int("config.fca.points", 1));
  FADELINK_ASSIGN_OR_RETURN(*yaws, r.Numbers("config.anchors.yaws"));
  for (size_t a = 0; a < yaws->size(); ++a) {
    if ((*yaws)[a] != (a % 2 == 0 ? 0.0 : 90.0)) {
      return r.Error("config.anchors.yaws", "the detection head supports yaws 0, 90, 0, ... only");
    }
  }
  c.anchors = static_cast<int>(yaws->size());
  FADELINK_ASSIGN_OR_RETURN(double l, r.Number("config.anchors.l"));
  FADELINK_ASSIGN_OR_RETURN(double w, r.Number("config.anchors.w"));
  FADELINK_ASSIGN_OR_RETURN(double h, r.Number("config.anchors.h"));
  FADELINK_ASSIGN_OR_RETURN(double z, r.Number("config.anchors.z"));
  detection->anchor_l = float(l), detection->anchor_w = float(w);
  detection->anchor_h = float(h), detection->anchor_z = float(z);
  FADELINK_ASSIGN_OR_RETURN(std::string mode, r.String("config.select.mode"));
  if (mode == "topk") {
    c.select_mode = SelectMode::kTopK;
  } else if (mode == "threshold") {
    c.select_mode = SelectMode::kThreshold;
  } else {
    return r.Error("config.select.mode", "'" + mode + "' is not topk or threshold");
  }
  FADELINK_ASSIGN_OR_RETURN(double ratio, r.Number("config.select.ratio"));
  if (!(ratio >= 0 && ratio <= 1)) return r.Error("config.select.ratio", "not in [0, 1]");
  c.select_ratio = float(ratio);
  FADELINK_ASSIGN_OR_RETURN(double threshold, r.Number("config.select.threshold"));
  c.select_threshold = float(threshold);
  FADELINK_ASSIGN_OR_RETURN(c.smooth_kernel, r.Int("config.smooth.k", 1));
  if (c.smooth_kernel % 2 == 0) return r.Error("config.smooth.k", "must be odd");
  FADELINK_ASSIGN_OR_RETURN(double sigma, r.Number("config.smooth.sigma"));
  if (!(sigma > 0)) return r.Error("config.smooth.sigma", "must be > 0");
  c.smooth_sigma = float(sigma);
  FADELINK_ASSIGN_OR_RETURN(double demand, r.Number("config.cosdh_demand_points"));
  c.cosdh_demand_points = float(demand);
  FADELINK_ASSIGN_OR_RETURN(double cell, r.Number("cell_size"));
  if (!(cell > 0)) return r.Error("cell_size", "must be > 0");
  c.cell_size = float(cell);
  FADELINK_ASSIGN_OR_RETURN(*layer_strides, r.Numbers("config.backbone.layer_strides"));
  FADELINK_ASSIGN_OR_RETURN(*upsample_strides, r.Numbers("config.backbone.upsample_strides"));
  return c;
}

// The backbone inferred from the tensors against what config.json says it is.
Status CheckBackbone(const ConfigReader& r, const BevBackbone& net, const LearnedConfig& c,
                     const std::vector<double>& strides, const std::vector<double>& ups) {
  if (static_cast<int>(strides.size()) != net.blocks()) {
    return r.Error("config.backbone.layer_strides", std::to_string(strides.size()) +
                                                        " blocks, the tensors hold " +
                                                        std::to_string(net.blocks()));
  }
  for (int i = 0; i < net.blocks(); ++i) {
    if (strides[i] != net.block_stride(i)) {
      return r.Error("config.backbone.layer_strides",
                     "block " + std::to_string(i) + " stride " + std::to_string(strides[i]) +
                         ", the deblock kernels imply " + std::to_string(net.block_stride(i)));
    }
    if (i >= static_cast<int>(ups.size()) || ups[i] != net.total_stride(i)) {
      return r.Error("config.backbone.upsample_strides", "deblock " + std::to_string(i) +
                                                             " does not upsample by the tensors' " +
                                                             std::to_string(net.total_stride(i)));
    }
  }
  if (net.in_channels() != c.in_channels) {
    return r.Error("config.in_channels", std::to_string(c.in_channels) +
                                             ", the backbone's tensors take " +
                                             std::to_string(net.in_channels()));
  }
  if (net.out_channels() != c.channels) {
    return r.Error("config.channels", std::to_string(c.channels) + ", shrink_conv gives " +
                                          std::to_string(net.out_channels()));
  }
  return OkStatus();
}

Status CheckPlane(const char* what, core::ConstTensorView plane, core::ConstTensorView features) {
  if (plane.channels() != 1 || plane.height() != features.height() ||
      plane.width() != features.width()) {
    return Status(StatusCode::kShapeMismatch,
                  std::string(what) + " is " + std::to_string(plane.channels()) + " x " +
                      std::to_string(plane.height()) + " x " + std::to_string(plane.width()) +
                      ", expected 1 x " + std::to_string(features.height()) + " x " +
                      std::to_string(features.width()));
  }
  return OkStatus();
}

}  // namespace

const char* SelectionKindName(SelectionKind kind) {
  switch (kind) {
    case SelectionKind::kNone:
      return "none";
    case SelectionKind::kDensity:
      return "density";
    case SelectionKind::kConfidence:
      return "confidence";
    case SelectionKind::kWhere2comm:
      return "where2comm";
    case SelectionKind::kCosdh:
      return "cosdh";
  }
  return "?";
}

const char* FusionKindName(FusionKind kind) {
  switch (kind) {
    case FusionKind::kNone:
      return "none";
    case FusionKind::kMax:
      return "max";
    case FusionKind::kFaf:
      return "faf";
    case FusionKind::kAttention:
      return "attention";
  }
  return "?";
}

const char* SelectModeName(SelectMode mode) {
  return mode == SelectMode::kTopK ? "topk" : "threshold";
}

struct LearnedModel::Modules {
  BevBackbone backbone;
  DetectionHead head;
  std::optional<ConfidenceGenerator> confidence;
  std::optional<Fca> fca;
  std::optional<Faf> faf;
  // Scratch.
  core::Tensor confidence_map;
  std::vector<int32_t> order;
  std::vector<core::Tensor> scattered;  // sparse neighbours for attention fusion
  std::vector<core::ConstTensorView> scattered_views;
};

LearnedModel::LearnedModel(LearnedConfig config, const core::BevGrid& grid,
                           std::unique_ptr<Modules> modules,
                           std::shared_ptr<const core::ChannelCompressor> compressor)
    : config_(std::move(config)),
      grid_(grid),
      modules_(std::move(modules)),
      compressor_(std::move(compressor)) {}

LearnedModel::~LearnedModel() = default;

std::unique_ptr<LearnedModel> LearnedModel::Clone() const {
  return std::unique_ptr<LearnedModel>(
      new LearnedModel(config_, grid_, std::make_unique<Modules>(*modules_), compressor_));
}

StatusOr<std::unique_ptr<LearnedModel>> LearnedModel::Load(const std::filesystem::path& dir,
                                                           const core::BevGrid& grid,
                                                           DetectionOptions detection) {
  const std::string config_path = (dir / "config.json").string();
  std::ifstream in(config_path);
  if (!in) return Status(StatusCode::kNotFound, config_path + ": cannot open");
  std::stringstream text;
  text << in.rdbuf();
  const Json root = Json::parse(text.str(), nullptr, false);
  if (root.is_discarded()) return Status(StatusCode::kParseError, config_path + ": not JSON");
  const ConfigReader reader(root, config_path);
  std::vector<double> strides, ups, yaws;
  FADELINK_ASSIGN_OR_RETURN(LearnedConfig config,
                            ParseConfig(reader, &strides, &ups, &yaws, &detection));
  FADELINK_RETURN_IF_ERROR(grid.Validate());
  if (std::fabs(grid.cell_size() - config.cell_size) > 1e-5f) {
    return reader.Error("cell_size", std::to_string(config.cell_size) +
                                         " m, the grid's cells are " +
                                         std::to_string(grid.cell_size()) + " m");
  }

  FADELINK_ASSIGN_OR_RETURN(std::unique_ptr<core::SafetensorsFile> file,
                            core::SafetensorsFile::Open((dir / "model.safetensors").string()));
  auto modules = std::make_unique<Modules>();
  FADELINK_ASSIGN_OR_RETURN(modules->backbone, BevBackbone::Load(*file));
  FADELINK_RETURN_IF_ERROR(CheckBackbone(reader, modules->backbone, config, strides, ups));
  const int c = config.channels;
  FADELINK_ASSIGN_OR_RETURN(modules->head, DetectionHead::Load(*file, "head.", grid, detection));
  if (modules->head.channels() != c || modules->head.anchors() != config.anchors) {
    return Status(StatusCode::kShapeMismatch,
                  "tensor 'head.cls_head.weight' is for " +
                      std::to_string(modules->head.channels()) + " channels and " +
                      std::to_string(modules->head.anchors()) + " anchors, config.json says " +
                      std::to_string(c) + " and " + std::to_string(config.anchors));
  }
  if (config.selection != SelectionKind::kNone) {
    // Where2comm / CoSDH: the head's cls conv, which the export also writes as confidence.conv;
    // their smoothing is ScoreFromConfidence's, so the raw confidence comes from one run.
    FADELINK_ASSIGN_OR_RETURN(ConfidenceGenerator generator,
                              ConfidenceGenerator::Load(*file, "confidence."));
    if (generator.channels() != c) {
      return Status(StatusCode::kShapeMismatch, "tensor 'confidence.conv.weight' takes " +
                                                    std::to_string(generator.channels()) +
                                                    " channels, the features have " +
                                                    std::to_string(c));
    }
    modules->confidence.emplace(std::move(generator));
  }
  if (config.fca) {
    FADELINK_ASSIGN_OR_RETURN(Fca fca, Fca::Load(*file, "fca.", {.heads = config.fca_heads}));
    if (fca.channels() != c || fca.points() != config.fca_points) {
      return Status(StatusCode::kShapeMismatch,
                    "tensor 'fca.attention_weights.weight' is for " +
                        std::to_string(fca.channels()) + " channels and " +
                        std::to_string(fca.points()) + " points, config.json says " +
                        std::to_string(c) + " and " + std::to_string(config.fca_points));
    }
    modules->fca.emplace(std::move(fca));
  }
  if (config.fusion == FusionKind::kFaf) {
    FADELINK_ASSIGN_OR_RETURN(Faf faf, Faf::Load(*file, "faf."));
    if (faf.channels() != c) {
      return Status(StatusCode::kShapeMismatch,
                    "tensor 'faf.proj_r.weight' is for " + std::to_string(faf.channels()) +
                        " channels, config.json says " + std::to_string(c));
    }
    modules->faf.emplace(std::move(faf));
  }
  std::shared_ptr<const core::ChannelCompressor> compressor;
  if (config.compressor) {
    FADELINK_ASSIGN_OR_RETURN(std::unique_ptr<core::ChannelCompressor> loaded,
                              LoadCompressor(*file, "compressor."));
    if (loaded->in_channels() != c || loaded->out_channels() != config.compressed_channels) {
      return Status(StatusCode::kShapeMismatch,
                    "compressor tensors map " + std::to_string(loaded->in_channels()) + " -> " +
                        std::to_string(loaded->out_channels()) + " channels, config.json says " +
                        std::to_string(c) + " -> " + std::to_string(config.compressed_channels));
    }
    compressor = std::move(loaded);
  }
  return std::unique_ptr<LearnedModel>(
      new LearnedModel(std::move(config), grid, std::move(modules), std::move(compressor)));
}

void LearnedModel::set_threads(int threads) { modules_->backbone.set_threads(threads); }

Status LearnedModel::Encode(core::ConstTensorView bev, core::Tensor* features) {
  return modules_->backbone.Run(bev, features);
}

Status LearnedModel::SelectionScore(core::ConstTensorView features, core::ConstTensorView density,
                                    core::Tensor* score) {
  FADELINK_RETURN_IF_ERROR(Confidence(features, &modules_->confidence_map));
  return ScoreFromConfidence(modules_->confidence_map, density, score);
}

Status LearnedModel::Confidence(core::ConstTensorView features, core::Tensor* confidence) {
  if (!modules_->confidence) {
    return Status(StatusCode::kFailedPrecondition,
                  "variant " + config_.variant + " selects no cells (single agent)");
  }
  return modules_->confidence->Run(features, confidence);
}

Status LearnedModel::ScoreFromConfidence(core::ConstTensorView confidence,
                                         core::ConstTensorView density, core::Tensor* score) {
  FADELINK_RETURN_IF_ERROR(CheckPlane("confidence", confidence, confidence));
  switch (config_.selection) {
    case SelectionKind::kDensity:
      FADELINK_RETURN_IF_ERROR(CheckPlane("density", density, confidence));
      core::RefineConfidence(confidence, density, score);
      return OkStatus();
    case SelectionKind::kConfidence:
      score->Resize(confidence.shape());
      std::copy_n(confidence.data(), confidence.size(), score->data());
      return OkStatus();
    case SelectionKind::kWhere2comm:
    case SelectionKind::kCosdh:
      core::GaussianSmooth(confidence, config_.smooth_kernel, config_.smooth_sigma, score);
      return OkStatus();
    case SelectionKind::kNone:
      break;
  }
  return Status(StatusCode::kFailedPrecondition,
                "variant " + config_.variant + " selects no cells (single agent)");
}

void LearnedModel::SelectCells(core::ConstTensorView score, int64_t k,
                               std::vector<int32_t>* cells) {
  const float* s = score.data();
  const int64_t n = score.size();
  std::vector<int32_t>& order = modules_->order;
  order.clear();
  for (int64_t i = 0; i < n; ++i) {
    if (std::isnan(s[i])) continue;
    if (config_.select_mode == SelectMode::kThreshold && !(s[i] > config_.select_threshold)) {
      continue;
    }
    order.push_back(static_cast<int32_t>(i));
  }
  k = std::clamp<int64_t>(k, 0, static_cast<int64_t>(order.size()));
  const auto higher = [s](int32_t a, int32_t b) { return s[a] > s[b] || (s[a] == s[b] && a < b); };
  std::nth_element(order.begin(), order.begin() + k, order.end(), higher);
  cells->assign(order.begin(), order.begin() + k);
  std::sort(cells->begin(), cells->end());
}

Status LearnedModel::Enrich(std::span<const int32_t> cells, core::TensorView features) {
  if (!modules_->fca || cells.empty()) return OkStatus();
  return modules_->fca->Apply(cells, features);
}

Status LearnedModel::Fuse(core::ConstTensorView ego, std::span<const core::ConstTensorView> shared,
                          std::span<const core::ConstTensorView> masks, core::Tensor* fused) {
  switch (config_.fusion) {
    case FusionKind::kFaf:
      return modules_->faf->Fuse(ego, shared, masks, fused);
    case FusionKind::kMax:
      return MaxFusion(ego, shared, fused);
    case FusionKind::kAttention:
      return AttentionFusion(ego, shared, fused);
    case FusionKind::kNone:
      break;
  }
  fused->Resize(ego.shape());
  std::copy(ego.data(), ego.data() + ego.size(), fused->data());
  return OkStatus();
}

Status LearnedModel::Fuse(core::ConstTensorView ego, std::span<const core::SparseMapView> shared,
                          core::Tensor* fused) {
  switch (config_.fusion) {
    case FusionKind::kFaf:
      return modules_->faf->Fuse(ego, shared, fused);
    case FusionKind::kMax:
      return MaxFusion(ego, shared, fused);
    case FusionKind::kAttention: {
      // Every cell takes part (a zero vector still gets a softmax weight), so the neighbours
      // are scattered into dense maps.
      std::vector<core::Tensor>& maps = modules_->scattered;
      if (maps.size() < shared.size()) maps.resize(shared.size());
      modules_->scattered_views.clear();
      for (size_t j = 0; j < shared.size(); ++j) {
        const core::SparseMapView& m = shared[j];
        if (m.shape() != ego.shape()) {
          return Status(StatusCode::kShapeMismatch,
                        "shared map " + std::to_string(j) + " does not match the ego map's shape");
        }
        maps[j].Resize(m.shape());
        maps[j].SetZero();
        const int64_t hw = m.shape().cells();
        for (int64_t i = 0; i < m.size(); ++i) {
          const float* row = m.row(i);
          for (int ch = 0; ch < m.channels; ++ch) maps[j].data()[ch * hw + m.cells[i]] = row[ch];
        }
        modules_->scattered_views.push_back(maps[j]);
      }
      return AttentionFusion(ego, modules_->scattered_views, fused);
    }
    case FusionKind::kNone:
      break;
  }
  fused->Resize(ego.shape());
  std::copy(ego.data(), ego.data() + ego.size(), fused->data());
  return OkStatus();
}

Status LearnedModel::Detect(core::ConstTensorView fused, std::vector<core::Box3d>* boxes) {
  return modules_->head.Detect(fused, boxes);
}

}  // namespace fadelink::model
