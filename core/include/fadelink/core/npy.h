// NumPy .npy files for feature maps exchanged with Python tooling:
//   1. bytes [0, 6): magic "\x93NUMPY"
//   2. bytes [6, 8): major, minor version: 1.0, 2.0 or 3.0 (3.0 = 2.0 with a UTF-8 header)
//   3. header length L: uint16 little-endian for 1.0 (bytes [8, 10)), uint32 for 2.0 / 3.0
//      (bytes [8, 12))
//   4. L bytes: a Python dict literal {'descr': '<f4', 'fortran_order': False, 'shape': (3, 4), }
//      padded with spaces and ended by '\n'
//   5. the data: product(shape) little-endian values in C order.
// Read: '<f4' and '<f2' (widened to float32), C order. Write: version 1.0 (2.0 only when the
// header would not fit), the same bytes as numpy.save (1.24) including its header padding.
#pragma once

#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "fadelink/core/status.h"
#include "fadelink/core/tensor.h"

namespace fadelink::core {

struct NpyArray {
  std::vector<int64_t> shape;
  std::vector<float> values;  // f2 data is widened to float32
};

// Errors: kNotFound / kIoError (file), kBadMagic (not "\x93NUMPY"), kUnsupportedVersion
// (other than 1.0 / 2.0 / 3.0), kTruncated (bytes end inside the preamble or header, or the data
// is shorter than the shape says), kParseError (header dict: not a dict literal, a key missing,
// repeated or unknown, a value of the wrong kind), kUnsupported (descr other than '<f4' / '<f2',
// e.g. '>f4' or '<f8'; fortran_order True), kOutOfRange (shape product overflows), kCorrupt
// (bytes left over after the data).
StatusOr<NpyArray> ReadNpy(const std::string& path);
StatusOr<NpyArray> ParseNpy(const uint8_t* bytes, size_t size);
// Reads a 2-D (H x W) or 3-D (C x H x W) array as a Tensor; a leading batch dim of 1 is dropped.
// kShapeMismatch for other ranks, kOutOfRange for a dim above INT_MAX.
StatusOr<Tensor> ReadNpyTensor(const std::string& path);

// The bytes of a .npy file ('<f4', or '<f2' rounded to nearest even when `as_half`).
// kInvalidArgument for a negative dim or when values.size() != product(shape).
StatusOr<std::vector<uint8_t>> SerializeNpy(std::span<const int64_t> shape,
                                            std::span<const float> values, bool as_half = false);
// Writes version 1.0; `values` holds product(shape) floats. Errors of SerializeNpy, kIoError.
Status WriteNpy(const std::string& path, const std::vector<int64_t>& shape, const float* values,
                bool as_half = false);
// Writes shape (C, H, W).
Status WriteNpy(const std::string& path, ConstTensorView tensor, bool as_half = false);

}  // namespace fadelink::core
