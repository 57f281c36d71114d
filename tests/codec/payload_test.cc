// Payload kinds: each format is told apart by its magic, and nothing else is mistaken for one.
#include "fadelink/codec/payload.h"

#include <catch2/catch.hpp>

#include "fadelink/codec/wire_format.h"

namespace fadelink::codec {
namespace {

TEST_CASE("payload kind is told by the magic", "[codec]") {
  using V = std::vector<uint8_t>;
  CHECK(PayloadKindOf(V{'F', 'L', 'N', 'K', 1}) == PayloadKind::kBev);
  CHECK(PayloadKindOf(V{'F', 'L', 'O', 'B'}) == PayloadKind::kObjectList);
  CHECK(PayloadKindOf(V{'F', 'L', 'P', 'C', 0, 0}) == PayloadKind::kPointCloud);
  CHECK(PayloadKindOf(V{'F', 'L', 'P'}) == PayloadKind::kUnknown);
  CHECK(PayloadKindOf(V{'F', 'L', 'X', 'C'}) == PayloadKind::kUnknown);
  CHECK(PayloadKindOf(V{}) == PayloadKind::kUnknown);
  CHECK(PayloadKindName(PayloadKind::kObjectList) == "objects");
  CHECK(PayloadKindName(PayloadKind::kPointCloud) == "points");
  // Transport policy markers never collide with a BEV policy.
  CHECK(kPolicyMarkerObjectList > static_cast<uint8_t>(Policy::kCbp));
  CHECK(kPolicyMarkerPointCloud > static_cast<uint8_t>(Policy::kCbp));
  CHECK(kPolicyMarkerObjectList != kPolicyMarkerPointCloud);
}

}  // namespace
}  // namespace fadelink::codec
