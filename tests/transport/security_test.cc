// DDS-Security tests: configuration errors, and real secured participants on 127.0.0.1 with
// identities made at test time by scripts/make-security.sh. Every participant uses UDPv4 on
// loopback only (no shared memory, no intra-process shortcut), so samples cross the same
// socket path as between processes and the tap sees every datagram.
#include "fadelink/transport/security.h"

#include <arpa/inet.h>
#include <fastdds/rtps/transport/TransportDescriptorInterface.h>
#include <fastrtps/xmlparser/XMLProfileManager.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <catch2/catch.hpp>
#include <chrono>
#include <cstdlib>
#include <fastdds/dds/domain/DomainParticipant.hpp>
#include <fastdds/dds/domain/DomainParticipantFactory.hpp>
#include <fastdds/dds/domain/qos/DomainParticipantQos.hpp>
#include <fastdds/dds/publisher/DataWriter.hpp>
#include <fastdds/dds/publisher/DataWriterListener.hpp>
#include <fastdds/dds/publisher/Publisher.hpp>
#include <fastdds/dds/subscriber/DataReader.hpp>
#include <fastdds/dds/subscriber/DataReaderListener.hpp>
#include <fastdds/dds/subscriber/SampleInfo.hpp>
#include <fastdds/dds/subscriber/Subscriber.hpp>
#include <fastdds/dds/topic/Topic.hpp>
#include <fastdds/dds/topic/TypeSupport.hpp>
#include <filesystem>
#include <fstream>
#include <functional>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "SparseBevPubSubTypes.h"
#include "fadelink/transport/internal/dds_entities.h"
#include "fadelink/transport/internal/sender_identity.h"
#include "fadelink/transport/participant.h"  // the topic names the permissions grant
#include "fadelink/transport/testing/wire_tap.h"
#include "loopback_participant.h"

namespace {

namespace fs = std::filesystem;
namespace fdds = eprosima::fastdds::dds;
using fadelink::StatusCode;
using fadelink::transport::AgentSubject;
using fadelink::transport::ApplySecurity;
using fadelink::transport::SecurityConfig;
using fadelink::transport::ValidateSecurityConfig;
using fadelink::transport::WireTap;
using Clock = std::chrono::steady_clock;

using fadelink::transport::kBevTopic;
using fadelink::transport::kStatusTopic;
constexpr uint32_t kPayloadBytes = 12000;  // larger than any discovery or handshake datagram

// Test identities. Under ctest a fixture ("[.make-pki]" below) makes them once into
// $FADELINK_SECURITY_PKI for every test process; run directly, the binary makes its own set in
// a temp dir removed at exit. Either way scripts/make-security.sh runs with these arguments.
std::string MakePkiCommand(const fs::path& dir, const fs::path& log) {
  return "'" + std::string(FADELINK_SOURCE_DIR) + "/scripts/make-security.sh' '" + dir.string() +
         "' --vehicles 2 --rsus 1 --observers 1 --expired expired_1 --no-bev nobev_1"
         " --foreign foreign_1 --bev-topic " +
         kBevTopic + " --status-topic " + kStatusTopic + " > '" + log.string() + "' 2>&1";
}

class TestPki {
 public:
  static const TestPki& Get() {
    static TestPki pki;
    return pki;
  }
  SecurityConfig Agent(const std::string& name) const {
    return SecurityConfig::FromAgentDir((dir_ / name).string());
  }
  const fs::path& dir() const { return dir_; }
  bool ok() const { return ok_; }
  const std::string& log() const { return log_; }

 private:
  TestPki() {
    if (const char* shared = std::getenv("FADELINK_SECURITY_PKI"); shared && *shared) {
      dir_ = shared;
      if (fs::exists(dir_ / kReady)) {  // the fixture finished: nothing to run
        ok_ = true;
        return;
      }
      fs::create_directories(dir_);
    } else {
      char tmpl[] = "/tmp/fadelink-security-XXXXXX";
      dir_ = mkdtemp(tmpl);
      owned_ = true;
    }
    // Idempotent: on a ready fixture this only checks what is there.
    ok_ = std::system(MakePkiCommand(dir_, dir_ / "make.log").c_str()) == 0;
    std::ifstream in(dir_ / "make.log");
    log_.assign(std::istreambuf_iterator<char>(in), {});
    if (ok_ && !owned_) std::ofstream(dir_ / kReady) << "made by fadelink_security_tests\n";
  }
  static constexpr char kReady[] = ".ready";
  ~TestPki() {
    std::error_code ec;
    if (owned_) fs::remove_all(dir_, ec);
  }
  fs::path dir_;
  bool owned_ = false;
  bool ok_ = false;
  std::string log_;
};

// A domain of its own per test process, so parallel ctest runs never see each other.
uint32_t TestDomain() { return 150 + static_cast<uint32_t>(getpid()) % 80; }

std::vector<uint8_t> Pattern(uint32_t sender, uint32_t seq, uint32_t size) {
  std::vector<uint8_t> out(size);
  for (uint32_t i = 0; i < size; ++i) out[i] = static_cast<uint8_t>(i * 7 + seq * 31 + sender);
  return out;
}

// What one reader saw: intact samples per sender and samples whose payload was altered.
struct Received {
  std::mutex mu;
  std::vector<std::pair<uint32_t, uint32_t>> intact;  // (sender, sequence)
  int corrupted = 0;

  int IntactFrom(uint32_t sender) {
    std::lock_guard lock(mu);
    int n = 0;
    for (auto& [s, q] : intact) n += s == sender;
    return n;
  }
  int Total() {
    std::lock_guard lock(mu);
    return static_cast<int>(intact.size()) + corrupted;
  }
};

class BevListener : public fdds::DataReaderListener {
 public:
  explicit BevListener(Received* out) : out_(out) {}
  void on_data_available(fdds::DataReader* reader) override {
    fadelink::msg::SparseBev sample;
    fdds::SampleInfo info;
    while (reader->take_next_sample(&sample, &info) == ReturnCode_t::RETCODE_OK) {
      if (!info.valid_data) continue;
      const bool intact =
          sample.payload() == Pattern(sample.sender(), sample.sequence_number(),
                                      static_cast<uint32_t>(sample.payload().size()));
      std::lock_guard lock(out_->mu);
      if (intact) {
        out_->intact.emplace_back(sample.sender(), sample.sequence_number());
      } else {
        ++out_->corrupted;
      }
    }
  }

 private:
  Received* out_;
};

class StatusListener : public fdds::DataReaderListener {
 public:
  void on_data_available(fdds::DataReader* reader) override {
    fadelink::msg::AgentStatus sample;
    fdds::SampleInfo info;
    while (reader->take_next_sample(&sample, &info) == ReturnCode_t::RETCODE_OK) {
      if (info.valid_data) ++count;
    }
  }
  std::atomic<int> count{0};
};

bool WaitFor(const std::function<bool()>& done, std::chrono::milliseconds limit) {
  const auto deadline = Clock::now() + limit;
  while (Clock::now() < deadline) {
    if (done()) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  return done();
}

// Participant ids of the live peers. Fast DDS numbers participants of a process upwards
// forever; reusing the smallest free id keeps every peer within the initial-peers range.
class ParticipantIds {
 public:
  static int Acquire() {
    std::lock_guard lock(mu());
    std::vector<bool>& used = ids();
    for (size_t i = 0; i < used.size(); ++i) {
      if (!used[i]) {
        used[i] = true;
        return static_cast<int>(i);
      }
    }
    used.push_back(true);
    return static_cast<int>(used.size() - 1);
  }
  static void Release(int id) {
    std::lock_guard lock(mu());
    ids()[static_cast<size_t>(id)] = false;
  }

 private:
  static std::mutex& mu() {
    static std::mutex m;
    return m;
  }
  static std::vector<bool>& ids() {
    static std::vector<bool> v;
    return v;
  }
};
constexpr uint32_t kInitialPeersRange = 8;  // more than the peers any test has alive

// One participant on 127.0.0.1 with the BEV and status topics and, on request, a writer or
// reader on each. Creation failures are kept, not asserted, because the tests expect some.
class Peer {
 public:
  Peer(const SecurityConfig& security, std::shared_ptr<WireTap> tap = nullptr)
      : tap_(tap ? std::move(tap) : std::make_shared<WireTap>()) {
    // Off, or the factory short-cuts samples between participants of this process.
    eprosima::fastrtps::LibrarySettingsAttributes library;
    library.intraprocess_delivery = eprosima::fastrtps::INTRAPROCESS_OFF;
    eprosima::fastrtps::xmlparser::XMLProfileManager::library_settings(library);

    fdds::DomainParticipantQos qos;
    qos.transport().use_builtin_transports = false;
    qos.transport().user_transports.push_back(fadelink::transport::MakeTappedUdpTransport(
        tap_, "127.0.0.1", kInitialPeersRange,
        fadelink::transport::NetworkConfig{}.socket_buffer_bytes));
    qos.wire_protocol().participant_id = participant_id_;
    eprosima::fastrtps::rtps::Locator_t loopback;
    loopback.kind = LOCATOR_KIND_UDPv4;
    eprosima::fastrtps::rtps::IPLocator::setIPv4(loopback, 127, 0, 0, 1);
    qos.wire_protocol().builtin.initialPeersList.push_back(loopback);
    // A unicast metatraffic locator and no multicast one: discovery stays unicast on loopback.
    qos.wire_protocol().builtin.metatrafficUnicastLocatorList.push_back(loopback);
    qos.wire_protocol().builtin.discovery_config.leaseDuration_announcementperiod =
        eprosima::fastrtps::Duration_t(0, 200000000);
    apply_status_ = ApplySecurity(security, qos);
    if (!apply_status_.ok()) return;
    if (!entities_.Create(static_cast<int>(TestDomain()), qos, "a test peer").ok()) return;
    bev_topic_ = entities_.MakeTopic(bev_type_, kBevTopic);
    status_topic_ = entities_.MakeTopic(status_type_, kStatusTopic);
  }
  ~Peer() {
    const bool had_participant = entities_.participant() != nullptr;
    entities_.Destroy();  // listeners detached before they are freed
    // A participant whose creation failed keeps its id inside Fast DDS: never reuse it.
    if (had_participant || !apply_status_.ok()) ParticipantIds::Release(participant_id_);
  }
  Peer(const Peer&) = delete;
  Peer& operator=(const Peer&) = delete;

  bool created() const { return entities_.participant() != nullptr; }
  const fadelink::Status& apply_status() const { return apply_status_; }
  WireTap& tap() { return *tap_; }

  // Reliable, keep-all: a sample lost (or rejected) on the way is repaired by retransmission.
  bool MakeBevWriter(bool reliable = true) {
    if (entities_.participant() == nullptr) return false;
    fdds::DataWriterQos qos = fdds::DATAWRITER_QOS_DEFAULT;
    qos.reliability().kind =
        reliable ? fdds::RELIABLE_RELIABILITY_QOS : fdds::BEST_EFFORT_RELIABILITY_QOS;
    qos.history().kind = fdds::KEEP_ALL_HISTORY_QOS;
    qos.endpoint().history_memory_policy = eprosima::fastrtps::rtps::DYNAMIC_REUSABLE_MEMORY_MODE;
    qos.reliable_writer_qos().times.heartbeatPeriod = eprosima::fastrtps::Duration_t(0, 50000000);
    qos.data_sharing().off();
    bev_writer_ = entities_.MakeWriter(bev_topic_, qos);
    return bev_writer_ != nullptr;
  }
  bool MakeBevReader(Received* out, bool reliable = true) {
    if (entities_.participant() == nullptr) return false;
    bev_listener_ = std::make_unique<BevListener>(out);
    fdds::DataReaderQos qos = fdds::DATAREADER_QOS_DEFAULT;
    qos.reliability().kind =
        reliable ? fdds::RELIABLE_RELIABILITY_QOS : fdds::BEST_EFFORT_RELIABILITY_QOS;
    qos.history().kind = fdds::KEEP_ALL_HISTORY_QOS;
    qos.endpoint().history_memory_policy = eprosima::fastrtps::rtps::DYNAMIC_REUSABLE_MEMORY_MODE;
    qos.data_sharing().off();
    bev_reader_ = entities_.MakeReader(bev_topic_, qos, bev_listener_.get());
    return bev_reader_ != nullptr;
  }
  bool MakeStatusWriter() {
    if (entities_.participant() == nullptr) return false;
    fdds::DataWriterQos qos = fdds::DATAWRITER_QOS_DEFAULT;
    qos.data_sharing().off();
    status_writer_ = entities_.MakeWriter(status_topic_, qos);
    return status_writer_ != nullptr;
  }
  bool MakeStatusReader() {
    if (entities_.participant() == nullptr) return false;
    status_listener_ = std::make_unique<StatusListener>();
    fdds::DataReaderQos qos = fdds::DATAREADER_QOS_DEFAULT;
    qos.data_sharing().off();
    status_reader_ = entities_.MakeReader(status_topic_, qos, status_listener_.get());
    return status_reader_ != nullptr;
  }

  bool WriteBev(uint32_t sender, uint32_t seq, uint32_t payload_bytes = kPayloadBytes) {
    if (bev_writer_ == nullptr) return false;
    fadelink::msg::SparseBev sample;
    sample.sender(sender);
    sample.sequence_number(seq);
    sample.payload(Pattern(sender, seq, payload_bytes));
    return bev_writer_->write(&sample);
  }
  bool WriteStatus(uint32_t sender, uint32_t seq, std::vector<uint32_t> heard = {}) {
    if (status_writer_ == nullptr) return false;
    fadelink::msg::AgentStatus sample;
    sample.sender(sender);
    sample.sequence_number(seq);
    sample.neighbours_heard(std::move(heard));
    return status_writer_->write(&sample);
  }
  // The participant's GUID prefix (PKI-DH derived it from the certificate's subject).
  std::vector<uint8_t> GuidPrefix() const {
    const auto& p = entities_.participant()->guid().guidPrefix;
    return std::vector<uint8_t>(p.value, p.value + sizeof(p.value));
  }
  int BevMatched() const {
    fdds::PublicationMatchedStatus status;
    if (bev_writer_ == nullptr) return 0;
    (void)bev_writer_->get_publication_matched_status(status);
    return status.current_count;
  }
  int BevReaderMatched() const {
    fdds::SubscriptionMatchedStatus status;
    if (bev_reader_ == nullptr) return 0;
    (void)bev_reader_->get_subscription_matched_status(status);
    return status.current_count;
  }
  int StatusReceived() const { return status_listener_ ? status_listener_->count.load() : 0; }

 private:
  std::shared_ptr<WireTap> tap_;
  int participant_id_ = ParticipantIds::Acquire();
  fadelink::Status apply_status_;
  fadelink::transport::internal::DdsEntities entities_;
  fdds::TypeSupport bev_type_{new fadelink::msg::SparseBevPubSubType()};
  fdds::TypeSupport status_type_{new fadelink::msg::AgentStatusPubSubType()};
  fdds::Topic* bev_topic_ = nullptr;
  fdds::Topic* status_topic_ = nullptr;
  fdds::DataWriter* bev_writer_ = nullptr;
  fdds::DataReader* bev_reader_ = nullptr;
  fdds::DataWriter* status_writer_ = nullptr;
  fdds::DataReader* status_reader_ = nullptr;
  std::unique_ptr<BevListener> bev_listener_;
  std::unique_ptr<StatusListener> status_listener_;
};

const TestPki& RequirePki() {
  const TestPki& pki = TestPki::Get();
  INFO(pki.log());
  REQUIRE(pki.ok());
  return pki;
}

// Writes `count` BEV samples from `writer` once it is matched, paced so a reliable writer never
// blocks, and waits until `done` holds or 10 s pass.
bool Publish(Peer& writer, uint32_t sender, int count, const std::function<bool()>& done) {
  if (!WaitFor([&] { return writer.BevMatched() > 0; }, std::chrono::seconds(10))) return false;
  for (int seq = 0; seq < count; ++seq) {
    if (!writer.WriteBev(sender, static_cast<uint32_t>(seq))) return false;
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  return WaitFor(done, std::chrono::seconds(10));
}

}  // namespace

// The ctest fixture that makes the shared identities (tests/CMakeLists.txt); hidden otherwise.
TEST_CASE("make the test PKI", "[.make-pki]") { RequirePki(); }

TEST_CASE("disabled security configures nothing", "[transport][security]") {
  SecurityConfig config;  // enabled == false, no paths
  REQUIRE(ValidateSecurityConfig(config).ok());
  fdds::DomainParticipantQos qos;
  REQUIRE(ApplySecurity(config, qos).ok());
  CHECK(qos.properties().properties().size() ==
        fdds::DomainParticipantQos().properties().properties().size());
}

TEST_CASE("ApplySecurity sets the three builtin plugins with file URIs", "[transport][security]") {
  const TestPki& pki = RequirePki();
  const SecurityConfig config = pki.Agent("vehicle_1");
  fdds::DomainParticipantQos qos;
  REQUIRE(ApplySecurity(config, qos).ok());
  REQUIRE(ApplySecurity(config, qos).ok());  // twice: replaced, not duplicated
  auto value = [&](const std::string& name) {
    int found = 0;
    std::string out;
    for (const auto& p : qos.properties().properties()) {
      if (p.name() == name) {
        ++found;
        out = p.value();
      }
    }
    CHECK(found == 1);
    return out;
  };
  CHECK(qos.properties().properties().size() ==
        9 + fdds::DomainParticipantQos().properties().properties().size());
  CHECK(value("dds.sec.auth.plugin") == "builtin.PKI-DH");
  CHECK(value("dds.sec.access.plugin") == "builtin.Access-Permissions");
  CHECK(value("dds.sec.crypto.plugin") == "builtin.AES-GCM-GMAC");
  const std::string agent = (pki.dir() / "vehicle_1").string();
  CHECK(value("dds.sec.auth.builtin.PKI-DH.identity_ca") == "file://" + agent + "/identity_ca.pem");
  CHECK(value("dds.sec.auth.builtin.PKI-DH.identity_certificate") ==
        "file://" + agent + "/cert.pem");
  CHECK(value("dds.sec.auth.builtin.PKI-DH.private_key") == "file://" + agent + "/key.pem");
  CHECK(value("dds.sec.access.builtin.Access-Permissions.permissions_ca") ==
        "file://" + agent + "/permissions_ca.pem");
  CHECK(value("dds.sec.access.builtin.Access-Permissions.governance") ==
        "file://" + agent + "/governance.p7s");
  CHECK(value("dds.sec.access.builtin.Access-Permissions.permissions") ==
        "file://" + agent + "/permissions.p7s");
}

TEST_CASE("security config errors name the file", "[transport][security]") {
  const TestPki& pki = RequirePki();
  fdds::DomainParticipantQos qos;
  const size_t kDefaultProperties = qos.properties().properties().size();

  SECTION("missing file") {
    SecurityConfig config = pki.Agent("vehicle_1");
    config.permissions = (pki.dir() / "vehicle_1" / "nope.p7s").string();
    const fadelink::Status status = ApplySecurity(config, qos);
    CHECK(status.code() == StatusCode::kNotFound);
    CHECK(status.message().find("permissions document") != std::string::npos);
    CHECK(status.message().find("nope.p7s") != std::string::npos);
    CHECK(qos.properties().properties().size() == kDefaultProperties);
  }
  SECTION("empty path") {
    SecurityConfig config = pki.Agent("vehicle_1");
    config.identity_ca.clear();
    const fadelink::Status status = ValidateSecurityConfig(config);
    CHECK(status.code() == StatusCode::kInvalidArgument);
    CHECK(status.message().find("identity CA") != std::string::npos);
  }
  SECTION("a key given as the certificate") {
    SecurityConfig config = pki.Agent("vehicle_1");
    config.certificate = config.private_key;
    const fadelink::Status status = ValidateSecurityConfig(config);
    CHECK(status.code() == StatusCode::kParseError);
    CHECK(status.message().find("identity certificate") != std::string::npos);
    CHECK(status.message().find("key.pem") != std::string::npos);
  }
  SECTION("an unsigned governance document") {
    SecurityConfig config = pki.Agent("vehicle_1");
    config.governance = (pki.dir() / "governance.xml").string();
    const fadelink::Status status = ValidateSecurityConfig(config);
    CHECK(status.code() == StatusCode::kParseError);
    CHECK(status.message().find("governance.xml") != std::string::npos);
  }
  SECTION("a directory instead of a file") {
    SecurityConfig config = pki.Agent("vehicle_1");
    config.private_key = (pki.dir() / "vehicle_1").string();
    CHECK(ValidateSecurityConfig(config).code() == StatusCode::kNotFound);
  }
}

TEST_CASE("make-security.sh grants follow the roles", "[transport][security]") {
  const TestPki& pki = RequirePki();
  auto read = [&](const std::string& agent) {
    std::ifstream in(pki.dir() / agent / "permissions.xml");
    return std::string(std::istreambuf_iterator<char>(in), {});
  };
  auto section = [](const std::string& xml, const std::string& tag) {
    const size_t begin = xml.find("<" + tag + ">");
    if (begin == std::string::npos) return std::string();
    return xml.substr(begin, xml.find("</" + tag + ">") - begin);
  };
  const std::string vehicle = read("vehicle_1");
  CHECK(vehicle.find("<subject_name>CN=vehicle_1,O=FadeLink,C=DE</subject_name>") !=
        std::string::npos);
  CHECK(section(vehicle, "publish").find(kBevTopic) != std::string::npos);
  CHECK(section(vehicle, "subscribe").find(kBevTopic) != std::string::npos);
  const std::string rsu = read("rsu_1");
  CHECK(section(rsu, "publish").find(kBevTopic) != std::string::npos);
  CHECK(section(rsu, "subscribe").find(kBevTopic) == std::string::npos);
  CHECK(section(rsu, "subscribe").find(kStatusTopic) != std::string::npos);
  const std::string observer = read("observer_1");
  CHECK(section(observer, "publish").empty());
  CHECK(section(observer, "subscribe").find(kStatusTopic) != std::string::npos);
  CHECK(section(observer, "subscribe").find(kBevTopic) == std::string::npos);
  const std::string no_bev = read("nobev_1");
  CHECK(no_bev.find(kBevTopic) == std::string::npos);

  // Idempotent: a second run keeps every key and certificate byte for byte.
  auto slurp = [](const fs::path& p) {
    std::ifstream in(p, std::ios::binary);
    return std::string(std::istreambuf_iterator<char>(in), {});
  };
  const std::string key = slurp(pki.dir() / "vehicle_1" / "key.pem");
  const std::string cert = slurp(pki.dir() / "vehicle_1" / "cert.pem");
  const std::string ca = slurp(pki.dir() / "ca" / "identity_ca.pem");
  const std::string cmd = "'" + std::string(FADELINK_SOURCE_DIR) + "/scripts/make-security.sh' '" +
                          pki.dir().string() + "' --vehicles 2 --bev-topic " + kBevTopic +
                          " --status-topic " + kStatusTopic + " > /dev/null 2>&1";
  REQUIRE(std::system(cmd.c_str()) == 0);
  CHECK(slurp(pki.dir() / "vehicle_1" / "key.pem") == key);
  CHECK(slurp(pki.dir() / "vehicle_1" / "cert.pem") == cert);
  CHECK(slurp(pki.dir() / "ca" / "identity_ca.pem") == ca);
}

TEST_CASE("authorised agents exchange intact BEV and status samples", "[transport][security]") {
  const TestPki& pki = RequirePki();
  Peer vehicle1(pki.Agent("vehicle_1"));
  Peer vehicle2(pki.Agent("vehicle_2"));
  Peer rsu(pki.Agent("rsu_1"));
  REQUIRE(vehicle1.created());
  REQUIRE(vehicle2.created());
  REQUIRE(rsu.created());
  Received at_vehicle2;
  REQUIRE(vehicle1.MakeBevWriter());
  REQUIRE(rsu.MakeBevWriter());
  REQUIRE(vehicle2.MakeBevReader(&at_vehicle2));
  REQUIRE(rsu.MakeStatusReader());
  REQUIRE(vehicle2.MakeStatusWriter());

  constexpr int kCount = 20;
  REQUIRE(WaitFor([&] { return rsu.BevMatched() > 0; }, std::chrono::seconds(10)));
  for (int seq = 0; seq < kCount; ++seq) REQUIRE(rsu.WriteBev(100, seq));
  REQUIRE(Publish(vehicle1, 1, kCount, [&] {
    return at_vehicle2.IntactFrom(1) == kCount && at_vehicle2.IntactFrom(100) == kCount;
  }));
  CHECK(at_vehicle2.corrupted == 0);
  CHECK(at_vehicle2.Total() == 2 * kCount);

  REQUIRE(WaitFor(
      [&] {
        (void)vehicle2.WriteStatus(2, 0);
        return rsu.StatusReceived() > 0;
      },
      std::chrono::seconds(10)));
}

TEST_CASE("an agent with a certificate from another CA neither receives nor injects",
          "[transport][security]") {
  const TestPki& pki = RequirePki();
  Peer vehicle1(pki.Agent("vehicle_1"));
  Peer vehicle2(pki.Agent("vehicle_2"));
  Peer intruder(pki.Agent("foreign_1"));
  REQUIRE(vehicle1.created());
  REQUIRE(vehicle2.created());
  // Its own CA vouches for it, so it starts; the genuine agents fail its handshake.
  REQUIRE(intruder.created());
  Received at_vehicle2, at_intruder;
  REQUIRE(vehicle1.MakeBevWriter());
  REQUIRE(vehicle2.MakeBevReader(&at_vehicle2));
  REQUIRE(intruder.MakeBevWriter());
  REQUIRE(intruder.MakeBevReader(&at_intruder));

  constexpr int kCount = 30;
  std::atomic<bool> stop{false};
  std::thread spam([&] {  // the intruder writes all along, matched or not
    for (uint32_t seq = 0; !stop; ++seq) {
      (void)intruder.WriteBev(66, seq);
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
    }
  });
  const bool delivered =
      Publish(vehicle1, 1, kCount, [&] { return at_vehicle2.IntactFrom(1) == kCount; });
  std::this_thread::sleep_for(std::chrono::milliseconds(500));  // time for a late leak
  stop = true;
  spam.join();
  REQUIRE(delivered);
  CHECK(at_vehicle2.IntactFrom(66) == 0);
  CHECK(at_vehicle2.Total() == kCount);
  CHECK(at_intruder.IntactFrom(1) == 0);
  CHECK(at_intruder.corrupted == 0);
  // The intruder's endpoints match each other only; the genuine ones match each other only.
  CHECK(intruder.BevMatched() == 1);
  CHECK(intruder.BevReaderMatched() == 1);
  CHECK(vehicle1.BevMatched() == 1);
  CHECK(vehicle2.BevReaderMatched() == 1);
}

TEST_CASE("an agent with an expired certificate cannot join", "[transport][security]") {
  const TestPki& pki = RequirePki();
  // The files are well-formed, so validation passes; PKI-DH refuses the identity.
  REQUIRE(ValidateSecurityConfig(pki.Agent("expired_1")).ok());
  Peer expired(pki.Agent("expired_1"));
  CHECK(expired.apply_status().ok());
  CHECK_FALSE(expired.created());

  // The genuine pair is unaffected.
  Peer vehicle1(pki.Agent("vehicle_1"));
  Peer vehicle2(pki.Agent("vehicle_2"));
  Received at_vehicle2;
  REQUIRE(vehicle1.MakeBevWriter());
  REQUIRE(vehicle2.MakeBevReader(&at_vehicle2));
  REQUIRE(Publish(vehicle1, 1, 10, [&] { return at_vehicle2.IntactFrom(1) == 10; }));
}

TEST_CASE("permissions without the BEV topic allow neither writing nor reading it",
          "[transport][security]") {
  const TestPki& pki = RequirePki();
  Peer vehicle1(pki.Agent("vehicle_1"));
  Peer vehicle2(pki.Agent("vehicle_2"));
  Peer no_bev(pki.Agent("nobev_1"));
  Peer observer(pki.Agent("observer_1"));
  REQUIRE(vehicle1.created());
  REQUIRE(vehicle2.created());
  REQUIRE(no_bev.created());  // authenticated: its certificate is genuine
  REQUIRE(observer.created());

  // Access control refuses the endpoints themselves.
  Received at_no_bev, at_observer;
  CHECK_FALSE(no_bev.MakeBevWriter());
  CHECK_FALSE(no_bev.MakeBevReader(&at_no_bev));
  CHECK_FALSE(observer.MakeBevWriter());
  CHECK_FALSE(observer.MakeBevReader(&at_observer));
  CHECK_FALSE(observer.MakeStatusWriter());

  // What they are granted works: status from no_bev reaches the observer and vehicle_2.
  REQUIRE(no_bev.MakeStatusWriter());
  REQUIRE(observer.MakeStatusReader());
  REQUIRE(vehicle2.MakeStatusReader());
  REQUIRE(WaitFor(
      [&] {
        (void)no_bev.WriteStatus(7, 0);
        return observer.StatusReceived() > 0 && vehicle2.StatusReceived() > 0;
      },
      std::chrono::seconds(10)));

  // And the BEV exchange between vehicles goes on without them.
  Received at_vehicle2;
  REQUIRE(vehicle1.MakeBevWriter());
  REQUIRE(vehicle2.MakeBevReader(&at_vehicle2));
  REQUIRE(Publish(vehicle1, 1, 10, [&] { return at_vehicle2.IntactFrom(1) == 10; }));
  CHECK(vehicle1.BevMatched() == 1);
  CHECK(at_no_bev.Total() == 0);
  CHECK(at_observer.Total() == 0);
}

namespace {

// Holds back the first BEV datagram vehicle_2 receives, flips one byte in its middle (inside
// the sample) and sends it to vehicle_2's port from a plain UDP socket. Returns what vehicle_2
// delivered once the writer's retransmission has repaired the gap.
struct TamperResult {
  bool held = false;
  bool injected = false;
  int intact = 0;
  int corrupted = 0;
};

TamperResult SendTampered(const SecurityConfig& writer_config, const SecurityConfig& reader_config,
                          int count) {
  TamperResult result;
  auto tap = std::make_shared<WireTap>();
  tap->HoldNext(kPayloadBytes);
  Peer writer(writer_config);
  Peer reader(reader_config, tap);
  Received received;
  if (!writer.MakeBevWriter() || !reader.MakeBevReader(&received)) return result;
  // Both sides matched: a reader that does not know the writer yet would drop the altered
  // datagram for that reason alone.
  if (!WaitFor([&] { return writer.BevMatched() > 0 && reader.BevReaderMatched() > 0; },
               std::chrono::seconds(10))) {
    return result;
  }
  if (!writer.WriteBev(1, 0)) return result;
  std::optional<WireTap::Held> held;
  WaitFor([&] { return (held = tap->Take()).has_value(); }, std::chrono::seconds(5));
  if (!held) return result;
  result.held = true;

  held->bytes[held->bytes.size() / 2] ^= 0x5a;
  // Release before sending: the altered datagram must be the first to pass, and it is the
  // first that arrives because retransmissions are dropped until it has.
  tap->Release(held->bytes);
  const int fd = socket(AF_INET, SOCK_DGRAM, 0);
  sockaddr_in to{};
  to.sin_family = AF_INET;
  to.sin_port = htons(held->local_port);
  to.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  (void)sendto(fd, held->bytes.data(), held->bytes.size(), 0, reinterpret_cast<sockaddr*>(&to),
               sizeof(to));
  close(fd);
  // The altered datagram reached the participant's receive path (and so DDS-Security).
  result.injected = WaitFor([&] { return tap->passing(); }, std::chrono::seconds(5));

  for (int seq = 1; seq < count; ++seq) (void)writer.WriteBev(1, static_cast<uint32_t>(seq));
  // Sample 0 either arrived tampered (unsecured) or is retransmitted intact (secured).
  WaitFor([&] { return received.Total() >= count; }, std::chrono::seconds(10));
  std::this_thread::sleep_for(std::chrono::milliseconds(300));  // a late duplicate would show
  std::lock_guard lock(received.mu);
  result.intact = static_cast<int>(received.intact.size());
  result.corrupted = received.corrupted;
  return result;
}

}  // namespace

TEST_CASE("a tampered packet is rejected and the sample is repaired", "[transport][security]") {
  const TestPki& pki = RequirePki();
  constexpr int kCount = 10;
  SECTION("secured: the altered datagram fails its AES-GCM tag and is never delivered") {
    const TamperResult r = SendTampered(pki.Agent("vehicle_1"), pki.Agent("vehicle_2"), kCount);
    REQUIRE(r.held);
    REQUIRE(r.injected);
    CHECK(r.corrupted == 0);
    CHECK(r.intact == kCount);
  }
  SECTION("control, unsecured: the same flip reaches the application") {
    // Shows the harness really delivers the altered datagram; security is what stops it.
    const TamperResult r = SendTampered(SecurityConfig{}, SecurityConfig{}, kCount);
    REQUIRE(r.held);
    REQUIRE(r.injected);
    CHECK(r.corrupted == 1);
    CHECK(r.intact == kCount - 1);
  }
}

namespace {

// What a best-effort reader's user-data port received for `count` samples: with best effort
// nothing but DATA / DATA_FRAG arrives there (no heartbeats), so the bytes are exact.
struct WireBytes {
  uint64_t datagrams = 0;
  uint64_t bytes = 0;
  int received = 0;
};

WireBytes MeasureWireOnce(const SecurityConfig& writer_config, const SecurityConfig& reader_config,
                          uint32_t payload, int count) {
  auto tap = std::make_shared<WireTap>();
  Peer writer(writer_config);
  Peer reader(reader_config, tap);
  Received received;
  REQUIRE(writer.MakeBevWriter(false));
  REQUIRE(reader.MakeBevReader(&received, false));
  REQUIRE(WaitFor([&] { return writer.BevMatched() > 0 && reader.BevReaderMatched() > 0; },
                  std::chrono::seconds(10)));
  std::this_thread::sleep_for(std::chrono::milliseconds(200));  // discovery traffic settles
  tap->ResetCounts();
  for (int seq = 0; seq < count; ++seq) {
    REQUIRE(writer.WriteBev(1, static_cast<uint32_t>(seq), payload));
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  WaitFor([&] { return received.Total() >= count; }, std::chrono::seconds(5));
  WireBytes out;
  for (const auto& [port, c] : tap->Counts()) {
    if (port % 2 == 1) {  // user-data ports only
      out.datagrams += c.datagrams;
      out.bytes += c.bytes;
    }
  }
  out.received = received.Total();
  return out;
}

// Best effort may lose a datagram on a loaded machine: measure again (at most 3 times) until a
// run delivered every sample, so the byte count covers exactly `count` samples.
WireBytes MeasureWire(const SecurityConfig& writer_config, const SecurityConfig& reader_config,
                      uint32_t payload, int count) {
  WireBytes out;
  for (int attempt = 0; attempt < 3; ++attempt) {
    out = MeasureWireOnce(writer_config, reader_config, payload, count);
    if (out.received == count) break;
  }
  return out;
}

}  // namespace
TEST_CASE("DDS-Security adds SecurityOverhead::kBytesPerDatagram to every data datagram",
          "[transport][security]") {
  const TestPki& pki = RequirePki();
  constexpr int kCount = 10;
  // One datagram, a fragmented sample (64000 B fragments), and a small status-sized one.
  for (uint32_t payload : {100u, kPayloadBytes, 200000u}) {
    CAPTURE(payload);
    const WireBytes plain = MeasureWire(SecurityConfig{}, SecurityConfig{}, payload, kCount);
    const WireBytes secured =
        MeasureWire(pki.Agent("vehicle_1"), pki.Agent("vehicle_2"), payload, kCount);
    REQUIRE(plain.received == kCount);
    REQUIRE(secured.received == kCount);
    CHECK(secured.datagrams == plain.datagrams);  // fragmentation is unchanged
    CHECK(plain.datagrams % kCount == 0);
    CHECK(secured.bytes == fadelink::transport::SecuredWireBytes(plain.bytes, plain.datagrams));
  }
}

TEST_CASE("secured fragments are SecurityOverhead::kFragmentReserveBytes smaller",
          "[transport][security]") {
  const TestPki& pki = RequirePki();
  // Payload bytes that make a SparseBev of `serialized` bytes (CDR + 4 B encapsulation).
  auto payload_for = [](uint32_t serialized) {
    fadelink::msg::SparseBev empty;
    return serialized -
           static_cast<uint32_t>(fadelink::msg::SparseBev::getCdrSerializedSize(empty) + 4);
  };
  const uint32_t largest = fadelink::transport::WireModel{}.FragmentSize() -
                           fadelink::transport::SecurityOverhead::kFragmentReserveBytes;
  constexpr int kCount = 3;
  const WireBytes fits =
      MeasureWire(pki.Agent("vehicle_1"), pki.Agent("vehicle_2"), payload_for(largest), kCount);
  const WireBytes over =
      MeasureWire(pki.Agent("vehicle_1"), pki.Agent("vehicle_2"), payload_for(largest + 1), kCount);
  const WireBytes plain =
      MeasureWire(SecurityConfig{}, SecurityConfig{}, payload_for(largest + 1), kCount);
  REQUIRE(fits.received == kCount);
  REQUIRE(over.received == kCount);
  REQUIRE(plain.received == kCount);
  CHECK(fits.datagrams == kCount);      // the largest secured sample in one datagram
  CHECK(over.datagrams == 2 * kCount);  // one byte more: two fragments
  CHECK(plain.datagrams == kCount);     // unsecured, the same sample still fits
}

TEST_CASE("a certificate subject gives the GUID bits PKI-DH gives its participant",
          "[transport][security]") {
  using fadelink::transport::internal::SubjectGuidBits;
  const TestPki& pki = RequirePki();
  Peer vehicle1(pki.Agent("vehicle_1"));
  Peer vehicle2(pki.Agent("vehicle_2"));
  REQUIRE(vehicle1.created());
  REQUIRE(vehicle2.created());
  const auto bits1 = SubjectGuidBits(AgentSubject("vehicle_1"));
  const auto bits2 = SubjectGuidBits(AgentSubject("vehicle_2"));
  REQUIRE(bits1.ok());
  REQUIRE(bits2.ok());
  const std::vector<uint8_t> prefix1 = vehicle1.GuidPrefix(), prefix2 = vehicle2.GuidPrefix();
  CHECK(std::vector<uint8_t>(prefix1.begin(), prefix1.begin() + 6) ==
        std::vector<uint8_t>(bits1->begin(), bits1->end()));
  CHECK(std::vector<uint8_t>(prefix2.begin(), prefix2.begin() + 6) ==
        std::vector<uint8_t>(bits2->begin(), bits2->end()));
  CHECK(*bits1 != *bits2);

  fadelink::transport::internal::SenderIdentity identity(
      [](uint32_t id) { return id == 0 ? AgentSubject("vehicle_1") : std::string(); });
  CHECK(identity.Matches(0, prefix1.data()));
  CHECK_FALSE(identity.Matches(0, prefix2.data()));
  CHECK_FALSE(identity.Matches(1, prefix1.data()));  // an id nobody may use

  for (const char* bad : {"", "C=DE/CN=x", "/C=DE//CN=x", "/C=DE/CN", "/C=DE/CN=", "/NOPE=1"}) {
    INFO(bad);
    const auto parsed = SubjectGuidBits(bad);
    REQUIRE_FALSE(parsed.ok());
    CHECK(parsed.status().code() == StatusCode::kParseError);
    CHECK(parsed.status().message().find(std::string("'") + bad + "'") != std::string::npos);
  }
}

// Secured transport::Participants with the sender-id binding: agent 0 is vehicle_1, agent 1
// vehicle_2 (the receiver), agent 2 rsu_1, agent 3 vehicle_4 (not in this PKI). rsu_1 claims
// agent 0's id on the BEV topic and agents 0 and 3 on the status topic, saying it hears 64.
TEST_CASE("a sender id is accepted only from its own certificate", "[transport][security]") {
  using namespace fadelink::transport;
  const TestPki& pki = RequirePki();
  const bool bound = GENERATE(true, false);  // false: the control, without the binding
  INFO((bound ? "bound" : "unbound (control)"));
  const auto subject_of = [](uint32_t id) {
    static const std::vector<std::string> names = {"vehicle_1", "vehicle_2", "rsu_1", "vehicle_4"};
    return id < names.size() ? AgentSubject(names[id]) : std::string();
  };
  // The raw impostor first: test peers take fixed participant ids, Participants the next free.
  Peer impostor(pki.Agent("rsu_1"));
  REQUIRE(impostor.created());
  REQUIRE(impostor.MakeBevWriter());
  REQUIRE(impostor.MakeStatusWriter());
  fadelink::transport_test::DeliveredLog fused(0);  // agent 0's sequences delivered
  auto make = [&](const std::string& name, uint32_t id) {
    return fadelink::transport_test::LoopbackParticipant(
        id, static_cast<int>(TestDomain()), [&](ParticipantConfig& c) {
          c.bev_profile = BevProfile::kReliable;  // every sample arrives: the counts are exact
          c.status_rate_hz = 10;
          c.security = pki.Agent(name);
          if (bound) c.security.sender_subject = subject_of;
          if (id == 1) c.on_message = fused.Callback();
        });
  };
  auto genuine = make("vehicle_1", 0);
  auto receiver = make("vehicle_2", 1);
  REQUIRE(receiver->WaitForNeighbours(1, 20'000'000'000LL));
  REQUIRE(WaitFor([&] { return impostor.BevMatched() >= 2; }, std::chrono::seconds(20)));
  const uint64_t share_before = receiver->ShareOnAirBytes();

  constexpr int kFrames = 20;
  // One radio frame: a sample that still fits the share a 64-neighbour status leaves (control).
  const std::vector<uint8_t> payload(1000, 0x5a);
  std::vector<uint32_t> many(64);
  for (uint32_t i = 0; i < many.size(); ++i) many[i] = 100 + i;
  for (int f = 0; f < kFrames; ++f) {
    BevHeader h;
    h.sequence = static_cast<uint32_t>(f);
    h.stamp_ns = SystemClock::Instance()->NowNs();
    REQUIRE(genuine->Publish(h, payload).ok());
    REQUIRE(impostor.WriteBev(0, 1000 + f, 1000));
    REQUIRE(impostor.WriteStatus(0, f, many));
    REQUIRE(impostor.WriteStatus(3, f, many));
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  auto count = [&](auto pred) {
    const std::vector<uint32_t> seqs = fused.sequences();
    return std::count_if(seqs.begin(), seqs.end(), pred);
  };
  const auto from_genuine = [](uint32_t seq) { return seq < 1000; };
  const auto from_impostor = [](uint32_t seq) { return seq >= 1000; };
  REQUIRE(WaitFor([&] { return count(from_genuine) == kFrames; }, std::chrono::seconds(10)));
  REQUIRE(receiver->Drain(5'000'000'000LL));
  // Time for the impostor's reliable samples to arrive too.
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  const AgentStats st = receiver->Stats();
  bool heard3 = false;
  uint32_t heard_by_0 = 0;
  for (const NeighbourInfo& n : receiver->Neighbours()) {
    heard3 |= n.agent == 3;
    if (n.agent == 0) heard_by_0 = n.heard_count;
  }
  if (bound) {
    CHECK(count(from_impostor) == 0);
    CHECK(st.links.at(0).received == kFrames);
    CHECK(st.identity_mismatch >= kFrames + 2);  // every BEV sample, at least one status of each
    CHECK_FALSE(heard3);
    CHECK(heard_by_0 <= 1);  // the genuine agent hears the receiver only
    CHECK(receiver->ShareOnAirBytes() == share_before);
  } else {
    // What the binding prevents: the impostor's frames are fused as agent 0's, and a made-up
    // neighbour hearing 64 shrinks the receiver's share.
    CHECK(count(from_impostor) == kFrames);
    CHECK(st.identity_mismatch == 0);
    CHECK(heard3);
    CHECK(receiver->ShareOnAirBytes() < share_before / 10);
  }
  CHECK(count(from_genuine) == kFrames);
}
