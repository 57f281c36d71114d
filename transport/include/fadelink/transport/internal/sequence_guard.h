// Internal to the transport layer and its tests (not a stable API): what every UDP datagram a
// participant receives passes before Fast DDS's RTPS stack sees it.
//
// Without DDS-Security nothing authenticates an RTPS message: the GUID prefix in its header (or
// in an INFO_SRC submessage) names the sending participant, and a best-effort reader drops every
// sample whose sequence number is not above the highest it took from that writer (Fast DDS 2.9,
// StatelessReader::processDataMsg, thereIsUpperRecordOf). So a datagram carrying a real writer's
// GUID and a sequence number far ahead silences that writer until its own numbers catch up
// (issue 18: 240 such datagrams from a plain UDP socket, numbers from 100,000 up). The guard
// keeps, per writer GUID, the highest sequence number it passed and when a DATA or DATA_FRAG in
// step with it last arrived, and drops a datagram whose sequence number is more than kMaxJump
// ahead while the writer's stream is alive (in step within kSilenceNs); after that silence the
// next number restarts the stream.
//
// What it cannot do: tell a forger who stays within kMaxJump of the stream from the writer (that
// still costs the writer the samples numbered below the forged one). Only DDS-Security
// authenticates senders (docs/security.md).
//
// Thread-safe: Fast DDS receives on several threads.
#pragma once

#include <array>
#include <cstdint>
#include <map>
#include <memory>
#include <mutex>

namespace eprosima::fastdds::rtps {
struct TransportDescriptorInterface;
}  // namespace eprosima::fastdds::rtps

namespace fadelink::transport::internal {

class SequenceGuard {
 public:
  static constexpr uint64_t kMaxJump = 64;
  static constexpr int64_t kSilenceNs = 1'000'000'000;
  // Writers it keeps state for; beyond it the one in step longest ago is forgotten.
  static constexpr size_t kMaxWriters = 1024;

  // True when the datagram may go on to RTPS; false (and counted) when a DATA or DATA_FRAG in it
  // jumps ahead of its writer's live stream. Bytes that are not RTPS pass (RTPS drops them).
  bool Admit(const uint8_t* data, size_t size, int64_t now_ns);
  // Datagrams dropped so far.
  uint64_t dropped() const;

 private:
  using Guid = std::array<uint8_t, 16>;  // prefix + writer entity id
  struct Stream {
    uint64_t highest = 0;
    int64_t in_step_ns = 0;
  };
  // False when `sn` from `writer` does not fit its live stream; else records it. REQUIRES: mu_.
  bool FitsLocked(const Guid& writer, uint64_t sn, int64_t now_ns);

  mutable std::mutex mu_;
  std::map<Guid, Stream> streams_;
  uint64_t dropped_ = 0;
};

// A UDPv4 transport (`udp`, already configured) whose received datagrams pass `guard` first (by
// the system clock). The transport keeps `guard` alive.
std::shared_ptr<eprosima::fastdds::rtps::TransportDescriptorInterface> GuardedTransport(
    std::shared_ptr<eprosima::fastdds::rtps::TransportDescriptorInterface> udp,
    std::shared_ptr<SequenceGuard> guard);

}  // namespace fadelink::transport::internal
