// libFuzzer harness for the YAML reader and the OPV2V frame fields on it (scripts/fuzz.sh with
// FUZZ_TARGET=yaml; tests/fuzz/corpus/yaml is replayed by ctest). A parsed tree must be sound and
// an accepted frame must hold finite poses.
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <string_view>

#include "fadelink/agents/dataset/opv2v.h"
#include "fadelink/agents/dataset/yaml_lite.h"

namespace {

void Check(const fadelink::agents::YamlNode& n, int depth) {
  if (depth > 200 || n.line() < 0) std::abort();
  for (const auto& item : n.items()) Check(item, depth + 1);
  for (const auto& [key, value] : n.entries()) Check(value, depth + 1);
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace fadelink::agents;
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  auto root = ParseYaml(text, "fuzz.yaml");
  if (!root.ok()) return 0;
  Check(*root, 0);
  Opv2vFrameYaml frame;
  if (!ParseOpv2vFrame(*root, "fuzz.yaml", &frame).ok()) return 0;
  for (double v : frame.lidar_pose)
    if (!std::isfinite(v)) std::abort();
  for (const Opv2vVehicle& v : frame.vehicles)
    for (double e : v.extent)
      if (!(e > 0) || !std::isfinite(e)) std::abort();
  return 0;
}
