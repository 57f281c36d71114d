// Replays fuzz corpora through a libFuzzer harness without libFuzzer (a gcc build, as ctest
// runs it; tests/fuzz/CMakeLists.txt): every file of every folder on the command line, in name
// order, each named on stderr first. A harness aborts on a broken invariant; this main fails
// when a folder is missing or empty.
#include <algorithm>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <vector>

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size);

int main(int argc, char** argv) {
  namespace fs = std::filesystem;
  int files = 0;
  for (int i = 1; i < argc; ++i) {
    std::error_code ec;
    std::vector<fs::path> paths;
    for (const auto& e : fs::directory_iterator(argv[i], ec))
      if (e.is_regular_file()) paths.push_back(e.path());
    if (ec || paths.empty()) {
      std::fprintf(stderr, "no corpus files in %s\n", argv[i]);
      return 1;
    }
    std::sort(paths.begin(), paths.end());
    for (const fs::path& p : paths) {
      std::fprintf(stderr, "%s\n", p.c_str());  // the last one named is the one that aborted
      std::ifstream in(p, std::ios::binary);
      const std::vector<char> bytes((std::istreambuf_iterator<char>(in)), {});
      LLVMFuzzerTestOneInput(reinterpret_cast<const uint8_t*>(bytes.data()), bytes.size());
      ++files;
    }
  }
  std::printf("replayed %d corpus files\n", files);
  return 0;
}
