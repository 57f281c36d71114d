// The BEV QoS profile names: parsed once at the edge into the enum, printed back the same.
#include "fadelink/transport/qos.h"

#include <catch2/catch.hpp>
#include <string>

using fadelink::StatusCode;
using fadelink::transport::BevProfile;
using fadelink::transport::BevProfileFromName;
using fadelink::transport::BevProfileName;

TEST_CASE("QoS profile names parse to the enum and back", "[transport]") {
  for (BevProfile p : {BevProfile::kSensor, BevProfile::kReliable}) {
    const auto parsed = BevProfileFromName(BevProfileName(p));
    REQUIRE(parsed.ok());
    CHECK(*parsed == p);
  }
  CHECK(std::string(BevProfileName(BevProfile::kSensor)) == "sensor");
  CHECK(std::string(BevProfileName(BevProfile::kReliable)) == "reliable");
}

TEST_CASE("a bad QoS profile name is refused with a message naming it and the choices",
          "[transport]") {
  for (const char* bad : {"", "Reliable", "best_effort", "sensor "}) {
    INFO(bad);
    const auto parsed = BevProfileFromName(bad);
    REQUIRE_FALSE(parsed.ok());
    CHECK(parsed.status().code() == StatusCode::kInvalidArgument);
    const std::string& message = parsed.status().message();
    // (Not "'" + std::string(bad): GCC 12 warns falsely on it, PR 105651.)
    const std::string quoted = std::string(1, '\'').append(bad).append(1, '\'');
    CHECK(message.find(quoted) != std::string::npos);
    CHECK(message.find("sensor or reliable") != std::string::npos);
  }
}
