#include "fadelink/core/file_io.h"

#include <sys/resource.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <catch2/catch.hpp>
#include <csignal>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

#include "fadelink/core/npy.h"
#include "fadelink/core/safetensors.h"

namespace fadelink::core {
namespace {

namespace fs = std::filesystem;
using Catch::Matchers::Contains;

fs::path TempDir(const std::string& name) {
  const fs::path dir =
      fs::temp_directory_path() / ("fadelink_file_io_" + name + "_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir;
}

std::string Slurp(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), {});
}

// Files in `dir`, so a test sees any .partial left behind.
std::vector<std::string> Listing(const fs::path& dir) {
  std::vector<std::string> names;
  for (const auto& e : fs::directory_iterator(dir)) names.push_back(e.path().filename().string());
  std::sort(names.begin(), names.end());
  return names;
}

// Caps the size of files this process writes (writes beyond it fail with EFBIG instead of
// raising SIGXFSZ): a disk that fills up half-way through a write.
class FileSizeLimit {
 public:
  explicit FileSizeLimit(rlim_t bytes) {
    REQUIRE(::getrlimit(RLIMIT_FSIZE, &saved_) == 0);
    old_handler_ = std::signal(SIGXFSZ, SIG_IGN);
    rlimit r = saved_;
    r.rlim_cur = bytes;
    REQUIRE(::setrlimit(RLIMIT_FSIZE, &r) == 0);
  }
  ~FileSizeLimit() {
    ::setrlimit(RLIMIT_FSIZE, &saved_);
    std::signal(SIGXFSZ, old_handler_);
  }

 private:
  rlimit saved_{};
  void (*old_handler_)(int) = nullptr;
};

TEST_CASE("an atomic file appears only when committed, whole", "[core]") {
  const fs::path dir = TempDir("commit");
  const std::string path = (dir / "out.bin").string();
  REQUIRE(WriteFileAtomic(path, std::string_view("old")).ok());
  {
    auto file = AtomicFile::Create(path);
    REQUIRE(file.ok());
    REQUIRE((*file)->Write(std::string_view("new bytes")).ok());
    CHECK(Slurp(path) == "old");  // the reader still sees the complete old file
    CHECK(Listing(dir) == std::vector<std::string>{"out.bin", "out.bin.partial"});
  }  // dropped unfinished: the partial file goes, the old one stays
  CHECK(Listing(dir) == std::vector<std::string>{"out.bin"});
  CHECK(Slurp(path) == "old");
  auto file = AtomicFile::Create(path);
  REQUIRE(file.ok());
  REQUIRE((*file)->Write(std::string_view("new bytes")).ok());
  REQUIRE((*file)->Commit().ok());
  CHECK(Slurp(path) == "new bytes");
  CHECK(Listing(dir) == std::vector<std::string>{"out.bin"});
  CHECK((*file)->Commit().code() == StatusCode::kFailedPrecondition);
  fs::remove_all(dir);
}

TEST_CASE("a write that fails half-way leaves no file, partial or whole", "[core]") {
  const fs::path dir = TempDir("fail");
  const std::vector<uint8_t> big(1 << 20, 0x5a);
  {
    const FileSizeLimit limit(64 * 1024);
    const Status s = WriteFileAtomic((dir / "big.bin").string(), big);
    CHECK(s.code() == StatusCode::kIoError);
    CHECK_THAT(s.message(), Contains("big.bin") && Contains("File too large"));
    // The same through the writers built on it: .npy (whole and streamed) and safetensors.
    CHECK(WriteNpy((dir / "a.npy").string(), {512, 512}, reinterpret_cast<const float*>(big.data()))
              .code() == StatusCode::kIoError);
    auto stream = NpyStreamWriter::Create((dir / "s.npy").string(), NpyDtype::kUint8, {1 << 20});
    REQUIRE(stream.ok());
    const Status appended = (*stream)->Append(std::span<const uint8_t>(big));
    const Status finished = appended.ok() ? (*stream)->Finish() : appended;
    CHECK(finished.code() == StatusCode::kIoError);
    stream->reset();
    SafetensorsWriter st;
    REQUIRE(
        st.AddFloat("x", {512, 512},
                    std::span<const float>(reinterpret_cast<const float*>(big.data()), 512 * 512))
            .ok());
    CHECK(st.Write((dir / "w.safetensors").string()).code() == StatusCode::kIoError);
  }
  CHECK(Listing(dir).empty());
  fs::remove_all(dir);
}

TEST_CASE("an atomic file in a missing folder fails naming it and creates nothing", "[core]") {
  const fs::path dir = TempDir("missing");
  const std::string path = (dir / "no" / "such" / "m.npy").string();
  const Status s = WriteFileAtomic(path, std::string_view("x"));
  CHECK(s.code() == StatusCode::kIoError);
  CHECK_THAT(s.message(), Contains(path + ".partial") && Contains("No such file or directory"));
  CHECK(Listing(dir).empty());
  fs::remove_all(dir);
}

TEST_CASE("ReadFileBytes refuses what is not a readable regular file, naming it", "[core]") {
  const fs::path dir = TempDir("read");
  const std::string file = (dir / "m.bin").string();
  REQUIRE(WriteFileAtomic(file, std::string_view("abc")).ok());
  auto bytes = ReadFileBytes(file);
  REQUIRE(bytes.ok());
  CHECK(std::string(bytes->begin(), bytes->end()) == "abc");
  auto missing = ReadFileBytes((dir / "none").string());
  CHECK(missing.status().code() == StatusCode::kNotFound);
  CHECK_THAT(missing.status().message(), Contains("none"));
  auto directory = ReadFileBytes(dir.string());
  CHECK(directory.status().code() == StatusCode::kIoError);
  CHECK_THAT(directory.status().message(), Contains("is not a regular file"));
  // A FIFO with no writer: refused at once, not waited on.
  const std::string fifo = (dir / "fifo").string();
  REQUIRE(::mkfifo(fifo.c_str(), 0600) == 0);
  CHECK(ReadFileBytes(fifo).status().code() == StatusCode::kIoError);
  if (::geteuid() != 0) {  // root reads anything
    REQUIRE(::chmod(file.c_str(), 0) == 0);
    CHECK(ReadFileBytes(file).status().code() == StatusCode::kIoError);
  }
  fs::remove_all(dir);
}

}  // namespace
}  // namespace fadelink::core
