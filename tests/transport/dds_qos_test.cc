// The QoS helpers every participant's setup goes through: the one flow-limit rule, the BEV
// writer's publish mode, the history bounds reported in the statistics.
#include "fadelink/transport/internal/dds_qos.h"

#include <catch2/catch.hpp>
#include <string>

namespace dds = eprosima::fastdds::dds;
using fadelink::transport::ParticipantConfig;
namespace ti = fadelink::transport::internal;

TEST_CASE("flow limit: the configured rate, else the link rate, per controller period",
          "[transport]") {
  ParticipantConfig c;
  c.link.rate_bps = 28e6;
  c.flow_period_ms = 10;
  CHECK(ti::FlowLimitBps(c) == 28e6);
  CHECK(ti::FlowBytesPerPeriod(c) == Approx(35'000.0));  // 28 Mbit/s for 10 ms
  c.flow_limit_bps = 8e6;
  c.flow_period_ms = 5;
  CHECK(ti::FlowLimitBps(c) == 8e6);
  CHECK(ti::FlowBytesPerPeriod(c) == Approx(5'000.0));
}

TEST_CASE("the BEV writer publishes asynchronously behind the flow controller only when asked",
          "[transport]") {
  ParticipantConfig c;
  dds::DataWriterQos w;
  const auto kind = w.publish_mode().kind;
  c.flow_controller = false;
  ti::ApplyFlowController(c, &w);
  CHECK(w.publish_mode().kind == kind);
  c.flow_controller = true;
  ti::ApplyFlowController(c, &w);
  CHECK(w.publish_mode().kind == dds::ASYNCHRONOUS_PUBLISH_MODE);
  CHECK(std::string(w.publish_mode().flow_controller_name) == ti::kFlowControllerName);
}

TEST_CASE("history bounds: keep-last depth, keep-all max samples, 0 for unlimited", "[transport]") {
  dds::DataWriterQos w;
  dds::DataReaderQos r;
  w.history().kind = dds::KEEP_LAST_HISTORY_QOS;
  w.history().depth = 5;
  r.history().kind = dds::KEEP_ALL_HISTORY_QOS;
  r.resource_limits().max_samples = 100;
  auto h = ti::HistoryLimits(w, r);
  CHECK(h.writer_limit == 5);
  CHECK(h.reader_limit == 100);
  r.resource_limits().max_samples = -1;
  h = ti::HistoryLimits(w, r);
  CHECK(h.reader_limit == 0);
}

TEST_CASE("IPv4 addresses as the participant config takes them", "[transport]") {
  CHECK(ti::IsIpv4("127.0.0.1"));
  CHECK(ti::IsIpv4("10.77.0.2"));
  CHECK_FALSE(ti::IsIpv4("not an address"));
}

TEST_CASE("the participant QoS announces no host, user or process (fastdds.physical_data.*)",
          "[transport]") {
  ParticipantConfig c;
  REQUIRE(ti::LoadQosProfiles(c).ok());
  // Fast DDS's default QoS carries them (and fills them in at creation): the check can fail.
  const dds::DomainParticipantQos defaults;
  const auto physical = [](const dds::DomainParticipantQos& q) {
    int n = 0;
    for (const auto& p : q.properties().properties())
      n += p.name().rfind("fastdds.physical_data.", 0) == 0;
    return n;
  };
  CHECK(physical(defaults) == 3);
  dds::DomainParticipantQos q;
  REQUIRE(ti::BuildParticipantQos(c, &q).ok());
  CHECK(physical(q) == 0);
  CHECK(q.name().to_string() == "fadelink_agent_0");
}
