#include "fadelink/transport/participant.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <map>
#include <mutex>
#include <queue>
#include <set>
#include <thread>

#include <fastdds/dds/domain/DomainParticipant.hpp>
#include <fastdds/dds/domain/DomainParticipantFactory.hpp>
#include <fastdds/dds/publisher/DataWriter.hpp>
#include <fastdds/dds/publisher/DataWriterListener.hpp>
#include <fastdds/dds/publisher/Publisher.hpp>
#include <fastdds/dds/subscriber/DataReader.hpp>
#include <fastdds/dds/subscriber/DataReaderListener.hpp>
#include <fastdds/dds/subscriber/SampleInfo.hpp>
#include <fastdds/dds/subscriber/Subscriber.hpp>
#include <fastdds/dds/topic/TypeSupport.hpp>
#include <fastdds/rtps/flowcontrol/FlowControllerDescriptor.hpp>
#include <fastdds/rtps/transport/UDPv4TransportDescriptor.h>
#include <fastdds/rtps/transport/shared_mem/SharedMemTransportDescriptor.h>
#include <fastrtps/utils/IPLocator.h>

#include "SparseBev.h"
#include "SparseBevPubSubTypes.h"
#include "fadelink/transport/internal/dds_entities.h"

namespace fadelink::transport {

namespace dds = eprosima::fastdds::dds;
namespace rtps = eprosima::fastrtps::rtps;
using eprosima::fastrtps::types::ReturnCode_t;

double GroundDistance(const Pose& a, const Pose& b) { return std::hypot(a.x - b.x, a.y - b.y); }

std::string DefaultQosFile() {
  if (const char* env = std::getenv("FADELINK_QOS_FILE"); env != nullptr && *env != '\0') return env;
  if (std::filesystem::exists(FADELINK_QOS_INSTALL_PATH)) return FADELINK_QOS_INSTALL_PATH;
  return FADELINK_QOS_SOURCE_PATH;
}

namespace {

// Flow controller descriptors keep a const char* name: it must outlive the participant.
constexpr char kFlowControllerName[] = "fadelink_flow";

// What the BEV topic's writer and reader exchange: the generated message, or raw CDR bytes a
// test wants on the wire verbatim. Deserialisation failures are counted, not just dropped.
struct BevSample {
  fadelink::msg::SparseBev msg;
  std::span<const uint8_t> raw;
  bool use_raw = false;
};

class BevType final : public fadelink::msg::SparseBevPubSubType {
 public:
  explicit BevType(std::atomic<uint64_t>* failures) : failures_(failures) {}

  bool serialize(void* data, rtps::SerializedPayload_t* payload) override {
    auto* sample = static_cast<BevSample*>(data);
    if (!sample->use_raw) return SparseBevPubSubType::serialize(&sample->msg, payload);
    if (sample->raw.size() > payload->max_size) return false;
    std::memcpy(payload->data, sample->raw.data(), sample->raw.size());
    payload->length = static_cast<uint32_t>(sample->raw.size());
    payload->encapsulation = CDR_LE;
    return true;
  }

  bool deserialize(rtps::SerializedPayload_t* payload, void* data) override {
    bool ok = false;
    try {
      ok = SparseBevPubSubType::deserialize(payload, &static_cast<BevSample*>(data)->msg);
    } catch (...) {  // Fast CDR throws more than the one exception the generated code catches
      ok = false;
    }
    if (!ok) failures_->fetch_add(1, std::memory_order_relaxed);
    return ok;
  }

  std::function<uint32_t()> getSerializedSizeProvider(void* data) override {
    auto* sample = static_cast<BevSample*>(data);
    if (sample->use_raw) {
      const auto n = static_cast<uint32_t>(sample->raw.size());
      return [n] { return n; };
    }
    return SparseBevPubSubType::getSerializedSizeProvider(&sample->msg);
  }

  void* createData() override { return new BevSample(); }
  void deleteData(void* data) override { delete static_cast<BevSample*>(data); }

 private:
  std::atomic<uint64_t>* failures_;
};

int64_t ToNs(const fadelink::msg::Time& t) { return int64_t{t.sec()} * 1'000'000'000 + t.nanosec(); }
fadelink::msg::Time FromNs(int64_t ns) {
  fadelink::msg::Time t;
  int64_t sec = ns / 1'000'000'000, rem = ns % 1'000'000'000;
  if (rem < 0) rem += 1'000'000'000, --sec;
  t.sec(static_cast<int32_t>(sec));
  t.nanosec(static_cast<uint32_t>(rem));
  return t;
}

void ToIdl(const Pose& p, fadelink::msg::Pose3D* out) {
  out->x(p.x), out->y(p.y), out->z(p.z), out->roll(p.roll), out->pitch(p.pitch), out->yaw(p.yaw);
}
Pose FromIdl(const fadelink::msg::Pose3D& p) {
  return {p.x(), p.y(), p.z(), p.roll(), p.pitch(), p.yaw()};
}

void ToIdl(const BevHeader& h, fadelink::msg::SparseBev* m) {
  m->header().stamp(FromNs(h.stamp_ns));
  m->header().frame_id(h.frame_id);
  m->sender(h.sender);
  m->sequence_number(h.sequence);
  m->sent_ns(h.sent_ns);
  ToIdl(h.pose, &m->pose());
  auto& g = m->grid();
  g.x_min(h.grid.x_min), g.y_min(h.grid.y_min), g.z_min(h.grid.z_min);
  g.x_max(h.grid.x_max), g.y_max(h.grid.y_max), g.z_max(h.grid.z_max);
  g.voxel_size(h.grid.voxel_size);
  g.downsample(static_cast<uint16_t>(h.grid.downsample));
  const bool valid = h.grid.Validate().ok();
  g.height(static_cast<uint16_t>(valid ? h.grid.height() : 0));
  g.width(static_cast<uint16_t>(valid ? h.grid.width() : 0));
  auto& c = m->codec();
  c.format_version(h.codec.format_version), c.channels(h.codec.channels);
  c.compressed_channels(h.codec.compressed_channels), c.dtype(h.codec.dtype);
  c.policy(h.codec.policy), c.k(h.codec.k);
}

// Checks what the transport itself relies on; the codec's validator checks the payload.
Status FromIdl(const fadelink::msg::SparseBev& m, BevHeader* h) {
  if (m.payload().size() > kMaxPayloadBytes) {
    return Status(StatusCode::kOutOfRange, "SparseBev payload of " + std::to_string(m.payload().size()) +
                                               " B exceeds the bound " + std::to_string(kMaxPayloadBytes));
  }
  if (m.header().frame_id().size() > 256) {
    return Status(StatusCode::kCorrupt, "SparseBev frame_id longer than 256 characters");
  }
  if (m.header().stamp().nanosec() >= 1'000'000'000u) {
    return Status(StatusCode::kCorrupt, "SparseBev stamp nanosec >= 1e9");
  }
  const auto& p = m.pose();
  for (double v : {p.x(), p.y(), p.z(), p.roll(), p.pitch(), p.yaw()}) {
    if (!std::isfinite(v)) return Status(StatusCode::kCorrupt, "SparseBev pose is not finite");
  }
  h->stamp_ns = ToNs(m.header().stamp());
  h->frame_id = m.header().frame_id();
  h->sender = m.sender();
  h->sequence = m.sequence_number();
  h->sent_ns = m.sent_ns();
  h->pose = FromIdl(m.pose());
  const auto& g = m.grid();
  h->grid.x_min = g.x_min(), h->grid.y_min = g.y_min(), h->grid.z_min = g.z_min();
  h->grid.x_max = g.x_max(), h->grid.y_max = g.y_max(), h->grid.z_max = g.z_max();
  h->grid.voxel_size = g.voxel_size();
  h->grid.downsample = g.downsample();
  const auto& c = m.codec();
  h->codec = {c.format_version(), c.channels(), c.compressed_channels(), c.dtype(), c.policy(), c.k()};
  return OkStatus();
}

rtps::Locator_t UdpLocator(const std::string& address) {
  rtps::Locator_t loc;
  loc.kind = LOCATOR_KIND_UDPv4;
  rtps::IPLocator::setIPv4(loc, address);
  loc.port = 0;  // Fast DDS fills the well-known ports of the domain
  return loc;
}

bool IsIpv4(const std::string& s) {
  rtps::Locator_t loc;
  return rtps::IPLocator::setIPv4(loc, s);
}

std::once_flag g_xml_once;
ReturnCode_t g_xml_result = ReturnCode_t::RETCODE_ERROR;
std::string g_xml_path;

}  // namespace

// Profiles are process-global in Fast DDS: the file is loaded once.
static Status LoadQosProfiles(const ParticipantConfig& config) {
  auto* factory = dds::DomainParticipantFactory::get_instance();
  const std::string qos_file = config.qos_file.empty() ? DefaultQosFile() : config.qos_file;
  if (!std::filesystem::exists(qos_file)) {
    return Status(StatusCode::kNotFound, "QoS profile file " + qos_file + " does not exist");
  }
  // Profiles are process-global in Fast DDS: load the file once.
  std::call_once(g_xml_once, [&] {
    g_xml_path = qos_file;
    g_xml_result = factory->load_XML_profiles_file(qos_file);
  });
  if (g_xml_result != ReturnCode_t::RETCODE_OK) {
    return Status(StatusCode::kParseError, "Fast DDS refused the QoS profiles in " + g_xml_path);
  }

  return OkStatus();
}

// Participant QoS: the XML profile plus transports from the config (UDP whitelist, unicast
// initial peers, no multicast, optional SHM) and the flow controller.
static Status BuildParticipantQos(const ParticipantConfig& config, dds::DomainParticipantQos* pqos) {
  auto* factory = dds::DomainParticipantFactory::get_instance();
  if (factory->get_participant_qos_from_profile("fadelink_participant", *pqos) != ReturnCode_t::RETCODE_OK) {
    return Status(StatusCode::kNotFound, "profile fadelink_participant missing in " + g_xml_path);
  }
  pqos->name("fadelink_agent_" + std::to_string(config.agent_id));
  pqos->transport().use_builtin_transports = false;
  auto udp = std::make_shared<eprosima::fastdds::rtps::UDPv4TransportDescriptor>();
  udp->sendBufferSize = config.network.socket_buffer_bytes;
  udp->receiveBufferSize = config.network.socket_buffer_bytes;
  udp->maxInitialPeersRange = config.network.max_initial_peers_range;
  auto& builtin = pqos->wire_protocol().builtin;
  builtin.metatrafficUnicastLocatorList.clear();
  builtin.metatrafficMulticastLocatorList.clear();
  builtin.initialPeersList.clear();
  pqos->wire_protocol().default_unicast_locator_list.clear();
  pqos->wire_protocol().default_multicast_locator_list.clear();
  for (const std::string& a : config.network.interfaces) {
    udp->interfaceWhiteList.push_back(a);
    builtin.metatrafficUnicastLocatorList.push_back(UdpLocator(a));
    pqos->wire_protocol().default_unicast_locator_list.push_back(UdpLocator(a));
  }
  for (const std::string& p : config.network.peers) builtin.initialPeersList.push_back(UdpLocator(p));
  if (config.network.shared_memory) {
    auto shm = std::make_shared<eprosima::fastdds::rtps::SharedMemTransportDescriptor>();
    shm->segment_size(config.network.shm_segment_bytes);
    pqos->transport().user_transports.push_back(shm);
    // SHM locators for user data next to the UDP ones.
    rtps::Locator_t shm_loc;
    shm_loc.kind = LOCATOR_KIND_SHM;
    pqos->wire_protocol().default_unicast_locator_list.push_back(shm_loc);
  }
  pqos->transport().user_transports.push_back(udp);
  if (config.flow_controller) {
    auto fc = std::make_shared<eprosima::fastdds::rtps::FlowControllerDescriptor>();
    fc->name = kFlowControllerName;
    fc->scheduler = eprosima::fastdds::rtps::FlowControllerSchedulerPolicy::FIFO;
    const double limit = config.flow_limit_bps > 0 ? config.flow_limit_bps : config.link.rate_bps;
    fc->period_ms = static_cast<uint64_t>(config.flow_period_ms);
    fc->max_bytes_per_period = static_cast<int32_t>(static_cast<uint32_t>(limit / 8.0 * config.flow_period_ms / 1000.0));
    pqos->flow_controllers().push_back(fc);
  }

  return OkStatus();
}

namespace {
std::string FrameIdOf(const ParticipantConfig& config) {
  return config.frame_id.empty() ? "agent_" + std::to_string(config.agent_id) + "/bev" : config.frame_id;
}

WireModel WireFor(const ParticipantConfig& config) {
  WireModel wire;
  if (config.flow_controller) {
    const double limit = config.flow_limit_bps > 0 ? config.flow_limit_bps : config.link.rate_bps;
    const auto per_period = static_cast<uint32_t>(limit / 8.0 * config.flow_period_ms / 1000.0);
    wire.max_message_bytes = std::min(wire.max_message_bytes, per_period);
  }
  if (config.security.enabled) {
    wire.fragment_reserve_bytes += SecurityOverhead::kFragmentReserveBytes;
    wire.security_bytes = SecurityOverhead::kBytesPerDatagram;
  }
  return wire;
}

uint64_t FixedSampleBytes(const std::string& frame_id) {
  fadelink::msg::SparseBev m;
  m.header().frame_id(frame_id);
  return fadelink::msg::SparseBev::getCdrSerializedSize(m) + 4;
}
}  // namespace

AirCost MessageAirCost(const ParticipantConfig& config, uint64_t payload_bytes) {
  return SampleAirCost(config.link, WireFor(config), FixedSampleBytes(FrameIdOf(config)) + payload_bytes);
}

uint64_t StatusReserveBytes(const ParticipantConfig& config) {
  if (config.budget.status_reserve_bytes != 0) return config.budget.status_reserve_bytes;
  // The largest status message bounds what each agent reserves for it per frame.
  fadelink::msg::AgentStatus s;
  s.header().frame_id(FrameIdOf(config));
  s.neighbours_heard(std::vector<uint32_t>(kMaxNeighboursHeard, 0));
  const uint64_t status_bytes = fadelink::msg::AgentStatus::getCdrSerializedSize(s) + 4;
  return SampleAirCost(config.link, WireFor(config), status_bytes).on_air_bytes;
}

namespace {
uint64_t HistoryBound(const dds::HistoryQosPolicy& history, const dds::ResourceLimitsQosPolicy& limits) {
  if (history.kind == dds::KEEP_LAST_HISTORY_QOS) return static_cast<uint64_t>(std::max(0, history.depth));
  return limits.max_samples > 0 ? static_cast<uint64_t>(limits.max_samples) : 0;  // 0: unlimited
}
TopicHistoryStats HistoryLimits(const dds::DataWriterQos& w, const dds::DataReaderQos& r) {
  TopicHistoryStats h;
  h.writer_limit = HistoryBound(w.history(), w.resource_limits());
  h.reader_limit = HistoryBound(r.history(), r.resource_limits());
  return h;
}
}  // namespace

struct Pending {
  int64_t due_ns = 0;
  int64_t dds_arrival_ns = 0;
  BevHeader header;
  std::vector<uint8_t> payload;
  double distance_m = 0;
  LinkVerdict verdict;
  bool operator>(const Pending& o) const { return due_ns > o.due_ns; }
};

struct Participant::Impl : public dds::DataReaderListener, public dds::DataWriterListener {
  ParticipantConfig config;
  const Clock* clock = nullptr;
  WireModel wire;
  std::atomic<uint64_t> deserialize_failures{0};
  dds::TypeSupport bev_type{new BevType(&deserialize_failures)};
  dds::TypeSupport status_type{new fadelink::msg::AgentStatusPubSubType()};

  internal::DdsEntities entities;
  dds::Topic* bev_topic = nullptr;
  dds::Topic* status_topic = nullptr;
  dds::DataWriter* bev_writer = nullptr;
  dds::DataWriter* status_writer = nullptr;
  dds::DataReader* bev_reader = nullptr;
  dds::DataReader* status_reader = nullptr;
  rtps::GuidPrefix_t own_prefix;

  mutable std::mutex mu;  // state below
  std::unique_ptr<LinkModel> link;
  std::unique_ptr<BudgetAccountant> accountant;
  AgentStats stats;
  Pose pose;
  struct Neighbour {
    Pose pose;
    uint32_t heard_count = 0;
    int64_t last_heard_ns = 0;   // last status sample
    int64_t last_sample_ns = 0;  // last sample of either topic (TrackSender)
  };
  std::map<uint32_t, Neighbour> neighbours;
  std::set<rtps::GuidPrefix_t> bev_readers_matched, bev_writers_matched;
  uint64_t fixed_sample_bytes = 0;  // CDR bytes around the payload for this frame id
  uint32_t status_sequence = 0;
  int64_t last_send_end_ns = 0;  // when the flow controller will have sent the last sample

  // History bounds from the QoS (Stats reports them next to the measured occupancy).
  TopicHistoryStats bev_history_limits, status_history_limits;
  std::atomic<uint64_t> bev_unread_peak{0}, status_unread_peak{0};
  uint64_t delivery_queue_peak = 0;  // under queue_mu

  std::mutex tx_mu;  // serialises writes (the outgoing sample is reused)
  BevSample tx_sample;
  BevSample rx_sample;  // listener thread only

  mutable std::mutex queue_mu;
  mutable std::condition_variable queue_cv;
  std::priority_queue<Pending, std::vector<Pending>, std::greater<>> queue;
  std::vector<std::vector<uint8_t>> spare_buffers;  // delivered payloads, reused by takes
  bool delivering = false;
  bool stop = false;
  std::thread delivery_thread;
  std::thread status_thread;
  uint64_t clock_observer = 0;  // a ManualClock wakes the delivery thread when it moves
  std::mutex status_mu;
  std::condition_variable status_cv;

  ~Impl() override { Shutdown(); }

  // Waits until what was written has left: acknowledged by every reader (reliable) or, for
  // best effort behind a flow controller, for the time the controller needs (Fast DDS has no
  // flush for best-effort writers).
  bool Flush(int64_t timeout_ns) {
    if (entities.participant() == nullptr || bev_writer == nullptr) return true;
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::nanoseconds(timeout_ns);
    if (config.bev_profile == "reliable") {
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

  void Shutdown() {
    Flush(3'000'000'000);
    if (clock_observer != 0) clock->RemoveObserver(clock_observer);
    clock_observer = 0;
    {
      std::lock_guard<std::mutex> l1(queue_mu);
      std::lock_guard<std::mutex> l2(status_mu);
      stop = true;
    }
    queue_cv.notify_all();
    status_cv.notify_all();
    if (delivery_thread.joinable()) delivery_thread.join();
    if (status_thread.joinable()) status_thread.join();
    entities.Destroy();
  }

  // ---- budget -------------------------------------------------------------------------------
  // Without the link model there is no radio range: every agent heard shares the channel (and
  // counts for the budget and for the neighbours a receiver waits for).
  bool InRange(double distance_m) const {
    return !config.apply_link_model || distance_m <= config.link.range_m;
  }

  uint64_t ShareLocked() const {
    const int64_t now = clock->NowNs();
    size_t in_range = 0;
    std::vector<uint32_t> counts;
    for (const auto& [id, n] : neighbours) {
      if (now - n.last_heard_ns > config.neighbour_timeout_ns) continue;
      if (!InRange(GroundDistance(pose, n.pose))) continue;
      ++in_range;
      counts.push_back(n.heard_count);
    }
    return ShareBytes(config.link, config.budget, in_range, counts);
  }

  std::vector<uint32_t> HeardLocked() const {
    const int64_t now = clock->NowNs();
    std::vector<uint32_t> heard;
    for (const auto& [id, n] : neighbours) {
      if (now - n.last_heard_ns > config.neighbour_timeout_ns) continue;
      if (!InRange(GroundDistance(pose, n.pose))) continue;
      if (heard.size() < kMaxNeighboursHeard) heard.push_back(id);
    }
    return heard;
  }

  // ---- receive path -------------------------------------------------------------------------
  void on_data_available(dds::DataReader* reader) override {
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
      if (info.sample_identity.writer_guid().guidPrefix == own_prefix) continue;
      OnBev(rx_sample.msg);
    }
  }

  // Per-sender state is bounded (sender ids come from the network; without security anyone
  // can claim any): with kMaxTrackedSenders known, a new sender takes the place of the one
  // silent longest if that one has been silent beyond the neighbour timeout (vehicles pass
  // by for hours), else it is refused and counted. Returns the sender's entry, null when
  // refused. REQUIRES: mu held.
  Neighbour* TrackSender(uint32_t sender, int64_t now) {
    if (!neighbours.contains(sender) && neighbours.size() >= kMaxTrackedSenders) {
      auto stalest = std::min_element(neighbours.begin(), neighbours.end(), [](const auto& a, const auto& b) {
        return a.second.last_sample_ns < b.second.last_sample_ns;
      });
      if (now - stalest->second.last_sample_ns <= config.neighbour_timeout_ns) {
        ++stats.senders_refused;
        return nullptr;
      }
      stats.links.erase(stalest->first);
      neighbours.erase(stalest);
      ++stats.senders_evicted;
    }
    Neighbour& n = neighbours[sender];
    n.last_sample_ns = now;
    return &n;
  }

  void OnBev(fadelink::msg::SparseBev& m) {
    const int64_t now = clock->NowNs();
    BevHeader header;
    Status st = FromIdl(m, &header);
    std::span<const uint8_t> payload(m.payload().data(), m.payload().size());
    if (st.ok() && config.validator) st = config.validator(header, payload);
    if (!st.ok()) {
      std::lock_guard<std::mutex> lock(mu);
      ++stats.malformed_rejected;
      return;
    }
    const uint64_t sample_bytes = fadelink::msg::SparseBev::getCdrSerializedSize(m) + 4;
    const AirCost cost = SampleAirCost(config.link, wire, sample_bytes);
    Pending p;
    {
      std::lock_guard<std::mutex> lock(mu);
      Neighbour* n = TrackSender(header.sender, now);
      if (n == nullptr) return;
      n->pose = header.pose;  // the freshest pose we have of this sender
      LinkStats& ls = stats.links[header.sender];
      ls.sender = header.sender;
      const double distance = GroundDistance(pose, header.pose);
      const bool in_range = InRange(distance);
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
        return;
      }
      p.due_ns = std::max(now, verdict.arrival_ns);
      p.distance_m = distance;
      p.verdict = verdict;
    }
    p.dds_arrival_ns = now;
    p.header = std::move(header);
    // Always hand over to the delivery thread: a slow callback (decode) on Fast DDS's receive
    // thread lets the socket buffer overflow and large samples need repairs. The payload is
    // swapped with a recycled buffer so the next take deserialises into warm memory.
    {
      std::lock_guard<std::mutex> lock(queue_mu);
      p.payload.swap(m.payload());
      if (!spare_buffers.empty()) {
        m.payload().swap(spare_buffers.back());
        spare_buffers.pop_back();
      }
      queue.push(std::move(p));
      delivery_queue_peak = std::max<uint64_t>(delivery_queue_peak, queue.size());
    }
    queue_cv.notify_all();
  }

  void Deliver(const Pending& p, std::span<const uint8_t> payload) {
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
      case Lateness::kLate: ++ls.late; break;
      case Lateness::kTooLate: ++ls.too_late; break;
      case Lateness::kOnTime: break;
    }
  }

  void DeliveryLoop() {
    std::unique_lock<std::mutex> lock(queue_mu);
    while (!stop) {
      if (queue.empty()) {
        queue_cv.wait(lock, [this] { return stop || !queue.empty(); });
        continue;
      }
      const int64_t now = clock->NowNs();
      const int64_t due = queue.top().due_ns;
      if (due > now) {
        // Woken by a new message, stop, or (manual clock) a clock move; a paced clock sleeps
        // for the difference; only a manual clock without observers is polled.
        if (clock->Paced()) queue_cv.wait_for(lock, std::chrono::nanoseconds(due - now));
        else if (clock_observer != 0) queue_cv.wait(lock);
        else queue_cv.wait_for(lock, std::chrono::nanoseconds(std::min<int64_t>(due - now, 2'000'000)));
        continue;
      }
      Pending p = std::move(const_cast<Pending&>(queue.top()));
      queue.pop();
      delivering = true;
      lock.unlock();
      Deliver(p, p.payload);
      lock.lock();
      if (spare_buffers.size() < 4) spare_buffers.push_back(std::move(p.payload));
      delivering = false;
      queue_cv.notify_all();
    }
  }

  void OnStatus() {
    fadelink::msg::AgentStatus s;
    dds::SampleInfo info;
    while (status_reader->take_next_sample(&s, &info) == ReturnCode_t::RETCODE_OK) {
      if (!info.valid_data || info.sample_identity.writer_guid().guidPrefix == own_prefix) continue;
      bool finite = std::isfinite(s.pose().x()) && std::isfinite(s.pose().y());
      std::lock_guard<std::mutex> lock(mu);
      if (!finite || s.sender() == config.agent_id) {
        ++stats.malformed_rejected;
        continue;
      }
      const int64_t now = clock->NowNs();
      Neighbour* n = TrackSender(s.sender(), now);
      if (n == nullptr) continue;
      ++stats.status_received;
      n->pose = FromIdl(s.pose());
      n->heard_count = static_cast<uint32_t>(s.neighbours_heard().size());
      n->last_heard_ns = now;
    }
  }

  void StatusLoop() {
    const auto period = std::chrono::nanoseconds(
        static_cast<int64_t>(1e9 / std::max(0.01, config.status_rate_hz)));
    std::unique_lock<std::mutex> lock(status_mu);
    while (!stop) {
      lock.unlock();
      PublishStatus();
      lock.lock();
      status_cv.wait_for(lock, period, [this] { return stop; });
    }
  }

  void PublishStatus() {
    fadelink::msg::AgentStatus s;
    {
      std::lock_guard<std::mutex> lock(mu);
      s.header().stamp(FromNs(clock->NowNs()));
      s.header().frame_id(config.frame_id);
      s.sender(config.agent_id);
      s.sequence_number(status_sequence++);
      ToIdl(pose, &s.pose());
      s.frame_rate_hz(static_cast<float>(config.budget.frame_rate_hz));
      s.neighbours_heard(HeardLocked());
    }
    if (status_writer->write(&s)) {
      std::lock_guard<std::mutex> lock(mu);
      ++stats.status_sent;
    }
  }

  // ---- matching -----------------------------------------------------------------------------
  void on_subscription_matched(dds::DataReader*, const dds::SubscriptionMatchedStatus& s) override {
    rtps::GUID_t guid;
    rtps::iHandle2GUID(guid, s.last_publication_handle);
    std::lock_guard<std::mutex> lock(mu);
    if (guid.guidPrefix == own_prefix) return;
    if (s.current_count_change > 0) bev_writers_matched.insert(guid.guidPrefix);
    else bev_writers_matched.erase(guid.guidPrefix);
  }
  void on_publication_matched(dds::DataWriter*, const dds::PublicationMatchedStatus& s) override {
    rtps::GUID_t guid;
    rtps::iHandle2GUID(guid, s.last_subscription_handle);
    std::lock_guard<std::mutex> lock(mu);
    if (guid.guidPrefix == own_prefix) return;
    if (s.current_count_change > 0) bev_readers_matched.insert(guid.guidPrefix);
    else bev_readers_matched.erase(guid.guidPrefix);
  }

  Status Init();
};

Status Participant::Impl::Init() {
  FADELINK_RETURN_IF_ERROR(LoadQosProfiles(config));
  dds::DomainParticipantQos pqos;
  FADELINK_RETURN_IF_ERROR(BuildParticipantQos(config, &pqos));
  FADELINK_RETURN_IF_ERROR(ApplySecurity(config.security, pqos));
  if (Status st = entities.Create(config.domain_id, pqos, "FadeLink agent " + std::to_string(config.agent_id));
      !st.ok()) {
    return config.security.enabled
               ? Status(st.code(), st.message() + " (DDS-Security refused this agent's certificate, permissions or governance)")
               : st;
  }
  own_prefix = entities.participant()->guid().guidPrefix;
  bev_topic = entities.MakeTopic(bev_type, kBevTopic);
  status_topic = entities.MakeTopic(status_type, kStatusTopic);
  if (!bev_topic || !status_topic) {
    return Status(StatusCode::kUnavailable, "Fast DDS could not register the FadeLink types or create their topics");
  }
  dds::DataWriterQos wqos, swqos;
  dds::DataReaderQos rqos, srqos;
  FADELINK_RETURN_IF_ERROR(entities.ProfileQos(config.bev_profile, &wqos, &rqos));
  FADELINK_RETURN_IF_ERROR(entities.ProfileQos("status", &swqos, &srqos));
  if (config.flow_controller) {
    wqos.publish_mode().kind = dds::ASYNCHRONOUS_PUBLISH_MODE;
    wqos.publish_mode().flow_controller_name = kFlowControllerName;
  }
  bev_history_limits = HistoryLimits(wqos, rqos);
  status_history_limits = HistoryLimits(swqos, srqos);
  const dds::StatusMask mask = dds::StatusMask::data_available() << dds::StatusMask::subscription_matched()
                               << dds::StatusMask::publication_matched();
  bev_writer = entities.MakeWriter(bev_topic, wqos, this, mask);
  if (config.subscribe_bev) bev_reader = entities.MakeReader(bev_topic, rqos, this, mask);
  status_writer = entities.MakeWriter(status_topic, swqos);
  status_reader = entities.MakeReader(status_topic, srqos, this, dds::StatusMask::data_available());
  if (!bev_writer || (config.subscribe_bev && !bev_reader) || !status_writer || !status_reader) {
    return Status(StatusCode::kUnavailable, "Fast DDS could not create the data writers/readers");
  }
  clock_observer = clock->AddObserver([this] {
    // Taking the lock orders the move before the delivery thread's next look at the clock.
    { std::lock_guard<std::mutex> lock(queue_mu); }
    queue_cv.notify_all();
  });
  delivery_thread = std::thread([this] { DeliveryLoop(); });
  status_thread = std::thread([this] { StatusLoop(); });
  return OkStatus();
}

StatusOr<std::unique_ptr<Participant>> Participant::Create(const ParticipantConfig& config) {
  if (!(config.budget.frame_rate_hz > 0) || !(config.link.rate_bps > 0) || !(config.link.range_m >= 0)) {
    return Status(StatusCode::kInvalidArgument, "participant config: frame rate, link rate and range must be positive");
  }
  if (config.bev_profile != "sensor" && config.bev_profile != "reliable") {
    return Status(StatusCode::kInvalidArgument,
                  "participant config: bev_profile '" + config.bev_profile + "' is not sensor or reliable");
  }
  if (config.domain_id < 0 || config.domain_id > 232) {
    return Status(StatusCode::kInvalidArgument, "participant config: domain id outside 0..232");
  }
  if (config.flow_period_ms <= 0) {
    return Status(StatusCode::kInvalidArgument, "participant config: flow_period_ms must be positive");
  }
  for (const auto& list : {config.network.interfaces, config.network.peers}) {
    for (const std::string& a : list) {
      if (!IsIpv4(a)) return Status(StatusCode::kInvalidArgument, "participant config: '" + a + "' is not an IPv4 address");
    }
  }
  if (config.network.interfaces.empty()) {
    return Status(StatusCode::kInvalidArgument, "participant config: no network interface given");
  }
  auto impl = std::make_unique<Impl>();
  impl->config = config;
  if (impl->config.frame_id.empty()) impl->config.frame_id = "agent_" + std::to_string(config.agent_id) + "/bev";
  impl->clock = config.clock != nullptr ? config.clock : SystemClock::Instance();
  impl->link = std::make_unique<LinkModel>(config.link, impl->clock);
  if (config.flow_controller) {
    const double limit = config.flow_limit_bps > 0 ? config.flow_limit_bps : config.link.rate_bps;
    if (limit / 8.0 * config.flow_period_ms / 1000.0 <= impl->wire.fragment_reserve_bytes + 64) {
      return Status(StatusCode::kInvalidArgument, "participant config: flow controller period too short for its rate");
    }
  }
  // The flow controller caps datagrams (and so fragments) at its bytes per period.
  impl->wire = WireFor(config);
  impl->config.budget.status_reserve_bytes = StatusReserveBytes(impl->config);
  impl->fixed_sample_bytes = FixedSampleBytes(impl->config.frame_id);
  const uint64_t capacity = FrameCapacityBytes(config.link, config.budget);
  impl->accountant = std::make_unique<BudgetAccountant>(capacity);
  impl->stats.agent = config.agent_id;
  impl->stats.capacity_bytes = capacity;
  FADELINK_RETURN_IF_ERROR(impl->Init());
  return std::unique_ptr<Participant>(new Participant(std::move(impl)));
}

Participant::Participant(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
Participant::~Participant() = default;

Status Participant::Publish(BevHeader header, std::span<const uint8_t> payload) {
  Impl& d = *impl_;
  if (payload.size() > kMaxPayloadBytes) {
    return Status(StatusCode::kInvalidArgument, "Publish: payload of " + std::to_string(payload.size()) +
                                                    " B exceeds the bound " + std::to_string(kMaxPayloadBytes));
  }
  std::lock_guard<std::mutex> tx(d.tx_mu);
  header.sender = d.config.agent_id;
  if (header.frame_id.empty()) header.frame_id = d.config.frame_id;
  {
    std::lock_guard<std::mutex> lock(d.mu);
    header.pose = d.pose;
  }
  BevSample& s = d.tx_sample;
  s.use_raw = false;
  s.msg.payload().assign(payload.begin(), payload.end());
  header.sent_ns = d.clock->NowNs();
  ToIdl(header, &s.msg);
  const uint64_t sample_bytes = fadelink::msg::SparseBev::getCdrSerializedSize(s.msg) + 4;
  const AirCost cost = SampleAirCost(d.config.link, d.wire, sample_bytes);
  {
    std::lock_guard<std::mutex> lock(d.mu);
    const uint64_t share = d.ShareLocked();
    if (d.config.enforce_share && cost.on_air_bytes > share) {
      ++d.stats.over_share_refused;
      return Status(StatusCode::kResourceExhausted,
                    "Publish: message costs " + std::to_string(cost.on_air_bytes) + " on-air bytes, share is " +
                        std::to_string(share) + " per frame");
    }
  }
  // Re-stamp right before the write so sent_ns excludes our own bookkeeping.
  header.sent_ns = d.clock->NowNs();
  s.msg.sent_ns(header.sent_ns);
  const ReturnCode_t rc = d.bev_writer->write(&s, dds::HANDLE_NIL);
  std::lock_guard<std::mutex> lock(d.mu);
  if (rc != ReturnCode_t::RETCODE_OK) {
    ++d.stats.publish_failures;
    return Status(rc == ReturnCode_t::RETCODE_TIMEOUT ? StatusCode::kTimeout : StatusCode::kUnavailable,
                  "Publish: DataWriter::write returned " + std::to_string(rc()));
  }
  if (d.accountant->Add(header.sequence, cost.on_air_bytes)) ++d.stats.budget_violations;
  d.link->Transmit(header.sent_ns, cost);
  if (d.config.flow_controller) {
    const double limit = d.config.flow_limit_bps > 0 ? d.config.flow_limit_bps : d.config.link.rate_bps;
    const int64_t drain_ns = static_cast<int64_t>(static_cast<double>(cost.wire_bytes) * 8e9 / limit);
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

Status Participant::PublishRawSampleForTesting(std::span<const uint8_t> cdr) {
  Impl& d = *impl_;
  std::lock_guard<std::mutex> tx(d.tx_mu);
  BevSample& s = d.tx_sample;
  s.raw = cdr;
  s.use_raw = true;
  const ReturnCode_t rc = d.bev_writer->write(&s, dds::HANDLE_NIL);
  s.use_raw = false;
  s.raw = {};
  if (rc != ReturnCode_t::RETCODE_OK) {
    return Status(StatusCode::kUnavailable, "PublishRawSampleForTesting: write returned " + std::to_string(rc()));
  }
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
  return CodecBudgetForShare(impl_->config.link, impl_->wire, impl_->fixed_sample_bytes, share, kMaxPayloadBytes);
}

AirCost Participant::CostOfPayload(uint64_t payload_bytes) const {
  return SampleAirCost(impl_->config.link, impl_->wire, impl_->fixed_sample_bytes + payload_bytes);
}

std::vector<NeighbourInfo> Participant::Neighbours() const {
  const Impl& d = *impl_;
  std::lock_guard<std::mutex> lock(d.mu);
  const int64_t now = d.clock->NowNs();
  std::vector<NeighbourInfo> out;
  for (const auto& [id, n] : d.neighbours) {
    if (now - n.last_heard_ns > d.config.neighbour_timeout_ns) continue;
    const double dist = GroundDistance(d.pose, n.pose);
    out.push_back({id, n.pose, dist, d.InRange(dist), n.heard_count, n.last_heard_ns});
  }
  return out;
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

bool Participant::Drain(int64_t timeout_ns) const {
  std::unique_lock<std::mutex> lock(impl_->queue_mu);
  return impl_->queue_cv.wait_for(lock, std::chrono::nanoseconds(timeout_ns),
                                  [this] { return impl_->queue.empty() && !impl_->delivering; });
}

AgentStats Participant::Stats() const {
  const Impl& d = *impl_;
  // DDS first, outside our locks (Fast DDS takes its own history locks).
  TopicHistoryStats bev = d.bev_history_limits, status = d.status_history_limits;
  if (d.bev_reader != nullptr) bev.reader_unread = d.bev_reader->get_unread_count();
  if (d.status_reader != nullptr) status.reader_unread = d.status_reader->get_unread_count();
  bev.reader_unread_peak = d.bev_unread_peak.load(std::memory_order_relaxed);
  status.reader_unread_peak = d.status_unread_peak.load(std::memory_order_relaxed);
  if (d.config.bev_profile == "reliable" && d.bev_writer != nullptr) {
    bev.writer_acknowledged =
        d.bev_writer->wait_for_acknowledgments(eprosima::fastrtps::Duration_t(0, 0)) == ReturnCode_t::RETCODE_OK;
  }
  uint64_t queued = 0, queued_peak = 0;
  {
    std::lock_guard<std::mutex> lock(d.queue_mu);
    queued = d.queue.size();
    queued_peak = d.delivery_queue_peak;
  }
  std::lock_guard<std::mutex> lock(d.mu);
  AgentStats s = d.stats;
  s.bev_history = bev;
  s.status_history = status;
  s.delivery_queue = queued;
  s.delivery_queue_peak = queued_peak;
  s.malformed_rejected += d.deserialize_failures.load(std::memory_order_relaxed);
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

std::vector<BudgetAccountant::Violation> Participant::BudgetViolations() const {
  return impl_->accountant->Violations();
}

uint32_t Participant::agent_id() const { return impl_->config.agent_id; }
const ParticipantConfig& Participant::config() const { return impl_->config; }

// ---- BareDdsEndpoint ---------------------------------------------------------------------------

struct BareDdsEndpoint::Impl : public dds::DataReaderListener, public dds::DataWriterListener {
  ParticipantConfig config;
  OnSample on_sample;
  dds::TypeSupport type{new fadelink::msg::SparseBevPubSubType()};
  internal::DdsEntities entities;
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

StatusOr<std::unique_ptr<BareDdsEndpoint>> BareDdsEndpoint::Create(const ParticipantConfig& config,
                                                                   OnSample on_sample) {
  auto impl = std::make_unique<Impl>();
  impl->config = config;
  impl->on_sample = std::move(on_sample);
  FADELINK_RETURN_IF_ERROR(LoadQosProfiles(impl->config));
  dds::DomainParticipantQos pqos;
  FADELINK_RETURN_IF_ERROR(BuildParticipantQos(impl->config, &pqos));
  FADELINK_RETURN_IF_ERROR(impl->entities.Create(config.domain_id, pqos, "the bare DDS baseline"));
  impl->own_prefix = impl->entities.participant()->guid().guidPrefix;
  impl->topic = impl->entities.MakeTopic(impl->type, "rt/fadelink/bare_baseline");
  if (!impl->topic) return Status(StatusCode::kUnavailable, "bare DDS: no topic");
  dds::DataWriterQos wqos;
  dds::DataReaderQos rqos;
  FADELINK_RETURN_IF_ERROR(impl->entities.ProfileQos(config.bev_profile, &wqos, &rqos));
  if (config.flow_controller) {  // the same second line as a Participant's BEV writer
    wqos.publish_mode().kind = dds::ASYNCHRONOUS_PUBLISH_MODE;
    wqos.publish_mode().flow_controller_name = kFlowControllerName;
  }
  const dds::StatusMask mask = dds::StatusMask::data_available() << dds::StatusMask::subscription_matched()
                               << dds::StatusMask::publication_matched();
  impl->writer = impl->entities.MakeWriter(impl->topic, wqos, impl.get(), mask);
  impl->reader = impl->entities.MakeReader(impl->topic, rqos, impl.get(), mask);
  if (!impl->writer || !impl->reader) return Status(StatusCode::kUnavailable, "bare DDS: no writer/reader");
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

size_t BareDdsEndpoint::MatchedReaders() const { return static_cast<size_t>(std::max(0, impl_->readers.load())); }
size_t BareDdsEndpoint::MatchedWriters() const { return static_cast<size_t>(std::max(0, impl_->writers.load())); }

bool BareDdsEndpoint::Flush(int64_t timeout_ns) {
  if (impl_->config.bev_profile != "reliable") return true;
  eprosima::fastrtps::Duration_t d(static_cast<double>(timeout_ns) * 1e-9);
  return impl_->writer->wait_for_acknowledgments(d) == ReturnCode_t::RETCODE_OK;
}

}  // namespace fadelink::transport
