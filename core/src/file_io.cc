#include "file_io.h"

#include <fcntl.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstring>

namespace fadelink::core::internal {

Status ErrnoStatus(const std::string& what, const std::string& path, int err, StatusCode code) {
  return Status(code, what + " '" + path + "': " + std::strerror(err));
}

StatusOr<std::unique_ptr<MappedFile>> MappedFile::Open(const std::string& path) {
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) {
    const int err = errno;
    return ErrnoStatus("cannot open", path, err,
                       err == ENOENT ? StatusCode::kNotFound : StatusCode::kIoError);
  }
  struct stat st {};
  if (::fstat(fd, &st) != 0) {
    const int err = errno;
    ::close(fd);
    return ErrnoStatus("cannot stat", path, err);
  }
  if (!S_ISREG(st.st_mode)) {
    ::close(fd);
    return Status(StatusCode::kIoError, "'" + path + "' is not a regular file");
  }
  std::unique_ptr<MappedFile> file(new MappedFile());
  file->size_ = static_cast<size_t>(st.st_size);
  if (file->size_ > 0) {
    void* p = ::mmap(nullptr, file->size_, PROT_READ, MAP_PRIVATE, fd, 0);
    if (p == MAP_FAILED) {
      const int err = errno;
      ::close(fd);
      file->size_ = 0;
      return ErrnoStatus("cannot map", path, err);
    }
    file->data_ = static_cast<const uint8_t*>(p);
  }
  ::close(fd);  // the mapping keeps the file alive
  return file;
}

MappedFile::~MappedFile() {
  if (data_ != nullptr) ::munmap(const_cast<uint8_t*>(data_), size_);
}

bool ShapeElements(std::span<const int64_t> shape, int64_t* elements) {
  int64_t n = 1;
  for (int64_t d : shape) {
    FADELINK_CHECK(d >= 0, "ShapeElements needs non-negative dims");
    if (__builtin_mul_overflow(n, d, &n)) return false;
  }
  *elements = n;
  return true;
}

std::string JoinDims(std::span<const int64_t> shape) {
  std::string s;
  for (size_t i = 0; i < shape.size(); ++i) {
    if (i > 0) s += ", ";
    s += std::to_string(shape[i]);
  }
  return s;
}

Status WriteFileBytes(const std::string& path, std::span<const uint8_t> bytes) {
  std::FILE* f = std::fopen(path.c_str(), "wb");
  if (f == nullptr) return ErrnoStatus("cannot create", path, errno);
  const bool wrote = bytes.empty() || std::fwrite(bytes.data(), 1, bytes.size(), f) == bytes.size();
  const int write_err = errno;
  const bool closed = std::fclose(f) == 0;
  if (!wrote) return ErrnoStatus("cannot write", path, write_err);
  if (!closed) return ErrnoStatus("cannot close", path, errno);
  return OkStatus();
}

}  // namespace fadelink::core::internal
