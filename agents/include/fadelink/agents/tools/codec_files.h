// The codec's file tools on the user's own feature files (.npy or .safetensors), behind the
// `fadelink encode | decode | inspect | fit` commands (bench/cli/codec_commands.cc, which parses
// and prints; everything else is here):
//   EncodeFeatureFile   features -> message, with size, k, index coding and the reconstruction
//                       error of what was sent
//   DecodeMessageFile   message -> dense C x H x W .npy (+ mask), or the sparse cells
//   InspectMessageFile  a message's header and validity
//   FitPcaCompressor    a training-free PCA linear compressor from sample feature files, written
//                       as safetensors in LinearCompressor's tensor names
// Errors name the file or the option that was wrong ("reading x.npy: ...", "--policy: ...").
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "fadelink/codec/codec.h"
#include "fadelink/core/bev_grid.h"
#include "fadelink/core/status.h"
#include "fadelink/core/tensor.h"

namespace fadelink::agents {

// Reads a 1 x H x W or C x H x W float map from .npy, or from .safetensors as `file:tensor`
// (the only tensor when no name is given).
StatusOr<core::Tensor> ReadFeatureFile(const std::string& spec);

// The grid for an H x W map: "opv2v" / "dair" / "v2xr" by name, or "auto": the named preset
// whose shape matches, else a sensor-centred grid of 1.6 m cells.
StatusOr<core::BevGrid> GridFor(const std::string& name, int height, int width);

// Files and settings of one encode; empty paths are not read or written.
struct EncodeFileOptions {
  std::string features, confidence, density, receiver_confidence, receiver_density;
  std::string confidence_head, compressor, compressor_prefix, grid = "auto", output;
  std::string policy = "fadelead", quant = "fp16";
  float ratio = 0.01f;
  std::optional<float> threshold;
  int zstd = 0;
  size_t budget = 0;
  uint32_t sender = 0, frame = 0;
  bool cbp_budget_mode = false;
  float cbp_r = 0.1f, cbp_tau = 0.01f;
};
struct EncodeFileResult {
  std::vector<uint8_t> message;  // also written to `output` when given
  codec::EncodeStats stats;
  int channels = 0, height = 0, width = 0;  // of the input features
  // Of the sent cells against the input (C' -> C included), over every sent value.
  double max_abs_error = 0, rmse = 0, relative_error = 0;
};
StatusOr<EncodeFileResult> EncodeFeatureFile(const EncodeFileOptions& options);

struct DecodeFileOptions {
  std::string input, output, mask, compressor, prefix;
  bool sparse = false;  // the sent cells ([k, C] .npy) instead of the dense map
  // The decoder's budget (codec::DecoderOptions::max_decode_bytes): a message costing more is
  // refused before anything is allocated.
  size_t max_decode_bytes = codec::kDefaultDecodeBudget;
};
struct DecodeFileResult {
  codec::MessageHeader header;
  size_t bytes = 0;  // of the message
  bool sparse = false;
  size_t cells = 0;                         // sparse: cells decoded
  int channels = 0, height = 0, width = 0;  // dense: of the map (sparse: channels only)
};
StatusOr<DecodeFileResult> DecodeMessageFile(const DecodeFileOptions& options);

struct InspectFileResult {
  codec::MessageHeader header;
  size_t bytes = 0;
  Status full_decode;  // checksum, index and payload
};
// Errors only when the file cannot be read or its header is not a message's; the full decode
// allocates at most `max_decode_bytes`.
StatusOr<InspectFileResult> InspectMessageFile(
    const std::string& input, size_t max_decode_bytes = codec::kDefaultDecodeBudget);

struct FitFileResult {
  size_t files = 0;
  int64_t samples = 0;  // cells over all files
  int channels = 0, out_channels = 0;
  double explained = 0;           // share of the variance the C' components explain
  std::vector<double> component;  // each component's share, largest first
};
StatusOr<FitFileResult> FitPcaCompressor(const std::vector<std::string>& inputs, int out_channels,
                                         const std::string& output, const std::string& prefix);

}  // namespace fadelink::agents
