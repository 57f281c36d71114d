// The QoS profiles a participant's BEV topic can use, as an enum: the names users type
// ("sensor", "reliable") are parsed once, at the command line or config edge, and the
// transport compares enums. The profiles themselves are XML (transport/fadelink_qos.xml).
#pragma once

#include <string>
#include <string_view>

#include "fadelink/core/status.h"

namespace fadelink::transport {

// The writer/reader profile pair fadelink_<name>_writer / _reader of the QoS file.
enum class BevProfile {
  kSensor,    // "sensor": best effort, keep last (what sparse maps at 10 Hz use)
  kReliable,  // "reliable": reliable, keep all (what dense maps need)
};

// "sensor" -> kSensor, "reliable" -> kReliable; kInvalidArgument naming the bad name and the
// accepted ones for anything else (case-sensitive, as in the XML).
[[nodiscard]] StatusOr<BevProfile> BevProfileFromName(std::string_view name);
// The user-facing and XML name: "sensor" or "reliable".
const char* BevProfileName(BevProfile profile);

// The QoS XML: $FADELINK_QOS_FILE, else the installed file, else the source tree's.
std::string DefaultQosFile();

}  // namespace fadelink::transport
