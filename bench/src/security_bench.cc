// `fadelink bench security`: what DDS-Security costs a FadeLink BEV message, with and without
// security in the same run. For each payload size, two fresh participants on 127.0.0.1 (UDPv4
// only, no shared memory, no intra-process shortcut) exchange reliable keep-all SparseBev
// samples on the BEV topic, once plain and once secured with identities from
// scripts/make-security.sh (vehicle_1 -> vehicle_2), with the reliable BEV profiles of
// transport/fadelink_qos.xml and 4 MB socket buffers. Printed per size and mode:
//   bytes/msg     UDP payload bytes of the BEV endpoints in both directions (data, heartbeats,
//                 acknacks) per message, counted at the sockets by transport::WireTap
//   +IP/UDP       the same with 28 B per datagram, as on the wire
//   datagrams/msg and the secured minus plain difference ("extra B"), next to SecuredWireBytes'
//                 prediction for the data datagrams alone (the rest: signed heartbeats/acknacks)
//   p50/p99 us    one-way latency from write() to the reader's listener (one process, one clock)
//   join ms/bytes participant creation to matched endpoints, and the discovery (+ handshake)
//                 bytes this takes, once per pair of agents
#include <fastdds/rtps/transport/TransportDescriptorInterface.h>
#include <fastrtps/xmlparser/XMLProfileManager.h>
#include <unistd.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <fastdds/dds/domain/DomainParticipant.hpp>
#include <fastdds/dds/domain/DomainParticipantFactory.hpp>
#include <fastdds/dds/domain/qos/DomainParticipantQos.hpp>
#include <fastdds/dds/log/Log.hpp>
#include <fastdds/dds/publisher/DataWriter.hpp>
#include <fastdds/dds/publisher/Publisher.hpp>
#include <fastdds/dds/subscriber/DataReader.hpp>
#include <fastdds/dds/subscriber/DataReaderListener.hpp>
#include <fastdds/dds/subscriber/SampleInfo.hpp>
#include <fastdds/dds/subscriber/Subscriber.hpp>
#include <fastdds/dds/topic/Topic.hpp>
#include <fastdds/dds/topic/TypeSupport.hpp>
#include <filesystem>
#include <memory>
#include <mutex>
#include <nlohmann/json.hpp>
#include <string>
#include <thread>
#include <vector>

#include "SparseBevPubSubTypes.h"
#include "bench_suites.h"
#include "cli_options.h"
#include "fadelink/transport/budget.h"
#include "fadelink/transport/participant.h"
#include "fadelink/transport/security.h"
#include "fadelink/transport/testing/wire_tap.h"
#include "timing.h"

namespace fadelink::bench {
namespace {

namespace fdds = eprosima::fastdds::dds;
namespace frtps = eprosima::fastrtps::rtps;
using nlohmann::json;
using transport::SecurityConfig;
using transport::WireTap;

struct Options {
  bool json = false;
  bool quick = false;
  int count = 200;
  std::string identities;  // empty: make a temporary set with the script
  std::string script = FADELINK_SOURCE_DIR "/scripts/make-security.sh";
};

int64_t NowNs() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(
             std::chrono::steady_clock::now().time_since_epoch())
      .count();
}

class LatencyListener : public fdds::DataReaderListener {
 public:
  void on_data_available(fdds::DataReader* reader) override {
    fadelink::msg::SparseBev sample;
    fdds::SampleInfo info;
    while (reader->take_next_sample(&sample, &info) == ReturnCode_t::RETCODE_OK) {
      if (!info.valid_data) continue;
      const int64_t now = NowNs();
      std::lock_guard lock(mu);
      latencies_ns.push_back(now - sample.sent_ns());
    }
  }
  size_t count() {
    std::lock_guard lock(mu);
    return latencies_ns.size();
  }
  std::mutex mu;
  std::vector<int64_t> latencies_ns;
};

// One participant with a BEV writer or reader; everything torn down by the destructor.
class Endpoint {
 public:
  Endpoint(const SecurityConfig& security, int participant_id, uint32_t domain,
           std::shared_ptr<WireTap> tap, std::string* error) {
    fdds::DomainParticipantQos qos;
    qos.transport().use_builtin_transports = false;
    // What transport::Participant uses: 4 MB socket buffers (REFERENCE §4, dense maps).
    auto udp = transport::MakeTappedUdpTransport(std::move(tap), "127.0.0.1", 4,
                                                 transport::NetworkConfig{}.socket_buffer_bytes);
    qos.transport().user_transports.push_back(udp);
    frtps::Locator_t loopback;
    loopback.kind = LOCATOR_KIND_UDPv4;
    frtps::IPLocator::setIPv4(loopback, 127, 0, 0, 1);
    qos.wire_protocol().builtin.initialPeersList.push_back(loopback);
    qos.wire_protocol().builtin.metatrafficUnicastLocatorList.push_back(loopback);
    qos.wire_protocol().participant_id = participant_id;
    if (Status s = transport::ApplySecurity(security, qos); !s.ok()) {
      *error = s.ToString();
      return;
    }
    participant_ = fdds::DomainParticipantFactory::get_instance()->create_participant(domain, qos);
    if (participant_ == nullptr) {
      *error = "Fast DDS could not create the participant (see its log)";
      return;
    }
    type_.register_type(participant_);
    topic_ = participant_->create_topic(transport::kBevTopic, type_.get_type_name(),
                                        fdds::TOPIC_QOS_DEFAULT);
  }
  ~Endpoint() {
    if (participant_ == nullptr) return;
    participant_->delete_contained_entities();
    fdds::DomainParticipantFactory::get_instance()->delete_participant(participant_);
  }
  Endpoint(const Endpoint&) = delete;
  Endpoint& operator=(const Endpoint&) = delete;

  bool ok() const { return participant_ != nullptr; }

  // The BEV profiles of transport/fadelink_qos.xml, so the figures are FadeLink's.
  bool MakeWriter(const std::string& profile) {
    fdds::Publisher* publisher = participant_->create_publisher(fdds::PUBLISHER_QOS_DEFAULT);
    fdds::DataWriterQos qos;
    if (publisher->get_datawriter_qos_from_profile(profile, qos) != ReturnCode_t::RETCODE_OK) {
      return false;
    }
    writer_ = publisher->create_datawriter(topic_, qos);
    return writer_ != nullptr;
  }
  bool MakeReader(const std::string& profile, LatencyListener* listener) {
    fdds::Subscriber* subscriber = participant_->create_subscriber(fdds::SUBSCRIBER_QOS_DEFAULT);
    fdds::DataReaderQos qos;
    if (subscriber->get_datareader_qos_from_profile(profile, qos) != ReturnCode_t::RETCODE_OK) {
      return false;
    }
    reader_ = subscriber->create_datareader(topic_, qos, listener);
    return reader_ != nullptr;
  }
  bool Matched() const {
    fdds::PublicationMatchedStatus status;
    return writer_ != nullptr &&
           writer_->get_publication_matched_status(status) == ReturnCode_t::RETCODE_OK &&
           status.current_count > 0;
  }
  bool Write(fadelink::msg::SparseBev& sample) { return writer_->write(&sample); }

 private:
  fdds::DomainParticipant* participant_ = nullptr;
  fdds::TypeSupport type_{new fadelink::msg::SparseBevPubSubType()};
  fdds::Topic* topic_ = nullptr;
  fdds::DataWriter* writer_ = nullptr;
  fdds::DataReader* reader_ = nullptr;
};

struct Result {
  bool ok = false;
  std::string error;
  int received = 0;
  double bytes_per_msg = 0;
  double datagrams_per_msg = 0;
  double p50_us = 0, p99_us = 0;
  double join_ms = 0;
  uint64_t join_bytes = 0;
};

struct Totals {
  uint64_t datagrams = 0, bytes = 0;
};

// `odd`: user-data ports (7400 + 250 d + 11 + 2 p), else metatraffic (discovery, handshake).
Totals Sum(const WireTap& a, const WireTap& b, bool odd) {
  Totals t;
  for (const WireTap* tap : {&a, &b}) {
    for (const auto& [port, c] : tap->Counts()) {
      if ((port % 2 == 1) != odd) continue;
      t.datagrams += c.datagrams;
      t.bytes += c.bytes;
    }
  }
  return t;
}

Result Run(const SecurityConfig& writer_security, const SecurityConfig& reader_security,
           uint32_t payload_bytes, int count, int64_t period_ns, uint32_t domain) {
  Result r;
  auto writer_tap = std::make_shared<WireTap>();
  auto reader_tap = std::make_shared<WireTap>();
  LatencyListener listener;
  const int64_t t0 = NowNs();
  Endpoint writer(writer_security, 0, domain, writer_tap, &r.error);
  if (!writer.ok()) return r;
  Endpoint reader(reader_security, 1, domain, reader_tap, &r.error);
  if (!reader.ok()) return r;
  if (!writer.MakeWriter("fadelink_reliable_writer") ||
      !reader.MakeReader("fadelink_reliable_reader", &listener)) {
    r.error = "endpoint creation refused (QoS profiles or permissions)";
    return r;
  }
  const int64_t join_deadline = NowNs() + 20'000'000'000;
  while (!writer.Matched() && NowNs() < join_deadline) {
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  if (!writer.Matched()) {
    r.error = "writer and reader did not match within 20 s";
    return r;
  }
  r.join_ms = (NowNs() - t0) / 1e6;
  r.join_bytes = Sum(*writer_tap, *reader_tap, false).bytes;
  std::this_thread::sleep_for(std::chrono::milliseconds(200));  // the reader's side matches too
  writer_tap->ResetCounts();
  reader_tap->ResetCounts();

  fadelink::msg::SparseBev sample;
  sample.sender(1);
  sample.payload(std::vector<uint8_t>(payload_bytes, 0x5a));
  int64_t next = NowNs();
  for (int seq = 0; seq < count; ++seq) {
    std::this_thread::sleep_for(std::chrono::nanoseconds(std::max<int64_t>(0, next - NowNs())));
    next += period_ns;
    sample.sequence_number(static_cast<uint32_t>(seq));
    sample.sent_ns(NowNs());
    if (!writer.Write(sample)) {
      r.error = "write failed at message " + std::to_string(seq);
      return r;
    }
  }
  const int64_t deadline = NowNs() + 20'000'000'000;
  while (listener.count() < static_cast<size_t>(count) && NowNs() < deadline) {
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(100));  // the last acknacks
  const Totals data = Sum(*writer_tap, *reader_tap, true);
  std::lock_guard lock(listener.mu);
  r.received = static_cast<int>(listener.latencies_ns.size());
  r.bytes_per_msg = static_cast<double>(data.bytes) / count;
  r.datagrams_per_msg = static_cast<double>(data.datagrams) / count;
  r.p50_us = Percentile(listener.latencies_ns, 0.50) / 1e3;
  r.p99_us = Percentile(listener.latencies_ns, 0.99) / 1e3;
  r.ok = r.received == count;
  if (!r.ok) r.error = "received " + std::to_string(r.received) + " of " + std::to_string(count);
  return r;
}

struct Size {
  const char* name;
  uint32_t bytes;
  int count_divisor;  // fewer messages for the big ones
  int64_t period_ns;
};

constexpr Size kSizes[] = {
    {"status-sized", 64, 1, 5'000'000},
    {"FadeLead-1%-sized", 4'000, 1, 5'000'000},
    {"FadeLead-10%-sized", 40'000, 1, 5'000'000},
    {"Where2comm-sized", 400'000, 4, 20'000'000},
    // 2 Hz: at 10 Hz a loaded 2-core host loses fragments and the repair time hides the crypto.
    {"dense 256x48x176 fp32", 8'650'752, 20, 500'000'000},
};

// Fast DDS process settings and the QoS profiles; false (after saying why) when refused.
bool SetUpFastDds() {
  // Off, or Fast DDS hands samples between participants of one process without any socket.
  eprosima::fastrtps::LibrarySettingsAttributes library;
  library.intraprocess_delivery = eprosima::fastrtps::INTRAPROCESS_OFF;
  eprosima::fastrtps::xmlparser::XMLProfileManager::library_settings(library);
  fdds::Log::SetVerbosity(fdds::Log::Error);
  const std::string qos_file = transport::DefaultQosFile();
  if (fdds::DomainParticipantFactory::get_instance()->load_XML_profiles_file(qos_file) !=
      ReturnCode_t::RETCODE_OK) {
    std::fprintf(stderr, "bench security: Fast DDS refused the QoS profiles in %s\n",
                 qos_file.c_str());
    return false;
  }
  return true;
}

// The identities directory: --identities, else a temporary one made by the script (its path
// in `*temp`, for the caller to remove). Empty (after saying why) on failure.
std::string IdentitiesDir(const Options& opt, std::filesystem::path* temp) {
  if (!opt.identities.empty()) return opt.identities;
  char tmpl[] = "/tmp/fadelink-bench-security-XXXXXX";
  if (mkdtemp(tmpl) == nullptr) {
    std::fprintf(stderr, "bench security: cannot create a temporary directory\n");
    return {};
  }
  *temp = tmpl;
  const std::string dir = temp->string();
  const std::string cmd = "'" + opt.script + "' '" + dir + "' --vehicles 2 > /dev/null";
  if (std::system(cmd.c_str()) != 0) {
    std::fprintf(stderr, "bench security: %s failed\n", opt.script.c_str());
    return {};
  }
  return dir;
}

// The model: kBytesPerDatagram on each DATA / DATA_FRAG datagram (WireModel's split); the
// rest of the measured difference is the signed heartbeats and acknacks.
double PredictedExtraBytes(uint32_t payload_bytes) {
  fadelink::msg::SparseBev probe;
  probe.payload().resize(payload_bytes);
  const uint64_t serialized = fadelink::msg::SparseBev::getCdrSerializedSize(probe) + 4;
  transport::WireModel secured_wire;
  secured_wire.fragment_reserve_bytes += transport::SecurityOverhead::kFragmentReserveBytes;
  return static_cast<double>(
      transport::SecuredWireBytes(0, secured_wire.Datagrams(serialized).size()));
}

void PrintHeader() {
  std::printf("DDS-Security overhead, reliable BEV topic on 127.0.0.1 UDPv4, %s\n",
              "plain vs secured (PKI-DH, Access-Permissions, AES-GCM-GMAC: data ENCRYPT, "
              "metadata SIGN) in the same run");
  std::printf("%-22s %9s %8s %12s %12s %8s %10s %10s %9s %9s %8s %9s\n", "message", "payload",
              "mode", "bytes/msg", "+IP/UDP", "dgrams", "p50 us", "p99 us", "join ms", "join kB",
              "extra B", "predicted");
}

// One line (a table row or a JSON object) for one size in one mode.
void PrintResult(const Options& opt, const Size& size, const char* mode, const Result& res,
                 int count, double extra, double predicted) {
  const bool sec = std::string(mode) == "secured";
  const double with_ip = res.bytes_per_msg + 28.0 * res.datagrams_per_msg;
  if (opt.json) {
    json j = {{"suite", "security"},
              {"message", size.name},
              {"payload_bytes", size.bytes},
              {"mode", mode},
              {"messages", count},
              {"received", res.received},
              {"bytes_per_msg", res.bytes_per_msg},
              {"bytes_per_msg_with_ip_udp", with_ip},
              {"datagrams_per_msg", res.datagrams_per_msg},
              {"latency_p50_us", res.p50_us},
              {"latency_p99_us", res.p99_us},
              {"join_ms", res.join_ms},
              {"join_bytes", res.join_bytes},
              {"ok", res.ok}};
    if (sec) {
      j["extra_bytes_per_msg"] = extra;
      j["predicted_extra_bytes_per_msg"] = predicted;
    }
    if (!res.ok) j["error"] = res.error;
    std::printf("%s\n", j.dump().c_str());
  } else {
    std::printf("%-22s %9u %8s %12.0f %12.0f %8.2f %10.0f %10.0f %9.1f %9.1f %8s %9s%s%s\n",
                size.name, size.bytes, mode, res.bytes_per_msg, with_ip, res.datagrams_per_msg,
                res.p50_us, res.p99_us, res.join_ms, res.join_bytes / 1e3,
                sec ? std::to_string(std::lround(extra)).c_str() : "",
                sec ? std::to_string(std::lround(predicted)).c_str() : "",
                res.ok ? "" : "  FAILED: ", res.ok ? "" : res.error.c_str());
  }
  std::fflush(stdout);
}

int RunSuite(const Options& opt) {
  if (!SetUpFastDds()) return 1;
  std::filesystem::path temp;
  const std::string dir = IdentitiesDir(opt, &temp);
  if (dir.empty()) return 1;
  const SecurityConfig w = SecurityConfig::FromAgentDir(dir + "/vehicle_1");
  const SecurityConfig r = SecurityConfig::FromAgentDir(dir + "/vehicle_2");
  if (Status s = transport::ValidateSecurityConfig(w); !s.ok()) {
    std::fprintf(stderr, "bench security: %s\n", s.ToString().c_str());
    return 1;
  }
  const uint32_t domain = 200 + static_cast<uint32_t>(getpid()) % 30;
  if (!opt.json) PrintHeader();
  int failures = 0;
  for (const Size& size : kSizes) {
    const int count = std::max(5, (opt.quick ? opt.count / 10 : opt.count) / size.count_divisor);
    const Result plain =
        Run(SecurityConfig{}, SecurityConfig{}, size.bytes, count, size.period_ns, domain);
    const Result secured = Run(w, r, size.bytes, count, size.period_ns, domain);
    const double extra = secured.bytes_per_msg - plain.bytes_per_msg;
    const double predicted = PredictedExtraBytes(size.bytes);
    for (const auto& [mode, res] : {std::pair{"plain", &plain}, std::pair{"secured", &secured}}) {
      if (!res->ok) ++failures;
      PrintResult(opt, size, mode, *res, count, extra, predicted);
    }
  }
  if (!temp.empty()) {
    std::error_code ec;
    std::filesystem::remove_all(temp, ec);
  }
  return failures == 0 ? 0 : 1;
}

}  // namespace

void AddSecuritySuite(CLI::App& bench) {
  auto opt = std::make_shared<Options>();
  CLI::App* cmd = bench.add_subcommand(
      "security", "DDS-Security overhead: bytes per message and latency, plain vs secured");
  cmd->add_flag("--json", opt->json, "One JSON object per line");
  cmd->add_flag("--quick", opt->quick, "A tenth of the messages");
  cli::AddOption(cmd, "--count", opt->count, "Messages per size (big sizes send fewer)")
      ->check(CLI::Range(10, 100000));
  cli::AddOption(cmd, "--identities", opt->identities,
                 "Directory made by scripts/make-security.sh (vehicle_1, vehicle_2); "
                 "default: a temporary one");
  cli::AddOption(cmd, "--make-security", opt->script, "Path of scripts/make-security.sh");
  cmd->callback([opt] {
    const int rc = RunSuite(*opt);
    if (rc != 0) throw CLI::RuntimeError(rc);
  });
}

}  // namespace fadelink::bench
