// Between the participant's header and the generated SparseBev: every field survives the
// round trip, what the transport relies on is checked on the way in, raw samples go out
// verbatim and undeserialisable ones are counted.
#include "idl_conversion.h"

#include <atomic>
#include <catch2/catch.hpp>
#include <cmath>
#include <limits>
#include <vector>

using fadelink::StatusCode;
using fadelink::transport::BevHeader;
using fadelink::transport::kMaxPayloadBytes;
namespace ti = fadelink::transport::internal;

TEST_CASE("IDL time: nanoseconds split into sec / nanosec and back, negatives too", "[transport]") {
  for (int64_t ns : {int64_t{0}, int64_t{1}, int64_t{1'700'000'000'123'456'789}, int64_t{-1},
                     int64_t{-1'000'000'001}}) {
    const auto t = ti::FromNs(ns);
    CHECK(t.nanosec() < 1'000'000'000u);
    CHECK(ti::ToNs(t) == ns);
  }
  CHECK(ti::FromNs(-1).sec() == -1);
  CHECK(ti::FromNs(-1).nanosec() == 999'999'999u);
}

TEST_CASE("IDL header: every field round-trips", "[transport]") {
  BevHeader h;
  h.stamp_ns = 1'700'000'000'000'000'123;
  h.frame_id = "agent_3/bev";
  h.sender = 3;
  h.sequence = 77;
  h.sent_ns = 1'700'000'000'000'500'000;
  h.pose = {1.5, -2.5, 0.25, 0.01, -0.02, 3.0};
  h.codec = {2, 256, 16, 1, 3, 1234};
  fadelink::msg::SparseBev m;
  ti::ToIdl(h, &m);
  CHECK(m.grid().width() == h.grid.width());
  CHECK(m.grid().height() == h.grid.height());
  BevHeader back;
  REQUIRE(ti::FromIdl(m, &back).ok());
  CHECK(back.stamp_ns == h.stamp_ns);
  CHECK(back.frame_id == h.frame_id);
  CHECK(back.sender == h.sender);
  CHECK(back.sequence == h.sequence);
  CHECK(back.sent_ns == h.sent_ns);
  CHECK(back.pose.x == h.pose.x);
  CHECK(back.pose.yaw == h.pose.yaw);
  CHECK(back.grid.x_min == h.grid.x_min);
  CHECK(back.grid.voxel_size == h.grid.voxel_size);
  CHECK(back.grid.downsample == h.grid.downsample);
  CHECK(back.codec.channels == 256);
  CHECK(back.codec.compressed_channels == 16);
  CHECK(back.codec.k == 1234);
}

TEST_CASE("IDL header: what the transport relies on is refused with its code", "[transport]") {
  BevHeader h;
  BevHeader out;
  fadelink::msg::SparseBev m;
  ti::ToIdl(h, &m);
  REQUIRE(ti::FromIdl(m, &out).ok());
  SECTION("payload over the bound") {
    m.payload().resize(kMaxPayloadBytes + 1);
    CHECK(ti::FromIdl(m, &out).code() == StatusCode::kOutOfRange);
  }
  SECTION("frame id over 256 characters") {
    m.header().frame_id(std::string(257, 'f'));
    CHECK(ti::FromIdl(m, &out).code() == StatusCode::kCorrupt);
  }
  SECTION("nanoseconds out of range") {
    m.header().stamp().nanosec(1'000'000'000u);
    CHECK(ti::FromIdl(m, &out).code() == StatusCode::kCorrupt);
  }
  SECTION("a pose that is not finite") {
    m.pose().yaw(std::numeric_limits<double>::quiet_NaN());
    CHECK(ti::FromIdl(m, &out).code() == StatusCode::kCorrupt);
  }
}

TEST_CASE("BEV type: raw samples go out verbatim, undeserialisable ones are counted",
          "[transport]") {
  std::atomic<uint64_t> failures{0};
  ti::BevType type(&failures);
  const std::vector<uint8_t> raw = {0x00, 0x01, 0x00, 0x00, 0xFF, 0xFF, 0xFF, 0x7F};
  ti::BevSample sample;
  sample.raw = raw;
  sample.use_raw = true;
  eprosima::fastrtps::rtps::SerializedPayload_t payload(1024);
  REQUIRE(type.serialize(&sample, &payload));
  REQUIRE(payload.length == raw.size());
  CHECK(std::vector<uint8_t>(payload.data, payload.data + payload.length) == raw);
  CHECK(type.getSerializedSizeProvider(&sample)() == raw.size());
  ti::BevSample in;
  CHECK_FALSE(type.deserialize(&payload, &in));  // a length far past the end
  CHECK(failures.load() == 1);
  // A real message goes through the generated code and comes back.
  ti::BevSample real;
  real.msg.sender(9);
  real.msg.payload({1, 2, 3});
  eprosima::fastrtps::rtps::SerializedPayload_t cdr(1024);
  REQUIRE(type.serialize(&real, &cdr));
  CHECK(cdr.length == ti::SampleBytes(real.msg));
  REQUIRE(type.deserialize(&cdr, &in));
  CHECK(in.msg.sender() == 9);
  CHECK(in.msg.payload() == std::vector<uint8_t>{1, 2, 3});
  CHECK(failures.load() == 1);
}
