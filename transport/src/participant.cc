// A Participant: config checks, DDS setup, publishing, and the public queries. The QoS is in
// dds_qos.cc, the IDL in idl_conversion.cc, the receive path in receive.cc, the neighbours,
// the delivery queue and the status thread in files of their own.
#include "fadelink/transport/participant.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <thread>

#include "fadelink/transport/internal/dds_qos.h"
#include "participant_impl.h"

namespace fadelink::transport {

namespace dds = eprosima::fastdds::dds;
using eprosima::fastrtps::types::ReturnCode_t;

double GroundDistance(const Pose& a, const Pose& b) { return std::hypot(a.x - b.x, a.y - b.y); }

namespace {

std::string FrameIdOf(const ParticipantConfig& config) {
  return config.frame_id.empty() ? "agent_" + std::to_string(config.agent_id) + "/bev"
                                 : config.frame_id;
}

// The flow controller caps datagrams (and so fragments) at its bytes per period.
WireModel WireFor(const ParticipantConfig& config) {
  WireModel wire;
  if (config.flow_controller) {
    const auto per_period = static_cast<uint32_t>(internal::FlowBytesPerPeriod(config));
    wire.max_message_bytes = std::min(wire.max_message_bytes, per_period);
  }
  if (config.security.enabled) {
    wire.fragment_reserve_bytes += SecurityOverhead::kFragmentReserveBytes;
    wire.security_bytes = SecurityOverhead::kBytesPerDatagram;
  }
  return wire;
}

Status ValidateConfig(const ParticipantConfig& config) {
  const auto invalid = [](const std::string& what) {
    return Status(StatusCode::kInvalidArgument, "participant config: " + what);
  };
  if (!(config.budget.frame_rate_hz > 0) || !(config.link.rate_bps > 0) ||
      !(config.link.range_m >= 0)) {
    return invalid("frame rate, link rate and range must be positive");
  }
  if (config.bev_profile != BevProfile::kSensor && config.bev_profile != BevProfile::kReliable) {
    return invalid("bev_profile " + std::to_string(static_cast<int>(config.bev_profile)) +
                   " is not sensor or reliable");
  }
  if (config.domain_id < 0 || config.domain_id > 232) return invalid("domain id outside 0..232");
  if (config.flow_period_ms <= 0) return invalid("flow_period_ms must be positive");
  for (const auto& list : {config.network.interfaces, config.network.peers}) {
    for (const std::string& a : list) {
      if (!internal::IsIpv4(a)) return invalid("'" + a + "' is not an IPv4 address");
    }
  }
  if (config.network.interfaces.empty()) return invalid("no network interface given");
  if (config.flow_controller &&
      internal::FlowBytesPerPeriod(config) <= WireModel{}.fragment_reserve_bytes + 64) {
    return invalid("flow controller period too short for its rate");
  }
  return OkStatus();
}

}  // namespace

AirCost MessageAirCost(const ParticipantConfig& config, uint64_t payload_bytes) {
  return SampleAirCost(config.link, WireFor(config),
                       internal::FixedSampleBytes(FrameIdOf(config)) + payload_bytes);
}

uint64_t StatusReserveBytes(const ParticipantConfig& config) {
  if (config.budget.status_reserve_bytes != 0) return config.budget.status_reserve_bytes;
  // The largest status message bounds what each agent reserves for it per frame.
  const uint64_t status_bytes = internal::MaxStatusSampleBytes(FrameIdOf(config));
  return SampleAirCost(config.link, WireFor(config), status_bytes).on_air_bytes;
}

Participant::Impl::Impl(const ParticipantConfig& c)
    : config(c),
      clock(c.clock != nullptr ? c.clock : SystemClock::Instance()),
      wire(WireFor(c)),
      neighbours(c.neighbour_timeout_ns,
                 c.apply_link_model ? std::optional<double>(c.link.range_m) : std::nullopt),
      delivery(clock, [this](const internal::Pending& p) { Deliver(p); }) {
  config.frame_id = FrameIdOf(c);
  config.budget.status_reserve_bytes = StatusReserveBytes(config);
  fixed_sample_bytes = internal::FixedSampleBytes(config.frame_id);
  link = std::make_unique<LinkModel>(config.link, clock);
  const uint64_t capacity = FrameCapacityBytes(config.link, config.budget);
  accountant = std::make_unique<BudgetAccountant>(capacity);
  stats.agent = config.agent_id;
  stats.capacity_bytes = capacity;
  if (config.security.enabled && config.security.sender_subject)
    identity.emplace(config.security.sender_subject);
}

Status Participant::Impl::Init() {
  FADELINK_RETURN_IF_ERROR(internal::LoadQosProfiles(config));
  dds::DomainParticipantQos pqos;
  FADELINK_RETURN_IF_ERROR(internal::BuildParticipantQos(config, &pqos, guard));
  FADELINK_RETURN_IF_ERROR(ApplySecurity(config.security, pqos));
  if (Status st = entities.Create(config.domain_id, pqos,
                                  "FadeLink agent " + std::to_string(config.agent_id));
      !st.ok()) {
    return config.security.enabled
               ? Status(st.code(), st.message() +
                                       " (DDS-Security refused this agent's "
                                       "certificate, permissions or governance)")
               : st;
  }
  own_prefix = entities.participant()->guid().guidPrefix;
  bev_topic = entities.MakeTopic(bev_type, kBevTopic);
  status_topic = entities.MakeTopic(status_type, kStatusTopic);
  if (!bev_topic || !status_topic) {
    return Status(StatusCode::kUnavailable,
                  "Fast DDS could not register the FadeLink types or create their topics");
  }
  dds::DataWriterQos wqos, swqos;
  dds::DataReaderQos rqos, srqos;
  FADELINK_RETURN_IF_ERROR(entities.ProfileQos(BevProfileName(config.bev_profile), &wqos, &rqos));
  FADELINK_RETURN_IF_ERROR(entities.ProfileQos("status", &swqos, &srqos));
  internal::ApplyFlowController(config, &wqos);
  bev_history_limits = internal::HistoryLimits(wqos, rqos);
  status_history_limits = internal::HistoryLimits(swqos, srqos);
  const dds::StatusMask mask = dds::StatusMask::data_available()
                               << dds::StatusMask::subscription_matched()
                               << dds::StatusMask::publication_matched();
  bev_writer = entities.MakeWriter(bev_topic, wqos, this, mask);
  if (config.subscribe_bev) bev_reader = entities.MakeReader(bev_topic, rqos, this, mask);
  status_writer = entities.MakeWriter(status_topic, swqos);
  status_reader = entities.MakeReader(status_topic, srqos, this, dds::StatusMask::data_available());
  if (!bev_writer || (config.subscribe_bev && !bev_reader) || !status_writer || !status_reader) {
    return Status(StatusCode::kUnavailable, "Fast DDS could not create the data writers/readers");
  }
  delivery.Start();
  status_loop.Start(config.status_rate_hz, [this] { PublishStatus(); });
  return OkStatus();
}

bool Participant::Impl::Flush(int64_t timeout_ns) {
  if (entities.participant() == nullptr || bev_writer == nullptr) return true;
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::nanoseconds(timeout_ns);
  if (config.bev_profile == BevProfile::kReliable) {
    eprosima::fastrtps::Duration_t d(static_cast<double>(timeout_ns) * 1e-9);
    return bev_writer->wait_for_acknowledgments(d) == ReturnCode_t::RETCODE_OK;
  }
  int64_t flush_until = 0;
  {
    std::lock_guard<std::mutex> lock(mu);
    if (config.flow_controller && stats.sent > 0) flush_until = last_send_end_ns + 20'000'000;
  }
  // The controller drains in real time whatever the participant's clock says.
  const int64_t wait_ns = flush_until - clock->NowNs();
  if (wait_ns <= 0) return true;
  const auto until = std::chrono::steady_clock::now() + std::chrono::nanoseconds(wait_ns);
  std::this_thread::sleep_until(std::min(until, deadline));
  return until <= deadline;
}

void Participant::Impl::Shutdown() {
  Flush(3'000'000'000);
  delivery.Stop();
  status_loop.Stop();
  entities.Destroy();
}

// Without the link model there is no radio range: every agent heard shares the channel (and
// counts for the budget and for the neighbours a receiver waits for).
uint64_t Participant::Impl::ShareLocked() const {
  size_t in_range = 0;
  std::vector<uint32_t> counts;
  for (const NeighbourInfo& n : neighbours.Heard(clock->NowNs(), pose)) {
    if (!n.in_range) continue;
    ++in_range;
    counts.push_back(n.heard_count);
  }
  return ShareBytes(config.link, config.budget, in_range, counts);
}

void Participant::Impl::PublishStatus() {
  fadelink::msg::AgentStatus s;
  {
    std::lock_guard<std::mutex> lock(mu);
    const int64_t stamp = clock->NowNs();
    std::vector<uint32_t> heard = neighbours.HeardInRange(clock->NowNs(), pose);
    s = internal::MakeStatus(stamp, config.frame_id, config.agent_id, status_sequence++, pose,
                             config.budget.frame_rate_hz, std::move(heard));
  }
  if (status_writer->write(&s)) {
    std::lock_guard<std::mutex> lock(mu);
    ++stats.status_sent;
  }
}

StatusOr<std::unique_ptr<Participant>> Participant::Create(const ParticipantConfig& config) {
  FADELINK_RETURN_IF_ERROR(ValidateConfig(config));
  auto impl = std::make_unique<Impl>(config);
  FADELINK_RETURN_IF_ERROR(impl->Init());
  return std::unique_ptr<Participant>(new Participant(std::move(impl)));
}

Participant::Participant(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
Participant::~Participant() = default;

Status Participant::Publish(BevHeader header, std::span<const uint8_t> payload) {
  Impl& d = *impl_;
  if (payload.size() > kMaxPayloadBytes) {
    return Status(StatusCode::kInvalidArgument,
                  "Publish: payload of " + std::to_string(payload.size()) +
                      " B exceeds the bound " + std::to_string(kMaxPayloadBytes));
  }
  std::lock_guard<std::mutex> tx(d.tx_mu);
  header.sender = d.config.agent_id;
  if (header.frame_id.empty()) header.frame_id = d.config.frame_id;
  {
    std::lock_guard<std::mutex> lock(d.mu);
    header.pose = d.pose;
  }
  internal::BevSample& s = d.tx_sample;
  s.use_raw = false;
  s.msg.payload().assign(payload.begin(), payload.end());
  header.sent_ns = d.clock->NowNs();
  internal::ToIdl(header, &s.msg);
  AirCost cost;
  {
    std::lock_guard<std::mutex> lock(d.mu);
    cost = SampleAirCost(d.config.link, d.wire, internal::SampleBytes(s.msg));
    const uint64_t share = d.ShareLocked();
    if (d.config.enforce_share && cost.on_air_bytes > share) {
      ++d.stats.over_share_refused;
      return Status(StatusCode::kResourceExhausted,
                    "Publish: message costs " + std::to_string(cost.on_air_bytes) +
                        " on-air bytes, share is " + std::to_string(share) + " per frame");
    }
  }
  // Re-stamp right before the write so sent_ns excludes our own bookkeeping.
  header.sent_ns = d.clock->NowNs();
  s.msg.sent_ns(header.sent_ns);
  const ReturnCode_t rc = d.bev_writer->write(&s, dds::HANDLE_NIL);
  std::lock_guard<std::mutex> lock(d.mu);
  if (rc != ReturnCode_t::RETCODE_OK) {
    ++d.stats.publish_failures;
    return Status(
        rc == ReturnCode_t::RETCODE_TIMEOUT ? StatusCode::kTimeout : StatusCode::kUnavailable,
        "Publish: DataWriter::write returned " + std::to_string(rc()));
  }
  if (d.accountant->Add(header.sequence, cost.on_air_bytes)) ++d.stats.budget_violations;
  d.link->Transmit(header.sent_ns, cost);
  if (d.config.flow_controller) {
    const int64_t drain_ns = static_cast<int64_t>(static_cast<double>(cost.wire_bytes) * 8e9 /
                                                  internal::FlowLimitBps(d.config));
    d.last_send_end_ns = std::max(d.last_send_end_ns, header.sent_ns) + drain_ns;
  }
  AgentStats& st = d.stats;
  if (st.sent == 0) st.first_sent_ns = header.sent_ns;
  st.last_sent_ns = header.sent_ns;
  ++st.sent;
  st.sent_payload_bytes += payload.size();
  st.sent_on_air_bytes += cost.on_air_bytes;
  st.sent_wire_bytes += cost.wire_bytes;
  return OkStatus();
}

void Participant::SetPose(const Pose& pose) {
  std::lock_guard<std::mutex> lock(impl_->mu);
  impl_->pose = pose;
}

Pose Participant::pose() const {
  std::lock_guard<std::mutex> lock(impl_->mu);
  return impl_->pose;
}

uint64_t Participant::ShareOnAirBytes() const {
  std::lock_guard<std::mutex> lock(impl_->mu);
  return impl_->ShareLocked();
}

uint64_t Participant::CodecByteBudget() const {
  const uint64_t share = ShareOnAirBytes();
  return CodecBudgetForShare(impl_->config.link, impl_->Wire(), impl_->fixed_sample_bytes, share,
                             kMaxPayloadBytes);
}

AirCost Participant::CostOfPayload(uint64_t payload_bytes) const {
  return SampleAirCost(impl_->config.link, impl_->Wire(),
                       impl_->fixed_sample_bytes + payload_bytes);
}

std::vector<NeighbourInfo> Participant::Neighbours() const {
  const Impl& d = *impl_;
  std::lock_guard<std::mutex> lock(d.mu);
  return d.neighbours.Heard(d.clock->NowNs(), d.pose);
}

bool Participant::WaitForNeighbours(size_t count, int64_t timeout_ns) const {
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::nanoseconds(timeout_ns);
  while (std::chrono::steady_clock::now() < deadline) {
    size_t heard = 0;
    for (const auto& n : Neighbours()) heard += n.heard_count + 1 > 0 ? 1 : 0;
    size_t readers, writers;
    {
      std::lock_guard<std::mutex> lock(impl_->mu);
      readers = impl_->bev_readers_matched.size();
      writers = impl_->bev_writers_matched.size();
    }
    if (heard >= count && readers >= count && writers >= count) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  return false;
}

bool Participant::Flush(int64_t timeout_ns) { return impl_->Flush(timeout_ns); }

bool Participant::Drain(int64_t timeout_ns) const { return impl_->delivery.Drain(timeout_ns); }

AgentStats Participant::Stats() const {
  const Impl& d = *impl_;
  // DDS first, outside our locks (Fast DDS takes its own history locks).
  TopicHistoryStats bev = d.bev_history_limits, status = d.status_history_limits;
  if (d.bev_reader != nullptr) bev.reader_unread = d.bev_reader->get_unread_count();
  if (d.status_reader != nullptr) status.reader_unread = d.status_reader->get_unread_count();
  bev.reader_unread_peak = d.bev_unread_peak.load(std::memory_order_relaxed);
  status.reader_unread_peak = d.status_unread_peak.load(std::memory_order_relaxed);
  if (d.config.bev_profile == BevProfile::kReliable && d.bev_writer != nullptr) {
    bev.writer_acknowledged = d.bev_writer->wait_for_acknowledgments(
                                  eprosima::fastrtps::Duration_t(0, 0)) == ReturnCode_t::RETCODE_OK;
  }
  const internal::DeliveryQueue::Occupancy queued = d.delivery.occupancy();
  std::lock_guard<std::mutex> lock(d.mu);
  AgentStats s = d.stats;
  s.bev_history = bev;
  s.status_history = status;
  s.delivery_queue = queued.queued;
  s.delivery_queue_peak = queued.peak;
  s.malformed_rejected += d.deserialize_failures.load(std::memory_order_relaxed);
  s.rtps_sequence_jumps = d.guard->dropped();
  s.budget_violations = d.accountant->violation_count();
  s.peak_frame_on_air_bytes = d.accountant->PeakFrameBytes();
  s.share_bytes = d.ShareLocked();
  s.share_mbps = static_cast<double>(s.share_bytes) * 8.0 * d.config.budget.frame_rate_hz * 1e-6;
  if (s.sent > 1 && s.last_sent_ns > s.first_sent_ns) {
    // Rate over whole frame periods: n messages span (n - 1) periods plus the last one's.
    const double seconds = static_cast<double>(s.sent) / d.config.budget.frame_rate_hz;
    s.sent_on_air_mbps = static_cast<double>(s.sent_on_air_bytes) * 8.0 / seconds * 1e-6;
  }
  return s;
}

uint32_t Participant::agent_id() const { return impl_->config.agent_id; }
const ParticipantConfig& Participant::config() const { return impl_->config; }

}  // namespace fadelink::transport
