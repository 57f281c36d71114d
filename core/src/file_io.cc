#include "file_io.h"

#include <fcntl.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstring>

#include "fadelink/core/file_io.h"

namespace fadelink::core::internal {

Status ErrnoStatus(const std::string& what, const std::string& path, int err, StatusCode code) {
  return Status(code, what + " '" + path + "': " + std::strerror(err));
}

StatusOr<std::unique_ptr<MappedFile>> MappedFile::Open(const std::string& path) {
  // O_NONBLOCK: a FIFO is refused below instead of blocking the open for a writer.
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC | O_NONBLOCK);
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

}  // namespace fadelink::core::internal

namespace fadelink::core {

StatusOr<std::vector<uint8_t>> ReadFileBytes(const std::string& path) {
  FADELINK_ASSIGN_OR_RETURN(std::unique_ptr<internal::MappedFile> file,
                            internal::MappedFile::Open(path));
  return std::vector<uint8_t>(file->bytes().begin(), file->bytes().end());
}

StatusOr<std::unique_ptr<AtomicFile>> AtomicFile::Create(const std::string& path) {
  std::unique_ptr<AtomicFile> f(new AtomicFile());
  f->path_ = path;
  f->partial_ = path + ".partial";
  f->file_ = std::fopen(f->partial_.c_str(), "wb");
  if (f->file_ == nullptr) return internal::ErrnoStatus("cannot create", f->partial_, errno);
  return f;
}

AtomicFile::~AtomicFile() {
  if (file_ == nullptr) return;
  std::fclose(file_);
  std::remove(partial_.c_str());
}

Status AtomicFile::Write(std::span<const uint8_t> bytes) {
  if (file_ == nullptr)
    return Status(StatusCode::kFailedPrecondition, "'" + path_ + "' is already committed");
  if (bytes.empty() || std::fwrite(bytes.data(), 1, bytes.size(), file_) == bytes.size())
    return OkStatus();
  if (write_errno_ == 0) write_errno_ = errno != 0 ? errno : EIO;
  return internal::ErrnoStatus("cannot write", path_, write_errno_);
}

Status AtomicFile::Write(std::string_view text) {
  return Write(
      std::span<const uint8_t>(reinterpret_cast<const uint8_t*>(text.data()), text.size()));
}

Status AtomicFile::Commit() {
  if (file_ == nullptr)
    return Status(StatusCode::kFailedPrecondition, "'" + path_ + "' is already committed");
  int err = write_errno_;
  if (err == 0 && (std::fflush(file_) != 0 || std::ferror(file_))) err = errno != 0 ? errno : EIO;
  if (std::fclose(file_) != 0 && err == 0) err = errno;
  file_ = nullptr;
  if (err == 0 && std::rename(partial_.c_str(), path_.c_str()) != 0) err = errno;
  if (err == 0) return OkStatus();
  std::remove(partial_.c_str());
  return internal::ErrnoStatus("cannot write", path_, err);
}

Status WriteFileAtomic(const std::string& path, std::span<const uint8_t> bytes) {
  FADELINK_ASSIGN_OR_RETURN(std::unique_ptr<AtomicFile> file, AtomicFile::Create(path));
  FADELINK_RETURN_IF_ERROR(file->Write(bytes));
  return file->Commit();
}

Status WriteFileAtomic(const std::string& path, std::string_view text) {
  return WriteFileAtomic(
      path, std::span<const uint8_t>(reinterpret_cast<const uint8_t*>(text.data()), text.size()));
}

}  // namespace fadelink::core
