// NumPy .npy files for feature maps exchanged with Python tooling:
//   1. bytes [0, 6): magic "\x93NUMPY"
//   2. bytes [6, 8): major, minor version: 1.0, 2.0 or 3.0 (3.0 = 2.0 with a UTF-8 header)
//   3. header length L: uint16 little-endian for 1.0 (bytes [8, 10)), uint32 for 2.0 / 3.0
//      (bytes [8, 12))
//   4. L bytes: a Python dict literal {'descr': '<f4', 'fortran_order': False, 'shape': (3, 4), }
//      padded with spaces and ended by '\n'
//   5. the data: product(shape) little-endian values in C order.
// Read: '<f4' and '<f2' (widened to float32), C order. Write: version 1.0 (2.0 only when the
// header would not fit), the same bytes as numpy.save (1.24) including its header padding;
// NpyStreamWriter also writes '<f8', '|u1' and '<i4', appending the data in pieces.
#pragma once

#include <cstdint>
#include <cstdio>
#include <memory>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "fadelink/core/file_io.h"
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
// Writes version 1.0 (atomically: fadelink/core/file_io.h); `values` holds product(shape) floats.
// Errors of SerializeNpy, kIoError.
Status WriteNpy(const std::string& path, const std::vector<int64_t>& shape, const float* values,
                bool as_half = false);
// Writes shape (C, H, W).
Status WriteNpy(const std::string& path, ConstTensorView tensor, bool as_half = false);

enum class NpyDtype : uint8_t { kFloat16, kFloat32, kFloat64, kUint8, kInt32 };
std::string_view NpyDescr(NpyDtype dtype);  // "<f2", "<f4", "<f8", "|u1", "<i4"
size_t NpyItemSize(NpyDtype dtype);

// Writes one .npy file whose shape is known up front and whose data (little-endian, C order)
// comes in pieces, e.g. one frame of a [frames, agents, C, H, W] array at a time, so an export
// never holds the whole array. Written through an AtomicFile (fadelink/core/file_io.h), renamed to
// `path` by Finish() once every byte the shape promises is there; a writer destroyed before that
// removes the partial file, so a failed or interrupted export leaves no truncated array behind.
// Not thread-safe.
class NpyStreamWriter {
 public:
  // kInvalidArgument for a negative or overflowing shape, kIoError naming the file.
  static StatusOr<std::unique_ptr<NpyStreamWriter>> Create(const std::string& path, NpyDtype dtype,
                                                           std::vector<int64_t> shape);
  ~NpyStreamWriter();
  NpyStreamWriter(const NpyStreamWriter&) = delete;
  NpyStreamWriter& operator=(const NpyStreamWriter&) = delete;

  // kOutOfRange when the data would exceed the shape, kIoError on a failed write.
  Status Append(std::span<const uint8_t> bytes);
  template <typename T>
  Status Append(std::span<const T> values) {
    return Append(std::span<const uint8_t>(reinterpret_cast<const uint8_t*>(values.data()),
                                           values.size_bytes()));
  }
  // kFailedPrecondition when fewer bytes than the shape holds were appended; kIoError.
  Status Finish();
  const std::string& path() const { return path_; }

 private:
  NpyStreamWriter() = default;
  std::string path_;
  std::unique_ptr<AtomicFile> file_;
  uint64_t expected_bytes_ = 0, written_ = 0;
};

}  // namespace fadelink::core
