// Internal to fadelink::core: read-only file mappings and shape arithmetic shared by the
// safetensors and npy readers/writers (their writes go through fadelink/core/file_io.h).
#pragma once

#include <cstddef>
#include <cstdint>
#include <memory>
#include <span>
#include <string>

#include "fadelink/core/status.h"

namespace fadelink::core::internal {

// A read-only, private memory mapping of a whole file. An empty file maps to an empty span.
class MappedFile {
 public:
  // Errors: kNotFound (no such file), kIoError (open, stat, a directory, mmap).
  static StatusOr<std::unique_ptr<MappedFile>> Open(const std::string& path);
  ~MappedFile();
  MappedFile(const MappedFile&) = delete;
  MappedFile& operator=(const MappedFile&) = delete;

  std::span<const uint8_t> bytes() const { return {data_, size_}; }

 private:
  MappedFile() = default;
  const uint8_t* data_ = nullptr;
  size_t size_ = 0;
};

// Product of non-negative dims (1 for an empty shape); false when it overflows int64.
bool ShapeElements(std::span<const int64_t> shape, int64_t* elements);
// "2, 3, 4": the dims joined for messages and headers.
std::string JoinDims(std::span<const int64_t> shape);
// "[2, 3, 4]" for messages.
inline std::string ShapeString(std::span<const int64_t> shape) {
  std::string s = "[";  // appended, not `+`: GCC 12's false -Wrestrict (PR 105651) once inlined
  return s.append(JoinDims(shape)).append("]");
}

// "<what> '<path>': <strerror(err)>" with `code`.
Status ErrnoStatus(const std::string& what, const std::string& path, int err,
                   StatusCode code = StatusCode::kIoError);

}  // namespace fadelink::core::internal
