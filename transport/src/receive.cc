// The receive path of a Participant: both topics' listeners (Fast DDS's receive thread), the
// sender accounting, the link model's verdict, and the delivery statistics (delivery thread).
#include <algorithm>
#include <cmath>
#include <fastdds/dds/subscriber/SampleInfo.hpp>

#include "participant_impl.h"

namespace fadelink::transport {

namespace dds = eprosima::fastdds::dds;
namespace rtps = eprosima::fastrtps::rtps;
using eprosima::fastrtps::types::ReturnCode_t;

void Participant::Impl::on_data_available(dds::DataReader* reader) {
  // The backlog when a take begins: what the soak watches for growth.
  const uint64_t unread = reader->get_unread_count();
  auto& peak = reader == status_reader ? status_unread_peak : bev_unread_peak;
  uint64_t seen = peak.load(std::memory_order_relaxed);
  while (unread > seen && !peak.compare_exchange_weak(seen, unread, std::memory_order_relaxed)) {
  }
  if (reader == status_reader) return OnStatus();
  dds::SampleInfo info;
  for (int guard = 0; guard < 4096; ++guard) {
    // No clear() before the take: Fast CDR resizes the payload to the sample's length, and a
    // cleared 8.65 MB vector would be zero-filled before the copy (~1 ms in the measured path).
    const ReturnCode_t rc = bev_reader->take_next_sample(&rx_sample, &info);
    if (rc != ReturnCode_t::RETCODE_OK) break;
    if (!info.valid_data) continue;
    const rtps::GuidPrefix_t& writer = info.sample_identity.writer_guid().guidPrefix;
    if (writer == own_prefix) continue;
    OnBev(rx_sample.msg, writer);
  }
}

bool Participant::Impl::CountTrackedLocked(const internal::NeighbourTable::Tracked& tracked) {
  if (tracked.evicted) {
    stats.links.erase(*tracked.evicted);
    ++stats.senders_evicted;
  }
  if (tracked.entry == nullptr) {
    ++stats.senders_refused;
    return false;
  }
  return true;
}

bool Participant::Impl::IdentityOkLocked(uint32_t sender, const rtps::GuidPrefix_t& writer) {
  if (!identity || identity->Matches(sender, writer.value)) return true;
  ++stats.identity_mismatch;
  return false;
}

void Participant::Impl::OnBev(fadelink::msg::SparseBev& m, const rtps::GuidPrefix_t& writer) {
  if (identity) {
    std::lock_guard<std::mutex> lock(mu);
    if (!IdentityOkLocked(m.sender(), writer)) return;
  }
  const int64_t now = clock->NowNs();
  BevHeader header;
  Status st = internal::FromIdl(m, &header);
  std::span<const uint8_t> payload(m.payload().data(), m.payload().size());
  if (st.ok() && config.validator) st = config.validator(header, payload);
  if (!st.ok()) {
    std::lock_guard<std::mutex> lock(mu);
    ++stats.malformed_rejected;
    return;
  }
  const AirCost cost = SampleAirCost(config.link, wire, internal::SampleBytes(m));
  internal::Pending p;
  {
    std::lock_guard<std::mutex> lock(mu);
    if (!AdmitLocked(header, now, cost, &p)) return;
  }
  p.dds_arrival_ns = now;
  p.header = std::move(header);
  // Always hand over to the delivery thread (delivery_queue.h); the payload is swapped with a
  // recycled buffer.
  delivery.Push(std::move(p), &m.payload());
}

bool Participant::Impl::AdmitLocked(const BevHeader& header, int64_t now, const AirCost& cost,
                                    internal::Pending* p) {
  // Before the neighbour table sees its pose: a sample that does not fit its sender's stream
  // changes nothing.
  if (auto it = stats.links.find(header.sender); it != stats.links.end()) {
    LinkStats& ls = it->second;
    if (ls.any && header.sequence > ls.highest_sequence &&
        header.sequence - ls.highest_sequence > kMaxSequenceJump &&
        now - ls.last_in_stream_ns <= kStreamSilenceNs) {
      ++ls.sequence_jumps;
      return false;
    }
  }
  if (!CountTrackedLocked(neighbours.OnSample(header.sender, now, header.pose))) return false;
  LinkStats& ls = stats.links[header.sender];
  ls.sender = header.sender;
  ls.last_in_stream_ns = now;
  const double distance = GroundDistance(pose, header.pose);
  const bool in_range = neighbours.InRange(distance);
  ++ls.received;
  ls.on_air_bytes += cost.on_air_bytes;
  ls.transport_latency.Add(now - header.sent_ns);
  if (!ls.any) {
    ls.any = true;
    ls.first_stamp_ns = header.stamp_ns;
    ls.highest_sequence = header.sequence;
  } else if (header.sequence > ls.highest_sequence) {
    ls.lost += header.sequence - ls.highest_sequence - 1;
    ls.highest_sequence = header.sequence;
  } else {
    ++ls.reordered;
  }
  ls.last_stamp_ns = header.stamp_ns;
  if (in_range && accountant->Add(header.sequence, cost.on_air_bytes)) ++stats.budget_violations;
  LinkVerdict verdict;
  if (config.apply_link_model) {
    verdict = link->Receive(header.sender, config.agent_id, header.sequence, header.sent_ns,
                            distance, cost);
  } else {
    verdict.in_range = true;
    verdict.delivered = true;
    verdict.arrival_ns = now;
    verdict.cost = cost;
    verdict.success_probability = 1.0;
  }
  if (!verdict.delivered) {
    ++ls.link_dropped;
    if (verdict.collided) ++ls.link_collided;
    return false;
  }
  p->due_ns = std::max(now, verdict.arrival_ns);
  p->distance_m = distance;
  p->verdict = verdict;
  return true;
}

void Participant::Impl::Deliver(const internal::Pending& p) {
  const std::span<const uint8_t> payload(p.payload);
  const int64_t delivered = clock->NowNs();
  if (config.on_message) {
    ReceivedBev r{p.header, payload, p.dds_arrival_ns, delivered, p.distance_m, p.verdict};
    config.on_message(r);
  }
  const int64_t done = clock->NowNs();
  const int64_t latency = done - p.header.stamp_ns;
  std::lock_guard<std::mutex> lock(mu);
  LinkStats& ls = stats.links[p.header.sender];
  ++ls.delivered;
  ls.payload_bytes += payload.size();
  ls.latency.Add(latency);
  switch (ClassifyLatency(latency, config.budget.frame_rate_hz)) {
    case Lateness::kLate:
      ++ls.late;
      break;
    case Lateness::kTooLate:
      ++ls.too_late;
      break;
    case Lateness::kOnTime:
      break;
  }
}

void Participant::Impl::OnStatus() {
  fadelink::msg::AgentStatus s;
  dds::SampleInfo info;
  while (status_reader->take_next_sample(&s, &info) == ReturnCode_t::RETCODE_OK) {
    if (!info.valid_data || info.sample_identity.writer_guid().guidPrefix == own_prefix) continue;
    bool finite = std::isfinite(s.pose().x()) && std::isfinite(s.pose().y());
    std::lock_guard<std::mutex> lock(mu);
    if (!IdentityOkLocked(s.sender(), info.sample_identity.writer_guid().guidPrefix)) continue;
    if (!finite || s.sender() == config.agent_id) {
      ++stats.malformed_rejected;
      continue;
    }
    const int64_t now = clock->NowNs();
    const auto heard = static_cast<uint32_t>(s.neighbours_heard().size());
    if (!CountTrackedLocked(
            neighbours.OnStatus(s.sender(), now, internal::FromIdl(s.pose()), heard))) {
      continue;
    }
    ++stats.status_received;
  }
}

void Participant::Impl::on_subscription_matched(dds::DataReader*,
                                                const dds::SubscriptionMatchedStatus& s) {
  CountMatch(s.last_publication_handle, s.current_count_change, &bev_writers_matched);
}

void Participant::Impl::on_publication_matched(dds::DataWriter*,
                                               const dds::PublicationMatchedStatus& s) {
  CountMatch(s.last_subscription_handle, s.current_count_change, &bev_readers_matched);
}

void Participant::Impl::CountMatch(const eprosima::fastrtps::rtps::InstanceHandle_t& handle,
                                   int32_t change,
                                   std::set<eprosima::fastrtps::rtps::GuidPrefix_t>* matched) {
  rtps::GUID_t guid;
  rtps::iHandle2GUID(guid, handle);
  std::lock_guard<std::mutex> lock(mu);
  if (guid.guidPrefix == own_prefix) return;
  if (change > 0)
    matched->insert(guid.guidPrefix);
  else
    matched->erase(guid.guidPrefix);
  if (matched == &bev_readers_matched)
    wire.info_dst_bytes = bev_readers_matched.size() == 1 ? WireModel{}.info_dst_bytes : 0;
}

}  // namespace fadelink::transport
