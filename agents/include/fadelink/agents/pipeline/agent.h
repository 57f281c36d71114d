// One cooperative-perception agent, run as its own OS process (`fadelink agent`).
//
// Every frame f (wall-clock time start_ns + f / rate): sense (LiDAR in the shared deterministic
// scene) -> BEV encode -> select and compress (codec policy and ratio, sized by rate control to
// this agent's share of the channel) -> publish (Fast DDS participant with the DSRC link model)
// -> wait for the neighbours' frame-f messages until the frame deadline -> decode -> warp each
// into the ego frame with the pairwise transform from the poses in the messages -> fuse (max, or
// FAF with weights) -> detect (heuristic, or the learned head with weights) -> evaluate against
// the ground truth in the ego frame, fused and alone (no fusion) side by side.
//
// Stale messages are dropped and counted by cause: stamped (by the sender's clock) more than a
// deadline before their arrival or more than a tolerance after it, by the receiver's clock, or
// arriving after their frame was fused. A neighbour
// that stops sending (killed) simply stops contributing; the agent fuses what arrives.
//
// Output: one JSON object per line on `status_out` for the launcher ("type":"frame" every
// frame, "type":"summary" at the end), the summary also in <output_dir>/agent_<id>.json, and a
// PNG per chosen frame (<output_dir>/agent_<id>_frame_<f>.png: ego BEV, fused BEV, the cells
// each neighbour shared, detections (red) against ground truth (green)).
#pragma once

#include <Eigen/Core>
#include <atomic>
#include <cstdint>
#include <cstdio>
#include <string>
#include <vector>

#include "fadelink/agents/perception/bev_encoder.h"
#include "fadelink/agents/pipeline/sharing.h"
#include "fadelink/agents/sim/lidar.h"
#include "fadelink/agents/sim/scene.h"
#include "fadelink/codec/wire_format.h"
#include "fadelink/core/bev_grid.h"
#include "fadelink/core/sparse_map.h"
#include "fadelink/core/status.h"
#include "fadelink/core/tensor.h"
#include "fadelink/model/evaluation.h"
#include "fadelink/transport/link_model.h"

namespace fadelink::agents {

inline constexpr const char* kBuiltinCompressor = "bev16";
inline constexpr const char* kNoCompressor = "none";

struct AgentConfig {
  int agent_id = 0;
  SceneOptions scene;
  LidarOptions lidar;
  BevEncoderOptions bev;
  int frames = 300;
  int64_t start_ns = 0;  // CLOCK_REALTIME of frame 0; 0: one second from now
  // The first frame to run (frames first_frame..frames-1 on the schedule of start_ns): a
  // restarted agent rejoins the running schedule instead of replaying from frame 0.
  int first_frame = 0;
  double deadline_ms = 80.0;  // a frame's messages are waited for until start + this
  // Shifts this agent's clock (its frame schedule and the stamps it sends) by this much, to
  // inject clock skew; the link model keeps true time.
  int64_t clock_offset_ns = 0;
  // A received message is stale (dropped, counted by cause) when, by the receiver's clock, its
  // stamp is more than deadline_ms old on arrival or more than this far in the future.
  double stamp_tolerance_ms = 20.0;
  // What is shared (sharing.h): BEV features (the codec policy below), boxes (late fusion) or
  // LiDAR points (early fusion); boxes and points are also sized to the share.
  ShareMode share = ShareMode::kIntermediate;
  codec::Policy policy = codec::Policy::kFadeLead;
  float ratio = 0.01f;
  codec::Quant quant = codec::Quant::kFp16;
  int zstd_level = 0;
  // The channel compressor: empty = kBuiltinCompressor for the built-in BEV and none for
  // --features maps; kBuiltinCompressor = BevHeightCompressor (bev_compressor.h, C' = 16);
  // kNoCompressor = send all C channels; anything else a safetensors file
  // (model::LoadCompressor, prefix "compressor.").
  std::string compressor_path;
  // Optional model weights (safetensors) with optional prefixes "confidence." (confidence head),
  // "faf." (FAF fusion) and "head." (detection head).
  std::string weights_path;
  // A trained model folder (models/<variant>: model.safetensors + config.json;
  // learned_perception.h): the BevEncoder's 64 geometric channels feed its backbone, and its
  // confidence, selection (the codec policy follows the variant; `policy` is read only to keep
  // kDense), FCA, compressor, fusion and head replace the hand-made ones. Excludes
  // weights_path, compressor_path and features_dir.
  std::string model_dir;
  // Stream the user's own feature maps and poses from files instead of LiDAR + BevEncoder
  // (feature_source.h). There is no ground truth for them: detection runs only with a learned
  // head ("head." weights) and nothing is evaluated.
  std::string features_dir;
  // Replay a recorded scenario instead of the simulated scene (dataset/opv2v_source.h):
  // "opv2v:DIR[/SCENARIO]"; agent_id picks the scenario's agent, frames is capped at its length.
  // dataset_targets: "opencood" (its loader's ground truth) or "recorded" (a FadeLink export's).
  std::string dataset;
  std::string dataset_targets = "opencood";
  int domain_id = 0;
  // DDS-Security identities made by scripts/make-security.sh DIR; empty: security off. Each agent
  // uses DIR/vehicle_<id + 1>, the roadside unit DIR/rsu_1 (docs/security.md); under its
  // permissions the RSU shares but does not read BEV messages (it evaluates alone).
  std::string security_dir;
  double rate_bps = 28e6;
  double range_m = 70.0;
  bool link_model = true;
  // EDCA channel access in the link model's airtime and losses (transport/link_model.h); false:
  // the PHY-only cost. The BEV messages' access category.
  bool channel_access = true;
  transport::AccessCategory access_category = transport::AccessCategory::kBestEffort;
  // LiDAR hits (the ego's own scan plus the other agents' sensors re-cast without noise at half
  // the azimuth resolution, summed) that make a vehicle in the grid range a target.
  int gt_min_points = 1;
  // How the run's AP pools detections (model/evaluation.h): by score (HEAL) or in frame order
  // (OpenCOOD's default); recorded next to the AP in the summary.
  model::ApSort ap_sort = model::ApSort::kGlobal;
  std::vector<int> image_frames;
  std::string output_dir = "results/demo";
  int expected_agents = 0;  // wait (up to 5 s) to discover this many before frame 0
};

// Whether the agent reads the BEV encoder's context channels (64..255): with learned modules
// (--weights), a user's maps (--features), a compressor other than bev16 (the message carries
// them) or CBP (its background mining compares all channels). Otherwise the encoder skips them.
// A trained model (--model) reads the 64 geometric channels only.
bool NeedsBevContext(const AgentConfig& config);

// Runs the agent to completion, or until `stop` becomes true (SIGTERM). Errors: bad
// configuration or weight files (their codes), kUnavailable when DDS cannot start, kIoError
// when the report cannot be written.
Status RunAgent(const AgentConfig& config, std::FILE* status_out, const std::atomic<bool>* stop);

}  // namespace fadelink::agents
