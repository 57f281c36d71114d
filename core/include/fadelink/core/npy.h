// NumPy .npy files (format versions 1.0 and 2.0, little-endian '<f4' and '<f2', C order) for
// feature maps exchanged with Python tooling.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "fadelink/core/status.h"
#include "fadelink/core/tensor.h"

namespace fadelink::core {

struct NpyArray {
  std::vector<int64_t> shape;
  std::vector<float> values;  // f2 data is widened to float32
};

// Errors: kIoError, kBadMagic, kUnsupportedVersion, kParseError (header dict),
// kUnsupported (dtype other than <f4/<f2, Fortran order, big-endian), kTruncated (data shorter
// than the shape says), kOutOfRange (shape product overflow).
StatusOr<NpyArray> ReadNpy(const std::string& path);
StatusOr<NpyArray> ParseNpy(const uint8_t* bytes, size_t size);
// Reads a 2-D (H x W) or 3-D (C x H x W) array as a Tensor; a leading batch dim of 1 is dropped.
StatusOr<Tensor> ReadNpyTensor(const std::string& path);

// Writes version 1.0 ('<f4', or '<f2' when `as_half`).
Status WriteNpy(const std::string& path, const std::vector<int64_t>& shape, const float* values,
                bool as_half = false);
Status WriteNpy(const std::string& path, ConstTensorView tensor, bool as_half = false);

}  // namespace fadelink::core
