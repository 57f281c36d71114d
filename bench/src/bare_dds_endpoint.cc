#include "bare_dds_endpoint.h"

#include <algorithm>
#include <atomic>
#include <fastdds/dds/publisher/DataWriterListener.hpp>
#include <fastdds/dds/subscriber/DataReaderListener.hpp>
#include <fastdds/dds/subscriber/SampleInfo.hpp>

#include "SparseBev.h"
#include "SparseBevPubSubTypes.h"
#include "fadelink/transport/clock.h"
#include "fadelink/transport/internal/dds_entities.h"
#include "fadelink/transport/internal/dds_qos.h"

namespace fadelink::bench {

namespace dds = eprosima::fastdds::dds;
namespace rtps = eprosima::fastrtps::rtps;
using eprosima::fastrtps::types::ReturnCode_t;
using transport::SystemClock;

struct BareDdsEndpoint::Impl : public dds::DataReaderListener, public dds::DataWriterListener {
  transport::ParticipantConfig config;
  OnSample on_sample;
  dds::TypeSupport type{new fadelink::msg::SparseBevPubSubType()};
  transport::internal::DdsEntities entities;
  dds::Topic* topic = nullptr;
  dds::DataWriter* writer = nullptr;
  dds::DataReader* reader = nullptr;
  rtps::GuidPrefix_t own_prefix;
  fadelink::msg::SparseBev tx, rx;
  std::atomic<int> readers{0}, writers{0};  // remote endpoints only

  ~Impl() override { entities.Destroy(); }

  void on_data_available(dds::DataReader* r) override {
    dds::SampleInfo info;
    while (r->take_next_sample(&rx, &info) == ReturnCode_t::RETCODE_OK) {
      const int64_t taken = SystemClock::Instance()->NowNs();
      if (!info.valid_data || info.sample_identity.writer_guid().guidPrefix == own_prefix) continue;
      if (on_sample) on_sample(rx.sequence_number(), rx.sent_ns(), taken, rx.payload());
    }
  }
  void on_subscription_matched(dds::DataReader*, const dds::SubscriptionMatchedStatus& s) override {
    rtps::GUID_t guid;
    rtps::iHandle2GUID(guid, s.last_publication_handle);
    if (guid.guidPrefix != own_prefix) writers += s.current_count_change;
  }
  void on_publication_matched(dds::DataWriter*, const dds::PublicationMatchedStatus& s) override {
    rtps::GUID_t guid;
    rtps::iHandle2GUID(guid, s.last_subscription_handle);
    if (guid.guidPrefix != own_prefix) readers += s.current_count_change;
  }
};

StatusOr<std::unique_ptr<BareDdsEndpoint>> BareDdsEndpoint::Create(
    const transport::ParticipantConfig& config, OnSample on_sample) {
  namespace ti = transport::internal;
  auto impl = std::make_unique<Impl>();
  impl->config = config;
  impl->on_sample = std::move(on_sample);
  FADELINK_RETURN_IF_ERROR(ti::LoadQosProfiles(impl->config));
  dds::DomainParticipantQos pqos;
  FADELINK_RETURN_IF_ERROR(ti::BuildParticipantQos(impl->config, &pqos));
  FADELINK_RETURN_IF_ERROR(impl->entities.Create(config.domain_id, pqos, "the bare DDS baseline"));
  impl->own_prefix = impl->entities.participant()->guid().guidPrefix;
  impl->topic = impl->entities.MakeTopic(impl->type, "rt/fadelink/bare_baseline");
  if (!impl->topic) return Status(StatusCode::kUnavailable, "bare DDS: no topic");
  dds::DataWriterQos wqos;
  dds::DataReaderQos rqos;
  FADELINK_RETURN_IF_ERROR(
      impl->entities.ProfileQos(transport::BevProfileName(config.bev_profile), &wqos, &rqos));
  ti::ApplyFlowController(config, &wqos);  // the same second line as a Participant's BEV writer
  const dds::StatusMask mask = dds::StatusMask::data_available()
                               << dds::StatusMask::subscription_matched()
                               << dds::StatusMask::publication_matched();
  impl->writer = impl->entities.MakeWriter(impl->topic, wqos, impl.get(), mask);
  impl->reader = impl->entities.MakeReader(impl->topic, rqos, impl.get(), mask);
  if (!impl->writer || !impl->reader) {
    return Status(StatusCode::kUnavailable, "bare DDS: no writer/reader");
  }
  return std::unique_ptr<BareDdsEndpoint>(new BareDdsEndpoint(std::move(impl)));
}

BareDdsEndpoint::BareDdsEndpoint(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
BareDdsEndpoint::~BareDdsEndpoint() = default;

Status BareDdsEndpoint::Write(uint32_t sequence, std::span<const uint8_t> payload) {
  Impl& d = *impl_;
  d.tx.sequence_number(sequence);
  d.tx.sender(d.config.agent_id);
  d.tx.payload().assign(payload.begin(), payload.end());
  d.tx.sent_ns(SystemClock::Instance()->NowNs());
  const ReturnCode_t rc = d.writer->write(&d.tx, dds::HANDLE_NIL);
  if (rc != ReturnCode_t::RETCODE_OK) {
    return Status(StatusCode::kUnavailable, "bare DDS: write returned " + std::to_string(rc()));
  }
  return OkStatus();
}

size_t BareDdsEndpoint::MatchedReaders() const {
  return static_cast<size_t>(std::max(0, impl_->readers.load()));
}
size_t BareDdsEndpoint::MatchedWriters() const {
  return static_cast<size_t>(std::max(0, impl_->writers.load()));
}

bool BareDdsEndpoint::Flush(int64_t timeout_ns) {
  if (impl_->config.bev_profile != transport::BevProfile::kReliable) return true;
  eprosima::fastrtps::Duration_t d(static_cast<double>(timeout_ns) * 1e-9);
  return impl_->writer->wait_for_acknowledgments(d) == ReturnCode_t::RETCODE_OK;
}

}  // namespace fadelink::bench
