#include "fadelink/transport/qos.h"

#include <cstdlib>
#include <filesystem>

namespace fadelink::transport {

StatusOr<BevProfile> BevProfileFromName(std::string_view name) {
  if (name == "sensor") return BevProfile::kSensor;
  if (name == "reliable") return BevProfile::kReliable;
  return Status(StatusCode::kInvalidArgument,
                "QoS profile '" + std::string(name) + "': expected sensor or reliable");
}

const char* BevProfileName(BevProfile profile) {
  switch (profile) {
    case BevProfile::kReliable:
      return "reliable";
    case BevProfile::kSensor:
      break;
  }
  return "sensor";
}

std::string DefaultQosFile() {
  if (const char* env = std::getenv("FADELINK_QOS_FILE"); env != nullptr && *env != '\0') {
    return env;
  }
  if (std::filesystem::exists(FADELINK_QOS_INSTALL_PATH)) return FADELINK_QOS_INSTALL_PATH;
  return FADELINK_QOS_SOURCE_PATH;
}

}  // namespace fadelink::transport
