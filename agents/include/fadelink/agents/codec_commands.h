// The codec's command-line tools, on the user's own feature files (.npy or .safetensors):
//   fadelink encode   features -> message, printing size, ratio, k, index coding and the
//                     reconstruction error of what was sent
//   fadelink decode   message -> dense C x H x W .npy (+ mask), or the sparse cells
//   fadelink inspect  a message's header and validity
//   fadelink fit      a training-free PCA linear compressor from sample feature files, written as
//                     safetensors in LinearCompressor's tensor names; prints explained variance
#pragma once

#include <string>

#include <CLI/CLI.hpp>

#include "fadelink/core/bev_grid.h"
#include "fadelink/core/status.h"
#include "fadelink/core/tensor.h"

namespace fadelink::agents {

void AddCodecCommands(CLI::App& app);

// Reads a 1 x H x W or C x H x W float map from .npy, or from .safetensors as `file:tensor`
// (the only tensor when no name is given).
StatusOr<core::Tensor> ReadFeatureFile(const std::string& spec);

// The grid for an H x W map: "opv2v" / "dair" / "v2xr" by name, or "auto": the named preset
// whose shape matches, else a sensor-centred grid of 1.6 m cells.
StatusOr<core::BevGrid> GridFor(const std::string& name, int height, int width);

}  // namespace fadelink::agents
