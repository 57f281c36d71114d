// Internal to the transport layer, the benchmark and the tests (not a stable API; includes
// Fast DDS headers): the Fast DDS entity setup that Participant, the benchmark's
// BareDdsEndpoint (bench/src) and the security tests' peers share — one DomainParticipant with
// one publisher and one subscriber, topics, writers and readers — and the teardown order Fast
// DDS needs (listeners detached first, then every contained entity, then the participant).
#pragma once

#include <fastdds/dds/domain/DomainParticipant.hpp>
#include <fastdds/dds/domain/qos/DomainParticipantQos.hpp>
#include <fastdds/dds/publisher/DataWriter.hpp>
#include <fastdds/dds/publisher/Publisher.hpp>
#include <fastdds/dds/subscriber/DataReader.hpp>
#include <fastdds/dds/subscriber/Subscriber.hpp>
#include <fastdds/dds/topic/Topic.hpp>
#include <fastdds/dds/topic/TypeSupport.hpp>
#include <string>
#include <vector>

#include "fadelink/core/status.h"

namespace fadelink::transport::internal {

namespace fdds = eprosima::fastdds::dds;

// Owns the entities it created. Not thread-safe; Destroy() (or the destructor) must not race
// with Fast DDS callbacks into listeners the caller is about to free: it detaches them first.
class DdsEntities {
 public:
  DdsEntities() = default;
  ~DdsEntities() { Destroy(); }
  DdsEntities(const DdsEntities&) = delete;
  DdsEntities& operator=(const DdsEntities&) = delete;

  // Creates the participant on `domain` with `qos`, and its publisher and subscriber.
  // kUnavailable naming `what` (e.g. "FadeLink agent 3") when Fast DDS refuses.
  [[nodiscard]] Status Create(int domain, const fdds::DomainParticipantQos& qos,
                              const std::string& what);
  // Registers `type` (once per participant) and creates the topic; null when Fast DDS refuses.
  fdds::Topic* MakeTopic(fdds::TypeSupport& type, const std::string& name);
  // Null when Fast DDS refuses (e.g. permissions).
  fdds::DataWriter* MakeWriter(fdds::Topic* topic, const fdds::DataWriterQos& qos,
                               fdds::DataWriterListener* listener = nullptr,
                               const fdds::StatusMask& mask = fdds::StatusMask::all());
  fdds::DataReader* MakeReader(fdds::Topic* topic, const fdds::DataReaderQos& qos,
                               fdds::DataReaderListener* listener = nullptr,
                               const fdds::StatusMask& mask = fdds::StatusMask::all());
  // The writer / reader QoS of the XML profiles fadelink_<profile>_writer / _reader (loaded
  // by the transport, see DefaultQosFile). kNotFound naming the missing profile.
  [[nodiscard]] Status ProfileQos(const std::string& profile, fdds::DataWriterQos* writer,
                                  fdds::DataReaderQos* reader) const;
  // Detaches every listener, deletes the contained entities and the participant. Idempotent.
  void Destroy();

  fdds::DomainParticipant* participant() const { return participant_; }
  fdds::Publisher* publisher() const { return publisher_; }
  fdds::Subscriber* subscriber() const { return subscriber_; }

 private:
  fdds::DomainParticipant* participant_ = nullptr;
  fdds::Publisher* publisher_ = nullptr;
  fdds::Subscriber* subscriber_ = nullptr;
  std::vector<fdds::DataWriter*> writers_;
  std::vector<fdds::DataReader*> readers_;
};

}  // namespace fadelink::transport::internal
