#include "fadelink/transport/internal/dds_qos.h"

#include <fastdds/rtps/transport/UDPv4TransportDescriptor.h>
#include <fastdds/rtps/transport/shared_mem/SharedMemTransportDescriptor.h>
#include <fastrtps/utils/IPLocator.h>

#include <algorithm>
#include <fastdds/dds/domain/DomainParticipantFactory.hpp>
#include <fastdds/rtps/flowcontrol/FlowControllerDescriptor.hpp>
#include <filesystem>
#include <memory>
#include <mutex>

#include "fadelink/transport/internal/sequence_guard.h"
#include "fadelink/transport/qos.h"

namespace fadelink::transport::internal {

namespace dds = eprosima::fastdds::dds;
namespace rtps = eprosima::fastrtps::rtps;
using eprosima::fastrtps::types::ReturnCode_t;

namespace {

rtps::Locator_t UdpLocator(const std::string& address) {
  rtps::Locator_t loc;
  loc.kind = LOCATOR_KIND_UDPv4;
  rtps::IPLocator::setIPv4(loc, address);
  loc.port = 0;  // Fast DDS fills the well-known ports of the domain
  return loc;
}

std::once_flag g_xml_once;
ReturnCode_t g_xml_result = ReturnCode_t::RETCODE_ERROR;
std::string g_xml_path;

uint64_t HistoryBound(const dds::HistoryQosPolicy& history,
                      const dds::ResourceLimitsQosPolicy& limits) {
  if (history.kind == dds::KEEP_LAST_HISTORY_QOS) {
    return static_cast<uint64_t>(std::max(0, history.depth));
  }
  return limits.max_samples > 0 ? static_cast<uint64_t>(limits.max_samples) : 0;  // 0: unlimited
}

// UDP whitelist and locators from the config's interfaces, unicast initial peers, no multicast.
void SetUdp(const NetworkConfig& network, dds::DomainParticipantQos* pqos,
            eprosima::fastdds::rtps::UDPv4TransportDescriptor* udp) {
  udp->sendBufferSize = network.socket_buffer_bytes;
  udp->receiveBufferSize = network.socket_buffer_bytes;
  udp->maxInitialPeersRange = network.max_initial_peers_range;
  auto& builtin = pqos->wire_protocol().builtin;
  builtin.metatrafficUnicastLocatorList.clear();
  builtin.metatrafficMulticastLocatorList.clear();
  builtin.initialPeersList.clear();
  pqos->wire_protocol().default_unicast_locator_list.clear();
  pqos->wire_protocol().default_multicast_locator_list.clear();
  for (const std::string& a : network.interfaces) {
    udp->interfaceWhiteList.push_back(a);
    builtin.metatrafficUnicastLocatorList.push_back(UdpLocator(a));
    pqos->wire_protocol().default_unicast_locator_list.push_back(UdpLocator(a));
  }
  for (const std::string& p : network.peers) builtin.initialPeersList.push_back(UdpLocator(p));
}

}  // namespace

double FlowLimitBps(const ParticipantConfig& config) {
  return config.flow_limit_bps > 0 ? config.flow_limit_bps : config.link.rate_bps;
}

double FlowBytesPerPeriod(const ParticipantConfig& config) {
  return FlowLimitBps(config) / 8.0 * config.flow_period_ms / 1000.0;
}

Status LoadQosProfiles(const ParticipantConfig& config) {
  auto* factory = dds::DomainParticipantFactory::get_instance();
  const std::string qos_file = config.qos_file.empty() ? DefaultQosFile() : config.qos_file;
  if (!std::filesystem::exists(qos_file)) {
    return Status(StatusCode::kNotFound, "QoS profile file " + qos_file + " does not exist");
  }
  std::call_once(g_xml_once, [&] {
    g_xml_path = qos_file;
    g_xml_result = factory->load_XML_profiles_file(qos_file);
  });
  if (g_xml_result != ReturnCode_t::RETCODE_OK) {
    return Status(StatusCode::kParseError, "Fast DDS refused the QoS profiles in " + g_xml_path);
  }
  return OkStatus();
}

Status BuildParticipantQos(const ParticipantConfig& config, dds::DomainParticipantQos* pqos,
                           std::shared_ptr<SequenceGuard> guard) {
  auto* factory = dds::DomainParticipantFactory::get_instance();
  if (factory->get_participant_qos_from_profile("fadelink_participant", *pqos) !=
      ReturnCode_t::RETCODE_OK) {
    return Status(StatusCode::kNotFound, "profile fadelink_participant missing in " + g_xml_path);
  }
  pqos->name("fadelink_agent_" + std::to_string(config.agent_id));
  // Fast DDS fills these with the host name, user name and process id and announces them in
  // every participant announcement, secured or not, only when they are present
  // (DomainParticipantImpl.cpp, PDP.cpp in 2.9): an agent has no reason to tell the channel.
  auto& properties = pqos->properties().properties();
  properties.erase(std::remove_if(properties.begin(), properties.end(),
                                  [](const rtps::Property& p) {
                                    return p.name().rfind("fastdds.physical_data.", 0) == 0;
                                  }),
                   properties.end());
  pqos->transport().use_builtin_transports = false;
  auto udp = std::make_shared<eprosima::fastdds::rtps::UDPv4TransportDescriptor>();
  SetUdp(config.network, pqos, udp.get());
  if (config.network.shared_memory) {
    auto shm = std::make_shared<eprosima::fastdds::rtps::SharedMemTransportDescriptor>();
    shm->segment_size(config.network.shm_segment_bytes);
    pqos->transport().user_transports.push_back(shm);
    // SHM locators for user data next to the UDP ones.
    rtps::Locator_t shm_loc;
    shm_loc.kind = LOCATOR_KIND_SHM;
    pqos->wire_protocol().default_unicast_locator_list.push_back(shm_loc);
  }
  if (guard) {
    pqos->transport().user_transports.push_back(GuardedTransport(udp, std::move(guard)));
  } else {
    pqos->transport().user_transports.push_back(udp);
  }
  if (config.flow_controller) {
    auto fc = std::make_shared<eprosima::fastdds::rtps::FlowControllerDescriptor>();
    fc->name = kFlowControllerName;
    fc->scheduler = eprosima::fastdds::rtps::FlowControllerSchedulerPolicy::FIFO;
    fc->period_ms = static_cast<uint64_t>(config.flow_period_ms);
    fc->max_bytes_per_period =
        static_cast<int32_t>(static_cast<uint32_t>(FlowBytesPerPeriod(config)));
    pqos->flow_controllers().push_back(fc);
  }
  return OkStatus();
}

void ApplyFlowController(const ParticipantConfig& config, dds::DataWriterQos* writer) {
  if (!config.flow_controller) return;
  writer->publish_mode().kind = dds::ASYNCHRONOUS_PUBLISH_MODE;
  writer->publish_mode().flow_controller_name = kFlowControllerName;
}

TopicHistoryStats HistoryLimits(const dds::DataWriterQos& writer,
                                const dds::DataReaderQos& reader) {
  TopicHistoryStats h;
  h.writer_limit = HistoryBound(writer.history(), writer.resource_limits());
  h.reader_limit = HistoryBound(reader.history(), reader.resource_limits());
  return h;
}

bool IsIpv4(const std::string& address) {
  rtps::Locator_t loc;
  return rtps::IPLocator::setIPv4(loc, address);
}

}  // namespace fadelink::transport::internal
