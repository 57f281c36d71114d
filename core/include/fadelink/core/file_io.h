// Files as every FadeLink writer and tool handles them: a whole-file read that fails with a
// Status naming the path (a directory, a missing or unreadable file), and writes that appear
// complete or not at all. A write goes to "<path>.partial" in the same folder and is renamed over
// `path` only once every byte is out; on any failure, or when the writer is dropped unfinished,
// the partial file is removed, so a reader never finds a truncated file and a failed command
// leaves nothing behind. PNGs (agents/render), .npy and safetensors (core), messages, reports and
// exports all write through here.
#pragma once

#include <cstdint>
#include <cstdio>
#include <memory>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "fadelink/core/status.h"

namespace fadelink::core {

// Errors: kNotFound (no such file), kIoError (not a regular file, e.g. a directory; no
// permission; a failed read), each naming the path.
StatusOr<std::vector<uint8_t>> ReadFileBytes(const std::string& path);

// One file being written. Not thread-safe.
class AtomicFile {
 public:
  // Creates "<path>.partial". kIoError naming it (a missing folder, no permission).
  static StatusOr<std::unique_ptr<AtomicFile>> Create(const std::string& path);
  // Unless committed: closes and removes the partial file.
  ~AtomicFile();
  AtomicFile(const AtomicFile&) = delete;
  AtomicFile& operator=(const AtomicFile&) = delete;

  // kIoError naming the file when the bytes do not all go out (a full disk, a file size limit).
  Status Write(std::span<const uint8_t> bytes);
  Status Write(std::string_view text);
  // The open stream, for writers that take a FILE* (libpng); its errors surface in Commit.
  std::FILE* stream() { return file_; }
  // Flushes and closes the file and renames it to path(). kIoError on a failed write, close or
  // rename, after which nothing is left; kFailedPrecondition when already committed.
  Status Commit();
  const std::string& path() const { return path_; }

 private:
  AtomicFile() = default;
  std::string path_, partial_;
  std::FILE* file_ = nullptr;
  int write_errno_ = 0;  // the first failed write's errno
};

// One AtomicFile: create, write `bytes`, commit.
Status WriteFileAtomic(const std::string& path, std::span<const uint8_t> bytes);
Status WriteFileAtomic(const std::string& path, std::string_view text);

}  // namespace fadelink::core
