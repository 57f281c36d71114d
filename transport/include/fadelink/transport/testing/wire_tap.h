// Test-only hooks on the wire (not for the product path): a UDP transport whose received
// datagrams pass through a WireTap first, which counts them per local port and can hold one
// back. The security tests and `fadelink bench security` measure DDS-Security's overhead and
// replay tampered packets with it (docs/security.md).
#pragma once

#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

namespace eprosima::fastdds::rtps {
struct TransportDescriptorInterface;
}  // namespace eprosima::fastdds::rtps

namespace fadelink::transport {

// Sees every UDP datagram a participant receives, as it arrives from the socket and before the
// RTPS stack (and so before DDS-Security) looks at it. It counts bytes per local port, which is
// how the security overhead is measured, and can hold back one datagram so a test can alter it
// and inject it again with a plain UDP socket. Thread-safe: Fast DDS calls it from its receive
// threads while the owner reads it.
class WireTap {
 public:
  struct PortCount {
    uint64_t datagrams = 0;
    uint64_t bytes = 0;  // UDP payload bytes (RTPS messages), without UDP/IP headers
  };
  struct Held {
    std::vector<uint8_t> bytes;
    uint16_t local_port = 0;  // the participant's port it was addressed to (on 127.0.0.1)
  };

  // The next user-data datagram (odd-offset port) of at least `min_bytes` is kept instead of
  // delivered, and later ones of that size are dropped until Release(), so that nothing (a
  // retransmission) repairs the held one before the test decides what arrives first.
  void HoldNext(uint32_t min_bytes);
  // The held datagram, once (empty until one arrived).
  std::optional<Held> Take();
  // Ends the hold: the next datagram equal to `first` is delivered and then everything is, or
  // everything at once when `first` is empty.
  void Release(std::vector<uint8_t> first);
  // True when no hold is in force (never set, or released and `first` has been delivered).
  bool passing() const;
  std::map<uint16_t, PortCount> Counts() const;
  uint64_t dropped() const;
  void ResetCounts();

  // Called by the transport: returns true when the datagram was held back (not delivered).
  bool OnReceive(const uint8_t* data, uint32_t size, uint16_t local_port);

 private:
  mutable std::mutex mu_;
  std::map<uint16_t, PortCount> counts_;
  enum class Mode { kPass, kHoldNext, kDropUntilRelease, kWaitForFirst };
  Mode mode_ = Mode::kPass;
  uint32_t hold_min_bytes_ = 0;
  std::optional<Held> held_;
  std::vector<uint8_t> first_;
  uint64_t dropped_ = 0;
};

// A UDPv4 transport (interfaces limited to `whitelist`, e.g. "127.0.0.1"; socket buffers of
// `socket_buffer_bytes`, 0 for the system default) whose received datagrams pass through `tap`
// first. Put it in qos.transport().user_transports with use_builtin_transports = false. The
// transport keeps `tap` alive.
std::shared_ptr<eprosima::fastdds::rtps::TransportDescriptorInterface> MakeTappedUdpTransport(
    std::shared_ptr<WireTap> tap, const std::string& whitelist, uint32_t max_initial_peers_range,
    uint32_t socket_buffer_bytes = 0);

}  // namespace fadelink::transport
