// Reader and writer for the safetensors format:
//   1. bytes [0, 8): N, the header length, uint64 little-endian
//   2. bytes [8, 8 + N): a JSON object {"<name>": {"dtype": "F32", "shape": [2, 3],
//      "data_offsets": [begin, end]}, ..., "__metadata__": {"<key>": "<string>"}} (optional
//      trailing spaces)
//   3. bytes [8 + N, end of file): the data section; each tensor's raw little-endian bytes live
//      at [8 + N + begin, 8 + N + end).
// The reader memory-maps the file, validates the whole header before handing out anything and
// then gives zero-copy views. Thread safety: a SafetensorsFile is immutable after Open and may be
// read from several threads.
#pragma once

#include <cstddef>
#include <cstdint>
#include <map>
#include <memory>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "fadelink/core/status.h"
#include "fadelink/core/tensor.h"

namespace fadelink::core {

namespace internal {
class MappedFile;
}  // namespace internal

enum class DType { kF32, kF16, kBF16, kI8, kU8, kI32, kI64, kBool };

std::string_view DTypeName(DType dtype);  // "F32", "F16", "BF16", "I8", "U8", "I32", "I64", "BOOL"
size_t DTypeSize(DType dtype);
// kUnsupported for any other name (the format's F64, U16, F8_E4M3, ... are not read).
StatusOr<DType> DTypeFromName(std::string_view name);

struct TensorInfo {
  std::string name;
  DType dtype = DType::kF32;
  std::vector<int64_t> shape;
  std::span<const uint8_t> bytes;  // view into the mapped file; lives as long as the file

  int64_t elements() const;
};

class SafetensorsFile {
 public:
  // Maps `path` and validates the whole header before returning. Errors, each naming the tensor
  // (or "__metadata__") it is about:
  //   kNotFound     the file does not exist
  //   kIoError      open / stat / map failed, or not a regular file
  //   kTruncated    file shorter than 8 bytes, or header length N past the end of the file
  //   kParseError   header is not JSON, not an object; an entry is not an object; dtype, shape
  //                 or data_offsets missing or of the wrong JSON type (shape: array of integers,
  //                 data_offsets: array of two integers); __metadata__ not a map of strings
  //   kCorrupt      duplicate tensor name, negative dimension, begin > end, two tensors' byte
  //                 ranges overlap, end - begin != elements * dtype size
  //   kUnsupported  unknown dtype
  //   kOutOfRange   shape product (or its byte count) overflows int64, an offset is negative or
  //                 past the data section
  // Gaps between tensors are allowed (the format's own writer leaves none).
  static StatusOr<std::unique_ptr<SafetensorsFile>> Open(const std::string& path);
  // Same checks over bytes the caller owns; they must outlive the returned object.
  static StatusOr<std::unique_ptr<SafetensorsFile>> FromBuffer(std::span<const uint8_t> bytes);

  ~SafetensorsFile();
  SafetensorsFile(const SafetensorsFile&) = delete;
  SafetensorsFile& operator=(const SafetensorsFile&) = delete;

  // Sorted by name.
  const std::vector<TensorInfo>& tensors() const { return tensors_; }
  const std::map<std::string, std::string>& metadata() const { return metadata_; }
  // nullptr when absent.
  const TensorInfo* Find(std::string_view name) const;

  // Copies a tensor into float32 (F32, F16 and BF16 are accepted, kUnsupported otherwise).
  // `expected_shape`, when not empty, must match exactly: kShapeMismatch names the tensor and both
  // shapes otherwise. kNotFound when the tensor is missing.
  Status ReadFloat(std::string_view name, std::span<const int64_t> expected_shape,
                   std::vector<float>* out) const;
  // Reads a 0- to 3-D float tensor, or 4-D with a leading 1, as a C x H x W Tensor (missing
  // leading dims are 1). kShapeMismatch for other ranks, kOutOfRange for a dim above INT_MAX.
  StatusOr<Tensor> ReadTensor(std::string_view name) const;
  // Zero-copy view of an F32 tensor's values; valid while this file lives. kUnsupported for other
  // dtypes, kFailedPrecondition when its bytes are not 4-byte aligned in memory (files from
  // SafetensorsWriter and from the Python package always are).
  StatusOr<std::span<const float>> ViewFloat(std::string_view name) const;

 private:
  SafetensorsFile() = default;
  Status Parse(std::span<const uint8_t> bytes);

  std::vector<TensorInfo> tensors_;
  std::map<std::string, std::string> metadata_;
  std::unique_ptr<internal::MappedFile> mapping_;  // null for FromBuffer
};

// Collects tensors and writes them in one file: header keys sorted by name, header padded with
// spaces to a multiple of 8 bytes, data contiguous and ordered by dtype size (largest first),
// then name, so every tensor is aligned to its element size — the layout the Python package
// writes and requires.
class SafetensorsWriter {
 public:
  // Copies `bytes`. kInvalidArgument when the name is empty, "__metadata__" or already added, a
  // dim is negative, or the size is not product(shape) * DTypeSize(dtype); kOutOfRange when the
  // product overflows.
  Status Add(std::string name, DType dtype, std::vector<int64_t> shape,
             std::span<const uint8_t> bytes);
  // Stores float values as `dtype` (kF32, or kF16 / kBF16 rounded to nearest even);
  // kInvalidArgument for other dtypes, plus the errors of Add.
  Status AddFloat(std::string name, std::vector<int64_t> shape, std::span<const float> values,
                  DType dtype = DType::kF32);
  void SetMetadata(std::string key, std::string value);
  Status Write(const std::string& path) const;  // atomically (fadelink/core/file_io.h); kIoError
  std::vector<uint8_t> Serialize() const;

 private:
  struct Entry {
    DType dtype;
    std::vector<int64_t> shape;
    std::vector<uint8_t> bytes;
  };
  std::map<std::string, Entry> entries_;
  std::map<std::string, std::string> metadata_;
};

}  // namespace fadelink::core
