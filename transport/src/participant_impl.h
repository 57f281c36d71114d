// Internal to the transport layer: a Participant's state and the Fast DDS listener it is.
// participant.cc sets it up and serves the public methods, receive.cc is the receive path
// (both topics' listeners, link model, statistics, delivery), testing/raw_publisher.cc the
// fault-injection writes.
//
// Locks: `mu` guards the state below it; `tx_mu` serialises writes of the reused outgoing
// sample and is taken before `mu`; the delivery queue has its own lock and never calls back
// with it held.
#pragma once

#include <atomic>
#include <cstdint>
#include <fastdds/dds/publisher/DataWriterListener.hpp>
#include <fastdds/dds/subscriber/DataReaderListener.hpp>
#include <memory>
#include <mutex>
#include <optional>
#include <set>
#include <span>

#include "fadelink/transport/internal/dds_entities.h"
#include "fadelink/transport/internal/delivery_queue.h"
#include "fadelink/transport/internal/neighbour_table.h"
#include "fadelink/transport/internal/sender_identity.h"
#include "fadelink/transport/internal/sequence_guard.h"
#include "fadelink/transport/participant.h"
#include "idl_conversion.h"
#include "status_loop.h"

namespace fadelink::transport {

struct Participant::Impl : public eprosima::fastdds::dds::DataReaderListener,
                           public eprosima::fastdds::dds::DataWriterListener {
  // REQUIRES: a config Participant::Create accepted.
  explicit Impl(const ParticipantConfig& config);
  ~Impl() override { Shutdown(); }

  ParticipantConfig config;  // frame_id and budget.status_reserve_bytes filled in
  const Clock* clock;
  uint64_t fixed_sample_bytes = 0;  // CDR bytes around the payload for this frame id
  std::atomic<uint64_t> deserialize_failures{0};
  eprosima::fastdds::dds::TypeSupport bev_type{new internal::BevType(&deserialize_failures)};
  eprosima::fastdds::dds::TypeSupport status_type{new fadelink::msg::AgentStatusPubSubType()};

  // Every received datagram passes it before RTPS (forged far-ahead sequence numbers).
  std::shared_ptr<internal::SequenceGuard> guard = std::make_shared<internal::SequenceGuard>();
  internal::DdsEntities entities;
  eprosima::fastdds::dds::Topic* bev_topic = nullptr;
  eprosima::fastdds::dds::Topic* status_topic = nullptr;
  eprosima::fastdds::dds::DataWriter* bev_writer = nullptr;
  eprosima::fastdds::dds::DataWriter* status_writer = nullptr;
  eprosima::fastdds::dds::DataReader* bev_reader = nullptr;
  eprosima::fastdds::dds::DataReader* status_reader = nullptr;
  eprosima::fastrtps::rtps::GuidPrefix_t own_prefix;

  mutable std::mutex mu;  // state below
  std::unique_ptr<LinkModel> link;
  std::unique_ptr<BudgetAccountant> accountant;
  AgentStats stats;
  Pose pose;
  internal::NeighbourTable neighbours;
  // With DDS-Security and SecurityConfig::sender_subject: who may send as which id.
  std::optional<internal::SenderIdentity> identity;
  std::set<eprosima::fastrtps::rtps::GuidPrefix_t> bev_readers_matched, bev_writers_matched;
  // How the BEV samples go into datagrams (budget.h). Fast DDS 2.9 adds INFO_DST only when one
  // remote participant reads: with several the writer's destination prefix is unknown
  // (RTPSMessageGroup::add_info_dst_in_buffer) and one datagram without it goes to each reader's
  // locator (tests/transport/capture_check.sh). So info_dst_bytes follows bev_readers_matched.
  WireModel wire;
  uint32_t status_sequence = 0;
  int64_t last_send_end_ns = 0;  // when the flow controller will have sent the last sample

  // History bounds from the QoS (Stats reports them next to the measured occupancy).
  TopicHistoryStats bev_history_limits, status_history_limits;
  std::atomic<uint64_t> bev_unread_peak{0}, status_unread_peak{0};

  std::mutex tx_mu;  // serialises writes (the outgoing sample is reused)
  internal::BevSample tx_sample;
  internal::BevSample rx_sample;  // listener thread only

  internal::DeliveryQueue delivery;
  internal::StatusLoop status_loop;

  WireModel Wire() const {
    std::lock_guard<std::mutex> lock(mu);
    return wire;
  }

  // ---- participant.cc ----
  // Creates the DDS entities and starts the delivery and status threads.
  Status Init();
  // Waits until what was written has left: acknowledged by every reader (reliable) or, for
  // best effort behind a flow controller, for the time the controller needs (Fast DDS has no
  // flush for best-effort writers).
  bool Flush(int64_t timeout_ns);
  // Flushes for up to 3 s, stops the threads, deletes the DDS entities. Idempotent.
  void Shutdown();
  // This agent's on-air share per frame now. REQUIRES: mu held.
  uint64_t ShareLocked() const;
  void PublishStatus();

  // ---- receive.cc ----
  void on_data_available(eprosima::fastdds::dds::DataReader* reader) override;
  void on_subscription_matched(eprosima::fastdds::dds::DataReader*,
                               const eprosima::fastdds::dds::SubscriptionMatchedStatus& s) override;
  void on_publication_matched(eprosima::fastdds::dds::DataWriter*,
                              const eprosima::fastdds::dds::PublicationMatchedStatus& s) override;
  // A remote endpoint (re)matched or lost on the BEV topic; our own are not counted.
  void CountMatch(const eprosima::fastrtps::rtps::InstanceHandle_t& handle, int32_t change,
                  std::set<eprosima::fastrtps::rtps::GuidPrefix_t>* matched);
  // `writer`: the sample's writer GUID prefix (what the identity check looks at).
  void OnBev(fadelink::msg::SparseBev& m, const eprosima::fastrtps::rtps::GuidPrefix_t& writer);
  void OnStatus();
  // False (and counted in identity_mismatch) when `writer` may not send as `sender`; true
  // without an identity binding. REQUIRES: mu held.
  bool IdentityOkLocked(uint32_t sender, const eprosima::fastrtps::rtps::GuidPrefix_t& writer);
  // Counts the sender, the budget and the link model's verdict for an accepted sample; false
  // when it is not delivered (sender refused or dropped by the link), else fills `p`.
  // REQUIRES: mu held.
  bool AdmitLocked(const BevHeader& header, int64_t now, const AirCost& cost, internal::Pending* p);
  // Counts what the neighbour table did; false when the sender was refused. REQUIRES: mu held.
  bool CountTrackedLocked(const internal::NeighbourTable::Tracked& tracked);
  // On the delivery thread: the callback, then the delivery statistics.
  void Deliver(const internal::Pending& p);

  // ---- testing/raw_publisher.cc ----
  Status WriteRaw(std::span<const uint8_t> cdr);
};

}  // namespace fadelink::transport
