// The trained FadeLead model (or one of its baselines) as the stages one agent process runs,
// loaded from the folder training/train.py exports: DIR/model.safetensors (fp32 or fp16
// tensors, state_dict names, BatchNorm not folded) and DIR/config.json
// ({"config": {...}, "cell_size": m, "tensors": {...}, ...}; training/README.md).
//
// Per frame (training/fadelead/model.py, FadeLeadModel.forward, agent j a sender, 0 the ego):
//   F_j     = Encode(BEV_j)                                    backbone + shrink_conv + ReLU
//   score_j = SelectionScore(F_j, D_j)                         per selection kind (below)
//   cells_j = SelectCells(score_j, k)                          top-k (or > threshold)
//   F_j     = Enrich(cells_j, F_j)                             FCA at the cells (fca on only)
//   sent_j  = compressor(): decoder(fp16(encoder(F_j)) * M_j) * M_j (the codec runs it)
//   warped into the ego frame with WarpAffine (maps and masks), then
//   fused   = Fuse(F_0, warped maps, warped masks)             per fusion kind (below)
//   boxes   = Detect(fused)                                    head + OpenCOOD post-processing
// Selection kinds: density = RefineConfidence(sigmoid(confidence.conv(F)), D); confidence =
// sigmoid(confidence.conv(F)); where2comm and cosdh = Gaussian-smoothed max over anchors of
// sigmoid(head.cls_head(F)) (the export also writes it as confidence.conv); CoSDH further
// multiplies the warped score by the ego's demand D_0 < cosdh_demand_points in the ego frame,
// which the caller does (it needs the ego's density); none = the single-agent variant.
// Fusion kinds: faf = Faf (fusion.h), max = MaxFusion, attention = AttentionFusion (Where2comm's
// per-cell attention), none = the ego's features.
//
// Thread safety: the stages keep scratch in the object (no allocation after the first frame),
// so one LearnedModel serves one thread at a time; Clone() gives another thread its own (the
// weights of the compressor are shared, immutable).
#pragma once

#include <cstdint>
#include <filesystem>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "fadelink/core/bev_grid.h"
#include "fadelink/core/box.h"
#include "fadelink/core/channel_compressor.h"
#include "fadelink/core/sparse_map.h"
#include "fadelink/core/status.h"
#include "fadelink/core/tensor.h"
#include "fadelink/model/detection.h"

namespace fadelink::model {

enum class SelectionKind : uint8_t { kNone, kDensity, kConfidence, kWhere2comm, kCosdh };
enum class FusionKind : uint8_t { kNone, kMax, kFaf, kAttention };
enum class SelectMode : uint8_t { kTopK, kThreshold };
// "none", "density", "confidence", "where2comm", "cosdh" / "none", "max", "faf", "attention" /
// "topk", "threshold".
const char* SelectionKindName(SelectionKind kind);
const char* FusionKindName(FusionKind kind);
const char* SelectModeName(SelectMode mode);

// What config.json says about the variant (config.<key> unless noted).
struct LearnedConfig {
  std::string variant;          // variant: fadelead, no_cbp, no_fca, no_faf, ...
  int in_channels = 64;         // in_channels: the BEV encoder's geometric channels
  int channels = 0;             // channels: C of the features
  bool compressor = false;      // a NaiveCompressor is in the file (compressor, fusion)
  int compressed_channels = 0;  // compressed: C' (C when there is no compressor)
  bool fp16 = true;             // fp16: what is sent is rounded to fp16
  SelectionKind selection = SelectionKind::kNone;
  bool fca = false;
  FusionKind fusion = FusionKind::kNone;
  int fca_heads = 8, fca_points = 4;           // fca.heads, fca.points
  int anchors = 2;                             // anchors.yaws (0, 90, 0, ... degrees)
  SelectMode select_mode = SelectMode::kTopK;  // select.mode
  float select_ratio = 0.05f;                  // select.ratio
  float select_threshold = 0.01f;              // select.threshold
  int smooth_kernel = 5;                       // smooth.k
  float smooth_sigma = 1.0f;                   // smooth.sigma
  float cosdh_demand_points = 4.0f;            // cosdh_demand_points
  float cell_size = 1.6f;                      // cell_size (top level): metres per BEV cell
};

class LearnedModel {
 public:
  // Reads DIR/config.json and DIR/model.safetensors. `grid` places the anchors (its cell size
  // must equal config.json's cell_size); `detection` thresholds default to OpenCOOD's (score
  // 0.2, NMS IoU 0.15), its anchor sizes are replaced by config.json's. Errors: kNotFound /
  // kIoError for a missing or unreadable file, kParseError (DIR/config.json is not JSON),
  // kInvalidArgument naming DIR/config.json and the key for a missing or bad key (unknown
  // variant, mode, wrong type), kNotFound / kShapeMismatch naming a missing or mis-shaped
  // tensor, and the module loaders' errors (backbone.h, fca.h, fusion.h, detection.h,
  // compressor.h).
  static StatusOr<std::unique_ptr<LearnedModel>> Load(
      const std::filesystem::path& dir, const core::BevGrid& grid = core::BevGrid::Opv2v(),
      DetectionOptions detection = {});
  ~LearnedModel();
  LearnedModel(const LearnedModel&) = delete;
  LearnedModel& operator=(const LearnedModel&) = delete;

  // An independent copy for another thread (its own scratch).
  std::unique_ptr<LearnedModel> Clone() const;

  // Threads for the backbone's 3x3 convs (BevBackbone::set_threads); 1 by default. Kept by Clone.
  void set_threads(int threads);

  const LearnedConfig& config() const { return config_; }
  const core::BevGrid& grid() const { return grid_; }

  // bev in_channels x H x W -> features C x H x W. kShapeMismatch for another channel count or
  // an H, W the backbone's strides do not divide.
  Status Encode(core::ConstTensorView bev, core::Tensor* features);

  // features C x H x W (and density 1 x H x W, points per cell, read by the density kind only)
  // -> score 1 x H x W. kFailedPrecondition for selection kind none, kShapeMismatch on shapes.
  // The same as Confidence, then ScoreFromConfidence.
  Status SelectionScore(core::ConstTensorView features, core::ConstTensorView density,
                        core::Tensor* score);
  // The raw confidence, 1 x H x W: max over anchors of sigmoid(confidence.conv(F)), neither
  // smoothed nor refined (what the codec ranks by). Errors as SelectionScore.
  Status Confidence(core::ConstTensorView features, core::Tensor* confidence);
  // The score from the raw confidence: density RefineConfidence(C, D), confidence C itself,
  // where2comm and cosdh GaussianSmooth(C) (smooth.k, smooth.sigma). Errors as SelectionScore.
  Status ScoreFromConfidence(core::ConstTensorView confidence, core::ConstTensorView density,
                             core::Tensor* score);

  // The cells the model would select from `score` (sorted ascending, flat y * W + x): the k
  // highest (ties: the lower index first), or with select mode threshold those > threshold,
  // at most k. k is the caller's (codec::CellsForRatio(ratio, H * W) gives model.py's
  // floor(ratio H W)). Allocation-free when `cells` has capacity.
  void SelectCells(core::ConstTensorView score, int64_t k, std::vector<int32_t>* cells);

  // FCA at `cells` (flat, distinct), in place; without FCA the features are unchanged (and the
  // cells not checked). Errors as Fca::Apply.
  Status Enrich(std::span<const int32_t> cells, core::TensorView features);

  // The channel compressor the codec runs (NaiveCompressor, not pointwise); nullptr when the
  // variant sends the features themselves (no compressor in the file, or fusion none).
  const core::ChannelCompressor* compressor() const { return compressor_.get(); }

  // Fuses the ego's features with the neighbours' decoded maps and masks, all in the ego frame
  // (shared[j] C x H x W, masks[j] 1 x H x W; masks are read by faf only). With no neighbours:
  // faf gives F_0 + proj_out.bias (model.py fuses a zero map with a zero mask), the others F_0.
  // kShapeMismatch / kInvalidArgument as Faf::Fuse and MaxFusion.
  Status Fuse(core::ConstTensorView ego, std::span<const core::ConstTensorView> shared,
              std::span<const core::ConstTensorView> masks, core::Tensor* fused);
  // The same with the neighbours as sparse cells (e.g. WarpAffineSparse's output; each view's
  // mask is M_j): equal to the dense form of the scattered maps within fp32 rounding.
  Status Fuse(core::ConstTensorView ego, std::span<const core::SparseMapView> shared,
              core::Tensor* fused);

  // Detections on the fused map (C x H x W of the grid), highest score first.
  Status Detect(core::ConstTensorView fused, std::vector<core::Box3d>* boxes);

 private:
  struct Modules;
  LearnedModel(LearnedConfig config, const core::BevGrid& grid, std::unique_ptr<Modules> modules,
               std::shared_ptr<const core::ChannelCompressor> compressor);

  LearnedConfig config_;
  core::BevGrid grid_;
  std::unique_ptr<Modules> modules_;
  std::shared_ptr<const core::ChannelCompressor> compressor_;
};

}  // namespace fadelink::model
