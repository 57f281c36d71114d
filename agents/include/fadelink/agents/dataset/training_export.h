// The simulator's training data for the learned FadeLead model (training/ reads it).
//
// For every scene seed, frame and agent: the 64 geometric BEV channels the model's backbone reads
// (fp16), the point density, the centre-mask target of the ground-truth boxes, the poses, the
// boxes in the agent's frame with their LiDAR hits, and the pairwise transforms a receiver would
// use. Every value is what `fadelink agent` computes for the same scene options and LiDAR (same
// noise seeds), so a model trained on it sees the agents' own inputs. Layout (format v1, one
// folder per scene, .npy files numpy and torch read without any other package):
//
//   <out>/manifest.json              format, version, exporter, grid, scene and LiDAR options,
//                                    splits (seeds), per scene: folder, counts, SHA-256 per file
//   <out>/<split>/seed<NNNN>/        split: train, val or test; no seed in two splits
//     agents.json                    [{"id", "kind": "cav" | "rsu", "vehicle_id", "sensor_height"}]
//     bev.npy                float16 [F, A, 64, H, W]  channels of bev_encoder.h, 0..63
//     density.npy            float16 [F, A, H, W]      points per cell (exact up to 2048)
//     center.npy             uint8   [F, A, H, W]      bit 0: a target's centre lies in the cell;
//                                                      bit 1: the cell centre lies in a target
//     world_from_sensor.npy  float64 [F, A, 4, 4]      true poses (the frame of bev and boxes)
//     pairwise.npy           float32 [F, A, A, 4, 4]   T[i][j] = inv(P_j) * P_i: agent i's sensor
//                                                      frame to agent j's, from the poses the
//                                                      agents report (with pose noise when it is
//                                                      on)
//     boxes.npy              float32 [N, 12]           frame, agent, x, y, z, l, w, h, yaw,
//                                                      vehicle id, own hits, all agents' hits;
//                                                      every vehicle in the agent's grid that any
//                                                      agent's LiDAR hits, in that agent's sensor
//                                                      frame
//
// A target (centre mask, evaluation) is a box with all hits >= gt_min_points, as the agents count.
#pragma once

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "fadelink/agents/sim/lidar.h"
#include "fadelink/agents/sim/scene.h"
#include "fadelink/core/bev_grid.h"
#include "fadelink/core/status.h"

namespace fadelink::agents {

inline constexpr int kTrainingFormatVersion = 1;

struct TrainingExportProgress {
  int scene = 0, scenes = 0;  // scene being written (0-based) of all
  int frame = 0, frames = 0;  // frames of that scene done
  int64_t agent_frames = 0;   // done so far, all scenes
  double elapsed_s = 0;
  uint64_t bytes = 0;  // data written so far
};

struct TrainingExportSummary {
  int scenes = 0;
  int64_t agent_frames = 0;
  int64_t boxes = 0;
  uint64_t bytes = 0;  // all files, manifest included
  double seconds = 0;
};

struct TrainingExportOptions {
  std::string out_dir;
  std::vector<uint64_t> train_seeds, val_seeds, test_seeds;
  int frames = 100;      // frames exported per scene
  int frame_stride = 1;  // export every n-th frame (neighbouring frames at 10 Hz are alike)
  SceneOptions scene;    // seed replaced by each scene's
  LidarOptions lidar;
  core::BevGrid grid = core::BevGrid::Opv2v();
  int gt_min_points = 1;   // as AgentConfig::gt_min_points
  bool overwrite = false;  // replace an existing export in out_dir
  std::function<void(const TrainingExportProgress&)> progress;  // after every frame
};

// Writes the export. kInvalidArgument for no seeds, a seed in two splits, frames or stride < 1,
// options the scene, LiDAR or grid refuse; kFailedPrecondition when out_dir holds a manifest and
// overwrite is off; kIoError naming the file. A scene's files appear only complete (each is
// written as <name>.partial and renamed), and the manifest last, so a stopped export is never
// mistaken for a finished one.
StatusOr<TrainingExportSummary> ExportTrainingData(const TrainingExportOptions& options);

}  // namespace fadelink::agents
