// Reader and writer for the safetensors format (8-byte little-endian header length, a JSON
// header mapping names to {dtype, shape, data_offsets}, then raw little-endian data).
// The reader memory-maps the file and hands out zero-copy views; every header defect is
// returned as a Status naming the tensor. Thread safety: a SafetensorsFile is immutable after
// Open and may be read from several threads.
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

enum class DType { kF32, kF16, kBF16, kI8, kU8, kI32, kI64, kBool };

std::string_view DTypeName(DType dtype);  // "F32", "F16", ... as in the format
size_t DTypeSize(DType dtype);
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
  // Maps `path` and validates the whole header before returning. Errors: kIoError (open/map),
  // kTruncated, kParseError (JSON), kUnsupported (dtype), kOutOfRange (offsets past the data,
  // shape product overflow), kCorrupt (overlapping offsets, byte count != shape * dtype size).
  static StatusOr<std::unique_ptr<SafetensorsFile>> Open(const std::string& path);
  // Same checks over bytes the caller owns; they must outlive the returned object.
  static StatusOr<std::unique_ptr<SafetensorsFile>> FromBuffer(std::span<const uint8_t> bytes);

  ~SafetensorsFile();
  SafetensorsFile(const SafetensorsFile&) = delete;
  SafetensorsFile& operator=(const SafetensorsFile&) = delete;

  const std::vector<TensorInfo>& tensors() const { return tensors_; }
  const std::map<std::string, std::string>& metadata() const { return metadata_; }
  // nullptr when absent.
  const TensorInfo* Find(std::string_view name) const;

  // Copies a tensor into float32 (F32, F16 and BF16 are accepted). `expected_shape`, when not
  // empty, must match exactly: kShapeMismatch names the tensor and both shapes otherwise.
  // kNotFound when the tensor is missing.
  Status ReadFloat(std::string_view name, std::span<const int64_t> expected_shape,
                   std::vector<float>* out) const;
  // Reads a 1-, 2- or 3-D float tensor as a C x H x W Tensor (missing leading dims are 1).
  StatusOr<Tensor> ReadTensor(std::string_view name) const;

 private:
  SafetensorsFile() = default;
  std::vector<TensorInfo> tensors_;
  std::map<std::string, std::string> metadata_;
  void* mapping_ = nullptr;
  size_t mapping_size_ = 0;
};

// Collects tensors and writes them in one file, names sorted, data 8-byte aligned.
class SafetensorsWriter {
 public:
  // Copies `bytes`; its size must equal product(shape) * DTypeSize(dtype).
  Status Add(std::string name, DType dtype, std::vector<int64_t> shape,
             std::span<const uint8_t> bytes);
  Status AddFloat(std::string name, std::vector<int64_t> shape, std::span<const float> values);
  void SetMetadata(std::string key, std::string value);
  Status Write(const std::string& path) const;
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
