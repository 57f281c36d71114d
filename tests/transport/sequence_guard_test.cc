// The guard before RTPS (transport/src/sequence_guard.cc): crafted datagrams, then issue 18's
// replay run against real participants on 127.0.0.1.
#include "fadelink/transport/internal/sequence_guard.h"

#include <arpa/inet.h>
#include <fastrtps/utils/IPLocator.h>
#include <fastrtps/xmlparser/XMLProfileManager.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <catch2/catch.hpp>
#include <chrono>
#include <cstring>
#include <fastdds/dds/domain/DomainParticipant.hpp>
#include <fastdds/dds/domain/qos/DomainParticipantQos.hpp>
#include <fastdds/dds/subscriber/DataReader.hpp>
#include <fastdds/dds/subscriber/DataReaderListener.hpp>
#include <fastdds/dds/subscriber/SampleInfo.hpp>
#include <fastdds/dds/topic/TypeSupport.hpp>
#include <mutex>
#include <optional>
#include <thread>
#include <vector>

#include "SparseBevPubSubTypes.h"
#include "fadelink/transport/internal/dds_entities.h"
#include "fadelink/transport/participant.h"
#include "fadelink/transport/testing/wire_tap.h"
#include "loopback_participant.h"

namespace {

using fadelink::transport::internal::SequenceGuard;
namespace fdds = eprosima::fastdds::dds;

constexpr uint8_t kPrefixA[12] = {1, 15, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10};
constexpr uint8_t kPrefixB[12] = {1, 15, 9, 9, 9, 9, 9, 9, 9, 9, 9, 9};
constexpr uint8_t kWriter[4] = {0, 0, 1, 3};

void Put32(std::vector<uint8_t>* d, uint32_t v) {  // little endian
  for (int i = 0; i < 4; ++i) d->push_back(static_cast<uint8_t>(v >> (8 * i)));
}

// An RTPS message from `prefix` with one little-endian DATA of `writer` numbered `sn`, after an
// INFO_SRC naming `info_src` when given.
std::vector<uint8_t> Datagram(const uint8_t* prefix, uint64_t sn,
                              const uint8_t* info_src = nullptr) {
  std::vector<uint8_t> d = {'R', 'T', 'P', 'S', 2, 3, 1, 15};
  d.insert(d.end(), prefix, prefix + 12);
  if (info_src != nullptr) {
    d.insert(d.end(), {0x0c, 0x01, 20, 0, 0, 0, 0, 0, 2, 3, 1, 15});
    d.insert(d.end(), info_src, info_src + 12);
  }
  d.insert(d.end(), {0x15, 0x05, 28, 0, 0, 0, 16, 0, 0, 0, 0, 0});  // DATA, readerId unknown
  d.insert(d.end(), kWriter, kWriter + 4);
  Put32(&d, static_cast<uint32_t>(sn >> 32));
  Put32(&d, static_cast<uint32_t>(sn));
  Put32(&d, 0x00000100);  // encapsulation, then 4 payload bytes
  Put32(&d, 0x12345678);
  return d;
}

bool Admit(SequenceGuard& g, const std::vector<uint8_t>& d, int64_t now) {
  return g.Admit(d.data(), d.size(), now);
}

}  // namespace

TEST_CASE("the guard drops a far-ahead sequence number of a live writer only", "[transport]") {
  SequenceGuard g;
  constexpr int64_t kT0 = 1'000'000'000;
  CHECK(Admit(g, Datagram(kPrefixA, 5), kT0));                            // first: adopted
  CHECK(Admit(g, Datagram(kPrefixA, 5 + SequenceGuard::kMaxJump), kT0));  // the largest step
  CHECK_FALSE(Admit(g, Datagram(kPrefixA, 100'000), kT0 + 1));            // forged jump
  CHECK_FALSE(Admit(g, Datagram(kPrefixA, uint64_t{1} << 40), kT0 + 2));  // high word too
  CHECK(Admit(g, Datagram(kPrefixA, 3), kT0 + 3));                        // old: RTPS decides
  CHECK(Admit(g, Datagram(kPrefixB, 100'000), kT0 + 4));  // another participant's own stream
  // An INFO_SRC switches the writer to A's: judged as A's stream.
  CHECK_FALSE(Admit(g, Datagram(kPrefixB, 100'001, kPrefixA), kT0 + 5));
  CHECK(g.dropped() == 3);
  // A's stream was last in step at kT0 + 3: silent for kSilenceNs, a jump is still refused;
  // one nanosecond later it restarts the stream.
  CHECK_FALSE(Admit(g, Datagram(kPrefixA, 100'000), kT0 + 3 + SequenceGuard::kSilenceNs));
  CHECK(Admit(g, Datagram(kPrefixA, 100'000), kT0 + 4 + SequenceGuard::kSilenceNs));
  CHECK(g.dropped() == 4);
  // Not RTPS, or cut short: passed on (RTPS drops it).
  const std::vector<uint8_t> junk = {'X', 'Y', 'Z'};
  CHECK(Admit(g, junk, kT0));
  std::vector<uint8_t> cut = Datagram(kPrefixA, 900'000);
  cut.resize(30);
  CHECK(Admit(g, cut, kT0 + 5 + SequenceGuard::kSilenceNs));
}

namespace {

// A raw best-effort BEV reader without the guard: the control, and (through its tap) where a
// genuine datagram is captured for replay.
class Sniffer : public fdds::DataReaderListener {
 public:
  Sniffer(int domain, std::shared_ptr<fadelink::transport::WireTap> tap) {
    fdds::DomainParticipantQos qos;
    qos.transport().use_builtin_transports = false;
    qos.transport().user_transports.push_back(
        fadelink::transport::MakeTappedUdpTransport(tap, "127.0.0.1", 16, 4u << 20));
    eprosima::fastrtps::rtps::Locator_t loopback;
    loopback.kind = LOCATOR_KIND_UDPv4;
    eprosima::fastrtps::rtps::IPLocator::setIPv4(loopback, 127, 0, 0, 1);
    qos.wire_protocol().builtin.initialPeersList.push_back(loopback);
    qos.wire_protocol().builtin.metatrafficUnicastLocatorList.push_back(loopback);
    if (!entities_.Create(domain, qos, "the sniffer").ok()) return;
    fdds::Topic* topic = entities_.MakeTopic(type_, fadelink::transport::kBevTopic);
    fdds::DataReaderQos rqos = fdds::DATAREADER_QOS_DEFAULT;
    rqos.reliability().kind = fdds::BEST_EFFORT_RELIABILITY_QOS;
    rqos.data_sharing().off();
    reader_ = entities_.MakeReader(topic, rqos, this);
  }
  ~Sniffer() override { entities_.Destroy(); }
  bool ok() const { return reader_ != nullptr; }
  void on_data_available(fdds::DataReader* reader) override {
    fadelink::msg::SparseBev s;
    fdds::SampleInfo info;
    while (reader->take_next_sample(&s, &info) ==
           eprosima::fastrtps::types::ReturnCode_t::RETCODE_OK) {
      if (!info.valid_data || s.sender() != 1) continue;
      std::lock_guard lock(mu_);
      sequences_.push_back(s.sequence_number());
    }
  }
  std::vector<uint32_t> sequences() {
    std::lock_guard lock(mu_);
    return sequences_;
  }

 private:
  fadelink::transport::internal::DdsEntities entities_;
  fdds::TypeSupport type_{new fadelink::msg::SparseBevPubSubType()};
  fdds::DataReader* reader_ = nullptr;
  std::mutex mu_;
  std::vector<uint32_t> sequences_;
};

// Rewrites a captured datagram into a forgery: INFO_DST to "any participant" and every DATA's
// writer sequence number to `sn`. False when it holds no DATA.
bool Forge(std::vector<uint8_t>* d, uint64_t sn) {
  bool data = false;
  for (size_t pos = 20; pos + 4 <= d->size();) {
    uint8_t* p = d->data() + pos;
    const uint16_t length = static_cast<uint16_t>(p[2] | p[3] << 8);  // little endian (Fast DDS)
    if (p[0] == 0x0e && pos + 16 <= d->size()) std::memset(p + 4, 0, 12);
    if ((p[0] == 0x15 || p[0] == 0x16) && pos + 24 <= d->size()) {
      for (int i = 0; i < 4; ++i) p[16 + i] = static_cast<uint8_t>((sn >> 32) >> (8 * i));
      for (int i = 0; i < 4; ++i) p[20 + i] = static_cast<uint8_t>(sn >> (8 * i));
      data = true;
    }
    if (length == 0) break;
    pos += 4 + size_t{length};
  }
  return data;
}

// To every user-data unicast port a participant of `domain` may have on 127.0.0.1.
void SendToAll(int domain, const std::vector<uint8_t>& d) {
  const int fd = socket(AF_INET, SOCK_DGRAM, 0);
  for (int p = 0; p < 16; ++p) {
    sockaddr_in to{};
    to.sin_family = AF_INET;
    to.sin_port = htons(static_cast<uint16_t>(7400 + 250 * domain + 11 + 2 * p));
    to.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    (void)sendto(fd, d.data(), d.size(), 0, reinterpret_cast<sockaddr*>(&to), sizeof(to));
  }
  close(fd);
}

}  // namespace

// Issue 18, item 4 as tried from outside: a genuine BEV datagram of sender 1, replayed 240 times
// from a plain UDP socket with the writer's sequence number set from 100,000 up. The unguarded
// reader (the sniffer) takes the first forgery and then drops every genuine sample; the
// participant's guard drops the forgeries and its frames keep coming.
TEST_CASE("a replayed datagram with a far-ahead sequence number does not silence its writer",
          "[transport][dds]") {
  using namespace fadelink::transport;
  const int domain = 100 + (static_cast<int>(getpid()) * 7 + 14 * 13) % 120;
  fadelink::transport_test::DeliveredLog delivered(1);
  // The sensor profile: best effort, as the agents run.
  auto make = [&](uint32_t id) {
    return fadelink::transport_test::LoopbackParticipant(id, domain, [&](auto& c) {
      if (id == 2) c.on_message = delivered.Callback();
    });
  };
  // Off, or the factory hands samples between this process's participants past their sockets
  // (and past the guard); agents are separate processes.
  eprosima::fastrtps::LibrarySettingsAttributes library;
  library.intraprocess_delivery = eprosima::fastrtps::INTRAPROCESS_OFF;
  eprosima::fastrtps::xmlparser::XMLProfileManager::library_settings(library);
  auto tap = std::make_shared<WireTap>();
  Sniffer sniffer(domain, tap);
  REQUIRE(sniffer.ok());
  auto genuine = make(1);
  auto rx = make(2);
  REQUIRE(rx->WaitForNeighbours(1, 20'000'000'000LL));
  REQUIRE(genuine->WaitForNeighbours(1, 20'000'000'000LL));
  const std::vector<uint8_t> payload(3000, 0x5a);
  constexpr uint32_t kBefore = 10, kFrames = 40, kForged = 240;
  auto publish = [&](uint32_t f) {
    BevHeader h;
    h.sequence = f;
    h.stamp_ns = SystemClock::Instance()->NowNs();
    REQUIRE(genuine->Publish(h, payload).ok());
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  };
  // Wait until the sniffer takes sender 1's samples, then capture one of its datagrams.
  uint32_t f = 0;
  for (; f < kBefore / 2; ++f) publish(f);
  REQUIRE(!sniffer.sequences().empty());
  tap->HoldNext(static_cast<uint32_t>(payload.size()));
  std::optional<WireTap::Held> held;
  for (; f < kBefore; ++f) {
    publish(f);
    if (!held) held = tap->Take();
  }
  tap->Release({});
  REQUIRE(held.has_value());
  for (uint32_t i = 0; i < kForged; ++i) {
    std::vector<uint8_t> forged = held->bytes;
    REQUIRE(Forge(&forged, 100'000 + i));
    SendToAll(domain, forged);
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(200));
  for (; f < kFrames; ++f) publish(f);
  REQUIRE(genuine->Flush(5'000'000'000LL));
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  REQUIRE(rx->Drain(5'000'000'000LL));

  const auto after = [&](const std::vector<uint32_t>& seqs) {
    return std::count_if(seqs.begin(), seqs.end(), [](uint32_t s) { return s >= kBefore; });
  };
  // The control: the unguarded reader takes no genuine frame after the forgeries.
  CHECK(after(sniffer.sequences()) == 0);
  // The participant: every frame after them, and every forgery counted.
  CHECK(after(delivered.sequences()) == kFrames - kBefore);
  CHECK(rx->Stats().rtps_sequence_jumps == kForged);
}
