#include "dataset_commands.h"

#include <unistd.h>

#include <cstdio>
#include <memory>
#include <string>
#include <vector>

#include "cli_options.h"
#include "fadelink/agents/dataset/opv2v.h"
#include "fadelink/agents/dataset/training_export.h"
#include "fadelink/core/bev_grid.h"

namespace fadelink::cli {
namespace {

// "1-16,20,22-23" -> 1..16, 20, 22, 23. Empty text is an empty list.
StatusOr<std::vector<uint64_t>> ParseSeeds(const std::string& text, const char* option) {
  std::vector<uint64_t> seeds;
  size_t pos = 0;
  while (pos < text.size()) {
    const size_t comma = std::min(text.find(',', pos), text.size());
    const std::string item = text.substr(pos, comma - pos);
    const size_t dash = item.find('-');
    try {
      size_t used = 0;
      const std::string first = item.substr(0, dash);
      const unsigned long long lo = std::stoull(first, &used);
      if (used != first.size() || first.empty() || first[0] == '-')
        throw std::invalid_argument(item);
      unsigned long long hi = lo;
      if (dash != std::string::npos) {
        const std::string last = item.substr(dash + 1);
        hi = std::stoull(last, &used);
        if (used != last.size() || last.empty() || last[0] == '-')
          throw std::invalid_argument(item);
      }
      if (hi < lo || hi - lo >= 100000) throw std::out_of_range(item);
      for (unsigned long long s = lo; s <= hi; ++s) seeds.push_back(s);
    } catch (const std::exception&) {
      return Status(StatusCode::kInvalidArgument,
                    std::string(option) + ": '" + item +
                        "' is not a seed or an ascending range a-b of seeds");
    }
    pos = comma + 1;
  }
  return seeds;
}

struct ExportArgs {
  agents::TrainingExportOptions options;
  std::string train = "1-16", val = "17-18", test = "19-20", grid = "opv2v";
  std::string format = "training";
};

std::string Duration(double s) {
  char text[32];
  if (s >= 60) {
    std::snprintf(text, sizeof text, "%dm%02ds", static_cast<int>(s) / 60,
                  static_cast<int>(s) % 60);
  } else {
    std::snprintf(text, sizeof text, "%.0fs", s);
  }
  return text;
}

int RunExport(ExportArgs& args) {
  agents::TrainingExportOptions& o = args.options;
  for (auto [text, option, out] : {std::tuple{&args.train, "--train-seeds", &o.train_seeds},
                                   std::tuple{&args.val, "--val-seeds", &o.val_seeds},
                                   std::tuple{&args.test, "--test-seeds", &o.test_seeds}}) {
    StatusOr<std::vector<uint64_t>> seeds = ParseSeeds(*text, option);
    if (!seeds.ok()) {
      std::fprintf(stderr, "dataset export: %s\n", seeds.status().ToString().c_str());
      return 2;
    }
    *out = *std::move(seeds);
  }
  StatusOr<core::BevGrid> grid = core::BevGrid::FromName(args.grid);
  if (!grid.ok()) {
    std::fprintf(stderr, "dataset export: --grid: %s\n", grid.status().ToString().c_str());
    return 2;
  }
  o.grid = *grid;
  const int64_t total =
      static_cast<int64_t>(o.train_seeds.size() + o.val_seeds.size() + o.test_seeds.size()) *
      o.frames;
  // A live line on a terminal; in a log, one line per scene.
  const bool tty = isatty(STDERR_FILENO) != 0;
  o.progress = [total, tty](const agents::TrainingExportProgress& p) {
    if (!tty && p.frame != p.frames) return;
    const int64_t done = static_cast<int64_t>(p.scene) * p.frames + p.frame;
    const double rate = p.elapsed_s > 0 ? p.agent_frames / p.elapsed_s : 0;
    const double eta = done > 0 ? p.elapsed_s * (total - done) / done : 0;
    std::fprintf(stderr,
                 "%sscene %d/%d  frame %d/%d  %.0f agent-frames/s  %.0f MB  %s elapsed  ETA %s%s",
                 tty ? "\r" : "", p.scene + 1, p.scenes, p.frame, p.frames, rate, p.bytes / 1e6,
                 Duration(p.elapsed_s).c_str(), Duration(eta).c_str(), tty ? "   " : "\n");
    std::fflush(stderr);
  };
  if (args.format != "training" && args.format != "opv2v") {
    std::fprintf(stderr, "dataset export: --format: '%s' is not training or opv2v\n",
                 args.format.c_str());
    return 2;
  }
  StatusOr<agents::TrainingExportSummary> summary =
      args.format == "opv2v" ? agents::ExportOpv2v(o) : agents::ExportTrainingData(o);
  if (tty) std::fprintf(stderr, "\n");
  if (!summary.ok()) {
    std::fprintf(stderr, "dataset export: %s\n", summary.status().ToString().c_str());
    return 1;
  }
  const double per_frame =
      summary->agent_frames > 0 ? static_cast<double>(summary->bytes) / summary->agent_frames : 0;
  std::printf(
      "exported %s: %d scenes, %lld agent-frames, %lld boxes to %s: %.1f MB (%.0f kB per "
      "agent-frame), %.1f s (%.1f agent-frames/s)\n",
      args.format.c_str(), summary->scenes, static_cast<long long>(summary->agent_frames),
      static_cast<long long>(summary->boxes), o.out_dir.c_str(), summary->bytes / 1e6,
      per_frame / 1e3, summary->seconds,
      summary->seconds > 0 ? summary->agent_frames / summary->seconds : 0.0);
  return 0;
}

}  // namespace

void AddDatasetCommands(CLI::App& app) {
  CLI::App* dataset = app.add_subcommand("dataset", "Export the simulator's data for training");
  dataset->require_subcommand(1);
  auto args = std::make_shared<ExportArgs>();
  agents::TrainingExportOptions& o = args->options;
  CLI::App* cmd = dataset->add_subcommand(
      "export",
      "Write the training format (agents/include/fadelink/agents/dataset/training_export.h) for "
      "training/, or the OPV2V format (--format opv2v)");
  AddOption(cmd, "--out", o.out_dir, "Output folder")->required();
  AddOption(cmd, "--format", args->format,
            "training (the learned model's format) or opv2v (OpenCDA's layout: "
            "{train,validate,test}/<scenario>/<cav>/<frame>.pcd + .yaml, agents/include/"
            "fadelink/agents/dataset/opv2v.h)")
      ->capture_default_str();
  AddOption(cmd, "--train-seeds", args->train, "Scene seeds of the training split (e.g. 1-16,30)")
      ->capture_default_str();
  AddOption(cmd, "--val-seeds", args->val, "Scene seeds of the validation split")
      ->capture_default_str();
  AddOption(cmd, "--test-seeds", args->test, "Scene seeds of the test split")
      ->capture_default_str();
  AddOption(cmd, "--frames", o.frames, "Frames per scene")
      ->capture_default_str()
      ->check(CLI::Range(1, 100000));
  AddOption(cmd, "--stride", o.frame_stride, "Export every n-th frame of the 10 Hz scene")
      ->capture_default_str()
      ->check(CLI::Range(1, 1000));
  AddOption(cmd, "--vehicles", o.scene.num_vehicles, "Vehicles in the scene (20..60)")
      ->capture_default_str();
  AddOption(cmd, "--connected", o.scene.num_connected, "Connected vehicles (1..5)")
      ->capture_default_str();
  o.scene.roadside_unit = true;
  cmd->add_flag("--rsu,!--no-rsu", o.scene.roadside_unit, "A roadside unit (default: on)");
  cmd->add_flag("--pose-noise", o.scene.pose_noise,
                "Reported poses with noise (the pairwise transforms)");
  AddOption(cmd, "--grid", args->grid, "BEV grid: opv2v, v2xr or dair")->capture_default_str();
  AddOption(cmd, "--gt-min-points", o.gt_min_points,
            "LiDAR hits of any agent that make a vehicle a target")
      ->capture_default_str()
      ->check(CLI::Range(1, 100000));
  cmd->add_flag("--overwrite", o.overwrite, "Replace an export already in --out");
  cmd->callback([args] {
    const int rc = RunExport(*args);
    if (rc != 0) throw CLI::RuntimeError(rc);
  });
}

}  // namespace fadelink::cli
