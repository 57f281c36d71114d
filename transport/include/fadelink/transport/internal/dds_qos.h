// Internal to the transport layer and the benchmark's bare DDS baseline (not a stable API;
// includes Fast DDS headers): the QoS every FadeLink participant gets. The XML profiles,
// the participant's transports (UDP whitelist, unicast peers, no multicast, optional SHM) and
// the flow controller that caps its BEV writer (docs/transport.md).
#pragma once

#include <cstdint>
#include <fastdds/dds/domain/qos/DomainParticipantQos.hpp>
#include <fastdds/dds/publisher/qos/DataWriterQos.hpp>
#include <fastdds/dds/subscriber/qos/DataReaderQos.hpp>
#include <memory>
#include <string>

#include "fadelink/core/status.h"
#include "fadelink/transport/participant.h"
#include "fadelink/transport/stats.h"

namespace fadelink::transport::internal {

class SequenceGuard;

// Flow controller descriptors keep a const char* name: it must outlive the participant.
inline constexpr char kFlowControllerName[] = "fadelink_flow";

// The flow controller's rate: config.flow_limit_bps, else the link rate.
double FlowLimitBps(const ParticipantConfig& config);
// What the flow controller lets out per period (config.flow_period_ms) at FlowLimitBps.
// Unrounded: callers that configure Fast DDS truncate it to whole bytes.
double FlowBytesPerPeriod(const ParticipantConfig& config);

// Loads the QoS XML (config.qos_file, else DefaultQosFile()) into Fast DDS once per process:
// profiles are process-global there. kNotFound for a missing file, kParseError when Fast DDS
// refuses it (or refused the file loaded first).
[[nodiscard]] Status LoadQosProfiles(const ParticipantConfig& config);

// The participant QoS: the XML profile fadelink_participant plus the config's transports and
// (config.flow_controller) the flow controller; with `guard`, received UDP datagrams pass it
// first (sequence_guard.h). No fastdds.physical_data.* properties. REQUIRES: LoadQosProfiles
// succeeded.
[[nodiscard]] Status BuildParticipantQos(const ParticipantConfig& config,
                                         eprosima::fastdds::dds::DomainParticipantQos* qos,
                                         std::shared_ptr<SequenceGuard> guard = nullptr);

// The BEV writer's publish mode: ASYNCHRONOUS behind the flow controller when
// config.flow_controller, else unchanged (synchronous, from the profile).
void ApplyFlowController(const ParticipantConfig& config,
                         eprosima::fastdds::dds::DataWriterQos* writer);

// The history bounds of a writer/reader pair (0: unlimited), reported next to the measured
// occupancy in AgentStats.
TopicHistoryStats HistoryLimits(const eprosima::fastdds::dds::DataWriterQos& writer,
                                const eprosima::fastdds::dds::DataReaderQos& reader);

// True for a dotted IPv4 address as Fast DDS parses it.
bool IsIpv4(const std::string& address);

}  // namespace fadelink::transport::internal
