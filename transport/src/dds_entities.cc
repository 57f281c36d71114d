#include "fadelink/transport/internal/dds_entities.h"

#include <fastdds/dds/domain/DomainParticipantFactory.hpp>

namespace fadelink::transport::internal {

using eprosima::fastrtps::types::ReturnCode_t;

Status DdsEntities::Create(int domain, const fdds::DomainParticipantQos& qos,
                           const std::string& what) {
  participant_ = fdds::DomainParticipantFactory::get_instance()->create_participant(domain, qos);
  if (participant_ == nullptr) {
    return Status(StatusCode::kUnavailable, "Fast DDS could not create a participant for " + what +
                                                " on domain " + std::to_string(domain));
  }
  publisher_ = participant_->create_publisher(fdds::PUBLISHER_QOS_DEFAULT);
  subscriber_ = participant_->create_subscriber(fdds::SUBSCRIBER_QOS_DEFAULT);
  if (publisher_ == nullptr || subscriber_ == nullptr) {
    return Status(StatusCode::kUnavailable,
                  "Fast DDS could not create a publisher/subscriber for " + what);
  }
  return OkStatus();
}

fdds::Topic* DdsEntities::MakeTopic(fdds::TypeSupport& type, const std::string& name) {
  if (participant_ == nullptr) return nullptr;
  if (participant_->find_type(type.get_type_name()).empty() &&
      type.register_type(participant_) != ReturnCode_t::RETCODE_OK) {
    return nullptr;
  }
  return participant_->create_topic(name, type.get_type_name(), fdds::TOPIC_QOS_DEFAULT);
}

fdds::DataWriter* DdsEntities::MakeWriter(fdds::Topic* topic, const fdds::DataWriterQos& qos,
                                          fdds::DataWriterListener* listener,
                                          const fdds::StatusMask& mask) {
  if (publisher_ == nullptr || topic == nullptr) return nullptr;
  fdds::DataWriter* w = publisher_->create_datawriter(topic, qos, listener, mask);
  if (w != nullptr) writers_.push_back(w);
  return w;
}

fdds::DataReader* DdsEntities::MakeReader(fdds::Topic* topic, const fdds::DataReaderQos& qos,
                                          fdds::DataReaderListener* listener,
                                          const fdds::StatusMask& mask) {
  if (subscriber_ == nullptr || topic == nullptr) return nullptr;
  fdds::DataReader* r = subscriber_->create_datareader(topic, qos, listener, mask);
  if (r != nullptr) readers_.push_back(r);
  return r;
}

Status DdsEntities::ProfileQos(const std::string& profile, fdds::DataWriterQos* writer,
                               fdds::DataReaderQos* reader) const {
  const std::string wprof = "fadelink_" + profile + "_writer",
                    rprof = "fadelink_" + profile + "_reader";
  if (publisher_ == nullptr || subscriber_ == nullptr ||
      publisher_->get_datawriter_qos_from_profile(wprof, *writer) != ReturnCode_t::RETCODE_OK ||
      subscriber_->get_datareader_qos_from_profile(rprof, *reader) != ReturnCode_t::RETCODE_OK) {
    return Status(StatusCode::kNotFound,
                  "QoS profiles " + wprof + " / " + rprof + " are not loaded");
  }
  return OkStatus();
}

void DdsEntities::Destroy() {
  if (participant_ == nullptr) return;
  // No callback may reach a listener its owner is about to free.
  for (fdds::DataReader* r : readers_) r->set_listener(nullptr);
  for (fdds::DataWriter* w : writers_) w->set_listener(nullptr);
  participant_->delete_contained_entities();
  fdds::DomainParticipantFactory::get_instance()->delete_participant(participant_);
  participant_ = nullptr;
  publisher_ = nullptr;
  subscriber_ = nullptr;
  writers_.clear();
  readers_.clear();
}

}  // namespace fadelink::transport::internal
